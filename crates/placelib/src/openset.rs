// One file: the evidence, the model fitted on it and the scores that judge it (AUROC, ROC,
// accuracy-coverage) are one method; its tests share the hand-made libraries.
//! Open-set recognition: the probability that a query comes from a place the library has never stored.
//!
//! # Method
//!
//! A query's **evidence** is what its registration against the library says of how well it is known
//! ([`Evidence`]). Raw scores grow with the size of the grids (a big room's true match outscores a small
//! room's), so each match is first made a **similarity**: its score over the geometric mean of the two
//! grids' self scores (each grid registered against itself, at zero shift: everything its own evidence
//! can explain), `max(score, 0) / sqrt(self_query * self_stored)`, 1 for a grid against itself and lower
//! for a partial or a size-mismatched match. The features are the best place's similarity (its best
//! grid's), the margin to the runner-up place's, and the mean similarity of the best place's
//! [`SUPPORT_GRIDS`] best grids (a known room matches several of its stored grids; a new room that looks
//! like a stored one by chance, fewer).
//!
//! The model is a logistic regression of "unknown" on those features, **learned from the library
//! itself** ([`held_out_samples`]): every stored grid (or a sample of them) is a query twice, once
//! against the rest of the library (*leave-one-out*: its own place is known, from its other grids) and
//! once against the library without its place (*leave-place-out*: its place is unknown, and its best
//! match is another place's, exactly what a grid of a new room meets). The two sets are weighted to the
//! stated prior probability of an unknown place ([`OpenSet::fit`], by Newton's method with a small ridge),
//! so the fitted probability is calibrated for queries of which that fraction are of unknown places.
//!
//! A recogniser then answers "unknown" when `P(unknown)` is above one half, that is when an unknown
//! place is more probable than all the stored places together ([`answers_unknown`]). (Comparing it
//! with the best place's own probability instead, `(1 - P(unknown)) p_best`, overcalls "unknown": the
//! recognition rules' place probabilities are normalised scores, spread over every place, not
//! calibrated; on the shared plans that cost 20 to 50 points of accuracy on known rooms.) The prior sets
//! the trade-off: a smaller prior answers "unknown" less often.
//!
//! ```
//! use placelib::openset::{Evidence, OpenSet, OpenSetSample};
//!
//! // Known queries match their place closely; queries of new places less so.
//! let sample = |similarity: f64, unknown| OpenSetSample {
//!     features: Evidence { similarity, runner_up: similarity / 2.0, support: similarity }.features(),
//!     unknown,
//! };
//! let mut samples = Vec::new();
//! for k in 0..20 {
//!     samples.push(sample(0.7 + 0.01 * k as f64, false));
//!     samples.push(sample(0.2 + 0.01 * k as f64, true));
//! }
//! let model = OpenSet::fit(&samples, 0.5)?;
//! let known = Evidence { similarity: 0.85, runner_up: 0.3, support: 0.8 };
//! let new = Evidence { similarity: 0.25, runner_up: 0.2, support: 0.2 };
//! assert!(model.probability_unknown(&known) < 0.05);
//! assert!(model.probability_unknown(&new) > 0.95);
//! # Ok::<(), placelib::PlaceError>(())
//! ```

use crate::error::{invalid, Result};
use crate::matrix::ScoreMatrix;
use serde::{Deserialize, Serialize};

/// Number of features of the model.
pub const FEATURES: usize = 3;

/// Grids of the best place whose similarities [`Evidence::support`] averages.
pub const SUPPORT_GRIDS: usize = 3;

/// What a query's registration against the library says of how well it is known (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    /// Similarity of the best place's best grid.
    pub similarity: f64,
    /// Similarity of the runner-up place's best grid (0 when the library has one place).
    pub runner_up: f64,
    /// Mean similarity of the best place's [`SUPPORT_GRIDS`] best grids (all of them when it has fewer).
    pub support: f64,
}

/// A match's similarity: `max(score, 0) / sqrt(self_query * self_stored)`, at most 2 (0 when either grid
/// has no evidence of its own).
pub fn similarity(score: f64, self_query: f64, self_stored: f64) -> f64 {
    let pos = |v: f64| if v.is_finite() { v.max(0.0) } else { 0.0 };
    let norm = (pos(self_query) * pos(self_stored)).sqrt();
    if norm > 0.0 {
        (pos(score) / norm).min(2.0)
    } else {
        0.0
    }
}

/// A grid's self score: its cells matched against themselves at zero shift (`sum metric(p, p)`).
pub fn self_score(grid: &evgrid::EvidenceGrid, metric: &dyn crate::CellMetric) -> f64 {
    grid.probabilities().iter().map(|&p| metric.cell(p, p)).sum()
}

impl Evidence {
    /// The evidence of a query's matches `(place, similarity)` (in any order) among `places` places,
    /// with the best place; `None` when there is no match. Ties go to the lower place index.
    pub fn from_similarities(
        places: usize,
        matches: impl IntoIterator<Item = (usize, f64)>,
    ) -> Option<(usize, Self)> {
        let mut by_place: Vec<Vec<f64>> = vec![Vec::new(); places];
        for (p, s) in matches {
            if let Some(v) = by_place.get_mut(p) {
                v.push(if s.is_finite() { s } else { 0.0 });
            }
        }
        for v in &mut by_place {
            v.sort_by(|a, b| b.total_cmp(a));
        }
        let mut order: Vec<usize> = (0..places).filter(|&p| !by_place[p].is_empty()).collect();
        order.sort_by(|&a, &b| by_place[b][0].total_cmp(&by_place[a][0]).then(a.cmp(&b)));
        let &best = order.first()?;
        let top = &by_place[best][..by_place[best].len().min(SUPPORT_GRIDS)];
        Some((
            best,
            Self {
                similarity: top[0],
                runner_up: order.get(1).map_or(0.0, |&p| by_place[p][0]),
                support: top.iter().sum::<f64>() / top.len() as f64,
            },
        ))
    }

    /// The evidence with the runner-up as close as the best (no margin), for models that leave the
    /// margin out ([`crate::discovery`]).
    pub fn without_margin(self) -> Self {
        Self { runner_up: self.similarity, ..self }
    }

    /// The model's features: the similarity, the margin to the runner-up, the support.
    pub fn features(&self) -> [f64; FEATURES] {
        [self.similarity, self.similarity - self.runner_up, self.support]
    }
}

/// One calibration sample: a query's features, and whether its place was held out of the library.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpenSetSample {
    /// [`Evidence::features`].
    pub features: [f64; FEATURES],
    /// The query's place was not in the library.
    pub unknown: bool,
}

/// A fitted open-set model: `P(unknown) = 1 / (1 + exp(-(weights . features + bias)))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpenSet {
    /// Feature weights.
    pub weights: [f64; FEATURES],
    /// Intercept (for the stated prior).
    pub bias: f64,
    /// The prior probability of an unknown place the fit assumed.
    pub prior_unknown: f64,
    /// Known and unknown samples the fit used.
    pub samples: [usize; 2],
}

/// Default prior probability that a query comes from a place not in the library.
pub const DEFAULT_PRIOR_UNKNOWN: f64 = 0.5;

/// Ridge penalty of the fit on the feature weights, in samples' worth of weight: small against the
/// samples (the features are similarities, about 0 to 1, and need weights of tens), it keeps the weights
/// finite when the samples are separable.
pub const RIDGE: f64 = 0.01;

fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

impl OpenSet {
    /// Fits the model to samples of both kinds, weighting them to `prior_unknown` (in (0, 1)).
    pub fn fit(samples: &[OpenSetSample], prior_unknown: f64) -> Result<Self> {
        if !(prior_unknown > 0.0 && prior_unknown < 1.0) {
            return Err(invalid("prior probability of an unknown place", prior_unknown, "must be in (0, 1)"));
        }
        let unknown = samples.iter().filter(|s| s.unknown).count();
        let known = samples.len() - unknown;
        if unknown == 0 || known == 0 {
            return Err(invalid(
                "open-set calibration samples",
                format!("{known} known, {unknown} unknown"),
                "needs samples of both kinds (a library of at least two places, one with two grids)",
            ));
        }
        if samples.iter().any(|s| s.features.iter().any(|f| !f.is_finite())) {
            return Err(invalid("open-set calibration samples", "a feature", "is not finite"));
        }
        let n = samples.len() as f64;
        // Each class carries its prior share of the total weight n.
        let w_unknown = prior_unknown * n / unknown as f64;
        let w_known = (1.0 - prior_unknown) * n / known as f64;
        const D: usize = FEATURES + 1;
        let mut beta = [0.0; D];
        for _ in 0..100 {
            let mut grad = [0.0; D];
            let mut hess = [[0.0; D]; D];
            for s in samples {
                let x = row(&s.features);
                let w = if s.unknown { w_unknown } else { w_known };
                let p = sigmoid(dot(&beta, &x));
                let y = f64::from(u8::from(s.unknown));
                for a in 0..D {
                    grad[a] += w * (p - y) * x[a];
                    for b in 0..D {
                        hess[a][b] += w * p * (1.0 - p) * x[a] * x[b];
                    }
                }
            }
            // The ridge leaves the intercept free.
            for a in 0..FEATURES {
                grad[a] += RIDGE * beta[a];
                hess[a][a] += RIDGE;
            }
            hess[FEATURES][FEATURES] += 1e-9;
            let step = solve(hess, grad);
            let mut largest = 0.0f64;
            for a in 0..D {
                beta[a] -= step[a];
                largest = largest.max(step[a].abs());
            }
            if largest < 1e-10 {
                break;
            }
        }
        let mut weights = [0.0; FEATURES];
        weights.copy_from_slice(&beta[..FEATURES]);
        Ok(Self { weights, bias: beta[FEATURES], prior_unknown, samples: [known, unknown] })
    }

    /// The probability that a query with these features comes from a place the library lacks.
    pub fn probability_from_features(&self, features: &[f64; FEATURES]) -> f64 {
        sigmoid(self.weights.iter().zip(features).map(|(w, f)| w * f).sum::<f64>() + self.bias)
    }

    /// The probability that a query with this evidence comes from a place the library lacks.
    pub fn probability_unknown(&self, evidence: &Evidence) -> f64 {
        self.probability_from_features(&evidence.features())
    }
}

fn row(f: &[f64; FEATURES]) -> [f64; FEATURES + 1] {
    let mut x = [1.0; FEATURES + 1];
    x[..FEATURES].copy_from_slice(f);
    x
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solves the small symmetric positive definite system `a x = b` (Gaussian elimination, partial pivots).
fn solve<const D: usize>(mut a: [[f64; D]; D], mut b: [f64; D]) -> [f64; D] {
    for c in 0..D {
        let p = (c..D).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap_or(c);
        a.swap(c, p);
        b.swap(c, p);
        if a[c][c].abs() < 1e-300 {
            continue;
        }
        let pivot = a[c];
        for r in c + 1..D {
            let f = a[r][c] / pivot[c];
            for (x, p) in a[r][c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; D];
    for c in (0..D).rev() {
        let s: f64 = (c + 1..D).map(|k| a[c][k] * x[k]).sum();
        x[c] = if a[c][c].abs() < 1e-300 { 0.0 } else { (b[c] - s) / a[c][c] };
    }
    x
}

/// Whether a recogniser answers "unknown": when `P(unknown)` is above one half (see the module docs).
pub fn answers_unknown(p_unknown: f64) -> bool {
    p_unknown > 0.5
}

/// The evidence of query `q` of a score matrix against the stored grids `stored` (`q` itself skipped),
/// with its best place; `None` when no stored grid is left. The self scores are the matrix's diagonal.
pub fn matrix_evidence(
    m: &ScoreMatrix,
    q: usize,
    stored: impl Iterator<Item = usize>,
) -> Option<(usize, Evidence)> {
    let sq = m.score(q, q);
    Evidence::from_similarities(
        m.places.len(),
        stored.filter(|&j| j != q).map(|j| (m.labels[j], similarity(m.score(q, j), sq, m.score(j, j)))),
    )
}

/// The calibration samples of a library inside a score matrix: each of the stored grids `queries`
/// (indices into the matrix, each among `stored`) against the other stored grids (known), and against
/// the stored grids of the other places (unknown). A grid whose place has no other stored grid gives
/// only the unknown sample.
pub fn held_out_samples(m: &ScoreMatrix, stored: &[usize], queries: &[usize]) -> Vec<OpenSetSample> {
    let mut out = Vec::with_capacity(2 * queries.len());
    for &q in queries {
        let own = m.labels[q];
        if stored.iter().any(|&j| j != q && m.labels[j] == own) {
            if let Some((_, e)) = matrix_evidence(m, q, stored.iter().copied()) {
                out.push(OpenSetSample { features: e.features(), unknown: false });
            }
        }
        if let Some((_, e)) = matrix_evidence(m, q, stored.iter().copied().filter(|&j| m.labels[j] != own)) {
            out.push(OpenSetSample { features: e.features(), unknown: true });
        }
    }
    out
}

/// The area under the ROC curve of a score that should be higher for `positives` than for
/// `negatives`: the probability that a random positive scores above a random negative, ties counting
/// half (the Mann-Whitney statistic). `NaN` when either side is empty.
pub fn auroc(positives: &[f64], negatives: &[f64]) -> f64 {
    if positives.is_empty() || negatives.is_empty() {
        return f64::NAN;
    }
    let mut all: Vec<(f64, bool)> =
        positives.iter().map(|&v| (v, true)).chain(negatives.iter().map(|&v| (v, false))).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Sum of the positives' ranks, ties given their mean rank.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let mean_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum += mean_rank * all[i..=j].iter().filter(|x| x.1).count() as f64;
        i = j + 1;
    }
    let (p, n) = (positives.len() as f64, negatives.len() as f64);
    (rank_sum - p * (p + 1.0) / 2.0) / (p * n)
}

/// The ROC curve of a score that should be higher for `positives`: `(false positive rate, true
/// positive rate)` at every threshold, from (0, 0) to (1, 1); tied scores move together.
pub fn roc_curve(positives: &[f64], negatives: &[f64]) -> Vec<(f64, f64)> {
    let mut all: Vec<(f64, bool)> =
        positives.iter().map(|&v| (v, true)).chain(negatives.iter().map(|&v| (v, false))).collect();
    all.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (p, n) = (positives.len().max(1) as f64, negatives.len().max(1) as f64);
    let mut out = vec![(0.0, 0.0)];
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j < all.len() && all[j].0 == all[i].0 {
            if all[j].1 {
                tp += 1;
            } else {
                fp += 1;
            }
            j += 1;
        }
        out.push((fp as f64 / n, tp as f64 / p));
        i = j;
    }
    out
}

/// The accuracy-coverage curve of answers on known places: queries sorted by `P(unknown)` ascending
/// (most confidently known first); at each coverage `c` (the fraction answered) the accuracy of the
/// answered ones. Input: `(P(unknown), answer right)`; output `(coverage, accuracy)` at each distinct
/// threshold.
pub fn accuracy_coverage(known: &[(f64, bool)]) -> Vec<(f64, f64)> {
    let mut v = known.to_vec();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = v.len().max(1) as f64;
    let mut out = Vec::new();
    let mut right = 0usize;
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j < v.len() && v[j].0 == v[i].0 {
            right += usize::from(v[j].1);
            j += 1;
        }
        out.push((j as f64 / n, right as f64 / j as f64));
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evidence_by_hand() {
        assert_eq!(similarity(50.0, 100.0, 25.0), 1.0);
        assert_eq!(similarity(-3.0, 100.0, 25.0), 0.0);
        assert_eq!(similarity(3.0, 0.0, 25.0), 0.0);
        let (p, e) =
            Evidence::from_similarities(3, [(0, 0.5), (1, 0.9), (1, 0.6), (2, 0.7), (1, 0.3), (1, 0.0)])
                .unwrap_or_else(|| panic!("evidence"));
        assert_eq!(p, 1);
        assert_eq!(e, Evidence { similarity: 0.9, runner_up: 0.7, support: 0.6 });
        assert!((e.features()[1] - 0.2).abs() < 1e-12);
        assert!(Evidence::from_similarities(3, []).is_none());
        let (_, one) = Evidence::from_similarities(1, [(0, 0.4)]).unwrap_or_else(|| panic!("evidence"));
        assert_eq!(one, Evidence { similarity: 0.4, runner_up: 0.0, support: 0.4 });
    }

    /// Samples drawn from a known logistic model: the fit recovers its weights.
    #[test]
    fn fit_recovers_a_known_model() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let truth = ([-8.0, 0.0, 3.0], 2.0);
        let mut samples = Vec::new();
        for _ in 0..20_000 {
            let f = [rng.random::<f64>(), rng.random::<f64>(), rng.random::<f64>()];
            let p = sigmoid(truth.0.iter().zip(&f).map(|(w, x)| w * x).sum::<f64>() + truth.1);
            samples.push(OpenSetSample { features: f, unknown: rng.random::<f64>() < p });
        }
        // The samples' own unknown rate as the prior keeps the intercept the model's.
        let rate = samples.iter().filter(|s| s.unknown).count() as f64 / samples.len() as f64;
        let m = OpenSet::fit(&samples, rate).unwrap_or_else(|e| panic!("{e}"));
        for (w, t) in m.weights.iter().zip(truth.0) {
            assert!((w - t).abs() < 0.4, "weights {:?} against {:?}", m.weights, truth.0);
        }
        assert!((m.bias - truth.1).abs() < 0.3, "bias {}", m.bias);
        // A prior of one half moves the intercept by the log odds of the rates.
        let half = OpenSet::fit(&samples, 0.5).unwrap_or_else(|e| panic!("{e}"));
        let shift = (0.5f64 / 0.5).ln() - (rate / (1.0 - rate)).ln();
        assert!((half.bias - m.bias - shift).abs() < 0.05, "{} {} {shift}", half.bias, m.bias);
    }

    #[test]
    fn fit_refuses_one_kind() {
        let s = OpenSetSample { features: [0.5; FEATURES], unknown: false };
        assert!(OpenSet::fit(&[s, s], 0.5).is_err());
        assert!(OpenSet::fit(&[s, OpenSetSample { unknown: true, ..s }], 1.0).is_err());
    }

    #[test]
    fn auroc_and_curves_by_hand() {
        assert_eq!(auroc(&[3.0, 4.0], &[1.0, 2.0]), 1.0);
        assert_eq!(auroc(&[1.0], &[2.0]), 0.0);
        // One tie of four pairs: (1 + 1 + 0.5 + 0) / 4.
        assert_eq!(auroc(&[2.0, 3.0], &[2.0, 4.0]), 0.375);
        assert!(auroc(&[], &[1.0]).is_nan());
        assert_eq!(roc_curve(&[3.0], &[1.0, 2.0]), vec![(0.0, 0.0), (0.0, 1.0), (0.5, 1.0), (1.0, 1.0)]);
        let c = accuracy_coverage(&[(0.1, true), (0.5, false), (0.2, true), (0.5, true)]);
        assert_eq!(c, vec![(0.25, 1.0), (0.5, 1.0), (1.0, 0.75)]);
    }

    #[test]
    fn unknown_answer_rule() {
        assert!(answers_unknown(0.6));
        assert!(!answers_unknown(0.4));
        assert!(!answers_unknown(0.5));
    }

    /// A matrix of two places, two grids each: the evidence and the samples by hand.
    #[test]
    fn held_out_samples_by_hand() {
        let n = 4;
        let labels = vec![0, 0, 1, 1];
        #[rustfmt::skip]
        let scores = vec![
            10.0, 8.0, 2.0, 1.0,
            7.0, 9.0, 3.0, 1.0,
            1.0, 2.0, 12.0, 6.0,
            1.0, 1.0, 5.0, 8.0,
        ];
        let m = ScoreMatrix {
            n,
            labels,
            places: vec!["a".into(), "b".into()],
            scores,
            overlaps: vec![1; n * n],
            offsets_m: vec![[0.0; 2]; n * n],
            start_in_world: None,
            extents_m: None,
        };
        let (p, e) = matrix_evidence(&m, 0, 0..4).unwrap_or_else(|| panic!("evidence"));
        assert_eq!(p, 0);
        let sim = |s: f64, a: f64, b: f64| s / (a * b).sqrt();
        assert_eq!(e.similarity, sim(8.0, 10.0, 9.0));
        assert_eq!(e.runner_up, sim(2.0, 10.0, 12.0));
        let s = held_out_samples(&m, &[0, 1, 2, 3], &[0]);
        assert_eq!(s.len(), 2);
        assert!(!s[0].unknown && s[1].unknown);
        // Without place a, grid 0's best is grid 2 (score 2, self 12), then grid 3 (1, self 8).
        let (s2, s3) = (sim(2.0, 10.0, 12.0), sim(1.0, 10.0, 8.0));
        assert_eq!(
            s[1].features,
            Evidence { similarity: s2, runner_up: 0.0, support: (s2 + s3) / 2.0 }.features()
        );
        // A place with one stored grid gives only the unknown sample.
        assert_eq!(held_out_samples(&m, &[0, 2, 3], &[0]).len(), 1);
    }
}
