//! The Nomad 200 sonar ring and its simulated physics.
//!
//! Facts (Nomad 200, public sources): 16 Polaroid sonars evenly spaced every 22.5 degrees, sonar 0 along
//! the heading, counter-clockwise; ring radius 0.225 m; ranges 0.15 m to 255 inches (6.477 m) reported in
//! whole inches. The paper's simulator parameters: `error` (0.15), `critical` (30 degrees) and `halfcone`
//! (12.5 degrees).
//!
//! **Inferred model** (the paper does not describe its simulator's internals): each sonar casts
//! `rays_per_cone` rays spread evenly over its cone; a ray whose surface meets it at a grazing angle above
//! `critical` returns an echo; the reading is the nearest echo. When no ray echoes the reading is max
//! range ([`SpecularMode::MaxRange`], the default) or, with [`SpecularMode::Bounces`], the ray is mirrored
//! up to that many times and the reading is the whole path length to the first surface that echoes (a
//! specular "phantom" farther than the true wall). Noise is pluggable ([`RangeNoise`]); the default is the
//! paper's relative error `z = z* (1 + error u)`, `u ~ U(-1, 1)`, applied before clamping and quantising.

use crate::error::{invalid, Result};
use crate::world::RayCaster;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use sensorlog::{Pose2, Vec2};
use sensorlog::{RangeReading, Scan, SensorKind};
use serde::{Deserialize, Serialize};

/// The random generator used per simulated case.
pub type CaseRng = ChaCha8Rng;

/// What happens to a beam that meets every surface at a grazing angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpecularMode {
    /// The beam is lost: the reading is max range.
    MaxRange,
    /// The beam is mirrored up to this many times (1 or 2) before it is lost.
    Bounces(u8),
}

/// A range noise model: perturbs a true range.
pub trait RangeNoise: Send + Sync + std::fmt::Debug {
    /// The noisy range for the true range `range_m`.
    fn apply(&self, range_m: f64, rng: &mut CaseRng) -> f64;
}

/// The built-in noise models.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
pub enum NoiseModel {
    /// The paper's `error` parameter: `z (1 + error u)`, `u ~ U(-1, 1)`.
    UniformRelative {
        /// The relative error bound.
        error: f64,
    },
    /// `z (1 + sigma n)`, `n ~ N(0, 1)` (rand_distr's standard normal), for comparison.
    GaussianRelative {
        /// Relative standard deviation.
        sigma: f64,
    },
}

impl NoiseModel {
    /// Checks the parameter.
    pub fn validate(&self) -> Result<()> {
        let (name, v) = match *self {
            NoiseModel::UniformRelative { error } => ("error", error),
            NoiseModel::GaussianRelative { sigma } => ("sigma", sigma),
        };
        if !v.is_finite() || !(0.0..=1.0).contains(&v) {
            return Err(invalid(name, v, "must be a number from 0 to 1"));
        }
        Ok(())
    }
}

impl RangeNoise for NoiseModel {
    fn apply(&self, range_m: f64, rng: &mut CaseRng) -> f64 {
        match *self {
            NoiseModel::UniformRelative { error } => {
                let u: f64 = rng.random_range(-1.0..=1.0);
                range_m * (1.0 + error * u)
            }
            NoiseModel::GaussianRelative { sigma } => {
                let n: f64 = rng.sample(rand_distr::StandardNormal);
                range_m * (1.0 + sigma * n)
            }
        }
    }
}

/// Parameters of a sonar ring. Defaults are the Nomad 200 and the paper's simulator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SonarConfig {
    /// Number of sonars, evenly spaced, sonar 0 along the heading, counter-clockwise (16).
    pub count: usize,
    /// Radius of the ring, metres (0.225).
    pub ring_radius_m: f64,
    /// Smallest reported range, metres (0.15).
    pub min_range_m: f64,
    /// Largest reported range, metres (255 in = 6.477).
    pub max_range_m: f64,
    /// Half of the cone, radians (the paper's `halfcone`, 12.5 degrees).
    pub half_cone_rad: f64,
    /// Grazing angle at or below which a surface reflects specularly, radians (`critical`, 30 degrees).
    pub critical_rad: f64,
    /// Rays cast per cone (13; inferred).
    pub rays_per_cone: usize,
    /// What a beam that only grazes surfaces reports.
    pub specular: SpecularMode,
    /// Reading quantum, metres (one inch, 0.0254); `None` reports exact ranges.
    pub quantum_m: Option<f64>,
}

/// The paper's `halfcone`, degrees.
pub const DEFAULT_HALF_CONE_DEG: f64 = 12.5;
/// The paper's `critical` grazing angle, degrees.
pub const DEFAULT_CRITICAL_DEG: f64 = 30.0;
/// The Nomad 200's reading quantum: one inch, metres.
pub const INCH_M: f64 = 0.0254;

impl Default for SonarConfig {
    fn default() -> Self {
        Self {
            count: 16,
            ring_radius_m: 0.225,
            min_range_m: 0.15,
            max_range_m: 6.477,
            half_cone_rad: DEFAULT_HALF_CONE_DEG.to_radians(),
            critical_rad: DEFAULT_CRITICAL_DEG.to_radians(),
            rays_per_cone: 13,
            specular: SpecularMode::MaxRange,
            quantum_m: Some(INCH_M),
        }
    }
}

impl SonarConfig {
    /// Checks every parameter, naming the first one out of range.
    pub fn validate(&self) -> Result<()> {
        if self.count == 0 || self.count > 360 {
            return Err(invalid("sonar count", self.count, "must be 1 to 360"));
        }
        if !self.ring_radius_m.is_finite() || !(0.0..=2.0).contains(&self.ring_radius_m) {
            return Err(invalid("ring radius", self.ring_radius_m, "must be 0 to 2 m"));
        }
        if !self.min_range_m.is_finite() || self.min_range_m < 0.0 {
            return Err(invalid("min range", self.min_range_m, "must be a non-negative number"));
        }
        if !self.max_range_m.is_finite() || self.max_range_m <= self.min_range_m || self.max_range_m > 100.0 {
            return Err(invalid(
                "max range",
                self.max_range_m,
                format!("must be above the min range ({} m) and at most 100 m", self.min_range_m),
            ));
        }
        let hc = self.half_cone_rad.to_degrees();
        if !hc.is_finite() || hc <= 0.0 || hc >= 90.0 {
            return Err(invalid("halfcone", format!("{hc} deg"), "must be above 0 and below 90 degrees"));
        }
        let cr = self.critical_rad.to_degrees();
        if !cr.is_finite() || !(0.0..90.0).contains(&cr) {
            return Err(invalid("critical", format!("{cr} deg"), "must be 0 to below 90 degrees"));
        }
        if self.rays_per_cone == 0 || self.rays_per_cone > 1000 {
            return Err(invalid("rays per cone", self.rays_per_cone, "must be 1 to 1000"));
        }
        if let SpecularMode::Bounces(b) = self.specular {
            if !(1..=2).contains(&b) {
                return Err(invalid("specular bounces", b, "must be 1 or 2"));
            }
        }
        if let Some(q) = self.quantum_m {
            if !q.is_finite() || q <= 0.0 || q > 1.0 {
                return Err(invalid("quantum", q, "must be above 0 and at most 1 m"));
            }
        }
        Ok(())
    }

    /// The pose of sonar `i` in the robot frame: on the ring, facing outward.
    pub fn sensor_in_robot(&self, i: usize) -> Pose2 {
        let bearing = i as f64 * std::f64::consts::TAU / self.count as f64;
        let p = Vec2::from_angle(bearing) * self.ring_radius_m;
        Pose2::new(p.x, p.y, bearing)
    }

    /// Ray offsets across the cone, radians (evenly spaced, edges included; one ray is the axis).
    pub fn ray_offsets(&self) -> Vec<f64> {
        let k = self.rays_per_cone;
        if k == 1 {
            return vec![0.0];
        }
        (0..k).map(|j| -self.half_cone_rad + 2.0 * self.half_cone_rad * j as f64 / (k - 1) as f64).collect()
    }
}

/// Path length of one ray until a surface echoes, following specular bounces; `None` if lost.
fn trace(world: &dyn RayCaster, cfg: &SonarConfig, origin: Vec2, dir: Vec2) -> Option<f64> {
    let bounces = match cfg.specular {
        SpecularMode::MaxRange => 0,
        SpecularMode::Bounces(b) => b,
    };
    let (mut o, mut d, mut travelled) = (origin, dir, 0.0);
    for _ in 0..=bounces {
        let hit = world.cast(o, d, cfg.max_range_m - travelled)?;
        travelled += hit.distance_m;
        if hit.grazing_angle_rad(d) > cfg.critical_rad {
            return Some(travelled);
        }
        let p = o + d * hit.distance_m;
        d = d - hit.normal * (2.0 * d.dot(hit.normal));
        o = p + hit.normal * 1e-6;
    }
    None
}

/// Simulates one firing of the whole ring with the robot at `robot_in_world`; the returned scan carries
/// `pose_in_start` (the same pose in the case's start frame) and `stamp_ns`.
pub fn fire_ring(
    world: &dyn RayCaster,
    cfg: &SonarConfig,
    noise: &dyn RangeNoise,
    robot_in_world: Pose2,
    pose_in_start: Pose2,
    stamp_ns: u64,
    rng: &mut CaseRng,
) -> Scan {
    let offsets = cfg.ray_offsets();
    let readings = (0..cfg.count)
        .map(|i| {
            let mount = cfg.sensor_in_robot(i);
            let sensor = robot_in_world.compose(&mount);
            let origin = sensor.position();
            let nearest = offsets
                .iter()
                .filter_map(|off| trace(world, cfg, origin, Vec2::from_angle(sensor.heading_rad + off)))
                .fold(f64::INFINITY, f64::min);
            let range_m = if nearest.is_finite() {
                let z = noise.apply(nearest, rng).clamp(cfg.min_range_m, cfg.max_range_m);
                let z = match cfg.quantum_m {
                    Some(q) => (z / q).round() * q,
                    None => z,
                };
                z.clamp(cfg.min_range_m, cfg.max_range_m)
            } else {
                cfg.max_range_m
            };
            RangeReading { sensor_in_robot: mount, range_m }
        })
        .collect();
    Scan {
        stamp_ns,
        robot_in_fixed: pose_in_start,
        kind: SensorKind::Sonar,
        half_width_rad: cfg.half_cone_rad,
        min_range_m: cfg.min_range_m,
        max_range_m: cfg.max_range_m,
        readings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::rect;
    use crate::world::{Obstacle, ObstacleKind, VectorMap};
    use rand::SeedableRng;

    fn room(w: f64, h: f64) -> VectorMap {
        VectorMap::new(vec![Obstacle {
            kind: ObstacleKind::Wall,
            points: rect(0.0, 0.0, w, h),
            closed: true,
        }])
    }

    fn exact() -> NoiseModel {
        NoiseModel::UniformRelative { error: 0.0 }
    }

    /// Distance from `o` along `d` to the walls of the square [0, s]^2 (o inside).
    fn to_square_wall(o: Vec2, d: Vec2, s: f64) -> f64 {
        let tx = if d.x > 0.0 {
            (s - o.x) / d.x
        } else if d.x < 0.0 {
            -o.x / d.x
        } else {
            f64::INFINITY
        };
        let ty = if d.y > 0.0 {
            (s - o.y) / d.y
        } else if d.y < 0.0 {
            -o.y / d.y
        } else {
            f64::INFINITY
        };
        tx.min(ty)
    }

    #[test]
    fn square_room_readings_equal_the_wall_distance() {
        let map = room(8.0, 8.0);
        let cfg = SonarConfig::default();
        let offsets = cfg.ray_offsets();
        let mut rng = CaseRng::seed_from_u64(1);
        for (x, y, h) in [(4.0, 4.0, 0.0), (3.1, 5.2, 0.3), (5.5, 2.5, -1.1)] {
            let robot = Pose2::new(x, y, h);
            let scan = fire_ring(&map, &cfg, &exact(), robot, robot, 0, &mut rng);
            assert_eq!(scan.readings.len(), 16);
            for (i, r) in scan.readings.iter().enumerate() {
                let sensor = robot.compose(&cfg.sensor_in_robot(i));
                let want = offsets
                    .iter()
                    .map(|o| to_square_wall(sensor.position(), Vec2::from_angle(sensor.heading_rad + o), 8.0))
                    .fold(f64::INFINITY, f64::min)
                    .min(cfg.max_range_m);
                assert!(
                    (r.range_m - want).abs() <= 0.0254 / 2.0 + 1e-9,
                    "pose ({x}, {y}, {h}) sonar {i}: got {} want {want}",
                    r.range_m
                );
                // Quantised to whole inches.
                let inches = r.range_m / 0.0254;
                assert!((inches - inches.round()).abs() < 1e-6);
            }
        }
    }

    fn single_beam(critical_deg: f64, specular: SpecularMode) -> SonarConfig {
        SonarConfig {
            count: 1,
            ring_radius_m: 0.0,
            half_cone_rad: 0.5_f64.to_radians(),
            rays_per_cone: 1,
            critical_rad: critical_deg.to_radians(),
            specular,
            ..SonarConfig::default()
        }
    }

    #[test]
    fn grazing_beam_does_not_echo() {
        // A long wall along y = 0; the beam meets it at 20 degrees.
        let map = VectorMap::new(vec![Obstacle {
            kind: ObstacleKind::Wall,
            points: vec![Vec2::new(-50.0, 0.0), Vec2::new(50.0, 0.0)],
            closed: false,
        }]);
        let mut rng = CaseRng::seed_from_u64(1);
        let fire = |cfg: &SonarConfig, heading_deg: f64, rng: &mut CaseRng| {
            let p = Pose2::new(0.0, 1.0, heading_deg.to_radians());
            fire_ring(&map, cfg, &exact(), p, p, 0, rng).readings[0].range_m
        };
        let cfg = single_beam(30.0, SpecularMode::MaxRange);
        assert_eq!(fire(&cfg, -20.0, &mut rng), cfg.max_range_m, "20 deg < critical 30 deg: no echo");
        let want = 1.0 / 40.0_f64.to_radians().sin();
        assert!((fire(&cfg, -40.0, &mut rng) - want).abs() <= 0.0127, "40 deg > critical: echo");
        let lenient = single_beam(10.0, SpecularMode::MaxRange);
        let want = 1.0 / 20.0_f64.to_radians().sin();
        assert!((fire(&lenient, -20.0, &mut rng) - want).abs() <= 0.0127, "critical 10 deg: echo");
    }

    #[test]
    fn specular_bounce_reports_the_longer_path() {
        // Beam from (2, 1) down at 20 degrees: mirrored by the floor wall, then echoes off x = 6.
        let map = room(6.0, 6.0);
        let mut rng = CaseRng::seed_from_u64(1);
        let p = Pose2::new(2.0, 1.0, (-20.0_f64).to_radians());
        let s20 = 20.0_f64.to_radians();
        let d1 = 1.0 / s20.sin();
        let x1 = 2.0 + d1 * s20.cos();
        let want = d1 + (6.0 - x1) / s20.cos();
        let bounce = single_beam(30.0, SpecularMode::Bounces(1));
        let got = fire_ring(&map, &bounce, &exact(), p, p, 0, &mut rng).readings[0].range_m;
        assert!((got - want).abs() <= 0.0127, "got {got} want {want}");
        let lost = single_beam(30.0, SpecularMode::MaxRange);
        let got = fire_ring(&map, &lost, &exact(), p, p, 0, &mut rng).readings[0].range_m;
        assert_eq!(got, lost.max_range_m);
    }

    fn mean_sd(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, var.sqrt())
    }

    #[test]
    fn noise_mean_and_spread_match_the_model() {
        let mut rng = CaseRng::seed_from_u64(9);
        let z = 2.0;
        let u = NoiseModel::UniformRelative { error: 0.3 };
        let s: Vec<f64> = (0..200_000).map(|_| u.apply(z, &mut rng)).collect();
        let (m, sd) = mean_sd(&s);
        assert!((m - z).abs() < 0.004, "mean {m}");
        assert!((sd - z * 0.3 / 3f64.sqrt()).abs() < 0.004, "sd {sd}");
        assert!(s.iter().all(|&x| (z * 0.7 - 1e-12..=z * 1.3 + 1e-12).contains(&x)));
        let g = NoiseModel::GaussianRelative { sigma: 0.1 };
        let s: Vec<f64> = (0..200_000).map(|_| g.apply(z, &mut rng)).collect();
        let (m, sd) = mean_sd(&s);
        assert!((m - z).abs() < 0.003 && (sd - 0.2).abs() < 0.003, "{m} {sd}");
    }

    #[test]
    fn invalid_parameters_are_named() {
        let bad = [
            SonarConfig { half_cone_rad: 90f64.to_radians(), ..SonarConfig::default() },
            SonarConfig { rays_per_cone: 0, ..SonarConfig::default() },
            SonarConfig { max_range_m: 0.1, ..SonarConfig::default() },
            SonarConfig { critical_rad: f64::NAN, ..SonarConfig::default() },
        ];
        for (cfg, word) in bad.iter().zip(["halfcone", "rays", "max range", "critical"]) {
            let e = cfg.validate().err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(word), "{e}");
        }
        assert!(NoiseModel::UniformRelative { error: -0.1 }.validate().is_err());
        assert!(SonarConfig::default().validate().is_ok());
    }
}
