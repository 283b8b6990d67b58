//! The alignment acceptance set: every log against every plan, aligned with the broad search a user
//! runs on a plan of unknown scale and handedness (`--scale-search 0.6..1.5 --mirror`), and the trust
//! decision of [`Trust::default`] as a confusion table.
//!
//! Logs: the two shared real logs (Intel on lab_intel, Freiburg 079 on Freiburg79_scan; their transforms
//! as found by `placelearn align`, checked by eye on the overlay, are the truth), and laser logs simulated
//! along random routes in each shared plan drawn *with its furniture* (the `_furnitures` image), in three
//! variants: a turned log, a log whose plan's stated scale is 4% off, and a mirrored log 3% off. Each is
//! aligned to the four bare plans. A right pair counts as accepted only when the pose is right too (the
//! log's stops within 1 m of where they are).
//!
//! ```text
//! cargo run --release -p plantruth --example alignment_acceptance [SHARED_DATA_DIR]
//! ```
//! (about three minutes on two cores; SHARED_DATA_DIR defaults to the workspace's ../shared/data.)
#![allow(clippy::print_stdout, clippy::unwrap_used, clippy::expect_used)]

use evgrid::{build_grid, GridConfig};
use plantruth::align::{align_from, plan_grid, AlignConfig, PlanTransform, ScaleSearch, Start, Trust};
use plantruth::simlog::{route, simulated_log, Route};
use sensorlog::Scan;
use sonar_sim::{LaserConfig, World};
use std::path::{Path, PathBuf};

const PLANS: [&str; 4] = ["Freiburg52_scan", "Freiburg79_scan", "lab_c_scan", "lab_intel"];

struct Log {
    name: String,
    plan: &'static str,
    scans: Vec<Scan>,
    /// From the log's fixed frame to its plan.
    truth: PlanTransform,
}

fn world(dir: &Path, stem: &str, furniture: bool) -> World {
    let plans = dir.join("floorplans");
    let yaml = plans.join(format!("{stem}.yaml"));
    if !furniture {
        return sonar_sim::world_by_name(&yaml.to_string_lossy(), None).unwrap_or_else(|e| panic!("{e}"));
    }
    // The same plan description with the furniture image, and the bare plan's rooms.
    let text = std::fs::read_to_string(&yaml).unwrap_or_else(|e| panic!("{}: {e}", yaml.display()));
    let image = plans.join(format!("{stem}_furnitures.png"));
    let text = text
        .lines()
        .map(|l| if l.starts_with("image:") { format!("image: {}", image.display()) } else { l.to_string() })
        .collect::<Vec<_>>()
        .join("\n");
    let tmp = std::env::temp_dir().join(format!("placelearn-acceptance-{}-{stem}.yaml", std::process::id()));
    std::fs::write(&tmp, text).unwrap_or_else(|e| panic!("{e}"));
    let labels = plans.join(format!("{stem}_gt_segmentation.png"));
    let w = sonar_sim::world_by_name(&tmp.to_string_lossy(), Some(&labels)).unwrap_or_else(|e| panic!("{e}"));
    let _ = std::fs::remove_file(&tmp);
    w
}

fn real(dir: &Path, file: &str, plan: &'static str, truth: PlanTransform) -> Log {
    let path = dir.join("carmen").join(file);
    let bytes = sensorlog::input::read_file(&path, sensorlog::input::Limit::CarmenLog)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let log = sensorlog::carmen::parse_carmen(&bytes, None).unwrap_or_else(|e| panic!("{e}"));
    Log { name: file.trim_end_matches("-corrected.log.gz").to_string(), plan, scans: log.scans, truth }
}

fn simulated(dir: &Path, plan: &'static str, k: u64, variant: &str) -> Log {
    let w = world(dir, plan, true);
    let stops =
        route(&w, &Route { rooms: 20, stops_per_room: 4, seed: 100 + k }).unwrap_or_else(|e| panic!("{e}"));
    let turn = (37.0 + 71.0 * k as f64).to_radians();
    let (scale, mirrored) = match variant {
        "turned" => (1.0, false),
        "scale 4% off" => (0.96, false),
        _ => (1.03, true),
    };
    let truth = PlanTransform { scale, rotation_rad: turn, mirrored, translation_m: [3.0 + k as f64, -2.0] };
    let laser = LaserConfig { fov_deg: 180.0, max_range_m: 25.0, ..LaserConfig::default() };
    let scans = simulated_log(&w, &stops, &truth, &laser, k).unwrap_or_else(|e| panic!("{e}"));
    Log { name: format!("sim {plan} {variant}"), plan, scans, truth }
}

fn main() {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    let deg = |d: f64| d.to_radians();
    let mut logs = vec![
        real(
            &dir,
            "intel-corrected.log.gz",
            "lab_intel",
            PlanTransform {
                scale: 1.1667,
                rotation_rad: deg(-88.25),
                mirrored: true,
                translation_m: [8.641, 22.499],
            },
        ),
        real(
            &dir,
            "freiburg-079-corrected.log.gz",
            "Freiburg79_scan",
            PlanTransform {
                scale: 0.8872,
                rotation_rad: deg(4.375),
                mirrored: false,
                translation_m: [25.099, 11.701],
            },
        ),
    ];
    for (k, plan) in PLANS.iter().enumerate() {
        for (v, variant) in ["turned", "scale 4% off", "mirrored 3% off"].iter().enumerate() {
            logs.push(simulated(&dir, plan, (3 * k + v) as u64, variant));
        }
    }
    let plans: Vec<(&str, evgrid::EvidenceGrid)> = PLANS
        .iter()
        .map(|&stem| {
            let w = world(&dir, stem, false);
            let map = match &w.geometry {
                sonar_sim::world::Geometry::Raster(r) => r,
                _ => unreachable!("a map_server plan is a raster"),
            };
            (stem, plan_grid(map).unwrap_or_else(|e| panic!("{e}")))
        })
        .collect();
    let cfg = AlignConfig {
        scales: ScaleSearch { min: 0.6, max: 1.5, step: 0.03 },
        mirror: true,
        ..AlignConfig::default()
    };
    let trust = Trust::default();
    println!("| log | plan | right pair | walls | free | margin | plan walls | residual (cells) | pose error (m) | decision | s |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut counts = Counts::default();
    for log in &logs {
        let grid = build_grid(&log.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let origin = evgrid::start_in_fixed(&log.scans[0]).position();
        for (stem, plan) in &plans {
            let started = std::time::Instant::now();
            let a = align_from(&grid, plan, &cfg, Start::Search, &|_| {}).unwrap_or_else(|e| panic!("{e}"));
            let secs = started.elapsed().as_secs_f64();
            let found = a.plan_from_log.after_translation(-origin);
            let right = *stem == log.plan;
            let error = log
                .scans
                .iter()
                .map(|s| {
                    (found.apply(s.robot_in_fixed.position()) - log.truth.apply(s.robot_in_fixed.position()))
                        .norm()
                })
                .fold(0.0, f64::max);
            let doubts = a.doubts(&trust);
            let accepted = doubts.is_empty();
            let cell = match (right, accepted) {
                (true, true) if error < 1.0 => &mut counts.right_accepted,
                (true, true) => &mut counts.right_wrong_pose,
                (true, false) => &mut counts.right_refused,
                (false, true) => &mut counts.wrong_accepted,
                (false, false) => &mut counts.wrong_refused,
            };
            *cell += 1;
            let e = &a.evidence;
            println!(
                "| {} | {stem} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} | {} | {} | {secs:.1} |",
                log.name,
                if right { "yes" } else { "no" },
                e.walls,
                e.free,
                a.margin,
                e.plan_walls,
                e.residual_cells,
                if right { format!("{error:.2}") } else { "-".into() },
                if accepted {
                    "accepted".to_string()
                } else {
                    format!(
                        "refused: {}",
                        doubts
                            .iter()
                            .map(|d| d.split(|c: char| c.is_ascii_digit()).next().unwrap_or("").trim())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                },
            );
        }
    }
    let c = &counts;
    println!();
    println!("| | right pairs | wrong pairs |");
    println!("| --- | --- | --- |");
    println!(
        "| accepted | {} (and {} with a wrong pose) | {} |",
        c.right_accepted, c.right_wrong_pose, c.wrong_accepted
    );
    println!("| refused | {} | {} |", c.right_refused, c.wrong_refused);
}

#[derive(Default)]
struct Counts {
    right_accepted: usize,
    right_wrong_pose: usize,
    right_refused: usize,
    wrong_accepted: usize,
    wrong_refused: usize,
}
