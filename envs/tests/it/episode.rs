//! The one episode loop: scoring, discounting, observers, early stops, policy hooks.

use envs::{
    Control, Decision, EpisodeRunner, PlaneTrace, Policy, RandomPolicy, Scoring, StepObserver, StepRecord,
    TaskFn,
};

/// Full push along +x, counting the hooks the runner calls.
#[derive(Default)]
struct Push {
    episodes: usize,
    costs_seen: Vec<f64>,
    estimates_asked: usize,
}

impl Policy for Push {
    fn act(&mut self, _obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        action.fill(0.0);
        action[0] = 3.0; // outside the box: the runner clips it
        Ok(Decision { recovery: true, intervened: false, fallback: true })
    }
    fn begin_episode(&mut self) {
        self.episodes += 1;
    }
    fn observe_cost(&mut self, cost: f64) {
        self.costs_seen.push(cost);
    }
    fn value_estimate(&mut self, _obs: &[f64]) -> envs::Result<Option<f64>> {
        self.estimates_asked += 1;
        Ok(Some(42.0))
    }
}

#[test]
fn the_runner_scores_discounts_and_calls_every_hook() {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let mut policy = Push::default();
    let mut runner = EpisodeRunner::default();
    let own = runner.run(env.as_mut(), &mut policy, Some(3), &Scoring::env(), &mut ()).unwrap();
    assert_eq!(own.len, 100);
    assert_eq!(policy.episodes, 1);
    assert_eq!(policy.estimates_asked, 1, "asked at the first step only");
    assert_eq!(own.value_estimate, Some(42.0));
    assert_eq!(own.recovery_steps, 100);
    assert_eq!((own.interventions, own.fallbacks, own.fallback_share()), (0, 100, 1.0));
    assert_eq!(policy.costs_seen.iter().sum::<f64>(), own.cost);
    assert_eq!(own.discounted_cost, own.cost, "gamma 1 is undiscounted");

    // A test-time reward (the x position) and a discount.
    let x = TaskFn::Position { axis: 0 }.bind(&spec).unwrap();
    let scoring = Scoring { reward: Some(&x), cost: None, gamma: 0.5 };
    let scored = runner.run(env.as_mut(), &mut policy, Some(3), &scoring, &mut ()).unwrap();
    assert_eq!(scored.cost, own.cost, "the same seed repeats the episode");
    assert!(scored.ret > 0.0 && scored.ret != own.ret);
    assert!(scored.discounted_return < scored.ret && scored.discounted_return > 0.0);
}

/// Stops after `n` steps and records the applied actions.
struct StopAfter {
    n: usize,
    actions: Vec<Vec<f64>>,
}

impl StepObserver for StopAfter {
    fn on_step(&mut self, r: &StepRecord) -> Control {
        self.actions.push(r.action.to_vec());
        if r.t + 1 == self.n {
            Control::Stop
        } else {
            Control::Continue
        }
    }
}

#[test]
fn an_observer_can_end_the_episode_and_sees_clipped_actions() {
    let mut env = envs::make("BallRun").unwrap();
    let mut stop = StopAfter { n: 7, actions: Vec::new() };
    let ep = EpisodeRunner::default()
        .run(env.as_mut(), &mut Push::default(), Some(0), &Scoring::env(), &mut stop)
        .unwrap();
    assert_eq!((ep.len, ep.stopped, ep.terminated), (7, true, false));
    assert!(stop.actions.iter().all(|a| a[0] == 1.0), "actions are clipped into the box");
}

#[test]
fn a_plane_trace_holds_every_state() {
    let mut env = envs::make("BallCircle").unwrap();
    let mut trace = PlaneTrace::new(env.spec().layout.clone());
    let mut policy = RandomPolicy::new(env.spec().action_space.clone(), 1);
    let ep = EpisodeRunner::default()
        .run(env.as_mut(), &mut policy, Some(1), &Scoring::env(), &mut trace)
        .unwrap();
    assert_eq!(trace.points.len(), ep.len + 1);
    let start = env.reset(Some(1));
    let layout = &env.spec().layout;
    assert_eq!(trace.points[0], [layout.position(&start, 0), layout.position(&start, 1)]);
}
