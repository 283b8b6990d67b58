//! The evidence grid: log-odds cells on a regular lattice in the case's start frame.

use crate::error::{invalid, GridError, Result};
use crate::prob::{Clamp, LogOdds, Probability};
use sensorlog::Vec2;

/// Largest grid accepted anywhere (64 Mi cells, 256 MiB of f32), checked before allocating.
pub const MAX_CELLS: u64 = 64 * 1024 * 1024;

/// Where a grid's cells are: cell (r, c) covers `x in origin_x + [c, c+1) * cell`,
/// `y in origin_y + [r, r+1) * cell`, row 0 first (lowest y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridGeometry {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Cell side, metres.
    pub cell_size_m: f64,
    /// Lower-left corner of cell (0, 0), metres.
    pub origin_m: [f64; 2],
}

impl GridGeometry {
    /// Checks sizes (against [`MAX_CELLS`]), cell size and origin.
    pub fn validate(&self) -> Result<()> {
        check_dims(self.rows as u64, self.cols as u64)?;
        // A millimetre to 100 m: anything finer is no sensor's grid, and makes every size in metres
        // underflow.
        if !(self.cell_size_m.is_finite() && (1e-3..=100.0).contains(&self.cell_size_m)) {
            return Err(invalid("cell size", self.cell_size_m, "must be 0.001 to 100 m"));
        }
        if !self.origin_m.iter().all(|v| v.is_finite() && v.abs() < 1e9) {
            return Err(invalid("origin", format!("{:?}", self.origin_m), "must be finite"));
        }
        Ok(())
    }
    /// `Err` unless `n` values fill exactly this many cells.
    fn check_len(&self, n: usize) -> Result<()> {
        if n != self.len() {
            return Err(GridError::SizeMismatch {
                rows: self.rows as u64,
                cols: self.cols as u64,
                expected: self.len() as u64,
                got: n as u64,
            });
        }
        Ok(())
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }
    /// Whether the grid has no cells (never, once validated).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Centre of cell (r, c), metres.
    pub fn cell_center(&self, r: usize, c: usize) -> Vec2 {
        Vec2::new(
            self.origin_m[0] + (c as f64 + 0.5) * self.cell_size_m,
            self.origin_m[1] + (r as f64 + 0.5) * self.cell_size_m,
        )
    }
    /// The cell containing `p`, if inside.
    pub fn cell_at(&self, p: Vec2) -> Option<(usize, usize)> {
        let c = ((p.x - self.origin_m[0]) / self.cell_size_m).floor();
        let r = ((p.y - self.origin_m[1]) / self.cell_size_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then_some((r as usize, c as usize))
    }
}

/// Checks declared dimensions before anything is allocated for them.
pub fn check_dims(rows: u64, cols: u64) -> Result<()> {
    if rows == 0 || cols == 0 {
        return Err(GridError::Empty { rows, cols });
    }
    match rows.checked_mul(cols) {
        Some(n) if n <= MAX_CELLS => Ok(()),
        _ => Err(GridError::TooLarge { rows, cols, limit: MAX_CELLS }),
    }
}

/// An evidence grid. Cells hold log-odds (f32); the API speaks probabilities.
#[derive(Debug, Clone, PartialEq)]
pub struct EvidenceGrid {
    geometry: GridGeometry,
    cells: Vec<f32>,
}

impl EvidenceGrid {
    /// A grid with every cell unknown (p = 0.5).
    pub fn unknown(geometry: GridGeometry) -> Result<Self> {
        geometry.validate()?;
        Ok(Self { cells: vec![0.0; geometry.len()], geometry })
    }

    /// A grid from row-major log-odds; NaN is rejected.
    pub fn from_log_odds(geometry: GridGeometry, cells: Vec<f32>) -> Result<Self> {
        geometry.validate()?;
        geometry.check_len(cells.len())?;
        if let Some(index) = cells.iter().position(|v| v.is_nan()) {
            return Err(GridError::NanLogOdds { index });
        }
        Ok(Self { geometry, cells })
    }

    /// A grid from row-major probabilities, each in [0, 1].
    pub fn from_probabilities(geometry: GridGeometry, probabilities: &[f64]) -> Result<Self> {
        geometry.validate()?;
        geometry.check_len(probabilities.len())?;
        let cells = probabilities
            .iter()
            .enumerate()
            .map(|(index, &value)| {
                Probability::new(value)
                    .map(|p| p.to_log_odds().0)
                    .map_err(|_| GridError::BadProbability { index, value })
            })
            .collect::<Result<Vec<f32>>>()?;
        Ok(Self { geometry, cells })
    }

    /// The geometry.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }
    /// Rows.
    pub fn rows(&self) -> usize {
        self.geometry.rows
    }
    /// Columns.
    pub fn cols(&self) -> usize {
        self.geometry.cols
    }
    /// Cell side, metres.
    pub fn cell_size_m(&self) -> f64 {
        self.geometry.cell_size_m
    }
    /// Lower-left corner, metres.
    pub fn origin_m(&self) -> [f64; 2] {
        self.geometry.origin_m
    }
    /// Row-major log-odds.
    pub fn log_odds_cells(&self) -> &[f32] {
        &self.cells
    }
    /// Log-odds of cell (r, c). Panics if out of range (a bug, not an input).
    pub fn log_odds(&self, r: usize, c: usize) -> LogOdds {
        LogOdds(self.cells[r * self.geometry.cols + c])
    }
    /// Probability of cell (r, c). Panics if out of range.
    pub fn probability(&self, r: usize, c: usize) -> Probability {
        self.log_odds(r, c).to_probability()
    }
    /// Row-major probabilities.
    pub fn probabilities(&self) -> Vec<f64> {
        self.cells.iter().map(|&l| LogOdds(l).to_probability().get()).collect()
    }
    /// Bayesian update of one cell with the evidence of one reading, clamped (OctoMap style: each update
    /// clamps, so a long stream of updates depends on their order once the bounds are reached; the
    /// grid builder ([`crate::build_grid`]) instead sums a case's evidence exactly and clamps once). Two opposite
    /// certainties (infinite log-odds) cancel to unknown rather than NaN.
    pub fn update(&mut self, r: usize, c: usize, evidence: LogOdds, clamp: &Clamp) {
        let i = r * self.geometry.cols + c;
        let sum = self.cells[i] + evidence.0;
        self.cells[i] = if sum.is_nan() { 0.0 } else { clamp.apply(sum) };
    }
    /// Ternary state of a cell: +1 if p > `hi`, -1 if p < `lo`, else 0 (the LPS metric's thresholds).
    pub fn ternary(&self, r: usize, c: usize, lo: f64, hi: f64) -> i8 {
        let p = self.probability(r, c).get();
        if p > hi {
            1
        } else if p < lo {
            -1
        } else {
            0
        }
    }
    /// Number of cells whose probability differs from 0.5.
    pub fn known_cells(&self) -> usize {
        self.cells.iter().filter(|&&l| l != 0.0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geo(rows: usize, cols: usize) -> GridGeometry {
        GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [-1.0, 2.0] }
    }

    #[test]
    fn geometry_maps_points_to_cells() {
        let g = geo(10, 20);
        assert_eq!(g.cell_at(Vec2::new(-0.95, 2.05)), Some((0, 0)));
        assert_eq!(g.cell_at(Vec2::new(0.95, 2.95)), Some((9, 19)));
        assert_eq!(g.cell_at(Vec2::new(1.05, 2.5)), None);
        let c = g.cell_center(3, 4);
        assert!((c.x + 0.55).abs() < 1e-12 && (c.y - 2.35).abs() < 1e-12);
    }

    #[test]
    fn sizes_are_checked_before_allocating() {
        assert!(matches!(check_dims(1 << 32, 1 << 32), Err(GridError::TooLarge { .. })));
        assert!(matches!(check_dims(0, 5), Err(GridError::Empty { .. })));
        assert!(EvidenceGrid::from_probabilities(geo(2, 2), &[0.5; 3]).is_err());
        let e = EvidenceGrid::from_probabilities(geo(1, 2), &[0.5, f64::NAN]).err();
        assert!(matches!(e, Some(GridError::BadProbability { index: 1, .. })));
    }

    #[test]
    fn update_clamps_and_never_makes_nan() {
        let mut g = EvidenceGrid::unknown(geo(1, 1)).unwrap_or_else(|e| panic!("{e}"));
        let clamp = Clamp::default();
        for _ in 0..10 {
            g.update(0, 0, LogOdds(1.0), &clamp);
        }
        assert_eq!(g.log_odds(0, 0).0, 3.5);
        let mut h = EvidenceGrid::unknown(geo(1, 1)).unwrap_or_else(|e| panic!("{e}"));
        h.update(0, 0, LogOdds(f32::INFINITY), &Clamp::NONE);
        h.update(0, 0, LogOdds(f32::NEG_INFINITY), &Clamp::NONE);
        assert_eq!(h.probability(0, 0).get(), 0.5);
    }
}
