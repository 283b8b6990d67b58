//! The search domain: which shifts a pair has, how many cells overlap at each, the tie-breaking order of
//! scored shifts, and the crop geometry that the fast engines search in.

use crate::error::{PlaceError, Result};
use crate::fft2::fast_len;
use crate::prepared::Rect;
use evgrid::GridGeometry;

use super::Registration;

/// A scored shift, compared by the tie-breaking rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Candidate {
    pub score: f64,
    pub overlap: u64,
    pub dx: i64,
    pub dy: i64,
}

impl Candidate {
    /// Whether `self` beats `o`: higher score, larger overlap, smaller |dx|+|dy|, smallest (dy, dx).
    pub fn beats(&self, o: &Candidate) -> bool {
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

    /// [`Candidate::beats`] with the last tie-break reversed (the largest `(dy, dx)` wins): what
    /// [`Candidate::beats`] decides between the negated shifts, those of the swapped pair.
    pub fn beats_mirrored(&self, o: &Candidate) -> bool {
        let negated = |c: &Candidate| Candidate { dx: -c.dx, dy: -c.dy, ..*c };
        negated(self).beats(&negated(o))
    }
}

impl Candidate {
    pub fn registration(&self, query: &GridGeometry, stored: &GridGeometry) -> Registration {
        Registration {
            score: self.score,
            dx_cells: self.dx,
            dy_cells: self.dy,
            overlap: self.overlap,
            rotation_rad: 0.0,
            query_origin_in_stored_m: super::offset_between(query, stored, self.dx, self.dy),
        }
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

pub(crate) fn check_cells(q: &GridGeometry, s: &GridGeometry) -> Result<()> {
    let (a, b) = (q.cell_size_m, s.cell_size_m);
    if (a - b).abs() > 1e-9 * a.max(b) {
        return Err(PlaceError::CellSizeMismatch { query_m: a, stored_m: b });
    }
    Ok(())
}

/// Two row-major images side by side, the query's and the stored grid's, with their sizes: what every
/// per-shift sum walks over.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CellPair<'a, T> {
    /// Query cells, `q_size.0 x q_size.1`.
    pub q: &'a [T],
    /// Query rows and columns.
    pub q_size: (i64, i64),
    /// Stored cells, `s_size.0 x s_size.1`.
    pub s: &'a [T],
    /// Stored rows and columns.
    pub s_size: (i64, i64),
}

impl<'a, T> CellPair<'a, T> {
    /// The overlapping rows at shift `(dx, dy)`, in row order: query row `r`, columns `c0..c1`, with
    /// stored row `r + dy`, columns `c0 + dx..c1 + dx`.
    pub fn overlap_rows(&self, dx: i64, dy: i64) -> impl Iterator<Item = (&'a [T], &'a [T])> + use<'a, T> {
        let ((rq, cq), (rs, cs)) = (self.q_size, self.s_size);
        let (q, s) = (self.q, self.s);
        let (c0, c1) = (0i64.max(-dx), cq.min(cs - dx));
        let rows = if c1 > c0 { 0i64.max(-dy)..rq.min(rs - dy) } else { 0..0 };
        rows.map(move |r| {
            let a = &q[(r * cq + c0) as usize..(r * cq + c1) as usize];
            let b = &s[((r + dy) * cs + c0 + dx) as usize..((r + dy) * cs + c1 + dx) as usize];
            (a, b)
        })
    }
}

/// Most cells of one FFT (16 Mi: 128 MiB a complex f32 buffer). Two grids of very different shape (a
/// tall one against a wide one) would need a correlation far larger than their overlap can be; such a
/// pair is refused before anything is allocated.
pub const MAX_FFT_CELLS: usize = 1 << 24;

/// Refuses a pair whose crops need an FFT larger than [`MAX_FFT_CELLS`].
pub(crate) fn check_fft_size(q: Rect, s: Rect) -> Result<()> {
    if q.is_empty() || s.is_empty() {
        // Nothing to correlate: no FFT at all.
        return Ok(());
    }
    let (h, w) = shape_for(q, s);
    if h.saturating_mul(w) > MAX_FFT_CELLS {
        return Err(PlaceError::PairTooLarge {
            query: (q.rows, q.cols),
            stored: (s.rows, s.cols),
            cells: h.saturating_mul(w),
            limit: MAX_FFT_CELLS,
        });
    }
    Ok(())
}

/// The FFT shape for a pair of crops.
pub(crate) fn shape_for(q: Rect, s: Rect) -> (usize, usize) {
    (fast_len(q.rows + s.rows - 1), fast_len(q.cols + s.cols - 1))
}

/// The FFT shape for a pair: `shape` if it is large enough (a library's common shape) and within
/// [`MAX_FFT_CELLS`], else the pair's own.
pub(crate) fn pick_shape(q: Rect, s: Rect, shape: Option<(usize, usize)>) -> (usize, usize) {
    match shape {
        Some((h, w))
            if h >= q.rows + s.rows - 1
                && w >= q.cols + s.cols - 1
                && h.saturating_mul(w) <= MAX_FFT_CELLS =>
        {
            (h, w)
        }
        _ => shape_for(q, s),
    }
}

/// Crop geometry of a pair: crop shift `(ky, kx)` is full shift `(ky - oy, kx - ox)`.
pub(crate) struct CropPair {
    pub q: Rect,
    pub s: Rect,
    /// Crop shift minus full shift, rows.
    pub oy: i64,
    /// Crop shift minus full shift, columns.
    pub ox: i64,
}

impl CropPair {
    pub fn new(q: Rect, s: Rect) -> Self {
        Self { q, s, oy: q.r0 as i64 - s.r0 as i64, ox: q.c0 as i64 - s.c0 as i64 }
    }
    /// Inclusive ranges of crop shifts that overlap and lie in the domain's window.
    pub fn ranges(&self, d: &Domain) -> Option<((i64, i64), (i64, i64))> {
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
pub(crate) fn best_outside(
    d: &Domain,
    pair: &CropPair,
    ranges: Option<((i64, i64), (i64, i64))>,
) -> Option<Candidate> {
    let (y0, y1) = d.dy_range();
    let (x0, x1) = d.dx_range();
    let inside = |dx: i64, dy: i64| {
        ranges.is_some_and(|((ky0, ky1), (kx0, kx1))| {
            let (ky, kx) = (dy + pair.oy, dx + pair.ox);
            ky0 <= ky && ky <= ky1 && kx0 <= kx && kx <= kx1
        })
    };
    let mut best: Option<Candidate> = None;
    for dy in y0..=y1 {
        for dx in x0..=x1 {
            if inside(dx, dy) {
                continue;
            }
            let c = Candidate { score: 0.0, overlap: d.overlap(dx, dy), dx, dy };
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        }
    }
    best
}
