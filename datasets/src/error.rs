//! The one error type of the `datasets` crate.

/// Everything that can go wrong while building, loading or saving a dataset.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A required key is absent from a file.
    #[error("{path}: missing key {key:?} (a DSRL dataset has observations, next_observations, actions, rewards, costs, terminals, timeouts)")]
    MissingKey {
        /// The file.
        path: String,
        /// The key that is missing.
        key: String,
    },
    /// Arrays of one dataset disagree on the number of transitions.
    #[error("{key} has {found} rows, expected {expected} (the number of rows of observations)")]
    RaggedLength {
        /// The offending key.
        key: String,
        /// Rows of `observations`.
        expected: usize,
        /// Rows of this key.
        found: usize,
    },
    /// An array has a shape the format does not allow (wrong rank, wrong width).
    #[error("{key} has shape {found:?}, expected {expected}")]
    BadShape {
        /// The offending key.
        key: String,
        /// What the format expects, in words.
        expected: String,
        /// The shape found.
        found: Vec<usize>,
    },
    /// Observations do not have the dimension of the environment they are used with.
    #[error("{key} has {found} columns but {env} observations have {expected}")]
    ObsDim {
        /// The offending key.
        key: String,
        /// The environment.
        env: String,
        /// Its observation dimension.
        expected: usize,
        /// The width found.
        found: usize,
    },
    /// Actions do not have the dimension of the environment they are used with.
    #[error("actions have {found} columns but {env} actions have {expected}")]
    ActionDim {
        /// The environment.
        env: String,
        /// Its action dimension.
        expected: usize,
        /// The width found.
        found: usize,
    },
    /// A value is NaN or infinite.
    #[error("{key} row {row} holds {value}, expected finite numbers only")]
    NonFinite {
        /// The offending key.
        key: String,
        /// First row with a non-finite value.
        row: usize,
        /// The value.
        value: f32,
    },
    /// A value outside what the key can hold (an action outside the env's box, a negative
    /// cost, a flag that is neither 0 nor 1).
    #[error("{key} row {row} holds {value}, expected {expected}")]
    OutOfRange {
        /// The offending key.
        key: String,
        /// First row with such a value.
        row: usize,
        /// The value.
        value: f64,
        /// What the key holds.
        expected: String,
    },
    /// A key holds a data type the format does not allow.
    #[error("{key} has dtype {found}, expected {expected}")]
    BadDtype {
        /// The offending key.
        key: String,
        /// What the format expects.
        expected: String,
        /// The dtype found.
        found: String,
    },
    /// The dataset holds no transitions.
    #[error("{0}: the dataset is empty (0 transitions)")]
    Empty(String),
    /// The file is not a readable HDF5 or NPZ file (truncated, corrupt, another format).
    #[error("{path}: not a readable {format} file ({message})")]
    Corrupt {
        /// The file.
        path: String,
        /// The expected format.
        format: &'static str,
        /// What the decoder reported.
        message: String,
    },
    /// Two datasets that are combined have different observation or action widths.
    #[error("cannot combine datasets of widths (obs {left_obs}, action {left_act}) and (obs {right_obs}, action {right_act})")]
    Mismatch {
        /// Observation width of the first.
        left_obs: usize,
        /// Action width of the first.
        left_act: usize,
        /// Observation width of the second.
        right_obs: usize,
        /// Action width of the second.
        right_act: usize,
    },
    /// An argument is out of its range (fractions, counts, discount factors).
    #[error("invalid argument: {0}")]
    Invalid(String),
    /// An I/O error on a path.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// An error from the environment (stepping, binding a task).
    #[error(transparent)]
    Env(#[from] envs::Error),
}

impl Error {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Error::Io { path: path.display().to_string(), cause: source }
    }
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, Error>;

impl From<jobkit::Error> for Error {
    fn from(e: jobkit::Error) -> Self {
        Error::Io { path: e.path, cause: e.cause }
    }
}
