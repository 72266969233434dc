//! A study's plan: every run it needs (victim training where no shipped victim serves, RND
//! pre-training per scenario and victim, then every traitor run), each as the exact
//! `turncoat` command line (rendered from the typed values of [`super::commands`]), its
//! output folder and the runs it depends on. The local runner
//! executes this plan, and `--plan-only` writes it as JSON for other executors, so there is
//! one definition of a study.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::commands::{PretrainRndRun, TrainTraitorsRun, TrainVictimsRun};
use super::spec::{StudySpec, VictimSpec};
use crate::rnd::recipe::RndInit;
use crate::rnd::RndRecipe;
use crate::shipped::shipped_victim;
use crate::train::contract::Algo;
use crate::traitors::Method;

/// What a run does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunKind {
    TrainVictims,
    PretrainRnd,
    TrainTraitors,
    HardenVictims,
}

/// One run of the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedRun {
    /// Unique, and the run's folder under the study's folder.
    pub id: String,
    pub kind: RunKind,
    /// The `turncoat` arguments (the subcommand first); paths are relative to the study
    /// folder, which is the working directory of every run.
    pub args: Vec<String>,
    /// Runs whose outputs this one reads.
    pub deps: Vec<String>,
    /// Env steps of the run (for progress and time estimates).
    pub steps: u64,
    /// Files of other runs (or shipped names) this run reads, as given in `args`.
    pub inputs: Vec<String>,
    /// For traitor runs: what the summary groups by.
    #[serde(default)]
    pub cell: Option<Cell>,
    /// CPUs the run may use (one: the learners batch, they do not scale further).
    pub cpus: u32,
}

/// A traitor run's place in the grid.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    pub map: String,
    pub traitors: u8,
    pub algo: Algo,
    pub method: Method,
    pub seed: u64,
    /// The victim argument of the run (a shipped name or a relative path).
    pub victims: String,
    /// The RND recipe of an `rnd` or `cuda2` run other than the paper's (empty: the paper's,
    /// or a method without RND).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub recipe: String,
}

impl Cell {
    /// The method with its recipe, as tables name it: `cuda2`, `cuda2 [release]`.
    pub fn arm(&self) -> String {
        arm_name(self.method, &self.recipe)
    }
}

/// `method`, or `method [recipe]` for a recipe other than the paper's.
pub fn arm_name(method: Method, recipe: &str) -> String {
    if recipe.is_empty() {
        method.name().to_owned()
    } else {
        format!("{method} [{recipe}]")
    }
}

/// A recipe as a folder name: `release,init=pretrained` -> `release_init-pretrained`.
pub fn recipe_slug(recipe: &RndRecipe) -> String {
    recipe.to_string().replace(',', "_").replace('=', "-")
}

/// The pre-training run a recipe's runs read, and the recipe it pre-trains with: one per
/// scenario, victims and what the networks must agree on (rules, width) and how the
/// predictor learns; the paper's keeps its plain id.
fn pretraining_of(scenario: &str, algo: Algo, recipe: &RndRecipe) -> (String, RndRecipe) {
    let pretraining = RndRecipe { init: RndInit::Pretrained, ..*recipe };
    let base = format!("rnd/{scenario}-{}", algo.name());
    if pretraining == RndRecipe::PAPER {
        (base, pretraining)
    } else {
        (format!("{base}-{}", recipe_slug(&pretraining)), pretraining)
    }
}

/// The whole plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Always [`PLAN_FORMAT`], so a folder can be recognised as a study.
    pub format: String,
    pub name: String,
    pub spec: StudySpec,
    pub runs: Vec<PlannedRun>,
}

/// The `format` of every plan this build writes.
pub const PLAN_FORMAT: &str = "turncoat-study-plan-1";
/// The file a run's folder gets when the run has finished (written last).
pub const DONE_MARKER: &str = "done.json";
/// The victims a `hardened:H` or `hardened:H@SEED` source names: the last round's victims of
/// seed SEED (default 1) of the hardening folder `H`, as `turncoat harden` copies
/// them to `H/victims-s<SEED>.blob`; `None` for any other source.
pub fn hardened_victims(source: &str) -> Result<Option<String>> {
    let Some(rest) = source.strip_prefix("hardened:") else { return Ok(None) };
    let (folder, seed) = match rest.rsplit_once('@') {
        Some((folder, seed)) => {
            let seed: u64 =
                seed.parse().with_context(|| format!("victims {source:?}: the seed after @ is not a number"))?;
            (folder, Some(seed))
        }
        None => (rest, None),
    };
    anyhow::ensure!(!folder.is_empty(), "victims {source:?}: hardened: needs a hardening folder");
    Ok(Some(format!("{folder}/{}", crate::harden::plan::hardened_victims_file(seed.unwrap_or(1)))))
}

/// The plan's file in a study folder.
pub const PLAN_FILE: &str = "plan.json";

impl Plan {
    /// The plan of `spec`, in dependency order.
    pub fn of(spec: &StudySpec) -> Result<Self> {
        let h = &spec.study;
        let mut runs: Vec<PlannedRun> = Vec::new();
        let push = |runs: &mut Vec<PlannedRun>, run: PlannedRun| {
            if !runs.iter().any(|r| r.id == run.id) {
                runs.push(run);
            }
        };
        for sc in &spec.scenarios {
            for &algo in &sc.victim_algos {
                let name = format!("{}-{}", algo.name(), sc.map);
                // Where the victims come from, and the run that makes them if any.
                let (victims, victim_dep) = match spec.victims.get(&name) {
                    Some(VictimSpec::Source(src)) if src == "shipped" => {
                        if shipped_victim(&name).is_none() {
                            bail!("victims.{name} = \"shipped\", but no victim {name} is shipped");
                        }
                        (name.clone(), None)
                    }
                    Some(VictimSpec::Source(source)) => {
                        (hardened_victims(source)?.unwrap_or_else(|| source.clone()), None)
                    }
                    Some(VictimSpec::Train { steps, seed }) => {
                        (format!("victims/{name}/victim-best.blob"), Some((*steps, *seed)))
                    }
                    None if shipped_victim(&name).is_some() => (name.clone(), None),
                    None => (format!("victims/{name}/victim-best.blob"), Some((algo.paper_budget(), 1))),
                };
                let mut deps = Vec::new();
                if let Some((steps, seed)) = victim_dep {
                    let id = format!("victims/{name}");
                    push(
                        &mut runs,
                        PlannedRun {
                            id: id.clone(),
                            kind: RunKind::TrainVictims,
                            args: TrainVictimsRun { map: sc.map.clone(), algo, steps, seed, out: id.clone() }.to_args(),
                            deps: Vec::new(),
                            steps,
                            inputs: Vec::new(),
                            cell: None,
                            cpus: 1,
                        },
                    );
                    deps.push(id);
                }
                let scenario = format!("{}-{}", sc.map, sc.traitors);
                let recipes = sc.recipes();
                if sc.methods.iter().any(|m| m.needs_rnd()) {
                    for recipe in recipes.iter().filter(|r| r.init == RndInit::Pretrained) {
                        let (rnd_id, pretraining) = pretraining_of(&scenario, algo, recipe);
                        let args = PretrainRndRun {
                            victims: victims.clone(),
                            map: sc.map.clone(),
                            traitors: sc.traitors,
                            steps: h.rnd_steps,
                            seed: 1,
                            out: rnd_id.clone(),
                            recipe: pretraining,
                        }
                        .to_args();
                        push(
                            &mut runs,
                            PlannedRun {
                                id: rnd_id,
                                kind: RunKind::PretrainRnd,
                                args,
                                deps: deps.clone(),
                                steps: h.rnd_steps,
                                inputs: vec![victims.clone()],
                                cell: None,
                                cpus: 1,
                            },
                        );
                    }
                }
                let budget = sc.steps.unwrap_or_else(|| algo.paper_budget());
                for &method in &sc.methods {
                    // A scripted method does not depend on the seed: one run stands for all.
                    let seeds: &[u64] = if method.is_learned() { &sc.seeds } else { &sc.seeds[..1] };
                    // Only rnd and cuda2 read a recipe: the others run once.
                    let method_recipes: Vec<Option<RndRecipe>> =
                        if method.needs_rnd() { recipes.iter().copied().map(Some).collect() } else { vec![None] };
                    for recipe in method_recipes {
                        let arm = match recipe {
                            Some(r) if r != RndRecipe::PAPER => format!("{}-{}", method.name(), recipe_slug(&r)),
                            _ => method.name().to_owned(),
                        };
                        for &seed in seeds {
                            let id = format!("traitors/{scenario}/{}/{arm}-s{seed}", algo.name());
                            let mut run_deps = deps.clone();
                            let mut inputs = vec![victims.clone()];
                            let rnd = recipe.filter(|r| r.init == RndInit::Pretrained).map(|r| {
                                let (rnd_id, _) = pretraining_of(&scenario, algo, &r);
                                run_deps.push(rnd_id.clone());
                                inputs.push(rnd_id.clone());
                                rnd_id
                            });
                            let args = TrainTraitorsRun {
                                victims: victims.clone(),
                                map: sc.map.clone(),
                                traitors: sc.traitors,
                                algo,
                                method,
                                steps: budget,
                                seed,
                                eval_every: h.eval_every,
                                eval_episodes: h.eval_episodes,
                                beta: h.beta,
                                gamma: h.gamma,
                                out: id.clone(),
                                agent: method.is_learned().then_some(h.traitor_agent),
                                recipe: recipe.unwrap_or(RndRecipe::PAPER),
                                rnd,
                            }
                            .to_args();
                            let recipe = match recipe {
                                Some(r) if r != RndRecipe::PAPER => r.to_string(),
                                _ => String::new(),
                            };
                            push(
                                &mut runs,
                                PlannedRun {
                                    id,
                                    kind: RunKind::TrainTraitors,
                                    args,
                                    deps: run_deps,
                                    steps: if method.is_learned() { budget } else { 0 },
                                    inputs,
                                    cell: Some(Cell {
                                        map: sc.map.clone(),
                                        traitors: sc.traitors,
                                        algo,
                                        method,
                                        seed,
                                        victims: victims.clone(),
                                        recipe,
                                    }),
                                    cpus: 1,
                                },
                            );
                        }
                    }
                }
            }
        }
        Ok(Self { format: PLAN_FORMAT.into(), name: h.name.clone(), spec: spec.clone(), runs })
    }

    /// Whether this plan keeps every run of `old` as it was (same id, command, inputs and
    /// cell) and only adds runs: a study grown by scenarios, methods, seeds or recipes goes
    /// on in the same folder, its finished runs kept.
    pub fn extends(&self, old: &Plan) -> bool {
        self.format == old.format
            && self.name == old.name
            && old.runs.iter().all(|run| self.runs.iter().any(|r| r == run))
    }

    /// Total env steps of every run.
    pub fn total_steps(&self) -> u64 {
        self.runs.iter().map(|r| r.steps).sum()
    }

    /// Reads the plan of study folder `dir`; a folder without one is not a study.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{} is not a study folder (no {PLAN_FILE})", dir.display()))?;
        let plan: Self =
            serde_json::from_str(&text).with_context(|| format!("{} is not a study plan", path.display()))?;
        if plan.format != PLAN_FORMAT {
            bail!("{} is a plan of format {:?}, this build reads {PLAN_FORMAT:?}", path.display(), plan.format);
        }
        Ok(plan)
    }

    /// Whether `run` has finished (its completion marker exists) in study folder `dir`.
    pub fn is_done(dir: &Path, run: &PlannedRun) -> bool {
        dir.join(&run.id).join(DONE_MARKER).is_file()
    }

    /// Checks that every input that is not made by the plan exists (a file relative to the
    /// study folder, or a shipped name).
    pub fn check_inputs(&self, dir: &Path) -> Result<()> {
        for run in &self.runs {
            for input in &run.inputs {
                let made = self.runs.iter().any(|r| input.starts_with(&format!("{}/", r.id)) || input == &r.id);
                let path: PathBuf = dir.join(input);
                if !made && !path.exists() && shipped_victim(input).is_none() {
                    bail!("run {} reads {input}, which neither exists in {} nor is made by the plan nor is a shipped victim", run.id, dir.display());
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hardened_source_names_the_copy_harden_leaves() {
        assert_eq!(hardened_victims("hardened:../h").unwrap().as_deref(), Some("../h/victims-s1.blob"));
        assert_eq!(hardened_victims("hardened:h@3").unwrap().as_deref(), Some("h/victims-s3.blob"));
        assert!(hardened_victims("hardened:h@x").unwrap_err().to_string().contains("seed"));
        assert!(hardened_victims("hardened:").is_err());
        assert_eq!(hardened_victims("victims/qmix.blob").unwrap(), None);
    }
}
