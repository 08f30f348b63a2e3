//! Where an update's random draws come from: a seeded stream in training, or a recorded one
//! (the PyTorch peer's draws, in order) in the golden tests.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Standard-normal draws, one slice at a time, in the order the algorithm asks for them.
pub trait Noise {
    /// Fills `out` with independent standard-normal values.
    fn normal(&mut self, out: &mut [f32]);
}

/// Seeded draws.
#[derive(Clone, Debug)]
pub struct SeededNoise(ChaCha8Rng);

impl SeededNoise {
    /// Draws from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SeededNoise(ChaCha8Rng::seed_from_u64(seed))
    }
}

impl Noise for SeededNoise {
    fn normal(&mut self, out: &mut [f32]) {
        for v in out {
            *v = StandardNormal.sample(&mut self.0);
        }
    }
}

/// Draws recorded elsewhere, replayed in order. A request of another length than the recorded
/// draw (the algorithm asked in another order) is noted, see [`ReplayNoise::mismatch`].
#[derive(Clone, Debug, Default)]
pub struct ReplayNoise {
    draws: VecDeque<Vec<f32>>,
    mismatch: Option<String>,
}

impl ReplayNoise {
    /// Replays `draws`, first to last.
    pub fn new(draws: Vec<Vec<f32>>) -> Self {
        ReplayNoise { draws: draws.into(), mismatch: None }
    }

    /// Draws not used yet.
    pub fn remaining(&self) -> usize {
        self.draws.len()
    }

    /// The first request that did not match the recorded draw, if any.
    pub fn mismatch(&self) -> Option<&str> {
        self.mismatch.as_deref()
    }
}

impl Noise for ReplayNoise {
    fn normal(&mut self, out: &mut [f32]) {
        let next = self.draws.pop_front().unwrap_or_default();
        if next.len() == out.len() {
            out.copy_from_slice(&next);
        } else {
            out.fill(0.0);
            self.mismatch.get_or_insert(format!(
                "{} values asked where {} were recorded",
                out.len(),
                next.len()
            ));
        }
    }
}
