//! The study commands beside `optimise`: `run --robustness`, `robustness-price`,
//! `bench-problems`.

use super::error::{CliError, CliResult};
use super::input::{read_input, valid_case, valid_study};
use anyhow::Context;
use catapult::case::{Budget, Fidelity};
use catapult::optimise::benchmark::{self, Reference};
use catapult::optimise::{price, robust, LocalEvaluator, Method, Robustness, StudyError};
use clap::Args;
use std::path::{Path, PathBuf};

/// `catapult run CASE --robustness ROB.json`.
pub fn check_robustness(
    case_path: &Path,
    fidelity: Option<Fidelity>,
    robustness_path: &Path,
) -> CliResult {
    let case = valid_case(case_path, fidelity)?;
    let text = read_input(robustness_path)?;
    let parsed = serde_json::from_str::<serde_json::Value>(&text)
        .map_err(|e| catapult::case::CaseError::Syntax(e.to_string()))
        .and_then(catapult::case::deserialize_document::<Robustness>);
    let block = parsed.map_err(|e| {
        CliError::Invalid(format!(
            "invalid robustness block {}:\n{e}",
            robustness_path.display()
        ))
    })?;
    let budget = Budget::default();
    let errors = block.validate("robustness", &case, &[], &budget);
    if !errors.is_empty() {
        return Err(CliError::Invalid(format!(
            "invalid robustness block {}:\n{}",
            robustness_path.display(),
            catapult::case::ValidationErrors(errors)
        )));
    }
    let evaluator = LocalEvaluator::new(0).context("starting the solver threads")?;
    let constraints = robust::limit_constraints(&case.limits);
    let check = robust::check(&case, &block, &constraints, &evaluator, &budget)
        .map_err(anyhow::Error::msg)?;
    eprintln!(
        "{} scenarios: {}",
        check.scenarios.len(),
        if check.feasible {
            "feasible in every scenario".to_string()
        } else {
            format!("infeasible (worst-case violation {:.4})", check.violation)
        }
    );
    for m in &check.margins {
        eprintln!(
            "  {}: worst {} in scenario {} {:?}, margin {:+.4}",
            m.metric,
            m.worst.map_or("–".into(), |w| format!("{w:.5}")),
            m.scenario,
            m.values,
            m.margin
        );
    }
    println!("{}", serde_json::to_string_pretty(&check)?);
    Ok(())
}

// The arguments of `catapult robustness-price` (documented on `Command::RobustnessPrice`).
#[derive(Debug, Args)]
pub struct PriceArgs {
    /// Study document with a `robustness` block.
    pub study: PathBuf,
    /// Width factors (1 = the block's own ranges, 0 = no uncertainty).
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,1,2")]
    pub widths: Vec<f64>,
    /// Write the plot (SVG) here.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Write the rows as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Override the study's `max_evaluations`.
    #[arg(long)]
    pub max_evaluations: Option<usize>,
    /// Solver threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

// The arguments of `catapult bench-problems` (documented on `Command::BenchProblems`).
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Directory of the problems.
    #[arg(default_value = "benches/problems")]
    pub dir: PathBuf,
    /// Recompute the references (Latin hypercube + refinement) and write them.
    #[arg(long)]
    pub reference: bool,
    /// Reference samples.
    #[arg(long, default_value_t = 20_000)]
    pub samples: usize,
    /// Reference refinements (local runs from the best distinct samples).
    #[arg(long, default_value_t = 8)]
    pub refine: usize,
    /// Seeds of the method trials.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    pub seeds: Vec<u64>,
    /// Only the references: no method trials.
    #[arg(long, requires = "reference")]
    pub no_trials: bool,
    /// Methods tried.
    #[arg(long, value_delimiter = ',', default_value = "nelder-mead,gradient")]
    pub methods: Vec<String>,
    /// Trials without the global search (`"global": false`, the local method alone).
    #[arg(long)]
    pub local_only: bool,
    /// Designs per trial (at most: a problem whose study asks for fewer keeps its own).
    #[arg(long, default_value_t = 600)]
    pub max_evaluations: usize,
    /// Only the problems whose name contains this.
    #[arg(long)]
    pub only: Option<String>,
    /// Solver threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// The digit-perturbation gate: run every trial at each of these multipliers of each
    /// case's `solver.rtol` (the references unchanged) and print the success counts per
    /// problem and multiplier, e.g. `--rtol-scale 0.8,0.9,1,1.1,1.25`.
    #[arg(long, value_delimiter = ',')]
    pub rtol_scale: Vec<f64>,
}

/// A study that could not run: invalid (status 2) or failed (1).
fn study_failed(e: StudyError) -> CliError {
    match e {
        StudyError::Invalid(errors) => CliError::Invalid(format!("invalid study:\n{errors}")),
        e => CliError::Failed(format!("study failed: {e}")),
    }
}

/// `catapult robustness-price STUDY --widths 0,0.5,1,2 [--svg PLOT.svg]`.
pub fn robustness_price(args: PriceArgs) -> CliResult {
    let PriceArgs {
        study,
        widths,
        svg,
        json,
        max_evaluations,
        threads,
    } = args;
    let study = valid_study(&study, max_evaluations)?;
    if let Some(w) = widths.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        return Err(CliError::Invalid(format!(
            "--widths: each width must be a finite number ≥ 0, got {w}"
        )));
    }
    let evaluator = LocalEvaluator::new(threads).context("starting the solver threads")?;
    let on_row = |r: &price::PriceRow| {
        eprintln!(
            "width ×{}: best {} after {} designs",
            r.width,
            r.best.map_or("none feasible".into(), |b| format!("{b:.4}")),
            r.evaluations
        )
    };
    let rows = price::price(&study, &widths, &evaluator, &on_row).map_err(study_failed)?;
    print!("{}", price::table(&study, &rows));
    if let Some(path) = svg {
        std::fs::write(&path, price::svg(&study, &rows))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = json {
        std::fs::write(&path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// `catapult bench-problems [DIR] [--reference]`.
pub fn bench_problems(args: BenchArgs) -> CliResult {
    // Only the references: no seeds to try.
    let seeds = if args.no_trials { &[][..] } else { &args.seeds };
    let mut names: Vec<String> = std::fs::read_dir(&args.dir)
        .with_context(|| format!("reading {}", args.dir.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let stem = name.strip_suffix(".json")?;
            (!stem.ends_with(".reference")).then(|| stem.to_string())
        })
        .filter(|n| args.only.as_ref().is_none_or(|o| n.contains(o.as_str())))
        .collect();
    names.sort();
    let methods = args
        .methods
        .iter()
        .map(|m| match m.as_str() {
            "nelder-mead" => Ok(Method::NelderMead),
            "gradient" => Ok(Method::Gradient),
            other => Err(anyhow::anyhow!(
                "--methods: unknown method `{other}` (nelder-mead, gradient)"
            )),
        })
        .collect::<anyhow::Result<Vec<Method>>>()?;
    if let Some(s) = args
        .rtol_scale
        .iter()
        .find(|s| !(s.is_finite() && **s > 0.0))
    {
        return Err(CliError::Invalid(format!(
            "--rtol-scale: each multiplier must be a finite number > 0, got {s}"
        )));
    }
    let gate = !args.rtol_scale.is_empty();
    let scales = if gate { &args.rtol_scale[..] } else { &[1.0] };
    let mut trials = Vec::new();
    let mut missed = 0;
    for name in &names {
        let path = args.dir.join(format!("{name}.json"));
        let study = valid_study(&path, None)?;
        let reference_path = args.dir.join(format!("{name}.reference.json"));
        let reference: Reference = if args.reference {
            let evaluator = LocalEvaluator::new(args.threads).context("solver threads")?;
            let started = std::time::Instant::now();
            let command = format!(
                "catapult bench-problems {} --reference --samples {} --refine {} --only {name} --no-trials",
                args.dir.display(),
                args.samples,
                args.refine
            );
            let r = benchmark::reference(
                name,
                &study,
                args.samples,
                7,
                args.refine,
                &evaluator,
                &command,
            )
            .map_err(study_failed)?;
            eprintln!(
                "{name}: reference {:.4} ({} of {} samples feasible, best sample {:?}; {} refinements, {} evaluations; {:.0} s)",
                r.best_objective,
                r.feasible_samples,
                r.samples,
                r.best_sample,
                r.refinements,
                r.refinement_evaluations,
                started.elapsed().as_secs_f64()
            );
            std::fs::write(&reference_path, serde_json::to_string_pretty(&r)? + "\n")
                .with_context(|| format!("writing {}", reference_path.display()))?;
            r
        } else {
            let text = std::fs::read_to_string(&reference_path).with_context(|| {
                format!(
                    "reading {} (compute it with --reference)",
                    reference_path.display()
                )
            })?;
            serde_json::from_str(&text)
                .with_context(|| format!("parsing {}", reference_path.display()))?
        };
        for &method in &methods {
            for &scale in scales {
                for &seed in seeds {
                    // A fresh evaluator per trial: no trial profits from another's cache.
                    let evaluator = LocalEvaluator::new(args.threads).context("solver threads")?;
                    let t = benchmark::trial(
                        name,
                        &study,
                        method,
                        !args.local_only,
                        seed,
                        scale,
                        args.max_evaluations,
                        reference.best_objective,
                        0.01,
                        &evaluator,
                    )
                    .map_err(study_failed)?;
                    let at = if gate {
                        format!(" rtol ×{scale}")
                    } else {
                        String::new()
                    };
                    eprintln!(
                        "{name} {:?} seed {seed}{at}: {:?} (ratio {:?}) at {:?}",
                        method, t.best, t.ratio, t.best_at
                    );
                    missed += usize::from(!t.pass);
                    trials.push(t);
                }
            }
        }
    }
    if !trials.is_empty() {
        print!("{}", benchmark::table(&trials, gate));
        if gate {
            print!("\n{}", benchmark::summary(&trials));
        }
    }
    match missed {
        0 => Ok(()),
        _ => Err(CliError::Failed(format!(
            "{missed} of {} trials missed the reference",
            trials.len()
        ))),
    }
}
