//! The building study: any world with places, `cases` simulated cases per place, replayed from one
//! score matrix per grid set. The matrix's grids are in place order, `cases` per place, case index
//! ascending (as [`super::protocol::simulate_grid_set`] lays them out); the first `stored` cases of
//! every place are the library, the others are the test cases.
//!
//! - The learning curve in stored grids per place: with the first `s` cases of every place stored
//!   (`s = 1..=stored`), the top-1 accuracy on every test case.
//! - Leave-one-out over all cases: each grid against every other; top-1 and top-5 (the true place among
//!   the five best-ranked places), per-place accuracy, the confusion counts, and the mean localisation
//!   error of the right answers.
//! - Tours ([`super::tours`]) with the first `stored` cases stored.

use super::placemaps::{compare_rules, PlaceMapTable, SensingRules};
use super::tours::{tour_experiment, TourConfig, TourResult};
use super::ScoreMatrix;
use crate::error::{invalid, Result};
use placelib::decision::{Match, Rule, Tally};
use serde::{Deserialize, Serialize};

/// The study's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BuildingConfig {
    /// Cases simulated per place.
    pub cases: usize,
    /// Cases stored per place (the first ones); the rest are tested.
    pub stored: usize,
    /// The tours.
    pub tours: TourConfig,
}

impl Default for BuildingConfig {
    fn default() -> Self {
        Self { cases: 8, stored: 5, tours: TourConfig::default() }
    }
}

impl BuildingConfig {
    /// Checks the split.
    pub fn validate(&self) -> Result<()> {
        if self.stored == 0 || self.stored >= self.cases {
            return Err(invalid(
                "stored cases per place",
                self.stored,
                format!(
                    "must be 1 to {} (one less than the cases per place, {})",
                    self.cases.max(2) - 1,
                    self.cases
                ),
            ));
        }
        if self.tours.length == 0 {
            return Err(invalid("tour length", 0, "a tour has at least one step"));
        }
        Ok(())
    }
}

/// The top-1 accuracy with `stored` cases of every place stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredPoint {
    /// Stored cases per place.
    pub stored_per_place: usize,
    /// Top-1 accuracy on the test cases.
    pub accuracy: f64,
    /// Top-5 accuracy on the test cases.
    pub top5: f64,
}

/// A pair of places the sensor confuses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confused {
    /// True place.
    pub truth: usize,
    /// Predicted place.
    pub predicted: usize,
    /// Fraction of the true place's grids predicted as the other.
    pub rate: f64,
}

/// The study's results for one grid set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildingResult {
    /// Place names.
    pub places: Vec<String>,
    /// The learning curve in stored cases per place.
    pub curve: Vec<StoredPoint>,
    /// Leave-one-out top-1 accuracy.
    pub loo_top1: f64,
    /// Leave-one-out top-5 accuracy.
    pub loo_top5: f64,
    /// Leave-one-out top-1 accuracy per place.
    pub per_place: Vec<f64>,
    /// Leave-one-out confusion counts `[true][predicted]`.
    pub confusion: Vec<Vec<usize>>,
    /// The most confused pairs, worst first.
    pub worst: Vec<Confused>,
    /// Mean localisation error of the right leave-one-out answers, metres.
    pub localisation_error_m: Option<f64>,
    /// The tours.
    pub tours: TourResult,
    /// Sensing alone on the test cases: best match, averaging and place maps over the same stored
    /// grids (when the place maps were computed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensing: Option<SensingRules>,
}

fn tally(m: &ScoreMatrix, q: usize, stored: impl Iterator<Item = usize>) -> Tally {
    let mut t = Tally::new(m.places.len(), Rule::BestMatch);
    for j in stored {
        t.add(Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] });
    }
    t
}

/// The index of case `c` of place `p` in the matrix.
fn at(p: usize, c: usize, cases: usize) -> usize {
    p * cases + c
}

/// Runs the study on a matrix of `places x cases` grids whose places connect by `adjacency`; with the
/// test cases registered against place maps of the stored cases (`place_maps`, made with this `cfg`'s
/// split), it compares the recognition rules too.
pub fn building_study(
    m: &ScoreMatrix,
    adjacency: &[(usize, usize)],
    cfg: &BuildingConfig,
    place_maps: Option<&PlaceMapTable>,
) -> Result<BuildingResult> {
    cfg.validate()?;
    let k = m.places.len();
    if m.n != k * cfg.cases || (0..m.n).any(|i| m.labels[i] != i / cfg.cases) {
        return Err(invalid(
            "score matrix",
            m.n,
            format!("needs {k} places x {} cases in place order", cfg.cases),
        ));
    }
    let tests: Vec<usize> =
        (0..k).flat_map(|p| (cfg.stored..cfg.cases).map(move |c| at(p, c, cfg.cases))).collect();
    let curve = (1..=cfg.stored)
        .map(|s| {
            let (mut top1, mut top5) = (0usize, 0usize);
            for &q in &tests {
                let t = tally(m, q, (0..k).flat_map(|p| (0..s).map(move |c| at(p, c, cfg.cases))));
                let r = t.ranked();
                top1 += usize::from(r.first() == Some(&m.labels[q]));
                top5 += usize::from(r.iter().take(5).any(|&p| p == m.labels[q]));
            }
            let n = tests.len().max(1) as f64;
            StoredPoint { stored_per_place: s, accuracy: top1 as f64 / n, top5: top5 as f64 / n }
        })
        .collect();
    let mut confusion = vec![vec![0usize; k]; k];
    let (mut top1, mut top5) = (0usize, 0usize);
    let mut errors = Vec::new();
    for q in 0..m.n {
        let t = tally(m, q, (0..m.n).filter(|&j| j != q));
        let r = t.ranked();
        let truth = m.labels[q];
        if let Some(&p) = r.first() {
            confusion[truth][p] += 1;
            if p == truth {
                top1 += 1;
                let best = t.best()[truth].map(|b| if b.index >= q { b.index + 1 } else { b.index });
                if let Some(e) = best.and_then(|j| m.position_error_m(q, j)) {
                    errors.push(e);
                }
            }
        }
        top5 += usize::from(r.iter().take(5).any(|&p| p == truth));
    }
    let per_place: Vec<f64> = confusion
        .iter()
        .enumerate()
        .map(|(p, row)| row[p] as f64 / row.iter().sum::<usize>().max(1) as f64)
        .collect();
    let mut worst: Vec<Confused> = confusion
        .iter()
        .enumerate()
        .flat_map(|(t, row)| {
            let total = row.iter().sum::<usize>().max(1) as f64;
            row.iter().enumerate().filter(move |&(p, &c)| p != t && c > 0).map(move |(p, &c)| Confused {
                truth: t,
                predicted: p,
                rate: c as f64 / total,
            })
        })
        .collect();
    worst.sort_by(|a, b| {
        b.rate.total_cmp(&a.rate).then(a.truth.cmp(&b.truth)).then(a.predicted.cmp(&b.predicted))
    });
    let stored: Vec<usize> = (0..k).flat_map(|p| (0..cfg.stored).map(move |c| at(p, c, cfg.cases))).collect();
    let sensing = match place_maps {
        Some(t) if t.places != k || t.stored != cfg.stored || t.queries != tests => {
            return Err(invalid(
                "place-map table",
                t.queries.len(),
                format!("was made for another split ({} places, {} stored)", t.places, t.stored),
            ))
        }
        Some(t) => Some(compare_rules(m, t, cfg.cases)),
        None => None,
    };
    let tours = tour_experiment(m, &stored, &tests, adjacency, &cfg.tours, place_maps)?;
    Ok(BuildingResult {
        places: m.places.clone(),
        curve,
        loo_top1: top1 as f64 / m.n.max(1) as f64,
        loo_top5: top5 as f64 / m.n.max(1) as f64,
        per_place,
        confusion,
        worst,
        localisation_error_m: (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64),
        tours,
        sensing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three places of two cases, where the sensor tells places 0 and 1 apart but mixes 2 into 1.
    fn matrix() -> ScoreMatrix {
        let n = 6;
        let labels = vec![0, 0, 1, 1, 2, 2];
        let mut scores = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                scores[i * n + j] = if labels[i] == labels[j] { 10.0 } else { 1.0 };
            }
        }
        // Place 2's grids match place 1's better than each other.
        for i in [4, 5] {
            for j in [2, 3] {
                scores[i * n + j] = 20.0;
            }
        }
        ScoreMatrix {
            n,
            labels,
            places: vec!["a".into(), "b".into(), "c".into()],
            scores,
            overlaps: vec![1; n * n],
            offsets_m: vec![[0.0; 2]; n * n],
            start_in_world: None,
            extents_m: None,
        }
    }

    #[test]
    fn study_counts_by_hand() {
        let cfg = BuildingConfig {
            cases: 2,
            stored: 1,
            tours: TourConfig { tours: 5, length: 4, ..TourConfig::default() },
        };
        let r = building_study(&matrix(), &[(0, 1), (1, 2)], &cfg, None).unwrap_or_else(|e| panic!("{e}"));
        // Kidnapped after step 2 of 4: the last two steps, for every method that ran (no poses: no
        // odometry-aided filter, no place maps).
        assert!(!r.tours.kidnapped.is_empty());
        for k in &r.tours.kidnapped {
            assert_eq!((k.from_step, k.accuracy.len()), (3, 2), "{k:?}");
            assert!(!k.method.needs_poses() && !k.method.needs_place_maps());
        }
        // Tests are cases 1, 3, 5; with case 0, 2, 4 stored, 5 goes to place 1.
        assert_eq!(r.curve.len(), 1);
        assert!((r.curve[0].accuracy - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(r.curve[0].top5, 1.0);
        assert_eq!(r.confusion[2], vec![0, 2, 0]);
        assert!((r.loo_top1 - 4.0 / 6.0).abs() < 1e-12);
        assert_eq!(r.per_place, vec![1.0, 1.0, 0.0]);
        assert_eq!(r.worst[0], Confused { truth: 2, predicted: 1, rate: 1.0 });
        assert_eq!(r.tours.tours, 5);
        assert!(r.tours.method(super::super::tours::Method::Odometry).is_none(), "no poses, no odometry");
        assert!(building_study(&matrix(), &[], &BuildingConfig { cases: 3, ..cfg }, None).is_err());
    }
}
