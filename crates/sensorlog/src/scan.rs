//! Range scans: what a sensor reported at one robot pose. Shared by the simulator, the log reader and
//! the grid builder (which lives in `evgrid` and knows nothing of worlds).

use crate::geom::Pose2;
use serde::{Deserialize, Serialize};

/// The kind of range sensor, which decides the inverse sensor model a grid builder applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorKind {
    /// An ultrasonic sensor with a wide cone.
    Sonar,
    /// A laser range finder with a narrow beam.
    Laser,
}

/// One range reading of one beam.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RangeReading {
    /// The sensor's pose in the robot frame (`base_link`): position of its face, direction of its axis.
    pub sensor_in_robot: Pose2,
    /// The measured range, metres, in `[min_range_m, max_range_m]`; `max_range_m` means no echo.
    pub range_m: f64,
}

/// The readings taken at one robot pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    /// Time stamp, nanoseconds: the sensor's header stamp (since the epoch in a robot's bag, since the
    /// start of a simulated case).
    pub stamp_ns: u64,
    /// The robot (`base_link`) in the log's fixed frame: for a simulated case `odom`, the case's start
    /// frame (odometry plus compass); for a recorded log, the frame its poses are given in.
    pub robot_in_fixed: Pose2,
    /// Sensor kind.
    pub kind: SensorKind,
    /// Half of each beam's angular width, radians (the sonar half-cone).
    pub half_width_rad: f64,
    /// Smallest reportable range, metres.
    pub min_range_m: f64,
    /// Largest reportable range, metres: a reading at this value means nothing was seen.
    pub max_range_m: f64,
    /// The readings.
    pub readings: Vec<RangeReading>,
}

impl Scan {
    /// Whether `r` is a max-range (no echo) reading of this scan.
    pub fn is_max_range(&self, r: &RangeReading) -> bool {
        r.range_m >= self.max_range_m - 1e-6
    }

    /// This scan with its ranges cut at `range_m` (metres): readings beyond it become max-range ones
    /// of the new, shorter max range.
    pub fn cut_at(&self, range_m: f64) -> Scan {
        let max = self.max_range_m.min(range_m);
        let readings =
            self.readings.iter().map(|r| RangeReading { range_m: r.range_m.min(max), ..*r }).collect();
        Scan { max_range_m: max, readings, ..self.clone() }
    }
}
