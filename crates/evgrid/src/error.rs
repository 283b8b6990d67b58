//! The crate's error type.

/// Everything that can go wrong with grids and grid files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GridError {
    /// A probability outside [0, 1] or NaN.
    #[error("probability {value} at cell {index} is not a number in [0, 1]")]
    BadProbability {
        /// Row-major cell index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A log-odds value that is NaN.
    #[error("log-odds at cell {index} is NaN")]
    NanLogOdds {
        /// Row-major cell index.
        index: usize,
    },
    /// Declared sizes that do not match the data.
    #[error("grid declares {rows} x {cols} = {expected} cells but holds {got}")]
    SizeMismatch {
        /// Declared rows.
        rows: u64,
        /// Declared columns.
        cols: u64,
        /// rows * cols.
        expected: u64,
        /// Values present.
        got: u64,
    },
    /// Sizes beyond the limit, rejected before allocating.
    #[error("grid of {rows} x {cols} cells exceeds the limit of {limit} cells")]
    TooLarge {
        /// Rows.
        rows: u64,
        /// Columns.
        cols: u64,
        /// The limit.
        limit: u64,
    },
    /// A grid too large because of one reading far from the rest (a garbage echo, a wrong max range).
    #[error(
        "{error}: scan {scan} (stamp {stamp_ns} ns) reading {reading} (range {range_m:.1} m) reaches {reach_m:.1} m from the first scan"
    )]
    ReadingTooFar {
        /// The size error.
        error: Box<GridError>,
        /// Index of the scan among those given.
        scan: usize,
        /// Its stamp.
        stamp_ns: u64,
        /// Index of the reading within the scan.
        reading: usize,
        /// Its range, metres.
        range_m: f64,
        /// How far its evidence reaches from the grid frame's origin, metres.
        reach_m: f64,
    },
    /// Zero rows or columns.
    #[error("grid has no cells ({rows} x {cols})")]
    Empty {
        /// Rows.
        rows: u64,
        /// Columns.
        cols: u64,
    },
    /// A parameter outside its range.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// The value, printed.
        value: String,
        /// The valid range.
        reason: String,
    },
    /// A grid file of another format.
    #[error("not a placelearn grid file: {0}")]
    WrongFormat(String),
    /// A grid file of a version this build cannot read.
    #[error("unsupported grid file version {found} (this build reads version {supported})")]
    UnsupportedVersion {
        /// The version in the file.
        found: u64,
        /// The version we read.
        supported: u64,
    },
    /// A binary grid whose checksum does not match.
    #[error(
        "grid file checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupt"
    )]
    Checksum {
        /// Stored CRC-32.
        stored: u32,
        /// Computed CRC-32.
        computed: u32,
    },
    /// Malformed JSON.
    #[error("grid JSON: {0}")]
    Json(String),
    /// A binary grid shorter than its header says.
    #[error("binary grid truncated: {0}")]
    Truncated(String),
    /// Writing a file format of `sensorlog` failed.
    #[error(transparent)]
    Sensor(#[from] sensorlog::LogError),
    /// No scans to build from.
    #[error("no scans to build a grid from")]
    NoScans,
}

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> GridError {
    GridError::InvalidParameter {
        name,
        value: sensorlog::shown_value(value.to_string()),
        reason: reason.into(),
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = GridError> = std::result::Result<T, E>;
