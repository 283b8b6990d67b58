// One file: the lists a sample keeps, the updates that keep them and the checks that say when they still
// give the exact features are one invariant (what a list holds, what its floor bounds); apart, each part
// would restate it.
//! [`SampleBook`]: the open-set calibration kept current as the library changes, so that recognition
//! never fits it per query and keeping it costs what the change costs, not what the library costs.
//!
//! # What it keeps
//!
//! The calibration's samples come from up to `limit` stored grids: those whose ids rank lowest under a
//! fixed hash ([`calibration_grids`]), a deterministic, uniform choice that a new grid enters only with
//! probability `limit / N` and that otherwise stays as it was. For each sample grid the book keeps what
//! its features ([`crate::openset::Evidence`]) need of its registrations against the rest of the library:
//! the best [`SUPPORT_GRIDS`] matches among its own place's other grids, the best [`SUPPORT_GRIDS`] of each
//! of the [`KEPT_PLACES`] best other places, and an upper bound on every other-place match dropped with
//! its place. Similarities, not raw scores: `max(score, 0) / sqrt(self_query * self_stored)`.
//!
//! # What a change costs
//!
//! - **Grids stored**: every kept sample grid is registered against the new grids only (`limit`
//!   registrations a new grid); a grid that enters the sample is registered against the whole library
//!   (on average `limit` registrations a new grid, once the library holds more than `limit` grids).
//! - **Grids forgotten**: their matches leave the lists; nothing is registered.
//! - A sample whose features the lists can no longer give exactly (a forgotten match it needed, a place
//!   that climbed from below the bound, a tie with the bound) is registered against the whole library
//!   again.
//!
//! The features, and so the fitted model, are therefore exactly those of
//! [`super::Recognizer::calibration_samples`] on the same library ([`SampleBook::record`]; tested in
//! both directions, grids stored and grids forgotten).
//!
//! ```
//! use evgrid::{build_grid, GridConfig};
//! use placelib::runtime::{Recognizer, SampleBook};
//! use placelib::{PlaceLibrary, RecognizeConfig};
//! use sonar_sim::{office, simulate_case, SimConfig};
//!
//! let world = office();
//! let grid = |place: &str, case| -> Result<_, Box<dyn std::error::Error>> {
//!     let c = simulate_case(&world, world.place_index(place)?, &SimConfig::default(), 7, case)?;
//!     Ok(build_grid(&c.scans, &GridConfig::default())?)
//! };
//! let cfg = RecognizeConfig::default();
//! let mut lib = PlaceLibrary::new();
//! for place in ["a", "b"] {
//!     for case in 0..2 {
//!         lib.insert(place, grid(place, case)?, Default::default())?;
//!     }
//! }
//! let (book, _) = SampleBook::new(&cfg, 200).update(&lib, &|_, _| {})?;
//! // A new place: only its grid is registered against the samples, and it against the library.
//! lib.insert("c", grid("c", 0)?, Default::default())?;
//! let (book, cost) = book.update(&lib, &|_, _| {})?;
//! assert_eq!(cost.registrations, 4 + 5);
//! let (full, grids) = Recognizer::calibration_samples(&lib, &cfg, 200, &|_| {})?;
//! assert_eq!((book.record().samples, book.record().grids), (full, grids));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::recognizer::{evidence, self_scores, versioned_json, CalibrationRecord, SelfScores};
use super::Library;
use crate::error::PlaceError;
use crate::filter::HeldOut;
use crate::library::{PlaceLibrary, Recognition, RecognizeConfig};
use crate::openset::{self_score, similarity, Evidence, OpenSetSample, FEATURES, SUPPORT_GRIDS};
use evgrid::EvidenceGrid;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};

/// The name of the sample book among a library's stored calibrations.
pub const BOOK_NAME: &str = "open-set-book";

/// Other places whose best matches a sample grid keeps.
pub const KEPT_PLACES: usize = 8;

const FORMAT: &str = "placelearn-open-set-book";
const VERSION: u32 = 1;

/// A match kept: `(entry id, similarity)`.
type Kept = (u64, f64);

/// One sample grid's kept matches and features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct BookSample {
    id: u64,
    /// Best matches among its own place's other grids, best first (at most [`SUPPORT_GRIDS`]).
    own: Vec<Kept>,
    /// Best matches of the best other places, best first (at most [`SUPPORT_GRIDS`] a place and
    /// [`KEPT_PLACES`] places).
    others: Vec<Kept>,
    /// Every other-place match dropped with its place is at most this (`None`: none dropped).
    floor: Option<f64>,
    /// Places kept again after some of their matches were dropped with them: `(name, bound)`, every
    /// match of the place not kept is at most the bound (the floor when the place came back).
    #[serde(default)]
    bounds: Vec<(String, f64)>,
    /// Each place's best raw score, where positive: `(entry, score)`, for the route filter's
    /// calibration ([`SampleBook::held_out`]).
    #[serde(default)]
    best: Vec<Kept>,
    /// Features as a known query (its own place's other grids in the library), when it has any.
    known: Option<[f64; FEATURES]>,
    /// Features as a query of an unknown place (its own place left out), when another place has grids.
    unknown: Option<[f64; FEATURES]>,
}

/// The open-set calibration's samples, kept current as grids are stored and forgotten (see the
/// module docs; docs/formats.md, "open-set sample book").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleBook {
    format: String,
    version: u32,
    /// How the samples were registered.
    config: RecognizeConfig,
    /// Most sample grids.
    limit: usize,
    /// Other places whose best matches a sample keeps.
    kept_places: usize,
    /// Highest entry id every sample has been registered against (entries above it are new).
    covered_through: Option<u64>,
    /// The sample grids, by id.
    samples: Vec<BookSample>,
    /// `(entry id, place name)` of every other-place grid the lists hold, as of the last update (so
    /// that a forgotten grid's place is known).
    known_places: Vec<(u64, String)>,
}

/// What an update registered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BookUpdate {
    /// Sample grids now.
    pub samples: usize,
    /// Grids stored since the book was last updated.
    pub new_grids: usize,
    /// Pairs registered.
    pub registrations: usize,
    /// Sample grids registered against the whole library (new in the sample, or no longer exact).
    pub full_searches: usize,
}

/// The stored grids a calibration of at most `limit` grids uses, by id: those whose ids rank lowest
/// under a fixed hash (splitmix64), so that the choice is uniform, the same on every machine, and
/// changes little as grids are added.
pub fn calibration_grids(ids: &[(u64, usize)], limit: usize) -> Vec<u64> {
    let mut ranked: Vec<(u64, u64)> = ids.iter().map(|&(id, _)| (rank(id), id)).collect();
    if ranked.len() > limit {
        ranked.select_nth_unstable(limit);
        ranked.truncate(limit);
    }
    let mut out: Vec<u64> = ranked.into_iter().map(|(_, id)| id).collect();
    out.sort_unstable();
    out
}

/// splitmix64's output function: a bijection of the ids, well mixed.
fn rank(id: u64) -> u64 {
    let mut z = id.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// What an update knows of the library now.
struct Now<'a> {
    place_of: HashMap<u64, usize>,
    /// Grids per place index.
    counts: Vec<usize>,
    places: usize,
    names: &'a [String],
    scores: &'a SelfScores,
}

impl Now<'_> {
    fn count(&self, place: usize) -> usize {
        self.counts.get(place).copied().unwrap_or(0)
    }

    /// Grids of the place named `name` now (0 when it is gone).
    fn count_named(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).map_or(0, |p| self.count(p))
    }
}

impl SampleBook {
    /// An empty book for samples registered under `cfg`, at most `limit` of them.
    pub fn new(cfg: &RecognizeConfig, limit: usize) -> Self {
        Self {
            format: FORMAT.into(),
            version: VERSION,
            config: *cfg,
            limit,
            kept_places: KEPT_PLACES,
            covered_through: None,
            samples: Vec::new(),
            known_places: Vec::new(),
        }
    }

    /// The book keeping the best matches of `n` other places a sample (at least 2) instead of
    /// [`KEPT_PLACES`]: fewer lists to hold, more samples searched again as places come and go.
    pub fn keeping_places(self, n: usize) -> Self {
        Self { kept_places: n.max(2), ..self }
    }

    /// The library's stored book when it is current (stored at the library's revision) and its
    /// samples were registered as `cfg` registers; `None` otherwise (also for a book that does not
    /// read).
    pub fn current<L: Library>(lib: &L, cfg: &RecognizeConfig) -> Result<Option<Self>, L::Error> {
        let Some(rev) = lib.revision()? else { return Ok(None) };
        let Some((at, text)) = lib.stored_calibration(BOOK_NAME)? else { return Ok(None) };
        let book = Self::from_json(&text).ok().flatten();
        Ok(book.filter(|b| at == rev && b.record().registered_as(cfg)))
    }

    /// Whether the book keeps samples registered as `cfg` registers, at most `limit` of them.
    pub fn fits(&self, cfg: &RecognizeConfig, limit: usize) -> bool {
        self.limit == limit && self.record().registered_as(cfg)
    }

    /// The configuration the samples were registered with.
    pub fn config(&self) -> &RecognizeConfig {
        &self.config
    }

    /// The calibration the book gives: known and unknown samples of every sample grid, by id.
    pub fn record(&self) -> CalibrationRecord {
        let samples = self
            .samples
            .iter()
            .flat_map(|s| {
                let known = s.known.map(|features| OpenSetSample { features, unknown: false });
                let unknown = s.unknown.map(|features| OpenSetSample { features, unknown: true });
                known.into_iter().chain(unknown)
            })
            .collect();
        CalibrationRecord::new(&self.config, self.samples.len(), samples)
    }

    /// The book as JSON text (floats exact).
    pub fn to_json(&self) -> String {
        // Strings, numbers and arrays of finite floats always serialise.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// A book from its JSON text; `None` when it is of another format or version, an error when it is
    /// ours and does not parse.
    pub fn from_json(text: &str) -> Result<Option<Self>, PlaceError> {
        let book: Option<Self> = versioned_json(text, "open-set sample book", FORMAT, VERSION)?;
        book.map(|b| b.record().check().map(|()| b)).transpose()
    }

    /// The book brought up to `lib` as it is now (see the module docs for what that registers);
    /// `progress(done, total)` is told the registrations so far.
    pub fn update<L: Library>(
        mut self,
        lib: &L,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<(Self, BookUpdate), L::Error> {
        let ids = lib.ids();
        let scores = self_scores(lib, &self.config.metric)?;
        let places = lib.places().len();
        let mut counts = vec![0usize; places];
        for &(_, p) in &ids {
            if let Some(c) = counts.get_mut(p) {
                *c += 1;
            }
        }
        let names = lib.places();
        let now = Now { place_of: ids.iter().copied().collect(), counts, places, names, scores: &scores };
        // Places of the grids the lists hold, by name (indices move when a place goes), as they were:
        // the forgotten grids are gone from `now`.
        let before: HashMap<u64, String> = self.known_places.drain(..).collect();
        let chosen = calibration_grids(&ids, self.limit);
        let chosen_set: HashSet<u64> = chosen.iter().copied().collect();
        let new_ids: Vec<u64> =
            ids.iter().map(|e| e.0).filter(|&id| self.covered_through.is_none_or(|c| id > c)).collect();
        // Samples that stay, without the matches of grids forgotten.
        let mut kept: Vec<BookSample> =
            std::mem::take(&mut self.samples).into_iter().filter(|s| chosen_set.contains(&s.id)).collect();
        // A sample its forgotten grids leave inexact enters again, searched in full.
        kept.retain_mut(|s| !s.forget(&now, &before));
        // With most of the library new, a search of the whole library costs about the same.
        if 2 * new_ids.len() > ids.len() {
            kept.clear();
        }
        let kept_ids: HashSet<u64> = kept.iter().map(|s| s.id).collect();
        let mut entering: Vec<u64> = chosen.iter().copied().filter(|id| !kept_ids.contains(id)).collect();
        let mut cost = BookUpdate { new_grids: new_ids.len(), ..BookUpdate::default() };
        let total = kept.len() * new_ids.len() + entering.len() * ids.len();
        progress(0, total);
        if !kept.is_empty() && !new_ids.is_empty() {
            self.register_new(&mut kept, &new_ids, lib, &now, progress, total)?;
            cost.registrations += kept.len() * new_ids.len();
        }
        // Features from the lists, where they are exact; else the sample is searched again.
        let mut samples = Vec::with_capacity(chosen.len());
        for mut s in kept {
            match s.features_from_lists(&now) {
                Some((known, unknown)) => {
                    (s.known, s.unknown) = (known, unknown);
                    samples.push(s);
                }
                None => entering.push(s.id),
            }
        }
        entering.sort_unstable();
        let done = cost.registrations;
        let total = done + entering.len() * ids.len();
        for chunk in lib.grids_of(&entering)?.chunks(64) {
            let queries: Vec<EvidenceGrid> = chunk.iter().map(|g| g.2.clone()).collect();
            for ((id, place, g), r) in chunk.iter().zip(lib.recognize_all(&queries, &self.config)?) {
                samples.push(BookSample::from_search(
                    *id,
                    *place,
                    g,
                    &r,
                    &self.config,
                    self.kept_places,
                    &now,
                ));
            }
            cost.registrations += chunk.len() * ids.len();
            cost.full_searches += chunk.len();
            progress(cost.registrations, total);
        }
        samples.sort_unstable_by_key(|s| s.id);
        let held: HashSet<u64> =
            samples.iter().flat_map(|s| s.others.iter().chain(&s.best).map(|m| m.0)).collect();
        self.known_places = ids
            .iter()
            .filter(|(id, _)| held.contains(id))
            .filter_map(|&(id, p)| Some((id, names.get(p)?.clone())))
            .collect();
        self.samples = samples;
        self.covered_through = ids.iter().map(|e| e.0).max().or(self.covered_through);
        cost.samples = self.samples.len();
        Ok((self, cost))
    }

    /// The route filter's held-out matches ([`crate::filter::HeldOut`]): each sample grid's place and
    /// its best score per place of `lib` (the library the book is current for), itself left out; a
    /// place without a positive score gets −∞, which the calibration's features read as no support
    /// (as a score at or below 0). Exactly what registering the sample grids against the library gives.
    pub fn held_out<L: Library>(&self, lib: &L) -> Vec<HeldOut> {
        let place_of: HashMap<u64, usize> = lib.ids().into_iter().collect();
        let places = lib.places().len();
        self.samples
            .iter()
            .filter_map(|s| {
                let truth = *place_of.get(&s.id)?;
                let mut scores = vec![f64::NEG_INFINITY; places];
                for (id, score) in &s.best {
                    if let Some(v) = place_of.get(id).and_then(|&p| scores.get_mut(p)) {
                        *v = *score;
                    }
                }
                Some(HeldOut { truth, scores })
            })
            .collect()
    }

    /// The sample grids' ids, by id.
    pub fn sample_ids(&self) -> Vec<u64> {
        self.samples.iter().map(|s| s.id).collect()
    }

    /// Registers every kept sample grid against the new grids and adds the matches to its lists.
    fn register_new<L: Library>(
        &self,
        kept: &mut [BookSample],
        new_ids: &[u64],
        lib: &L,
        now: &Now<'_>,
        progress: &(dyn Fn(usize, usize) + Sync),
        total: usize,
    ) -> Result<(), L::Error> {
        let mut fresh = PlaceLibrary::new();
        let mut fresh_ids = Vec::with_capacity(new_ids.len());
        for (id, place, g) in lib.grids_of(new_ids)? {
            let name = lib.places().get(place).ok_or(PlaceError::UnknownEntry { id })?;
            fresh.insert(name, g, Default::default())?;
            fresh_ids.push((id, place));
        }
        let kept_grids = lib.grids_of(&kept.iter().map(|s| s.id).collect::<Vec<_>>())?;
        let mut new_of: HashMap<usize, usize> = HashMap::new();
        for &(_, p) in &fresh_ids {
            *new_of.entry(p).or_default() += 1;
        }
        let one = RecognizeConfig { parallel: false, ..self.config };
        let done = std::sync::atomic::AtomicUsize::new(0);
        let results: Vec<Result<Recognition, PlaceError>> = kept_grids
            .par_iter()
            .map(|(_, _, g)| {
                let r = fresh.recognize(g, &one);
                let d = done.fetch_add(new_ids.len(), std::sync::atomic::Ordering::Relaxed);
                progress(d + new_ids.len(), total);
                r
            })
            .collect();
        for ((s, (_, own_place, g)), r) in kept.iter_mut().zip(&kept_grids).zip(results) {
            let sq = self_score(g, &self.config.metric);
            // The fresh library's entries are in `new_ids` order: match k is new grid k.
            let mut matches: Vec<(u64, usize, f64, f64)> = r?
                .matches
                .iter()
                .zip(&fresh_ids)
                .map(|((_, reg), &(id, place))| {
                    let ss = now.scores.get(&id).map_or(0.0, |e| e.1);
                    (id, place, similarity(reg.score, sq, ss), reg.score)
                })
                .collect();
            // Best first, as a search of the whole library fills the lists: a new place's best grid
            // comes before its others, so they do not fall below a floor its weaker grids raised.
            matches.sort_by(|a, b| order(&(a.0, a.2), &(b.0, b.2)));
            let mut seen: HashSet<usize> = HashSet::new();
            for (id, place, sim, score) in matches {
                s.insert_best((id, score), place, now);
                if place == *own_place {
                    insert_own(&mut s.own, (id, sim));
                } else {
                    // A place with no grid before this one (none stored before, none of the new ones
                    // seen yet) has had none dropped.
                    let first = seen.insert(place) && new_of.get(&place) == Some(&now.count(place));
                    s.insert_other((id, sim), place, first, self.kept_places, now);
                }
            }
        }
        Ok(())
    }
}

/// Best first; ties by id.
fn order(a: &Kept, b: &Kept) -> std::cmp::Ordering {
    b.1.total_cmp(&a.1).then(a.0.cmp(&b.0))
}

fn insert_own(own: &mut Vec<Kept>, m: Kept) {
    own.push(m);
    own.sort_by(order);
    own.truncate(SUPPORT_GRIDS);
}

impl BookSample {
    /// The sample from its search of the whole library: features from every match, lists of the best.
    fn from_search(
        id: u64,
        place: usize,
        grid: &EvidenceGrid,
        r: &Recognition,
        cfg: &RecognizeConfig,
        kept_places: usize,
        now: &Now<'_>,
    ) -> Self {
        let sq = self_score(grid, &cfg.metric);
        let known = (now.count(place) > 1)
            .then(|| evidence(now.scores, now.places, sq, r, |j, _| j == id).map(|e| e.features()))
            .flatten();
        let unknown = evidence(now.scores, now.places, sq, r, |_, p| p == place).map(|e| e.features());
        let mut own = Vec::new();
        let mut by_place: HashMap<usize, Vec<Kept>> = HashMap::new();
        let mut best: Vec<Option<Kept>> = vec![None; now.places];
        for (j, reg) in &r.matches {
            let Some(&(p, ss)) = now.scores.get(j) else { continue };
            if *j == id {
                continue;
            }
            // The first of a place's best scores, in library order (as the filter's calibration takes it).
            if reg.score > 0.0 {
                if let Some(b) = best.get_mut(p) {
                    if b.is_none_or(|k| reg.score > k.1) {
                        *b = Some((*j, reg.score));
                    }
                }
            }
            let m = (*j, similarity(reg.score, sq, ss));
            if p == place {
                own.push(m);
            } else {
                by_place.entry(p).or_default().push(m);
            }
        }
        own.sort_by(order);
        own.truncate(SUPPORT_GRIDS);
        let mut groups: Vec<(usize, Vec<Kept>)> = by_place
            .into_iter()
            .map(|(p, mut v)| {
                v.sort_by(order);
                v.truncate(SUPPORT_GRIDS);
                (p, v)
            })
            .collect();
        groups.sort_by(|a, b| order(&a.1[0], &b.1[0]).then(a.0.cmp(&b.0)));
        let floor = groups.get(kept_places).map(|g| g.1[0].1);
        let mut others: Vec<Kept> = groups.into_iter().take(kept_places).flat_map(|g| g.1).collect();
        others.sort_by(order);
        let best = best.into_iter().flatten().collect();
        Self { id, own, others, floor, bounds: Vec::new(), best, known, unknown }
    }

    /// Drops the matches of forgotten grids; `true` when the sample must be searched again (its own
    /// place lost a kept match while it has grids the list dropped, which may now belong in it).
    ///
    /// Another place that lost a kept match while it has grids the list dropped is dropped whole: the
    /// floor rises to its best, which bounds every grid of it.
    fn forget(&mut self, now: &Now<'_>, before: &HashMap<u64, String>) -> bool {
        let present = |id: &u64| now.place_of.contains_key(id);
        let own_before = self.own.len();
        self.own.retain(|(id, _)| present(id));
        let own_others = now.place_of.get(&self.id).map_or(0, |&p| now.count(p).saturating_sub(1));
        let mut stale = self.own.len() < own_before && own_others > self.own.len();
        // A place's best score gone while the place has grids left: its next best is not known.
        let lost_best = self.best.iter().filter(|(id, _)| !present(id));
        stale |= lost_best.clone().any(|(id, _)| before.get(id).is_none_or(|name| now.count_named(name) > 0));
        self.best.retain(|(id, _)| present(id));
        let lost: HashSet<&String> =
            self.others.iter().filter(|(id, _)| !present(id)).filter_map(|(id, _)| before.get(id)).collect();
        for q in lost {
            let of_q = |id: &u64| before.get(id) == Some(q);
            let best =
                self.others.iter().filter(|(id, _)| of_q(id)).map(|m| m.1).fold(f64::NEG_INFINITY, f64::max);
            let remaining = self.others.iter().filter(|(id, _)| of_q(id) && present(id)).count();
            // All of the place's grids are still kept (or none is left): the list still holds its best.
            if now.count_named(q) != remaining {
                self.others.retain(|(id, _)| !of_q(id));
                self.bounds.retain(|b| &b.0 != q);
                self.floor = Some(self.floor.map_or(best, |f| f.max(best)));
            }
        }
        self.others.retain(|(id, _)| present(id));
        self.bounds.retain(|b| now.count_named(&b.0) > 0);
        stale
    }

    /// Adds a new grid's raw score to its place's best (kept only when positive).
    fn insert_best(&mut self, m: Kept, place: usize, now: &Now<'_>) {
        if m.1.is_nan() || m.1 <= 0.0 {
            return;
        }
        match self.best.iter_mut().find(|k| now.place_of.get(&k.0) == Some(&place)) {
            Some(k) if m.1 > k.1 => *k = m,
            Some(_) => {}
            None => self.best.push(m),
        }
    }

    /// Adds a match of another place: into its place's best, or as a new place that displaces the
    /// weakest kept one (raising the floor to that one's best), or to the floor.
    /// `first`: no grid of the place came before this one (so none was dropped).
    fn insert_other(&mut self, m: Kept, place: usize, first: bool, kept_places: usize, now: &Now<'_>) {
        let place_of = |id: &u64| now.place_of.get(id).copied();
        let same: Vec<usize> =
            (0..self.others.len()).filter(|&i| place_of(&self.others[i].0) == Some(place)).collect();
        if !same.is_empty() {
            if same.len() < SUPPORT_GRIDS {
                self.others.push(m);
            } else if let Some(&worst) =
                same.iter().max_by(|&&a, &&b| order(&self.others[a], &self.others[b]))
            {
                if order(&m, &self.others[worst]).is_lt() {
                    self.others[worst] = m;
                }
            }
        } else {
            // Each kept place's best (the list is best first, so its first match).
            let mut bests: Vec<(usize, Kept)> = Vec::new();
            for k in &self.others {
                if let Some(p) = place_of(&k.0) {
                    if !bests.iter().any(|b| b.0 == p) {
                        bests.push((p, *k));
                    }
                }
            }
            // The place's grids seen before were dropped below the floor (if any was).
            let name = |p: usize| now.names.get(p).cloned().unwrap_or_default();
            let enter = |s: &mut Self| {
                s.bounds.retain(|b| b.0 != name(place));
                if let Some(f) = s.floor.filter(|_| !first) {
                    s.bounds.push((name(place), f));
                }
                s.others.push(m);
            };
            if bests.len() < kept_places {
                enter(self);
            } else if let Some(&(weakest, best)) = bests.last() {
                if m.1 > best.1 {
                    enter(self);
                    self.others.retain(|k| place_of(&k.0) != Some(weakest));
                    self.bounds.retain(|b| b.0 != name(weakest));
                    self.floor = Some(self.floor.map_or(best.1, |f| f.max(best.1)));
                } else {
                    self.floor = Some(self.floor.map_or(m.1, |f| f.max(m.1)));
                }
            }
        }
        self.others.sort_by(order);
    }

    /// The known and unknown features from the kept lists, or `None` when the lists cannot give them
    /// exactly (the full search's features are then needed).
    #[allow(clippy::type_complexity)]
    fn features_from_lists(
        &self,
        now: &Now<'_>,
    ) -> Option<(Option<[f64; FEATURES]>, Option<[f64; FEATURES]>)> {
        let own_place = *now.place_of.get(&self.id)?;
        let place = |id: &u64| now.place_of.get(id).copied();
        let others: Vec<(usize, f64)> =
            self.others.iter().filter_map(|(id, s)| Some((place(id)?, *s))).collect();
        let own_count = now.count(own_place).saturating_sub(1);
        let unknown = self.exact(&others, now, own_place, None)?;
        let known = if own_count > 0 {
            // Its own place's best are all kept unless one was forgotten.
            if self.own.len() < own_count.min(SUPPORT_GRIDS) {
                return None;
            }
            let all: Vec<(usize, f64)> =
                self.own.iter().map(|&(_, s)| (own_place, s)).chain(others).collect();
            self.exact(&all, now, own_place, Some(own_count))?
        } else {
            None
        };
        Some((known, unknown))
    }

    /// The features of `matches`, `Some(None)` when there are none, `None` when a match dropped below
    /// the floor could change them. `own_count`: the own place's other grids, when it is among them.
    fn exact(
        &self,
        matches: &[(usize, f64)],
        now: &Now<'_>,
        own_place: usize,
        own_count: Option<usize>,
    ) -> Option<Option<[f64; FEATURES]>> {
        let Some((best, e)) = Evidence::from_similarities(now.places, matches.iter().copied()) else {
            // Nothing kept: exact only when no other place's match was ever dropped.
            return self.floor.is_none().then_some(None);
        };
        // All similarities are at least 0: a best of 0 makes every feature 0, whichever place it is,
        // unless a match dropped with its place (under the floor or a place's bound) may be above 0.
        let nothing_dropped_above_zero =
            self.floor.is_none_or(|f| f <= 0.0) && self.bounds.iter().all(|b| b.1 <= 0.0);
        if e.similarity == 0.0 && nothing_dropped_above_zero {
            return Some(Some(e.features()));
        }
        let floor = self.floor.unwrap_or(f64::NEG_INFINITY);
        // A dropped place may be as good as the best (ties go by place index) or the runner-up.
        if self.floor.is_some() && (e.similarity <= floor || e.runner_up < floor) {
            return None;
        }
        if best != own_place || own_count.is_none() {
            // Its support: every grid of the best place the full search would average must be kept
            // (a forgotten one is not), and no dropped one of that place above them.
            let kept: Vec<f64> = matches.iter().filter(|m| m.0 == best).map(|m| m.1).collect();
            let wanted = now.count(best).min(SUPPORT_GRIDS);
            let name = now.names.get(best).map(String::as_str);
            let bound =
                self.bounds.iter().find(|b| Some(b.0.as_str()) == name).map_or(f64::NEG_INFINITY, |b| b.1);
            if kept.len() < wanted || kept.iter().take(wanted).any(|&s| s < bound) {
                return None;
            }
        }
        Some(Some(e.features()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_choice_is_uniform_bounded_and_stays_as_grids_are_added() {
        let ids: Vec<(u64, usize)> = (0..1000).map(|i| (i, 0)).collect();
        let first = calibration_grids(&ids[..500], 50);
        let later = calibration_grids(&ids, 50);
        assert_eq!((first.len(), later.len()), (50, 50));
        // About half the sample of 1,000 grids comes from the first 500, and of those all were chosen
        // from the 500 already.
        let early: Vec<u64> = later.iter().copied().filter(|&id| id < 500).collect();
        assert!((15..=35).contains(&early.len()), "{}", early.len());
        assert!(early.iter().all(|id| first.contains(id)));
        assert_eq!(calibration_grids(&ids[..10], 50).len(), 10);
    }
}
