//! The one error type of the `nn` crate.

/// What can go wrong in `nn`.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Error {
    /// A buffer has the wrong number of elements.
    #[error("{what} has {found} elements, expected {expected}")]
    Shape {
        /// Which buffer.
        what: &'static str,
        /// Expected element count.
        expected: usize,
        /// Element count passed.
        found: usize,
    },
    /// A safetensors file is malformed, of another format, or does not fit the model.
    #[error("{0}")]
    Checkpoint(String),
    /// Reading or writing a file failed.
    #[error("i/o: {0}")]
    Io(String),
    /// A named parameter does not exist in the model.
    #[error("no parameter named {0:?} in the model")]
    UnknownParam(String),
    /// An operation the network's layers do not support.
    #[error("{0} is not supported")]
    Unsupported(&'static str),
    /// A size or index outside its allowed range.
    #[error("{0}")]
    Config(String),
}

/// Shorthand for results in this crate.
pub type Result<T> = std::result::Result<T, Error>;
