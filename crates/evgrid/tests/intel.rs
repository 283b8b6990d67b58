//! A grid from a window of the real Intel Research Lab log (../shared/data/carmen).

use evgrid::{build_grid, GridConfig};
use sensorlog::carmen::parse_carmen;
use sensorlog::Vec2;
use std::path::PathBuf;

#[test]
fn intel_window_has_walls_and_free_space_where_the_robot_drove() {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/carmen/intel-corrected.log.gz");
    let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let log = parse_carmen(&bytes, None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.scans.len(), 910);
    let window = &log.scans[100..160];
    let grid = build_grid(window, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let g = grid.geometry();
    let start = window[0].robot_in_fixed.position();
    // Where the robot drove (in the grid frame: shifted so the first scan is the origin) is free.
    let mut free_on_path = 0;
    for s in window {
        let at = s.robot_in_fixed.position() - start;
        if let Some((r, c)) = g.cell_at(at) {
            if grid.probability(r, c).get() < 1.0 / 3.0 {
                free_on_path += 1;
            }
        }
    }
    assert!(free_on_path >= window.len() * 9 / 10, "{free_on_path} of {} path cells free", window.len());
    // Beam end points that returned are mostly occupied cells: the walls.
    let (mut ends, mut occupied) = (0, 0);
    // Half a metre behind a wall that a beam hit, no evidence says free (the model puts none behind the
    // arc; only another beam seeing the same cell could).
    let (mut behind, mut behind_free) = (0, 0);
    for s in window.iter().step_by(5) {
        for rd in s.readings.iter().step_by(7) {
            if s.is_max_range(rd) || rd.range_m > 20.0 {
                continue;
            }
            let sensor = s.robot_in_fixed.compose(&rd.sensor_in_robot);
            let dir = Vec2::from_angle(sensor.heading_rad);
            let end = sensor.position() + dir * rd.range_m - start;
            if let Some((r, c)) = g.cell_at(end) {
                ends += 1;
                if grid.probability(r, c).get() > 2.0 / 3.0 {
                    occupied += 1;
                }
            }
            if let Some((r, c)) = g.cell_at(end + dir * 0.5) {
                behind += 1;
                if grid.probability(r, c).get() < 1.0 / 3.0 {
                    behind_free += 1;
                }
            }
        }
    }
    assert!(ends > 100 && occupied * 10 >= ends * 7, "{occupied} of {ends} end cells occupied");
    assert!(
        behind > 100 && behind_free * 10 <= behind * 2,
        "{behind_free} of {behind} cells behind walls free"
    );
}
