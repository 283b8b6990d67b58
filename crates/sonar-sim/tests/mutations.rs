//! The map loader on mutated copies of a real plan's image and of a small PGM: a world, or an error of
//! one clear line naming the file, never a panic (the byte-level parsers are `sensorlog`'s, tested there).

#[path = "../../../tests/support/mutate.rs"]
mod support;

use proptest::prelude::*;
use proptest::strategy::ValueTree;
use std::path::Path;
use support::{assert_one_line, mutate};

const YAML: &str = "image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

#[test]
fn map_worlds_from_mutated_images() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let src =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/floorplans/Freiburg52_scan.png");
    let png = std::fs::read(&src)
        .unwrap_or_else(|e| panic!("{}: {e} (the shared data is required)", src.display()));
    let mut pgm = b"P5\n4 3\n255\n".to_vec();
    pgm.extend_from_slice(&[0, 255, 255, 0, 255, 128, 128, 255, 0, 0, 0, 255]);
    std::fs::write(dir.path().join("m.yaml"), YAML).unwrap_or_else(|e| panic!("{e}"));
    let image = dir.path().join("m.png");
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..5);
    let (mut loaded, mut refused) = (0, 0);
    for k in 0..200 {
        let base = if k % 2 == 0 { &png } else { &pgm };
        let ops = strategy.new_tree(&mut runner).unwrap_or_else(|e| panic!("{e}")).current();
        std::fs::write(&image, mutate(base.clone(), &ops)).unwrap_or_else(|e| panic!("{e}"));
        match sonar_sim::world::load_map_world(&dir.path().join("m.yaml"), None) {
            Ok(w) => {
                loaded += 1;
                let (lo, hi) = sonar_sim::RayCaster::bounds(&w.geometry);
                assert!(hi.x > lo.x && hi.y > lo.y);
            }
            Err(e) => {
                refused += 1;
                assert_one_line(&e.to_string(), &format!("image {}: ", image.display()));
            }
        }
    }
    // Both outcomes happen: the mutations are neither all harmless nor all fatal.
    assert!(loaded > 0 && refused > 0, "loaded {loaded}, refused {refused}");
}
