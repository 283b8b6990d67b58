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

#[test]
fn furnished_plans_keep_the_bare_plans_rooms_and_take_free_floor() {
    for map in ["Freiburg79_scan.yaml", "lab_intel.yaml", "Freiburg52_scan.yaml", "lab_c_scan.yaml"] {
        let bare = load_map_world(&data(map), None).unwrap_or_else(|e| panic!("{map}: {e}"));
        let name = format!("furnished:{}", data(map).display());
        let furnished = sonar_sim::world_by_name(&name, None).unwrap_or_else(|e| panic!("{map}: {e}"));
        assert!(furnished.name.ends_with("(furnished)"), "{}", furnished.name);
        let names = |w: &sonar_sim::World| w.places.iter().map(|p| p.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&furnished), names(&bare), "{map}: the bare plan's rooms");
        // Furniture is drawn grey or black: either way it is no longer free floor (rays and the robot stop
        // at every cell that is not free).
        let free = |w: &sonar_sim::World| {
            let Geometry::Raster(r) = &w.geometry else { panic!("{map} is not a raster") };
            let (lo, hi) = r.bounds();
            let n = |a: f64, b: f64| ((b - a) / r.resolution_m()).round() as i64;
            let (cols, rows) = (n(lo.x, hi.x), n(lo.y, hi.y));
            (0..rows)
                .flat_map(|y| (0..cols).map(move |x| (x, y)))
                .filter(|&(x, y)| r.cell(x, y) == Some(false))
                .count()
        };
        let (b, f) = (free(&bare), free(&furnished));
        assert!(f + b / 200 < b, "{map}: furniture takes free floor ({b} free cells bare, {f} furnished)");
    }
    assert!(sonar_sim::world_by_name("furnished:office", None).is_err());
}

#[test]
fn a_furnished_plan_without_its_image_or_of_another_size_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let write = |name: &str, text: &str| {
        std::fs::write(dir.path().join(name), text).unwrap_or_else(|e| panic!("{e}"))
    };
    write("plan.yaml", "image: plan.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n");
    write("plan.pgm", "P2\n3 2\n255\n0 255 0\n0 255 0\n");
    let name = format!("furnished:{}", dir.path().join("plan.yaml").display());
    let err = |name: &str| match sonar_sim::world_by_name(name, None) {
        Ok(w) => panic!("{name} loaded ({}) where it must be refused", w.name),
        Err(e) => e.to_string(),
    };
    assert!(err(&name).contains("plan_furnitures.png"), "{}", err(&name));
    write("plan_furnitures.png", "P2\n2 2\n255\n0 255\n0 255\n");
    assert!(err(&name).contains("furnished image is 2 x 2 but the plan's image is 3 x 2"), "{}", err(&name));
    write("plan_furnitures.png", "P2\n3 2\n255\n0 0 0\n0 255 0\n");
    let w = sonar_sim::world_by_name(&name, None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(w.name, "plan (furnished)");
}
