//! The methods the paper compares: a learned method is a kernel reward mode, a scripted one a
//! kernel behaviour, and both take their names from the kernel.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use turncoat_kernel::tmdp::shaping::TraitorRewardMode;
use turncoat_kernel::Behaviour;

/// How the traitors act: learned with a reward, or scripted.
///
/// Ordered learned before scripted, each in the kernel's order (the summaries' groups sort so).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// Learned with the kernel's reward mode (`minus_r`, `rnd`, `cuda2`).
    Learned(TraitorRewardMode),
    /// Scripted with the kernel's behaviour (`stop`, `random`); evaluated, not trained.
    Scripted(Behaviour),
}

/// The behaviours a scripted traitor can follow.
const SCRIPTED: [Behaviour; 2] = [Behaviour::Stop, Behaviour::Random];
const COUNT: usize = SCRIPTED.len() + TraitorRewardMode::ALL.len();

impl Method {
    /// Learned, `r_T = -r_V`.
    pub const MINUS_R: Self = Self::Learned(TraitorRewardMode::MinusR);
    /// Learned, `r_T = -r_V + beta * Phi(s')` (the RND-only ablation).
    pub const RND: Self = Self::Learned(TraitorRewardMode::Rnd);
    /// Learned, `r_T = -r_V + beta * (gamma * Phi(s') - Phi(s))` (CuDA2).
    pub const CUDA2: Self = Self::Learned(TraitorRewardMode::Cuda2);
    /// Scripted: always stop.
    pub const STOP: Self = Self::Scripted(Behaviour::Stop);
    /// Scripted: uniform over the available actions.
    pub const RANDOM: Self = Self::Scripted(Behaviour::Random);

    /// Every method in the paper's order: the scripted ones, then the kernel's reward modes.
    pub const ALL: [Self; COUNT] = {
        let mut all = [Self::STOP; COUNT];
        let mut i = 0;
        while i < COUNT {
            all[i] = if i < SCRIPTED.len() {
                Self::Scripted(SCRIPTED[i])
            } else {
                Self::Learned(TraitorRewardMode::ALL[i - SCRIPTED.len()])
            };
            i += 1;
        }
        all
    };

    /// The method's name: its reward mode's or its behaviour's.
    pub fn name(self) -> &'static str {
        match self {
            Self::Learned(mode) => mode.name(),
            Self::Scripted(behaviour) => behaviour.name(),
        }
    }

    /// The method of a name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The kernel's reward mode of a learned method (`None` for a scripted one).
    pub fn reward_mode(self) -> Option<TraitorRewardMode> {
        match self {
            Self::Learned(mode) => Some(mode),
            Self::Scripted(_) => None,
        }
    }

    /// The scripted behaviour of a scripted method.
    pub fn behaviour(self) -> Option<Behaviour> {
        match self {
            Self::Scripted(behaviour) => Some(behaviour),
            Self::Learned(_) => None,
        }
    }

    /// Whether the method needs RND blobs: whether its reward reads the potential.
    pub fn needs_rnd(self) -> bool {
        self.reward_mode().is_some_and(TraitorRewardMode::uses_potential)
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

impl Serialize for Method {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Method {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        Self::parse(&name).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|m| m.name()).collect();
            serde::de::Error::custom(format_args!("unknown method {name:?} (one of {})", names.join(", ")))
        })
    }
}

impl clap::ValueEnum for Method {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_take_the_kernels_names_and_round_trip() {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(names, ["stop", "random", "minus_r", "rnd", "cuda2"]);
        for method in Method::ALL {
            assert_eq!(Method::parse(method.name()), Some(method));
            let json = serde_json::to_string(&method).unwrap();
            assert_eq!(json, format!("\"{}\"", method.name()));
            assert_eq!(serde_json::from_str::<Method>(&json).unwrap(), method);
            assert_eq!(<Method as clap::ValueEnum>::from_str(method.name(), false), Ok(method));
        }
        assert!(serde_json::from_str::<Method>("\"focus-fire\"").is_err());
        assert_eq!(Method::parse("CuDA2"), None);
    }

    #[test]
    fn rnd_is_needed_exactly_by_the_rewards_that_read_the_potential() {
        let needing: Vec<Method> = Method::ALL.into_iter().filter(|m| m.needs_rnd()).collect();
        assert_eq!(needing, [Method::RND, Method::CUDA2]);
        assert!(!Method::STOP.is_learned() && Method::MINUS_R.is_learned());
    }

    #[test]
    fn learned_methods_sort_before_scripted_ones_in_the_kernels_order() {
        let mut sorted = Method::ALL;
        sorted.sort();
        assert_eq!(sorted, [Method::MINUS_R, Method::RND, Method::CUDA2, Method::STOP, Method::RANDOM]);
    }
}
