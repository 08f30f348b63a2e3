//! How the look-ahead filter chooses an action: the proposal with a safe continuation, else
//! bisection from the proposal towards the nearest safe backups, then each component polished
//! back towards the proposal; the least-violating backup when none is safe. A ranked filter then
//! weighs that correction against every safe backup by predicted value.

use super::plans::Plans;
use super::value::{score_plans, Scoring};
use super::{Dynamics, LookaheadFilter, NEAREST_BACKUPS};
use crate::error::Result;

impl<D: Dynamics> LookaheadFilter<D> {
    /// The action, the worst margins of the proposal and of the choice, and feasibility.
    pub(super) fn decide(
        &mut self,
        obs: &[f64],
        proposal: &[f64],
        conts: &Plans,
        shifted: usize,
    ) -> Result<(Vec<f64>, f64, f64, bool)> {
        let (n, h) = (self.space.dim(), self.config.horizon);
        let len = (h - 1) * n;
        // 1. The proposal, then the shifted plan; then the proposal with every backup.
        let mut best_proposal = f64::INFINITY;
        for range in [0..shifted, shifted..conts.count] {
            if range.is_empty() {
                continue;
            }
            let part = subset(conts, range.clone(), len);
            let firsts: Vec<f64> = (0..part.count).flat_map(|_| proposal.iter().copied()).collect();
            let worst = self.try_first(obs, &firsts, &part)?;
            best_proposal = worst.iter().copied().fold(best_proposal, f64::min);
            if let Some(j) = worst.iter().position(|&w| self.safe(w)) {
                self.keep_plan(proposal, part.plan(j, len));
                return Ok((proposal.to_vec(), best_proposal, worst[j], true));
            }
        }
        // 2. Each backup as a whole plan (its own first action, then the rest of it).
        let (backups, firsts) = as_whole_plans(conts, len, n);
        let backup_worst = self.try_first(obs, &firsts, &backups)?;
        let safe: Vec<usize> = (0..backups.count).filter(|&j| self.safe(backup_worst[j])).collect();
        if safe.is_empty() {
            // The least-violating plan needs every member's margin, not the first unsafe one's.
            let worst = self.try_first_exact(obs, &firsts, &backups)?;
            let j = (0..backups.count).min_by(|&a, &b| worst[a].total_cmp(&worst[b])).unwrap_or(0);
            let first = firsts[j * n..(j + 1) * n].to_vec();
            self.keep_plan(&first, backups.plan(j, len));
            return Ok((first, best_proposal, worst[j], false));
        }
        // 3. Bisection from the proposal (unsafe) towards the first actions of the safe backups
        // nearest to it.
        let gap = |j: usize| -> f64 {
            firsts[j * n..(j + 1) * n].iter().zip(proposal).map(|(a, b)| (a - b).powi(2)).sum()
        };
        let every_safe = safe.clone();
        let mut safe = safe;
        safe.sort_by(|&a, &b| gap(a).total_cmp(&gap(b)));
        safe.truncate(NEAREST_BACKUPS);
        let (mut lo, mut hi) = (vec![0.0f64; safe.len()], vec![1.0f64; safe.len()]);
        let mut hi_worst: Vec<f64> = safe.iter().map(|&j| backup_worst[j]).collect();
        let chosen = subset(&backups, safe.iter().copied(), len);
        let blend = |j: usize, t: f64| -> Vec<f64> {
            let b = &firsts[safe[j] * n..(safe[j] + 1) * n];
            proposal.iter().zip(b).map(|(p, q)| p + t * (q - p)).collect()
        };
        for _ in 0..self.config.bisections {
            let mids: Vec<f64> = (0..safe.len()).flat_map(|j| blend(j, 0.5 * (lo[j] + hi[j]))).collect();
            let w = self.try_first(obs, &mids, &chosen)?;
            for j in 0..safe.len() {
                let mid = 0.5 * (lo[j] + hi[j]);
                if self.safe(w[j]) {
                    hi[j] = mid;
                    hi_worst[j] = w[j];
                } else {
                    lo[j] = mid;
                }
            }
        }
        let distance =
            |j: usize| blend(j, hi[j]).iter().zip(proposal).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        let j = (0..safe.len()).min_by(|&a, &b| distance(a).total_cmp(&distance(b))).unwrap_or(0);
        let first = blend(j, hi[j]);
        let cont = chosen.plan(j, len).to_vec();
        let (first, worst) = self.polish(obs, proposal, first, hi_worst[j], &cont)?;
        if self.ranking.is_none() {
            self.keep_plan(&first, &cont);
            return Ok((first, best_proposal, worst, true));
        }
        // 5. Ranked: that correction or a whole safe backup, whichever plan is worth most. (A
        // backup's first action is not polished: towards the proposal that undoes the choice.)
        let mut candidates = vec![(first, cont, worst)];
        for &k in &every_safe {
            candidates.push((
                firsts[k * n..(k + 1) * n].to_vec(),
                backups.plan(k, len).to_vec(),
                backup_worst[k],
            ));
        }
        let best = self.most_valuable(obs, &candidates)?;
        let (first, cont, worst) = candidates.swap_remove(best);
        self.keep_plan(&first, &cont);
        Ok((first, best_proposal, worst, true))
    }

    /// The index of the plan (first action, continuation) of highest predicted value under the
    /// filter's ranking (the first without one), each valued over the ranking's first steps.
    fn most_valuable(&mut self, obs: &[f64], candidates: &[(Vec<f64>, Vec<f64>, f64)]) -> Result<usize> {
        let Some(ranking) = self.ranking.as_mut() else { return Ok(0) };
        let (h, n) = (ranking.steps, self.space.dim());
        let plans: Vec<f64> =
            candidates.iter().flat_map(|(f, c, _)| f.iter().chain(&c[..(h - 1) * n]).copied()).collect();
        let scoring = Scoring {
            path: &self.path,
            terminal: &self.terminal,
            reward: &ranking.reward,
            gamma: ranking.gamma,
        };
        let scored = score_plans(
            &mut self.dynamics,
            &scoring,
            obs,
            &plans,
            candidates.len(),
            h,
            &mut *ranking.terminal_value,
        )?;
        Ok((0..candidates.len()).max_by(|&a, &b| scored.value[a].total_cmp(&scored.value[b])).unwrap_or(0))
    }

    /// Step 4: moves each component of a safe first action back towards the proposal as far as the
    /// plan stays safe (bisection on every component at once, each with the others kept), then
    /// takes all moves together if that is safe, else the largest single one.
    fn polish(
        &mut self,
        obs: &[f64],
        proposal: &[f64],
        first: Vec<f64>,
        worst: f64,
        cont: &[f64],
    ) -> Result<(Vec<f64>, f64)> {
        let n = first.len();
        let moving: Vec<usize> = (0..n).filter(|&i| (first[i] - proposal[i]).abs() > 1e-9).collect();
        if moving.is_empty() {
            return Ok((first, worst));
        }
        let mut conts = Plans::default();
        moving.iter().for_each(|_| conts.push(cont.iter().copied()));
        let moved = |i: usize, t: f64| -> Vec<f64> {
            let mut a = first.clone();
            a[i] += t * (proposal[i] - first[i]);
            a
        };
        let (mut lo, mut hi) = (vec![0.0f64; moving.len()], vec![1.0f64; moving.len()]);
        let mut lo_worst = vec![worst; moving.len()];
        for step in 0..=self.config.bisections {
            // The first round tries the proposal's component itself.
            let ts: Vec<f64> =
                (0..moving.len()).map(|k| if step == 0 { 1.0 } else { 0.5 * (lo[k] + hi[k]) }).collect();
            let trial: Vec<f64> = moving.iter().zip(&ts).flat_map(|(&i, &t)| moved(i, t)).collect();
            let w = self.try_first(obs, &trial, &conts)?;
            for k in 0..moving.len() {
                if self.safe(w[k]) {
                    (lo[k], lo_worst[k]) = (ts[k], w[k]);
                } else {
                    hi[k] = ts[k];
                }
            }
            if lo.iter().all(|&l| l == 1.0) {
                break;
            }
        }
        let mut all = first.clone();
        for (k, &i) in moving.iter().enumerate() {
            all[i] += lo[k] * (proposal[i] - first[i]);
        }
        let mut single = Plans::default();
        single.push(cont.iter().copied());
        let w = self.try_first(obs, &all, &single)?;
        if self.safe(w[0]) {
            return Ok((all, w[0]));
        }
        let gain = |k: usize| lo[k] * (proposal[moving[k]] - first[moving[k]]).abs();
        let k = (0..moving.len()).max_by(|&a, &b| gain(a).total_cmp(&gain(b))).unwrap_or(0);
        Ok((moved(moving[k], lo[k]), lo_worst[k]))
    }
}

/// The plans `which` of `plans` (each `len` long), in that order.
fn subset(plans: &Plans, which: impl IntoIterator<Item = usize>, len: usize) -> Plans {
    let mut out = Plans::default();
    for j in which {
        out.push(plans.plan(j, len).iter().copied());
    }
    out
}

/// Each continuation as a whole plan: its first action, and the rest with the last held.
fn as_whole_plans(conts: &Plans, len: usize, n: usize) -> (Plans, Vec<f64>) {
    let mut rest = Plans::default();
    let mut firsts = Vec::with_capacity(conts.count * n);
    for j in 0..conts.count {
        let p = conts.plan(j, len);
        firsts.extend_from_slice(&p[..n]);
        rest.push(p[n..].iter().chain(&p[len - n..]).copied());
    }
    (rest, firsts)
}
