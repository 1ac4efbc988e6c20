//! The library's one error type. Each variant carries what the caller may act on (the
//! parameter, the value and the range or count it must have); its text is one line meant for the
//! user, and only the command line and the node turn it into text.

use std::fmt;

use crate::modes::ModeError;
use crate::rotation::RotationError;
use crate::solver::OptionError;

/// Why the library refused an input or could not give a result.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// The mechanism file is not valid YAML or does not follow the schema.
    Parse(String),
    /// The mechanism described is not valid (names, topology, values).
    Model(crate::model::ModelError),
    /// A parameter name that is not `JOINT.FIELD`.
    NotAParameter(String),
    /// No joint named `joint` (in the parameter `text`).
    UnknownJoint {
        /// The joint's name as given.
        joint: String,
        /// The whole parameter name.
        text: String,
    },
    /// No field named `field` (in the parameter `text`).
    UnknownField {
        /// The field's name as given.
        field: String,
        /// The whole parameter name.
        text: String,
    },
    /// `q` of a joint without coordinates: a cut joint (`cut`) or a fixed one.
    NoCoordinates {
        /// The joint.
        joint: String,
        /// Whether it is cut (else fixed).
        cut: bool,
    },
    /// A value of `parameter` is NaN or infinite.
    NotFinite {
        /// `JOINT.FIELD`.
        parameter: String,
    },
    /// `parameter` takes `expected` values and was given `given`.
    Count {
        /// `JOINT.FIELD`.
        parameter: String,
        /// How many it takes.
        expected: usize,
        /// How many it was given.
        given: usize,
    },
    /// The values of the frame `parameter` are not a rotation.
    Rotation {
        /// `JOINT.frame_parent` or `JOINT.frame_child`.
        parameter: String,
        /// What is wrong with them.
        error: RotationError,
    },
    /// More than `limit` changes or free entries in one request.
    TooManyEntries {
        /// [`MAX_CHANGES`](crate::params::MAX_CHANGES).
        limit: usize,
    },
    /// `parameter` is set twice in one request.
    SetTwice {
        /// `JOINT.FIELD`.
        parameter: String,
    },
    /// A design or an export the request asks for cannot be written (why).
    Request(String),
    /// A solver option out of its range.
    Option(OptionError),
    /// The assembly modes cannot be counted.
    Modes(ModeError),
    /// Mode `mode` was asked of a design that has `count`.
    NoSuchMode {
        /// The mode asked for (from 1).
        mode: usize,
        /// How many the design has.
        count: f64,
    },
    /// The search for the modes that number mode `mode` ran out of time after `starts` of `of`.
    ModesOutOfTime {
        /// The mode asked for (from 1).
        mode: usize,
        /// Starts made.
        starts: usize,
        /// Starts the search would have made.
        of: usize,
    },
    /// A result could not be carried back to the start's design to compare their modes: the
    /// solve back stopped after `iterations` at `residual_norm` (its message).
    NotCarriedBack {
        /// Newton iterations of the solve back.
        iterations: usize,
        /// `||Phi||` where it stopped.
        residual_norm: f64,
        /// Its report's message.
        message: String,
    },
    /// Reading or writing a file failed.
    Io(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Parse(m) => write!(f, "mechanism file: {m}"),
            Error::Model(m) => write!(f, "mechanism: {m}"),
            Error::NotAParameter(s) => write!(f, "request: '{s}' is not JOINT.FIELD"),
            Error::UnknownJoint { joint, text } => write!(f, "request: unknown joint '{joint}' in '{text}'"),
            Error::UnknownField { field, text } => {
                write!(
                    f,
                    "request: unknown field '{field}' in '{text}' (q, s_parent, s_child, frame_parent or frame_child)"
                )
            }
            Error::NoCoordinates { joint, cut } => {
                write!(f, "request: joint {joint} {} and has no coordinates", if *cut { "is cut" } else { "is fixed" })
            }
            Error::NotFinite { parameter } => write!(f, "request: {parameter}: values must be finite"),
            Error::Count { parameter, expected, given } => {
                write!(f, "request: {parameter}: needs {expected} values, {given} given")
            }
            Error::Rotation { parameter, error } => write!(f, "request: {parameter}: {error}"),
            Error::TooManyEntries { limit } => {
                write!(f, "request: at most {limit} changes and free entries per request")
            }
            Error::SetTwice { parameter } => write!(f, "request: {parameter} is set twice"),
            Error::Request(m) => write!(f, "request: {m}"),
            Error::Option(e) => write!(f, "{e}"),
            Error::Modes(e) => write!(f, "{e}"),
            Error::NoSuchMode { mode, count } => {
                write!(f, "mode {mode}: the start has {count} assembly mode(s) (numbered from 1, nearest first)")
            }
            Error::ModesOutOfTime { mode, starts, of } => {
                write!(f, "mode {mode}: out of time after {starts} of {of} starts of the search for the start's modes")
            }
            Error::NotCarriedBack { message, .. } => {
                write!(f, "the way back to the start's design did not close: {message}")
            }
            Error::Io(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<OptionError> for Error {
    fn from(e: OptionError) -> Error {
        Error::Option(e)
    }
}

impl From<crate::model::ModelError> for Error {
    fn from(e: crate::model::ModelError) -> Error {
        Error::Model(e)
    }
}

impl From<ModeError> for Error {
    fn from(e: ModeError) -> Error {
        Error::Modes(e)
    }
}

/// A result whose error is [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
