//! Rotating a grid about its frame's origin (the robot's start position), for a small-rotation search
//! when the compass is not exact, and turning a grid so that its walls lie along the axes (a compass
//! from the building itself, where walls meet at right angles). Nearest-neighbour resampling keeps
//! every value a value of the input.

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

/// Occupancy probability above which a cell counts as a wall for [`wall_direction_rad`].
pub const WALL_PROBABILITY: f64 = 0.6;
/// Angles [`wall_direction_rad`] tries across its 90 degrees.
pub const WALL_ANGLES: usize = 180;
/// Least sharpening of the projections (the best angle's against the mean over all angles) for a grid to
/// count as having a dominant wall direction.
pub const MIN_WALL_GAIN: f64 = 1.05;

/// The direction of a grid's walls modulo 90 degrees, radians in `[-pi/4, pi/4)`: the angle at which the
/// wall cells (occupancy above [`WALL_PROBABILITY`]), projected onto both axes turned by it, pile up most
/// sharply (the sum of the squared counts per cell-wide bin, the projections of a Radon transform),
/// tried every half degree. `None` without walls, or when no angle sharpens the projections by
/// [`MIN_WALL_GAIN`] over the mean (round rooms, clutter).
pub fn wall_direction_rad(grid: &EvidenceGrid) -> Option<f64> {
    let g = *grid.geometry();
    let p = grid.probabilities();
    let walls: Vec<Vec2> = (0..g.rows)
        .flat_map(|r| (0..g.cols).map(move |c| (r, c)))
        .filter(|&(r, c)| p[r * g.cols + c] > WALL_PROBABILITY)
        .map(|(r, c)| g.cell_center(r, c))
        .collect();
    if walls.len() < 8 {
        return None;
    }
    let cs = g.cell_size_m;
    // Bins of one cell over the grid's diagonal, centred on the grid's centre.
    let span = ((g.rows as f64).hypot(g.cols as f64)).ceil() as usize + 4;
    let mut bins = vec![0u32; 2 * span];
    let mut best = (f64::MIN, 0.0);
    let mut sum = 0.0;
    for k in 0..WALL_ANGLES {
        let a = -std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2 / WALL_ANGLES as f64;
        let (c, s) = (a.cos(), a.sin());
        bins.iter_mut().for_each(|b| *b = 0);
        let o = span as f64 / 2.0;
        let (cx, cy) = (g.origin_m[0] + g.cols as f64 * cs / 2.0, g.origin_m[1] + g.rows as f64 * cs / 2.0);
        for w in &walls {
            let (x, y) = ((w.x - cx) / cs, (w.y - cy) / cs);
            let u = (x * c + y * s + o).floor().clamp(0.0, span as f64 - 1.0) as usize;
            let v = (-x * s + y * c + o).floor().clamp(0.0, span as f64 - 1.0) as usize;
            bins[u] += 1;
            bins[span + v] += 1;
        }
        let score: f64 = bins.iter().map(|&b| f64::from(b) * f64::from(b)).sum();
        sum += score;
        if score > best.0 {
            best = (score, a);
        }
    }
    (best.0 >= MIN_WALL_GAIN * sum / WALL_ANGLES as f64).then_some(best.1)
}

/// The grid turned about its origin so that its walls lie along the axes, and the angle it was turned
/// by (radians; 0, the grid unchanged, when it has no dominant wall direction).
pub fn align_to_walls(grid: &EvidenceGrid) -> Result<(EvidenceGrid, f64)> {
    match wall_direction_rad(grid) {
        Some(a) if a.abs() > 1e-9 => Ok((rotate(grid, -a)?, -a)),
        _ => Ok((grid.clone(), 0.0)),
    }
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

    /// A room's walls drawn as occupied cells, turned by `angle_rad`.
    fn room(angle_rad: f64) -> EvidenceGrid {
        let g = GridGeometry { rows: 120, cols: 120, cell_size_m: 0.1, origin_m: [-6.0, -6.0] };
        let mut p = vec![0.5; 120 * 120];
        for r in 0..120 {
            for c in 0..120 {
                let q = g.cell_center(r, c).rotated(-angle_rad);
                let (ax, ay) = (q.x.abs(), q.y.abs());
                let inside = ax < 4.0 && ay < 3.0;
                let wall = inside && (ax > 3.85 || ay > 2.85);
                if wall {
                    p[r * 120 + c] = 0.9;
                } else if inside {
                    p[r * 120 + c] = 0.2;
                }
            }
        }
        EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn walls_give_the_grid_its_direction_modulo_a_right_angle() {
        for deg in [0.0f64, 7.0, -12.0, 30.0, 100.0] {
            let a = wall_direction_rad(&room(deg.to_radians())).unwrap_or(f64::NAN).to_degrees();
            let want = (deg + 45.0).rem_euclid(90.0) - 45.0;
            assert!((a - want).abs() < 1.0, "turned {deg}: found {a}");
        }
        let blank = EvidenceGrid::from_probabilities(
            GridGeometry { rows: 10, cols: 10, cell_size_m: 0.1, origin_m: [0.0, 0.0] },
            &[0.5; 100],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(wall_direction_rad(&blank), None);
        let (aligned, turned) = align_to_walls(&room(0.2)).unwrap_or_else(|e| panic!("{e}"));
        assert!((turned + 0.2).abs() < 0.03, "{turned}");
        let after = wall_direction_rad(&aligned).unwrap_or(1.0);
        assert!(after.abs() < 0.03, "{after}");
    }
}
