// One file: the stream reader is one loop over records (chunks, transforms, scans placed at their stamps)
// whose parts share its state; decoding messages is `cdr.rs`'s.
//! Reading sensor logs: any ROS 2 MCAP (ours, or a robot's bag) with `sensor_msgs/msg/LaserScan` or
//! `sensor_msgs/msg/Range` messages and poses from `/tf` + `/tf_static` or from `nav_msgs/msg/Odometry`.
//!
//! The file is read as a stream, one record (a whole chunk) at a time, with the mcap crate's sans-io
//! reader: zstd, lz4 or no chunk compression, chunk CRCs checked before a chunk is parsed and the data
//! section's CRC at its end. Messages on topics that are not selected are never decoded. Transforms go
//! into a [`TransformBuffer`]; once the whole file is read, each scan is placed by looking
//! `fixed_frame <- base_frame` and `base_frame <- sensor frame` up at the scan's header stamp. A scan
//! whose pose cannot be had is skipped and counted in the [`ReadReport`], as is a reading that REP 117
//! calls invalid or that lies outside the message's `[range_min, range_max]`.

use super::METADATA_NAME;
use crate::cdr::{self, CdrReader};
use crate::error::{LogError, Result};
use crate::geom::Pose2;
use crate::provenance::Provenance;
use crate::scan::{RangeReading, Scan, SensorKind};
use crate::tf::{TfError, TransformBuffer};
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;

/// A log read back: its provenance and scans in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorLog {
    /// The provenance in the `placelearn` metadata record (empty if the log has none).
    pub provenance: Provenance,
    /// The scans.
    pub scans: Vec<Scan>,
}

const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
const RANGE: &str = "sensor_msgs/msg/Range";
const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
const ODOMETRY: &str = "nav_msgs/msg/Odometry";

/// Where the robot's pose in the fixed frame comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PoseSource {
    /// The transform tree of `/tf` and `/tf_static`.
    Tf,
    /// `nav_msgs/msg/Odometry` on this topic: each message is the transform `header.frame_id ->
    /// child_frame_id` at its header stamp, in place of any `/tf` transform to that child.
    Odometry {
        /// The topic (`/odom` on most robots).
        topic: String,
    },
}

/// How a log is read. The defaults follow REP 105 and tf2.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// The frame the grid is built in; `None`: `odom` if the log has it, else `map`.
    pub fixed_frame: Option<String>,
    /// The robot's body frame; `None`: `base_link` if the log has it, else `base_footprint`.
    pub base_frame: Option<String>,
    /// Where poses come from.
    pub pose_source: PoseSource,
    /// LaserScan and Range topics to read; empty: every one in the log.
    pub topics: Vec<String>,
    /// How far outside a transform's samples a lookup may hold the nearest one, nanoseconds.
    pub tolerance_ns: u64,
    /// The longest gap between two samples that is interpolated across, nanoseconds.
    pub max_gap_ns: u64,
    /// The most a sensor's plane may be tilted from the base's for a planar grid, radians (an upside-down
    /// mount is not a tilt: it mirrors the beams).
    pub max_tilt_rad: f64,
    /// Readings beyond this range (metres) are skipped as out of range, whatever a message's range_max;
    /// with it, no no-return value is looked for in the readings ([`crate::noreturn`]).
    pub max_range_m: Option<f64>,
    /// Refuse the log instead of skipping: a truncated file, a skipped scan, an ignored transform.
    pub strict: bool,
}

/// Extrapolation tolerance of [`ReadOptions::default`]: 50 ms.
pub const DEFAULT_TOLERANCE_NS: u64 = 50_000_000;
/// Largest interpolated gap of [`ReadOptions::default`]: 1 s.
pub const DEFAULT_MAX_GAP_NS: u64 = 1_000_000_000;
/// Largest sensor tilt of [`ReadOptions::default`], degrees.
pub const DEFAULT_MAX_TILT_DEG: f64 = 10.0;

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            fixed_frame: None,
            base_frame: None,
            pose_source: PoseSource::Tf,
            topics: Vec::new(),
            tolerance_ns: DEFAULT_TOLERANCE_NS,
            max_gap_ns: DEFAULT_MAX_GAP_NS,
            max_tilt_rad: DEFAULT_MAX_TILT_DEG.to_radians(),
            max_range_m: None,
            strict: false,
        }
    }
}

/// Why a scan was left out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ScanSkip {
    /// Stamped before the first pose (beyond the tolerance).
    BeforeFirstPose,
    /// Stamped after the last pose (beyond the tolerance).
    AfterLastPose,
    /// Stamped in a gap between poses longer than the largest interpolated one.
    PoseGap,
    /// Its sensor frame is not connected to the base frame.
    NoMount,
    /// Its sensor is tilted beyond what a planar grid can use.
    Tilted,
    /// Its header (angles, limits) makes no sense.
    InvalidHeader,
    /// More beams than [`MAX_LASER_BEAMS`].
    TooManyBeams,
}

/// Most beams a LaserScan may hold: planar lidars give a few thousand (a SICK LMS 1xx 1,141, a Hokuyo
/// UTM 1,081, a 3-D lidar flattened one per column, 2,048); a scan with more is skipped unread, so a
/// small compressed bag declaring millions of beams a scan cannot fill memory.
pub const MAX_LASER_BEAMS: usize = 100_000;

impl ScanSkip {
    /// The reason in words.
    pub fn describe(self) -> &'static str {
        match self {
            ScanSkip::BeforeFirstPose => "before the first pose",
            ScanSkip::AfterLastPose => "after the last pose",
            ScanSkip::PoseGap => "in a gap between poses",
            ScanSkip::NoMount => "sensor frame not connected",
            ScanSkip::Tilted => "sensor tilted",
            ScanSkip::InvalidHeader => "invalid header",
            ScanSkip::TooManyBeams => "more than 100000 beams",
        }
    }
}

/// Why a reading was left out (REP 117, and the message's own limits).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ReadingSkip {
    /// NaN: the sensor says the reading is invalid.
    Invalid,
    /// -Inf, or below range_min: too close to measure.
    TooClose,
    /// A finite range beyond range_max (or beyond [`ReadOptions::max_range_m`]).
    OutOfRange,
}

impl ReadingSkip {
    /// The reason in words.
    pub fn describe(self) -> &'static str {
        match self {
            ReadingSkip::Invalid => "invalid (NaN)",
            ReadingSkip::TooClose => "too close",
            ReadingSkip::OutOfRange => "beyond range_max or the max range given",
        }
    }
}

/// What reading a log found and left out.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadReport {
    /// The fixed frame the scans' poses are in.
    pub fixed_frame: String,
    /// The base frame.
    pub base_frame: String,
    /// Scans placed.
    pub scans_used: usize,
    /// Scans left out, by reason.
    pub scans_skipped: BTreeMap<ScanSkip, usize>,
    /// Readings left out of placed scans, by reason.
    pub readings_skipped: BTreeMap<ReadingSkip, u64>,
    /// Where the file was cut off, if it was (the complete chunks before the cut were read).
    pub truncated: Option<String>,
    /// What else was ignored or decided, one line each (a fixed-distance Range topic, a refused
    /// transform, a no-return value found).
    pub notes: Vec<String>,
    /// The laser's no-return value found in the readings ([`crate::noreturn`]; not looked for with
    /// [`ReadOptions::max_range_m`]).
    pub no_return: Option<crate::noreturn::NoReturn>,
}

impl ReadReport {
    /// Scans left out, all reasons.
    pub fn skipped(&self) -> usize {
        self.scans_skipped.values().sum()
    }

    /// One line: scans used and skipped (why), readings skipped (why).
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} scans used in frame {} (base {})",
            self.scans_used, self.fixed_frame, self.base_frame
        );
        if self.skipped() > 0 {
            let why: Vec<String> =
                self.scans_skipped.iter().map(|(k, n)| format!("{n} {}", k.describe())).collect();
            s += &format!(", {} skipped ({})", self.skipped(), why.join(", "));
        }
        let readings: u64 = self.readings_skipped.values().sum();
        if readings > 0 {
            let why: Vec<String> =
                self.readings_skipped.iter().map(|(k, n)| format!("{n} {}", k.describe())).collect();
            s += &format!("; {readings} readings skipped ({})", why.join(", "));
        }
        s
    }
}

/// One scan as read, before its pose is known.
struct RawScan {
    stamp_ns: u64,
    topic: String,
    kind: RawKind,
}

enum RawKind {
    Laser {
        frame: String,
        angle_min: f64,
        increment: f64,
        min: f64,
        max: f64,
        ranges: Vec<f32>,
    },
    /// Range messages sharing one stamp: one reading each.
    Sonar {
        fov: f64,
        min: f64,
        max: f64,
        readings: Vec<(String, f32)>,
    },
}

/// A `geometry_msgs/Transform` or `Pose` (`[x, y, z, qx, qy, qz, qw]`) as an isometry; a rotation
/// that is not one (zero, or not finite) is refused, a non-unit one normalised.
pub(crate) fn isometry([x, y, z, qx, qy, qz, qw]: [f64; 7]) -> std::result::Result<Isometry3<f64>, String> {
    if ![x, y, z].iter().all(|v| v.is_finite()) {
        return Err(format!("translation ({x}, {y}, {z}) is not finite"));
    }
    let q = Quaternion::new(qw, qx, qy, qz);
    let n = q.norm();
    if !(n.is_finite() && n > 1e-9) {
        return Err(format!("rotation ({qx}, {qy}, {qz}, {qw}) is not a rotation"));
    }
    Ok(Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(q)))
}

/// A channel as the reader needs it.
struct ChannelInfo {
    topic: String,
    schema: String,
    cdr: bool,
    /// Messages seen so far (for naming a bad one).
    count: u64,
}

/// Largest record (a decompressed chunk) read, bytes: rosbag2 writes chunks of under 1 MiB, other
/// recorders a few MiB; a corrupt chunk header cannot make the reader allocate more.
pub const MAX_RECORD_BYTES: usize = 256 << 20;

/// Watches the file's top-level records as their bytes are read, and refuses a chunk that declares more
/// than [`MAX_RECORD_BYTES`] uncompressed before the reader decompresses it (the mcap reader checks the
/// declared size only against a chunk CRC, and a chunk whose CRC is 0 has none: 130 KB declaring 4 GiB
/// took 33 s of CPU to fail).
#[derive(Debug)]
struct ChunkGuard {
    /// File offset of the next byte to be seen.
    pos: u64,
    /// File offset of the next top-level record's opcode.
    next: u64,
    /// That record's first bytes, while they are collected.
    header: Vec<u8>,
}

/// Opcode of an MCAP chunk record.
const CHUNK_OPCODE: u8 = 0x06;
/// Opcode and length of a record, then a chunk's start and end times and its uncompressed size.
const CHUNK_HEAD_BYTES: usize = 1 + 8 + 24;

impl ChunkGuard {
    fn new() -> Self {
        // After the 8-byte magic.
        Self { pos: 0, next: 8, header: Vec::with_capacity(CHUNK_HEAD_BYTES) }
    }

    fn see(&mut self, bytes: &[u8]) -> Result<()> {
        let (start, end) = (self.pos, self.pos + bytes.len() as u64);
        self.pos = end;
        let mut at = start.max(self.next);
        while at < end {
            let need = if self.header.len() >= 9 { CHUNK_HEAD_BYTES } else { 9 };
            let take = (need - self.header.len()).min((end - at) as usize);
            let i = (at - start) as usize;
            self.header.extend_from_slice(&bytes[i..i + take]);
            at += take as u64;
            if self.header.len() < need {
                break;
            }
            let len = u64::from_le_bytes(self.header[1..9].try_into().unwrap_or_default());
            if self.header.len() == 9 && self.header[0] == CHUNK_OPCODE && len >= 24 {
                continue;
            }
            if self.header.len() == CHUNK_HEAD_BYTES {
                let size = u64::from_le_bytes(self.header[25..33].try_into().unwrap_or_default());
                if size > MAX_RECORD_BYTES as u64 {
                    return Err(LogError::Mcap(format!(
                        "the chunk at byte {} declares {} uncompressed, more than the {} a chunk may hold",
                        self.next,
                        crate::input::human_bytes(size),
                        crate::input::human_bytes(MAX_RECORD_BYTES as u64)
                    )));
                }
            }
            self.next = self.next.saturating_add(9).saturating_add(len);
            self.header.clear();
            at = at.max(self.next);
        }
        Ok(())
    }
}

/// Feeds a stream of `len` bytes to a sans-io reader, calling `on_record` for each record it yields.
/// Returns whether the stream ended in the middle of a record (truncated), with the bytes read when it
/// did; a record that would run past the end is not read (nor allocated for).
fn feed(
    mut src: impl Read,
    len: u64,
    options: LinearReaderOptions,
    mut on_record: impl FnMut(u8, &[u8]) -> Result<()>,
) -> Result<Option<u64>> {
    let mut reader = LinearReader::new_with_options(options);
    let mut guard = ChunkGuard::new();
    let mut offset = 0u64;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) if offset.saturating_add(need as u64) > len => {
                if offset <= 8 {
                    return Err(mcap::McapError::UnexpectedEof.into());
                }
                return Ok(Some(offset));
            }
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need);
                let mut filled = 0;
                while filled < buf.len() {
                    match src.read(&mut buf[filled..]) {
                        Ok(0) => break,
                        Ok(n) => filled += n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(LogError::Mcap(format!("reading: {e}"))),
                    }
                }
                guard.see(&buf[..filled])?;
                offset += filled as u64;
                reader.notify_read(filled);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => on_record(opcode, data)?,
            Err(mcap::McapError::UnexpectedEof) if offset > 8 => return Ok(Some(offset)),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(None)
}

/// The messages of a file, decoded as far as the reader needs them.
struct Collected {
    metadata: BTreeMap<String, String>,
    /// `(parent, child, stamp, parent_from_child, static)`.
    transforms: Vec<(String, String, u64, Isometry3<f64>, bool)>,
    /// `(parent, child, stamp, pose)` from the odometry topic.
    odometry: Vec<(String, String, u64, Isometry3<f64>)>,
    scans: Vec<RawScan>,
    report: ReadReport,
    /// LaserScan and Range topics of the file, with their schema.
    sensor_topics: BTreeMap<String, String>,
    /// Topics of `nav_msgs/msg/Odometry` (for a hint when the transforms give no pose).
    odometry_topics: Vec<String>,
}

/// Reads a header, a child frame id and seven doubles (translation or position, then a quaternion): a
/// `geometry_msgs/TransformStamped`, and the start of a `nav_msgs/Odometry`.
fn stamped_transform(
    r: &mut CdrReader<'_>,
) -> std::result::Result<(u64, String, String, [f64; 7]), cdr::CdrError> {
    let (stamp, parent) = r.header()?;
    let child = r.string()?;
    let mut v = [0.0f64; 7];
    for x in &mut v {
        *x = r.f64()?;
    }
    Ok((stamp, parent, child, v))
}

/// Counts a refused transform under its topic and edge, keeping the first reason.
fn refuse(
    refused: &mut BTreeMap<String, (u64, String)>,
    topic: &str,
    parent: &str,
    child: &str,
    index: u64,
    why: String,
) {
    refused
        .entry(format!("{topic}: {parent} -> {child}"))
        .or_insert((0, format!("message {index}: {why}")))
        .0 += 1;
}

fn read_messages(src: impl Read, len: u64, options: &ReadOptions) -> Result<Collected> {
    let mut c = Collected {
        metadata: BTreeMap::new(),
        transforms: Vec::new(),
        odometry: Vec::new(),
        scans: Vec::new(),
        report: ReadReport::default(),
        sensor_topics: BTreeMap::new(),
        odometry_topics: Vec::new(),
    };
    let mut fixed_distance: BTreeMap<String, f64> = BTreeMap::new();
    let mut bad_transforms: BTreeMap<String, (u64, String)> = BTreeMap::new();
    let odom_topic = match &options.pose_source {
        PoseSource::Odometry { topic } => Some(topic.as_str()),
        PoseSource::Tf => None,
    };
    let selected = |topic: &str| options.topics.is_empty() || options.topics.iter().any(|t| t == topic);
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
    let opts = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_record_length_limit(MAX_RECORD_BYTES);
    let truncated = feed(src, len, opts, |opcode, data| {
        match mcap::parse_record(opcode, data)? {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(ch) => {
                let schema = schemas.get(&ch.schema_id).cloned().unwrap_or_default();
                if schema == LASER_SCAN || schema == RANGE {
                    c.sensor_topics.insert(ch.topic.clone(), schema.clone());
                }
                if schema == ODOMETRY {
                    c.odometry_topics.push(ch.topic.clone());
                }
                if odom_topic == Some(ch.topic.as_str()) && schema != ODOMETRY {
                    return Err(LogError::Log(format!(
                        "pose topic {} holds {schema}, not {ODOMETRY}",
                        ch.topic
                    )));
                }
                let cdr = ch.message_encoding == "cdr";
                channels.insert(ch.id, ChannelInfo { topic: ch.topic, schema, cdr, count: 0 });
            }
            Record::Message { header, data } => {
                let ch = channels.get_mut(&header.channel_id).ok_or_else(|| {
                    LogError::Mcap(format!("message on unknown channel {}", header.channel_id))
                })?;
                let index = ch.count;
                ch.count += 1;
                if !ch.cdr {
                    return Ok(());
                }
                let topic = ch.topic.as_str();
                let e = |err: cdr::CdrError| LogError::Cdr {
                    topic: topic.to_string(),
                    reason: format!("message {index}: {}", err.0),
                };
                match ch.schema.as_str() {
                    TF_MESSAGE if topic == "/tf" || topic == "/tf_static" => {
                        let is_static = topic == "/tf_static";
                        let mut r = CdrReader::new(&data).map_err(e)?;
                        let n = r.seq_len(60).map_err(e)?;
                        for _ in 0..n {
                            let (stamp, parent, child, v) = stamped_transform(&mut r).map_err(e)?;
                            match isometry(v) {
                                Ok(iso) => c.transforms.push((parent, child, stamp, iso, is_static)),
                                Err(why) => refuse(&mut bad_transforms, topic, &parent, &child, index, why),
                            }
                        }
                    }
                    ODOMETRY if odom_topic == Some(topic) => {
                        // An Odometry starts as a TransformStamped does: header, child frame, then the
                        // pose's position and orientation.
                        let mut r = CdrReader::new(&data).map_err(e)?;
                        let (stamp, parent, child, v) = stamped_transform(&mut r).map_err(e)?;
                        match isometry(v) {
                            Ok(iso) => c.odometry.push((parent, child, stamp, iso)),
                            Err(why) => refuse(&mut bad_transforms, topic, &parent, &child, index, why),
                        }
                    }
                    RANGE if selected(topic) => {
                        let mut r = CdrReader::new(&data).map_err(e)?;
                        let (stamp, frame) = r.header().map_err(e)?;
                        let _radiation = r.u8().map_err(e)?;
                        let fov = f64::from(r.f32().map_err(e)?);
                        let min = f64::from(r.f32().map_err(e)?);
                        let max = f64::from(r.f32().map_err(e)?);
                        let range = r.f32().map_err(e)?;
                        let stamp = if stamp == 0 { header.log_time } else { stamp };
                        if min == max && min.is_finite() {
                            fixed_distance.insert(topic.to_string(), min);
                            return Ok(());
                        }
                        // A zero field of view is no cone at all.
                        let valid = fov.is_finite() && fov > 0.0 && min.is_finite() && min >= 0.0;
                        if !(valid && max.is_finite() && max > min) {
                            *c.report.scans_skipped.entry(ScanSkip::InvalidHeader).or_default() += 1;
                            return Ok(());
                        }
                        let grouped = match c.scans.last_mut() {
                            Some(RawScan {
                                stamp_ns,
                                kind: RawKind::Sonar { readings, fov: f, min: a, max: b },
                                ..
                            }) if *stamp_ns == stamp && (*f, *a, *b) == (fov, min, max) => {
                                readings.push((frame.clone(), range));
                                true
                            }
                            _ => false,
                        };
                        if !grouped {
                            c.scans.push(RawScan {
                                stamp_ns: stamp,
                                topic: topic.to_string(),
                                kind: RawKind::Sonar { fov, min, max, readings: vec![(frame, range)] },
                            });
                        }
                    }
                    LASER_SCAN if selected(topic) => {
                        let mut r = CdrReader::new(&data).map_err(e)?;
                        let (stamp, frame) = r.header().map_err(e)?;
                        let a0 = f64::from(r.f32().map_err(e)?);
                        let _a1 = r.f32().map_err(e)?;
                        let inc = f64::from(r.f32().map_err(e)?);
                        let _ti = r.f32().map_err(e)?;
                        let _st = r.f32().map_err(e)?;
                        let min = f64::from(r.f32().map_err(e)?);
                        let max = f64::from(r.f32().map_err(e)?);
                        let beams = r.seq_len(4).map_err(e)?;
                        if beams > MAX_LASER_BEAMS {
                            *c.report.scans_skipped.entry(ScanSkip::TooManyBeams).or_default() += 1;
                            return Ok(());
                        }
                        let ranges =
                            (0..beams).map(|_| r.f32()).collect::<Result<Vec<f32>, _>>().map_err(e)?;
                        let stamp = if stamp == 0 { header.log_time } else { stamp };
                        // Beams at one angle (an increment of 0) are no scan.
                        let spread = ranges.len() < 2 || inc != 0.0;
                        let valid =
                            a0.is_finite() && inc.is_finite() && spread && min.is_finite() && min >= 0.0;
                        if !(valid && max.is_finite() && max > min) {
                            *c.report.scans_skipped.entry(ScanSkip::InvalidHeader).or_default() += 1;
                            return Ok(());
                        }
                        c.scans.push(RawScan {
                            stamp_ns: stamp,
                            topic: topic.to_string(),
                            kind: RawKind::Laser { frame, angle_min: a0, increment: inc, min, max, ranges },
                        });
                    }
                    _ => {}
                }
            }
            Record::Metadata(m) if m.name == METADATA_NAME => c.metadata = m.metadata,
            _ => {}
        }
        Ok(())
    })?;
    if let Some(at) = truncated {
        let what = format!("file ends in the middle of a record (after {at} bytes); read what came before");
        if options.strict {
            return Err(LogError::Log(format!("truncated: {what}")));
        }
        c.report.truncated = Some(what);
    }
    for (topic, range) in fixed_distance {
        c.report.notes.push(format!("{topic}: fixed-distance Range sensor (min = max = {range} m), ignored"));
    }
    for (what, (n, first)) in bad_transforms {
        c.report.notes.push(format!("{what}: {n} transforms refused ({first})"));
    }
    for t in &options.topics {
        match c.sensor_topics.get(t) {
            Some(_) => {}
            None => {
                let have: Vec<&str> = c.sensor_topics.keys().map(String::as_str).collect();
                return Err(LogError::Log(format!(
                    "topic {t} is not a LaserScan or Range topic of the log (those are: {})",
                    if have.is_empty() { "none".to_string() } else { have.join(", ") }
                )));
            }
        }
    }
    if let Some(topic) = odom_topic.filter(|t| !c.odometry_topics.iter().any(|o| o == t)) {
        return Err(LogError::Log(format!("pose topic {topic} is not in the log")));
    }
    Ok(c)
}

/// Where a sensor frame sits on the robot, as far as a planar grid needs it.
struct Mount {
    base_from_sensor: Isometry3<f64>,
}

impl Mount {
    /// The mount of `base_from_sensor`, refused when the sensor's plane is tilted more than `max_tilt`.
    fn new(base_from_sensor: Isometry3<f64>, max_tilt_rad: f64) -> std::result::Result<Self, f64> {
        let z = base_from_sensor.rotation * Vector3::z();
        let tilt = z.z.abs().clamp(0.0, 1.0).acos();
        if tilt > max_tilt_rad {
            return Err(tilt);
        }
        Ok(Self { base_from_sensor })
    }

    /// The beam at `angle_rad` in the sensor's plane, in the base's plane: its origin and heading, and
    /// the factor turning a range along the beam into a range in the plane.
    fn beam(&self, angle_rad: f64) -> (Pose2, f64) {
        let t = self.base_from_sensor.translation.vector;
        let d = self.base_from_sensor.rotation * Vector3::new(angle_rad.cos(), angle_rad.sin(), 0.0);
        (Pose2::new(t.x, t.y, d.y.atan2(d.x)), d.x.hypot(d.y))
    }
}

fn tf_skip(e: &TfError) -> ScanSkip {
    match e {
        TfError::BeforeFirst { .. } => ScanSkip::BeforeFirstPose,
        TfError::AfterLast { .. } => ScanSkip::AfterLastPose,
        TfError::Gap { .. } => ScanSkip::PoseGap,
        _ => ScanSkip::NoMount,
    }
}

/// The readings of one raw scan, placed: REP 117 applied, the mount's geometry applied.
fn readings(
    raw: &RawScan,
    mounts: &mut dyn FnMut(&str) -> std::result::Result<Mount, ScanSkip>,
    cap_m: f64,
    no_return_m: f64,
    skipped: &mut BTreeMap<ReadingSkip, u64>,
) -> std::result::Result<(SensorKind, f64, f64, f64, Vec<RangeReading>), ScanSkip> {
    let mut classify = |v: f32, min: f64, max: f64| -> Option<f64> {
        let r = f64::from(v);
        let why = if r.is_nan() {
            ReadingSkip::Invalid
        } else if r == f64::INFINITY {
            return Some(max);
        } else if r < min {
            ReadingSkip::TooClose
        } else if r > max + 1e-6 {
            ReadingSkip::OutOfRange
        } else {
            return Some(r.min(max));
        };
        *skipped.entry(why).or_default() += 1;
        None
    };
    match &raw.kind {
        RawKind::Laser { frame, angle_min, increment, min, max, ranges } => {
            let mount = mounts(frame)?;
            let msg_max = *max;
            let max = max.min(cap_m).min(no_return_m);
            let mut out = Vec::with_capacity(ranges.len());
            for (i, &v) in ranges.iter().enumerate() {
                // The log's no-return value (and anything above it up to range_max) is no return.
                let code = (no_return_m..=msg_max).contains(&f64::from(v));
                if let Some(r) = if code { Some(max) } else { classify(v, *min, max) } {
                    let (beam, scale) = mount.beam(angle_min + i as f64 * increment);
                    // No return stays no return on a tilted mount; a range is brought into the plane.
                    let range_m = if r >= max { max } else { (r * scale).clamp(*min, max) };
                    out.push(RangeReading { sensor_in_robot: beam, range_m });
                }
            }
            Ok((SensorKind::Laser, increment.abs() * 0.5, *min, max, out))
        }
        RawKind::Sonar { fov, min, max, readings } => {
            let max = max.min(cap_m);
            let mut out = Vec::with_capacity(readings.len());
            for (frame, v) in readings {
                let mount = mounts(frame)?;
                if let Some(r) = classify(*v, *min, max) {
                    let (beam, scale) = mount.beam(0.0);
                    let range_m = if r >= max { max } else { (r * scale).clamp(*min, max) };
                    out.push(RangeReading { sensor_in_robot: beam, range_m });
                }
            }
            Ok((SensorKind::Sonar, fov * 0.5, *min, max, out))
        }
    }
}

/// Picks `wanted`, or the first of `defaults` the buffer knows.
fn pick_frame(
    tf: &TransformBuffer,
    wanted: &Option<String>,
    defaults: [&str; 2],
    what: &str,
) -> Result<String> {
    if let Some(f) = wanted {
        if !tf.has_frame(f) {
            return Err(LogError::Log(format!(
                "{what} frame '{f}' is not in the log's transforms (frames: {})",
                tf.frames().join(", ")
            )));
        }
        return Ok(f.clone());
    }
    defaults.iter().find(|f| tf.has_frame(f)).map(|f| f.to_string()).ok_or_else(|| {
        let frames = tf.frames();
        LogError::Log(format!(
            "no {} or {} frame in the log's transforms (frames: {}); name the {what} frame",
            defaults[0],
            defaults[1],
            if frames.is_empty() { "none".to_string() } else { frames.join(", ") }
        ))
    })
}

/// A log read and its scans' poses resolved: the scans, kept compact (as their messages had them), are
/// placed anew each time [`PlacedLog::scans`] is walked, so a long log's scans never need to be held
/// as [`Scan`]s all at once.
pub struct PlacedLog {
    raw: Vec<RawScan>,
    /// Indices into `raw` of the scans that were placed.
    usable: Vec<usize>,
    tf: TransformBuffer,
    fixed: String,
    base: String,
    /// Mounts whose chain to the base frame is static, looked up once.
    static_mounts: HashMap<String, Isometry3<f64>>,
    cap_m: f64,
    /// The no-return value found in the laser readings ([`crate::noreturn`]), or infinity.
    no_return_m: f64,
    max_tilt_rad: f64,
}

impl std::fmt::Debug for PlacedLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlacedLog").field("scans", &self.usable.len()).field("fixed", &self.fixed).finish()
    }
}

/// Why one raw scan could not be placed, with what to tell.
struct Unplaced {
    why: ScanSkip,
    failure: Option<String>,
    tilt: Option<(String, f64)>,
}

impl PlacedLog {
    /// Places one raw scan: its robot pose and mounts at its stamp, its readings by REP 117.
    fn place(
        &self,
        raw: &RawScan,
        skipped: &mut BTreeMap<ReadingSkip, u64>,
    ) -> std::result::Result<Scan, Unplaced> {
        let t = raw.stamp_ns;
        let fail = |e: &TfError| Unplaced {
            why: tf_skip(e),
            failure: Some(format!("{} scan at {t} ns: {e}", raw.topic)),
            tilt: None,
        };
        let robot = self.tf.lookup(&self.fixed, &self.base, t).map_err(|e| fail(&e))?;
        let mut unplaced = None;
        let mut mounts = |frame: &str| -> std::result::Result<Mount, ScanSkip> {
            let iso = match self.static_mounts.get(frame) {
                Some(iso) => *iso,
                None => self.tf.lookup(&self.base, frame, t).map_err(|e| {
                    let u = fail(&e);
                    let why = u.why;
                    unplaced = Some(u);
                    why
                })?,
            };
            Mount::new(iso, self.max_tilt_rad).map_err(|tilt| {
                unplaced = Some(Unplaced {
                    why: ScanSkip::Tilted,
                    failure: None,
                    tilt: Some((frame.to_string(), tilt)),
                });
                ScanSkip::Tilted
            })
        };
        match readings(raw, &mut mounts, self.cap_m, self.no_return_m, skipped) {
            Ok((kind, half_width_rad, min_range_m, max_range_m, readings)) => Ok(Scan {
                stamp_ns: t,
                robot_in_fixed: Pose2::from_isometry3(&robot),
                kind,
                half_width_rad,
                min_range_m,
                max_range_m,
                readings,
            }),
            Err(why) => Err(unplaced.unwrap_or(Unplaced { why, failure: None, tilt: None })),
        }
    }

    /// Scans placed.
    pub fn len(&self) -> usize {
        self.usable.len()
    }

    /// Whether no scan was placed (never, for a log that [`open_log`] returned).
    pub fn is_empty(&self) -> bool {
        self.usable.is_empty()
    }

    /// The placed scans in file order, made anew on each call (the same each time).
    pub fn scans(&self) -> impl Iterator<Item = Scan> + '_ {
        (0..self.len()).filter_map(|i| self.scan(i))
    }

    /// The stamps of the placed scans, nanoseconds, in file order (nothing is placed to give them).
    pub fn stamps(&self) -> impl Iterator<Item = u64> + '_ {
        self.usable.iter().map(|&i| self.raw[i].stamp_ns)
    }

    /// The `index`-th placed scan, made anew.
    pub fn scan(&self, index: usize) -> Option<Scan> {
        let raw = &self.raw[*self.usable.get(index)?];
        self.place(raw, &mut BTreeMap::new()).ok()
    }
}

/// Reads a sensor log from a stream of `len` bytes (a file: it is read once, front to back, and never
/// held whole) and resolves every scan's pose. Returns the log's provenance, what was used and skipped,
/// and the placed scans. Fails when no scan is usable, and under [`ReadOptions::strict`] when any was
/// skipped.
pub fn open_log(
    src: impl Read,
    len: u64,
    options: &ReadOptions,
) -> Result<(Provenance, ReadReport, PlacedLog)> {
    let c = read_messages(src, len, options)?;
    let mut report = c.report;
    let mut tf = TransformBuffer::new(options.tolerance_ns, options.max_gap_ns);
    let odom_children: Vec<&str> = c.odometry.iter().map(|o| o.1.as_str()).collect();
    let mut replaced = 0usize;
    let mut refused: BTreeMap<String, (usize, String)> = BTreeMap::new();
    for (parent, child, stamp, iso, is_static) in &c.transforms {
        if !is_static && odom_children.contains(&child.as_str()) {
            replaced += 1;
            continue;
        }
        let r = if *is_static {
            tf.set_static(parent, child, *iso)
        } else {
            tf.push(parent, child, *stamp, *iso)
        };
        if let Err(e) = r {
            refused.entry(format!("{parent} -> {child}")).or_insert((0, e.to_string())).0 += 1;
        }
    }
    for (parent, child, stamp, iso) in &c.odometry {
        if let Err(e) = tf.push(parent, child, *stamp, *iso) {
            refused.entry(format!("{parent} -> {child}")).or_insert((0, e.to_string())).0 += 1;
        }
    }
    if replaced > 0 {
        report.notes.push(format!("{replaced} /tf transforms to the odometry's child frame replaced by it"));
    }
    for (edge, (n, why)) in refused {
        report.notes.push(format!("{n} transforms {edge} refused: {why}"));
    }
    if options.strict && !report.notes.is_empty() {
        return Err(LogError::Log(format!("strict: {}", report.notes[0])));
    }
    if c.scans.is_empty() {
        let topics: Vec<&str> = c.sensor_topics.keys().map(String::as_str).collect();
        let mut why = if topics.is_empty() {
            "no LaserScan or Range topics in the log".to_string()
        } else {
            format!("no usable LaserScan or Range messages on {}", topics.join(", "))
        };
        if let Some(cut) = &report.truncated {
            why += &format!(" (truncated: {cut})");
        }
        return Err(LogError::Log(why));
    }
    let hint = |e: LogError| match (e, &options.pose_source, c.odometry_topics.first()) {
        (LogError::Log(m), PoseSource::Tf, Some(topic)) => LogError::Log(format!(
            "{m}; the log has {ODOMETRY} on {topic}: try --pose-source odometry:{topic}"
        )),
        (e, ..) => e,
    };
    let fixed = pick_frame(&tf, &options.fixed_frame, ["odom", "map"], "fixed").map_err(hint)?;
    let base = pick_frame(&tf, &options.base_frame, ["base_link", "base_footprint"], "base").map_err(hint)?;
    report.fixed_frame = fixed.clone();
    report.base_frame = base.clone();
    let mut static_mounts = HashMap::new();
    for raw in &c.scans {
        let frames: Vec<&str> = match &raw.kind {
            RawKind::Laser { frame, .. } => vec![frame.as_str()],
            RawKind::Sonar { readings, .. } => readings.iter().map(|r| r.0.as_str()).collect(),
        };
        for f in frames {
            if !static_mounts.contains_key(f) && tf.is_static_between(&base, f) {
                if let Ok(iso) = tf.lookup(&base, f, 0) {
                    static_mounts.insert(f.to_string(), iso);
                }
            }
        }
    }
    // A no-return spike among the laser readings drawn as hits (those below their message's range_max);
    // --max-range overrides.
    if options.max_range_m.is_none() {
        let hits = c.scans.iter().filter_map(|raw| match &raw.kind {
            RawKind::Laser { min, max, ranges, .. } => Some((*min, *max, ranges)),
            RawKind::Sonar { .. } => None,
        });
        let ranges = hits.flat_map(|(min, max, ranges)| {
            ranges.iter().map(|&v| f64::from(v)).filter(move |&r| r >= min && r < max - 1e-6)
        });
        report.no_return = crate::noreturn::find_no_return(ranges);
    }
    if let Some(n) = &report.no_return {
        report.notes.push(n.describe());
    }
    let mut log = PlacedLog {
        raw: c.scans,
        usable: Vec::new(),
        tf,
        fixed,
        base,
        static_mounts,
        cap_m: options.max_range_m.unwrap_or(f64::INFINITY),
        no_return_m: report.no_return.map_or(f64::INFINITY, |n| n.range_m),
        max_tilt_rad: options.max_tilt_rad,
    };
    let mut tilted: BTreeMap<String, f64> = BTreeMap::new();
    let mut first_failure: Option<String> = None;
    for (i, raw) in log.raw.iter().enumerate() {
        match log.place(raw, &mut report.readings_skipped) {
            Ok(_) => log.usable.push(i),
            Err(u) => {
                *report.scans_skipped.entry(u.why).or_default() += 1;
                if let Some(f) = u.failure {
                    first_failure.get_or_insert(f);
                }
                if let Some((frame, tilt)) = u.tilt {
                    tilted.insert(frame, tilt);
                }
            }
        }
    }
    report.scans_used = log.usable.len();
    for (frame, tilt) in &tilted {
        report.notes.push(format!(
            "sensor frame '{frame}' is tilted {:.1} degrees from the {} plane (a planar grid takes at most {:.1})",
            tilt.to_degrees(),
            log.base,
            options.max_tilt_rad.to_degrees()
        ));
    }
    if report.scans_used == 0 {
        let why = if tilted.is_empty() { first_failure } else { report.notes.last().cloned() };
        return Err(LogError::Log(format!(
            "no usable scans ({}): {}",
            report.summary(),
            why.unwrap_or_default()
        )));
    }
    if options.strict && (report.skipped() > 0 || !report.notes.is_empty()) {
        let why = report.notes.first().cloned().or(first_failure).unwrap_or_default();
        return Err(LogError::Log(format!("strict: {}: {why}", report.summary())));
    }
    let provenance = Provenance::from_metadata(&c.metadata)?;
    Ok((provenance, report, log))
}

/// [`open_log`], then `on_scan` with each placed scan in file order.
pub fn read_log_stream(
    src: impl Read,
    len: u64,
    options: &ReadOptions,
    on_scan: impl FnMut(Scan),
) -> Result<(Provenance, ReadReport)> {
    let (provenance, report, log) = open_log(src, len, options)?;
    log.scans().for_each(on_scan);
    Ok((provenance, report))
}

/// Reads a whole sensor log held in memory with the default [`ReadOptions`] (see [`read_log_stream`]).
pub fn read_log(bytes: &[u8]) -> Result<SensorLog> {
    let mut scans = Vec::new();
    let (provenance, _) =
        read_log_stream(bytes, bytes.len() as u64, &ReadOptions::default(), |s| scans.push(s))?;
    Ok(SensorLog { provenance, scans })
}
