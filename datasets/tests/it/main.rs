//! Integration tests of the datasets crate.

mod collection;
mod files;
mod interop;
mod relabelling;

use datasets::Dataset;
use rand::{Rng, SeedableRng};

/// A random dataset with a few episodes ending in terminals and timeouts.
pub fn random_dataset(n: usize, obs_dim: usize, act_dim: usize, seed: u64) -> Dataset {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut d = Dataset::new(obs_dim, act_dim);
    for i in 0..n {
        let obs: Vec<f64> = (0..obs_dim).map(|_| rng.random_range(-5.0..5.0)).collect();
        let next: Vec<f64> = (0..obs_dim).map(|_| rng.random_range(-5.0..5.0)).collect();
        let act: Vec<f64> = (0..act_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let end = i % 17 == 16 || i + 1 == n;
        let terminal = end && rng.random_bool(0.5);
        d.push(
            &obs,
            &act,
            &next,
            rng.random_range(-1.0..1.0),
            f64::from(u8::from(rng.random_bool(0.3))),
            terminal,
            end && !terminal,
        );
    }
    d
}

/// A fresh temporary directory for one test.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fbsafe-datasets-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
