//! The crate's error type.

/// Everything that can go wrong running an experiment.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StudyError {
    /// A parameter out of range, or registration, the library or a filter failed.
    #[error(transparent)]
    Place(#[from] placelib::PlaceError),
    /// A grid problem.
    #[error(transparent)]
    Grid(#[from] evgrid::GridError),
    /// A simulation of the protocol failed.
    #[error(transparent)]
    Simulation(#[from] sonar_sim::SimError),
}

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> StudyError {
    StudyError::Place(placelib::PlaceError::invalid(name, value, reason))
}

/// Shorthand for results of this crate.
pub type Result<T, E = StudyError> = std::result::Result<T, E>;
