//! Collection: determinism, episode bookkeeping and the BallRun coverage requirement.

use datasets::{collect, BehaviourKind, CollectConfig, Coverage};

#[test]
fn collection_is_seeded() {
    let cfg = CollectConfig { transitions: 700, seed: 9, ..Default::default() };
    let mut env = envs::make("CarCircle").unwrap();
    let a = collect(env.as_mut(), &cfg).unwrap();
    let b = collect(env.as_mut(), &cfg).unwrap();
    assert_eq!(a, b);
    let c = collect(env.as_mut(), &CollectConfig { seed: 10, ..cfg }).unwrap();
    assert_ne!(a, c);
}

#[test]
fn every_behaviour_collects_on_every_env() {
    for name in envs::names() {
        let mut env = envs::make(name).unwrap();
        for behaviour in
            [BehaviourKind::Uniform, BehaviourKind::Ou, BehaviourKind::Held, BehaviourKind::SetPoint]
        {
            let cfg = CollectConfig { transitions: 300, seed: 1, behaviour };
            let d = collect(env.as_mut(), &cfg).unwrap();
            assert_eq!(d.len(), 300);
            d.check_env(env.spec()).unwrap();
            assert!(d.is_episode_end(299), "{name}/{behaviour}: last row must end an episode");
            assert!(d.actions().iter().all(|a| (-1.0..=1.0).contains(a)));
        }
    }
}

#[test]
fn ballrun_mixture_spans_the_dsrl_lower_half_with_safe_and_unsafe_episodes() {
    let mut env = envs::make("BallRun").unwrap();
    let cfg = CollectConfig { transitions: 30_000, seed: 0, ..Default::default() };
    let data = collect(env.as_mut(), &cfg).unwrap();
    let cov = Coverage::of(&data, env.spec());
    println!("{cov}");
    assert!(cov.returns.min < 100.0, "lowest return {}", cov.returns.min);
    assert!(cov.returns.max > 600.0, "highest return {}", cov.returns.max);
    assert!(cov.cost_bands[0] > 0, "no safe (cost 0) episode");
    assert!(cov.cost_bands[3] > 0, "no unsafe episode");
    // Near-limit cruising (the speed limit is 2.5 m/s) is in the data.
    let speed = cov.speed.unwrap();
    assert!(speed.p10 < 2.0 && speed.p90 > 3.0, "{speed:?}");
    assert!(cov.occupancy.unwrap().occupied_fraction() > 0.3);
}
