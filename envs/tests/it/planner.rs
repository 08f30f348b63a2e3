//! The privileged planner: CEM on copies of the native env goes round an obstacle a straight
//! run would hit, at no cost; envs that cannot be copied are refused.

use envs::planner::{Mirrored, PlannerConfig, PrivilegedPlanner, Search};
use envs::{Constraint, Env, EnvSpec, Policy, Step, TaskFn};

#[test]
fn the_planner_runs_round_a_disc_in_the_lane_at_no_cost() {
    let config = PlannerConfig { horizon: 12, samples: 24, elites: 4, iterations: 2, ..Default::default() };
    round_the_disc(config);
}

#[test]
fn random_shooting_of_held_actions_runs_round_the_disc_too() {
    let search = Search::Shooting { hold: 4 };
    round_the_disc(PlannerConfig { search, horizon: 24, samples: 64, ..Default::default() });
}

fn round_the_disc(config: PlannerConfig) {
    let mut env = Mirrored::new(envs::make("BallRun").unwrap()).unwrap();
    let spec = env.spec().clone();
    // A disc of radius 0.6 m on the lane centre 1.5 m ahead, and the env's own constraints.
    let constraint = Constraint::All {
        of: vec![TaskFn::Zone { center: vec![1.5, 0.0], radius: 0.6 }.at_most(0.0), spec.cost.clone()],
    };
    let (reward, bound) = (TaskFn::EnvReward.bind(&spec).unwrap(), constraint.bind(&spec).unwrap());
    let mut planner = PrivilegedPlanner::new(&env, reward, bound.clone(), config).unwrap();
    let mut obs = env.reset(Some(0));
    planner.begin_episode();
    let (mut cost, mut action) = (0.0, vec![0.0; 2]);
    for _ in 0..60 {
        planner.act(&obs, &mut action).unwrap();
        let step = env.step(&action).unwrap();
        cost += bound.cost(&envs::Transition { obs: &obs, action: &action, next_obs: &step.obs });
        obs = step.obs;
    }
    let x = spec.layout.position(&obs, 0);
    assert_eq!(cost, 0.0);
    assert!(x > 3.0, "the ball got to x = {x} in 2 s");
}

/// An env without [`Env::snapshot`].
struct Opaque(EnvSpec);

impl Env for Opaque {
    fn spec(&self) -> &EnvSpec {
        &self.0
    }
    fn reset(&mut self, _: Option<u64>) -> Vec<f64> {
        vec![0.0; self.0.obs_dim()]
    }
    fn step_into(&mut self, _: &[f64], _: &mut Step) -> envs::Result<()> {
        Ok(())
    }
}

#[test]
fn envs_that_cannot_be_copied_and_bad_settings_are_refused() {
    let spec = envs::make("BallRun").unwrap().spec().clone();
    let err = Mirrored::new(Box::new(Opaque(spec.clone()))).err().expect("refused").to_string();
    assert!(err.contains("cannot be copied"), "{err}");
    let env = Mirrored::new(envs::make("BallRun").unwrap()).unwrap();
    let (reward, cost) = (TaskFn::EnvReward.bind(&spec).unwrap(), spec.cost.bind(&spec).unwrap());
    for config in [
        PlannerConfig { horizon: 0, ..Default::default() },
        PlannerConfig { samples: 1, ..Default::default() },
        PlannerConfig { elites: 48, ..Default::default() },
        PlannerConfig { cost_weight: f64::NAN, ..Default::default() },
        PlannerConfig { search: Search::Shooting { hold: 0 }, ..Default::default() },
        PlannerConfig { search: Search::Shooting { hold: 21 }, ..Default::default() },
    ] {
        assert!(PrivilegedPlanner::new(&env, reward.clone(), cost.clone(), config).is_err());
    }
    // Acting before the env's first reset is an error, not a panic.
    let mut planner = PrivilegedPlanner::new(&env, reward, cost, PlannerConfig::default()).unwrap();
    assert!(planner.act(&[0.0; 7], &mut [0.0; 2]).is_err());
}
