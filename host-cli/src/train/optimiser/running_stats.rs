//! Running mean and variance (Chan et al.'s parallel update), for EPyMARL's
//! `standardise_rewards`: rewards are divided by the running standard deviation after the
//! running mean is subtracted.

use serde::{Deserialize, Serialize};

/// EPyMARL's `RunningMeanStd` for one scalar stream.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningStats {
    pub mean: f64,
    pub var: f64,
    pub count: f64,
}

impl Default for RunningStats {
    /// EPyMARL's start: mean 0, variance 1, a tiny pseudo-count so the first batch dominates.
    fn default() -> Self {
        Self { mean: 0.0, var: 1.0, count: 1e-4 }
    }
}

impl RunningStats {
    /// Folds a batch of values into the statistics.
    pub fn update(&mut self, values: &[f32]) {
        if values.is_empty() {
            return;
        }
        let n = values.len() as f64;
        let batch_mean = values.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
        let batch_var = values.iter().map(|&x| (f64::from(x) - batch_mean).powi(2)).sum::<f64>() / n;
        let delta = batch_mean - self.mean;
        let total = self.count + n;
        let m2 = self.var * self.count + batch_var * n + delta * delta * self.count * n / total;
        self.mean += delta * n / total;
        self.var = m2 / total;
        self.count = total;
    }

    /// `(x - mean) / std`; the tiny floor keeps an all-equal stream finite.
    pub fn standardise(&self, x: f32) -> f32 {
        ((f64::from(x) - self.mean) / (self.var + 1e-8).sqrt()) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two batches give the statistics of their union (up to the pseudo-count).
    #[test]
    fn matches_the_union_of_batches() {
        let mut stats = RunningStats::default();
        stats.update(&[1.0, 2.0, 3.0]);
        stats.update(&[4.0, 5.0]);
        assert!((stats.mean - 3.0).abs() < 1e-3, "{stats:?}");
        assert!((stats.var - 2.0).abs() < 1e-3, "{stats:?}");
        assert!((stats.standardise(3.0)).abs() < 1e-3);
    }
}
