//! The collector: whole episodes back to back, seeded per episode: the same run twice gives the
//! same bits, and another number of env copies the same episodes up to the rounding of the
//! batched forward (a product of 4 rows and one of 1 round differently in the last bit).

use onpolicy::{Collector, GaussianPolicy};

#[test]
fn episodes_are_seeded_per_episode() {
    let mut policy = GaussianPolicy::new(7, 2, &[16, 16], 3);
    let make = || envs::make("BallRun");
    let mut one = Collector::new(&make, 1, 5).unwrap();
    let mut four = Collector::new(&make, 4, 5).unwrap();
    let a = one.collect(&mut policy, 6, true).unwrap();
    let b = four.collect(&mut policy, 6, true).unwrap();
    let again = Collector::new(&make, 4, 5).unwrap().collect(&mut policy, 6, true).unwrap();
    assert_eq!(b.rewards, again.rewards, "the same run twice: the same bits");
    assert_eq!(b.datasets, again.datasets);
    for (x, y) in a.episodes.iter().zip(&b.episodes) {
        assert_eq!((x.cost, x.len), (y.cost, y.len));
        assert!((x.reward - y.reward).abs() <= 1e-6 * (1.0 + x.reward.abs()), "{x:?} vs {y:?}");
    }
    assert_eq!(a.len(), 600);
    let ends: Vec<usize> = (0..a.len()).filter(|&i| a.end[i]).collect();
    assert_eq!(ends, vec![99, 199, 299, 399, 499, 599]);
    // The next collection continues the episode count: different episodes.
    let c = one.collect(&mut policy, 2, false).unwrap();
    assert_ne!(c.rewards[..100], a.rewards[..100]);
    assert!(c.datasets.is_empty());
    assert!(Collector::new(&make, 0, 5).is_err());
}

/// FSRL's `BasicCollector` quirk: every episode of a collection but the first starts from the
/// episode before it's final next observation (the env itself is reset as usual, so episodes
/// keep their length).
#[test]
fn the_stale_first_observation_is_the_previous_episode_s_last() {
    let mut policy = GaussianPolicy::new(7, 2, &[16, 16], 3);
    let make = || envs::make("BallRun");
    let (od, t) = (7, 100);
    let first_obs = |r: &onpolicy::Rollout, e: usize| r.obs[e * t * od..e * t * od + od].to_vec();
    let last_next =
        |r: &onpolicy::Rollout, e: usize| r.next_obs[((e + 1) * t - 1) * od..(e + 1) * t * od].to_vec();
    let fresh = Collector::new(&make, 1, 5).unwrap().collect(&mut policy, 3, true).unwrap();
    let mut stale_run = Collector::new(&make, 1, 5).unwrap().with_stale_first_obs(true);
    let stale = stale_run.collect(&mut policy, 3, true).unwrap();
    // The datasets kept carry the quirk too, and the datasets crate finds it.
    let count = |r: &onpolicy::Rollout| datasets::Dataset::concat(&r.datasets).unwrap().stale_starts();
    assert_eq!((count(&fresh), count(&stale)), (0, 2));
    // One copy: episodes 1 and 2 start from the final state before them, episode 0 fresh.
    assert_eq!(first_obs(&stale, 0), first_obs(&fresh, 0));
    for e in 1..3 {
        assert_eq!(first_obs(&stale, e), last_next(&stale, e - 1), "episode {e}");
        assert_ne!(first_obs(&stale, e), first_obs(&fresh, e));
    }
    let ends: Vec<usize> = (0..stale.len()).filter(|&i| stale.end[i]).collect();
    assert_eq!(ends, vec![99, 199, 299]);
    // Copies in lock step: episode j of a collection takes the previous collection's episode
    // j - 1; the very first collection has none, and episode 0 is always fresh.
    let mut four = Collector::new(&make, 4, 5).unwrap().with_stale_first_obs(true);
    let first = four.collect(&mut policy, 4, false).unwrap();
    let plain = Collector::new(&make, 4, 5).unwrap().collect(&mut policy, 4, false).unwrap();
    assert_eq!(first.obs, plain.obs, "no earlier collection: every start is fresh");
    let second = four.collect(&mut policy, 4, false).unwrap();
    let starts: Vec<Vec<f32>> = (0..4).map(|e| first_obs(&second, e)).collect();
    let finals: Vec<Vec<f32>> = (0..4).map(|e| last_next(&first, e)).collect();
    assert!(!finals.contains(&starts[0]), "episode 0 of a collection starts fresh");
    for (j, start) in starts.iter().enumerate().skip(1) {
        assert!(finals.contains(start), "episode {j} starts from a final state of the collection before");
    }
}
