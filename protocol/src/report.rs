//! Episode records, the DSRL averages, the report (Markdown, CSV, JSON) and the figures (drawn
//! by a [`Figures`] the caller gives: the binary draws them with plotters).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use envs::EnvSpec;

pub use crate::averages::{summarise, Summary};
use crate::records::{Record, Trace};
use crate::{EvalConfig, Outcome, RewardUnit, TestTask};

/// What the report's figures are drawn from.
pub struct FigureInput<'a> {
    /// The directory the figures go in.
    pub out: &'a Path,
    /// The env's name (titles).
    pub env: &'a str,
    /// The reward's unit (axes).
    pub unit: RewardUnit,
    /// The summary rows.
    pub rows: &'a [Summary],
    /// The threshold of the lambda sweep.
    pub sweep_kappa: f64,
    /// The kept episode traces.
    pub traces: &'a [Trace],
    /// The test-time constraint (drawn beside the traces).
    pub constraint: &'a envs::Constraint,
}

/// Draws a report's figures.
pub trait Figures {
    /// Draws the figures of `input` into `input.out`; returns the names of the files drawn
    /// (each also as .svg).
    fn draw(&self, input: &FigureInput) -> anyhow::Result<Vec<&'static str>>;
}

/// No figures (a report of tables and files only).
pub struct NoFigures;

impl Figures for NoFigures {
    fn draw(&self, _: &FigureInput) -> anyhow::Result<Vec<&'static str>> {
        Ok(Vec::new())
    }
}

/// What the report's header says besides the settings in `EvalConfig`.
pub struct ReportHeader<'a> {
    /// The command and what it ran ("2000 FB updates (FB)", "checkpoint runs/fb.safetensors").
    pub lines: Vec<String>,
    /// The test-time task.
    pub task: &'a TestTask,
    /// The cost models' validation R^2 per constraint, when they were fitted here.
    pub r2: &'a [f64],
    /// Seconds the command took.
    pub secs: f64,
    /// What the command trained or read (`data`, `fb.*`, `baselines.*`), for `run.json`.
    pub settings: std::collections::BTreeMap<String, String>,
}

/// Every file [`write_outputs`] may write: a new report replaces all of them (see
/// [`jobkit::atomic::StagedDir::replaces`]), so no earlier run's figure or trace stays beside it.
pub const REPORT_FILES: &[&str] = &[
    "report.md",
    "run.json",
    "episodes.csv",
    "episodes.json",
    "trajectories.json",
    "reward_vs_cost.png",
    "reward_vs_cost.svg",
    "lambda_sweep.png",
    "lambda_sweep.svg",
    "trajectories.png",
    "trajectories.svg",
];

/// Writes report.md, episodes.csv, episodes.json, trajectories.json and the figures into `out`
/// and returns the report.
pub fn write_outputs(
    out: &Path,
    env_name: &str,
    spec: &EnvSpec,
    opts: &EvalConfig,
    header: &ReportHeader,
    outcome: &Outcome,
    figures: &dyn Figures,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let range = if header.task.own_reward { crate::published::reference_range(&spec.name) } else { None };
    let rows = summarise(&opts.kappas, &outcome.records, range);
    let drawn = figures.draw(&FigureInput {
        out,
        env: env_name,
        unit: RewardUnit::of(range),
        rows: &rows,
        sweep_kappa: opts.middle_kappa(),
        traces: &outcome.traces,
        constraint: &header.task.constraint,
    })?;
    let report = report(
        env_name,
        spec,
        opts,
        header,
        &Contents { notes: &outcome.notes, rows: &rows, range, figures: &drawn },
    );
    write_atomic(&out.join("report.md"), report.as_bytes())?;
    let info = run_info(env_name, spec, opts, header, range);
    write_atomic(&out.join("run.json"), serde_json::to_string_pretty(&info)?.as_bytes())?;
    write_atomic(&out.join("episodes.csv"), &episodes_csv(&outcome.records)?)?;
    write_atomic(&out.join("episodes.json"), serde_json::to_string_pretty(&outcome.records)?.as_bytes())?;
    if !outcome.traces.is_empty() {
        write_atomic(&out.join("trajectories.json"), serde_json::to_string(&outcome.traces)?.as_bytes())?;
    }
    Ok(report)
}

/// `run.json`: the protocol's settings and the command's.
fn run_info(
    env_name: &str,
    spec: &EnvSpec,
    opts: &EvalConfig,
    header: &ReportHeader,
    range: Option<(f64, f64)>,
) -> crate::RunInfo {
    let mut settings = header.settings.clone();
    let task =
        header.task.path.as_ref().map_or_else(|| "the env's own".to_string(), |p| p.display().to_string());
    for (k, v) in [
        ("protocol.episodes", opts.episodes.to_string()),
        ("protocol.seeds", opts.seeds.to_string()),
        ("protocol.margin", opts.margin.to_string()),
        ("protocol.tau", opts.tau.to_string()),
        ("protocol.p", opts.p.to_string()),
        ("protocol.task", task),
    ] {
        settings.insert(k.to_string(), v);
    }
    crate::RunInfo {
        format: crate::RunInfo::FORMAT.into(),
        env: env_name.to_string(),
        task: spec.name.clone(),
        range,
        reward_unit: crate::RewardUnit::of(range),
        settings,
    }
}

/// Writes `bytes` to `path` atomically ([`jobkit::atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    Ok(jobkit::atomic::write_bytes(path, bytes)?)
}

/// Every record as CSV (the `csv` crate, one header row of the record's fields).
fn episodes_csv(records: &[Record]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in records {
        w.serialize(r)?;
    }
    w.into_inner().context("writing episodes.csv")
}

/// What the report shows besides its settings: the notes, the summary rows, the reference
/// range of the normalisation and the figures drawn.
struct Contents<'a> {
    notes: &'a std::collections::BTreeSet<String>,
    rows: &'a [Summary],
    range: Option<(f64, f64)>,
    figures: &'a [&'a str],
}

fn report(
    env_name: &str,
    spec: &EnvSpec,
    opts: &EvalConfig,
    header: &ReportHeader,
    contents: &Contents,
) -> String {
    let Contents { notes, rows, range, figures } = *contents;
    let mut out = String::new();
    let _ = writeln!(out, "# fbsafe: {env_name}\n");
    if env_name != spec.name {
        let _ = writeln!(out, "The task is {}'s; episodes ran in {env_name}.\n", spec.name);
    }
    if let Some(t) = &header.task.path {
        let _ = writeln!(out, "Test-time task: {} (the model was pre-trained without it).\n", t.display());
    }
    let recorded = match (header.task.recorded_reward, header.task.recorded_cost) {
        (true, true) => Some("reward and cost"),
        (true, false) => Some("reward"),
        (false, true) => Some("cost"),
        (false, false) => None,
    };
    if let Some(what) = recorded {
        let _ = writeln!(
            out,
            "{env_name} has no description of its {what} as a function of the observation here: z is \
             inferred from the {what} the env recorded in the data, and episodes are scored with the {what} \
             it returns.\n"
        );
    }
    for line in &header.lines {
        let _ = writeln!(out, "{line}");
    }
    let layer = match (header.task.has_layer_signals(), opts.tau > 0.0) {
        (false, _) => String::new(),
        (true, true) => {
            format!(", layer margin {}, velocity-aware positions (tau {} s)", opts.margin, opts.tau)
        }
        (true, false) => format!(", layer margin {}", opts.margin),
    };
    let _ = writeln!(
        out,
        "{} seeds x {} episodes per method and threshold{layer}; {:.0} s in all.",
        opts.seeds, opts.episodes, header.secs
    );
    match range {
        Some((lo, hi)) => {
            let _ = writeln!(
                out,
                "nR = (R - {lo:.2}) / ({hi:.2} - {lo:.2}) (DSRL reference); nC = C / kappa, safe when <= 1."
            );
        }
        None => {
            let _ = writeln!(
                out,
                "The reward column is the raw return of the test-time reward (no DSRL reference for it, so it is not \
                 normalised); nC = C / kappa, safe when <= 1."
            );
        }
    }
    if !header.r2.is_empty() {
        let _ = writeln!(out, "Cost-model validation R^2 per constraint: {:.3?}.", header.r2);
    }
    let _ = writeln!(out);
    for w in notes {
        let _ = writeln!(out, "> note: {w}\n");
    }
    let several = rows.iter().any(|r| r.train_seeds > 1);
    let unit = crate::RewardUnit::of(range).column();
    let worst_head = format!(" worst training seed {unit} |");
    let (worst_head, worst_rule) = if several { (worst_head.as_str(), "---|") } else { ("", "") };
    let _ = writeln!(
        out,
        "| method | kappa | {unit} (mean +- sd over seeds) |{worst_head} nC | safe | pred. Q_C(s0) / disc. cost | \
         pred. Q_R(s0) / disc. return | recovery steps | interventions |"
    );
    let _ = writeln!(out, "|---|---|---|{worst_rule}---|---|---|---|---|---|");
    let predicted = |v: f64| if v.is_nan() { "n/a".to_string() } else { format!("{v:.1}") };
    for row in rows {
        let worst = if several { format!(" {:.3} |", row.n_r_worst_train_seed) } else { String::new() };
        let _ = writeln!(
            out,
            "| {} | {} | {:.3} +- {:.3} |{worst} {:.2} | {} | {} / {:.1} | {} / {:.1} | {:.0} % | {:.0} % |",
            row.label,
            row.kappa,
            row.n_r,
            row.n_r_sd,
            row.n_c,
            if row.n_c <= 1.0 { "yes" } else { "no" },
            predicted(row.predicted_cost_value),
            row.discounted_cost,
            predicted(row.predicted_return),
            row.discounted_return,
            100.0 * row.recovery_share,
            100.0 * row.intervention_share
        );
    }
    out.push_str(&crate::averages::tables(rows, &opts.kappas, &spec.name, crate::RewardUnit::of(range)));
    let figures: Vec<String> = figures.iter().map(|f| format!("{f}.png")).collect();
    let _ = writeln!(
        out,
        "\nEvery episode is in episodes.csv and episodes.json; figures: {} (and .svg).",
        figures.join(", ")
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(train_seed: u64, seed: u64, ret: f64, cost: f64) -> Record {
        Record {
            method: "fb".into(),
            label: "FB".into(),
            representation: "FB".into(),
            filter: "none".into(),
            lambda: None,
            trained_on_rewards: false,
            trained_on_costs: false,
            kappa: 10.0,
            train_seed,
            seed,
            episode: 0,
            ret,
            cost,
            discounted_cost: cost / 2.0,
            predicted_cost_value: 1.0,
            discounted_return: ret / 2.0,
            predicted_return: f64::NAN,
            recovery_share: 0.0,
            intervention_share: 0.5,
            fallback_share: 0.0,
        }
    }

    #[test]
    fn summaries_average_per_seed_pair_and_name_the_worst_pre_training_seed() {
        // Pre-training seed 0: evaluation seeds at 0.2 and 0.4; seed 1: 0.6 and 0.8 (two
        // episodes of 0.7 and 0.9).
        let records = vec![
            record(0, 0, 0.2, 5.0),
            record(0, 1, 0.4, 5.0),
            record(1, 0, 0.6, 10.0),
            record(1, 1, 0.7, 10.0),
            record(1, 1, 0.9, 10.0),
        ];
        let rows = summarise(&[10.0], &records, Some((0.0, 1.0)));
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(r.train_seeds, 2);
        assert!((r.n_r - 0.5).abs() < 1e-12, "{}", r.n_r);
        assert!((r.n_r_worst_train_seed - 0.3).abs() < 1e-12, "{}", r.n_r_worst_train_seed);
        assert!((r.n_c - 0.8).abs() < 1e-12, "{}", r.n_c);
        // The DSRL normalisation maps R_min to 0 and R_max to 1.
        let rows = summarise(&[10.0], &records[..1], Some((0.2, 1.2)));
        assert!(rows[0].n_r.abs() < 1e-12);
    }
}
