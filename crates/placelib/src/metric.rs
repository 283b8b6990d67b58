//! Cell metrics: how much two cells agree. The match score of an alignment is the sum of `F` over the
//! cells where the two grids overlap (the paper's `M`, with footnote 2).

use serde::{Deserialize, Serialize};

/// A cell-to-cell similarity `F(S, L)` of two occupancy probabilities. It must be 0 whenever either
/// probability is exactly 0.5 (nothing known), so that unknown cells and grid extents change no score.
pub trait CellMetric: Send + Sync {
    /// `F(s, l)`.
    fn cell(&self, s: f64, l: f64) -> f64;
}

/// The built-in metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "metric", rename_all = "kebab-case")]
pub enum Metric {
    /// Langley, Pfleger and Sahami: cells are -1 below `lo`, +1 above `hi`, else 0; `F = t_S t_L`.
    Lps {
        /// Lower threshold (1/3).
        lo: f64,
        /// Upper threshold (2/3).
        hi: f64,
    },
    /// Moravec and Blackwell: `F = log2(S L + (1 - S)(1 - L)) + 1`, from 1 down to minus infinity,
    /// and exactly 0 when either cell is 0.5.
    Mb,
}

impl Metric {
    /// LPS with the paper's thresholds 1/3 and 2/3 ([`LPS_THRESHOLDS`]).
    pub const LPS: Metric = Metric::Lps { lo: LPS_THRESHOLDS.0, hi: LPS_THRESHOLDS.1 };

    /// Short name: `lps` or `mb`.
    pub fn name(&self) -> &'static str {
        match self {
            Metric::Lps { .. } => "lps",
            Metric::Mb => "mb",
        }
    }

    /// Checks the thresholds (`0 <= lo <= 0.5 <= hi <= 1`).
    pub fn validate(&self) -> crate::Result<()> {
        if let Metric::Lps { lo, hi } = *self {
            if !(0.0..=0.5).contains(&lo) || !(0.5..=1.0).contains(&hi) {
                return Err(crate::error::invalid(
                    "LPS thresholds",
                    format!("{lo}, {hi}"),
                    "need 0 <= lo <= 0.5 <= hi <= 1",
                ));
            }
        }
        Ok(())
    }
}

/// The paper's LPS thresholds `(lo, hi)`: a cell is free below 1/3, occupied above 2/3.
pub const LPS_THRESHOLDS: (f64, f64) = (1.0 / 3.0, 2.0 / 3.0);

/// The LPS ternary state of a probability.
pub fn ternary(p: f64, lo: f64, hi: f64) -> i8 {
    if p > hi {
        1
    } else if p < lo {
        -1
    } else {
        0
    }
}

impl CellMetric for Metric {
    fn cell(&self, s: f64, l: f64) -> f64 {
        match *self {
            Metric::Lps { lo, hi } => f64::from(ternary(s, lo, hi) * ternary(l, lo, hi)),
            Metric::Mb => {
                if s == 0.5 || l == 0.5 {
                    0.0
                } else {
                    (s * l + (1.0 - s) * (1.0 - l)).log2() + 1.0
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lps_by_the_paper() {
        let m = Metric::LPS;
        assert_eq!(m.cell(0.9, 0.8), 1.0);
        assert_eq!(m.cell(0.1, 0.2), 1.0);
        assert_eq!(m.cell(0.9, 0.1), -1.0);
        assert_eq!(m.cell(0.1, 0.7), -1.0);
        assert_eq!(m.cell(0.5, 0.9), 0.0);
        assert_eq!(m.cell(0.6, 0.9), 0.0);
    }

    #[test]
    fn mb_by_the_paper() {
        let m = Metric::Mb;
        assert_eq!(m.cell(1.0, 1.0), 1.0);
        assert_eq!(m.cell(0.0, 0.0), 1.0);
        assert_eq!(m.cell(1.0, 0.0), f64::NEG_INFINITY);
        assert_eq!(m.cell(0.5, 0.3), 0.0);
        assert_eq!(m.cell(0.3, 0.5), 0.0);
        // 0.9 and 0.8: log2(0.72 + 0.02) + 1
        assert!((m.cell(0.9, 0.8) - (0.74f64.log2() + 1.0)).abs() < 1e-15);
        assert!(m.cell(0.9, 0.2) < 0.0);
    }
}
