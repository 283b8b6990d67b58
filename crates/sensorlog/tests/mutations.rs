//! Every parser of this crate on mutated valid input: an error of one clear line or a value that keeps
//! the parser's guarantees, never a panic (cargo fuzz needs a nightly toolchain this project cannot fetch;
//! these property tests stand in for it).

#[path = "../../../tests/support/mutate.rs"]
mod support;

use proptest::prelude::*;
use proptest::strategy::ValueTree;
use sensorlog::bag::{read_log, write_log_bytes};
use sensorlog::carmen::parse_carmen;
use sensorlog::map_server::{read_grey_image, MapYaml, MAX_IMAGE_SIDE};
use sensorlog::{Pose2, RangeReading, Scan, SensorKind};
use std::path::Path;
use support::{assert_one_line, mutate};

fn sonar_log() -> Vec<u8> {
    let scans: Vec<Scan> = (0..3)
        .map(|k| Scan {
            stamp_ns: 1_000_000 * k,
            robot_in_fixed: Pose2::new(0.0, 0.0, (k as f64).to_radians()),
            kind: SensorKind::Sonar,
            half_width_rad: 12.5f64.to_radians(),
            min_range_m: 0.15,
            max_range_m: 6.477,
            readings: (0..16)
                .map(|i| RangeReading {
                    sensor_in_robot: Pose2::new(0.225, 0.0, i as f64 * 22.5f64.to_radians()),
                    range_m: 1.0 + 0.1 * i as f64,
                })
                .collect(),
        })
        .collect();
    write_log_bytes(&scans, &Default::default()).unwrap_or_else(|e| panic!("{e}"))
}

const CARMEN: &str =
    "ODOM 0 0 0 0 0 0 0.5 h 0.5\nFLASER 3 1.0 2.0 90.0 1.5 -2.0 0.25 1.5 -2.0 0.25 1.0 h 1.0\n";
const YAML: &str = "image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
const PGM: &[u8] = b"P5\n4 3\n255\n\x00\xff\xff\x00\xff\x80\x80\xff\x00\x00\x00\xff";

fn ops() -> impl Strategy<Value = Vec<(u8, usize, u8)>> {
    prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn mcap_logs(ops in ops()) {
        match read_log(&mutate(sonar_log(), &ops)) {
            Ok(log) => {
                for s in &log.scans {
                    prop_assert!(s.robot_in_fixed.x_m.is_finite() && s.robot_in_fixed.y_m.is_finite() && s.robot_in_fixed.heading_rad.is_finite());
                    prop_assert!(s.min_range_m >= 0.0 && s.max_range_m > s.min_range_m);
                    for r in &s.readings {
                        prop_assert!(r.range_m >= s.min_range_m && r.range_m <= s.max_range_m, "{r:?}");
                    }
                }
            }
            Err(e) => assert_one_line(&e.to_string(), ""),
        }
    }

    #[test]
    fn carmen_logs(ops in ops()) {
        match parse_carmen(&mutate(CARMEN.as_bytes().to_vec(), &ops), Some(80.0)) {
            Ok(log) => {
                prop_assert!(!log.scans.is_empty());
                prop_assert!(log.scans.windows(2).all(|w| w[0].stamp_ns <= w[1].stamp_ns));
                for s in &log.scans {
                    prop_assert!(s.readings.iter().all(|r| (0.0..=80.0).contains(&r.range_m)));
                }
            }
            Err(e) => assert_one_line(&e.to_string(), "CARMEN log "),
        }
    }

    #[test]
    fn map_yaml(ops in ops()) {
        let b = mutate(YAML.as_bytes().to_vec(), &ops);
        match MapYaml::parse(&String::from_utf8_lossy(&b), Path::new("m.yaml")) {
            Ok(y) => {
                prop_assert!(y.resolution_m > 0.0 && y.resolution_m.is_finite());
                prop_assert!(0.0 <= y.free_thresh && y.free_thresh < y.occupied_thresh && y.occupied_thresh <= 1.0);
            }
            Err(e) => assert_one_line(&e.to_string(), "map file m.yaml: "),
        }
    }

    #[test]
    fn pgm_images(ops in ops()) {
        match read_grey_image(&mutate(PGM.to_vec(), &ops), Path::new("m.pgm")) {
            Ok(img) => {
                prop_assert!(img.width >= 1 && img.height >= 1 && img.width <= MAX_IMAGE_SIDE);
                prop_assert_eq!(img.pixels.len(), img.width as usize * img.height as usize);
            }
            Err(e) => assert_one_line(&e.to_string(), "image m.pgm: "),
        }
    }
}

#[test]
fn pngs_of_a_real_plan_survive_mutation() {
    let src =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/floorplans/Freiburg52_scan.png");
    let png = std::fs::read(&src)
        .unwrap_or_else(|e| panic!("{}: {e} (the shared data is required)", src.display()));
    let good = read_grey_image(&png, &src).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((good.width, good.height), (643, 354));
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = prop::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..5);
    for _ in 0..150 {
        let ops = strategy.new_tree(&mut runner).unwrap_or_else(|e| panic!("{e}")).current();
        match read_grey_image(&mutate(png.clone(), &ops), Path::new("m.png")) {
            Ok(img) => assert_eq!(img.pixels.len(), img.width as usize * img.height as usize),
            Err(e) => assert_one_line(&e.to_string(), "image m.png: "),
        }
    }
}
