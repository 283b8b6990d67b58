//! # placestudy
//!
//! The experiments: the paper's protocols and our studies, as pure functions (the paper's sections 3 and 4): every run of a condition only needs
//! the match scores between pairs of grids, so a condition's N x N [`ScoreMatrix`] is computed once and
//! the runs (random partitions, random training orders) are replayed from it.
//!
//! Replays decide through the same [`placelib::decision::Tally`] as [`placelib::PlaceLibrary`] recognition.

mod building;
pub mod ceiling;
mod curves;
mod error;
mod history;
mod openset;
pub mod particles;
pub mod placemaps;
pub mod protocol;
pub mod reallog;
pub mod stats;
pub mod tours;

pub use building::{building_study, BuildingConfig, BuildingResult, Confused, StoredPoint};
pub use curves::{
    confusion_leave_one_out, crossing, learning_curve, predict, subset_curves, Confusion, CurveConfig,
    CurvePoint, SubsetCurves,
};
pub use error::{Result, StudyError};
pub use history::{history_experiment, random_path, HistoryConfig, HistoryRow, Knowledge};
pub use openset::{
    discovery_study, discovery_walk, library_samples, open_set_study, DiscoveryPoint, OnlineNew,
    OpenSetResult, RouteDiscoveryPoint, Walk, OPEN_SET_FOLDS, WALK_DOORS_PER_STOP,
};
pub use placelib::{score_matrix, ScoreMatrix};
pub use protocol::quantize_grid;
pub use stats::mean_se;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random stream of run `run` of an experiment seeded `seed` (independent of every other run).
pub fn run_rng(seed: u64, stream: u64, run: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.set_stream(run);
    r
}
