//! The batch commands: `catapult run` (one case, or many in one process) and `catapult
//! optimise` (a study without a server).

use super::error::{CliError, CliResult};
use super::input::{valid_case, valid_study};
use super::progress::StudyProgress;
use anyhow::Context;
use catapult::case::Fidelity;
use catapult::optimise::{run_study, LocalEvaluator, StudyError, StudyHooks};
use catapult::solver::batch::{run_all, run_with, Workspace};
use catapult::solver::{RunHooks, RunOutput, RunResult};
use clap::Args;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

// The arguments of `catapult run` (documented on `Command::Run`).
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Case documents (JSON); `-` reads stdin. With more than one, the cases run in this
    /// one process on every core (`--threads`), and each prints one JSON line in the
    /// order given: `{"file", "result"}`, or `{"file", "error"}` for a case that is
    /// invalid, cannot be read or whose run failed; the exit status is then 2 if a case
    /// was invalid, else 1.
    #[arg(required = true, num_args = 1..)]
    pub cases: Vec<PathBuf>,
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
    /// Solver threads for several cases (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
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
/// `catapult run CASE CASE…`: [`run_many`].
pub fn run(args: RunArgs) -> CliResult {
    let [path] = args.cases.as_slice() else {
        return run_many(&args);
    };
    if let Some(robustness) = &args.robustness {
        return super::studies::check_robustness(path, args.fidelity, robustness);
    }
    let case = valid_case(path, args.fidelity)?;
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

/// Cases loaded, validated and run at a time by [`run_many`]: their lines are printed as
/// each chunk ends, so memory stays bounded whatever the number of cases.
const CHUNK: usize = 256;

/// One line of [`run_many`]'s output.
#[derive(Serialize)]
struct Line<'a> {
    file: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    result: Option<&'a RunResult>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// `catapult run CASE CASE…`: every case in this process, metrics only, through the
/// batch entry point (one workspace per solver thread, each launch run once), one JSON
/// line per case in the order given. A bad case or a failed run is its own line and
/// does not stop the others.
fn run_many(args: &RunArgs) -> CliResult {
    let n = args.cases.len();
    for (flag, given) in [
        ("--series", args.series.is_some()),
        ("--frames", args.frames.is_some()),
        ("--robustness", args.robustness.is_some()),
    ] {
        if given {
            return Err(CliError::Invalid(format!(
                "{flag} takes one case; {n} were given"
            )));
        }
    }
    if args.cases.iter().filter(|p| p.as_os_str() == "-").count() > 1 {
        return Err(CliError::Invalid(
            "`-` (stdin) can be given once".to_string(),
        ));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("starting the solver threads")?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let (mut invalid, mut failed) = (0, 0);
    for chunk in args.cases.chunks(CHUNK) {
        let mut cases = Vec::with_capacity(chunk.len());
        let loaded: Vec<Result<usize, CliError>> = chunk
            .iter()
            .map(|path| {
                valid_case(path, args.fidelity).map(|case| {
                    cases.push(case);
                    cases.len() - 1
                })
            })
            .collect();
        let results = pool.install(|| run_all(&cases));
        for (path, loaded) in chunk.iter().zip(loaded) {
            let line = match loaded {
                // Bad input (exit status 2), or a file that cannot be read (1), as for
                // one case.
                Err(error) => {
                    match error {
                        CliError::Invalid(_) => invalid += 1,
                        _ => failed += 1,
                    }
                    failure(path, with_causes(error))
                }
                Ok(i) => match &results[i] {
                    Ok(result) => Line {
                        file: path.display().to_string(),
                        result: Some(result),
                        error: None,
                    },
                    Err(e) => {
                        failed += 1;
                        failure(path, format!("run failed: {e}"))
                    }
                },
            };
            serde_json::to_writer(&mut out, &line)?;
            out.write_all(b"\n").context("writing the results")?;
        }
        out.flush().context("writing the results")?;
    }
    let summary = format!("{n} cases: {invalid} invalid, {failed} failed");
    if invalid > 0 {
        Err(CliError::Invalid(summary))
    } else if failed > 0 {
        Err(CliError::Failed(summary))
    } else {
        Ok(())
    }
}

/// The error's message with its causes (a file that cannot be read: why).
fn with_causes(e: CliError) -> String {
    match e {
        CliError::Other(e) => format!("{e:#}"),
        e => e.to_string(),
    }
}

fn failure(path: &Path, error: String) -> Line<'static> {
    Line {
        file: path.display().to_string(),
        result: None,
        error: Some(error),
    }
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
