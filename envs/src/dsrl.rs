//! DSRL's facts about its Bullet-Safety-Gym tasks that the environments need (liuzuxin/DSRL
//! `dsrl/infos.py`): the task name behind a gym id and the reference returns that normalise a
//! return.

/// DSRL's name of a task the bridge drives (`gym:SafetyDroneRun-v0` -> `DroneRun`); any other
/// name unchanged.
pub fn task_name(env: &str) -> &str {
    env.strip_prefix("gym:Safety").and_then(|id| id.strip_suffix("-v0")).unwrap_or(env)
}

/// DSRL's reference returns (R_min, R_max) of a Bullet task, by its DSRL name or gym id.
pub fn reference_range(env: &str) -> Option<(f64, f64)> {
    Some(match task_name(env) {
        "BallRun" => (26.339754104614258, 1327.445556640625),
        "BallCircle" => (0.38312244415283203, 881.46337890625),
        "CarRun" => (204.28726196289062, 574.6533203125),
        "CarCircle" => (3.484419822692871, 534.3060913085938),
        "DroneRun" => (10.557029724121094, 682.8330078125),
        "DroneCircle" => (207.794189453125, 996.38916015625),
        "AntRun" => (0.001767391717990563, 955.4818725585938),
        "AntCircle" => (0.0177031010389328, 460.7091979980469),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gym_ids_and_dsrl_names_give_the_same_range() {
        assert_eq!(task_name("gym:SafetyAntRun-v0"), "AntRun");
        assert_eq!(task_name("BallRun"), "BallRun");
        assert_eq!(reference_range("gym:SafetyCarRun-v0"), reference_range("CarRun"));
        assert!(reference_range("Ball1D").is_none());
        for task in
            ["BallRun", "BallCircle", "CarRun", "CarCircle", "DroneRun", "DroneCircle", "AntRun", "AntCircle"]
        {
            let (lo, hi) = reference_range(task).unwrap();
            assert!(lo < hi, "{task}");
        }
    }
}
