//! Upper bounds of the score at every crop shift from one FFT correlation, with the correlation's rows
//! inverted lazily: only those whose Parseval bound (see [`crate::fft2`]) reaches the search's floor.

use crate::fft2::Fft2;
use rustfft::num_complex::Complex;

use super::search::BoundedShift;
use super::SearchStats;

/// The largest value of a slice, in lanes of 8 so that it vectorises (values are never NaN).
pub(crate) fn slice_max(s: &[f32]) -> f32 {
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
pub(crate) struct Bounds<'a> {
    pub corr: Option<LazyCorrelation<'a>>,
    pub h: i64,
    pub w: i64,
    pub scale: f64,
    pub add: f64,
}

/// A column-inverted correlation spectrum whose rows are inverted on demand.
pub(crate) struct LazyCorrelation<'a> {
    plan: &'a Fft2,
    spec: &'a [Complex<f32>],
    out: &'a mut [f32],
    /// Per correlation row: a bound on every score in it (score units), `-inf` when it is not searched.
    row_bound: Vec<f64>,
    /// Per correlation row: inverted yet.
    ready: Vec<bool>,
    /// Rows inverted so far, for [`SearchStats`].
    rows_inverted: usize,
}

impl<'a> LazyCorrelation<'a> {
    /// Fills the spectrum `spec` column by column with `fill` (see [`Fft2::inverse_columns`]), inverts
    /// its columns and bounds its rows; `rows` are the crop row shifts searched.
    pub fn new(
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
        Self { plan, spec, out, row_bound, ready: vec![false; h], rows_inverted: 0 }
    }

    /// Inverts the rows marked in `want` that are not inverted yet.
    fn invert(&mut self, mut want: Vec<bool>) {
        for (w, r) in want.iter_mut().zip(&self.ready) {
            *w &= !r;
        }
        if want.iter().any(|&v| v) {
            self.rows_inverted += want.iter().filter(|&&v| v).count();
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
    /// Adds what this search inverted to `stats`.
    pub fn record(&self, stats: &mut SearchStats) {
        if let Some(lazy) = &self.corr {
            stats.rows_inverted += lazy.rows_inverted;
        }
    }

    /// No correlation: the crops do not overlap, and every bound is 0.
    pub fn none() -> Self {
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
    fn ready(lazy: &LazyCorrelation<'_>, ky: i64) -> bool {
        lazy.ready[ky.rem_euclid(lazy.ready.len() as i64) as usize]
    }

    /// The shift with the highest bound among the inverted rows (inverting the most promising tile of
    /// rows first), and that bound.
    pub fn top(&mut self, ((ky0, ky1), (kx0, kx1)): ((i64, i64), (i64, i64))) -> ((i64, i64), f64) {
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
                let m = slice_max(seg);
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
    pub fn ensure(&mut self, floor: f64) {
        if let Some(lazy) = self.corr.as_mut() {
            lazy.ensure(floor);
        }
    }

    /// Every shift whose bound is at least `floor`, with its bound (after [`Bounds::ensure`] with a floor
    /// no higher).
    pub fn at_least(&self, r: ((i64, i64), (i64, i64)), floor: f64) -> Vec<BoundedShift> {
        let ((ky0, ky1), (kx0, kx1)) = r;
        let mut out = Vec::new();
        let Some(lazy) = self.corr.as_ref() else {
            if self.add >= floor {
                for ky in ky0..=ky1 {
                    for kx in kx0..=kx1 {
                        out.push(BoundedShift { bound: self.add, ky, kx });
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
                if slice_max(seg) < thr {
                    continue;
                }
                for (i, &v) in seg.iter().enumerate() {
                    if v >= thr {
                        let u = f64::from(v) * self.scale + self.add;
                        if u >= floor {
                            out.push(BoundedShift { bound: u, ky, kx: k0 + i as i64 });
                        }
                    }
                }
            }
        }
        out
    }
}

/// Unit roundoff of f32.
const EPS32: f64 = 5.960_464_5e-8;

/// A bound on the absolute error of an f32 FFT correlation of images with these Euclidean norms.
pub(crate) fn fft_error(shape: (usize, usize), norm_a: f64, norm_b: f64) -> f64 {
    let log2n = ((shape.0 * shape.1) as f64).log2().max(1.0);
    8.0 * EPS32 * log2n * norm_a * norm_b + 1e-6
}
