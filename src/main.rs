//! `catapult`: the command line — run a case, optimise a study, serve the API and dashboard.

use anyhow::Context;
use catapult::case::{Case, CaseError, Fidelity, REFERENCE_CASE_JSON};
use catapult::optimise::{
    run_study, Evaluation, LocalEvaluator, Sense, Study, StudyError, StudyHooks,
};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

mod commands;

#[derive(Parser)]
#[command(
    name = "catapult",
    version,
    about = "Pneumatic UAV catapult damper: solver, optimiser and service"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one case and print the result JSON on stdout.
    Run {
        /// Case document (JSON); `-` reads stdin.
        case: PathBuf,
        /// Override `solver.fidelity`.
        #[arg(long)]
        fidelity: Option<Fidelity>,
        /// Write the time series as CSV to this file.
        #[arg(long)]
        series: Option<PathBuf>,
        /// Write the field frames (axisymmetric runs) as JSON to this file.
        #[arg(long)]
        frames: Option<PathBuf>,
        /// Check the case over a robustness block (JSON: parameters, scenarios) instead:
        /// every scenario is run and judged against the case's limits; prints the check.
        #[arg(long, conflicts_with_all = ["series", "frames"])]
        robustness: Option<PathBuf>,
    },
    /// Run an optimisation study without a server: progress on stderr, the study result
    /// JSON (best variables, metrics, the full case to reproduce it) on stdout.
    Optimise {
        /// Study document (JSON); `-` reads stdin.
        study: PathBuf,
        /// Override the study's `max_evaluations` (a hard cap on designs asked for).
        #[arg(long)]
        max_evaluations: Option<usize>,
        /// Solver threads (0 = one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// The price of robustness: run a robust study at several tolerance widths (its
    /// robustness ranges scaled about the nominal point) and report the best objective
    /// against the width, as a Markdown table on stdout and optionally an SVG plot.
    RobustnessPrice {
        /// Study document with a `robustness` block.
        study: PathBuf,
        /// Width factors (1 = the block's own ranges, 0 = no uncertainty).
        #[arg(long, value_delimiter = ',', default_value = "0,0.5,1,2")]
        widths: Vec<f64>,
        /// Write the plot (SVG) here.
        #[arg(long)]
        svg: Option<PathBuf>,
        /// Write the rows as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Override the study's `max_evaluations`.
        #[arg(long)]
        max_evaluations: Option<usize>,
        /// Solver threads (0 = one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// The optimiser's benchmark set: each problem (DIR/NAME.json, a study) against its
    /// brute-force reference (DIR/NAME.reference.json). With --reference, (re)compute the
    /// references first.
    BenchProblems {
        /// Directory of the problems.
        #[arg(default_value = "benches/problems")]
        dir: PathBuf,
        /// Recompute the references (Latin hypercube + refinement) and write them.
        #[arg(long)]
        reference: bool,
        /// Reference samples.
        #[arg(long, default_value_t = 20_000)]
        samples: usize,
        /// Reference refinements (local runs from the best distinct samples).
        #[arg(long, default_value_t = 8)]
        refine: usize,
        /// Seeds of the method trials.
        #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
        seeds: Vec<u64>,
        /// Only the references: no method trials.
        #[arg(long, requires = "reference")]
        no_trials: bool,
        /// Methods tried.
        #[arg(long, value_delimiter = ',', default_value = "nelder-mead,gradient")]
        methods: Vec<String>,
        /// Trials without the global search (`"global": false`, the local method alone).
        #[arg(long)]
        local_only: bool,
        /// Designs per trial.
        #[arg(long, default_value_t = 600)]
        max_evaluations: usize,
        /// Only the problems whose name contains this.
        #[arg(long)]
        only: Option<String>,
        /// Solver threads (0 = one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Grid-convergence study of a case at the axisymmetric fidelity: runs it on grids
    /// refined by 2 in both directions, prints per metric the values, the observed order,
    /// the Richardson value and each grid's GCI (Fs = 1.25), and writes them as JSON.
    Converge {
        /// Case document (JSON); `-` reads stdin.
        case: PathBuf,
        /// Number of grids (at least 3).
        #[arg(long, default_value_t = 3)]
        grids: usize,
        /// How many times the finest grid refines the case's own grid by 2 (the default
        /// 1 makes the case's grid the middle one of three).
        #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
        finest: i32,
        /// Metrics to analyse (docs/model.md names), comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = catapult::converge::DEFAULT_METRICS.map(String::from))]
        metrics: Vec<String>,
        /// Write the study as JSON to this file.
        #[arg(long, default_value = "converge.json")]
        json: PathBuf,
    },
    /// Print the reference case (the paper's arrangement) on stdout.
    Example,
    /// Serve the REST API and the dashboard (default http://127.0.0.1:8080).
    Serve(Box<catapult::service::ServiceConfig>),
}

pub(crate) fn read_input(path: &PathBuf) -> anyhow::Result<String> {
    if path.as_os_str() == "-" {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s)?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
    }
}

pub(crate) fn load_case(
    path: &PathBuf,
    fidelity: Option<Fidelity>,
) -> anyhow::Result<Result<Case, CaseError>> {
    let text = read_input(path)?;
    let mut value: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return Ok(Err(CaseError::Syntax(e.to_string()))),
    };
    if let Some(f) = fidelity {
        if let Some(obj) = value.as_object_mut() {
            let solver = obj.entry("solver").or_insert_with(|| serde_json::json!({}));
            if let Some(s) = solver.as_object_mut() {
                s.insert("fidelity".into(), serde_json::json!(f.as_str()));
            }
        }
    }
    Ok(Case::from_value(value, &Default::default()))
}

/// The case at `path`, or exit status 2 once its field errors are on stderr.
pub(crate) fn valid_case(
    path: &PathBuf,
    fidelity: Option<Fidelity>,
) -> anyhow::Result<Result<Case, ExitCode>> {
    Ok(load_case(path, fidelity)?.map_err(|e| {
        eprintln!("invalid case {}:\n{e}", path.display());
        ExitCode::from(2)
    }))
}

fn run_case(
    case_path: &PathBuf,
    fidelity: Option<Fidelity>,
    series: Option<PathBuf>,
    frames: Option<PathBuf>,
) -> anyhow::Result<ExitCode> {
    let case = match valid_case(case_path, fidelity)? {
        Ok(c) => c,
        Err(code) => return Ok(code),
    };
    // A single run: the field model may split its sweeps across two threads.
    let hooks = catapult::solver::RunHooks {
        parallel: true,
        ..Default::default()
    };
    // Without --series or --frames only the result is printed: a metrics-only run (the
    // same result, without the series' snapshots), so a shell loop over cases is fast.
    let run = if series.is_none() && frames.is_none() {
        let mut workspace = catapult::solver::batch::Workspace::default();
        catapult::solver::batch::run_with(&case, None, &hooks, &mut workspace).map(|result| {
            catapult::solver::RunOutput {
                result,
                series: Default::default(),
                frames: None,
            }
        })
    } else {
        catapult::solver::run(&case, &hooks)
    };
    let output = match run {
        Ok(o) => o,
        Err(e) => {
            eprintln!("run failed: {e}");
            return Ok(ExitCode::from(1));
        }
    };
    if let Some(path) = series {
        std::fs::write(&path, output.series.to_csv())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = frames {
        let frames = output.frames.as_ref().context(
            "--frames needs an axisymmetric run (solver.fidelity = \"axisymmetric\" or --fidelity axisymmetric)",
        )?;
        std::fs::write(&path, serde_json::to_vec(frames)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!("{}", serde_json::to_string_pretty(&output.result)?);
    Ok(ExitCode::SUCCESS)
}

/// `catapult converge`: the grids one after another (each on 2 threads), a line per
/// finished run on stderr, the table on stdout, the JSON to `json`.
fn converge(
    case_path: &PathBuf,
    count: usize,
    finest: i32,
    metrics: &[String],
    json: &PathBuf,
) -> anyhow::Result<ExitCode> {
    use catapult::converge;
    let case = match valid_case(case_path, Some(Fidelity::Axisymmetric))? {
        Ok(c) => c,
        Err(code) => return Ok(code),
    };
    if let Some(bad) = metrics
        .iter()
        .find(|m| !catapult::solver::Metrics::NAMES.contains(&m.as_str()))
    {
        eprintln!(
            "--metrics: unknown metric `{bad}`; known: {}",
            catapult::solver::Metrics::NAMES.join(", ")
        );
        return Ok(ExitCode::from(2));
    }
    let grids = match converge::grids(&case, count, finest) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("{e}");
            return Ok(ExitCode::from(2));
        }
    };
    let hooks = catapult::solver::RunHooks {
        parallel: true,
        ..Default::default()
    };
    let names: Vec<&str> = metrics.iter().map(String::as_str).collect();
    let mut on_run = |r: &converge::GridRun| {
        eprintln!(
            "grid {} × {:.3} mm: {} steps, {:.3e} cell updates, {:.1} s",
            r.grid.cells_radial,
            r.grid.cell_size * 1e3,
            r.steps,
            r.cell_updates as f64,
            r.wall_time_s
        );
    };
    let study = match converge::run_study(&case, &grids, &names, &hooks, &mut on_run) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("convergence study failed: {e}");
            return Ok(ExitCode::from(1));
        }
    };
    print!("{}", study.table());
    std::fs::write(json, serde_json::to_vec_pretty(&study)?)
        .with_context(|| format!("writing {}", json.display()))?;
    Ok(ExitCode::SUCCESS)
}

/// `catapult serve`: log with `tracing` (`RUST_LOG`), print the address, run until
/// SIGTERM or Ctrl-C.
fn serve(config: catapult::service::ServiceConfig) -> anyhow::Result<ExitCode> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "catapult=info,tower_http=info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.bind)
            .await
            .with_context(|| format!("binding {}", config.bind))?;
        let url = format!("http://{}", listener.local_addr()?);
        println!("catapult listening on {url}");
        tracing::info!(%url, database = %config.database, workers = config.worker_count(), "serving");
        if config.open {
            // Best effort: no browser is not an error.
            let _ = std::process::Command::new("xdg-open").arg(&url).spawn();
        }
        catapult::http::serve(config, listener, shutdown_signal()).await?;
        Ok(ExitCode::SUCCESS)
    })
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = terminate => {}
    }
}

pub(crate) fn load_study(
    path: &PathBuf,
    max_evaluations: Option<usize>,
) -> anyhow::Result<Result<Study, CaseError>> {
    let text = read_input(path)?;
    let mut value: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return Ok(Err(CaseError::Syntax(e.to_string()))),
    };
    if let (Some(n), Some(obj)) = (max_evaluations, value.as_object_mut()) {
        obj.insert("max_evaluations".into(), serde_json::json!(n));
    }
    Ok(Study::from_value(value, &Default::default()))
}

/// The study's progress bar on stderr (hidden when stderr is not a terminal).
fn progress_bar(max_evaluations: usize) -> anyhow::Result<indicatif::ProgressBar> {
    let bar = indicatif::ProgressBar::new(max_evaluations as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} evaluations [{elapsed_precise}] {msg}",
        )
        .context("progress bar template")?,
    );
    Ok(bar)
}

fn optimise_study(
    study_path: &PathBuf,
    max_evaluations: Option<usize>,
    threads: usize,
) -> anyhow::Result<ExitCode> {
    let study = match load_study(study_path, max_evaluations)? {
        Ok(s) => s,
        Err(e) => {
            eprintln!("invalid study {}:\n{e}", study_path.display());
            return Ok(ExitCode::from(2));
        }
    };
    let evaluator = LocalEvaluator::new(threads).context("starting the solver threads")?;
    let bar = progress_bar(study.max_evaluations)?;
    let best = std::sync::Mutex::new(None::<f64>);
    let sense = study.objective.sense;
    let on_evaluation = |e: &Evaluation| {
        bar.inc(1);
        if let (true, Some(v)) = (e.feasible, e.objective) {
            let mut best = best.lock().unwrap_or_else(|p| p.into_inner());
            let better = best.is_none_or(|b| match sense {
                Sense::Maximize => v > b,
                Sense::Minimize => v < b,
            });
            if better {
                *best = Some(v);
                bar.set_message(format!("best feasible {} = {v:.4}", study.objective.metric));
            }
        }
        // Not a terminal (a batch job's log): a plain line every tenth of the cap.
        let done = e.index + 1;
        if bar.is_hidden() && (done % (study.max_evaluations / 10).max(1) == 0) {
            eprintln!(
                "{done}/{} evaluations {}",
                study.max_evaluations,
                bar.message()
            );
        }
    };
    let hooks = StudyHooks {
        on_evaluation: Some(&on_evaluation),
        cancel: None,
    };
    let result = run_study(&study, &evaluator, &hooks);
    bar.finish();
    match result {
        Ok(result) => {
            eprintln!("{}", result.message);
            println!("{}", serde_json::to_string_pretty(&result)?);
            Ok(ExitCode::SUCCESS)
        }
        Err(StudyError::Invalid(errors)) => {
            eprintln!("invalid study {}:\n{errors}", study_path.display());
            Ok(ExitCode::from(2))
        }
        Err(e) => {
            eprintln!("study failed: {e}");
            Ok(ExitCode::from(1))
        }
    }
}

fn main() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    if !matches!(cli.command, Command::Serve(_)) {
        // A batch command piped into `head` ends quietly, as Unix tools do, instead of
        // panicking on a broken pipe. (The server keeps Rust's default: sockets report
        // EPIPE as an error.)
        // SAFETY: restoring the default disposition of one signal before any thread exists.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    match cli.command {
        Command::Run {
            case,
            fidelity,
            robustness: Some(robustness),
            ..
        } => commands::check_robustness(&case, fidelity, &robustness),
        Command::Run {
            case,
            fidelity,
            series,
            frames,
            robustness: None,
        } => run_case(&case, fidelity, series, frames),
        Command::RobustnessPrice {
            study,
            widths,
            svg,
            json,
            max_evaluations,
            threads,
        } => commands::robustness_price(&study, &widths, svg, json, max_evaluations, threads),
        Command::BenchProblems {
            dir,
            reference,
            samples,
            refine,
            seeds,
            no_trials,
            methods,
            local_only,
            max_evaluations,
            only,
            threads,
        } => commands::bench_problems(commands::BenchArgs {
            local_only,
            dir,
            reference,
            samples,
            refine,
            seeds: if no_trials { Vec::new() } else { seeds },
            methods,
            max_evaluations,
            only,
            threads,
        }),
        Command::Serve(config) => serve(*config),
        Command::Optimise {
            study,
            max_evaluations,
            threads,
        } => optimise_study(&study, max_evaluations, threads),
        Command::Converge {
            case,
            grids,
            finest,
            metrics,
            json,
        } => converge(&case, grids, finest, &metrics, &json),
        Command::Example => {
            print!("{REFERENCE_CASE_JSON}");
            Ok(ExitCode::SUCCESS)
        }
    }
}
