//! The one error type of the `baselines` crate.

/// Everything that can go wrong while preparing data, training or loading a baseline.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
    /// The data cannot train this baseline (no rewards, no costs, no trajectory under the
    /// threshold, ...).
    #[error("data: {0}")]
    Data(String),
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
    /// A checkpoint is malformed, of another algorithm, or for other dimensions.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file.
        path: String,
        /// What does not match.
        message: String,
    },
    /// An error of the `nn` core.
    #[error(transparent)]
    Nn(#[from] nn::Error),
    /// An error of the `datasets` crate.
    #[error(transparent)]
    Datasets(#[from] datasets::Error),
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, Error>;
