use std::process::ExitCode;

use clap::Parser;
use turncoat_host::cli::{run, Cli};
use turncoat_host::stack::on_large_stack;

fn main() -> ExitCode {
    let cli = Cli::parse();
    // See `stack`: kernel values are large and debug builds copy them through the stack.
    match on_large_stack(move || run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line: "cannot load ...: <cause>".
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
