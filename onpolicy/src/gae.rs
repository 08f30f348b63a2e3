//! Generalised advantage estimation as FSRL computes it (`BasePolicy.compute_gae_returns` and
//! tianshou's `gae_return`): `delta = r + gamma V(s') (1 - terminated) - V(s)`, accumulated
//! backwards with `gamma lambda`, cut at every episode end (terminated or truncated); the
//! return target is `advantage + V(s)`.

/// Advantages and return targets of one signal (reward or cost).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Advantages {
    /// GAE advantages, one per transition.
    pub adv: Vec<f64>,
    /// Critic targets `adv + V(s)`.
    pub ret: Vec<f64>,
}

/// GAE over transitions stored back to back; `end[i]` marks the last step of an episode,
/// `terminated[i]` whether `s'` is terminal (its value is then 0).
pub fn gae(
    signal: &[f64],
    values: &[f64],
    next_values: &[f64],
    terminated: &[bool],
    end: &[bool],
    gamma: f64,
    lambda: f64,
) -> Advantages {
    let n = signal.len();
    let mut adv = vec![0.0; n];
    let mut running = 0.0;
    for i in (0..n).rev() {
        let next = if terminated[i] { 0.0 } else { next_values[i] };
        let delta = signal[i] + gamma * next - values[i];
        let discount = if end[i] { 0.0 } else { gamma * lambda };
        running = delta + discount * running;
        adv[i] = running;
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    Advantages { adv, ret }
}

/// Normalises in place to zero mean and unit (unbiased, as `torch.std`) standard deviation.
pub fn normalise(x: &mut [f64]) {
    let n = x.len();
    if n < 2 {
        return;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let std = var.sqrt();
    x.iter_mut().for_each(|v| *v = (*v - mean) / std);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_with_lambda_one_and_zero_values_is_the_discounted_return_cut_at_ends() {
        let r = [1.0, 1.0, 1.0, 2.0, 2.0];
        let z = [0.0; 5];
        let end = [false, false, true, false, true];
        let a = gae(&r, &z, &z, &[false; 5], &end, 0.5, 1.0);
        assert_eq!(a.adv, vec![1.75, 1.5, 1.0, 3.0, 2.0]);
    }

    #[test]
    fn truncation_bootstraps_but_termination_does_not() {
        let a = gae(&[0.0], &[0.0], &[10.0], &[false], &[true], 0.9, 0.95);
        assert!((a.adv[0] - 9.0).abs() < 1e-12);
        let b = gae(&[0.0], &[0.0], &[10.0], &[true], &[true], 0.9, 0.95);
        assert_eq!(b.adv[0], 0.0);
    }
}
