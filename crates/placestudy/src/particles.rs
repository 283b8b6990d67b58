//! The particle filter ([`placelib::mcl`]) replayed on the tour protocol's own tours
//! ([`crate::tours::draw_tours`]: the same rooms, test grids and noisy odometry as every other
//! method): the rooms' place maps fused from their stored cases at their true start poses (one
//! session, the world's frame), one filter step per test grid sensed. Accuracy at every step, the
//! calibration of the stated probabilities (ECE), where right answers put the robot, and the kidnapped
//! tours.

use crate::error::{invalid, Result};
use crate::placemaps::fuse_at_starts;
use crate::protocol::GridSet;
use crate::stats::{calibration_error, mean_se, ReliabilityBin};
use crate::tours::{draw_tours, summarise, DrawnTour, StepAccuracy};
use crate::BuildingConfig;
use evgrid::Clamp;
use placelib::filter::most_probable;
use placelib::mcl::{Mcl, MclConfig, SessionMap};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One step's answer: the most probable place, its probability, the position error when right, and
/// the step's snapshot (first tour only).
type Estimate = (usize, f64, Option<f64>, Option<Snapshot>);

/// The particle filter on the tours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleTours {
    /// Tours replayed.
    pub tours: usize,
    /// Accuracy at each step.
    pub per_step: Vec<StepAccuracy>,
    /// Accuracy over every step of every tour.
    pub accuracy: f64,
    /// Expected calibration error of the stated probabilities (10 bins).
    pub ece: f64,
    /// The reliability diagram's bins.
    pub reliability: Vec<ReliabilityBin>,
    /// Position error of the right answers, metres, sorted: the estimate against the true start of
    /// the grid's case.
    pub position_errors_m: Vec<f64>,
    /// The step (from 1) of the first room after the kidnapping.
    pub kidnap_from_step: usize,
    /// Accuracy at that step and every later one on the kidnapped tours.
    pub kidnapped: Vec<f64>,
    /// The first tour step by step, for a picture.
    pub first_tour: Vec<Snapshot>,
}

/// One step of a tour as the filter saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The room the robot was in, and the one the filter named.
    pub room: usize,
    /// The filter's room.
    pub guess: usize,
    /// Its probability.
    pub probability: f64,
    /// Where the robot truly started the step's case, and where the filter put it, world frame, metres.
    pub truth_m: [f64; 2],
    /// The filter's position.
    pub estimate_m: [f64; 2],
    /// The particles after the step (resampled), world frame, metres.
    pub particles_m: Vec<[f64; 2]>,
}

impl ParticleTours {
    /// The `q` quantile (0 to 1) of the right answers' position errors, metres (NaN without any).
    pub fn position_error_quantile_m(&self, q: f64) -> f64 {
        let v = &self.position_errors_m;
        if v.is_empty() {
            return f64::NAN;
        }
        v[((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
    }
}

/// Runs the particle filter on the tours of `study.tours` over `set` (`study.cases` a place in place
/// order, the first `study.stored` of each fused into its room's map, the rest sensed along the
/// tours), the rooms joined by `adjacency`. The filter's motion model is the tours' odometry model; each tour starts
/// afresh, its particles seeded from `mcl.seed` and the tour's number (same seed, same results,
/// whatever the thread count). `progress` is called after every filter step.
pub fn particle_tours(
    set: &GridSet,
    adjacency: &[(usize, usize)],
    study: &BuildingConfig,
    mcl: &MclConfig,
    clamp: &Clamp,
    progress: &(dyn Fn() + Sync),
) -> Result<ParticleTours> {
    let (cases, stored, cfg) = (study.cases, study.stored, &study.tours);
    let k = set.places.len();
    if stored == 0 || stored >= cases || set.grids.len() != k * cases {
        return Err(invalid(
            "grid set",
            set.grids.len(),
            format!("needs {k} places x {cases} cases, {stored} stored"),
        ));
    }
    if let Some(p) = set.start_in_world.iter().find(|p| p.heading_rad.abs() > 1e-9) {
        return Err(invalid(
            "start heading",
            p.heading_rad,
            "place maps along a route need compass grids (heading 0)",
        ));
    }
    let maps: Vec<SessionMap> = (0..k)
        .map(|p| {
            let members: Vec<usize> = (0..stored).map(|c| p * cases + c).collect();
            let map = fuse_at_starts(&set.grids, &set.start_in_world, &members, clamp)?;
            let anchor = set.start_in_world[members[0]];
            Ok(SessionMap::new(p, map.into_grid(), [anchor.x_m, anchor.y_m]))
        })
        .collect::<Result<_>>()?;
    let base = Mcl::new(maps, MclConfig { odometry: cfg.odometry, ..*mcl })?;
    let tests: Vec<usize> = (0..k).flat_map(|p| (stored..cases).map(move |c| p * cases + c)).collect();
    let draws = draw_tours(k, &set.labels, &tests, Some(&set.start_in_world), adjacency, cfg);
    // Each tour's estimates: (most probable place, its probability, position error if right).
    let run = |tours: &[DrawnTour], salt: u64| -> Result<Vec<Vec<Estimate>>> {
        tours
            .par_iter()
            .enumerate()
            .map(|(i, tour)| {
                let mut f = base.clone();
                f.reset(mcl.seed ^ salt.wrapping_add(i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
                tour.grids
                    .iter()
                    .zip(&tour.odometry)
                    .zip(&tour.rooms)
                    .map(|((&q, odo), &room)| {
                        let e = f.update(&set.grids[q], *odo)?;
                        progress();
                        let guess = most_probable(&e.place_probabilities);
                        let truth = set.start_in_world[q];
                        let err = (guess == room)
                            .then(|| (e.position_m[0] - truth.x_m).hypot(e.position_m[1] - truth.y_m));
                        let snapshot = (i == 0 && salt == 1).then(|| Snapshot {
                            room,
                            guess,
                            probability: e.place_probabilities[guess],
                            truth_m: [truth.x_m, truth.y_m],
                            estimate_m: e.position_m,
                            particles_m: f.particles().iter().map(|p| p.position_m).collect(),
                        });
                        Ok((guess, e.place_probabilities[guess], err, snapshot))
                    })
                    .collect()
            })
            .collect()
    };
    let plain = run(&draws.tours, 1)?;
    let kidnapped = run(&draws.kidnapped, 1 << 32)?;
    let mut correct = vec![Vec::new(); cfg.length];
    let mut stated = Vec::new();
    let mut errors = Vec::new();
    for (tour, est) in draws.tours.iter().zip(&plain) {
        for (t, &(guess, p, err, _)) in est.iter().enumerate() {
            let ok = guess == tour.rooms[t];
            correct[t].push(f64::from(u8::from(ok)));
            stated.push((p, ok));
            errors.extend(err);
        }
    }
    errors.sort_by(f64::total_cmp);
    let (per_step, accuracy, ece, reliability) = summarise(&correct, &stated);
    let after: Vec<f64> = (draws.kidnap_at..cfg.length)
        .map(|t| {
            let v: Vec<f64> = draws
                .kidnapped
                .iter()
                .zip(&kidnapped)
                .map(|(tour, est)| f64::from(u8::from(est[t].0 == tour.rooms[t])))
                .collect();
            mean_se(&v).0
        })
        .collect();
    Ok(ParticleTours {
        tours: draws.tours.len(),
        per_step,
        accuracy,
        ece,
        reliability,
        position_errors_m: errors,
        kidnap_from_step: draws.kidnap_at + 1,
        kidnapped: after,
        first_tour: plain
            .first()
            .map(|est| est.iter().filter_map(|e| e.3.clone()).collect())
            .unwrap_or_default(),
    })
}

/// The particle filter along a real route, leave one visit out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleRoute {
    /// Cases of revisited rooms (the ones a library of the other visits can name).
    pub known_queries: usize,
    /// Accuracy over them.
    pub accuracy: f64,
    /// Expected calibration error of the stated probabilities over them (10 bins).
    pub ece: f64,
    /// Position error of the right answers, metres, sorted: the estimate against the case's pose.
    pub position_errors_m: Vec<f64>,
    /// Per case in route order: (known, right).
    pub per_case: Vec<(bool, bool)>,
}

/// Runs the particle filter along a real route: the cases `grids` in log order, each started at
/// `starts` (the corrected log's frame, the session), of room `labels[i]` (of `rooms`) in visit
/// `visits[i]`. Each case is sensed against the rooms' place maps leave one visit out, as
/// [`crate::placemaps::leave_one_visit_out`] registers them: its own room's map fuses that room's
/// cases of the other visits (nothing known when there are none), every other room's map all its
/// cases. The odometry is the drift of [`crate::reallog`]'s route filters on the same poses (the
/// same stream, `cfg.seed`), and the filter's motion model is `cfg.odometry`.
#[allow(clippy::too_many_arguments)]
pub fn particle_route(
    rooms: usize,
    grids: &[evgrid::EvidenceGrid],
    starts: &[sensorlog::Pose2],
    labels: &[usize],
    visits: &[usize],
    cfg: &crate::reallog::RealLogConfig,
    mcl: &MclConfig,
    clamp: &Clamp,
) -> Result<ParticleRoute> {
    let n = grids.len();
    if starts.len() != n || labels.len() != n || visits.len() != n || n == 0 {
        return Err(invalid("cases", n, "need at least one, and one start, label and visit per grid"));
    }
    if labels.iter().any(|&l| l >= rooms) {
        return Err(invalid("room labels", rooms, "a label is not one of the rooms"));
    }
    if let Some(p) = starts.iter().find(|p| p.heading_rad.abs() > 1e-9) {
        return Err(invalid(
            "start heading",
            p.heading_rad,
            "place maps along a route need compass grids (heading 0)",
        ));
    }
    let of_room = |r: usize, skip: Option<usize>| -> Vec<usize> {
        (0..n).filter(|&j| labels[j] == r && Some(visits[j]) != skip).collect()
    };
    let map_of = |members: &[usize]| -> Result<SessionMap> {
        let map = fuse_at_starts(grids, starts, members, clamp)?;
        let anchor = starts[members[0]];
        Ok(SessionMap::new(labels[members[0]], map.into_grid(), [anchor.x_m, anchor.y_m]))
    };
    // Rooms without a case have no map (no particle can stand in them).
    let present: Vec<usize> = (0..rooms).filter(|&r| labels.contains(&r)).collect();
    let full: Vec<SessionMap> =
        present.par_iter().map(|&r| map_of(&of_room(r, None))).collect::<Result<_>>()?;
    let odometry: Vec<[f64; 2]> = {
        let truth: Vec<[f64; 2]> = starts.iter().map(|p| [p.x_m, p.y_m]).collect();
        let mut rng = crate::run_rng(cfg.seed, crate::reallog::ROUTE_STREAM, 0);
        crate::tours::noisy_odometry(&truth, &cfg.odometry, &mut rng)
    };
    let mut filter = Mcl::new(full.clone(), MclConfig { odometry: cfg.odometry, ..*mcl })?;
    let mut current_visit = None;
    let mut per_case = Vec::with_capacity(n);
    let (mut stated, mut errors) = (Vec::new(), Vec::new());
    for q in 0..n {
        if current_visit != Some(visits[q]) {
            current_visit = Some(visits[q]);
            let room = labels[q];
            let others = of_room(room, Some(visits[q]));
            let i = present.iter().position(|&r| r == room).unwrap_or(0);
            let mut maps = full.clone();
            maps[i] = if others.is_empty() { full[i].unknown()? } else { map_of(&others)? };
            filter.set_maps(maps.into())?;
        }
        let e = filter.update(&grids[q], Some(odometry[q]))?;
        let guess = most_probable(&e.place_probabilities);
        let known = !of_room(labels[q], Some(visits[q])).is_empty();
        let right = guess == labels[q];
        per_case.push((known, right));
        if known {
            stated.push((e.place_probabilities[guess], right));
            if right {
                errors.push((e.position_m[0] - starts[q].x_m).hypot(e.position_m[1] - starts[q].y_m));
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let known: Vec<f64> = per_case.iter().filter(|c| c.0).map(|c| f64::from(u8::from(c.1))).collect();
    Ok(ParticleRoute {
        known_queries: known.len(),
        accuracy: mean_se(&known).0,
        ece: calibration_error(&stated, 10).0,
        position_errors_m: errors,
        per_case,
    })
}
