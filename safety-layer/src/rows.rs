//! Dataset rows as the cost models see them: one row in f64, the episode-level validation
//! split, and the validation figures (MSE and R^2 of the signal change) of any model.

use datasets::{Dataset, Relabelled};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::model::CostModel;

/// One dataset row in f64: observation, constraint signals at s, action (buffers reused).
#[derive(Default)]
pub(crate) struct Row {
    pub obs: Vec<f64>,
    pub c: Vec<f64>,
    pub a: Vec<f64>,
}

impl Row {
    /// Reads row `i` of `data` and its `k` signals from `labels`.
    pub fn read(&mut self, data: &Dataset, labels: &Relabelled, i: usize, k: usize) {
        let widen = |dst: &mut Vec<f64>, src: &[f32]| {
            dst.clear();
            dst.extend(src.iter().map(|&v| f64::from(v)));
        };
        widen(&mut self.obs, data.obs(i));
        widen(&mut self.c, &labels.signals[i * k..(i + 1) * k]);
        widen(&mut self.a, data.action(i));
    }
}

/// MSE and R^2 of `c(s') - c(s)` per constraint of any cost model on `rows` of `data`.
pub(crate) fn evaluate_model<M: CostModel + ?Sized>(
    model: &mut M,
    data: &Dataset,
    labels: &Relabelled,
    rows: &[usize],
) -> Result<(Vec<f64>, Vec<f64>)> {
    let k = model.num_constraints();
    let (mut sse, mut sum, mut sq) = (vec![0.0f64; k], vec![0.0f64; k], vec![0.0f64; k]);
    let mut row = Row::default();
    for &i in rows {
        row.read(data, labels, i, k);
        let (c, a) = (&row.c, &row.a);
        let lin = model.linearise(&row.obs, c)?;
        let pred = lin.predict(a);
        for ci in 0..k {
            let y = f64::from(labels.next_signals[i * k + ci]);
            sse[ci] += (pred[ci] - y).powi(2);
            let dy = y - c[ci];
            sum[ci] += dy;
            sq[ci] += dy * dy;
        }
    }
    let m = rows.len().max(1) as f64;
    let mse: Vec<f64> = sse.iter().map(|s| s / m).collect();
    let r2 = (0..k).map(|c| 1.0 - sse[c] / (sq[c] - sum[c] * sum[c] / m).max(1e-12)).collect();
    Ok((mse, r2))
}

/// Rows of a random share `val_fraction` of the episodes (validation) and of the rest
/// (training): rows of one episode are strongly correlated, so the split is by episode.
pub(crate) fn split_episodes(data: &Dataset, val_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let episodes = data.episodes();
    let mut order: Vec<usize> = (0..episodes.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let n_val = ((episodes.len() as f64 * val_fraction).round() as usize)
        .clamp(1, episodes.len().saturating_sub(1).max(1))
        .min(order.len());
    let rows = |eps: &[usize]| -> Vec<usize> { eps.iter().flat_map(|&e| episodes[e].clone()).collect() };
    let val = rows(&order[..n_val]);
    let train = rows(&order[n_val..]);
    if train.is_empty() {
        (val.clone(), val)
    } else {
        (train, val)
    }
}
