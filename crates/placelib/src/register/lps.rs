//! The fast exact LPS engine: the score at every shift is a cross-correlation of two ternary images,
//! bounded within the f32 FFT's error, and rescored exactly in integers where the bound reaches the best.

use super::bounds::{fft_error, Bounds, LazyCorrelation};
use super::domain::{pick_shape, CellPair, CropPair, Domain};
use super::scratch::with_first;
use super::search::{search, Found};
use super::SearchStats;
use crate::fft2::Fft2;
use crate::prepared::LpsData;
use rustfft::num_complex::Complex;

/// The best shift of the query's LPS data `ql` against the stored grid's `sl` (at the same thresholds;
/// only one scoring above `above`, if given: see [`search`]).
pub(crate) fn lps_fast(
    ql: &LpsData,
    sl: &LpsData,
    d: &Domain,
    shape: Option<(usize, usize)>,
    stats: &mut SearchStats,
    above: Option<f64>,
) -> Option<Found> {
    let pair = CropPair::new(ql.rect, sl.rect);
    let (qr, sr) = (ql.rect, sl.rect);
    let cells = CellPair {
        q: &ql.t[..],
        q_size: (qr.rows as i64, qr.cols as i64),
        s: &sl.t[..],
        s_size: (sr.rows as i64, sr.cols as i64),
    };
    let exact = |ky: i64, kx: i64, _floor: Option<f64>| -> Option<f64> {
        let mut sum = 0i64;
        for (a, b) in cells.overlap_rows(kx, ky) {
            sum += a.iter().zip(b).map(|(&x, &y)| i32::from(x * y)).sum::<i32>() as i64;
        }
        Some(sum as f64)
    };
    if pair.ranges(d).is_none() {
        return search(d, &pair, &mut Bounds::none(), above, exact, |_, _| {});
    }
    let shape = pick_shape(ql.rect, sl.rect, shape);
    let plan = Fft2::plan(shape.0, shape.1);
    let fq = ql.spectrum(&plan);
    let fs = sl.spectrum(&plan);
    let err = fft_error(shape, ql.norm2.sqrt(), sl.norm2.sqrt());
    let rows = pair.ranges(d).map_or((0, 0), |r| r.0);
    with_first(|prod, corr| {
        let (fq, fs, h) = (&fq[0], &fs[0], plan.h);
        let fill = |fx: usize, col: &mut [Complex<f32>]| {
            let (a, b) = (&fq[fx * h..(fx + 1) * h], &fs[fx * h..(fx + 1) * h]);
            for ((p, x), y) in col.iter_mut().zip(a).zip(b) {
                *p = x.conj() * y;
            }
        };
        // The correlation is unscaled: fold the inverse transform's 1 / (h w) into the bound.
        let (scale, add) = (1.0 / (plan.h * plan.w) as f64, 2.0 * err);
        let lazy = LazyCorrelation::new(&plan, prod, corr, fill, (scale, add), rows);
        let mut bounds = Bounds { corr: Some(lazy), h: plan.h as i64, w: plan.w as i64, scale, add };
        let best = search(d, &pair, &mut bounds, above, exact, |_, _| {});
        bounds.record(stats);
        best
    })
}
