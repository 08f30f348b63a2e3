//! Temporary files and child processes that must not outlive an interrupted run.
//!
//! While a temporary file or directory is being written, or a child process is running, it is
//! registered here (the returned guard unregisters it). [`install_signal_handlers`], called once
//! by a binary, makes SIGINT, SIGTERM and SIGHUP remove every registered temporary path and kill
//! every registered child before the process exits with `128 + signal`.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, Once};

/// Registered paths: (guard id, path, whether it is removed only when it is an empty directory).
static TEMPS: Mutex<Vec<(u64, PathBuf, bool)>> = Mutex::new(Vec::new());
/// Registered children: (guard id, pid, whether it is asked to stop with SIGTERM first).
static CHILDREN: Mutex<Vec<(u64, u32, bool)>> = Mutex::new(Vec::new());

/// How long a child asked to stop with SIGTERM has before it is killed.
pub const GRACE: std::time::Duration = std::time::Duration::from_secs(5);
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
        TEMPS.lock().unwrap_or_else(|e| e.into_inner()).retain(|(id, _, _)| *id != self.0);
    }
}

/// Registers a temporary file or directory, removed if a signal ends the process first.
pub fn track_temp(path: &Path) -> TempGuard {
    let id = next_id();
    TEMPS.lock().unwrap_or_else(|e| e.into_inner()).push((id, path.to_path_buf(), false));
    TempGuard(id)
}

/// Registers a directory that a signal removes only if it is empty then: one whose files
/// should outlive an interruption, but that should not be left behind with none.
pub fn track_empty_dir(path: &Path) -> TempGuard {
    let id = next_id();
    TEMPS.lock().unwrap_or_else(|e| e.into_inner()).push((id, path.to_path_buf(), true));
    TempGuard(id)
}

/// A scratch directory, removed when it is dropped (an error returned through it included)
/// and, while it lives, by [`run_cleanup`] when a signal ends the process.
#[derive(Debug)]
pub struct TempDir {
    path: PathBuf,
    _guard: TempGuard,
}

impl TempDir {
    /// Makes `$TMPDIR/PREFIX-PID`, empty.
    pub fn new(prefix: &str) -> std::io::Result<Self> {
        let path = std::env::temp_dir().join(format!("{prefix}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        let guard = track_temp(&path);
        std::fs::create_dir_all(&path)?;
        Ok(TempDir { path, _guard: guard })
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// Keeps a child process registered while it lives.
#[derive(Debug)]
pub struct ChildGuard(u64);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).retain(|(id, _, _)| *id != self.0);
    }
}

/// Registers a child process, killed if a signal ends the process first.
pub fn track_child(pid: u32) -> ChildGuard {
    let id = next_id();
    CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).push((id, pid, false));
    ChildGuard(id)
}

/// Registers a child process that cleans up after itself (another `fbsafe`): a signal sends it
/// SIGTERM and kills it only if it is still running [`GRACE`] later.
pub fn track_child_gracefully(pid: u32) -> ChildGuard {
    let id = next_id();
    CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).push((id, pid, true));
    ChildGuard(id)
}

/// Sends SIGTERM to `pid` and waits up to `grace` for it to exit (reaping it), then kills it.
/// Returns whether it exited by itself.
pub fn terminate(pid: u32, grace: std::time::Duration) -> bool {
    use rustix::process::{kill_process, waitpid, Pid, Signal, WaitOptions};
    let Some(p) = Pid::from_raw(pid as i32) else { return true };
    if kill_process(p, Signal::TERM).is_err() {
        return true;
    }
    let deadline = std::time::Instant::now() + grace;
    while std::time::Instant::now() < deadline {
        match waitpid(Some(p), WaitOptions::NOHANG) {
            Ok(Some(_)) | Err(_) => return true,
            Ok(None) => std::thread::sleep(std::time::Duration::from_millis(20)),
        }
    }
    let _ = kill_process(p, Signal::KILL);
    let _ = waitpid(Some(p), WaitOptions::empty());
    false
}

/// Temporary paths registered now (for tests and diagnostics).
pub fn tracked_temps() -> Vec<PathBuf> {
    let temps = TEMPS.lock().unwrap_or_else(|e| e.into_inner());
    temps.iter().filter(|t| !t.2).map(|(_, p, _)| p.clone()).collect()
}

/// Removes every registered temporary path and kills every registered child.
pub fn run_cleanup() {
    for (_, path, only_if_empty) in TEMPS.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
        if only_if_empty {
            let _ = std::fs::remove_dir(&path);
        } else if path.is_dir() {
            let _ = std::fs::remove_dir_all(&path);
        } else {
            let _ = std::fs::remove_file(&path);
        }
    }
    let children: Vec<(u64, u32, bool)> =
        CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).drain(..).collect();
    let graceful: Vec<u32> = children.iter().filter(|c| c.2).map(|c| c.1).collect();
    for (_, pid, _) in children.iter().filter(|c| !c.2) {
        if let Some(pid) = rustix::process::Pid::from_raw(*pid as i32) {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::KILL);
        }
    }
    // Each graceful child gets its SIGTERM at once and the grace period side by side.
    let handles: Vec<_> =
        graceful.into_iter().map(|pid| std::thread::spawn(move || terminate(pid, GRACE))).collect();
    for h in handles {
        let _ = h.join();
    }
}

/// Installs handlers of SIGINT, SIGTERM and SIGHUP that run [`run_cleanup`] and exit with
/// `128 + signal`, and one of SIGXFSZ that lets a write past `ulimit -f` fail with an error
/// instead of killing the process (once per process; later calls do nothing).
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
        // A file past `ulimit -f` raises SIGXFSZ, whose default action kills the process
        // before the write can fail: with a handler installed instead, the write returns EFBIG
        // and the error is reported (and temporary files removed) like any other.
        let file_too_large = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        if let Err(e) = signal_hook::flag::register(signal_hook::consts::SIGXFSZ, file_too_large) {
            result = Err(e);
        }
    });
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terminate_stops_a_child_that_ignores_sigterm_after_the_grace() {
        let mut polite = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        let started = std::time::Instant::now();
        assert!(terminate(polite.id(), std::time::Duration::from_secs(5)), "sleep exits on SIGTERM");
        assert!(started.elapsed() < std::time::Duration::from_secs(4));
        let _ = polite.try_wait();
        let mut stubborn =
            std::process::Command::new("sh").args(["-c", "trap '' TERM; sleep 30"]).spawn().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(200));
        let started = std::time::Instant::now();
        assert!(!terminate(stubborn.id(), std::time::Duration::from_millis(300)), "killed after the grace");
        assert!(started.elapsed() < std::time::Duration::from_secs(3));
        let _ = stubborn.try_wait();
    }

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
        assert_eq!(CHILDREN.lock().unwrap().iter().filter(|(_, p, _)| *p == u32::MAX).count(), 1);
        drop(child);
        assert_eq!(CHILDREN.lock().unwrap().iter().filter(|(_, p, _)| *p == u32::MAX).count(), 0);
    }
}
