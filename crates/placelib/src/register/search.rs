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

/// What a search found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Found {
    /// The best shift under the tie-break of [`Candidate::beats`].
    pub best: Candidate,
    /// The best shift with the last tie-break reversed (the largest `(dy, dx)` among the shifts that tie
    /// the best on score, overlap and `|dx| + |dy|`): negated, the answer of the swapped pair (the other
    /// grid as the query), since both metrics are symmetric and the swapped pair's shifts are these
    /// negated. `None` when the search cannot tell: the best lies among the shifts outside the crops,
    /// which are not all evaluated.
    pub mirrored: Option<Candidate>,
}

/// Keeps the best candidate and its mirrored twin ([`Found::mirrored`]).
#[derive(Debug)]
struct Tracker {
    best: Candidate,
    mirrored: Candidate,
}

impl Tracker {
    fn offer(&mut self, c: Candidate) {
        if c.beats(&self.best) {
            self.best = c;
        }
        if c.beats_mirrored(&self.mirrored) {
            self.mirrored = c;
        }
    }
}

/// Branch and bound over crop shifts: every bound is at least the exact score; `exact(ky, kx, floor)`
/// evaluates one crop shift exactly, or returns `None` when it can show the score is below `floor` (the
/// first shift, evaluated to find a floor, gets `None`). `refine(todo, floor)` may tighten the bounds of
/// the shifts left to evaluate, and drop those that fall below `floor`. Shifts are evaluated by
/// decreasing bound while the bound can still reach the best exact score found (ties included, since
/// the tie-break may prefer them), so every shift that ties the best on score is evaluated.
///
/// `above` (at least 0) asks only for a shift scoring strictly more than it (a rotation search that
/// already holds that score): the rows and shifts whose bounds stay below it are never inverted or
/// evaluated, and the search returns `None` when no shift beats it (the shifts outside the crops score
/// 0 and cannot).
pub(crate) fn search(
    d: &Domain,
    pair: &CropPair,
    bounds: &mut Bounds<'_>,
    above: Option<f64>,
    exact: impl Fn(i64, i64, Option<f64>) -> Option<f64>,
    refine: impl FnOnce(&mut Vec<BoundedShift>, f64),
) -> Option<Found> {
    debug_assert!(above.is_none_or(|a| a >= 0.0), "a floor below 0 would need the outside shifts");
    let ranges = pair.ranges(d);
    let inside_count = ranges.map_or(0, |((a, b), (c, e))| ((b - a + 1) * (e - c + 1)) as u64);
    let outside_exists = d.count() > inside_count;
    let Some(r) = ranges else {
        if above.is_some() {
            return None;
        }
        return best_outside(d, pair, None).map(|best| Found { best, mirrored: None });
    };
    let cand = |ky: i64, kx: i64, score: f64| {
        let (dy, dx) = (ky - pair.oy, kx - pair.ox);
        Candidate { score, overlap: d.overlap(dx, dy), dx, dy }
    };
    let zero_floor = if outside_exists { 0.0 } else { f64::NEG_INFINITY };
    let (mut found, mut floor, mut todo) = match above {
        None => {
            // Start from the shift with the highest bound.
            let (top_k, _) = bounds.top(r);
            let top_score = exact(top_k.0, top_k.1, None).unwrap_or(f64::NEG_INFINITY);
            let best = cand(top_k.0, top_k.1, top_score);
            let floor = best.score.max(zero_floor);
            bounds.ensure(floor);
            let mut todo = bounds.at_least(r, floor);
            todo.retain(|t| (t.ky, t.kx) != top_k);
            (Some(Tracker { best, mirrored: best }), floor, todo)
        }
        Some(a) => {
            bounds.ensure(a);
            (None, a, bounds.at_least(r, a))
        }
    };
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
        match found.as_mut() {
            Some(t) => t.offer(c),
            None if above.is_some_and(|a| score > a) => found = Some(Tracker { best: c, mirrored: c }),
            None => continue,
        }
        if let Some(t) = &found {
            floor = t.best.score.max(zero_floor);
        }
    }
    let Tracker { mut best, mirrored } = found?;
    let mut mirrored = Some(mirrored);
    if outside_exists && best.score <= 0.0 {
        // Only reached without `above`: the outside shifts (all scoring 0) may win.
        mirrored = None;
        if let Some(o) = best_outside(d, pair, ranges) {
            if best.score < 0.0 || o.beats(&best) {
                best = o;
            }
        }
    }
    Some(Found { best, mirrored })
}
