//! Fusing the scans of a case into one evidence grid.
//!
//! The grid lives in the case's start frame: the first scan's position is the origin and x stays along the
//! compass heading (simulated cases start at the origin already; a window of a real log is shifted so that
//! its first scan is). Cells lie on the lattice of that frame, so grids of different cases differ by whole
//! cells. Evidence is summed exactly (fixed point, so the order of scans and readings cannot change the
//! result) and clamped once at the end.

use crate::error::{invalid, GridError, Result};
use crate::grid::{check_dims, EvidenceGrid, GridGeometry};
use crate::model::{Beam, InverseSensorModel, LaserBeamModel, SonarConeModel};
use crate::prob::Clamp;
use sensorlog::{Pose2, Scan, SensorKind, Vec2};
use serde::{Deserialize, Serialize};
use std::borrow::Borrow;

/// Which cells a grid covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Extent {
    /// The bounding box of the cells the readings touched (grids differ in size, as in the paper).
    Touched,
    /// A fixed window: `rows` x `cols` cells, lower-left corner at `origin_m` (in the start frame).
    Fixed {
        /// Lower-left corner, metres.
        origin_m: [f64; 2],
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
}

/// How grids are built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridConfig {
    /// Cell side, metres (0.1).
    pub cell_size_m: f64,
    /// Log-odds bounds applied after fusing (OctoMap's -2.0 and 3.5).
    pub clamp: Clamp,
    /// Which cells the grid covers.
    pub extent: Extent,
    /// Sonar inverse model.
    pub sonar: SonarConeModel,
    /// Laser inverse model.
    pub laser: LaserBeamModel,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self {
            cell_size_m: 0.1,
            clamp: Clamp::default(),
            extent: Extent::Touched,
            sonar: SonarConeModel::default(),
            laser: LaserBeamModel::default(),
        }
    }
}

impl GridConfig {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        if !self.cell_size_m.is_finite() || self.cell_size_m < 0.005 || self.cell_size_m > 10.0 {
            return Err(invalid("cell size", self.cell_size_m, "must be 0.005 to 10 m"));
        }
        self.clamp.validate()?;
        SonarConeModel::new(
            self.sonar.occupied_peak,
            self.sonar.free_peak,
            self.sonar.arc_tolerance_m,
            self.sonar.free_on_max_range,
        )?;
        self.laser.validate()?;
        if let Extent::Fixed { origin_m, rows, cols } = &self.extent {
            GridGeometry { rows: *rows, cols: *cols, cell_size_m: self.cell_size_m, origin_m: *origin_m }
                .validate()?;
        }
        Ok(())
    }
}

/// Fixed-point scale of the evidence accumulator (2^24 per unit of log-odds).
const FIXED: f64 = 16_777_216.0;

/// The beams of a scan in the grid frame.
fn beams<'a>(scan: &'a Scan, frame_from_start: Pose2) -> impl Iterator<Item = Beam> + 'a {
    let robot = frame_from_start.compose(&scan.robot_in_fixed);
    scan.readings.iter().map(move |r| {
        let s = robot.compose(&r.sensor_in_robot);
        Beam {
            origin: s.position(),
            heading_rad: s.heading_rad,
            range_m: r.range_m,
            half_width_rad: scan.half_width_rad,
            max_range: scan.is_max_range(r),
        }
    })
}

/// Where the grid frame of scans starting with `first` lies in their fixed frame: at the first scan's
/// position, with the fixed frame's heading. A grid's cell coordinates plus this are fixed-frame
/// coordinates.
pub fn start_in_fixed(first: &Scan) -> Pose2 {
    Pose2::new(first.robot_in_fixed.x_m, first.robot_in_fixed.y_m, 0.0)
}

/// The reading that reaches farthest from the grid frame's origin: `(scan index, reading index, reach
/// in metres)`, for saying which one made a grid too large.
fn farthest_reading<S: Borrow<Scan>>(
    scans: impl Iterator<Item = S>,
    frame_from_start: Pose2,
    reach: &dyn Fn(&Scan, &Beam) -> f64,
) -> Option<(usize, usize, f64)> {
    let mut best: Option<(usize, usize, f64)> = None;
    for (i, s) in scans.enumerate() {
        let s = s.borrow();
        for (j, b) in beams(s, frame_from_start).enumerate() {
            let d = b.origin.norm() + reach(s, &b);
            if best.is_none_or(|x| d > x.2) {
                best = Some((i, j, d));
            }
        }
    }
    best
}

/// Builds one evidence grid from the scans of a case with `config`.
pub fn build_grid(scans: &[Scan], config: &GridConfig) -> Result<EvidenceGrid> {
    build_grid_from(|| scans.iter(), config)
}

/// [`build_grid`] from scans made on demand: `scans()` is called a few times (to check them, to size the
/// grid, to fuse them) and must yield the same scans each time. A long log's scans need not all be held
/// at once; the grid is the same as [`build_grid`]'s of the same scans.
pub fn build_grid_from<I, S>(scans: impl Fn() -> I, config: &GridConfig) -> Result<EvidenceGrid>
where
    I: Iterator<Item = S>,
    S: Borrow<Scan>,
{
    config.validate()?;
    let first = scans().next().ok_or(GridError::NoScans)?;
    let first = first.borrow();
    for s in scans() {
        let s = s.borrow();
        let ok = [
            s.robot_in_fixed.x_m,
            s.robot_in_fixed.y_m,
            s.robot_in_fixed.heading_rad,
            s.half_width_rad,
            s.max_range_m,
        ]
        .iter()
        .all(|v| v.is_finite())
            && s.readings.iter().all(|r| r.range_m.is_finite() && r.range_m >= 0.0);
        if !ok {
            return Err(invalid("scan", s.stamp_ns, "has a non-finite pose, width or range"));
        }
    }
    // Translate so that the first scan is at the origin; keep the compass heading.
    let frame_from_start = start_in_fixed(first).inverse();
    let model = |kind: SensorKind| -> &dyn InverseSensorModel {
        match kind {
            SensorKind::Sonar => &config.sonar,
            SensorKind::Laser => &config.laser,
        }
    };
    let cs = config.cell_size_m;
    let geometry = match &config.extent {
        Extent::Fixed { origin_m, rows, cols } => {
            GridGeometry { rows: *rows, cols: *cols, cell_size_m: cs, origin_m: *origin_m }
        }
        Extent::Touched => {
            let (mut lo, mut hi) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
            for s in scans() {
                let s = s.borrow();
                let m = model(s.kind);
                for b in beams(s, frame_from_start) {
                    let reach = m.reach_m(&b);
                    if reach > 0.0 {
                        lo = Vec2::new(lo.x.min(b.origin.x - reach), lo.y.min(b.origin.y - reach));
                        hi = Vec2::new(hi.x.max(b.origin.x + reach), hi.y.max(b.origin.y + reach));
                    }
                }
            }
            if lo.x > hi.x {
                // Nothing echoed: a one-cell unknown grid at the start.
                lo = Vec2::new(0.0, 0.0);
                hi = lo;
            }
            let c0 = (lo.x / cs).floor();
            let r0 = (lo.y / cs).floor();
            let cols = ((hi.x / cs).floor() - c0 + 1.0).max(1.0);
            let rows = ((hi.y / cs).floor() - r0 + 1.0).max(1.0);
            if let Err(e) = check_dims(rows as u64, cols as u64) {
                let reach = |s: &Scan, b: &Beam| model(s.kind).reach_m(b);
                let Some((scan, reading, reach_m)) = farthest_reading(scans(), frame_from_start, &reach)
                else {
                    return Err(e);
                };
                let Some(s) = scans().nth(scan) else { return Err(e) };
                let s = s.borrow();
                return Err(GridError::ReadingTooFar {
                    error: Box::new(e),
                    scan,
                    stamp_ns: s.stamp_ns,
                    reading,
                    range_m: s.readings[reading].range_m,
                    reach_m,
                });
            }
            GridGeometry {
                rows: rows as usize,
                cols: cols as usize,
                cell_size_m: cs,
                origin_m: [c0 * cs, r0 * cs],
            }
        }
    };
    geometry.validate()?;
    let mut acc = vec![0i64; geometry.len()];
    let mut touched = vec![false; geometry.len()];
    let cols = geometry.cols;
    for s in scans() {
        let s = s.borrow();
        let m = model(s.kind);
        for b in beams(s, frame_from_start) {
            m.evidence(&b, &geometry, &mut |r, c, l| {
                let i = r * cols + c;
                acc[i] += (f64::from(l.0) * FIXED).round() as i64;
                touched[i] = true;
            });
        }
    }
    let cells: Vec<f32> = acc.iter().map(|&a| config.clamp.apply((a as f64 / FIXED) as f32)).collect();
    let grid = EvidenceGrid::from_log_odds(geometry, cells)?;
    match config.extent {
        Extent::Fixed { .. } => Ok(grid),
        Extent::Touched => crop_to(&grid, &touched),
    }
}

/// The smallest sub-grid holding every touched cell (a one-cell grid at the origin cell when none is).
fn crop_to(grid: &EvidenceGrid, touched: &[bool]) -> Result<EvidenceGrid> {
    let g = *grid.geometry();
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for r in 0..g.rows {
        for c in 0..g.cols {
            if touched[r * g.cols + c] {
                r0 = r0.min(r);
                r1 = r1.max(r);
                c0 = c0.min(c);
                c1 = c1.max(c);
            }
        }
    }
    if r0 == usize::MAX {
        return EvidenceGrid::unknown(GridGeometry {
            rows: 1,
            cols: 1,
            cell_size_m: g.cell_size_m,
            origin_m: [0.0, 0.0],
        });
    }
    let rows = r1 - r0 + 1;
    let cols = c1 - c0 + 1;
    let mut cells = Vec::with_capacity(rows * cols);
    for r in r0..=r1 {
        cells.extend_from_slice(&grid.log_odds_cells()[r * g.cols + c0..=r * g.cols + c1]);
    }
    EvidenceGrid::from_log_odds(
        GridGeometry {
            rows,
            cols,
            cell_size_m: g.cell_size_m,
            origin_m: [g.origin_m[0] + c0 as f64 * g.cell_size_m, g.origin_m[1] + r0 as f64 * g.cell_size_m],
        },
        cells,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    use sonar_sim::world::Geometry;
    use sonar_sim::world::{Obstacle, ObstacleKind, VectorMap};
    use sonar_sim::{office, simulate_case, SimConfig, World};

    fn ok<T, E: std::fmt::Display>(r: std::result::Result<T, E>) -> T {
        r.unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_grid_too_large_names_the_scan_and_reading_that_made_it() {
        let scan = |stamp_ns: u64, far: bool| Scan {
            stamp_ns,
            robot_in_fixed: Pose2::new(3.0, 4.0, 0.0),
            kind: SensorKind::Laser,
            half_width_rad: 0.01,
            min_range_m: 0.0,
            max_range_m: 30_000.0,
            readings: (0..3)
                .map(|i| sensorlog::RangeReading {
                    sensor_in_robot: Pose2::new(0.0, 0.0, i as f64),
                    range_m: if far && i == 2 { 20_000.0 } else { 2.0 },
                })
                .collect(),
        };
        let e = build_grid(&[scan(1, false), scan(7, true)], &GridConfig::default()).err();
        let text = e.map(|e| e.to_string()).unwrap_or_default();
        assert!(text.contains("scan 1 (stamp 7 ns) reading 2 (range 20000.0 m)"), "{text}");
        assert!(text.contains("exceeds the limit"), "{text}");
        // The grid frame is the first scan's position with the fixed frame's heading.
        assert_eq!(start_in_fixed(&scan(1, false)), Pose2::new(3.0, 4.0, 0.0));
    }

    #[test]
    fn simulated_square_room_has_occupied_walls_and_free_interior() {
        // A bare 5 x 5 m room; the robot senses from its middle.
        let map = VectorMap::new(vec![Obstacle {
            kind: ObstacleKind::Wall,
            points: sonar_sim::geom::rect(0.0, 0.0, 5.0, 5.0),
            closed: true,
        }]);
        let world = World {
            name: "square".into(),
            geometry: Geometry::Vector(map),
            places: vec![sonar_sim::Place {
                name: "room".into(),
                description: String::new(),
                region: sonar_sim::world::Region::Polygon(sonar_sim::geom::rect(2.4, 2.4, 2.6, 2.6)),
                bbox: (Vec2::new(2.4, 2.4), Vec2::new(2.6, 2.6)),
                area_m2: 0.04,
            }],
            adjacency: vec![],
        };
        let case = ok(simulate_case(&world, 0, &SimConfig::default(), 3, 0));
        let grid = ok(build_grid(&case.scans, &GridConfig::default()));
        let start = case.start_in_world.position();
        let g = grid.geometry();
        // Walls in the start frame: x = -start.x and 5 - start.x, likewise y.
        let wall_p = |x: f64, y: f64| -> f64 {
            g.cell_at(Vec2::new(x - start.x, y - start.y))
                .map(|(r, c)| grid.probability(r, c).get())
                .unwrap_or(0.5)
        };
        // Points on the four walls facing the robot, away from the corners: best cell within one cell of the wall.
        for (x, y) in [(5.0, 2.5), (0.0, 2.5), (2.5, 5.0), (2.5, 0.0), (5.0, 1.5), (0.0, 3.5)] {
            let best = (-1..=1)
                .flat_map(|k| {
                    let d = k as f64 * 0.1;
                    [wall_p(x + d, y), wall_p(x, y + d)]
                })
                .fold(0.0, f64::max);
            assert!(best > 2.0 / 3.0, "wall at ({x}, {y}): p = {best}");
        }
        for (x, y) in [(2.5, 3.6), (1.5, 2.5), (3.5, 3.5), (2.5, 1.2)] {
            assert!(wall_p(x, y) < 1.0 / 3.0, "interior ({x}, {y}) p = {}", wall_p(x, y));
        }
        // The robot's own footprint is inside no cone; outside the room, behind the walls, nothing is seen:
        // exactly 0.5.
        for (x, y) in [(start.x, start.y), (5.6, 2.5), (-0.6, 2.5), (2.5, 5.6)] {
            assert_eq!(wall_p(x, y), 0.5, "behind the wall at ({x}, {y})");
        }
        // Every cell is a number in [0, 1], and most of the grid is known.
        assert!(grid.probabilities().iter().all(|p| (0.0..=1.0).contains(p)));
        assert!(grid.known_cells() * 2 > grid.rows() * grid.cols());
    }

    #[test]
    fn grids_lie_on_the_start_frame_lattice() {
        let w = office();
        let case = ok(simulate_case(&w, 0, &SimConfig::default(), 1, 0));
        let g = ok(build_grid(&case.scans, &GridConfig::default()));
        for v in g.origin_m() {
            assert!((v / 0.1 - (v / 0.1).round()).abs() < 1e-9, "origin {v} off the lattice");
        }
        let fixed = GridConfig {
            extent: Extent::Fixed { origin_m: [-3.0, -3.0], rows: 60, cols: 70 },
            ..GridConfig::default()
        };
        let f = ok(build_grid(&case.scans, &fixed));
        assert_eq!((f.rows(), f.cols()), (60, 70));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]
        #[test]
        fn order_of_scans_and_readings_does_not_change_the_grid(seed in 0u64..1000, place in 0usize..6) {
            let w = office();
            let case = ok(simulate_case(&w, place, &SimConfig::default(), seed, 0));
            let a = ok(build_grid(&case.scans, &GridConfig::default()));
            let mut shuffled = case.scans.clone();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            // Keep the first scan first (it defines the frame); shuffle the rest and every scan's readings.
            shuffled[1..].shuffle(&mut rng);
            for s in &mut shuffled {
                s.readings.shuffle(&mut rng);
            }
            let b = ok(build_grid(&shuffled, &GridConfig::default()));
            prop_assert!(a == b);
        }
    }

    #[test]
    fn no_scans_is_an_error() {
        assert!(matches!(build_grid(&[], &GridConfig::default()), Err(GridError::NoScans)));
        let bad = GridConfig { cell_size_m: 0.0, ..GridConfig::default() };
        let case = ok(simulate_case(&office(), 0, &SimConfig::default(), 1, 0));
        assert!(build_grid(&case.scans, &bad).is_err());
    }
}
