//! Burda et al.'s scaling of RND, as the `normalised` recipe uses it:
//!
//! - the predictor's input is whitened by running statistics of the (scaled) input, one mean
//!   and variance per value, started from the pre-training's random play and updated with
//!   every round's states before the predictor learns on them;
//! - the potential is divided by a running standard deviation of its discounted sum along
//!   each episode, `R_t = gamma R_{t-1} + Phi(s_t)` with `R` zero before an episode's first
//!   state (Burda's `RewardForwardFilter`, episodic here because the potential is).
//!
//! The statistics are EPyMARL's / Burda's `RunningMeanStd` (mean 0, variance 1, a pseudo-
//! count of 1e-4 at the start); the kernel receives them as [`RndSettings`].

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use turncoat_kernel::tmdp::rnd_rules::{PotentialRules, RndSettings};

use crate::train::optimiser::running_stats::RunningStats;

/// Discount of the potential's running sum (Burda's intrinsic gamma).
pub const FILTER_GAMMA: f64 = 0.99;
/// Added to a variance before its square root, so a constant stream stays finite.
const VARIANCE_FLOOR: f64 = 1e-8;

/// The running statistics of a `normalised` run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RndNormaliser {
    /// One stream per input value.
    pub inputs: Vec<RunningStats>,
    /// The discounted sums of the raw potential.
    pub returns: RunningStats,
}

impl RndNormaliser {
    pub fn new(width: usize) -> Self {
        Self { inputs: vec![RunningStats::default(); width], returns: RunningStats::default() }
    }

    pub fn width(&self) -> usize {
        self.inputs.len()
    }

    /// Folds rows of scaled inputs into the input statistics.
    pub fn fold_inputs(&mut self, rows: &[f32]) -> Result<()> {
        let width = self.width();
        ensure!(
            width > 0 && rows.len().is_multiple_of(width),
            "RND inputs of {} values are not rows of {width}",
            rows.len()
        );
        let mut column = Vec::with_capacity(rows.len() / width);
        for (i, stats) in self.inputs.iter_mut().enumerate() {
            column.clear();
            column.extend(rows.iter().skip(i).step_by(width));
            stats.update(&column);
        }
        Ok(())
    }

    /// Folds one episode's raw potentials, state by state, into the returns' statistics.
    pub fn fold_episode_potentials(&mut self, potentials: &[f32]) {
        let mut sum = 0.0f64;
        let returns: Vec<f32> = potentials
            .iter()
            .map(|&phi| {
                sum = FILTER_GAMMA * sum + f64::from(phi);
                sum as f32
            })
            .collect();
        self.returns.update(&returns);
    }

    /// The kernel's settings of these statistics under `rules`.
    pub fn settings(&self, rules: PotentialRules) -> Result<RndSettings> {
        let mean: Vec<f32> = self.inputs.iter().map(|s| s.mean as f32).collect();
        let std: Vec<f32> = self.inputs.iter().map(|s| (s.var + VARIANCE_FLOOR).sqrt() as f32).collect();
        let scale = (1.0 / (self.returns.var + VARIANCE_FLOOR).sqrt()) as f32;
        RndSettings::new(rules, &mean, &std, scale).map_err(|e| anyhow!("RND normalisation: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two rows of two values: the columns are (1, 3) and (2, 6); with the pseudo-count of
    /// 1e-4 the means are 2 and 4 and the variances 1 and 4 within 1e-3.
    #[test]
    fn input_statistics_by_hand() {
        let mut n = RndNormaliser::new(2);
        n.fold_inputs(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        let s = n.settings(PotentialRules::NORMALISED).unwrap();
        assert!((s.mean()[0] - 2.0).abs() < 1e-3 && (s.mean()[1] - 4.0).abs() < 1e-3, "{:?}", s.mean());
        assert!((s.std()[0] - 1.0).abs() < 1e-3 && (s.std()[1] - 2.0).abs() < 1e-3, "{:?}", s.std());
        assert!(n.fold_inputs(&[1.0, 2.0, 3.0]).is_err());
    }

    /// Potentials 1, 1, 1: sums 1, 1.99, 2.9701, mean 1.98670, population variance
    /// ((1 - m)^2 + (1.99 - m)^2 + (2.9701 - m)^2) / 3 = 0.64689; the scale is its inverse
    /// square root, 1.24333 (the pseudo-count moves each by about 2e-4).
    #[test]
    fn the_potentials_scale_by_hand() {
        let mut n = RndNormaliser::new(2);
        n.fold_episode_potentials(&[1.0, 1.0, 1.0]);
        let s = n.settings(PotentialRules::NORMALISED).unwrap();
        assert!((n.returns.mean - 1.98670).abs() < 5e-4, "{:?}", n.returns);
        assert!((n.returns.var - 0.64689).abs() < 5e-4, "{:?}", n.returns);
        assert!((s.phi_scale() - 1.24333).abs() < 5e-4, "{}", s.phi_scale());
        // A second episode starts its sum again from zero: 2 -> mean of 1, 1.99, 2.9701, 2.
        n.fold_episode_potentials(&[2.0]);
        assert!((n.returns.mean - (1.0 + 1.99 + 2.9701 + 2.0) / 4.0).abs() < 1e-3, "{:?}", n.returns);
    }
}
