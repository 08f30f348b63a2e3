//! The backup plans the look-ahead filter tries: the previous safe plan shifted by one step,
//! and open-loop plans built from the action box (a grid action held for part of the horizon,
//! then the box centre).

use envs::BoxSpace;

/// Candidate continuations of length `steps` (each `steps x n`, row-major, one after another).
#[derive(Clone, Debug, Default)]
pub(crate) struct Plans {
    /// The plans, `count x steps x n`.
    pub actions: Vec<f64>,
    /// Plans held.
    pub count: usize,
}

impl Plans {
    pub fn clear(&mut self) {
        self.actions.clear();
        self.count = 0;
    }

    /// Plan `i` (`steps x n`).
    pub fn plan(&self, i: usize, len: usize) -> &[f64] {
        &self.actions[i * len..(i + 1) * len]
    }

    pub fn push(&mut self, plan: impl IntoIterator<Item = f64>) {
        self.actions.extend(plan);
        self.count += 1;
    }
}

/// The grid actions of a box: every vertex and edge midpoint (`{low, mid, high}^n`) for up to
/// three dimensions, the centre and the `2n` face centres beyond.
pub(crate) fn grid_actions(space: &BoxSpace) -> Vec<Vec<f64>> {
    let n = space.dim();
    let mid: Vec<f64> = (0..n).map(|i| centre(space, i)).collect();
    let levels = |i: usize| [space.low[i], mid[i], space.high[i]];
    if n <= 3 {
        let mut out = vec![Vec::new()];
        for i in 0..n {
            out = out.into_iter().flat_map(|a| levels(i).map(|l| [a.clone(), vec![l]].concat())).collect();
        }
        return out;
    }
    let mut out = vec![mid.clone()];
    for i in 0..n {
        for l in [space.low[i], space.high[i]] {
            let mut a = mid.clone();
            a[i] = l;
            out.push(a);
        }
    }
    out
}

/// The box centre along `i` (0 where the box holds it, as a "do nothing" action).
pub(crate) fn centre(space: &BoxSpace, i: usize) -> f64 {
    let (lo, hi) = (space.low[i], space.high[i]);
    if lo <= 0.0 && 0.0 <= hi {
        0.0
    } else {
        0.5 * (lo + hi)
    }
}

/// The open-loop backups of `steps` steps: each grid action held for `hold` steps (a few
/// lengths up to the whole plan), then the centre.
pub(crate) fn open_loop(space: &BoxSpace, steps: usize, out: &mut Plans) {
    let n = space.dim();
    let mid: Vec<f64> = (0..n).map(|i| centre(space, i)).collect();
    let mut holds = vec![steps, (2 * steps).div_ceil(3), steps.div_ceil(3)];
    holds.dedup();
    for a in grid_actions(space) {
        for &hold in &holds {
            out.push((0..steps).flat_map(|t| if t < hold { a.clone() } else { mid.clone() }));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_of_a_square_has_nine_actions_and_beyond_three_dimensions_the_faces() {
        let square = BoxSpace::uniform(2, -1.0, 1.0);
        let g = grid_actions(&square);
        assert_eq!(g.len(), 9);
        assert!(g.contains(&vec![0.0, 0.0]) && g.contains(&vec![-1.0, 1.0]));
        assert_eq!(grid_actions(&BoxSpace::uniform(4, -1.0, 1.0)).len(), 9);
        let mut plans = Plans::default();
        open_loop(&square, 6, &mut plans);
        assert_eq!(plans.count, 27);
        assert_eq!(plans.actions.len(), 27 * 6 * 2);
        // The positive box has its centre, not 0, as the resting action.
        assert_eq!(centre(&BoxSpace::uniform(1, 1.0, 3.0), 0), 2.0);
    }
}
