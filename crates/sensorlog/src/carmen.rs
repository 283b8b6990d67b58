//! CARMEN laser logs (`FLASER`, `RLASER` and `ODOM` lines, plain or gzip) read into laser [`Scan`]s and
//! odometry.
//!
//! `FLASER n r1 .. rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp`: `n` ranges in
//! metres over 180 degrees from right (-90) to left (+90), then the robot's pose (SLAM-corrected in the
//! `-corrected` logs) and its odometry. `RLASER` is the same for a laser facing backwards.
//! `ODOM x y theta tv rv accel timestamp host logger_timestamp`. `PARAM robot_front_laser_max V` (or
//! `robot_frontlaser_max`) gives the no-return value; other lines (`PARAM`, `NEFF`, `SYNC`, comments) are
//! skipped. Readings at or beyond the max range count as no return.
//!
//! Each laser line's pose is its own: poses are never looked up by time. Times are only kept in order:
//! logs print them with `%g` (six significant digits, so hundreds of lines share one time) or let them
//! jump back, so where the times of the laser lines (or of the odometry lines) do not increase they are
//! spread evenly, in file order, between the distinct times around them, and
//! [`CarmenLog::restamped_scans`] says how many laser lines that touched.

use crate::error::{LogError, Result};
use crate::geom::Pose2;
use crate::noreturn::{find_no_return, NoReturn};
use crate::scan::{RangeReading, Scan, SensorKind};
use std::io::Read;

/// The no-return range (metres) when neither the caller nor a `PARAM` line gives one.
pub const DEFAULT_MAX_RANGE_M: f64 = 80.0;
/// Most beams per laser line accepted.
pub const MAX_BEAMS: usize = 10_000;
/// `PARAM` names that give the front laser's no-return value.
pub const MAX_RANGE_PARAMS: [&str; 2] = ["robot_front_laser_max", "robot_frontlaser_max"];
/// Fields after a laser line's ranges: x y theta, odometry x y theta, the time, the host, the logger's time.
const MAX_TRAILING_FIELDS: usize = 9;
/// Spacing given to the lines of a final run of equal times, which has no later time to spread to.
const LAST_RUN_SPACING_NS: u64 = 1_000_000;

/// Where a log's max range came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaxRangeSource {
    /// The caller's value.
    Caller,
    /// The log's `PARAM` line.
    Param,
    /// Found in the readings ([`CarmenLog::no_return`]): the log has no `PARAM` line.
    Detected,
    /// [`DEFAULT_MAX_RANGE_M`]: no `PARAM` line and no no-return spike in the readings.
    Default,
}

/// A CARMEN log read into scans (poses from the laser lines) and odometry.
#[derive(Debug, Clone, PartialEq)]
pub struct CarmenLog {
    /// One laser scan per `FLASER` or `RLASER` line, in file order (times strictly increasing).
    pub scans: Vec<Scan>,
    /// `(stamp_ns, pose)` per `ODOM` line, in file order (times strictly increasing).
    pub odometry: Vec<(u64, Pose2)>,
    /// The no-return range used, metres.
    pub max_range_m: f64,
    /// Where it came from.
    pub max_range_source: MaxRangeSource,
    /// The no-return spike found in the readings, when neither the caller nor a `PARAM` line gave a
    /// max range ([`crate::noreturn`]).
    pub no_return: Option<NoReturn>,
    /// Laser lines whose time did not increase over the laser line before and was spread (0 in a
    /// well-kept log).
    pub restamped_scans: usize,
    /// Odometry lines likewise (FR079 follows each scan with an `ODOM` line at time 0).
    pub restamped_odometry: usize,
}

fn err(line: usize, reason: impl Into<String>) -> LogError {
    LogError::Carmen { line, reason: reason.into() }
}

/// Decompresses (if gzip) with the size limit, and checks the text is UTF-8.
pub fn decode_text(bytes: &[u8]) -> Result<String> {
    // Real logs are tens of MB; a gzip bomb cannot exhaust memory.
    let max = crate::input::Limit::CarmenLog.bytes();
    let raw = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes)
            .take(max.saturating_add(1))
            .read_to_end(&mut out)
            .map_err(|e| err(0, format!("gzip: {e}")))?;
        if out.len() as u64 > max {
            return Err(err(0, format!("decompresses to more than {}", crate::input::human_bytes(max))));
        }
        out
    } else {
        if bytes.len() as u64 > max {
            return Err(err(0, format!("is more than {}", crate::input::human_bytes(max))));
        }
        bytes.to_vec()
    };
    String::from_utf8(raw).map_err(|e| err(0, format!("not text: {e}")))
}

/// A line's time, nanoseconds. A negative one (FR079 has a few) reads as 0, which the spreading then
/// puts after the line before it.
fn stamp(v: f64, line: usize) -> Result<u64> {
    if v >= 4.0e9 {
        return Err(err(line, format!("timestamp {v} is not a time in seconds")));
    }
    Ok((v.max(0.0) * 1e9).round() as u64)
}

/// Makes times strictly increasing, keeping their order: each time below the largest before it is
/// raised to it, and each run of equal times is spread evenly up to the next distinct time. Returns how
/// many times changed.
pub fn spread_times(times: &mut [u64]) -> usize {
    let original = times.to_vec();
    let mut max = 0;
    for t in times.iter_mut() {
        max = max.max(*t);
        *t = max;
    }
    let mut i = 0;
    while i < times.len() {
        let mut j = i + 1;
        while j < times.len() && times[j] == times[i] {
            j += 1;
        }
        let n = (j - i) as u64;
        if n > 1 {
            let span = if j < times.len() { times[j] - times[i] } else { LAST_RUN_SPACING_NS * n };
            let start = times[i];
            for (k, t) in times[i..j].iter_mut().enumerate() {
                *t = start + span * k as u64 / n;
            }
        }
        i = j;
    }
    times.iter().zip(&original).filter(|(a, b)| a != b).count()
}

/// Parses a CARMEN log (plain text or gzip). `max_range_m`: the no-return range, overriding the log's
/// `PARAM` line (`None`: the `PARAM`, else a no-return spike found in the readings
/// ([`crate::noreturn`]), else [`DEFAULT_MAX_RANGE_M`]).
pub fn parse_carmen(bytes: &[u8], max_range_m: Option<f64>) -> Result<CarmenLog> {
    if let Some(m) = max_range_m {
        if !(m.is_finite() && m > 0.0) {
            return Err(crate::error::invalid("laser max range", m, "must be a positive number"));
        }
    }
    let text = decode_text(bytes)?;
    // First the PARAM lines (they may come anywhere), so that every scan has the same max range.
    let mut param: Option<f64> = None;
    for (i, line) in text.lines().enumerate() {
        let mut f = line.split_ascii_whitespace();
        if f.next() != Some("PARAM") {
            continue;
        }
        let (Some(name), value) = (f.next(), f.next()) else { continue };
        if MAX_RANGE_PARAMS.contains(&name) {
            let v =
                value.and_then(|v| v.parse::<f64>().ok()).filter(|v| v.is_finite() && *v > 0.0).ok_or_else(
                    || err(i + 1, format!("{name} {} is not a positive range", value.unwrap_or(""))),
                )?;
            param = Some(v);
        }
    }
    // Known now, or once every reading has been seen (a spike at the top of their distribution).
    let given = match (max_range_m, param) {
        (Some(m), _) => Some((m, MaxRangeSource::Caller)),
        (None, Some(p)) => Some((p, MaxRangeSource::Param)),
        (None, None) => None,
    };
    let mut scans = Vec::new();
    let mut odometry = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let mut f = line.split_ascii_whitespace();
        let kind = f.next();
        if !matches!(kind, Some("FLASER" | "RLASER" | "ODOM")) {
            continue;
        }
        // Never more fields than the longest line has (a line of millions of numbers is refused below
        // without holding them).
        let fields: Vec<&str> = f.take(MAX_BEAMS + MAX_TRAILING_FIELDS + 2).collect();
        let num = |k: usize, what: &str| -> Result<f64> {
            let s = fields.get(k).ok_or_else(|| err(ln, format!("missing {what} (field {})", k + 2)))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(ln, format!("{what} '{s}' is not a finite number")))
        };
        match kind {
            Some(k @ ("FLASER" | "RLASER")) => {
                let n_s = fields.first().ok_or_else(|| err(ln, format!("{k} without a beam count")))?;
                let n: usize =
                    n_s.parse().map_err(|_| err(ln, format!("beam count '{n_s}' is not a whole number")))?;
                if n == 0 || n > MAX_BEAMS {
                    return Err(err(ln, format!("beam count {n} must be 1 to {MAX_BEAMS}")));
                }
                // The count, the ranges, pose and odometry, the time; then the host and the logger's
                // time, which some loggers leave out.
                if fields.len() < 1 + n + 7 || fields.len() > 1 + n + MAX_TRAILING_FIELDS {
                    let found = if fields.len() > MAX_BEAMS + MAX_TRAILING_FIELDS + 1 {
                        "more".into()
                    } else {
                        fields.len().to_string()
                    };
                    return Err(err(
                        ln,
                        format!(
                            "{k} with {n} beams needs {} to {} fields, found {found}",
                            n + 8,
                            n + 1 + MAX_TRAILING_FIELDS
                        ),
                    ));
                }
                let inc = if n > 1 { std::f64::consts::PI / (n - 1) as f64 } else { 0.0 };
                let facing = if k == "RLASER" { std::f64::consts::PI } else { 0.0 };
                let mut readings = Vec::with_capacity(n);
                for b in 0..n {
                    let r = num(1 + b, "range")?;
                    if r < 0.0 {
                        return Err(err(ln, format!("negative range {r}")));
                    }
                    let heading =
                        crate::geom::wrap_angle(facing - std::f64::consts::FRAC_PI_2 + b as f64 * inc);
                    readings
                        .push(RangeReading { sensor_in_robot: Pose2::new(0.0, 0.0, heading), range_m: r });
                }
                let pose = Pose2::new(num(1 + n, "x")?, num(2 + n, "y")?, num(3 + n, "theta")?);
                // Without its host and logger time a line is two fields shorter: a missing range shows here.
                let t = num(7 + n, "timestamp").map_err(|_| {
                    let found = fields.get(7 + n).copied().unwrap_or("");
                    err(ln, format!("timestamp '{found}' is not a finite number (a {k} line of {n} beams: is a range missing?)"))
                })?;
                let t = stamp(t, ln)?;
                scans.push(Scan {
                    stamp_ns: t,
                    robot_in_fixed: pose,
                    kind: SensorKind::Laser,
                    half_width_rad: (inc * 0.5).max(1e-4),
                    min_range_m: 0.0,
                    max_range_m: f64::INFINITY,
                    readings,
                });
            }
            Some("ODOM") => {
                // x y theta tv rv accel, the time, then the host and the logger's time.
                if !(7..=9).contains(&fields.len()) {
                    return Err(err(ln, format!("ODOM needs 7 to 9 fields, found {}", fields.len())));
                }
                let pose = Pose2::new(num(0, "x")?, num(1, "y")?, num(2, "theta")?);
                let t = stamp(num(6, "timestamp")?, ln)?;
                odometry.push((t, pose));
            }
            _ => {}
        }
    }
    if scans.is_empty() {
        return Err(err(0, "no FLASER or RLASER lines: not a CARMEN laser log"));
    }
    let mut no_return = None;
    let (max_range_m, max_range_source) = given.unwrap_or_else(|| {
        let ranges = scans.iter().flat_map(|s| s.readings.iter().map(|r| r.range_m));
        no_return = find_no_return(ranges);
        match no_return {
            Some(n) => (n.range_m, MaxRangeSource::Detected),
            None => (DEFAULT_MAX_RANGE_M, MaxRangeSource::Default),
        }
    });
    // Readings at or beyond the max range are no return.
    for s in &mut scans {
        s.max_range_m = max_range_m;
        for r in &mut s.readings {
            r.range_m = r.range_m.min(max_range_m);
        }
    }
    // Each stream on its own: an ODOM line may share its laser line's time.
    let mut times: Vec<u64> = scans.iter().map(|s| s.stamp_ns).collect();
    let restamped_scans = spread_times(&mut times);
    for (s, t) in scans.iter_mut().zip(times) {
        s.stamp_ns = t;
    }
    let mut times: Vec<u64> = odometry.iter().map(|o| o.0).collect();
    let restamped_odometry = spread_times(&mut times);
    for (o, t) in odometry.iter_mut().zip(times) {
        o.0 = t;
    }
    Ok(CarmenLog {
        scans,
        odometry,
        max_range_m,
        max_range_source,
        no_return,
        restamped_scans,
        restamped_odometry,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "# comment\nPARAM robot_frontlaser_offset 0.0 nohost 0\nODOM 0 0 0 0 0 0 0.5 h 0.5\n\
FLASER 3 1.0 2.0 90.0 1.5 -2.0 0.25 1.5 -2.0 0.25 1.0 h 1.0\nNEFF 15\n";

    #[test]
    fn parses_flaser_and_odom() {
        let log = parse_carmen(LOG.as_bytes(), Some(80.0)).unwrap_or_else(|e| panic!("{e}"));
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
            ("PARAM robot_front_laser_max fifty\nFLASER 1 1.0 0 0 0 0 0 0 1.0 h 1\n", "line 1"),
            // A beam count that does not match the ranges: extra tokens, or too few.
            ("FLASER 2 1.0 2.0 3.0 0 0 0 0 0 0 1.0 h 1\n", "needs 10 to 12 fields, found 13"),
            ("FLASER 3 1.0 2.0 0 0 0 0 0 0 1.0 h 1\n", "line 1"),
            ("ODOM 0 0 0 0 0 0 1.0 h 1 extra\n", "ODOM needs 7 to 9 fields, found 10"),
            ("ODOM 0 0 0 0 0 0\n", "ODOM needs 7 to 9 fields, found 6"),
        ];
        for (text, want) in bad {
            let e =
                parse_carmen(text.as_bytes(), Some(80.0)).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_line_of_millions_of_numbers_is_refused_without_holding_them() {
        let mut text = String::from("FLASER 5");
        for _ in 0..2_000_000 {
            text.push_str(" 1.0");
        }
        text.push('\n');
        let e = parse_carmen(text.as_bytes(), None).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("line 1") && e.contains("found more"), "{e}");
    }

    #[test]
    fn the_param_max_range_holds_unless_the_caller_gives_one() {
        let text = "FLASER 2 50.0 3.0 0 0 0 0 0 0 1.0 h 1\nPARAM robot_front_laser_max 50 nohost 0\n";
        let log = parse_carmen(text.as_bytes(), None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((log.max_range_m, log.max_range_source), (50.0, MaxRangeSource::Param));
        assert!(log.scans[0].is_max_range(&log.scans[0].readings[0]));
        assert!(!log.scans[0].is_max_range(&log.scans[0].readings[1]));
        let log = parse_carmen(text.as_bytes(), Some(40.0)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((log.max_range_m, log.max_range_source), (40.0, MaxRangeSource::Caller));
        let plain = "FLASER 1 81.9 0 0 0 0 0 0 1.0 h 1\n";
        let log = parse_carmen(plain.as_bytes(), None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((log.max_range_m, log.max_range_source), (DEFAULT_MAX_RANGE_M, MaxRangeSource::Default));
    }

    /// A log of `scans` laser lines of 181 beams in a room (ranges 0.5 to 8.5 m), every seventh beam
    /// reading one of `codes` in turn.
    fn log_with_codes(scans: usize, codes: &[f64]) -> String {
        let mut text = String::new();
        for k in 0..scans {
            let ranges: Vec<String> = (0..181)
                .map(|b| {
                    if b % 7 == 0 {
                        codes[(b / 7) % codes.len()]
                    } else {
                        0.5 + ((b * 37 + k) % 800) as f64 * 0.01
                    }
                })
                .map(|r| format!("{r:.3}"))
                .collect();
            text += &format!("FLASER 181 {} 0 0 0 0 0 0 {k}.5 h {k}.5\n", ranges.join(" "));
        }
        text
    }

    #[test]
    fn a_no_return_code_without_a_param_line_is_found_in_the_readings() {
        for (codes, low, high) in [(&[50.0][..], 50.0, 50.0), (&[51.05, 51.1][..], 51.05, 51.1)] {
            let text = log_with_codes(5, codes);
            let log = parse_carmen(text.as_bytes(), None).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((log.max_range_m, log.max_range_source), (low, MaxRangeSource::Detected), "{codes:?}");
            let n = log.no_return.unwrap_or_else(|| panic!("{codes:?}: no spike"));
            assert_eq!((n.range_m, n.top_m, n.count, n.readings), (low, high, 5 * 26, 5 * 181));
            let s = &log.scans[0];
            assert!(s.is_max_range(&s.readings[0]) && s.is_max_range(&s.readings[7]), "{codes:?}");
            assert!(!s.is_max_range(&s.readings[1]));
            assert!(s.readings.iter().all(|r| r.range_m <= low));
            // The caller's max range overrides: the codes are ranges again, nothing is looked for.
            let log = parse_carmen(text.as_bytes(), Some(60.0)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(
                (log.max_range_m, log.max_range_source, log.no_return),
                (60.0, MaxRangeSource::Caller, None)
            );
            assert!(!log.scans[0].is_max_range(&log.scans[0].readings[0]));
        }
        // A room without the code: nothing found, the default holds.
        let text = log_with_codes(5, &[3.25]);
        let log = parse_carmen(text.as_bytes(), None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            (log.max_range_m, log.max_range_source, log.no_return),
            (DEFAULT_MAX_RANGE_M, MaxRangeSource::Default, None)
        );
    }

    #[test]
    fn times_that_do_not_increase_are_spread_in_file_order() {
        // Hand-computed: 10 10 10 40 | 30 (back) 50 50, then a final run.
        let mut t = vec![10, 10, 10, 40, 30, 50, 50];
        let changed = spread_times(&mut t);
        assert_eq!(t, [10, 20, 30, 40, 45, 50, 50 + LAST_RUN_SPACING_NS]);
        assert_eq!(changed, 4);
        let mut ok = vec![1, 2, 3];
        assert_eq!(spread_times(&mut ok), 0);
        assert_eq!(ok, [1, 2, 3]);
    }

    #[test]
    fn percent_g_times_keep_each_lines_own_pose() {
        // Three scans printed with one time, as %g does to 1134860000.1, .2, .3.
        let line = |x: f64| format!("FLASER 1 2.0 {x} 0 0 {x} 0 0 1.13486e+09 h 1.13486e+09\n");
        let text =
            format!("{}{}{}ODOM 9 0 0 0 0 0 1.13487e+09 h 1.13487e+09\n", line(1.0), line(2.0), line(3.0));
        let log = parse_carmen(text.as_bytes(), None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((log.restamped_scans, log.restamped_odometry), (2, 0));
        let xs: Vec<f64> = log.scans.iter().map(|s| s.robot_in_fixed.x_m).collect();
        assert_eq!(xs, [1.0, 2.0, 3.0]);
        assert!(log.scans.windows(2).all(|w| w[0].stamp_ns < w[1].stamp_ns));
        assert!(log.scans[2].stamp_ns < log.odometry[0].0);
    }

    #[test]
    fn rear_laser_beams_face_backwards() {
        let text = "RLASER 3 1.0 1.0 1.0 0 0 0 0 0 0 1.0 h 1\n";
        let log = parse_carmen(text.as_bytes(), None).unwrap_or_else(|e| panic!("{e}"));
        let h: Vec<f64> = log.scans[0].readings.iter().map(|r| r.sensor_in_robot.heading_rad).collect();
        assert!(
            (h[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12
                && (h[2] + std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
        assert!((h[1].abs() - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn truncated_gzip_is_an_error() {
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(LOG.repeat(50).as_bytes()).unwrap_or_else(|e| panic!("{e}"));
        let gz = enc.finish().unwrap_or_else(|e| panic!("{e}"));
        assert!(parse_carmen(&gz, Some(80.0)).is_ok());
        let e =
            parse_carmen(&gz[..gz.len() / 2], Some(80.0)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("gzip"), "{e}");
    }
}
