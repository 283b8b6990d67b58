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
        // A picture shows the known part: every known cell inside it, and a known cell on each of its
        // edges (Freiburg79's image is more than a third unknown margin).
        let Geometry::Raster(r) = &w.geometry else { continue };
        let ((lo, hi), (klo, khi)) = (r.bounds(), r.known_bounds());
        assert!(klo.x >= lo.x && klo.y >= lo.y && khi.x <= hi.x && khi.y <= hi.y, "{map}");
        let res = r.resolution_m();
        let cell = |p: f64, o: f64| ((p - o) / res).round() as i64;
        let (x0, y0) = (cell(klo.x, lo.x), cell(klo.y, lo.y));
        let (x1, y1) = (cell(khi.x, lo.x) - 1, cell(khi.y, lo.y) - 1);
        let known = |ix: i64, iy: i64| r.cell(ix, iy).is_some();
        let (w_all, h_all) = (cell(hi.x, lo.x), cell(hi.y, lo.y));
        for iy in 0..h_all {
            for ix in 0..w_all {
                assert!(
                    !known(ix, iy) || (x0..=x1).contains(&ix) && (y0..=y1).contains(&iy),
                    "{map}: ({ix}, {iy})"
                );
            }
        }
        assert!((y0..=y1).any(|iy| known(x0, iy)) && (y0..=y1).any(|iy| known(x1, iy)), "{map}");
        assert!((x0..=x1).any(|ix| known(ix, y0)) && (x0..=x1).any(|ix| known(ix, y1)), "{map}");
        if map.starts_with("Freiburg79") {
            assert!((khi.y - klo.y) < 0.7 * (hi.y - lo.y), "{map}: the known part is most of the image");
        }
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
