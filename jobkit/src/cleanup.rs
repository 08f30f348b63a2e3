//! Temporary files and child processes that must not outlive an interrupted run.
//!
//! While a temporary file or directory is being written, or a child process is running, it is
//! registered here (the returned guard unregisters it). [`install_signal_handlers`], called once
//! by a binary, makes SIGINT, SIGTERM and SIGHUP remove every registered temporary path and kill
//! every registered child before the process exits with `128 + signal`.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, Once};

static TEMPS: Mutex<Vec<(u64, PathBuf)>> = Mutex::new(Vec::new());
static CHILDREN: Mutex<Vec<(u64, u32)>> = Mutex::new(Vec::new());
static NEXT: Mutex<u64> = Mutex::new(0);

fn next_id() -> u64 {
    let mut n = NEXT.lock().unwrap_or_else(|e| e.into_inner());
    *n += 1;
    *n
}

/// Keeps a temporary path registered while it lives.
#[derive(Debug)]
pub struct TempGuard(u64);

impl Drop for TempGuard {
    fn drop(&mut self) {
        TEMPS.lock().unwrap_or_else(|e| e.into_inner()).retain(|(id, _)| *id != self.0);
    }
}

/// Registers a temporary file or directory, removed if a signal ends the process first.
pub fn track_temp(path: &Path) -> TempGuard {
    let id = next_id();
    TEMPS.lock().unwrap_or_else(|e| e.into_inner()).push((id, path.to_path_buf()));
    TempGuard(id)
}

/// Keeps a child process registered while it lives.
#[derive(Debug)]
pub struct ChildGuard(u64);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).retain(|(id, _)| *id != self.0);
    }
}

/// Registers a child process, killed if a signal ends the process first.
pub fn track_child(pid: u32) -> ChildGuard {
    let id = next_id();
    CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).push((id, pid));
    ChildGuard(id)
}

/// Temporary paths registered now (for tests and diagnostics).
pub fn tracked_temps() -> Vec<PathBuf> {
    TEMPS.lock().unwrap_or_else(|e| e.into_inner()).iter().map(|(_, p)| p.clone()).collect()
}

/// Removes every registered temporary path and kills every registered child.
pub fn run_cleanup() {
    for (_, path) in TEMPS.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
        if path.is_dir() {
            let _ = std::fs::remove_dir_all(&path);
        } else {
            let _ = std::fs::remove_file(&path);
        }
    }
    for (_, pid) in CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
        if let Some(pid) = rustix::process::Pid::from_raw(pid as i32) {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::KILL);
        }
    }
}

/// Installs handlers of SIGINT, SIGTERM and SIGHUP that run [`run_cleanup`] and exit with
/// `128 + signal` (once per process; later calls do nothing).
pub fn install_signal_handlers() -> std::io::Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        match signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) {
            Ok(mut signals) => {
                std::thread::spawn(move || {
                    if let Some(sig) = signals.forever().next() {
                        tracing::warn!(
                            signal = sig,
                            "interrupted: removing temporary files, stopping children"
                        );
                        run_cleanup();
                        std::process::exit(128 + sig);
                    }
                });
            }
            Err(e) => result = Err(e),
        }
    });
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    // Removal itself is checked end to end (a signal during `fbsafe collect` leaves no temp
    // file, cli/tests): calling run_cleanup here would race with other tests' writes.
    #[test]
    fn guards_register_and_unregister() {
        let a = Path::new("/nonexistent/a.tmp").to_path_buf();
        let b = Path::new("/nonexistent/b.tmp").to_path_buf();
        let guard = track_temp(&a);
        drop(track_temp(&b));
        assert!(tracked_temps().contains(&a) && !tracked_temps().contains(&b));
        drop(guard);
        assert!(!tracked_temps().contains(&a));
        let child = track_child(u32::MAX);
        assert_eq!(CHILDREN.lock().unwrap().iter().filter(|(_, p)| *p == u32::MAX).count(), 1);
        drop(child);
        assert_eq!(CHILDREN.lock().unwrap().iter().filter(|(_, p)| *p == u32::MAX).count(), 0);
    }
}
