//! Branch and bound over the crop shifts of a pair, by decreasing upper bound.

use super::bounds::Bounds;
use super::domain::{best_outside, Candidate, CropPair, Domain};

/// A crop shift `(ky, kx)` and an upper bound of its exact score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BoundedShift {
    /// The bound, score units.
    pub bound: f64,
    /// Crop row shift.
    pub ky: i64,
    /// Crop column shift.
    pub kx: i64,
}

/// Branch and bound over crop shifts: every bound is at least the exact score; `exact(ky, kx, floor)`
/// evaluates one crop shift exactly, or returns `None` when it can show the score is below `floor` (the
/// first shift, evaluated to find a floor, gets `None`). `refine(todo, floor)` may tighten the bounds of
/// the shifts left to evaluate, and drop those that fall below `floor`. Shifts are evaluated by
/// decreasing bound while the bound can still reach the best exact score found (ties included, since
/// the tie-break may prefer them).
pub(crate) fn search(
    d: &Domain,
    pair: &CropPair,
    bounds: &mut Bounds<'_>,
    exact: impl Fn(i64, i64, Option<f64>) -> Option<f64>,
    refine: impl FnOnce(&mut Vec<BoundedShift>, f64),
) -> Option<Candidate> {
    let ranges = pair.ranges(d);
    let inside_count = ranges.map_or(0, |((a, b), (c, e))| ((b - a + 1) * (e - c + 1)) as u64);
    let outside_exists = d.count() > inside_count;
    let Some(r) = ranges else {
        return best_outside(d, pair, None);
    };
    let cand = |ky: i64, kx: i64, score: f64| {
        let (dy, dx) = (ky - pair.oy, kx - pair.ox);
        Candidate { score, overlap: d.overlap(dx, dy), dx, dy }
    };
    // Start from the shift with the highest bound.
    let (top_k, _) = bounds.top(r);
    let top_score = exact(top_k.0, top_k.1, None).unwrap_or(f64::NEG_INFINITY);
    let mut best = cand(top_k.0, top_k.1, top_score);
    let zero_floor = if outside_exists { 0.0 } else { f64::NEG_INFINITY };
    let mut floor = best.score.max(zero_floor);
    bounds.ensure(floor);
    let mut todo = bounds.at_least(r, floor);
    todo.retain(|t| (t.ky, t.kx) != top_k);
    refine(&mut todo, floor);
    todo.sort_by(|a, b| b.bound.total_cmp(&a.bound).then((a.ky, a.kx).cmp(&(b.ky, b.kx))));
    for BoundedShift { bound, ky, kx } in todo {
        if bound < floor {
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
