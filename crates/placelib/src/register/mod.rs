//! Registration: the best translation of a query grid against a stored grid (the paper's exhaustive
//! search over row and column shifts).
//!
//! Convention: an offset `(dx, dy)` in cells aligns query cell `(r, c)` with stored cell
//! `(r + dy, c + dx)`. Every shift with a non-empty overlap is searched (or those with `|dx|, |dy| <=
//! window`); the score sums `F` over the overlapping cells only. Ties go to the higher score, then the
//! larger overlap, then the smaller `|dx| + |dy|`, then the smallest `(dy, dx)`.
//!
//! Two engines return the same answer:
//! - [`Engine::Naive`]: loops over shifts and cells, visibly the paper's formula; the reference for tests.
//! - [`Engine::Fast`]: exact branch and bound over FFT bounds. For LPS, the score at every shift is a 2-D
//!   cross-correlation of the two ternary images (linear, zero-padded), computed at once by a real FFT in
//!   f32 (the stored grid's spectrum is cached at insert time); every shift whose FFT value comes within
//!   the FFT's error bound of the best is rescored exactly in integers. For MB, with `x = 2S - 1` and
//!   `y = 2L - 1`, `F = log2(1 + x y)`; polynomial upper bounds of `ln(1 + u)` turn into correlations of
//!   powers of `x` with powers of `y`, summed in the frequency domain and inverted once, that bound the
//!   MB score at every shift from above, and MB is evaluated exactly, with the reference's own summation,
//!   only where the bound (plus its error) reaches the best exact score found so far.
//!
//! The inverse FFT is itself pruned: after its column pass each row of the correlation has a known
//! spectrum, whose mean and energy (Parseval) bound the row's largest value, so only the rows whose bound
//! reaches the best exact score found are inverted and scanned (the most promising tile of rows first, to
//! find that score). A sharp peak (a distinctive match) leaves one tile of rows; a flat correlation
//! surface still prunes the rows of small overlap, about half of them on simulated office grids.
//!
//! MB in stages, each only when the one before leaves work:
//! - the linear bound `ln(1 + u) <= u`: one correlation, of `x` with `y`, enough when one shift stands
//!   out; pairs of near-certain ("hard", `|x| >= 0.999`) cells of opposite signs are counted per shift by
//!   one more correlation of indicator images (only when both grids hold such cells), each lowering the
//!   bound by at least 5.2;
//! - when eight or more shifts are left, one more correlation (of `x^2` to `x^5`) tightens them to the
//!   quintic `u - u^2/2 + u^3/3 - u^4/4 + u^5/5`, also a bound for every `u > -1` and much closer
//!   (0.06 at `u = -0.72`, where clamped free meets clamped occupied), with the hard credit adjusted;
//! - each shift still left is bounded cell by cell without `log2` (exponent plus a tangent of the
//!   mantissa, within 7e-4 a cell, and exactly minus infinity where a certain cell meets its opposite),
//!   and only those that survive pay a `log2` per overlapping known cell.
//!
//! Trade-off: the spectra cost memory, about `8 h w / 2` bytes per grid and shape for LPS; as much for
//! MB, two more with hard cells, and four more once a pair has needed the quintic. `ln(1 + u)` falls to
//! minus infinity as `u -> -1` and no polynomial does, so grids that disagree with certainty still leave
//! more shifts to the cell-by-cell stage than grids that agree.
//!
//! Stages, one private module each, in the manner of Cartographer's fast correlative scan matcher:
//! `domain` (shifts, overlaps, the tie-break, crops), `naive` (the reference), `bounds` (FFT bound
//! surfaces, rows inverted lazily), `search` (branch and bound), `lps` and `mb` (the fast engines),
//! `scratch` (per-thread buffers).

mod bounds;
mod domain;
mod lps;
mod mb;
mod naive;
mod scratch;
mod search;
#[cfg(test)]
mod tests;

pub use naive::register_naive;

use crate::error::Result;
use crate::metric::Metric;
use crate::prepared::PreparedGrid;
pub use domain::MAX_FFT_CELLS;
use domain::{check_cells, check_fft_size, Domain};
use evgrid::{EvidenceGrid, GridGeometry};
use serde::{Deserialize, Serialize};

/// The best alignment found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Registration {
    /// Match score `M` at the best shift.
    pub score: f64,
    /// Column shift, cells: query cell (r, c) lies on stored cell (r + dy, c + dx).
    #[serde(rename = "dx")]
    pub dx_cells: i64,
    /// Row shift, cells.
    #[serde(rename = "dy")]
    pub dy_cells: i64,
    /// Number of overlapping cells at that shift.
    pub overlap: u64,
    /// Rotation applied to the query, radians (0 without a rotation search).
    pub rotation_rad: f64,
    /// The translation (metres) that maps points of the (rotated) query's frame into the stored grid's
    /// frame: where the query's origin, the robot at the start of its case, lies in the stored grid.
    #[serde(rename = "offset_m")]
    pub query_origin_in_stored_m: [f64; 2],
}

/// The shifts searched between grids of these sizes (for library-level bounds).
pub(crate) fn domain_for(q: (usize, usize), s: (usize, usize), window: Option<u32>) -> Domain {
    Domain::new(q, s, window)
}

/// [`Registration::query_origin_in_stored_m`] of a shift between two grids.
pub fn offset_m(query: &EvidenceGrid, stored: &EvidenceGrid, dx: i64, dy: i64) -> [f64; 2] {
    offset_between(query.geometry(), stored.geometry(), dx, dy)
}

/// [`offset_m`] from the grids' geometries.
fn offset_between(query: &GridGeometry, stored: &GridGeometry, dx: i64, dy: i64) -> [f64; 2] {
    let cs = stored.cell_size_m;
    let (q, s) = (query.origin_m, stored.origin_m);
    [s[0] - q[0] + dx as f64 * cs, s[1] - q[1] + dy as f64 * cs]
}

/// Which registration engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Engine {
    /// The reference loops.
    Naive,
    /// FFT bounds and exact rescoring.
    #[default]
    Fast,
}

/// What to search.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SearchOptions {
    /// Only shifts with `|dx| <= window` and `|dy| <= window` (cells); `None` searches every shift.
    pub window: Option<u32>,
    /// A small rotation search; `None` uses the compass as it is.
    pub rotation: Option<RotationSearch>,
}

/// Rotations tried: `-max_deg, -max_deg + step_deg, ..., max_deg` (always including 0; +180 degrees
/// is the same turn as -180 and tried once).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotationSearch {
    /// Largest rotation, degrees.
    pub max_deg: f64,
    /// Step, degrees.
    pub step_deg: f64,
}

impl RotationSearch {
    /// The angles tried, radians: 0 first, then by growing magnitude, negative before positive.
    pub fn angles_rad(&self) -> Vec<f64> {
        let n = (self.max_deg / self.step_deg).floor() as i64;
        let mut v = vec![0.0];
        for k in 1..=n {
            let deg = k as f64 * self.step_deg;
            v.push(-deg.to_radians());
            // Turning by +180 degrees is turning by -180.
            if deg < 180.0 - 1e-9 {
                v.push(deg.to_radians());
            }
        }
        v
    }
    fn validate(&self) -> Result<()> {
        if !(self.max_deg.is_finite() && (0.0..=180.0).contains(&self.max_deg)) {
            return Err(crate::error::invalid("rotation range", self.max_deg, "must be 0 to 180 degrees"));
        }
        if !(self.step_deg.is_finite() && self.step_deg >= 0.1 && self.step_deg <= 90.0) {
            return Err(crate::error::invalid("rotation step", self.step_deg, "must be 0.1 to 90 degrees"));
        }
        Ok(())
    }
}

/// Knobs of the fast engine: they change what a registration costs, never its answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tuning {
    /// Shifts left after MB's linear bound from which the quintic bound is worth its extra correlation
    /// (default 8; 0 takes it always).
    pub quintic_min_candidates: usize,
}

impl Default for Tuning {
    fn default() -> Self {
        Self { quintic_min_candidates: 8 }
    }
}

/// What a fast registration did (for tests and profiling).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SearchStats {
    /// Rows of the bound correlations that were inverted.
    pub rows_inverted: usize,
}

/// A query prepared once for many stored grids: its spectra per FFT shape are cached here.
#[derive(Debug)]
pub struct Query {
    cells: std::sync::Arc<EvidenceGrid>,
    grid: PreparedGrid,
    /// Rotated copies for a rotation search, prepared once per angle and shared by every stored grid.
    rotated: std::sync::Mutex<Vec<(u64, std::sync::Arc<PreparedGrid>)>>,
}

impl Query {
    /// Prepares a query grid.
    pub fn new(grid: EvidenceGrid) -> Self {
        let cells = std::sync::Arc::new(grid);
        Self { grid: PreparedGrid::shared(cells.clone()), cells, rotated: std::sync::Mutex::new(Vec::new()) }
    }
    /// The query rotated by `angle_rad`, resampled (and its spectra computed) only the first time.
    fn rotated(&self, angle_rad: f64) -> Result<std::sync::Arc<PreparedGrid>> {
        let key = angle_rad.to_bits();
        let mut v = self.rotated.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, g)) = v.iter().find(|(k, _)| *k == key) {
            return Ok(g.clone());
        }
        let g = std::sync::Arc::new(PreparedGrid::new(crate::rotate::rotate(self.grid(), angle_rad)?));
        v.push((key, g.clone()));
        Ok(g)
    }
    /// The grid.
    pub fn grid(&self) -> &EvidenceGrid {
        &self.cells
    }
    pub(crate) fn prepared(&self) -> &PreparedGrid {
        &self.grid
    }
}

/// Registers a prepared query against a prepared stored grid with the fast engine (no rotation), with
/// FFTs of `shape` where it is large enough.
pub(crate) fn register_prepared(
    q: &PreparedGrid,
    s: &PreparedGrid,
    metric: &Metric,
    window: Option<u32>,
    shape: Option<(usize, usize)>,
    tuning: &Tuning,
    stats: &mut SearchStats,
) -> Result<Registration> {
    let found =
        search_fast(q, s, metric, window, shape, tuning, stats, None)?.ok_or_else(|| no_shift(window))?;
    Ok(found.best.registration(q.geometry(), s.geometry()))
}

fn no_shift(window: Option<u32>) -> crate::error::PlaceError {
    crate::error::invalid("window", format!("{window:?}"), "leaves no shift")
}

/// The fast engine's search of one pair (no rotation): the best shift, its mirrored twin
/// ([`search::Found`]), or, with `above` (at least 0), `None` when no shift scores more than it.
#[allow(clippy::too_many_arguments)]
fn search_fast(
    q: &PreparedGrid,
    s: &PreparedGrid,
    metric: &Metric,
    window: Option<u32>,
    shape: Option<(usize, usize)>,
    tuning: &Tuning,
    stats: &mut SearchStats,
    above: Option<f64>,
) -> Result<Option<search::Found>> {
    check_cells(q.geometry(), s.geometry())?;
    let d = Domain::new(q.size(), s.size(), window);
    Ok(match *metric {
        Metric::Lps { lo, hi } => {
            let (ql, sl) = (q.lps(lo, hi)?, s.lps(lo, hi)?);
            check_fft_size(ql.rect, sl.rect)?;
            lps::lps_fast(&ql, &sl, &d, shape, stats, above)
        }
        Metric::Mb => {
            let (qm, sm) = (q.mb()?, s.mb()?);
            check_fft_size(qm.rect, sm.rect)?;
            mb::mb_fast(&qm, &sm, &d, shape, tuning, stats, above)
        }
    })
}

/// Both registrations of a pair with the fast engine (no rotation) from one search: `a` as the query
/// against `b` stored, and `b` as the query against `a` stored. Both metrics are symmetric and the
/// swapped pair's shifts are the negated ones, so one search decides both; when it cannot (the best
/// scores at most 0 among shifts outside the crops) the swapped pair is searched as well. The answers
/// are exactly those of two [`register_pair`] calls.
pub(crate) fn register_both(
    a: &PreparedGrid,
    b: &PreparedGrid,
    metric: &Metric,
    window: Option<u32>,
    shape: Option<(usize, usize)>,
) -> Result<(Registration, Registration)> {
    let tuning = Tuning::default();
    let mut stats = SearchStats::default();
    let found = search_fast(a, b, metric, window, shape, &tuning, &mut stats, None)?
        .ok_or_else(|| no_shift(window))?;
    let swapped = match found.mirrored {
        Some(m) => domain::Candidate { dx: -m.dx, dy: -m.dy, ..m }.registration(b.geometry(), a.geometry()),
        None => register_prepared(b, a, metric, window, shape, &tuning, &mut stats)?,
    };
    Ok((found.best.registration(a.geometry(), b.geometry()), swapped))
}

/// Registers `query` against `stored` with `engine`, searching rotations if asked (the query is rotated
/// about its origin and resampled; ties in score prefer the smaller rotation).
pub fn register(
    query: &EvidenceGrid,
    stored: &EvidenceGrid,
    metric: &Metric,
    engine: Engine,
    opts: &SearchOptions,
) -> Result<Registration> {
    metric.validate()?;
    let q = Query::new(query.clone());
    let s = PreparedGrid::new(stored.clone());
    register_query(&q, &s, metric, engine, opts, None)
}

/// Registers a prepared query against a prepared stored grid: what a library does per entry, with both
/// grids' crops and spectra computed once and reused.
pub fn register_pair(
    query: &Query,
    stored: &PreparedGrid,
    metric: &Metric,
    engine: Engine,
    opts: &SearchOptions,
) -> Result<Registration> {
    register_pair_shaped(query, stored, metric, engine, opts, None)
}

/// Registers `query` against `stored` with the fast engine (no rotation) under `tuning`, and says what
/// the search did.
pub fn register_tuned(
    query: &EvidenceGrid,
    stored: &EvidenceGrid,
    metric: &Metric,
    window: Option<u32>,
    tuning: &Tuning,
) -> Result<(Registration, SearchStats)> {
    metric.validate()?;
    let (q, s) = (PreparedGrid::new(query.clone()), PreparedGrid::new(stored.clone()));
    let mut stats = SearchStats::default();
    let r = register_prepared(&q, &s, metric, window, None, tuning, &mut stats)?;
    Ok((r, stats))
}

/// An FFT shape that fits every pair of grids of at most `rows x cols` cells, for many pairs to share
/// (each grid's spectrum is then computed once), or `None` when it would exceed `max_cells`.
pub fn shared_shape(rows: usize, cols: usize, max_cells: usize) -> Option<(usize, usize)> {
    if rows == 0 || cols == 0 {
        return None;
    }
    let (h, w) = (crate::fft2::fast_len(rows * 2 - 1), crate::fft2::fast_len(cols * 2 - 1));
    (h.saturating_mul(w) <= max_cells.min(MAX_FFT_CELLS)).then_some((h, w))
}

/// [`register_pair`] in a shared FFT shape ([`shared_shape`]; used where it is large enough for the
/// pair, else the pair's own): the answer does not depend on it.
pub fn register_pair_shaped(
    query: &Query,
    stored: &PreparedGrid,
    metric: &Metric,
    engine: Engine,
    opts: &SearchOptions,
    shape: Option<(usize, usize)>,
) -> Result<Registration> {
    metric.validate()?;
    register_query(query, stored, metric, engine, opts, shape)
}

/// [`register_pair`] with a library's common FFT shape, where it is large enough.
pub(crate) fn register_query(
    q: &Query,
    s: &PreparedGrid,
    metric: &Metric,
    engine: Engine,
    opts: &SearchOptions,
    shape: Option<(usize, usize)>,
) -> Result<Registration> {
    let one = |qg: &PreparedGrid| match engine {
        Engine::Naive => register_naive(qg.cells_for_naive()?, s.cells_for_naive()?, metric, opts),
        Engine::Fast => register_prepared(
            qg,
            s,
            metric,
            opts.window,
            shape,
            &Tuning::default(),
            &mut SearchStats::default(),
        ),
    };
    let Some(rot) = opts.rotation else {
        return one(q.prepared());
    };
    rot.validate()?;
    let mut best: Option<Registration> = None;
    for a in rot.angles_rad() {
        let qg = if a == 0.0 { None } else { Some(q.rotated(a)?) };
        let qg = qg.as_deref().unwrap_or(q.prepared());
        let r = match (engine, best) {
            // Only a strictly higher score replaces the best angle's: the fast engine skips every shift
            // whose bound cannot reach it (the shifts outside the crops score 0, so from a score of 0 up).
            (Engine::Fast, Some(b)) if b.score >= 0.0 => {
                let mut stats = SearchStats::default();
                let found = search_fast(
                    qg,
                    s,
                    metric,
                    opts.window,
                    shape,
                    &Tuning::default(),
                    &mut stats,
                    Some(b.score),
                )?;
                match found {
                    Some(f) => f.best.registration(qg.geometry(), s.geometry()),
                    None => continue,
                }
            }
            _ => one(qg)?,
        };
        let r = Registration { rotation_rad: a, ..r };
        if best.is_none_or(|b| r.score > b.score) {
            best = Some(r);
        }
    }
    best.ok_or_else(|| crate::error::invalid("rotation", "none", "no angle"))
}
