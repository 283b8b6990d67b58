//! Grids for other tools: PNG renders, ROS map_server maps (YAML + PGM) and MCAP
//! `nav_msgs/msg/OccupancyGrid`.

use crate::error::{GridError, Result};
use crate::grid::EvidenceGrid;
use sonar_sim::cdr::{occupancy_grid_schema, CdrWriter};
use sonar_sim::render::RgbImage;
use std::collections::BTreeMap;

/// How to draw a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RenderMode {
    /// Grey levels: white free, black occupied, mid grey unknown (`255 (1 - p)`).
    Shaded,
    /// Three levels at the LPS thresholds: black above `hi`, white below `lo`, grey between.
    Ternary {
        /// Lower threshold (1/3).
        lo: f64,
        /// Upper threshold (2/3).
        hi: f64,
    },
}

/// Draws the grid with `scale` pixels per cell; the image's top row is the grid's top (largest y).
pub fn render(grid: &EvidenceGrid, scale: u32, mode: RenderMode) -> RgbImage {
    let s = scale.clamp(1, 64);
    let (rows, cols) = (grid.rows() as u32, grid.cols() as u32);
    let mut img = RgbImage::new(cols * s, rows * s, [128, 128, 128]);
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            let p = grid.probability(r, c).get();
            let v = match mode {
                RenderMode::Shaded => (255.0 * (1.0 - p)).round() as u8,
                RenderMode::Ternary { lo, hi } => {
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

/// map_server thresholds written into exported YAML.
pub const ROS_OCCUPIED_THRESH: f64 = 0.65;
/// map_server free threshold written into exported YAML.
pub const ROS_FREE_THRESH: f64 = 0.196;

/// A ROS map_server map (trinary): the YAML text naming `image_name`, and the binary PGM. Cells above `hi`
/// are written 0 (occupied), below `lo` 254 (free), the rest 205 (unknown), as map_saver does.
pub fn ros_map(grid: &EvidenceGrid, image_name: &str, lo: f64, hi: f64) -> (String, Vec<u8>) {
    let g = grid.geometry();
    let yaml = format!(
        "image: {image_name}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {ROS_OCCUPIED_THRESH}\nfree_thresh: {ROS_FREE_THRESH}\n",
        g.cell_size_m, g.origin_m[0], g.origin_m[1]
    );
    let mut pgm = format!("P5\n# placelearn evidence grid\n{} {}\n255\n", g.cols, g.rows).into_bytes();
    for r in (0..g.rows).rev() {
        for c in 0..g.cols {
            pgm.push(match grid.ternary(r, c, lo, hi) {
                1 => 0,
                -1 => 254,
                _ => 205,
            });
        }
    }
    (yaml, pgm)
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

/// One OccupancyGrid message (CDR) in `frame_id` at `stamp_ns`.
pub fn occupancy_grid_message(grid: &EvidenceGrid, frame_id: &str, stamp_ns: u64) -> Vec<u8> {
    let g = grid.geometry();
    let mut w = CdrWriter::new();
    w.header(stamp_ns, frame_id);
    w.time(stamp_ns);
    w.f32(g.cell_size_m as f32);
    w.u32(g.cols as u32);
    w.u32(g.rows as u32);
    for v in [g.origin_m[0], g.origin_m[1], 0.0, 0.0, 0.0, 0.0, 1.0] {
        w.f64(v);
    }
    let data: Vec<u8> = occupancy_data(grid).iter().map(|&v| v as u8).collect();
    w.bytes_seq(&data);
    w.finish()
}

/// An MCAP file (ROS 2 profile) holding the grid on topic `/map`, frame `odom`, with `metadata` in a
/// `placelearn` metadata record.
pub fn occupancy_grid_mcap(grid: &EvidenceGrid, metadata: BTreeMap<String, String>) -> Result<Vec<u8>> {
    let err = |e: mcap::McapError| GridError::Mcap(e.to_string());
    let mut cur = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .library(concat!("placelearn evgrid ", env!("CARGO_PKG_VERSION")))
            .create(&mut cur)
            .map_err(err)?;
        let mut md = metadata;
        md.insert("format".into(), "placelearn-occupancy-grid".into());
        md.insert("version".into(), "1".into());
        w.write_metadata(&mcap::records::Metadata { name: "placelearn".into(), metadata: md })
            .map_err(err)?;
        let schema = w
            .add_schema("nav_msgs/msg/OccupancyGrid", "ros2msg", occupancy_grid_schema().as_bytes())
            .map_err(err)?;
        let ch = w.add_channel(schema, "/map", "cdr", &BTreeMap::new()).map_err(err)?;
        let msg = occupancy_grid_message(grid, "odom", 0);
        w.write_to_known_channel(
            &mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 0, publish_time: 0 },
            &msg,
        )
        .map_err(err)?;
        w.finish().map_err(err)?;
    }
    Ok(cur.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use sonar_sim::cdr::CdrReader;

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
        let (yaml, pgm) = ros_map(&g, "g.pgm", 1.0 / 3.0, 2.0 / 3.0);
        let dir = std::env::temp_dir().join(format!("evgrid-ros-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_default();
        std::fs::write(dir.join("g.yaml"), &yaml).unwrap_or_default();
        std::fs::write(dir.join("g.pgm"), &pgm).unwrap_or_default();
        let w = sonar_sim::world::load_map_world(&dir.join("g.yaml"), None).unwrap_or_else(|e| panic!("{e}"));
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
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn occupancy_grid_message_decodes() {
        let g = grid();
        let msg = occupancy_grid_message(&g, "odom", 1_500_000_000);
        let mut r = CdrReader::new(&msg).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.header().ok(), Some((1_500_000_000, "odom".to_string())));
        let _load = r.time();
        assert_eq!(r.f32().ok(), Some(0.1));
        assert_eq!((r.u32().ok(), r.u32().ok()), (Some(3), Some(2)));
        let origin: Vec<f64> = (0..7).filter_map(|_| r.f64().ok()).collect();
        assert_eq!(origin, [-0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let data = r.bytes_seq().unwrap_or_default();
        assert_eq!(data.iter().map(|&b| b as i8).collect::<Vec<_>>(), [-1, 10, 90, 30, 70, -1]);
        assert!(occupancy_grid_mcap(&g, BTreeMap::new()).map(|b| b.len() > 100).unwrap_or(false));
    }

    #[test]
    fn render_puts_row_zero_at_the_bottom() {
        let img = render(&grid(), 1, RenderMode::Ternary { lo: 1.0 / 3.0, hi: 2.0 / 3.0 });
        assert_eq!((img.width, img.height), (3, 2));
        // Bottom-left pixel is cell (0, 0) = 0.5 (grey); top-middle is cell (1, 1) = 0.7 (black).
        assert_eq!(img.pixels[3 * 3], 128, "row 1 of the image, column 0");
        assert_eq!(img.pixels[3], 0);
    }
}
