//! The one error type of `fb-core`.

/// Everything that can go wrong while training, loading or using a representation.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// An input has the wrong size.
    #[error("{what}: expected {expected} values, found {found}")]
    Shape {
        /// What was passed.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Found length.
        found: usize,
    },
    /// A checkpoint does not fit the environment, the dataset or this version.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file.
        path: String,
        /// What does not match.
        message: String,
    },
    /// Training diverged (a loss became NaN or infinite).
    #[error("training diverged at update {step}: {what} is {value}")]
    Diverged {
        /// The update.
        step: u64,
        /// The loss term.
        what: &'static str,
        /// Its value.
        value: f32,
    },
    /// An I/O error on a path.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// An error of the `nn` core.
    #[error(transparent)]
    Nn(#[from] nn::Error),
    /// An error of the `datasets` crate.
    #[error(transparent)]
    Data(#[from] datasets::Error),
    /// An error of the `envs` crate.
    #[error(transparent)]
    Env(#[from] envs::Error),
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, Error>;
