//! The one error type of the `envs` crate.

/// Everything that can go wrong in `envs`: bad actions, bad task definitions, unknown names.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Error {
    /// The action vector has the wrong length for the environment.
    #[error("action has {found} components, the environment expects {expected}")]
    ActionDim {
        /// Length of the action space.
        expected: usize,
        /// Length that was passed.
        found: usize,
    },
    /// An action component is NaN or infinite (clipping cannot repair it).
    #[error("action component {index} is {value}, expected a finite number")]
    NonFiniteAction {
        /// Index of the offending component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// An observation passed to a state-setting hook has the wrong length or is not finite.
    #[error("observation has {found} components, the environment expects {expected} finite values")]
    ObservationDim {
        /// Length of the observation space.
        expected: usize,
        /// Length that was passed.
        found: usize,
    },
    /// An observation passed to a state-setting hook does not encode a valid state.
    #[error("observation: {0}")]
    InvalidObservation(String),
    /// `step` was called before the first `reset`.
    #[error("step called before reset: call reset(seed) first")]
    NotReset,
    /// `step` was called after the episode ended (terminated or truncated).
    #[error("step called after the episode ended at step {steps}: call reset first")]
    EpisodeOver {
        /// Number of steps the episode had.
        steps: usize,
    },
    /// The Gymnasium bridge failed: the child could not start, died, hung, raised, or replied
    /// with something unexpected.
    #[error("Gymnasium bridge for {id}: {what}")]
    Bridge {
        /// The Gymnasium id.
        id: String,
        /// What went wrong, with what was expected and found.
        what: String,
    },
    /// A setting read from the environment (`FBSAFE_GYM_TIMEOUT`, ...) is not a value it takes.
    #[error("{name} {value:?}: expected {expected}")]
    Setting {
        /// The variable.
        name: String,
        /// What it holds.
        value: String,
        /// What it takes.
        expected: String,
    },
    /// No built-in environment has this name.
    #[error("unknown environment {name:?}; known environments: {known}")]
    UnknownEnv {
        /// The name that was asked for.
        name: String,
        /// Comma-separated list of the known names.
        known: String,
    },
    /// A task function refers to something the environment does not have.
    #[error("task function {what} is not available for {env}: {why}")]
    TaskUnavailable {
        /// Which part of the task definition.
        what: String,
        /// The environment it was bound to.
        env: String,
        /// Why it cannot be evaluated.
        why: String,
    },
    /// A task function is malformed (e.g. vectors of the wrong length, empty composition).
    #[error("invalid task function: {0}")]
    InvalidTask(String),
    /// A policy could not choose an action (a model's shape error, a NaN it produced, ...).
    #[error("policy: {0}")]
    Policy(String),
    /// A recording of the real simulator (a fidelity CSV) could not be read or parsed.
    #[error("recording {path}: {message}")]
    Recording {
        /// Path of the file.
        path: String,
        /// What went wrong, with the line.
        message: String,
    },
    /// A task file could not be read or parsed.
    #[error("task file {path}: {message}")]
    TaskFile {
        /// Path of the file.
        path: String,
        /// What went wrong, with line and column where the parser gives them.
        message: String,
    },
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, Error>;
