//! `turncoat study`: a grid of traitor experiments from one command.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::study::spec::StudySpec;
use crate::study::{run_study, StudyOptions};

/// `turncoat study`.
#[derive(Debug, clap::Args)]
pub struct StudyArgs {
    /// A committed preset: quick (the default), paper or tiny.
    #[arg(long, conflicts_with_all = ["spec", "resume"])]
    pub preset: Option<String>,
    /// A study spec (TOML; the presets in host-cli/presets/ are examples).
    #[arg(long, value_name = "FILE", conflicts_with = "resume")]
    pub spec: Option<PathBuf>,
    /// Output folder (default: runs/study-<name>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue the study in DIR after a kill: finished runs are kept, the rest go on.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Runs in parallel (separate processes).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub jobs: u32,
    /// Write the plan (plan.json: every run, its command, inputs, outputs, dependencies) and stop.
    #[arg(long)]
    pub plan_only: bool,
    /// With --resume DIR: write the summary, figures and report from the runs' markers
    /// (done.json, failed.json) without running anything, as another executor (Ray) ends.
    #[arg(long, requires = "resume", conflicts_with = "plan_only")]
    pub summarise_only: bool,
}

pub fn study(args: &StudyArgs) -> Result<()> {
    let spec = match (&args.spec, &args.resume) {
        (_, Some(_)) => None,
        (Some(path), None) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("cannot read study spec {}", path.display()))?;
            Some(StudySpec::parse(&text).with_context(|| format!("study spec {}", path.display()))?)
        }
        (None, None) => Some(StudySpec::preset(args.preset.as_deref().unwrap_or("quick"))?),
    };
    let out = match (&args.resume, &args.out, &spec) {
        (Some(dir), _, _) => dir.clone(),
        (None, Some(out), _) => out.clone(),
        (None, None, Some(spec)) => PathBuf::from(format!("runs/study-{}", spec.study.name)),
        (None, None, None) => unreachable!("a study without --resume has a spec"),
    };
    let opts = StudyOptions {
        spec,
        out: out.clone(),
        resume: args.resume.is_some(),
        jobs: args.jobs as usize,
        plan_only: args.plan_only,
        summarise_only: args.summarise_only,
        progress: true,
    };
    let result = run_study(&opts)?;
    if args.plan_only {
        println!(
            "wrote {}/plan.json: {} runs, {:.2}M env steps",
            out.display(),
            result.plan.runs.len(),
            result.plan.total_steps() as f64 / 1e6
        );
        return Ok(());
    }
    println!("{}", result.summary.to_markdown());
    println!("summary.csv, summary.json, summary.md, report.md and figures/ in {}", out.display());
    let failed = result.summary.failed_runs.len();
    anyhow::ensure!(failed == 0, "{failed} run(s) of the study failed (see summary.md)");
    Ok(())
}
