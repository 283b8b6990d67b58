//! A laser's no-return value found in its readings: some sensors (and the logs written from them without
//! a `PARAM` line or an honest `range_max`) report "no echo" as one fixed range, such as 50.0 m, or two
//! neighbouring ones (51.05 and 51.1 m). Taken as ranges, those readings draw fans of long rays through
//! walls into a grid. They show as a spike: many identical readings at the very top of the log's range
//! distribution, with almost nothing just below them, which real surfaces never make (ranges to walls
//! spread continuously).
//!
//! The rule, on every finite reading of a log's laser scans (up to [`MAX_RANGE_LOOKED_AT_M`]): looking
//! down from the largest, the first window of [`TOP_WIDTH_M`] (two bins of 0.1 m) holding at least
//! [`MIN_COUNT`] readings, [`MIN_CONTRAST`] times as many as lie above it (a stray reading or two above
//! the code, a glitch, does not hide it) and as many as lie in the [`BELOW_WIDTH_M`] just below it, and
//! at most [`MAX_DISTINCT_VALUES`] distinct values, is the no-return spike. No share of all readings is
//! asked for: the public logs' spikes hold 0.02% to 2.5% of their readings (620 readings of 50.0 m,
//! 4,172 of 81.83 m in the shared Intel log, 36,004 of 81.91 m in the Freiburg 079 one, where `PARAM`
//! says 80.99). The no-return range is the spike's smallest value: readings at or above it are no
//! return (the strays above it included). A noise-free simulated wall measured identically many times
//! with nothing near it would pass the rule too; a real sensor's noise spreads such readings.
//!
//! ```
//! use sensorlog::noreturn::find_no_return;
//!
//! // A corridor seen by a laser whose no-return value is 50 m: ranges spread up to 12 m, then a spike.
//! let mut ranges: Vec<f64> = (0..20_000).map(|i| 0.5 + (i % 1150) as f64 * 0.01).collect();
//! ranges.extend(std::iter::repeat_n(50.0f64, 600));
//! let found = find_no_return(ranges.iter().copied()).expect("a spike");
//! assert_eq!((found.range_m, found.count), (50.0, 600));
//! // Without the spike, nothing is found: the largest ranges are walls.
//! assert!(find_no_return(ranges[..20_000].iter().copied()).is_none());
//! ```

/// Readings within this distance of the largest one form the top (metres).
pub const TOP_WIDTH_M: f64 = 0.2;
/// The width of the band just below the top that must be nearly empty (metres).
pub const BELOW_WIDTH_M: f64 = 1.0;
/// Most distinct values a spike holds (a value, its float neighbours, a second code).
pub const MAX_DISTINCT_VALUES: usize = 4;
/// Readings beyond this range (metres) are not looked at (no laser reaches it; a log's garbage may).
pub const MAX_RANGE_LOOKED_AT_M: f64 = 10_000.0;
/// Histogram bin, metres: [`TOP_WIDTH_M`] is two bins.
const BIN_M: f64 = 0.1;
/// Fewest readings in a spike.
pub const MIN_COUNT: u64 = 50;
/// A spike holds at least this many times as many readings as the band below it.
pub const MIN_CONTRAST: f64 = 10.0;

/// A no-return value found in a log's readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoReturn {
    /// Readings at or above this range (metres) are no return.
    pub range_m: f64,
    /// The largest value of the spike (metres; equal to `range_m` when it is one value).
    pub top_m: f64,
    /// Readings in the spike.
    pub count: u64,
    /// Finite readings looked at.
    pub readings: u64,
}

impl NoReturn {
    /// One line for a user: the value, the count, what is done with it.
    pub fn describe(&self) -> String {
        let values = if self.top_m > self.range_m {
            format!("{:.2} to {:.2} m", self.range_m, self.top_m)
        } else {
            format!("{:.2} m", self.range_m)
        };
        format!(
            "{} of {} readings are {values}, a spike at the top of the log's ranges: taken as the laser's \
             no-return value (a max range given overrides it)",
            self.count, self.readings
        )
    }
}

/// Finds a no-return spike among `ranges` (metres; non-finite and negative values are ignored), by the
/// rule of the module documentation. Three passes over the iterator's values; memory: a histogram of
/// 0.1 m bins up to the largest reading.
pub fn find_no_return<I>(ranges: I) -> Option<NoReturn>
where
    I: IntoIterator<Item = f64>,
    I::IntoIter: Clone,
{
    let it = ranges.into_iter();
    let usable = |v: &f64| v.is_finite() && *v >= 0.0 && *v <= MAX_RANGE_LOOKED_AT_M;
    let (mut readings, mut top) = (0u64, f64::NEG_INFINITY);
    for v in it.clone().filter(usable) {
        readings += 1;
        top = top.max(v);
    }
    if readings == 0 {
        return None;
    }
    let bin = |v: f64| (v / BIN_M) as usize;
    let mut hist = vec![0u64; bin(top) + 1];
    for v in it.clone().filter(usable) {
        hist[bin(v)] += 1;
    }
    let below_bins = (BELOW_WIDTH_M / BIN_M).round() as usize;
    let mut above = 0u64;
    // Windows of two bins, from the top down; `above` counts the readings above the window.
    for b in (1..hist.len()).rev() {
        let count = hist[b] + hist[b - 1];
        let below: u64 = hist[(b - 1).saturating_sub(below_bins)..b - 1].iter().sum();
        let contrast = |n: u64| count as f64 >= MIN_CONTRAST * n as f64;
        if count >= MIN_COUNT && contrast(above) && contrast(below) {
            return spike_in(it, usable, (b - 1) as f64 * BIN_M, (b + 1) as f64 * BIN_M, readings);
        }
        above += hist[b];
        if above as f64 * MIN_CONTRAST > readings as f64 {
            // Too much lies above for any window further down to stand out.
            return None;
        }
    }
    None
}

/// The spike whose readings lie in `[lo, hi)` (metres), if they hold at most [`MAX_DISTINCT_VALUES`]
/// distinct values.
fn spike_in(
    it: impl Iterator<Item = f64>,
    usable: impl Fn(&f64) -> bool,
    lo: f64,
    hi: f64,
    readings: u64,
) -> Option<NoReturn> {
    let mut distinct: Vec<f64> = Vec::with_capacity(MAX_DISTINCT_VALUES);
    let mut count = 0u64;
    for v in it.filter(|v| usable(v) && (lo..hi).contains(v)) {
        count += 1;
        if !distinct.contains(&v) {
            if distinct.len() == MAX_DISTINCT_VALUES {
                return None;
            }
            distinct.push(v);
        }
    }
    let range_m = distinct.iter().copied().fold(f64::INFINITY, f64::min);
    let top_m = distinct.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(NoReturn { range_m, top_m, count, readings })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ranges of an office: walls between 0.3 and `far` metres, spread evenly.
    fn office(n: usize, far: f64) -> Vec<f64> {
        (0..n).map(|i| 0.3 + (far - 0.3) * ((i * 7919) % n) as f64 / n as f64).collect()
    }

    #[test]
    fn one_value_and_two_neighbouring_values_are_found() {
        let mut r = office(100_000, 25.0);
        r.extend(std::iter::repeat_n(50.0f64, 620));
        let f = find_no_return(r.iter().copied()).unwrap_or_else(|| panic!("no spike found"));
        assert_eq!((f.range_m, f.top_m, f.count, f.readings), (50.0, 50.0, 620, 100_620));
        let mut r = office(100_000, 25.0);
        r.extend((0..647).map(|i| if i % 3 == 0 { 51.05f64 } else { 51.1 }));
        let f = find_no_return(r.iter().copied()).unwrap_or_else(|| panic!("no spike found"));
        assert_eq!((f.range_m, f.top_m, f.count), (51.05, 51.1, 647));
        assert!(f.describe().contains("51.05 to 51.10 m"), "{}", f.describe());
    }

    #[test]
    fn a_stray_reading_above_the_code_does_not_hide_it() {
        let mut r = office(100_000, 25.0);
        r.extend(std::iter::repeat_n(50.0f64, 620));
        r.push(65.3);
        let f = find_no_return(r.iter().copied()).unwrap_or_else(|| panic!("no spike found"));
        assert_eq!((f.range_m, f.top_m, f.count), (50.0, 50.0, 620));
    }

    #[test]
    fn ranges_that_spread_to_the_top_are_no_spike() {
        // A long hall: the largest ranges are walls, many readings near them.
        assert!(find_no_return(office(100_000, 25.0)).is_none());
        // Few identical readings at the top: a wall seen twice, not a sensor code.
        let mut r = office(100_000, 25.0);
        r.extend(std::iter::repeat_n(30.0f64, 49));
        assert!(find_no_return(r.iter().copied()).is_none());
        // Many identical values but with as many readings just below: a surface, not a code.
        let mut r = office(10_000, 25.0);
        r.extend(std::iter::repeat_n(30.0f64, 200));
        r.extend((0..100).map(|i| 29.0 + i as f64 * 0.005));
        assert!(find_no_return(r.iter().copied()).is_none());
        // Many distinct values at the top: quantised readings of a far wall.
        let mut r = office(10_000, 25.0);
        r.extend((0..500).map(|i| 40.0 + (i % 10) as f64 * 0.01));
        assert!(find_no_return(r.iter().copied()).is_none());
        // A spike in a long log is a spike all the same.
        let mut r = office(1_000_000, 25.0);
        r.extend(std::iter::repeat_n(50.0f64, 60));
        assert!(find_no_return(r.iter().copied()).is_some());
        assert!(find_no_return(std::iter::empty::<f64>()).is_none());
        assert!(find_no_return([f64::NAN, f64::INFINITY, -1.0]).is_none());
    }
}
