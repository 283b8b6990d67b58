//! Reading sensor logs: any ROS 2 MCAP with `/tf`, `/tf_static` and `Range` or `LaserScan` messages, in one
//! pass of the mcap crate's sans-io reader with chunk and data-section CRCs validated.

use super::{BASE, METADATA_NAME, ODOM};
use crate::cdr::{self, CdrReader};
use crate::error::{LogError, Result};
use crate::geom::Pose2;
use crate::provenance::Provenance;
use crate::scan::{RangeReading, Scan, SensorKind};
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::{BTreeMap, HashMap};

/// A log read back: its provenance and scans in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorLog {
    /// The provenance in the `placelearn` metadata record (empty if the log has none).
    pub provenance: Provenance,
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

/// A `geometry_msgs/Transform` (`[x, y, z, qx, qy, qz, qw]`) as a planar pose: its x, y and yaw. A
/// rotation that is not a rotation (zero, or not finite) is refused.
pub(crate) fn planar_transform([x, y, z, qx, qy, qz, qw]: [f64; 7]) -> std::result::Result<Pose2, String> {
    if ![x, y, z].iter().all(|v| v.is_finite()) {
        return Err(format!("translation ({x}, {y}, {z}) is not finite"));
    }
    let q = Quaternion::new(qw, qx, qy, qz);
    let n = q.norm();
    if !(n.is_finite() && n > 1e-9) {
        return Err(format!("rotation ({qx}, {qy}, {qz}, {qw}) is not a rotation"));
    }
    let iso = Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(q));
    Ok(Pose2::from_isometry3(&iso))
}

/// A channel as the reader needs it.
struct ChannelInfo {
    topic: String,
    schema: String,
    cdr: bool,
}

/// One message of the file, decoded from its channel.
struct RawMessage<'a> {
    channel: &'a ChannelInfo,
    log_time: u64,
    data: &'a [u8],
}

/// Feeds `bytes` to a sans-io reader, calling `on_record` for each record it yields.
fn feed(
    bytes: &[u8],
    options: LinearReaderOptions,
    mut on_record: impl FnMut(u8, &[u8]) -> Result<()>,
) -> Result<()> {
    let mut reader = LinearReader::new_with_options(options.with_record_length_limit(bytes.len()));
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { opcode, data } => on_record(opcode, data)?,
        }
    }
    Ok(())
}

/// Walks every record of an MCAP file in file order (chunks decompressed), keeping schemas and
/// channels, and calls `on_message` for each message of a known channel and `on_metadata` for each
/// metadata record.
///
/// Integrity is the mcap crate's: a first pass over the top-level records (chunks whole) checks the
/// data section's CRC, so that a corrupt file is refused before any record in it is parsed; the second
/// checks each chunk's CRC before reading records out of it.
fn walk(
    bytes: &[u8],
    mut on_metadata: impl FnMut(mcap::records::Metadata),
    mut on_message: impl FnMut(RawMessage<'_>) -> Result<()>,
) -> Result<()> {
    let check = LinearReaderOptions::default().with_emit_chunks(true).with_validate_data_section_crc(true);
    feed(bytes, check, |_, _| Ok(()))?;
    let read =
        LinearReaderOptions::default().with_prevalidate_chunk_crcs(true).with_validate_chunk_crcs(true);
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
    feed(bytes, read, |opcode, data| {
        match mcap::parse_record(opcode, data)? {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let cdr = c.message_encoding == "cdr";
                channels.insert(c.id, ChannelInfo { topic: c.topic, schema, cdr });
            }
            Record::Message { header, data } => {
                let channel = channels.get(&header.channel_id).ok_or_else(|| {
                    LogError::Mcap(format!("message on unknown channel {}", header.channel_id))
                })?;
                on_message(RawMessage { channel, log_time: header.log_time, data: &data })?;
            }
            Record::Metadata(m) => on_metadata(m),
            _ => {}
        }
        Ok(())
    })
}

/// Reads a sensor log (ours, or any ROS 2 MCAP with `/tf`, `/tf_static` and `Range` or `LaserScan`
/// messages) into scans. Readings are grouped into one scan per time stamp; each scan's pose is the latest
/// `odom -> base_link` transform at or before it.
pub fn read_log(bytes: &[u8]) -> Result<SensorLog> {
    let mut metadata = BTreeMap::new();
    let mut statics: HashMap<String, Pose2> = HashMap::new();
    let mut poses: Vec<(u64, Pose2)> = Vec::new();
    let mut ranges: BTreeMap<u64, Vec<RangeMsg>> = BTreeMap::new();
    let mut lasers: Vec<LaserMsg> = Vec::new();
    let on_metadata = |m: mcap::records::Metadata| {
        if m.name == METADATA_NAME {
            metadata = m.metadata;
        }
    };
    walk(bytes, on_metadata, |msg| {
        let topic = msg.channel.topic.as_str();
        if !msg.channel.cdr {
            return Ok(());
        }
        let e = cdr_err(topic);
        match msg.channel.schema.as_str() {
            "tf2_msgs/msg/TFMessage" => {
                let mut r = CdrReader::new(msg.data).map_err(&e)?;
                let n = r.seq_len(60).map_err(&e)?;
                for _ in 0..n {
                    let (_, parent) = r.header().map_err(&e)?;
                    let child = r.string().map_err(&e)?;
                    let mut v = [0.0f64; 7];
                    for x in &mut v {
                        *x = r.f64().map_err(&e)?;
                    }
                    let pose = planar_transform(v).map_err(|reason| {
                        LogError::Log(format!("{topic}: transform {parent} -> {child}: {reason}"))
                    })?;
                    if topic == "/tf_static" && parent == BASE {
                        statics.insert(child, pose);
                    } else if parent == ODOM && child == BASE {
                        poses.push((msg.log_time, pose));
                    }
                }
            }
            "sensor_msgs/msg/Range" => {
                let mut r = CdrReader::new(msg.data).map_err(&e)?;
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
                let mut r = CdrReader::new(msg.data).map_err(&e)?;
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
        Ok(())
    })?;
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
                    sensor_in_robot: mount_of(&m.frame)?,
                    range_m: if m.range.is_finite() { m.range.clamp(m.min, m.max) } else { m.max },
                })
            })
            .collect::<Result<Vec<_>>>()?;
        scans.push(Scan {
            stamp_ns: *t,
            robot_in_fixed: pose_at(*t)?,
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
                sensor_in_robot: Pose2::new(m.x_m, m.y_m, m.heading_rad + a0 + i as f64 * inc),
                range_m: if r.is_finite() { f64::from(r).min(max) } else { max },
            })
            .collect();
        scans.push(Scan {
            stamp_ns: t,
            robot_in_fixed: pose_at(t)?,
            kind: SensorKind::Laser,
            half_width_rad: inc.abs() * 0.5,
            min_range_m: min,
            max_range_m: max,
            readings,
        });
    }
    scans.sort_by_key(|s| s.stamp_ns);
    let provenance = Provenance::from_metadata(&metadata)?;
    Ok(SensorLog { provenance, scans })
}
