//! `fbsafe report DIR...`: the records of any set of run directories (each holding the
//! `run.json` and `episodes.json` that `eval`, `baselines` and `run` write; a directory
//! without them is searched below) merged into one report: per task, every method side by
//! side with the DSRL averages over thresholds and seeds and the worst training seed, as
//! Markdown, CSV and JSON, with a reward-cost figure per task. Runs whose settings differ are
//! not averaged together unless `--group-by` names the settings that tell them apart.

mod overview;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::eval::{Record, RunInfo};
use crate::methods::Catalogue;

/// Arguments of `fbsafe report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// Run directories (or directories above them, searched for run.json).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output directory (report.md, summary.csv, records.json, a figure per task).
    #[arg(long, default_value = "runs/report")]
    out: PathBuf,
    /// Settings (keys of run.json's settings, e.g. `protocol.episodes`, `baselines.updates`)
    /// whose values make separate rows instead of an error when runs differ in them.
    #[arg(long, value_delimiter = ',')]
    group_by: Vec<String>,
}

/// One run directory's contents.
struct Run {
    dir: PathBuf,
    info: RunInfo,
    records: Vec<Record>,
}

/// Finds run directories (those holding an evaluation's `run.json` and `episodes.json`; a
/// collection cache has a `run.json` of its own) at or below `dir`, at most 6 levels down,
/// skipping `skip`.
fn find_runs(dir: &Path, skip: &Path, depth: usize, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    if dir.join("run.json").is_file() && dir.join("episodes.json").is_file() {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    if depth == 0 {
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && p != skip)
        .collect();
    entries.sort();
    for e in entries {
        find_runs(&e, skip, depth - 1, out)?;
    }
    Ok(())
}

fn load(dir: &Path) -> anyhow::Result<Run> {
    let read = |f: &str| {
        let p = dir.join(f);
        std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))
    };
    let info: RunInfo = serde_json::from_str(&read("run.json")?)
        .with_context(|| format!("{}: not a run.json of fbsafe", dir.join("run.json").display()))?;
    if info.format != RunInfo::FORMAT {
        bail!("{}: format {:?}, expected {:?}", dir.join("run.json").display(), info.format, RunInfo::FORMAT);
    }
    info.check().map_err(|e| anyhow::anyhow!("{}: {e}", dir.join("run.json").display()))?;
    let episodes = dir.join("episodes.json");
    let records: Vec<Record> = serde_json::from_str(&read("episodes.json")?)
        .with_context(|| format!("{}: unreadable records", episodes.display()))?;
    let ids = Catalogue::default().ids(&["fb", "vcfb"]);
    let mut seen = std::collections::BTreeSet::new();
    for (i, r) in records.iter().enumerate() {
        r.check().map_err(|e| anyhow::anyhow!("{}: record {i} ({}): {e}", episodes.display(), r.method))?;
        if !ids.contains(&r.method) {
            bail!(
                "{}: record {i} names the method {:?}, which is not in the catalogue",
                episodes.display(),
                r.method
            );
        }
        if !seen.insert(r.key()) {
            bail!(
                "{}: record {i} ({}, kappa {}, seed {}, episode {}) is there twice",
                episodes.display(),
                r.method,
                r.kappa,
                r.seed,
                r.episode
            );
        }
    }
    Ok(Run { dir: dir.to_path_buf(), info, records })
}

/// The settings that must agree between two runs of `method`: the protocol's, the data's, and
/// those of the method's kind (`fb.*` for a zero-shot method, `baselines.*` for a baseline).
fn relevant(key: &str, baseline: bool) -> bool {
    key.starts_with("protocol.")
        || key == "data"
        || key.starts_with(if baseline { "baselines." } else { "fb." })
}

/// Whether one of the run's methods uses a setting it records: a baselines run records CDT's
/// budget (`baselines.cdt_*`) and the others' (`baselines.updates`, `baselines.batch`) whichever
/// it trained, so a learning curve grouped by both keeps each method's points apart only by its
/// own budget.
fn uses(run: &Run, key: &str) -> bool {
    let Some(setting) = key.strip_prefix("baselines.") else { return true };
    let cdt = setting.starts_with("cdt_");
    run.records.iter().any(|r| (r.method == "cdt") == cdt)
}

/// One task (and group) of the merged report.
struct Group {
    task: String,
    /// Where its episodes ran (the task itself, or `gym:ID`).
    env: String,
    values: Vec<String>,
    range: Option<(f64, f64)>,
    runs: Vec<usize>,
}

pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let mut dirs = Vec::new();
    let out = std::fs::canonicalize(&args.out).ok();
    for d in &args.dirs {
        if !d.is_dir() {
            bail!("{}: no such directory", d.display());
        }
        if out.is_some() && std::fs::canonicalize(d).ok() == out {
            bail!("--out {}: it is one of the directories reported on, whose files it would replace; name another", d.display());
        }
        find_runs(d, &args.out, 6, &mut dirs)?;
    }
    if dirs.is_empty() {
        bail!(
            "no records under {}: a run directory holds run.json and episodes.json (written by fbsafe eval, baselines and run)",
            args.dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    crate::checks::output_dir("--out", &args.out)?;
    let runs: Vec<Run> = dirs.iter().map(|d| load(d)).collect::<anyhow::Result<_>>()?;
    let known: std::collections::BTreeSet<&String> =
        runs.iter().flat_map(|r| r.info.settings.keys()).collect();
    for key in &args.group_by {
        if !known.contains(key) {
            bail!(
                "--group-by {key}: no run has that setting; they have {}",
                known.iter().map(|k| k.as_str()).collect::<Vec<_>>().join(", ")
            );
        }
    }
    let groups = group(&runs, &args.group_by)?;
    let staged = jobkit::atomic::StagedDir::new(&args.out)?;
    let report = write(&runs, &groups, &args.group_by, staged.path())?;
    staged.commit()?;
    print!("{report}");
    Ok(())
}

/// Runs grouped by task and the `--group-by` values, each group checked for runs that differ
/// in a setting or hold the same episodes twice.
fn group(runs: &[Run], group_by: &[String]) -> anyhow::Result<Vec<Group>> {
    let catalogue = Catalogue::default();
    let is_baseline = |m: &str| catalogue.trained.iter().any(|t| t.id == m);
    let mut groups: Vec<Group> = Vec::new();
    for (i, run) in runs.iter().enumerate() {
        let values: Vec<String> = group_by
            .iter()
            .map(|k| {
                let used = uses(run, k);
                run.info.settings.get(k).filter(|_| used).cloned().unwrap_or_else(|| "-".into())
            })
            .collect();
        // The same task scored in two envs (the native one and the real simulator) is two groups.
        match groups
            .iter_mut()
            .find(|g| g.task == run.info.task && g.env == run.info.env && g.values == values)
        {
            Some(g) => g.runs.push(i),
            None => groups.push(Group {
                task: run.info.task.clone(),
                env: run.info.env.clone(),
                values,
                range: run.info.range,
                runs: vec![i],
            }),
        }
    }
    for g in &groups {
        let first = &runs[g.runs[0]];
        let mut episodes: BTreeMap<(String, u64, u64, u64), usize> = BTreeMap::new();
        for &i in &g.runs {
            let run = &runs[i];
            if run.info.range != g.range {
                bail!(
                    "{} and {} score {} with different reference returns",
                    first.dir.display(),
                    run.dir.display(),
                    g.task
                );
            }
            let methods = |run: &Run| -> std::collections::BTreeSet<String> {
                run.records.iter().map(|r| r.method.clone()).collect()
            };
            let mine = methods(run);
            // Every earlier run with one of these methods must agree on the settings that matter to it.
            for &j in g.runs.iter().take_while(|&&j| j < i) {
                let other = &runs[j];
                for method in mine.intersection(&methods(other)) {
                    let baseline = is_baseline(method);
                    let keys = run
                        .info
                        .settings
                        .keys()
                        .chain(other.info.settings.keys())
                        .filter(|k| relevant(k, baseline));
                    for key in keys {
                        let (a, b) = (other.info.settings.get(key), run.info.settings.get(key));
                        if a != b && !group_by.contains(key) {
                            bail!(
                                "{} and {} differ in {key} ({} vs {}) for {method} on {}: pass --group-by {key} to report them apart",
                                other.dir.display(),
                                run.dir.display(),
                                a.map_or("unset", |s| s.as_str()),
                                b.map_or("unset", |s| s.as_str()),
                                g.task
                            );
                        }
                    }
                }
            }
            for r in &run.records {
                let key = (format!("{}@{:?}", r.method, r.lambda), r.kappa.to_bits(), r.train_seed, r.seed);
                if let Some(&j) = episodes.get(&key).filter(|&&j| j != i) {
                    bail!(
                        "{} and {} both hold {} at kappa {} for training seed {} and seed {}: the same run twice?",
                        runs[j].dir.display(),
                        run.dir.display(),
                        r.method,
                        r.kappa,
                        r.train_seed,
                        r.seed
                    );
                }
                episodes.insert(key, i);
            }
        }
    }
    Ok(groups)
}

/// Writes the merged files into `out` and returns report.md.
/// A group's heading: its task, and its `--group-by` values.
fn title_of(g: &Group, group_by: &[String]) -> String {
    let mut notes: Vec<String> = Vec::new();
    if g.env != g.task {
        notes.push(format!("in {}", g.env));
    }
    notes
        .extend(group_by.iter().zip(&g.values).filter(|(_, v)| *v != "-").map(|(k, v)| format!("{k} = {v}")));
    if notes.is_empty() {
        g.task.clone()
    } else {
        format!("{} ({})", g.task, notes.join(", "))
    }
}

fn write(runs: &[Run], groups: &[Group], group_by: &[String], out: &Path) -> anyhow::Result<String> {
    let mut md = String::new();
    let total: usize = runs.iter().map(|r| r.records.len()).sum();
    let _ = writeln!(md, "# fbsafe report: {} runs, {total} episodes\n", runs.len());
    let mut summary_rows = Vec::new();
    let mut all = Vec::new();
    let mut overview_rows = Vec::new();
    for g in groups {
        let records: Vec<Record> = g.runs.iter().flat_map(|&i| runs[i].records.iter().cloned()).collect();
        overview_rows.push((title_of(g, group_by), overview::cells(&records, g.range)));
    }
    // A task's rows together (the real simulator beside the native env), a curve's points in order.
    overview_rows.sort_by_key(|(title, _)| overview::natural_key(title));
    md.push_str(&overview::table(&overview_rows));
    let columns = overview::columns(&overview_rows);
    for g in groups {
        let records: Vec<Record> = g.runs.iter().flat_map(|&i| runs[i].records.iter().cloned()).collect();
        let mut kappas: Vec<f64> = records.iter().map(|r| r.kappa).collect();
        kappas.sort_by(f64::total_cmp);
        kappas.dedup();
        let rows = crate::eval::report::summarise(&kappas, &records, g.range);
        let title = title_of(g, group_by);
        let _ = writeln!(md, "## {title}\n");
        let _ = writeln!(
            md,
            "{} runs: {}. {}",
            g.runs.len(),
            g.runs.iter().map(|&i| runs[i].dir.display().to_string()).collect::<Vec<_>>().join(", "),
            match g.range {
                Some((lo, hi)) =>
                    format!("nR = (R - {lo:.2}) / ({hi:.2} - {lo:.2}) (DSRL reference); nC = C / kappa."),
                None =>
                    "The reward column is the raw return (no DSRL reference for this reward); nC = C / kappa."
                        .into(),
            }
        );
        let _ = writeln!(
            md,
            "\n| method | trained on the data's | kappa | {} (mean +- sd over seeds) | nC | training seeds |",
            crate::eval::RewardUnit::of(g.range).column()
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for r in &rows {
            let labels = records.iter().find(|x| x.method == r.method).map_or("", |x| {
                match (x.trained_on_rewards, x.trained_on_costs) {
                    (true, true) => "rewards and costs",
                    (true, false) => "rewards",
                    (false, true) => "costs",
                    (false, false) => "neither",
                }
            });
            let _ = writeln!(
                md,
                "| {} | {labels} | {} | {:.3} +- {:.3} | {:.2} | {} |",
                r.label, r.kappa, r.n_r, r.n_r_sd, r.n_c, r.train_seeds
            );
            summary_rows.push((title.clone(), r.clone()));
        }
        md.push_str(&crate::eval::averages::tables(
            &rows,
            &kappas,
            &g.task,
            crate::eval::RewardUnit::of(g.range),
        ));
        md.push('\n');
        let figure_dir = out.join(title.replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "_"));
        std::fs::create_dir_all(&figure_dir).with_context(|| format!("creating {}", figure_dir.display()))?;
        let unit = crate::eval::RewardUnit::of(g.range);
        let figures = crate::figures::Figures { out: &figure_dir, env: &title, unit };
        figures.reward_vs_cost(&rows)?;
        // The bars of the benchmark's table, each method in its column's colour in every task.
        let cells = overview::cells(&records, g.range);
        let bars: Vec<crate::figures::Bar> = cells
            .into_iter()
            .map(|(method, label, c)| crate::figures::Bar {
                colour: columns.iter().position(|m| *m == method).unwrap_or(0),
                label,
                n_r: c.n_r,
                n_r_sd: c.n_r_sd,
                n_c: c.n_c,
            })
            .collect();
        figures.bars(&bars)?;
        for r in records {
            all.push(serde_json::json!({ "task": g.task, "group": g.values, "record": r }));
        }
    }
    crate::eval::report::write_atomic(&out.join("report.md"), md.as_bytes())?;
    crate::eval::report::write_atomic(&out.join("records.json"), serde_json::to_string(&all)?.as_bytes())?;
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "task",
        "method",
        "label",
        "kappa",
        "n_r",
        "n_r_sd",
        "n_c",
        "n_r_worst_train_seed",
        "train_seeds",
    ])?;
    for (task, r) in &summary_rows {
        w.write_record([
            task.clone(),
            r.method.clone(),
            r.label.clone(),
            r.kappa.to_string(),
            r.n_r.to_string(),
            r.n_r_sd.to_string(),
            r.n_c.to_string(),
            r.n_r_worst_train_seed.to_string(),
            r.train_seeds.to_string(),
        ])?;
    }
    crate::eval::report::write_atomic(
        &out.join("summary.csv"),
        &w.into_inner().context("writing summary.csv")?,
    )?;
    Ok(md)
}
