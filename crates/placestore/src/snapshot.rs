// One file: a snapshot's reads (summaries, grids, LPS crops) and the searches that use them share one read
// transaction and its error mapping.
//! [`Snapshot`]: one read transaction over a library, the places and every grid's summary in memory,
//! the grids read (CRC-checked) when a search visits them and decoded on the worker threads.

use crate::{check_crc, grid_crc, Result, Store, StoreError, SHARED_SHAPE_CELLS, STREAM_BATCH};
use evgrid::EvidenceGrid;
use placelib::prune::{Candidate, Visit};
use placelib::{
    GridSummary, PlaceError, PreparedGrid, PrunedRecognition, Recognition, RecognizeConfig, Registration,
};
use rayon::prelude::*;
use rusqlite::{params, OptionalExtension};
use sensorlog::Provenance;
use std::sync::Arc;

/// Stored grids as read: `(id, grid bytes)`.
type StoredBytes = Vec<(u64, Vec<u8>)>;
/// Stored grids as a search reads them: `(id, the grid or its LPS crop)`.
type StoredData = Vec<(u64, Stored)>;

/// What a search reads of a stored grid.
#[derive(Debug)]
enum Stored {
    /// The grid, in evgrid's binary form.
    Grid(Vec<u8>),
    /// Its LPS crop ([`placelib::LpsCrop::to_bytes`]), when the search is under those thresholds.
    Crop(Vec<u8>),
}
/// Registrations of `(stored index in its batch, query index)` pairs.
type PairResults = Vec<((usize, usize), placelib::Result<Registration>)>;

/// A stored grid (or its crop) as read, ready to register.
fn decode(id: u64, stored: &Stored) -> Result<PreparedGrid> {
    let damaged = |why: String| StoreError::Damaged { id, why };
    Ok(match stored {
        Stored::Grid(bytes) => {
            PreparedGrid::new(evgrid::io::from_binary(bytes).map_err(|e| damaged(e.to_string()))?)
        }
        Stored::Crop(bytes) => PreparedGrid::from_lps_crop(
            placelib::LpsCrop::from_bytes(bytes).map_err(|e| damaged(e.to_string()))?,
        ),
    })
}

/// A consistent view of a library for recognising one query or many: places and summaries in memory,
/// grids read when visited. Ends its read transaction when dropped.
#[derive(Debug)]
pub struct Snapshot<'a> {
    store: &'a Store,
    places: Arc<Vec<String>>,
    /// `(id, place index, summary)` in storage order (shared with a [`crate::Reader`]'s cache).
    entries: Arc<Vec<Entry>>,
    /// Whether the library keeps `search_data` (schema version 2), as of this snapshot.
    search_data: bool,
}

/// A stored grid as the searches need it in memory: `(id, place index, summary)`.
pub(crate) type Entry = (u64, usize, GridSummary);

impl Drop for Snapshot<'_> {
    fn drop(&mut self) {
        // Ending a read transaction cannot lose anything; a failure leaves it to the connection's close.
        self.store.conn.execute_batch("ROLLBACK").ok();
    }
}

impl<'a> Snapshot<'a> {
    /// Begins the read transaction and reads the places and summaries.
    pub(crate) fn take(store: &'a Store) -> Result<Self> {
        let (places, entries) = read_summaries(store, 0)?;
        Snapshot::over(store, Arc::new(places), Arc::new(entries))
    }

    /// A snapshot over places and summaries already read (inside the read transaction the caller began).
    pub(crate) fn over(store: &'a Store, places: Arc<Vec<String>>, entries: Arc<Vec<Entry>>) -> Result<Self> {
        Ok(Snapshot { store, places, entries, search_data: has_search_data(store)? })
    }
}

/// The places, and the entries with an id of at least `from` with their summaries (CRC-checked), in
/// storage order, read inside the caller's transaction.
pub(crate) fn read_summaries(store: &Store, from: u64) -> Result<(Vec<String>, Vec<Entry>)> {
    {
        let conn = &store.conn;
        let err = |e| store.err(e);
        let mut st = conn.prepare("SELECT id, name FROM places ORDER BY id").map_err(err)?;
        let places: Vec<(i64, String)> = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(err)?
            .collect::<rusqlite::Result<_>>()
            .map_err(err)?;
        // A name another program wrote must not reach a terminal as escape sequences.
        for (_, name) in &places {
            placelib::check_stored_name(name)?;
        }
        let index: std::collections::HashMap<i64, usize> =
            places.iter().enumerate().map(|(i, (id, _))| (*id, i)).collect();
        // From `search_data` where it is (the copy in `entries` lies beyond each grid's overflow pages).
        // (coalesce evaluates `entries`' columns only for a grid without its row.)
        let sql = if has_search_data(store)? {
            "SELECT e.id, e.place, coalesce(s.summary, e.summary), coalesce(s.summary_crc, e.summary_crc),
             s.id IS NOT NULL
             FROM entries e LEFT JOIN search_data s ON s.id = e.id WHERE e.id >= ?1 ORDER BY e.id"
        } else {
            "SELECT id, place, summary, summary_crc, 0 FROM entries WHERE id >= ?1 ORDER BY id"
        };
        let mut st = conn.prepare(sql).map_err(err)?;
        let mut rows = st.query(params![from as i64]).map_err(err)?;
        let mut entries = Vec::new();
        while let Some(r) = rows.next().map_err(err)? {
            let id = r.get::<_, i64>(0).map_err(err)? as u64;
            let pid: i64 = r.get(1).map_err(err)?;
            let place = *index
                .get(&pid)
                .ok_or_else(|| StoreError::Damaged { id, why: format!("names no place ({pid})") })?;
            let blob = r
                .get_ref(2)
                .map_err(err)?
                .as_blob()
                .map_err(|e| StoreError::Damaged { id, why: e.to_string() })?;
            // A copy in `search_data` has its id in its checksum.
            let salted: bool = r.get(4).map_err(err)?;
            let crc = if salted { crate::id_crc(id, blob) } else { crc32fast::hash(blob) };
            check_crc(id, "summary", r.get(3).map_err(err)?, crc)?;
            let summary =
                GridSummary::from_bytes(blob).map_err(|e| StoreError::Damaged { id, why: e.to_string() })?;
            entries.push((id, place, summary));
        }
        drop(rows);
        drop(st);
        Ok((places.into_iter().map(|(_, n)| n).collect(), entries))
    }
}

/// Whether the library keeps `search_data` (schema version 2), as seen inside the caller's transaction.
fn has_search_data(store: &Store) -> Result<bool> {
    let n: i64 = store
        .conn
        .query_row(
            "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'search_data'",
            [],
            |r| r.get(0),
        )
        .map_err(|e| store.err(e))?;
    Ok(n > 0)
}

impl<'a> Snapshot<'a> {
    /// Place names, in the order first stored.
    pub fn places(&self) -> &[String] {
        &self.places
    }

    /// Number of stored grids.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// The library's revision as of this snapshot, `"{grids}:{next_id}"`: every train (a new next id)
    /// and every forget (fewer grids) changes it.
    pub fn revision(&self) -> Result<String> {
        Ok(crate::revision(self.entries.len() as u64, self.store.next_id()?))
    }

    /// Calibration `name` as stored: `(revision it was fitted at, value)`; `None` when there is none
    /// (also for libraries written before calibrations were kept).
    pub fn calibration(&self, name: &str) -> Result<Option<(String, String)>> {
        let err = |e| self.store.err(e);
        let exists: i64 = self
            .store
            .conn
            .query_row(
                "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'calibrations'",
                [],
                |r| r.get(0),
            )
            .map_err(err)?;
        if exists == 0 {
            return Ok(None);
        }
        self.store
            .conn
            .query_row("SELECT revision, value FROM calibrations WHERE name = ?1", params![name], |r| {
                // Calibrations are derived data: a value that is not text reads as empty text, which
                // no calibration parses (so it is made again), rather than failing the library.
                let text = |i| r.get_ref(i).map(|v| v.as_str().map(str::to_owned).unwrap_or_default());
                Ok((text(0)?, text(1)?))
            })
            .optional()
            .map_err(err)
    }

    /// Every stored grid's id, place index and self score under `metric` (the grid against itself at
    /// zero shift, [`placelib::openset::self_score`]), in storage order. For the paper's LPS it comes
    /// from the summaries in memory; for another metric the grids are read in batches.
    pub fn self_scores(&self, metric: &placelib::Metric) -> Result<Vec<(u64, usize, f64)>> {
        if *metric == placelib::Metric::LPS {
            return Ok(self
                .entries
                .iter()
                .map(|(id, p, s)| (*id, *p, s.lps_decisive_cells() as f64))
                .collect());
        }
        let mut out = Vec::with_capacity(self.entries.len());
        for batch in self.entries.chunks(STREAM_BATCH) {
            let ids: Vec<u64> = batch.iter().map(|e| e.0).collect();
            for ((id, bytes), e) in self.load(&ids)?.into_iter().zip(batch) {
                let g = evgrid::io::from_binary(&bytes)
                    .map_err(|x| StoreError::Damaged { id, why: x.to_string() })?;
                out.push((id, e.1, placelib::openset::self_score(&g, metric)));
            }
        }
        Ok(out)
    }

    /// The stored grids `ids` (each with its place index), read, CRC-checked and decoded.
    pub fn grids_of(&self, ids: &[u64]) -> Result<Vec<(u64, usize, EvidenceGrid)>> {
        let place: std::collections::HashMap<u64, usize> = self.entries.iter().map(|e| (e.0, e.1)).collect();
        let mut out = Vec::with_capacity(ids.len());
        for &id in ids {
            let &p = place.get(&id).ok_or(PlaceError::UnknownEntry { id })?;
            let (_, bytes) = self.load(&[id])?.remove(0);
            let g = evgrid::io::from_binary(&bytes)
                .map_err(|x| StoreError::Damaged { id, why: x.to_string() })?;
            out.push((id, p, g));
        }
        Ok(out)
    }

    /// Every stored grid's id and place index, in storage order.
    pub fn ids(&self) -> Vec<(u64, usize)> {
        self.entries.iter().map(|e| (e.0, e.1)).collect()
    }

    /// Where a stored grid came from (as of this snapshot).
    pub fn provenance(&self, id: u64) -> Result<Provenance> {
        self.store.provenance(id)
    }

    /// Whether no grid is stored.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// What the fast engine needs of stored grids `ids` under `cfg`: their LPS crops when the search is
    /// under LPS at the crops' thresholds (falling back to the grid where a crop is missing), else the
    /// grids; CRC-checked.
    fn load_for(&self, ids: &[u64], cfg: &RecognizeConfig) -> Result<StoredData> {
        let crops = match cfg.metric {
            placelib::Metric::Lps { lo, hi }
                if cfg.engine == placelib::Engine::Fast && (lo, hi) == crate::CROP_THRESHOLDS =>
            {
                self.search_data
            }
            _ => false,
        };
        if !crops {
            return Ok(self.load(ids)?.into_iter().map(|(id, b)| (id, Stored::Grid(b))).collect());
        }
        let err = |e| self.store.err(e);
        let mut st = self
            .store
            .conn
            .prepare_cached("SELECT crop, crop_crc FROM search_data WHERE id = ?1 AND lo = ?2 AND hi = ?3")
            .map_err(err)?;
        let (lo, hi) = crate::CROP_THRESHOLDS;
        let mut out = Vec::with_capacity(ids.len());
        for &id in ids {
            let row: Option<(Vec<u8>, i64)> = st
                .query_row(params![id as i64, lo, hi], |r| Ok((r.get(0)?, r.get(1)?)))
                .optional()
                .map_err(err)?;
            out.push(match row {
                Some((bytes, crc)) => {
                    check_crc(id, "LPS crop", crc, crate::id_crc(id, &bytes))?;
                    (id, Stored::Crop(bytes))
                }
                None => (id, Stored::Grid(self.load(&[id])?.remove(0).1)),
            });
        }
        Ok(out)
    }

    /// Reads stored grids' bytes and checks their CRCs (in the calling thread: the connection is
    /// not shared); decoding is left to [`decode`], which can run on any thread.
    fn load(&self, ids: &[u64]) -> Result<StoredBytes> {
        let err = |e| self.store.err(e);
        let mut st = self
            .store
            .conn
            .prepare_cached("SELECT grid, provenance, grid_crc FROM entries WHERE id = ?1")
            .map_err(err)?;
        ids.iter()
            .map(|&id| {
                let (bytes, prov, crc): (Vec<u8>, String, i64) = st
                    .query_row(params![id as i64], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
                    .map_err(err)?;
                check_crc(id, "grid", crc, grid_crc(&bytes, &prov))?;
                Ok((id, bytes))
            })
            .collect()
    }

    fn check_cell_size(&self, query: &EvidenceGrid) -> Result<()> {
        if let Some(cs) = self.store.cell_size_m()? {
            if (cs - query.cell_size_m()).abs() > 1e-9 * cs {
                return Err(
                    PlaceError::CellSizeMismatch { query_m: query.cell_size_m(), stored_m: cs }.into()
                );
            }
        }
        Ok(())
    }

    /// Best-match recognition that loads and registers only the grids that can still be among the best
    /// `top` places: exactly the full search's place, grid, registration and first `top` places
    /// ([`placelib::prune`]).
    pub fn recognize_pruned(
        &self,
        query: &EvidenceGrid,
        cfg: &RecognizeConfig,
        top: usize,
    ) -> Result<PrunedRecognition> {
        self.check_cell_size(query)?;
        let candidates: Vec<Candidate<'_>> = self
            .entries
            .iter()
            .map(|(id, place, summary)| Candidate { id: *id, place: *place, summary })
            .collect();
        let mut failure: Option<StoreError> = None;
        let mut load = |ix: &[usize]| -> placelib::Result<Vec<Visit<'static>>> {
            let ids: Vec<u64> = ix.iter().map(|&i| self.entries[i].0).collect();
            match self.load_for(&ids, cfg) {
                Ok(v) => Ok(v
                    .into_iter()
                    .map(|(id, bytes)| {
                        Visit::Decode(Box::new(move || {
                            decode(id, &bytes).map_err(|e| PlaceError::Malformed(e.to_string()))
                        }))
                    })
                    .collect()),
                Err(e) => {
                    let msg = e.to_string();
                    failure = Some(e);
                    Err(PlaceError::Malformed(msg))
                }
            }
        };
        let r = placelib::recognize_pruned(query, &self.places, &candidates, &mut load, cfg, top);
        match (r, failure) {
            (_, Some(e)) => Err(e),
            (r, None) => Ok(r?),
        }
    }

    /// The full search for many queries at once: every stored grid is read, decoded and transformed
    /// once for all of them (in batches, so memory stays that of one batch and the queries), and each
    /// query gets exactly what [`Snapshot::recognize`] gives it. A query's own failure (another cell size,
    /// a pair too different in shape) is its result; a failure to read the library fails the call.
    pub fn recognize_many(
        &self,
        queries: &[EvidenceGrid],
        cfg: &RecognizeConfig,
    ) -> Result<Vec<Result<Recognition>>> {
        cfg.metric.validate()?;
        if self.entries.is_empty() {
            return Err(PlaceError::EmptyLibrary.into());
        }
        let mut failed: Vec<Option<StoreError>> =
            queries.iter().map(|q| self.check_cell_size(q).err()).collect();
        let prepared: Vec<placelib::Query> =
            queries.iter().map(|q| placelib::Query::new(q.clone())).collect();
        // One FFT shape for every pair (when it stays small), so each grid is transformed once.
        let (mut rows, mut cols) = (0, 0);
        for (r, c) in
            self.entries.iter().map(|e| e.2.size()).chain(queries.iter().map(|q| (q.rows(), q.cols())))
        {
            rows = rows.max(r);
            cols = cols.max(c);
        }
        // (One query transforms each stored grid once anyway: its pairs' own, smaller shapes are cheaper.)
        let shape = (queries.len() > 1)
            .then(|| placelib::register::shared_shape(rows, cols, SHARED_SHAPE_CELLS))
            .flatten();
        let nq = queries.len();
        let mut regs: Vec<Vec<Registration>> = vec![Vec::with_capacity(self.entries.len()); nq];
        let chunks: Vec<Vec<u64>> =
            self.entries.chunks(STREAM_BATCH).map(|c| c.iter().map(|e| e.0).collect()).collect();
        // The connection reads in this thread while the workers register the chunk read before.
        let mut next = Some(self.load_for(&chunks[0], cfg)?);
        for k in 0..chunks.len() {
            let bytes = next.take().unwrap_or_default();
            let live: Vec<usize> = (0..nq).filter(|&q| failed[q].is_none()).collect();
            let mut out: Result<PairResults> = Ok(Vec::new());
            let mut read: Option<Result<StoredData>> = None;
            rayon::in_place_scope(|scope| {
                scope.spawn(|_| {
                    out = (|| {
                        let grids: Vec<Result<PreparedGrid>> =
                            bytes.par_iter().map(|(id, b)| decode(*id, b)).collect();
                        let grids = grids.into_iter().collect::<Result<Vec<_>>>()?;
                        let pairs: Vec<(usize, usize)> =
                            (0..grids.len()).flat_map(|s| live.iter().map(move |&q| (s, q))).collect();
                        let one = |&(s, q): &(usize, usize)| {
                            let r = placelib::register::register_pair_shaped(
                                &prepared[q],
                                &grids[s],
                                &cfg.metric,
                                cfg.engine,
                                &cfg.search,
                                shape,
                            );
                            ((s, q), r)
                        };
                        Ok(if cfg.parallel {
                            pairs.par_iter().map(one).collect()
                        } else {
                            pairs.iter().map(one).collect()
                        })
                    })();
                });
                if k + 1 < chunks.len() {
                    read = Some(self.load_for(&chunks[k + 1], cfg));
                }
            });
            if let Some(r) = read {
                next = Some(r?);
            }
            for ((_, q), r) in out? {
                match r {
                    Ok(r) if failed[q].is_none() => regs[q].push(r),
                    Ok(_) => {}
                    Err(e) => {
                        if failed[q].is_none() {
                            failed[q] = Some(e.into());
                        }
                    }
                }
            }
        }
        let stored: Vec<(u64, usize)> = self.entries.iter().map(|e| (e.0, e.1)).collect();
        Ok(regs
            .into_iter()
            .zip(failed)
            .map(|(r, f)| match f {
                Some(e) => Err(e),
                None => Ok(placelib::decide(&self.places, &stored, r, cfg.rule)?),
            })
            .collect())
    }

    /// The first `limit` stored grids in storage order, each with its id and place index, read,
    /// CRC-checked and decoded (for leave-one-out work inside the library, such as calibrating a
    /// filter; memory is that of the grids asked for).
    pub fn grids(&self, limit: usize) -> Result<Vec<(u64, usize, EvidenceGrid)>> {
        let ids: Vec<u64> = self.entries.iter().take(limit).map(|e| e.0).collect();
        let bytes = self.load(&ids)?;
        bytes
            .iter()
            .zip(self.entries.iter())
            .map(|((id, b), e)| {
                let g = evgrid::io::from_binary(b)
                    .map_err(|x| StoreError::Damaged { id: *id, why: x.to_string() })?;
                Ok((*id, e.1, g))
            })
            .collect()
    }

    /// The full search, with the rule's probabilities: every stored grid is loaded and registered, in
    /// batches, so memory stays that of one batch ([`Snapshot::recognize_many`] of one query).
    pub fn recognize(&self, query: &EvidenceGrid, cfg: &RecognizeConfig) -> Result<Recognition> {
        let mut all = self.recognize_many(std::slice::from_ref(query), cfg)?;
        all.pop().unwrap_or(Err(PlaceError::EmptyLibrary.into()))
    }
}

impl placelib::runtime::Library for Snapshot<'_> {
    type Error = StoreError;

    fn places(&self) -> &[String] {
        Snapshot::places(self)
    }

    fn ids(&self) -> Vec<(u64, usize)> {
        Snapshot::ids(self)
    }

    fn self_scores(&self, metric: &placelib::Metric) -> Result<Vec<(u64, usize, f64)>> {
        Snapshot::self_scores(self, metric)
    }

    fn free_areas_m2(&self) -> Result<Vec<(u64, usize, f64)>> {
        let cell_m2 = self.store.cell_size_m()?.unwrap_or(0.0).powi(2);
        Ok(self.entries.iter().map(|(id, p, s)| (*id, *p, s.lps_free_cells() as f64 * cell_m2)).collect())
    }

    fn grids_of(&self, ids: &[u64]) -> Result<Vec<(u64, usize, EvidenceGrid)>> {
        Snapshot::grids_of(self, ids)
    }

    fn provenances(&self) -> Result<Vec<(u64, Provenance)>> {
        self.entries.iter().map(|e| Ok((e.0, self.provenance(e.0)?))).collect()
    }

    fn recognize_all(&self, queries: &[EvidenceGrid], cfg: &RecognizeConfig) -> Result<Vec<Recognition>> {
        self.recognize_many(queries, cfg)?.into_iter().collect()
    }

    fn revision(&self) -> Result<Option<String>> {
        Snapshot::revision(self).map(Some)
    }

    fn stored_calibration(&self, name: &str) -> Result<Option<(String, String)>> {
        self.calibration(name)
    }
}
