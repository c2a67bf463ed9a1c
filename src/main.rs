//! `catapult`: the command line — run a case, optimise a study, serve the API and
//! dashboard. The commands are in `cli/`; every failure is a `CliError` (`cli/error.rs`), whose
//! variant gives the exit status (0 success, 1 a failed run or study, 2 bad input).

mod cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::Cli::parse().run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => e.report(),
    }
}
