//! One job as a child process: `fbsafe ARGS` in the grid's root, its stdout and stderr in
//! `DIR/log.txt`, stopped (SIGTERM, then SIGKILL) past its time limit or on a signal, and its
//! marker `DIR/job.json` written only when it succeeded.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::plan::{marker_path, Job, Marker};

/// A job that is running.
pub struct Running {
    /// Its index in the plan.
    pub index: usize,
    child: Child,
    started: Instant,
    limit: Duration,
    _guard: jobkit::cleanup::ChildGuard,
    /// Its log file.
    pub log: PathBuf,
}

/// How a job ended.
pub enum Ended {
    /// It succeeded in this many seconds (its marker is written).
    Done(f64),
    /// It failed: why.
    Failed(String),
}

/// Starts `job` with the binary `exe` in `root`.
pub fn spawn(exe: &Path, root: &Path, job: &Job, index: usize, limit: Duration) -> anyhow::Result<Running> {
    let dir = root.join(job.dir());
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let log = dir.join("log.txt");
    let file = std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let mut command = Command::new(exe);
    // The jobs run in the root, where the default interpreter of `gym:` envs
    // (.venv/bin/python of the working directory) is not: they get this directory's.
    if std::env::var_os("FBSAFE_PYTHON").is_none() {
        // Made absolute, not canonical: the venv's python is a link to the system's, and only
        // the link's path finds the venv's packages.
        if let Some(python) =
            std::env::current_dir().ok().map(|d| d.join(".venv/bin/python")).filter(|p| p.exists())
        {
            command.env("FBSAFE_PYTHON", python);
        }
    }
    let child = command
        .args(&job.args)
        .arg("--log-progress")
        .current_dir(root)
        .stdin(Stdio::null())
        .stdout(file.try_clone().with_context(|| format!("opening {}", log.display()))?)
        .stderr(file)
        .spawn()
        .with_context(|| format!("starting {} for {}", exe.display(), job.id))?;
    let guard = jobkit::cleanup::track_child_gracefully(child.id());
    Ok(Running { index, child, started: Instant::now(), limit, _guard: guard, log })
}

impl Running {
    /// Checks on the job: `None` while it runs; when it has ended, writes the marker of a
    /// success and says how it ended.
    pub fn poll(&mut self, root: &Path, job: &Job) -> Option<Ended> {
        let secs = self.started.elapsed().as_secs_f64();
        match self.child.try_wait() {
            Ok(None) if self.started.elapsed() > self.limit => {
                jobkit::cleanup::terminate(self.child.id(), jobkit::cleanup::GRACE);
                let _ = self.child.wait();
                Some(Ended::Failed(format!(
                    "ran past its time limit of {} min and was stopped (log: {})",
                    self.limit.as_secs() / 60,
                    self.log.display()
                )))
            }
            Ok(None) => None,
            Ok(Some(status)) if status.success() => {
                let marker = Marker { id: job.id.clone(), args: job.args.clone(), secs };
                match write_marker(root, job, &marker) {
                    Ok(()) => Some(Ended::Done(secs)),
                    Err(e) => {
                        Some(Ended::Failed(format!("finished, but its marker could not be written: {e:#}")))
                    }
                }
            }
            Ok(Some(status)) => {
                Some(Ended::Failed(format!("exited with {status}: {}", last_error(&self.log))))
            }
            Err(e) => {
                jobkit::cleanup::terminate(self.child.id(), Duration::ZERO);
                Some(Ended::Failed(format!("waiting for it failed: {e}")))
            }
        }
    }

    /// Waits for the job to end, checking every 50 ms.
    pub fn wait(mut self, root: &Path, job: &Job) -> Ended {
        loop {
            if let Some(ended) = self.poll(root, job) {
                return ended;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

fn write_marker(root: &Path, job: &Job, marker: &Marker) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(marker)?;
    Ok(jobkit::atomic::write_bytes(&marker_path(root, job), text.as_bytes())?)
}

/// What `fbsafe` printed when it failed: the log's last `error:` line and the lines after it
/// (a Python traceback's last lines are there), at most 600 characters; else its last line.
fn last_error(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let start = lines.iter().rposition(|l| l.starts_with("error:") || l.starts_with("internal error:"));
    let message = match start {
        Some(i) => lines[i..].iter().filter(|l| !l.is_empty()).copied().collect::<Vec<_>>().join(" | "),
        None => lines.iter().rev().find(|l| !l.is_empty()).unwrap_or(&"no output").to_string(),
    };
    let cut: String = message.chars().take(600).collect();
    let more = if cut.len() < message.len() { " ..." } else { "" };
    format!("{cut}{more} (log: {})", log.display())
}
