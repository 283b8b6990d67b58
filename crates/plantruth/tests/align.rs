//! Aligning a log to its plan, and labelling it, on logs simulated in the shared plans (read from
//! ../shared/data; the tests fail when they are missing).

use evgrid::{build_grid, GridConfig};
use evgrid::{EvidenceGrid, GridGeometry};
use plantruth::align::{
    align, align_from, evidence, plan_grid, AlignConfig, PlanTransform, ScaleSearch, Start, Trust,
};
use sensorlog::{Pose2, Scan, Vec2};
use sonar_sim::{LaserConfig, World};
use std::path::PathBuf;

fn plan(stem: &str) -> World {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../../shared/data/floorplans/{stem}.yaml"));
    sonar_sim::world_by_name(&p.to_string_lossy(), None).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Positions spread over every room of `world` (true metres), three a room.
fn positions(world: &World) -> Vec<Vec2> {
    let mut rng = sonar_sim::strategy::case_rng(5, 0, 0);
    (0..world.places.len())
        .flat_map(|i| {
            (0..3).filter_map(|_| world.sample_position(i, 0.3, &mut rng, 200).ok()).collect::<Vec<_>>()
        })
        .collect()
}

/// A laser log simulated in `world` read at `1 / truth.scale` (true metres) at `positions` (plan
/// metres), written in the log frame that `truth` maps onto the plan.
fn simulated_log(world: &World, truth: &PlanTransform) -> Vec<Scan> {
    let laser = LaserConfig { fov_deg: 360.0, max_range_m: 8.0, ..LaserConfig::default() };
    let stops: Vec<Pose2> =
        positions(world).iter().enumerate().map(|(k, p)| Pose2::new(p.x, p.y, 0.3 * k as f64)).collect();
    plantruth::simlog::simulated_log(world, &stops, truth, &laser, 9).unwrap_or_else(|e| panic!("{e}"))
}

/// The log's grid, and the alignment found, as a transform from the log frame.
fn aligned(world: &World, log: &[Scan], cfg: &AlignConfig) -> (PlanTransform, plantruth::align::Alignment) {
    let grid = build_grid(log, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let map = match &world.geometry {
        sonar_sim::world::Geometry::Raster(r) => r,
        _ => panic!("raster plan"),
    };
    let plan = plan_grid(map).unwrap_or_else(|e| panic!("{e}"));
    let a = align(&grid, &plan, cfg).unwrap_or_else(|e| panic!("{e}"));
    let origin = log[0].robot_in_fixed.position();
    (a.plan_from_log.after_translation(-origin), a)
}

fn worst_error_m(found: &PlanTransform, truth: &PlanTransform, log: &[Scan]) -> f64 {
    log.iter()
        .map(|s| (found.apply(s.robot_in_fixed.position()) - truth.apply(s.robot_in_fixed.position())).norm())
        .fold(0.0, f64::max)
}

#[test]
fn alignment_recovers_a_known_rigid_transform_of_a_plans_own_simulated_log() {
    let world = plan("Freiburg52_scan");
    let truth = PlanTransform {
        scale: 1.0,
        rotation_rad: 123f64.to_radians(),
        mirrored: false,
        translation_m: [14.0, 9.0],
    };
    let log = simulated_log(&world, &truth);
    assert!(log.len() >= 20, "{} scans", log.len());
    let (found, a) = aligned(&world, &log, &AlignConfig::default());
    let err = worst_error_m(&found, &truth, &log);
    assert!(err < 0.25, "worst position error {err} m: found {found:?}, truth {truth:?}");
    assert!((found.rotation_rad - truth.rotation_rad).abs().to_degrees() < 1.0, "{found:?}");
    assert!(!found.mirrored && found.scale == 1.0);
    assert!(a.evidence.residual_cells < 2.0, "residual {} cells", a.evidence.residual_cells);
    assert!(a.doubts(&Trust::default()).is_empty(), "{a:?}");
}

#[test]
fn alignment_recovers_a_mirrored_and_scaled_transform() {
    let world = plan("Freiburg52_scan");
    let truth = PlanTransform {
        scale: 1.1,
        rotation_rad: (-70f64).to_radians(),
        mirrored: true,
        translation_m: [20.0, 2.0],
    };
    let log = simulated_log(&world, &truth);
    let cfg = AlignConfig {
        scales: ScaleSearch { min: 0.95, max: 1.25, step: 0.03 },
        mirror: true,
        ..AlignConfig::default()
    };
    let (found, a) = aligned(&world, &log, &cfg);
    assert!(found.mirrored, "{found:?}");
    assert!((found.scale / truth.scale - 1.0).abs() < 0.01, "scale {} against {}", found.scale, truth.scale);
    let err = worst_error_m(&found, &truth, &log);
    assert!(err < 0.3, "worst position error {err} m: found {found:?}, truth {truth:?}");
    assert!(a.doubts(&Trust::default()).is_empty(), "{a:?}");
}

#[test]
fn a_log_aligned_to_the_wrong_building_is_flagged() {
    let truth = PlanTransform { scale: 1.0, rotation_rad: 0.4, mirrored: false, translation_m: [14.0, 9.0] };
    let log = simulated_log(&plan("Freiburg52_scan"), &truth);
    let (_, right) = aligned(&plan("Freiburg52_scan"), &log, &AlignConfig::default());
    let (_, wrong) = aligned(&plan("lab_c_scan"), &log, &AlignConfig::default());
    assert!(right.doubts(&Trust::default()).is_empty(), "right building: {right:?}");
    assert!(
        !wrong.doubts(&Trust::default()).is_empty(),
        "the wrong building passed: {wrong:?} (right: {right:?})"
    );
}

/// The plan of `world` as an evidence grid.
fn plan_of(world: &World) -> EvidenceGrid {
    match &world.geometry {
        sonar_sim::world::Geometry::Raster(r) => plan_grid(r).unwrap_or_else(|e| panic!("{e}")),
        _ => panic!("raster plan"),
    }
}

#[test]
fn the_margin_compares_the_runner_up_at_the_answers_level() {
    // The runner-up's score is the finest level's LPS at its pose (as the answer's is), not the coarse
    // level's: scoring that pose as a given transform gives the same number.
    let world = plan("Freiburg52_scan");
    let truth = PlanTransform { scale: 1.0, rotation_rad: 0.4, mirrored: false, translation_m: [14.0, 9.0] };
    let log = simulated_log(&world, &truth);
    let grid = build_grid(&log, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let plan = plan_of(&world);
    let cfg = AlignConfig::default();
    let a = align(&grid, &plan, &cfg).unwrap_or_else(|e| panic!("{e}"));
    let r = a.runner_up.unwrap_or_else(|| panic!("no runner-up: {a:?}"));
    let again = align_from(&grid, &plan, &cfg, Start::Given(r), &|_| {}).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again.score, a.runner_up_score, "{a:?}");
    let given = align_from(&grid, &plan, &cfg, Start::Given(a.plan_from_log), &|_| {})
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(given.score, a.score, "the answer scored as given: {given:?}");
    assert!((a.margin - (1.0 - a.runner_up_score / a.score)).abs() < 1e-12 && a.margin < 0.9, "{a:?}");
}

/// A plan of one open hall (`w` x `h` m floor, 0.1 m cells) with its outer walls drawn and the outside
/// unknown around it.
fn hall(w: f64, h: f64) -> EvidenceGrid {
    let g = GridGeometry {
        rows: (h * 10.0) as usize + 20,
        cols: (w * 10.0) as usize + 20,
        cell_size_m: 0.1,
        origin_m: [-1.0, -1.0],
    };
    let cells = (0..g.rows)
        .flat_map(|r| (0..g.cols).map(move |c| (r, c)))
        .map(|(r, c)| {
            let p = g.cell_center(r, c);
            let inside = p.x > 0.0 && p.x < w && p.y > 0.0 && p.y < h;
            let wall = !inside && p.x > -0.2 && p.x < w + 0.2 && p.y > -0.2 && p.y < h + 0.2;
            if wall {
                4.0
            } else if inside {
                -4.0
            } else {
                0.0
            }
        })
        .collect();
    EvidenceGrid::from_log_odds(g, cells).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn an_open_plan_does_not_explain_an_office_log() {
    // Free space over free space explains nothing: an office log fits an open hall's floor everywhere,
    // but its walls lie on the hall's floor.
    let world = plan("Freiburg52_scan");
    let truth = PlanTransform { scale: 1.0, rotation_rad: 0.0, mirrored: false, translation_m: [0.0, 0.0] };
    let log = simulated_log(&world, &truth);
    let grid = build_grid(&log, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let a = align(&grid, &hall(40.0, 25.0), &AlignConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(a.evidence.free > 0.9, "the hall's floor holds the log's free space: {a:?}");
    assert!(a.evidence.walls < 0.35, "{a:?}");
    let doubts = a.doubts(&Trust::default());
    assert!(doubts.iter().any(|d| d.starts_with("walls")), "{doubts:?}");
}

#[test]
fn the_outside_of_the_building_is_no_wall() {
    // A log of the same hall whose walls land half a metre outside the plan's floor, in the unknown
    // outside: half a metre from the nearest wall the plan draws (5 log cells), and no wall agrees.
    let plan = hall(10.0, 6.0);
    let g = GridGeometry { rows: 90, cols: 130, cell_size_m: 0.1, origin_m: [-1.5, -1.5] };
    let cells = (0..g.rows)
        .flat_map(|r| (0..g.cols).map(move |c| (r, c)))
        .map(|(r, c)| {
            let p = g.cell_center(r, c);
            let (dx, dy) = ((p.x - 5.0).abs() - 5.7, (p.y - 3.0).abs() - 3.7);
            if dx.max(dy).abs() < 0.05 {
                4.0
            } else {
                0.0
            }
        })
        .collect();
    let log = EvidenceGrid::from_log_odds(g, cells).unwrap_or_else(|e| panic!("{e}"));
    let e = evidence(&log, &plan, &PlanTransform::IDENTITY);
    assert!((4.0..=7.0).contains(&e.residual_cells), "{e:?}");
    assert_eq!(e.walls, 0.0, "{e:?}");
}

#[test]
fn a_guess_is_refined_near_where_it_is_and_one_off_the_plan_is_refused() {
    let world = plan("Freiburg52_scan");
    let truth = PlanTransform { scale: 1.0, rotation_rad: 2.0, mirrored: false, translation_m: [14.0, 9.0] };
    let log = simulated_log(&world, &truth);
    let grid = build_grid(&log, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let plan = plan_of(&world);
    let origin = log[0].robot_in_fixed.position();
    let rough =
        PlanTransform { rotation_rad: truth.rotation_rad + 0.08, translation_m: [15.2, 8.3], ..truth };
    let cfg = AlignConfig::default();
    let a = align_from(&grid, &plan, &cfg, Start::Guess(rough.after_translation(origin)), &|_| {})
        .unwrap_or_else(|e| panic!("{e}"));
    let found = a.plan_from_log.after_translation(-origin);
    let err = worst_error_m(&found, &truth, &log);
    assert!(err < 0.25, "worst position error {err} m: found {found:?}");
    assert!(a.doubts(&Trust::default()).is_empty(), "{a:?}");
    let off = PlanTransform { translation_m: [-50.0, 9.0], ..truth };
    let e = align_from(&grid, &plan, &cfg, Start::Guess(off), &|_| {}).err().map(|e| e.to_string());
    assert!(e.as_deref().is_some_and(|e| e.contains("outside the plan")), "{e:?}");
}
