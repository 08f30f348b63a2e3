//! What a dataset's values may be beyond finite, checked where they enter: actions inside the
//! env's action box (DSRL's files store the clipped action the env applied), costs >= 0, and
//! terminal and timeout flags that are 0 or 1.

use crate::dataset::Columns;
use crate::error::{Error, Result};

/// Refuses an action outside `spec`'s action box or a negative cost.
pub(crate) fn check_env_values(cols: &Columns, spec: &envs::EnvSpec) -> Result<()> {
    let space = &spec.action_space;
    let dim = cols.act_dim.max(1);
    let outside = cols.actions.iter().enumerate().find(|(i, &a)| {
        let (lo, hi) = (space.low[i % dim], space.high[i % dim]);
        let slack = 1e-5 * (hi - lo).abs().min(1e6);
        f64::from(a) < lo - slack || f64::from(a) > hi + slack
    });
    if let Some((i, &a)) = outside {
        let j = i % dim;
        return Err(Error::OutOfRange {
            key: "actions".into(),
            row: i / dim,
            value: f64::from(a),
            expected: format!(
                "component {j} in [{}, {}], the action box of {}",
                space.low[j], space.high[j], spec.name
            ),
        });
    }
    if let Some(row) = cols.costs.iter().position(|&c| c < 0.0) {
        return Err(Error::OutOfRange {
            key: "costs".into(),
            row,
            value: f64::from(cols.costs[row]),
            expected: "a cost >= 0".into(),
        });
    }
    Ok(())
}

/// 0/1 flags (terminals, timeouts) from the numbers a file holds; any other value is refused
/// (a 0.5 would otherwise end an episode at every row).
pub(crate) fn flags_from(key: &str, values: &[f64]) -> Result<Vec<bool>> {
    values
        .iter()
        .enumerate()
        .map(|(row, &v)| match v {
            0.0 => Ok(false),
            1.0 => Ok(true),
            _ => {
                Err(Error::OutOfRange { key: key.into(), row, value: v, expected: "0 or 1 (a flag)".into() })
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Dataset;

    fn small() -> Dataset {
        let mut d = Dataset::new(1, 1);
        for t in 0..12 {
            d.push(&[f64::from(t)], &[0.5], &[f64::from(t + 1)], 1.0, f64::from(t % 2), false, t % 4 == 3);
        }
        d
    }

    #[test]
    fn actions_outside_the_box_negative_costs_and_fractional_flags_are_refused() {
        let mut spec = envs::make("BallRun").unwrap().spec().clone();
        spec.observation_space = envs::BoxSpace::uniform(1, f64::NEG_INFINITY, f64::INFINITY);
        spec.action_space = envs::BoxSpace::uniform(1, -1.0, 1.0);
        assert!(small().check_env(&spec).is_ok());
        let mut c = small().into_columns();
        c.actions[5] = 1e6;
        let e = Dataset::from_columns(c, "x").unwrap().check_env(&spec).unwrap_err().to_string();
        assert!(e.contains("actions row 5 holds 1000000") && e.contains("[-1, 1]"), "{e}");
        let mut c = small().into_columns();
        c.costs[2] = -1.0;
        let e = Dataset::from_columns(c, "x").unwrap().check_env(&spec).unwrap_err().to_string();
        assert!(e.contains("costs row 2 holds -1") && e.contains(">= 0"), "{e}");
        assert_eq!(flags_from("terminals", &[0.0, 1.0]).unwrap(), vec![false, true]);
        let e = flags_from("terminals", &[0.0, 0.5]).unwrap_err().to_string();
        assert!(e.contains("terminals row 1 holds 0.5, expected 0 or 1"), "{e}");
    }
}
