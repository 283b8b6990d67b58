//! # plantruth
//!
//! Plan ground truth for real logs: [`align`] puts a whole log's evidence grid on a building plan (scale,
//! rotation, handedness and translation, found with placelib's exhaustive registration, with the scores
//! that say whether to trust it), and [`labelling`] names the plan's room at every scan, cuts the log
//! into visits and the visits into cases.
//!
//! Its errors are [`placelib::PlaceError`]s (a parameter out of range, a registration or a grid that
//! failed). It is not the place library: recognition never needs a plan. The experiments on real logs and the
//! `align` / `label` commands use it. It reads no files: plans come in as
//! [`sonar_sim::world::RasterMap`]s and grids, logs as poses.
//!
//! ```
//! use plantruth::labelling::segments;
//!
//! let segs = segments(&[Some(0), Some(0), None, Some(1)]);
//! assert_eq!(segs.len(), 3);
//! ```
#![warn(missing_docs)]

pub mod align;
mod error;
pub mod labelling;
pub mod simlog;

pub use error::{PlaceError, Result};
