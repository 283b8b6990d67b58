//! # placelib
//!
//! The place library of Langley, Pfleger and Sahami's lazy place learning: cell metrics (LPS and
//! Moravec-Blackwell), exhaustive registration of evidence grids over every translation with a naive
//! reference and fast exact engines, the [`PlaceLibrary`] with best-match and averaging recognition, and
//! library files as bytes.
//!
//! To embed recognition in a robot, start at [`runtime`]: the open-set answer ([`runtime::Recognizer`])
//! and the route filter ([`runtime::RouteTracker`]) over a library in memory or in a placestore
//! database. placelib never touches files: [`PlaceLibrary::to_bytes`] and [`PlaceLibrary::from_bytes`]
//! are the version-1 library bytes, kept for old libraries (placestore is where libraries live now).
//!
//! ```
//! use evgrid::{build_grid, GridConfig};
//! use placelib::{PlaceLibrary, RecognizeConfig};
//! use sonar_sim::{office, simulate_case, SimConfig};
//!
//! let world = office();
//! let grid = |place: &str, case| -> Result<_, Box<dyn std::error::Error>> {
//!     let c = simulate_case(&world, world.place_index(place)?, &SimConfig::default(), 7, case)?;
//!     Ok(build_grid(&c.scans, &GridConfig::default())?)
//! };
//! let mut lib = PlaceLibrary::new();
//! lib.insert("a", grid("a", 0)?, Default::default())?;
//! lib.insert("b", grid("b", 0)?, Default::default())?;
//! let r = lib.recognize(&grid("b", 1)?, &RecognizeConfig::default())?;
//! assert_eq!(r.ranked.len(), 2);
//! assert!((r.ranked.iter().map(|p| p.probability).sum::<f64>() - 1.0).abs() < 1e-9);
//! let bytes = lib.to_bytes();
//! assert_eq!(PlaceLibrary::from_bytes(&bytes)?.len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod crop;
pub mod decision;
pub mod discovery;
mod error;
mod fft2;
mod file;
pub mod filter;
mod library;
mod localise;
pub mod matrix;
pub mod mcl;
mod metric;
pub mod openset;
pub mod placemap;
mod prepared;
pub mod prune;
pub mod register;
pub mod rotate;
pub mod runtime;
pub mod testgrids;

pub use crop::LpsCrop;
pub use decision::{Match, Rule, Tally};
pub use error::{PlaceError, Result};
pub use file::{LIBRARY_MAGIC, LIBRARY_VERSION};
pub use library::{
    check_place_name, check_stored_name, decide, is_unprintable, shown_name, Entry, PlaceLibrary,
    RankedPlace, Recognition, RecognizeConfig,
};
pub use localise::{localisation_error_m, true_offset_m};
pub use matrix::{score_matrix, ScoreMatrix};
pub use metric::{ternary, CellMetric, Metric, LPS_THRESHOLDS};
pub use prepared::PreparedGrid;
pub use prune::{recognize_pruned, GridSummary, PlaceMatch, PrunedRecognition};
pub use register::{
    register, register_naive, register_pair, Engine, Query, Registration, RotationSearch, SearchOptions,
};
