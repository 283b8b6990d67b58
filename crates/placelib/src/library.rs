//! The place library: lazy learning stores labelled grids; recognition registers a query against every
//! stored grid (rayon-parallel, deterministic) and applies a recognition rule through the one decision of
//! [`crate::decision`] (scores to probabilities and tie-breaking are stated there).

use crate::decision::{Match, Rule, Tally};
use crate::error::{invalid, PlaceError, Result};
use crate::fft2::fast_len;
use crate::metric::Metric;
use crate::prepared::PreparedGrid;
use crate::register::{register_query, Engine, Query, Registration, SearchOptions};
use evgrid::EvidenceGrid;
use rayon::prelude::*;
use sensorlog::Provenance;
use serde::{Deserialize, Serialize};

/// Recognition settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecognizeConfig {
    /// Cell metric.
    pub metric: Metric,
    /// Recognition rule.
    pub rule: Rule,
    /// Registration engine.
    pub engine: Engine,
    /// Shift window and rotation search.
    pub search: SearchOptions,
    /// Register entries in parallel (rayon); the result is the same either way.
    pub parallel: bool,
}

impl Default for RecognizeConfig {
    fn default() -> Self {
        Self {
            metric: Metric::LPS,
            rule: Rule::BestMatch,
            engine: Engine::Fast,
            search: SearchOptions::default(),
            parallel: true,
        }
    }
}

/// One stored grid.
#[derive(Debug)]
pub struct Entry {
    /// Stable id, unique in the library.
    pub id: u64,
    /// Index into [`PlaceLibrary::places`].
    pub place: usize,
    /// Where the grid came from (source file, world, place, ground-truth pose...).
    pub provenance: Provenance,
    grid: PreparedGrid,
}

impl Entry {
    /// The stored grid.
    pub fn grid(&self) -> &EvidenceGrid {
        self.grid.grid()
    }
    /// Bytes held for this entry, cached spectra included (the provenance counted at its JSON size).
    pub fn memory_bytes(&self) -> usize {
        self.grid.memory_bytes() + std::mem::size_of::<Provenance>() + self.provenance.to_json_text().len()
    }
}

/// A place in a recognition's ranked list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankedPlace {
    /// Place name.
    pub place: String,
    /// Probability under the rule.
    pub probability: f64,
    /// Best raw score among the place's grids.
    pub best_score: f64,
    /// Id of that best grid.
    pub best_entry: u64,
}

/// The result of recognising one grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recognition {
    /// Predicted place.
    pub place: String,
    /// Probability of the predicted place.
    pub probability: f64,
    /// The best-matching grid of the predicted place.
    pub entry: u64,
    /// Its registration (score, offset, overlap).
    pub registration: Registration,
    /// Estimated robot position in that grid's frame, metres.
    pub position_m: [f64; 2],
    /// Every place, most probable first.
    pub ranked: Vec<RankedPlace>,
    /// Every entry's registration, in library order.
    pub matches: Vec<(u64, Registration)>,
}

/// Longest place name.
pub const MAX_PLACE_NAME: usize = 128;

/// A library of labelled evidence grids.
#[derive(Debug, Default)]
pub struct PlaceLibrary {
    places: Vec<String>,
    entries: Vec<Entry>,
    next_id: u64,
}

fn check_place_name(name: &str) -> Result<()> {
    if name.is_empty() || name.len() > MAX_PLACE_NAME || name.chars().any(char::is_control) {
        return Err(invalid(
            "place name",
            format!("{name:?}"),
            format!("must be 1 to {MAX_PLACE_NAME} printable characters"),
        ));
    }
    Ok(())
}

impl PlaceLibrary {
    /// An empty library.
    pub fn new() -> Self {
        Self::default()
    }

    /// Place names, in the order first inserted.
    pub fn places(&self) -> &[String] {
        &self.places
    }

    /// The stored grids, in insertion order.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Number of stored grids.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no grid is stored.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The cell size of the stored grids (`None` while empty).
    pub fn cell_size_m(&self) -> Option<f64> {
        self.entries.first().map(|e| e.grid().cell_size_m())
    }

    /// The index of a place.
    pub fn place_index(&self, name: &str) -> Result<usize> {
        self.places.iter().position(|p| p == name).ok_or_else(|| PlaceError::UnknownPlace {
            place: name.to_string(),
            known: if self.places.is_empty() { "none".into() } else { self.places.join(", ") },
        })
    }

    /// Stores a grid under a place (lazy learning); returns its id. All grids must share one cell size.
    /// The grid's LPS spectrum is computed now, so that recognition only transforms the query.
    pub fn insert(&mut self, place: &str, grid: EvidenceGrid, provenance: Provenance) -> Result<u64> {
        self.insert_with_id(place, grid, provenance, self.next_id)
    }

    /// Inserts an entry with a given id (one read from a file keeps its own).
    pub(crate) fn insert_with_id(
        &mut self,
        place: &str,
        grid: EvidenceGrid,
        provenance: Provenance,
        id: u64,
    ) -> Result<u64> {
        check_place_name(place)?;
        if let Some(cs) = self.cell_size_m() {
            if (cs - grid.cell_size_m()).abs() > 1e-9 * cs {
                return Err(PlaceError::CellSizeMismatch { query_m: grid.cell_size_m(), stored_m: cs });
            }
        }
        if self.entries.iter().any(|e| e.id == id) {
            return Err(PlaceError::Malformed(format!("duplicate entry id {id}")));
        }
        let p = match self.places.iter().position(|p| p == place) {
            Some(i) => i,
            None => {
                self.places.push(place.to_string());
                self.places.len() - 1
            }
        };
        let prepared = PreparedGrid::new(grid);
        self.entries.push(Entry { id, place: p, provenance, grid: prepared });
        self.next_id = self.next_id.max(id + 1);
        let (lo, hi) = crate::metric::LPS_THRESHOLDS;
        let shape = self.shape(&Metric::LPS, None);
        if let (Some(e), Some((h, w))) = (self.entries.last(), shape) {
            let d = e.grid.lps(lo, hi);
            if !d.rect.is_empty() {
                // Computed now into the entry's cache, so that recognition only transforms the query.
                drop(d.spectrum(&crate::fft2::Fft2::plan(h, w)));
            }
        }
        Ok(id)
    }

    /// Removes one entry.
    pub fn remove(&mut self, id: u64) -> Result<()> {
        let i = self.entries.iter().position(|e| e.id == id).ok_or(PlaceError::UnknownEntry { id })?;
        self.entries.remove(i);
        Ok(())
    }

    /// Removes every grid of a place (the place name stays known until the library is saved without it).
    pub fn remove_place(&mut self, name: &str) -> Result<usize> {
        let p = self.place_index(name)?;
        let before = self.entries.len();
        self.entries.retain(|e| e.place != p);
        Ok(before - self.entries.len())
    }

    /// Grids stored per place, in place order.
    pub fn counts(&self) -> Vec<(String, usize)> {
        self.places
            .iter()
            .enumerate()
            .map(|(i, p)| (p.clone(), self.entries.iter().filter(|e| e.place == i).count()))
            .collect()
    }

    /// Bytes held by the library's grids and cached spectra.
    pub fn memory_bytes(&self) -> usize {
        self.entries.iter().map(Entry::memory_bytes).sum()
    }

    /// The common FFT shape for queries whose crop is at most `query` rows x cols (`None`: as large as
    /// the largest stored crop), so every entry's spectrum is computed once.
    fn shape(&self, metric: &Metric, query: Option<(usize, usize)>) -> Option<(usize, usize)> {
        let rect = |e: &Entry| match *metric {
            Metric::Lps { lo, hi } => e.grid.lps_rect(lo, hi),
            Metric::Mb => e.grid.mb().rect,
        };
        let (mut r, mut c) = (0, 0);
        for e in &self.entries {
            let rc = rect(e);
            r = r.max(rc.rows);
            c = c.max(rc.cols);
        }
        if r == 0 {
            return None;
        }
        let (qr, qc) = query.unwrap_or((r, c));
        Some((fast_len(r.max(qr) * 2 - 1), fast_len(c.max(qc) * 2 - 1)))
    }

    /// Registers `query` against every stored grid, in library order.
    pub fn match_all(&self, query: &EvidenceGrid, cfg: &RecognizeConfig) -> Result<Vec<Registration>> {
        cfg.metric.validate()?;
        if self.entries.is_empty() {
            return Err(PlaceError::EmptyLibrary);
        }
        let q = Query::new(query.clone());
        let qrect = match cfg.metric {
            Metric::Lps { lo, hi } => q.prepared().lps_rect(lo, hi),
            Metric::Mb => q.prepared().mb().rect,
        };
        let shape = self.shape(&cfg.metric, Some((qrect.rows, qrect.cols)));
        let one = |e: &Entry| register_query(&q, &e.grid, &cfg.metric, cfg.engine, &cfg.search, shape);
        if cfg.parallel {
            self.entries.par_iter().map(one).collect()
        } else {
            self.entries.iter().map(one).collect()
        }
    }

    /// Recognises the place of `query`.
    pub fn recognize(&self, query: &EvidenceGrid, cfg: &RecognizeConfig) -> Result<Recognition> {
        let regs = self.match_all(query, cfg)?;
        let mut tally = Tally::new(self.places.len(), cfg.rule);
        for (e, r) in self.entries.iter().zip(&regs) {
            tally.add(Match { place: e.place, score: r.score, overlap: r.overlap });
        }
        let probs = tally.probabilities();
        let ranked: Vec<RankedPlace> = tally
            .ranked()
            .into_iter()
            .filter_map(|p| {
                tally.best()[p].map(|b| RankedPlace {
                    place: self.places[p].clone(),
                    probability: probs[p],
                    best_score: b.matched.score,
                    best_entry: self.entries[b.index].id,
                })
            })
            .collect();
        let top = tally.predicted().ok_or(PlaceError::EmptyLibrary)?;
        let i = tally.best()[top].ok_or(PlaceError::EmptyLibrary)?.index;
        let registration = regs[i];
        Ok(Recognition {
            place: self.places[top].clone(),
            probability: probs[top],
            entry: self.entries[i].id,
            registration,
            position_m: registration.offset_m,
            ranked,
            matches: self.entries.iter().map(|e| e.id).zip(regs.iter().copied()).collect(),
        })
    }
}
