use std::process::ExitCode;

use clap::Parser;
use turncoat_host::cli::{run, Cli};

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line: "cannot load ...: <cause>".
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
