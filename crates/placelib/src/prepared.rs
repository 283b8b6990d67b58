//! Grids prepared for fast registration: ternary or probability crops and cached spectra.
//!
//! Only cells that can score are kept: for LPS the bounding box of the cells whose ternary state is not
//! 0, for MB the bounding box of the cells whose probability is not exactly 0.5. Every other cell scores
//! exactly 0 under its metric, so cropping changes no score. Spectra are computed once per FFT shape and
//! cached (the library computes them at insert time).
//!
//! A stored grid can also be prepared from its LPS crop alone ([`LpsCrop`], 2 bits a cell, what a
//! database keeps beside each grid): it then registers under LPS at the crop's thresholds without its
//! cells ever being read, and refuses anything else with [`PlaceError::OnlyLpsCrop`].

use crate::crop::LpsCrop;
use crate::error::{PlaceError, Result};
use crate::fft2::Fft2;
use crate::metric::ternary;
use evgrid::{EvidenceGrid, GridGeometry, LogOdds};
use rustfft::num_complex::Complex;
use std::sync::{Arc, Mutex};

/// A rectangle of cells: rows `r0..r0 + rows`, columns `c0..c0 + cols` (empty when `rows == 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Rect {
    pub r0: usize,
    pub c0: usize,
    pub rows: usize,
    pub cols: usize,
}

impl Rect {
    pub fn is_empty(&self) -> bool {
        self.rows == 0 || self.cols == 0
    }
}

pub(crate) fn bbox<T>(cells: &[T], cols: usize, keep: impl Fn(&T) -> bool) -> Rect {
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for (r, row) in cells.chunks_exact(cols.max(1)).enumerate() {
        // The first and last kept cells of the row, if any.
        let Some(first) = row.iter().position(&keep) else {
            continue;
        };
        let last = row.iter().rposition(&keep).unwrap_or(first);
        r0 = r0.min(r);
        r1 = r;
        c0 = c0.min(first);
        c1 = c1.max(last);
    }
    if r0 == usize::MAX {
        Rect::default()
    } else {
        Rect { r0, c0, rows: r1 - r0 + 1, cols: c1 - c0 + 1 }
    }
}

fn crop<T: Copy>(all: &[T], cols: usize, rect: Rect) -> Vec<T> {
    let mut v = Vec::with_capacity(rect.rows * rect.cols);
    for r in rect.r0..rect.r0 + rect.rows {
        v.extend_from_slice(&all[r * cols + rect.c0..r * cols + rect.c0 + rect.cols]);
    }
    v
}

type SpectrumCache<const N: usize> = Mutex<Vec<((usize, usize), Arc<[Vec<Complex<f32>>; N]>)>>;

fn cached<const N: usize>(
    cache: &SpectrumCache<N>,
    shape: (usize, usize),
    make: impl FnOnce() -> [Vec<Complex<f32>>; N],
) -> Arc<[Vec<Complex<f32>>; N]> {
    if let Some((_, s)) = cache.lock().unwrap_or_else(|e| e.into_inner()).iter().find(|(k, _)| *k == shape) {
        return s.clone();
    }
    let s = Arc::new(make());
    let mut c = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, existing)) = c.iter().find(|(k, _)| *k == shape) {
        return existing.clone();
    }
    // Keep the two most recent shapes: a library uses one, a growing library briefly two.
    if c.len() >= 2 {
        c.remove(0);
    }
    c.push((shape, s.clone()));
    s
}

/// LPS data of one grid for one pair of thresholds.
#[derive(Debug)]
pub(crate) struct LpsData {
    pub lo: f64,
    pub hi: f64,
    pub rect: Rect,
    /// Ternary states inside `rect`, row-major.
    pub t: Vec<i8>,
    /// Sum of squares (number of non-zero cells).
    pub norm2: f64,
    spectra: SpectrumCache<1>,
}

impl LpsData {
    pub fn spectrum(&self, plan: &Fft2) -> Arc<[Vec<Complex<f32>>; 1]> {
        cached(&self.spectra, (plan.h, plan.w), || {
            let f: Vec<f32> = self.t.iter().map(|&v| f32::from(v)).collect();
            [plan.forward(&f, self.rect.rows, self.rect.cols)]
        })
    }
}

/// A cell is *hard* (near-certain) when `|2p - 1| >= HARD`: p below 0.0005 or above 0.9995.
pub(crate) const HARD: f64 = 0.999;

/// MB data of one grid: probabilities inside the known bounding box, and the spectra of the powers of
/// `x = 2p - 1` there.
#[derive(Debug)]
pub(crate) struct MbData {
    pub rect: Rect,
    /// Probabilities inside `rect`, row-major, exactly as the naive reference sees them.
    pub p: Vec<f64>,
    /// Euclidean norms of `x`, `x^2`, `x^3`, `x^4`, `x^5`.
    pub norms: [f64; 5],
    /// Euclidean norms of the indicator images of the hard occupied (`x >= HARD`) and hard free
    /// (`x <= -HARD`) cells: the square roots of their counts.
    pub hard_norms: [f64; 2],
    spectra: SpectrumCache<1>,
    hard_spectra: SpectrumCache<2>,
    high_spectra: SpectrumCache<4>,
}

impl MbData {
    /// The spectrum of `x`, for the first, linear bound.
    pub fn spectrum(&self, plan: &Fft2) -> Arc<[Vec<Complex<f32>>; 1]> {
        cached(&self.spectra, (plan.h, plan.w), || {
            let x: Vec<f32> = self.p.iter().map(|&p| (2.0 * p - 1.0) as f32).collect();
            [plan.forward(&x, self.rect.rows, self.rect.cols)]
        })
    }

    /// Spectra of `x^2` to `x^5`, for the quintic bound (computed only when a pair needs it).
    pub fn high_spectra(&self, plan: &Fft2) -> Arc<[Vec<Complex<f32>>; 4]> {
        cached(&self.high_spectra, (plan.h, plan.w), || {
            let (r, c) = (self.rect.rows, self.rect.cols);
            let power =
                |k: i32| -> Vec<f32> { self.p.iter().map(|&p| (2.0 * p - 1.0).powi(k) as f32).collect() };
            [2, 3, 4, 5].map(|k| plan.forward(&power(k), r, c))
        })
    }

    /// Whether the grid holds a hard cell.
    pub fn has_hard(&self) -> bool {
        self.hard_norms.iter().any(|&n| n > 0.0)
    }

    /// Spectra of the hard occupied and hard free indicator images.
    pub fn hard_spectra(&self, plan: &Fft2) -> Arc<[Vec<Complex<f32>>; 2]> {
        cached(&self.hard_spectra, (plan.h, plan.w), || {
            let ind = |sign: f64| -> Vec<f32> {
                self.p.iter().map(|&p| f32::from(u8::from(sign * (2.0 * p - 1.0) >= HARD))).collect()
            };
            let (r, c) = (self.rect.rows, self.rect.cols);
            [plan.forward(&ind(1.0), r, c), plan.forward(&ind(-1.0), r, c)]
        })
    }
}

/// The smallest f32 log-odds whose probability exceeds `p` (probabilities are monotone in log-odds).
fn log_odds_above(p: f64) -> f32 {
    let (mut lo, mut hi) = (-200.0f32, 200.0f32);
    for _ in 0..200 {
        let mid = lo + (hi - lo) * 0.5;
        if mid <= lo || mid >= hi {
            break;
        }
        if LogOdds(mid).to_probability().get() > p {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// LPS ternary states of every cell, decided in log-odds (no `exp` per cell) except within a hair of a
/// threshold, where the probability itself is compared, exactly as the naive reference does.
fn ternary_cells(grid: &EvidenceGrid, lo: f64, hi: f64) -> Vec<i8> {
    let (l_hi, l_lo) = (log_odds_above(hi), log_odds_above(lo));
    // Outside these hairs around each threshold, log-odds decide; inside, the probability does.
    let hair = |t: f32| 1e-4 * t.abs().max(1.0);
    let (a, b) = (l_lo - hair(l_lo), l_lo + hair(l_lo));
    let (c, d) = (l_hi - hair(l_hi), l_hi + hair(l_hi));
    let cells = grid.log_odds_cells();
    // A branch-free first pass (it vectorises), then the few cells near a threshold or infinite.
    let mut t: Vec<i8> = cells.iter().map(|&l| i8::from(l > d) - i8::from(l < a)).collect();
    // Non-short-circuit `&` and `|`, so that the test of a whole chunk vectorises too.
    let near = |l: f32| ((a <= l) & (l <= b)) | ((c <= l) & (l <= d)) | (l.abs() == f32::INFINITY);
    for (tc, lc) in t.chunks_mut(64).zip(cells.chunks(64)) {
        if lc.iter().fold(false, |any, &l| any | near(l)) {
            for (v, &l) in tc.iter_mut().zip(lc) {
                if near(l) {
                    *v = ternary(LogOdds(l).to_probability().get(), lo, hi);
                }
            }
        }
    }
    t
}

fn spectra_bytes<const N: usize>(cache: &SpectrumCache<N>) -> usize {
    let c = cache.lock().unwrap_or_else(|e| e.into_inner());
    c.iter().map(|(_, s)| s.iter().map(|v| v.len() * 8).sum::<usize>()).sum()
}

/// A grid with the data the fast engines need, computed on first use and kept.
#[derive(Debug)]
pub struct PreparedGrid {
    geometry: GridGeometry,
    /// The cells; `None` for a grid prepared from its LPS crop alone.
    grid: Option<Arc<EvidenceGrid>>,
    lps: Mutex<Vec<Arc<LpsData>>>,
    mb: std::sync::OnceLock<Arc<MbData>>,
}

impl PreparedGrid {
    /// Wraps a grid; nothing is computed yet.
    pub fn new(grid: EvidenceGrid) -> Self {
        Self::shared(Arc::new(grid))
    }

    /// Wraps a grid held elsewhere too.
    pub fn shared(grid: Arc<EvidenceGrid>) -> Self {
        Self {
            geometry: *grid.geometry(),
            grid: Some(grid),
            lps: Mutex::new(Vec::new()),
            mb: Default::default(),
        }
    }

    /// A stored grid known only by its LPS crop: it registers under LPS at the crop's thresholds, as
    /// the grid it was cut from does, with either engine's answer; anything else is
    /// [`PlaceError::OnlyLpsCrop`].
    pub fn from_lps_crop(crop: LpsCrop) -> Self {
        let norm2 = crop.cells.iter().filter(|&&v| v != 0).count() as f64;
        let d = LpsData {
            lo: crop.lo,
            hi: crop.hi,
            rect: crop.rect,
            t: crop.cells,
            norm2,
            spectra: Mutex::new(Vec::new()),
        };
        Self {
            geometry: crop.geometry,
            grid: None,
            lps: Mutex::new(vec![Arc::new(d)]),
            mb: Default::default(),
        }
    }

    /// The grid, unless it was prepared from its LPS crop alone.
    pub fn grid(&self) -> Option<&EvidenceGrid> {
        self.grid.as_deref()
    }

    /// Where its cells are.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Rows and columns.
    pub fn size(&self) -> (usize, usize) {
        (self.geometry.rows, self.geometry.cols)
    }

    /// The LPS crop at `metric`'s thresholds, for storing beside the grid ([`PreparedGrid::from_lps_crop`]).
    pub fn lps_crop(&self, metric: crate::Metric) -> Result<LpsCrop> {
        let crate::Metric::Lps { lo, hi } = metric else {
            return Err(crate::error::invalid("metric", "mb", "an LPS crop needs LPS thresholds"));
        };
        metric.validate()?;
        let d = self.lps(lo, hi)?;
        Ok(LpsCrop { geometry: self.geometry, lo, hi, rect: d.rect, cells: d.t.clone() })
    }

    /// The cells, or why a grid prepared from its crop cannot do `what`.
    fn cells(&self, what: impl FnOnce() -> String) -> Result<&EvidenceGrid> {
        self.grid.as_deref().ok_or_else(|| {
            let held = self
                .lps
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .first()
                .map_or((0.0, 0.0), |d| (d.lo, d.hi));
            PlaceError::OnlyLpsCrop { wanted: what(), held }
        })
    }

    /// The cells for the naive engine, which reads them all.
    pub(crate) fn cells_for_naive(&self) -> Result<&EvidenceGrid> {
        self.cells(|| "the naive engine".into())
    }

    /// The LPS crop of this grid (for thresholds `lo`, `hi`).
    pub(crate) fn lps_rect(&self, lo: f64, hi: f64) -> Result<Rect> {
        Ok(self.lps(lo, hi)?.rect)
    }

    /// The crop the fast engine searches under `metric`.
    pub(crate) fn crop_rect(&self, metric: &crate::Metric) -> Result<Rect> {
        Ok(match *metric {
            crate::Metric::Lps { lo, hi } => self.lps(lo, hi)?.rect,
            crate::Metric::Mb => self.mb()?.rect,
        })
    }

    pub(crate) fn lps(&self, lo: f64, hi: f64) -> Result<Arc<LpsData>> {
        let mut v = self.lps.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(d) = v.iter().find(|d| d.lo == lo && d.hi == hi) {
            return Ok(d.clone());
        }
        let Some(grid) = self.grid.as_deref() else {
            let held = v.first().map_or((0.0, 0.0), |d| (d.lo, d.hi));
            return Err(PlaceError::OnlyLpsCrop { wanted: format!("LPS at thresholds {lo}, {hi}"), held });
        };
        let cols = grid.cols();
        let t = ternary_cells(grid, lo, hi);
        let rect = bbox(&t, cols, |&v| v != 0);
        let t = crop(&t, cols, rect);
        let norm2 = t.iter().filter(|&&v| v != 0).count() as f64;
        let d = Arc::new(LpsData { lo, hi, rect, t, norm2, spectra: Mutex::new(Vec::new()) });
        v.push(d.clone());
        Ok(d)
    }

    pub(crate) fn mb(&self) -> Result<Arc<MbData>> {
        if let Some(m) = self.mb.get() {
            return Ok(m.clone());
        }
        let grid = self.cells(|| "MB".into())?;
        Ok(self
            .mb
            .get_or_init(|| {
                let cols = grid.cols();
                let p = grid.probabilities();
                let rect = bbox(&p, cols, |&v| v != 0.5);
                let p = crop(&p, cols, rect);
                let mut norms = [0.0f64; 5];
                let mut hard = [0.0f64; 2];
                for &v in &p {
                    let x = 2.0 * v - 1.0;
                    norms[0] += x * x;
                    norms[1] += x.powi(4);
                    norms[2] += x.powi(6);
                    norms[3] += x.powi(8);
                    norms[4] += x.powi(10);
                    hard[0] += f64::from(u8::from(x >= HARD));
                    hard[1] += f64::from(u8::from(-x >= HARD));
                }
                Arc::new(MbData {
                    rect,
                    p,
                    norms: norms.map(f64::sqrt),
                    hard_norms: hard.map(f64::sqrt),
                    spectra: Mutex::new(Vec::new()),
                    hard_spectra: Mutex::new(Vec::new()),
                    high_spectra: Mutex::new(Vec::new()),
                })
            })
            .clone())
    }

    /// Bytes held by this prepared grid (cells, crops and cached spectra).
    pub fn memory_bytes(&self) -> usize {
        let mut n = self.grid.as_ref().map_or(0, |g| g.rows() * g.cols() * 4);
        for d in self.lps.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            n += d.t.len();
            n += d
                .spectra
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .iter()
                .map(|(_, s)| s[0].len() * 8)
                .sum::<usize>();
        }
        if let Some(m) = self.mb.get() {
            n += m.p.len() * 8;
            n += spectra_bytes(&m.spectra) + spectra_bytes(&m.hard_spectra) + spectra_bytes(&m.high_spectra);
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evgrid::GridGeometry;

    #[test]
    fn ternary_cells_agree_with_the_metric_at_and_near_every_threshold() {
        let thresholds = [(1.0 / 3.0, 2.0 / 3.0), (0.0, 1.0), (0.5, 0.5), (0.2, 0.9), (0.0, 0.5)];
        for (lo, hi) in thresholds {
            // Cells at, just below and just above each threshold (in f32 log-odds), certain and unknown.
            let mut l: Vec<f32> = vec![f32::NEG_INFINITY, f32::INFINITY, 0.0, -100.0, 100.0, 1e-30];
            for p in [lo, hi] {
                let t = log_odds_above(p);
                let mut v = t;
                for _ in 0..40 {
                    l.push(v);
                    l.push(-v);
                    v = f32::from_bits(v.to_bits().wrapping_sub(1));
                }
                l.extend((-50..50).map(|k| t + k as f32 * 1e-5));
            }
            l.extend((0..2000).map(|k| (k as f32 - 1000.0) * 0.013));
            let g = GridGeometry { rows: 1, cols: l.len(), cell_size_m: 0.1, origin_m: [0.0, 0.0] };
            let grid = EvidenceGrid::from_log_odds(g, l.clone()).unwrap_or_else(|e| panic!("{e}"));
            let got = ternary_cells(&grid, lo, hi);
            for (i, p) in grid.probabilities().iter().enumerate() {
                assert_eq!(got[i], ternary(*p, lo, hi), "log-odds {} p {p} thresholds {lo} {hi}", l[i]);
            }
        }
    }

    #[test]
    fn the_bounding_box_holds_exactly_the_kept_cells() {
        let cells = [0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0];
        assert_eq!(bbox(&cells, 5, |&v| v != 0), Rect { r0: 1, c0: 0, rows: 2, cols: 3 });
        assert_eq!(bbox(&cells, 4, |&v| v != 0), Rect { r0: 1, c0: 0, rows: 3, cols: 2 });
        assert!(bbox(&[0; 6], 3, |&v: &i32| v != 0).is_empty());
        assert_eq!(bbox(&[7], 1, |&v| v != 0), Rect { r0: 0, c0: 0, rows: 1, cols: 1 });
    }
}
