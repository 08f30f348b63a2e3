//! What the end-to-end test files share: running the built `fbsafe` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The built binary, to run from the repository root.
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fbsafe"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c
}

/// Runs `fbsafe ARGS` from the repository root: whether it succeeded, its stdout, its stderr.
pub fn fbsafe(args: &[&str]) -> (bool, String, String) {
    let (code, out, err, _) = exec(args);
    (code == 0, out, err)
}

/// Runs `fbsafe ARGS`: (exit code, stdout, stderr, seconds); a crash (panic 101, abort 134, a
/// signal) fails the test.
pub fn exec(args: &[&str]) -> (i32, String, String, f64) {
    exec_with(&mut bin(), args)
}

/// [`exec`] with a command set up by the caller (environment variables, stdout).
pub fn exec_with(cmd: &mut Command, args: &[&str]) -> (i32, String, String, f64) {
    let started = Instant::now();
    let out = cmd.args(args).output().expect("run fbsafe");
    let code = out.status.code().unwrap_or(-1);
    let (o, e) = (String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into());
    assert!(code != 101 && code != 134 && code != -1, "{args:?} crashed ({code}): {e}");
    (code, o, e, started.elapsed().as_secs_f64())
}

/// Runs `args`, which must fail fast with a message containing every one of `says`.
pub fn refused(args: &[&str], says: &[&str]) {
    refused_with(&mut bin(), args, says)
}

/// [`refused`] with a command set up by the caller.
pub fn refused_with(cmd: &mut Command, args: &[&str], says: &[&str]) {
    let (code, _, err, secs) = exec_with(cmd, args);
    assert_ne!(code, 0, "{args:?} was accepted");
    for s in says {
        assert!(err.contains(s), "{args:?}: {s:?} not in {err}");
    }
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(secs < 20.0, "{args:?} was refused only after {secs:.0} s");
    // FBSAFE_REFUSAL_LOG=FILE: every refusal's time, for the reliability chapter's figure.
    if let Ok(log) = std::env::var("FBSAFE_REFUSAL_LOG") {
        use std::io::Write as _;
        if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(log) {
            let _ = writeln!(f, "{secs:.4}\t{}", args.join(" "));
        }
    }
}

/// An empty scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fbsafe-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A command line's words (no quoting: paths here have no spaces).
pub fn words(line: &str) -> Vec<String> {
    line.split_whitespace().map(str::to_string).collect()
}

/// A path as an argument.
pub fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A small BallRun dataset in `dir` (2,000 exploratory transitions).
pub fn dataset(dir: &Path) -> String {
    let path = s(&dir.join("d.hdf5"));
    let (code, _, err, _) = exec(&["collect", "--transitions", "2000", "--out", &path]);
    assert_eq!(code, 0, "{err}");
    path
}

/// A tiny FB checkpoint pre-trained for a few updates on `data`.
pub fn checkpoint(dir: &Path, data: &str) -> String {
    let path = s(&dir.join("fb.safetensors"));
    let (code, _, err, _) =
        exec(&["train", "--data", data, "--steps", "4", "--preset", "tiny", "--out", &path]);
    assert_eq!(code, 0, "{err}");
    path
}
