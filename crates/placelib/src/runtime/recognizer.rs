//! [`Recognizer`]: recognition's "unknown place" answer, from the library's stored calibration when it
//! is current, else from a calibration fitted now on a fixed choice of stored grids.
//!
//! A calibration's samples (the [`crate::openset`] features of stored grids registered against the
//! rest of the library: against their own place's other grids, known; with their own place left out,
//! unknown) are kept as a [`CalibrationRecord`] with the library's revision, so any prior can be
//! fitted from them later.

use super::{calibration_grids, Library};
use crate::error::{invalid, PlaceError};
use crate::library::{Recognition, RecognizeConfig};
use crate::metric::Metric;
use crate::openset::{self_score, similarity, Evidence, OpenSet, OpenSetSample, DEFAULT_PRIOR_UNKNOWN};
use crate::register::SearchOptions;
use evgrid::EvidenceGrid;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// The name of the open-set calibration among a library's stored calibrations.
pub const CALIBRATION_NAME: &str = "open-set";
const FORMAT: &str = "placelearn-open-set";
const VERSION: u32 = 1;

/// Stored grids an open-set calibration registers against the library, by default.
pub const CALIBRATION_SAMPLES: usize = 200;

/// How the open-set model is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenSetOptions {
    /// Prior probability that a query comes from a place the library lacks.
    pub unknown_prior: f64,
    /// Most stored grids a calibration registers against the library (a fixed, uniform choice:
    /// [`super::calibration_grids`]).
    pub calibration_grids: usize,
}

impl Default for OpenSetOptions {
    fn default() -> Self {
        Self { unknown_prior: DEFAULT_PRIOR_UNKNOWN, calibration_grids: CALIBRATION_SAMPLES }
    }
}

/// A stored calibration: the samples and what they came from (docs/formats.md, "open-set calibration").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationRecord {
    format: String,
    version: u32,
    /// The metric the scores were registered with.
    pub metric: String,
    /// The search they were registered with (window, rotation); absent in records written before it
    /// was kept, which were registered with the default search.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search: Option<String>,
    /// Stored grids registered.
    pub grids: usize,
    /// The samples.
    pub samples: Vec<OpenSetSample>,
}

impl CalibrationRecord {
    /// A record of `samples` from `grids` stored grids registered under `cfg` (its metric and search).
    pub fn new(cfg: &RecognizeConfig, grids: usize, samples: Vec<OpenSetSample>) -> Self {
        Self {
            format: FORMAT.into(),
            version: VERSION,
            metric: metric_name(&cfg.metric),
            search: Some(search_name(&cfg.search)),
            grids,
            samples,
        }
    }

    /// Whether the samples were registered as `cfg` registers (the same metric and search).
    pub fn registered_as(&self, cfg: &RecognizeConfig) -> bool {
        let default_search = search_name(&SearchOptions::default());
        self.metric == metric_name(&cfg.metric)
            && self.search.as_deref().unwrap_or(&default_search) == search_name(&cfg.search)
    }

    /// The record as JSON text (floats exact).
    pub fn to_json(&self) -> String {
        // A struct of strings, numbers and arrays of finite floats always serialises.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// A record from its JSON text; `None` when it is of another format or version (a newer
    /// placelearn's, whatever its fields), an error when it is ours and does not parse.
    pub fn from_json(text: &str) -> Result<Option<Self>, PlaceError> {
        let r: Option<Self> = versioned_json(text, "open-set calibration", FORMAT, VERSION)?;
        r.map(|r| r.check().map(|()| r)).transpose()
    }

    /// Refuses a record no calibration writes: features outside what similarities can be (each in
    /// [-2, 2]; NaN and infinities included), or more samples than two a grid.
    pub(super) fn check(&self) -> Result<(), PlaceError> {
        let bad = |why: String| Err(PlaceError::Malformed(format!("open-set calibration: {why}")));
        if self.samples.len() > 2 * self.grids {
            return bad(format!(
                "{} samples from {} grids (at most two a grid)",
                self.samples.len(),
                self.grids
            ));
        }
        if let Some(s) = self.samples.iter().find(|s| s.features.iter().any(|f| !(-2.0..=2.0).contains(f))) {
            return bad(format!("a sample's features {:?} are outside [-2, 2]", s.features));
        }
        Ok(())
    }
}

/// A value of ours from its JSON text: `None` when its `format` or `version` is another's (whatever its
/// fields), an error naming `what` when it is ours and does not parse.
pub(super) fn versioned_json<T: serde::de::DeserializeOwned>(
    text: &str,
    what: &str,
    format: &str,
    version: u32,
) -> Result<Option<T>, PlaceError> {
    let bad = |e: serde_json::Error| PlaceError::Malformed(format!("{what}: {e}"));
    let v: serde_json::Value = serde_json::from_str(text).map_err(bad)?;
    if v["format"] != format || v["version"] != version {
        return Ok(None);
    }
    serde_json::from_value(v).map(Some).map_err(bad)
}

fn metric_name(m: &Metric) -> String {
    format!("{m:?}")
}

fn search_name(s: &SearchOptions) -> String {
    format!("{s:?}")
}

/// How [`Recognizer::for_library`] had its model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FitNote {
    /// From the library's stored calibration (else fitted now).
    pub stored: bool,
    /// Stored grids the samples came from.
    pub grids: usize,
    /// Why no stored calibration was used (`None` when one was).
    pub why_fitted: Option<&'static str>,
}

/// The open-set answer for one library: P(unknown) of a recognised query.
#[derive(Debug, Clone)]
pub struct Recognizer {
    model: OpenSet,
    /// Entry id -> (place index, self score).
    entries: SelfScores,
    places: usize,
    metric: Metric,
    samples: Vec<OpenSetSample>,
}

/// Whether a library of these entries can learn an unknown-place model: two places, one of them with
/// two grids (a known sample needs a place's other grid).
pub fn can_learn(ids: &[(u64, usize)]) -> bool {
    let mut per_place: HashMap<usize, usize> = HashMap::new();
    for (_, p) in ids {
        *per_place.entry(*p).or_default() += 1;
    }
    per_place.len() >= 2 && per_place.values().any(|&n| n >= 2)
}

impl Recognizer {
    /// A recognizer with `samples` fitted to `prior_unknown`, for `lib` under `metric`.
    pub fn new<L: Library>(
        lib: &L,
        metric: &Metric,
        samples: Vec<OpenSetSample>,
        prior_unknown: f64,
    ) -> Result<Self, L::Error> {
        let entries = self_scores(lib, metric)?;
        Self::fitted(lib, entries, metric, samples, prior_unknown)
    }

    /// [`Recognizer::new`] with the library's self scores read already.
    fn fitted<L: Library>(
        lib: &L,
        entries: SelfScores,
        metric: &Metric,
        samples: Vec<OpenSetSample>,
        prior_unknown: f64,
    ) -> Result<Self, L::Error> {
        let places = lib.places().len();
        if places < 2 {
            return Err(invalid("places", places, "telling an unknown place needs at least two").into());
        }
        let model = OpenSet::fit(&samples, prior_unknown)?;
        Ok(Self { model, entries, places, metric: *metric, samples })
    }

    /// The library's recognizer: its stored calibration when that is current (same revision, format,
    /// metric and search), else a calibration of up to `o.calibration_grids` stored grids fitted now
    /// ([`Recognizer::calibration_samples`]: one full search per grid, the cost to expect on a large
    /// library; `progress` is told the grids registered so far). Fails when the library cannot learn
    /// a model (check [`can_learn`] first). Build it again when the library's revision changes: it
    /// knows the entries of the snapshot it was made from, and answers for the same `cfg`.
    pub fn for_library<L: Library>(
        lib: &L,
        cfg: &RecognizeConfig,
        o: &OpenSetOptions,
        progress: &dyn Fn(usize),
    ) -> Result<(Self, FitNote), L::Error> {
        let mut why = "the library keeps no calibration";
        let mut stored = None;
        if let Some(rev) = lib.revision()? {
            why = "none stored";
            if let Some((at, text)) = lib.stored_calibration(CALIBRATION_NAME)? {
                // A stored one that does not read is derived data: fitted again, and said so.
                match CalibrationRecord::from_json(&text) {
                    Err(_) => why = "the stored one does not read",
                    Ok(None) => why = "the stored one is of another version",
                    Ok(Some(_)) if at != rev => why = "the library changed since it was stored",
                    Ok(Some(c)) if !c.registered_as(cfg) => {
                        why = "the stored one was registered with another metric or search"
                    }
                    Ok(Some(c)) => stored = Some(c),
                }
            }
        }
        // Self scores are read once (for a metric other than LPS that reads every stored grid).
        let entries = self_scores(lib, &cfg.metric)?;
        let (samples, note) = match stored {
            Some(c) => {
                let note = FitNote { stored: true, grids: c.grids, why_fitted: None };
                (c.samples, note)
            }
            None => {
                let (samples, grids) = samples_with(lib, &entries, cfg, o.calibration_grids, progress)?;
                (samples, FitNote { stored: false, grids, why_fitted: Some(why) })
            }
        };
        Ok((Self::fitted(lib, entries, &cfg.metric, samples, o.unknown_prior)?, note))
    }

    /// Calibration samples: up to `limit` stored grids ([`super::calibration_grids`]), each registered
    /// against the whole library (a full search each); a grid whose place has another grid gives a
    /// known sample (itself left out), every grid an unknown one (its place left out). Returns the
    /// samples and the grids registered.
    pub fn calibration_samples<L: Library>(
        lib: &L,
        cfg: &RecognizeConfig,
        limit: usize,
        progress: &dyn Fn(usize),
    ) -> Result<(Vec<OpenSetSample>, usize), L::Error> {
        samples_with(lib, &self_scores(lib, &cfg.metric)?, cfg, limit, progress)
    }

    /// P(unknown) of a query recognised against the library (`r` from [`Library::recognize_all`], with
    /// the `cfg` the recognizer was made for); `None` when no match names a known entry. The answer
    /// is "unknown place" when [`crate::openset::answers_unknown`] says so (above one half).
    pub fn p_unknown(&self, query: &EvidenceGrid, r: &Recognition) -> Option<f64> {
        let sq = self_score(query, &self.metric);
        evidence(&self.entries, self.places, sq, r, |_, _| false).map(|e| self.model.probability_unknown(&e))
    }

    /// The fitted model.
    pub fn model(&self) -> &OpenSet {
        &self.model
    }

    /// The samples it was fitted on.
    pub fn samples(&self) -> &[OpenSetSample] {
        &self.samples
    }
}

/// Entry id -> (place index, self score).
pub(super) type SelfScores = HashMap<u64, (usize, f64)>;

pub(super) fn self_scores<L: Library>(lib: &L, metric: &Metric) -> Result<SelfScores, L::Error> {
    Ok(lib.self_scores(metric)?.into_iter().map(|(id, p, s)| (id, (p, s))).collect())
}

/// [`Recognizer::calibration_samples`] with the library's self scores read already.
fn samples_with<L: Library>(
    lib: &L,
    entries: &SelfScores,
    cfg: &RecognizeConfig,
    limit: usize,
    progress: &dyn Fn(usize),
) -> Result<(Vec<OpenSetSample>, usize), L::Error> {
    let places = lib.places().len();
    let ids = lib.ids();
    let chosen = calibration_grids(&ids, limit);
    let grids = lib.grids_of(&chosen)?;
    let mut count_by_place = vec![0usize; places];
    for (_, p) in &ids {
        if let Some(c) = count_by_place.get_mut(*p) {
            *c += 1;
        }
    }
    let mut samples = Vec::with_capacity(2 * grids.len());
    let mut done = 0;
    for chunk in grids.chunks(64) {
        let queries: Vec<EvidenceGrid> = chunk.iter().map(|g| g.2.clone()).collect();
        for ((id, place, g), r) in chunk.iter().zip(lib.recognize_all(&queries, cfg)?) {
            let sq = self_score(g, &cfg.metric);
            if count_by_place.get(*place).is_some_and(|&n| n > 1) {
                if let Some(e) = evidence(entries, places, sq, &r, |j, _| j == *id) {
                    samples.push(OpenSetSample { features: e.features(), unknown: false });
                }
            }
            if let Some(e) = evidence(entries, places, sq, &r, |_, p| p == *place) {
                samples.push(OpenSetSample { features: e.features(), unknown: true });
            }
        }
        done += chunk.len();
        progress(done);
    }
    Ok((samples, grids.len()))
}

/// A query's evidence from its registrations, skipping the entries `skip` says to.
pub(super) fn evidence(
    entries: &SelfScores,
    places: usize,
    query_self_score: f64,
    r: &Recognition,
    skip: impl Fn(u64, usize) -> bool,
) -> Option<Evidence> {
    let sims = r.matches.iter().filter_map(|(id, reg)| {
        let &(place, ss) = entries.get(id)?;
        (!skip(*id, place)).then(|| (place, similarity(reg.score, query_self_score, ss)))
    });
    Evidence::from_similarities(places, sims).map(|(_, e)| e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_needs_two_places_and_a_place_of_two() {
        let ids = [(0, 0), (1, 0), (2, 0), (3, 1), (4, 2), (5, 2)];
        assert!(can_learn(&ids) && !can_learn(&[(0, 0), (1, 1)]) && !can_learn(&[(0, 0), (1, 0)]));
    }

    #[test]
    fn a_record_reads_back_and_another_version_is_not_used() {
        let s = vec![OpenSetSample { features: [0.25, 0.1, 0.3], unknown: true }];
        let cfg = RecognizeConfig::default();
        let r = CalibrationRecord::new(&cfg, 7, s);
        assert_eq!(CalibrationRecord::from_json(&r.to_json()).ok().flatten(), Some(r.clone()));
        assert!(r.registered_as(&cfg));
        // Another search (a window, a rotation) or metric registers otherwise: the record is not used.
        let windowed =
            RecognizeConfig { search: SearchOptions { window: Some(0), ..SearchOptions::default() }, ..cfg };
        assert!(!r.registered_as(&windowed));
        assert!(!r.registered_as(&RecognizeConfig { metric: Metric::Mb, ..cfg }));
        // A record written before the search was kept was registered with the default search.
        let old = CalibrationRecord { search: None, ..r.clone() };
        assert!(old.registered_as(&cfg) && !old.registered_as(&windowed));
        // Another version is not used, whatever its fields; our own that does not parse is an error.
        let newer = r.to_json().replace("\"version\":1", "\"version\":2").replace("\"samples\"", "\"other\"");
        assert_eq!(CalibrationRecord::from_json(&newer).ok().flatten(), None);
        assert!(CalibrationRecord::from_json("{").is_err());
        let damaged = r.to_json().replace("\"grids\":7", "\"grids\":\"x\"");
        assert!(CalibrationRecord::from_json(&damaged).is_err());
        // Values no calibration writes: a feature out of range (it made P(unknown) NaN), more samples
        // than two a grid.
        let huge = r.to_json().replace("0.25", "1e300");
        assert!(CalibrationRecord::from_json(&huge).is_err());
        let one = OpenSetSample { features: [0.25, 0.1, 0.3], unknown: true };
        let many = CalibrationRecord::new(&cfg, 1, vec![one; 3]).to_json();
        assert!(CalibrationRecord::from_json(&many).is_err());
    }
}
