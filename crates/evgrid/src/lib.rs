//! # evgrid
//!
//! Bayesian evidence grids (Elfes 1989; Moravec & Blackwell 1992): a lattice of occupancy probabilities,
//! stored as log-odds, fused from range readings through an inverse sensor model.
//!
//! - [`EvidenceGrid`]: log-odds cells (f32), prior 0.5, the independent-update rule
//!   `l += logit(p_reading) - logit(prior)` with clamping ([`Clamp`], OctoMap's -2.0 / 3.5 by default).
//!   The API speaks [`Probability`]; [`LogOdds`] is a separate type.
//! - [`InverseSensorModel`] with [`SonarConeModel`] and [`LaserBeamModel`], apart from the grid.
//! - [`build_grid`]: fuses a case's [`sensorlog::Scan`]s in the case's start frame.
//! - [`io`]: the grid JSON format (version 1) and a checksummed binary form; [`export`]: ROS map and
//!   MCAP `nav_msgs/msg/OccupancyGrid`.
//!
//! It knows nothing of places or matching (that is `placelib`).
//!
//! ```
//! use evgrid::{build_grid, GridConfig};
//! use sonar_sim::{office, simulate_case, SimConfig};
//!
//! let world = office();
//! let case = simulate_case(&world, world.place_index("a")?, &SimConfig::default(), 1, 0)?;
//! let grid = build_grid(&case.scans, &GridConfig::default())?;
//! // The robot stood at the origin of the grid's frame, in free space.
//! let (r, c) = grid.geometry().cell_at(sensorlog::Vec2::new(0.3, 0.0)).expect("inside");
//! assert!(grid.probability(r, c).get() < 1.0 / 3.0);
//! let text = evgrid::io::to_json(&grid, &sensorlog::Provenance::new());
//! let (back, _) = evgrid::io::from_json(&text)?;
//! assert_eq!(back.geometry(), grid.geometry());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod builder;
mod error;
pub mod export;
mod grid;
pub mod io;
mod model;
mod prob;

pub use builder::{build_grid, build_grid_from, start_in_fixed, Extent, GridConfig};
pub use error::{GridError, Result};
pub use grid::{check_dims, EvidenceGrid, GridGeometry, MAX_CELLS};
pub use model::{Beam, InverseSensorModel, LaserBeamModel, SonarConeModel};
pub use prob::{Clamp, LogOdds, Probability};
