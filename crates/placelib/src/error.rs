//! The crate's error type.

/// Everything that can go wrong with registration, libraries and recognition.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlaceError {
    /// Two grids with different cell sizes cannot be registered.
    #[error("cell sizes differ: query {query_m} m, stored {stored_m} m")]
    CellSizeMismatch {
        /// Query cell size, metres.
        query_m: f64,
        /// Stored cell size, metres.
        stored_m: f64,
    },
    /// Two grids whose shapes are too different to register by FFT (a tall one against a wide one).
    #[error(
        "grids of {} x {} and {} x {} cells are too different in shape to register: their correlation needs {cells} FFT cells, over the limit of {limit}",
        query.0, query.1, stored.0, stored.1
    )]
    PairTooLarge {
        /// Query crop, rows x columns.
        query: (usize, usize),
        /// Stored crop, rows x columns.
        stored: (usize, usize),
        /// FFT cells the pair needs.
        cells: usize,
        /// The limit.
        limit: usize,
    },
    /// Recognition against a library with no grids.
    #[error("the library is empty: train it with some grids first")]
    EmptyLibrary,
    /// A place name the library does not have.
    #[error("no place {place} in the library (places: {known})")]
    UnknownPlace {
        /// The name asked for.
        place: String,
        /// The names there are.
        known: String,
    },
    /// No entry with that id.
    #[error("no entry {id} in the library")]
    UnknownEntry {
        /// The id.
        id: u64,
    },
    /// A stored grid without a pose where every grid needs one (place maps, the particle filter).
    #[error("entry {id} (place {place}) has no pose: place maps need every stored grid's pose in the route's frame")]
    NoPose {
        /// The grid's id.
        id: u64,
        /// Its place's name.
        place: String,
    },
    /// A grid whose frame is turned against the session's (place maps and the particle filter need
    /// compass grids: heading 0).
    #[error(
        "{what} heads {heading_rad} rad: place maps need compass grids (heading 0, the fixed frame's axes)"
    )]
    NotCompass {
        /// Which grid.
        what: String,
        /// Its heading.
        heading_rad: f64,
    },
    /// A parameter outside its range.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// The valid range.
        reason: String,
    },
    /// A library file that is not one.
    #[error("not a placelearn library: {0}")]
    WrongFormat(String),
    /// A library file from a newer version.
    #[error("library file version {found} is newer than this build reads ({supported}); upgrade placelearn")]
    UnsupportedVersion {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// A library file whose checksum does not match.
    #[error("library checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupt or truncated")]
    Checksum {
        /// Stored CRC-32.
        stored: u32,
        /// Computed CRC-32.
        computed: u32,
    },
    /// A library file that ends early or has inconsistent sizes.
    #[error("library file is malformed: {0}")]
    Malformed(String),
    /// A stored grid prepared from its LPS crop alone ([`crate::PreparedGrid::from_lps_crop`]) asked for
    /// what needs its cells.
    #[error("a grid read as its LPS crop at thresholds {}, {} cannot be registered with {wanted}: it needs the whole grid", held.0, held.1)]
    OnlyLpsCrop {
        /// What was asked for.
        wanted: String,
        /// The crop's thresholds.
        held: (f64, f64),
    },
    /// A grid problem.
    #[error(transparent)]
    Grid(#[from] evgrid::GridError),
}

impl PlaceError {
    /// [`PlaceError::InvalidParameter`] with the value shown as [`sensorlog::shown_value`] shows it (for
    /// the crates above this one too, whose parameters are checked alike).
    pub fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> PlaceError {
        PlaceError::InvalidParameter {
            name,
            value: sensorlog::shown_value(value.to_string()),
            reason: reason.into(),
        }
    }
}

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> PlaceError {
    PlaceError::invalid(name, value, reason)
}

/// Shorthand for results of this crate.
pub type Result<T, E = PlaceError> = std::result::Result<T, E>;
