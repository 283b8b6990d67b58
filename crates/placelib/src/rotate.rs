//! Rotating a grid about its frame's origin (the robot's start position), for a small-rotation search
//! when the compass is not exact. Nearest-neighbour resampling keeps every value a value of the input.

use crate::error::Result;
use evgrid::{EvidenceGrid, GridGeometry};
use sensorlog::Vec2;

/// The grid rotated by `angle_rad` (counter-clockwise) about the point (0, 0) of its frame, on the same
/// cell lattice; cells that come from outside the input are unknown.
pub fn rotate(grid: &EvidenceGrid, angle_rad: f64) -> Result<EvidenceGrid> {
    let g = *grid.geometry();
    let cs = g.cell_size_m;
    let (x0, y0) = (g.origin_m[0], g.origin_m[1]);
    let (x1, y1) = (x0 + g.cols as f64 * cs, y0 + g.rows as f64 * cs);
    let corners = [Vec2::new(x0, y0), Vec2::new(x1, y0), Vec2::new(x0, y1), Vec2::new(x1, y1)];
    let (mut lo, mut hi) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
    for c in corners {
        let p = c.rotated(angle_rad);
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    // Rounding in the rotation must not add a row or column of cells.
    let c0 = (lo.x / cs + 1e-9).floor();
    let r0 = (lo.y / cs + 1e-9).floor();
    let cols = ((hi.x / cs - 1e-9).ceil() - c0).max(1.0) as usize;
    let rows = ((hi.y / cs - 1e-9).ceil() - r0).max(1.0) as usize;
    let out = GridGeometry { rows, cols, cell_size_m: cs, origin_m: [c0 * cs, r0 * cs] };
    evgrid::check_dims(rows as u64, cols as u64)?;
    let src = grid.log_odds_cells();
    let mut cells = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let p = out.cell_center(r, c).rotated(-angle_rad);
            if let Some((sr, sc)) = g.cell_at(p) {
                cells[r * cols + c] = src[sr * g.cols + sc];
            }
        }
    }
    Ok(EvidenceGrid::from_log_odds(out, cells)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_turn_moves_cells_where_expected() {
        let g = GridGeometry { rows: 2, cols: 3, cell_size_m: 1.0, origin_m: [0.0, 0.0] };
        let p = [0.9, 0.1, 0.5, 0.5, 0.5, 0.7];
        let grid = EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"));
        let r = rotate(&grid, std::f64::consts::FRAC_PI_2).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((r.rows(), r.cols()), (3, 2));
        // Cell centre (0.5, 0.5) = 0.9 goes to (-0.5, 0.5); (1.5, 0.5) = 0.1 to (-0.5, 1.5).
        let at = |x: f64, y: f64| {
            r.geometry().cell_at(Vec2::new(x, y)).map(|(a, b)| r.probability(a, b).get()).unwrap_or(-1.0)
        };
        assert!((at(-0.5, 0.5) - 0.9).abs() < 1e-6);
        assert!((at(-0.5, 1.5) - 0.1).abs() < 1e-6);
        assert!((at(-1.5, 2.5) - 0.7).abs() < 1e-6);
    }
}
