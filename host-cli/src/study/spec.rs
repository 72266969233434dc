//! A study's spec: a grid of scenarios (map x traitors), victim algorithms, methods, seeds
//! and budgets, as TOML. The presets are such files, committed in `host-cli/presets/` and
//! embedded in the binary.
//!
//! ```toml
//! [study]
//! name = "quick"
//! traitor_agent = "mlp"          # optional: the learned traitors' network (mlp or rnn)
//! detect = "../detector"         # optional: a traitor detector scores every traitor run
//! detect_episodes = 50           # optional: episodes the detector watches per run
//!
//! [[scenario]]
//! map = "6m"
//! traitors = 2
//! victim_algos = ["qmix"]        # the victims' learners; the traitors use the same one
//! methods = ["stop", "random", "minus_r", "rnd", "cuda2"]
//! seeds = [1, 2, 3]
//! steps = 1_000_000              # traitor training budget per learned run
//! rnd_recipes = ["paper"]        # optional: the RND recipes of rnd and cuda2 (one run each)
//!
//! [victims]                      # optional: where each victim comes from
//! qmix-6m = "shipped"            # a shipped victim (the default when one exists)
//! vdn-6m = { steps = 2_050_000, seed = 1 }   # trained by the study first
//! qmix-8m = "hardened:../harden-8m"          # a `turncoat harden` folder's last victims
//! ```
//!
//! `hardened:H` reads the hardened victims of seed 1 of hardening folder `H` (`hardened:H@2`:
//! of seed 2), the copy `turncoat harden` leaves at `H/victims-s<seed>.blob`.
//!
//! Paths (a victim blob, the detector) are relative to the study's folder, the working
//! directory of every run (`../detector` is the folder's neighbour). `detect` names a `turncoat detect train` output: a `.blob` file or
//! a folder holding `detector.blob` (see `docs/DEFENCE.md`).
//!
//! Unknown keys, an empty grid, a map or traitor count the kernel does not support and a
//! budget of 0 are errors before anything runs; so is a detector that cannot be read
//! ([`super::detection`]).

use std::collections::BTreeMap;

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use turncoat_kernel::Scenario;

use crate::rnd::RndRecipe;
use crate::train::contract::Algo;
use crate::train::nets::agent_net::AgentKind;
use crate::traitors::Method;

/// The presets, by name: (name, TOML text).
pub const PRESETS: &[(&str, &str)] = &[
    ("quick", include_str!("../../presets/quick.toml")),
    ("paper", include_str!("../../presets/paper.toml")),
    ("tiny", include_str!("../../presets/tiny.toml")),
    ("rnd-recipes", include_str!("../../presets/rnd-recipes.toml")),
];

/// A whole study spec.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    pub study: StudyHeader,
    #[serde(rename = "scenario")]
    pub scenarios: Vec<ScenarioSpec>,
    /// Where each victim (`<algo>-<map>`) comes from.
    #[serde(default)]
    pub victims: BTreeMap<String, VictimSpec>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyHeader {
    pub name: String,
    /// Env steps of random traitors per RND pre-training.
    #[serde(default = "default_rnd_steps")]
    pub rnd_steps: u64,
    /// Env steps between evaluations of a traitor run.
    #[serde(default = "default_eval_every")]
    pub eval_every: u64,
    /// Test episodes per evaluation.
    #[serde(default = "default_eval_episodes")]
    pub eval_episodes: u32,
    #[serde(default = "default_beta")]
    pub beta: f32,
    #[serde(default = "default_gamma")]
    pub gamma: f32,
    /// The learned traitors' network: `mlp` (the default, ~2.3x faster to train here) or
    /// `rnn` (EPyMARL's recurrent agent, as the paper's traitors).
    #[serde(default)]
    pub traitor_agent: AgentKind,
    /// A traitor detector (a blob, or a folder holding `detector.blob`) whose scores of every
    /// finished traitor run join the summary and the report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detect: Option<String>,
    /// Episodes the detector watches per traitor run (default
    /// [`DEFAULT_DETECT_EPISODES`](super::detection::DEFAULT_DETECT_EPISODES)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detect_episodes: Option<u32>,
}

fn default_rnd_steps() -> u64 {
    200_000
}
fn default_eval_every() -> u64 {
    50_000
}
fn default_eval_episodes() -> u32 {
    100
}
fn default_beta() -> f32 {
    10.0
}
fn default_gamma() -> f32 {
    0.99
}

/// One scenario of the grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    pub map: String,
    pub traitors: u8,
    pub victim_algos: Vec<Algo>,
    pub methods: Vec<Method>,
    pub seeds: Vec<u64>,
    /// Traitor budget of a learned run (default: the paper's, by algorithm).
    #[serde(default)]
    pub steps: Option<u64>,
    /// The RND recipes `rnd` and `cuda2` run under, each a run of its own (default: the
    /// paper's); see `turncoat train-traitors --help`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rnd_recipes: Vec<RndRecipe>,
}

impl ScenarioSpec {
    /// The recipes of the scenario's RND methods (the paper's when none is named).
    pub fn recipes(&self) -> Vec<RndRecipe> {
        if self.rnd_recipes.is_empty() {
            vec![RndRecipe::PAPER]
        } else {
            self.rnd_recipes.clone()
        }
    }
}

/// Where a victim comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum VictimSpec {
    /// `"shipped"` (the shipped blob of that name) or a path to a blob.
    Source(String),
    /// Trained by the study with `train-victims`.
    Train {
        steps: u64,
        #[serde(default = "one")]
        seed: u64,
    },
}

fn one() -> u64 {
    1
}

impl StudySpec {
    /// Parses and checks a spec.
    pub fn parse(text: &str) -> Result<Self> {
        let spec: Self = toml::from_str(text).context("study spec")?;
        spec.check()?;
        Ok(spec)
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<Self> {
        match PRESETS.iter().find(|(n, _)| *n == name) {
            Some((_, text)) => Self::parse(text).with_context(|| format!("preset {name}")),
            None => {
                let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
                bail!("unknown preset {name:?} (presets: {})", names.join(", "))
            }
        }
    }

    fn check(&self) -> Result<()> {
        ensure!(!self.scenarios.is_empty(), "the study has no [[scenario]]: an empty grid");
        ensure!(self.study.rnd_steps > 0, "rnd_steps must be > 0");
        ensure!(self.study.eval_every > 0, "eval_every must be > 0");
        ensure!(self.study.eval_episodes > 0, "eval_episodes must be > 0");
        ensure!(self.study.detect.as_ref().is_none_or(|d| !d.is_empty()), "detect is an empty path");
        ensure!(self.study.detect_episodes != Some(0), "detect_episodes must be > 0");
        ensure!(
            self.study.detect_episodes.is_none() || self.study.detect.is_some(),
            "detect_episodes without detect: name the detector with detect = \"PATH\""
        );
        for (i, s) in self.scenarios.iter().enumerate() {
            let at = || format!("scenario {} ({} + {} traitors)", i + 1, s.map, s.traitors);
            ensure!(s.traitors > 0, "{}: traitors must be at least 1", at());
            Scenario::from_map(&s.map, usize::from(s.traitors)).map_err(|e| anyhow::anyhow!("{}: {e}", at()))?;
            ensure!(!s.victim_algos.is_empty(), "{}: victim_algos is empty", at());
            ensure!(!s.methods.is_empty(), "{}: methods is empty", at());
            ensure!(!s.seeds.is_empty(), "{}: seeds is empty", at());
            ensure!(s.steps != Some(0), "{}: a traitor budget of 0 steps", at());
            let recipes = s.recipes();
            for (k, r) in recipes.iter().enumerate() {
                ensure!(!recipes[..k].contains(r), "{}: RND recipe {r} twice", at());
            }
        }
        for (name, v) in &self.victims {
            if let VictimSpec::Train { steps, .. } = v {
                ensure!(*steps > 0, "victims.{name}: a budget of 0 steps");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses() {
        for (name, _) in PRESETS {
            let spec = StudySpec::preset(name).unwrap();
            assert_eq!(spec.study.name, *name);
        }
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        let ok = "[study]\nname = 'x'\n[[scenario]]\nmap = '6m'\ntraitors = 2\nvictim_algos = ['qmix']\nmethods = ['stop']\nseeds = [1]\n";
        StudySpec::parse(ok).unwrap();
        let unknown = format!("{ok}colour = 'red'\n");
        assert!(format!("{:#}", StudySpec::parse(&unknown).unwrap_err()).contains("unknown field `colour`"));
        let empty = "scenario = []\n[study]\nname = 'x'\n";
        assert!(format!("{:#}", StudySpec::parse(empty).unwrap_err()).contains("empty grid"));
        let nine = ok.replace("'6m'", "'9m'");
        assert!(format!("{:#}", StudySpec::parse(&nine).unwrap_err()).contains("scenario 1"));
        let four = ok.replace("traitors = 2", "traitors = 4");
        assert!(StudySpec::parse(&four).is_err());
        let zero = format!("{ok}steps = 0\n");
        assert!(format!("{:#}", StudySpec::parse(&zero).unwrap_err()).contains("budget of 0"));
        let method = ok.replace("'stop'", "'fly'");
        assert!(StudySpec::parse(&method).is_err());
        assert!(StudySpec::preset("huge").unwrap_err().to_string().contains("quick"));
        let agent = ok.replace("name = 'x'", "name = 'x'\ntraitor_agent = 'lstm'");
        assert!(format!("{:#}", StudySpec::parse(&agent).unwrap_err()).contains("traitor_agent"));
        let detect = |keys: &str| StudySpec::parse(&ok.replace("name = 'x'", &format!("name = 'x'\n{keys}")));
        assert_eq!(detect("detect = 'd'\ndetect_episodes = 7").unwrap().study.detect_episodes, Some(7));
        assert!(format!("{:#}", detect("detect = ''").unwrap_err()).contains("empty path"));
        assert!(format!("{:#}", detect("detect = 'd'\ndetect_episodes = 0").unwrap_err()).contains("> 0"));
        assert!(format!("{:#}", detect("detect_episodes = 5").unwrap_err()).contains("without detect"));
    }

    #[test]
    fn the_traitor_agent_reaches_every_learned_run_and_defaults_to_the_mlp() {
        let spec = "[study]\nname = 'x'\n[[scenario]]\nmap = '6m'\ntraitors = 2\nvictim_algos = ['qmix']\nmethods = ['stop', 'minus_r']\nseeds = [1, 2]\n";
        let agent_of = |text: &str| -> Vec<(String, Option<String>)> {
            let plan = crate::study::plan::Plan::of(&StudySpec::parse(text).unwrap()).unwrap();
            plan.runs
                .iter()
                .filter(|r| r.cell.is_some())
                .map(|r| {
                    let at = r.args.iter().position(|a| a == "--agent");
                    (r.id.clone(), at.map(|i| r.args[i + 1].clone()))
                })
                .collect()
        };
        let default = agent_of(spec);
        let recurrent = agent_of(&spec.replace("name = 'x'", "name = 'x'\ntraitor_agent = 'rnn'"));
        assert_eq!(default.len(), 3, "{default:?}");
        for ((id, mlp), (_, rnn)) in default.iter().zip(&recurrent) {
            let learned = id.contains("minus_r");
            assert_eq!(mlp.as_deref(), learned.then_some("mlp"), "{id}");
            assert_eq!(rnn.as_deref(), learned.then_some("rnn"), "{id}");
        }
    }
}
