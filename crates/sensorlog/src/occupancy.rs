//! `nav_msgs/msg/OccupancyGrid` messages and single-map MCAP files, for grids that other tools open.

use crate::bag::create_writer;
use crate::cdr::{occupancy_grid_schema, CdrWriter};
use crate::error::Result;
use crate::provenance::Provenance;
use std::collections::BTreeMap;

/// Format name stored in the metadata record of an occupancy-grid MCAP file.
pub const OCCUPANCY_FORMAT: &str = "placelearn-occupancy-grid";
/// Format version stored in the metadata record of an occupancy-grid MCAP file.
pub const OCCUPANCY_VERSION: &str = "1";
/// Topic an occupancy-grid MCAP file holds its map on.
pub const MAP_TOPIC: &str = "/map";

/// One `nav_msgs/msg/OccupancyGrid`: cell `(row, col)` is `data[row * width + col]`, row 0 at the
/// lowest y; each value is -1 (unknown) or an occupancy percentage 0..=100.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// Header stamp (and map load time), nanoseconds.
    pub stamp_ns: u64,
    /// The frame the map's origin is given in.
    pub frame_id: String,
    /// Cell side, metres.
    pub resolution_m: f32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Position of the lower-left corner of cell (0, 0) in `frame_id`, metres.
    pub origin_m: [f64; 2],
    /// Heading of the grid's rows in `frame_id`, radians (about z, around `origin_m`).
    pub origin_yaw_rad: f64,
    /// Row-major cells.
    pub data: Vec<i8>,
}

impl OccupancyGrid {
    /// The message in CDR.
    pub fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        w.header(self.stamp_ns, &self.frame_id);
        w.time(self.stamp_ns);
        w.f32(self.resolution_m);
        w.u32(self.width);
        w.u32(self.height);
        let (qz, qw) = ((self.origin_yaw_rad * 0.5).sin(), (self.origin_yaw_rad * 0.5).cos());
        for v in [self.origin_m[0], self.origin_m[1], 0.0, 0.0, 0.0, qz, qw] {
            w.f64(v);
        }
        let data: Vec<u8> = self.data.iter().map(|&v| v as u8).collect();
        w.bytes_seq(&data);
        w.finish()
    }

    /// An MCAP file (ROS 2 profile) holding this message on [`MAP_TOPIC`], with the grid's provenance in
    /// its `placelearn` metadata record.
    pub fn to_mcap(&self, provenance: &Provenance) -> Result<Vec<u8>> {
        let mut cur = std::io::Cursor::new(Vec::new());
        let mut w = create_writer(&mut cur, OCCUPANCY_FORMAT, OCCUPANCY_VERSION, provenance.to_metadata())?;
        let schema =
            w.add_schema("nav_msgs/msg/OccupancyGrid", "ros2msg", occupancy_grid_schema().as_bytes())?;
        let channel_id = w.add_channel(schema, MAP_TOPIC, "cdr", &BTreeMap::new())?;
        let time = self.stamp_ns;
        w.write_to_known_channel(
            &mcap::records::MessageHeader { channel_id, sequence: 0, log_time: time, publish_time: time },
            &self.to_cdr(),
        )?;
        w.finish()?;
        drop(w);
        Ok(cur.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cdr::CdrReader;

    fn grid() -> OccupancyGrid {
        OccupancyGrid {
            stamp_ns: 1_500_000_000,
            frame_id: "odom".into(),
            resolution_m: 0.1,
            width: 3,
            height: 2,
            origin_m: [-0.2, 0.3],
            origin_yaw_rad: 0.0,
            data: vec![-1, 10, 90, 30, 70, -1],
        }
    }

    #[test]
    fn message_decodes_field_by_field() {
        let msg = grid().to_cdr();
        let mut r = CdrReader::new(&msg).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.header().ok(), Some((1_500_000_000, "odom".to_string())));
        assert_eq!(r.time().ok(), Some(1_500_000_000));
        assert_eq!(r.f32().ok(), Some(0.1));
        assert_eq!((r.u32().ok(), r.u32().ok()), (Some(3), Some(2)));
        let origin: Vec<f64> = (0..7).filter_map(|_| r.f64().ok()).collect();
        assert_eq!(origin, [-0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let data = r.bytes_seq().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(data.iter().map(|&b| b as i8).collect::<Vec<_>>(), [-1, 10, 90, 30, 70, -1]);
    }

    #[test]
    fn mcap_holds_one_map_message() {
        let bytes = grid().to_mcap(&Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap_or_else(|e| panic!("{e}"))
            .collect::<std::result::Result<_, _>>()
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(msgs.len(), 1);
        assert_eq!(msgs[0].channel.topic, MAP_TOPIC);
        assert_eq!(&msgs[0].data[..], &grid().to_cdr()[..]);
    }
}
