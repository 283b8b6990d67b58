//! The place library: lazy learning stores labelled grids; recognition registers a query against every
//! stored grid (rayon-parallel, deterministic) and applies a recognition rule through the one decision of
//! [`crate::decision`] (scores to probabilities and tie-breaking are stated there).

use crate::decision::{Match, Rule, Tally};
use crate::error::{invalid, PlaceError, Result};
use crate::fft2::fast_len;
use crate::metric::Metric;
use crate::prepared::PreparedGrid;
use crate::prune::{recognize_pruned, Candidate, GridSummary, PrunedRecognition, Visit};
use crate::register::{register_query, Engine, Query, Registration, SearchOptions};
use evgrid::EvidenceGrid;
use rayon::prelude::*;
use sensorlog::Provenance;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};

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
    cells: std::sync::Arc<EvidenceGrid>,
    grid: PreparedGrid,
    summary: GridSummary,
}

impl Entry {
    /// The stored grid.
    pub fn grid(&self) -> &EvidenceGrid {
        &self.cells
    }
    /// The grid's block summary, for pruned recognition.
    pub fn summary(&self) -> &GridSummary {
        &self.summary
    }
    /// Bytes held for this entry, cached spectra included (the provenance counted at its JSON size).
    pub fn memory_bytes(&self) -> usize {
        self.grid.memory_bytes()
            + self.summary.memory_bytes()
            + std::mem::size_of::<Provenance>()
            + self.provenance.to_json_text().len()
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
    /// Index of each place name in `places`, and the ids in use: inserting stays constant time, so that
    /// loading a library is linear in its entries.
    place_index: HashMap<String, usize>,
    ids: HashSet<u64>,
    /// The largest LPS crop stored so far, rows and columns (never shrinks on removal: a larger common
    /// FFT shape is still a correct one).
    max_lps_crop: (usize, usize),
}

/// A name as an error message shows it: control characters escaped, at most 40 characters.
pub fn shown_name(name: &str) -> String {
    let n = name.chars().count();
    if n <= 40 {
        format!("{name:?}")
    } else {
        let head: String = name.chars().take(40).collect();
        format!("{head:?}... ({n} characters)")
    }
}

/// Whether `c` must not reach a terminal as it is: a control character (C0, DEL, C1: escape
/// sequences start with them) or a character that changes how the text around it reads
/// (bidirectional controls and other format characters such as U+202E, zero-width joiners).
pub fn is_unprintable(c: char) -> bool {
    c.is_control() || is_format_char(c)
}

/// A stored place name as recognition uses it: refused when it holds a character that must not reach a
/// terminal ([`is_unprintable`]); one written by another program may.
pub fn check_stored_name(name: &str) -> Result<()> {
    if name.is_empty() || name.chars().any(is_unprintable) {
        return Err(PlaceError::Malformed(format!("place name {} is not printable", shown_name(name))));
    }
    Ok(())
}

/// Whether `c` would change how the text around it reads (bidirectional controls and other format
/// characters such as U+202E, zero-width joiners).
fn is_format_char(c: char) -> bool {
    matches!(c, '\u{00AD}' | '\u{061C}' | '\u{180E}' | '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}'
        | '\u{2060}'..='\u{206F}' | '\u{FEFF}' | '\u{FFF9}'..='\u{FFFB}')
}

/// Checks a new place name: 1 to 128 printable characters, no white space at either end.
pub fn check_place_name(name: &str) -> Result<()> {
    let chars = name.chars().count();
    let reason = if name.trim().is_empty() {
        Some("is blank".to_string())
    } else if name.trim() != name {
        Some("starts or ends with white space".to_string())
    } else if chars > MAX_PLACE_NAME {
        Some(format!("has {chars} characters, more than {MAX_PLACE_NAME}"))
    } else if name.chars().any(|c| c.is_control() || is_format_char(c)) {
        Some("holds control or format characters".to_string())
    } else {
        None
    };
    match reason {
        Some(reason) => Err(invalid(
            "place name",
            shown_name(name),
            format!("{reason}; a place name is 1 to {MAX_PLACE_NAME} printable characters"),
        )),
        None => Ok(()),
    }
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
        self.place_index.get(name).copied().ok_or_else(|| PlaceError::UnknownPlace {
            place: shown_name(name),
            known: if self.places.is_empty() { "none".into() } else { self.places.join(", ") },
        })
    }

    /// The id the next inserted grid gets (ids are never reused, even after the newest is removed).
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Makes the next id at least `next` (a library file keeps its counter).
    pub(crate) fn raise_next_id(&mut self, next: u64) {
        self.next_id = self.next_id.max(next);
    }

    /// Stores a grid under a place (lazy learning); returns its id. All grids must share one cell size.
    /// The grid's LPS spectrum is computed now, so that recognition only transforms the query.
    pub fn insert(&mut self, place: &str, grid: EvidenceGrid, provenance: Provenance) -> Result<u64> {
        check_place_name(place)?;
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
        // A stored name was checked when it was inserted (by the rules of its day); one that could be
        // printed to a terminal as a command is refused all the same.
        check_stored_name(place)?;
        if let Some(cs) = self.cell_size_m() {
            if (cs - grid.cell_size_m()).abs() > 1e-9 * cs {
                return Err(PlaceError::CellSizeMismatch { query_m: grid.cell_size_m(), stored_m: cs });
            }
        }
        if self.ids.contains(&id) {
            return Err(PlaceError::Malformed(format!("duplicate entry id {id}")));
        }
        let p = match self.place_index.get(place) {
            Some(&i) => i,
            None => {
                self.places.push(place.to_string());
                self.place_index.insert(place.to_string(), self.places.len() - 1);
                self.places.len() - 1
            }
        };
        let summary = GridSummary::of(&grid);
        let cells = std::sync::Arc::new(grid);
        let prepared = PreparedGrid::shared(cells.clone());
        let (lo, hi) = crate::metric::LPS_THRESHOLDS;
        let crop = prepared.lps_rect(lo, hi)?;
        self.max_lps_crop = (self.max_lps_crop.0.max(crop.rows), self.max_lps_crop.1.max(crop.cols));
        self.entries.push(Entry { id, place: p, provenance, cells, grid: prepared, summary });
        self.ids.insert(id);
        self.next_id = self.next_id.max(id + 1);
        let (r, c) = self.max_lps_crop;
        let shape = (r > 0).then(|| (fast_len(r * 2 - 1), fast_len(c * 2 - 1)));
        if let (Some(e), Some((h, w))) = (self.entries.last(), shape) {
            let d = e.grid.lps(lo, hi)?;
            if !d.rect.is_empty() && h.saturating_mul(w) <= crate::register::MAX_FFT_CELLS {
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
        self.ids.remove(&id);
        Ok(())
    }

    /// Removes every grid of a place (the place name stays known until the library is saved without it).
    pub fn remove_place(&mut self, name: &str) -> Result<usize> {
        let p = self.place_index(name)?;
        let before = self.entries.len();
        let ids = &mut self.ids;
        self.entries.retain(|e| {
            let keep = e.place != p;
            if !keep {
                ids.remove(&e.id);
            }
            keep
        });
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
    fn shape(&self, metric: &Metric, query: Option<(usize, usize)>) -> Result<Option<(usize, usize)>> {
        let (mut r, mut c) = (0, 0);
        for e in &self.entries {
            let rc = e.grid.crop_rect(metric)?;
            r = r.max(rc.rows);
            c = c.max(rc.cols);
        }
        if r == 0 {
            return Ok(None);
        }
        let (qr, qc) = query.unwrap_or((r, c));
        Ok(Some((fast_len(r.max(qr) * 2 - 1), fast_len(c.max(qc) * 2 - 1))))
    }

    /// Registers `query` against every stored grid, in library order.
    pub fn match_all(&self, query: &EvidenceGrid, cfg: &RecognizeConfig) -> Result<Vec<Registration>> {
        cfg.metric.validate()?;
        if self.entries.is_empty() {
            return Err(PlaceError::EmptyLibrary);
        }
        let q = Query::new(query.clone());
        let qrect = q.prepared().crop_rect(&cfg.metric)?;
        let shape = self.shape(&cfg.metric, Some((qrect.rows, qrect.cols)))?;
        let one = |e: &Entry| register_query(&q, &e.grid, &cfg.metric, cfg.engine, &cfg.search, shape);
        if cfg.parallel {
            self.entries.par_iter().map(one).collect()
        } else {
            self.entries.iter().map(one).collect()
        }
    }

    /// Best-match recognition that registers only the grids that can still be among the best `top`
    /// places ([`crate::prune`]): the same place, grid and registration as [`PlaceLibrary::recognize`],
    /// and the same first `top` places, without the probabilities.
    ///
    /// ```
    /// use evgrid::{build_grid, GridConfig};
    /// use placelib::{PlaceLibrary, RecognizeConfig};
    /// use sonar_sim::{office, simulate_case, SimConfig};
    ///
    /// let world = office();
    /// let grid = |place: &str, case| -> Result<_, Box<dyn std::error::Error>> {
    ///     let c = simulate_case(&world, world.place_index(place)?, &SimConfig::default(), 7, case)?;
    ///     Ok(build_grid(&c.scans, &GridConfig::default())?)
    /// };
    /// let mut lib = PlaceLibrary::new();
    /// for place in ["a", "b", "c"] {
    ///     lib.insert(place, grid(place, 0)?, Default::default())?;
    /// }
    /// let query = grid("b", 1)?;
    /// let cfg = RecognizeConfig::default();
    /// let pruned = lib.recognize_pruned(&query, &cfg, 1)?;
    /// let full = lib.recognize(&query, &cfg)?;
    /// assert_eq!((pruned.entry, pruned.registration), (full.entry, full.registration));
    /// assert!(pruned.visited <= lib.len());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn recognize_pruned(
        &self,
        query: &EvidenceGrid,
        cfg: &RecognizeConfig,
        top: usize,
    ) -> Result<PrunedRecognition> {
        let candidates: Vec<Candidate<'_>> = self
            .entries
            .iter()
            .map(|e| Candidate { id: e.id, place: e.place, summary: &e.summary })
            .collect();
        let mut load = |ix: &[usize]| -> Result<Vec<Visit<'_>>> {
            Ok(ix.iter().map(|&i| Visit::Borrowed(&self.entries[i].grid)).collect())
        };
        recognize_pruned(query, &self.places, &candidates, &mut load, cfg, top)
    }

    /// Recognises the place of `query`.
    pub fn recognize(&self, query: &EvidenceGrid, cfg: &RecognizeConfig) -> Result<Recognition> {
        let regs = self.match_all(query, cfg)?;
        let stored: Vec<(u64, usize)> = self.entries.iter().map(|e| (e.id, e.place)).collect();
        decide(&self.places, &stored, regs, cfg.rule)
    }
}

/// The full search's decision from every stored grid's registration: `stored` holds each grid's id and
/// place index in library order, `regs` their registrations in the same order (a library kept elsewhere,
/// such as a database, decides with this too).
pub fn decide(
    places: &[String],
    stored: &[(u64, usize)],
    regs: Vec<Registration>,
    rule: Rule,
) -> Result<Recognition> {
    if stored.len() != regs.len() {
        return Err(invalid(
            "registrations",
            regs.len(),
            format!("need one per stored grid ({})", stored.len()),
        ));
    }
    if let Some(&(id, p)) = stored.iter().find(|(_, p)| *p >= places.len()) {
        return Err(PlaceError::Malformed(format!("entry {id} names place {p} of {}", places.len())));
    }
    let mut tally = Tally::new(places.len(), rule);
    for (&(_, place), r) in stored.iter().zip(&regs) {
        tally.add(Match { place, score: r.score, overlap: r.overlap });
    }
    let probs = tally.probabilities();
    let ranked: Vec<RankedPlace> = tally
        .ranked()
        .into_iter()
        .filter_map(|p| {
            tally.best()[p].map(|b| RankedPlace {
                place: places[p].clone(),
                probability: probs[p],
                best_score: b.matched.score,
                best_entry: stored[b.index].0,
            })
        })
        .collect();
    let top = tally.predicted().ok_or(PlaceError::EmptyLibrary)?;
    let i = tally.best()[top].ok_or(PlaceError::EmptyLibrary)?.index;
    let registration = regs[i];
    Ok(Recognition {
        place: places[top].clone(),
        probability: probs[top],
        entry: stored[i].0,
        registration,
        position_m: registration.query_origin_in_stored_m,
        ranked,
        matches: stored.iter().map(|e| e.0).zip(regs).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn place_names_are_printable_trimmed_and_counted_in_characters() {
        for ok in ["a", "room 12", "Büro", &"é".repeat(MAX_PLACE_NAME)] {
            assert!(check_place_name(ok).is_ok(), "{ok:?}");
        }
        let bad = [
            ("", "blank"),
            (" ", "blank"),
            ("a ", "white space"),
            ("a\nb", "control"),
            ("a\u{1b}[31m", "control"),
            ("evil\u{202E}txt", "format"),
            (&"é".repeat(MAX_PLACE_NAME + 1), "129 characters"),
        ];
        for (name, why) in bad {
            let e = check_place_name(name).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(why), "{name:?}: {e}");
            assert!(!e.chars().any(|c| c.is_control()), "{name:?}: the message echoes a control character");
        }
        // A huge name is shown in part.
        let e = check_place_name(&"x".repeat(10_000_000)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.len() < 300 && e.contains("(10000000 characters)"), "{}", &e[..e.len().min(300)]);
    }
}
