//! The fast exact MB engine, in stages that each run only when the one before leaves work: the linear
//! FFT bound (with the hard opposite-sign pairs' credit), the quintic FFT bound, a cell-by-cell bound
//! without `log2`, and last the exact sum (see the module docs of [`super`]).

use super::bounds::{fft_error, Bounds, LazyCorrelation};
use super::domain::{pick_shape, CellPair, CropPair, Domain};
use super::naive::score_at;
use super::scratch::{with_first, with_second};
use super::search::{search, BoundedShift, Found};
use super::{SearchStats, Tuning};
use crate::fft2::Fft2;
use crate::metric::Metric;
use crate::prepared::MbData;
use rustfft::num_complex::Complex;

/// Tangents of `log2` on `[1, 2)` at the midpoints of 16 equal buckets: since `log2` is concave,
/// `log2(m) <= a + b m` for every `m`, and within `ln(2) / 2 * (1/32)^2 < 7e-4` of it inside the bucket.
pub(crate) static TANGENTS: std::sync::LazyLock<[(f64, f64); 16]> = std::sync::LazyLock::new(|| {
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
pub(crate) fn mb_cell_upper(tangents: &[(f64, f64); 16], s: f64, l: f64) -> f64 {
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
pub(crate) fn mb_upper_at(cells: &CellPair<'_, f64>, dx: i64, dy: i64) -> f64 {
    let (mut sum, mut abs, mut n) = (0.0f64, 0.0f64, 0.0f64);
    let tangents = &*TANGENTS;
    for (a, b) in cells.overlap_rows(dx, dy) {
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

/// The best shift of `q` against `s` under MB (only one scoring above `above`, if given: see
/// [`search`]).
pub(crate) fn mb_fast(
    qm: &MbData,
    sm: &MbData,
    d: &Domain,
    shape: Option<(usize, usize)>,
    tuning: &Tuning,
    stats: &mut SearchStats,
    above: Option<f64>,
) -> Option<Found> {
    let pair = CropPair::new(qm.rect, sm.rect);
    let metric = Metric::Mb;
    let cells = CellPair {
        q: &qm.p[..],
        q_size: (qm.rect.rows as i64, qm.rect.cols as i64),
        s: &sm.p[..],
        s_size: (sm.rect.rows as i64, sm.rect.cols as i64),
    };
    let exact = |ky: i64, kx: i64, floor: Option<f64>| -> Option<f64> {
        // A shift the FFT bound cannot rule out is first bounded cell by cell (a few flops a cell, no
        // log2), which rules out most of them when the grids hold near-certain cells, and finds the
        // shifts whose score is exactly minus infinity.
        if let Some(floor) = floor {
            let upper = mb_upper_at(&cells, kx, ky);
            if upper == f64::NEG_INFINITY {
                return Some(upper);
            }
            if upper < floor {
                return None;
            }
        }
        Some(score_at(&metric, &cells, kx, ky))
    };
    if pair.ranges(d).is_none() {
        return search(d, &pair, &mut Bounds::none(), above, exact, |_, _| {});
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
        err += f64::from(kappa.abs()) * hard_pairs_error(shape, qm, sm);
        (qm.hard_spectra(&plan), sm.hard_spectra(&plan), kappa)
    });
    let err = err / ln2;
    // Rounding in the exact sums themselves: a few ulps per term, far below this.
    let slack = 1e-9 * (qm.p.len().min(sm.p.len()) as f64 + 1.0);
    let rows = pair.ranges(d).map_or((0, 0), |r| r.0);
    with_first(|prod, corr| {
        let col_len = plan.h;
        let fill = |fx: usize, col: &mut [Complex<f32>]| {
            let c = fx * col_len..(fx + 1) * col_len;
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
        let lazy = LazyCorrelation::new(&plan, prod, corr, fill, (scale, add), rows);
        let mut bounds = Bounds { corr: Some(lazy), h, w, scale, add };
        let hard_spectra = hard.as_ref().map(|(hq, hs, _)| (hq.clone(), hs.clone()));
        let refine = |todo: &mut Vec<BoundedShift>, floor: f64| {
            if todo.len() >= tuning.quintic_min_candidates {
                quintic_refine(&plan, qm, sm, hard_spectra, scale, todo, floor);
            }
        };
        let best = search(d, &pair, &mut bounds, above, exact, refine);
        bounds.record(stats);
        best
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
fn hard_pairs_error(shape: (usize, usize), qm: &MbData, sm: &MbData) -> f64 {
    let (hq, hs) = (qm.hard_norms, sm.hard_norms);
    fft_error(shape, hq[0], hs[1]) + fft_error(shape, hq[1], hs[0])
}

type HardSpectra = (std::sync::Arc<[Vec<Complex<f32>>; 2]>, std::sync::Arc<[Vec<Complex<f32>>; 2]>);

/// Tightens MB bounds from the linear `ln(1 + u) <= u` to the quintic `ln(1 + u) <= u - u^2/2 + u^3/3 -
/// u^4/4 + u^5/5` (valid for every `u > -1`: past `u^5` the series' terms are all negative when `u < 0`,
/// and alternate and shrink when `0 <= u <= 1`): one more correlation, of `-x^2/2 y^2 + x^3/3 y^3 -
/// x^4/4 y^4 + x^5/5 y^5`, is added to each shift's bound, and the shifts that fall below `floor` are
/// dropped. With hard cells the hard pairs' credit moves from `ln(1 - HARD^2) + 1` to `ln(1 - HARD^2) -
/// quintic(-1)`, 77/60 less.
fn quintic_refine(
    plan: &Fft2,
    qm: &MbData,
    sm: &MbData,
    hard: Option<HardSpectra>,
    scale: f64,
    todo: &mut Vec<BoundedShift>,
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
    with_second(|spec, out| {
        plan.inverse_columns(spec, fill);
        let index = |k: i64, n: usize| k.rem_euclid(n as i64) as usize;
        let mut rows = vec![false; h];
        for t in todo.iter() {
            rows[index(t.ky, h)] = true;
        }
        crate::fft2::resize(out, h * plan.w);
        plan.inverse_rows(spec, &rows, out);
        for t in todo.iter_mut() {
            t.bound += f64::from(out[index(t.ky, h) * plan.w + index(t.kx, plan.w)]) * scale + add;
        }
        todo.retain(|t| t.bound >= floor);
    });
}
