//! The README's own-building commands in order, on laser logs simulated along random routes through a
//! shared plan drawn with its furniture (the log a robot would record; the bare plan is what a user
//! has): align, label, cases, train --manifest, recognize --tour. The room answers along a second route
//! are checked against the rooms it went through.

use crate::common::{fails, ok, shared};
use plantruth::align::PlanTransform;
use plantruth::simlog::{route, simulated_log, Route};
use sensorlog::bag::{write_log_with_odometry, LogOptions};
use sensorlog::{Pose2, Provenance};
use sonar_sim::{LaserConfig, World};
use std::path::Path;

/// The plan `stem` drawn with its furniture, with the bare plan's rooms.
fn furnished(dir: &Path, stem: &str) -> World {
    let plans = shared("data/floorplans");
    let yaml = plans.join(format!("{stem}.yaml"));
    let text = std::fs::read_to_string(&yaml).unwrap_or_else(|e| panic!("{}: {e}", yaml.display()));
    let image = plans.join(format!("{stem}_furnitures.png"));
    let text: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("image:") { format!("image: {}", image.display()) } else { l.to_string() })
        .collect();
    let tmp = dir.join(format!("{stem}_furnished.yaml"));
    std::fs::write(&tmp, text.join("\n")).unwrap_or_else(|e| panic!("{e}"));
    let labels = plans.join(format!("{stem}_gt_segmentation.png"));
    sonar_sim::world_by_name(&tmp.to_string_lossy(), Some(&labels)).unwrap_or_else(|e| panic!("{e}"))
}

/// A laser log of a route through `world` (the robot turning on the spot at each stop, six scans a
/// stop), recorded in a `map` frame that `truth` maps onto the plan, as an MCAP bag.
fn route_log(world: &World, rooms: usize, seed: u64, truth: &PlanTransform, out: &Path) {
    let stops = route(world, &Route { rooms, stops_per_room: 2, seed }).unwrap_or_else(|e| panic!("{e}"));
    let spins: Vec<Pose2> = stops
        .iter()
        .flat_map(|p| (0..6).map(move |k| Pose2::new(p.x_m, p.y_m, p.heading_rad + k as f64 * 1.05)))
        .collect();
    let laser = LaserConfig { fov_deg: 180.0, max_range_m: 25.0, ..LaserConfig::default() };
    let scans = simulated_log(world, &spins, truth, &laser, seed).unwrap_or_else(|e| panic!("{e}"));
    let options = LogOptions { fixed_frame: "map".into(), ..LogOptions::default() };
    let bytes =
        write_log_with_odometry(&scans, &[], &Provenance::new(), &options).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(out, bytes).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn the_readme_own_building_commands_recognise_the_rooms_of_a_second_route() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let stem = "Freiburg52_scan";
    let world = furnished(dir.path(), stem);
    let plan = shared(&format!("data/floorplans/{stem}.yaml")).to_string_lossy().into_owned();
    let truth = PlanTransform { scale: 1.0, rotation_rad: 0.4, mirrored: false, translation_m: [3.0, -2.0] };
    // The first route trains the library, the second is recognised.
    let mut stay = String::new();
    for (name, rooms, seed) in [("first", 30, 1), ("second", 10, 2)] {
        let log = d(&format!("{name}.mcap"));
        route_log(&world, rooms, seed, &truth, Path::new(&log));
        let align = d(&format!("{name}-align.json"));
        ok(&["align", &log, "--world", &plan, "--out", &align]);
        let segments = d(&format!("{name}-segments.json"));
        ok(&["label", &log, "--alignment", &align, "--out", &segments]);
        let o = ok(&["cases", &log, "--segments", &segments, "--out", &d(name)]);
        // The training route's share of successive cases in one room, as the filter's stay.
        if name == "first" {
            let text = String::from_utf8_lossy(&o.stdout).into_owned();
            stay = text
                .split("--stay ")
                .nth(1)
                .map(|t| t.trim().trim_end_matches(')').to_string())
                .unwrap_or_else(|| panic!("cases names no stay: {text}"));
            assert!(stay.parse::<f64>().is_ok_and(|v| (0.0..1.0).contains(&v)), "{text}");
        }
    }
    // A segments file of another log is refused, nothing written.
    fails(
        &["cases", &d("first.mcap"), "--segments", &d("second-segments.json"), "--out", &d("mixed")],
        &["made", "for", "log"],
    );
    assert!(!dir.path().join("mixed").exists());
    // Manifests that do not say what they must: refused, and no library is left behind.
    let manifest_text =
        std::fs::read_to_string(dir.path().join("first/manifest.json")).unwrap_or_else(|e| panic!("{e}"));
    let first_grid = "\"grid\": \"case-0000.grid.json\"";
    assert!(manifest_text.contains(first_grid), "{manifest_text}");
    let doctored = [
        (
            manifest_text.replacen(first_grid, "\"grid\": \"../first.mcap\"", 1),
            "not a file of the manifest's folder",
        ),
        (manifest_text.replacen(first_grid, "\"grid\": \"case-0001.grid.json\"", 1), "twice"),
        (manifest_text.replacen("\"version\": 1", "\"version\": 2", 1), "version 2"),
        (manifest_text.replacen("\"place\": \"", "\"place\": \"x", 1), "but the grid says it shows"),
    ];
    for (k, (text, says)) in doctored.iter().enumerate() {
        let m = dir.path().join(format!("first/doctored-{k}.json"));
        std::fs::write(&m, text).unwrap_or_else(|e| panic!("{e}"));
        let lib = d(&format!("doctored-{k}.placedb"));
        fails(
            &["train", "--library", &lib, "--manifest", &m.to_string_lossy()],
            &says.split(' ').collect::<Vec<_>>(),
        );
        assert!(!Path::new(&lib).exists(), "{says}: a refused train leaves no library");
    }
    // A second run into the same folder takes away what the first left (a case it no longer makes).
    std::fs::write(dir.path().join("first/case-9999.grid.json"), "{}").unwrap_or_else(|e| panic!("{e}"));
    ok(&["cases", &d("first.mcap"), "--segments", &d("first-segments.json"), "--out", &d("first")]);
    assert!(!dir.path().join("first/case-9999.grid.json").exists());
    let lib = d("lib.placedb");
    ok(&["train", "--library", &lib, "--manifest", &d("first/manifest.json")]);
    let tour = d("second/tour.txt");
    let manifest: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("second/manifest.json")).unwrap_or_else(|e| panic!("{e}")),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let truth_rooms: Vec<String> = manifest["cases"]
        .as_array()
        .unwrap_or_else(|| panic!("no cases in {manifest}"))
        .iter()
        .map(|c| c["place"].as_str().unwrap_or_else(|| panic!("a case without a place: {c}")).to_string())
        .collect();
    // The README's route, with the stay that follows the distance moved (the default) and with the
    // training route's share that `cases` printed (`--stay`).
    for stay_arg in [None, Some(stay.as_str())] {
        let mut args = vec![
            "recognize",
            "--library",
            &lib,
            "--tour",
            "--queries",
            &tour,
            "--doors-from",
            &plan,
            "--json",
        ];
        if let Some(s) = stay_arg {
            args.extend(["--stay", s]);
        }
        let o = ok(&args);
        let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
            .collect();
        assert_eq!(lines.len(), truth_rooms.len(), "one answer a case of the second route");
        assert!(
            lines.iter().all(|l| l["odometry"] == true),
            "cases carry their poses: the filter uses odometry"
        );
        let right = |key: &dyn Fn(&serde_json::Value) -> String| {
            lines.iter().zip(&truth_rooms).filter(|(l, t)| key(l) == **t).count() as f64 / lines.len() as f64
        };
        let place = |v: &serde_json::Value| {
            v.as_str().unwrap_or_else(|| panic!("an answer without a place: {v}")).to_string()
        };
        let filtered = right(&|l| place(&l["place"]));
        let sensing = right(&|l| place(&l["sensing"]["place"]));
        let how = stay_arg.map_or("stay from odometry".to_string(), |s| format!("--stay {s}"));
        eprintln!("{} cases, {how}: filtered {filtered:.2}, sensing alone {sensing:.2}", lines.len());
        assert!(filtered >= 0.7, "{how}: filtered {filtered:.2}, sensing alone {sensing:.2}");
    }
}
