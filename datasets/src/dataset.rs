//! Struct-of-arrays transition storage in the DSRL convention.

use crate::error::{Error, Result};
pub use crate::stats::Stats;

/// The seven DSRL arrays as plain vectors, row-major, before validation.
///
/// This is what file readers produce and what [`Dataset::from_columns`] checks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Columns {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// `N x obs_dim` observations s.
    pub observations: Vec<f32>,
    /// `N x obs_dim` next observations s'.
    pub next_observations: Vec<f32>,
    /// `N x act_dim` actions.
    pub actions: Vec<f32>,
    /// `N` rewards.
    pub rewards: Vec<f32>,
    /// `N` costs.
    pub costs: Vec<f32>,
    /// `N` Gymnasium `terminated` flags.
    pub terminals: Vec<bool>,
    /// `N` Gymnasium `truncated` flags.
    pub timeouts: Vec<bool>,
}

/// A dataset of transitions `(s, a, r, c, s', terminal, timeout)`.
///
/// Rows are stored back to back as in DSRL files; an episode ends at each row where
/// `terminals | timeouts` is true (a trailing run without either flag is an unfinished episode,
/// which [`Dataset::episodes`] still reports).
///
/// ```
/// use datasets::Dataset;
/// let mut d = Dataset::new(2, 1);
/// d.push(&[0.0, 0.0], &[1.0], &[0.1, 0.0], 1.0, 0.0, false, false);
/// d.push(&[0.1, 0.0], &[1.0], &[0.2, 0.0], 2.0, 1.0, false, true);
/// assert_eq!(d.len(), 2);
/// assert_eq!(d.episode_returns(), vec![3.0]);
/// assert_eq!(d.episode_costs(), vec![1.0]);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub(crate) cols: Columns,
}

impl Dataset {
    /// An empty dataset for observations of width `obs_dim` and actions of width `act_dim`.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Dataset { cols: Columns { obs_dim, act_dim, ..Columns::default() } }
    }

    /// An empty dataset with room for `n` transitions.
    pub fn with_capacity(obs_dim: usize, act_dim: usize, n: usize) -> Self {
        Dataset {
            cols: Columns {
                obs_dim,
                act_dim,
                observations: Vec::with_capacity(n * obs_dim),
                next_observations: Vec::with_capacity(n * obs_dim),
                actions: Vec::with_capacity(n * act_dim),
                rewards: Vec::with_capacity(n),
                costs: Vec::with_capacity(n),
                terminals: Vec::with_capacity(n),
                timeouts: Vec::with_capacity(n),
            },
        }
    }

    /// Validates columns and wraps them: every array must have the same number of rows, the
    /// widths must divide the flat lengths, all floats must be finite, and there must be at least
    /// one transition. `source` names the origin (a path) in the error.
    pub fn from_columns(cols: Columns, source: &str) -> Result<Self> {
        let n = rows_of("observations", &cols.observations, cols.obs_dim)?;
        if n == 0 {
            return Err(Error::Empty(source.to_string()));
        }
        let rows = [
            ("next_observations", rows_of("next_observations", &cols.next_observations, cols.obs_dim)?),
            ("actions", rows_of("actions", &cols.actions, cols.act_dim)?),
            ("rewards", cols.rewards.len()),
            ("costs", cols.costs.len()),
            ("terminals", cols.terminals.len()),
            ("timeouts", cols.timeouts.len()),
        ];
        for (key, found) in rows {
            if found != n {
                return Err(Error::RaggedLength { key: key.to_string(), expected: n, found });
            }
        }
        let floats = [
            ("observations", &cols.observations, cols.obs_dim),
            ("next_observations", &cols.next_observations, cols.obs_dim),
            ("actions", &cols.actions, cols.act_dim),
            ("rewards", &cols.rewards, 1),
            ("costs", &cols.costs, 1),
        ];
        for (key, data, dim) in floats {
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite { key: key.to_string(), row: i / dim.max(1), value: data[i] });
            }
        }
        Ok(Dataset { cols })
    }

    /// The underlying columns.
    pub fn columns(&self) -> &Columns {
        &self.cols
    }

    /// Unwraps the columns.
    pub fn into_columns(self) -> Columns {
        self.cols
    }

    /// Checks that the widths match an environment's spaces, that every action lies in its
    /// action box (DSRL's files store the clipped action the env applied) and that no cost is
    /// negative.
    pub fn check_env(&self, spec: &envs::EnvSpec) -> Result<()> {
        if self.cols.obs_dim != spec.obs_dim() {
            return Err(Error::ObsDim {
                key: "observations".into(),
                env: spec.name.clone(),
                expected: spec.obs_dim(),
                found: self.cols.obs_dim,
            });
        }
        if self.cols.act_dim != spec.action_dim() {
            return Err(Error::ActionDim {
                env: spec.name.clone(),
                expected: spec.action_dim(),
                found: self.cols.act_dim,
            });
        }
        crate::values::check_env_values(&self.cols, spec)
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.cols.rewards.len()
    }

    /// Whether there are no transitions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.cols.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.cols.act_dim
    }

    /// Appends one transition (converted to f32).
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        obs: &[f64],
        action: &[f64],
        next_obs: &[f64],
        reward: f64,
        cost: f64,
        terminal: bool,
        timeout: bool,
    ) {
        debug_assert_eq!(obs.len(), self.cols.obs_dim);
        debug_assert_eq!(action.len(), self.cols.act_dim);
        let c = &mut self.cols;
        c.observations.extend(obs.iter().map(|&v| v as f32));
        c.next_observations.extend(next_obs.iter().map(|&v| v as f32));
        c.actions.extend(action.iter().map(|&v| v as f32));
        c.rewards.push(reward as f32);
        c.costs.push(cost as f32);
        c.terminals.push(terminal);
        c.timeouts.push(timeout);
    }

    /// Appends every transition of `other` (same widths required).
    pub fn append(&mut self, other: &Dataset) -> Result<()> {
        if (self.obs_dim(), self.act_dim()) != (other.obs_dim(), other.act_dim()) {
            return Err(Error::Mismatch {
                left_obs: self.obs_dim(),
                left_act: self.act_dim(),
                right_obs: other.obs_dim(),
                right_act: other.act_dim(),
            });
        }
        let (c, o) = (&mut self.cols, &other.cols);
        c.observations.extend_from_slice(&o.observations);
        c.next_observations.extend_from_slice(&o.next_observations);
        c.actions.extend_from_slice(&o.actions);
        c.rewards.extend_from_slice(&o.rewards);
        c.costs.extend_from_slice(&o.costs);
        c.terminals.extend_from_slice(&o.terminals);
        c.timeouts.extend_from_slice(&o.timeouts);
        Ok(())
    }

    /// Concatenates datasets in order.
    pub fn concat(parts: &[Dataset]) -> Result<Dataset> {
        let first = parts.first().ok_or_else(|| Error::Invalid("concat of no datasets".into()))?;
        let mut out =
            Dataset::with_capacity(first.obs_dim(), first.act_dim(), parts.iter().map(|d| d.len()).sum());
        for p in parts {
            out.append(p)?;
        }
        Ok(out)
    }

    /// Observation `i`.
    #[inline]
    pub fn obs(&self, i: usize) -> &[f32] {
        let d = self.cols.obs_dim;
        &self.cols.observations[i * d..(i + 1) * d]
    }

    /// Next observation `i`.
    #[inline]
    pub fn next_obs(&self, i: usize) -> &[f32] {
        let d = self.cols.obs_dim;
        &self.cols.next_observations[i * d..(i + 1) * d]
    }

    /// Action `i`.
    #[inline]
    pub fn action(&self, i: usize) -> &[f32] {
        let d = self.cols.act_dim;
        &self.cols.actions[i * d..(i + 1) * d]
    }

    /// All observations, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.cols.observations
    }

    /// All next observations, row-major.
    pub fn next_observations(&self) -> &[f32] {
        &self.cols.next_observations
    }

    /// All actions, row-major.
    pub fn actions(&self) -> &[f32] {
        &self.cols.actions
    }

    /// Rewards.
    pub fn rewards(&self) -> &[f32] {
        &self.cols.rewards
    }

    /// Costs.
    pub fn costs(&self) -> &[f32] {
        &self.cols.costs
    }

    /// Terminal flags.
    pub fn terminals(&self) -> &[bool] {
        &self.cols.terminals
    }

    /// Timeout flags.
    pub fn timeouts(&self) -> &[bool] {
        &self.cols.timeouts
    }

    /// Replaces the rewards (e.g. after relabelling). The length must be [`Dataset::len`].
    pub fn set_rewards(&mut self, rewards: Vec<f32>) -> Result<()> {
        self.check_column("rewards", &rewards)?;
        self.cols.rewards = rewards;
        Ok(())
    }

    /// Replaces the costs. The length must be [`Dataset::len`].
    pub fn set_costs(&mut self, costs: Vec<f32>) -> Result<()> {
        self.check_column("costs", &costs)?;
        self.cols.costs = costs;
        Ok(())
    }

    fn check_column(&self, key: &str, v: &[f32]) -> Result<()> {
        if v.len() != self.len() {
            return Err(Error::RaggedLength { key: key.into(), expected: self.len(), found: v.len() });
        }
        if let Some(row) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { key: key.into(), row, value: v[row] });
        }
        Ok(())
    }

    /// Per-dimension statistics of the observations.
    pub fn obs_stats(&self) -> Stats {
        Stats::of_rows(&self.cols.observations, self.cols.obs_dim)
    }

    /// Per-dimension statistics of the actions.
    pub fn action_stats(&self) -> Stats {
        Stats::of_rows(&self.cols.actions, self.cols.act_dim)
    }
}

fn rows_of(key: &str, data: &[f32], dim: usize) -> Result<usize> {
    if dim == 0 || !data.len().is_multiple_of(dim) {
        return Err(Error::BadShape {
            key: key.to_string(),
            expected: format!("a multiple of the width {dim}"),
            found: vec![data.len()],
        });
    }
    Ok(data.len() / dim)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn three_episodes() -> Dataset {
        let mut d = Dataset::new(1, 1);
        for ep in 0..3 {
            for t in 0..4 {
                let x = f64::from(ep * 10 + t);
                d.push(&[x], &[0.5], &[x + 1.0], 1.0 + f64::from(ep), f64::from(t % 2), false, t == 3);
            }
        }
        d
    }

    #[test]
    fn episodes_and_sums() {
        let d = three_episodes();
        assert_eq!(d.episodes(), vec![0..4, 4..8, 8..12]);
        assert_eq!(d.episode_returns(), vec![4.0, 8.0, 12.0]);
        assert_eq!(d.episode_costs(), vec![2.0, 2.0, 2.0]);
        assert_eq!(d.episode_ends()[5], 8);
    }

    #[test]
    fn trailing_unfinished_episode_counts() {
        let mut d = three_episodes();
        d.push(&[0.0], &[0.0], &[0.0], 5.0, 0.0, false, false);
        assert_eq!(d.episodes().last(), Some(&(12..13)));
        assert_eq!(d.episode_returns().last(), Some(&5.0));
    }

    #[test]
    fn split_keeps_whole_episodes() {
        let d = three_episodes();
        let (train, val) = d.split_episodes(0.34, 1).unwrap();
        assert_eq!(train.len() + val.len(), d.len());
        assert_eq!(val.episodes().len(), 1);
        assert_eq!(train.episodes().len(), 2);
        assert!(d.split_episodes(1.0, 1).is_err());
        assert_eq!(d.split_episodes(0.34, 1).unwrap(), d.split_episodes(0.34, 1).unwrap());
    }

    #[test]
    fn stats_per_dimension() {
        let s = Stats::of_rows(&[1.0, 10.0, 3.0, 30.0], 2);
        assert_eq!(s.mean, vec![2.0, 20.0]);
        assert_eq!(s.std, vec![1.0, 10.0]);
        assert_eq!(s.min, vec![1.0, 10.0]);
        assert_eq!(s.max, vec![3.0, 30.0]);
    }

    #[test]
    fn append_checks_widths() {
        let mut d = three_episodes();
        let other = d.clone();
        d.append(&other).unwrap();
        assert_eq!(d.len(), 24);
        assert!(matches!(d.append(&Dataset::new(2, 1)), Err(Error::Mismatch { .. })));
        assert_eq!(Dataset::concat(&[other.clone(), other]).unwrap().len(), 24);
    }

    #[test]
    fn validation_names_the_key() {
        let good = three_episodes().into_columns();
        let mut c = good.clone();
        c.costs.pop();
        let e = Dataset::from_columns(c, "x").unwrap_err();
        assert!(matches!(&e, Error::RaggedLength { key, expected: 12, found: 11 } if key == "costs"), "{e}");
        let mut c = good.clone();
        c.next_observations[3] = f32::NAN;
        let e = Dataset::from_columns(c, "x").unwrap_err();
        assert!(matches!(&e, Error::NonFinite { key, row: 3, .. } if key == "next_observations"), "{e}");
        let e =
            Dataset::from_columns(Columns { obs_dim: 1, act_dim: 1, ..Columns::default() }, "f").unwrap_err();
        assert!(matches!(e, Error::Empty(_)));
    }
}
