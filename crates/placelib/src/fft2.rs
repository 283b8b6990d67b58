//! Two-dimensional real FFTs (f32): rows with `realfft`, columns with `rustfft`. Spectra are kept in a
//! column-major layout (`w / 2 + 1` columns of `h` complex values) so that the column transforms work on
//! contiguous memory. Plans are cached per shape.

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
            rowmajor.clear();
            rowmajor.resize(rows * wc, Complex::new(0.0, 0.0));
            let mut row = vec![0.0f32; self.w];
            let mut scratch = vec![Complex::new(0.0, 0.0); self.r2c.get_scratch_len()];
            for r in 0..rows {
                row[..cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
                row[cols..].iter_mut().for_each(|v| *v = 0.0);
                // Lengths are right by construction; an error here would be a bug.
                let _ = self.r2c.process_with_scratch(
                    &mut row,
                    &mut rowmajor[r * wc..(r + 1) * wc],
                    &mut scratch,
                );
            }
            transpose(&rowmajor, rows, wc, &mut spec, h);
        });
        self.col_fwd.process(&mut spec);
        spec
    }

    /// The real `h` x `w` image (row-major) of a spectrum, scaled by `1 / (h w)`. `spec` is consumed as
    /// scratch.
    #[cfg(test)]
    pub fn inverse(&self, spec: &mut [Complex<f32>]) -> Vec<f32> {
        let mut out = Vec::new();
        self.inverse_into(spec, &mut out);
        let scale = 1.0 / (self.h * self.w) as f32;
        out.iter_mut().for_each(|v| *v *= scale);
        out
    }

    /// The inverse transform into a reused buffer, *not* scaled: the caller folds `1 / (h w)` into what
    /// it does with the values.
    pub fn inverse_into(&self, spec: &mut [Complex<f32>], out: &mut Vec<f32>) {
        let (h, w, wc) = (self.h, self.w, self.wc);
        self.col_inv.process(spec);
        out.clear();
        out.resize(h * w, 0.0);
        // Back to row-major with one cache-blocked transpose (into a reused per-thread buffer, so no fresh
        // pages are faulted in per call), then the row transforms.
        ROWMAJOR.with(|buf| {
            let mut rowmajor = buf.borrow_mut();
            rowmajor.clear();
            rowmajor.resize(h * wc, Complex::new(0.0, 0.0));
            transpose(spec, wc, h, &mut rowmajor, wc);
            self.rows_inverse(&mut rowmajor, out);
        });
    }

    fn rows_inverse(&self, rowmajor: &mut [Complex<f32>], out: &mut [f32]) {
        let (h, w, wc) = (self.h, self.w, self.wc);
        let mut scratch = vec![Complex::new(0.0, 0.0); self.c2r.get_scratch_len()];
        for r in 0..h {
            let row = &mut rowmajor[r * wc..(r + 1) * wc];
            // A real image's spectrum has real DC and Nyquist terms; drop rounding noise there.
            row[0].im = 0.0;
            if w % 2 == 0 {
                row[wc - 1].im = 0.0;
            }
            let dst = &mut out[r * w..(r + 1) * w];
            let _ = self.c2r.process_with_scratch(row, dst, &mut scratch);
        }
    }
}

thread_local! {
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

    #[test]
    fn correlation_matches_direct_sum() {
        let (hq, wq, hs, ws) = (3, 4, 5, 2);
        let q: Vec<f32> = (0..hq * wq).map(|i| (i % 3) as f32 - 1.0).collect();
        let s: Vec<f32> = (0..hs * ws).map(|i| ((i * 7) % 5) as f32 - 2.0).collect();
        let p = Fft2::plan(fast_len(hq + hs - 1), fast_len(wq + ws - 1));
        let fq = p.forward(&q, hq, wq);
        let fs = p.forward(&s, hs, ws);
        let mut prod: Vec<_> = fq.iter().zip(&fs).map(|(a, b)| a.conj() * b).collect();
        let c = p.inverse(&mut prod);
        for ky in -(hq as i64 - 1)..hs as i64 {
            for kx in -(wq as i64 - 1)..ws as i64 {
                let mut want = 0.0;
                for i in 0..hq as i64 {
                    for j in 0..wq as i64 {
                        let (si, sj) = (i + ky, j + kx);
                        if si >= 0 && sj >= 0 && si < hs as i64 && sj < ws as i64 {
                            want += q[(i * wq as i64 + j) as usize] * s[(si * ws as i64 + sj) as usize];
                        }
                    }
                }
                let iy = ky.rem_euclid(p.h as i64) as usize;
                let ix = kx.rem_euclid(p.w as i64) as usize;
                assert!((c[iy * p.w + ix] - want).abs() < 1e-4, "({ky}, {kx})");
            }
        }
    }
}
