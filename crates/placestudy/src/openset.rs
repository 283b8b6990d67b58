//! The open-set study and the discovery study, replayed from a building's score matrix (grids in place
//! order, `cases` per place, the first `stored` of every place the library; see [`super::building`]).
//!
//! **Open set.** The places are split into `folds` folds by index (`p % folds`); in turn each fold's
//! places are held out of the library. The model is fitted on the library alone
//! ([`placelib::openset::held_out_samples`] over its stored grids, with the held-out fraction as the prior);
//! every test case of every place is then a query: of a known place, or of a held-out one. Pooled over
//! the folds: the AUROC of `P(unknown)` for held-out against known queries, the ROC curve, the
//! accuracy-coverage curve on known queries, the accuracy on known queries with and without "unknown"
//! answers, the fraction of held-out queries answered "unknown", and the reliability of `P(unknown)`.
//!
//! **Discovery.** A tour senses each place `visits` times (case `v` at visit `v`), in a random order;
//! [`placelib::discovery::discover`] forms places from the unlabelled grids with a model fitted on other
//! buildings' libraries, and the partition is scored against the true places.

use super::{run_rng, ScoreMatrix};
use crate::error::{invalid, Result};
use crate::stats::{calibration_error, ReliabilityBin};
use placelib::decision::{Match, Rule, Tally};
use placelib::discovery::{adjusted_rand_index, discover, normalized_mutual_information, DiscoveryConfig};
use placelib::openset::{
    accuracy_coverage, answers_unknown, auroc, held_out_samples, matrix_evidence, roc_curve, OpenSet,
    OpenSetSample,
};
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// Folds of places held out in turn.
pub const OPEN_SET_FOLDS: usize = 3;

/// The open-set study's results for one grid set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenSetResult {
    /// Queries of known places and of held-out places, over all folds.
    pub queries: [usize; 2],
    /// Calibration samples, over all folds.
    pub samples: usize,
    /// AUROC of `P(unknown)`, held-out queries positive.
    pub auroc: f64,
    /// ROC curve, `(false positive rate, true positive rate)`.
    pub roc: Vec<(f64, f64)>,
    /// Accuracy-coverage on known queries, `(coverage, accuracy)`.
    pub coverage: Vec<(f64, f64)>,
    /// Top-1 accuracy on known queries, never answering "unknown".
    pub closed_accuracy: f64,
    /// Top-1 accuracy on known queries when "unknown" answers are on (an "unknown" answer is wrong).
    pub open_accuracy: f64,
    /// Fraction of held-out queries answered "unknown".
    pub unknown_detected: f64,
    /// Expected calibration error of `P(unknown)` (10 bins) and its reliability bins.
    pub ece: f64,
    /// Reliability of `P(unknown)`: per bin, the fraction of queries of held-out places.
    pub reliability: Vec<ReliabilityBin>,
    /// Each query's `(P(unknown), held out)`, for pooling over grid sets.
    pub predictions: Vec<(f64, bool)>,
}

fn check_layout(m: &ScoreMatrix, cases: usize, stored: usize) -> Result<usize> {
    let k = m.places.len();
    if stored == 0 || stored >= cases || m.n != k * cases || (0..m.n).any(|i| m.labels[i] != i / cases) {
        return Err(invalid(
            "score matrix",
            m.n,
            format!("needs {k} places x {cases} cases in place order, with 1 to {} stored", cases.max(2) - 1),
        ));
    }
    Ok(k)
}

/// Runs the open-set study on a matrix of `places x cases` grids, the first `stored` of each stored.
pub fn open_set_study(m: &ScoreMatrix, cases: usize, stored: usize) -> Result<OpenSetResult> {
    let k = check_layout(m, cases, stored)?;
    let folds = OPEN_SET_FOLDS.min(k);
    if k < 3 {
        return Err(invalid("places", k, "the open-set study holds places out: needs at least 3"));
    }
    let mut predictions: Vec<(f64, bool)> = Vec::new();
    let mut known: Vec<(f64, bool)> = Vec::new();
    let (mut closed_right, mut open_right, mut detected) = (0usize, 0usize, 0usize);
    let mut samples = 0;
    for fold in 0..folds {
        let held = |p: usize| p % folds == fold;
        let library: Vec<usize> = (0..m.n).filter(|&i| i % cases < stored && !held(m.labels[i])).collect();
        let train = held_out_samples(m, &library, &library);
        samples += train.len();
        let prior = (0..k).filter(|&p| held(p)).count() as f64 / k as f64;
        let model = OpenSet::fit(&train, prior)?;
        for q in (0..m.n).filter(|&i| i % cases >= stored) {
            let truth = m.labels[q];
            let Some((_, e)) = matrix_evidence(m, q, library.iter().copied()) else { continue };
            let p_unknown = model.probability_unknown(&e);
            let mut t = Tally::new(k, Rule::BestMatch);
            for &j in &library {
                t.add(Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] });
            }
            let answer = t.predicted();
            let unknown_answer = answers_unknown(p_unknown);
            predictions.push((p_unknown, held(truth)));
            if held(truth) {
                detected += usize::from(unknown_answer);
            } else {
                let right = answer == Some(truth);
                known.push((p_unknown, right));
                closed_right += usize::from(right);
                open_right += usize::from(right && !unknown_answer);
            }
        }
    }
    let pos: Vec<f64> = predictions.iter().filter(|p| p.1).map(|p| p.0).collect();
    let neg: Vec<f64> = predictions.iter().filter(|p| !p.1).map(|p| p.0).collect();
    let (ece, reliability) = calibration_error(&predictions, 10);
    let nk = known.len().max(1) as f64;
    Ok(OpenSetResult {
        queries: [neg.len(), pos.len()],
        samples,
        auroc: auroc(&pos, &neg),
        roc: roc_curve(&pos, &neg),
        coverage: accuracy_coverage(&known),
        closed_accuracy: closed_right as f64 / nk,
        open_accuracy: open_right as f64 / nk,
        unknown_detected: detected as f64 / pos.len().max(1) as f64,
        ece,
        reliability,
        predictions,
    })
}

/// The open-set samples of a building's libraries of the first `s` cases of every place, for every `s`
/// from 2 to `stored`, for a model another building uses in discovery (where a place has few grids
/// at first).
pub fn library_samples(m: &ScoreMatrix, cases: usize, stored: usize) -> Result<Vec<OpenSetSample>> {
    check_layout(m, cases, stored)?;
    let mut out = Vec::new();
    for s in 2..=stored.max(2).min(cases) {
        let library: Vec<usize> = (0..m.n).filter(|&i| i % cases < s).collect();
        out.extend(held_out_samples(m, &library, &library));
    }
    Ok(out)
}

/// One point of the discovery study: tours that sense every place `visits` times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscoveryPoint {
    /// Visits per place.
    pub visits: usize,
    /// Grids in the tour.
    pub grids: usize,
    /// Adjusted Rand index against the true places.
    pub ari: f64,
    /// Normalised mutual information against the true places.
    pub nmi: f64,
    /// Places found.
    pub found: usize,
    /// True places.
    pub places: usize,
    /// Places joined by the merge pass.
    pub merges: usize,
}

/// Random stream of the discovery tours.
pub const DISCOVERY_STREAM: u64 = 0x4449_5343;

/// The discovery study on a matrix of `places x cases` grids: for `visits = 2..=max_visits`, a tour of
/// case `0..visits` of every place in a random order (seeded), discovered with `model`. (One visit a
/// place is left out: against a truth of singletons the adjusted Rand index is 1 or at most 0.)
pub fn discovery_study(
    m: &ScoreMatrix,
    cases: usize,
    max_visits: usize,
    model: &OpenSet,
    cfg: &DiscoveryConfig,
    seed: u64,
) -> Result<Vec<DiscoveryPoint>> {
    let k = check_layout(m, cases, 1)?;
    if max_visits == 0 || max_visits > cases {
        return Err(invalid(
            "visits per place",
            max_visits,
            format!("must be 1 to the cases per place, {cases}"),
        ));
    }
    (1..=max_visits)
        .map(|visits| {
            let mut tour: Vec<usize> = (0..k).flat_map(|p| (0..visits).map(move |c| p * cases + c)).collect();
            tour.shuffle(&mut run_rng(seed, DISCOVERY_STREAM, visits as u64));
            let d = discover(tour.len(), |i, j| m.score(tour[i], tour[j]), model, cfg)?;
            let truth: Vec<usize> = tour.iter().map(|&i| m.labels[i]).collect();
            Ok(DiscoveryPoint {
                visits,
                grids: tour.len(),
                ari: adjusted_rand_index(&truth, &d.assignment),
                nmi: normalized_mutual_information(&truth, &d.assignment),
                found: d.places,
                places: k,
                merges: d.merges,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six places of four cases with scores that tell every place apart, except that place 5 is a copy
    /// of place 4 for the sensor.
    fn matrix() -> ScoreMatrix {
        let (k, cases) = (6, 4);
        let n = k * cases;
        let labels: Vec<usize> = (0..n).map(|i| i / cases).collect();
        let mut scores = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let same = labels[i] == labels[j] || (labels[i] >= 4 && labels[j] >= 4);
                scores[i * n + j] = if i == j {
                    100.0
                } else if same {
                    80.0 + ((i * 7 + j * 3) % 10) as f64
                } else {
                    20.0 + ((i * 5 + j) % 10) as f64
                };
            }
        }
        ScoreMatrix {
            n,
            labels,
            places: (0..k).map(|p| format!("p{p}")).collect(),
            scores,
            overlaps: vec![1; n * n],
            offsets_m: vec![[0.0; 2]; n * n],
            start_in_world: None,
        }
    }

    #[test]
    fn open_set_study_separates_distinct_places() {
        let r = open_set_study(&matrix(), 4, 2).unwrap_or_else(|e| panic!("{e}"));
        // Folds {0, 3}, {1, 4}, {2, 5}: 2 test cases of each of 6 places per fold.
        assert_eq!(r.queries, [24, 12]);
        // Place 4 held out looks like place 5 (and back): those 4 queries look known.
        let pos: Vec<f64> = r.predictions.iter().filter(|p| p.1).map(|p| p.0).collect();
        let high = pos.iter().filter(|&&p| p > 0.5).count();
        assert_eq!(high, 8, "{pos:?}");
        assert_eq!(r.unknown_detected, 8.0 / 12.0);
        assert!(r.auroc > 0.6 && r.auroc < 0.95, "{}", r.auroc);
        // Known places are recognised (4 and 5 are one for the sensor: half of their queries fail).
        assert!(r.closed_accuracy < 1.0 && r.closed_accuracy >= r.open_accuracy);
        assert!(open_set_study(&matrix(), 4, 4).is_err());
    }
}
