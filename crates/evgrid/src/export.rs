//! Grids for other tools: ROS map_server maps (YAML + PGM) and `nav_msgs/msg/OccupancyGrid` (the file
//! formats themselves are `sensorlog`'s; this module maps a grid's cells onto them).

use crate::error::Result;
use crate::grid::EvidenceGrid;
use sensorlog::map_server;
use sensorlog::occupancy::OccupancyGrid;
use sensorlog::{Pose2, Provenance};

/// Where a grid lies in the frame its log's poses were in: the frame's name and the pose of cell (0, 0)'s
/// lower-left corner in it. A grid from a recorded log carries both in its provenance (`fixed_frame`,
/// `start_in_fixed`); a simulated case's grid frame is `odom` itself.
pub fn placement(grid: &EvidenceGrid, provenance: &Provenance) -> (String, Pose2) {
    let frame = provenance.fixed_frame.clone().unwrap_or_else(|| "odom".to_string());
    let start = provenance.start_in_fixed.unwrap_or_default();
    let [x, y] = grid.geometry().origin_m;
    (frame, start.compose(&Pose2::new(x, y, 0.0)))
}

/// A ROS map_server map (trinary) placed in the log's fixed frame (see [`placement`]): the YAML text
/// naming `image_name`, and the binary PGM. Cells above `hi` are written occupied, below `lo` free, the
/// rest unknown, with map_saver's pixel values.
pub fn ros_map(
    grid: &EvidenceGrid,
    provenance: &Provenance,
    image_name: &str,
    lo: f64,
    hi: f64,
) -> (String, Vec<u8>) {
    let g = grid.geometry();
    let (_, origin) = placement(grid, provenance);
    let yaml =
        map_server::map_yaml_text(image_name, g.cell_size_m, [origin.x_m, origin.y_m], origin.heading_rad);
    let mut pixels = Vec::with_capacity(g.rows * g.cols);
    for r in (0..g.rows).rev() {
        for c in 0..g.cols {
            pixels.push(match grid.ternary(r, c, lo, hi) {
                1 => map_server::PIXEL_OCCUPIED,
                -1 => map_server::PIXEL_FREE,
                _ => map_server::PIXEL_UNKNOWN,
            });
        }
    }
    let image = map_server::GreyImage { width: g.cols as u32, height: g.rows as u32, pixels };
    (yaml, map_server::write_pgm(&image, "placelearn evidence grid"))
}

/// `nav_msgs/msg/OccupancyGrid` data of a grid: -1 for unknown (exactly 0.5), else `round(100 p)`.
pub fn occupancy_data(grid: &EvidenceGrid) -> Vec<i8> {
    grid.log_odds_cells()
        .iter()
        .map(
            |&l| if l == 0.0 { -1 } else { (crate::LogOdds(l).to_probability().get() * 100.0).round() as i8 },
        )
        .collect()
}

/// The grid as a `nav_msgs/msg/OccupancyGrid` placed in its log's fixed frame (see [`placement`]),
/// stamped with its first scan's time.
pub fn occupancy_grid(grid: &EvidenceGrid, provenance: &Provenance) -> OccupancyGrid {
    let g = grid.geometry();
    let (frame_id, origin) = placement(grid, provenance);
    OccupancyGrid {
        stamp_ns: provenance.first_scan_stamp_ns.unwrap_or(0),
        frame_id,
        resolution_m: g.cell_size_m as f32,
        width: g.cols as u32,
        height: g.rows as u32,
        origin_m: [origin.x_m, origin.y_m],
        origin_yaw_rad: origin.heading_rad,
        data: occupancy_data(grid),
    }
}

/// An MCAP file (ROS 2 profile) holding the grid on topic `/map` (see [`occupancy_grid`]), with its
/// provenance in a `placelearn` metadata record.
pub fn occupancy_grid_mcap(grid: &EvidenceGrid, provenance: &Provenance) -> Result<Vec<u8>> {
    Ok(occupancy_grid(grid, provenance).to_mcap(provenance)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;

    fn grid() -> EvidenceGrid {
        let p = [0.5, 0.1, 0.9, 0.3, 0.7, 0.5];
        EvidenceGrid::from_probabilities(
            GridGeometry { rows: 2, cols: 3, cell_size_m: 0.1, origin_m: [-0.2, 0.3] },
            &p,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn ros_map_export_reimports_as_a_raster_world() {
        let g = grid();
        let (yaml, pgm) = ros_map(&g, &Provenance::new(), "g.pgm", 1.0 / 3.0, 2.0 / 3.0);
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(dir.path().join("g.yaml"), &yaml).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(dir.path().join("g.pgm"), &pgm).unwrap_or_else(|e| panic!("{e}"));
        let w = sonar_sim::world::load_map_world(&dir.path().join("g.yaml"), None)
            .unwrap_or_else(|e| panic!("{e}"));
        let sonar_sim::world::Geometry::Raster(map) = &w.geometry else { panic!("not raster") };
        assert_eq!(map.size(), (3, 2));
        for r in 0..2 {
            for c in 0..3 {
                let want = match g.ternary(r, c, 1.0 / 3.0, 2.0 / 3.0) {
                    1 => Some(true),
                    -1 => Some(false),
                    _ => None,
                };
                assert_eq!(map.cell(c as i64, r as i64), want, "cell ({r}, {c})");
            }
        }
        assert!((map.origin().x + 0.2).abs() < 1e-12 && (map.origin().y - 0.3).abs() < 1e-12);
    }

    #[test]
    fn occupancy_grid_keeps_unknown_and_rounds_percentages() {
        let p = Provenance { first_scan_stamp_ns: Some(1_500_000_000), ..Provenance::new() };
        let m = occupancy_grid(&grid(), &p);
        assert_eq!(m.data, [-1, 10, 90, 30, 70, -1]);
        assert_eq!((m.width, m.height, m.origin_m, m.resolution_m), (3, 2, [-0.2, 0.3], 0.1));
        assert_eq!((m.frame_id.as_str(), m.stamp_ns), ("odom", 1_500_000_000));
    }

    #[test]
    fn a_grid_from_a_log_is_placed_in_the_logs_fixed_frame() {
        // First scan at (10, -4) in map: the grid frame's origin is there, so cell (0, 0)'s corner at
        // (-0.2, 0.3) in the grid frame is (9.8, -3.7) in map.
        let p = Provenance {
            fixed_frame: Some("map".into()),
            start_in_fixed: Some(Pose2::new(10.0, -4.0, 0.0)),
            ..Provenance::new()
        };
        let m = occupancy_grid(&grid(), &p);
        assert_eq!(m.frame_id, "map");
        assert!((m.origin_m[0] - 9.8).abs() < 1e-12 && (m.origin_m[1] + 3.7).abs() < 1e-12);
        let (yaml, _) = ros_map(&grid(), &p, "g.pgm", 1.0 / 3.0, 2.0 / 3.0);
        assert!(yaml.contains("origin: [9.8, -3.7, 0.0]"), "{yaml}");
    }
}
