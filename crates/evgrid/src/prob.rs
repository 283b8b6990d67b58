//! Probabilities and log-odds as distinct types.

use crate::error::{GridError, Result};
use serde::{Deserialize, Serialize};

/// An occupancy probability in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
pub struct Probability(f64);

impl Probability {
    /// The prior: nothing known.
    pub const UNKNOWN: Probability = Probability(0.5);

    /// A probability; `Err` unless `p` is a number in [0, 1].
    pub fn new(p: f64) -> Result<Self> {
        if (0.0..=1.0).contains(&p) {
            Ok(Self(p))
        } else {
            Err(GridError::BadProbability { index: 0, value: p })
        }
    }
    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
    /// `ln(p / (1 - p))`; 0 and 1 map to minus and plus infinity.
    pub fn to_log_odds(self) -> LogOdds {
        LogOdds((self.0 / (1.0 - self.0)).ln() as f32)
    }
}

/// Log-odds `ln(p / (1 - p))` of occupancy, as stored in grid cells. Infinite values stand for
/// certainty (p exactly 0 or 1); NaN never occurs.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default, Serialize, Deserialize)]
pub struct LogOdds(pub f32);

impl LogOdds {
    /// No evidence either way (p = 0.5).
    pub const ZERO: LogOdds = LogOdds(0.0);

    /// The probability `1 / (1 + e^-l)`.
    pub fn to_probability(self) -> Probability {
        let l = f64::from(self.0);
        Probability(if l >= 0.0 { 1.0 / (1.0 + (-l).exp()) } else { l.exp() / (1.0 + l.exp()) })
    }
}

/// Bounds on a cell's log-odds, so that a cell never becomes too certain to change (OctoMap's defaults
/// are -2.0 and 3.5, p 0.12 and 0.97).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Clamp {
    /// Lowest log-odds.
    pub min: f32,
    /// Highest log-odds.
    pub max: f32,
}

impl Default for Clamp {
    fn default() -> Self {
        Self { min: -2.0, max: 3.5 }
    }
}

impl Clamp {
    /// No bounds: evidence accumulates without limit.
    pub const NONE: Clamp = Clamp { min: f32::NEG_INFINITY, max: f32::INFINITY };

    /// Checks `min <= 0 <= max` and that neither is NaN.
    pub fn validate(&self) -> Result<()> {
        if self.min.is_nan() || self.max.is_nan() || self.min > 0.0 || self.max < 0.0 {
            return Err(crate::error::invalid(
                "clamping bounds",
                format!("[{}, {}]", self.min, self.max),
                "need min <= 0 <= max",
            ));
        }
        Ok(())
    }
    /// `l` clamped into the bounds.
    pub fn apply(&self, l: f32) -> f32 {
        l.clamp(self.min, self.max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn probability_log_odds_round_trip(p in 1e-6f64..(1.0 - 1e-6)) {
            let back = Probability::new(p).map(|q| q.to_log_odds().to_probability().get()).unwrap_or(f64::NAN);
            // f32 log-odds keep about 7 significant digits of the odds.
            prop_assert!((back - p).abs() <= 1e-6 * p.max(1e-3), "{} -> {}", p, back);
        }

        #[test]
        fn clamping_bounds_hold(l in -1e6f32..1e6, lo in -10f32..0.0, hi in 0f32..10.0) {
            let c = Clamp { min: lo, max: hi };
            let v = c.apply(l);
            prop_assert!(v >= lo && v <= hi);
        }
    }

    #[test]
    fn certainty_is_infinite_log_odds() {
        assert_eq!(Probability::new(1.0).map(|p| p.to_log_odds().0).ok(), Some(f32::INFINITY));
        assert_eq!(Probability::new(0.0).map(|p| p.to_log_odds().0).ok(), Some(f32::NEG_INFINITY));
        assert_eq!(LogOdds(f32::INFINITY).to_probability().get(), 1.0);
        assert_eq!(LogOdds(f32::NEG_INFINITY).to_probability().get(), 0.0);
        assert!(Probability::new(f64::NAN).is_err() && Probability::new(1.01).is_err());
        assert!(Clamp { min: 1.0, max: 2.0 }.validate().is_err());
    }
}
