//! `turncoat study`: the paper's experiment as one command. A spec (a preset or a TOML file)
//! becomes a plan of runs ([`plan`]), the local runner executes it with `--jobs` parallel
//! processes and resumes after a kill ([`runner`]), and the finished runs become a summary
//! with statistics over seeds, figures and a report ([`summary`], [`stats`]).

pub mod plan;
pub mod runner;
pub mod spec;
pub mod stats;
pub mod summary;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};

use plan::{Plan, PLAN_FILE};
use spec::StudySpec;

use crate::train::atomic::write_atomic;

/// Env steps per second of one traitor run on the 2-core reference machine with two runs side
/// by side (QMIX, (6+2)m-vs-6m: 4,900 measured in the quick study, evaluations included): what
/// the time estimate assumes per job, with a little room.
pub const STEPS_PER_SECOND_PER_JOB: f64 = 4_500.0;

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
    pub progress: bool,
}

/// What a study came to.
pub struct StudyResult {
    pub summary: summary::Summary,
    pub plan: Plan,
}

/// The estimated wall time of the unfinished runs of `plan` with `jobs` parallel runs.
pub fn estimate_seconds(plan: &Plan, dir: &Path, jobs: usize) -> f64 {
    let left: u64 = plan.runs.iter().filter(|r| !Plan::is_done(dir, r)).map(|r| r.steps).sum();
    left as f64 / (STEPS_PER_SECOND_PER_JOB * jobs.clamp(1, 2) as f64)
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
            if old != plan {
                bail!(
                    "{} holds another study's plan; use --resume {0} to continue it, or another --out",
                    dir.display()
                );
            }
        }
        plan
    };
    plan.check_inputs(dir)?;
    std::fs::create_dir_all(dir)?;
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
                failed_runs: Vec::new(),
                run_seconds: 0.0,
            },
            plan,
        });
    }
    let outcomes = if opts.summarise_only {
        runner::recorded_outcomes(&plan, dir)?
    } else {
        let exe = std::env::current_exe().context("cannot find the turncoat binary")?;
        runner::run_plan(&plan, dir, opts.jobs, &exe, opts.progress)?
    };
    let runs = summary::load_runs(&plan, dir, &outcomes)?;
    let summary = summary::summarise(&plan, dir, &outcomes, &runs)?;
    summary.write(dir)?;
    let figures = summary::write_figures(&plan, dir, &outcomes, &runs, &summary)?;
    let wall_seconds = (!opts.summarise_only).then(|| started.elapsed().as_secs_f64());
    summary::write_report(dir, &summary, &figures, wall_seconds)?;
    Ok(StudyResult { summary, plan })
}
