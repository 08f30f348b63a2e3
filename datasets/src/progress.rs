//! Progress reporting for long work: a bar on a terminal, or periodic log lines.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How long-running work reports progress.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Progress {
    /// Nothing.
    #[default]
    Quiet,
    /// A progress bar on stderr (hidden when stderr is not a terminal).
    Bar,
    /// A line on stderr every 10 % (for logs and CI).
    Log,
}

/// Reports `done / total` for one piece of work.
#[derive(Debug)]
pub struct Reporter {
    mode: Progress,
    what: String,
    total: u64,
    bar: Option<ProgressBar>,
    start: Instant,
    next_log: u64,
}

impl Reporter {
    /// Starts reporting on `total` units of `what` (for example "transitions").
    pub fn new(mode: Progress, what: &str, total: u64) -> Self {
        let bar = (mode == Progress::Bar).then(|| {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let style =
                ProgressStyle::with_template("{bar:40} {pos}/{len} {msg} [{elapsed_precise}, eta {eta}]")
                    .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_message(what.to_string());
            bar
        });
        Reporter { mode, what: what.to_string(), total, bar, start: Instant::now(), next_log: total / 10 }
    }

    /// Records that `done` units are finished, with an optional short status message.
    pub fn update(&mut self, done: u64, message: Option<&str>) {
        match self.mode {
            Progress::Quiet => {}
            Progress::Bar => {
                if let Some(bar) = &self.bar {
                    bar.set_position(done);
                    if let Some(m) = message {
                        bar.set_message(format!("{} {m}", self.what));
                    }
                }
            }
            Progress::Log => {
                if done >= self.next_log.max(1) || done == self.total {
                    let secs = self.start.elapsed().as_secs_f64().max(1e-9);
                    eprintln!(
                        "{done}/{} {} ({:.0}/s){}",
                        self.total,
                        self.what,
                        done as f64 / secs,
                        message.map(|m| format!(" {m}")).unwrap_or_default()
                    );
                    self.next_log = done + (self.total / 10).max(1);
                }
            }
        }
    }

    /// Ends the report.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
