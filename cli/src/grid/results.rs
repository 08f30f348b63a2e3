//! A grid's results directory (the file's `results` key): each finished evaluation's small
//! outputs copied to `RESULTS/STAGE/LABEL-HASH/` (its records, `run.json` with the data's content
//! hash, `report.md`, and `job.json`, the command it ran), each dataset's command and hash, and
//! the merged report, so that the results outlive the machine and can be committed. A job
//! published there with the same command counts as done on any machine; `fbsafe report
//! RESULTS` rebuilds the table from it alone.

use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context};

use super::marker::Marker;
use super::plan::{Job, Plan, Stage};

/// The files of an evaluation job that are published (the figures and trajectories are not).
const PUBLISHED: &[&str] = &["run.json", "report.md"];

/// Where `job` is published under `results` (the merged report in `RESULTS/report`).
pub fn dir(results: &Path, job: &Job) -> PathBuf {
    match job.stage {
        Stage::Report => results.join("report"),
        _ => results.join(job.dir()),
    }
}

/// Whether `job` is published under `results` with its very arguments.
pub fn is_published(results: &Path, job: &Job) -> bool {
    std::fs::read_to_string(dir(results, job).join("job.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Marker>(&t).ok())
        .is_some_and(|m| m.id == job.id && m.args == job.args)
}

/// `to` relative to `from` (both relative to the working directory or absolute), by their
/// components alone: `runs/grid/b` to `results/b` is `../../../results/b`.
pub fn relative(from: &Path, to: &Path) -> anyhow::Result<String> {
    let cwd = std::env::current_dir().context("finding the working directory")?;
    let absolute = |p: &Path| -> Vec<String> {
        let mut parts: Vec<String> = Vec::new();
        for c in cwd.join(p).components() {
            match c {
                Component::ParentDir => {
                    parts.pop();
                }
                Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
                _ => {}
            }
        }
        parts
    };
    let (a, b) = (absolute(from), absolute(to));
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut rel: Vec<String> = vec!["..".to_string(); a.len() - common];
    rel.extend(b[common..].iter().cloned());
    Ok(if rel.is_empty() { ".".to_string() } else { rel.join("/") })
}

/// Copies the finished `job`'s small outputs from `root` to `results`. An earlier copy made
/// from other data (its `run.json` names another data hash) is refused, not replaced.
pub fn publish(root: &Path, results: &Path, job: &Job) -> anyhow::Result<()> {
    if matches!(job.stage, Stage::FitCost | Stage::Pretrain) {
        return Ok(());
    }
    let from = root.join(job.dir());
    let to = dir(results, job);
    std::fs::create_dir_all(&to).with_context(|| format!("creating {}", to.display()))?;
    match job.stage {
        Stage::Data => {
            let data = job.args.iter().position(|a| a == "--out").and_then(|i| job.args.get(i + 1));
            if let Some(data) = data {
                let hash = jobkit::hash::of_file(&root.join(data))?;
                write(&to.join("data.hash"), format!("{hash}\n").as_bytes())?;
            }
        }
        Stage::Eval | Stage::Baselines => {
            let run = std::fs::read_to_string(from.join("run.json"))
                .with_context(|| format!("reading {}", from.join("run.json").display()))?;
            if let Ok(earlier) = std::fs::read_to_string(to.join("run.json")) {
                let data = |t: &str| -> Option<String> {
                    let v: serde_json::Value = serde_json::from_str(t).ok()?;
                    v["settings"]["data"].as_str().map(str::to_string)
                };
                if data(&earlier) != data(&run) {
                    bail!(
                        "{} holds results of other data ({} there, {} here): the dataset was made differently; \
                         move that directory away to keep both",
                        to.display(),
                        data(&earlier).unwrap_or_default(),
                        data(&run).unwrap_or_default()
                    );
                }
            }
            copy_records(&from.join("episodes.json"), &to.join("episodes.json"))?;
            for name in PUBLISHED {
                copy(&from.join(name), &to.join(name))?;
            }
        }
        // The report's text and its figures as SVG (one directory per task).
        Stage::Report => copy_small(&from, &to, 1)?,
        Stage::FitCost | Stage::Pretrain => {}
    }
    let marker = std::fs::read(super::plan::marker_path(root, job))
        .with_context(|| format!("reading the marker of {}", job.id))?;
    write(&to.join("job.json"), &marker)?;
    Ok(())
}

/// The records rewritten one per line: the same JSON, a third of the size, and a diff that
/// shows which episodes changed.
fn copy_records(from: &Path, to: &Path) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(from).with_context(|| format!("reading {}", from.display()))?;
    let records: Vec<serde_json::Value> =
        serde_json::from_str(&text).with_context(|| format!("{}: not a list of records", from.display()))?;
    let lines: Vec<String> = records.iter().map(serde_json::to_string).collect::<Result<_, _>>()?;
    write(to, format!("[\n{}\n]\n", lines.join(",\n")).as_bytes())
}

/// Copies the Markdown, CSV, JSON and SVG files of `from` (and of its directories, `depth`
/// levels down) to `to`.
fn copy_small(from: &Path, to: &Path, depth: usize) -> anyhow::Result<()> {
    for entry in std::fs::read_dir(from).with_context(|| format!("reading {}", from.display()))? {
        let path = entry?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if path.is_dir() && depth > 0 {
            std::fs::create_dir_all(to.join(&name))
                .with_context(|| format!("creating {}", to.join(&name).display()))?;
            copy_small(&path, &to.join(&name), depth - 1)?;
        } else if path.is_file() && [".md", ".csv", ".json", ".svg"].iter().any(|e| name.ends_with(e)) {
            copy(&path, &to.join(&name))?;
        }
    }
    Ok(())
}

fn copy(from: &Path, to: &Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(from).with_context(|| format!("reading {}", from.display()))?;
    write(to, &bytes)
}

fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    Ok(jobkit::atomic::write_bytes(path, bytes)?)
}

/// Which jobs count as done: those done in `root`; with a results directory, also every job
/// that need not run here: an evaluation or report published there with the same command, and
/// anything that only such jobs read. A job that still has to run makes what it reads run
/// again here when it is not in the root.
pub fn done(plan: &Plan, root: &Path, results: Option<&Path>) -> Vec<bool> {
    let local: Vec<bool> = plan.jobs.iter().map(|j| super::plan::is_done(root, j)).collect();
    let Some(results) = results else { return local };
    let mut run = vec![false; plan.jobs.len()];
    // Plan order puts every job after what it reads, so one pass from the end settles it.
    for i in (0..plan.jobs.len()).rev() {
        let job = &plan.jobs[i];
        let evaluates = matches!(job.stage, Stage::Eval | Stage::Baselines | Stage::Report);
        if !local[i] && evaluates && !is_published(results, job) {
            run[i] = true;
        }
        // The report reads the published copies, not its dependencies' directories here.
        if run[i] && job.stage != Stage::Report {
            for d in &job.deps {
                if let Some(k) = plan.jobs.iter().position(|j| &j.id == d) {
                    run[k] |= !local[k];
                }
            }
        }
    }
    run.iter().map(|r| !r).collect()
}

/// Directories under `results` of evaluations that are not in `plan` (an older version of the
/// grid's jobs): `fbsafe report RESULTS` would merge them too.
pub fn stale(plan: &Plan, results: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for stage in [Stage::Eval, Stage::Baselines] {
        let Ok(entries) = std::fs::read_dir(results.join(stage.name())) else { continue };
        for e in entries.flatten() {
            let id = format!("{}/{}", stage.name(), e.file_name().to_string_lossy());
            if !plan.jobs.iter().any(|j| j.id == id) {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_by_components() {
        assert_eq!(relative(Path::new("runs/grid/b"), Path::new("results/b")).unwrap(), "../../../results/b");
        assert_eq!(relative(Path::new("a"), Path::new("a/r")).unwrap(), "r");
        assert_eq!(relative(Path::new("a/./b/../c"), Path::new("a/c")).unwrap(), ".");
    }
}
