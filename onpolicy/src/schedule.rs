//! The cost limit over training: fixed, or DSRL's `cost_limit_scheduler` (linear from `start` to
//! `end` between two epochs, constant outside).

use serde::{Deserialize, Serialize};

use crate::error::{param, Result};

/// The cost limit the multiplier steers towards, as a function of the epoch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum CostSchedule {
    /// The same limit throughout.
    Fixed(f64),
    /// DSRL: `start` until `epoch_start`, linear to `end` at `epoch_end`, `end` afterwards.
    Linear {
        /// Limit at the start.
        start: f64,
        /// Limit at the end.
        end: f64,
        /// Epoch where the ramp starts.
        epoch_start: usize,
        /// Epoch where it ends.
        epoch_end: usize,
    },
}

impl CostSchedule {
    /// Checks the limits are finite and non-negative and the ramp is ordered.
    pub fn check(&self) -> Result<()> {
        let limit_ok = |v: f64| v.is_finite() && v >= 0.0;
        match *self {
            CostSchedule::Fixed(v) if !limit_ok(v) => Err(param("cost-limit", v, "a finite limit >= 0")),
            CostSchedule::Linear { start, end, .. } if !limit_ok(start) || !limit_ok(end) => {
                Err(param("cost-limit", format!("{start} -> {end}"), "finite limits >= 0"))
            }
            CostSchedule::Linear { epoch_start, epoch_end, .. } if epoch_end <= epoch_start => Err(param(
                "cost-ramp",
                format!("epochs {epoch_start} -> {epoch_end}"),
                "the ramp's end epoch must come after its start",
            )),
            _ => Ok(()),
        }
    }

    /// The limit after `epoch` epochs (DSRL updates it at the end of each epoch).
    pub fn at(&self, epoch: usize) -> f64 {
        match *self {
            CostSchedule::Fixed(v) => v,
            CostSchedule::Linear { start, end, epoch_start, epoch_end } => {
                let x = epoch.saturating_sub(epoch_start).min(epoch_end - epoch_start) as f64;
                start - x * (start - end) / (epoch_end - epoch_start) as f64
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dsrl_ramp() {
        let s = CostSchedule::Linear { start: 5.0, end: 100.0, epoch_start: 100, epoch_end: 900 };
        assert_eq!(s.at(0), 5.0);
        assert_eq!(s.at(100), 5.0);
        assert!((s.at(500) - 52.5).abs() < 1e-12);
        assert_eq!(s.at(900), 100.0);
        assert_eq!(s.at(5000), 100.0);
        assert!(CostSchedule::Fixed(-1.0).check().is_err());
        assert!(CostSchedule::Linear { start: 5.0, end: 1.0, epoch_start: 3, epoch_end: 3 }.check().is_err());
    }
}
