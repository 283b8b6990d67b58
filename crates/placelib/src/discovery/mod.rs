//! Place discovery: places formed from a tour of unlabelled grids, and the scores of a partition.
//!
//! # Method
//!
//! The grids come in the tour's order. The first starts place 0; each later grid is matched against
//! every grid before it (grouped by the places formed so far) and the open-set model
//! ([`crate::openset`]) gives `P(unknown)` from its evidence: above [`DiscoveryConfig::threshold`] it
//! starts a new place, else it joins its best place. The optional merge pass then revisits every place,
//! smallest first: its grids' evidence against the grids of the other places, and when their mean
//! `P(unknown)` is below the threshold and most of them name the same other place, the two are one
//! place. It repeats until no place merges. Places are numbered in the order they first appear.
//!
//! Along a route ([`discover_route`], [`route`]) the odometry says where each grid was sensed: a place
//! is a candidate only where one of its grids registers where the route puts the new one, and the
//! evidence is weighed by how well the registrations and the route agree, so that rooms that look
//! alike but lie apart stay apart and a revisit the sensor doubts is known by where it is.
//!
//! The model comes from a labelled library (of any building sensed alike): the tour itself has no
//! labels to learn it from. It leaves out the margin to the runner-up place ([`Evidence::without_margin`];
//! fit it on [`discovery_samples`]): a tour's first grids have one or two places to compare with, where
//! the margin is as large as the similarity itself and says nothing of a new place (with it, every
//! grid of the first rooms joined the first place).
//!
//! ```
//! use placelib::discovery::{adjusted_rand_index, discover, discovery_samples, DiscoveryConfig};
//! use placelib::openset::{Evidence, OpenSet, OpenSetSample};
//!
//! // A model: similarities near 1 are known places, near 0.3 new ones.
//! let s = |x: f64, unknown| OpenSetSample { features: Evidence { similarity: x, runner_up: 0.0, support: x }.features(), unknown };
//! let samples = [s(0.9, false), s(0.8, false), s(0.3, true), s(0.2, true), s(0.85, false), s(0.35, true)];
//! let model = OpenSet::fit(&discovery_samples(&samples), 0.5)?;
//! // A tour through places a, b, a, c, b: the same place scores 90 of 100.
//! let truth = [0, 1, 0, 2, 1];
//! let score = |i: usize, j: usize| if i == j { 100.0 } else if truth[i] == truth[j] { 90.0 } else { 25.0 };
//! let d = discover(5, score, &model, &DiscoveryConfig::default())?;
//! assert_eq!(d.assignment, vec![0, 1, 0, 2, 1]);
//! assert_eq!(adjusted_rand_index(&truth, &d.assignment), 1.0);
//! # Ok::<(), placelib::PlaceError>(())
//! ```

use crate::error::{invalid, Result};
use crate::openset::{similarity, Evidence, OpenSet, OpenSetSample};
use serde::{Deserialize, Serialize};

pub mod route;
use route::{Gate, NoRoute, RouteGate};
pub use route::{Route, REGISTRATION_INLIER, ROUTE_GATE_CHI2};

/// How discovery decides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DiscoveryConfig {
    /// `P(unknown)` above which a grid starts a new place.
    pub threshold: f64,
    /// Run the merge pass.
    pub merge: bool,
}

impl Default for DiscoveryConfig {
    fn default() -> Self {
        Self { threshold: 0.5, merge: true }
    }
}

/// A discovered partition of a tour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Discovery {
    /// Each grid's place, numbered from 0 in order of first appearance.
    pub assignment: Vec<usize>,
    /// Places formed.
    pub places: usize,
    /// Each grid's `P(unknown)` when it came (`1` for the first).
    pub p_unknown: Vec<f64>,
    /// Places the merge pass joined to others.
    pub merges: usize,
}

/// Samples for a discovery model: [`Evidence::without_margin`]'s features.
pub fn discovery_samples(samples: &[OpenSetSample]) -> Vec<OpenSetSample> {
    samples
        .iter()
        .map(|s| OpenSetSample { features: [s.features[0], 0.0, s.features[2]], unknown: s.unknown })
        .collect()
}

/// Forms places from a tour of `n` grids; `score(i, j)` is grid `i` registered against grid `j`
/// (`score(i, i)` its self score). Needs at least two grids.
pub fn discover(
    n: usize,
    score: impl Fn(usize, usize) -> f64,
    model: &OpenSet,
    cfg: &DiscoveryConfig,
) -> Result<Discovery> {
    discover_gated(n, &score, model, cfg, &mut NoRoute)
}

/// Forms places from a tour of `n` grids along a route ([`route`]): as [`discover`], but a place is a
/// candidate for a grid only when one of its grids registers where the odometry puts it, and the
/// sensor's odds of each candidate are weighed by how likely the residuals are for one place against
/// two. `offset_m(i, j)`: where grid `i`'s origin lies in grid `j`'s frame by their registration,
/// metres (compass frames).
///
/// ```
/// use placelib::discovery::{discover, discover_route, discovery_samples, DiscoveryConfig, Route};
/// use placelib::filter::OdometryModel;
/// use placelib::openset::{Evidence, OpenSet, OpenSetSample};
///
/// let s = |x: f64, unknown| OpenSetSample { features: Evidence { similarity: x, runner_up: 0.0, support: x }.features(), unknown };
/// let samples = [s(0.9, false), s(0.8, false), s(0.3, true), s(0.2, true), s(0.85, false), s(0.35, true)];
/// let model = OpenSet::fit(&discovery_samples(&samples), 0.5)?;
/// // Rooms a and b look the same and lie 5 m apart; the robot goes a, b, a.
/// let odometry_m = [[0.0, 0.0], [5.0, 0.0], [0.1, 0.0]];
/// let score = |i: usize, j: usize| if i == j { 100.0 } else { 90.0 };
/// // Where in its room each grid was sensed: registration lines the grids up as if one room.
/// let in_room_m = [[0.0, 0.0], [0.0, 0.0], [0.1, 0.0]];
/// let offset_m = |i: usize, j: usize| [in_room_m[i][0] - in_room_m[j][0], in_room_m[i][1] - in_room_m[j][1]];
/// let blind = discover(3, score, &model, &DiscoveryConfig::default())?;
/// assert_eq!(blind.assignment, vec![0, 0, 0]);
/// let route = Route { odometry_m: &odometry_m, travelled_m: &[], extents_m: &[], model: OdometryModel::default() };
/// let d = discover_route(3, score, offset_m, &route, &model, &DiscoveryConfig::default())?;
/// assert_eq!(d.assignment, vec![0, 1, 0]);
/// # Ok::<(), placelib::PlaceError>(())
/// ```
pub fn discover_route(
    n: usize,
    score: impl Fn(usize, usize) -> f64,
    offset_m: impl Fn(usize, usize) -> [f64; 2],
    route: &Route<'_>,
    model: &OpenSet,
    cfg: &DiscoveryConfig,
) -> Result<Discovery> {
    if route.odometry_m.len() != n {
        return Err(invalid(
            "route",
            format!("{} positions", route.odometry_m.len()),
            format!("need one per grid ({n})"),
        ));
    }
    route.model.validate()?;
    if let Some(t) = route.odometry_m.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(invalid("route", format!("position {t}"), "is not finite"));
    }
    if !route.extents_m.is_empty() && route.extents_m.len() != n {
        return Err(invalid(
            "route",
            format!("{} grid extents", route.extents_m.len()),
            format!("need one per grid ({n}) or none"),
        ));
    }
    if let Some(t) = route.extents_m.iter().position(|e| !e.iter().all(|v| v.is_finite() && *v > 0.0)) {
        return Err(invalid("route", format!("grid extent {t}"), "must be finite and positive"));
    }
    if !route.travelled_m.is_empty() && route.travelled_m.len() != n {
        return Err(invalid(
            "route",
            format!("{} distances travelled", route.travelled_m.len()),
            format!("need one per grid ({n}) or none"),
        ));
    }
    if let Some(t) = route.travelled_m.iter().position(|d| !(d.is_finite() && *d >= 0.0)) {
        return Err(invalid("route", format!("distance travelled {t}"), "must be finite and not negative"));
    }
    discover_gated(n, &score, model, cfg, &mut RouteGate::new(route, offset_m))
}

/// The most probable earlier place of grid `q` among the grids `others` (with their places), and
/// `P(unknown)`: each place with a grid the route finds consistent is a candidate, its odds of being
/// `q`'s the open-set model's on the similarities of its grids ([`Evidence::without_margin`]) times
/// the mean of the route's likelihood ratios of its grids (none without a route); the best place is
/// the one of the highest odds (the lowest index on a tie). `None` when no place is a candidate.
fn judge(
    q: usize,
    others: impl Iterator<Item = (usize, usize)>,
    places: usize,
    score: &impl Fn(usize, usize) -> f64,
    model: &OpenSet,
    gate: &impl Gate,
) -> Option<(usize, f64)> {
    let sq = score(q, q);
    let mut by_place: Vec<Vec<usize>> = vec![Vec::new(); places];
    for (j, p) in others {
        if let Some(v) = by_place.get_mut(p) {
            v.push(j);
        }
    }
    let mut best: Option<(usize, f64)> = None;
    // A place is a candidate only where one of its grids lies where the route says (without a route,
    // every place with grids).
    for (p, members) in by_place.iter().enumerate().filter(|(_, m)| m.iter().any(|&j| gate.consistent(q, j)))
    {
        let sims = members.iter().map(|&j| (p, similarity(score(q, j), sq, score(j, j))));
        let Some((_, e)) = Evidence::from_similarities(places, sims) else { continue };
        let p_sim = model.probability_unknown(&e.without_margin()).clamp(1e-12, 1.0 - 1e-12);
        // The mean of its grids' ratios (`q` lies where one of them says), in logs.
        let lrs: Vec<f64> = members.iter().map(|&j| gate.log_likelihood_ratio(q, j)).collect();
        let top = lrs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let route = top + (lrs.iter().map(|l| (l - top).exp()).sum::<f64>() / lrs.len() as f64).ln();
        let log_odds = ((1.0 - p_sim) / p_sim).ln() + route;
        if best.is_none_or(|(_, b)| log_odds > b) {
            best = Some((p, log_odds));
        }
    }
    best.map(|(p, log_odds)| (p, 1.0 / (1.0 + log_odds.exp())))
}

fn discover_gated(
    n: usize,
    score: &impl Fn(usize, usize) -> f64,
    model: &OpenSet,
    cfg: &DiscoveryConfig,
    gate: &mut impl Gate,
) -> Result<Discovery> {
    if n < 2 {
        return Err(invalid("tour", format!("{n} grid(s)"), "discovery needs a tour of at least two grids"));
    }
    if !(cfg.threshold > 0.0 && cfg.threshold < 1.0) {
        return Err(invalid("discovery threshold", cfg.threshold, "must be in (0, 1)"));
    }
    let mut label = vec![0usize; n];
    let mut p_unknown = vec![1.0; n];
    let mut places = 1;
    gate.arrive(0);
    for t in 1..n {
        gate.arrive(t);
        // No candidate: nothing before it can be where this grid is.
        let (best, p) =
            judge(t, (0..t).map(|j| (j, label[j])), places, score, model, gate).unwrap_or((0, 1.0));
        p_unknown[t] = p;
        if p > cfg.threshold {
            label[t] = places;
            places += 1;
            continue;
        }
        label[t] = best;
        // The join's anchor: the place's grid the route trusts most, when one lies where it says.
        let anchor = (0..t)
            .filter(|&j| label[j] == best && gate.consistent(t, j))
            .map(|j| (j, gate.log_likelihood_ratio(t, j)))
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
        if let Some((j, _)) = anchor {
            gate.join(t, j);
        }
    }
    let mut merges = 0;
    if cfg.merge {
        loop {
            let mut sizes: Vec<(usize, usize)> =
                (0..places).map(|p| (label.iter().filter(|&&l| l == p).count(), p)).collect();
            sizes.sort();
            if sizes.iter().filter(|s| s.0 > 0).count() < 2 {
                break;
            }
            let mut merged = None;
            for &(size, a) in sizes.iter().filter(|s| s.0 > 0) {
                let mut votes = vec![0usize; places];
                let mut sum = 0.0;
                let members: Vec<usize> = (0..n).filter(|&i| label[i] == a).collect();
                for &q in &members {
                    let others = (0..n).filter(|&j| label[j] != a).map(|j| (j, label[j]));
                    if let Some((b, p)) = judge(q, others, places, score, model, gate) {
                        votes[b] += 1;
                        sum += p;
                    } else {
                        sum += 1.0;
                    }
                }
                let (b, &v) = votes
                    .iter()
                    .enumerate()
                    .max_by(|x, y| x.1.cmp(y.1).then(y.0.cmp(&x.0)))
                    .unwrap_or((0, &0));
                if sum / size as f64 <= cfg.threshold && 2 * v > size {
                    merged = Some((a, b));
                    break;
                }
            }
            let Some((a, b)) = merged else { break };
            for l in &mut label {
                if *l == a {
                    *l = b;
                }
            }
            merges += 1;
        }
    }
    // Renumber in order of first appearance.
    let mut map = vec![usize::MAX; places];
    let mut next = 0;
    for l in &mut label {
        if map[*l] == usize::MAX {
            map[*l] = next;
            next += 1;
        }
        *l = map[*l];
    }
    Ok(Discovery { assignment: label, places: next, p_unknown, merges })
}

/// The contingency table of two labelings of the same items, with row and column sums.
fn contingency(a: &[usize], b: &[usize]) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>) {
    let ka = a.iter().max().map_or(0, |m| m + 1);
    let kb = b.iter().max().map_or(0, |m| m + 1);
    let mut t = vec![vec![0.0; kb]; ka];
    for (&x, &y) in a.iter().zip(b) {
        t[x][y] += 1.0;
    }
    let rows = t.iter().map(|r| r.iter().sum()).collect();
    let cols = (0..kb).map(|j| t.iter().map(|r| r[j]).sum()).collect();
    (t, rows, cols)
}

/// The adjusted Rand index of two labelings of the same items (Hubert and Arabie): 1 for the same
/// partition, about 0 for chance. 1 when both put everything in one group or every item alone.
pub fn adjusted_rand_index(truth: &[usize], found: &[usize]) -> f64 {
    let pairs = |x: f64| x * (x - 1.0) / 2.0;
    let (t, rows, cols) = contingency(truth, found);
    let n = truth.len() as f64;
    let index: f64 = t.iter().flatten().map(|&c| pairs(c)).sum();
    let (sa, sb): (f64, f64) = (rows.iter().map(|&x| pairs(x)).sum(), cols.iter().map(|&x| pairs(x)).sum());
    let expected = sa * sb / pairs(n).max(1.0);
    let max = (sa + sb) / 2.0;
    if (max - expected).abs() < 1e-12 {
        return 1.0;
    }
    (index - expected) / (max - expected)
}

/// The normalised mutual information of two labelings (arithmetic-mean normalisation, as
/// scikit-learn's default): 1 for the same partition, 0 for independent ones; 1 when both are a single
/// group.
pub fn normalized_mutual_information(truth: &[usize], found: &[usize]) -> f64 {
    let (t, rows, cols) = contingency(truth, found);
    let n = truth.len() as f64;
    let h = |v: &[f64]| -> f64 { v.iter().filter(|&&x| x > 0.0).map(|&x| -(x / n) * (x / n).ln()).sum() };
    let (ha, hb) = (h(&rows), h(&cols));
    let mut mi = 0.0;
    for (i, r) in t.iter().enumerate() {
        for (j, &c) in r.iter().enumerate() {
            if c > 0.0 {
                mi += c / n * (c * n / (rows[i] * cols[j])).ln();
            }
        }
    }
    let denom = (ha + hb) / 2.0;
    if denom <= 0.0 {
        return 1.0;
    }
    (mi / denom).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_scores_by_hand() {
        assert_eq!(adjusted_rand_index(&[0, 0, 1, 1], &[2, 2, 0, 0]), 1.0);
        assert_eq!(normalized_mutual_information(&[0, 0, 1, 1], &[1, 1, 0, 0]), 1.0);
        // truth {0,1},{2,3}; found {0},{1,2,3}: index 1, sums 2 and 3, expected 1, max 2.5.
        let ari = adjusted_rand_index(&[0, 0, 1, 1], &[0, 1, 1, 1]);
        assert!((ari - (1.0 - 1.0) / (2.5 - 1.0)).abs() < 1e-12, "{ari}");
        // Independent labelings: no information.
        assert!(normalized_mutual_information(&[0, 0, 1, 1], &[0, 1, 0, 1]).abs() < 1e-12);
        assert!(adjusted_rand_index(&[0, 0, 1, 1], &[0, 1, 0, 1]) < 0.0);
    }

    fn model() -> OpenSet {
        let s = |x: f64, unknown| OpenSetSample {
            features: Evidence { similarity: x, runner_up: 0.0, support: x }.features(),
            unknown,
        };
        let samples: Vec<OpenSetSample> =
            (0..10).flat_map(|k| [s(0.7 + 0.02 * k as f64, false), s(0.2 + 0.02 * k as f64, true)]).collect();
        OpenSet::fit(&discovery_samples(&samples), 0.5).unwrap_or_else(|e| panic!("{e}"))
    }

    /// A synthetic tour of well-separated places (with scores that vary): found exactly.
    #[test]
    fn well_separated_places_are_found_exactly() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let truth: Vec<usize> = (0..60).map(|_| rng.random_range(0..7)).collect();
        let noise: Vec<f64> = (0..60 * 60).map(|_| rng.random::<f64>()).collect();
        let score = |i: usize, j: usize| {
            if i == j {
                100.0
            } else if truth[i] == truth[j] {
                80.0 + 15.0 * noise[i * 60 + j]
            } else {
                10.0 + 25.0 * noise[i * 60 + j]
            }
        };
        let d = discover(60, score, &model(), &DiscoveryConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(d.places, truth.iter().collect::<std::collections::BTreeSet<_>>().len());
        assert_eq!(adjusted_rand_index(&truth, &d.assignment), 1.0);
        assert_eq!(d.merges, 0);
    }

    /// A place split on its first visits (its grids match each other poorly at first) is joined again
    /// by the merge pass.
    #[test]
    fn merge_pass_joins_a_split_place() {
        // Grids 0 and 1 are one place that match each other weakly; grids 2..6 match both well.
        let truth = [0, 0, 0, 0, 0, 0, 1, 1];
        let score = |i: usize, j: usize| -> f64 {
            if i == j {
                100.0
            } else if truth[i] != truth[j] {
                15.0
            } else if (i, j) == (0, 1) || (i, j) == (1, 0) {
                30.0
            } else {
                90.0
            }
        };
        let plain = DiscoveryConfig { merge: false, ..DiscoveryConfig::default() };
        let d = discover(8, score, &model(), &plain).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(d.places, 3, "{:?}", d.assignment);
        let m = discover(8, score, &model(), &DiscoveryConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(m.assignment, vec![0, 0, 0, 0, 0, 0, 1, 1]);
        assert_eq!(m.merges, 1);
    }

    #[test]
    fn short_tours_are_refused() {
        assert!(discover(1, |_, _| 1.0, &model(), &DiscoveryConfig::default()).is_err());
        assert!(discover(0, |_, _| 1.0, &model(), &DiscoveryConfig::default()).is_err());
    }
}
