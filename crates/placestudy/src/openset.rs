// One file: the open-set and discovery studies replay the same score-matrix layout and share its
// checks and the hand-made matrices of their tests.
//! The open-set study and the discovery study, replayed from a building's score matrix (grids in place
//! order, `cases` per place, the first `stored` of every place the library; see [`super::building`]).
//!
//! **Open set.** The places are split into `folds` folds by index (`p % folds`); in turn each fold's
//! places are held out of the library. The model is fitted on the library alone
//! ([`placelib::openset::held_out_samples`] over its stored grids, with the held-out fraction as the prior);
//! every test case of every place is then a query: of a known place, or of a held-out one. Pooled over
//! the folds: the AUROC of `P(unknown)` for held-out against known queries, the ROC curve, the
//! accuracy-coverage curve on known queries, the accuracy on known queries with and without "unknown"
//! answers, the fraction of held-out queries answered "unknown", and the reliability of `P(unknown)`.
//!
//! **Discovery.** A walk through the doorways ([`discovery_walk`]) stops `visits` times in each place
//! (case `v` at its `v`-th stop); [`placelib::discovery::discover`] forms places from the unlabelled
//! grids with a model fitted on other buildings' libraries, [`placelib::discovery::discover_route`]
//! the same along the walk's odometry, and each partition is scored against the true places.

use super::{run_rng, ScoreMatrix};
use crate::error::{invalid, Result};
use crate::stats::{calibration_error, ReliabilityBin};
use crate::tours::{components, neighbour_lists, noisy_odometry};
use placelib::decision::{Match, Rule, Tally};
use placelib::discovery::{
    adjusted_rand_index, discover, discover_route, normalized_mutual_information, DiscoveryConfig, Route,
};
use placelib::filter::OdometryModel;
use placelib::openset::{
    accuracy_coverage, answers_unknown, auroc, held_out_samples, matrix_evidence, roc_curve, OpenSet,
    OpenSetSample,
};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Folds of places held out in turn.
pub const OPEN_SET_FOLDS: usize = 3;

/// The open-set study's results for one grid set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenSetResult {
    /// Queries of known places and of held-out places, over all folds.
    pub queries: [usize; 2],
    /// Calibration samples, over all folds.
    pub samples: usize,
    /// AUROC of `P(unknown)`, held-out queries positive.
    pub auroc: f64,
    /// ROC curve, `(false positive rate, true positive rate)`.
    pub roc: Vec<(f64, f64)>,
    /// Accuracy-coverage on known queries, `(coverage, accuracy)`.
    pub coverage: Vec<(f64, f64)>,
    /// Top-1 accuracy on known queries, never answering "unknown".
    pub closed_accuracy: f64,
    /// Top-1 accuracy on known queries when "unknown" answers are on (an "unknown" answer is wrong).
    pub open_accuracy: f64,
    /// Fraction of held-out queries answered "unknown".
    pub unknown_detected: f64,
    /// Expected calibration error of `P(unknown)` (10 bins) and its reliability bins.
    pub ece: f64,
    /// Reliability of `P(unknown)`: per bin, the fraction of queries of held-out places.
    pub reliability: Vec<ReliabilityBin>,
    /// Each query's `(P(unknown), held out)`, for pooling over grid sets.
    pub predictions: Vec<(f64, bool)>,
}

fn check_layout(m: &ScoreMatrix, cases: usize, stored: usize) -> Result<usize> {
    let k = m.places.len();
    if stored == 0 || stored >= cases || m.n != k * cases || (0..m.n).any(|i| m.labels[i] != i / cases) {
        return Err(invalid(
            "score matrix",
            m.n,
            format!("needs {k} places x {cases} cases in place order, with 1 to {} stored", cases.max(2) - 1),
        ));
    }
    Ok(k)
}

/// Runs the open-set study on a matrix of `places x cases` grids, the first `stored` of each stored.
pub fn open_set_study(m: &ScoreMatrix, cases: usize, stored: usize) -> Result<OpenSetResult> {
    let k = check_layout(m, cases, stored)?;
    let folds = OPEN_SET_FOLDS.min(k);
    if k < 3 {
        return Err(invalid("places", k, "the open-set study holds places out: needs at least 3"));
    }
    let mut predictions: Vec<(f64, bool)> = Vec::new();
    let mut known: Vec<(f64, bool)> = Vec::new();
    let (mut closed_right, mut open_right, mut detected) = (0usize, 0usize, 0usize);
    let mut samples = 0;
    for fold in 0..folds {
        let held = |p: usize| p % folds == fold;
        let library: Vec<usize> = (0..m.n).filter(|&i| i % cases < stored && !held(m.labels[i])).collect();
        let train = held_out_samples(m, &library, &library);
        samples += train.len();
        let prior = (0..k).filter(|&p| held(p)).count() as f64 / k as f64;
        let model = OpenSet::fit(&train, prior)?;
        for q in (0..m.n).filter(|&i| i % cases >= stored) {
            let truth = m.labels[q];
            let Some((_, e)) = matrix_evidence(m, q, library.iter().copied()) else { continue };
            let p_unknown = model.probability_unknown(&e);
            let mut t = Tally::new(k, Rule::BestMatch);
            for &j in &library {
                t.add(Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] });
            }
            let answer = t.predicted();
            let unknown_answer = answers_unknown(p_unknown);
            predictions.push((p_unknown, held(truth)));
            if held(truth) {
                detected += usize::from(unknown_answer);
            } else {
                let right = answer == Some(truth);
                known.push((p_unknown, right));
                closed_right += usize::from(right);
                open_right += usize::from(right && !unknown_answer);
            }
        }
    }
    let pos: Vec<f64> = predictions.iter().filter(|p| p.1).map(|p| p.0).collect();
    let neg: Vec<f64> = predictions.iter().filter(|p| !p.1).map(|p| p.0).collect();
    let (ece, reliability) = calibration_error(&predictions, 10);
    let nk = known.len().max(1) as f64;
    Ok(OpenSetResult {
        queries: [neg.len(), pos.len()],
        samples,
        auroc: auroc(&pos, &neg),
        roc: roc_curve(&pos, &neg),
        coverage: accuracy_coverage(&known),
        closed_accuracy: closed_right as f64 / nk,
        open_accuracy: open_right as f64 / nk,
        unknown_detected: detected as f64 / pos.len().max(1) as f64,
        ece,
        reliability,
        predictions,
    })
}

/// The open-set samples of a building's libraries of the first `s` cases of every place, for every `s`
/// from 2 to `stored`, for a model another building uses in discovery (where a place has few grids
/// at first).
pub fn library_samples(m: &ScoreMatrix, cases: usize, stored: usize) -> Result<Vec<OpenSetSample>> {
    check_layout(m, cases, stored)?;
    let mut out = Vec::new();
    for s in 2..=stored.max(2).min(cases) {
        let library: Vec<usize> = (0..m.n).filter(|&i| i % cases < s).collect();
        out.extend(held_out_samples(m, &library, &library));
    }
    Ok(out)
}

/// One point of the discovery study: tours that sense every place `visits` times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscoveryPoint {
    /// Visits per place.
    pub visits: usize,
    /// Grids in the tour (its stops).
    pub grids: usize,
    /// Doorways the walk went through.
    pub doorways: usize,
    /// Adjusted Rand index against the true places.
    pub ari: f64,
    /// Normalised mutual information against the true places.
    pub nmi: f64,
    /// Places found.
    pub found: usize,
    /// True places the walk stopped in.
    pub places: usize,
    /// Places joined by the merge pass.
    pub merges: usize,
    /// The online answers: first visits called new, revisits called known.
    pub online: OnlineNew,
    /// The same tour discovered along its route (the odometry between the stops; when the cases have
    /// start poses and the study was given an odometry model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteDiscoveryPoint>,
}

/// Discovery of a tour along its route ([`placelib::discovery::discover_route`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RouteDiscoveryPoint {
    /// Adjusted Rand index against the true places.
    pub ari: f64,
    /// Normalised mutual information against the true places.
    pub nmi: f64,
    /// Places found.
    pub found: usize,
    /// Places joined by the merge pass.
    pub merges: usize,
    /// The online answers.
    pub online: OnlineNew,
}

/// How discovery answered "new place?" as each grid came (its `P(unknown)` above the threshold): the
/// tour's first grid, new by definition, is not counted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnlineNew {
    /// Grids of a place seen for the first time, and of those how many were called new.
    pub first_visits: [usize; 2],
    /// Grids of a place seen before, and of those how many were called known.
    pub revisits: [usize; 2],
}

impl OnlineNew {
    /// The answers of `p_unknown` (one per grid, in tour order) against the true places `truth`.
    pub fn score(truth: &[usize], p_unknown: &[f64], threshold: f64) -> Self {
        let mut seen = std::collections::HashSet::new();
        let (mut first, mut again) = ([0, 0], [0, 0]);
        for (t, (&place, &p)) in truth.iter().zip(p_unknown).enumerate() {
            let fresh = seen.insert(place);
            if t == 0 {
                continue;
            }
            let called_new = p > threshold;
            if fresh {
                first[0] += 1;
                first[1] += usize::from(called_new);
            } else {
                again[0] += 1;
                again[1] += usize::from(!called_new);
            }
        }
        Self { first_visits: first, revisits: again }
    }

    /// Share of first visits called new (`NaN` without any).
    pub fn new_rate(&self) -> f64 {
        self.first_visits[1] as f64 / self.first_visits[0] as f64
    }

    /// Share of revisits called known (`NaN` without any).
    pub fn known_rate(&self) -> f64 {
        self.revisits[1] as f64 / self.revisits[0] as f64
    }
}

/// Random stream of the discovery tours.
pub const DISCOVERY_STREAM: u64 = 0x4449_5343;
/// Random stream of the discovery tours' odometry.
pub const DISCOVERY_ODOMETRY_STREAM: u64 = 0x4449_4F44;

/// Most doorways a discovery walk goes through per stop it needs before it gives up on the rest.
pub const WALK_DOORS_PER_STOP: usize = 200;

/// A discovery walk: where the robot went and where it stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Walk {
    /// The rooms it was in, in order: `(room, stopped)`: it senses a case where it stops and only
    /// passes through the others.
    pub rooms: Vec<(usize, bool)>,
}

/// An exploring robot's walk over the doorway graph: it starts in a random room of the largest
/// connected part and goes through a random door of the room it is in, again and again; it stops and
/// senses wherever the room has had fewer than `visits` stops, and passes through the others. It ends
/// when every room of that part has `visits` stops, or after [`WALK_DOORS_PER_STOP`] doorways per
/// stop it needs. `None` when no room has a door.
pub fn discovery_walk<R: Rng>(
    places: usize,
    adjacency: &[(usize, usize)],
    visits: usize,
    rng: &mut R,
) -> Option<Walk> {
    let part = components(places, adjacency).into_iter().next().filter(|c| c.len() > 1)?;
    let neighbours = neighbour_lists(places, adjacency);
    let mut needs = vec![0usize; places];
    for &p in &part {
        needs[p] = visits;
    }
    let mut left = part.len() * visits;
    let mut here = part[rng.random_range(0..part.len())];
    let mut rooms = Vec::new();
    let mut doors = 0;
    loop {
        let stop = needs[here] > 0;
        if stop {
            needs[here] -= 1;
            left -= 1;
        }
        rooms.push((here, stop));
        if left == 0 || doors >= WALK_DOORS_PER_STOP * part.len() * visits {
            break;
        }
        let n = &neighbours[here];
        here = n[rng.random_range(0..n.len())];
        doors += 1;
    }
    // A walk that gave up ends on its last stop.
    while rooms.last().is_some_and(|r| !r.1) {
        rooms.pop();
    }
    Some(Walk { rooms })
}

/// The discovery study on a matrix of `places x cases` grids: for `visits = 2..=max_visits`, a
/// [`discovery_walk`] over the doorway graph `adjacency` that stops `visits` times in every room (case
/// `v` at its `v`-th stop), discovered with `model` from the grids alone. (One visit a place is left
/// out: against a truth of singletons the adjusted Rand index is 1 or at most 0.) With `odometry` and
/// the cases' start poses, the same walk is also discovered along its route: the robot's odometry
/// over every room it went through (a room passed through at its first case's start), the true
/// displacements blurred by the model ([`crate::tours::noisy_odometry`], its own seeded stream), the
/// registrations' offsets the matrix's. Rooms outside the graph's largest connected part are never
/// visited; the scores count the stops.
#[allow(clippy::too_many_arguments)]
pub fn discovery_study(
    m: &ScoreMatrix,
    cases: usize,
    max_visits: usize,
    adjacency: &[(usize, usize)],
    model: &OpenSet,
    cfg: &DiscoveryConfig,
    odometry: Option<&OdometryModel>,
    seed: u64,
) -> Result<Vec<DiscoveryPoint>> {
    let k = check_layout(m, cases, 1)?;
    if !(2..=cases).contains(&max_visits) {
        return Err(invalid(
            "visits per place",
            max_visits,
            format!("must be 2 to the cases per place, {cases}"),
        ));
    }
    if let Some(&(a, b)) = adjacency.iter().find(|&&(a, b)| a >= k || b >= k) {
        return Err(invalid("doorway", format!("{a}-{b}"), format!("the matrix has {k} places")));
    }
    (2..=max_visits)
        .map(|visits| {
            let mut rng = run_rng(seed, DISCOVERY_STREAM, visits as u64);
            let walk = discovery_walk(k, adjacency, visits, &mut rng)
                .ok_or_else(|| invalid("doorway graph", adjacency.len(), "no room has a door: no walk"))?;
            let mut stops_made = vec![0usize; k];
            let mut tour = Vec::new();
            let mut stop_at = Vec::new();
            let mut point_of = Vec::with_capacity(walk.rooms.len());
            for (t, &(room, stop)) in walk.rooms.iter().enumerate() {
                if stop {
                    point_of.push(room * cases + stops_made[room]);
                    tour.push(room * cases + stops_made[room]);
                    stop_at.push(t);
                    stops_made[room] += 1;
                } else {
                    point_of.push(room * cases);
                }
            }
            let score = |i: usize, j: usize| m.score(tour[i], tour[j]);
            let d = discover(tour.len(), score, model, cfg)?;
            let truth: Vec<usize> = tour.iter().map(|&i| m.labels[i]).collect();
            let route = match (odometry, &m.start_in_world) {
                (Some(odo), Some(poses)) => {
                    let truth_m: Vec<[f64; 2]> =
                        point_of.iter().map(|&i| [poses[i].x_m, poses[i].y_m]).collect();
                    let mut rng = run_rng(seed, DISCOVERY_ODOMETRY_STREAM, visits as u64);
                    let along = noisy_odometry(&truth_m, odo, &mut rng);
                    let odometry_m: Vec<[f64; 2]> = stop_at.iter().map(|&t| along[t]).collect();
                    // The odometer: the path through the rooms passed on the way.
                    let leg = |t: usize| (along[t][0] - along[t - 1][0]).hypot(along[t][1] - along[t - 1][1]);
                    let travelled_m: Vec<f64> = stop_at
                        .iter()
                        .enumerate()
                        .map(|(s, &t)| if s == 0 { 0.0 } else { (stop_at[s - 1] + 1..=t).map(leg).sum() })
                        .collect();
                    let extents_m: Vec<[f64; 2]> = match &m.extents_m {
                        Some(e) => tour.iter().map(|&i| e[i]).collect(),
                        None => Vec::new(),
                    };
                    let route = Route {
                        odometry_m: &odometry_m,
                        travelled_m: &travelled_m,
                        extents_m: &extents_m,
                        model: *odo,
                    };
                    let offset = |i: usize, j: usize| m.offsets_m[tour[i] * m.n + tour[j]];
                    let r = discover_route(tour.len(), score, offset, &route, model, cfg)?;
                    Some(RouteDiscoveryPoint {
                        ari: adjusted_rand_index(&truth, &r.assignment),
                        nmi: normalized_mutual_information(&truth, &r.assignment),
                        found: r.places,
                        merges: r.merges,
                        online: OnlineNew::score(&truth, &r.p_unknown, cfg.threshold),
                    })
                }
                _ => None,
            };
            let toured: std::collections::BTreeSet<usize> = truth.iter().copied().collect();
            Ok(DiscoveryPoint {
                visits,
                grids: tour.len(),
                doorways: walk.rooms.len() - 1,
                ari: adjusted_rand_index(&truth, &d.assignment),
                nmi: normalized_mutual_information(&truth, &d.assignment),
                found: d.places,
                places: toured.len(),
                merges: d.merges,
                online: OnlineNew::score(&truth, &d.p_unknown, cfg.threshold),
                route,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six places of four cases with scores that tell every place apart, except that place 5 is a copy
    /// of place 4 for the sensor.
    fn matrix() -> ScoreMatrix {
        let (k, cases) = (6, 4);
        let n = k * cases;
        let labels: Vec<usize> = (0..n).map(|i| i / cases).collect();
        let mut scores = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let same = labels[i] == labels[j] || (labels[i] >= 4 && labels[j] >= 4);
                scores[i * n + j] = if i == j {
                    100.0
                } else if same {
                    80.0 + ((i * 7 + j * 3) % 10) as f64
                } else {
                    20.0 + ((i * 5 + j) % 10) as f64
                };
            }
        }
        ScoreMatrix {
            n,
            labels,
            places: (0..k).map(|p| format!("p{p}")).collect(),
            scores,
            overlaps: vec![1; n * n],
            offsets_m: vec![[0.0; 2]; n * n],
            start_in_world: None,
            extents_m: None,
        }
    }

    #[test]
    fn open_set_study_separates_distinct_places() {
        let r = open_set_study(&matrix(), 4, 2).unwrap_or_else(|e| panic!("{e}"));
        // Folds {0, 3}, {1, 4}, {2, 5}: 2 test cases of each of 6 places per fold.
        assert_eq!(r.queries, [24, 12]);
        // Place 4 held out looks like place 5 (and back): those 4 queries look known.
        let pos: Vec<f64> = r.predictions.iter().filter(|p| p.1).map(|p| p.0).collect();
        let high = pos.iter().filter(|&&p| p > 0.5).count();
        assert_eq!(high, 8, "{pos:?}");
        assert_eq!(r.unknown_detected, 8.0 / 12.0);
        assert!(r.auroc > 0.6 && r.auroc < 0.95, "{}", r.auroc);
        // Known places are recognised (4 and 5 are one for the sensor: half of their queries fail).
        assert!(r.closed_accuracy < 1.0 && r.closed_accuracy >= r.open_accuracy);
        assert!(open_set_study(&matrix(), 4, 4).is_err());
    }

    /// The matrix with its places 10 m apart along x, each case standing `c * 0.3` m east of its room's
    /// centre, and registrations that line up the cases of a room (and of the twins 4 and 5, as if one
    /// room) where they stood in it.
    fn matrix_with_poses() -> ScoreMatrix {
        let mut m = matrix();
        let cases = 4;
        let in_room = |i: usize| [(i % cases) as f64 * 0.3, 0.0];
        let poses: Vec<sensorlog::Pose2> = (0..m.n)
            .map(|i| sensorlog::Pose2 {
                x_m: (i / cases) as f64 * 10.0 + in_room(i)[0],
                y_m: 0.0,
                heading_rad: 0.0,
            })
            .collect();
        for i in 0..m.n {
            for j in 0..m.n {
                m.offsets_m[i * m.n + j] = [in_room(i)[0] - in_room(j)[0], 0.0];
            }
        }
        m.start_in_world = Some(poses);
        m
    }

    /// A model fitted on the matrix's own library (places 0 to 3, cases 0 and 1).
    fn fitted(m: &ScoreMatrix) -> OpenSet {
        let samples = library_samples(m, 4, 2).unwrap_or_else(|e| panic!("{e}"));
        OpenSet::fit(&placelib::discovery::discovery_samples(&samples), 0.5).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn discovery_along_the_route_tells_the_twins_apart() {
        let m = matrix_with_poses();
        let model = fitted(&m);
        let cfg = DiscoveryConfig::default();
        let odo = OdometryModel::default();
        // A corridor of doors: 0-1-2-3-4-5.
        let doors: Vec<(usize, usize)> = (0..5).map(|p| (p, p + 1)).collect();
        let points =
            discovery_study(&m, 4, 4, &doors, &model, &cfg, Some(&odo), 3).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(points.iter().map(|p| p.visits).collect::<Vec<_>>(), vec![2, 3, 4]);
        for p in &points {
            assert_eq!(p.grids, 6 * p.visits);
            // The sensor alone joins the twins: five places at best.
            assert!(p.found <= 5 && p.ari < 1.0, "{p:?}");
            // Along the route the twins are two (a revisit after a long detour, whose odometry has
            // drifted by metres, may still start a place of its own).
            let r = p.route.as_ref().unwrap_or_else(|| panic!("no route point"));
            assert!(r.ari >= 0.9 && r.ari > p.ari && (6..=7).contains(&r.found), "{r:?} against {p:?}");
            // Online: every first visit called new (the tour's first grid aside), most revisits known.
            assert_eq!(r.online.first_visits, [5, 5]);
            assert_eq!(r.online.revisits[0], 6 * p.visits - 6);
            assert!(r.online.revisits[1] + 1 >= r.online.revisits[0], "{r:?}");
        }
        // Without poses, no route.
        let blind = discovery_study(&matrix(), 4, 4, &doors, &model, &cfg, Some(&odo), 3)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(blind.iter().all(|p| p.route.is_none()));
        assert!(discovery_study(&m, 4, 1, &doors, &model, &cfg, None, 3).is_err());
        assert!(discovery_study(&m, 4, 4, &[(0, 6)], &model, &cfg, None, 3).is_err());
        assert!(discovery_study(&m, 4, 4, &[], &model, &cfg, None, 3).is_err());
    }

    #[test]
    fn online_answers_are_counted_by_hand() {
        // Places a b a c b; P(unknown) 1, 0.9 (new: right), 0.2 (known: right), 0.4 (called known:
        // wrong), 0.7 (called new: wrong).
        let o = OnlineNew::score(&[0, 1, 0, 2, 1], &[1.0, 0.9, 0.2, 0.4, 0.7], 0.5);
        assert_eq!(o.first_visits, [2, 1]);
        assert_eq!(o.revisits, [2, 1]);
        assert_eq!((o.new_rate(), o.known_rate()), (0.5, 0.5));
    }

    #[test]
    fn the_walk_stops_in_every_room_of_the_largest_part_and_only_goes_through_doors() {
        use rand::SeedableRng;
        // Rooms 0-1-2-3 in a ring with 4 hanging off 3; rooms 5-6 a part of their own; 7 no door.
        let doors = [(0, 1), (1, 2), (2, 3), (3, 0), (3, 4), (5, 6)];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let w = discovery_walk(8, &doors, 3, &mut rng).unwrap_or_else(|| panic!("no walk"));
        let mut stops = [0usize; 8];
        for &(r, stop) in &w.rooms {
            stops[r] += usize::from(stop);
        }
        assert_eq!(stops, [3, 3, 3, 3, 3, 0, 0, 0]);
        for pair in w.rooms.windows(2) {
            let (a, b) = (pair[0].0, pair[1].0);
            assert!(doors.contains(&(a, b)) || doors.contains(&(b, a)), "{a} to {b} without a door");
        }
        assert!(w.rooms.last().is_some_and(|r| r.1), "it ends on a stop");
        assert!(discovery_walk(3, &[], 3, &mut rng).is_none());
    }
}
