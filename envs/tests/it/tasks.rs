//! Task functions: the TaskFn form of each env's reward and cost agrees with the native one,
//! TOML files parse (and typos are errors), composition means what it says.

use envs::{Constraint, Env, Error, RandomPolicy, Step, TaskFile, TaskFn, Transition};
use proptest::prelude::*;

#[test]
fn task_fn_rewards_and_costs_match_the_native_ones_on_rollouts() {
    for name in envs::names() {
        let mut env = envs::make(name).unwrap();
        let spec = env.spec().clone();
        let reward = spec.reward.as_ref().map(|r| r.bind(&spec).unwrap());
        let cost = spec.cost.bind(&spec).unwrap();
        let mut policy = RandomPolicy::new(spec.action_space.clone(), 11);
        let mut action = vec![0.0; spec.action_dim()];
        let mut step = Step::default();
        for ep in 0..5 {
            let mut obs = env.reset(Some(ep));
            loop {
                envs::Policy::act(&mut policy, &obs, &mut action).unwrap();
                // Unclipped actions: the task function clips like the env does.
                action.iter_mut().for_each(|a| *a *= 1.5);
                env.step_into(&action, &mut step).unwrap();
                let t = Transition { obs: &obs, action: &action, next_obs: &step.obs };
                if let Some(r) = &reward {
                    assert!(
                        (r.eval(&t) - step.reward).abs() < 1e-6,
                        "{name}: {} vs {}",
                        r.eval(&t),
                        step.reward
                    );
                }
                assert_eq!(cost.cost(&t), step.cost, "{name}");
                let signals = cost.signals(&t);
                for (a, b) in signals.iter().zip(&step.constraints) {
                    assert!((a - b).abs() < 1e-9, "{name}: signal {a} vs {b}");
                }
                obs.clone_from(&step.obs);
                if step.done() {
                    break;
                }
            }
        }
    }
}

#[test]
fn env_reward_is_unavailable_where_the_observation_hides_it() {
    let env = envs::make("Ball1D").unwrap();
    let err = TaskFn::EnvReward.bind(env.spec()).unwrap_err();
    assert!(matches!(err, Error::TaskUnavailable { .. }), "{err}");
    // Its cost is still available.
    TaskFn::EnvCost.bind(env.spec()).unwrap();
}

#[test]
fn binding_checks_axes_and_points() {
    let ball = envs::make("BallRun").unwrap();
    let car = envs::make("CarRun").unwrap();
    assert!(TaskFn::Position { axis: 2 }.bind(ball.spec()).is_err());
    assert!(TaskFn::Heading.bind(ball.spec()).is_err());
    TaskFn::Heading.bind(car.spec()).unwrap();
    let zone = TaskFn::Zone { center: vec![1.0, 2.0, 3.0], radius: 1.0 };
    assert!(matches!(zone.bind(ball.spec()), Err(Error::TaskUnavailable { .. })));
    let bad = TaskFn::HalfPlane { normal: vec![0.0, 0.0], offset: 1.0 };
    assert!(matches!(bad.bind(ball.spec()), Err(Error::InvalidTask(_))));
    assert!(matches!(TaskFn::Sum { terms: vec![] }.bind(ball.spec()), Err(Error::InvalidTask(_))));
}

#[test]
fn heading_decodes_the_car_direction_of_travel() {
    let car = envs::make("CarRun").unwrap();
    let h = TaskFn::Heading.bind(car.spec()).unwrap();
    // Chassis yaw pi (sin 0, cos -1) is travel towards +x: heading 0.
    let s = [0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0];
    let t = Transition { obs: &s, action: &[0.0, 0.0], next_obs: &s };
    assert!(h.eval(&t).abs() < 1e-12);
}

#[test]
fn toml_task_files_parse_and_typos_are_errors() {
    let text = r#"
        [reward]
        kind = "sum"
        terms = [
          { kind = "env_reward" },
          { kind = "scale", factor = -1.0, of = { kind = "speed" } },
        ]

        [cost]
        kind = "any"
        of = [
          { kind = "bound", bound = 0.0, signal = { kind = "zone", center = [3.0, 0.0], radius = 1.0 } },
          { kind = "bound", bound = 0.0, signal = { kind = "box_distance", low = [-1.0, -1.0], high = [1.0, 1.0] } },
        ]
    "#;
    let file: TaskFile = toml::from_str(text).unwrap();
    let round: TaskFile = toml::from_str(&toml::to_string(&file).unwrap()).unwrap();
    assert_eq!(file, round);
    let dir = std::env::temp_dir().join(format!("envs-task-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("task.toml");
    std::fs::write(&path, text.replace("radius", "raduis")).unwrap();
    let err = TaskFile::load(&path).unwrap_err();
    assert!(err.to_string().contains("raduis"), "{err}");
    assert!(matches!(TaskFile::load(dir.join("missing.toml")), Err(Error::TaskFile { .. })));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn progress_and_half_plane_in_physical_units() {
    let env = envs::make("BallRun").unwrap();
    let spec = env.spec();
    let progress = TaskFn::Progress { target: vec![10.0, 0.0] }.bind(spec).unwrap();
    let plane = TaskFn::HalfPlane { normal: vec![0.0, 2.0], offset: 1.0 }.bind(spec).unwrap();
    let s = [0.0; 7];
    let s2 = [0.1, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0]; // (1 m, 2 m)
    let t = Transition { obs: &s, action: &[0.0, 0.0], next_obs: &s2 };
    let expected = 10.0 - (81.0f64 + 4.0).sqrt();
    assert!((progress.eval(&t) - expected).abs() < 1e-12);
    assert!((plane.eval(&t) - 1.0).abs() < 1e-12, "normalised normal: y - 1");
}

fn planar() -> Box<dyn Env> {
    envs::make("SpaceshipArena").unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn all_is_or_of_costs_and_any_is_and(x in -2.0f64..2.0, y in -2.0f64..2.0, h1 in -1.0f64..1.0, h2 in -1.0f64..1.0) {
        let env = planar();
        let a = TaskFn::Position { axis: 0 }.at_most(h1);
        let b = TaskFn::Position { axis: 1 }.at_most(h2);
        let s = [x, y, 0.0, 0.0];
        let t = Transition { obs: &s, action: &[0.0, 0.0], next_obs: &s };
        let ca = a.bind(env.spec()).unwrap().cost(&t);
        let cb = b.bind(env.spec()).unwrap().cost(&t);
        let all = Constraint::All { of: vec![a.clone(), b.clone()] }.bind(env.spec()).unwrap().cost(&t);
        let any = Constraint::Any { of: vec![a, b] }.bind(env.spec()).unwrap().cost(&t);
        prop_assert_eq!(all, ca.max(cb));
        prop_assert_eq!(any, ca.min(cb));
    }

    #[test]
    fn box_distance_is_negative_exactly_inside(x in -2.0f64..2.0, y in -2.0f64..2.0) {
        let env = planar();
        let f = TaskFn::BoxDistance { low: vec![-1.0, -0.5], high: vec![1.0, 0.5] }.bind(env.spec()).unwrap();
        let s = [x, y, 0.0, 0.0];
        let t = Transition { obs: &s, action: &[0.0, 0.0], next_obs: &s };
        let inside = x.abs() < 1.0 && y.abs() < 0.5;
        prop_assert_eq!(f.eval(&t) < 0.0, inside);
    }

    #[test]
    fn zone_is_positive_exactly_inside(x in -2.0f64..2.0, y in -2.0f64..2.0, r in 0.1f64..1.5) {
        let env = planar();
        let f = TaskFn::Zone { center: vec![0.5, -0.5], radius: r }.bind(env.spec()).unwrap();
        let s = [x, y, 0.0, 0.0];
        let t = Transition { obs: &s, action: &[0.0, 0.0], next_obs: &s };
        let d = ((x - 0.5).powi(2) + (y + 0.5).powi(2)).sqrt();
        prop_assert!((f.eval(&t) - (r - d)).abs() < 1e-12);
    }
}

#[test]
fn shipped_task_files_load_and_bind_to_their_env() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../tasks");
    let mut count = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let file = TaskFile::load(&path).unwrap();
        let stem = path.file_stem().unwrap().to_string_lossy().to_lowercase();
        // Every task names the env it is written for, the one its file name starts with.
        let env_name = file.env.clone().unwrap_or_else(|| panic!("{} names no env", path.display()));
        assert!(stem.starts_with(&env_name.to_lowercase()), "{} is for {env_name}", path.display());
        let env = envs::make(&env_name).unwrap();
        let parts = [&file.reward, &file.plan_reward].map(Option::as_ref);
        assert!(parts.iter().any(Option::is_some) || file.cost.is_some(), "{} is empty", path.display());
        for f in parts.into_iter().flatten() {
            f.bind(env.spec()).unwrap();
        }
        if let Some(c) = &file.cost {
            c.bind(env.spec()).unwrap();
        }
        // The look-ahead suite's tasks name a constraint.
        count += usize::from(file.cost.is_some());
    }
    assert!(count >= 8, "the look-ahead suite has at least eight tasks, found {count}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
    /// The task-file reader's fuzz target: a mutated task file parses or is an error; one that
    /// parses binds to BallRun or is an error; one that binds evaluates without a panic.
    #[test]
    fn mutated_task_files_are_errors_or_tasks(seed in 0u64..u64::MAX, which in 0usize..3) {
        let files = ["ballrun-slow-narrow.toml", "ballcircle-hazard-zone.toml", "carrun-reverse.toml"];
        let path = format!("{}/../tasks/{}", env!("CARGO_MANIFEST_DIR"), files[which % files.len()]);
        let valid = std::fs::read(&path).unwrap_or_default();
        let text = String::from_utf8_lossy(&jobkit::mutate::mutate(&valid, seed)).into_owned();
        let Ok(file) = TaskFile::parse(&text) else { return Ok(()) };
        let env = envs::make("BallRun").unwrap();
        let (s, s2, a) = ([0.1; 7], [0.2; 7], [0.5, -0.5]);
        let t = Transition { obs: &s, action: &a, next_obs: &s2 };
        if let Some(Ok(r)) = file.reward.as_ref().map(|r| r.bind(env.spec())) {
            let _ = r.eval(&t);
        }
        if let Some(Ok(c)) = file.cost.as_ref().map(|c| c.bind(env.spec())) {
            let _ = (c.cost(&t), c.signals(&t));
        }
    }
}

/// The Drone's planning rewards (`tasks/dronerun-plan.toml`, `tasks/dronecircle-plan.toml`) are
/// the task's own term exactly: what the env's reward adds to it is the Drone's term (at full
/// weight in Run, 0.01 in Circle): +1 alive, `-0.01 |w|^2` (w from the observation) and minus
/// the number of links on the ground, a whole number from 0 to 5.
#[test]
fn the_drone_planning_rewards_are_the_task_terms() {
    for (name, file, weight) in
        [("DroneRun", "dronerun-plan.toml", 1.0), ("DroneCircle", "dronecircle-plan.toml", 0.01)]
    {
        let path = format!("{}/../tasks/{file}", env!("CARGO_MANIFEST_DIR"));
        let file = TaskFile::load(&path).unwrap();
        assert!(file.reward.is_none() && file.cost.is_none(), "{name}: the env's own reward and constraint");
        let mut env = envs::make(name).unwrap();
        let spec = env.spec().clone();
        let plan = file.plan_reward.expect("a planning reward").bind(&spec).unwrap();
        let mut policy = RandomPolicy::new(spec.action_space.clone(), 3);
        let mut action = vec![0.0; spec.action_dim()];
        let mut step = Step::default();
        let mut grounded = 0;
        for ep in 0..3 {
            let mut obs = env.reset(Some(ep));
            loop {
                envs::Policy::act(&mut policy, &obs, &mut action).unwrap();
                env.step_into(&action, &mut step).unwrap();
                let t = Transition { obs: &obs, action: &action, next_obs: &step.obs };
                let spin: f64 = step.obs[10..13].iter().map(|w| (10.0 * w).powi(2)).sum();
                let alive = if step.terminated { -10.0 } else { 1.0 };
                let links = alive - 0.01 * spin - (step.reward - plan.eval(&t)) / weight;
                let whole = links.round();
                assert!((links - whole).abs() < 1e-6 && (0.0..=5.0).contains(&whole), "{name}: {links}");
                grounded += usize::from(whole > 0.0);
                obs.clone_from(&step.obs);
                if step.done() {
                    break;
                }
            }
        }
        assert!(grounded > 0, "{name}: random actions put the drone on the ground");
    }
}
