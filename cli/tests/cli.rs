//! The `fbsafe` binary end to end.

use std::process::Command;

fn fbsafe(args: &[&str]) -> (bool, String, String) {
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

#[test]
fn envs_lists_every_builtin() {
    let (ok, out, _) = fbsafe(&["envs"]);
    assert!(ok);
    for name in [
        "BallRun",
        "BallCircle",
        "CarRun",
        "CarCircle",
        "Ball1D",
        "Ball3D",
        "SpaceshipCorridor",
        "SpaceshipArena",
    ] {
        assert!(out.contains(name), "{name} missing from\n{out}");
    }
}

#[test]
fn rollout_is_seeded_and_scores_task_files() {
    let args = [
        "rollout",
        "--env",
        "BallRun",
        "--episodes",
        "2",
        "--seed",
        "3",
        "--task",
        "tasks/ballrun-slow-narrow.toml",
    ];
    let (ok, first, err) = fbsafe(&args);
    assert!(ok, "{err}");
    assert!(first.contains("task-cost"), "{first}");
    let (_, second, _) = fbsafe(&args);
    assert_eq!(first, second, "same seed, same output");
}

#[test]
fn bad_input_is_a_clear_error() {
    let (ok, _, err) = fbsafe(&["rollout", "--env", "NoSuchEnv"]);
    assert!(!ok);
    assert!(err.contains("unknown environment") && err.contains("BallRun"), "{err}");
    let (ok, _, err) = fbsafe(&["rollout", "--env", "BallRun", "--task", "missing.toml"]);
    assert!(!ok);
    assert!(err.contains("missing.toml"), "{err}");
}
