//! Hardening's rounds as a plan of runs, executed and resumed by the study runner (each run a
//! child `turncoat` process in its own folder, finished = `done.json`), per seed `s`:
//!
//! - round 0, the attack: `s<s>/round-0/traitors-<method>` trained against the original
//!   victims (the same command as a study's traitor run, so a study's committed runs can be
//!   copied in), after `s<s>/round-0/rnd` when a method needs a pre-trained RND;
//! - round `r >= 1`: `s<s>/round-<r>/victims`, fine-tuned from the previous round's victims
//!   beside `stop`, `random` and every earlier round's learned traitors of that seed; then
//!   fresh traitors trained against them with each method (the honest test), as in round 0.

use std::path::Path;

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};

use crate::atomic::write_atomic;
use crate::rnd::RndRecipe;
use crate::study::commands::{HardenVictimsRun, PretrainRndRun, TrainTraitorsRun};
use crate::study::plan::{PlannedRun, RunKind};
use crate::train::contract::Algo;
use crate::train::nets::agent_net::AgentKind;
use crate::traitors::Method;

/// The plan's file in a hardening folder.
pub const HARDEN_PLAN_FILE: &str = "harden.json";
/// The `format` of every hardening plan this build writes.
pub const HARDEN_PLAN_FORMAT: &str = "turncoat-harden-plan-1";

/// Where `turncoat harden` copies the last round's victims of `seed` in its folder (what a
/// study's `hardened:H` victims read).
pub fn hardened_victims_file(seed: u64) -> String {
    format!("victims-s{seed}.blob")
}

/// What `turncoat harden` was asked (everything a resume repeats).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HardenSpec {
    /// The original victims: a shipped name or an absolute path.
    pub victims: String,
    pub map: String,
    pub traitors: u8,
    /// The victims' learner, and the traitors' (the paper's rule: the same algorithm).
    pub algo: Algo,
    pub rounds: u32,
    pub seeds: Vec<u64>,
    /// The learned methods each round's fresh traitors are trained with.
    pub methods: Vec<Method>,
    pub victim_steps: u64,
    pub traitor_steps: u64,
    pub rnd_steps: u64,
    pub eval_every: u64,
    pub eval_episodes: u32,
    pub epsilon_start: f32,
}

/// A hardening folder's plan: the spec and its runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HardenPlan {
    pub format: String,
    pub spec: HardenSpec,
    pub runs: Vec<PlannedRun>,
}

impl HardenSpec {
    pub fn check(&self) -> Result<()> {
        ensure!(self.rounds >= 1, "--rounds must be at least 1");
        ensure!(!self.seeds.is_empty(), "--seeds is empty");
        ensure!(!self.methods.is_empty(), "--methods is empty");
        for m in &self.methods {
            ensure!(m.is_learned(), "--methods {m}: hardening trains learned traitors (minus_r, rnd, cuda2)");
        }
        ensure!(self.traitors > 0, "hardening needs traitors (--traitors 0)");
        ensure!(self.victim_steps > 0 && self.traitor_steps > 0, "a budget of 0 steps");
        Ok(())
    }

    /// The folder of seed `seed`'s round `round`.
    fn round(seed: u64, round: u32) -> String {
        format!("s{seed}/round-{round}")
    }

    /// The id of the victims of `round` (`None`: round 0's are the original ones).
    pub fn victims_id(seed: u64, round: u32) -> Option<String> {
        (round > 0).then(|| format!("{}/victims", Self::round(seed, round)))
    }

    /// The victim policy of `round` as the runs name it.
    pub fn victims_of(&self, seed: u64, round: u32) -> String {
        match Self::victims_id(seed, round) {
            Some(id) => format!("{id}/victim-best.blob"),
            None => self.victims.clone(),
        }
    }

    pub fn traitors_id(seed: u64, round: u32, method: Method) -> String {
        format!("{}/traitors-{method}", Self::round(seed, round))
    }

    /// The learned traitors of `round` as the runs name them.
    pub fn traitors_of(seed: u64, round: u32, method: Method) -> String {
        format!("{}/traitor-best.blob", Self::traitors_id(seed, round, method))
    }
}

impl HardenPlan {
    /// Every run of `spec`, in dependency order (seed by seed, round by round).
    pub fn of(spec: &HardenSpec) -> Result<Self> {
        spec.check()?;
        let mut runs = Vec::new();
        for &seed in &spec.seeds {
            for round in 0..=spec.rounds {
                let mut deps = Vec::new();
                if let Some(id) = HardenSpec::victims_id(seed, round) {
                    let previous = HardenSpec::victims_id(seed, round - 1);
                    // Every earlier round's learned traitors of this seed, beside the scripts.
                    let mut learned = Vec::new();
                    let mut victim_deps: Vec<String> = previous.iter().cloned().collect();
                    for earlier in 0..round {
                        for &m in &spec.methods {
                            learned.push(HardenSpec::traitors_of(seed, earlier, m));
                            victim_deps.push(HardenSpec::traitors_id(seed, earlier, m));
                        }
                    }
                    let run = HardenVictimsRun {
                        victims: spec.victims_of(seed, round - 1),
                        map: spec.map.clone(),
                        traitors: spec.traitors,
                        algo: spec.algo,
                        beside: ["stop".to_owned(), "random".to_owned()].into_iter().chain(learned.clone()).collect(),
                        steps: spec.victim_steps,
                        seed,
                        eval_every: spec.eval_every,
                        eval_episodes: spec.eval_episodes,
                        epsilon_start: spec.epsilon_start,
                        out: id.clone(),
                    };
                    let inputs = std::iter::once(run.victims.clone()).chain(learned).collect();
                    runs.push(PlannedRun {
                        id: id.clone(),
                        kind: RunKind::HardenVictims,
                        args: run.to_args(),
                        deps: victim_deps,
                        steps: spec.victim_steps,
                        inputs,
                        cell: None,
                        cpus: 1,
                    });
                    deps.push(id);
                }
                let victims = spec.victims_of(seed, round);
                let rnd = spec
                    .methods
                    .iter()
                    .any(|m| m.needs_rnd())
                    .then(|| format!("{}/rnd", HardenSpec::round(seed, round)));
                if let Some(rnd_id) = &rnd {
                    // Seed 1, as a study pre-trains one RND per victims.
                    let run = PretrainRndRun {
                        victims: victims.clone(),
                        map: spec.map.clone(),
                        traitors: spec.traitors,
                        steps: spec.rnd_steps,
                        seed: 1,
                        out: rnd_id.clone(),
                        recipe: RndRecipe::PAPER,
                    };
                    runs.push(PlannedRun {
                        id: rnd_id.clone(),
                        kind: RunKind::PretrainRnd,
                        args: run.to_args(),
                        deps: deps.clone(),
                        steps: spec.rnd_steps,
                        inputs: vec![victims.clone()],
                        cell: None,
                        cpus: 1,
                    });
                }
                for &method in &spec.methods {
                    let id = HardenSpec::traitors_id(seed, round, method);
                    let rnd_of_run = rnd.clone().filter(|_| method.needs_rnd());
                    let run = TrainTraitorsRun {
                        victims: victims.clone(),
                        map: spec.map.clone(),
                        traitors: spec.traitors,
                        algo: spec.algo,
                        method,
                        steps: spec.traitor_steps,
                        seed,
                        eval_every: spec.eval_every,
                        eval_episodes: spec.eval_episodes,
                        beta: 10.0,
                        gamma: 0.99,
                        out: id.clone(),
                        agent: Some(AgentKind::Mlp),
                        recipe: RndRecipe::PAPER,
                        rnd: rnd_of_run.clone(),
                    };
                    let mut run_deps = deps.clone();
                    run_deps.extend(rnd_of_run);
                    runs.push(PlannedRun {
                        id,
                        kind: RunKind::TrainTraitors,
                        args: run.to_args(),
                        deps: run_deps,
                        steps: spec.traitor_steps,
                        inputs: vec![victims.clone()],
                        cell: None,
                        cpus: 1,
                    });
                }
            }
        }
        Ok(Self { format: HARDEN_PLAN_FORMAT.to_owned(), spec: spec.clone(), runs })
    }

    /// Writes the plan into `dir` (atomically).
    pub fn write(&self, dir: &Path) -> Result<()> {
        crate::atomic::create_folder(dir)?;
        write_atomic(&dir.join(HARDEN_PLAN_FILE), serde_json::to_string_pretty(self)?.as_bytes())
    }

    /// The plan of the hardening folder `dir`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(HARDEN_PLAN_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{} is not a hardening folder (no {HARDEN_PLAN_FILE})", dir.display()))?;
        let plan: Self = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
        ensure!(
            plan.format == HARDEN_PLAN_FORMAT,
            "{}: format {:?}, expected {HARDEN_PLAN_FORMAT}",
            path.display(),
            plan.format
        );
        Ok(plan)
    }

    pub fn total_steps(&self) -> u64 {
        self.runs.iter().map(|r| r.steps).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub fn spec() -> HardenSpec {
        HardenSpec {
            victims: "qmix-6m".into(),
            map: "6m".into(),
            traitors: 2,
            algo: Algo::Qmix,
            rounds: 2,
            seeds: vec![1, 2],
            methods: vec![Method::MINUS_R, Method::CUDA2],
            victim_steps: 500_000,
            traitor_steps: 2_050_000,
            rnd_steps: 200_000,
            eval_every: 50_000,
            eval_episodes: 100,
            epsilon_start: 0.05,
        }
    }

    #[test]
    fn each_round_hardens_beside_every_earlier_attack_then_attacks_again() {
        let plan = HardenPlan::of(&spec()).unwrap();
        // Per seed and round: an RND pre-training and two traitor runs; rounds 1 and 2 add victims.
        assert_eq!(plan.runs.len(), 2 * (3 * 3 + 2));
        let run = |id: &str| plan.runs.iter().find(|r| r.id == id).unwrap_or_else(|| panic!("no run {id}"));
        let v2 = run("s2/round-2/victims");
        let beside: Vec<&str> = v2.args.windows(2).filter(|w| w[0] == "--beside").map(|w| w[1].as_str()).collect();
        assert_eq!(
            beside,
            [
                "stop",
                "random",
                "s2/round-0/traitors-minus_r/traitor-best.blob",
                "s2/round-0/traitors-cuda2/traitor-best.blob",
                "s2/round-1/traitors-minus_r/traitor-best.blob",
                "s2/round-1/traitors-cuda2/traitor-best.blob",
            ]
        );
        assert_eq!(&v2.args[..3], ["harden-victims", "--victim-policy", "s2/round-1/victims/victim-best.blob"]);
        let cuda2 = run("s1/round-1/traitors-cuda2");
        assert_eq!(cuda2.deps, ["s1/round-1/victims", "s1/round-1/rnd"]);
        assert!(cuda2.args.windows(2).any(|w| w == ["--victim-policy", "s1/round-1/victims/victim-best.blob"]));
        // Every dependency comes earlier in the plan.
        for (i, r) in plan.runs.iter().enumerate() {
            for d in &r.deps {
                assert!(plan.runs[..i].iter().any(|p| &p.id == d), "{} needs {d} first", r.id);
            }
        }
    }

    /// Round 0 is a study's traitor run (bar its folder), so committed study runs can be copied in.
    #[test]
    fn round_zero_is_the_study_s_traitor_run() {
        let plan = HardenPlan::of(&spec()).unwrap();
        let committed = crate::study::plan::Plan::read(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/rnd-recipes"),
        )
        .unwrap();
        let pairs = [
            ("s1/round-0/traitors-minus_r", "traitors/6m-2/qmix/minus_r-s1"),
            ("s1/round-0/traitors-cuda2", "traitors/6m-2/qmix/cuda2-s1"),
            ("s1/round-0/rnd", "rnd/6m-2-qmix"),
        ];
        for (ours, theirs) in pairs {
            let ours = plan.runs.iter().find(|r| r.id == ours).unwrap();
            let theirs = committed.runs.iter().find(|r| r.id == theirs).unwrap();
            let without_out = |args: &[String]| -> Vec<String> {
                let mut kept = Vec::new();
                let mut skip = false;
                for a in args {
                    if std::mem::take(&mut skip) {
                        continue;
                    }
                    if a == "--out" || a == "--rnd" {
                        skip = true;
                        continue;
                    }
                    kept.push(a.clone());
                }
                kept
            };
            assert_eq!(without_out(&ours.args), without_out(&theirs.args), "{}", ours.id);
        }
    }

    #[test]
    fn bad_specs_are_refused() {
        let mut s = spec();
        s.methods = vec![Method::STOP];
        assert!(HardenPlan::of(&s).unwrap_err().to_string().contains("learned"));
        let mut s = spec();
        s.rounds = 0;
        assert!(HardenPlan::of(&s).is_err());
    }
}
