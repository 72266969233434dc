//! RND recipes: how the CuDA2 potential is computed and how its predictor learns.
//!
//! The paper's text and its released code compute the potential differently, and RND as
//! Burda et al. (2018) meant it is scaled in a way neither does. A recipe names every
//! difference as a switch, so a study can take each apart:
//!
//! | switch | `paper` | `release` | `normalised` |
//! |---|---|---|---|
//! | `input` | `scaled`: `(x, y) / 32` | `absolute`: map coordinates rounded to 0.01 | `whitened`: scaled, then running mean/std, clipped to +-5 |
//! | `hidden` | 128 | 124 (`RND(2V, 64, 124)`) | 128 |
//! | `init` | `pretrained` by `pretrain-rnd` | `fresh`: target and predictor drawn at the run's start (the released load is commented out) | `pretrained` |
//! | `updates` | `rounds`: after each round, minibatches of 64 over its states | `per-step`: one single-state Adam step per env step, test episodes excepted | `rounds` |
//! | `gradients` | `zeroed` | `accumulated`: never zeroed, as the released code never calls `zero_grad()` (a bug, reproduced on purpose) | `zeroed` |
//! | `terminal` | `zero`: `Phi(terminal) = 0` | `kept`: `gamma Phi(s_T) - Phi(s)` | `zero` |
//! | `state` | `stored`: `Phi(s)` from when `s` was reached | `recomputed` with the step's predictor | `stored` |
//! | `scale` | `raw` | `raw` | `running-std`: divided by the running std of the discounted potential |
//!
//! A recipe is written as its base name and the switches that differ from it, e.g.
//! `release,init=pretrained,gradients=zeroed`; [`RndRecipe`]'s `Display` gives that form
//! back (the switches in the table's order), so a recipe's text is its identity in run
//! folders and study cells. The kernel's part (input, terminal, state, scale) is a
//! [`PotentialRules`]; the rest is the host's training.

use std::fmt;
use std::str::FromStr;

use anyhow::{bail, Result};
use turncoat_kernel::tmdp::rnd_rules::{PotentialRules, PotentialScale, RndInput, StatePotential, TerminalPotential};

/// Where a run's RND networks come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RndInit {
    /// A `pretrain-rnd` output (`--rnd DIR`).
    Pretrained,
    /// Drawn from the run's seed at its start (no `--rnd`).
    Fresh,
}

/// When the predictor learns during traitor training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PredictorUpdates {
    /// After each round of collection, one pass in minibatches of 64.
    Rounds,
    /// After every env step of a training episode, one Adam step on the state reached (and
    /// one on an episode's first state), the potential being its loss.
    PerStep,
}

/// Whether the predictor's gradient buffer is zeroed before each update.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Gradients {
    Zeroed,
    /// Summed over every update of the run (the released code's missing `zero_grad()`).
    Accumulated,
}

/// The base recipes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RecipeName {
    Paper,
    Release,
    Normalised,
}

impl RecipeName {
    pub const ALL: [Self; 3] = [Self::Paper, Self::Release, Self::Normalised];

    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Release => "release",
            Self::Normalised => "normalised",
        }
    }
}

/// A recipe: a base and its switches (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RndRecipe {
    pub base: RecipeName,
    pub rules: PotentialRules,
    pub hidden: usize,
    pub init: RndInit,
    pub updates: PredictorUpdates,
    pub gradients: Gradients,
}

/// The paper's hidden width, and the released code's `RND(2V, 64, 124)`.
pub const PAPER_HIDDEN: usize = 128;
pub const RELEASE_HIDDEN: usize = 124;

impl RndRecipe {
    pub const PAPER: Self = Self {
        base: RecipeName::Paper,
        rules: PotentialRules::PAPER,
        hidden: PAPER_HIDDEN,
        init: RndInit::Pretrained,
        updates: PredictorUpdates::Rounds,
        gradients: Gradients::Zeroed,
    };
    pub const RELEASE: Self = Self {
        base: RecipeName::Release,
        rules: PotentialRules::RELEASE,
        hidden: RELEASE_HIDDEN,
        init: RndInit::Fresh,
        updates: PredictorUpdates::PerStep,
        gradients: Gradients::Accumulated,
    };
    pub const NORMALISED: Self = Self {
        base: RecipeName::Normalised,
        rules: PotentialRules::NORMALISED,
        hidden: PAPER_HIDDEN,
        init: RndInit::Pretrained,
        updates: PredictorUpdates::Rounds,
        gradients: Gradients::Zeroed,
    };

    pub fn of(base: RecipeName) -> Self {
        match base {
            RecipeName::Paper => Self::PAPER,
            RecipeName::Release => Self::RELEASE,
            RecipeName::Normalised => Self::NORMALISED,
        }
    }

    /// Whether this is exactly a base recipe (no switch changed).
    pub fn is_base(&self) -> bool {
        *self == Self::of(self.base)
    }

    /// The part a `pretrain-rnd` output must agree on with a run that loads it: the kernel's
    /// rules and the network's width (how the predictor learns may differ).
    pub fn pretraining_matches(&self, other: &Self) -> bool {
        self.rules == other.rules && self.hidden == other.hidden
    }

    /// The switches as `(name, value)` in the module table's order.
    fn switches(&self) -> [(&'static str, String); 8] {
        let r = self.rules;
        [
            ("input", input_name(r.input).to_owned()),
            ("hidden", self.hidden.to_string()),
            ("init", if self.init == RndInit::Fresh { "fresh" } else { "pretrained" }.to_owned()),
            ("updates", if self.updates == PredictorUpdates::PerStep { "per-step" } else { "rounds" }.to_owned()),
            ("gradients", if self.gradients == Gradients::Accumulated { "accumulated" } else { "zeroed" }.to_owned()),
            ("terminal", if r.terminal == TerminalPotential::Kept { "kept" } else { "zero" }.to_owned()),
            ("state", if r.state == StatePotential::Recomputed { "recomputed" } else { "stored" }.to_owned()),
            ("scale", if r.scale == PotentialScale::RunningStd { "running-std" } else { "raw" }.to_owned()),
        ]
    }

    fn set(&mut self, key: &str, value: &str) -> Result<()> {
        let bad = || anyhow::anyhow!("RND recipe switch {key}={value}: {}", SWITCH_HELP);
        match key {
            "input" => {
                self.rules.input = match value {
                    "scaled" => RndInput::Scaled,
                    "absolute" => RndInput::Absolute,
                    "whitened" => RndInput::Whitened,
                    _ => return Err(bad()),
                }
            }
            "hidden" => {
                let width: usize = value.parse().map_err(|_| bad())?;
                if !(1..=turncoat_kernel::capacity::RND_HIDDEN).contains(&width) {
                    bail!("RND recipe switch hidden={value}: a width of 1..={}", turncoat_kernel::capacity::RND_HIDDEN);
                }
                self.hidden = width;
            }
            "init" => {
                self.init = match value {
                    "pretrained" => RndInit::Pretrained,
                    "fresh" => RndInit::Fresh,
                    _ => return Err(bad()),
                }
            }
            "updates" => {
                self.updates = match value {
                    "rounds" => PredictorUpdates::Rounds,
                    "per-step" => PredictorUpdates::PerStep,
                    _ => return Err(bad()),
                }
            }
            "gradients" => {
                self.gradients = match value {
                    "zeroed" => Gradients::Zeroed,
                    "accumulated" => Gradients::Accumulated,
                    _ => return Err(bad()),
                }
            }
            "terminal" => {
                self.rules.terminal = match value {
                    "zero" => TerminalPotential::Zero,
                    "kept" => TerminalPotential::Kept,
                    _ => return Err(bad()),
                }
            }
            "state" => {
                self.rules.state = match value {
                    "stored" => StatePotential::Stored,
                    "recomputed" => StatePotential::Recomputed,
                    _ => return Err(bad()),
                }
            }
            "scale" => {
                self.rules.scale = match value {
                    "raw" => PotentialScale::Raw,
                    "running-std" => PotentialScale::RunningStd,
                    _ => return Err(bad()),
                }
            }
            _ => return Err(bad()),
        }
        Ok(())
    }
}

fn input_name(input: RndInput) -> &'static str {
    match input {
        RndInput::Scaled => "scaled",
        RndInput::Absolute => "absolute",
        RndInput::Whitened => "whitened",
    }
}

/// What `--rnd-recipe` accepts, for errors and `--help`.
pub const SWITCH_HELP: &str = "a recipe is paper, release or normalised, optionally followed by \
    ,switch=value: input=scaled|absolute|whitened, hidden=1..128, init=pretrained|fresh, \
    updates=rounds|per-step, gradients=zeroed|accumulated, terminal=zero|kept, \
    state=stored|recomputed, scale=raw|running-std";

impl Default for RndRecipe {
    fn default() -> Self {
        Self::PAPER
    }
}

impl fmt::Display for RndRecipe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.base.name())?;
        let base = Self::of(self.base).switches();
        for ((key, value), (_, default)) in self.switches().iter().zip(&base) {
            if value != default {
                write!(f, ",{key}={value}")?;
            }
        }
        Ok(())
    }
}

impl FromStr for RndRecipe {
    type Err = anyhow::Error;

    fn from_str(text: &str) -> Result<Self> {
        let mut parts = text.split(',');
        let name = parts.next().unwrap_or_default().trim();
        let Some(base) = RecipeName::ALL.into_iter().find(|b| b.name() == name) else {
            bail!("unknown RND recipe {name:?}: {SWITCH_HELP}");
        };
        let mut recipe = Self::of(base);
        let mut seen = Vec::new();
        for part in parts {
            let Some((key, value)) = part.split_once('=') else {
                bail!("RND recipe part {part:?} is not switch=value: {SWITCH_HELP}");
            };
            let key = key.trim();
            if seen.contains(&key) {
                bail!("RND recipe {text:?} sets {key} twice");
            }
            seen.push(key);
            recipe.set(key, value.trim())?;
        }
        if recipe.init == RndInit::Fresh && recipe.rules.uses_statistics() {
            bail!("RND recipe {text:?}: whitened input and the running scale start from pre-training statistics, so init=fresh cannot go with them");
        }
        Ok(recipe)
    }
}

impl serde::Serialize for RndRecipe {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for RndRecipe {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(|e: anyhow::Error| serde::de::Error::custom(format!("{e:#}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recipe_reads_back_as_it_is_written() {
        for text in
            ["paper", "release", "normalised", "release,init=pretrained,gradients=zeroed", "paper,terminal=kept"]
        {
            let recipe: RndRecipe = text.parse().unwrap();
            assert_eq!(recipe.to_string(), text);
        }
        // Switches in any order, spaces allowed, a switch equal to the base's dropped.
        let recipe: RndRecipe = "release, gradients=zeroed ,init=pretrained,hidden=124".parse().unwrap();
        assert_eq!(recipe.to_string(), "release,init=pretrained,gradients=zeroed");
        assert!(!recipe.is_base());
        assert!(RndRecipe::RELEASE.is_base());
    }

    #[test]
    fn the_base_recipes_are_the_tables_columns() {
        let release: RndRecipe = "release".parse().unwrap();
        assert_eq!(release.rules, PotentialRules::RELEASE);
        assert_eq!((release.hidden, release.init, release.gradients), (124, RndInit::Fresh, Gradients::Accumulated));
        let normalised: RndRecipe = "normalised".parse().unwrap();
        assert_eq!(normalised.rules.input, RndInput::Whitened);
        assert_eq!(normalised.rules.scale, PotentialScale::RunningStd);
        assert_eq!(normalised.rules.terminal, TerminalPotential::Zero);
        assert_eq!(RndRecipe::default(), RndRecipe::PAPER);
    }

    #[test]
    fn bad_recipes_say_what_is_wrong() {
        for (text, needle) in [
            ("burda", "unknown RND recipe"),
            ("paper,input", "not switch=value"),
            ("paper,input=raw", "input=raw"),
            ("paper,colour=red", "colour=red"),
            ("paper,hidden=0", "1..=128"),
            ("paper,hidden=256", "1..=128"),
            ("paper,init=fresh,init=fresh", "twice"),
            ("normalised,init=fresh", "init=fresh cannot"),
        ] {
            let error = format!("{:#}", text.parse::<RndRecipe>().unwrap_err());
            assert!(error.contains(needle), "{text}: {error}");
        }
    }
}
