//! [`Reader`]: an owned, refreshable view of a library for a process that learns and recognises over
//! and over (a robot): the places and every grid's summary stay in memory between queries, and each
//! snapshot reads only what changed since the last one (the grids a train appended; everything again
//! only after a forget).

use crate::snapshot::{read_summaries, Entry};
use crate::{OpenOptions, Result, Snapshot, Store};
use std::path::Path;
use std::sync::{Arc, Mutex};

/// What a [`Reader`] holds between snapshots.
#[derive(Debug)]
struct Cache {
    places: Arc<Vec<String>>,
    entries: Arc<Vec<Entry>>,
    /// The library's revision they are of.
    revision: String,
}

/// An owned reader of a library: open it once, take a [`Snapshot`] per query (or per group of
/// queries, one at a time: a snapshot is a read transaction of the reader's connection, so a second
/// one while the first is alive is an error). Between snapshots it holds no read transaction, so
/// writers' checkpoints are not held up.
///
/// ```
/// use evgrid::{EvidenceGrid, GridGeometry};
/// use placestore::{Reader, Store};
/// use sensorlog::Provenance;
///
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("lib.placedb");
/// let g = GridGeometry { rows: 16, cols: 16, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
/// let grid = |v: f64| EvidenceGrid::from_probabilities(g, &[v; 256]);
/// let mut store = Store::open_or_create(&path, Default::default())?;
/// store.insert(vec![("hall".into(), grid(0.9)?, Provenance::new())])?;
/// let reader = Reader::open(&path, Default::default())?;
/// assert_eq!(reader.snapshot()?.len(), 1);
/// store.insert(vec![("lab".into(), grid(0.1)?, Provenance::new())])?;
/// let snapshot = reader.snapshot()?; // reads the one new grid's summary, not both
/// assert_eq!(snapshot.places(), ["hall", "lab"]);
/// assert_eq!(snapshot.recognize_pruned(&grid(0.1)?, &Default::default(), 1)?.place, "lab");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct Reader {
    store: Store,
    state: Mutex<State>,
}

/// The cache and the count of summaries read.
#[derive(Debug, Default)]
struct State {
    cache: Option<Cache>,
    /// Summaries read from the database in all (for tests and diagnostics).
    summaries_read: u64,
}

impl Reader {
    /// Opens the library at `path` for reading (as [`Store::open`]).
    pub fn open(path: &Path, options: OpenOptions) -> Result<Self> {
        Ok(Self::over(Store::open(path, options)?))
    }

    /// A reader over a library already open.
    pub fn over(store: Store) -> Self {
        Self { store, state: Mutex::new(State::default()) }
    }

    /// The library it reads.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// A consistent snapshot of the library as it is now: a read transaction, over the cached places
    /// and summaries brought up to date inside it.
    pub fn snapshot(&self) -> Result<Snapshot<'_>> {
        self.store.conn.execute_batch("BEGIN DEFERRED").map_err(|e| self.store.err(e))?;
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let snap = state.refresh(&self.store).and_then(|()| {
            let cache = state.cache.as_ref().ok_or(crate::StoreError::Missing)?;
            Snapshot::over(&self.store, Arc::clone(&cache.places), Arc::clone(&cache.entries))
        });
        if snap.is_err() {
            // No snapshot was made, so nothing else will end the transaction.
            self.store.conn.execute_batch("ROLLBACK").ok();
        }
        snap
    }

    /// Summaries read from the database since the reader was opened.
    pub fn summaries_read(&self) -> u64 {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).summaries_read
    }
}

impl State {
    /// Brings the cache up to date inside the caller's read transaction: nothing to read while the
    /// revision is unchanged, the new grids when only grids were added, everything after a forget.
    fn refresh(&mut self, store: &Store) -> Result<()> {
        let count = store.len()?;
        let revision = format!("{count}:{}", store.next_id()?);
        if self.cache.as_ref().is_some_and(|c| c.revision == revision) {
            return Ok(());
        }
        // The first id not cached (`None`: nothing cached, everything to read).
        let from = self.cache.as_ref().and_then(|c| c.entries.last()).map(|e| e.0 + 1);
        let (places, new) = read_summaries(store, from.unwrap_or(0))?;
        self.summaries_read += new.len() as u64;
        let entries = match self.cache.take() {
            // Only appended when the counts add up: every cached grid is still there.
            Some(mut c) if from.is_some() && c.entries.len() + new.len() == count => {
                // A copy only while a snapshot still holds the old entries.
                Arc::make_mut(&mut c.entries).extend(new);
                c.entries
            }
            // A forget: everything again.
            Some(_) if from.is_some() => {
                let (_, all) = read_summaries(store, 0)?;
                self.summaries_read += all.len() as u64;
                Arc::new(all)
            }
            _ => Arc::new(new),
        };
        self.cache = Some(Cache { places: Arc::new(places), entries, revision });
        Ok(())
    }
}
