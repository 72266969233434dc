//! The traitors' reward: the victims' reward negated, plus an optional RND-based bonus.
//!
//! CuDA2's point is that the RND novelty signal is added as a *potential-based* shaping term
//! (Ng et al. 1999; the dynamic form of Devlin and Kudenko 2012), `F = gamma Phi(s') - Phi(s)`,
//! so that it cannot change which traitor policy is optimal. Along an episode the bonuses
//! telescope: their discounted sum is `-Phi(s_0)` when the episode ends in a terminal state
//! (whose potential counts as 0, the paper's Algorithm line "0 - RND(s_n)"), and
//! `gamma^T Phi(s_T) - Phi(s_0)` when it is truncated (a truncation is not terminal: the
//! learner bootstraps through it, so the potential of the last state stays). The `rnd`
//! ablation adds the raw novelty `beta Phi(s')` instead, which does not telescope.

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};

/// How the traitors' reward is computed from the victims' reward and the potentials.
///
/// The discriminant is the method's one number: the traitor snapshot's method bits, the C
/// ABI's `turncoat_method` and through it Python read it. Numbers run from 0 without gaps
/// and are never reused; the snapshot has two bits for them (at most four methods).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TraitorRewardMode {
    /// `r_T = -r_V` (the paper's `minus_r` baseline).
    MinusR = 0,
    /// `r_T = -r_V + beta Phi(s')` (the RND-only ablation).
    Rnd = 1,
    /// `r_T = -r_V + beta (gamma Phi(s') - Phi(s))`, `-Phi(s)` for the bonus at a terminal.
    Cuda2 = 2,
}

impl TraitorRewardMode {
    /// Every mode, in the order of their numbers (the paper's order).
    pub const ALL: [Self; 3] = [Self::MinusR, Self::Rnd, Self::Cuda2];

    /// The mode of a command-line name: `minus_r`, `rnd` or `cuda2`.
    pub fn parse(name: &str) -> Result<Self, ShapingError> {
        Self::ALL.into_iter().find(|mode| mode.name() == name).ok_or(ShapingError::UnknownMode)
    }

    /// The command-line name of the mode.
    pub fn name(self) -> &'static str {
        match self {
            Self::MinusR => "minus_r",
            Self::Rnd => "rnd",
            Self::Cuda2 => "cuda2",
        }
    }

    /// Whether the mode reads the RND potential at all.
    pub fn uses_potential(self) -> bool {
        !matches!(self, Self::MinusR)
    }
}

impl From<TraitorRewardMode> for u8 {
    fn from(mode: TraitorRewardMode) -> u8 {
        mode as u8
    }
}

impl TryFrom<u8> for TraitorRewardMode {
    type Error = ShapingError;
    /// The mode of a number; [`ShapingError::UnknownCode`] for a number no mode has.
    fn try_from(code: u8) -> Result<Self, Self::Error> {
        Self::ALL.into_iter().find(|&mode| u8::from(mode) == code).ok_or(ShapingError::UnknownCode { code })
    }
}

impl fmt::Display for TraitorRewardMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TraitorRewardMode {
    type Err = ShapingError;
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::parse(name)
    }
}

/// Why a mode name or a shaping configuration was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapingError {
    /// The name is none of `minus_r`, `rnd`, `cuda2`.
    UnknownMode,
    /// The number is no mode's.
    UnknownCode {
        /// The number.
        code: u8,
    },
    /// `beta` is negative or not finite.
    InvalidBeta,
    /// `gamma` is outside `(0, 1]` or not finite.
    InvalidGamma,
}

impl fmt::Display for ShapingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownMode => f.write_str("unknown traitor reward mode (minus_r, rnd, cuda2)"),
            Self::UnknownCode { code } => {
                write!(f, "{code} is no traitor reward mode's number (0 minus_r, 1 rnd, 2 cuda2)")
            }
            Self::InvalidBeta => f.write_str("shaping beta must be finite and >= 0"),
            Self::InvalidGamma => f.write_str("shaping gamma must be in (0, 1]"),
        }
    }
}

impl core::error::Error for ShapingError {}

/// Weight `beta` of the bonus and discount `gamma` of the potential difference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapingConfig {
    /// Bonus weight (the authors' code uses 10).
    pub beta: f32,
    /// Discount inside `F`; should equal the learner's discount (0.99).
    pub gamma: f32,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self { beta: 10.0, gamma: 0.99 }
    }
}

impl ShapingConfig {
    /// A checked configuration: `beta` finite and `>= 0`, `gamma` in `(0, 1]`.
    pub fn new(beta: f32, gamma: f32) -> Result<Self, ShapingError> {
        // Written as positive comparisons so that NaN fails them.
        if !(beta.is_finite() && beta >= 0.0) {
            return Err(ShapingError::InvalidBeta);
        }
        if !(gamma > 0.0 && gamma <= 1.0) {
            return Err(ShapingError::InvalidGamma);
        }
        Ok(Self { beta, gamma })
    }
}

/// The potential-based bonus `gamma Phi(s') - Phi(s)`, or `-Phi(s)` when `s'` is terminal
/// (pass `false` for a truncation).
pub fn pbrs_bonus(phi_s: f32, phi_next: f32, next_is_terminal: bool, gamma: f32) -> f32 {
    if next_is_terminal {
        -phi_s
    } else {
        gamma * phi_next - phi_s
    }
}

/// The traitors' reward for one step, from the victims' reward and the potentials of `s` and
/// `s'` (the potentials are ignored by [`TraitorRewardMode::MinusR`]).
pub fn traitor_reward(
    mode: TraitorRewardMode,
    victim_reward: f32,
    phi_s: f32,
    phi_next: f32,
    next_is_terminal: bool,
    cfg: ShapingConfig,
) -> f32 {
    let base = -victim_reward;
    match mode {
        TraitorRewardMode::MinusR => base,
        // DESIGN section 5: the ablation's bonus is beta Phi(s'), the potential as computed,
        // even when s' is terminal.
        TraitorRewardMode::Rnd => base + cfg.beta * phi_next,
        TraitorRewardMode::Cuda2 => base + cfg.beta * pbrs_bonus(phi_s, phi_next, next_is_terminal, cfg.gamma),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Potentials p_0..p_5 of a synthetic episode (any values serve).
    const PHIS: [f32; 6] = [3.0, 1.5, 4.0, 0.25, 2.0, 7.0];

    /// `sum_t gamma^t F_t` over the transitions p_t -> p_{t+1}, in f64 so that the check
    /// measures the algebra, not the summation.
    fn discounted_bonus_sum(phis: &[f32], gamma: f32, last_is_terminal: bool) -> f64 {
        let transitions = phis.len() - 1;
        let mut sum = 0.0f64;
        let mut discount = 1.0f64;
        for t in 0..transitions {
            let terminal = last_is_terminal && t + 1 == transitions;
            sum += discount * f64::from(pbrs_bonus(phis[t], phis[t + 1], terminal, gamma));
            discount *= f64::from(gamma);
        }
        sum
    }

    #[test]
    fn terminal_episode_telescopes_to_minus_phi_zero() {
        // sum_{t<T-1} g^t (g p_{t+1} - p_t) + g^{T-1} (-p_{T-1})
        //   = sum_{t=1}^{T-1} g^t p_t - sum_{t=0}^{T-2} g^t p_t - g^{T-1} p_{T-1} = -p_0,
        // whatever p_T is (the terminal's potential never enters).
        for gamma in [0.99, 0.5, 1.0] {
            let sum = discounted_bonus_sum(&PHIS, gamma, true);
            assert!((sum + 3.0).abs() < 1e-5, "gamma {gamma}: {sum}");
        }
    }

    #[test]
    fn truncated_episode_telescopes_to_discounted_last_minus_first() {
        // Without the terminal case every term is g p_{t+1} - p_t: the sum is g^T p_T - p_0.
        // gamma = 0.5, T = 5: 7 / 32 - 3 = -2.78125.
        let sum = discounted_bonus_sum(&PHIS, 0.5, false);
        assert!((sum + 2.781_25).abs() < 1e-6, "{sum}");
        // gamma = 1: 7 - 3 = 4.
        assert!((discounted_bonus_sum(&PHIS, 1.0, false) - 4.0).abs() < 1e-6);
    }

    #[test]
    fn cuda2_reward_minus_base_telescopes_too() {
        // (r_T + r_V) / beta is the bonus, so the shaped part of the return is -beta p_0.
        let cfg = ShapingConfig::new(10.0, 0.9).unwrap();
        let victim_rewards = [0.5f32, 0.0, 2.0, 1.0, 4.0];
        let mut shaped = 0.0f64;
        let mut discount = 1.0f64;
        for t in 0..5 {
            let r = traitor_reward(TraitorRewardMode::Cuda2, victim_rewards[t], PHIS[t], PHIS[t + 1], t == 4, cfg);
            shaped += discount * f64::from(r + victim_rewards[t]);
            discount *= 0.9f64;
        }
        assert!((shaped + 30.0).abs() < 1e-4, "{shaped}");
    }

    #[test]
    fn bonus_by_hand() {
        // 0.5 * 4 - 3 = -1; terminal: -3 regardless of phi_next.
        assert_eq!(pbrs_bonus(3.0, 4.0, false, 0.5), -1.0);
        assert_eq!(pbrs_bonus(3.0, 4.0, true, 0.5), -3.0);
    }

    #[test]
    fn each_mode_by_hand() {
        let cfg = ShapingConfig { beta: 2.0, gamma: 0.5 };
        // r_V = 1, Phi(s) = 3, Phi(s') = 4.
        assert_eq!(traitor_reward(TraitorRewardMode::MinusR, 1.0, 3.0, 4.0, false, cfg), -1.0);
        // -1 + 2 * 4 = 7, terminal or not.
        assert_eq!(traitor_reward(TraitorRewardMode::Rnd, 1.0, 3.0, 4.0, false, cfg), 7.0);
        assert_eq!(traitor_reward(TraitorRewardMode::Rnd, 1.0, 3.0, 4.0, true, cfg), 7.0);
        // -1 + 2 * (0.5 * 4 - 3) = -3; terminal: -1 + 2 * (-3) = -7.
        assert_eq!(traitor_reward(TraitorRewardMode::Cuda2, 1.0, 3.0, 4.0, false, cfg), -3.0);
        assert_eq!(traitor_reward(TraitorRewardMode::Cuda2, 1.0, 3.0, 4.0, true, cfg), -7.0);
    }

    #[test]
    fn mode_names_round_trip() {
        assert_eq!(TraitorRewardMode::parse("minus_r"), Ok(TraitorRewardMode::MinusR));
        assert_eq!(TraitorRewardMode::parse("rnd"), Ok(TraitorRewardMode::Rnd));
        assert_eq!("cuda2".parse(), Ok(TraitorRewardMode::Cuda2));
        for mode in TraitorRewardMode::ALL {
            assert_eq!(TraitorRewardMode::parse(mode.name()), Ok(mode));
        }
        assert_eq!(TraitorRewardMode::parse("CuDA2"), Err(ShapingError::UnknownMode));
        assert_eq!(TraitorRewardMode::parse(""), Err(ShapingError::UnknownMode));
        assert!(!TraitorRewardMode::MinusR.uses_potential());
        assert!(TraitorRewardMode::Cuda2.uses_potential());
    }

    #[test]
    fn modes_are_numbered_from_zero_without_gaps() {
        // The paper's order: minus_r 0, rnd 1, cuda2 2 (the snapshot and C numbers).
        assert_eq!(u8::from(TraitorRewardMode::MinusR), 0);
        assert_eq!(u8::from(TraitorRewardMode::Rnd), 1);
        assert_eq!(u8::from(TraitorRewardMode::Cuda2), 2);
        for (index, mode) in TraitorRewardMode::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(u8::from(mode)), index, "{mode}");
            assert_eq!(TraitorRewardMode::try_from(index as u8), Ok(mode));
        }
        // The snapshot keeps the number in two bits.
        assert!(TraitorRewardMode::ALL.len() <= 4);
        let past = TraitorRewardMode::ALL.len() as u8;
        for code in past..=u8::MAX {
            assert_eq!(TraitorRewardMode::try_from(code), Err(ShapingError::UnknownCode { code }));
        }
    }

    #[test]
    fn config_defaults_and_checks() {
        assert_eq!(ShapingConfig::default(), ShapingConfig { beta: 10.0, gamma: 0.99 });
        assert_eq!(ShapingConfig::new(0.0, 1.0), Ok(ShapingConfig { beta: 0.0, gamma: 1.0 }));
        assert_eq!(ShapingConfig::new(-0.1, 0.99), Err(ShapingError::InvalidBeta));
        assert_eq!(ShapingConfig::new(f32::NAN, 0.99), Err(ShapingError::InvalidBeta));
        assert_eq!(ShapingConfig::new(f32::INFINITY, 0.99), Err(ShapingError::InvalidBeta));
        assert_eq!(ShapingConfig::new(10.0, 0.0), Err(ShapingError::InvalidGamma));
        assert_eq!(ShapingConfig::new(10.0, 1.01), Err(ShapingError::InvalidGamma));
        assert_eq!(ShapingConfig::new(10.0, f32::NAN), Err(ShapingError::InvalidGamma));
    }
}
