//! The experiments' statistics, each computed once: means with their standard errors and 95%
//! intervals (Student's t, from statrs), and the reliability bins and expected calibration error of
//! stated probabilities. AUROC and the clustering indices are placelib's (`openset::auroc`,
//! `discovery::adjusted_rand_index`): recognition itself uses them.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The 97.5% quantile of Student's t with `df` degrees of freedom (the half-width of a 95% interval in
/// standard errors); the normal's 1.959964 when `df` is 0 (one value has no spread to scale).
pub fn t975(df: usize) -> f64 {
    const NORMAL_975: f64 = 1.959_963_984_540_054;
    if df == 0 {
        return NORMAL_975;
    }
    StudentsT::new(0.0, 1.0, df as f64).map_or(NORMAL_975, |t| t.inverse_cdf(0.975))
}

/// Mean, standard error of the mean and the 95% interval (Student's t with `n - 1` degrees of
/// freedom) of `v`; NaN for an empty `v`, a zero-width interval for one value.
pub fn mean_se(v: &[f64]) -> (f64, f64, [f64; 2]) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN, [f64::NAN, f64::NAN]);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 { v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    let se = (var / n).sqrt();
    let h = t975(v.len() - 1) * se;
    (m, se, [m - h, m + h])
}

/// Mean and 95% interval of a fraction over a few samples (grid sets): [`mean_se`]'s, clamped to 0..1.
pub fn fraction_ci95(v: &[f64]) -> (f64, [f64; 2]) {
    let (m, _, [lo, hi]) = mean_se(v);
    (m, [lo.max(0.0), hi.min(1.0)])
}

/// One bin of a reliability diagram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReliabilityBin {
    /// Lower edge of the stated probability.
    pub low: f64,
    /// Upper edge.
    pub high: f64,
    /// Predictions in the bin.
    pub count: usize,
    /// Mean stated probability of the predicted place.
    pub confidence: f64,
    /// Fraction of them right.
    pub accuracy: f64,
}

/// Expected calibration error of reliability bins: `sum_b n_b / n |accuracy_b - confidence_b|`.
pub fn expected_calibration_error(bins: &[ReliabilityBin]) -> f64 {
    let n = bins.iter().map(|b| b.count).sum::<usize>().max(1) as f64;
    bins.iter().filter(|b| b.count > 0).map(|b| b.count as f64 / n * (b.accuracy - b.confidence).abs()).sum()
}

/// The expected calibration error over `bins` equal-width bins of the stated probability of the
/// predicted place, and the bins (`(stated probability, right)` per prediction).
pub fn calibration_error(predictions: &[(f64, bool)], bins: usize) -> (f64, Vec<ReliabilityBin>) {
    let bins = bins.max(1);
    let mut sum_conf = vec![0.0; bins];
    let mut right = vec![0usize; bins];
    let mut count = vec![0usize; bins];
    for &(p, ok) in predictions {
        let b = ((p.clamp(0.0, 1.0) * bins as f64) as usize).min(bins - 1);
        sum_conf[b] += p;
        count[b] += 1;
        right[b] += usize::from(ok);
    }
    let out: Vec<ReliabilityBin> = (0..bins)
        .map(|b| {
            let c = count[b].max(1) as f64;
            ReliabilityBin {
                low: b as f64 / bins as f64,
                high: (b + 1) as f64 / bins as f64,
                count: count[b],
                confidence: sum_conf[b] / c,
                accuracy: right[b] as f64 / c,
            }
        })
        .collect();
    (expected_calibration_error(&out), out)
}

/// Reliability bins of several runs pooled (the same bins, counts added, means weighted by them), and
/// their expected calibration error.
pub fn pool_bins(runs: &[&[ReliabilityBin]]) -> (f64, Vec<ReliabilityBin>) {
    let Some(first) = runs.first() else { return (f64::NAN, Vec::new()) };
    let mut bins: Vec<ReliabilityBin> =
        first.iter().map(|b| ReliabilityBin { count: 0, confidence: 0.0, accuracy: 0.0, ..*b }).collect();
    for r in runs {
        for (b, x) in bins.iter_mut().zip(r.iter()) {
            b.count += x.count;
            b.confidence += x.confidence * x.count as f64;
            b.accuracy += x.accuracy * x.count as f64;
        }
    }
    for b in bins.iter_mut().filter(|b| b.count > 0) {
        b.confidence /= b.count as f64;
        b.accuracy /= b.count as f64;
    }
    (expected_calibration_error(&bins), bins)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_tables() {
        // Student's t 97.5% quantiles from the printed tables, to their three decimals.
        for (df, t) in
            [(1, 12.706), (2, 4.303), (4, 2.776), (10, 2.228), (11, 2.201), (30, 2.042), (120, 1.980)]
        {
            assert!((t975(df) - t).abs() < 6e-4, "df {df}: {} against {t}", t975(df));
        }
        assert!((t975(100_000) - 1.95996).abs() < 1e-3);
    }

    #[test]
    fn mean_and_interval_by_hand() {
        // 0.2, 0.4, 0.6: mean 0.4, sd 0.2, se 0.2 / sqrt(3), half-width t(2) se = 4.303 * 0.11547.
        let (m, se, ci) = mean_se(&[0.2, 0.4, 0.6]);
        assert!((m - 0.4).abs() < 1e-12 && (se - 0.2 / 3f64.sqrt()).abs() < 1e-12);
        assert!((ci[1] - m - 0.496_8).abs() < 1e-3 && (m - ci[0] - 0.496_8).abs() < 1e-3, "{ci:?}");
        assert_eq!(fraction_ci95(&[0.2, 0.4, 0.6]).1, [0.0, ci[1]]);
        assert_eq!(mean_se(&[0.7]), (0.7, 0.0, [0.7, 0.7]));
        assert!(mean_se(&[]).0.is_nan());
    }

    #[test]
    fn calibration_error_of_known_predictions() {
        // Two at 0.85 (one right), two at 0.35 (none right): |0.5 - 0.85| / 2 + |0 - 0.35| / 2 = 0.35.
        let (ece, bins) = calibration_error(&[(0.85, true), (0.85, false), (0.35, false), (0.35, false)], 10);
        assert!((ece - 0.35).abs() < 1e-12, "{ece}");
        assert_eq!((bins[8].count, bins[3].count), (2, 2));
        let (perfect, _) = calibration_error(&[(1.0, true), (1.0, true)], 10);
        assert_eq!(perfect, 0.0);
    }

    #[test]
    fn pooled_bins_are_the_bins_of_the_pooled_predictions() {
        let a = [(0.85, true), (0.35, false), (0.95, true)];
        let b = [(0.85, false), (0.35, false), (0.15, true)];
        let (_, ba) = calibration_error(&a, 10);
        let (_, bb) = calibration_error(&b, 10);
        let (ece, pooled) = pool_bins(&[&ba, &bb]);
        let all: Vec<_> = a.iter().chain(&b).copied().collect();
        let (ece_all, bins_all) = calibration_error(&all, 10);
        assert!((ece - ece_all).abs() < 1e-12, "{ece} against {ece_all}");
        for (p, q) in pooled.iter().zip(&bins_all) {
            assert_eq!(p.count, q.count);
            assert!((p.confidence - q.confidence).abs() < 1e-12 && (p.accuracy - q.accuracy).abs() < 1e-12);
        }
    }
}
