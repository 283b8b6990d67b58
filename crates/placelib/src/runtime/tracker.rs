//! [`RouteTracker`]: recognitions along a route, one at a time, filtered over the library's places
//! (the calibrated HMM forward filter of [`crate::filter`], odometry-aided when the stored grids and
//! the route carry poses), with forward-backward smoothing of the steps seen so far.

use super::{Library, SampleBook};
use crate::filter::{
    best_grids_per_place, smooth, Calibration, HeldOut, Observation, OdometryModel, PlaceFilter, Transitions,
};
use crate::library::{Recognition, RecognizeConfig};
use sensorlog::{Pose2, Provenance, Vec2};
use std::collections::HashMap;

/// Most stored grids registered against the library to calibrate the filter when the library keeps
/// no current open-set sample book (the same choice of grids as the book's:
/// [`super::calibration_grids`]).
pub const CALIBRATION_GRIDS: usize = super::CALIBRATION_SAMPLES;

/// How a route is tracked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Probability of staying in a place between steps (with `stay_from_odometry`, at the steps whose
    /// distance the route does not give).
    pub stay: f64,
    /// At steps whose route poses give the distance moved, stay with `exp(-d / l)`, `l` the place's
    /// room scale from its grids' free floor area ([`crate::filter::Transitions`]).
    pub stay_from_odometry: bool,
    /// Probability per step of a jump the doors do not explain, spread over every place.
    pub leak: f64,
    /// Use odometry when every stored grid has a pose (the route's poses come with each step).
    pub odometry: bool,
    /// Most stored grids the calibration registers ([`CALIBRATION_GRIDS`]).
    pub calibration_grids: usize,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            stay: 0.05,
            leak: 0.01,
            odometry: true,
            stay_from_odometry: true,
            calibration_grids: CALIBRATION_GRIDS,
        }
    }
}

/// The pose a grid's frame has in its fixed frame, from its provenance (a log's `start_in_fixed`, else
/// the simulated `start_in_world`).
pub fn pose_of(p: &Provenance) -> Option<Pose2> {
    p.start_in_fixed.or(p.start_in_world)
}

/// One step of a route as the tracker answers it.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteStep {
    /// The filtered posterior over the library's places.
    pub filtered: Vec<f64>,
    /// The calibrated likelihood of this step's recognition alone (sensing alone), normalised.
    pub sensing: Vec<f64>,
}

/// The place filter of one route against one library.
#[derive(Debug, Clone)]
pub struct RouteTracker {
    places: usize,
    /// Entry id -> (place index, pose of its frame in the fixed frame).
    entries: HashMap<u64, (usize, Option<Pose2>)>,
    calibration: Calibration,
    calibrated_now: bool,
    transitions: Transitions,
    odometry: Option<OdometryModel>,
    filter: PlaceFilter,
    observations: Vec<Observation>,
}

impl RouteTracker {
    /// A tracker for `lib` with these doors (pairs of place indices): the observation model is
    /// calibrated on the sample grids of the library's open-set sample book, each against the rest of
    /// the library, when the book is current and registered as `cfg` registers (nothing is registered
    /// then: [`super::SampleBook::held_out`]); else on up to `tc.calibration_grids` stored grids
    /// chosen alike, each registered against the others now (one full search each: the cost of making
    /// one; [`RouteTracker::calibrated_now`] says which). Odometry is used when asked for and every
    /// stored grid has a pose ([`pose_of`]); those poses must all be in one fixed frame, the route's.
    /// Build it again when the library's revision changes.
    pub fn new<L: Library>(
        lib: &L,
        cfg: &RecognizeConfig,
        doors: &[(usize, usize)],
        tc: &TrackerConfig,
    ) -> Result<Self, L::Error> {
        let places = lib.places().len();
        let entries: HashMap<u64, (usize, Option<Pose2>)> = lib
            .ids()
            .into_iter()
            .zip(lib.provenances()?)
            .map(|((id, place), (_, prov))| (id, (place, pose_of(&prov))))
            .collect();
        let (held, calibrated_now) = match SampleBook::current(lib, cfg)? {
            Some(book) => (book.held_out(lib), false),
            None => (Self::held_out_now(lib, cfg, &entries, tc.calibration_grids)?, true),
        };
        let calibration = Calibration::fit(places, &held)?;
        let mut transitions = Transitions::new(places, doors, tc.stay, tc.leak)?;
        if tc.stay_from_odometry {
            let areas = lib.free_areas_m2()?.into_iter().map(|(_, p, a)| (p, a));
            if let Some(scales) = crate::filter::room_scales_m(places, areas) {
                transitions = transitions.with_room_scales(scales)?;
            }
        }
        let poses_known = entries.values().all(|e| e.1.is_some());
        let odometry = (tc.odometry && poses_known).then(OdometryModel::default);
        let filter = PlaceFilter::new(transitions.clone(), odometry);
        Ok(Self {
            places,
            entries,
            calibration,
            calibrated_now,
            transitions,
            odometry,
            filter,
            observations: Vec::new(),
        })
    }

    /// Held-out matches of up to `limit` stored grids ([`super::calibration_grids`]), each registered
    /// against the library now, itself left out.
    fn held_out_now<L: Library>(
        lib: &L,
        cfg: &RecognizeConfig,
        entries: &HashMap<u64, (usize, Option<Pose2>)>,
        limit: usize,
    ) -> Result<Vec<HeldOut>, L::Error> {
        let places = lib.places().len();
        let mut held = Vec::new();
        for chunk in lib.grids_of(&super::calibration_grids(&lib.ids(), limit))?.chunks(64) {
            let queries: Vec<evgrid::EvidenceGrid> = chunk.iter().map(|g| g.2.clone()).collect();
            for (r, (id, place, _)) in lib.recognize_all(&queries, cfg)?.iter().zip(chunk) {
                held.push(HeldOut { truth: *place, scores: best_per_place(places, entries, r, Some(*id)) });
            }
        }
        Ok(held)
    }

    /// Whether the calibration was fitted on grids registered now (the library kept no current
    /// sample book for this registration).
    pub fn calibrated_now(&self) -> bool {
        self.calibrated_now
    }

    /// The fitted observation model.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Each place's room scale, metres, when the stay follows the distance moved.
    pub fn room_scales_m(&self) -> Option<&[f64]> {
        self.transitions.room_scales_m()
    }

    /// Whether the filter uses odometry (asked for, and every stored grid has a pose).
    pub fn uses_odometry(&self) -> bool {
        self.odometry.is_some()
    }

    /// The next step: the query's full-search recognition (under the `cfg` the tracker was made with)
    /// and, with odometry, where the query grid's frame lies in the route's fixed frame, metres (the
    /// grid's origin, `evgrid::start_in_fixed` of its first scan, axes along the fixed frame's; the
    /// heading is not used). `None` drops odometry at this step and the displacement into the next one.
    /// Every step is kept for [`RouteTracker::smoothed`], a few vectors a step.
    pub fn step(&mut self, r: &Recognition, query_in_fixed: Option<Pose2>) -> RouteStep {
        let scores = best_per_place(self.places, &self.entries, r, None);
        let position_by_place = self.odometry.map(|_| {
            let matched = r.matches.iter().map(|(id, reg)| {
                let place = self.entries.get(id).map_or(usize::MAX, |e| e.0);
                (place, reg.score, (*id, reg.query_origin_in_stored_m))
            });
            best_grids_per_place(self.places, matched)
                .into_iter()
                .map(|grids| {
                    grids
                        .into_iter()
                        .filter_map(|(id, offset_m)| {
                            let pose = self.entries.get(&id)?.1?;
                            let p = pose.transform_point(Vec2::new(offset_m[0], offset_m[1]));
                            Some([p.x, p.y])
                        })
                        .collect()
                })
                .collect()
        });
        // The route's own poses serve the odometry-aided factor and the distance-dependent stay.
        let wanted = self.odometry.is_some() || self.transitions.room_scales_m().is_some();
        let odometry_m = query_in_fixed.filter(|_| wanted).map(|p| [p.x_m, p.y_m]);
        let obs =
            Observation { likelihood: self.calibration.likelihood(&scores), position_by_place, odometry_m };
        let filtered = self.filter.update(&obs).to_vec();
        let sensing = obs.likelihood.clone();
        self.observations.push(obs);
        RouteStep { filtered, sensing }
    }

    /// The forward-backward smoothed posterior of every step so far.
    pub fn smoothed(&self) -> Vec<Vec<f64>> {
        smooth(&self.transitions, self.odometry.as_ref(), &self.observations)
    }
}

/// Each place's best score in a full search (−∞ for a place without a grid), leaving entry `skip` out.
fn best_per_place(
    places: usize,
    entries: &HashMap<u64, (usize, Option<Pose2>)>,
    r: &Recognition,
    skip: Option<u64>,
) -> Vec<f64> {
    let mut best = vec![f64::NEG_INFINITY; places];
    for (id, reg) in r.matches.iter().filter(|m| Some(m.0) != skip) {
        if let Some(b) = entries.get(id).and_then(|e| best.get_mut(e.0)) {
            if reg.score > *b {
                *b = reg.score;
            }
        }
    }
    best
}
