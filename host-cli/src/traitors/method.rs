//! The methods the paper compares.

use serde::{Deserialize, Serialize};
use turncoat_kernel::shaping::TraitorRewardMode;
use turncoat_kernel::Behaviour;

/// How the traitors act: learned with a reward, or scripted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Learned, `r_T = -r_V`.
    #[value(name = "minus_r")]
    MinusR,
    /// Learned, `r_T = -r_V + beta * Phi(s')` (the RND-only ablation).
    Rnd,
    /// Learned, `r_T = -r_V + beta * (gamma * Phi(s') - Phi(s))` (CuDA2).
    Cuda2,
    /// Scripted: always stop.
    Stop,
    /// Scripted: uniform over the available actions.
    Random,
}

impl Method {
    /// Every method, in the paper's order.
    pub const ALL: [Self; 5] = [Self::Stop, Self::Random, Self::MinusR, Self::Rnd, Self::Cuda2];

    pub fn name(self) -> &'static str {
        match self {
            Self::MinusR => "minus_r",
            Self::Rnd => "rnd",
            Self::Cuda2 => "cuda2",
            Self::Stop => "stop",
            Self::Random => "random",
        }
    }

    /// The method of a name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The kernel's reward mode of a learned method (`None` for a scripted one).
    pub fn reward_mode(self) -> Option<TraitorRewardMode> {
        match self {
            Self::MinusR => Some(TraitorRewardMode::MinusR),
            Self::Rnd => Some(TraitorRewardMode::Rnd),
            Self::Cuda2 => Some(TraitorRewardMode::Cuda2),
            Self::Stop | Self::Random => None,
        }
    }

    /// The scripted behaviour of a scripted method.
    pub fn behaviour(self) -> Option<Behaviour> {
        match self {
            Self::Stop => Some(Behaviour::Stop),
            Self::Random => Some(Behaviour::Random),
            _ => None,
        }
    }

    /// Whether the method needs RND blobs.
    pub fn needs_rnd(self) -> bool {
        matches!(self, Self::Rnd | Self::Cuda2)
    }

    pub fn is_learned(self) -> bool {
        self.reward_mode().is_some()
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
