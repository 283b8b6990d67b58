//! # sensorlog
//!
//! Range sensor data and the files it travels in, whoever produced it (the simulator, a real robot's
//! bag, a CARMEN log): the types every later crate consumes, and each file format's one home.
//!
//! - [`Scan`] and [`RangeReading`]: what a range sensor reported at one robot pose; [`Vec2`] and
//!   [`Pose2`] ([`geom`]) in metres and radians.
//! - [`cdr`]: the workspace's one ROS 2 CDR encoder and decoder, and the `ros2msg` schema texts.
//! - [`bag`]: sensor logs as ROS 2 MCAP files, written and read back into scans; [`occupancy`]:
//!   `nav_msgs/msg/OccupancyGrid` messages and map files.
//! - [`input`]: input files read within stated limits (regular files only, bytes capped per format).
//! - [`tf`]: a tf2-style transform buffer (chained, interpolated, with a tolerance).
//! - [`carmen`]: CARMEN laser logs; [`map_server`]: ROS map_server YAML + PGM/PNG maps; [`noreturn`]: a
//!   laser's no-return value found in its readings.
//! - [`Provenance`]: where a log or grid came from (world, place, ground-truth start pose, source), typed
//!   and versioned, from a log's metadata into its grid and on into a place library.
//!
//! What it does not do: simulate sensors (`sonar-sim`), build grids (`evgrid`) or recognise places.
//! It turns bytes into values and back; reading and writing files is the caller's.
//!
//! ```
//! use sensorlog::{bag, Pose2, RangeReading, Scan, SensorKind};
//!
//! let scan = Scan {
//!     stamp_ns: 1_000_000_000,
//!     robot_in_fixed: Pose2::new(1.0, 2.0, 0.5),
//!     kind: SensorKind::Laser,
//!     half_width_rad: 0.5f64.to_radians(),
//!     min_range_m: 0.0,
//!     max_range_m: 30.0,
//!     readings: (0..181)
//!         .map(|i| RangeReading {
//!             sensor_in_robot: Pose2::new(0.1, 0.0, (-90.0 + i as f64).to_radians()),
//!             range_m: 4.0,
//!         })
//!         .collect(),
//! };
//! let bytes = bag::write_log_bytes(std::slice::from_ref(&scan), &Default::default())?;
//! let log = bag::read_log(&bytes)?;
//! assert_eq!(log.scans.len(), 1);
//! assert_eq!(log.scans[0].robot_in_fixed, scan.robot_in_fixed);
//! # Ok::<(), sensorlog::LogError>(())
//! ```
#![warn(missing_docs)]

pub mod bag;
pub mod carmen;
pub mod cdr;
mod error;
pub mod geom;
pub mod input;
pub mod map_server;
pub mod noreturn;
pub mod occupancy;
mod provenance;
mod scan;
pub mod tf;

pub use error::{shown_value, LogError, Result};
pub use geom::{wrap_angle, Pose2, Vec2};
pub use provenance::{Provenance, PROVENANCE_VERSION};
pub use scan::{RangeReading, Scan, SensorKind};
