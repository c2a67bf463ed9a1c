//! The CLI's robustness and benchmark commands: `run --robustness`, `robustness-price`,
//! `bench-problems`.

use crate::{load_study, read_input, valid_case};
use anyhow::Context;
use catapult::case::{Budget, Fidelity};
use catapult::optimise::benchmark::{self, Reference};
use catapult::optimise::{price, robust, LocalEvaluator, Method, Robustness, Study, StudyError};
use std::path::PathBuf;
use std::process::ExitCode;

/// `catapult run CASE --robustness ROB.json`.
pub fn check_robustness(
    case_path: &PathBuf,
    fidelity: Option<Fidelity>,
    robustness_path: &PathBuf,
) -> anyhow::Result<ExitCode> {
    let case = match valid_case(case_path, fidelity)? {
        Ok(c) => c,
        Err(code) => return Ok(code),
    };
    let text = read_input(robustness_path)?;
    let parsed = serde_json::from_str::<serde_json::Value>(&text)
        .map_err(|e| catapult::case::CaseError::Syntax(e.to_string()))
        .and_then(catapult::case::deserialize_document::<Robustness>);
    let block = match parsed {
        Ok(b) => b,
        Err(e) => {
            eprintln!(
                "invalid robustness block {}:\n{e}",
                robustness_path.display()
            );
            return Ok(ExitCode::from(2));
        }
    };
    let budget = Budget::default();
    let errors = block.validate("robustness", &case, &[], &budget);
    if !errors.is_empty() {
        eprintln!(
            "invalid robustness block {}:\n{}",
            robustness_path.display(),
            catapult::case::ValidationErrors(errors)
        );
        return Ok(ExitCode::from(2));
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
    Ok(ExitCode::SUCCESS)
}

fn study_or_exit(path: &PathBuf, max_evaluations: Option<usize>) -> anyhow::Result<Option<Study>> {
    match load_study(path, max_evaluations)? {
        Ok(s) => Ok(Some(s)),
        Err(e) => {
            eprintln!("invalid study {}:\n{e}", path.display());
            Ok(None)
        }
    }
}

fn study_failed(e: StudyError) -> anyhow::Result<ExitCode> {
    match e {
        StudyError::Invalid(errors) => {
            eprintln!("invalid study:\n{errors}");
            Ok(ExitCode::from(2))
        }
        e => {
            eprintln!("study failed: {e}");
            Ok(ExitCode::from(1))
        }
    }
}

/// `catapult robustness-price STUDY --widths 0,0.5,1,2 [--svg PLOT.svg]`.
pub fn robustness_price(
    study_path: &PathBuf,
    widths: &[f64],
    svg: Option<PathBuf>,
    json: Option<PathBuf>,
    max_evaluations: Option<usize>,
    threads: usize,
) -> anyhow::Result<ExitCode> {
    let Some(study) = study_or_exit(study_path, max_evaluations)? else {
        return Ok(ExitCode::from(2));
    };
    if let Some(w) = widths.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        eprintln!("--widths: each width must be a finite number ≥ 0, got {w}");
        return Ok(ExitCode::from(2));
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
    let rows = match price::price(&study, widths, &evaluator, &on_row) {
        Ok(rows) => rows,
        Err(e) => return study_failed(e),
    };
    print!("{}", price::table(&study, &rows));
    if let Some(path) = svg {
        std::fs::write(&path, price::svg(&study, &rows))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = json {
        std::fs::write(&path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `catapult bench-problems`.
pub struct BenchArgs {
    pub dir: PathBuf,
    pub reference: bool,
    pub samples: usize,
    pub refine: usize,
    pub seeds: Vec<u64>,
    pub methods: Vec<String>,
    pub local_only: bool,
    pub max_evaluations: usize,
    pub only: Option<String>,
    pub threads: usize,
}

/// `catapult bench-problems [DIR] [--reference]`.
pub fn bench_problems(args: BenchArgs) -> anyhow::Result<ExitCode> {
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
    let mut trials = Vec::new();
    let mut all_pass = true;
    for name in &names {
        let path = args.dir.join(format!("{name}.json"));
        let Some(study) = study_or_exit(&path, None)? else {
            return Ok(ExitCode::from(2));
        };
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
            let r = match benchmark::reference(
                name,
                &study,
                args.samples,
                7,
                args.refine,
                &evaluator,
                &command,
            ) {
                Ok(r) => r,
                Err(e) => return study_failed(e),
            };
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
            for &seed in &args.seeds {
                // A fresh evaluator per trial: no trial profits from another's cache.
                let evaluator = LocalEvaluator::new(args.threads).context("solver threads")?;
                let t = match benchmark::trial(
                    name,
                    &study,
                    method,
                    !args.local_only,
                    seed,
                    args.max_evaluations,
                    reference.best_objective,
                    0.01,
                    &evaluator,
                ) {
                    Ok(t) => t,
                    Err(e) => return study_failed(e),
                };
                eprintln!(
                    "{name} {:?} seed {seed}: {:?} (ratio {:?}) at {:?}",
                    method, t.best, t.ratio, t.best_at
                );
                all_pass &= t.pass;
                trials.push(t);
            }
        }
    }
    if !trials.is_empty() {
        print!("{}", benchmark::table(&trials));
    }
    Ok(if all_pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
