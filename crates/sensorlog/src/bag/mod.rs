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
//! channels. [`read_log`] turns any such log back into [`Scan`](crate::Scan)s.
//!
//! [`mod@write`] holds the writer, [`read`] the reader (one pass over the file, chunk and data-section CRCs
//! validated by the mcap crate).

pub mod read;
#[cfg(test)]
mod tests;
pub mod write;

pub use read::{
    open_log, read_log, read_log_stream, PlacedLog, PoseSource, ReadOptions, ReadReport, ReadingSkip,
    ScanSkip, SensorLog, MAX_LASER_BEAMS,
};
pub use write::{write_log_bytes, write_log_with_odometry, LogOptions, LogWriter};

use crate::error::Result;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Format name stored in the metadata record.
pub const LOG_FORMAT: &str = "placelearn-sensor-log";
/// Format version stored in the metadata record.
pub const LOG_VERSION: &str = "1";
/// Name of the metadata record.
pub const METADATA_NAME: &str = "placelearn";

/// The frame of the case's start (REP 105's odometry frame).
pub(crate) const ODOM: &str = "odom";
/// The robot's body frame.
pub(crate) const BASE: &str = "base_link";

/// Starts an MCAP file in the ROS 2 profile (chunked, uncompressed) and writes its `placelearn` metadata
/// record: `metadata` plus `format` and `version`. The one place where placelearn's MCAP writers start.
pub fn create_writer<W: Write + Seek>(
    out: W,
    format: &str,
    version: &str,
    metadata: BTreeMap<String, String>,
) -> Result<mcap::Writer<W>> {
    create_writer_chunked(out, format, version, metadata, None, None)
}

/// [`create_writer`] with chunks of about `chunk_size` bytes (`None`: the mcap crate's default),
/// compressed with `compression`.
pub fn create_writer_chunked<W: Write + Seek>(
    out: W,
    format: &str,
    version: &str,
    metadata: BTreeMap<String, String>,
    chunk_size: Option<u64>,
    compression: Option<mcap::Compression>,
) -> Result<mcap::Writer<W>> {
    let mut options = mcap::WriteOptions::new();
    if let Some(size) = chunk_size {
        options = options.chunk_size(Some(size));
    }
    let mut mcap = options
        .compression(compression)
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
