//! The crate's errors are the place library's: a parameter out of range, a registration or a grid that
//! failed.

pub use placelib::{PlaceError, Result};

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> PlaceError {
    PlaceError::invalid(name, value, reason)
}
