//! Laser logs simulated in a plan under a known transform: the ground truth to check an alignment (and
//! its trust thresholds) on buildings and routes it was not tuned on.
//!
//! A route is a random walk over the plan's rooms (through their doorways' adjacency), a few stops a
//! room, the robot facing where it goes next. The scans are fired in the plan read at its *true* scale
//! (`1 / truth.scale`: the plan's stated resolution is off by that factor) and recorded in the log frame
//! that `truth` maps onto the plan, mirrored when `truth` is (the beams' directions reflected as well).
//! A world drawn with furniture (the `_furnitures` images) makes a cluttered log of the bare plan.
//!
//! ```
//! use plantruth::align::PlanTransform;
//! use plantruth::simlog::{route, simulated_log, Route};
//!
//! let world = sonar_sim::world_by_name("office", None)?;
//! let stops = route(&world, &Route { rooms: 4, stops_per_room: 2, seed: 1 })?;
//! assert_eq!(stops.len(), 8);
//! let truth = PlanTransform { scale: 1.0, rotation_rad: 0.3, mirrored: true, translation_m: [2.0, 1.0] };
//! let log = simulated_log(&world, &stops, &truth, &sonar_sim::LaserConfig::default(), 7)?;
//! // The first stop, in the log frame, maps back to where it was fired on the plan.
//! let back = truth.apply(log[0].robot_in_fixed.position());
//! assert!((back - stops[0].position()).norm() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::align::PlanTransform;
use crate::error::{invalid, Result};
use rand::Rng;
use sensorlog::{Pose2, Scan, Vec2};
use sonar_sim::{fire_laser, LaserConfig, World};

/// A random route over a plan's rooms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Route {
    /// Rooms visited (a room may come again).
    pub rooms: usize,
    /// Stops in each room visited.
    pub stops_per_room: usize,
    /// Seed of the walk and the stops.
    pub seed: u64,
}

/// Clearance a stop keeps from every obstacle, metres.
pub const STOP_CLEARANCE_M: f64 = 0.3;

/// The stops of a random route (plan frame, plan metres), each facing the next.
pub fn route(world: &World, r: &Route) -> Result<Vec<Pose2>> {
    if world.places.is_empty() {
        return Err(invalid("plan", &world.name, "has no rooms to walk through"));
    }
    if r.rooms == 0 || r.stops_per_room == 0 || r.rooms.saturating_mul(r.stops_per_room) > 100_000 {
        return Err(invalid(
            "route",
            format!("{} rooms of {} stops", r.rooms, r.stops_per_room),
            "needs 1 to 100000 stops",
        ));
    }
    let mut rng = sonar_sim::strategy::case_rng(r.seed, 0, 0);
    let mut room = rng.random_range(0..world.places.len());
    let mut points = Vec::new();
    for _ in 0..r.rooms {
        for _ in 0..r.stops_per_room {
            // A room too cluttered for a stop is passed by.
            if let Ok(p) = world.sample_position(room, STOP_CLEARANCE_M, &mut rng, 400) {
                points.push(p);
            }
        }
        let next = world.neighbours(room);
        room = if next.is_empty() {
            rng.random_range(0..world.places.len())
        } else {
            next[rng.random_range(0..next.len())]
        };
    }
    if points.is_empty() {
        return Err(invalid("plan", &world.name, "has no free stop in the rooms walked"));
    }
    let heading = |k: usize| {
        let (a, b) = if k + 1 < points.len() {
            (points[k], points[k + 1])
        } else {
            (points[k.saturating_sub(1)], points[k])
        };
        let d: Vec2 = b - a;
        if d.norm() > 1e-9 {
            d.y.atan2(d.x)
        } else {
            0.0
        }
    };
    Ok((0..points.len()).map(|k| Pose2::new(points[k].x, points[k].y, heading(k))).collect())
}

/// One laser scan at each of `stops` (plan frame, plan metres) in `world`, recorded in the log frame
/// that `truth` maps onto the plan (see the module's documentation). Stamps are 0.5 s apart.
pub fn simulated_log(
    world: &World,
    stops: &[Pose2],
    truth: &PlanTransform,
    laser: &LaserConfig,
    seed: u64,
) -> Result<Vec<Scan>> {
    truth.validate()?;
    let scaled;
    let true_world = if truth.scale == 1.0 {
        world
    } else {
        scaled =
            world.scaled(1.0 / truth.scale).map_err(|e| invalid("plan scale", truth.scale, e.to_string()))?;
        &scaled
    };
    let mut rng = sonar_sim::strategy::case_rng(seed, 0, 1);
    let t = Vec2::new(truth.translation_m[0], truth.translation_m[1]);
    Ok(stops
        .iter()
        .enumerate()
        .map(|(k, stop)| {
            let at_true = Pose2::new(stop.x_m / truth.scale, stop.y_m / truth.scale, stop.heading_rad);
            // The same pose in the log frame: the inverse of `truth`.
            let q = ((stop.position() - t) * (1.0 / truth.scale)).rotated(-truth.rotation_rad);
            let heading = stop.heading_rad - truth.rotation_rad;
            let in_log =
                if truth.mirrored { Pose2::new(q.x, -q.y, -heading) } else { Pose2::new(q.x, q.y, heading) };
            let mut s =
                fire_laser(&true_world.geometry, laser, at_true, in_log, k as u64 * 500_000_000, &mut rng);
            if truth.mirrored {
                for r in &mut s.readings {
                    let m = r.sensor_in_robot;
                    r.sensor_in_robot = Pose2::new(m.x_m, -m.y_m, -m.heading_rad);
                }
            }
            s
        })
        .collect())
}
