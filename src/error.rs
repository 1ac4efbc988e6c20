//! The library's one error type. Each variant says which entrance refused the input; the text is
//! one line meant for the user.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// The mechanism file is not valid YAML or does not follow the schema.
    Parse(String),
    /// The mechanism described is not valid (names, topology, values).
    Model(String),
    /// A design change or a list of free unknowns is not valid for this mechanism.
    Request(String),
    /// Reading or writing a file failed.
    Io(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Parse(m) => write!(f, "mechanism file: {m}"),
            Error::Model(m) => write!(f, "mechanism: {m}"),
            Error::Request(m) => write!(f, "request: {m}"),
            Error::Io(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;
