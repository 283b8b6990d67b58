//! Pictures of evidence grids: one square of `scale` pixels per cell, the image's top row the grid's top
//! (largest y).

use super::canvas::RgbImage;
use evgrid::EvidenceGrid;

/// How to draw a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GridStyle {
    /// Grey levels: white free, black occupied, mid grey unknown (`255 (1 - p)`).
    Shaded,
    /// Three levels at the LPS thresholds: black above `hi`, white below `lo`, grey between.
    Ternary {
        /// Lower threshold.
        lo: f64,
        /// Upper threshold.
        hi: f64,
    },
}

/// Draws the grid with `scale` pixels per cell (1 to 64).
pub fn render_grid(grid: &EvidenceGrid, scale: u32, style: GridStyle) -> RgbImage {
    let s = scale.clamp(1, 64);
    let (rows, cols) = (grid.rows() as u32, grid.cols() as u32);
    let mut img = RgbImage::new(cols * s, rows * s, [128, 128, 128]);
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            let p = grid.probability(r, c).get();
            let v = match style {
                GridStyle::Shaded => (255.0 * (1.0 - p)).round() as u8,
                GridStyle::Ternary { lo, hi } => {
                    if p > hi {
                        0
                    } else if p < lo {
                        255
                    } else {
                        128
                    }
                }
            };
            let y0 = (rows - 1 - r as u32) * s;
            let x0 = c as u32 * s;
            for dy in 0..s {
                for dx in 0..s {
                    img.blend(i64::from(x0 + dx), i64::from(y0 + dy), [v, v, v], 1.0);
                }
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use evgrid::GridGeometry;

    #[test]
    fn row_zero_is_at_the_bottom() {
        let p = [0.5, 0.1, 0.9, 0.3, 0.7, 0.5];
        let g = GridGeometry { rows: 2, cols: 3, cell_size_m: 0.1, origin_m: [-0.2, 0.3] };
        let grid = EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"));
        let img = render_grid(&grid, 1, GridStyle::Ternary { lo: 1.0 / 3.0, hi: 2.0 / 3.0 });
        assert_eq!((img.width, img.height), (3, 2));
        // Top row of the image is grid row 1 (0.3, 0.7, 0.5): white, black, grey.
        assert_eq!([img.pixels[0], img.pixels[3], img.pixels[6]], [255, 0, 128]);
        // Bottom row is grid row 0 (0.5, 0.1, 0.9): grey, white, black.
        assert_eq!([img.pixels[9], img.pixels[12], img.pixels[15]], [128, 255, 0]);
    }
}
