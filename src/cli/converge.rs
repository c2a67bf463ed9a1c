//! `catapult converge`: the grid-convergence study of a case at the axisymmetric
//! fidelity (the engine: `catapult::solver::converge`).

use super::error::{CliError, CliResult};
use super::input::valid_case;
use anyhow::Context;
use catapult::case::Fidelity;
use catapult::solver::converge::{self, GridRun, DEFAULT_METRICS};
use catapult::solver::{Metrics, RunBudget, RunHooks};
use clap::Args;
use std::path::PathBuf;

// The arguments of `catapult converge` (documented on `Command::Converge`).
#[derive(Debug, Args)]
pub struct ConvergeArgs {
    /// Case document (JSON); `-` reads stdin.
    pub case: PathBuf,
    /// Number of grids (at least 3).
    #[arg(long, default_value_t = 3)]
    pub grids: usize,
    /// How many times the finest grid refines the case's own grid by 2 (the default
    /// 1 makes the case's grid the middle one of three).
    #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
    pub finest: i32,
    /// Metrics to analyse (docs/model.md names), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_METRICS.map(String::from))]
    pub metrics: Vec<String>,
    /// Skip the time-step check (the case's grid again at half the Courant number, the
    /// metrics' noise floor: a metric whose refinement differences are within it is
    /// reported as grid-independent, with no order).
    #[arg(long)]
    pub no_time_step_check: bool,
    /// Write the study as JSON to this file.
    #[arg(long, default_value = "converge.json")]
    pub json: PathBuf,
    /// Longest wall-clock time of each grid's run (s): a grid finer than the case's may
    /// need more than a run's default budget (300 s).
    #[arg(long, default_value_t = RunBudget::default().max_wall_seconds)]
    pub max_run_seconds: f64,
}

/// The grids one after another (each on 2 threads), a line per finished run on
/// stderr, the table on stdout, the JSON to `--json`.
pub fn converge(args: ConvergeArgs) -> CliResult {
    let case = valid_case(&args.case, Some(Fidelity::Axisymmetric))?;
    if let Some(bad) = args
        .metrics
        .iter()
        .find(|m| !Metrics::NAMES.contains(&m.as_str()))
    {
        return Err(CliError::Invalid(format!(
            "--metrics: unknown metric `{bad}`; known: {}",
            Metrics::NAMES.join(", ")
        )));
    }
    let grids = converge::grids(&case, args.grids, args.finest)
        .map_err(|e| CliError::Invalid(e.to_string()))?;
    if args.max_run_seconds.is_nan() || args.max_run_seconds <= 0.0 {
        return Err(CliError::Invalid(format!(
            "--max-run-seconds: must be > 0, got {}",
            args.max_run_seconds
        )));
    }
    let budget = RunBudget {
        max_wall_seconds: args.max_run_seconds,
        ..RunBudget::default()
    };
    let hooks = RunHooks {
        parallel: true,
        budget: Some(&budget),
        ..Default::default()
    };
    let names: Vec<&str> = args.metrics.iter().map(String::as_str).collect();
    let mut on_run = |r: &GridRun| {
        eprintln!(
            "grid {} × {:.3} mm: {} steps, {:.3e} cell updates, {:.1} s",
            r.grid.cells_radial,
            r.grid.cell_size * 1e3,
            r.steps,
            r.cell_updates as f64,
            r.wall_time_s
        );
    };
    let failed =
        |e: converge::ConvergeError| CliError::Failed(format!("convergence study failed: {e}"));
    let mut study =
        converge::run_study(&case, &grids, &names, &hooks, &mut on_run).map_err(failed)?;
    if let Some(grid) = (!args.no_time_step_check)
        .then(|| converge::check_grid(&grids))
        .flatten()
    {
        let check = converge::time_step_check(&case, &grid, &hooks).map_err(failed)?;
        eprint!("time-step check at cfl {}: ", check.checked_cfl());
        on_run(&check.run);
        study.apply_time_step_check(check);
    }
    print!("{}", study.table());
    std::fs::write(&args.json, serde_json::to_vec_pretty(&study)?)
        .with_context(|| format!("writing {}", args.json.display()))?;
    Ok(())
}
