//! The one error type of `safety-layer`.

/// Everything that can go wrong while fitting a cost model or filtering an action.
#[derive(Debug, thiserror::Error)]
pub enum Error {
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
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
    /// A cost-model file is malformed or of another kind.
    #[error("cost-model file {0}")]
    File(String),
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
