//! The open-set calibration kept with the library: [`Store::update_calibration`] brings the stored
//! sample book ([`placelib::runtime::SampleBook`]) up to the library as it is and stores it with the
//! calibration it gives, so that recognition reads a current calibration instead of fitting one.

use crate::error::{classify, Result};
use crate::{put_calibration, Store};
use placelib::runtime::{BookUpdate, SampleBook, BOOK_NAME, CALIBRATION_NAME};
use placelib::RecognizeConfig;
use rusqlite::TransactionBehavior;

/// What [`Store::update_calibration`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalibrationUpdate {
    /// The registrations it made.
    pub cost: BookUpdate,
    /// The library had no usable book: one was made from scratch (every sample grid searched).
    pub fresh: bool,
    /// The calibration was stored (not when another writer changed the library meanwhile: it stays
    /// stale until the next update).
    pub stored: bool,
}

impl Store {
    /// Brings the open-set sample book up to the library and stores it with its calibration, both at
    /// the library's revision. The stored book keeps its own registration settings and size; a library
    /// without one (or with one that does not read) gets `fresh`, built now: every sample grid is then
    /// searched against the whole library, the cost of that many queries. `progress(done, total)` is
    /// told the registrations.
    pub fn update_calibration(
        &mut self,
        fresh: (&RecognizeConfig, usize),
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<CalibrationUpdate> {
        self.store_book(
            |stored| match stored {
                Some(book) => (book, false),
                None => (SampleBook::new(fresh.0, fresh.1), true),
            },
            progress,
        )
    }

    /// Builds the sample book anew under `cfg` with at most `limit` sample grids (whatever is stored)
    /// and stores it with its calibration.
    pub fn rebuild_calibration(
        &mut self,
        cfg: &RecognizeConfig,
        limit: usize,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<CalibrationUpdate> {
        self.store_book(|_| (SampleBook::new(cfg, limit), true), progress)
    }

    /// Updates the book `choose` picks from the stored one (with whether it is a fresh one) on one
    /// snapshot, and stores it if the library has not changed since.
    fn store_book(
        &mut self,
        choose: impl FnOnce(Option<SampleBook>) -> (SampleBook, bool),
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<CalibrationUpdate> {
        let (book, cost, revision, fresh) = {
            let snapshot = self.snapshot()?;
            // A book that does not read (damaged, or another version's) is derived data: made anew.
            let stored =
                snapshot.calibration(BOOK_NAME)?.and_then(|(_, t)| SampleBook::from_json(&t).ok().flatten());
            let (book, fresh) = choose(stored);
            let (book, cost) = book.update(&snapshot, progress)?;
            (book, cost, snapshot.revision()?, fresh)
        };
        let record = book.record().to_json();
        let options = self.options;
        let e = move |e| classify(e, &options);
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).map_err(e)?;
        let (grids, next): (i64, i64) = tx
            .query_row(
                "SELECT (SELECT count(*) FROM entries), (SELECT value FROM meta WHERE key = 'next_id')",
                [],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .map_err(e)?;
        // Another writer's change since the snapshot: this book is not of the library as it is.
        if crate::revision(grids as u64, next as u64) != revision {
            return Ok(CalibrationUpdate { cost, fresh, stored: false });
        }
        for (name, value) in [(BOOK_NAME, book.to_json()), (CALIBRATION_NAME, record)] {
            put_calibration(&tx, name, &revision, &value).map_err(e)?;
        }
        tx.commit().map_err(e)?;
        Ok(CalibrationUpdate { cost, fresh, stored: true })
    }
}
