//! Learning curves, confusion matrices and training sizes to reach an accuracy.

use super::{mean_se, run_rng, ScoreMatrix};
use placelib::decision::{Match, Rule, Tally};
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// A learning-curve protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurveConfig {
    /// Runs (random partitions with random training orders): 400 in the paper.
    pub runs: usize,
    /// Test grids per run (3 in the paper's learning curves, 1 in its number-of-places study).
    pub test: usize,
    /// Recognition rule.
    pub rule: Rule,
    /// Seed.
    pub seed: u64,
}

/// Accuracy after `train` stored grids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Training grids stored.
    pub train: usize,
    /// Mean accuracy over runs.
    pub accuracy: f64,
    /// Standard error of the mean over runs.
    pub se: f64,
    /// 95% interval (mean +- 1.96 se).
    pub ci95: [f64; 2],
    /// Mean localisation error (metres) of the correct predictions, when ground truth is known.
    pub position_error_m: Option<f64>,
}

/// A match of the matrix: query `q` against stored `j`.
fn matched(m: &ScoreMatrix, q: usize, j: usize) -> Match {
    Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] }
}

/// The place the library would predict for query `q` with the grids `stored` (in storage order), under
/// `rule`: the same decision as [`placelib::PlaceLibrary::recognize`].
pub fn predict(m: &ScoreMatrix, q: usize, stored: &[usize], rule: Rule) -> Option<usize> {
    let mut t = Tally::new(m.places.len(), rule);
    for &j in stored {
        t.add(matched(m, q, j));
    }
    t.predicted()
}

/// The learning curve of `grids` (indices into the matrix; all of them when `None`): each run draws
/// `test` grids at random, stores the rest one at a time in a random order, and records the accuracy on
/// the test grids after each stored grid.
pub fn learning_curve(
    m: &ScoreMatrix,
    grids: Option<&[usize]>,
    cfg: &CurveConfig,
    stream: u64,
) -> Vec<CurvePoint> {
    let all: Vec<usize> = grids.map(<[usize]>::to_vec).unwrap_or_else(|| (0..m.n).collect());
    let places = m.places.len();
    let n_train = all.len().saturating_sub(cfg.test);
    let mut acc = vec![Vec::with_capacity(cfg.runs); n_train];
    let mut err = vec![Vec::new(); n_train];
    for run in 0..cfg.runs {
        let mut rng = run_rng(cfg.seed, stream, run as u64);
        let mut order = all.clone();
        order.shuffle(&mut rng);
        let (test, train) = order.split_at(cfg.test.min(order.len()));
        let mut tallies: Vec<Tally> = test.iter().map(|_| Tally::new(places, cfg.rule)).collect();
        for (k, &j) in train.iter().enumerate() {
            let mut correct = 0;
            for (t, &q) in tallies.iter_mut().zip(test) {
                t.add(matched(m, q, j));
                let truth = m.labels[q];
                if t.predicted() == Some(truth) {
                    correct += 1;
                    // Localise with the best grid of the (right) place.
                    let best_j = t.best()[truth].map(|b| train[b.index]);
                    if let Some(e) = best_j.and_then(|bj| m.position_error_m(q, bj)) {
                        err[k].push(e);
                    }
                }
            }
            acc[k].push(correct as f64 / test.len().max(1) as f64);
        }
    }
    acc.iter()
        .zip(&err)
        .enumerate()
        .map(|(k, (a, e))| {
            let (accuracy, se, ci95) = mean_se(a);
            let position_error_m = (!e.is_empty()).then(|| e.iter().sum::<f64>() / e.len() as f64);
            CurvePoint { train: k + 1, accuracy, se, ci95, position_error_m }
        })
        .collect()
}

/// A leave-one-out confusion matrix (the paper's Table 1): rows true place, columns predicted, each
/// row a distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confusion {
    /// Place names.
    pub places: Vec<String>,
    /// `rows[true][predicted]`, each row summing to 1 (or 0 for a place with no grids).
    pub rows: Vec<Vec<f64>>,
    /// Overall accuracy.
    pub accuracy: f64,
}

/// Each grid recognised against all the others (in index order).
pub fn confusion_leave_one_out(m: &ScoreMatrix, rule: Rule) -> Confusion {
    let k = m.places.len();
    let mut counts = vec![vec![0.0; k]; k];
    let mut correct = 0;
    for q in 0..m.n {
        let others: Vec<usize> = (0..m.n).filter(|&j| j != q).collect();
        if let Some(p) = predict(m, q, &others, rule) {
            counts[m.labels[q]][p] += 1.0;
            if p == m.labels[q] {
                correct += 1;
            }
        }
    }
    let rows = counts
        .into_iter()
        .map(|r| {
            let s: f64 = r.iter().sum();
            r.into_iter().map(|v| if s > 0.0 { v / s } else { 0.0 }).collect()
        })
        .collect();
    Confusion { places: m.places.clone(), rows, accuracy: correct as f64 / m.n.max(1) as f64 }
}

/// The training size at which a curve first reaches `level`, linearly interpolated between points;
/// `None` if it never does.
pub fn crossing(curve: &[CurvePoint], level: f64) -> Option<f64> {
    let mut prev: Option<&CurvePoint> = None;
    for p in curve {
        if p.accuracy >= level {
            return Some(match prev {
                Some(q) if p.accuracy > q.accuracy => {
                    q.train as f64
                        + (level - q.accuracy) / (p.accuracy - q.accuracy) * (p.train - q.train) as f64
                }
                _ => p.train as f64,
            });
        }
        prev = Some(p);
    }
    None
}

/// Learning curves for every subset of `k` places, averaged (the paper's Figure 6a).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetCurves {
    /// Places per subset.
    pub k: usize,
    /// Subsets evaluated.
    pub subsets: usize,
    /// Accuracy after each training size, averaged over subsets (an average of averages).
    pub curve: Vec<CurvePoint>,
    /// Training size where the averaged curve crosses 90%.
    pub crossing_90: Option<f64>,
}

/// All subsets of `k` of the matrix's places, each with its own runs.
pub fn subset_curves(m: &ScoreMatrix, k: usize, cfg: &CurveConfig) -> SubsetCurves {
    let n_places = m.places.len();
    let mut subsets = Vec::new();
    for mask in 0u32..(1 << n_places) {
        if mask.count_ones() as usize == k {
            subsets.push(mask);
        }
    }
    let curves: Vec<Vec<CurvePoint>> = subsets
        .iter()
        .map(|&mask| {
            let grids: Vec<usize> = (0..m.n).filter(|&i| mask & (1 << m.labels[i]) != 0).collect();
            learning_curve(m, Some(&grids), cfg, u64::from(mask))
        })
        .collect();
    let len = curves.iter().map(Vec::len).min().unwrap_or(0);
    let curve: Vec<CurvePoint> = (0..len)
        .map(|i| {
            let acc: Vec<f64> = curves.iter().map(|c| c[i].accuracy).collect();
            let (accuracy, se, ci95) = mean_se(&acc);
            let errs: Vec<f64> = curves.iter().filter_map(|c| c[i].position_error_m).collect();
            CurvePoint {
                train: i + 1,
                accuracy,
                se,
                ci95,
                position_error_m: (!errs.is_empty()).then(|| errs.iter().sum::<f64>() / errs.len() as f64),
            }
        })
        .collect();
    let crossing_90 = crossing(&curve, 0.9);
    SubsetCurves { k, subsets: subsets.len(), curve, crossing_90 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four grids, two places: grid i matches its own place's other grid with 10, others with 1; grid 3
    /// is confused (it matches grid 0 of the other place best).
    fn matrix() -> ScoreMatrix {
        let labels = vec![0, 0, 1, 1];
        #[rustfmt::skip]
        let scores = vec![
            99.0, 10.0, 1.0, 1.0,
            10.0, 99.0, 1.0, 1.0,
            1.0, 1.0, 99.0, 10.0,
            12.0, 1.0, 10.0, 99.0,
        ];
        ScoreMatrix {
            n: 4,
            labels,
            places: vec!["x".into(), "y".into()],
            scores,
            overlaps: vec![1; 16],
            offsets_m: vec![[0.0, 0.0]; 16],
            start_in_world: None,
            extents_m: None,
        }
    }

    #[test]
    fn leave_one_out_by_hand() {
        let c = confusion_leave_one_out(&matrix(), Rule::BestMatch);
        // Grids 0, 1, 2 right; grid 3 (place y) goes to x.
        assert_eq!(c.rows, vec![vec![1.0, 0.0], vec![0.5, 0.5]]);
        assert_eq!(c.accuracy, 0.75);
        // Averaging: grid 3 sums x: 12 + 1 = 13 against y: 10: still x.
        let a = confusion_leave_one_out(&matrix(), Rule::Averaging);
        assert_eq!(a.rows[1], vec![0.5, 0.5]);
    }

    #[test]
    fn learning_curve_by_hand() {
        // One test grid, all orders: with 3 stored grids every query sees everything (LOO accuracy 0.75).
        let cfg = CurveConfig { runs: 2000, test: 1, rule: Rule::BestMatch, seed: 1 };
        let c = learning_curve(&matrix(), None, &cfg, 0);
        assert_eq!(c.len(), 3);
        assert!((c[2].accuracy - 0.75).abs() < 0.03, "{}", c[2].accuracy);
        // After one stored grid: query q is right iff that grid is its own place's (1 of 3) for q = 0, 1, 2;
        // for q = 3 also when the stored one is grid 2: expected (1/3 * 3 + 1/3) / 4 = 1/3.
        assert!((c[0].accuracy - 1.0 / 3.0).abs() < 0.03, "{}", c[0].accuracy);
        assert!(c.iter().all(|p| p.ci95[0] <= p.accuracy && p.accuracy <= p.ci95[1]));
        // Same seed, same curve.
        assert_eq!(c, learning_curve(&matrix(), None, &cfg, 0));
    }

    #[test]
    fn crossing_interpolates() {
        let p =
            |train, accuracy| CurvePoint { train, accuracy, se: 0.0, ci95: [0.0; 2], position_error_m: None };
        let c = vec![p(1, 0.5), p(2, 0.8), p(3, 1.0)];
        assert_eq!(crossing(&c, 0.9), Some(2.5));
        assert_eq!(crossing(&c, 0.4), Some(1.0));
        assert_eq!(crossing(&c, 1.1), None);
    }

    #[test]
    fn subsets_count() {
        let cfg = CurveConfig { runs: 10, test: 1, rule: Rule::BestMatch, seed: 1 };
        let s = subset_curves(&matrix(), 2, &cfg);
        assert_eq!(s.subsets, 1);
        assert_eq!(s.curve.len(), 3);
    }
}
