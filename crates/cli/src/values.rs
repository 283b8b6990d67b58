//! Typed values of the command line, parsed by clap as the arguments are read (ripgrep's low-level
//! arguments): a bad value is reported by clap with the flag's name, before any work starts.

use evgrid::{Clamp, Extent};
use placelib::RotationSearch;

/// `n` comma-separated finite numbers.
fn numbers(text: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| format!("expected {n} comma-separated numbers"))?;
    if v.len() != n {
        return Err(format!("expected {n} comma-separated numbers, found {}", v.len()));
    }
    Ok(v)
}

/// A clamp as the command line writes it: `MIN,MAX` or `none`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClampArg(pub Clamp);

impl std::fmt::Display for ClampArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0 == Clamp::NONE {
            write!(f, "none")
        } else {
            write!(f, "{},{}", self.0.min, self.0.max)
        }
    }
}

/// `--clamp MIN,MAX` or `none`.
pub fn clamp(text: &str) -> Result<ClampArg, String> {
    if text.trim() == "none" {
        return Ok(ClampArg(Clamp::NONE));
    }
    let v = numbers(text, 2)?;
    Ok(ClampArg(Clamp { min: v[0] as f32, max: v[1] as f32 }))
}

/// `--fixed X0,Y0,ROWS,COLS`: a fixed grid extent (metres, metres, cells, cells).
pub fn fixed_extent(text: &str) -> Result<Extent, String> {
    let v = numbers(text, 4)?;
    if v[2] < 1.0 || v[3] < 1.0 || v[2].fract() != 0.0 || v[3].fract() != 0.0 {
        return Err("ROWS and COLS must be whole numbers of at least 1".into());
    }
    Ok(Extent::Fixed { origin_m: [v[0], v[1]], rows: v[2] as usize, cols: v[3] as usize })
}

/// `--rotate MAX,STEP` (degrees).
pub fn rotation(text: &str) -> Result<RotationSearch, String> {
    let v = numbers(text, 2)?;
    Ok(RotationSearch { max_deg: v[0], step_deg: v[1] })
}

/// A half-open range `A..B`; either end may be left out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range<T> {
    /// First value in the range.
    pub start: Option<T>,
    /// First value past the range.
    pub end: Option<T>,
}

impl<T: PartialOrd + Copy> Range<T> {
    /// Whether `v` lies in the range.
    pub fn contains(&self, v: T) -> bool {
        self.start.is_none_or(|s| v >= s) && self.end.is_none_or(|e| v < e)
    }
}

fn range<T: std::str::FromStr>(text: &str, what: &str) -> Result<Range<T>, String> {
    let (a, b) = text.split_once("..").ok_or("expected A..B (either end may be left out)")?;
    let part = |s: &str| -> Result<Option<T>, String> {
        let s = s.trim();
        if s.is_empty() {
            return Ok(None);
        }
        s.parse::<T>().map(Some).map_err(|_| format!("'{s}' is not {what}"))
    };
    Ok(Range { start: part(a)?, end: part(b)? })
}

/// `--scans A..B`: scan indices.
pub fn index_range(text: &str) -> Result<Range<usize>, String> {
    range(text, "a scan index")
}

/// `--time A..B`: seconds since the log's first scan.
pub fn time_range(text: &str) -> Result<Range<f64>, String> {
    let r: Range<f64> = range(text, "a number of seconds")?;
    if [r.start, r.end].iter().flatten().any(|v| !v.is_finite()) {
        return Err("times must be finite".into());
    }
    Ok(r)
}

/// `--scale-search MIN..MAX`: plan metres per log metre, both ends given and positive.
pub fn scale_range(text: &str) -> Result<(f64, f64), String> {
    let r: Range<f64> = range(text, "a scale")?;
    match (r.start, r.end) {
        (Some(a), Some(b)) if a.is_finite() && b.is_finite() && a > 0.0 && b >= a => Ok((a, b)),
        _ => Err(format!("'{text}': expected MIN..MAX with 0 < MIN <= MAX")),
    }
}

/// `--guess X,Y,YAW_DEG[,SCALE[,mirrored]]`: a rough transform from the fixed frame to the plan.
pub fn guess(text: &str) -> Result<plantruth::align::PlanTransform, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let mirrored = parts.len() == 5 && parts[4] == "mirrored";
    if !(3..=4).contains(&parts.len()) && !mirrored {
        return Err(format!("'{text}': expected X,Y,YAW_DEG[,SCALE[,mirrored]]"));
    }
    let number = |s: &str| -> Result<f64, String> {
        let v: f64 = s.parse().map_err(|_| format!("'{s}' in '{text}' is not a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("'{s}' in '{text}' is not a finite number"))
        }
    };
    let scale = match parts.get(3) {
        Some(s) => number(s)?,
        None => 1.0,
    };
    if !(scale > 0.0 && scale <= 100.0) {
        return Err(format!("scale {scale} in '{text}' must be above 0 and at most 100"));
    }
    Ok(plantruth::align::PlanTransform {
        scale,
        rotation_rad: number(parts[2])?.to_radians(),
        mirrored,
        translation_m: [number(parts[0])?, number(parts[1])?],
    })
}

/// `--pose-source tf`, `odometry` (topic `/odom`) or `odometry:TOPIC`.
pub fn pose_source(text: &str) -> Result<sensorlog::bag::PoseSource, String> {
    use sensorlog::bag::PoseSource;
    match text.split_once(':') {
        None if text == "tf" => Ok(PoseSource::Tf),
        None if text == "odometry" => Ok(PoseSource::Odometry { topic: "/odom".into() }),
        Some(("odometry", topic)) if topic.starts_with('/') && topic.len() > 1 => {
            Ok(PoseSource::Odometry { topic: topic.to_string() })
        }
        Some(("odometry", topic)) => Err(format!("odometry topic '{topic}' must start with '/'")),
        _ => Err("expected tf, odometry or odometry:TOPIC".into()),
    }
}

/// A duration in seconds, `0` to `60`, as nanoseconds.
pub fn seconds_ns(text: &str) -> Result<u64, String> {
    let v: f64 = text.trim().parse().map_err(|_| format!("'{text}' is not a number of seconds"))?;
    if !(0.0..=60.0).contains(&v) {
        return Err(format!("{v} s must be 0 to 60 s"));
    }
    Ok((v * 1e9).round() as u64)
}

/// A finite number: NaN and infinities are refused (a NaN threshold compares false with everything,
/// which would turn a check off).
pub fn finite(text: &str) -> Result<f64, String> {
    let v: f64 = text.trim().parse().map_err(|_| format!("'{text}' is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{v} is not a finite number"));
    }
    Ok(v)
}

/// A range in metres, positive and finite.
pub fn metres(text: &str) -> Result<f64, String> {
    let v: f64 = text.trim().parse().map_err(|_| format!("'{text}' is not a number of metres"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("{v} m must be a positive number"));
    }
    Ok(v)
}

/// A sensor's range, metres: positive, at most 10 km (no laser or sonar reaches further; a larger value is
/// a typo that would draw rays across a city).
pub fn sensor_range(text: &str) -> Result<f64, String> {
    let v = metres(text)?;
    if v > 10_000.0 {
        return Err(format!("{v:e} m is beyond any range sensor's reach (at most 10000 m)"));
    }
    Ok(v)
}

/// A busy timeout: 0 to one day, seconds.
pub fn busy_timeout(text: &str) -> Result<f64, String> {
    let v: f64 = text.trim().parse().map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if !(0.0..=86_400.0).contains(&v) {
        return Err(format!("{v} s: must be 0 to 86400 seconds"));
    }
    Ok(v)
}

/// A count of at least 1.
/// A particle count: 10 (one of them a global proposal) to 1,000,000.
pub fn particles(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(n) if (10..=1_000_000).contains(&n) => Ok(n),
        Ok(n) => Err(format!("{n} particles: must be 10 to 1000000")),
        Err(_) => Err(format!("{text:?} is not a whole number")),
    }
}

pub fn at_least_one(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("{text:?} is not a whole number")),
    }
}

/// A probability strictly between 0 and 1.
pub fn open_probability(text: &str) -> Result<f64, String> {
    let v: f64 = text.parse().map_err(|_| format!("not a number: {text}"))?;
    if v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(format!("must be above 0 and below 1, found {v}"))
    }
}

/// A count of at least two.
pub fn at_least_two(text: &str) -> Result<usize, String> {
    let v: usize = text.parse().map_err(|_| format!("not a whole number: {text}"))?;
    if v >= 2 {
        Ok(v)
    } else {
        Err(format!("must be at least 2, found {v}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_and_say_what_is_wrong() {
        assert_eq!(finite(" -2.5 "), Ok(-2.5));
        for bad in ["nan", "NaN", "inf", "-inf", "1e999", "x"] {
            assert!(finite(bad).is_err(), "{bad}");
        }
        assert_eq!(clamp("-2,3.5"), Ok(ClampArg(Clamp { min: -2.0, max: 3.5 })));
        assert_eq!(clamp("none"), Ok(ClampArg(Clamp::NONE)));
        assert_eq!(ClampArg(Clamp::default()).to_string(), "-2,3.5");
        assert_eq!(clamp(&ClampArg(Clamp::NONE).to_string()), Ok(ClampArg(Clamp::NONE)));
        assert!(clamp("1,2,3").is_err_and(|e| e.contains("found 3")));
        assert_eq!(
            fixed_extent("-1,2,10,20"),
            Ok(Extent::Fixed { origin_m: [-1.0, 2.0], rows: 10, cols: 20 })
        );
        assert!(fixed_extent("0,0,1.5,2").is_err_and(|e| e.contains("whole")));
        assert_eq!(rotation("6,2"), Ok(RotationSearch { max_deg: 6.0, step_deg: 2.0 }));
        assert_eq!(index_range("5.."), Ok(Range { start: Some(5), end: None }));
        assert!(index_range("x..3").is_err_and(|e| e.contains("'x'")));
        let t = time_range("..30").unwrap_or_else(|e| panic!("{e}"));
        assert!(t.contains(0.0) && t.contains(29.9) && !t.contains(30.0));
        assert!(time_range("3").is_err());
    }

    #[test]
    fn pose_sources_topics_and_durations() {
        use sensorlog::bag::PoseSource;
        assert_eq!(pose_source("tf"), Ok(PoseSource::Tf));
        assert_eq!(pose_source("odometry"), Ok(PoseSource::Odometry { topic: "/odom".into() }));
        assert_eq!(
            pose_source("odometry:/wheel/odom"),
            Ok(PoseSource::Odometry { topic: "/wheel/odom".into() })
        );
        assert!(pose_source("odometry:odom").is_err_and(|e| e.contains("start with '/'")));
        assert!(pose_source("gps").is_err());
        assert_eq!(seconds_ns("0.05"), Ok(50_000_000));
        assert!(seconds_ns("-1").is_err() && seconds_ns("61").is_err() && seconds_ns("x").is_err());
        assert!(metres("0").is_err() && metres("inf").is_err() && metres("30") == Ok(30.0));
    }
}
