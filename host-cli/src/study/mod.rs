//! `turncoat study`: the paper's experiment as one command. A spec (a preset or a TOML file)
//! becomes a plan of runs ([`plan`]), the local runner executes it with `--jobs` parallel
//! processes and resumes after a kill ([`runner`]), and the finished runs become a summary
//! with statistics over seeds, figures and a report ([`summary`], [`stats`]), scored by a
//! traitor detector when the spec names one ([`detection`]).

pub mod claims;
pub mod commands;
pub mod detection;
pub mod grid_figures;
pub mod owner;
pub mod plan;
pub mod runner;
pub mod spec;
pub mod stats;
pub mod summary;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};

use detection::StudyDetector;
use plan::{Plan, PlannedRun, RunKind, PLAN_FILE};
use spec::StudySpec;

use crate::atomic::write_atomic;
use crate::rnd::recipe::{PredictorUpdates, RndRecipe};
use crate::train::contract::Algo;
use crate::train::nets::agent_net::AgentKind;

/// Env steps per second of one QMIX MLP traitor run on the 2-core reference machine with two
/// runs side by side, evaluations included (the paper preset's own arguments, 2026-12-24:
/// (8+3)m-vs-8m minus_r 8,238, (6+2)m-vs-6m cuda2 9,657, (6+1)m-vs-6m 12,350-13,760): what
/// the time estimate assumes per job, with a little room.
pub const STEPS_PER_SECOND_PER_JOB: f64 = 9_000.0;

/// What a study invocation is asked to do.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    pub spec: Option<StudySpec>,
    pub out: PathBuf,
    pub resume: bool,
    pub jobs: usize,
    pub plan_only: bool,
    /// Summarise the runs' markers without running anything (see
    /// [`runner::recorded_outcomes`]).
    pub summarise_only: bool,
    /// With `summarise_only`: runs without a marker are listed, not refused.
    pub partial: bool,
    pub progress: bool,
}

/// What a study came to.
pub struct StudyResult {
    pub summary: summary::Summary,
    pub plan: Plan,
}

/// Wall time of a recurrent traitor run per env step, as a multiple of the MLP's (QMIX
/// minus_r on (6+2)m-vs-6m on a quiet core, the same hour, 2026-12-24: 5,068 env steps/s
/// over 50k steps against 13,659 over 200k; docs/PERFORMANCE.md).
pub const RECURRENT_TRAITOR_COST: f64 = 2.7;

/// Wall time per env step of a MAPPO traitor run, as a multiple of a QMIX one: MAPPO's
/// learner does about a quarter of QMIX's work per env step (docs/PERFORMANCE.md); on
/// (6+1)m-vs-6m beside another run (2026-12-24), the paper preset's 20.05M-step MAPPO
/// minus_r run read 43,821 env steps/s and 2.05M-step QMIX runs 12,350-13,760.
pub const MAPPO_TRAITOR_COST: f64 = 0.31;

/// Wall time per env step of a VDN traitor run, as a multiple of a QMIX one (no mixer
/// network): on (6+1)m-vs-6m beside another run (2026-12-24), VDN minus_r 44,230 env
/// steps/s against QMIX's 12,350-13,760.
pub const VDN_TRAITOR_COST: f64 = 0.32;

/// Wall time per env step of an `rnd` or `cuda2` run whose recipe updates the predictor
/// after every step (the released code's), as a multiple of the paper recipe's ((6+2)m-vs-6m,
/// QMIX, 2.05M steps, 2026-12-24: 510-600 s against 240-330 s).
pub const PER_STEP_RND_COST: f64 = 1.9;

/// A planned run's wall time per env step, in units of `1 / STEPS_PER_SECOND_PER_JOB`.
fn cost_per_step(run: &PlannedRun, recurrent: bool) -> f64 {
    if run.kind != RunKind::TrainTraitors {
        return 1.0;
    }
    let Some(cell) = &run.cell else { return 1.0 };
    let mut cost = if recurrent { RECURRENT_TRAITOR_COST } else { 1.0 };
    cost *= match cell.algo {
        Algo::Qmix => 1.0,
        Algo::Vdn => VDN_TRAITOR_COST,
        Algo::Mappo => MAPPO_TRAITOR_COST,
    };
    let per_step = cell.method.needs_rnd()
        && cell.recipe.parse::<RndRecipe>().is_ok_and(|r| r.updates == PredictorUpdates::PerStep);
    if per_step {
        cost *= PER_STEP_RND_COST;
    }
    cost
}

/// The estimated wall time of the unfinished runs of `plan` with `jobs` parallel runs.
pub fn estimate_seconds(plan: &Plan, dir: &Path, jobs: usize) -> f64 {
    let recurrent = plan.spec.study.traitor_agent == AgentKind::Rnn;
    let left: f64 =
        plan.runs.iter().filter(|r| !Plan::is_done(dir, r)).map(|r| r.steps as f64 * cost_per_step(r, recurrent)).sum();
    left / (STEPS_PER_SECOND_PER_JOB * jobs.clamp(1, 2) as f64)
}

/// The summary of `plan`'s runs in `dir` with these `outcomes` (and the plan's other runs
/// listed as `unfinished`), scored by the study's detector when it has one; writes nothing.
pub fn summary_of(
    plan: &Plan,
    dir: &Path,
    outcomes: &BTreeMap<String, runner::RunOutcome>,
    unfinished: Vec<String>,
    detector: Option<&StudyDetector>,
) -> Result<(summary::FinishedRuns, summary::Summary)> {
    let runs = summary::load_runs(plan, dir, outcomes)?;
    let mut summary = summary::summarise(plan, dir, outcomes, &runs)?;
    summary.unfinished_runs = unfinished;
    if let Some(detector) = detector {
        detector.add_scores(&mut summary, plan, dir, &runs)?;
    }
    Ok((runs, summary))
}

/// Runs (or resumes) a study.
pub fn run_study(opts: &StudyOptions) -> Result<StudyResult> {
    let started = Instant::now();
    let dir = &opts.out;
    let plan = if opts.resume {
        Plan::read(dir)?
    } else {
        let spec = opts.spec.clone().context("a study needs a spec or a preset")?;
        let plan = Plan::of(&spec)?;
        if dir.join(PLAN_FILE).is_file() {
            let old = Plan::read(dir)?;
            if old != plan && !plan.extends(&old) {
                bail!(
                    "{} holds another study's plan (one this spec neither equals nor extends by runs and scenarios); use --resume {0} to continue it, or another --out",
                    dir.display()
                );
            }
        }
        plan
    };
    plan.check_inputs(dir)?;
    let detector = StudyDetector::of(&plan, dir)?;
    crate::atomic::create_folder(dir)?;
    // One runner at a time per folder; held until the study returns.
    let _lock = if opts.plan_only { None } else { Some(owner::StudyLock::take(dir)?) };
    crate::atomic::remove_leftover_temps(dir)?;
    write_atomic(&dir.join(PLAN_FILE), serde_json::to_string_pretty(&plan)?.as_bytes())?;
    let estimate = estimate_seconds(&plan, dir, opts.jobs);
    let done = plan.runs.iter().filter(|r| Plan::is_done(dir, r)).count();
    if opts.progress && !opts.summarise_only {
        println!(
            "study {}: {} runs ({done} already finished), {:.2}M env steps left, estimated {:.0} min with {} jobs on a 2-core machine; outputs in {}",
            plan.name,
            plan.runs.len(),
            plan.runs.iter().filter(|r| !Plan::is_done(dir, r)).map(|r| r.steps).sum::<u64>() as f64 / 1e6,
            estimate / 60.0,
            opts.jobs,
            dir.display()
        );
    }
    if opts.plan_only {
        return Ok(StudyResult {
            summary: summary::Summary {
                name: plan.name.clone(),
                groups: Vec::new(),
                orderings: Vec::new(),
                cross_claims: Vec::new(),
                failed_runs: Vec::new(),
                unfinished_runs: Vec::new(),
                run_seconds: 0.0,
                detector: None,
            },
            plan,
        });
    }
    let (outcomes, unfinished) = if opts.summarise_only {
        runner::recorded_outcomes(&plan, dir, opts.partial)?
    } else {
        let exe = std::env::current_exe().context("cannot find the turncoat binary")?;
        (runner::run_plan(&plan.runs, dir, opts.jobs, &exe, opts.progress)?, Vec::new())
    };
    let (runs, summary) = summary_of(&plan, dir, &outcomes, unfinished, detector.as_ref())?;
    summary.write(dir)?;
    let figures = summary::write_figures(&plan, dir, &outcomes, &runs, &summary)?;
    let wall_seconds = (!opts.summarise_only).then(|| started.elapsed().as_secs_f64());
    summary::write_report(dir, &summary, &figures, wall_seconds)?;
    Ok(StudyResult { summary, plan })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recurrent_traitors_lengthen_only_the_traitor_runs_estimate() {
        let spec = "[study]\nname = 'x'\n[[scenario]]\nmap = '6m'\ntraitors = 2\nvictim_algos = ['qmix']\nmethods = ['minus_r', 'cuda2']\nseeds = [1]\nsteps = 100_000\n";
        let estimate = |text: &str| {
            let plan = Plan::of(&StudySpec::parse(text).unwrap()).unwrap();
            estimate_seconds(&plan, Path::new("/nonexistent"), 1)
        };
        let mlp = estimate(spec);
        let rnn = estimate(&spec.replace("name = 'x'", "name = 'x'\ntraitor_agent = 'rnn'"));
        // Two traitor runs of 100k steps, one RND pre-training of 200k (the default) that the
        // agent does not touch.
        let per_step = 1.0 / STEPS_PER_SECOND_PER_JOB;
        assert!((mlp - 400_000.0 * per_step).abs() < 1e-6, "{mlp}");
        assert!((rnn - (200_000.0 + 2.0 * 100_000.0 * RECURRENT_TRAITOR_COST) * per_step).abs() < 1e-6, "{rnn}");
        // MAPPO and VDN traitors and the released recipe's per-step predictor update change only
        // their own runs: pre-training 200k, minus_r and cuda2 [release] of 100k each.
        let mappo = estimate(&spec.replace("['qmix']", "['mappo']"));
        assert!((mappo - (200_000.0 + 2.0 * 100_000.0 * MAPPO_TRAITOR_COST) * per_step).abs() < 1e-6, "{mappo}");
        let vdn = estimate(&spec.replace("['qmix']", "['vdn']"));
        assert!((vdn - (200_000.0 + 2.0 * 100_000.0 * VDN_TRAITOR_COST) * per_step).abs() < 1e-6, "{vdn}");
        let release = estimate(&spec.replace("seeds = [1]", "seeds = [1]\nrnd_recipes = ['release']"));
        let expected = 100_000.0 + 100_000.0 * PER_STEP_RND_COST;
        assert!((release - expected * per_step).abs() < 1e-6, "{release} vs {}", expected * per_step);
    }
}
