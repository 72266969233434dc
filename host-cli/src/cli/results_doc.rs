//! `turncoat results-doc`: docs/RESULTS.md from the committed results, or a check that it is
//! what they generate.

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::atomic::write_atomic;
use crate::results_doc::{for_file, DEFAULT_OUT, DEFAULT_RESULTS, REGENERATE};

/// `turncoat results-doc`.
#[derive(Debug, clap::Args)]
pub struct ResultsDocArgs {
    /// The results folder: studies (plan.json), hardenings (harden.json) and detector
    /// benchmarks (benchmark.md), searched a few levels deep. Nothing in it is written.
    #[arg(long, value_name = "DIR", default_value = DEFAULT_RESULTS)]
    pub results: PathBuf,
    /// The markdown file to write (its links are relative to its folder).
    #[arg(long, value_name = "FILE", default_value = DEFAULT_OUT)]
    pub out: PathBuf,
    /// Write nothing: exit non-zero if FILE is not what the results generate.
    #[arg(long)]
    pub check: bool,
}

pub fn results_doc(args: &ResultsDocArgs) -> Result<()> {
    let markdown = for_file(&args.results, &args.out)?;
    if args.check {
        let current = std::fs::read(&args.out).unwrap_or_default();
        if current != markdown.as_bytes() {
            bail!(
                "{} is not what {} generates; regenerate it with `{}` (from the repository's root: `{REGENERATE}`)",
                args.out.display(),
                args.results.display(),
                command_line(args)
            );
        }
        println!("{} is what {} generates", args.out.display(), args.results.display());
        return Ok(());
    }
    write_atomic(&args.out, markdown.as_bytes())?;
    println!("wrote {} from {}", args.out.display(), args.results.display());
    Ok(())
}

/// The command that writes what `args` checks.
fn command_line(args: &ResultsDocArgs) -> String {
    format!("turncoat results-doc --results {} --out {}", args.results.display(), args.out.display())
}
