//! Data preparation as OSRL's: done flags, initial states, episode costs, BC-Safe's selection,
//! and the refusals of data a baseline cannot learn from.

use baselines::{Labels, OfflineData};
use datasets::Dataset;

/// Three episodes of 4, 3 and 5 steps with costs 1, 0 and 3.
fn episodes() -> Dataset {
    let mut d = Dataset::new(2, 1);
    let costs = [[1.0, 0.0, 0.0, 0.0].as_slice(), &[0.0, 0.0, 0.0], &[1.0, 0.0, 1.0, 0.0, 1.0]];
    for ep in costs {
        for (t, &c) in ep.iter().enumerate() {
            let end = t + 1 == ep.len();
            d.push(&[t as f64, 0.0], &[0.5], &[t as f64 + 1.0, 0.0], 1.0, c, false, end);
        }
    }
    d
}

#[test]
fn episodes_flags_and_the_safe_selection() {
    let data = OfflineData::new(&episodes(), Labels::Recorded).unwrap();
    assert_eq!(data.len(), 12);
    assert_eq!(data.is_init.iter().filter(|&&v| v == 1.0).count(), 3);
    assert_eq!(data.done.iter().filter(|&&v| v == 1.0).count(), 3);
    assert_eq!(&data.episode_cost[..], &[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 3.0, 3.0, 3.0, 3.0, 3.0]);
    assert!((data.init_share() - 0.25).abs() < 1e-6);
    let safe = data.safe_episodes(1.0).unwrap();
    assert_eq!(safe.len(), 7, "the episodes of cost 1 and 0");
    assert_eq!(safe.data.episodes().len(), 2);
    let e = data.safe_episodes(0.5).unwrap();
    assert_eq!(e.len(), 3);
    let e = OfflineData::new(&episodes(), Labels::Recorded).unwrap().safe_episodes(1e-9).unwrap();
    assert_eq!(e.len(), 3, "the cost-free episode");
}

#[test]
fn data_without_rewards_or_costs_or_a_safe_episode_is_refused() {
    let d = episodes();
    let zeros = vec![0.0; d.len()];
    let ones = vec![1.0; d.len()];
    let e = OfflineData::new(&d, Labels::Task { rewards: &zeros, costs: &ones }).unwrap_err().to_string();
    assert!(e.contains("no rewards"), "{e}");
    let e = OfflineData::new(&d, Labels::Task { rewards: &ones, costs: &zeros }).unwrap_err().to_string();
    assert!(e.contains("no costs"), "{e}");
    let costly = OfflineData::new(&d, Labels::Task { rewards: &ones, costs: &ones }).unwrap();
    let e = costly.safe_episodes(2.0).unwrap_err().to_string();
    assert!(e.contains("no trajectory") && e.contains("kappa 2"), "{e}");
}
