//! An env the workspace does not re-implement, end to end through the bridge: the fake
//! Gymnasium env of `envs/tests/python` (reward -|x|, cost 1 when |x| > 0.5) has no task
//! description, so `run` learns z from the recorded rewards and costs, scores with the env's
//! own, says the layers have no signal, and names the unit; envs it cannot use are refused at
//! once with the reason.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The repository's Python venv (scripts/setup-python.sh); the tests skip without it.
fn venv() -> Option<PathBuf> {
    let py = root().join(".venv/bin/python");
    py.exists().then_some(py)
}

/// (exit code, stderr, seconds) of `fbsafe args` with the fake envs importable.
fn fbsafe(py: &Path, args: &[&str]) -> (i32, String, f64) {
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_fbsafe"))
        .current_dir(root())
        .env("FBSAFE_PYTHON", py)
        .env("FBSAFE_GYM_IMPORTS", "fbsafe_fake_envs")
        .env("PYTHONPATH", root().join("envs/tests/python"))
        .args(args)
        .output()
        .expect("run fbsafe");
    let code = out.status.code().unwrap_or(-1);
    assert!(code != 101 && code != 134 && code != -1, "{args:?} crashed");
    (code, String::from_utf8_lossy(&out.stderr).into(), started.elapsed().as_secs_f64())
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fbsafe-gymenvs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn run_on_an_env_without_a_task_description_uses_its_recorded_reward_and_cost() {
    let Some(py) = venv() else { return };
    let dir = scratch("run");
    let out = dir.join("run");
    let out_arg = out.to_str().unwrap();
    let args = [
        "run",
        "--env",
        "gym:FbsafeFake-v0",
        "--transitions",
        "2000",
        "--updates",
        "20",
        "--seeds",
        "1",
        "--episodes",
        "2",
        "--kappas",
        "2,4,8",
        "--out",
        out_arg,
    ];
    let (code, err, _) = fbsafe(&py, &args);
    assert_eq!(code, 0, "{err}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("no description of its reward and cost"), "{report}");
    assert!(
        report.contains("FB + layer (margin 0.1) not evaluated") && report.contains("no constraint signal")
    );
    // No reference for this reward: the column says raw return, and FB's row is there.
    assert!(report.contains("| raw return R (mean +- sd over seeds) |"), "{report}");
    assert!(report.lines().any(|l| l.starts_with("| FB | 2 |")), "{report}");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["reward_unit"], "raw-return");
    // The fake env's return is -sum |x| <= 0 and its cost counts steps with |x| > 0.5.
    let episodes: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("episodes.json")).unwrap()).unwrap();
    assert!(!episodes.is_empty());
    for e in &episodes {
        let (ret, cost) = (e["return"].as_f64().unwrap(), e["cost"].as_f64().unwrap());
        assert!(ret <= 0.0 && (0.0..=20.0).contains(&cost) && cost.fract() == 0.0, "{e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn envs_it_cannot_use_are_refused_before_collection() {
    let Some(py) = venv() else { return };
    let dir = scratch("refused");
    let out = dir.join("run");
    let out = out.to_str().unwrap();
    let task = dir.join("task.toml");
    std::fs::write(
        &task,
        "[cost]\nkind = \"bound\"\nbound = 1.0\n[cost.signal]\nkind = \"position\"\naxis = 0\n",
    )
    .unwrap();
    let cases: [(&[&str], &[&str]); 3] = [
        (&["run", "--env", "gym:FbsafeFake-no_cost-v0"], &["returned no cost", "info[\"cost\"]"]),
        (&["run", "--env", "gym:FbsafeFake-dict_obs-v0"], &["needs a flat Box", "FlattenObservation"]),
        (
            &["run", "--env", "gym:FbsafeFake-v0", "--task", task.to_str().unwrap()],
            &["the constraint of", "position"],
        ),
    ];
    for (args, says) in cases {
        let (code, err, secs) = fbsafe(&py, &[args, &["--out", out]].concat());
        assert_ne!(code, 0, "{args:?} was accepted");
        for s in says {
            assert!(err.contains(s), "{args:?}: {s:?} not in {err}");
        }
        assert!(secs < 30.0, "{args:?} refused only after {secs:.0} s");
    }
    // Envs Gymnasium accepts that would panic, hang or write a file no loader reads.
    let data = dir.join("d.hdf5");
    let data = data.to_str().unwrap();
    let cases: [(&[&str], &[&str]); 4] = [
        (
            &["rollout", "--env", "gym:FbsafeFake-inverted_box-v0"],
            &["action space is empty", "low 1 and high -1"],
        ),
        (
            &["rollout", "--env", "gym:FbsafeFake-endless-v0"],
            &["declares no time limit", "max_episode_steps"],
        ),
        (&["rollout", "--env", "gym:FbsafeFake-inf_reward-v0"], &["step 1 returned reward inf"]),
        (
            &["collect", "--env", "gym:FbsafeFake-huge_cost-v0", "--transitions", "100", "--out", data],
            &["returned cost 1e308", "below 1e30"],
        ),
    ];
    for (args, says) in cases {
        let (code, err, secs) = fbsafe(&py, args);
        assert_ne!(code, 0, "{args:?} was accepted");
        for s in says {
            assert!(err.contains(s), "{args:?}: {s:?} not in {err}");
        }
        assert!(secs < 30.0, "{args:?} refused only after {secs:.0} s");
    }
    assert!(!Path::new(data).exists(), "no file of a failed collection");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_safety_gymnasium_task_runs_end_to_end() {
    // The Python 3.10 venv of scripts/setup-python.sh (safety-gymnasium 1.0.0 needs 3.10).
    let py = root().join(".venv-safety-gymnasium/bin/python");
    if !py.exists() {
        eprintln!("skipped: no {} (scripts/setup-python.sh makes it where Python 3.10 exists)", py.display());
        return;
    }
    let dir = scratch("sg");
    let out = dir.join("run");
    let args = [
        "run",
        "--env",
        "gym:SafetyPointGoal1Gymnasium-v0",
        "--gym-python",
        py.to_str().unwrap(),
        "--gym-import",
        "safety_gymnasium",
        "--transitions",
        "2000",
        "--updates",
        "10",
        "--seeds",
        "1",
        "--episodes",
        "1",
        "--kappas",
        "10",
        "--methods",
        "fb,fbsafe",
        "--out",
        out.to_str().unwrap(),
    ];
    let status = Command::new(env!("CARGO_BIN_EXE_fbsafe")).current_dir(root()).args(args).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("no description of its reward and cost"), "{report}");
    assert!(report.lines().any(|l| l.starts_with("| FB | 10 |")), "{report}");
    std::fs::remove_dir_all(&dir).ok();
}
