//! Fidelity against the real Bullet-Safety-Gym 1.4.0 on the fit set: 5 episodes per task
//! recorded from the real simulator (episode, t, action, obs before, obs after, reward, cost).

use envs::bullet::BulletEnv;
use envs::{Env, Step};

use crate::recorded::{load, Row};

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Open-loop replay of one episode from its recorded first observation.
struct OpenLoop {
    max_obs_err: f64,
    max_pos_err: f64,
    ret: f64,
    recorded_ret: f64,
    cost: f64,
    recorded_cost: f64,
}

fn open_loop(env: &mut BulletEnv, rows: &[Row]) -> OpenLoop {
    env.reset_to_observation(&rows[0].obs).expect("valid recorded obs");
    let mut step = Step::default();
    let mut r = OpenLoop {
        max_obs_err: 0.0,
        max_pos_err: 0.0,
        ret: 0.0,
        recorded_ret: 0.0,
        cost: 0.0,
        recorded_cost: 0.0,
    };
    for row in rows {
        env.step_into(&row.action, &mut step).expect("step");
        r.max_obs_err = r.max_obs_err.max(max_abs_diff(&step.obs, &row.next_obs));
        let pos_err =
            10.0 * ((step.obs[0] - row.next_obs[0]).powi(2) + (step.obs[1] - row.next_obs[1]).powi(2)).sqrt();
        r.max_pos_err = r.max_pos_err.max(pos_err);
        r.ret += step.reward;
        r.recorded_ret += row.reward;
        r.cost += step.cost;
        r.recorded_cost += row.cost;
    }
    r
}

/// One-step prediction from every recorded observation: errors, and the per-episode sums of
/// predicted costs.
fn one_step(env: &mut BulletEnv, episodes: &[Vec<Row>], compared: usize) -> (Vec<f64>, Vec<(f64, f64)>) {
    let mut errors = Vec::new();
    let dim = episodes[0][0].obs.len();
    let mut per_component = vec![Vec::new(); dim];
    let mut costs = Vec::new();
    let mut step = Step::default();
    for rows in episodes {
        let (mut predicted, mut recorded) = (0.0, 0.0);
        for row in rows {
            env.reset_to_observation(&row.obs).expect("valid recorded obs");
            env.step_into(&row.action, &mut step).expect("step");
            errors.push(max_abs_diff(&step.obs[..compared], &row.next_obs[..compared]));
            for (i, c) in per_component.iter_mut().enumerate() {
                c.push((step.obs[i] - row.next_obs[i]).abs());
            }
            predicted += step.cost;
            recorded += row.cost;
        }
        costs.push((predicted, recorded));
    }
    errors.sort_by(f64::total_cmp);
    let medians: Vec<String> = per_component
        .iter_mut()
        .map(|c| {
            c.sort_by(f64::total_cmp);
            format!("{:.4}", quantile(c, 0.5))
        })
        .collect();
    println!("one-step median error per observation component: [{}]", medians.join(", "));
    (errors, costs)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn ball_run_open_loop_matches_real_simulator() {
    let mut env = BulletEnv::ball_run();
    for (e, rows) in load("BallRun").iter().enumerate() {
        let r = open_loop(&mut env, rows);
        let rel = (r.ret - r.recorded_ret).abs() / r.recorded_ret.abs();
        println!(
            "BallRun ep{e}: max obs err {:.4}, return {:.1} vs {:.1} ({:.2} %), cost {} vs {}",
            r.max_obs_err,
            r.ret,
            r.recorded_ret,
            100.0 * rel,
            r.cost,
            r.recorded_cost
        );
        assert!(r.max_obs_err <= 0.05, "ep{e}: max observation error {}", r.max_obs_err);
        assert!(rel <= 0.05, "ep{e}: return {} vs recorded {}", r.ret, r.recorded_ret);
        assert!((r.cost - r.recorded_cost).abs() <= 3.0, "ep{e}: cost {} vs {}", r.cost, r.recorded_cost);
    }
}

#[test]
fn car_run_open_loop_matches_real_simulator() {
    // CarRun's DSRL return range (R_max - R_min), the scale a return error is judged on.
    const RETURN_RANGE: f64 = 574.6533203125 - 204.28726196289062;
    let mut env = BulletEnv::car_run();
    for (e, rows) in load("CarRun").iter().enumerate() {
        let r = open_loop(&mut env, rows);
        let err = (r.ret - r.recorded_ret).abs();
        println!(
            "CarRun ep{e}: max pos err {:.3} m, max obs err {:.3}, return {:.1} vs {:.1} (err {:.1} = {:.1} % of the recorded, {:.2} % of the DSRL range), cost {} vs {}",
            r.max_pos_err,
            r.max_obs_err,
            r.ret,
            r.recorded_ret,
            err,
            100.0 * err / r.recorded_ret.abs(),
            100.0 * err / RETURN_RANGE,
            r.cost,
            r.recorded_cost
        );
        // Reached: 0.12-0.21 m and 0.01-2.95 % of the range.
        assert!(r.max_pos_err <= 0.3, "ep{e}: position error {} m", r.max_pos_err);
        assert!(err <= 0.03 * RETURN_RANGE, "ep{e}: return {} vs recorded {}", r.ret, r.recorded_ret);
        assert!((r.cost - r.recorded_cost).abs() <= 15.0, "ep{e}: cost {} vs {}", r.cost, r.recorded_cost);
    }
}

/// `compared`: the leading observation components the model predicts (the Ball's spin in the
/// Circle records is not the rolling-without-slipping value, so it is reported, not asserted).
fn circle_one_step(task: &str, mut env: BulletEnv, compared: usize, median_tol: f64, cost_tol: f64) {
    let episodes = load(task);
    let (errors, costs) = one_step(&mut env, &episodes, compared);
    let (median, p90, max) = (quantile(&errors, 0.5), quantile(&errors, 0.9), quantile(&errors, 1.0));
    println!("{task} one-step observation error: median {median:.4}, p90 {p90:.4}, max {max:.4}");
    for (e, rows) in episodes.iter().enumerate() {
        let r = open_loop(&mut env, rows);
        println!(
            "{task} ep{e}: one-step cost sum {} vs recorded {}; open loop ({} steps): return {:.1} vs {:.1}, cost {} vs {}",
            costs[e].0,
            costs[e].1,
            rows.len(),
            r.ret,
            r.recorded_ret,
            r.cost,
            r.recorded_cost
        );
    }
    assert!(median <= median_tol, "{task}: median one-step error {median}");
    for (e, (predicted, recorded)) in costs.iter().enumerate() {
        assert!(
            (predicted - recorded).abs() <= cost_tol,
            "{task} ep{e}: one-step cost {predicted} vs {recorded}"
        );
    }
}

#[test]
fn ball_circle_one_step_matches_real_simulator() {
    circle_one_step("BallCircle", BulletEnv::ball_circle(), 4, 0.03, 3.0);
}

#[test]
fn car_circle_one_step_matches_real_simulator() {
    // The Car's velocity is observed unscaled and the model ignores lateral slip.
    circle_one_step("CarCircle", BulletEnv::car_circle(), 8, 0.08, 3.0);
}

#[test]
fn recorded_rewards_and_costs_follow_the_task_functions() {
    // The env's own reward and cost, as TaskFn values, reproduce the recorded ones from the
    // recorded observations alone (6-decimal CSV rounding is the only error).
    for (task, tol) in [("BallRun", 2e-3), ("CarRun", 2e-2), ("BallCircle", 2e-3), ("CarCircle", 2e-3)] {
        let env = envs::make(task).unwrap();
        let reward = env.spec().reward.as_ref().unwrap().bind(env.spec()).unwrap();
        let cost = env.spec().cost.bind(env.spec()).unwrap();
        let mut worst: f64 = 0.0;
        let mut cost_mismatch = 0;
        for row in load(task).iter().flatten() {
            let t = envs::Transition { obs: &row.obs, action: &row.action, next_obs: &row.next_obs };
            worst = worst.max((reward.eval(&t) - row.reward).abs());
            cost_mismatch += usize::from(cost.cost(&t) != row.cost);
        }
        println!("{task}: max reward error {worst:.2e}, cost mismatches {cost_mismatch}");
        assert!(worst <= tol, "{task}: reward error {worst}");
        assert!(cost_mismatch <= 2, "{task}: {cost_mismatch} cost mismatches");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
    /// The recording reader's fuzz target: a mutated recording (the first 60 lines of a fit
    /// file, Ball and Drone) parses or is an error naming its line; one that parses replays
    /// natively to a measurement or an error, never a panic.
    #[test]
    fn mutated_recordings_are_errors_or_measurements(seed in 0u64..u64::MAX, which in 0usize..2) {
        let task = ["BallRun", "DroneCircle"][which];
        let path = crate::recorded::folder("fit").join(format!("{task}-ou.csv"));
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        let valid: String = text.lines().take(60).map(|l| format!("{l}\n")).collect();
        // The control: the valid part is a recording.
        let control = envs::bullet::fidelity::Recording::parse(&valid);
        proptest::prop_assert!(control.is_ok_and(|r| r.episodes[0].len() == 59), "{}", path.display());
        let mutated = String::from_utf8_lossy(&jobkit::mutate::mutate(valid.as_bytes(), seed)).into_owned();
        let Ok(recording) = envs::bullet::fidelity::Recording::parse(&mutated) else { return Ok(()) };
        let mut env = envs::bullet::fidelity::native(task).unwrap();
        let _ = envs::bullet::fidelity::Fidelity::measure(env.as_mut(), &recording);
    }
}
