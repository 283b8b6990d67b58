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

use crate::error::{PlaceError, Result};
use crate::fft2::{fast_len, Fft2};
use crate::metric::{CellMetric, Metric};
use crate::prepared::{PreparedGrid, Rect};
use evgrid::EvidenceGrid;
use rustfft::num_complex::Complex;
use serde::{Deserialize, Serialize};

/// The best alignment found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Registration {
    /// Match score `M` at the best shift.
    pub score: f64,
    /// Column shift, cells.
    pub dx: i64,
    /// Row shift, cells.
    pub dy: i64,
    /// Number of overlapping cells at that shift.
    pub overlap: u64,
    /// Rotation applied to the query, radians (0 without a rotation search).
    pub rotation_rad: f64,
    /// The translation (metres) that maps points of the (rotated) query's frame into the stored grid's
    /// frame: where the query's origin, the robot at the start of its case, lies in the stored grid.
    pub offset_m: [f64; 2],
}

/// `offset_m` of a shift between two grids.
pub fn offset_m(query: &EvidenceGrid, stored: &EvidenceGrid, dx: i64, dy: i64) -> [f64; 2] {
    let cs = stored.cell_size_m();
    let (q, s) = (query.origin_m(), stored.origin_m());
    [s[0] - q[0] + dx as f64 * cs, s[1] - q[1] + dy as f64 * cs]
}

impl Cand {
    fn registration(&self, query: &EvidenceGrid, stored: &EvidenceGrid) -> Registration {
        Registration {
            score: self.score,
            dx: self.dx,
            dy: self.dy,
            overlap: self.overlap,
            rotation_rad: 0.0,
            offset_m: offset_m(query, stored, self.dx, self.dy),
        }
    }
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

/// Rotations tried: `-max_deg, -max_deg + step_deg, ..., max_deg` (always including 0).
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
            v.push(-(k as f64 * self.step_deg).to_radians());
            v.push((k as f64 * self.step_deg).to_radians());
        }
        v
    }
    fn validate(&self) -> Result<()> {
        if !(self.max_deg.is_finite() && (0.0..=45.0).contains(&self.max_deg)) {
            return Err(crate::error::invalid("rotation range", self.max_deg, "must be 0 to 45 degrees"));
        }
        if !(self.step_deg.is_finite() && self.step_deg >= 0.1 && self.step_deg <= 45.0) {
            return Err(crate::error::invalid("rotation step", self.step_deg, "must be 0.1 to 45 degrees"));
        }
        Ok(())
    }
}

/// A scored shift, compared by the tie-breaking rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Cand {
    pub score: f64,
    pub overlap: u64,
    pub dx: i64,
    pub dy: i64,
}

impl Cand {
    /// Whether `self` beats `o`: higher score, larger overlap, smaller |dx|+|dy|, smallest (dy, dx).
    pub fn beats(&self, o: &Cand) -> bool {
        if self.score != o.score {
            return self.score > o.score;
        }
        if self.overlap != o.overlap {
            return self.overlap > o.overlap;
        }
        let (l1s, l1o) = (self.dx.abs() + self.dy.abs(), o.dx.abs() + o.dy.abs());
        if l1s != l1o {
            return l1s < l1o;
        }
        (self.dy, self.dx) < (o.dy, o.dx)
    }
}

/// The shifts searched between a query of `rq x cq` and a stored grid of `rs x cs` cells.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Domain {
    pub rq: i64,
    pub cq: i64,
    pub rs: i64,
    pub cs: i64,
    pub window: Option<i64>,
}

impl Domain {
    pub fn new(q: (usize, usize), s: (usize, usize), window: Option<u32>) -> Self {
        Self { rq: q.0 as i64, cq: q.1 as i64, rs: s.0 as i64, cs: s.1 as i64, window: window.map(i64::from) }
    }
    /// Inclusive range of `dy`.
    pub fn dy_range(&self) -> (i64, i64) {
        let w = self.window.unwrap_or(i64::MAX);
        ((-(self.rq - 1)).max(-w), (self.rs - 1).min(w))
    }
    /// Inclusive range of `dx`.
    pub fn dx_range(&self) -> (i64, i64) {
        let w = self.window.unwrap_or(i64::MAX);
        ((-(self.cq - 1)).max(-w), (self.cs - 1).min(w))
    }
    /// Overlapping cells at a shift.
    pub fn overlap(&self, dx: i64, dy: i64) -> u64 {
        let rows = self.rq.min(self.rs - dy) - 0i64.max(-dy);
        let cols = self.cq.min(self.cs - dx) - 0i64.max(-dx);
        (rows.max(0) * cols.max(0)) as u64
    }
    pub fn count(&self) -> u64 {
        let (a, b) = self.dy_range();
        let (c, d) = self.dx_range();
        ((b - a + 1).max(0) * (d - c + 1).max(0)) as u64
    }
}

fn check_cells(q: &EvidenceGrid, s: &EvidenceGrid) -> Result<()> {
    let (a, b) = (q.cell_size_m(), s.cell_size_m());
    if (a - b).abs() > 1e-9 * a.max(b) {
        return Err(PlaceError::CellSizeMismatch { query_m: a, stored_m: b });
    }
    Ok(())
}

/// The overlapping rows of a query (`rq x cq`, row-major) and a stored grid (`rs x cs`) at shift
/// `(dx, dy)`, in row order: query row `r`, columns `c0..c1`, with stored row `r + dy`, columns
/// `c0 + dx..c1 + dx`.
fn overlap_rows<'a, T>(
    q: &'a [T],
    (rq, cq): (i64, i64),
    s: &'a [T],
    (rs, cs): (i64, i64),
    dx: i64,
    dy: i64,
) -> impl Iterator<Item = (&'a [T], &'a [T])> {
    let (c0, c1) = (0i64.max(-dx), cq.min(cs - dx));
    let rows = if c1 > c0 { 0i64.max(-dy)..rq.min(rs - dy) } else { 0..0 };
    rows.map(move |r| {
        let a = &q[(r * cq + c0) as usize..(r * cq + c1) as usize];
        let b = &s[((r + dy) * cs + c0 + dx) as usize..((r + dy) * cs + c1 + dx) as usize];
        (a, b)
    })
}

/// `M` at one shift: `F` summed over the overlap in row-major order (the reference's summation).
pub(crate) fn score_at<M: CellMetric + ?Sized>(
    metric: &M,
    q: &[f64],
    (rq, cq): (i64, i64),
    s: &[f64],
    (rs, cs): (i64, i64),
    dx: i64,
    dy: i64,
) -> f64 {
    let mut sum = 0.0;
    for (a, b) in overlap_rows(q, (rq, cq), s, (rs, cs), dx, dy) {
        for (&x, &y) in a.iter().zip(b) {
            sum += metric.cell(x, y);
        }
    }
    sum
}

/// Tangents of `log2` on `[1, 2)` at the midpoints of 16 equal buckets: since `log2` is concave,
/// `log2(m) <= a + b m` for every `m`, and within `ln(2) / 2 * (1/32)^2 < 7e-4` of it inside the bucket.
static TANGENTS: std::sync::LazyLock<[(f64, f64); 16]> = std::sync::LazyLock::new(|| {
    std::array::from_fn(|k| {
        let m = 1.0 + (k as f64 + 0.5) / 16.0;
        let b = 1.0 / (m * std::f64::consts::LN_2);
        (m.log2() - b * m, b)
    })
});

/// An upper bound of the MB cell metric `F(s, l)`, without `log2`: 0 where a cell is unknown, minus
/// infinity (which is then `F` itself) where `v = S L + (1 - S)(1 - L)` is 0, that is where a certain cell
/// meets its certain opposite, else the exponent of `v` plus the tangent of its mantissa's bucket,
/// within `7e-4` of `F` when `v` is a normal number.
#[inline]
fn mb_cell_upper(tangents: &[(f64, f64); 16], s: f64, l: f64) -> f64 {
    if s == 0.5 || l == 0.5 {
        return 0.0;
    }
    // The same expression as the metric's, so the same `v`.
    let v = s * l + (1.0 - s) * (1.0 - l);
    if v == 0.0 {
        return f64::NEG_INFINITY;
    }
    log2_upper(tangents, v) + 1.0
}

/// `log2(v) <= e + a + b m` for `v = m 2^e`, `m` in `[1, 2)`, with the tangent of `m`'s bucket.
#[inline]
fn log2_upper(tangents: &[(f64, f64); 16], v: f64) -> f64 {
    let bits = v.to_bits();
    let e = ((bits >> 52) & 0x7ff) as f64 - 1023.0;
    let (a, b) = tangents[((bits >> 48) & 15) as usize];
    let m = f64::from_bits((bits & ((1u64 << 52) - 1)) | 0x3ff0_0000_0000_0000);
    e + a + b * m
}

/// An upper bound of the MB score at one shift: [`mb_cell_upper`] summed over the overlap, plus a margin for
/// the rounding of this sum, of the tangents and of the reference's own sum; minus infinity, which is
/// then the exact score, when a certain cell meets its certain opposite (`v = 0` exactly).
pub(crate) fn mb_upper_at(
    q: &[f64],
    (rq, cq): (i64, i64),
    s: &[f64],
    (rs, cs): (i64, i64),
    dx: i64,
    dy: i64,
) -> f64 {
    let (mut sum, mut abs, mut n) = (0.0f64, 0.0f64, 0.0f64);
    let tangents = &*TANGENTS;
    for (a, b) in overlap_rows(q, (rq, cq), s, (rs, cs), dx, dy) {
        for (&x, &y) in a.iter().zip(b) {
            let u = mb_cell_upper(tangents, x, y);
            if u == f64::NEG_INFINITY {
                // F = log2(0) + 1 for that cell, and no cell scores +inf: the exact score.
                return u;
            }
            sum += u;
            abs += u.abs();
        }
        n += a.len() as f64;
    }
    // Recursive summation errs by at most (n - 1) eps times the sum of magnitudes, for this sum and for the
    // reference's (whose terms are within 52 of these, subnormal `v` included); 1e-12 a term covers the
    // tangents' and log2's own rounding.
    sum + n * (2.3e-16 * (2.0 * abs + 53.0 * n) + 1e-12) + 1e-9
}

/// The reference engine: every shift, every cell, `F` from the metric.
pub fn register_naive(
    query: &EvidenceGrid,
    stored: &EvidenceGrid,
    metric: &dyn CellMetric,
    opts: &SearchOptions,
) -> Result<Registration> {
    check_cells(query, stored)?;
    let d = Domain::new((query.rows(), query.cols()), (stored.rows(), stored.cols()), opts.window);
    let (q, s) = (query.probabilities(), stored.probabilities());
    let mut best: Option<Cand> = None;
    let (y0, y1) = d.dy_range();
    let (x0, x1) = d.dx_range();
    for dy in y0..=y1 {
        for dx in x0..=x1 {
            let score = score_at(metric, &q, (d.rq, d.cq), &s, (d.rs, d.cs), dx, dy);
            let c = Cand { score, overlap: d.overlap(dx, dy), dx, dy };
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        }
    }
    let b =
        best.ok_or_else(|| crate::error::invalid("window", format!("{:?}", opts.window), "leaves no shift"))?;
    Ok(b.registration(query, stored))
}

/// A query prepared once for many stored grids: its spectra per FFT shape are cached here.
#[derive(Debug)]
pub struct Query {
    grid: PreparedGrid,
    /// Rotated copies for a rotation search, prepared once per angle and shared by every stored grid.
    rotated: std::sync::Mutex<Vec<(u64, std::sync::Arc<PreparedGrid>)>>,
}

impl Query {
    /// Prepares a query grid.
    pub fn new(grid: EvidenceGrid) -> Self {
        Self { grid: PreparedGrid::new(grid), rotated: std::sync::Mutex::new(Vec::new()) }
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
        self.grid.grid()
    }
    pub(crate) fn prepared(&self) -> &PreparedGrid {
        &self.grid
    }
}

/// The FFT shape for a pair of crops.
pub(crate) fn shape_for(q: Rect, s: Rect) -> (usize, usize) {
    (fast_len(q.rows + s.rows - 1), fast_len(q.cols + s.cols - 1))
}

/// Crop geometry of a pair: crop shift `(ky, kx)` is full shift `(ky - oy, kx - ox)`.
struct CropPair {
    q: Rect,
    s: Rect,
    oy: i64,
    ox: i64,
}

impl CropPair {
    fn new(q: Rect, s: Rect) -> Self {
        Self { q, s, oy: q.r0 as i64 - s.r0 as i64, ox: q.c0 as i64 - s.c0 as i64 }
    }
    /// Inclusive ranges of crop shifts that overlap and lie in the domain's window.
    fn ranges(&self, d: &Domain) -> Option<((i64, i64), (i64, i64))> {
        if self.q.is_empty() || self.s.is_empty() {
            return None;
        }
        let (dy0, dy1) = d.dy_range();
        let (dx0, dx1) = d.dx_range();
        let ky0 = (-(self.q.rows as i64 - 1)).max(dy0 + self.oy);
        let ky1 = (self.s.rows as i64 - 1).min(dy1 + self.oy);
        let kx0 = (-(self.q.cols as i64 - 1)).max(dx0 + self.ox);
        let kx1 = (self.s.cols as i64 - 1).min(dx1 + self.ox);
        (ky0 <= ky1 && kx0 <= kx1).then_some(((ky0, ky1), (kx0, kx1)))
    }
}

/// The best shift outside the crops' overlap (all score exactly 0), by the tie-breaking rule.
fn best_outside(d: &Domain, pair: &CropPair, ranges: Option<((i64, i64), (i64, i64))>) -> Option<Cand> {
    let (y0, y1) = d.dy_range();
    let (x0, x1) = d.dx_range();
    let inside = |dx: i64, dy: i64| {
        ranges.is_some_and(|((ky0, ky1), (kx0, kx1))| {
            let (ky, kx) = (dy + pair.oy, dx + pair.ox);
            ky0 <= ky && ky <= ky1 && kx0 <= kx && kx <= kx1
        })
    };
    let mut best: Option<Cand> = None;
    for dy in y0..=y1 {
        for dx in x0..=x1 {
            if inside(dx, dy) {
                continue;
            }
            let c = Cand { score: 0.0, overlap: d.overlap(dx, dy), dx, dy };
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        }
    }
    best
}

/// The largest value of a slice, in lanes of 8 so that it vectorises (values are never NaN).
fn seg_max(s: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; 8];
    let chunks = s.chunks_exact(8);
    let mut m = chunks.remainder().iter().fold(f32::NEG_INFINITY, |a, &b| if b > a { b } else { a });
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a = if v > *a { v } else { *a };
        }
    }
    for a in acc {
        if a > m {
            m = a;
        }
    }
    m
}

/// Upper bounds of the exact score at every crop shift: `scale * corr[ky mod h][kx mod w] + add`, from
/// an FFT correlation of shape `h x w` (`corr` is `None` when every bound is `add`). The correlation's
/// rows are inverted lazily (see [`crate::fft2`]), only those whose Parseval bound reaches the search's
/// floor: a row that was never inverted holds no shift that can win.
struct Bounds<'a> {
    corr: Option<Lazy<'a>>,
    h: i64,
    w: i64,
    scale: f64,
    add: f64,
}

/// A column-inverted correlation spectrum whose rows are inverted on demand.
struct Lazy<'a> {
    plan: &'a Fft2,
    spec: &'a [Complex<f32>],
    out: &'a mut [f32],
    /// Per correlation row: a bound on every score in it (score units), `-inf` when it is not searched.
    row_bound: Vec<f64>,
    /// Per correlation row: inverted yet.
    ready: Vec<bool>,
}

impl<'a> Lazy<'a> {
    /// Fills the spectrum `spec` column by column with `fill` (see [`Fft2::inverse_columns`]), inverts
    /// its columns and bounds its rows; `rows` are the crop row shifts searched.
    fn new(
        plan: &'a Fft2,
        spec: &'a mut Vec<Complex<f32>>,
        out: &'a mut Vec<f32>,
        fill: impl FnMut(usize, &mut [Complex<f32>]),
        (scale, add): (f64, f64),
        (ky0, ky1): (i64, i64),
    ) -> Self {
        let (h, w) = (plan.h, plan.w);
        let all = plan.inverse_columns(spec, fill);
        let mut row_bound = vec![f64::NEG_INFINITY; h];
        for ky in ky0..=ky1 {
            let iy = ky.rem_euclid(h as i64) as usize;
            row_bound[iy] = all[iy] * scale + add;
        }
        crate::fft2::resize(out, h * w);
        Self { plan, spec, out, row_bound, ready: vec![false; h] }
    }

    /// Inverts the rows marked in `want` that are not inverted yet.
    fn invert(&mut self, mut want: Vec<bool>) {
        for (w, r) in want.iter_mut().zip(&self.ready) {
            *w &= !r;
        }
        if want.iter().any(|&v| v) {
            #[cfg(test)]
            tests::INVERTED.with(|n| n.set(n.get() + want.iter().filter(|&&v| v).count()));
            self.plan.inverse_rows(self.spec, &want, self.out);
            for (r, w) in self.ready.iter_mut().zip(&want) {
                *r |= w;
            }
        }
    }

    /// If no row is inverted yet: the searched rows of the transpose tile holding the row with the highest
    /// bound.
    fn first(&mut self) {
        if self.ready.iter().any(|&v| v) {
            return;
        }
        let h = self.row_bound.len();
        let top = (0..h).max_by(|&a, &b| self.row_bound[a].total_cmp(&self.row_bound[b])).unwrap_or(0);
        let t0 = top / crate::fft2::TILE * crate::fft2::TILE;
        let want = (0..h)
            .map(|r| (t0..t0 + crate::fft2::TILE).contains(&r) && self.row_bound[r] > f64::NEG_INFINITY);
        self.invert(want.collect());
    }

    /// Inverts every row whose bound reaches `floor`.
    fn ensure(&mut self, floor: f64) {
        let want = self.row_bound.iter().map(|&b| b >= floor).collect();
        self.invert(want);
    }
}

impl Bounds<'_> {
    /// No correlation: the crops do not overlap, and every bound is 0.
    fn none() -> Self {
        Bounds { corr: None, h: 1, w: 1, scale: 0.0, add: 0.0 }
    }

    /// The row segments of `corr` holding crop row `ky`, columns `kx0..=kx1`: `(first kx, values)`.
    fn segments(&self, ky: i64, kx0: i64, kx1: i64) -> [(i64, std::ops::Range<usize>); 2] {
        let iy = if ky < 0 { ky + self.h } else { ky };
        let base = (iy * self.w) as usize;
        // Negative column shifts wrap to the end of the row.
        let neg = if kx0 < 0 {
            let hi = kx1.min(-1);
            (kx0, base + (self.w + kx0) as usize..base + (self.w + hi) as usize + 1)
        } else {
            (0, 0..0)
        };
        let pos = if kx1 >= 0 {
            let lo = kx0.max(0);
            (lo, base + lo as usize..base + kx1 as usize + 1)
        } else {
            (0, 0..0)
        };
        [neg, pos]
    }

    /// Whether crop row `ky` has been inverted.
    fn ready(lazy: &Lazy<'_>, ky: i64) -> bool {
        lazy.ready[ky.rem_euclid(lazy.ready.len() as i64) as usize]
    }

    /// The shift with the highest bound among the inverted rows (inverting the most promising tile of
    /// rows first), and that bound.
    fn top(&mut self, ((ky0, ky1), (kx0, kx1)): ((i64, i64), (i64, i64))) -> ((i64, i64), f64) {
        let Some(lazy) = self.corr.as_mut() else {
            return ((ky0, kx0), self.add);
        };
        lazy.first();
        let Some(lazy) = self.corr.as_ref() else {
            return ((ky0, kx0), self.add);
        };
        let (mut best, mut at) = (f32::NEG_INFINITY, (ky0, kx0));
        for ky in (ky0..=ky1).filter(|&ky| Self::ready(lazy, ky)) {
            for (k0, range) in self.segments(ky, kx0, kx1) {
                let seg = &lazy.out[range];
                let m = seg_max(seg);
                if m > best {
                    best = m;
                    let i = seg.iter().position(|&v| v == m).unwrap_or(0);
                    at = (ky, k0 + i as i64);
                }
            }
        }
        (at, f64::from(best) * self.scale + self.add)
    }

    /// Inverts every row that can hold a bound of at least `floor`.
    fn ensure(&mut self, floor: f64) {
        if let Some(lazy) = self.corr.as_mut() {
            lazy.ensure(floor);
        }
    }

    /// Every shift whose bound is at least `floor`, with its bound (after [`Bounds::ensure`] with a floor
    /// no higher).
    fn at_least(&self, r: ((i64, i64), (i64, i64)), floor: f64) -> Vec<(f64, i64, i64)> {
        let ((ky0, ky1), (kx0, kx1)) = r;
        let mut out = Vec::new();
        let Some(lazy) = self.corr.as_ref() else {
            if self.add >= floor {
                for ky in ky0..=ky1 {
                    for kx in kx0..=kx1 {
                        out.push((self.add, ky, kx));
                    }
                }
            }
            return out;
        };
        // v * scale + add >= floor  <=>  v >= (floor - add) / scale; compare in f32 a little low, then exactly.
        let thr = ((floor - self.add) / self.scale) as f32;
        let thr = thr - thr.abs() * 1e-6 - f32::MIN_POSITIVE;
        for ky in (ky0..=ky1).filter(|&ky| Self::ready(lazy, ky)) {
            for (k0, range) in self.segments(ky, kx0, kx1) {
                let seg = &lazy.out[range];
                if seg_max(seg) < thr {
                    continue;
                }
                for (i, &v) in seg.iter().enumerate() {
                    if v >= thr {
                        let u = f64::from(v) * self.scale + self.add;
                        if u >= floor {
                            out.push((u, ky, k0 + i as i64));
                        }
                    }
                }
            }
        }
        out
    }
}

/// Branch and bound over crop shifts: every bound is at least the exact score; `exact(ky, kx, floor)`
/// evaluates one crop shift exactly, or returns `None` when it can show the score is below `floor` (the
/// first shift, evaluated to find a floor, gets `None`). `refine(todo, floor)` may tighten the bounds of
/// the shifts left to evaluate, and drop those that fall below `floor`. Shifts are evaluated by
/// decreasing bound while the bound can still reach the best exact score found (ties included, since
/// the tie-break may prefer them).
fn search(
    d: &Domain,
    pair: &CropPair,
    bounds: &mut Bounds<'_>,
    exact: impl Fn(i64, i64, Option<f64>) -> Option<f64>,
    refine: impl FnOnce(&mut Vec<(f64, i64, i64)>, f64),
) -> Option<Cand> {
    let ranges = pair.ranges(d);
    let inside_count = ranges.map_or(0, |((a, b), (c, e))| ((b - a + 1) * (e - c + 1)) as u64);
    let outside_exists = d.count() > inside_count;
    let Some(r) = ranges else {
        return best_outside(d, pair, None);
    };
    let cand = |ky: i64, kx: i64, score: f64| {
        let (dy, dx) = (ky - pair.oy, kx - pair.ox);
        Cand { score, overlap: d.overlap(dx, dy), dx, dy }
    };
    // Start from the shift with the highest bound.
    let (top_k, _) = bounds.top(r);
    let top_score = exact(top_k.0, top_k.1, None).unwrap_or(f64::NEG_INFINITY);
    let mut best = cand(top_k.0, top_k.1, top_score);
    let zero_floor = if outside_exists { 0.0 } else { f64::NEG_INFINITY };
    let mut floor = best.score.max(zero_floor);
    bounds.ensure(floor);
    let mut todo = bounds.at_least(r, floor);
    todo.retain(|&(_, ky, kx)| (ky, kx) != top_k);
    refine(&mut todo, floor);
    todo.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    for (u, ky, kx) in todo {
        if u < floor {
            break;
        }
        let Some(score) = exact(ky, kx, Some(floor)) else {
            continue;
        };
        let c = cand(ky, kx, score);
        if c.beats(&best) {
            best = c;
            floor = best.score.max(zero_floor);
        }
    }
    if outside_exists && best.score <= 0.0 {
        if let Some(o) = best_outside(d, pair, ranges) {
            if best.score < 0.0 || o.beats(&best) {
                best = o;
            }
        }
    }
    Some(best)
}

thread_local! {
    /// Per-thread spectrum product and correlation buffers, reused across registrations.
    static BUFFERS: std::cell::RefCell<(Vec<Complex<f32>>, Vec<f32>)> = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

fn with_buffers<T>(f: impl FnOnce(&mut Vec<Complex<f32>>, &mut Vec<f32>) -> T) -> T {
    BUFFERS.with(|b| {
        let mut b = b.borrow_mut();
        let (prod, corr) = &mut *b;
        f(prod, corr)
    })
}

/// Unit roundoff of f32.
const EPS32: f64 = 5.960_464_5e-8;

/// A bound on the absolute error of an f32 FFT correlation of images with these Euclidean norms.
fn fft_error(shape: (usize, usize), norm_a: f64, norm_b: f64) -> f64 {
    let log2n = ((shape.0 * shape.1) as f64).log2().max(1.0);
    8.0 * EPS32 * log2n * norm_a * norm_b + 1e-6
}

/// The FFT shape for a pair: `shape` if it is large enough (a library's common shape), else the pair's own.
fn pick_shape(q: Rect, s: Rect, shape: Option<(usize, usize)>) -> (usize, usize) {
    match shape {
        Some((h, w)) if h >= q.rows + s.rows - 1 && w >= q.cols + s.cols - 1 => (h, w),
        _ => shape_for(q, s),
    }
}

fn lps_fast(
    q: &PreparedGrid,
    s: &PreparedGrid,
    lo: f64,
    hi: f64,
    d: &Domain,
    shape: Option<(usize, usize)>,
) -> Option<Cand> {
    let (ql, sl) = (q.lps(lo, hi), s.lps(lo, hi));
    let pair = CropPair::new(ql.rect, sl.rect);
    let exact = |ky: i64, kx: i64, _floor: Option<f64>| -> Option<f64> {
        let (qr, sr) = (ql.rect, sl.rect);
        let (qd, sd) = ((qr.rows as i64, qr.cols as i64), (sr.rows as i64, sr.cols as i64));
        let mut sum = 0i64;
        for (a, b) in overlap_rows(&ql.t, qd, &sl.t, sd, kx, ky) {
            sum += a.iter().zip(b).map(|(&x, &y)| i32::from(x * y)).sum::<i32>() as i64;
        }
        Some(sum as f64)
    };
    if pair.ranges(d).is_none() {
        return search(d, &pair, &mut Bounds::none(), exact, |_, _| {});
    }
    let shape = pick_shape(ql.rect, sl.rect, shape);
    let plan = Fft2::plan(shape.0, shape.1);
    let fq = ql.spectrum(&plan);
    let fs = sl.spectrum(&plan);
    let err = fft_error(shape, ql.norm2.sqrt(), sl.norm2.sqrt());
    let rows = pair.ranges(d).map_or((0, 0), |r| r.0);
    with_buffers(|prod, corr| {
        let (fq, fs, h) = (&fq[0], &fs[0], plan.h);
        let fill = |fx: usize, col: &mut [Complex<f32>]| {
            let (a, b) = (&fq[fx * h..(fx + 1) * h], &fs[fx * h..(fx + 1) * h]);
            for ((p, x), y) in col.iter_mut().zip(a).zip(b) {
                *p = x.conj() * y;
            }
        };
        // The correlation is unscaled: fold the inverse transform's 1 / (h w) into the bound.
        let (scale, add) = (1.0 / (plan.h * plan.w) as f64, 2.0 * err);
        let lazy = Lazy::new(&plan, prod, corr, fill, (scale, add), rows);
        let mut bounds = Bounds { corr: Some(lazy), h: plan.h as i64, w: plan.w as i64, scale, add };
        search(d, &pair, &mut bounds, exact, |_, _| {})
    })
}

fn mb_fast(q: &PreparedGrid, s: &PreparedGrid, d: &Domain, shape: Option<(usize, usize)>) -> Option<Cand> {
    let (qm, sm) = (q.mb(), s.mb());
    let pair = CropPair::new(qm.rect, sm.rect);
    let metric = Metric::Mb;
    let exact = |ky: i64, kx: i64, floor: Option<f64>| -> Option<f64> {
        let (qd, sd) =
            ((qm.rect.rows as i64, qm.rect.cols as i64), (sm.rect.rows as i64, sm.rect.cols as i64));
        // A shift the FFT bound cannot rule out is first bounded cell by cell (a few flops a cell, no
        // log2), which rules out most of them when the grids hold near-certain cells, and finds the
        // shifts whose score is exactly minus infinity.
        if let Some(floor) = floor {
            let upper = mb_upper_at(&qm.p, qd, &sm.p, sd, kx, ky);
            if upper == f64::NEG_INFINITY {
                return Some(upper);
            }
            if upper < floor {
                return None;
            }
        }
        Some(score_at(&metric, &qm.p, qd, &sm.p, sd, kx, ky))
    };
    if pair.ranges(d).is_none() {
        return search(d, &pair, &mut Bounds::none(), exact, |_, _| {});
    }
    let shape = pick_shape(qm.rect, sm.rect, shape);
    let plan = Fft2::plan(shape.0, shape.1);
    let fq = qm.spectrum(&plan);
    let fs = sm.spectrum(&plan);
    let ln2 = std::f64::consts::LN_2;
    // First the linear bound ln(1 + u) <= u: one correlation, of x with y.
    let mut err = fft_error(shape, qm.norms[0], sm.norms[0]);
    // Where a hard cell meets a hard cell of the other sign, u <= -HARD^2 and ln(1 + u) <= ln(1 - HARD^2),
    // below u by at least -kappa = -(ln(1 - HARD^2) - (-1)): the count of such pairs (one more
    // correlation, of indicator images) times kappa tightens the bound.
    let hard = (qm.has_hard() && sm.has_hard()).then(|| {
        let kappa = (1.0 - crate::prepared::HARD * crate::prepared::HARD).ln() + 1.0;
        // Rounded up, so the bound stays a bound.
        let kappa = (kappa + 1e-6) as f32;
        err += f64::from(kappa.abs()) * hard_pairs_error(shape, &qm, &sm);
        (qm.hard_spectra(&plan), sm.hard_spectra(&plan), kappa)
    });
    let err = err / ln2;
    // Rounding in the exact sums themselves: a few ulps per term, far below this.
    let slack = 1e-9 * (qm.p.len().min(sm.p.len()) as f64 + 1.0);
    let rows = pair.ranges(d).map_or((0, 0), |r| r.0);
    with_buffers(|prod, corr| {
        let hh = plan.h;
        let fill = |fx: usize, col: &mut [Complex<f32>]| {
            let c = fx * hh..(fx + 1) * hh;
            let (a, b) = (&fq[0][c.clone()], &fs[0][c.clone()]);
            for ((p, x), y) in col.iter_mut().zip(a).zip(b) {
                *p = x.conj() * y;
            }
            if let Some((hq, hs, kappa)) = &hard {
                add_hard_pairs(col, c, hq, hs, *kappa);
            }
        };
        let (h, w) = (plan.h as i64, plan.w as i64);
        let (scale, add) = (1.0 / (ln2 * (h * w) as f64), 2.0 * err + slack);
        let lazy = Lazy::new(&plan, prod, corr, fill, (scale, add), rows);
        let mut bounds = Bounds { corr: Some(lazy), h, w, scale, add };
        let hard_spectra = hard.as_ref().map(|(hq, hs, _)| (hq.clone(), hs.clone()));
        let refine = |todo: &mut Vec<(f64, i64, i64)>, floor: f64| {
            if todo.len() >= quintic_min_candidates() {
                quintic_refine(&plan, &qm, &sm, hard_spectra, scale, todo, floor);
            }
        };
        search(d, &pair, &mut bounds, exact, refine)
    })
}

/// `Re(conj(a) b)`, written out so that loops over it vectorise.
#[inline]
fn dot(a: Complex<f32>, b: Complex<f32>) -> f32 {
    a.re * b.re + a.im * b.im
}

/// `Im(conj(a) b)`.
#[inline]
fn cross(a: Complex<f32>, b: Complex<f32>) -> f32 {
    a.re * b.im - a.im * b.re
}

/// Shifts left after the linear bound from which the quintic one is worth its extra correlation.
const QUINTIC_MIN_CANDIDATES: usize = 8;

fn quintic_min_candidates() -> usize {
    #[cfg(test)]
    if tests::QUINTIC_ALWAYS.with(|c| c.get()) {
        return 0;
    }
    QUINTIC_MIN_CANDIDATES
}

/// Adds `coef` times the correlation spectrum of hard opposite-sign pairs (hard occupied in the query
/// against hard free in the stored grid, and the reverse) to one column, `c`, of a spectrum.
fn add_hard_pairs(
    col: &mut [Complex<f32>],
    c: std::ops::Range<usize>,
    hq: &[Vec<Complex<f32>>; 2],
    hs: &[Vec<Complex<f32>>; 2],
    coef: f32,
) {
    let (o, f) = (&hq[0][c.clone()], &hq[1][c.clone()]);
    let (so, sf) = (&hs[0][c.clone()], &hs[1][c]);
    for (i, p) in col.iter_mut().enumerate().take(o.len()) {
        p.re += coef * (dot(o[i], sf[i]) + dot(f[i], so[i]));
        p.im += coef * (cross(o[i], sf[i]) + cross(f[i], so[i]));
    }
}

/// The FFT error of the hard opposite-sign pairs' correlation (per unit of its coefficient).
fn hard_pairs_error(
    shape: (usize, usize),
    qm: &crate::prepared::MbData,
    sm: &crate::prepared::MbData,
) -> f64 {
    let (hq, hs) = (qm.hard_norms, sm.hard_norms);
    fft_error(shape, hq[0], hs[1]) + fft_error(shape, hq[1], hs[0])
}

type HardSpectra = (std::sync::Arc<[Vec<Complex<f32>>; 2]>, std::sync::Arc<[Vec<Complex<f32>>; 2]>);

thread_local! {
    /// Per-thread buffers of the quintic correction (the linear bound's are in use meanwhile).
    static QUINTIC: std::cell::RefCell<(Vec<Complex<f32>>, Vec<f32>)> = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// Tightens MB bounds from the linear `ln(1 + u) <= u` to the quintic `ln(1 + u) <= u - u^2/2 + u^3/3 -
/// u^4/4 + u^5/5` (valid for every `u > -1`: past `u^5` the series' terms are all negative when `u < 0`,
/// and alternate and shrink when `0 <= u <= 1`): one more correlation, of `-x^2/2 y^2 + x^3/3 y^3 -
/// x^4/4 y^4 + x^5/5 y^5`, is added to each shift's bound, and the shifts that fall below `floor` are
/// dropped. With hard cells the hard pairs' credit moves from `ln(1 - HARD^2) + 1` to `ln(1 - HARD^2) -
/// quintic(-1)`, 77/60 less.
fn quintic_refine(
    plan: &Fft2,
    qm: &crate::prepared::MbData,
    sm: &crate::prepared::MbData,
    hard: Option<HardSpectra>,
    scale: f64,
    todo: &mut Vec<(f64, i64, i64)>,
    floor: f64,
) {
    let shape = (plan.h, plan.w);
    let (fq, fs) = (qm.high_spectra(plan), sm.high_spectra(plan));
    let exact_coef = [-0.5f64, 1.0 / 3.0, -0.25, 0.2];
    let coef = exact_coef.map(|c| c as f32);
    // 77/60 = -1 - quintic(-1), rounded up.
    let shift = (77.0f64 / 60.0 + 1e-6) as f32;
    // FFT error, and what rounding the coefficients to f32 can take from the bound (|sum x^k y^k| is at
    // most the product of the norms).
    let mut err = 0.0;
    for k in 0..4 {
        let (nq, ns) = (qm.norms[k + 1], sm.norms[k + 1]);
        err += exact_coef[k].abs() * fft_error(shape, nq, ns)
            + (f64::from(coef[k]) - exact_coef[k]).abs() * nq * ns;
    }
    if hard.is_some() {
        err += f64::from(shift) * hard_pairs_error(shape, qm, sm);
    }
    let add = 2.0 * err / std::f64::consts::LN_2;
    let h = plan.h;
    let fill = |fx: usize, col: &mut [Complex<f32>]| {
        let c = fx * h..(fx + 1) * h;
        let a: [&[Complex<f32>]; 4] = std::array::from_fn(|k| &fq[k][c.clone()]);
        let b: [&[Complex<f32>]; 4] = std::array::from_fn(|k| &fs[k][c.clone()]);
        for (i, p) in col.iter_mut().enumerate().take(h) {
            let (mut re, mut im) = (0.0, 0.0);
            for k in 0..4 {
                re += coef[k] * dot(a[k][i], b[k][i]);
                im += coef[k] * cross(a[k][i], b[k][i]);
            }
            *p = Complex::new(re, im);
        }
        if let Some((hq, hs)) = &hard {
            add_hard_pairs(col, c, hq, hs, shift);
        }
    };
    QUINTIC.with(|b| {
        let mut b = b.borrow_mut();
        let (spec, out) = &mut *b;
        plan.inverse_columns(spec, fill);
        let index = |k: i64, n: usize| k.rem_euclid(n as i64) as usize;
        let mut rows = vec![false; h];
        for &(_, ky, _) in todo.iter() {
            rows[index(ky, h)] = true;
        }
        crate::fft2::resize(out, h * plan.w);
        plan.inverse_rows(spec, &rows, out);
        for t in todo.iter_mut() {
            t.0 += f64::from(out[index(t.1, h) * plan.w + index(t.2, plan.w)]) * scale + add;
        }
        todo.retain(|t| t.0 >= floor);
    });
}

/// Registers a prepared query against a prepared stored grid with the fast engine (no rotation), with
/// FFTs of `shape` where it is large enough.
pub(crate) fn register_prepared(
    q: &PreparedGrid,
    s: &PreparedGrid,
    metric: &Metric,
    window: Option<u32>,
    shape: Option<(usize, usize)>,
) -> Result<Registration> {
    check_cells(q.grid(), s.grid())?;
    let d = Domain::new(q.size(), s.size(), window);
    let best = match *metric {
        Metric::Lps { lo, hi } => lps_fast(q, s, lo, hi, &d, shape),
        Metric::Mb => mb_fast(q, s, &d, shape),
    };
    let b = best.ok_or_else(|| crate::error::invalid("window", format!("{window:?}"), "leaves no shift"))?;
    Ok(b.registration(q.grid(), s.grid()))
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
    metric.validate()?;
    register_query(query, stored, metric, engine, opts, None)
}

pub(crate) fn register_query(
    q: &Query,
    s: &PreparedGrid,
    metric: &Metric,
    engine: Engine,
    opts: &SearchOptions,
    shape: Option<(usize, usize)>,
) -> Result<Registration> {
    let one = |qg: &PreparedGrid| match engine {
        Engine::Naive => register_naive(qg.grid(), s.grid(), metric, opts),
        Engine::Fast => register_prepared(qg, s, metric, opts.window, shape),
    };
    let Some(rot) = opts.rotation else {
        return one(q.prepared());
    };
    rot.validate()?;
    let mut best: Option<Registration> = None;
    for a in rot.angles_rad() {
        let r = if a == 0.0 { one(q.prepared())? } else { one(q.rotated(a)?.as_ref())? };
        let r = Registration { rotation_rad: a, ..r };
        if best.is_none_or(|b| r.score > b.score) {
            best = Some(r);
        }
    }
    best.ok_or_else(|| crate::error::invalid("rotation", "none", "no angle"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testgrids::{synthetic_pair, Xorshift};

    thread_local! {
        /// Correlation rows inverted by this thread.
        pub(super) static INVERTED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
        /// Take the quintic MB bound whatever the number of candidates.
        pub(super) static QUINTIC_ALWAYS: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }

    #[test]
    fn the_mb_cell_bound_is_above_and_close() {
        let m = Metric::Mb;
        let mut probs: Vec<f64> = vec![0.0, 1.0, 0.5, 1e-300, 1.0 - 1e-16, 5e-324, 0.25, 0.75, 1.0 / 3.0];
        let mut x = Xorshift::new(0x2545_f491_4f6c_dd1d);
        for _ in 0..2000 {
            let bits = x.next_u64();
            let u = (bits >> 11) as f64 / (1u64 << 53) as f64;
            // Uniform, and crowding 0 and 1 as saturated grids do.
            probs.push(if bits.is_multiple_of(2) { u } else { u.powi(8) });
            probs.push(1.0 - u.powi(12));
        }
        for &a in &probs {
            for &b in probs.iter().step_by(7) {
                let (f, up) = (m.cell(a, b), mb_cell_upper(&TANGENTS, a, b));
                assert!(up >= f, "F({a}, {b}) = {f} > {up}");
                let v = a * b + (1.0 - a) * (1.0 - b);
                if v.is_normal() {
                    assert!(up - f < 7e-4, "F({a}, {b}) = {f}, bound {up}");
                }
            }
        }
    }

    #[test]
    fn hard_mismatches_keep_the_mb_bound_a_bound() {
        // The query matches two places of the stored grid: A exactly but for three hard cells of the
        // opposite sign, B with its hard cells right but eight strong (p = 0.97) cells flipped. A scores
        // a little higher, B's bound is higher (the bound is loose on strong mismatches), so B is
        // evaluated first and A must survive on its bound: one that over-credited the hard mismatches
        // would let B hide A.
        let n = 16;
        let mut x = Xorshift::new(0x9e37_79b9_7f4a_7c15);
        let mut soft = || {
            if x.next_u64().is_multiple_of(2) {
                0.2
            } else {
                0.8
            }
        };
        let mut q: Vec<f64> = (0..n * n).map(|_| soft()).collect();
        let (hard, strong) = ([17, 100, 201], [5, 40, 66, 90, 130, 170, 222, 250]);
        for &i in &hard {
            q[i] = 0.9996;
        }
        for &i in &strong {
            q[i] = 0.97;
        }
        let (cols, gap) = (3 * n, n);
        let mut s = vec![0.5; n * cols];
        for (i, &v) in q.iter().enumerate() {
            let (r, c) = (i / n, i % n);
            s[r * cols + c] = if hard.contains(&i) { 0.0004 } else { v };
            s[r * cols + c + gap + n / 2] = if strong.contains(&i) { 0.03 } else { v };
        }
        let geo = |c| evgrid::GridGeometry { rows: n, cols: c, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
        let q = EvidenceGrid::from_probabilities(geo(n), &q).unwrap_or_else(|e| panic!("{e}"));
        let s = EvidenceGrid::from_probabilities(geo(cols), &s).unwrap_or_else(|e| panic!("{e}"));
        let opts = SearchOptions::default();
        let naive = register_naive(&q, &s, &Metric::Mb, &opts).unwrap_or_else(|e| panic!("{e}"));
        let b = score_at(&Metric::Mb, &q.probabilities(), (16, 16), &s.probabilities(), (16, 48), 24, 0);
        assert_eq!((naive.dx, naive.dy), (0, 0), "A wins");
        assert!(naive.score > b && naive.score - b < 2.0, "A {} just above B {b}", naive.score);
        for quintic in [false, true] {
            QUINTIC_ALWAYS.with(|c| c.set(quintic));
            let fast = register(&q, &s, &Metric::Mb, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
            QUINTIC_ALWAYS.with(|c| c.set(false));
            assert_eq!(
                (fast.score, fast.dx, fast.dy),
                (naive.score, naive.dx, naive.dy),
                "quintic {quintic}"
            );
        }
    }

    #[test]
    fn the_quintic_mb_bound_keeps_the_answer() {
        // Random grids with soft, hard, certain and unknown cells, the quintic bound taken every time.
        let mut x = Xorshift::new(0x2545_f491_4f6c_dd1d);
        let mut next = move || x.next_u64();
        for _ in 0..60 {
            let (rq, cq, rs, cs) = (
                1 + (next() % 14) as usize,
                1 + (next() % 14) as usize,
                1 + (next() % 14) as usize,
                1 + (next() % 14) as usize,
            );
            let mut grid = |rows: usize, cols: usize| {
                let p: Vec<f64> = (0..rows * cols)
                    .map(|_| {
                        let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                        match next() % 7 {
                            0 => 0.5,
                            1 => 2e-4 * u,
                            2 => 1.0 - 2e-4 * u,
                            3 => [0.0, 1.0][(next() % 2) as usize],
                            _ => u,
                        }
                    })
                    .collect();
                let g = evgrid::GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
                EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
            };
            let (q, s) = (grid(rq, cq), grid(rs, cs));
            let opts = SearchOptions::default();
            let naive = register_naive(&q, &s, &Metric::Mb, &opts).unwrap_or_else(|e| panic!("{e}"));
            QUINTIC_ALWAYS.with(|c| c.set(true));
            let fast = register(&q, &s, &Metric::Mb, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
            QUINTIC_ALWAYS.with(|c| c.set(false));
            let same = fast.score == naive.score || (fast.score.is_nan() && naive.score.is_nan());
            assert!(same && (fast.dx, fast.dy) == (naive.dx, naive.dy), "fast {fast:?} naive {naive:?}");
        }
    }

    #[test]
    fn a_sharp_peak_leaves_one_tile_of_rows_to_invert() {
        for ternary in [true, false] {
            let metric = if ternary { Metric::LPS } else { Metric::Mb };
            let (q, s) = synthetic_pair(64, 7, ternary).unwrap_or_else(|e| panic!("{e}"));
            let opts = SearchOptions::default();
            INVERTED.with(|n| n.set(0));
            let fast = register(&q, &s, &metric, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
            let rows = INVERTED.with(|n| n.get());
            let naive = register_naive(&q, &s, &metric, &opts).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((fast.score, fast.dx, fast.dy), (naive.score, naive.dx, naive.dy));
            assert_eq!((fast.dx, fast.dy), (8, 8));
            // Of the 128 rows of the 128 x 128 correlation, the tile holding the peak's row.
            assert_eq!(rows, crate::fft2::TILE, "{metric:?}");
        }
    }
}
