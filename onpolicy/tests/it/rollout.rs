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
