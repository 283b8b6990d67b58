//! Aligning a log to its plan, and labelling it, on logs simulated in the shared plans (read from
//! ../shared/data; the tests fail when they are missing).

use evgrid::{build_grid, GridConfig};
use plantruth::align::{
    align, plan_grid, AlignConfig, PlanTransform, ScaleSearch, MIN_AGREEMENT, MIN_MARGIN,
};
use sensorlog::{Pose2, Scan, Vec2};
use sonar_sim::{fire_laser, LaserConfig, World};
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
/// metres), written in the log frame that `truth` maps onto the plan: poses and, when mirrored, the
/// beams' directions reflected.
fn simulated_log(world: &World, truth: &PlanTransform) -> Vec<Scan> {
    let true_world = world.scaled(1.0 / truth.scale).unwrap_or_else(|e| panic!("{e}"));
    let laser = LaserConfig { fov_deg: 360.0, max_range_m: 8.0, ..LaserConfig::default() };
    let mut rng = sonar_sim::strategy::case_rng(9, 0, 1);
    positions(world)
        .iter()
        .enumerate()
        .map(|(k, p)| {
            // The pose in the plan's true frame, and the same pose in the log frame.
            let heading_true = 0.3 * k as f64;
            let at_true = Pose2::new(p.x / truth.scale, p.y / truth.scale, heading_true);
            let t = Vec2::new(truth.translation_m[0], truth.translation_m[1]);
            let q = (*p - t) * (1.0 / truth.scale);
            let q = q.rotated(-truth.rotation_rad);
            let (q, heading_log) = if truth.mirrored {
                (Vec2::new(q.x, -q.y), -(heading_true - truth.rotation_rad))
            } else {
                (q, heading_true - truth.rotation_rad)
            };
            let mut s = fire_laser(
                &true_world.geometry,
                &laser,
                at_true,
                Pose2::new(q.x, q.y, heading_log),
                k as u64,
                &mut rng,
            );
            if truth.mirrored {
                for r in &mut s.readings {
                    let m = r.sensor_in_robot;
                    r.sensor_in_robot = Pose2::new(m.x_m, -m.y_m, -m.heading_rad);
                }
            }
            s
        })
        .collect()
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
    assert!(a.residual_cells < 2.0, "residual {} cells", a.residual_cells);
    assert!(a.margin >= MIN_MARGIN && a.agreement >= MIN_AGREEMENT, "{a:?}");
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
    assert!(a.margin >= MIN_MARGIN && a.agreement >= MIN_AGREEMENT, "{a:?}");
}

#[test]
fn a_log_aligned_to_the_wrong_building_is_flagged() {
    let truth = PlanTransform { scale: 1.0, rotation_rad: 0.4, mirrored: false, translation_m: [14.0, 9.0] };
    let log = simulated_log(&plan("Freiburg52_scan"), &truth);
    let (_, right) = aligned(&plan("Freiburg52_scan"), &log, &AlignConfig::default());
    let (_, wrong) = aligned(&plan("lab_c_scan"), &log, &AlignConfig::default());
    assert!(right.margin >= MIN_MARGIN && right.agreement >= MIN_AGREEMENT, "right building: {right:?}");
    assert!(
        wrong.margin < MIN_MARGIN || wrong.agreement < MIN_AGREEMENT,
        "the wrong building passed: {wrong:?} (right: {right:?})"
    );
}
