//! Place maps: a place's grids brought into one frame and fused into one evidence grid.
//!
//! Grids learned along one route (a *session*) know where they lie relative to each other: their cases'
//! poses in the route's frame. A place map puts every grid of a place into one *place frame* (the first
//! grid's frame) at its known translation and sums their evidence: log-odds add (the grids' scans are
//! independent evidence, as inside one grid), a count per cell says how many grids knew it, and the sum
//! is clamped as the grids are. The room seen from every side is then one registration target, larger
//! than any single view, so a query registers against the places rather than against each of their
//! views, and its position comes out in the place frame.
//!
//! Grids are in compass frames (x along the compass, as [`evgrid::build_grid`] builds them), so a grid
//! goes into the place frame by a translation alone, to the nearest cell of the place map's lattice: the
//! lattice of the first grid. A half-cell rounding is within what registration itself resolves.
//!
//! ```
//! use evgrid::{Clamp, EvidenceGrid, GridGeometry};
//! use placelib::placemap::{PlaceMap, PlacedGrid};
//!
//! // Two 2 x 2 grids, the second 0.1 m (one cell) east of the first.
//! let geometry = GridGeometry { rows: 2, cols: 2, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
//! let a = EvidenceGrid::from_log_odds(geometry, vec![1.0, 0.0, 0.0, 1.0])?;
//! let b = EvidenceGrid::from_log_odds(geometry, vec![1.0, 0.5, 0.0, 0.0])?;
//! let map = PlaceMap::fuse(
//!     &[PlacedGrid::new(&a, [0.0, 0.0]), PlacedGrid::new(&b, [0.1, 0.0])],
//!     &Clamp::default(),
//! )?;
//! assert_eq!((map.grid().rows(), map.grid().cols()), (2, 3));
//! // Row 0: a's 1.0; a's 0.0 under b's 1.0; b's 0.5.
//! assert_eq!(&map.grid().log_odds_cells()[..3], &[1.0, 1.0, 0.5]);
//! assert_eq!(&map.counts()[..3], &[1, 1, 1]);
//! // Row 1: a's 1.0 over b's unknown cell.
//! assert_eq!(map.grid().log_odds(1, 1).0, 1.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::{PlaceError, Result};
use crate::metric::CellMetric;
use crate::register::Registration;
use evgrid::{check_dims, Clamp, EvidenceGrid, GridGeometry};

/// A grid and where its frame's origin lies in the place frame, metres.
#[derive(Debug, Clone, Copy)]
pub struct PlacedGrid<'a> {
    /// The grid, in its own (compass) frame.
    pub grid: &'a EvidenceGrid,
    /// Where the grid frame's origin lies in the place frame, metres: the translation of
    /// `place_from_grid`.
    pub grid_origin_in_place_m: [f64; 2],
}

impl<'a> PlacedGrid<'a> {
    /// `grid` with its frame's origin at `grid_origin_in_place_m` in the place frame.
    pub fn new(grid: &'a EvidenceGrid, grid_origin_in_place_m: [f64; 2]) -> Self {
        Self { grid, grid_origin_in_place_m }
    }
}

/// A place's grids fused into one evidence grid in the place frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaceMap {
    grid: EvidenceGrid,
    counts: Vec<u32>,
    shifts_cells: Vec<[i64; 2]>,
}

fn invalid(name: &'static str, value: impl std::fmt::Display, reason: impl Into<String>) -> PlaceError {
    PlaceError::InvalidParameter { name, value: value.to_string(), reason: reason.into() }
}

impl PlaceMap {
    /// Fuses `grids` into one map on the lattice of the first grid: evidence summed per cell, clamped to
    /// `clamp` at the end. Every grid must have the first one's cell size; the map is the bounding box of
    /// them all, checked against evgrid's size limit before anything is allocated.
    pub fn fuse(grids: &[PlacedGrid<'_>], clamp: &Clamp) -> Result<PlaceMap> {
        let first = grids.first().ok_or_else(|| invalid("place map grids", 0, "needs at least one grid"))?;
        clamp.validate()?;
        let cell = first.grid.cell_size_m();
        let corner = |g: &PlacedGrid<'_>| -> [f64; 2] {
            let o = g.grid.origin_m();
            [g.grid_origin_in_place_m[0] + o[0], g.grid_origin_in_place_m[1] + o[1]]
        };
        let base = corner(first);
        let mut shifts_cells = Vec::with_capacity(grids.len());
        for (i, g) in grids.iter().enumerate() {
            if g.grid.cell_size_m() != cell {
                return Err(PlaceError::CellSizeMismatch { query_m: g.grid.cell_size_m(), stored_m: cell });
            }
            let c = corner(g);
            let mut shift = [0i64; 2];
            for axis in 0..2 {
                let k = ((c[axis] - base[axis]) / cell).round();
                if !k.is_finite() || k.abs() > 1e9 {
                    return Err(invalid(
                        "grid origin in the place frame",
                        format!("{:?} (grid {i})", g.grid_origin_in_place_m),
                        "must be finite and within 10^9 cells of the first grid",
                    ));
                }
                shift[axis] = k as i64;
            }
            shifts_cells.push(shift);
        }
        let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
        for (g, s) in grids.iter().zip(&shifts_cells) {
            let dims = [g.grid.cols() as i64, g.grid.rows() as i64];
            for axis in 0..2 {
                lo[axis] = lo[axis].min(s[axis]);
                hi[axis] = hi[axis].max(s[axis] + dims[axis]);
            }
        }
        let (cols, rows) = ((hi[0] - lo[0]) as u64, (hi[1] - lo[1]) as u64);
        check_dims(rows, cols)?;
        let geometry = GridGeometry {
            rows: rows as usize,
            cols: cols as usize,
            cell_size_m: cell,
            origin_m: [base[0] + lo[0] as f64 * cell, base[1] + lo[1] as f64 * cell],
        };
        geometry.validate()?;
        let mut sum = vec![0f64; geometry.len()];
        let mut counts = vec![0u32; geometry.len()];
        for (g, s) in grids.iter().zip(&shifts_cells) {
            let (c0, r0) = ((s[0] - lo[0]) as usize, (s[1] - lo[1]) as usize);
            let cells = g.grid.log_odds_cells();
            for r in 0..g.grid.rows() {
                let row = &cells[r * g.grid.cols()..(r + 1) * g.grid.cols()];
                let at = (r0 + r) * geometry.cols + c0;
                for (c, &l) in row.iter().enumerate() {
                    if l != 0.0 {
                        sum[at + c] += f64::from(l);
                        counts[at + c] += 1;
                    }
                }
            }
        }
        let cells = sum.into_iter().map(|v| clamp.apply(v as f32)).collect();
        let grid = EvidenceGrid::from_log_odds(geometry, cells)?;
        // The shifts relative to the map's own corner.
        for s in &mut shifts_cells {
            s[0] -= lo[0];
            s[1] -= lo[1];
        }
        Ok(PlaceMap { grid, counts, shifts_cells })
    }

    /// The fused evidence grid, in the place frame.
    pub fn grid(&self) -> &EvidenceGrid {
        &self.grid
    }

    /// The fused grid, taken out.
    pub fn into_grid(self) -> EvidenceGrid {
        self.grid
    }

    /// Per cell (the grid's layout), how many of the fused grids knew it (a nonzero log-odds).
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// Grids fused.
    pub fn len(&self) -> usize {
        self.shifts_cells.len()
    }

    /// Whether no grid was fused (never: [`PlaceMap::fuse`] needs one).
    pub fn is_empty(&self) -> bool {
        self.shifts_cells.is_empty()
    }

    /// Where each fused grid's cell (0, 0) lies in the map: `[column, row]` of the map.
    pub fn shifts_cells(&self) -> &[[i64; 2]] {
        &self.shifts_cells
    }
}

/// A registration's similarity against a place map, normalised on the query's footprint: the score
/// over the geometric mean of the query's self score and the map's self score on the cells the query
/// knows at the registered shift ([`crate::openset::similarity`] of those). A map is larger than any
/// view of its room; its whole self score would penalise the rooms seen from more sides, while the part
/// under the query is what the query could have matched. `reg` must be `query` registered against
/// `map` without a rotation.
///
/// ```
/// use evgrid::{EvidenceGrid, GridGeometry};
/// use placelib::placemap::footprint_similarity;
/// use placelib::{register, Engine, Metric, SearchOptions};
///
/// let g = |cols, cells| EvidenceGrid::from_probabilities(GridGeometry { rows: 1, cols, cell_size_m: 0.1, origin_m: [0.0; 2] }, cells);
/// // A map of six cells, and a query that is its middle two.
/// let map = g(6, &[0.9, 0.1, 0.9, 0.1, 0.9, 0.1])?;
/// let query = g(2, &[0.9, 0.1])?;
/// let reg = register(&query, &map, &Metric::LPS, Engine::Fast, &SearchOptions::default())?;
/// assert_eq!(reg.score, 2.0);
/// // The query matches the map wherever it lies: similarity 1 on its footprint (not 2 / sqrt(2 * 6)).
/// assert!((footprint_similarity(&query, &map, &reg, &Metric::LPS)? - 1.0).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn footprint_similarity(
    query: &EvidenceGrid,
    map: &EvidenceGrid,
    reg: &Registration,
    metric: &dyn CellMetric,
) -> Result<f64> {
    if reg.rotation_rad != 0.0 {
        return Err(invalid(
            "registration rotation",
            reg.rotation_rad,
            "a footprint needs a registration without rotation",
        ));
    }
    let (mut self_query, mut self_map) = (0.0, 0.0);
    for r in 0..query.rows() {
        for c in 0..query.cols() {
            let pq = query.probability(r, c).get();
            let own = metric.cell(pq, pq);
            if own == 0.0 {
                continue;
            }
            self_query += own;
            let (mr, mc) = (r as i64 + reg.dy_cells, c as i64 + reg.dx_cells);
            if mr >= 0 && mc >= 0 && (mr as usize) < map.rows() && (mc as usize) < map.cols() {
                let pm = map.probability(mr as usize, mc as usize).get();
                self_map += metric.cell(pm, pm);
            }
        }
    }
    Ok(crate::openset::similarity(reg.score, self_query, self_map))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: usize, cols: usize, origin_m: [f64; 2], cells: Vec<f32>) -> EvidenceGrid {
        EvidenceGrid::from_log_odds(GridGeometry { rows, cols, cell_size_m: 0.1, origin_m }, cells)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn sums_clamps_and_counts_by_hand() {
        let a = grid(1, 2, [0.0, 0.0], vec![3.0, -1.5]);
        let b = grid(1, 2, [0.0, 0.0], vec![2.0, -1.0]);
        // b lies 0.1 m east and 0.1 m north of a (rounded from 0.104 / 0.096).
        let m = PlaceMap::fuse(
            &[PlacedGrid::new(&a, [0.0, 0.0]), PlacedGrid::new(&b, [0.104, 0.096])],
            &Clamp::default(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((m.grid().rows(), m.grid().cols()), (2, 3));
        assert_eq!(m.grid().origin_m(), [0.0, 0.0]);
        assert_eq!(m.grid().log_odds_cells(), &[3.0, -1.5, 0.0, 0.0, 2.0, -1.0]);
        assert_eq!(m.counts(), &[1, 1, 0, 0, 1, 1]);
        assert_eq!(m.shifts_cells(), &[[0, 0], [1, 1]]);
        // On top of each other: 3 + 2 clamps to 3.5, -1.5 - 1 to -2.
        let m = PlaceMap::fuse(
            &[PlacedGrid::new(&a, [0.0, 0.0]), PlacedGrid::new(&b, [0.0, 0.0])],
            &Clamp::default(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(m.grid().log_odds_cells(), &[3.5, -2.0]);
        assert_eq!(m.counts(), &[2, 2]);
    }

    #[test]
    fn the_map_frame_is_the_first_grids_lattice() {
        // a's cells start at x = -0.2; b is 0.3 m west of it: the map starts at -0.5.
        let a = grid(1, 2, [-0.2, 0.0], vec![1.0, 1.0]);
        let b = grid(1, 1, [0.0, 0.0], vec![-1.0]);
        let m = PlaceMap::fuse(
            &[PlacedGrid::new(&a, [0.0, 0.0]), PlacedGrid::new(&b, [-0.5, 0.0])],
            &Clamp::NONE,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!((m.grid().origin_m()[0] + 0.5).abs() < 1e-12);
        assert_eq!(m.grid().log_odds_cells(), &[-1.0, 0.0, 0.0, 1.0, 1.0]);
        assert_eq!(m.shifts_cells(), &[[3, 0], [0, 0]]);
    }

    #[test]
    fn refuses_what_cannot_be_fused() {
        assert!(PlaceMap::fuse(&[], &Clamp::default()).is_err());
        let a = grid(1, 1, [0.0, 0.0], vec![1.0]);
        let coarse = EvidenceGrid::from_log_odds(
            GridGeometry { rows: 1, cols: 1, cell_size_m: 0.2, origin_m: [0.0; 2] },
            vec![1.0],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let e = PlaceMap::fuse(
            &[PlacedGrid::new(&a, [0.0; 2]), PlacedGrid::new(&coarse, [0.0; 2])],
            &Clamp::default(),
        );
        assert!(matches!(e, Err(PlaceError::CellSizeMismatch { .. })), "{e:?}");
        for far in [[f64::NAN, 0.0], [1e12, 0.0]] {
            assert!(PlaceMap::fuse(
                &[PlacedGrid::new(&a, [0.0; 2]), PlacedGrid::new(&a, far)],
                &Clamp::default()
            )
            .is_err());
        }
        // Far apart but finite: the bounding box is over the size limit, refused before allocating.
        let e = PlaceMap::fuse(
            &[PlacedGrid::new(&a, [0.0; 2]), PlacedGrid::new(&a, [5e5, 5e5])],
            &Clamp::default(),
        );
        assert!(e.is_err());
    }
}
