//! The batch commands: `catapult run` (one case) and `catapult optimise` (a study
//! without a server).

use super::error::{CliError, CliResult};
use super::input::{valid_case, valid_study};
use super::progress::StudyProgress;
use anyhow::Context;
use catapult::case::Fidelity;
use catapult::optimise::{run_study, LocalEvaluator, StudyError, StudyHooks};
use catapult::solver::batch::{run_with, Workspace};
use catapult::solver::{RunHooks, RunOutput};
use clap::Args;
use std::path::PathBuf;

// The arguments of `catapult run` (documented on `Command::Run`).
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Case document (JSON); `-` reads stdin.
    pub case: PathBuf,
    /// Override `solver.fidelity`.
    #[arg(long)]
    pub fidelity: Option<Fidelity>,
    /// Write the time series as CSV to this file.
    #[arg(long)]
    pub series: Option<PathBuf>,
    /// Write the field frames (axisymmetric runs) as JSON to this file.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Check the case over a robustness block (JSON: parameters, scenarios) instead:
    /// every scenario is run and judged against the case's limits; prints the check.
    #[arg(long, conflicts_with_all = ["series", "frames"])]
    pub robustness: Option<PathBuf>,
}

// The arguments of `catapult optimise`.
#[derive(Debug, Args)]
pub struct OptimiseArgs {
    /// Study document (JSON); `-` reads stdin.
    pub study: PathBuf,
    /// Override the study's `max_evaluations` (a hard cap on designs asked for).
    #[arg(long)]
    pub max_evaluations: Option<usize>,
    /// Solver threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

/// `catapult run CASE`: the result JSON on stdout, the series and the frames to files.
pub fn run(args: RunArgs) -> CliResult {
    if let Some(robustness) = &args.robustness {
        return super::studies::check_robustness(&args.case, args.fidelity, robustness);
    }
    let case = valid_case(&args.case, args.fidelity)?;
    // A single run: the field model may split its sweeps across two threads.
    let hooks = RunHooks {
        parallel: true,
        ..Default::default()
    };
    // Without --series or --frames only the result is printed: a metrics-only run (the
    // same result, without the series' snapshots), so a shell loop over cases is fast.
    let run = if args.series.is_none() && args.frames.is_none() {
        let mut workspace = Workspace::default();
        run_with(&case, None, &hooks, &mut workspace).map(|result| RunOutput {
            result,
            series: Default::default(),
            frames: None,
        })
    } else {
        catapult::solver::run(&case, &hooks)
    };
    let output = run.map_err(|e| CliError::Failed(format!("run failed: {e}")))?;
    if let Some(path) = args.series {
        std::fs::write(&path, output.series.to_csv())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = args.frames {
        let frames = output.frames.as_ref().context(
            "--frames needs an axisymmetric run (solver.fidelity = \"axisymmetric\" or --fidelity axisymmetric)",
        )?;
        std::fs::write(&path, serde_json::to_vec(frames)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!("{}", serde_json::to_string_pretty(&output.result)?);
    Ok(())
}

/// `catapult optimise STUDY`: progress on stderr, the study result JSON on stdout.
pub fn optimise(args: OptimiseArgs) -> CliResult {
    let study = valid_study(&args.study, args.max_evaluations)?;
    let evaluator = LocalEvaluator::new(args.threads).context("starting the solver threads")?;
    let progress = StudyProgress::new(&study)?;
    let on_evaluation = |e: &_| progress.evaluated(e);
    let hooks = StudyHooks {
        on_evaluation: Some(&on_evaluation),
        cancel: None,
    };
    let result = run_study(&study, &evaluator, &hooks);
    progress.finish();
    match result {
        Ok(result) => {
            eprintln!("{}", result.message);
            println!("{}", serde_json::to_string_pretty(&result)?);
            Ok(())
        }
        Err(StudyError::Invalid(errors)) => Err(CliError::Invalid(format!(
            "invalid study {}:\n{errors}",
            args.study.display()
        ))),
        Err(e) => Err(CliError::Failed(format!("study failed: {e}"))),
    }
}
