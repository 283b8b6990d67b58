//! Library bytes and grid files on mutated valid input: errors, never panics, and a library that loads
//! after a mutation is one whose checksum still matched (so only the trailing bytes changed).

#[path = "../../../tests/support/mutate.rs"]
mod support;

use evgrid::{EvidenceGrid, GridGeometry};
use placelib::PlaceLibrary;
use proptest::prelude::*;
use support::{assert_one_line, mutate};

fn lib_bytes() -> Vec<u8> {
    let g = GridGeometry { rows: 4, cols: 5, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    let mut lib = PlaceLibrary::new();
    for (i, p) in ["a", "b", "a"].iter().enumerate() {
        let v: Vec<f64> = (0..20).map(|k| ((k + i) % 3) as f64 * 0.4 + 0.1).collect();
        let grid = EvidenceGrid::from_probabilities(g, &v).unwrap_or_else(|e| panic!("{e}"));
        lib.insert(p, grid, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    }
    lib.to_bytes()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn library_bytes(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..5)) {
        let good = lib_bytes();
        let b = mutate(good.clone(), &ops);
        match PlaceLibrary::from_bytes(&b) {
            // Only a mutation that leaves the bytes as they were can load.
            Ok(l) => prop_assert_eq!(l.to_bytes(), good),
            Err(e) => assert_one_line(&e.to_string(), ""),
        }
    }

    #[test]
    fn grid_files(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..5), json in any::<bool>()) {
        let g = GridGeometry { rows: 3, cols: 2, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
        let grid = EvidenceGrid::from_probabilities(g, &[0.5, 0.1, 0.9, 0.3, 0.7, 0.5]).unwrap_or_else(|e| panic!("{e}"));
        let base = if json { evgrid::io::to_json(&grid, &Default::default()).into_bytes() } else { evgrid::io::to_binary(&grid) };
        match evgrid::io::from_bytes(&mutate(base, &ops)) {
            Ok((g2, _)) => {
                prop_assert_eq!(g2.probabilities().len(), g2.rows() * g2.cols());
                prop_assert!(g2.probabilities().iter().all(|p| (0.0..=1.0).contains(p)));
            }
            Err(e) => assert_one_line(&e.to_string(), ""),
        }
    }
}
