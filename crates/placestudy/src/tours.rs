// One file: tours, noisy odometry and every method replayed along them share the replay's per-step state.
//! Tours through a building's doorway graph and recognition along them, replayed from a score matrix.
//!
//! A tour is a random walk over the doorway graph: it starts in a room that has a door, and at each
//! step the robot either stays (probability `stay`, sensing again) or goes through one of the room's
//! doors, each alike. At every step it senses one case: a test grid of the room it is in, drawn at
//! random among the room's test grids. Between steps it measures its displacement by odometry, the
//! true displacement between the two cases' start positions turned by a heading drift and blurred by
//! noise that grows with the distance ([`OdometryModel`] is both the truth's noise and the filter's
//! model). The library holds the stored grids; the calibration is fitted on leave-one-out matches
//! among them only. Methods compared side by side on the same tours: sensing alone (the library's
//! stated probabilities, and the calibrated likelihood), the paper's Markov scheme (`P(C|B)` counted
//! on training tours), the HMM filter and its smoothing, and the odometry-aided filter and its smoothing;
//! with the rooms' place maps ([`crate::placemaps`]) also sensing against the maps and the odometry-aided
//! filter on their observations. Kidnapped tours (their own random stream) carry the robot to a random
//! room halfway and measure every method in the rooms after.

use super::placemaps::PlaceMapTable;
use super::{mean_se, run_rng, ScoreMatrix};
use crate::error::Result;
pub use crate::stats::{calibration_error, ReliabilityBin};
use placelib::decision::{Match, Rule, Tally};
use placelib::filter::{
    best_grids_per_place, most_probable, paper_markov_step, smooth, Calibration, HeldOut, Observation,
    OdometryModel, PlaceFilter, Transitions,
};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// The tour protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TourConfig {
    /// Tours replayed.
    pub tours: usize,
    /// Steps (cases sensed) per tour.
    pub length: usize,
    /// Probability that the robot stays in its room and senses again instead of leaving.
    pub stay: f64,
    /// The filters' stay probability (at least a little even when tours never stay).
    pub filter_stay: f64,
    /// The filters' probability of a jump to any place.
    pub leak: f64,
    /// Training tours from which the paper's scheme counts `P(C|B)`.
    pub training_tours: usize,
    /// Odometry drift of the simulated robot, and the odometry-aided filter's model of it.
    pub odometry: OdometryModel,
    /// Seed.
    pub seed: u64,
}

impl Default for TourConfig {
    fn default() -> Self {
        Self {
            tours: 200,
            length: 10,
            stay: 0.0,
            filter_stay: 0.0,
            leak: 0.01,
            training_tours: 50,
            odometry: OdometryModel::default(),
            seed: 1,
        }
    }
}

/// A recognition method along a tour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Sensing alone, best match, the library's stated probabilities.
    Sensing,
    /// Sensing alone through the calibrated likelihood.
    SensingCalibrated,
    /// The paper's Markov scheme (probabilistic previous place).
    PaperMarkov,
    /// The HMM forward filter.
    Hmm,
    /// Forward-backward smoothing of the finished tour.
    HmmSmoothed,
    /// The odometry-aided forward filter.
    Odometry,
    /// Forward-backward smoothing with odometry.
    OdometrySmoothed,
    /// Sensing alone against the rooms' place maps, calibrated
    /// ([`crate::placemaps`]: footprint similarity, calibrated on held-out stored cases).
    PlaceMaps,
    /// The odometry-aided forward filter on the place maps' observations (one position per room: where
    /// the query lies in the room's map).
    PlaceMapsOdometry,
}

impl Method {
    /// Every method, in the order tables list them.
    pub const ALL: [Method; 9] = [
        Method::Sensing,
        Method::SensingCalibrated,
        Method::PaperMarkov,
        Method::Hmm,
        Method::HmmSmoothed,
        Method::Odometry,
        Method::OdometrySmoothed,
        Method::PlaceMaps,
        Method::PlaceMapsOdometry,
    ];

    /// A name for tables and legends.
    pub fn name(self) -> &'static str {
        match self {
            Method::Sensing => "sensing only",
            Method::SensingCalibrated => "sensing only, calibrated",
            Method::PaperMarkov => "paper's Markov scheme",
            Method::Hmm => "HMM filter",
            Method::HmmSmoothed => "HMM smoothed",
            Method::Odometry => "odometry-aided filter",
            Method::OdometrySmoothed => "odometry-aided smoothed",
            Method::PlaceMaps => "place maps, calibrated",
            Method::PlaceMapsOdometry => "place maps + odometry",
        }
    }

    /// Whether the method needs ground-truth start poses (odometry).
    pub fn needs_poses(self) -> bool {
        matches!(self, Method::Odometry | Method::OdometrySmoothed | Method::PlaceMapsOdometry)
    }

    /// Whether the method observes place maps (it runs only where a tour has them).
    pub fn needs_place_maps(self) -> bool {
        matches!(self, Method::PlaceMaps | Method::PlaceMapsOdometry)
    }
}

/// Accuracy at one step of the tours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepAccuracy {
    /// Step, from 1.
    pub step: usize,
    /// Fraction of tours right at this step.
    pub accuracy: f64,
    /// Standard error over tours.
    pub se: f64,
}

/// One method's results over the tours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodResult {
    /// The method.
    pub method: Method,
    /// Accuracy at each step.
    pub per_step: Vec<StepAccuracy>,
    /// Accuracy over every step of every tour.
    pub accuracy: f64,
    /// Expected calibration error of the stated probabilities (10 bins).
    pub ece: f64,
    /// The reliability diagram's bins.
    pub reliability: Vec<ReliabilityBin>,
}

/// The results of a tour study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TourResult {
    /// Every method (those needing poses only when the matrix has them).
    pub methods: Vec<MethodResult>,
    /// Tours replayed.
    pub tours: usize,
    /// Connected parts of the doorway graph, each sorted, largest first.
    pub components: Vec<Vec<usize>>,
    /// Places without a door: no tour starts or passes there.
    pub isolated: Vec<usize>,
    /// The calibration fitted on the stored grids.
    pub calibration: Calibration,
    /// Kidnapped tours (as many, on their own random stream): each method's accuracy at every step from
    /// the first room after the robot was carried away.
    #[serde(default)]
    pub kidnapped: Vec<Kidnapped>,
}

/// One method on the kidnapped tours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Kidnapped {
    /// The method.
    pub method: Method,
    /// The step (from 1) of the first room after the carry.
    pub from_step: usize,
    /// Accuracy at that step and every later one.
    pub accuracy: Vec<f64>,
}

impl TourResult {
    /// The result of `method`, if it ran.
    pub fn method(&self, method: Method) -> Option<&MethodResult> {
        self.methods.iter().find(|m| m.method == method)
    }
}

/// A method's tours summed up from `correct[t]` (1 or 0 per tour at step `t`) and its stated
/// probabilities with their rightness: accuracy per step with its standard error, over every step, and
/// the ECE with its reliability bins (10).
pub fn summarise(
    correct: &[Vec<f64>],
    stated: &[(f64, bool)],
) -> (Vec<StepAccuracy>, f64, f64, Vec<ReliabilityBin>) {
    let per_step = correct
        .iter()
        .enumerate()
        .map(|(t, v)| {
            let (accuracy, se, _) = mean_se(v);
            StepAccuracy { step: t + 1, accuracy, se }
        })
        .collect();
    let all: Vec<f64> = correct.iter().flatten().copied().collect();
    let (ece, reliability) = calibration_error(stated, 10);
    (per_step, mean_se(&all).0, ece, reliability)
}

/// The doorway graph's neighbour lists.
pub fn neighbour_lists(places: usize, adjacency: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut n = vec![Vec::new(); places];
    for &(a, b) in adjacency {
        if a < places && b < places && a != b {
            n[a].push(b);
            n[b].push(a);
        }
    }
    n.iter_mut().for_each(|v| {
        v.sort_unstable();
        v.dedup();
    });
    n
}

/// The connected parts of the doorway graph, each sorted, largest first (ties: lowest place first).
pub fn components(places: usize, adjacency: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let n = neighbour_lists(places, adjacency);
    let mut seen = vec![false; places];
    let mut out = Vec::new();
    for s in 0..places {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut comp = vec![s];
        let mut i = 0;
        while i < comp.len() {
            for &x in &n[comp[i]] {
                if !seen[x] {
                    seen[x] = true;
                    comp.push(x);
                }
            }
            i += 1;
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}

/// A random tour of `length` steps over the doorway graph `neighbours`: it starts in a place with a
/// door, stays with probability `stay`, else walks through a door chosen uniformly. `None` when no
/// place has a door.
pub fn random_tour<R: Rng>(
    neighbours: &[Vec<usize>],
    length: usize,
    stay: f64,
    rng: &mut R,
) -> Option<Vec<usize>> {
    let starts: Vec<usize> = (0..neighbours.len()).filter(|&p| !neighbours[p].is_empty()).collect();
    if starts.is_empty() || length == 0 {
        return None;
    }
    let mut tour = vec![starts[rng.random_range(0..starts.len())]];
    while tour.len() < length {
        let here = tour[tour.len() - 1];
        let n = &neighbours[here];
        let next = if rng.random::<f64>() < stay { here } else { n[rng.random_range(0..n.len())] };
        tour.push(next);
    }
    Some(tour)
}

/// The robot's odometry at each of the true positions `truth_m` (metres, in the library's frame): it
/// starts at the origin, and each displacement is the true one turned by a heading drift
/// (`sigma_heading_rad`) and blurred by `sigma_fixed_m + sigma_per_m * distance` in each axis.
pub fn noisy_odometry<R: Rng>(truth_m: &[[f64; 2]], model: &OdometryModel, rng: &mut R) -> Vec<[f64; 2]> {
    let normal = |sigma: f64| Normal::new(0.0, sigma.max(0.0)).ok();
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(truth_m.len());
    for (t, p) in truth_m.iter().enumerate() {
        let Some(&last) = out.last() else {
            out.push([0.0, 0.0]);
            continue;
        };
        let d = [p[0] - truth_m[t - 1][0], p[1] - truth_m[t - 1][1]];
        let dist = d[0].hypot(d[1]);
        let turn = normal(model.sigma_heading_rad).map_or(0.0, |n| n.sample(rng));
        let sigma = model.sigma_fixed_m + model.sigma_per_m * dist;
        let noise = normal(sigma).map_or([0.0, 0.0], |n| [n.sample(rng), n.sample(rng)]);
        let (c, s) = (turn.cos(), turn.sin());
        out.push([last[0] + c * d[0] - s * d[1] + noise[0], last[1] + s * d[0] + c * d[1] + noise[1]]);
    }
    out
}

/// The random stream of the tour study.
pub const TOUR_STREAM: u64 = 0x544F_5552;
/// Random stream of the kidnapped tours.
pub const KIDNAP_STREAM: u64 = 0x4B49_444E;

pub use placelib::filter::POSITION_CANDIDATES;

/// Per-place scores of query `q` against the grids `stored` under `rule` (best match: each place's
/// best score; averaging: the mean), each place's best grids (up to [`POSITION_CANDIDATES`], best
/// first), and the rule's stated probabilities.
pub(crate) fn place_scores(
    m: &ScoreMatrix,
    q: usize,
    stored: &[usize],
    rule: Rule,
) -> (Vec<f64>, Vec<Vec<usize>>, Vec<f64>) {
    let k = m.places.len();
    let mut t = Tally::new(k, Rule::BestMatch);
    let mut stated = Tally::new(k, rule);
    let mut sum = vec![0.0; k];
    let mut count = vec![0usize; k];
    for &j in stored {
        let mt = Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] };
        t.add(mt);
        stated.add(mt);
        if mt.score.is_finite() {
            sum[mt.place] += mt.score;
            count[mt.place] += 1;
        }
    }
    // Best first; equal scores keep storage order.
    let by_place = best_grids_per_place(k, stored.iter().map(|&j| (m.labels[j], m.score(q, j), j)));
    let scores: Vec<f64> = match rule {
        Rule::BestMatch => {
            t.best().iter().map(|b| b.map_or(f64::NEG_INFINITY, |b| b.matched.score)).collect()
        }
        Rule::Averaging => {
            (0..k).map(|p| if count[p] > 0 { sum[p] / count[p] as f64 } else { f64::NEG_INFINITY }).collect()
        }
    };
    (scores, by_place, stated.probabilities())
}

/// The calibration fitted on leave-one-out matches among `stored` (each stored grid against the
/// others).
pub fn calibrate(m: &ScoreMatrix, stored: &[usize], rule: Rule) -> Result<Calibration> {
    let held: Vec<HeldOut> = stored
        .iter()
        .map(|&q| {
            let others: Vec<usize> = stored.iter().copied().filter(|&j| j != q).collect();
            HeldOut { truth: m.labels[q], scores: place_scores(m, q, &others, rule).0 }
        })
        .collect();
    Ok(Calibration::fit(m.places.len(), &held)?)
}

/// What each step of a tour gives every method: the observation, and the library's stated
/// probabilities.
#[derive(Debug, Clone)]
pub struct StepInput {
    /// The calibrated observation (with positions and odometry when the matrix has poses).
    pub observation: Observation,
    /// The library's stated probabilities (sensing alone).
    pub stated: Vec<f64>,
}

/// The observation of query `q` against `stored`: calibrated likelihood, each place's registered
/// position in the world (from the matrix's poses), and the given odometry position.
pub fn observe(
    m: &ScoreMatrix,
    q: usize,
    stored: &[usize],
    rule: Rule,
    cal: &Calibration,
    odometry_m: Option<[f64; 2]>,
) -> StepInput {
    let (scores, best, stated) = place_scores(m, q, stored, rule);
    let position_by_place = m.start_in_world.as_ref().map(|poses| {
        best.iter()
            .map(|grids| {
                grids
                    .iter()
                    .map(|&j| {
                        let o = m.offsets_m[q * m.n + j];
                        let p = poses[j].transform_point(sensorlog::Vec2::new(o[0], o[1]));
                        [p.x, p.y]
                    })
                    .collect()
            })
            .collect()
    });
    StepInput {
        observation: Observation { likelihood: cal.likelihood(&scores), position_by_place, odometry_m },
        stated,
    }
}

/// The paper's `P(C|B)` counted on random tours (a place never left: uniform).
pub fn counted_transitions<R: Rng>(
    neighbours: &[Vec<usize>],
    tours: usize,
    length: usize,
    stay: f64,
    rng: &mut R,
) -> Vec<Vec<f64>> {
    let k = neighbours.len();
    let mut counts = vec![vec![0.0; k]; k];
    for _ in 0..tours {
        if let Some(t) = random_tour(neighbours, length, stay, rng) {
            for w in t.windows(2) {
                counts[w[0]][w[1]] += 1.0;
            }
        }
    }
    counts
        .iter()
        .map(|r| {
            let s: f64 = r.iter().sum();
            r.iter().map(|v| if s > 0.0 { v / s } else { 1.0 / k as f64 }).collect()
        })
        .collect()
}

/// Every method's posterior at each step of one tour, in [`Method::ALL`] order (methods needing poses
/// are `None` without them; the place-map methods are [`run_place_map_methods`]'s and `None` here).
pub fn run_methods(
    steps: &[StepInput],
    transitions: &Transitions,
    paper_trans: &[Vec<f64>],
    odometry: &OdometryModel,
) -> Vec<Option<Vec<Vec<f64>>>> {
    let k = transitions.places();
    let obs: Vec<Observation> = steps.iter().map(|s| s.observation.clone()).collect();
    let sensor_only: Vec<Observation> = obs.iter().map(|o| Observation::new(o.likelihood.clone())).collect();
    let has_poses = obs.iter().all(|o| o.position_by_place.is_some() && o.odometry_m.is_some());
    let forward = |obs: &[Observation], odo: Option<OdometryModel>| -> Vec<Vec<f64>> {
        let mut f = PlaceFilter::new(transitions.clone(), odo);
        obs.iter().map(|o| f.update(o).to_vec()).collect()
    };
    // As in Table 2's protocol: the first step has no previous place (sensing decides), and the
    // prior of the second is the update of the first from a uniform prior.
    let mut prior = vec![1.0 / k as f64; k];
    let paper: Vec<Vec<f64>> = steps
        .iter()
        .enumerate()
        .map(|(t, s)| {
            let r = paper_markov_step(&s.stated, &prior, paper_trans);
            prior = r.clone();
            if t == 0 {
                s.stated.clone()
            } else {
                r
            }
        })
        .collect();
    Method::ALL
        .iter()
        .map(|m| match m {
            Method::Sensing => Some(steps.iter().map(|s| s.stated.clone()).collect()),
            Method::SensingCalibrated => Some(obs.iter().map(|o| o.likelihood.clone()).collect()),
            Method::PaperMarkov => Some(paper.clone()),
            Method::Hmm => Some(forward(&sensor_only, None)),
            Method::HmmSmoothed => Some(smooth(transitions, None, &sensor_only)),
            Method::Odometry => has_poses.then(|| forward(&obs, Some(*odometry))),
            Method::OdometrySmoothed => has_poses.then(|| smooth(transitions, Some(odometry), &obs)),
            Method::PlaceMaps | Method::PlaceMapsOdometry => None,
        })
        .collect()
}

/// The place-map methods' posteriors along one tour from the place maps' observations `steps`
/// (`None` for every other method, and for the odometry-aided one without poses).
pub fn run_place_map_methods(
    steps: &[Observation],
    transitions: &Transitions,
    odometry: &OdometryModel,
) -> Vec<Option<Vec<Vec<f64>>>> {
    let has_poses = steps.iter().all(|o| o.position_by_place.is_some() && o.odometry_m.is_some());
    Method::ALL
        .iter()
        .map(|m| match m {
            Method::PlaceMaps => Some(steps.iter().map(|o| o.likelihood.clone()).collect()),
            Method::PlaceMapsOdometry => has_poses.then(|| {
                let mut f = PlaceFilter::new(transitions.clone(), Some(*odometry));
                steps.iter().map(|o| f.update(o).to_vec()).collect()
            }),
            _ => None,
        })
        .collect()
}

/// The observation of test case `queries[k]` against the place maps of `table`: the calibrated
/// likelihood of its footprint similarities, one position per room (where it lies in the room's map,
/// in the world through the map's anchor pose), and the odometry position.
pub fn observe_place_maps(
    table: &PlaceMapTable,
    k: usize,
    cal: &Calibration,
    start_in_world: Option<&[sensorlog::Pose2]>,
    odometry_m: Option<[f64; 2]>,
) -> Observation {
    let row = k * table.places..(k + 1) * table.places;
    let position_by_place = start_in_world.map(|poses| {
        row.clone()
            .enumerate()
            .map(|(p, i)| {
                let o = table.offsets_m[i];
                let at = poses[table.anchors[p]].transform_point(sensorlog::Vec2::new(o[0], o[1]));
                vec![[at.x, at.y]]
            })
            .collect()
    });
    Observation { likelihood: cal.likelihood(&table.similarities[row]), position_by_place, odometry_m }
}

/// One drawn tour: the room at each step, the test grid sensed there, and the odometry there (`None`
/// without poses).
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnTour {
    /// The room at each step.
    pub rooms: Vec<usize>,
    /// The test grid sensed at each step.
    pub grids: Vec<usize>,
    /// The robot's odometry at each step, metres (its own frame: it starts at the origin).
    pub odometry: Vec<Option<[f64; 2]>>,
}

/// The tours of the protocol, drawn once for every method: `cfg.tours` plain ones (each from its own
/// stream of [`TOUR_STREAM`]) and as many kidnapped ones ([`KIDNAP_STREAM`]: half a tour, then the
/// robot is carried to a random room, its odometry seeing no motion across the carry, and tours on).
/// Tours walk through rooms with test grids only; `labels` are the grids' places, `start_in_world`
/// their poses (the odometry's truth).
#[derive(Debug, Clone, PartialEq)]
pub struct TourDraws {
    /// The plain tours.
    pub tours: Vec<DrawnTour>,
    /// The kidnapped tours.
    pub kidnapped: Vec<DrawnTour>,
    /// Steps before the carry (the first room after it is step `kidnap_at + 1`).
    pub kidnap_at: usize,
    /// Each place's neighbours through rooms with test grids (the tours' graph).
    pub usable: Vec<Vec<usize>>,
}

/// Draws the protocol's tours ([`TourDraws`]) over `places` rooms joined by `adjacency`.
pub fn draw_tours(
    places: usize,
    labels: &[usize],
    tests: &[usize],
    start_in_world: Option<&[sensorlog::Pose2]>,
    adjacency: &[(usize, usize)],
    cfg: &TourConfig,
) -> TourDraws {
    let neighbours = neighbour_lists(places, adjacency);
    let tests_of: Vec<Vec<usize>> =
        (0..places).map(|p| tests.iter().copied().filter(|&q| labels[q] == p).collect()).collect();
    let usable: Vec<Vec<usize>> = neighbours
        .iter()
        .enumerate()
        .map(|(p, n)| {
            if tests_of[p].is_empty() {
                Vec::new()
            } else {
                n.iter().copied().filter(|&x| !tests_of[x].is_empty()).collect()
            }
        })
        .collect();
    let odometry_of =
        |truth_m: Option<Vec<[f64; 2]>>, n: usize, rng: &mut rand_chacha::ChaCha8Rng| match truth_m {
            Some(truth) => noisy_odometry(&truth, &cfg.odometry, rng).into_iter().map(Some).collect(),
            None => vec![None; n],
        };
    let truth_of = |grids: &[usize]| -> Option<Vec<[f64; 2]>> {
        start_in_world.map(|poses| grids.iter().map(|&q| [poses[q].x_m, poses[q].y_m]).collect())
    };
    let mut tours = Vec::new();
    for run in 0..cfg.tours {
        let mut rng = run_rng(cfg.seed, TOUR_STREAM, run as u64 + 1);
        let Some(rooms) = random_tour(&usable, cfg.length, cfg.stay, &mut rng) else {
            break;
        };
        let grids: Vec<usize> =
            rooms.iter().map(|&room| tests_of[room][rng.random_range(0..tests_of[room].len())]).collect();
        let odometry = odometry_of(truth_of(&grids), grids.len(), &mut rng);
        tours.push(DrawnTour { rooms, grids, odometry });
    }
    let kidnap_at = cfg.length / 2;
    let mut kidnapped = Vec::new();
    if kidnap_at >= 1 && cfg.length >= 2 {
        for run in 0..cfg.tours {
            let mut rng = run_rng(cfg.seed, KIDNAP_STREAM, run as u64 + 1);
            let (Some(first), Some(second)) = (
                random_tour(&usable, cfg.length, cfg.stay, &mut rng),
                random_tour(&usable, cfg.length - kidnap_at, cfg.stay, &mut rng),
            ) else {
                break;
            };
            let rooms: Vec<usize> = first[..kidnap_at].iter().chain(&second).copied().collect();
            let grids: Vec<usize> =
                rooms.iter().map(|&room| tests_of[room][rng.random_range(0..tests_of[room].len())]).collect();
            let carried = truth_of(&grids).map(|mut truth| {
                let jump = [
                    truth[kidnap_at][0] - truth[kidnap_at - 1][0],
                    truth[kidnap_at][1] - truth[kidnap_at - 1][1],
                ];
                for p in &mut truth[kidnap_at..] {
                    p[0] -= jump[0];
                    p[1] -= jump[1];
                }
                truth
            });
            let odometry = odometry_of(carried, grids.len(), &mut rng);
            kidnapped.push(DrawnTour { rooms, grids, odometry });
        }
    }
    TourDraws { tours, kidnapped, kidnap_at, usable }
}

/// Replays `cfg.tours` tours over the doorway graph `adjacency` of the matrix's places: the library
/// holds `stored`, each step senses one of the room's `tests` (drawn at random). With `place_maps`
/// (the same stored and test cases against the rooms' place maps) the place-map methods run on the
/// same tours, the same odometry.
pub fn tour_experiment(
    m: &ScoreMatrix,
    stored: &[usize],
    tests: &[usize],
    adjacency: &[(usize, usize)],
    cfg: &TourConfig,
    place_maps: Option<&PlaceMapTable>,
) -> Result<TourResult> {
    let k = m.places.len();
    cfg.odometry.validate()?;
    let neighbours = neighbour_lists(k, adjacency);
    let transitions = Transitions::new(k, adjacency, cfg.filter_stay, cfg.leak)?;
    let cal = calibrate(m, stored, Rule::BestMatch)?;
    let map_cal = place_maps.map(|t| Calibration::fit(k, &t.held_out_samples())).transpose()?;
    let row_of = |q: usize| place_maps.and_then(|t| t.queries.iter().position(|&x| x == q));
    let draws = draw_tours(k, &m.labels, tests, m.start_in_world.as_deref(), adjacency, cfg);
    let usable = &draws.usable;
    let mut rng = run_rng(cfg.seed, TOUR_STREAM, 0);
    let paper_trans = counted_transitions(usable, cfg.training_tours, cfg.length, cfg.stay, &mut rng);
    let mut correct: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); cfg.length]; Method::ALL.len()];
    let mut stated: Vec<Vec<(f64, bool)>> = vec![Vec::new(); Method::ALL.len()];
    let mut ran = vec![false; Method::ALL.len()];
    // Every method's posteriors along one tour: its test grids, and the odometry at each.
    let posteriors = |grids: &[usize], odometry: &[Option<[f64; 2]>]| -> Vec<Option<Vec<Vec<f64>>>> {
        let steps: Vec<StepInput> = grids
            .iter()
            .zip(odometry)
            .map(|(&q, &odo)| observe(m, q, stored, Rule::BestMatch, &cal, odo))
            .collect();
        let mut posts = run_methods(&steps, &transitions, &paper_trans, &cfg.odometry);
        if let (Some(t), Some(mc)) = (place_maps, &map_cal) {
            let rows: Option<Vec<usize>> = grids.iter().map(|&q| row_of(q)).collect();
            if let Some(rows) = rows {
                let map_steps: Vec<Observation> = rows
                    .iter()
                    .zip(odometry)
                    .map(|(&k, &odo)| observe_place_maps(t, k, mc, m.start_in_world.as_deref(), odo))
                    .collect();
                for (mi, post) in
                    run_place_map_methods(&map_steps, &transitions, &cfg.odometry).into_iter().enumerate()
                {
                    if post.is_some() {
                        posts[mi] = post;
                    }
                }
            }
        }
        posts
    };
    for tour in &draws.tours {
        let posts = posteriors(&tour.grids, &tour.odometry);
        for (mi, post) in posts.into_iter().enumerate() {
            let Some(post) = post else { continue };
            ran[mi] = true;
            for (t, p) in post.iter().enumerate() {
                let guess = most_probable(p);
                let ok = guess == tour.rooms[t];
                correct[mi][t].push(f64::from(u8::from(ok)));
                stated[mi].push((p[guess], ok));
            }
        }
    }
    let kidnap_at = draws.kidnap_at;
    let mut after: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); cfg.length - kidnap_at]; Method::ALL.len()];
    for tour in &draws.kidnapped {
        for (mi, post) in posteriors(&tour.grids, &tour.odometry).into_iter().enumerate() {
            let Some(post) = post else { continue };
            for t in kidnap_at..cfg.length {
                after[mi][t - kidnap_at].push(f64::from(u8::from(most_probable(&post[t]) == tour.rooms[t])));
            }
        }
    }
    let kidnapped = Method::ALL
        .iter()
        .enumerate()
        .filter(|(mi, _)| ran[*mi] && after[*mi].iter().all(|v| !v.is_empty()))
        .map(|(mi, &method)| Kidnapped {
            method,
            from_step: kidnap_at + 1,
            accuracy: after[mi].iter().map(|v| mean_se(v).0).collect(),
        })
        .collect();
    let methods = Method::ALL
        .iter()
        .enumerate()
        .filter(|(mi, _)| ran[*mi])
        .map(|(mi, &method)| {
            let (per_step, accuracy, ece, reliability) = summarise(&correct[mi], &stated[mi]);
            MethodResult { method, per_step, accuracy, ece, reliability }
        })
        .collect();
    let comps = components(k, adjacency);
    let isolated = (0..k).filter(|&p| neighbours[p].is_empty()).collect();
    Ok(TourResult {
        methods,
        tours: draws.tours.len(),
        components: comps,
        isolated,
        calibration: cal,
        kidnapped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tours_only_walk_through_doorways() {
        // 0 - 1 - 2 - 3 and 4 - 5, with 6 alone.
        let adj = [(0, 1), (1, 2), (2, 3), (4, 5)];
        let n = neighbour_lists(7, &adj);
        let mut rng = run_rng(3, 1, 2);
        let mut visited = [false; 7];
        for _ in 0..500 {
            let t = random_tour(&n, 12, 0.2, &mut rng).unwrap_or_default();
            assert_eq!(t.len(), 12);
            for w in t.windows(2) {
                assert!(w[0] == w[1] || adj.contains(&(w[0].min(w[1]), w[0].max(w[1]))), "{w:?} is no door");
            }
            t.iter().for_each(|&p| visited[p] = true);
        }
        assert!(!visited[6], "a room without a door was visited");
        assert!(visited[..6].iter().all(|&v| v));
        assert_eq!(components(7, &adj), vec![vec![0, 1, 2, 3], vec![4, 5], vec![6]]);
        assert!(random_tour(&neighbour_lists(2, &[]), 5, 0.0, &mut rng).is_none());
    }
}
