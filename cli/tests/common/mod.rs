//! What the end-to-end test files share: running the built `fbsafe` binary.

use std::process::Command;

/// Runs `fbsafe ARGS` from the repository root: whether it succeeded, its stdout, its stderr.
pub fn fbsafe(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fbsafe"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("run fbsafe");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}
