//! The real CARMEN logs in ../shared/data/carmen import into MCAP and read back.

use sensorlog::bag::{read_log, write_log_with_odometry, LogOptions};
use sensorlog::carmen::parse_carmen;
use std::path::PathBuf;

fn data(name: &str) -> Vec<u8> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/carmen").join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn intel_log_imports_with_its_910_scans() {
    let log = parse_carmen(&data("intel-corrected.log.gz"), None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.scans.len(), 910);
    assert_eq!(log.odometry.len(), 14541);
    assert!(log.scans.iter().all(|s| s.readings.len() == 180));
    // No PARAM gives the Intel log's max range; its no-return value, 81.83, is found in the readings.
    assert_eq!((log.max_range_m, log.max_range_source), (81.83, sensorlog::carmen::MaxRangeSource::Detected));
    let n = log.no_return.unwrap_or_else(|| panic!("no spike found"));
    assert_eq!((n.count, n.readings), (4172, 163_800));
    let bytes =
        write_log_with_odometry(&log.scans, &log.odometry, &Default::default(), &LogOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
    let back = read_log(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.scans.len(), 910);
    for (a, b) in back.scans.iter().zip(&log.scans) {
        assert_eq!(a.stamp_ns, b.stamp_ns);
        assert!(
            (a.robot_in_fixed.x_m - b.robot_in_fixed.x_m).abs() < 1e-9
                && (a.robot_in_fixed.y_m - b.robot_in_fixed.y_m).abs() < 1e-9
        );
        assert_eq!(a.readings.len(), b.readings.len());
        let (ra, rb) = (&a.readings[37], &b.readings[37]);
        assert!((ra.range_m - rb.range_m).abs() < 1e-5);
        assert!((ra.sensor_in_robot.heading_rad - rb.sensor_in_robot.heading_rad).abs() < 1e-5);
    }
}

#[test]
fn freiburg_079_takes_its_max_range_from_the_param_line() {
    let log = parse_carmen(&data("freiburg-079-corrected.log.gz"), None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.scans.len(), 4791);
    assert_eq!(log.max_range_m, 80.99);
    assert_eq!(log.max_range_source, sensorlog::carmen::MaxRangeSource::Param);
    assert!(log.scans.windows(2).all(|w| w[0].stamp_ns < w[1].stamp_ns));
    // Its laser times increase; each scan is followed by an ODOM line stamped 0, which is spread.
    assert_eq!((log.restamped_scans, log.restamped_odometry), (0, 4791));
}
