//! Writing sensor logs: `/tf_static` mounts once, then each scan's pose on `/tf` and its readings on
//! `/sonar` or `/scan`, in time order.

use super::{create_writer_chunked, sonar_frame, BASE, LOG_FORMAT, LOG_VERSION, ODOM};
use crate::cdr::{self, CdrWriter};
use crate::error::{LogError, Result};
use crate::geom::Pose2;
use crate::provenance::Provenance;
use crate::scan::{Scan, SensorKind};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// A `geometry_msgs` translation and rotation `[x, y, z], [qx, qy, qz, qw]` of a planar pose.
fn transform_fields(p: &Pose2) -> ([f64; 3], [f64; 4]) {
    let iso = p.to_isometry3();
    let (t, q) = (iso.translation.vector, iso.rotation.coords);
    ([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
}

/// Writes one `geometry_msgs/TransformStamped` list as a `tf2_msgs/msg/TFMessage`.
fn tf_message(stamp_ns: u64, transforms: &[(&str, &str, Pose2)]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.u32(transforms.len() as u32);
    for (parent, child, p) in transforms {
        w.header(stamp_ns, parent);
        w.string(child);
        let (t, q) = transform_fields(p);
        for v in t.into_iter().chain(q) {
            w.f64(v);
        }
    }
    w.finish()
}

/// How a log is laid out.
#[derive(Debug, Clone)]
pub struct LogOptions {
    /// The frame the scans' poses are given in (`odom`; `map` for SLAM-corrected poses).
    pub fixed_frame: String,
    /// Chunk size, bytes (`None`: the mcap crate's default).
    pub chunk_size: Option<u64>,
    /// Chunk compression (`None`: uncompressed, what placelearn writes).
    pub compression: Option<mcap::Compression>,
}

impl Default for LogOptions {
    fn default() -> Self {
        Self { fixed_frame: ODOM.to_string(), chunk_size: None, compression: None }
    }
}

/// Writes sensor logs. Create it, add scans in time order, then call [`LogWriter::finish`].
pub struct LogWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    fixed_frame: String,
    ch_tf: u16,
    ch_tf_static: u16,
    ch_sonar: Option<u16>,
    ch_laser: Option<u16>,
    ch_odom: Option<u16>,
    range_schema: u16,
    laser_schema: u16,
    statics_written: bool,
    last_time: u64,
}

impl<W: Write + Seek> std::fmt::Debug for LogWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogWriter").field("last_time", &self.last_time).finish()
    }
}

impl<W: Write + Seek> LogWriter<W> {
    /// Starts a log, writing the metadata record (the provenance, `format` and `version`) first.
    pub fn new(out: W, provenance: &Provenance) -> Result<Self> {
        Self::with_options(out, provenance, &LogOptions::default())
    }

    /// [`LogWriter::new`] with a layout.
    pub fn with_options(out: W, provenance: &Provenance, options: &LogOptions) -> Result<Self> {
        let mut mcap = create_writer_chunked(
            out,
            LOG_FORMAT,
            LOG_VERSION,
            provenance.to_metadata(),
            options.chunk_size,
            options.compression,
        )?;
        let tf_schema =
            mcap.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", cdr::tf_message_schema().as_bytes())?;
        let range_schema =
            mcap.add_schema("sensor_msgs/msg/Range", "ros2msg", cdr::range_schema().as_bytes())?;
        let laser_schema =
            mcap.add_schema("sensor_msgs/msg/LaserScan", "ros2msg", cdr::laser_scan_schema().as_bytes())?;
        let ch_tf = mcap.add_channel(tf_schema, "/tf", "cdr", &BTreeMap::new())?;
        let mut static_md = BTreeMap::new();
        static_md.insert(
            "offered_qos_profiles".to_string(),
            "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false".to_string(),
        );
        let ch_tf_static = mcap.add_channel(tf_schema, "/tf_static", "cdr", &static_md)?;
        Ok(Self {
            mcap,
            fixed_frame: options.fixed_frame.clone(),
            ch_tf,
            ch_tf_static,
            ch_sonar: None,
            ch_laser: None,
            ch_odom: None,
            range_schema,
            laser_schema,
            statics_written: false,
            last_time: 0,
        })
    }

    fn write(&mut self, channel_id: u16, time: u64, data: &[u8]) -> Result<()> {
        if time < self.last_time {
            return Err(LogError::Log(format!(
                "scans must be written in time order ({time} ns after {} ns)",
                self.last_time
            )));
        }
        self.last_time = time;
        self.mcap.write_to_known_channel(
            &mcap::records::MessageHeader { channel_id, sequence: 0, log_time: time, publish_time: time },
            data,
        )?;
        Ok(())
    }

    fn write_statics(&mut self, scan: &Scan) -> Result<()> {
        if self.statics_written {
            return Ok(());
        }
        self.statics_written = true;
        let frames: Vec<(String, Pose2)> = match scan.kind {
            SensorKind::Sonar => {
                scan.readings.iter().enumerate().map(|(i, r)| (sonar_frame(i), r.sensor_in_robot)).collect()
            }
            SensorKind::Laser => vec![("laser".to_string(), laser_frame_pose(scan))],
        };
        let t: Vec<(&str, &str, Pose2)> = frames.iter().map(|(f, p)| (BASE, f.as_str(), *p)).collect();
        let msg = tf_message(scan.stamp_ns, &t);
        self.write(self.ch_tf_static, scan.stamp_ns, &msg)
    }

    /// Adds one scan: its pose on `/tf` and its readings on `/sonar` or `/scan`.
    ///
    /// Sonar scans keep their readings' order (reading `i` is sonar `i`). Laser scans must have evenly
    /// spaced bearings from one mount position.
    pub fn write_scan(&mut self, scan: &Scan) -> Result<()> {
        self.write_statics(scan)?;
        let t = scan.stamp_ns;
        let tf = tf_message(t, &[(self.fixed_frame.as_str(), BASE, scan.robot_in_fixed)]);
        self.write(self.ch_tf, t, &tf)?;
        match scan.kind {
            SensorKind::Sonar => {
                let ch = match self.ch_sonar {
                    Some(c) => c,
                    None => {
                        let c =
                            self.mcap.add_channel(self.range_schema, "/sonar", "cdr", &BTreeMap::new())?;
                        self.ch_sonar = Some(c);
                        c
                    }
                };
                for (i, r) in scan.readings.iter().enumerate() {
                    let mut w = CdrWriter::new();
                    w.header(t, &sonar_frame(i));
                    w.u8(0); // ULTRASOUND
                    w.f32((2.0 * scan.half_width_rad) as f32);
                    w.f32(scan.min_range_m as f32);
                    w.f32(scan.max_range_m as f32);
                    w.f32(r.range_m as f32);
                    let msg = w.finish();
                    self.write(ch, t, &msg)?;
                }
            }
            SensorKind::Laser => {
                let ch = match self.ch_laser {
                    Some(c) => c,
                    None => {
                        let c = self.mcap.add_channel(self.laser_schema, "/scan", "cdr", &BTreeMap::new())?;
                        self.ch_laser = Some(c);
                        c
                    }
                };
                let frame = laser_frame_pose(scan);
                let n = scan.readings.len();
                let a0 = scan
                    .readings
                    .first()
                    .map(|r| r.sensor_in_robot.heading_rad - frame.heading_rad)
                    .unwrap_or(0.0);
                let a1 = scan
                    .readings
                    .last()
                    .map(|r| r.sensor_in_robot.heading_rad - frame.heading_rad)
                    .unwrap_or(0.0);
                let inc = if n > 1 { (a1 - a0) / (n - 1) as f64 } else { 0.0 };
                let mut w = CdrWriter::new();
                w.header(t, "laser");
                w.f32(a0 as f32);
                w.f32(a1 as f32);
                w.f32(inc as f32);
                w.f32(0.0);
                w.f32(0.0);
                w.f32(scan.min_range_m as f32);
                w.f32(scan.max_range_m as f32);
                let ranges: Vec<f32> = scan
                    .readings
                    .iter()
                    .map(|r| if scan.is_max_range(r) { f32::INFINITY } else { r.range_m as f32 })
                    .collect();
                w.f32_seq(&ranges);
                w.f32_seq(&[]);
                let msg = w.finish();
                self.write(ch, t, &msg)?;
            }
        }
        Ok(())
    }

    /// Adds a raw odometry pose on `/odom` (`nav_msgs/msg/Odometry`, `odom` to `base_link`, covariances
    /// and twist zero); in time order with the scans.
    pub fn write_odometry(&mut self, stamp_ns: u64, pose: Pose2) -> Result<()> {
        let ch = match self.ch_odom {
            Some(c) => c,
            None => {
                let schema = self.mcap.add_schema(
                    "nav_msgs/msg/Odometry",
                    "ros2msg",
                    cdr::odometry_schema().as_bytes(),
                )?;
                let c = self.mcap.add_channel(schema, "/odom", "cdr", &BTreeMap::new())?;
                self.ch_odom = Some(c);
                c
            }
        };
        let mut w = CdrWriter::new();
        w.header(stamp_ns, ODOM);
        w.string(BASE);
        let (t, q) = transform_fields(&pose);
        // Pose, its covariance (unknown: zeros), twist and its covariance.
        for v in t.into_iter().chain(q).chain([0.0; 36 + 6 + 36]) {
            w.f64(v);
        }
        let msg = w.finish();
        self.write(ch, stamp_ns, &msg)
    }

    /// Writes the summary section and closes the file.
    pub fn finish(mut self) -> Result<()> {
        self.mcap.finish()?;
        Ok(())
    }
}

/// The laser's frame: at the first reading's mount position, facing the robot's heading.
fn laser_frame_pose(scan: &Scan) -> Pose2 {
    let m = scan.readings.first().map(|r| r.sensor_in_robot).unwrap_or_default();
    Pose2::new(m.x_m, m.y_m, 0.0)
}

/// Writes a whole log into a byte vector.
pub fn write_log_bytes(scans: &[Scan], provenance: &Provenance) -> Result<Vec<u8>> {
    write_log_with_odometry(scans, &[], provenance, &LogOptions::default())
}

/// Writes scans and raw odometry (each sorted by time) into one log, merged in time order.
pub fn write_log_with_odometry(
    scans: &[Scan],
    odometry: &[(u64, Pose2)],
    provenance: &Provenance,
    options: &LogOptions,
) -> Result<Vec<u8>> {
    let mut cur = std::io::Cursor::new(Vec::new());
    {
        let mut w = LogWriter::with_options(&mut cur, provenance, options)?;
        let mut odo = odometry.iter().peekable();
        for s in scans {
            while let Some((t, p)) = odo.next_if(|(t, _)| *t <= s.stamp_ns) {
                w.write_odometry(*t, *p)?;
            }
            w.write_scan(s)?;
        }
        for (t, p) in odo {
            w.write_odometry(*t, *p)?;
        }
        w.finish()?;
    }
    Ok(cur.into_inner())
}
