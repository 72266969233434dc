//! `turncoat study`: a grid of traitor experiments from one command.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::read_capped::{read_capped_text, TEXT_CAP};
use crate::study::spec::StudySpec;
use crate::study::{run_study, StudyOptions};

/// `turncoat study`.
#[derive(Debug, clap::Args)]
pub struct StudyArgs {
    /// A committed preset: quick (the default), paper, tiny or rnd-recipes (the RND-recipe
    /// benchmark, host-cli/TRAITORS.md).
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
    /// With --summarise-only: summarise the runs that have a marker and list the others,
    /// for a grid still being run (over several sittings, or by several machines).
    #[arg(long, requires = "summarise_only")]
    pub partial: bool,
    /// Where the runs execute: here, as child processes, or on a Ray cluster through
    /// `python -m turncoat.ray_study` (the Python package with its `ray` extra; the
    /// interpreter is $TURNCOAT_PYTHON, else python3). See docs/RAY.md.
    #[arg(long, value_enum, default_value_t = Executor::Local, conflicts_with = "summarise_only")]
    pub executor: Executor,
    /// With --executor ray: the cluster (auto: the one `ray start` runs here; local: a Ray
    /// instance of this machine alone; or HOST:PORT).
    #[arg(long, default_value = "auto", value_name = "ADDRESS")]
    pub ray_address: String,
}

/// Who runs a study's runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Executor {
    /// Child processes of this binary, `--jobs` at a time.
    Local,
    /// Ray tasks, one per run (`python -m turncoat.ray_study`).
    Ray,
}

/// The Python interpreter `--executor ray` runs.
const PYTHON_VARIABLE: &str = "TURNCOAT_PYTHON";

pub fn study(args: &StudyArgs) -> Result<()> {
    // clap drops `requires = "resume"` when a flag that conflicts with --resume is given.
    anyhow::ensure!(
        !args.summarise_only || args.resume.is_some(),
        "--summarise-only summarises an existing study: give it --resume DIR"
    );
    let spec = match (&args.spec, &args.resume) {
        (_, Some(_)) => None,
        (Some(path), None) => {
            let text = read_capped_text(path, TEXT_CAP, "study spec")?;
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
        // The Ray executor reads the plan this writes (after checking its inputs).
        plan_only: args.plan_only || args.executor == Executor::Ray,
        summarise_only: args.summarise_only,
        partial: args.partial,
        progress: true,
    };
    let result = run_study(&opts)?;
    if args.executor == Executor::Ray && !args.plan_only {
        return run_on_ray(&out, &args.ray_address);
    }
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

/// Hands the study in `out` (its plan written) to `python -m turncoat.ray_study`, which runs
/// it on Ray and writes the summary with this binary.
fn run_on_ray(out: &Path, address: &str) -> Result<()> {
    let python = std::env::var_os(PYTHON_VARIABLE).unwrap_or_else(|| "python3".into());
    let exe = std::env::current_exe().context("cannot find the turncoat binary")?;
    let status = std::process::Command::new(&python)
        .args(["-m", "turncoat.ray_study"])
        .arg(out)
        .args(["--address", address, "--turncoat"])
        .arg(&exe)
        .status()
        .with_context(|| {
            format!("cannot start {} (set ${PYTHON_VARIABLE} to a Python with turncoat[ray])", python.to_string_lossy())
        })?;
    anyhow::ensure!(status.success(), "the Ray executor ended with {status} (see its output above)");
    Ok(())
}
