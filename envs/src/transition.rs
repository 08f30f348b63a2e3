//! A transition (s, a, s') as the task functions and the safety layers see it.

/// A transition (s, a, s') as raw observation and action slices.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// Observation before the step.
    pub obs: &'a [f64],
    /// Action taken (clipped into the action space when evaluated).
    pub action: &'a [f64],
    /// Observation after the step.
    pub next_obs: &'a [f64],
}
