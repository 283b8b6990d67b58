//! CARMEN laser logs (`FLASER` and `ODOM` lines, plain or gzip) read into laser [`Scan`]s and odometry.
//!
//! `FLASER n r1 .. rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp`: `n` ranges in
//! metres over 180 degrees from right (-90) to left (+90), then the (corrected) robot pose.
//! `ODOM x y theta tv rv accel timestamp host logger_timestamp`. Other lines (`PARAM`, `NEFF`, `SYNC`,
//! comments) are skipped. Readings at or beyond `max_range_m` count as no return.

use crate::error::{LogError, Result};
use crate::geom::Pose2;
use crate::scan::{RangeReading, Scan, SensorKind};
use std::io::Read;

/// Largest decompressed log accepted (256 MiB; real logs are tens of MB), so that a gzip bomb cannot
/// exhaust memory.
pub const MAX_LOG_BYTES: u64 = 256 << 20;
/// Readings at or beyond this range (metres) count as no return unless the caller says otherwise.
pub const DEFAULT_MAX_RANGE_M: f64 = 80.0;
/// Most beams per FLASER line accepted.
pub const MAX_BEAMS: usize = 10_000;

/// A CARMEN log read into scans (poses from the `FLASER` lines) and odometry.
#[derive(Debug, Clone, PartialEq)]
pub struct CarmenLog {
    /// One laser scan per `FLASER` line, in time order.
    pub scans: Vec<Scan>,
    /// `(stamp_ns, pose)` per `ODOM` line, in time order.
    pub odometry: Vec<(u64, Pose2)>,
}

fn err(line: usize, reason: impl Into<String>) -> LogError {
    LogError::Carmen { line, reason: reason.into() }
}

/// Decompresses (if gzip) with the size limit, and checks the text is UTF-8.
pub fn decode_text(bytes: &[u8]) -> Result<String> {
    let raw = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes)
            .take(MAX_LOG_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(|e| err(0, format!("gzip: {e}")))?;
        if out.len() as u64 > MAX_LOG_BYTES {
            return Err(err(0, format!("decompresses to more than {MAX_LOG_BYTES} bytes")));
        }
        out
    } else {
        bytes.to_vec()
    };
    String::from_utf8(raw).map_err(|e| err(0, format!("not text: {e}")))
}

fn stamp(v: f64, line: usize) -> Result<u64> {
    if !(0.0..4.0e9).contains(&v) {
        return Err(err(line, format!("timestamp {v} is not a time in seconds")));
    }
    Ok((v * 1e9).round() as u64)
}

/// Parses a CARMEN log (plain text or gzip).
pub fn parse_carmen(bytes: &[u8], max_range_m: f64) -> Result<CarmenLog> {
    if !(max_range_m.is_finite() && max_range_m > 0.0) {
        return Err(crate::error::invalid("laser max range", max_range_m, "must be a positive number"));
    }
    let text = decode_text(bytes)?;
    let mut scans = Vec::new();
    let mut odometry = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let mut f = line.split_ascii_whitespace();
        let kind = f.next();
        let fields: Vec<&str> = f.collect();
        let num = |k: usize, what: &str| -> Result<f64> {
            let s = fields.get(k).ok_or_else(|| err(ln, format!("missing {what} (field {})", k + 2)))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(ln, format!("{what} '{s}' is not a finite number")))
        };
        match kind {
            Some("FLASER") => {
                let n_s = fields.first().ok_or_else(|| err(ln, "FLASER without a beam count"))?;
                let n: usize =
                    n_s.parse().map_err(|_| err(ln, format!("beam count '{n_s}' is not a whole number")))?;
                if n == 0 || n > MAX_BEAMS {
                    return Err(err(ln, format!("beam count {n} must be 1 to {MAX_BEAMS}")));
                }
                if fields.len() < 1 + n + 7 {
                    return Err(err(
                        ln,
                        format!("FLASER with {n} beams needs {} fields, found {}", n + 8, fields.len()),
                    ));
                }
                let inc = if n > 1 { std::f64::consts::PI / (n - 1) as f64 } else { 0.0 };
                let mut readings = Vec::with_capacity(n);
                for b in 0..n {
                    let r = num(1 + b, "range")?;
                    if r < 0.0 {
                        return Err(err(ln, format!("negative range {r}")));
                    }
                    readings.push(RangeReading {
                        sensor_in_robot: Pose2::new(0.0, 0.0, -std::f64::consts::FRAC_PI_2 + b as f64 * inc),
                        range_m: r.min(max_range_m),
                    });
                }
                let pose = Pose2::new(num(1 + n, "x")?, num(2 + n, "y")?, num(3 + n, "theta")?);
                let t = stamp(num(7 + n, "timestamp")?, ln)?;
                scans.push(Scan {
                    stamp_ns: t,
                    robot_in_fixed: pose,
                    kind: SensorKind::Laser,
                    half_width_rad: (inc * 0.5).max(1e-4),
                    min_range_m: 0.0,
                    max_range_m,
                    readings,
                });
            }
            Some("ODOM") => {
                let pose = Pose2::new(num(0, "x")?, num(1, "y")?, num(2, "theta")?);
                odometry.push((stamp(num(6, "timestamp")?, ln)?, pose));
            }
            _ => {}
        }
    }
    if scans.is_empty() {
        return Err(err(0, "no FLASER lines: not a CARMEN laser log"));
    }
    scans.sort_by_key(|s| s.stamp_ns);
    odometry.sort_by_key(|o| o.0);
    Ok(CarmenLog { scans, odometry })
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "# comment\nPARAM robot_frontlaser_offset 0.0 nohost 0\nODOM 0 0 0 0 0 0 0.5 h 0.5\n\
FLASER 3 1.0 2.0 90.0 1.5 -2.0 0.25 1.5 -2.0 0.25 1.0 h 1.0\nNEFF 15\n";

    #[test]
    fn parses_flaser_and_odom() {
        let log = parse_carmen(LOG.as_bytes(), 80.0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(log.scans.len(), 1);
        let s = &log.scans[0];
        assert_eq!(s.robot_in_fixed, Pose2::new(1.5, -2.0, 0.25));
        assert_eq!(s.stamp_ns, 1_000_000_000);
        assert_eq!(s.readings.len(), 3);
        assert!((s.readings[0].sensor_in_robot.heading_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((s.readings[2].sensor_in_robot.heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(s.readings[2].range_m, 80.0, "beyond max range: no return");
        assert!(s.is_max_range(&s.readings[2]));
        assert_eq!(log.odometry, vec![(500_000_000, Pose2::new(0.0, 0.0, 0.0))]);
    }

    #[test]
    fn malformed_lines_name_their_number() {
        let bad = [
            ("FLASER 3 1.0 2.0\n", "line 1"),
            ("# ok\nFLASER x 1\n", "line 2"),
            ("ODOM 0 0 0 0 0 0 0 h 0\nODOM 0 zero 0 0 0 0 0 h 0\n", "line 2"),
            ("FLASER 2 1.0 nan 0 0 0 0 0 0 1.0 h 1\n", "line 1"),
            ("PARAM a b\n", "no FLASER"),
        ];
        for (text, want) in bad {
            let e = parse_carmen(text.as_bytes(), 80.0).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn truncated_gzip_is_an_error() {
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(LOG.repeat(50).as_bytes()).unwrap_or_else(|e| panic!("{e}"));
        let gz = enc.finish().unwrap_or_else(|e| panic!("{e}"));
        assert!(parse_carmen(&gz, 80.0).is_ok());
        let e = parse_carmen(&gz[..gz.len() / 2], 80.0).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("gzip"), "{e}");
    }
}
