//! A simulated 2-D laser scanner beside the sonar ring: what robots carry today.
//!
//! One ray per beam (a laser's beam is narrow: no cone, no specular loss in this model), evenly spaced
//! over the field of view and centred on the heading; the reading is the true range plus Gaussian noise
//! (rand_distr's normal), clamped to the sensor's limits; no return within `max_range_m` reads exactly
//! `max_range_m` (the `Scan` convention for "nothing seen"). The defaults are a Hokuyo UST-10LX-class
//! scanner: 270 degrees, 10 m, 2 cm noise; at 1 degree between beams (the real one has 0.25), which is
//! finer than a 0.1 m grid cell at 5 m.

use crate::error::{invalid, Result};
use crate::sonar::CaseRng;
use crate::world::RayCaster;
use rand::Rng;
use sensorlog::{Pose2, RangeReading, Scan, SensorKind, Vec2};
use serde::{Deserialize, Serialize};

/// A 2-D laser scanner mounted at the robot's centre, facing its heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaserConfig {
    /// Field of view, degrees (270; 360 for a spinning scanner).
    pub fov_deg: f64,
    /// Angle between beams, degrees (1).
    pub resolution_deg: f64,
    /// Smallest reported range, metres (0.06).
    pub min_range_m: f64,
    /// Largest reported range, metres (10).
    pub max_range_m: f64,
    /// Standard deviation of the range noise, metres (0.02).
    pub sigma_m: f64,
}

impl Default for LaserConfig {
    fn default() -> Self {
        Self { fov_deg: 270.0, resolution_deg: 1.0, min_range_m: 0.06, max_range_m: 10.0, sigma_m: 0.02 }
    }
}

/// Most beams a scan may have.
pub const MAX_LASER_BEAMS: usize = 14_400;

impl LaserConfig {
    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> Result<()> {
        if !self.fov_deg.is_finite() || !(1.0..=360.0).contains(&self.fov_deg) {
            return Err(invalid("laser field of view", self.fov_deg, "must be 1 to 360 degrees"));
        }
        if !self.resolution_deg.is_finite() || !(0.025..=45.0).contains(&self.resolution_deg) {
            return Err(invalid("laser resolution", self.resolution_deg, "must be 0.025 to 45 degrees"));
        }
        if self.beams() > MAX_LASER_BEAMS {
            return Err(invalid("laser beams", self.beams(), format!("at most {MAX_LASER_BEAMS} a scan")));
        }
        if !self.min_range_m.is_finite() || !(0.0..100.0).contains(&self.min_range_m) {
            return Err(invalid("laser min range", self.min_range_m, "must be 0 to 100 m"));
        }
        if !self.max_range_m.is_finite() || self.max_range_m <= self.min_range_m || self.max_range_m > 200.0 {
            return Err(invalid(
                "laser max range",
                self.max_range_m,
                "must exceed the min range, at most 200 m",
            ));
        }
        if !self.sigma_m.is_finite() || !(0.0..=1.0).contains(&self.sigma_m) {
            return Err(invalid("laser noise", self.sigma_m, "must be 0 to 1 m"));
        }
        Ok(())
    }

    /// Beams per scan: the field of view over the resolution, plus one at both ends (not for 360).
    pub fn beams(&self) -> usize {
        let n = (self.fov_deg / self.resolution_deg).round().max(1.0) as usize;
        if self.fov_deg >= 360.0 {
            n
        } else {
            n + 1
        }
    }

    /// Each beam's direction in the robot frame, radians.
    pub fn beam_angles_rad(&self) -> Vec<f64> {
        let n = self.beams();
        let start = if self.fov_deg >= 360.0 { -180.0 } else { -self.fov_deg / 2.0 };
        (0..n).map(|i| (start + i as f64 * self.resolution_deg).to_radians()).collect()
    }
}

/// Fires one laser scan with the robot at `robot_in_world`; the scan records `robot_in_fixed`.
pub fn fire_laser(
    world: &dyn RayCaster,
    cfg: &LaserConfig,
    robot_in_world: Pose2,
    robot_in_fixed: Pose2,
    stamp_ns: u64,
    rng: &mut CaseRng,
) -> Scan {
    let readings = cfg
        .beam_angles_rad()
        .into_iter()
        .map(|a| {
            let dir = Vec2::from_angle(robot_in_world.heading_rad + a);
            let range_m = match world.cast(robot_in_world.position(), dir, cfg.max_range_m) {
                Some(hit) => {
                    let n: f64 = rng.sample(rand_distr::StandardNormal);
                    (hit.distance_m + cfg.sigma_m * n).clamp(cfg.min_range_m, cfg.max_range_m)
                }
                None => cfg.max_range_m,
            };
            RangeReading { sensor_in_robot: Pose2::new(0.0, 0.0, a), range_m }
        })
        .collect();
    Scan {
        stamp_ns,
        robot_in_fixed,
        kind: SensorKind::Laser,
        half_width_rad: (cfg.resolution_deg / 2.0).to_radians(),
        min_range_m: cfg.min_range_m,
        max_range_m: cfg.max_range_m,
        readings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::office;
    use rand::SeedableRng;

    #[test]
    fn beams_cover_the_field_of_view() {
        let c = LaserConfig::default();
        assert_eq!(c.beams(), 271);
        let a = c.beam_angles_rad();
        assert!((a[0] + 135f64.to_radians()).abs() < 1e-12 && (a[270] - 135f64.to_radians()).abs() < 1e-12);
        let full = LaserConfig { fov_deg: 360.0, ..c };
        assert_eq!(full.beams(), 360);
        assert!(LaserConfig { resolution_deg: 0.0, ..c }.validate().is_err());
        assert!(LaserConfig { max_range_m: 0.01, ..c }.validate().is_err());
    }

    #[test]
    fn noise_free_laser_reads_the_true_distance() {
        let w = office();
        let c = LaserConfig { sigma_m: 0.0, ..LaserConfig::default() };
        let pose = Pose2::new(12.0, 8.0, 0.3);
        let mut rng = CaseRng::seed_from_u64(1);
        let s = fire_laser(&w.geometry, &c, pose, Pose2::default(), 0, &mut rng);
        assert_eq!(s.kind, SensorKind::Laser);
        for r in &s.readings {
            let dir = Vec2::from_angle(pose.heading_rad + r.sensor_in_robot.heading_rad);
            let want =
                w.geometry.cast(pose.position(), dir, c.max_range_m).map_or(c.max_range_m, |h| h.distance_m);
            assert!((r.range_m - want.max(c.min_range_m)).abs() < 1e-9);
        }
        assert!(s.readings.iter().any(|r| r.range_m < c.max_range_m), "the office has walls");
    }
}
