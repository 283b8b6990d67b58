//! Sensing strategies (the paper's section 3.3) and the simulation of whole cases.
//!
//! A *case* is what the robot senses for one training or test grid: it is placed at a random free pose
//! in a place, then rotates and/or moves while the ring fires. Every scan's pose is given in the case's
//! start frame (origin at the start position, x along the compass heading at the start), from exact
//! odometry and the compass.

use crate::error::{invalid, Result};
use crate::laser::{fire_laser, LaserConfig};
use crate::sonar::{fire_ring, CaseRng, NoiseModel, SonarConfig};
use crate::world::World;
use rand::{Rng, SeedableRng};
use sensorlog::Scan;
use sensorlog::{Pose2, Vec2};
use serde::{Deserialize, Serialize};

/// How the robot moves while it senses one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "strategy", rename_all = "kebab-case")]
pub enum SensingStrategy {
    /// `readings` ring readings at one position, rotating `step_deg` between readings (45, 1 degree).
    OnePosition {
        /// Ring readings.
        readings: usize,
        /// Rotation between readings, degrees.
        step_deg: f64,
    },
    /// The one-position strategy at two nearby positions in the same place (2 x 45 readings).
    TwoPosition {
        /// Ring readings per position.
        readings: usize,
        /// Rotation between readings, degrees.
        step_deg: f64,
        /// Smallest distance between the two positions, metres (0.5; inferred).
        min_separation_m: f64,
        /// Largest distance between the two positions, metres (1.5; inferred).
        max_separation_m: f64,
    },
    /// `stops` stops along a straight line `step_m` apart, `per_stop` readings `step_deg` apart at each
    /// (15 x 3 readings, 7.5 degrees, 0.1 m; the step length is inferred).
    Line {
        /// Stops along the line.
        stops: usize,
        /// Ring readings per stop.
        per_stop: usize,
        /// Rotation between the readings of a stop, degrees.
        step_deg: f64,
        /// Distance between stops, metres.
        step_m: f64,
    },
    /// Ring readings at these poses, given in the start frame; the first should be the identity.
    Custom {
        /// Poses in the start frame.
        poses: Vec<Pose2>,
    },
}

impl SensingStrategy {
    /// The paper's one-position strategy: 45 readings, 1 degree apart.
    pub fn one_position() -> Self {
        SensingStrategy::OnePosition { readings: 45, step_deg: 1.0 }
    }
    /// The paper's two-position strategy: 90 readings at two nearby positions.
    pub fn two_position() -> Self {
        SensingStrategy::TwoPosition {
            readings: 45,
            step_deg: 1.0,
            min_separation_m: 0.5,
            max_separation_m: 1.5,
        }
    }
    /// The paper's line strategy: 15 stops of 3 readings 7.5 degrees apart.
    pub fn line() -> Self {
        SensingStrategy::Line { stops: 15, per_stop: 3, step_deg: 7.5, step_m: 0.1 }
    }
    /// Parses `one-position`, `two-position` or `line` (the paper's defaults).
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "one-position" => Ok(Self::one_position()),
            "two-position" => Ok(Self::two_position()),
            "line" => Ok(Self::line()),
            _ => Err(invalid("strategy", name, "must be one-position, two-position or line")),
        }
    }
    /// A short name.
    pub fn name(&self) -> &'static str {
        match self {
            SensingStrategy::OnePosition { .. } => "one-position",
            SensingStrategy::TwoPosition { .. } => "two-position",
            SensingStrategy::Line { .. } => "line",
            SensingStrategy::Custom { .. } => "custom",
        }
    }
    /// Number of ring readings in one case.
    pub fn ring_readings(&self) -> usize {
        match self {
            SensingStrategy::OnePosition { readings, .. } => *readings,
            SensingStrategy::TwoPosition { readings, .. } => 2 * readings,
            SensingStrategy::Line { stops, per_stop, .. } => stops * per_stop,
            SensingStrategy::Custom { poses } => poses.len(),
        }
    }
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        let finite = |name: &'static str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(invalid(name, v, format!("must be {lo} to {hi}")))
            }
        };
        let count = |name: &'static str, v: usize| {
            if (1..=100_000).contains(&v) {
                Ok(())
            } else {
                Err(invalid(name, v, "must be 1 to 100000"))
            }
        };
        match self {
            SensingStrategy::OnePosition { readings, step_deg } => {
                count("readings", *readings)?;
                finite("rotation step", *step_deg, -360.0, 360.0)
            }
            SensingStrategy::TwoPosition { readings, step_deg, min_separation_m, max_separation_m } => {
                count("readings", *readings)?;
                finite("rotation step", *step_deg, -360.0, 360.0)?;
                finite("min separation", *min_separation_m, 0.0, 100.0)?;
                finite("max separation", *max_separation_m, *min_separation_m, 100.0)
            }
            SensingStrategy::Line { stops, per_stop, step_deg, step_m } => {
                count("stops", *stops)?;
                count("readings per stop", *per_stop)?;
                finite("rotation step", *step_deg, -360.0, 360.0)?;
                finite("line step", *step_m, 0.0, 10.0)
            }
            SensingStrategy::Custom { poses } => {
                count("poses", poses.len())?;
                for p in poses {
                    for v in [p.x_m, p.y_m, p.heading_rad] {
                        finite("custom pose", v, -1e4, 1e4)?;
                    }
                }
                Ok(())
            }
        }
    }
}

/// Everything that determines a simulated case, apart from the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// The sonar ring.
    pub sonar: SonarConfig,
    /// Range noise.
    pub noise: NoiseModel,
    /// Sensing strategy.
    pub strategy: SensingStrategy,
    /// Robot radius for keeping clear of walls, metres (Nomad 200: 0.27).
    pub robot_radius_m: f64,
    /// Compass heading at the start of every case, radians (0: grids share the world's orientation, as in
    /// the paper); `None` draws it uniformly, for rotation studies.
    pub start_heading_rad: Option<f64>,
    /// Time between ring readings, seconds (0.1; used for log stamps).
    pub ring_period_s: f64,
    /// Standard deviation of the compass error at the start of every case, radians (0: the paper's
    /// exact compass): the robot's true start heading is `start_heading_rad` plus a normal draw, while
    /// its grid is built as if the compass were right, so the grid turns by the error.
    #[serde(default)]
    pub heading_error_sd_rad: f64,
    /// A laser scanner in place of the sonar ring (`None`: the ring), fired at the same poses.
    #[serde(default)]
    pub laser: Option<LaserConfig>,
}

/// The paper's default `error` (relative range noise).
pub const DEFAULT_ERROR: f64 = 0.15;

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            sonar: SonarConfig::default(),
            noise: NoiseModel::UniformRelative { error: DEFAULT_ERROR },
            strategy: SensingStrategy::one_position(),
            robot_radius_m: 0.27,
            start_heading_rad: Some(0.0),
            ring_period_s: 0.1,
            heading_error_sd_rad: 0.0,
            laser: None,
        }
    }
}

impl SimConfig {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        self.sonar.validate()?;
        self.noise.validate()?;
        self.strategy.validate()?;
        if !self.robot_radius_m.is_finite() || !(0.0..=5.0).contains(&self.robot_radius_m) {
            return Err(invalid("robot radius", self.robot_radius_m, "must be 0 to 5 m"));
        }
        if let Some(h) = self.start_heading_rad {
            if !h.is_finite() {
                return Err(invalid("start heading", h, "must be finite"));
            }
        }
        if !self.heading_error_sd_rad.is_finite() || !(0.0..=10.0).contains(&self.heading_error_sd_rad) {
            return Err(invalid("heading error", self.heading_error_sd_rad, "must be 0 to 10 rad"));
        }
        if let Some(l) = &self.laser {
            l.validate()?;
        }
        if !self.ring_period_s.is_finite() || self.ring_period_s <= 0.0 || self.ring_period_s > 3600.0 {
            return Err(invalid("ring period", self.ring_period_s, "must be above 0 and at most 3600 s"));
        }
        Ok(())
    }
}

/// A simulated case with its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// World name.
    pub world: String,
    /// Place name.
    pub place: String,
    /// Index of this case among the place's cases.
    pub case_index: u64,
    /// Master seed.
    pub seed: u64,
    /// Ground truth: the start pose in the world frame.
    pub start_in_world: Pose2,
    /// The scans, poses in the start frame.
    pub scans: Vec<Scan>,
}

impl Case {
    /// Ground truth pose of scan `i` in the world frame.
    pub fn scan_pose_in_world(&self, i: usize) -> Option<Pose2> {
        self.scans.get(i).map(|s| self.start_in_world.compose(&s.robot_in_fixed))
    }
}

/// Attempts at drawing a start pose before the place counts as having no free pose.
pub const MAX_POSE_ATTEMPTS: usize = 20_000;

/// The random stream of one case: seeded by `seed`, stream chosen by place and case so that every case
/// is reproducible on its own, whatever order or thread simulates it.
pub fn case_rng(seed: u64, place_index: usize, case_index: u64) -> CaseRng {
    let mut rng = CaseRng::seed_from_u64(seed);
    rng.set_stream(((place_index as u64) << 40) ^ case_index);
    rng
}

/// The poses of case `case_index` without simulating it: the start pose in the world and the ring
/// poses in the start frame, exactly as [`simulate_case`] draws them.
pub fn case_poses(
    world: &World,
    place: usize,
    cfg: &SimConfig,
    seed: u64,
    case_index: u64,
) -> Result<(Pose2, Vec<Pose2>)> {
    cfg.validate()?;
    check_place(world, place)?;
    plan_case(world, place, cfg, &mut case_rng(seed, place, case_index))
}

fn check_place(world: &World, place: usize) -> Result<()> {
    if place >= world.places.len() {
        return Err(crate::error::SimError::UnknownPlace {
            world: world.name.clone(),
            place: format!("#{place}"),
            known: format!("{} places", world.places.len()),
        });
    }
    Ok(())
}

/// Draws the poses of one case (in the start frame) and the start pose in the world.
fn plan_case(world: &World, place: usize, cfg: &SimConfig, rng: &mut CaseRng) -> Result<(Pose2, Vec<Pose2>)> {
    let r = cfg.robot_radius_m;
    let mut heading = match cfg.start_heading_rad {
        Some(h) => h,
        None => rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    };
    if cfg.heading_error_sd_rad > 0.0 {
        // Drawn only when asked for, so that exact-compass cases keep their streams.
        let n: f64 = rng.sample(rand_distr::StandardNormal);
        heading = sensorlog::wrap_angle(heading + cfg.heading_error_sd_rad * n);
    }
    let rotations = |n: usize, step_deg: f64, at: Vec2| -> Vec<Pose2> {
        (0..n).map(|k| Pose2::new(at.x, at.y, (k as f64 * step_deg).to_radians())).collect()
    };
    for _ in 0..200 {
        let start = world.sample_position(place, r, rng, MAX_POSE_ATTEMPTS)?;
        let start_pose = Pose2::new(start.x, start.y, heading);
        // Offsets are drawn in the start frame; each position must be free in the place.
        let free = |p_start: Vec2| world.is_free_in_place(place, start_pose.transform_point(p_start), r);
        match &cfg.strategy {
            SensingStrategy::OnePosition { readings, step_deg } => {
                return Ok((start_pose, rotations(*readings, *step_deg, Vec2::default())));
            }
            SensingStrategy::TwoPosition { readings, step_deg, min_separation_m, max_separation_m } => {
                for _ in 0..100 {
                    let d = rng.random_range(*min_separation_m..=*max_separation_m);
                    let a = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                    let second = Vec2::from_angle(a) * d;
                    if free(second) {
                        let mut poses = rotations(*readings, *step_deg, Vec2::default());
                        poses.extend(rotations(*readings, *step_deg, second));
                        return Ok((start_pose, poses));
                    }
                }
            }
            SensingStrategy::Line { stops, per_stop, step_deg, step_m } => {
                for _ in 0..100 {
                    let a = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                    let dir = Vec2::from_angle(a);
                    if (1..*stops).all(|k| free(dir * (k as f64 * step_m))) {
                        let poses = (0..*stops)
                            .flat_map(|k| rotations(*per_stop, *step_deg, dir * (k as f64 * step_m)))
                            .collect();
                        return Ok((start_pose, poses));
                    }
                }
            }
            SensingStrategy::Custom { poses } => {
                if poses.iter().all(|p| free(p.position())) {
                    return Ok((start_pose, poses.clone()));
                }
            }
        }
    }
    Err(crate::error::SimError::NoFreePose {
        place: world.places[place].name.clone(),
        clearance_m: r,
        attempts: 200,
    })
}

/// Simulates case `case_index` of place `place` (an index into `world.places`).
///
/// Deterministic: the same world, place, configuration, seed and case index give the same case, whatever
/// else is simulated before, after or beside it.
pub fn simulate_case(
    world: &World,
    place: usize,
    cfg: &SimConfig,
    seed: u64,
    case_index: u64,
) -> Result<Case> {
    cfg.validate()?;
    check_place(world, place)?;
    let mut rng = case_rng(seed, place, case_index);
    let (start, poses) = plan_case(world, place, cfg, &mut rng)?;
    let period_ns = (cfg.ring_period_s * 1e9).round() as u64;
    let scans = poses
        .iter()
        .enumerate()
        .map(|(k, p)| match &cfg.laser {
            Some(laser) => {
                fire_laser(&world.geometry, laser, start.compose(p), *p, k as u64 * period_ns, &mut rng)
            }
            None => fire_ring(
                &world.geometry,
                &cfg.sonar,
                &cfg.noise,
                start.compose(p),
                *p,
                k as u64 * period_ns,
                &mut rng,
            ),
        })
        .collect();
    Ok(Case {
        world: world.name.clone(),
        place: world.places[place].name.clone(),
        case_index,
        seed,
        start_in_world: start,
        scans,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{four_rooms, office};

    fn cfg(strategy: SensingStrategy) -> SimConfig {
        SimConfig { strategy, ..SimConfig::default() }
    }

    fn ok<T>(r: Result<T>) -> T {
        r.unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn one_position_rotates_in_place() {
        let w = office();
        let c = ok(simulate_case(&w, 0, &cfg(SensingStrategy::one_position()), 1, 0));
        assert_eq!(c.scans.len(), 45);
        for (k, s) in c.scans.iter().enumerate() {
            assert_eq!((s.robot_in_fixed.x_m, s.robot_in_fixed.y_m), (0.0, 0.0));
            assert!((s.robot_in_fixed.heading_rad - (k as f64).to_radians()).abs() < 1e-12);
            assert_eq!(s.readings.len(), 16);
            assert_eq!(s.stamp_ns, k as u64 * 100_000_000);
        }
        assert!(w.place_contains(0, c.start_in_world.position()));
    }

    #[test]
    fn two_position_uses_two_nearby_positions_in_the_place() {
        let w = office();
        for case in 0..20 {
            let c = ok(simulate_case(&w, 4, &cfg(SensingStrategy::two_position()), 3, case));
            assert_eq!(c.scans.len(), 90);
            let second = c.scans[45].robot_in_fixed.position();
            assert!(c.scans[..45].iter().all(|s| s.robot_in_fixed.position() == Vec2::default()));
            assert!(c.scans[45..].iter().all(|s| s.robot_in_fixed.position() == second));
            let d = second.norm();
            assert!((0.5..=1.5).contains(&d), "separation {d}");
            assert!(w.place_contains(4, c.start_in_world.transform_point(second)));
        }
    }

    #[test]
    fn line_takes_three_readings_at_fifteen_stops() {
        let w = office();
        let c = ok(simulate_case(&w, 2, &cfg(SensingStrategy::line()), 5, 1));
        assert_eq!(c.scans.len(), 45);
        let dir = c.scans[3].robot_in_fixed.position();
        assert!((dir.norm() - 0.1).abs() < 1e-9);
        for (k, s) in c.scans.iter().enumerate() {
            let stop = k / 3;
            let want = dir * stop as f64;
            assert!((s.robot_in_fixed.position() - want).norm() < 1e-9, "scan {k}");
            assert!((s.robot_in_fixed.heading_rad - (7.5 * (k % 3) as f64).to_radians()).abs() < 1e-12);
            assert!(w.is_free_in_place(
                2,
                c.scan_pose_in_world(k).map(|p| p.position()).unwrap_or_default(),
                0.27
            ));
        }
    }

    #[test]
    fn same_seed_same_log_other_seed_other_log() {
        let w = four_rooms(false);
        let c = cfg(SensingStrategy::one_position());
        let a = ok(simulate_case(&w, 1, &c, 11, 2));
        let b = ok(simulate_case(&w, 1, &c, 11, 2));
        let other = ok(simulate_case(&w, 1, &c, 12, 2));
        assert_eq!(a, b);
        assert_ne!(a.scans, other.scans);
        // Cases are independent streams: simulating case 3 first does not change case 2.
        assert_ne!(ok(simulate_case(&w, 1, &c, 11, 3)).scans, a.scans);
        assert_eq!(ok(simulate_case(&w, 1, &c, 11, 2)), a);
    }

    #[test]
    fn place_without_room_for_the_robot_is_an_error() {
        let w = office();
        let huge = SimConfig { robot_radius_m: 4.9, ..SimConfig::default() };
        let e = simulate_case(&w, 0, &huge, 1, 0).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("no free pose") && e.contains("'a'"), "{e}");
    }
}
