//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong while reading or writing sensor data and its files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// A parameter outside its valid range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What the valid range is.
        reason: String,
    },
    /// An input file that is not a regular file, or larger than its limit.
    #[error("{}: {reason}", path.display())]
    Input {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A map_server YAML file that cannot be understood.
    #[error("map file {path}: {}{reason}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    MapYaml {
        /// The file.
        path: PathBuf,
        /// 1-based line, when the problem is on one.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// An image that cannot be decoded or has the wrong shape.
    #[error("image {path}: {reason}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An MCAP file that could not be written or read.
    #[error("MCAP: {0}")]
    Mcap(String),
    /// A CDR message that is malformed.
    #[error("CDR message on {topic}: {reason}")]
    Cdr {
        /// The topic the message came from.
        topic: String,
        /// What is wrong.
        reason: String,
    },
    /// A malformed CARMEN log line (line 0: the file as a whole).
    #[error("CARMEN log {}{reason}", if *line > 0 { format!("line {line}: ") } else { String::new() })]
    Carmen {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Provenance that does not read as the typed record.
    #[error("provenance: {0}")]
    Provenance(String),
    /// A log that decodes but does not make sense as a sensor log.
    #[error("sensor log: {0}")]
    Log(String),
}

impl From<mcap::McapError> for LogError {
    fn from(e: mcap::McapError) -> Self {
        LogError::Mcap(e.to_string())
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = LogError> = std::result::Result<T, E>;

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> LogError {
    LogError::InvalidParameter { name, value: shown_value(value.to_string()), reason: reason.into() }
}

/// A value as an error message shows it: a number that would print with more than 16 characters
/// (`1e300` prints 301 digits) in exponent form, anything else as it is.
pub fn shown_value(text: String) -> String {
    match text.parse::<f64>() {
        Ok(v) if text.len() > 16 && v.is_finite() => format!("{v:e}"),
        _ => text,
    }
}
