//! Every parser of this crate on mutated valid input: errors, never panics (cargo fuzz needs a nightly
//! toolchain this project cannot fetch; these property tests stand in for it).

use proptest::prelude::*;
use sonar_sim::carmen::parse_carmen;
use sonar_sim::log::{read_log, write_log_bytes};
use sonar_sim::world::MapYaml;
use sonar_sim::{office, simulate_case, SimConfig};
use std::path::Path;

fn mutate(mut b: Vec<u8>, ops: &[(u8, usize, u8)]) -> Vec<u8> {
    for &(op, at, v) in ops {
        if b.is_empty() {
            b.push(v);
            continue;
        }
        let i = at % b.len();
        match op % 4 {
            0 => b[i] ^= 1 << (v % 8),
            1 => b.truncate(i),
            2 => b.insert(i, v),
            _ => b[i] = v,
        }
    }
    b
}

fn sonar_log() -> Vec<u8> {
    let case = simulate_case(&office(), 0, &SimConfig::default(), 1, 0).unwrap_or_else(|e| panic!("{e}"));
    write_log_bytes(&case.scans[..3], Default::default()).unwrap_or_else(|e| panic!("{e}"))
}

const CARMEN: &str =
    "ODOM 0 0 0 0 0 0 0.5 h 0.5\nFLASER 3 1.0 2.0 90.0 1.5 -2.0 0.25 1.5 -2.0 0.25 1.0 h 1.0\n";
const YAML: &str = "image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn mcap_logs(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..6)) {
        let b = mutate(sonar_log(), &ops);
        let _ = read_log(&b);
    }

    #[test]
    fn carmen_logs(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)) {
        let _ = parse_carmen(&mutate(CARMEN.as_bytes().to_vec(), &ops), 80.0);
    }

    #[test]
    fn map_yaml(ops in prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)) {
        let b = mutate(YAML.as_bytes().to_vec(), &ops);
        let _ = MapYaml::parse(&String::from_utf8_lossy(&b), Path::new("m.yaml"));
    }
}

#[test]
fn images_in_the_real_plans_survive_mutation() {
    // PNG and PGM decoding through the map loader, on mutated copies of a real plan.
    let dir = std::env::temp_dir().join(format!("sonar-sim-mut-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_default();
    let src =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/floorplans/Freiburg52_scan.png");
    let png = std::fs::read(src).unwrap_or_default();
    let mut pgm = b"P5\n4 3\n255\n".to_vec();
    pgm.extend_from_slice(&[0, 255, 255, 0, 255, 128, 128, 255, 0, 0, 0, 255]);
    std::fs::write(dir.join("m.yaml"), YAML).unwrap_or_default();
    let mut x = 12345u64;
    for k in 0..300 {
        let base = if k % 2 == 0 { &png } else { &pgm };
        let mut ops = Vec::new();
        for _ in 0..(1 + k % 4) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ops.push(((x % 4) as u8, (x >> 8) as usize, (x >> 40) as u8));
        }
        std::fs::write(dir.join("m.png"), mutate(base.clone(), &ops)).unwrap_or_default();
        let _ = sonar_sim::world::load_map_world(&dir.join("m.yaml"), None);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
