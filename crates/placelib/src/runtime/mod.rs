//! What a robot embeds: recognition against a library in memory or in a database through one trait,
//! the open-set answer with its stored calibration ([`Recognizer`]), and the route tracker that turns
//! recognitions and odometry into filtered places ([`RouteTracker`]). Everything `placelearn
//! recognize` does, `examples/robot_loop.rs` does with this module.
//!
//! ```
//! use evgrid::{build_grid, GridConfig};
//! use placelib::runtime::{Library, Recognizer};
//! use placelib::{PlaceLibrary, RecognizeConfig};
//! use sonar_sim::{office, simulate_case, SimConfig};
//!
//! let world = office();
//! let grid = |place: &str, case| -> Result<_, Box<dyn std::error::Error>> {
//!     let c = simulate_case(&world, world.place_index(place)?, &SimConfig::default(), 7, case)?;
//!     Ok(build_grid(&c.scans, &GridConfig::default())?)
//! };
//! let mut lib = PlaceLibrary::new();
//! for place in ["a", "b", "c"] {
//!     for case in 0..2 {
//!         lib.insert(place, grid(place, case)?, Default::default())?;
//!     }
//! }
//! let cfg = RecognizeConfig::default();
//! let (recognizer, how) = Recognizer::for_library(&lib, &cfg, &Default::default(), &|_| {})?;
//! assert!(!how.stored, "an in-memory library keeps no calibration");
//! let query = grid("b", 2)?;
//! let r = lib.recognize_all(std::slice::from_ref(&query), &cfg)?.remove(0);
//! let p = recognizer.p_unknown(&query, &r).expect("the library has matches");
//! assert!((0.0..=1.0).contains(&p));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod book;
mod particles;
mod recognizer;
mod tracker;

pub use book::{calibration_grids, BookUpdate, SampleBook, BOOK_NAME, KEPT_PLACES};
pub use particles::{session_maps, ParticleTracker, COMPASS_RAD};
pub use recognizer::{
    can_learn, CalibrationRecord, FitNote, OpenSetOptions, Recognizer, CALIBRATION_NAME, CALIBRATION_SAMPLES,
};
pub use tracker::{pose_of, RouteStep, RouteTracker, TrackerConfig, CALIBRATION_GRIDS};

use crate::error::PlaceError;
use crate::library::{PlaceLibrary, Recognition, RecognizeConfig};
use crate::metric::Metric;
use evgrid::EvidenceGrid;
use sensorlog::Provenance;

/// A place library as recognition reads it: [`PlaceLibrary`] in memory, or a database's snapshot
/// (placestore implements it for its `Snapshot`). Entries are `(id, place index)` in storage order.
pub trait Library {
    /// What reading the library can fail with.
    type Error: std::error::Error + From<PlaceError> + Send + Sync + 'static;

    /// Place names, in the order first stored.
    fn places(&self) -> &[String];
    /// Every stored grid's id and place index, in storage order.
    fn ids(&self) -> Vec<(u64, usize)>;
    /// Every stored grid's id, place index and self score under `metric`
    /// ([`crate::openset::self_score`]), in storage order.
    fn self_scores(&self, metric: &Metric) -> Result<Vec<(u64, usize, f64)>, Self::Error>;
    /// Every stored grid's id, place index and free floor area, square metres (its cells LPS calls
    /// free at the paper's thresholds, from the summaries), in storage order: the room sizes of the
    /// route filter's stay ([`crate::filter::room_scales_m`]).
    fn free_areas_m2(&self) -> Result<Vec<(u64, usize, f64)>, Self::Error>;
    /// The stored grids `ids`, each with its place index.
    fn grids_of(&self, ids: &[u64]) -> Result<Vec<(u64, usize, EvidenceGrid)>, Self::Error>;
    /// Where every stored grid came from, in storage order.
    fn provenances(&self) -> Result<Vec<(u64, Provenance)>, Self::Error>;
    /// The full search for each query: every stored grid's registration is in its `matches`.
    fn recognize_all(
        &self,
        queries: &[EvidenceGrid],
        cfg: &RecognizeConfig,
    ) -> Result<Vec<Recognition>, Self::Error>;
    /// The library's revision (it changes with every grid stored or forgotten), for libraries that
    /// keep calibrations; `None` for one that keeps none.
    fn revision(&self) -> Result<Option<String>, Self::Error> {
        Ok(None)
    }
    /// Calibration `name` as stored: `(revision it was fitted at, value)`.
    fn stored_calibration(&self, _name: &str) -> Result<Option<(String, String)>, Self::Error> {
        Ok(None)
    }
}

impl Library for PlaceLibrary {
    type Error = PlaceError;

    fn places(&self) -> &[String] {
        PlaceLibrary::places(self)
    }

    fn ids(&self) -> Vec<(u64, usize)> {
        self.entries().iter().map(|e| (e.id, e.place)).collect()
    }

    fn self_scores(&self, metric: &Metric) -> Result<Vec<(u64, usize, f64)>, PlaceError> {
        Ok(self
            .entries()
            .iter()
            .map(|e| (e.id, e.place, crate::openset::self_score(e.grid(), metric)))
            .collect())
    }

    fn free_areas_m2(&self) -> Result<Vec<(u64, usize, f64)>, PlaceError> {
        let cell_m2 = self.cell_size_m().unwrap_or(0.0).powi(2);
        Ok(self
            .entries()
            .iter()
            .map(|e| (e.id, e.place, e.summary().lps_free_cells() as f64 * cell_m2))
            .collect())
    }

    fn grids_of(&self, ids: &[u64]) -> Result<Vec<(u64, usize, EvidenceGrid)>, PlaceError> {
        ids.iter()
            .map(|&id| {
                let e = self.entries().iter().find(|e| e.id == id).ok_or(PlaceError::UnknownEntry { id })?;
                Ok((id, e.place, e.grid().clone()))
            })
            .collect()
    }

    fn provenances(&self) -> Result<Vec<(u64, Provenance)>, PlaceError> {
        Ok(self.entries().iter().map(|e| (e.id, e.provenance.clone())).collect())
    }

    fn recognize_all(
        &self,
        queries: &[EvidenceGrid],
        cfg: &RecognizeConfig,
    ) -> Result<Vec<Recognition>, PlaceError> {
        queries.iter().map(|q| self.recognize(q, cfg)).collect()
    }
}
