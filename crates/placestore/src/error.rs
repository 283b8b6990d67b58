//! The crate's error type.

use crate::OpenOptions;
use crate::PlaceError;
use rusqlite::ErrorCode;

/// Everything that can go wrong with a stored library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    /// No library at the path.
    #[error("no library there")]
    Missing,
    /// A file that is not a placelearn library database.
    #[error("not a placelearn library: {0}")]
    NotOurs(String),
    /// A version-1 library file (`.placelib`, written before the database).
    #[error(
        "a version-1 library file (written before libraries became databases), which a database import reads"
    )]
    LegacyFile,
    /// A library of a newer schema.
    #[error(
        "library schema version {found} is newer than this build reads ({supported}); upgrade placelearn"
    )]
    NewerSchema {
        /// Version in the database.
        found: i32,
        /// Version this build reads.
        supported: i32,
    },
    /// Another writer held the library longer than the busy timeout.
    #[error("the library is locked by another process (waited {waited_ms} ms); nothing was changed")]
    Busy {
        /// How long we waited, milliseconds.
        waited_ms: u128,
    },
    /// The file or its directory cannot be written.
    #[error("the library is read-only; nothing was changed")]
    ReadOnly,
    /// A reader without write access cannot read the commits a writer's journal holds.
    #[error(
        "the library's journal {} holds changes not yet in the library file, and this user cannot open it to read them ({why}): read with write access to the library's folder, or once the writer has closed the library",
        journal.display()
    )]
    JournalUnreadable {
        /// The `-wal` file.
        journal: std::path::PathBuf,
        /// What SQLite said.
        why: String,
    },
    /// A new library's path is taken.
    #[error("the path exists: a new library needs a path that does not")]
    Exists,
    /// The disk filled up during a change, which was rolled back.
    #[error("the disk is full; nothing of this change was stored")]
    DiskFull,
    /// A stored row that does not decode.
    #[error("stored entry {id} is damaged: {why}")]
    Damaged {
        /// Entry id.
        id: u64,
        /// What is wrong.
        why: String,
    },
    /// A library problem (names, cell sizes, recognition).
    #[error(transparent)]
    Place(#[from] PlaceError),
    /// A version-1 library imported into a database that already holds grids.
    #[error("importing needs an empty library")]
    NotEmpty,
    /// A version-1 library whose entry ids are not in storage order (the database keeps entries in
    /// id order).
    #[error(
        "entry ids are not in storage order ({id} after {previous}): the database keeps entries in id order"
    )]
    OutOfOrder {
        /// The entry out of order.
        id: u64,
        /// The entry before it.
        previous: u64,
    },
    /// The file system refused a new library's temporary folder or its link into place.
    #[error("{what}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file system's error.
        #[source]
        source: std::io::Error,
    },
    /// Any other database error, as SQLite gave it.
    #[error("database error")]
    Sqlite(#[source] rusqlite::Error),
}

/// Shorthand for results of this crate.
pub type Result<T, E = StoreError> = std::result::Result<T, E>;

pub(crate) fn classify(e: rusqlite::Error, options: &OpenOptions) -> StoreError {
    if let rusqlite::Error::SqliteFailure(f, _) = &e {
        return match f.code {
            ErrorCode::DatabaseBusy | ErrorCode::DatabaseLocked => {
                StoreError::Busy { waited_ms: options.busy_timeout.as_millis() }
            }
            ErrorCode::ReadOnly => StoreError::ReadOnly,
            ErrorCode::DiskFull => StoreError::DiskFull,
            ErrorCode::NotADatabase => StoreError::NotOurs("not an SQLite database".into()),
            ErrorCode::DatabaseCorrupt => StoreError::NotOurs("the database is corrupt".into()),
            _ => StoreError::Sqlite(e),
        };
    }
    StoreError::Sqlite(e)
}
