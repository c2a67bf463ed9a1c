//! The command line: the clap definitions, one file per command group, and the one
//! error type whose variants are the exit statuses ([`error::CliError`]).
//!
//! - [`batch`]: `run` and `optimise`, a case or a study without a server;
//! - [`studies`]: `run --robustness`, `robustness-price`, `bench-problems`;
//! - [`converge`]: the grid-convergence study;
//! - [`serve`]: the REST API and the dashboard;
//! - [`worker`]: the job loops alone, on a shared database;
//! - [`input`]: reading cases and studies with their command-line overrides;
//! - [`progress`]: a study's progress and best-so-far on stderr;
//! - [`signals`]: SIGPIPE for batch commands, Ctrl-C and SIGTERM for the server.

mod batch;
mod converge;
mod error;
mod input;
mod progress;
mod serve;
mod signals;
mod studies;
mod worker;

use error::CliResult;

use catapult::case::REFERENCE_CASE_JSON;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "catapult",
    version,
    about = "Pneumatic UAV catapult damper: solver, optimiser and service"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one case and print the result JSON on stdout.
    Run(batch::RunArgs),
    /// Run an optimisation study without a server: progress on stderr, the study result
    /// JSON (best variables, metrics, the full case to reproduce it) on stdout.
    Optimise(batch::OptimiseArgs),
    /// The price of robustness: run a robust study at several tolerance widths (its
    /// robustness ranges scaled about the nominal point) and report the best objective
    /// against the width, as a Markdown table on stdout and optionally an SVG plot.
    RobustnessPrice(studies::PriceArgs),
    /// The optimiser's benchmark set: each problem (DIR/NAME.json, a study) against its
    /// brute-force reference (DIR/NAME.reference.json). With --reference, (re)compute the
    /// references first.
    BenchProblems(studies::BenchArgs),
    /// Grid-convergence study of a case at the axisymmetric fidelity: runs it on grids
    /// refined by 2 in both directions, prints per metric the values, the observed order,
    /// the Richardson value and each grid's GCI (Fs = 1.25), and writes them as JSON.
    Converge(converge::ConvergeArgs),
    /// Print the reference case (the paper's arrangement) on stdout.
    Example,
    /// Serve the REST API and the dashboard (default http://127.0.0.1:8080).
    Serve(serve::ServeArgs),
    /// Claim and run queued jobs from the database with no HTTP side (run any number, on
    /// any machine that reaches a PostgreSQL `--database`, or on the machine of a SQLite
    /// file). Takes `serve`'s options; those of the HTTP side are ignored.
    Worker(serve::ServeArgs),
}

impl Cli {
    /// Run the command.
    pub fn run(self) -> CliResult {
        if !matches!(self.command, Command::Serve(_) | Command::Worker(_)) {
            signals::default_sigpipe();
        }
        match self.command {
            Command::Run(args) => batch::run(args),
            Command::Optimise(args) => batch::optimise(args),
            Command::RobustnessPrice(args) => studies::robustness_price(args),
            Command::BenchProblems(args) => studies::bench_problems(args),
            Command::Converge(args) => converge::converge(args),
            Command::Example => {
                print!("{REFERENCE_CASE_JSON}");
                Ok(())
            }
            Command::Serve(config) => serve::serve(config),
            Command::Worker(config) => worker::worker(config),
        }
    }
}
