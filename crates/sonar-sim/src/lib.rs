//! # sonar-sim
//!
//! Worlds, places and a simulator of the Nomad 200 sonar ring, for the place-learning system of Langley,
//! Pfleger and Sahami, "Lazy Acquisition of Place Knowledge".
//!
//! - [`world`]: vector worlds (walls, furniture, doors) and raster worlds (ROS map_server files) behind
//!   one ray-casting interface, with named places and their adjacency; the built-in worlds `office`,
//!   `four-rooms`, `four-rooms-closed` and `building:N`.
//! - [`sonar`]: the ring, specular reflection and pluggable range noise.
//! - [`laser`]: a 2-D laser scanner fired at the same poses, for comparison with the ring.
//! - [`strategy`]: the paper's sensing strategies and the simulation of whole cases, reproducible from a
//!   seed whatever the thread count.
//!
//! Cases come out as [`sensorlog::Scan`]s, in the case's start frame. What it does not do: sensor log
//! files (the `sensorlog` crate writes and reads them), pictures (the CLI draws them), evidence grids
//! (`evgrid`) and anything about recognising places.
//!
//! ```
//! use sonar_sim::{office, simulate_case, SimConfig};
//!
//! let world = office();
//! let a = world.place_index("a")?;
//! let case = simulate_case(&world, a, &SimConfig::default(), 42, 0)?;
//! assert_eq!(case.scans.len(), 45); // one-position: 45 ring readings
//! assert!(case.scans.iter().all(|s| s.readings.len() == 16));
//! // The same seed gives the same case.
//! assert_eq!(case, simulate_case(&world, a, &SimConfig::default(), 42, 0)?);
//! # Ok::<(), sonar_sim::SimError>(())
//! ```
#![warn(missing_docs)]

mod error;
pub mod geom;
pub mod laser;
pub mod sonar;
pub mod strategy;
pub mod world;

pub use error::{Result, SimError};
pub use laser::{fire_laser, LaserConfig};
pub use sonar::{NoiseModel, RangeNoise, SonarConfig, SpecularMode};
pub use strategy::{case_poses, simulate_case, Case, SensingStrategy, SimConfig};
pub use world::{building, four_rooms, office, world_by_name, Place, RayCaster, World};
