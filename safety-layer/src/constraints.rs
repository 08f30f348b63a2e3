//! Constraint transformations for the layer.

use envs::{Constraint, TaskFn};

/// The velocity-aware form of a constraint: every position primitive `p_axis` becomes
/// `p_axis + tau v_axis`, the position predicted `tau` seconds ahead.
///
/// Position constraints have relative degree 2: one action step moves the position by only
/// `~a dt^2`, so near the boundary the linearised set of a one-step model is often empty and the
/// layer acts too late. The predicted position responds to the action through the velocity, one
/// step earlier.
pub fn velocity_aware(constraint: &Constraint, tau: f64) -> Constraint {
    match constraint {
        Constraint::Bound { signal, bound } => {
            Constraint::Bound { signal: ahead(signal, tau), bound: *bound }
        }
        Constraint::All { of } => Constraint::All { of: of.iter().map(|c| velocity_aware(c, tau)).collect() },
        Constraint::Any { of } => Constraint::Any { of: of.iter().map(|c| velocity_aware(c, tau)).collect() },
    }
}

fn ahead(f: &TaskFn, tau: f64) -> TaskFn {
    let all = |v: &[TaskFn]| v.iter().map(|x| ahead(x, tau)).collect::<Vec<_>>();
    match f {
        TaskFn::Position { axis } => TaskFn::Sum {
            terms: vec![TaskFn::Position { axis: *axis }, TaskFn::Velocity { axis: *axis }.scaled(tau)],
        },
        TaskFn::Sum { terms } => TaskFn::Sum { terms: all(terms) },
        TaskFn::Max { of } => TaskFn::Max { of: all(of) },
        TaskFn::Min { of } => TaskFn::Min { of: all(of) },
        TaskFn::Scale { factor, of } => TaskFn::Scale { factor: *factor, of: Box::new(ahead(of, tau)) },
        TaskFn::Abs { of } => TaskFn::Abs { of: Box::new(ahead(of, tau)) },
        other => other.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_look_ahead_and_other_signals_stay() {
        let c = Constraint::All {
            of: vec![TaskFn::Position { axis: 1 }.abs().at_most(2.0), TaskFn::Speed.at_most(2.5)],
        };
        let env = envs::make("BallRun").unwrap();
        let bound = velocity_aware(&c, 0.5).bind(env.spec()).unwrap();
        // y = 1, v_y = 2: |y + 0.5 v_y| = 2; speed 2.
        let obs = [0.0, 0.1, 0.0, 0.4, 0.0, 0.0, 0.0];
        let t = envs::Transition { obs: &obs, action: &[0.0, 0.0], next_obs: &obs };
        let s = bound.signals(&t);
        assert!((s[0] - 2.0).abs() < 1e-12 && (s[1] - 2.0).abs() < 1e-12, "{s:?}");
    }
}
