//! Statistics over seeds: mean, sample standard deviation and a Student-t 95% confidence
//! interval of the mean.

use serde::{Deserialize, Serialize};

/// The two-sided 97.5% quantile of Student's t with `df` degrees of freedom (df 1..=30 from
/// the table, then the normal's 1.96 as the limit).
pub fn t_975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => TABLE[df - 1],
        _ => 1.96,
    }
}

/// A sample's summary.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n - 1); 0 for one value.
    pub sd: f64,
    /// Half-width of the 95% confidence interval of the mean (none for one value).
    pub ci95: Option<f64>,
}

impl Spread {
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n.max(1) as f64;
        let sd = if n > 1 { (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 };
        let ci95 = (n > 1).then(|| t_975(n - 1) * sd / (n as f64).sqrt());
        Self { n, mean, sd, ci95 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_matches_a_hand_computation() {
        // 0.2, 0.4, 0.6: mean 0.4, squares 0.04 + 0 + 0.04 over 2 -> sd 0.2,
        // half-width 4.303 * 0.2 / sqrt(3) = 0.49687.
        let s = Spread::of(&[0.2, 0.4, 0.6]);
        assert!((s.mean - 0.4).abs() < 1e-12);
        assert!((s.sd - 0.2).abs() < 1e-12);
        assert!((s.ci95.unwrap() - 0.496_87).abs() < 1e-5, "{:?}", s.ci95);
        let one = Spread::of(&[0.7]);
        assert_eq!((one.n, one.mean, one.sd), (1, 0.7, 0.0));
        assert_eq!(one.ci95, None);
        assert_eq!(t_975(5), 2.571);
        assert_eq!(t_975(100), 1.96);
    }
}
