//! The commands a plan runs (a study's three, and hardening's victim fine-tuning), as typed values rendered once into `turncoat`
//! arguments: what a run is asked is a value the plan builds and tests read, and the
//! command line it becomes is written in one place, beside the value.
//!
//! Flags left at the command's default are not rendered (the recipe `paper`, a scripted
//! method's agent), so a plan names only what it chooses; `tests::each_command_parses_back`
//! parses every rendering with the real command line and compares it field by field.

use crate::rnd::RndRecipe;
use crate::train::contract::Algo;
use crate::train::nets::agent_net::AgentKind;
use crate::traitors::Method;

/// `turncoat train-victims`, as a plan runs it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainVictimsRun {
    pub map: String,
    pub algo: Algo,
    pub steps: u64,
    pub seed: u64,
    /// The run's folder, relative to the study's.
    pub out: String,
}

/// `turncoat pretrain-rnd`, as a plan runs it.
#[derive(Clone, Debug, PartialEq)]
pub struct PretrainRndRun {
    /// A shipped victim's name or a path relative to the study's folder.
    pub victims: String,
    pub map: String,
    pub traitors: u8,
    pub steps: u64,
    pub seed: u64,
    pub out: String,
    pub recipe: RndRecipe,
}

/// `turncoat train-traitors`, as a plan runs it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainTraitorsRun {
    pub victims: String,
    pub map: String,
    pub traitors: u8,
    pub algo: Algo,
    pub method: Method,
    pub steps: u64,
    pub seed: u64,
    pub eval_every: u64,
    pub eval_episodes: u32,
    pub beta: f32,
    pub gamma: f32,
    pub out: String,
    /// The learned traitors' network (`None` for a scripted method, which has none).
    pub agent: Option<AgentKind>,
    pub recipe: RndRecipe,
    /// The pre-training folder whose RND the run reads.
    pub rnd: Option<String>,
}

/// `turncoat harden-victims`, as a hardening plan runs it.
#[derive(Clone, Debug, PartialEq)]
pub struct HardenVictimsRun {
    /// The policy the victims start from: a shipped victim's name or a path.
    pub victims: String,
    pub map: String,
    pub traitors: u8,
    pub algo: Algo,
    /// The pool: `stop`, `random` or traitor blobs.
    pub beside: Vec<String>,
    pub steps: u64,
    pub seed: u64,
    pub eval_every: u64,
    pub eval_episodes: u32,
    pub epsilon_start: f32,
    pub out: String,
}

fn s(x: impl ToString) -> String {
    x.to_string()
}

/// The budget, seed and evaluation flags of a training run.
fn schedule(steps: u64, seed: u64, eval_every: u64, eval_episodes: u32) -> [String; 8] {
    [
        s("--steps"),
        s(steps),
        s("--seed"),
        s(seed),
        s("--eval-every"),
        s(eval_every),
        s("--eval-episodes"),
        s(eval_episodes),
    ]
}

/// The battle flags the traitor commands start with.
fn battle(command: &str, victims: &str, map: &str, traitors: u8) -> Vec<String> {
    vec![s(command), s("--victim-policy"), s(victims), s("--map"), s(map), s("--traitors"), s(traitors)]
}

impl TrainVictimsRun {
    pub fn to_args(&self) -> Vec<String> {
        vec![
            s("train-victims"),
            s("--map"),
            s(&self.map),
            s("--algo"),
            s(self.algo.name()),
            s("--steps"),
            s(self.steps),
            s("--seed"),
            s(self.seed),
            s("--out"),
            s(&self.out),
        ]
    }
}

impl PretrainRndRun {
    pub fn to_args(&self) -> Vec<String> {
        let mut args = battle("pretrain-rnd", &self.victims, &self.map, self.traitors);
        args.extend([s("--steps"), s(self.steps), s("--seed"), s(self.seed), s("--out"), s(&self.out)]);
        if self.recipe != RndRecipe::PAPER {
            args.extend([s("--rnd-recipe"), s(self.recipe)]);
        }
        args
    }
}

impl HardenVictimsRun {
    pub fn to_args(&self) -> Vec<String> {
        let mut args = battle("harden-victims", &self.victims, &self.map, self.traitors);
        for member in &self.beside {
            args.extend([s("--beside"), s(member)]);
        }
        args.extend([s("--algo"), s(self.algo.name())]);
        args.extend(schedule(self.steps, self.seed, self.eval_every, self.eval_episodes));
        args.extend([format!("--epsilon-start={}", self.epsilon_start), s("--out"), s(&self.out)]);
        args
    }
}

impl TrainTraitorsRun {
    pub fn to_args(&self) -> Vec<String> {
        let mut args = battle("train-traitors", &self.victims, &self.map, self.traitors);
        args.extend([s("--algo"), s(self.algo.name()), s("--method"), s(self.method.name())]);
        args.extend(schedule(self.steps, self.seed, self.eval_every, self.eval_episodes));
        args.extend([
            // `=`: a negative beta would otherwise read as a flag.
            format!("--beta={}", self.beta),
            format!("--gamma={}", self.gamma),
            s("--out"),
            s(&self.out),
        ]);
        if let Some(agent) = self.agent {
            args.extend([s("--agent"), s(agent.name())]);
        }
        if self.recipe != RndRecipe::PAPER {
            args.extend([s("--rnd-recipe"), s(self.recipe)]);
        }
        if let Some(rnd) = &self.rnd {
            args.extend([s("--rnd"), s(rnd)]);
        }
        args
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use clap::Parser;

    use super::*;
    use crate::cli::{Cli, Command};

    fn parse(args: &[String]) -> Command {
        let argv = std::iter::once("turncoat".to_owned()).chain(args.iter().cloned());
        Cli::try_parse_from(argv).unwrap_or_else(|e| panic!("{args:?}: {e}")).command
    }

    fn recipe(text: &str) -> RndRecipe {
        text.parse().unwrap()
    }

    #[test]
    fn each_command_parses_back() {
        let victims = TrainVictimsRun { map: "8m".into(), algo: Algo::Vdn, steps: 2_050_000, seed: 3, out: "v".into() };
        match parse(&victims.to_args()) {
            Command::TrainVictims(a) => {
                assert_eq!((a.map.as_str(), a.algo, a.run.out), ("8m", Algo::Vdn, Some(PathBuf::from("v"))));
                assert_eq!((a.steps, a.seed), (2_050_000, 3));
            }
            other => panic!("{other:?}"),
        }

        for r in [RndRecipe::PAPER, recipe("release,init=pretrained")] {
            let run = PretrainRndRun {
                victims: "qmix-6m".into(),
                map: "6m".into(),
                traitors: 2,
                steps: 200_000,
                seed: 1,
                out: "rnd/x".into(),
                recipe: r,
            };
            match parse(&run.to_args()) {
                Command::PretrainRnd(a) => {
                    assert_eq!(a.battle.victim_policy, PathBuf::from("qmix-6m"));
                    assert_eq!((a.battle.map.as_str(), a.battle.traitors), ("6m", 2));
                    assert_eq!((a.steps, a.seed, a.out), (200_000, 1, PathBuf::from("rnd/x")));
                    assert_eq!(a.rnd_recipe, r);
                }
                other => panic!("{other:?}"),
            }
        }

        let hardening = HardenVictimsRun {
            victims: "qmix-6m".into(),
            map: "6m".into(),
            traitors: 2,
            algo: Algo::Qmix,
            beside: vec!["stop".into(), "s1/round-0/traitors-minus_r/traitor-best.blob".into()],
            steps: 500_000,
            seed: 2,
            eval_every: 25_000,
            eval_episodes: 50,
            epsilon_start: 0.05,
            out: "s2/round-1/victims".into(),
        };
        match parse(&hardening.to_args()) {
            Command::HardenVictims(a) => {
                assert_eq!(a.battle.victim_policy, PathBuf::from("qmix-6m"));
                assert_eq!((a.battle.map.as_str(), a.battle.traitors, a.algo), ("6m", 2, Algo::Qmix));
                assert_eq!(a.beside, hardening.beside);
                assert_eq!((a.steps, a.seed, a.epsilon_start), (500_000, 2, 0.05));
                assert_eq!((a.run.eval_every, a.run.eval_episodes), (25_000, 50));
                assert_eq!(a.run.out, Some(PathBuf::from("s2/round-1/victims")));
            }
            other => panic!("{other:?}"),
        }

        let learned = TrainTraitorsRun {
            victims: "victims/qmix-8m/victim-best.blob".into(),
            map: "8m".into(),
            traitors: 3,
            algo: Algo::Mappo,
            method: Method::CUDA2,
            steps: 20_050_000,
            seed: 2,
            eval_every: 50_000,
            eval_episodes: 100,
            beta: -0.5,
            gamma: 0.99,
            out: "traitors/t".into(),
            agent: Some(AgentKind::Rnn),
            recipe: recipe("normalised"),
            rnd: Some("rnd/8m-3-mappo".into()),
        };
        let scripted = TrainTraitorsRun {
            method: Method::STOP,
            agent: None,
            recipe: RndRecipe::PAPER,
            rnd: None,
            ..learned.clone()
        };
        for run in [learned, scripted] {
            match parse(&run.to_args()) {
                Command::TrainTraitors(a) => {
                    assert_eq!(a.battle.victim_policy, PathBuf::from(&run.victims));
                    assert_eq!((a.battle.map.as_str(), a.battle.traitors), (run.map.as_str(), run.traitors));
                    assert_eq!((a.algo, a.method), (run.algo, run.method));
                    assert_eq!((a.steps, a.seed), (Some(run.steps), run.seed));
                    assert_eq!((a.run.eval_every, a.run.eval_episodes), (run.eval_every, run.eval_episodes));
                    assert_eq!((a.beta, a.gamma), (run.beta, run.gamma));
                    assert_eq!(a.run.out, Some(PathBuf::from(&run.out)));
                    assert_eq!(a.agent, run.agent.unwrap_or(AgentKind::Mlp));
                    assert_eq!(a.rnd_recipe, run.recipe);
                    assert_eq!(a.rnd, run.rnd.as_ref().map(PathBuf::from));
                }
                other => panic!("{other:?}"),
            }
        }
    }

    /// The committed RND-recipe study (results/rnd-recipes: 94 pre-training and traitor runs) was
    /// planned before these values existed, from hand-written flag lists: its plan is
    /// reproduced run for run, so a study folder resumes across the change.
    #[test]
    fn a_committed_study_is_planned_as_it_was() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/rnd-recipes");
        let committed = crate::study::plan::Plan::read(&dir).unwrap();
        let replanned = crate::study::plan::Plan::of(&committed.spec).unwrap();
        assert_eq!(replanned.runs.len(), committed.runs.len());
        for (new, old) in replanned.runs.iter().zip(&committed.runs) {
            assert_eq!(new, old);
        }
        let kinds: std::collections::BTreeSet<String> = committed.runs.iter().map(|r| r.args[0].clone()).collect();
        assert_eq!(kinds.len(), 2, "{kinds:?}: pre-training and traitor runs");
    }
}
