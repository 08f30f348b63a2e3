//! The one error type of the `onpolicy` crate.

/// What can go wrong while configuring or training an online agent.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter outside its allowed range (checked before any work starts).
    #[error("{name} = {value}: {allowed}")]
    Param {
        /// The parameter's name, as the CLI spells it.
        name: &'static str,
        /// The value given.
        value: String,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// A network operation failed (a shape mismatch: a bug or a wrong checkpoint).
    #[error(transparent)]
    Nn(#[from] nn::Error),
    /// The environment refused a step.
    #[error(transparent)]
    Env(#[from] envs::Error),
    /// A dataset operation failed.
    #[error(transparent)]
    Data(#[from] datasets::Error),
    /// Training produced a non-finite number (a diverged run).
    #[error("{0} is not finite: the run diverged")]
    NonFinite(&'static str),
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, Error>;

/// A [`Error::Param`] for `name = value`.
pub(crate) fn param(name: &'static str, value: impl std::fmt::Display, allowed: &'static str) -> Error {
    Error::Param { name, value: value.to_string(), allowed }
}
