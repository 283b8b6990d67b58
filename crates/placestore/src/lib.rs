// One file: `Store`'s transactions (open, create, append, forget, import) share the connection, its error
// mapping and the schema; the snapshot and the errors have files of their own.
//! # placestore
//!
//! The place library as an embedded SQLite database (rusqlite with SQLite compiled in, so nothing is
//! needed on the machine), for libraries of tens of thousands of grids:
//!
//! - one row per stored grid with its provenance, its block summary for pruning
//!   ([`placelib::GridSummary`]) and the grid in evgrid's binary form; a schema version and an
//!   application id, so that a database of another program or of a newer placelearn is refused;
//! - [`Store::insert`] appends in one transaction, whose cost does not grow with the library; `forget` is
//!   a delete;
//! - WAL journal: readers keep reading a consistent snapshot while a writer trains, writers wait for
//!   each other up to a busy timeout, and crash safety (SIGKILL, power loss with `synchronous = FULL`)
//!   comes from the database, not from our own lock file and rename;
//! - recognition reads only the summaries up front and loads a stored grid when the search visits it
//!   ([`Snapshot::recognize_pruned`]); the full search ([`Snapshot::recognize`]) streams every grid in
//!   batches, so memory is bounded either way.
//!
//! Schema (version 2):
//!
//! ```sql
//! PRAGMA application_id = 0x504C4C42;  -- "PLLB"
//! PRAGMA user_version = 2;
//! CREATE TABLE meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL);   -- next_id
//! CREATE TABLE places (id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE);
//! CREATE TABLE entries (id INTEGER PRIMARY KEY, place INTEGER NOT NULL REFERENCES places(id),
//!     rows INTEGER NOT NULL, cols INTEGER NOT NULL, cell_size_m REAL NOT NULL,
//!     provenance TEXT NOT NULL, summary BLOB NOT NULL, grid BLOB NOT NULL,
//!     summary_crc INTEGER NOT NULL, grid_crc INTEGER NOT NULL);
//! CREATE TABLE search_data (id INTEGER PRIMARY KEY REFERENCES entries(id),
//!     summary_crc INTEGER NOT NULL, lo REAL NOT NULL, hi REAL NOT NULL, crop_crc INTEGER NOT NULL,
//!     summary BLOB NOT NULL, crop BLOB NOT NULL);   -- CRCs of the id (u64 LE), then the blob
//! ```
//!
//! `search_data` holds what a search reads of each grid, apart from the grid itself: its summary (a
//! copy of the one in `entries`) and its LPS ternary crop at the paper's thresholds
//! ([`placelib::LpsCrop`], 2 bits a cell, about 4 KB for a 128 x 128 grid against its 64 KB). The
//! full search under LPS reads these and never the grids: a sixteenth of the bytes and no decoding.
//! (In `entries` the CRCs follow the grid, so reading a summary there walks the grid's overflow
//! pages: the whole file.) It is derived data: a grid without its row there (none is missing unless
//! the table was edited) is read from `entries` instead. Version 1 had no `search_data`; it is still
//! read as it is (from `entries`), and the first write to it (train, forget) fills `search_data` for
//! every stored grid and marks it version 2, in the write's transaction.
//!
//! Calibrations fitted on the library (the open-set model) are kept beside it, each with the
//! library's revision it was fitted at (`"{grids}:{next_id}"`, which every train and forget changes),
//! in a table the first save creates; a library without it (any written before it existed) reads as
//! having no calibration, and older placelearn builds ignore the table:
//!
//! ```sql
//! CREATE TABLE IF NOT EXISTS calibrations (name TEXT PRIMARY KEY, revision TEXT NOT NULL,
//!     value TEXT NOT NULL);
//! ```
//!
//! SQLite keeps no checksum of its pages, so each row carries CRC-32s of its summary and of its grid
//! with its provenance, checked whenever they are read: a flipped bit is an error naming the entry,
//! never a silently different grid.
//!
//! Places keep the order they were first stored in, entries the order of their ids (the order of
//! storage): the full search's tie-breaks are those of [`placelib::PlaceLibrary`].
//!
//! ```
//! use evgrid::{EvidenceGrid, GridGeometry};
//! use placestore::Store;
//! use sensorlog::Provenance;
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("lib.placedb");
//! let g = GridGeometry { rows: 16, cols: 16, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
//! let grid = |v: f64| EvidenceGrid::from_probabilities(g, &[v; 256]);
//! let mut store = Store::open_or_create(&path, Default::default())?;
//! store.insert(vec![("hall".into(), grid(0.9)?, Provenance::new()), ("lab".into(), grid(0.1)?, Provenance::new())])?;
//! let reader = Store::open(&path, Default::default())?;
//! let snapshot = reader.snapshot()?;
//! let r = snapshot.recognize_pruned(&grid(0.1)?, &Default::default(), 1)?;
//! assert_eq!(r.place, "lab");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod calibration;
mod error;
mod reader;
mod snapshot;

pub use calibration::CalibrationUpdate;
pub use error::{Result, StoreError};
pub use reader::Reader;
pub use snapshot::Snapshot;

use error::classify;
use evgrid::EvidenceGrid;
use placelib::{GridSummary, PlaceError, PlaceLibrary};
use rayon::prelude::*;
use rusqlite::{params, Connection, OpenFlags, OptionalExtension, TransactionBehavior};
use sensorlog::Provenance;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `PRAGMA application_id` of a placelearn library ("PLLB").
pub const APPLICATION_ID: i32 = 0x504C_4C42;
/// The schema version this build writes and reads.
pub const SCHEMA_VERSION: i32 = 2;
/// The LPS thresholds `(lo, hi)` the stored crops are cut at (the paper's, those of the default metric).
const CROP_THRESHOLDS: (f64, f64) = placelib::LPS_THRESHOLDS;
/// Stored grids registered per step of the full search.
const STREAM_BATCH: usize = 64;
/// Largest FFT shared by every pair of a many-query search (1 Mi cells, 4 MB a spectrum): grids larger
/// than 512 x 512 cells go in their pairs' own shapes.
const SHARED_SHAPE_CELLS: usize = 1 << 20;

/// How to open a library.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OpenOptions {
    /// How long a writer waits for another one before giving up.
    pub busy_timeout: Duration,
    /// Open for reading only, even when the file could be written ([`Store::open`] does so anyway for
    /// a file it cannot write).
    pub read_only: bool,
}

impl Default for OpenOptions {
    fn default() -> Self {
        Self { busy_timeout: Duration::from_secs(30), read_only: false }
    }
}

/// A placelearn library database.
#[derive(Debug)]
pub struct Store {
    pub(crate) conn: Connection,
    path: PathBuf,
    pub(crate) options: OpenOptions,
}

/// One stored grid's row, without the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct EntryInfo {
    /// Entry id.
    pub id: u64,
    /// Place name.
    pub place: String,
    /// Rows and columns of the grid.
    pub size: (usize, usize),
    /// Where the grid came from.
    pub provenance: Provenance,
}

/// A fault to inject, for the crash tests (built only with the `fault-injection` feature): the process
/// aborts at the named point, as a crash or SIGKILL there would end it.
#[cfg(feature = "fault-injection")]
fn fault(point: &str) {
    if std::env::var_os("PLACELEARN_FAULT").is_some_and(|v| v == point) {
        std::process::abort();
    }
}

#[cfg(not(feature = "fault-injection"))]
fn fault(_point: &str) {}

/// Whether the bytes at the start of `path` are a version-1 library file's (`.placelib`, read by
/// [`placelib::PlaceLibrary::from_bytes`]).
pub fn is_version_1_file(path: &Path) -> bool {
    is_legacy(path)
}

fn is_legacy(path: &Path) -> bool {
    use std::io::Read;
    // Only a regular file is opened to look (opening a FIFO would block).
    if !std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
        return false;
    }
    let mut head = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok()
        && &head == placelib::LIBRARY_MAGIC
}

/// Whether `path` can be opened for writing (false on a read-only file system, even for root).
fn writable(path: &Path) -> bool {
    std::fs::OpenOptions::new().write(true).open(path).is_ok()
}

impl Store {
    /// Opens an existing library for reading (and for [`Store::insert`] and the forgets if the file is
    /// writable and [`OpenOptions::read_only`] is not set).
    ///
    /// A reader who cannot write the file reads it by SQLite's rules for read-only WAL readers: it sees
    /// the last commit, including those still in a writer's `-wal` journal (a writer that is training
    /// now, or one that was killed), through the `-shm` index. Only when SQLite cannot open it so (no
    /// `-shm` and a folder this user cannot write) is the file read as immutable, and then only if no
    /// journal holds commits the file lacks; otherwise [`StoreError::JournalUnreadable`] says what
    /// access is needed. (Immutable reading of a library another process was writing gave false
    /// corruption and stale grids.)
    pub fn open(path: &Path, options: OpenOptions) -> Result<Self> {
        if !path.exists() {
            return Err(StoreError::Missing);
        }
        if is_legacy(path) {
            return Err(StoreError::LegacyFile);
        }
        // A file this user cannot read is said so, not as SQLite's "unable to open database file".
        if let Err(e) = std::fs::File::open(path) {
            return Err(StoreError::Io { what: "opening the library", source: e });
        }
        if !options.read_only && writable(path) {
            let conn = Connection::open_with_flags(
                path,
                OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
            )
            .map_err(|e| classify(e, &options))?;
            return Self::opened(conn, path, options);
        }
        let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let first = Connection::open_with_flags(path, flags)
            .map_err(|e| classify(e, &options))
            .and_then(|conn| Self::opened(conn, path, options));
        match first {
            Ok(store) => Ok(store),
            // Refusals about the file itself stand; what else fails is SQLite unable to set up a
            // read-only WAL reader here.
            Err(e @ (StoreError::NotOurs(_) | StoreError::NewerSchema { .. })) => Err(e),
            Err(e) => {
                let journal = journal_path(path);
                // A journal of its 32-byte header alone holds no commit (a writer killed before one).
                if std::fs::metadata(&journal).is_ok_and(|m| m.len() > WAL_HEADER_BYTES) {
                    return Err(StoreError::JournalUnreadable { journal, why: e.to_string() });
                }
                // No journal: the file holds every commit, and it is read as it is.
                let uri = format!("file:{}?immutable=1", uri_path(path));
                let conn = Connection::open_with_flags(uri, flags | OpenFlags::SQLITE_OPEN_URI)
                    .map_err(|e| classify(e, &options))?;
                Self::opened(conn, path, options)
            }
        }
    }

    /// A store over a connection just opened: configured and its header checked.
    fn opened(conn: Connection, path: &Path, options: OpenOptions) -> Result<Self> {
        let store = Self { conn, path: path.to_path_buf(), options };
        store.configure()?;
        match store.check_header()? {
            true => Ok(store),
            false => Err(StoreError::NotOurs("an empty database".into())),
        }
    }

    /// Opens a library for writing, creating it (and its schema) if the file does not exist. A new
    /// library is made under a temporary name beside `path` and linked into place whole, so that a file
    /// at `path` is always a complete library or someone else's: writers racing to create one all end
    /// up in the same, and an existing empty file is refused rather than taken over.
    pub fn open_or_create(path: &Path, options: OpenOptions) -> Result<Self> {
        if is_legacy(path) {
            return Err(StoreError::LegacyFile);
        }
        if std::fs::symlink_metadata(path).is_err() {
            // Another process may link its new library first: then both use that one.
            Self::create_beside(path, options, |_| Ok(()), true)?;
        }
        if !writable(path) {
            return Err(StoreError::ReadOnly);
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| classify(e, &options))?;
        let store = Self { conn, path: path.to_path_buf(), options };
        store.configure()?;
        match store.check_header()? {
            true => Ok(store),
            false => Err(StoreError::NotOurs("an empty file".into())),
        }
    }

    /// Creates a new library at `path` holding a copy of `lib` (one read from a version-1 file), with its
    /// places, ids, order and id counter; refuses a `path` that exists. Made under a temporary name and
    /// linked into place whole: an interrupted import leaves nothing at `path`.
    pub fn create_from(path: &Path, lib: &PlaceLibrary, options: OpenOptions) -> Result<()> {
        if std::fs::symlink_metadata(path).is_ok() {
            return Err(StoreError::Exists);
        }
        Self::create_beside(path, options, |s| s.import(lib).map(drop), false)
    }

    /// Creates a library at a temporary name in `path`'s folder, fills it, and links it to `path`; when
    /// `path` appeared meanwhile, that is fine if `shared`, else [`StoreError::Exists`].
    fn create_beside(
        path: &Path,
        options: OpenOptions,
        fill: impl FnOnce(&mut Store) -> Result<()>,
        shared: bool,
    ) -> Result<()> {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let io = |e: std::io::Error| match e.kind() {
            std::io::ErrorKind::ReadOnlyFilesystem => StoreError::ReadOnly,
            // No library is there yet to be read-only: the folder is what this user cannot write.
            std::io::ErrorKind::PermissionDenied => {
                StoreError::Io { what: "creating the library: its folder cannot be written", source: e }
            }
            std::io::ErrorKind::StorageFull => StoreError::DiskFull,
            _ => StoreError::Io { what: "creating the library", source: e },
        };
        let tmp = tempfile::Builder::new().prefix(".placelearn-new-library.").tempdir_in(dir).map_err(io)?;
        let staged = tmp.path().join("library.placedb");
        {
            let conn = Connection::open_with_flags(
                &staged,
                OpenFlags::SQLITE_OPEN_READ_WRITE
                    | OpenFlags::SQLITE_OPEN_CREATE
                    | OpenFlags::SQLITE_OPEN_NO_MUTEX,
            )
            .map_err(|e| classify(e, &options))?;
            let mut store = Self { conn, path: staged.clone(), options };
            store.configure()?;
            store.create_schema()?;
            fill(&mut store)?;
            // Closed here: the WAL is checkpointed into the file and removed.
        }
        match std::fs::hard_link(&staged, path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && shared => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(StoreError::Exists),
            Err(e) => Err(io(e)),
        }
    }

    /// The library's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self, e: rusqlite::Error) -> StoreError {
        classify(e, &self.options)
    }

    fn configure(&self) -> Result<()> {
        self.conn.busy_timeout(self.options.busy_timeout).map_err(|e| self.err(e))?;
        // A commit is on disk when it returns (WAL fsynced), not only safe from a crash of the process.
        self.conn.pragma_update(None, "synchronous", "FULL").map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Checks the application id and schema version: `Ok(false)` for a database that is still empty
    /// (no tables, no id), ours to create.
    fn check_header(&self) -> Result<bool> {
        let q = |pragma: &str| -> Result<i32> {
            self.conn.pragma_query_value(None, pragma, |r| r.get(0)).map_err(|e| self.err(e))
        };
        let app = q("application_id")?;
        let version = q("user_version")?;
        if app == 0 && version == 0 {
            let tables: i64 = self
                .conn
                .query_row("SELECT count(*) FROM sqlite_master", [], |r| r.get(0))
                .map_err(|e| self.err(e))?;
            if tables == 0 {
                return Ok(false);
            }
        }
        if app != APPLICATION_ID {
            return Err(StoreError::NotOurs(format!(
                "an SQLite database of another application (application id {app:#x})"
            )));
        }
        if version > SCHEMA_VERSION {
            return Err(StoreError::NewerSchema { found: version, supported: SCHEMA_VERSION });
        }
        if version < 1 {
            return Err(StoreError::NotOurs(format!("schema version {version}")));
        }
        self.check_objects()?;
        Ok(true)
    }

    /// Refuses a database holding anything our schema does not: a trigger would run inside our own
    /// writes (one in a doctored library deleted grids at every `train`), a view or another table is
    /// not ours to keep. Reading `sqlite_master` costs microseconds whatever the library's size.
    fn check_objects(&self) -> Result<()> {
        const OURS: [(&str, &str); 6] = [
            ("table", "meta"),
            ("table", "places"),
            ("table", "entries"),
            ("table", "calibrations"),
            ("table", "search_data"),
            ("index", "entries_by_place"),
        ];
        let mut stmt = self.conn.prepare("SELECT type, name FROM sqlite_master").map_err(|e| self.err(e))?;
        let objects = stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))
            .map_err(|e| self.err(e))?;
        for o in objects {
            let (kind, name) = o.map_err(|e| self.err(e))?;
            // SQLite's own indexes of UNIQUE and PRIMARY KEY columns.
            let auto = kind == "index" && name.starts_with("sqlite_autoindex_");
            if !auto && !OURS.iter().any(|(k, n)| *k == kind && *n == name) {
                return Err(StoreError::NotOurs(format!(
                    "a library with a {kind} {} that placelearn does not make",
                    placelib::shown_name(&name)
                )));
            }
        }
        Ok(())
    }

    /// Writes the schema into a new, empty database (one no other process can see yet).
    fn create_schema(&mut self) -> Result<()> {
        // WAL: readers beside a writer. Set outside the transaction (it cannot change inside one).
        self.conn.pragma_update(None, "journal_mode", "WAL").map_err(|e| self.err(e))?;
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|e| classify(e, &self.options))?;
        tx.execute_batch(&format!(
            "PRAGMA application_id = {APPLICATION_ID};
             PRAGMA user_version = {SCHEMA_VERSION};
             CREATE TABLE meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL);
             INSERT INTO meta VALUES ('next_id', 0);
             CREATE TABLE places (id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE);
             CREATE TABLE entries (
                 id INTEGER PRIMARY KEY,
                 place INTEGER NOT NULL REFERENCES places(id),
                 rows INTEGER NOT NULL,
                 cols INTEGER NOT NULL,
                 cell_size_m REAL NOT NULL,
                 provenance TEXT NOT NULL,
                 summary BLOB NOT NULL,
                 grid BLOB NOT NULL,
                 summary_crc INTEGER NOT NULL,
                 grid_crc INTEGER NOT NULL);
             CREATE INDEX entries_by_place ON entries(place);
             {SEARCH_TABLE}"
        ))
        .map_err(|e| classify(e, &self.options))?;
        tx.commit().map_err(|e| classify(e, &self.options))?;
        self.check_header()?;
        Ok(())
    }

    /// The library's schema version (`PRAGMA user_version`): 1 until its first write by this build.
    pub fn schema_version(&self) -> Result<i32> {
        self.conn.pragma_query_value(None, "user_version", |r| r.get(0)).map_err(|e| self.err(e))
    }

    /// Number of stored grids.
    pub fn len(&self) -> Result<usize> {
        let n: i64 =
            self.conn.query_row("SELECT count(*) FROM entries", [], |r| r.get(0)).map_err(|e| self.err(e))?;
        Ok(n as usize)
    }

    /// Whether no grid is stored.
    pub fn is_empty(&self) -> Result<bool> {
        Ok(self.len()? == 0)
    }

    /// Place names with their grid counts, in the order first stored.
    pub fn counts(&self) -> Result<Vec<(String, usize)>> {
        let mut st = self
            .conn
            .prepare("SELECT p.name, (SELECT count(*) FROM entries e WHERE e.place = p.id) FROM places p ORDER BY p.id")
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)? as usize)))
            .map_err(|e| self.err(e))?;
        let counts: Vec<(String, usize)> = rows.collect::<rusqlite::Result<_>>().map_err(|e| self.err(e))?;
        // A name another program wrote must not reach a terminal as escape sequences.
        for (name, _) in &counts {
            placelib::check_stored_name(name)?;
        }
        Ok(counts)
    }

    /// The cell size of the stored grids (`None` while empty).
    pub fn cell_size_m(&self) -> Result<Option<f64>> {
        self.conn
            .query_row("SELECT cell_size_m FROM entries ORDER BY id LIMIT 1", [], |r| r.get(0))
            .optional()
            .map_err(|e| self.err(e))
    }

    /// The id the next stored grid gets (ids are never reused).
    pub fn next_id(&self) -> Result<u64> {
        let n: i64 = self
            .conn
            .query_row("SELECT value FROM meta WHERE key = 'next_id'", [], |r| r.get(0))
            .map_err(|e| self.err(e))?;
        Ok(n as u64)
    }

    /// Every entry without its grid, in storage order (only those of `place` when given).
    pub fn entries(&self, place: Option<&str>) -> Result<Vec<EntryInfo>> {
        let mut st = self
            .conn
            .prepare(
                "SELECT e.id, p.name, e.rows, e.cols, e.provenance FROM entries e JOIN places p ON p.id = e.place
                 WHERE ?1 IS NULL OR p.name = ?1 ORDER BY e.id",
            )
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![place], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, i64>(2)?,
                    r.get::<_, i64>(3)?,
                    r.get::<_, String>(4)?,
                ))
            })
            .map_err(|e| self.err(e))?;
        let mut out = Vec::new();
        for row in rows {
            let (id, place, rows, cols, prov) = row.map_err(|e| self.err(e))?;
            placelib::check_stored_name(&place)?;
            let provenance = Provenance::from_json_text(&prov)
                .map_err(|e| StoreError::Damaged { id: id as u64, why: e.to_string() })?;
            out.push(EntryInfo { id: id as u64, place, size: (rows as usize, cols as usize), provenance });
        }
        Ok(out)
    }

    /// Stores labelled grids, all in one transaction (all or none); returns their ids. Every grid must
    /// share the library's cell size; a new place name is checked ([`placelib::check_place_name`]).
    pub fn insert(&mut self, grids: Vec<(String, EvidenceGrid, Provenance)>) -> Result<Vec<u64>> {
        // Everything that can be computed outside the lock is.
        let rows: Vec<_> = grids
            .into_par_iter()
            .map(|(place, grid, prov)| {
                let summary = GridSummary::of(&grid).to_bytes();
                let bytes = evgrid::io::to_binary(&grid);
                let crop = crop_bytes(&grid)?;
                Ok((
                    place,
                    grid.rows(),
                    grid.cols(),
                    grid.cell_size_m(),
                    prov.to_json_text(),
                    summary,
                    bytes,
                    crop,
                ))
            })
            .collect::<Result<_>>()?;
        let options = self.options;
        let e = move |e: rusqlite::Error| classify(e, &options);
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).map_err(e)?;
        upgrade(&tx, &options)?;
        let mut cell: Option<f64> = tx
            .query_row("SELECT cell_size_m FROM entries ORDER BY id LIMIT 1", [], |r| r.get(0))
            .optional()
            .map_err(e)?;
        let mut next: i64 =
            tx.query_row("SELECT value FROM meta WHERE key = 'next_id'", [], |r| r.get(0)).map_err(e)?;
        let mut ids = Vec::with_capacity(rows.len());
        {
            let mut find = tx.prepare_cached("SELECT id FROM places WHERE name = ?1").map_err(e)?;
            let mut add_place = tx.prepare_cached("INSERT INTO places (name) VALUES (?1)").map_err(e)?;
            let mut add = tx
                .prepare_cached(
                    "INSERT INTO entries (id, place, rows, cols, cell_size_m, provenance, summary, grid, summary_crc, grid_crc)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                )
                .map_err(e)?;
            let mut add_crop = tx.prepare_cached(ADD_SEARCH).map_err(e)?;
            for (place, r, c, cs, prov, summary, bytes, crop) in rows {
                let (scrc, gcrc) = (crc32fast::hash(&summary), grid_crc(&bytes, &prov));
                if let Some(stored) = cell {
                    if (stored - cs).abs() > 1e-9 * stored {
                        return Err(PlaceError::CellSizeMismatch { query_m: cs, stored_m: stored }.into());
                    }
                }
                cell = Some(cs);
                let pid: i64 = match find.query_row(params![place], |r| r.get(0)).optional().map_err(e)? {
                    Some(p) => p,
                    None => {
                        placelib::check_place_name(&place)?;
                        add_place.execute(params![place]).map_err(e)?;
                        tx.last_insert_rowid()
                    }
                };
                add.execute(params![next, pid, r as i64, c as i64, cs, prov, summary, bytes, scrc, gcrc])
                    .map_err(e)?;
                add_crop.execute(search_params(next, &summary, &crop)).map_err(e)?;
                ids.push(next as u64);
                next += 1;
            }
        }
        tx.execute("UPDATE meta SET value = ?1 WHERE key = 'next_id'", params![next]).map_err(e)?;
        fault("before-commit");
        tx.commit().map_err(e)?;
        fault("after-commit");
        Ok(ids)
    }

    /// Removes every grid of a place and the place; returns how many grids.
    pub fn forget_place(&mut self, name: &str) -> Result<usize> {
        let options = self.options;
        let e = move |e: rusqlite::Error| classify(e, &options);
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).map_err(e)?;
        upgrade(&tx, &options)?;
        let pid: Option<i64> = tx
            .query_row("SELECT id FROM places WHERE name = ?1", params![name], |r| r.get(0))
            .optional()
            .map_err(e)?;
        let Some(pid) = pid else {
            let known: Vec<String> = {
                let mut st = tx.prepare("SELECT name FROM places ORDER BY id").map_err(e)?;
                let names =
                    st.query_map([], |r| r.get(0)).map_err(e)?.collect::<rusqlite::Result<_>>().map_err(e)?;
                names
            };
            // A line, not a page: the first few names, then how many more.
            const SHOWN: usize = 10;
            let mut listed = known.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(", ");
            if known.len() > SHOWN {
                listed.push_str(&format!(", ... ({} more)", known.len() - SHOWN));
            }
            return Err(PlaceError::UnknownPlace {
                place: placelib::shown_name(name),
                known: if known.is_empty() { "none".into() } else { listed },
            }
            .into());
        };
        tx.execute(
            "DELETE FROM search_data WHERE id IN (SELECT id FROM entries WHERE place = ?1)",
            params![pid],
        )
        .map_err(e)?;
        let n = tx.execute("DELETE FROM entries WHERE place = ?1", params![pid]).map_err(e)?;
        tx.execute("DELETE FROM places WHERE id = ?1", params![pid]).map_err(e)?;
        tx.commit().map_err(e)?;
        Ok(n)
    }

    /// Removes one grid (its place stays, even when it has no grid left).
    pub fn forget_entry(&mut self, id: u64) -> Result<()> {
        let options = self.options;
        let e = move |e: rusqlite::Error| classify(e, &options);
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).map_err(e)?;
        upgrade(&tx, &options)?;
        tx.execute("DELETE FROM search_data WHERE id = ?1", params![id as i64]).map_err(e)?;
        let n = tx.execute("DELETE FROM entries WHERE id = ?1", params![id as i64]).map_err(e)?;
        if n == 0 {
            return Err(PlaceError::UnknownEntry { id }.into());
        }
        tx.commit().map_err(e)?;
        Ok(())
    }

    /// Copies a library held in memory into this empty store, keeping its places, ids, order and id
    /// counter, in one transaction.
    fn import(&mut self, lib: &PlaceLibrary) -> Result<usize> {
        if !self.is_empty()? || !self.counts()?.is_empty() {
            return Err(StoreError::NotEmpty);
        }
        let options = self.options;
        let e = move |e: rusqlite::Error| classify(e, &options);
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).map_err(e)?;
        {
            let mut add_place = tx.prepare("INSERT INTO places (id, name) VALUES (?1, ?2)").map_err(e)?;
            for (i, p) in lib.places().iter().enumerate() {
                add_place.execute(params![i as i64, p]).map_err(e)?;
            }
            let mut add = tx
                .prepare(
                    "INSERT INTO entries (id, place, rows, cols, cell_size_m, provenance, summary, grid, summary_crc, grid_crc)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                )
                .map_err(e)?;
            let mut add_crop = tx.prepare(ADD_SEARCH).map_err(e)?;
            let mut last: Option<u64> = None;
            for en in lib.entries() {
                if let Some(previous) = last.filter(|&l| en.id <= l) {
                    return Err(StoreError::OutOfOrder { id: en.id, previous });
                }
                last = Some(en.id);
                let g = en.grid();
                let (prov, summary, bytes) =
                    (en.provenance.to_json_text(), en.summary().to_bytes(), evgrid::io::to_binary(g));
                let (scrc, gcrc) = (crc32fast::hash(&summary), grid_crc(&bytes, &prov));
                add.execute(params![
                    en.id as i64,
                    en.place as i64,
                    g.rows() as i64,
                    g.cols() as i64,
                    g.cell_size_m(),
                    prov,
                    summary,
                    bytes,
                    scrc,
                    gcrc
                ])
                .map_err(e)?;
                add_crop.execute(search_params(en.id as i64, &summary, &crop_bytes(g)?)).map_err(e)?;
            }
        }
        let next = lib.next_id().max(lib.entries().iter().map(|e| e.id + 1).max().unwrap_or(0));
        tx.execute("UPDATE meta SET value = ?1 WHERE key = 'next_id'", params![next as i64]).map_err(e)?;
        tx.commit().map_err(e)?;
        Ok(lib.len())
    }

    /// Where a stored grid came from.
    pub fn provenance(&self, id: u64) -> Result<Provenance> {
        let text: Option<String> = self
            .conn
            .query_row("SELECT provenance FROM entries WHERE id = ?1", params![id as i64], |r| r.get(0))
            .optional()
            .map_err(|e| self.err(e))?;
        let text = text.ok_or(PlaceError::UnknownEntry { id })?;
        Provenance::from_json_text(&text).map_err(|e| StoreError::Damaged { id, why: e.to_string() })
    }

    /// Stores calibration `name` (any text, JSON by convention) as fitted at library revision
    /// `revision` ([`Snapshot::revision`] of the snapshot it was fitted on), replacing an older one.
    pub fn save_calibration(&mut self, name: &str, revision: &str, value: &str) -> Result<()> {
        let e = |e| classify(e, &self.options);
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).map_err(e)?;
        put_calibration(&tx, name, revision, value).map_err(e)?;
        tx.commit().map_err(e)
    }

    /// Starts a read snapshot: the places and every stored grid's summary are read now, grids when they
    /// are visited; a writer's later commits are not seen by it.
    pub fn snapshot(&self) -> Result<Snapshot<'_>> {
        self.conn.execute_batch("BEGIN DEFERRED").map_err(|e| self.err(e))?;
        Snapshot::take(self).inspect_err(|_| {
            // The snapshot was not made, so nothing will end the transaction but this.
            self.conn.execute_batch("ROLLBACK").ok();
        })
    }
}

/// The table of what a search reads of each stored grid (schema version 2).
const SEARCH_TABLE: &str = "CREATE TABLE search_data (id INTEGER PRIMARY KEY REFERENCES entries(id), \
    summary_crc INTEGER NOT NULL, lo REAL NOT NULL, hi REAL NOT NULL, crop_crc INTEGER NOT NULL, \
    summary BLOB NOT NULL, crop BLOB NOT NULL);";
/// Adds one grid's row: [`search_params`].
const ADD_SEARCH: &str = "INSERT INTO search_data (id, summary_crc, lo, hi, crop_crc, summary, crop) \
    VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)";

/// A grid's LPS crop at [`CROP_THRESHOLDS`], in bytes.
fn crop_bytes(grid: &EvidenceGrid) -> Result<Vec<u8>> {
    let (lo, hi) = CROP_THRESHOLDS;
    Ok(placelib::PreparedGrid::new(grid.clone()).lps_crop(placelib::Metric::Lps { lo, hi })?.to_bytes())
}

/// The parameters of [`ADD_SEARCH`] for grid `id`.
fn search_params<'a>(id: i64, summary: &'a [u8], crop: &'a [u8]) -> impl rusqlite::Params + 'a {
    let crc = |b: &[u8]| i64::from(id_crc(id as u64, b));
    (id, crc(summary), CROP_THRESHOLDS.0, CROP_THRESHOLDS.1, crc(crop), summary, crop)
}

/// The CRC-32 of grid `id` (u64, little-endian) then `bytes`: the checksums of `search_data`, which
/// also tell a row holding another grid's blob (two rows' crops swapped) from its own.
pub(crate) fn id_crc(id: u64, bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&id.to_le_bytes());
    h.update(bytes);
    h.finalize()
}

/// Brings a version-1 library to version 2 inside a write transaction: `search_data`, filled from every
/// stored grid (each read, CRC-checked and decoded once, one at a time). `search_data` is derived data,
/// so it is also made again when a version-2 library lacks it, and a version-1 library's leftover one
/// is replaced. A damaged grid gets no row (a search then reads the grid, and says it is damaged), so
/// that it can still be forgotten.
fn upgrade(tx: &rusqlite::Transaction<'_>, options: &OpenOptions) -> Result<()> {
    let e = |e: rusqlite::Error| classify(e, options);
    let version: i32 = tx.pragma_query_value(None, "user_version", |r| r.get(0)).map_err(e)?;
    let table: i64 = tx
        .query_row(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'search_data'",
            [],
            |r| r.get(0),
        )
        .map_err(e)?;
    if version >= 2 && table > 0 {
        return Ok(());
    }
    tx.execute_batch("DROP TABLE IF EXISTS search_data;").map_err(e)?;
    tx.execute_batch(SEARCH_TABLE).map_err(e)?;
    {
        let mut st = tx
            .prepare("SELECT id, summary, summary_crc, grid, provenance, grid_crc FROM entries ORDER BY id")
            .map_err(e)?;
        let mut add = tx.prepare(ADD_SEARCH).map_err(e)?;
        let mut rows = st.query([]).map_err(e)?;
        while let Some(r) = rows.next().map_err(e)? {
            let id: i64 = r.get(0).map_err(e)?;
            let (summary, scrc): (Vec<u8>, i64) = (r.get(1).map_err(e)?, r.get(2).map_err(e)?);
            let (bytes, prov, gcrc): (Vec<u8>, String, i64) =
                (r.get(3).map_err(e)?, r.get(4).map_err(e)?, r.get(5).map_err(e)?);
            let intact =
                i64::from(crc32fast::hash(&summary)) == scrc && i64::from(grid_crc(&bytes, &prov)) == gcrc;
            let Some(g) = intact.then(|| evgrid::io::from_binary(&bytes).ok()).flatten() else { continue };
            add.execute(search_params(id, &summary, &crop_bytes(&g)?)).map_err(e)?;
        }
    }
    tx.pragma_update(None, "user_version", SCHEMA_VERSION).map_err(e)?;
    Ok(())
}

/// A library's revision: `"{grids}:{next_id}"`, which every train and forget changes.
pub(crate) fn revision(grids: u64, next_id: u64) -> String {
    format!("{grids}:{next_id}")
}

/// Stores calibration `name` inside `tx`, creating the table the first time.
pub(crate) fn put_calibration(
    tx: &rusqlite::Transaction<'_>,
    name: &str,
    revision: &str,
    value: &str,
) -> rusqlite::Result<()> {
    tx.execute_batch(
        "CREATE TABLE IF NOT EXISTS calibrations (name TEXT PRIMARY KEY, revision TEXT NOT NULL, value TEXT NOT NULL);",
    )?;
    tx.execute("INSERT OR REPLACE INTO calibrations VALUES (?1, ?2, ?3)", params![name, revision, value])?;
    Ok(())
}

/// The CRC-32 of a row's grid bytes and provenance text.
pub(crate) fn grid_crc(grid: &[u8], provenance: &str) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(grid);
    h.update(provenance.as_bytes());
    h.finalize()
}

/// Checks a stored CRC.
pub(crate) fn check_crc(id: u64, what: &str, stored: i64, computed: u32) -> Result<()> {
    if stored != i64::from(computed) {
        return Err(StoreError::Damaged {
            id,
            why: format!("its {what} checksum does not match (stored {stored:08x}, computed {computed:08x})"),
        });
    }
    Ok(())
}

/// Bytes of a WAL journal's header: a longer journal holds frames, which may be commits.
const WAL_HEADER_BYTES: u64 = 32;

/// The WAL journal beside a library: its path with `-wal` appended.
fn journal_path(path: &Path) -> PathBuf {
    let mut os = path.as_os_str().to_owned();
    os.push("-wal");
    PathBuf::from(os)
}

/// `path` as the path part of an SQLite URI.
pub(crate) fn uri_path(path: &Path) -> String {
    let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = String::new();
    for b in abs.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"/-_.~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}
