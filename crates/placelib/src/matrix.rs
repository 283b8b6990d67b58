//! Score matrices: every grid registered against every other.

use crate::error::Result;
use crate::library::{PlaceLibrary, RecognizeConfig};
use crate::localise::localisation_error_m;
use evgrid::EvidenceGrid;
use sensorlog::Pose2;
use serde::{Deserialize, Serialize};

/// Registration results between every pair of a set of labelled grids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreMatrix {
    /// Number of grids.
    pub n: usize,
    /// Place index of each grid.
    pub labels: Vec<usize>,
    /// Place names.
    pub places: Vec<String>,
    /// `scores[i * n + j]`: grid `i` as the query against grid `j` stored.
    pub scores: Vec<f64>,
    /// Overlap at the best shift, same layout.
    pub overlaps: Vec<u64>,
    /// Where grid `i`'s origin lies in grid `j`'s frame, metres, same layout.
    pub offsets_m: Vec<[f64; 2]>,
    /// Ground-truth start pose of each grid's case in the world, when known.
    pub start_in_world: Option<Vec<Pose2>>,
}

impl ScoreMatrix {
    /// Score of query `i` against stored `j`.
    pub fn score(&self, i: usize, j: usize) -> f64 {
        self.scores[i * self.n + j]
    }
    /// The matrix with every score replaced by its similarity ([`crate::openset::similarity`]: the score
    /// over the geometric mean of the two grids' self scores, the diagonal). Raw LPS scores grow with a
    /// grid's known cells, so a large room's grids can outscore a small room's own; similarities do
    /// not. The diagonal becomes 1 (or 0 for a grid without known cells).
    pub fn similarities(&self) -> ScoreMatrix {
        let n = self.n;
        let scores = (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                crate::openset::similarity(self.scores[k], self.score(i, i), self.score(j, j))
            })
            .collect();
        ScoreMatrix { scores, ..self.clone() }
    }

    /// Localisation error (metres) of query `i` registered to stored `j`, if ground truth is known.
    pub fn position_error_m(&self, i: usize, j: usize) -> Option<f64> {
        let t = self.start_in_world.as_ref()?;
        Some(localisation_error_m(self.offsets_m[i * self.n + j], &t[i], &t[j]))
    }
}

/// Registers every grid against every other (`n * n` registrations through a [`PlaceLibrary`], rayon
/// parallel within each query; the result does not depend on the thread count). `progress` is called
/// once per query grid.
pub fn score_matrix(
    grids: &[EvidenceGrid],
    labels: &[usize],
    places: &[String],
    start_in_world: Option<Vec<Pose2>>,
    cfg: &RecognizeConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<ScoreMatrix> {
    let n = grids.len();
    let mut lib = PlaceLibrary::new();
    for (g, &l) in grids.iter().zip(labels) {
        lib.insert(&format!("#{l}"), g.clone(), Default::default())?;
    }
    let mut scores = Vec::with_capacity(n * n);
    let mut overlaps = Vec::with_capacity(n * n);
    let mut offsets_m = Vec::with_capacity(n * n);
    for g in grids {
        for r in lib.match_all(g, cfg)? {
            scores.push(r.score);
            overlaps.push(r.overlap);
            offsets_m.push(r.query_origin_in_stored_m);
        }
        progress();
    }
    Ok(ScoreMatrix {
        n,
        labels: labels.to_vec(),
        places: places.to_vec(),
        scores,
        overlaps,
        offsets_m,
        start_in_world,
    })
}
