// One file: the real-log study's measures (curve, route filters, stays, open set, discovery) share its
// leave-one-visit-out libraries and the route's observations; a sixth of it is tests.
//! Place recognition on a real log labelled with its plan's rooms (`experiment real-log`): replayed
//! from a score matrix of the log's cases, every case a short local look cut from one room visit
//! (`plantruth::labelling`).
//!
//! - *Leave one visit out*: a case is recognised against the cases of every other visit (of its room
//!   and of all the others), never its own visit's, which would be near-duplicates. A room seen in one
//!   visit only cannot be recognised: its cases are the open-set study's unknown places.
//! - Against the number of stored grids per room: `k` cases of each room (of the other visits, spread
//!   evenly over them in log order).
//! - Along the real route: the cases in log order, each step recognised as above, through the filters
//!   of the tours module (the plan's doorway graph, a stay probability from the route's mean visit
//!   length, the odometry-aided filter with simulated drift on the corrected poses).
//! - Open set: P(unknown) of each case, leave one room out (the model fitted on the other rooms'
//!   cases), AUROC with the single-visit rooms' cases positive. Discovery: the whole route in log
//!   order, unlabelled, with each of the caller's models (fitted on another log, or on this one's
//!   labels).

use super::placemaps::RouteMaps;
use super::tours::{
    noisy_odometry, observe, place_scores, run_methods, run_place_map_methods, Method, StepInput,
};
use super::{mean_se, run_rng, ScoreMatrix};
use crate::error::{invalid, Result};
use crate::openset::OnlineNew;
use placelib::decision::Rule;
use placelib::discovery::{
    adjusted_rand_index, discover, discover_route, normalized_mutual_information, DiscoveryConfig, Route,
};
use placelib::filter::{
    most_probable, room_scales_m, Calibration, HeldOut, Observation, OdometryModel, PlaceFilter, Transitions,
};
use placelib::openset::{auroc, matrix_evidence, OpenSet, OpenSetSample, DEFAULT_PRIOR_UNKNOWN};
use serde::{Deserialize, Serialize};

/// Random stream of the route's simulated odometry drift.
pub const ROUTE_STREAM: u64 = 0x524f_5554;

/// The protocol's knobs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealLogConfig {
    /// Stored cases per room for the curve (each capped at what the other visits hold); the full
    /// library is always added.
    pub stored_per_room: Vec<usize>,
    /// The filters' probability of a jump to any place (a short visit between two cases gives none).
    pub leak: f64,
    /// Odometry drift simulated on the corrected poses, and the filter's model of it.
    pub odometry: OdometryModel,
    /// Seed of the drift.
    pub seed: u64,
}

impl Default for RealLogConfig {
    fn default() -> Self {
        Self { stored_per_room: vec![1, 2, 4, 8], leak: 0.02, odometry: OdometryModel::default(), seed: 1 }
    }
}

/// One point of the curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredAccuracy {
    /// Stored cases per room (`None`: all the other visits hold).
    pub per_room: Option<usize>,
    /// Mean stored cases per room over the queries' libraries.
    pub mean_stored: f64,
    /// Top-1 and top-5 accuracy of the queries of revisited rooms.
    pub top1: f64,
    /// Top-5.
    pub top5: f64,
    /// Standard error of top-1.
    pub top1_se: f64,
}

/// One method along the real route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RouteAccuracy {
    /// The method.
    pub method: Method,
    /// Accuracy over the route's steps in revisited rooms.
    pub accuracy: f64,
}

/// What the study measured on one log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealLogResult {
    /// Cases.
    pub cases: usize,
    /// Visits with at least one case.
    pub visits: usize,
    /// Rooms with cases, and of them those with cases in two visits or more.
    pub rooms: usize,
    /// Rooms revisited.
    pub revisited: usize,
    /// Queries of revisited rooms (the closed-set queries).
    pub known_queries: usize,
    /// The curve, the full library last.
    pub curve: Vec<StoredAccuracy>,
    /// Every method along the route.
    pub route: Vec<RouteAccuracy>,
    /// The filter's stay probability (from the mean visit length in cases).
    pub filter_stay: f64,
    /// Per case in route order: (truth known, sensing right, odometry-aided filter right).
    pub per_case: Vec<(bool, bool, bool)>,
    /// Localisation error of right answers (the best grid of the right room), metres: median, mean.
    pub localisation_median_m: f64,
    /// Mean.
    pub localisation_mean_m: f64,
    /// Open set: AUROC of P(unknown), single-visit rooms' cases positive (`NaN` without both kinds).
    pub open_set_auroc: f64,
    /// Unknown and known queries of the open-set study.
    pub open_set_queries: [usize; 2],
    /// Discovery on the route, one entry per model given.
    pub discovery: Vec<RouteDiscovery>,
    /// The filters' accuracy along the route under each choice of stay probability (empty without
    /// the cases' free floor areas).
    pub stay_choices: Vec<StayChoice>,
}

/// The filters along the route under one choice of the stay probability.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StayChoice {
    /// Which: `route` (1 - visits / cases, from the route's labels: what a user cannot know), `fixed`
    /// (the tracker's default when it has no distance), `odometry` (exp(-d / l) from the distance
    /// moved and each room's scale from its cases' free floor area).
    pub stay: String,
    /// The stay probability, or for `odometry` the mean over the route's steps of the true room's stay.
    pub mean_stay: f64,
    /// HMM filter accuracy over the known queries.
    pub hmm: f64,
    /// Odometry-aided filter accuracy (`NaN` without poses).
    pub odometry_aided: f64,
}

/// The fixed stay the route tracker takes where no distance is known
/// (`placelib::runtime::TrackerConfig`'s default).
pub const FIXED_STAY: f64 = 0.05;

/// Discovery along the route with one model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RouteDiscovery {
    /// Which model (the caller's name).
    pub model: String,
    /// Adjusted Rand index against the rooms.
    pub ari: f64,
    /// Normalised mutual information.
    pub nmi: f64,
    /// Places found.
    pub found: usize,
    /// Discovered along the route (each case's start in the log's frame as the odometry,
    /// [`placelib::discovery::discover_route`]); else from the grids alone.
    #[serde(default)]
    pub along_route: bool,
    /// The online answers (first visits called new, revisits called known).
    pub online: OnlineNew,
}

/// The HMM and odometry-aided filters along the route with the route's own stay, the fixed one and the
/// stay from the distance moved ([`StayChoice`]).
#[allow(clippy::too_many_arguments)]
fn compare_stays(
    m: &ScoreMatrix,
    steps: &[StepInput],
    route: &Transitions,
    free_areas_m2: &[f64],
    route_stay: f64,
    adjacency: &[(usize, usize)],
    known: &[bool],
    cfg: &RealLogConfig,
) -> Result<Vec<StayChoice>> {
    let k = m.places.len();
    let fixed = Transitions::new(k, adjacency, FIXED_STAY, cfg.leak)?;
    let scales = room_scales_m(k, m.labels.iter().copied().zip(free_areas_m2.iter().copied()))
        .ok_or_else(|| invalid("free areas", "none", "no case has free floor"))?;
    let by_distance = fixed.clone().with_room_scales(scales)?;
    let obs: Vec<Observation> = steps.iter().map(|s| s.observation.clone()).collect();
    // The HMM: no positions, the odometry kept for the distance.
    let hmm_obs: Vec<Observation> =
        obs.iter().map(|o| Observation { position_by_place: None, ..o.clone() }).collect();
    let has_poses = obs.iter().all(|o| o.position_by_place.is_some() && o.odometry_m.is_some());
    let accuracy = |t: &Transitions, obs: &[Observation], odo: Option<OdometryModel>| {
        let mut f = PlaceFilter::new(t.clone(), odo);
        let right: Vec<f64> = obs
            .iter()
            .enumerate()
            .map(|(q, o)| (q, most_probable(f.update(o)) == m.labels[q]))
            .filter(|&(q, _)| known[q])
            .map(|(_, ok)| f64::from(u8::from(ok)))
            .collect();
        mean_se(&right).0
    };
    let moved: Vec<f64> = obs
        .windows(2)
        .filter_map(|w| {
            Some((w[1].odometry_m?[0] - w[0].odometry_m?[0]).hypot(w[1].odometry_m?[1] - w[0].odometry_m?[1]))
        })
        .collect();
    let mean_odometry_stay = if moved.is_empty() {
        f64::NAN
    } else {
        (1..m.n.min(moved.len() + 1))
            .map(|q| by_distance.stay_after(m.labels[q - 1], Some(moved[q - 1])))
            .sum::<f64>()
            / moved.len() as f64
    };
    Ok([
        ("route", route, route_stay),
        ("fixed", &fixed, FIXED_STAY),
        ("odometry", &by_distance, mean_odometry_stay),
    ]
    .into_iter()
    .map(|(name, t, mean_stay)| StayChoice {
        stay: name.into(),
        mean_stay,
        hmm: accuracy(t, &hmm_obs, None),
        odometry_aided: if has_poses { accuracy(t, &obs, Some(cfg.odometry)) } else { f64::NAN },
    })
    .collect())
}

/// Checks the layout: `visits[i]` is case `i`'s visit, cases in route order, every visit of one room.
fn check(m: &ScoreMatrix, visits: &[usize]) -> Result<()> {
    if visits.len() != m.n || m.n < 2 {
        return Err(invalid("cases", m.n, "need a visit per case and at least two cases"));
    }
    if visits.windows(2).any(|w| w[1] < w[0]) {
        return Err(invalid("visits", "out of order", "cases must come in route order"));
    }
    for i in 1..m.n {
        if visits[i] == visits[i - 1] && m.labels[i] != m.labels[i - 1] {
            return Err(invalid("visit", visits[i], "spans two rooms"));
        }
    }
    Ok(())
}

/// The library of query `q`: every case outside its visit.
fn library_of(visits: &[usize], q: usize) -> Vec<usize> {
    (0..visits.len()).filter(|&j| visits[j] != visits[q]).collect()
}

/// Up to `k` cases of every room from `library`, spread evenly over each room's list.
fn capped(m: &ScoreMatrix, library: &[usize], k: usize) -> Vec<usize> {
    let mut out = Vec::new();
    for p in 0..m.places.len() {
        let own: Vec<usize> = library.iter().copied().filter(|&j| m.labels[j] == p).collect();
        if own.len() <= k {
            out.extend(own);
        } else {
            out.extend((0..k).map(|i| own[i * own.len() / k]));
        }
    }
    out.sort_unstable();
    out
}

/// Open-set samples of `queries` with libraries outside each query's visit: known against the library
/// (when its room has cases there), unknown against the library without its room.
pub fn route_samples(m: &ScoreMatrix, visits: &[usize], queries: &[usize]) -> Vec<OpenSetSample> {
    let mut out = Vec::new();
    for &q in queries {
        let lib = library_of(visits, q);
        let own = m.labels[q];
        if lib.iter().any(|&j| m.labels[j] == own) {
            if let Some((_, e)) = matrix_evidence(m, q, lib.iter().copied()) {
                out.push(OpenSetSample { features: e.features(), unknown: false });
            }
        }
        if let Some((_, e)) = matrix_evidence(m, q, lib.iter().copied().filter(|&j| m.labels[j] != own)) {
            out.push(OpenSetSample { features: e.features(), unknown: true });
        }
    }
    out
}

/// Runs the study. `m`: the cases' score matrix (labels = rooms, `start_in_world` = each case's start
/// in the log's frame, for localisation and odometry); `visits`: each case's visit; `adjacency`: the
/// plan's doorway graph; `discovery_models`: the open-set models discovery runs with, named.
#[allow(clippy::too_many_arguments)]
pub fn real_log_study(
    m: &ScoreMatrix,
    visits: &[usize],
    adjacency: &[(usize, usize)],
    discovery_models: &[(&str, &OpenSet)],
    free_areas_m2: &[f64],
    place_maps: Option<&RouteMaps>,
    cfg: &RealLogConfig,
) -> Result<RealLogResult> {
    check(m, visits)?;
    if !free_areas_m2.is_empty() && free_areas_m2.len() != m.n {
        return Err(invalid("free areas", free_areas_m2.len(), format!("need one per case ({})", m.n)));
    }
    cfg.odometry.validate()?;
    let n = m.n;
    let k = m.places.len();
    let known: Vec<bool> =
        (0..n).map(|q| library_of(visits, q).iter().any(|&j| m.labels[j] == m.labels[q])).collect();
    let rooms: std::collections::BTreeSet<usize> = m.labels.iter().copied().collect();
    let revisited = rooms.iter().filter(|&&p| (0..n).any(|q| m.labels[q] == p && known[q])).count();
    let visit_count = {
        let mut v: Vec<usize> = visits.to_vec();
        v.dedup();
        v.len()
    };
    // The curve.
    let mut curve = Vec::new();
    let mut caps: Vec<Option<usize>> = cfg.stored_per_room.iter().map(|&c| Some(c)).collect();
    caps.push(None);
    let mut loc = Vec::new();
    for cap in caps {
        let (mut top1, mut top5, mut stored) = (Vec::new(), Vec::new(), Vec::new());
        for q in (0..n).filter(|&q| known[q]) {
            let lib = library_of(visits, q);
            let lib = match cap {
                Some(c) => capped(m, &lib, c),
                None => lib,
            };
            let (scores, best, _) = place_scores(m, q, &lib, Rule::BestMatch);
            let truth = m.labels[q];
            let mut order: Vec<usize> = (0..k).filter(|&p| scores[p].is_finite()).collect();
            order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            let rank = order.iter().position(|&p| p == truth);
            top1.push(f64::from(u8::from(rank == Some(0))));
            top5.push(f64::from(u8::from(rank.is_some_and(|r| r < 5))));
            stored.push(lib.iter().filter(|&&j| m.labels[j] == truth).count() as f64);
            if cap.is_none() && rank == Some(0) {
                if let Some(e) = best[truth].first().and_then(|&j| m.position_error_m(q, j)) {
                    loc.push(e);
                }
            }
        }
        let (t1, se, _) = mean_se(&top1);
        curve.push(StoredAccuracy {
            per_room: cap,
            mean_stored: mean_se(&stored).0,
            top1: t1,
            top5: mean_se(&top5).0,
            top1_se: se,
        });
    }
    loc.sort_by(f64::total_cmp);
    let localisation_median_m = if loc.is_empty() { f64::NAN } else { loc[loc.len() / 2] };
    let localisation_mean_m =
        if loc.is_empty() { f64::NAN } else { loc.iter().sum::<f64>() / loc.len() as f64 };

    // Along the route.
    let held: Vec<HeldOut> = (0..n)
        .filter(|&q| known[q])
        .map(|q| HeldOut {
            truth: m.labels[q],
            scores: place_scores(m, q, &library_of(visits, q), Rule::BestMatch).0,
        })
        .collect();
    let cal = Calibration::fit(k, &held)?;
    let filter_stay = 1.0 - visit_count as f64 / n as f64;
    let transitions = Transitions::new(k, adjacency, filter_stay.clamp(0.0, 0.99), cfg.leak)?;
    let odometry: Vec<Option<[f64; 2]>> = match &m.start_in_world {
        Some(poses) => {
            let truth: Vec<[f64; 2]> = poses.iter().map(|p| [p.x_m, p.y_m]).collect();
            let mut rng = run_rng(cfg.seed, ROUTE_STREAM, 0);
            noisy_odometry(&truth, &cfg.odometry, &mut rng).into_iter().map(Some).collect()
        }
        None => vec![None; n],
    };
    let steps: Vec<StepInput> =
        (0..n).map(|q| observe(m, q, &library_of(visits, q), Rule::BestMatch, &cal, odometry[q])).collect();
    // The paper's scheme needs counted transitions; along one real route there are none to count
    // apart from the route itself, so it takes the filter's.
    let paper = transitions.matrix();
    let mut posts = run_methods(&steps, &transitions, &paper, &cfg.odometry);
    if let Some(maps) = place_maps {
        if maps.rooms != k || maps.similarities.len() != n * k {
            return Err(invalid("route place maps", maps.rooms, format!("need {n} cases x {k} rooms")));
        }
        // Calibrated as the grids' observations are: on the known cases' leave-one-visit-out matches.
        let held: Vec<HeldOut> = (0..n)
            .filter(|&q| known[q])
            .map(|q| HeldOut { truth: m.labels[q], scores: maps.similarities_of(q).to_vec() })
            .collect();
        let map_cal = Calibration::fit(k, &held)?;
        let obs: Vec<Observation> = (0..n)
            .map(|q| Observation {
                likelihood: map_cal.likelihood(maps.similarities_of(q)),
                position_by_place: m.start_in_world.as_ref().map(|_| maps.positions_of(q)),
                odometry_m: odometry[q],
            })
            .collect();
        for (mi, post) in run_place_map_methods(&obs, &transitions, &cfg.odometry).into_iter().enumerate() {
            if post.is_some() {
                posts[mi] = post;
            }
        }
    }
    let mut route = Vec::new();
    let mut right_of = vec![vec![false; n]; Method::ALL.len()];
    for (mi, post) in posts.iter().enumerate() {
        let Some(post) = post else { continue };
        let mut v = Vec::new();
        for (q, p) in post.iter().enumerate() {
            let ok = most_probable(p) == m.labels[q];
            right_of[mi][q] = ok;
            if known[q] {
                v.push(f64::from(u8::from(ok)));
            }
        }
        route.push(RouteAccuracy { method: Method::ALL[mi], accuracy: mean_se(&v).0 });
    }
    let stay_choices = if free_areas_m2.is_empty() {
        Vec::new()
    } else {
        compare_stays(m, &steps, &transitions, free_areas_m2, filter_stay, adjacency, &known, cfg)?
    };
    let idx = |meth: Method| Method::ALL.iter().position(|&x| x == meth).unwrap_or(0);
    let best_filter =
        if posts[idx(Method::Odometry)].is_some() { idx(Method::Odometry) } else { idx(Method::Hmm) };
    let per_case =
        (0..n).map(|q| (known[q], right_of[idx(Method::Sensing)][q], right_of[best_filter][q])).collect();

    // Open set, leave one room out.
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    for &room in &rooms {
        let train: Vec<usize> = (0..n).filter(|&q| m.labels[q] != room).collect();
        let samples = route_samples(m, visits, &train);
        if !samples.iter().any(|s| s.unknown) || !samples.iter().any(|s| !s.unknown) {
            continue;
        }
        let model = OpenSet::fit(&samples, DEFAULT_PRIOR_UNKNOWN)?;
        for q in (0..n).filter(|&q| m.labels[q] == room) {
            let Some((_, e)) = matrix_evidence(m, q, library_of(visits, q).into_iter()) else { continue };
            let p = model.probability_unknown(&e);
            if known[q] {
                neg.push(p);
            } else {
                pos.push(p);
            }
        }
    }
    let route_m: Option<Vec<[f64; 2]>> =
        m.start_in_world.as_ref().map(|p| p.iter().map(|p| [p.x_m, p.y_m]).collect());
    let dcfg = DiscoveryConfig::default();
    let mut discovery = Vec::new();
    for (name, model) in discovery_models {
        let score = |i: usize, j: usize| m.score(i, j);
        let mut runs = vec![(false, discover(n, score, model, &dcfg)?)];
        if let Some(odometry_m) = &route_m {
            let route = Route {
                odometry_m,
                travelled_m: &[],
                extents_m: m.extents_m.as_deref().unwrap_or(&[]),
                model: cfg.odometry,
            };
            let offset = |i: usize, j: usize| m.offsets_m[i * n + j];
            runs.push((true, discover_route(n, score, offset, &route, model, &dcfg)?));
        }
        for (along_route, d) in runs {
            discovery.push(RouteDiscovery {
                model: name.to_string(),
                ari: adjusted_rand_index(&m.labels, &d.assignment),
                nmi: normalized_mutual_information(&m.labels, &d.assignment),
                found: d.places,
                along_route,
                online: OnlineNew::score(&m.labels, &d.p_unknown, dcfg.threshold),
            });
        }
    }
    Ok(RealLogResult {
        cases: n,
        visits: visit_count,
        rooms: rooms.len(),
        revisited,
        known_queries: known.iter().filter(|&&b| b).count(),
        curve,
        route,
        filter_stay,
        per_case,
        localisation_median_m,
        localisation_mean_m,
        open_set_auroc: auroc(&pos, &neg),
        open_set_queries: [pos.len(), neg.len()],
        discovery,
        stay_choices,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ScoreMatrix;

    /// Rooms 0 and 1 in two visits of two cases each, room 2 in one visit. Cases of one visit score
    /// 100 together (near-duplicates), of one room's other visit 50, of other rooms 10; case 0 meets
    /// room 1's cases at 60.
    fn matrix() -> (ScoreMatrix, Vec<usize>) {
        let labels = vec![0, 0, 0, 0, 1, 1, 1, 1, 2, 2];
        let visits = vec![0, 0, 1, 1, 2, 2, 3, 3, 4, 4];
        let n = labels.len();
        let mut scores = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                scores[i * n + j] = if i == j || visits[i] == visits[j] {
                    100.0
                } else if labels[i] == labels[j] {
                    50.0
                } else if i == 0 && labels[j] == 1 {
                    60.0
                } else {
                    10.0
                };
            }
        }
        let m = ScoreMatrix {
            n,
            labels,
            places: (0..3).map(|p| format!("room-{p}")).collect(),
            scores,
            overlaps: vec![1; n * n],
            offsets_m: vec![[0.0; 2]; n * n],
            start_in_world: None,
            extents_m: None,
        };
        (m, visits)
    }

    #[test]
    fn a_case_is_never_matched_within_its_own_visit() {
        let (m, visits) = matrix();
        let r = real_log_study(&m, &visits, &[(0, 1), (1, 2)], &[], &[], None, &RealLogConfig::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((r.cases, r.visits, r.rooms, r.revisited, r.known_queries), (10, 5, 3, 2, 8));
        assert!(r.stay_choices.is_empty());
        // With the cases' floor areas the three stays are compared; the route's stay is the main HMM's,
        // and without poses the stay from odometry never knows a distance: it is the fixed one.
        let areas = vec![16.0; m.n];
        let r2 = real_log_study(&m, &visits, &[(0, 1), (1, 2)], &[], &areas, None, &RealLogConfig::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let names: Vec<&str> = r2.stay_choices.iter().map(|c| c.stay.as_str()).collect();
        assert_eq!(names, ["route", "fixed", "odometry"]);
        let hmm = r2.route.iter().find(|a| a.method == Method::Hmm).map_or(f64::NAN, |a| a.accuracy);
        assert_eq!(r2.stay_choices[0].hmm, hmm);
        assert_eq!(r2.stay_choices[1].hmm, r2.stay_choices[2].hmm);
        assert!(r2.stay_choices.iter().all(|c| c.odometry_aided.is_nan()));
        assert!(real_log_study(
            &m,
            &visits,
            &[(0, 1), (1, 2)],
            &[],
            &areas[1..],
            None,
            &RealLogConfig::default()
        )
        .is_err());
        // Case 0 goes to room 1 (60 over its room's other visit, 50); its own visit's 100 is never seen.
        let full = r.curve.last().unwrap_or_else(|| panic!("no curve"));
        assert_eq!(full.per_room, None);
        assert!((full.top1 - 7.0 / 8.0).abs() < 1e-12, "{full:?}");
        assert_eq!(full.top5, 1.0);
        assert_eq!(
            r.per_case.iter().map(|c| c.0).collect::<Vec<_>>(),
            [true; 8].iter().copied().chain([false, false]).collect::<Vec<_>>()
        );
        assert!(!r.per_case[0].1 && r.per_case[1..8].iter().all(|c| c.1), "{:?}", r.per_case);
        // One stored case a room: the library still never holds the query's own visit.
        assert_eq!(r.curve[0].per_room, Some(1));
        assert_eq!(r.curve[0].mean_stored, 1.0);
        assert!(check(&m, &[0, 0, 1, 1, 2, 2, 3, 3, 4, 3]).is_err(), "a visit out of order");
        assert!(check(&m, &[0, 0, 0, 1, 2, 2, 3, 3, 4, 4]).is_ok());
        let mut two = visits.clone();
        two[4] = 1;
        assert!(check(&m, &two).is_err(), "visit 1 spans rooms 0 and 1");
    }
}
