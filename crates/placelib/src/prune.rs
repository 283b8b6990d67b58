// One file: the summaries, the bounds computed from them and the best-first search that uses the bounds are
// one mechanism.
//! Exact library-level pruning: best-match recognition that registers only the stored grids that could
//! still win.
//!
//! Each stored grid keeps a [`GridSummary`], computed once when it is stored: per block of 8 x 8 cells,
//! how many cells are LPS-occupied, LPS-free and known (probability not exactly 0.5), and the sums of the
//! positive and negative parts of `x = 2p - 1`. From two summaries, a cheap upper bound on the best score
//! of the pair over every shift follows (in the spirit of Cartographer's precomputation grids):
//!
//! - write the row shift as `dy = b D + e` with `0 <= e < b` for blocks of `b` cells; a query block
//!   `(I, J)` then lies inside stored blocks `I + D .. I + D + 1` and `J + E .. J + E + 1`, so the cells
//!   it can agree with are at most those of that 2 x 2 neighbourhood;
//! - LPS: `F = t_S t_L <= [t_S = t_L != 0]`, so the block scores at most `min(q+, n+) + min(q-, n-)`
//!   (occupied and free counts of the block and the neighbourhood), and never more than
//!   `min(known_q, known_n)`;
//! - MB: `F = log2(1 + x y) <= x y / ln 2 <= (x+ y+ + x- y-) / ln 2` and `F <= 1`, so the block scores
//!   at most `min(min(Σx+, Σy+) + min(Σx-, Σy-)) / ln 2, min(known_q, known_n))`;
//! - summed over the query's blocks, that bounds every shift of the coarse shift `(D, E)`; the largest
//!   over the coarse shifts in the search window bounds the pair.
//!
//! Bounds come in three resolutions (blocks of 32, 16 and 8 cells, the coarser ones summed from the
//! stored 8 x 8 summary). Recognition keeps every stored grid in a priority queue by its bound, refines
//! the most promising one step at a time (32, 16, 8, then the exact registration, which loads the grid),
//! and stops once no bound left reaches the best exact score found: every grid left has a smaller score,
//! so the answer (place, grid, shift, and the top places' best scores, tie-breaking included) is exactly
//! the full search's. Work goes in batches of a fixed size, registered in parallel; which grids are
//! visited does not depend on the number of threads.
//!
//! What pruning cannot give: the rules' probabilities. Best match normalises the best score of every
//! place and averaging sums every grid's support, so both need every score: [`crate::PlaceLibrary::recognize`]
//! (the full search) computes them.

use crate::decision::{BestMatch, Match};
use crate::error::{invalid, PlaceError, Result};
use crate::metric::{Metric, LPS_THRESHOLDS};
use crate::prepared::PreparedGrid;
use crate::register::{register_query, Query, Registration};
use crate::RecognizeConfig;
use evgrid::EvidenceGrid;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Block size of a stored summary, cells.
pub const SUMMARY_BLOCK: usize = 8;
/// The resolutions of the bounds, blocks of cells, coarsest first.
const LEVELS: [usize; 2] = [32, 16];
/// Stored grids handled per step of the search: the first step takes 4, each next one twice as many, up
/// to 64 (small steps first, so that a best score is known early and prunes the rest; a schedule fixed
/// in advance, so that the grids visited do not depend on the number of threads).
const FIRST_BATCH: usize = 4;
const BATCH: usize = 64;
const SUMMARY_MAGIC: &[u8; 4] = b"PSM1";
/// Most block pairs one bound may visit (coarse shifts times the query's blocks that can score), about
/// what a registration of two 256 x 256 grids costs.
const BOUND_BUDGET: u64 = 1 << 22;

/// Per-block counts and sums of one grid (blocks of [`SUMMARY_BLOCK`] cells, row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct GridSummary {
    rows: usize,
    cols: usize,
    brows: usize,
    bcols: usize,
    lps_occupied: Vec<u8>,
    lps_free: Vec<u8>,
    known: Vec<u8>,
    /// Sums of `max(x, 0)` and `max(-x, 0)`, rounded up to f32.
    x_pos: Vec<f32>,
    x_neg: Vec<f32>,
}

/// `v` as the smallest f32 not below it.
fn f32_up(v: f64) -> f32 {
    let f = v as f32;
    if f64::from(f) < v {
        f.next_up()
    } else {
        f
    }
}

impl GridSummary {
    /// The summary of a grid (the LPS counts at the paper's thresholds).
    pub fn of(grid: &EvidenceGrid) -> Self {
        let (rows, cols) = (grid.rows(), grid.cols());
        let b = SUMMARY_BLOCK;
        let (brows, bcols) = (rows.div_ceil(b), cols.div_ceil(b));
        let n = brows * bcols;
        let mut s = Self {
            rows,
            cols,
            brows,
            bcols,
            lps_occupied: vec![0; n],
            lps_free: vec![0; n],
            known: vec![0; n],
            x_pos: vec![0.0; n],
            x_neg: vec![0.0; n],
        };
        let (lo, hi) = LPS_THRESHOLDS;
        let p = grid.probabilities();
        let mut pos = vec![0.0f64; n];
        let mut neg = vec![0.0f64; n];
        for (r, row) in p.chunks_exact(cols.max(1)).enumerate() {
            for (c, &v) in row.iter().enumerate() {
                let k = (r / b) * bcols + c / b;
                match crate::metric::ternary(v, lo, hi) {
                    1 => s.lps_occupied[k] += 1,
                    -1 => s.lps_free[k] += 1,
                    _ => {}
                }
                if v != 0.5 {
                    s.known[k] += 1;
                }
                let x = 2.0 * v - 1.0;
                if x > 0.0 {
                    pos[k] += x;
                } else {
                    neg[k] -= x;
                }
            }
        }
        s.x_pos = pos.iter().map(|&v| f32_up(v)).collect();
        s.x_neg = neg.iter().map(|&v| f32_up(v)).collect();
        s
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.known.len() * 11
    }

    /// Cells LPS counts as occupied or free at the paper's thresholds: the grid's LPS self score
    /// ([`crate::openset::self_score`] with [`crate::Metric::LPS`]).
    pub fn lps_decisive_cells(&self) -> u64 {
        self.lps_occupied.iter().chain(&self.lps_free).map(|&c| u64::from(c)).sum()
    }

    /// Cells LPS counts as free at the paper's thresholds (p < 1/3): the grid's free floor, in cells.
    pub fn lps_free_cells(&self) -> u64 {
        self.lps_free.iter().map(|&c| u64::from(c)).sum()
    }

    /// Rows and columns of the grid summarised.
    pub fn size(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// The summary as bytes (little-endian: magic `PSM1`, rows and columns as `u32`, then the five block
    /// arrays).
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.brows * self.bcols;
        let mut out = Vec::with_capacity(12 + n * 11);
        out.extend_from_slice(SUMMARY_MAGIC);
        out.extend_from_slice(&(self.rows as u32).to_le_bytes());
        out.extend_from_slice(&(self.cols as u32).to_le_bytes());
        out.extend_from_slice(&self.lps_occupied);
        out.extend_from_slice(&self.lps_free);
        out.extend_from_slice(&self.known);
        for v in self.x_pos.iter().chain(&self.x_neg) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Reads [`GridSummary::to_bytes`], checking every size and count.
    pub fn from_bytes(b: &[u8]) -> Result<Self> {
        let bad = |why: String| PlaceError::Malformed(format!("grid summary: {why}"));
        if b.len() < 12 || &b[..4] != SUMMARY_MAGIC {
            return Err(bad("no PSM1 magic".into()));
        }
        let u = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
        let (rows, cols) = (u(4), u(8));
        evgrid::check_dims(rows as u64, cols as u64)?;
        let (brows, bcols) = (rows.div_ceil(SUMMARY_BLOCK), cols.div_ceil(SUMMARY_BLOCK));
        let n = brows * bcols;
        if b.len() != 12 + n * 11 {
            return Err(bad(format!("{} bytes for {rows} x {cols} cells (need {})", b.len(), 12 + n * 11)));
        }
        let body = &b[12..];
        let floats = |at: usize| -> Vec<f32> {
            body[at..at + 4 * n]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let s = Self {
            rows,
            cols,
            brows,
            bcols,
            lps_occupied: body[..n].to_vec(),
            lps_free: body[n..2 * n].to_vec(),
            known: body[2 * n..3 * n].to_vec(),
            x_pos: floats(3 * n),
            x_neg: floats(7 * n),
        };
        let full = (SUMMARY_BLOCK * SUMMARY_BLOCK) as u8;
        let counts_ok = s.lps_occupied.iter().zip(&s.lps_free).zip(&s.known).all(|((&o, &f), &k)| {
            o <= full && f <= full && k <= full && u16::from(o) + u16::from(f) <= u16::from(k)
        });
        let sums_ok =
            s.x_pos.iter().chain(&s.x_neg).all(|&v| v.is_finite() && (0.0..=f32::from(full)).contains(&v));
        if !counts_ok || !sums_ok {
            return Err(bad("counts or sums out of range".into()));
        }
        Ok(s)
    }

    /// The block sums a metric's bound needs, in blocks of `b` cells (a multiple of the summary's).
    fn level(&self, metric: &Metric, b: usize) -> Level {
        let f = b / SUMMARY_BLOCK;
        let (brows, bcols) = (self.brows.div_ceil(f), self.bcols.div_ceil(f));
        let mut pos = vec![0.0f64; brows * bcols];
        let mut neg = vec![0.0f64; brows * bcols];
        let mut known = vec![0.0f64; brows * bcols];
        // LPS at other thresholds than the stored counts': only the known cells bound it.
        let default_lps = matches!(*metric, Metric::Lps { lo, hi } if (lo, hi) == LPS_THRESHOLDS);
        for r in 0..self.brows {
            for c in 0..self.bcols {
                let (k, o) = (r * self.bcols + c, (r / f) * bcols + c / f);
                known[o] += f64::from(self.known[k]);
                match metric {
                    Metric::Lps { .. } if default_lps => {
                        pos[o] += f64::from(self.lps_occupied[k]);
                        neg[o] += f64::from(self.lps_free[k]);
                    }
                    Metric::Lps { .. } => {}
                    Metric::Mb => {
                        pos[o] += f64::from(self.x_pos[k]);
                        neg[o] += f64::from(self.x_neg[k]);
                    }
                }
            }
        }
        let kind = match metric {
            Metric::Lps { .. } if default_lps => Kind::Counts,
            Metric::Lps { .. } => Kind::KnownOnly,
            Metric::Mb => Kind::Products,
        };
        Level { b, rows: self.rows, cols: self.cols, brows, bcols, pos, neg, known, kind }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// LPS counts: agreements at most the smaller count per sign.
    Counts,
    /// Only the known cells bound the score (one per overlapping pair).
    KnownOnly,
    /// MB: sums of the positive and negative parts of `x`, scaled by `1 / ln 2`.
    Products,
}

/// Block sums at one resolution.
#[derive(Debug, Clone)]
struct Level {
    b: usize,
    rows: usize,
    cols: usize,
    brows: usize,
    bcols: usize,
    pos: Vec<f64>,
    neg: Vec<f64>,
    known: Vec<f64>,
    kind: Kind,
}

/// A query's blocks that can score, at one resolution.
#[derive(Debug, Clone)]
struct QueryLevel {
    level: Level,
    /// `(block row, block column, index)` of the blocks with a known cell.
    nonzero: Vec<(i64, i64, usize)>,
}

impl QueryLevel {
    fn new(level: Level) -> Self {
        let nonzero = (0..level.brows)
            .flat_map(|r| (0..level.bcols).map(move |c| (r, c)))
            .map(|(r, c)| (r as i64, c as i64, r * level.bcols + c))
            .filter(|&(_, _, k)| level.known[k] > 0.0)
            .collect();
        Self { level, nonzero }
    }
}

/// The stored side at one resolution: sums over every 2 x 2 neighbourhood of blocks `K..K+1, L..L+1`,
/// `K` from -1, so that index `(K + 1, L + 1)` holds it.
/// Computed once per stored grid and resolution, for every angle of the query.
fn neighbourhoods(s: &Level) -> Pooled {
    let (h, w) = (s.brows + 1, s.bcols + 1);
    let at = |v: &Vec<f64>, r: i64, c: i64| -> f64 {
        if r < 0 || c < 0 || r >= s.brows as i64 || c >= s.bcols as i64 {
            0.0
        } else {
            v[r as usize * s.bcols + c as usize]
        }
    };
    let pool = |v: &Vec<f64>| -> Vec<f64> {
        let mut out = vec![0.0; h * w];
        for k in 0..h as i64 {
            for l in 0..w as i64 {
                let (r, c) = (k - 1, l - 1);
                out[k as usize * w + l as usize] =
                    at(v, r, c) + at(v, r + 1, c) + at(v, r, c + 1) + at(v, r + 1, c + 1);
            }
        }
        out
    };
    Pooled { w, sums: [pool(&s.pos), pool(&s.neg), pool(&s.known)] }
}

/// A stored grid's 2 x 2 neighbourhood sums ([`neighbourhoods`]): row length `w`, then occupied (or
/// positive), free (or negative) and known.
struct Pooled {
    w: usize,
    sums: [Vec<f64>; 3],
}

/// An upper bound on the best score of `q` against `s` over the shifts of `window`; `+inf` when the
/// window leaves no shift (the exact registration then says so).
fn pair_bound(q: &QueryLevel, s: &Level, pooled: &Pooled, window: Option<u32>) -> f64 {
    let b = q.level.b as i64;
    let d = crate::register::domain_for((q.level.rows, q.level.cols), (s.rows, s.cols), window);
    let ((y0, y1), (x0, x1)) = (d.dy_range(), d.dx_range());
    if y0 > y1 || x0 > x1 {
        return f64::INFINITY;
    }
    // A bound that would cost more than a registration is not worth it (large or very different grids
    // at fine blocks): no bound, and the search goes on to the next step.
    let shifts =
        ((y1.div_euclid(b) - y0.div_euclid(b) + 1) * (x1.div_euclid(b) - x0.div_euclid(b) + 1)) as u64;
    if shifts.saturating_mul(q.nonzero.len() as u64) > BOUND_BUDGET {
        return f64::INFINITY;
    }
    let (w, [np, nn, nk]) = (pooled.w, &pooled.sums);
    let (hb, wb) = (s.brows as i64, s.bcols as i64);
    let kind = q.level.kind;
    let mut best = f64::NEG_INFINITY;
    for dd in y0.div_euclid(b)..=y1.div_euclid(b) {
        for de in x0.div_euclid(b)..=x1.div_euclid(b) {
            let mut sum = 0.0;
            for &(i, j, k) in &q.nonzero {
                let (kk, ll) = (i + dd, j + de);
                if kk < -1 || ll < -1 || kk >= hb || ll >= wb {
                    continue;
                }
                let n = (kk + 1) as usize * w + (ll + 1) as usize;
                let known = q.level.known[k].min(nk[n]);
                sum += match kind {
                    Kind::Counts => (q.level.pos[k].min(np[n]) + q.level.neg[k].min(nn[n])).min(known),
                    Kind::KnownOnly => known,
                    Kind::Products => ((q.level.pos[k].min(np[n]) + q.level.neg[k].min(nn[n]))
                        / std::f64::consts::LN_2)
                        .min(known),
                };
            }
            best = best.max(sum);
        }
    }
    match kind {
        // Integer counts: exact in f64.
        Kind::Counts | Kind::KnownOnly => best,
        // Sums of f32 values rounded up, and an exact score that is itself a float sum: a margin.
        Kind::Products => best + best.abs() * 1e-9 + 1e-9,
    }
}

/// Upper bounds on the best score of `query` against the grid `stored` summarises, over the shifts (and
/// rotations) `cfg` searches, at each resolution, coarsest first (blocks of 32, 16 and 8 cells).
pub fn score_bounds(query: &EvidenceGrid, stored: &GridSummary, cfg: &RecognizeConfig) -> Result<Vec<f64>> {
    let levels = QueryLevels::new(query, cfg)?;
    Ok((0..LEVELS.len()).map(|step| levels.bound(step, stored)).collect())
}

/// A query's block sums at every resolution and angle searched.
struct QueryLevels {
    levels: Vec<Vec<QueryLevel>>,
    metric: Metric,
    window: Option<u32>,
}

impl QueryLevels {
    fn new(query: &EvidenceGrid, cfg: &RecognizeConfig) -> Result<Self> {
        // The query at every angle searched: a grid's bound is its largest over them.
        let mut grids = vec![GridSummary::of(query)];
        if let Some(rot) = cfg.search.rotation {
            for a in rot.angles_rad().into_iter().filter(|&a| a != 0.0) {
                grids.push(GridSummary::of(&crate::rotate::rotate(query, a)?));
            }
        }
        let levels = LEVELS
            .iter()
            .map(|&b| grids.iter().map(|g| QueryLevel::new(g.level(&cfg.metric, b))).collect())
            .collect();
        Ok(Self { levels, metric: cfg.metric, window: cfg.search.window })
    }

    fn bound(&self, step: usize, stored: &GridSummary) -> f64 {
        let s = stored.level(&self.metric, LEVELS[step]);
        let pooled = neighbourhoods(&s);
        self.levels[step]
            .iter()
            .map(|q| pair_bound(q, &s, &pooled, self.window))
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// A stored grid as pruned recognition sees it.
#[derive(Debug, Clone, Copy)]
pub struct Candidate<'a> {
    /// Entry id.
    pub id: u64,
    /// Place index.
    pub place: usize,
    /// Its summary.
    pub summary: &'a GridSummary,
}

/// A stored grid handed to the search: borrowed from memory, or read and still to be decoded (the
/// decoding runs on the search's worker threads, beside the registrations).
pub enum Visit<'a> {
    /// A grid the caller holds.
    Borrowed(&'a PreparedGrid),
    /// A grid to decode for this visit (dropped after it).
    Decode(Box<dyn FnOnce() -> Result<PreparedGrid> + Send + 'a>),
}

impl std::fmt::Debug for Visit<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Visit::Borrowed(_) => f.write_str("Visit::Borrowed"),
            Visit::Decode(_) => f.write_str("Visit::Decode"),
        }
    }
}

impl Visit<'_> {
    /// Registers `q` against this grid.
    fn register(self, q: &Query, cfg: &RecognizeConfig) -> Result<Registration> {
        match self {
            Visit::Borrowed(g) => register_query(q, g, &cfg.metric, cfg.engine, &cfg.search, None),
            Visit::Decode(load) => register_query(q, &load()?, &cfg.metric, cfg.engine, &cfg.search, None),
        }
    }
}

/// A place's best match in a pruned recognition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaceMatch {
    /// Place name.
    pub place: String,
    /// Its best grid's score.
    pub best_score: f64,
    /// That grid's id.
    pub best_entry: u64,
    /// Its overlap, cells.
    pub overlap: u64,
}

/// The result of a pruned best-match recognition: exactly the full search's place, grid and
/// registration, and the top places' best matches, without the probabilities (which need every score).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrunedRecognition {
    /// Predicted place.
    pub place: String,
    /// The best-matching grid.
    pub entry: u64,
    /// Its registration.
    pub registration: Registration,
    /// Estimated robot position in that grid's frame, metres.
    pub position_m: [f64; 2],
    /// The best places, best first: exactly the full search's first `top` (fewer when the library has
    /// fewer places).
    pub ranked: Vec<PlaceMatch>,
    /// Stored grids registered exactly.
    pub visited: usize,
    /// Stored grids in the library.
    pub stored: usize,
    /// The registrations computed, in the order of the candidates.
    pub matches: Vec<(u64, Registration)>,
}

#[derive(Debug, PartialEq)]
struct Pending {
    bound: f64,
    index: usize,
    /// Next step: 1..LEVELS.len() refines the bound, LEVELS.len() registers exactly.
    step: usize,
}

impl Eq for Pending {}

impl Ord for Pending {
    /// Largest bound first, then the grid stored first.
    fn cmp(&self, o: &Self) -> Ordering {
        self.bound.total_cmp(&o.bound).then_with(|| o.index.cmp(&self.index))
    }
}

impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Best-match recognition of `query` among `candidates` (in library order), registering only the grids
/// that can still be among the best `top` places (`top >= 1`). `load` is called from the calling thread
/// with the indices of the candidates to register next and returns their grids in that order.
pub fn recognize_pruned<'a>(
    query: &EvidenceGrid,
    places: &[String],
    candidates: &[Candidate<'_>],
    load: &mut dyn FnMut(&[usize]) -> Result<Vec<Visit<'a>>>,
    cfg: &RecognizeConfig,
    top: usize,
) -> Result<PrunedRecognition> {
    cfg.metric.validate()?;
    if cfg.rule != crate::Rule::BestMatch {
        return Err(invalid("rule", "averaging", "pruning needs every score; use the full search"));
    }
    if top == 0 {
        return Err(invalid("top", 0, "at least one place"));
    }
    if candidates.is_empty() {
        return Err(PlaceError::EmptyLibrary);
    }
    if let Some(c) = candidates.iter().find(|c| c.place >= places.len()) {
        return Err(PlaceError::Malformed(format!(
            "entry {} names place {} of {}",
            c.id,
            c.place,
            places.len()
        )));
    }
    let q = Query::new(query.clone());
    let levels = QueryLevels::new(query, cfg)?;
    let bound_at = |step: usize, c: &Candidate<'_>| levels.bound(step, c.summary);
    let first: Vec<f64> = if cfg.parallel {
        candidates.par_iter().map(|c| bound_at(0, c)).collect()
    } else {
        candidates.iter().map(|c| bound_at(0, c)).collect()
    };
    let mut heap: BinaryHeap<Pending> =
        first.into_iter().enumerate().map(|(index, bound)| Pending { bound, index, step: 1 }).collect();
    // Each place's best match so far (index = the candidate's position: the full search's tie-break).
    let mut best: Vec<Option<BestMatch>> = vec![None; places.len()];
    let mut matches: Vec<(usize, Registration)> = Vec::new();
    // The score a grid must reach to matter: that of the top-th best place so far.
    let threshold = |best: &[Option<BestMatch>]| -> f64 {
        let mut scores: Vec<f64> = best.iter().flatten().map(|b| b.matched.score).collect();
        if scores.len() < top {
            return f64::NEG_INFINITY;
        }
        scores.sort_by(|a, b| b.total_cmp(a));
        scores[top - 1]
    };
    let mut steps = 0u32;
    loop {
        let t = threshold(&best);
        let size = (FIRST_BATCH << steps.min(4)).min(BATCH);
        steps += 1;
        let mut batch = Vec::with_capacity(size);
        while batch.len() < size && heap.peek().is_some_and(|p| p.bound >= t) {
            batch.extend(heap.pop());
        }
        if batch.is_empty() {
            break;
        }
        let (refine, exact): (Vec<Pending>, Vec<Pending>) =
            batch.into_iter().partition(|p| p.step < LEVELS.len());
        let refined: Vec<Pending> = refine
            .into_par_iter()
            .map(|p| {
                let b = bound_at(p.step, &candidates[p.index]).min(p.bound);
                Pending { bound: b, index: p.index, step: p.step + 1 }
            })
            .collect();
        heap.extend(refined);
        if exact.is_empty() {
            continue;
        }
        let indices: Vec<usize> = exact.iter().map(|p| p.index).collect();
        let grids = load(&indices)?;
        if grids.len() != indices.len() {
            return Err(PlaceError::Malformed(format!(
                "{} grids loaded for {} asked",
                grids.len(),
                indices.len()
            )));
        }
        let one = |g: Visit<'a>| g.register(&q, cfg);
        let regs: Vec<Result<Registration>> = if cfg.parallel {
            grids.into_par_iter().map(one).collect()
        } else {
            grids.into_iter().map(one).collect()
        };
        for (&i, r) in indices.iter().zip(regs) {
            let r = r?;
            let c = &candidates[i];
            let m =
                BestMatch { index: i, matched: Match { place: c.place, score: r.score, overlap: r.overlap } };
            if best[c.place].is_none_or(|b| m.beats(&b)) {
                best[c.place] = Some(m);
            }
            matches.push((i, r));
        }
    }
    let mut order: Vec<BestMatch> = best.iter().flatten().copied().collect();
    order.sort_by(|a, b| if a.beats(b) { Ordering::Less } else { Ordering::Greater });
    let top_match = *order.first().ok_or(PlaceError::EmptyLibrary)?;
    matches.sort_by_key(|&(i, _)| i);
    let registration = matches
        .iter()
        .find(|(i, _)| *i == top_match.index)
        .map(|&(_, r)| r)
        .ok_or(PlaceError::EmptyLibrary)?;
    Ok(PrunedRecognition {
        place: places[top_match.matched.place].clone(),
        entry: candidates[top_match.index].id,
        registration,
        position_m: registration.query_origin_in_stored_m,
        ranked: order
            .iter()
            .take(top)
            .map(|b| PlaceMatch {
                place: places[b.matched.place].clone(),
                best_score: b.matched.score,
                best_entry: candidates[b.index].id,
                overlap: b.matched.overlap,
            })
            .collect(),
        visited: matches.len(),
        stored: candidates.len(),
        matches: matches.into_iter().map(|(i, r)| (candidates[i].id, r)).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use evgrid::GridGeometry;

    fn grid(rows: usize, cols: usize, p: impl Fn(usize, usize) -> f64) -> EvidenceGrid {
        let g = GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
        let v: Vec<f64> = (0..rows * cols).map(|k| p(k / cols, k % cols)).collect();
        EvidenceGrid::from_probabilities(g, &v).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_summary_by_hand_and_through_bytes() {
        // 9 x 10 cells: blocks of 8 give 2 x 2 blocks; one occupied, one free and one barely known cell.
        let g = grid(9, 10, |r, c| match (r, c) {
            (0, 0) => 0.9,
            (8, 9) => 0.1,
            (3, 9) => 0.55,
            _ => 0.5,
        });
        let s = GridSummary::of(&g);
        assert_eq!((s.brows, s.bcols), (2, 2));
        assert_eq!(s.lps_occupied, vec![1, 0, 0, 0]);
        assert_eq!(s.lps_free, vec![0, 0, 0, 1]);
        assert_eq!(s.known, vec![1, 1, 0, 1]);
        assert!((f64::from(s.x_pos[0]) - 0.8).abs() < 1e-6 && f64::from(s.x_pos[0]) >= 0.8 - 1e-16);
        assert!(f64::from(s.x_pos[1]) >= 0.1);
        assert_eq!(GridSummary::from_bytes(&s.to_bytes()).ok(), Some(s.clone()));
        let mut b = s.to_bytes();
        b[12] = 200;
        assert!(GridSummary::from_bytes(&b).is_err());
        assert!(GridSummary::from_bytes(&b[..b.len() - 1]).is_err());
    }

    #[test]
    fn a_bound_by_hand() {
        // A query of one 8 x 8 block with 10 occupied cells; a stored grid of one block with 4: LPS
        // agrees on at most 4 cells at any shift.
        let q = grid(8, 8, |r, c| if r * 8 + c < 10 { 0.9 } else { 0.5 });
        let s = grid(8, 8, |r, c| if r * 8 + c < 4 { 0.9 } else { 0.5 });
        let ql = QueryLevel::new(GridSummary::of(&q).level(&Metric::LPS, 8));
        let sl = GridSummary::of(&s).level(&Metric::LPS, 8);
        assert_eq!(pair_bound(&ql, &sl, &neighbourhoods(&sl), None), 4.0);
    }
}
