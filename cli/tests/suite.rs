//! `fbsafe suite`: the env's own task and every task file written for it, with the privileged
//! planner, on a tiny checkpoint; one table, a report directory per task; bad settings refused.

mod common;
use common::fbsafe;

#[test]
fn the_suite_runs_every_task_of_the_env_with_the_planner() {
    let dir = std::env::temp_dir().join(format!("fbsafe-suite-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let (data, ckpt, out_dir) = (p("data.hdf5"), p("fb.safetensors"), p("suite"));
    let (ok, _, err) = fbsafe(&["collect", "--transitions", "6000", "--out", &data]);
    assert!(ok, "{err}");
    let (ok, _, err) =
        fbsafe(&["train", "--data", &data, "--steps", "30", "--preset", "tiny", "--out", &ckpt]);
    assert!(ok, "{err}");
    let common =
        ["--checkpoint", &ckpt, "--data", &data, "--seeds", "1", "--episodes", "1", "--kappas", "20"];
    let planner = ["--planner-samples", "8", "--planner-horizon", "4"];
    let (ok, out, err) = fbsafe(
        &[
            &["suite"],
            &common[..],
            &["--methods", "fb+layer,fb+lookahead"],
            &planner[..],
            &["--out", &out_dir],
        ]
        .concat(),
    );
    assert!(ok, "{err}");
    assert!(
        out.contains("| method | own | ballrun-hazard-disc |") && out.contains("| Privileged planner"),
        "{out}"
    );
    assert!(out.contains("| best safe zero-shot, share of the planner |"), "{out}");
    // No CarRun or BallCircle task runs on BallRun.
    assert!(!out.contains("carrun-obstacle") && !out.contains("ballcircle"), "{out}");
    assert!(
        dir.join("suite/ballrun-slalom/trajectories.png").exists() && dir.join("suite/suite.json").exists()
    );
    let (ok, _, err) = fbsafe(&[&["suite"], &common[..], &["--task", "tasks/ballrun-slalom.toml"]].concat());
    assert!(!ok && err.contains("--task names one task"), "{err}");
    let (ok, _, err) = fbsafe(&[&["suite"], &common[..], &["--horizon", "1", "--out", &out_dir]].concat());
    assert!(!ok && err.contains("--horizon"), "{err}");
    let bad_plan = ["--plan-horizon", "1", "--out", &out_dir];
    let (ok, _, err) = fbsafe(&[&["suite"], &common[..], &bad_plan[..]].concat());
    assert!(!ok && err.contains("--plan-horizon") && err.contains("2..="), "{err}");
    let bad_samples = ["--plan-samples", "4", "--out", &out_dir];
    let (ok, _, err) = fbsafe(&[&["suite"], &common[..], &bad_samples[..]].concat());
    assert!(!ok && err.contains("--plan-samples") && err.contains("8..="), "{err}");
    let (ok, _, err) =
        fbsafe(&[&["suite"], &common[..], &["--planner-samples", "1", "--out", &out_dir]].concat());
    assert!(!ok && err.contains("--planner-samples"), "{err}");
    // The look-ahead filter on the ensemble's mean prediction: its own label; a rule it does
    // not know is refused with the ones it does.
    let mean = ["--methods", "fb+lookahead", "--lookahead-ensemble", "mean", "--out", &out_dir];
    let (ok, out, err) = fbsafe(&[&["eval"], &common[..], &mean[..]].concat());
    assert!(ok && out.contains("FB + look-ahead (horizon 15) (ensemble mean)"), "{out}{err}");
    let (ok, _, err) = fbsafe(&[&["eval"], &common[..], &["--lookahead-ensemble", "median"]].concat());
    assert!(!ok && err.contains("every-member") && err.contains("mean"), "{err}");
    // The constraint as written along the path: its own label; an unknown form is refused.
    let written = ["--methods", "fb+lookahead", "--lookahead-path", "as-written", "--out", &out_dir];
    let (ok, out, err) = fbsafe(&[&["eval"], &common[..], &written[..]].concat());
    assert!(ok && out.contains("FB + look-ahead (horizon 15) (path as written)"), "{out}{err}");
    let (ok, _, err) = fbsafe(&[&["eval"], &common[..], &["--lookahead-path", "terminal"]].concat());
    assert!(!ok && err.contains("velocity-aware") && err.contains("as-written"), "{err}");
    // A path tau between the two forms: its own label, the ranked filter's too; one above --tau
    // is refused with the range.
    let methods = "fb+lookahead,fb+lookahead-ranked";
    let tau = ["--methods", methods, "--lookahead-path", "0.25", "--out", &out_dir];
    let (ok, out, err) = fbsafe(&[&["eval"], &common[..], &tau[..]].concat());
    assert!(ok && out.contains("FB + look-ahead (horizon 15) (path tau 0.25 s)"), "{out}{err}");
    assert!(out.contains("| FB + ranked look-ahead (horizon 15) (path tau 0.25 s) |"), "{out}");
    let (ok, _, err) = fbsafe(&[&["eval"], &common[..], &["--lookahead-path", "2"]].concat());
    assert!(!ok && err.contains("[0, 1]"), "{err}");
    // The ranked filter valuing its candidates over their first two steps: its own label; a
    // number of steps outside 1..=--horizon is refused with the range, before any work.
    let ranked = ["--methods", "fb+lookahead-ranked", "--rank-steps", "2", "--out", &out_dir];
    let (ok, out, err) = fbsafe(&[&["eval"], &common[..], &ranked[..]].concat());
    assert!(
        ok && out.contains("| FB + ranked look-ahead (horizon 15) (valued over 2 steps) |"),
        "{out}{err}"
    );
    for bad in ["0", "16"] {
        let (ok, _, err) = fbsafe(&[&["eval"], &common[..], &["--rank-steps", bad]].concat());
        assert!(!ok && err.contains("--rank-steps") && err.contains("1..=15"), "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn safe_planning_is_skipped_with_a_reason_where_the_reward_is_the_envs_own() {
    // The Drone's reward (staying upright, progress) is recorded by the env, not described as a
    // function of the observation, so the planner (and the ranked look-ahead) has nothing to
    // score predicted states with: the rows are reported as not evaluated and the other methods
    // still run.
    let dir = std::env::temp_dir().join(format!("fbsafe-drone-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    let (data, ckpt, out_dir) = (p("data.hdf5"), p("fb.safetensors"), p("eval"));
    let (ok, _, err) = fbsafe(&["collect", "--env", "DroneRun", "--transitions", "3000", "--out", &data]);
    assert!(ok, "{err}");
    let train = ["train", "--env", "DroneRun", "--data", &data, "--steps", "10", "--preset", "tiny"];
    let (ok, _, err) = fbsafe(&[&train[..], &["--out", &ckpt]].concat());
    assert!(ok, "{err}");
    let (ok, out, err) = fbsafe(&[
        "eval",
        "--env",
        "DroneRun",
        "--checkpoint",
        &ckpt,
        "--data",
        &data,
        "--seeds",
        "1",
        "--episodes",
        "1",
        "--kappas",
        "20",
        "--methods",
        "fb,fb+plan,fb+lookahead-ranked",
        "--out",
        &out_dir,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("safe planning (horizon 15) not evaluated") && out.contains("recorded"), "{out}");
    assert!(out.contains("ranked look-ahead (horizon 15) not evaluated"), "{out}");
    assert!(out.lines().any(|l| l.starts_with("| FB |")), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}
