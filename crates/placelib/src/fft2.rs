//! Two-dimensional real FFTs (f32): rows with `realfft`, columns with `rustfft`. Spectra are kept in a
//! column-major layout (`w / 2 + 1` columns of `h` complex values) so that the column transforms work on
//! contiguous memory. Plans are cached per shape.
//!
//! The inverse transform can stop half way: after the column transforms ([`Fft2::inverse_columns`], which
//! also takes the spectrum product column by column, in cache) each row's spectrum is known, and
//! Parseval's theorem bounds the largest value the row can hold before it is inverted, so a search can
//! skip the rows that cannot reach its best score and invert only the rest ([`Fft2::inverse_rows`]).

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// A planned `h` x `w` transform.
pub(crate) struct Fft2 {
    pub h: usize,
    pub w: usize,
    pub wc: usize,
    r2c: Arc<dyn RealToComplex<f32>>,
    c2r: Arc<dyn ComplexToReal<f32>>,
    col_fwd: Arc<dyn Fft<f32>>,
    col_inv: Arc<dyn Fft<f32>>,
}

/// Rows per tile of the inverse's transpose.
pub(crate) const TILE: usize = 16;

impl std::fmt::Debug for Fft2 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fft2({} x {})", self.h, self.w)
    }
}

type PlanCache = Mutex<HashMap<(usize, usize), Arc<Fft2>>>;

fn cache() -> &'static PlanCache {
    static CACHE: OnceLock<PlanCache> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The smallest `2^a 3^b >= n` (sizes rustfft handles fastest).
pub(crate) fn fast_len(n: usize) -> usize {
    let n = n.max(2);
    let mut best = usize::MAX;
    let mut p3 = 1usize;
    while p3 < 2 * n {
        let mut v = p3;
        while v < n {
            v *= 2;
        }
        best = best.min(v);
        p3 *= 3;
    }
    best
}

impl Fft2 {
    /// The cached plan for `h` x `w` (both at least 2).
    pub fn plan(h: usize, w: usize) -> Arc<Fft2> {
        let key = (h, w);
        let mut c = cache().lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = c.get(&key) {
            return p.clone();
        }
        let mut rp = RealFftPlanner::<f32>::new();
        let mut cp = FftPlanner::<f32>::new();
        let plan = Arc::new(Fft2 {
            h,
            w,
            wc: w / 2 + 1,
            r2c: rp.plan_fft_forward(w),
            c2r: rp.plan_fft_inverse(w),
            col_fwd: cp.plan_fft_forward(h),
            col_inv: cp.plan_fft_inverse(h),
        });
        c.insert(key, plan.clone());
        plan
    }

    /// Spectrum of a `rows` x `cols` real image (row-major, zero-padded to `h` x `w`).
    pub fn forward(&self, data: &[f32], rows: usize, cols: usize) -> Vec<Complex<f32>> {
        debug_assert!(rows <= self.h && cols <= self.w && data.len() == rows * cols);
        let (h, wc) = (self.h, self.wc);
        // Row transforms into a reused row-major buffer, then one cache-blocked transpose to column-major.
        let mut spec = vec![Complex::new(0.0, 0.0); wc * h];
        ROWMAJOR.with(|buf| {
            let mut rowmajor = buf.borrow_mut();
            // Every row is written in full below: no need to zero it.
            resize(&mut rowmajor, rows * wc);
            let mut row = vec![0.0f32; self.w];
            let mut scratch = vec![Complex::new(0.0, 0.0); self.r2c.get_scratch_len()];
            for r in 0..rows {
                row[..cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
                row[cols..].iter_mut().for_each(|v| *v = 0.0);
                let done = self.r2c.process_with_scratch(
                    &mut row,
                    &mut rowmajor[r * wc..(r + 1) * wc],
                    &mut scratch,
                );
                // Lengths are the plan's by construction.
                assert!(done.is_ok(), "bug: forward FFT buffer lengths: {done:?}");
            }
            transpose(&rowmajor, rows, wc, &mut spec, h);
        });
        self.col_fwd.process(&mut spec);
        spec
    }

    /// The real `h` x `w` image (row-major) of a spectrum, scaled by `1 / (h w)`.
    #[cfg(test)]
    pub fn inverse(&self, spec: &[Complex<f32>]) -> Vec<f32> {
        let mut cols = Vec::new();
        let h = self.h;
        self.inverse_columns(&mut cols, |fx, col| col.copy_from_slice(&spec[fx * h..(fx + 1) * h]));
        let mut out = vec![0.0; self.h * self.w];
        self.inverse_rows(&cols, &vec![true; self.h], &mut out);
        let scale = 1.0 / (self.h * self.w) as f32;
        out.iter_mut().for_each(|v| *v *= scale);
        out
    }

    /// The first half of the inverse, one column at a time while it is in cache: `fill(fx, column)`
    /// writes column `fx` of the spectrum (`h` values), which is then inverted in place, so that
    /// afterwards `spec[fx * h + r]` is frequency `fx` of row `r`'s spectrum.
    ///
    /// Returns, for each row, an upper bound on the largest value of the row's (unscaled, real) inverse:
    /// with mean `mu = Re G(0)` and Parseval's `sum x^2 <= w T` over the `w` values (`T` the energy of the
    /// Hermitian-extended row spectrum `G`), every value is at most `mu + sqrt((T - mu^2) (w - 1))`.
    pub fn inverse_columns(
        &self,
        spec: &mut Vec<Complex<f32>>,
        mut fill: impl FnMut(usize, &mut [Complex<f32>]),
    ) -> Vec<f64> {
        let (h, w, wc) = (self.h, self.w, self.wc);
        resize(spec, h * wc);
        let mut scratch = vec![Complex::new(0.0, 0.0); self.col_inv.get_inplace_scratch_len()];
        let mut energy = vec![0.0f32; h];
        let mut total = vec![0.0f64; h];
        for (fx, col) in spec.chunks_exact_mut(h).enumerate() {
            fill(fx, col);
            self.col_inv.process_with_scratch(col, &mut scratch);
            // The mirrored half of the spectrum counts the interior columns twice.
            let weight = if fx == 0 || (w % 2 == 0 && fx == wc - 1) { 1.0 } else { 2.0 };
            for (e, v) in energy.iter_mut().zip(col.iter()) {
                *e += weight * (v.re * v.re + v.im * v.im);
            }
            // Flush the f32 partial sums every few columns, so that their rounding stays tiny.
            if fx % 16 == 15 || fx == wc - 1 {
                for (t, e) in total.iter_mut().zip(energy.iter_mut()) {
                    *t += f64::from(*e);
                    *e = 0.0;
                }
            }
        }
        let w1 = (w - 1) as f64;
        total
            .iter()
            .zip(spec.iter())
            .map(|(&t, g0)| {
                let mu = f64::from(g0.re);
                // Each f32 partial sum of at most 16 non-negative terms is within a relative 16 * 2^-24.
                let t = t * (1.0 + 1e-5);
                mu + ((t - mu * mu).max(0.0) * w1).sqrt()
            })
            .collect()
    }

    /// The second half of the inverse: the rows `r` with `rows[r]` of a column-inverted spectrum into
    /// `out` (`h x w`, row-major, unscaled); the other rows of `out` are left as they are.
    pub fn inverse_rows(&self, spec: &[Complex<f32>], rows: &[bool], out: &mut [f32]) {
        let (h, w, wc) = (self.h, self.w, self.wc);
        debug_assert!(out.len() == h * w && rows.len() == h);
        ROWMAJOR.with(|buf| {
            let mut tile = buf.borrow_mut();
            resize(&mut tile, TILE * wc);
            let mut scratch = vec![Complex::new(0.0, 0.0); self.c2r.get_scratch_len()];
            for r0 in (0..h).step_by(TILE) {
                let r1 = (r0 + TILE).min(h);
                if !rows[r0..r1].iter().any(|&v| v) {
                    continue;
                }
                // This tile of rows, row-major.
                for (fx, col) in spec.chunks_exact(h).enumerate() {
                    for (i, v) in col[r0..r1].iter().enumerate() {
                        tile[i * wc + fx] = *v;
                    }
                }
                for r in (r0..r1).filter(|&r| rows[r]) {
                    let row = &mut tile[(r - r0) * wc..(r - r0 + 1) * wc];
                    // A real image's spectrum has real DC and Nyquist terms; drop rounding noise there.
                    row[0].im = 0.0;
                    if w % 2 == 0 {
                        row[wc - 1].im = 0.0;
                    }
                    let done = self.c2r.process_with_scratch(row, &mut out[r * w..(r + 1) * w], &mut scratch);
                    // Lengths are the plan's, and the DC and Nyquist terms were made real just above.
                    assert!(done.is_ok(), "bug: inverse FFT buffer lengths or spectrum: {done:?}");
                }
            }
        });
    }
}

/// Sets a reused buffer's length; its values are zeroed only when the length changes (callers overwrite
/// what they read).
pub(crate) fn resize<T: Copy + Default>(v: &mut Vec<T>, n: usize) {
    if v.len() != n {
        v.clear();
        v.resize(n, T::default());
    }
}

thread_local! {
    /// Row-major rows (of a forward transform, or a tile of an inverse), reused across calls.
    static ROWMAJOR: std::cell::RefCell<Vec<Complex<f32>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Writes the transpose of the `rows` x `cols` row-major `src` into `dst`, whose rows are `dst_stride`
/// long (`dst[c * dst_stride + r] = src[r * cols + c]`), in cache-sized tiles.
fn transpose(src: &[Complex<f32>], rows: usize, cols: usize, dst: &mut [Complex<f32>], dst_stride: usize) {
    const T: usize = 16;
    for r0 in (0..rows).step_by(T) {
        let r1 = (r0 + T).min(rows);
        for c0 in (0..cols).step_by(T) {
            let c1 = (c0 + T).min(cols);
            for (r, src_row) in src[r0 * cols..r1 * cols].chunks_exact(cols).enumerate() {
                let r = r0 + r;
                for (c, v) in src_row[c0..c1].iter().enumerate() {
                    dst[(c0 + c) * dst_stride + r] = *v;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_lengths() {
        assert_eq!(fast_len(255), 256);
        assert_eq!(fast_len(100), 108);
        assert_eq!(fast_len(7), 8);
        assert_eq!(fast_len(1), 2);
    }

    /// Pseudo-random small integers, as the ternary images are.
    fn image(n: usize, seed: u64) -> Vec<f32> {
        use rand::{Rng, SeedableRng};
        let mut x = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| x.random_range(-1i8..=1) as f32).collect()
    }

    /// The linear correlation `sum q(i, j) s(i + ky, j + kx)` by its definition.
    fn direct(
        q: &[f32],
        (hq, wq): (usize, usize),
        s: &[f32],
        (hs, ws): (usize, usize),
        ky: i64,
        kx: i64,
    ) -> f32 {
        let mut want = 0.0;
        for i in 0..hq as i64 {
            for j in 0..wq as i64 {
                let (si, sj) = (i + ky, j + kx);
                if si >= 0 && sj >= 0 && si < hs as i64 && sj < ws as i64 {
                    want += q[(i * wq as i64 + j) as usize] * s[(si * ws as i64 + sj) as usize];
                }
            }
        }
        want
    }

    #[test]
    fn correlation_matches_direct_sum() {
        // Heights 8, 6, 16 and 64; even widths and an odd one (9).
        for (hq, wq, hs, ws) in [(3, 4, 5, 2), (7, 3, 10, 9), (30, 20, 33, 17), (5, 1, 1, 6), (4, 5, 6, 5)] {
            let q = image(hq * wq, 1);
            let s = image(hs * ws, 2);
            let p = Fft2::plan(fast_len(hq + hs - 1), fast_len(wq + ws - 1));
            let fq = p.forward(&q, hq, wq);
            let fs = p.forward(&s, hs, ws);
            let prod: Vec<_> = fq.iter().zip(&fs).map(|(a, b)| a.conj() * b).collect();
            let c = p.inverse(&prod);
            for ky in -(hq as i64 - 1)..hs as i64 {
                for kx in -(wq as i64 - 1)..ws as i64 {
                    let want = direct(&q, (hq, wq), &s, (hs, ws), ky, kx);
                    let iy = ky.rem_euclid(p.h as i64) as usize;
                    let ix = kx.rem_euclid(p.w as i64) as usize;
                    assert!((c[iy * p.w + ix] - want).abs() < 1e-3, "{:?} ({ky}, {kx})", (p.h, p.w));
                }
            }
        }
    }

    #[test]
    fn row_bounds_hold_and_rows_invert_alone() {
        for (hq, wq, hs, ws) in [(40, 30, 50, 33), (3, 4, 6, 6), (9, 2, 4, 5)] {
            let q = image(hq * wq, 3);
            let mut s = image(hs * ws, 4);
            // A copy of part of the query inside the stored image makes the row of its shift stand out.
            let (cy, cx) = (hq.min(hs) * 3 / 4, wq.min(ws) * 3 / 4);
            let (oy, ox) = ((hs - cy) / 2, (ws - cx) / 2);
            for i in 0..cy {
                for j in 0..cx {
                    s[(i + oy) * ws + j + ox] = q[i * wq + j];
                }
            }
            let p = Fft2::plan(fast_len(hq + hs - 1), fast_len(wq + ws - 1));
            let (fq, fs) = (p.forward(&q, hq, wq), p.forward(&s, hs, ws));
            let mut spec = Vec::new();
            let bounds = p.inverse_columns(&mut spec, |fx, col| {
                for (i, v) in col.iter_mut().enumerate() {
                    *v = fq[fx * p.h + i].conj() * fs[fx * p.h + i];
                }
            });
            let scale = (p.h * p.w) as f64;
            let mut out = vec![f32::NAN; p.h * p.w];
            // Rows one at a time, in an odd order: each fills its own row only.
            for r in (0..p.h).rev() {
                let mut want = vec![false; p.h];
                want[r] = true;
                p.inverse_rows(&spec, &want, &mut out);
                assert!(out[..r * p.w].iter().all(|v| v.is_nan()), "row {r} wrote another row");
                let ky = if r >= hs { r as i64 - p.h as i64 } else { r as i64 };
                let mut max = f64::NEG_INFINITY;
                for ix in 0..p.w {
                    let kx = if ix >= ws { ix as i64 - p.w as i64 } else { ix as i64 };
                    let want = f64::from(direct(&q, (hq, wq), &s, (hs, ws), ky, kx));
                    let got = f64::from(out[r * p.w + ix]) / scale;
                    assert!((got - want).abs() < 1e-3, "({ky}, {kx}): {got} vs {want}");
                    max = max.max(want);
                }
                assert!(bounds[r] / scale >= max - 1e-3, "row {r}: bound {} < max {max}", bounds[r] / scale);
            }
            if (hq, wq) == (40, 30) {
                // Only the row holding the copy's shift cannot be ruled out by its bound.
                let peak = f64::from(direct(&q, (hq, wq), &s, (hs, ws), oy as i64, ox as i64));
                let open = (0..p.h).filter(|&r| bounds[r] / scale >= peak).collect::<Vec<_>>();
                assert_eq!(open, vec![oy]);
            }
        }
    }
}
