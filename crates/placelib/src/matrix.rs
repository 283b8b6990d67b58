//! Score matrices: every grid registered against every other.

use crate::error::Result;
use crate::fft2::fast_len;
use crate::library::{PlaceLibrary, RecognizeConfig};
use crate::localise::localisation_error_m;
use crate::prepared::PreparedGrid;
use crate::register::{register_both, Engine, Registration};
use evgrid::EvidenceGrid;
use rayon::prelude::*;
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
    /// Each grid's width and height, metres (what a registration can slide over), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extents_m: Option<Vec<[f64; 2]>>,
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

/// Registers every grid against every other (`n * n` registrations, rayon parallel; the result does not
/// depend on the thread count). `progress` is called once per query grid.
///
/// With the fast engine and no rotation search, each pair is searched once for both directions (the
/// metrics are symmetric: grid `j` against grid `i` is grid `i` against grid `j` at the negated shift,
/// ties decided as that search would decide them), which halves the work; the scores, shifts and overlaps
/// are exactly those of registering every query against a [`PlaceLibrary`] of the grids, which is what
/// the other settings do.
pub fn score_matrix(
    grids: &[EvidenceGrid],
    labels: &[usize],
    places: &[String],
    start_in_world: Option<Vec<Pose2>>,
    cfg: &RecognizeConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<ScoreMatrix> {
    let n = grids.len();
    let regs = if cfg.engine == Engine::Fast && cfg.search.rotation.is_none() {
        pairwise(grids, cfg, progress)?
    } else {
        one_query_at_a_time(grids, labels, cfg, progress)?
    };
    Ok(ScoreMatrix {
        n,
        labels: labels.to_vec(),
        places: places.to_vec(),
        scores: regs.iter().map(|r| r.score).collect(),
        overlaps: regs.iter().map(|r| r.overlap).collect(),
        offsets_m: regs.iter().map(|r| r.query_origin_in_stored_m).collect(),
        start_in_world,
        extents_m: Some(
            grids
                .iter()
                .map(|g| {
                    let geo = g.geometry();
                    [geo.cols as f64 * geo.cell_size_m, geo.rows as f64 * geo.cell_size_m]
                })
                .collect(),
        ),
    })
}

/// Every query against a library of the grids, in row-major order.
fn one_query_at_a_time(
    grids: &[EvidenceGrid],
    labels: &[usize],
    cfg: &RecognizeConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Registration>> {
    let mut lib = PlaceLibrary::new();
    for (g, &l) in grids.iter().zip(labels) {
        lib.insert(&format!("#{l}"), g.clone(), Default::default())?;
    }
    let mut regs = Vec::with_capacity(grids.len() * grids.len());
    for g in grids {
        regs.extend(lib.match_all(g, cfg)?);
        progress();
    }
    Ok(regs)
}

/// Every pair `i <= j` searched once for both directions ([`register_both`]), in row-major order.
fn pairwise(
    grids: &[EvidenceGrid],
    cfg: &RecognizeConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Registration>> {
    cfg.metric.validate()?;
    let n = grids.len();
    let prepared: Vec<PreparedGrid> = grids.iter().cloned().map(PreparedGrid::new).collect();
    let rect = |g: &PreparedGrid| g.crop_rect(&cfg.metric);
    let rects: Vec<_> = if cfg.parallel {
        prepared.par_iter().map(rect).collect::<Result<_>>()?
    } else {
        prepared.iter().map(rect).collect::<Result<_>>()?
    };
    // One FFT shape for every pair, as a library of these grids uses (each spectrum computed once).
    let (rows, cols) = rects.iter().fold((0, 0), |(r, c), x| (r.max(x.rows), c.max(x.cols)));
    let shape = (rows > 0).then(|| (fast_len(rows * 2 - 1), fast_len(cols * 2 - 1)));
    let row = |i: usize| -> Result<Vec<(Registration, Registration)>> {
        let r = (i..n)
            .map(|j| register_both(&prepared[i], &prepared[j], &cfg.metric, cfg.search.window, shape))
            .collect();
        progress();
        r
    };
    let upper: Vec<Vec<(Registration, Registration)>> = if cfg.parallel {
        (0..n).into_par_iter().with_max_len(1).map(row).collect::<Result<_>>()?
    } else {
        (0..n).map(row).collect::<Result<_>>()?
    };
    let mut regs: Vec<Option<Registration>> = vec![None; n * n];
    for (i, r) in upper.into_iter().enumerate() {
        for (k, (forward, backward)) in r.into_iter().enumerate() {
            let j = i + k;
            regs[i * n + j] = Some(forward);
            if j != i {
                regs[j * n + i] = Some(backward);
            }
        }
    }
    Ok(regs.into_iter().flatten().collect())
}
