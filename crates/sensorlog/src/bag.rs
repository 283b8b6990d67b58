//! Sensor logs as MCAP files in the ROS 2 profile (message encoding `cdr`, schema encoding `ros2msg`).
//!
//! Topics:
//! - `/tf_static` (`tf2_msgs/msg/TFMessage`): `base_link` to each sensor frame (`sonar_00`.., `laser`),
//!   written once at the start;
//! - `/tf` (`tf2_msgs/msg/TFMessage`): `odom` (the case's start frame) to `base_link`, one per scan;
//! - `/sonar` (`sensor_msgs/msg/Range`, radiation type ULTRASOUND, `field_of_view` = 2 halfcone): one
//!   message per sonar reading, frame id naming the sonar;
//! - `/scan` (`sensor_msgs/msg/LaserScan`): one message per laser scan.
//!
//! A metadata record `placelearn` carries the format name and version and whatever the producer adds
//! (world, place, ground-truth pose, parameters, seed). Messages are written in time order across
//! channels. [`read_log`] turns any such log back into [`Scan`]s.

use crate::cdr::{self, CdrReader, CdrWriter};
use crate::error::{LogError, Result};
use crate::geom::Pose2;
use crate::scan::{RangeReading, Scan, SensorKind};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// Format name stored in the metadata record.
pub const LOG_FORMAT: &str = "placelearn-sensor-log";
/// Format version stored in the metadata record.
pub const LOG_VERSION: &str = "1";
/// Name of the metadata record.
pub const METADATA_NAME: &str = "placelearn";

const ODOM: &str = "odom";
const BASE: &str = "base_link";

fn quat_z(yaw: f64) -> (f64, f64) {
    ((yaw * 0.5).sin(), (yaw * 0.5).cos())
}

fn yaw_of(x: f64, y: f64, z: f64, w: f64) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Writes one `geometry_msgs/TransformStamped` list as a `tf2_msgs/msg/TFMessage`.
fn tf_message(stamp_ns: u64, transforms: &[(&str, &str, Pose2)]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.u32(transforms.len() as u32);
    for (parent, child, p) in transforms {
        w.header(stamp_ns, parent);
        w.string(child);
        w.f64(p.x_m);
        w.f64(p.y_m);
        w.f64(0.0);
        let (z, qw) = quat_z(p.heading_rad);
        w.f64(0.0);
        w.f64(0.0);
        w.f64(z);
        w.f64(qw);
    }
    w.finish()
}

/// Starts an MCAP file in the ROS 2 profile (chunked, uncompressed) and writes its `placelearn` metadata
/// record: `metadata` plus `format` and `version`. The one place where placelearn's MCAP writers start.
pub fn create_writer<W: Write + Seek>(
    out: W,
    format: &str,
    version: &str,
    metadata: BTreeMap<String, String>,
) -> Result<mcap::Writer<W>> {
    let mut mcap = mcap::WriteOptions::new()
        .compression(None)
        .profile("ros2")
        .library(concat!("placelearn ", env!("CARGO_PKG_VERSION")))
        .create(out)?;
    let mut md = metadata;
    md.insert("format".into(), format.into());
    md.insert("version".into(), version.into());
    mcap.write_metadata(&mcap::records::Metadata { name: METADATA_NAME.into(), metadata: md })?;
    Ok(mcap)
}

/// Name of the frame of sonar `i`.
pub fn sonar_frame(i: usize) -> String {
    format!("sonar_{i:02}")
}

/// Writes sensor logs. Create it, add scans in time order, then call [`LogWriter::finish`].
pub struct LogWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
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
    /// Starts a log, writing the metadata record first (`format` and `version` are added).
    pub fn new(out: W, metadata: BTreeMap<String, String>) -> Result<Self> {
        let mut mcap = create_writer(out, LOG_FORMAT, LOG_VERSION, metadata)?;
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
                scan.readings.iter().enumerate().map(|(i, r)| (sonar_frame(i), r.mount)).collect()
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
        let tf = tf_message(t, &[(ODOM, BASE, scan.pose)]);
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
                let a0 =
                    scan.readings.first().map(|r| r.mount.heading_rad - frame.heading_rad).unwrap_or(0.0);
                let a1 = scan.readings.last().map(|r| r.mount.heading_rad - frame.heading_rad).unwrap_or(0.0);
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
                let ranges: Vec<f32> = scan.readings.iter().map(|r| r.range_m as f32).collect();
                w.f32_seq(&ranges);
                w.f32_seq(&[]);
                let msg = w.finish();
                self.write(ch, t, &msg)?;
            }
        }
        Ok(())
    }

    /// Adds a raw odometry pose on `/odom_pose` (`geometry_msgs/msg/PoseStamped`, frame `odom`); in time
    /// order with the scans.
    pub fn write_odometry(&mut self, stamp_ns: u64, pose: Pose2) -> Result<()> {
        let ch = match self.ch_odom {
            Some(c) => c,
            None => {
                let schema = self.mcap.add_schema(
                    "geometry_msgs/msg/PoseStamped",
                    "ros2msg",
                    cdr::pose_stamped_schema().as_bytes(),
                )?;
                let c = self.mcap.add_channel(schema, "/odom_pose", "cdr", &BTreeMap::new())?;
                self.ch_odom = Some(c);
                c
            }
        };
        let mut w = CdrWriter::new();
        w.header(stamp_ns, ODOM);
        let (z, qw) = quat_z(pose.heading_rad);
        for v in [pose.x_m, pose.y_m, 0.0, 0.0, 0.0, z, qw] {
            w.f64(v);
        }
        let msg = w.finish();
        self.write(ch, stamp_ns, &msg)
    }

    /// Writes the summary and footer; the log is complete only after this.
    pub fn finish(mut self) -> Result<()> {
        self.mcap.finish()?;
        Ok(())
    }
}

/// The laser's frame: at the first reading's mount position, facing the robot's heading.
fn laser_frame_pose(scan: &Scan) -> Pose2 {
    let m = scan.readings.first().map(|r| r.mount).unwrap_or_default();
    Pose2::new(m.x_m, m.y_m, 0.0)
}

/// Writes a whole log into a byte vector.
pub fn write_log_bytes(scans: &[Scan], metadata: BTreeMap<String, String>) -> Result<Vec<u8>> {
    write_log_with_odometry(scans, &[], metadata)
}

/// Writes scans and raw odometry (each sorted by time) into one log, merged in time order.
pub fn write_log_with_odometry(
    scans: &[Scan],
    odometry: &[(u64, Pose2)],
    metadata: BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let mut cur = std::io::Cursor::new(Vec::new());
    {
        let mut w = LogWriter::new(&mut cur, metadata)?;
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

/// A log read back: its metadata and scans in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorLog {
    /// The `placelearn` metadata record (empty if the log has none).
    pub metadata: BTreeMap<String, String>,
    /// The scans.
    pub scans: Vec<Scan>,
}

struct LaserMsg {
    time: u64,
    frame: String,
    angle_min: f64,
    increment: f64,
    min: f64,
    max: f64,
    ranges: Vec<f32>,
}

struct RangeMsg {
    frame: String,
    fov: f64,
    min: f64,
    max: f64,
    range: f64,
}

fn cdr_err(topic: &str) -> impl Fn(cdr::CdrError) -> LogError + '_ {
    move |e| LogError::Cdr { topic: topic.to_string(), reason: e.0 }
}

fn finite(v: f64, what: &str) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(LogError::Log(format!("{what} is not finite ({v})")))
    }
}

/// Checks the CRC-32 that the DataEnd record keeps of everything before it (when it is not 0), so that a
/// corrupted record outside a chunk (metadata, schemas) is caught too; chunk CRCs are checked while reading.
pub fn check_data_section_crc(bytes: &[u8]) -> Result<()> {
    let mut pos = 8usize;
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let mut len = [0u8; 8];
        len.copy_from_slice(&bytes[pos + 1..pos + 9]);
        let len = u64::from_le_bytes(len);
        let body = pos + 9;
        let Some(end) =
            usize::try_from(len).ok().and_then(|l| body.checked_add(l)).filter(|&e| e <= bytes.len())
        else {
            return Err(LogError::Mcap(format!("record at offset {pos} runs past the end of the file")));
        };
        if op == 0x0F {
            if len >= 4 {
                let stored =
                    u32::from_le_bytes([bytes[body], bytes[body + 1], bytes[body + 2], bytes[body + 3]]);
                let computed = crc32fast::hash(&bytes[..pos]);
                if stored != 0 && stored != computed {
                    return Err(LogError::Mcap(format!(
                        "data section CRC mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupt"
                    )));
                }
            }
            return Ok(());
        }
        pos = end;
    }
    Err(LogError::Mcap("no DataEnd record: the file is truncated".into()))
}

/// Reads a sensor log (ours, or any ROS 2 MCAP with `/tf`, `/tf_static` and `Range` or `LaserScan`
/// messages) into scans. Readings are grouped into one scan per time stamp; each scan's pose is the latest
/// `odom -> base_link` transform at or before it.
pub fn read_log(bytes: &[u8]) -> Result<SensorLog> {
    check_data_section_crc(bytes)?;
    let mut metadata = BTreeMap::new();
    for rec in mcap::read::LinearReader::new(bytes)? {
        if let mcap::records::Record::Metadata(m) = rec? {
            if m.name == METADATA_NAME {
                metadata = m.metadata;
            }
        }
    }
    let mut statics: HashMap<String, Pose2> = HashMap::new();
    let mut poses: Vec<(u64, Pose2)> = Vec::new();
    let mut ranges: BTreeMap<u64, Vec<RangeMsg>> = BTreeMap::new();
    let mut lasers: Vec<LaserMsg> = Vec::new();
    for msg in mcap::MessageStream::new_with_options(bytes, mcap::read::Options::ValidateChunkCrcs.into())? {
        let msg = msg?;
        let topic = msg.channel.topic.as_str();
        let schema = msg.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
        if msg.channel.message_encoding != "cdr" {
            continue;
        }
        let e = cdr_err(topic);
        match schema {
            "tf2_msgs/msg/TFMessage" => {
                let mut r = CdrReader::new(&msg.data).map_err(&e)?;
                let n = r.seq_len(60).map_err(&e)?;
                for _ in 0..n {
                    let (_, parent) = r.header().map_err(&e)?;
                    let child = r.string().map_err(&e)?;
                    let (x, y, _z) = (r.f64().map_err(&e)?, r.f64().map_err(&e)?, r.f64().map_err(&e)?);
                    let (qx, qy, qz, qw) = (
                        r.f64().map_err(&e)?,
                        r.f64().map_err(&e)?,
                        r.f64().map_err(&e)?,
                        r.f64().map_err(&e)?,
                    );
                    let pose = Pose2::new(
                        finite(x, "transform x")?,
                        finite(y, "transform y")?,
                        finite(yaw_of(qx, qy, qz, qw), "transform rotation")?,
                    );
                    if topic == "/tf_static" && parent == BASE {
                        statics.insert(child, pose);
                    } else if parent == ODOM && child == BASE {
                        poses.push((msg.log_time, pose));
                    }
                }
            }
            "sensor_msgs/msg/Range" => {
                let mut r = CdrReader::new(&msg.data).map_err(&e)?;
                let (_, frame) = r.header().map_err(&e)?;
                let _radiation = r.u8().map_err(&e)?;
                let fov = f64::from(r.f32().map_err(&e)?);
                let min = f64::from(r.f32().map_err(&e)?);
                let max = f64::from(r.f32().map_err(&e)?);
                let range = f64::from(r.f32().map_err(&e)?);
                if !(fov.is_finite() && min.is_finite() && max.is_finite()) || min < 0.0 || max <= min {
                    return Err(LogError::Log(format!(
                        "{topic}: invalid Range limits (fov {fov}, min {min}, max {max})"
                    )));
                }
                ranges.entry(msg.log_time).or_default().push(RangeMsg { frame, fov, min, max, range });
            }
            "sensor_msgs/msg/LaserScan" => {
                let mut r = CdrReader::new(&msg.data).map_err(&e)?;
                let (_, frame) = r.header().map_err(&e)?;
                let a0 = f64::from(r.f32().map_err(&e)?);
                let _a1 = r.f32().map_err(&e)?;
                let inc = f64::from(r.f32().map_err(&e)?);
                let _ti = r.f32().map_err(&e)?;
                let _st = r.f32().map_err(&e)?;
                let min = f64::from(r.f32().map_err(&e)?);
                let max = f64::from(r.f32().map_err(&e)?);
                let v = r.f32_seq().map_err(&e)?;
                if !(a0.is_finite() && inc.is_finite() && min.is_finite() && max.is_finite()) || max <= min {
                    return Err(LogError::Log(format!("{topic}: invalid LaserScan header")));
                }
                lasers.push(LaserMsg {
                    time: msg.log_time,
                    frame,
                    angle_min: a0,
                    increment: inc,
                    min,
                    max,
                    ranges: v,
                });
            }
            _ => {}
        }
    }
    poses.sort_by_key(|p| p.0);
    let pose_at = |t: u64| -> Result<Pose2> {
        let i = poses.partition_point(|p| p.0 <= t);
        if i == 0 {
            return Err(LogError::Log(format!("no odom -> base_link pose at or before {t} ns")));
        }
        Ok(poses[i - 1].1)
    };
    let mount_of = |frame: &str| -> Result<Pose2> {
        statics
            .get(frame)
            .copied()
            .ok_or_else(|| LogError::Log(format!("no /tf_static transform base_link -> {frame}")))
    };
    let mut scans = Vec::new();
    for (t, msgs) in &ranges {
        let first = &msgs[0];
        let readings = msgs
            .iter()
            .map(|m| {
                Ok(RangeReading {
                    mount: mount_of(&m.frame)?,
                    range_m: if m.range.is_finite() { m.range.clamp(m.min, m.max) } else { m.max },
                })
            })
            .collect::<Result<Vec<_>>>()?;
        scans.push(Scan {
            stamp_ns: *t,
            pose: pose_at(*t)?,
            kind: SensorKind::Sonar,
            half_width_rad: first.fov * 0.5,
            min_range_m: first.min,
            max_range_m: first.max,
            readings,
        });
    }
    for LaserMsg { time: t, frame, angle_min: a0, increment: inc, min, max, ranges: v } in lasers {
        let m = mount_of(&frame)?;
        let readings = v
            .iter()
            .enumerate()
            .filter(|(_, &r)| !(r.is_finite() && f64::from(r) < min))
            .map(|(i, &r)| RangeReading {
                mount: Pose2::new(m.x_m, m.y_m, m.heading_rad + a0 + i as f64 * inc),
                range_m: if r.is_finite() { f64::from(r).min(max) } else { max },
            })
            .collect();
        scans.push(Scan {
            stamp_ns: t,
            pose: pose_at(t)?,
            kind: SensorKind::Laser,
            half_width_rad: inc.abs() * 0.5,
            min_range_m: min,
            max_range_m: max,
            readings,
        });
    }
    scans.sort_by_key(|s| s.stamp_ns);
    Ok(SensorLog { metadata, scans })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sonar ring's scans: 16 sonars every 22.5 degrees on a 0.225 m ring, the robot turning 1 degree a
    /// scan (what the simulator writes, made here without it).
    fn ring_scans(n: usize) -> Vec<Scan> {
        (0..n)
            .map(|k| Scan {
                stamp_ns: 1_000_000 * k as u64,
                pose: Pose2::new(0.01 * k as f64, -0.02 * k as f64, (k as f64).to_radians()),
                kind: SensorKind::Sonar,
                half_width_rad: 12.5f64.to_radians(),
                min_range_m: 0.15,
                max_range_m: 6.477,
                readings: (0..16)
                    .map(|i| {
                        let a = i as f64 * 22.5f64.to_radians();
                        RangeReading {
                            mount: Pose2::new(0.225 * a.cos(), 0.225 * a.sin(), a),
                            range_m: 0.0254 * (20 + 7 * i + k) as f64,
                        }
                    })
                    .collect(),
            })
            .collect()
    }

    #[test]
    fn sonar_log_round_trip() {
        let case_scans = ring_scans(45);
        let mut md = BTreeMap::new();
        md.insert("world".to_string(), "office".to_string());
        let bytes = write_log_bytes(&case_scans, md).unwrap_or_else(|e| panic!("{e}"));
        let log = read_log(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(log.metadata.get("world").map(String::as_str), Some("office"));
        assert_eq!(log.metadata.get("format").map(String::as_str), Some(LOG_FORMAT));
        assert_eq!(log.scans.len(), case_scans.len());
        for (a, b) in log.scans.iter().zip(&case_scans) {
            assert_eq!(a.stamp_ns, b.stamp_ns);
            assert_eq!(a.kind, SensorKind::Sonar);
            assert!((a.pose.heading_rad - b.pose.heading_rad).abs() < 1e-12);
            assert!((a.half_width_rad - b.half_width_rad).abs() < 1e-6);
            assert_eq!(a.readings.len(), 16);
            for (ra, rb) in a.readings.iter().zip(&b.readings) {
                assert!((ra.range_m - rb.range_m).abs() < 1e-5);
                assert!(crate::geom::wrap_angle(ra.mount.heading_rad - rb.mount.heading_rad).abs() < 1e-12);
                assert!((ra.mount.x_m - rb.mount.x_m).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn laser_log_round_trip() {
        let readings = (0..181)
            .map(|i| RangeReading {
                mount: Pose2::new(0.1, 0.0, (-90.0 + i as f64).to_radians()),
                range_m: 1.0 + i as f64 * 0.01,
            })
            .collect();
        let scan = Scan {
            stamp_ns: 5_000_000_000,
            pose: Pose2::new(1.0, 2.0, 0.5),
            kind: SensorKind::Laser,
            half_width_rad: 0.5f64.to_radians(),
            min_range_m: 0.0,
            max_range_m: 50.0,
            readings,
        };
        let bytes =
            write_log_bytes(std::slice::from_ref(&scan), BTreeMap::new()).unwrap_or_else(|e| panic!("{e}"));
        let log = read_log(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(log.scans.len(), 1);
        let got = &log.scans[0];
        assert_eq!(got.kind, SensorKind::Laser);
        assert_eq!(got.readings.len(), 181);
        for (a, b) in got.readings.iter().zip(&scan.readings) {
            assert!((a.mount.heading_rad - b.mount.heading_rad).abs() < 1e-5);
            assert!((a.range_m - b.range_m).abs() < 1e-5);
        }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(read_log(b"not an mcap file").is_err());
        let bytes = write_log_bytes(&ring_scans(45), BTreeMap::new()).unwrap_or_else(|e| panic!("{e}"));
        for cut in [8, bytes.len() / 2, bytes.len() - 3] {
            assert!(read_log(&bytes[..cut]).is_err(), "truncated at {cut}");
        }
    }
}
