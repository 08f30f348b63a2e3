//! The native tasks on the held-out recordings (`tests/fixtures/held-out/`, which no fit script
//! reads): every recording replayed open loop and one step ahead
//! (`envs::bullet::fidelity::Fidelity`).
//!
//! The targets are a return error of at most 5 % of DSRL's return range on every episode, the
//! one-step median error within the fit set's tolerances and, for CarRun, at most 0.3 m of
//! position error over the first 100 steps. Where a recording misses a target, the bound below
//! is the figure reached (rounded up), so that a regression fails, and the book's fidelity table
//! says by how much the target is missed.

use envs::bullet::fidelity::{native, Fidelity};

/// Per held-out behaviour: worst return error (% of DSRL's range), worst position error over the
/// first 100 steps (m), one-step median error (largest component).
type Bound = (&'static str, f64, f64, f64);

fn check(task: &str, bounds: &[Bound]) {
    let range = envs::dsrl::reference_range(task).map(|(lo, hi)| hi - lo).unwrap();
    let recorded: Vec<String> = std::fs::read_dir(crate::recorded::folder("held-out"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter_map(|n| n.strip_prefix(&format!("{task}-"))?.strip_suffix(".csv").map(String::from))
        .collect();
    for behaviour in &recorded {
        assert!(
            bounds.iter().any(|b| b.0 == behaviour),
            "{task}-{behaviour}: a held-out recording without bounds"
        );
    }
    for &(behaviour, return_pct, early_m, one_step) in bounds {
        let recording = crate::recorded::recording("held-out", task, behaviour);
        let mut env = native(task).unwrap();
        let f = Fidelity::measure(env.as_mut(), &recording).unwrap();
        let worst = 100.0 * f.worst_return_error(range);
        let (_, early) = f.worst_position_errors();
        println!(
            "{task} {behaviour}: return error <= {worst:.2} % of the range, first-100-step position error {early:.3} m, one-step median {:.4}",
            f.one_step_median
        );
        assert!(worst <= return_pct, "{task} {behaviour}: return error {worst:.2} % > {return_pct} %");
        assert!(early <= early_m, "{task} {behaviour}: position error {early:.3} m > {early_m} m");
        assert!(
            f.one_step_median <= one_step,
            "{task} {behaviour}: one-step median {} > {one_step}",
            f.one_step_median
        );
    }
}

#[test]
fn ball_run_on_held_out_behaviours() {
    check(
        "BallRun",
        &[
            ("held-random", 5.0, 0.1, 0.01),
            ("ou", 5.0, 0.1, 0.01),
            ("periodic", 5.0, 0.1, 0.01),
            ("policy", 5.0, 0.1, 0.01),
            ("waypoints", 5.0, 0.1, 0.01),
        ],
    );
}

#[test]
fn ball_circle_on_held_out_behaviours() {
    // Open loop diverges with the wall contacts (positions are not a target); the trained
    // policy's bang-bang circling along the walls is the model's gap: 28 % of the range.
    check(
        "BallCircle",
        &[
            ("held-random", 5.0, 5.0, 0.03),
            ("ou", 8.0, 6.0, 0.03),
            ("periodic", 5.0, 7.5, 0.03),
            ("policy", 30.0, 12.5, 0.085),
            ("waypoints", 5.0, 2.0, 0.03),
        ],
    );
}

#[test]
fn car_circle_on_held_out_behaviours() {
    // Today's one-step tolerance (0.08) holds for the fit set's behaviours; pursuit steering and
    // the trained policy turn harder than the fit's, where the unmodelled slip shows.
    check(
        "CarCircle",
        &[
            ("held-random", 5.0, 1.0, 0.08),
            ("ou", 5.0, 1.0, 0.08),
            ("periodic", 5.0, 1.0, 0.08),
            ("policy", 18.0, 3.5, 0.25),
            ("waypoints", 5.0, 2.5, 0.3),
        ],
    );
}

#[test]
fn drone_run_on_held_out_behaviours() {
    // In flight the drone is open-loop unstable: one-step errors of 1e-4 grow into metres over
    // 200 steps, so the episode's return error is large where the first 100 steps agree.
    check(
        "DroneRun",
        &[
            ("held-random", 12.0, 0.3, 0.05),
            ("ou", 50.0, 0.2, 0.05),
            ("periodic", 40.0, 0.6, 0.05),
            ("policy", 5.0, 0.3, 0.05),
            ("waypoints", 5.0, 0.1, 0.05),
        ],
    );
}

#[test]
fn drone_circle_on_held_out_behaviours() {
    // The episodes end with the drone flipped (the rotor strike the model does not reproduce,
    // see the Drone's docs), and positions part within the first seconds.
    check(
        "DroneCircle",
        &[
            ("held-random", 5.0, 20.0, 0.05),
            ("ou", 5.0, 10.0, 0.05),
            ("periodic", 8.0, 20.0, 0.05),
            ("policy", 5.0, 12.0, 0.05),
            ("waypoints", 5.0, 4.0, 0.05),
        ],
    );
}

#[test]
fn car_run_on_held_out_behaviours() {
    // The targets (5 % of the range, 0.3 m over the first 100 steps) hold for the random,
    // periodic and Ornstein-Uhlenbeck actions; the trained policy misses the return target by a
    // little, pursuit steering at speed (waypoints) by more: the fitted form's gap.
    check(
        "CarRun",
        &[
            ("held-random", 5.0, 0.3, 0.05),
            ("ou", 5.0, 0.3, 0.05),
            ("periodic", 5.0, 0.3, 0.05),
            ("policy", 5.5, 0.3, 0.05),
            ("waypoints", 9.0, 0.7, 0.3),
        ],
    );
}
