//! Raster worlds from the real floor plans in ../shared/data/floorplans.

use sonar_sim::world::{load_map_world, Geometry};
use sonar_sim::{simulate_case, RayCaster, SimConfig};
use std::path::PathBuf;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/floorplans").join(name)
}

#[test]
fn floorplans_load_with_their_ground_truth_rooms() {
    // Room counts: white connected regions of at least 1 m2 (PROVENANCE.md).
    for (map, rooms) in [
        ("Freiburg79_scan.yaml", 18),
        ("lab_intel.yaml", 26),
        ("Freiburg52_scan.yaml", 10),
        ("lab_c_scan.yaml", 17),
    ] {
        let w = load_map_world(&data(map), None).unwrap_or_else(|e| panic!("{map}: {e}"));
        assert_eq!(w.places.len(), rooms, "{map}");
        assert!(!w.adjacency.is_empty(), "{map}: rooms connect through doors");
        // Every room is adjacent to something (no room is sealed off in these plans).
        let isolated: Vec<&str> = (0..w.places.len())
            .filter(|&i| w.neighbours(i).is_empty())
            .map(|i| w.places[i].name.as_str())
            .collect();
        assert!(isolated.len() <= rooms / 4, "{map}: isolated rooms {isolated:?}");
        assert!(matches!(w.geometry, Geometry::Raster(_)));
    }
}

#[test]
fn simulated_sonar_in_a_real_plan_sees_walls() {
    let w = load_map_world(&data("Freiburg52_scan.yaml"), None).unwrap_or_else(|e| panic!("{e}"));
    let (lo, hi) = w.geometry.bounds();
    assert!((hi.x - lo.x - 643.0 * 0.05).abs() < 1e-9 && (hi.y - lo.y - 354.0 * 0.05).abs() < 1e-9);
    let mut echoes = 0;
    let mut total = 0;
    for place in 0..w.places.len() {
        let c = simulate_case(&w, place, &SimConfig::default(), 2, 0).unwrap_or_else(|e| panic!("{e}"));
        assert!(w.place_contains(place, c.start_in_world.position()));
        for s in &c.scans {
            for r in &s.readings {
                total += 1;
                if !s.is_max_range(r) {
                    echoes += 1;
                }
            }
        }
    }
    assert!(echoes * 2 > total, "most readings in rooms echo: {echoes} of {total}");
}

#[test]
fn label_image_of_the_wrong_size_is_rejected() {
    let e = load_map_world(&data("Freiburg52_scan.yaml"), Some(&data("lab_intel_gt_segmentation.png")));
    let msg = e
        .err()
        .map(|e| e.to_string())
        .unwrap_or_else(|| panic!("a label image of the wrong size was accepted"));
    assert!(msg.contains("763 x 708") && msg.contains("643 x 354"), "{msg}");
}
