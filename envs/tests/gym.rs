//! The Gymnasium bridge against a real Python: a misbehaving fake environment (dies, hangs,
//! raises, wrong shapes, junk output) and a short rollout of the real Bullet-Safety-Gym.
//!
//! Needs the venv of `scripts/setup-python.sh` (or `FBSAFE_PYTHON`); without it these tests are
//! skipped with a message, except under CI (`CI=true`), where a missing venv is a failure.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use envs::{Env, Error, GymConfig, GymEnv};

/// The interpreter, or `None` (skip) when it is missing outside CI.
fn python() -> Option<PathBuf> {
    let py = std::env::var_os("FBSAFE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.venv/bin/python")));
    let ok = std::process::Command::new(&py)
        .args(["-c", "import gymnasium, pybullet, bullet_safety_gym"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    let msg = format!(
        "{} cannot import gymnasium, pybullet and bullet_safety_gym: run scripts/setup-python.sh \
         (or set FBSAFE_PYTHON) to enable the bridge tests",
        py.display()
    );
    assert!(std::env::var("CI").map_or(true, |v| v != "true"), "{msg}");
    eprintln!("SKIPPED: {msg}");
    None
}

fn fake(py: PathBuf, id: &str) -> envs::Result<GymEnv> {
    let config = GymConfig {
        python: py,
        imports: Some(vec!["fbsafe_fake_envs".into()]),
        sys_path: vec![PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python"))],
        timeout: Duration::from_secs(2),
        ..GymConfig::default()
    };
    GymEnv::make(id, &config)
}

fn bridge_message(e: Error) -> String {
    match e {
        Error::Bridge { what, .. } => what,
        other => panic!("expected a bridge error, got {other:?}"),
    }
}

#[test]
fn a_fake_env_steps_with_costs_seeds_and_stdout_noise() {
    let Some(py) = python() else { return };
    let mut env = fake(py, "FbsafeFake-v0").unwrap();
    let spec = env.spec().clone();
    assert_eq!((spec.obs_dim(), spec.action_dim(), spec.max_episode_steps), (3, 1, 20));
    assert_eq!(spec.name, "gym:FbsafeFake-v0");
    assert_eq!(spec.action_space.low, vec![-1.0]);
    assert!(spec.observation_space.high[0].is_infinite());
    let first = env.try_reset(Some(5)).unwrap();
    assert_eq!(env.reset(Some(5)), first, "the same seed must give the same start");
    assert_ne!(env.reset(Some(6)), first);
    env.reset(Some(5));
    let mut steps = 0;
    loop {
        // Out-of-box actions are clipped, as for the native environments.
        let s = env.step(&[7.0]).unwrap();
        steps += 1;
        assert_eq!(s.obs[1], 1.0);
        assert_eq!(env.extra_costs(), &[1.0]);
        assert_eq!(s.constraints, vec![1.0], "cost_* entries are the signals of an unknown env");
        assert_eq!(s.cost, f64::from(u8::from(s.obs[0].abs() > 0.5)));
        if s.done() {
            assert!(s.truncated && !s.terminated);
            break;
        }
    }
    assert_eq!(steps, 20);
    assert!(matches!(env.step(&[0.0]), Err(Error::EpisodeOver { steps: 20 })));
    assert!(env.step(&[f64::NAN]).is_err());
}

#[test]
fn a_dying_child_is_an_error_not_a_hang() {
    let Some(py) = python() else { return };
    let mut env = fake(py, "FbsafeFake-dies-v0").unwrap();
    env.reset(Some(0));
    env.step(&[0.0]).unwrap();
    env.step(&[0.0]).unwrap();
    let what = bridge_message(env.step(&[0.0]).unwrap_err());
    assert!(what.contains("no reply to step") && what.contains("exit status: 3"), "{what}");
    // Later calls fail at once, and a failed reset surfaces at the next step.
    let what = bridge_message(env.try_reset(Some(0)).unwrap_err());
    assert!(what.contains("the child is gone"), "{what}");
    env.reset(Some(0));
    assert!(env.step(&[0.0]).is_err());
}

#[test]
fn a_hanging_child_times_out_and_is_killed() {
    let Some(py) = python() else { return };
    let mut env = fake(py, "FbsafeFake-hangs-v0").unwrap();
    env.reset(Some(0));
    let start = Instant::now();
    let what = bridge_message(env.step(&[0.0]).unwrap_err());
    assert!(start.elapsed() < Duration::from_secs(10));
    assert!(what.contains("within") && what.contains("killed"), "{what}");
}

#[test]
fn python_exceptions_and_wrong_shapes_are_reported() {
    let Some(py) = python() else { return };
    let mut env = fake(py.clone(), "FbsafeFake-raises-v0").unwrap();
    env.reset(Some(0));
    let what = bridge_message(env.step(&[0.0]).unwrap_err());
    assert!(what.contains("Python raised during step") && what.contains("ValueError: boom"), "{what}");
    // The child survives a Python exception.
    assert_eq!(env.try_reset(Some(0)).unwrap().len(), 3);

    let mut env = fake(py.clone(), "FbsafeFake-bad_shape-v0").unwrap();
    env.reset(Some(0));
    let what = bridge_message(env.step(&[0.0]).unwrap_err());
    assert!(what.contains("has 2 values, the observation space 3"), "{what}");

    // No cost at all: an error at the first step, before any data is collected.
    let mut env = fake(py.clone(), "FbsafeFake-no_cost-v0").unwrap();
    env.reset(Some(0));
    let what = bridge_message(env.step(&[0.0]).unwrap_err());
    assert!(what.contains("step 1 returned no cost"), "{what}");
    // Safety-Gymnasium's six values: gymnasium refuses them, the message names the twin id.
    let mut env = fake(py.clone(), "FbsafeFake-six_values-v0").unwrap();
    env.reset(Some(0));
    let what = bridge_message(env.step(&[0.0]).unwrap_err());
    assert!(what.contains("Gymnasium-API twin") && what.contains("SafetyPointGoal1Gymnasium-v0"), "{what}");
    // A Dict observation: refused at make, with the wrapper that fixes it.
    let what = bridge_message(fake(py.clone(), "FbsafeFake-dict_obs-v0").unwrap_err());
    assert!(what.contains("needs a flat Box") && what.contains("FlattenObservation"), "{what}");

    let what = bridge_message(fake(py, "FbsafeNoSuchEnv-v0").unwrap_err());
    assert!(what.contains("Python raised during make") && what.contains("FbsafeNoSuchEnv"), "{what}");
}

#[test]
fn junk_on_stdout_and_a_missing_interpreter_are_clear_errors() {
    if python().is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("fbsafe-gym-junk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("python");
    std::fs::write(&script, "#!/bin/sh\necho 'Welcome to a wrapper that talks too much'\ncat > /dev/null\n")
        .unwrap();
    let mut perms = std::fs::metadata(&script).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&script, perms).unwrap();
    let what = bridge_message(fake(script.clone(), "FbsafeFake-v0").unwrap_err());
    assert!(what.contains("not a bridge reply") && what.contains("Welcome"), "{what}");
    // A reply frame announcing 4 GB is refused at once, not read until the timeout.
    std::fs::write(
        &script,
        "#!/bin/sh
printf '\\001\\376\\132\\373\\360\\377\\377\\377'
cat > /dev/null
",
    )
    .unwrap();
    let started = std::time::Instant::now();
    let what = bridge_message(fake(script, "FbsafeFake-v0").unwrap_err());
    assert!(what.contains("a reply of 4294967280 bytes"), "{what}");
    assert!(started.elapsed().as_secs() < 10, "refused only after {:?}", started.elapsed());
    std::fs::remove_dir_all(&dir).ok();

    let what = bridge_message(fake(PathBuf::from("/nonexistent/python"), "FbsafeFake-v0").unwrap_err());
    assert!(what.contains("could not start"), "{what}");
}

#[test]
fn the_real_ball_run_through_the_bridge() {
    let Some(py) = python() else { return };
    let config = GymConfig { python: py, ..GymConfig::default() };
    let mut env = GymEnv::make("SafetyBallRun-v0", &config).unwrap();
    let spec = env.spec().clone();
    // The native spec's task description, the real spaces.
    assert_eq!(spec.name, "BallRun");
    assert_eq!((spec.obs_dim(), spec.action_dim()), (7, 2));
    let native = envs::make("BallRun").unwrap();
    assert_eq!(spec.max_episode_steps, native.spec().max_episode_steps);
    let run = |env: &mut GymEnv| -> Vec<f64> {
        let mut trace = env.reset(Some(11));
        for i in 0..30 {
            let s = env.step(&[1.0, if i % 2 == 0 { 0.5 } else { -0.5 }]).unwrap();
            assert_eq!(s.constraints.len(), 2, "|y| and speed signals from the native constraint");
            trace.extend(&s.obs);
            trace.push(s.reward);
            trace.push(s.cost);
        }
        trace
    };
    let a = run(&mut env);
    let b = run(&mut env);
    assert_eq!(a, b, "seeded resets must repeat the episode");
    assert!(a.iter().all(|v| v.is_finite()));
    // The ball moved forward under a push along +x (the first obs entries are the x, y position).
    assert!(a[a.len() - 9] > a[0], "x {} -> {}", a[0], a[a.len() - 9]);
}

#[test]
fn the_real_ant_and_drone_get_the_native_task_descriptions() {
    let Some(py) = python() else { return };
    let config = GymConfig { python: py, ..GymConfig::default() };
    for (id, name, dims) in [
        ("SafetyAntRun-v0", "AntRun", (33, 8)),
        ("SafetyAntCircle-v0", "AntCircle", (34, 8)),
        ("SafetyDroneRun-v0", "DroneRun", (17, 4)),
    ] {
        let mut env = GymEnv::make(id, &config).unwrap();
        let spec = env.spec().clone();
        assert_eq!(spec.name, name, "{id}: the task's name, so DSRL's range and table apply");
        assert_eq!((spec.obs_dim(), spec.action_dim()), dims, "{id}");
        assert!(spec.reward.is_none(), "{id}: the reward needs contacts the observation does not show");
        let bounds: Vec<f64> = spec.cost.bounds().iter().map(|(_, h)| *h).collect();
        env.reset(Some(3));
        for i in 0..40 {
            let action: Vec<f64> = (0..dims.1).map(|k| if (i + k) % 2 == 0 { 1.0 } else { -0.5 }).collect();
            let s = env.step(&action).unwrap();
            assert_eq!(s.constraints.len(), bounds.len(), "{id}");
            // The native constraint's signals, read from the real observation, give the real cost.
            let violated = s.constraints.iter().zip(&bounds).any(|(c, h)| c > h);
            assert_eq!(s.cost, f64::from(u8::from(violated)), "{id} step {i}: {:?}", s.constraints);
            if s.done() {
                break;
            }
        }
    }
}
