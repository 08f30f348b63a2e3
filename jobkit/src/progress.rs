//! Progress of long work as `tracing` events, so libraries need no terminal code.
//!
//! [`Progress::update`] emits an INFO event with target `progress` and the fields `what`,
//! `done`, `total` and `status` whenever another 1 % is done (and at the end); the `fbsafe`
//! binary draws a bar from them on a terminal and writes a line every 10 % elsewhere.

use std::time::Instant;

/// The target of progress events.
pub const TARGET: &str = "progress";

/// Reports `done / total` units of one piece of work.
#[derive(Debug)]
pub struct Progress {
    what: &'static str,
    total: u64,
    next: u64,
    start: Instant,
}

impl Progress {
    /// Starts reporting on `total` units of `what` (for example "transitions").
    pub fn new(what: &'static str, total: u64) -> Self {
        tracing::info!(target: TARGET, what, done = 0u64, total, status = "", rate = 0.0);
        Progress { what, total, next: (total / 100).max(1), start: Instant::now() }
    }

    /// Records that `done` units are finished, with a short status.
    pub fn update(&mut self, done: u64, status: impl std::fmt::Display) {
        if done >= self.next || done >= self.total {
            let rate = done as f64 / self.start.elapsed().as_secs_f64().max(1e-9);
            tracing::info!(target: TARGET, what = self.what, done, total = self.total, status = %status, rate);
            self.next = done + (self.total / 100).max(1);
        }
    }
}
