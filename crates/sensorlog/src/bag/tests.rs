//! Round trips through the writer and the reader.

use super::*;
use crate::{Pose2, Provenance, RangeReading, Scan, SensorKind};
use std::collections::BTreeMap;

/// A sonar ring's scans: 16 sonars every 22.5 degrees on a 0.225 m ring, the robot turning 1 degree a
/// scan (what the simulator writes, made here without it).
fn ring_scans(n: usize) -> Vec<Scan> {
    (0..n)
        .map(|k| Scan {
            stamp_ns: 1_000_000 * k as u64,
            robot_in_fixed: Pose2::new(0.01 * k as f64, -0.02 * k as f64, (k as f64).to_radians()),
            kind: SensorKind::Sonar,
            half_width_rad: 12.5f64.to_radians(),
            min_range_m: 0.15,
            max_range_m: 6.477,
            readings: (0..16)
                .map(|i| {
                    let a = i as f64 * 22.5f64.to_radians();
                    RangeReading {
                        sensor_in_robot: Pose2::new(0.225 * a.cos(), 0.225 * a.sin(), a),
                        range_m: 0.0254 * (20 + 7 * i + k) as f64,
                    }
                })
                .collect(),
        })
        .collect()
}

#[test]
fn sonar_log_round_trip() {
    let case_scans = ring_scans(45);
    let provenance = Provenance { world: Some("office".into()), seed: Some(4), ..Provenance::new() };
    let bytes = write_log_bytes(&case_scans, &provenance).unwrap_or_else(|e| panic!("{e}"));
    let log = read_log(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.provenance, provenance);
    assert_eq!(log.scans.len(), case_scans.len());
    for (a, b) in log.scans.iter().zip(&case_scans) {
        assert_eq!(a.stamp_ns, b.stamp_ns);
        assert_eq!(a.kind, SensorKind::Sonar);
        assert!((a.robot_in_fixed.heading_rad - b.robot_in_fixed.heading_rad).abs() < 1e-12);
        assert!((a.half_width_rad - b.half_width_rad).abs() < 1e-6);
        assert_eq!(a.readings.len(), 16);
        for (ra, rb) in a.readings.iter().zip(&b.readings) {
            assert!((ra.range_m - rb.range_m).abs() < 1e-5);
            assert!(
                crate::geom::wrap_angle(ra.sensor_in_robot.heading_rad - rb.sensor_in_robot.heading_rad)
                    .abs()
                    < 1e-12
            );
            assert!((ra.sensor_in_robot.x_m - rb.sensor_in_robot.x_m).abs() < 1e-12);
        }
    }
}

#[test]
fn laser_log_round_trip() {
    let readings = (0..181)
        .map(|i| RangeReading {
            sensor_in_robot: Pose2::new(0.1, 0.0, (-90.0 + i as f64).to_radians()),
            range_m: 1.0 + i as f64 * 0.01,
        })
        .collect();
    let scan = Scan {
        stamp_ns: 5_000_000_000,
        robot_in_fixed: Pose2::new(1.0, 2.0, 0.5),
        kind: SensorKind::Laser,
        half_width_rad: 0.5f64.to_radians(),
        min_range_m: 0.0,
        max_range_m: 50.0,
        readings,
    };
    let bytes =
        write_log_bytes(std::slice::from_ref(&scan), &Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    let log = read_log(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.scans.len(), 1);
    let got = &log.scans[0];
    assert_eq!(got.kind, SensorKind::Laser);
    assert_eq!(got.readings.len(), 181);
    for (a, b) in got.readings.iter().zip(&scan.readings) {
        assert!((a.sensor_in_robot.heading_rad - b.sensor_in_robot.heading_rad).abs() < 1e-5);
        assert!((a.range_m - b.range_m).abs() < 1e-5);
    }
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    assert!(read_log(b"not an mcap file").is_err());
    let bytes = write_log_bytes(&ring_scans(45), &Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    for cut in [8, 40] {
        assert!(read_log(&bytes[..cut]).is_err(), "truncated at {cut}");
    }
}

/// A log of `n` ring scans in chunks of about `chunk` bytes.
fn chunked_log(n: usize, chunk: u64) -> Vec<u8> {
    let mut cur = std::io::Cursor::new(Vec::new());
    let options = LogOptions { chunk_size: Some(chunk), ..LogOptions::default() };
    let mut w =
        LogWriter::with_options(&mut cur, &Provenance::new(), &options).unwrap_or_else(|e| panic!("{e}"));
    for s in ring_scans(n) {
        w.write_scan(&s).unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    cur.into_inner()
}

#[test]
fn a_truncated_log_yields_the_complete_chunks_before_the_cut_unless_strict() {
    let bytes = chunked_log(200, 4096);
    let whole = read_log(&bytes).unwrap_or_else(|e| panic!("{e}")).scans;
    assert_eq!(whole.len(), 200);
    let cut = &bytes[..bytes.len() * 8 / 10];
    let mut scans = Vec::new();
    let (_, report) = read_log_stream(cut, cut.len() as u64, &ReadOptions::default(), |s| scans.push(s))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(report.truncated.is_some());
    // Most of the scans, each exactly as in the whole file.
    assert!(scans.len() > 120 && scans.len() < 200, "{}", scans.len());
    assert_eq!(scans[..], whole[..scans.len()]);
    let strict = ReadOptions { strict: true, ..ReadOptions::default() };
    let e = read_log_stream(cut, cut.len() as u64, &strict, |_| {}).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("truncated"));
}

#[test]
fn a_flipped_byte_outside_the_chunks_is_caught_by_the_data_section_crc() {
    let provenance = Provenance { world: Some("office-with-a-long-name".into()), ..Provenance::new() };
    let mut bytes = write_log_bytes(&ring_scans(3), &provenance).unwrap_or_else(|e| panic!("{e}"));
    // The metadata record is written before the first chunk.
    let at = bytes.windows(6).position(|w| w == b"office").unwrap_or_else(|| panic!("no metadata"));
    bytes[at] = b'O';
    let e = read_log(&bytes).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.to_lowercase().contains("crc"), "{e}");
}

/// The byte offset of the first chunk record of an MCAP file (walking its top-level records).
fn first_chunk(bytes: &[u8]) -> usize {
    let mut at = 8;
    while bytes[at] != 0x06 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap_or_default());
        at += 9 + len as usize;
    }
    at
}

#[test]
fn a_chunk_declaring_more_than_a_chunk_may_hold_is_refused_before_it_is_decompressed() {
    let bytes = write_log_bytes(&ring_scans(30), &Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    let at = first_chunk(&bytes);
    for crc in [None, Some(0u32)] {
        let mut b = bytes.clone();
        // Body: start time, end time, uncompressed size, uncompressed CRC.
        b[at + 25..at + 33].copy_from_slice(&(4u64 << 30).to_le_bytes());
        if let Some(c) = crc {
            b[at + 33..at + 37].copy_from_slice(&c.to_le_bytes());
        }
        // Refused by the declared size, not after decompressing (the reader's own check needs a CRC).
        let e = read_log(&b).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("declares 4 GiB uncompressed"), "CRC {crc:?}: {e}");
    }
    // A file whose chunks declare honest sizes reads whatever its record boundaries in the reads.
    assert_eq!(read_log(&bytes).map(|l| l.scans.len()).unwrap_or_default(), 30);
}

#[test]
fn a_scan_of_more_beams_than_a_lidar_gives_is_skipped_unread() {
    let scan = |beams: usize, k: u64| Scan {
        stamp_ns: 1_000_000_000 + k,
        robot_in_fixed: Pose2::new(0.0, 0.0, 0.0),
        kind: SensorKind::Laser,
        half_width_rad: 1e-5,
        min_range_m: 0.0,
        max_range_m: 30.0,
        readings: (0..beams)
            .map(|i| RangeReading {
                sensor_in_robot: Pose2::new(0.0, 0.0, -3.0 + 6.0 * i as f64 / beams as f64),
                range_m: 2.0,
            })
            .collect(),
    };
    let scans = [scan(MAX_LASER_BEAMS, 0), scan(MAX_LASER_BEAMS + 1, 1)];
    let bytes = write_log_bytes(&scans, &Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    let (mut n, options) = (Vec::new(), ReadOptions::default());
    let (_, report) = read_log_stream(&bytes[..], bytes.len() as u64, &options, |s| n.push(s.readings.len()))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(n, [MAX_LASER_BEAMS]);
    assert_eq!(report.scans_skipped.get(&ScanSkip::TooManyBeams), Some(&1));
    assert!(ScanSkip::TooManyBeams.describe().contains(&MAX_LASER_BEAMS.to_string()));
}

#[test]
fn transforms_read_as_planar_poses_and_a_zero_quaternion_is_refused() {
    let planar = |v| super::read::isometry(v).map(|iso| Pose2::from_isometry3(&iso));
    // Yaw 0.5 about z, as a TurtleBot writes it.
    let (s, c) = (0.25f64.sin(), 0.25f64.cos());
    let p = planar([1.0, 2.0, 0.0, 0.0, 0.0, s, c]).unwrap_or_else(|e| panic!("{e}"));
    assert!((p.heading_rad - 0.5).abs() < 1e-12 && p.x_m == 1.0 && p.y_m == 2.0);
    // An unnormalised quaternion is normalised.
    let p = planar([0.0, 0.0, 0.0, 0.0, 0.0, 2.0 * s, 2.0 * c]).unwrap_or_else(|e| panic!("{e}"));
    assert!((p.heading_rad - 0.5).abs() < 1e-12);
    let e = planar([0.0; 7]).err().unwrap_or_default();
    assert!(e.contains("not a rotation"), "{e}");
    let e = planar([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).err().unwrap_or_default();
    assert!(e.contains("not finite"), "{e}");
}

#[test]
fn compressed_chunks_larger_than_the_file_read_back() {
    // Constant readings compress one chunk (the whole log) into a file smaller than the chunk.
    let scans: Vec<Scan> = ring_scans(3000)
        .into_iter()
        .map(|mut s| {
            s.robot_in_fixed = Pose2::default();
            s.readings.iter_mut().for_each(|r| r.range_m = 1.0);
            s
        })
        .collect();
    let one_chunk = LogOptions { chunk_size: Some(64 << 20), ..LogOptions::default() };
    let plain = write_log_with_odometry(&scans, &[], &Provenance::new(), &one_chunk)
        .unwrap_or_else(|e| panic!("{e}"));
    for compression in [mcap::Compression::Zstd, mcap::Compression::Lz4] {
        let options = LogOptions { compression: Some(compression), ..one_chunk.clone() };
        let bytes = write_log_with_odometry(&scans, &[], &Provenance::new(), &options)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(bytes.len() * 3 / 2 < plain.len(), "{} bytes, {} uncompressed", bytes.len(), plain.len());
        let log = read_log(&bytes).unwrap_or_else(|e| panic!("{compression:?}: {e}"));
        assert_eq!(log.scans.len(), 3000);
    }
}

/// One TFMessage `parent -> child` at `stamp_ns`: translation `(x, 0, 0)`, rotation `q` (`[qx, qy, qz, qw]`).
fn tf_msg(stamp_ns: u64, parent: &str, child: &str, x: f64, q: [f64; 4]) -> Vec<u8> {
    let mut w = crate::cdr::CdrWriter::new();
    w.u32(1);
    w.header(stamp_ns, parent);
    w.string(child);
    for v in [x, 0.0, 0.0].into_iter().chain(q) {
        w.f64(v);
    }
    w.finish()
}

/// A three-beam LaserScan in frame `laser` at `stamp_ns`.
fn laser_msg(stamp_ns: u64) -> Vec<u8> {
    let mut w = crate::cdr::CdrWriter::new();
    w.header(stamp_ns, "laser");
    for v in [-1.0f32, 1.0, 1.0, 0.0, 0.1, 0.0, 10.0] {
        w.f32(v);
    }
    w.f32_seq(&[2.0, 2.0, 2.0]);
    w.f32_seq(&[]);
    w.finish()
}

#[test]
fn a_transform_that_is_no_rotation_is_refused_and_named_and_the_rest_is_used() {
    const ID: [f64; 4] = [0.0, 0.0, 0.0, 1.0];
    let (t0, t1) = (1_000_000_000u64, 1_100_000_000u64);
    let mut cur = std::io::Cursor::new(Vec::new());
    {
        let mut w = create_writer(&mut cur, LOG_FORMAT, LOG_VERSION, Default::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let tf = crate::cdr::tf_message_schema();
        let tf = w
            .add_schema("tf2_msgs/msg/TFMessage", "ros2msg", tf.as_bytes())
            .unwrap_or_else(|e| panic!("{e}"));
        let ls = crate::cdr::laser_scan_schema();
        let ls = w
            .add_schema("sensor_msgs/msg/LaserScan", "ros2msg", ls.as_bytes())
            .unwrap_or_else(|e| panic!("{e}"));
        let none = BTreeMap::new();
        let ch_static = w.add_channel(tf, "/tf_static", "cdr", &none).unwrap_or_else(|e| panic!("{e}"));
        let ch_tf = w.add_channel(tf, "/tf", "cdr", &none).unwrap_or_else(|e| panic!("{e}"));
        let ch_scan = w.add_channel(ls, "/scan", "cdr", &none).unwrap_or_else(|e| panic!("{e}"));
        let messages = [
            (ch_static, t0, tf_msg(t0, "base_link", "laser", 0.0, ID)),
            (ch_tf, t0, tf_msg(t0, "odom", "base_link", 0.0, ID)),
            (ch_scan, t0, laser_msg(t0)),
            (ch_tf, t0 + 50_000_000, tf_msg(t0 + 50_000_000, "odom", "base_link", 0.5, [0.0; 4])),
            (ch_tf, t1, tf_msg(t1, "odom", "base_link", 1.0, ID)),
            (ch_scan, t1, laser_msg(t1)),
        ];
        for (channel_id, t, data) in messages {
            let header =
                mcap::records::MessageHeader { channel_id, sequence: 0, log_time: t, publish_time: t };
            w.write_to_known_channel(&header, &data).unwrap_or_else(|e| panic!("{e}"));
        }
        w.finish().unwrap_or_else(|e| panic!("{e}"));
    }
    let bytes = cur.into_inner();
    let mut scans = Vec::new();
    let (_, report) =
        read_log_stream(&bytes[..], bytes.len() as u64, &ReadOptions::default(), |s| scans.push(s))
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scans.len(), 2, "both scans keep their poses");
    assert_eq!((scans[0].robot_in_fixed.x_m, scans[1].robot_in_fixed.x_m), (0.0, 1.0));
    let named = report.notes.iter().any(|n| {
        n.contains("/tf: odom -> base_link: 1 transforms refused (message 1:") && n.contains("not a rotation")
    });
    assert!(named, "{:?}", report.notes);
    let strict = ReadOptions { strict: true, ..ReadOptions::default() };
    let e = read_log_stream(&bytes[..], bytes.len() as u64, &strict, |_| {}).err().map(|e| e.to_string());
    assert!(e.unwrap_or_default().contains("strict"));
}
