//! The crate's error type.

/// Everything that can go wrong while building worlds or simulating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A world name that is neither built in nor a map file.
    #[error("unknown world '{name}' (known: {known})")]
    UnknownWorld {
        /// The name asked for.
        name: String,
        /// The names that exist.
        known: String,
    },
    /// A place name that the world does not have.
    #[error("world '{world}' has no place {place:?} (places: {known})")]
    UnknownPlace {
        /// The world.
        world: String,
        /// The place asked for.
        place: String,
        /// The places that exist.
        known: String,
    },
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
    /// Rejection sampling found no pose in the place that keeps clear of walls.
    #[error("place '{place}' has no free pose with {clearance_m} m clearance after {attempts} attempts")]
    NoFreePose {
        /// The place.
        place: String,
        /// The clearance asked for, metres.
        clearance_m: f64,
        /// How many poses were tried.
        attempts: usize,
    },
    /// Sensor data or a map file that cannot be read (from [`sensorlog`]).
    #[error(transparent)]
    Sensor(#[from] sensorlog::LogError),
}

/// Shorthand for results of this crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> SimError {
    SimError::InvalidParameter {
        name,
        value: sensorlog::shown_value(value.to_string()),
        reason: reason.into(),
    }
}
