//! The role of history (the paper's section 4 and Table 2): a topological Markov model over places,
//! `P(C|E,B) = P(C|E) P(B|C) / sum_C P(C|E) P(B|C)` with `P(B|C) = P(B) P(C|B) / sum_B P(B) P(C|B)`,
//! `R(C) = sum_B P(C|E,B) P(B)`, and `R` as the next step's `P(B)`.
//!
//! Protocol: six grids per place split into six folds of one grid per place; for each fold the other
//! five grids per place are stored; paths of length 7 or 9 that visit every place and never stay put are
//! drawn along the adjacency; `P(C|B)` is estimated from a separate set of training paths drawn the same
//! way. At each step the robot senses the fold's test grid of its true place. Steps 1.. of each path are
//! scored (step 0 has no previous place); at step 0 the probabilistic scheme starts from a uniform
//! `P(B)`, "start place only" from the true start, "certain" is told every previous place.

use super::tours::{calibrate, noisy_odometry, observe};
use super::{mean_se, run_rng, ScoreMatrix};
use placelib::decision::{Match, Rule, Tally};
use placelib::filter::{most_probable, paper_markov_step, OdometryModel, PlaceFilter, Transitions};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Knowledge of the previous place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Knowledge {
    /// Sensing only.
    None,
    /// Inferred along the path by the Markov model.
    Probabilistic,
    /// The true previous place, told by the programmer.
    Certain,
    /// Only the start place told; inferred afterwards.
    StartOnly,
    /// The HMM forward filter with the calibrated likelihood ([`placelib::filter`]; not the paper's).
    HmmFilter,
    /// The odometry-aided filter (odometry between the test cases with the default drift).
    OdometryFilter,
}

impl Knowledge {
    /// Every condition, in the order tables list them (the paper's three, then ours).
    pub const ALL: [Knowledge; 6] = [
        Knowledge::None,
        Knowledge::Probabilistic,
        Knowledge::Certain,
        Knowledge::StartOnly,
        Knowledge::HmmFilter,
        Knowledge::OdometryFilter,
    ];
}

/// The protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HistoryConfig {
    /// Test paths per fold (10).
    pub paths_per_fold: usize,
    /// Training paths per fold for estimating `P(C|B)` (10).
    pub training_paths: usize,
    /// Seed.
    pub seed: u64,
}

/// One cell of Table 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryRow {
    /// Knowledge condition.
    pub knowledge: Knowledge,
    /// Rule.
    pub rule: Rule,
    /// Mean accuracy over (fold, path) pairs.
    pub accuracy: f64,
    /// Standard error.
    pub se: f64,
    /// Test paths scored.
    pub paths: usize,
}

/// A random path of `len` places along `adjacency` that visits all `places` and never stays in place
/// (rejection sampling). `None` if 10 000 tries fail (a disconnected graph, say).
pub fn random_path<R: Rng>(
    adjacency: &[(usize, usize)],
    places: usize,
    len: usize,
    rng: &mut R,
) -> Option<Vec<usize>> {
    let nbrs: Vec<Vec<usize>> = (0..places)
        .map(|p| {
            adjacency
                .iter()
                .filter_map(|&(a, b)| {
                    if a == p {
                        Some(b)
                    } else if b == p {
                        Some(a)
                    } else {
                        None
                    }
                })
                .collect()
        })
        .collect();
    'outer: for _ in 0..10_000 {
        let mut path = vec![rng.random_range(0..places)];
        while path.len() < len {
            let n = &nbrs[path[path.len() - 1]];
            if n.is_empty() {
                continue 'outer;
            }
            path.push(n[rng.random_range(0..n.len())]);
        }
        let mut seen = vec![false; places];
        path.iter().for_each(|&p| seen[p] = true);
        if seen.iter().all(|&s| s) {
            return Some(path);
        }
    }
    None
}

/// The random stream of the history study's folds (paths drawn for fold `f` come from run `f` of it).
pub const HISTORY_STREAM: u64 = 0x4859_5354;

/// Runs the history protocol on a matrix of `places x folds` grids (`folds[f][p]` is the grid of place
/// `p` in fold `f`), for every knowledge condition and both rules.
pub fn history_experiment(
    m: &ScoreMatrix,
    folds: &[Vec<usize>],
    adjacency: &[(usize, usize)],
    cfg: &HistoryConfig,
) -> Vec<HistoryRow> {
    let k = m.places.len();
    let mut results: Vec<(Knowledge, Rule, Vec<f64>)> = Vec::new();
    for knowledge in Knowledge::ALL {
        for rule in [Rule::Averaging, Rule::BestMatch] {
            results.push((knowledge, rule, Vec::new()));
        }
    }
    for (f, test) in folds.iter().enumerate() {
        let stored: Vec<usize> =
            folds.iter().enumerate().filter(|(g, _)| *g != f).flat_map(|(_, v)| v.clone()).collect();
        let mut rng = run_rng(cfg.seed, HISTORY_STREAM, f as u64);
        let draw = |rng: &mut rand_chacha::ChaCha8Rng| {
            let len = if rng.random_bool(0.5) { 7 } else { 9 };
            random_path(adjacency, k, len, rng)
        };
        // P(C|B) from training paths: transition frequencies (a place never left in training: uniform).
        // Transitions never seen stay impossible, which is what lets a known previous place rule places out.
        let mut counts = vec![vec![0.0; k]; k];
        for _ in 0..cfg.training_paths {
            if let Some(p) = draw(&mut rng) {
                for w in p.windows(2) {
                    counts[w[0]][w[1]] += 1.0;
                }
            }
        }
        let trans: Vec<Vec<f64>> = counts
            .iter()
            .map(|r| {
                let s: f64 = r.iter().sum();
                r.iter().map(|v| if s > 0.0 { v / s } else { 1.0 / k as f64 }).collect()
            })
            .collect();
        // P(C|E) for each place's test grid, per rule.
        let p_ce = |place: usize, rule: Rule| -> Vec<f64> {
            let q = test[place];
            let mut t = Tally::new(k, rule);
            for &j in &stored {
                t.add(Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] });
            }
            t.probabilities()
        };
        let paths: Vec<Vec<usize>> = (0..cfg.paths_per_fold).filter_map(|_| draw(&mut rng)).collect();
        // The filters: calibrated on the fold's stored grids; paths never stay, so the filters' stay
        // probability is 0 (with the tours' small leak); odometry from its own random stream.
        let filter_rows = |rule: Rule, odometry: bool, path: &[usize], rng: &mut rand_chacha::ChaCha8Rng| {
            let cal = calibrate(m, &stored, rule).ok()?;
            let trans = Transitions::new(k, adjacency, 0.0, 0.01).ok()?;
            let model = OdometryModel::default();
            let odo: Vec<Option<[f64; 2]>> = match (&m.start_in_world, odometry) {
                (Some(poses), true) => {
                    let truth: Vec<[f64; 2]> =
                        path.iter().map(|&p| [poses[test[p]].x_m, poses[test[p]].y_m]).collect();
                    noisy_odometry(&truth, &model, rng).into_iter().map(Some).collect()
                }
                _ => vec![None; path.len()],
            };
            let mut f = PlaceFilter::new(trans, odometry.then_some(model));
            let post: Vec<usize> = path
                .iter()
                .zip(&odo)
                .map(|(&p, &o)| {
                    let mut obs = observe(m, test[p], &stored, rule, &cal, o).observation;
                    if !odometry {
                        obs.position_by_place = None;
                    }
                    most_probable(f.update(&obs))
                })
                .collect();
            Some(post)
        };
        let mut odo_rng = run_rng(cfg.seed, HISTORY_STREAM ^ 0x0D0, f as u64);
        for (knowledge, rule, acc) in &mut results {
            for path in &paths {
                if matches!(knowledge, Knowledge::HmmFilter | Knowledge::OdometryFilter) {
                    let odometry = *knowledge == Knowledge::OdometryFilter;
                    if let Some(post) = filter_rows(*rule, odometry, path, &mut odo_rng) {
                        let correct = (1..path.len()).filter(|&t| post[t] == path[t]).count();
                        acc.push(correct as f64 / (path.len() - 1) as f64);
                    }
                    continue;
                }
                let mut prior = vec![1.0 / k as f64; k];
                if *knowledge == Knowledge::StartOnly {
                    prior = one_hot(k, path[0]);
                } else if *knowledge == Knowledge::Probabilistic {
                    prior = paper_markov_step(&p_ce(path[0], *rule), &prior, &trans);
                }
                let mut correct = 0;
                for t in 1..path.len() {
                    let e = p_ce(path[t], *rule);
                    let r = match knowledge {
                        Knowledge::None => e.clone(),
                        Knowledge::Certain => paper_markov_step(&e, &one_hot(k, path[t - 1]), &trans),
                        Knowledge::Probabilistic | Knowledge::StartOnly => {
                            paper_markov_step(&e, &prior, &trans)
                        }
                        Knowledge::HmmFilter | Knowledge::OdometryFilter => e.clone(),
                    };
                    if most_probable(&r) == path[t] {
                        correct += 1;
                    }
                    prior = r;
                }
                acc.push(correct as f64 / (path.len() - 1) as f64);
            }
        }
    }
    results
        .into_iter()
        .map(|(knowledge, rule, acc)| {
            let (accuracy, se, _) = mean_se(&acc);
            HistoryRow { knowledge, rule, accuracy, se, paths: acc.len() }
        })
        .collect()
}

fn one_hot(k: usize, i: usize) -> Vec<f64> {
    (0..k).map(|j| if j == i { 1.0 } else { 0.0 }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_follow_the_protocol() {
        // B - A - C - D as indices 1 - 0 - 2 - 3.
        let adj = [(0, 1), (0, 2), (2, 3)];
        let mut rng = run_rng(1, 2, 3);
        for _ in 0..500 {
            let len = if rng.random_bool(0.5) { 7 } else { 9 };
            let p = random_path(&adj, 4, len, &mut rng).unwrap_or_default();
            assert!(p.len() == 7 || p.len() == 9);
            assert!((0..4).all(|x| p.contains(&x)), "{p:?} misses a place");
            for w in p.windows(2) {
                assert_ne!(w[0], w[1], "stayed in place");
                assert!(adj.contains(&(w[0].min(w[1]), w[0].max(w[1]))), "{w:?} is not a door");
            }
        }
        assert!(random_path(&[(0, 1)], 3, 7, &mut rng).is_none(), "place 2 is unreachable");
    }

    #[test]
    fn certain_previous_place_with_a_deterministic_chain_is_perfect() {
        // Two places that the sensor cannot tell apart, alternating: knowing the previous place decides.
        let scores = vec![5.0; 16];
        let m = ScoreMatrix {
            n: 4,
            labels: vec![0, 1, 0, 1],
            places: vec!["x".into(), "y".into()],
            scores,
            overlaps: vec![1; 16],
            offsets_m: vec![[0.0; 2]; 16],
            start_in_world: None,
            extents_m: None,
        };
        let folds = vec![vec![0, 1], vec![2, 3]];
        let cfg = HistoryConfig { paths_per_fold: 5, training_paths: 5, seed: 1 };
        let rows = history_experiment(&m, &folds, &[(0, 1)], &cfg);
        let get =
            |k, r| rows.iter().find(|x| x.knowledge == k && x.rule == r).map(|x| x.accuracy).unwrap_or(-1.0);
        assert_eq!(get(Knowledge::Certain, Rule::BestMatch), 1.0);
        assert_eq!(get(Knowledge::StartOnly, Rule::BestMatch), 1.0);
        assert!(get(Knowledge::None, Rule::BestMatch) <= 0.75);
    }
}
