//! The particle filter ([`crate::mcl`]) over a library: each place's stored grids fused at their poses
//! into one place map, all in the fixed frame the poses share (one session: the route the library was
//! trained from), then one step per query grid with its pose as the odometry.

use super::tracker::pose_of;
use super::Library;
use crate::error::PlaceError;
use crate::mcl::{Mcl, MclConfig, MclEstimate, SessionMap};
use crate::placemap::{PlaceMap, PlacedGrid};
use evgrid::{Clamp, EvidenceGrid};
use sensorlog::Pose2;

/// Each place's map: its stored grids fused at their poses, the map's frame the place's first stored
/// grid's (a grid's frame sits at its pose's position with the fixed frame's axes: compass grids), and
/// that grid's position in the fixed frame. A place's grids are read together and dropped once fused,
/// so memory holds the maps and one place's grids. Every stored grid needs a pose
/// ([`pose_of`]; [`PlaceError::NoPose`] names the first that lacks one).
pub fn session_maps<L: Library>(lib: &L, clamp: &Clamp) -> Result<Vec<SessionMap>, L::Error> {
    let ids = lib.ids();
    if ids.is_empty() {
        return Err(PlaceError::EmptyLibrary.into());
    }
    let poses: std::collections::HashMap<u64, Option<Pose2>> =
        lib.provenances()?.into_iter().map(|(id, p)| (id, pose_of(&p))).collect();
    let mut maps = Vec::new();
    for place in 0..lib.places().len() {
        let members: Vec<u64> = ids.iter().filter(|(_, p)| *p == place).map(|(id, _)| *id).collect();
        if members.is_empty() {
            continue;
        }
        let mut at = Vec::with_capacity(members.len());
        for &id in &members {
            match poses.get(&id).copied().flatten() {
                Some(pose) if pose.heading_rad.abs() > COMPASS_RAD => {
                    let what = format!("entry {id} (place {})", lib.places()[place]);
                    return Err(PlaceError::NotCompass { what, heading_rad: pose.heading_rad }.into());
                }
                Some(pose) => at.push([pose.x_m, pose.y_m]),
                None => return Err(PlaceError::NoPose { id, place: lib.places()[place].clone() }.into()),
            }
        }
        let grids = lib.grids_of(&members)?;
        let anchor = at[0];
        let placed: Vec<PlacedGrid<'_>> = grids
            .iter()
            .zip(&at)
            .map(|((_, _, g), p)| PlacedGrid::new(g, [p[0] - anchor[0], p[1] - anchor[1]]))
            .collect();
        // (A place whose grids' poses lie far apart makes a map too large: say which place.)
        let map = PlaceMap::fuse(&placed, clamp).map_err(|e| {
            PlaceError::invalid(
                "place map of place",
                &lib.places()[place],
                format!("its {} grids do not fuse into one map at their poses: {e}", placed.len()),
            )
        })?;
        maps.push(SessionMap::new(place, map.into_grid(), anchor));
    }
    Ok(maps)
}

/// The largest heading a compass grid's pose may carry, radians (rounding, not a turn).
pub const COMPASS_RAD: f64 = 1e-9;

/// The particle filter of one route against one library's place maps.
///
/// ```
/// use evgrid::{build_grid, GridConfig};
/// use placelib::mcl::MclConfig;
/// use placelib::runtime::ParticleTracker;
/// use placelib::PlaceLibrary;
/// use sensorlog::Provenance;
/// use sonar_sim::{office, simulate_case, SimConfig};
///
/// let world = office();
/// let case = |place: &str, k| -> Result<_, Box<dyn std::error::Error>> {
///     let c = simulate_case(&world, world.place_index(place)?, &SimConfig::default(), 7, k)?;
///     let prov = Provenance { start_in_world: Some(c.start_in_world), ..Provenance::default() };
///     Ok((build_grid(&c.scans, &GridConfig::default())?, prov, c.start_in_world))
/// };
/// let mut lib = PlaceLibrary::new();
/// for place in ["a", "b", "c", "d", "e", "f"] {
///     for k in 0..3 {
///         let (grid, prov, _) = case(place, k)?;
///         lib.insert(place, grid, prov)?;
///     }
/// }
/// let mut tracker = ParticleTracker::new(&lib, MclConfig::default(), &Default::default())?;
/// let (grid, _, truth) = case("e", 3)?;
/// let e = tracker.step(&grid, Some(truth))?;
/// assert_eq!(lib.places()[e.place], "e");
/// assert!((e.position_m[0] - truth.x_m).hypot(e.position_m[1] - truth.y_m) < 0.5);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct ParticleTracker {
    places: usize,
    mcl: Mcl,
}

impl ParticleTracker {
    /// A tracker over `lib`'s place maps ([`session_maps`], grids clamped as `clamp`).
    pub fn new<L: Library>(lib: &L, cfg: MclConfig, clamp: &Clamp) -> Result<Self, L::Error> {
        let maps = session_maps(lib, clamp)?;
        if maps.len() < 2 {
            let which = maps.first().map_or("none".to_string(), |m| lib.places()[m.place].clone());
            return Err(PlaceError::invalid(
                "places with grids",
                maps.len(),
                format!("a route needs at least two places with stored grids to choose from (has: {which})"),
            )
            .into());
        }
        Ok(Self { places: lib.places().len(), mcl: Mcl::new(maps, cfg)? })
    }

    /// The filter (its maps and particles).
    pub fn filter(&self) -> &Mcl {
        &self.mcl
    }

    /// Folds in one query grid sensed at `pose_in_fixed` (its pose in the library's frame, the
    /// odometry; `None` when it has none: the step then relies on the global registrations alone).
    /// The estimate's probabilities cover every place of the library (0 for a place without grids).
    pub fn step(
        &mut self,
        query: &EvidenceGrid,
        pose_in_fixed: Option<Pose2>,
    ) -> Result<MclEstimate, PlaceError> {
        if let Some(p) = pose_in_fixed.filter(|p| p.heading_rad.abs() > COMPASS_RAD) {
            return Err(PlaceError::NotCompass { what: "the query".into(), heading_rad: p.heading_rad });
        }
        let mut e = self.mcl.update(query, pose_in_fixed.map(|p| [p.x_m, p.y_m]))?;
        e.place_probabilities.resize(self.places, 0.0);
        Ok(e)
    }
}
