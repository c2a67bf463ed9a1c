//! Optimisation studies over the solver: Nelder–Mead (argmin), finite-difference gradient
//! search with a line search, and sweeps (grid / Latin hypercube). Knows nothing of HTTP
//! or SQL: evaluations go through an [`Evaluator`], which the CLI backs with the solver
//! directly and the service with its result cache and worker pool.
//!
//! The types here are the contract between `optimise`, the service and the CLI. The
//! methods themselves work on a generic box-bounded [`Problem`] (scored designs in unit
//! coordinates, see [`problem`]); a case-based study is one implementation of it
//! ([`study`]), the tests use analytic ones. [`search`] is that generic core;
//! [`run_study`] wraps it for a study document.
//!
//! - Nelder–Mead: [`nelder_mead`] (argmin, bounds by a sine transform, Deb's rules).
//! - Gradient: [`gradient`] (finite differences, projected BFGS + backtracking,
//!   augmented Lagrangian).
//! - Sweeps: [`sweep`] (grid, Latin hypercube).
//! - [`LocalEvaluator`]: the CLI's evaluator (rayon pool, in-memory cache by hash).

pub mod benchmark;
pub mod global;
pub mod gradient;
pub mod local;
pub mod nelder_mead;
pub mod price;
pub mod problem;
pub mod robust;
pub mod spec;
pub mod study;
pub mod sweep;
pub mod trust_region;

pub use gradient::{Difference, GradientOptions};
pub use local::LocalEvaluator;
pub use nelder_mead::NelderMeadOptions;
pub use problem::{best_of, Bounds, Problem, Score, Scored, Session, Stop};
pub use robust::{
    Margin, RobustCheck, RobustObjective, Robustness, ScenarioRun, Scenarios, Spread,
};
pub use spec::{parse_robustness_check, parse_study, RobustnessCheck};
pub use sweep::SweepKind;

use crate::case::{Case, Fidelity};
use crate::solver::{Metrics, RunResult};
use serde::{Deserialize, Serialize};
use std::sync::atomic::AtomicBool;

/// One design variable: a numeric case field by dot path, with bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variable {
    pub path: String,
    pub lower: f64,
    pub upper: f64,
    /// Start value; defaults to the case's own value.
    #[serde(default)]
    pub initial: Option<f64>,
    /// The values a built design can take (a valve catalogue's diameters), ascending,
    /// inside `[lower, upper]`. The search runs over the whole range; the study then
    /// takes the catalogue values that bracket its best design and tunes the other
    /// variables for each combination of them (`study::catalog`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sense {
    Minimize,
    Maximize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Objective {
    /// A metric name of docs/model.md.
    pub metric: String,
    pub sense: Sense,
}

/// `metric ≤ max` and/or `metric ≥ min`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    pub metric: String,
    #[serde(default)]
    pub max: Option<f64>,
    #[serde(default)]
    pub min: Option<f64>,
}

impl ConstraintSpec {
    /// Normalised value of one constraint: `(value − max)/|max|`, `(min − value)/|min|`
    /// (the larger of both when both are set; the limit's magnitude 1 when it is 0); +∞ when
    /// the metric is missing.
    pub fn normalised_violation(&self, value: Option<f64>) -> f64 {
        let Some(v) = value.filter(|v| v.is_finite()) else {
            return f64::INFINITY;
        };
        let scale = |l: f64| if l != 0.0 { l.abs() } else { 1.0 };
        let above = self.max.map(|m| (v - m) / scale(m));
        let below = self.min.map(|m| (m - v) / scale(m));
        match (above, below) {
            (Some(a), Some(b)) => a.max(b),
            (Some(a), None) => a,
            (None, Some(b)) => b,
            (None, None) => f64::NEG_INFINITY,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    NelderMead,
    Gradient,
    Sweep,
}

/// A study document (docs/case-format.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    #[serde(default)]
    pub name: String,
    pub case: Case,
    pub variables: Vec<Variable>,
    pub objective: Objective,
    /// Defaults to the case's `limits`.
    #[serde(default)]
    pub constraints: Option<Vec<ConstraintSpec>>,
    pub method: Method,
    /// Sweep sample count (defaults to `max_evaluations`).
    #[serde(default)]
    pub samples: Option<usize>,
    /// Sweep placement: `grid` or `lhs` (Latin hypercube, the default).
    #[serde(default)]
    pub sweep: SweepKind,
    /// Seed of the Latin hypercube's random pairing.
    #[serde(default)]
    pub seed: u64,
    /// Hard cap on the designs asked for (cache hits count too).
    #[serde(default = "default_max_evaluations")]
    pub max_evaluations: usize,
    /// Re-run the best design at this fidelity and report both (multi-fidelity).
    #[serde(default)]
    pub verify_fidelity: Option<Fidelity>,
    /// Options of `method: "nelder-mead"`.
    #[serde(default)]
    pub nelder_mead: NelderMeadOptions,
    /// Options of `method: "gradient"`.
    #[serde(default)]
    pub gradient: GradientOptions,
    /// Uncertain parameters: a design is feasible only if it is in every scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robustness: Option<Robustness>,
}

fn default_max_evaluations() -> usize {
    300
}

/// One evaluated design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Order of evaluation, from 0.
    pub index: usize,
    /// Variable values, in the order of `Study::variables`.
    pub variables: Vec<f64>,
    pub case_hash: String,
    /// None when the run failed.
    pub metrics: Option<Metrics>,
    /// Objective value (in its own sense), if the run succeeded.
    pub objective: Option<f64>,
    pub feasible: bool,
    /// Σ of constraint violations (0 when feasible); +∞ for a failed run.
    pub violation: f64,
    /// Why the run failed.
    pub error: Option<String>,
    /// A robust study's scenario runs of this design, nominal first (`metrics` is the
    /// nominal one's; `objective`, `feasible` and `violation` judge all of them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenarios: Vec<ScenarioRun>,
    /// A robust study's spread of the objective and constraint metrics over the scenarios.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spread: Option<Spread>,
}

/// The best design of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestDesign {
    pub evaluation: Evaluation,
    /// The full case that reproduces it.
    pub case: Case,
    /// The re-run at `verify_fidelity`, when asked for.
    pub verification: Option<RunResult>,
    /// Why the re-run at `verify_fidelity` failed, when it did.
    #[serde(default)]
    pub verification_error: Option<String>,
    /// A robust study's worst case of each constraint: margin and binding scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_case: Option<Vec<Margin>>,
}

/// What a study ends with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyResult {
    pub evaluations: Vec<Evaluation>,
    /// Best feasible design; None when none was found.
    pub best: Option<BestDesign>,
    /// The least-violating design when none is feasible (how close the study came).
    pub closest: Option<Evaluation>,
    pub message: String,
    /// Cases the solver ran for this run of the study (result-cache misses), when the
    /// evaluator counts them: a study submitted again, or resumed after a restart,
    /// recomputes nothing it has.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_runs: Option<usize>,
    /// With catalogue variables: the search's own best design, off the catalogue (what
    /// the catalogue costs is the difference between it and `best`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub off_catalogue: Option<Evaluation>,
}

/// Runs cases for a study. Implementations may cache by canonical hash and run a batch in
/// parallel; results come back in the order of `cases`, each result's `case_hash` its
/// case's canonical hash (a study's evaluations take their hash from there).
pub trait Evaluator: Sync {
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>>;

    /// How many cases this evaluator has solved (cache misses), if it counts them.
    fn solver_runs(&self) -> Option<usize> {
        None
    }
}

/// The canonical hash of `case`, whose run is `run`: the result's own (the evaluator
/// computed it, in parallel), or computed here for a failed run.
pub(crate) fn case_hash_of(case: &Case, run: &Result<RunResult, String>) -> String {
    match run {
        Ok(result) => {
            debug_assert_eq!(result.case_hash, case.canonical_hash(), "{}", case.name);
            result.case_hash.clone()
        }
        Err(_) => case.canonical_hash(),
    }
}

/// Callbacks into a running study.
#[derive(Default, Clone, Copy)]
pub struct StudyHooks<'a> {
    /// Called as each evaluation finishes.
    pub on_evaluation: Option<&'a (dyn Fn(&Evaluation) + Sync)>,
    pub cancel: Option<&'a AtomicBool>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StudyError {
    #[error("invalid study: {0}")]
    Invalid(crate::case::ValidationErrors),
    #[error("cancelled after {evaluations} evaluations")]
    Cancelled { evaluations: usize },
    #[error("optimiser failed: {0}")]
    Optimiser(String),
}

/// How a search proceeds: the method and its options.
#[derive(Debug, Clone, PartialEq)]
pub enum Strategy {
    NelderMead(NelderMeadOptions),
    Gradient(GradientOptions),
    Sweep {
        kind: SweepKind,
        samples: usize,
        seed: u64,
    },
}

/// What a search scored, in order, and why it stopped early (if it did).
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOutcome {
    pub scored: Vec<Scored>,
    pub stopped: Option<Stop>,
}

impl SearchOutcome {
    /// The best design by Deb's rules (the earliest of equals).
    pub fn best(&self) -> Option<&Scored> {
        best_of(&self.scored)
    }

    /// Index of [`SearchOutcome::best`] in `scored`.
    pub fn best_index(&self) -> Option<usize> {
        let best = self.best()?;
        self.scored.iter().position(|s| std::ptr::eq(s, best))
    }
}

/// The generic core: search `problem` with `strategy`, asking for at most
/// `max_evaluations` distinct designs. A cancel ends the search early with
/// `stopped = Some(Stop::Cancelled)`; only a fault of the optimiser itself is an error.
pub fn search(
    problem: &dyn Problem,
    strategy: &Strategy,
    max_evaluations: usize,
    cancel: Option<&AtomicBool>,
) -> Result<SearchOutcome, String> {
    let session = Session::new(problem, max_evaluations, cancel);
    match strategy {
        Strategy::NelderMead(options) => nelder_mead::minimise(&session, options)?,
        Strategy::Gradient(options) => gradient::minimise(&session, options)?,
        Strategy::Sweep {
            kind,
            samples,
            seed,
        } => sweep::run(&session, *kind, *samples, *seed),
    }
    let stopped = session.stopped();
    Ok(SearchOutcome {
        scored: session.into_scored(),
        stopped,
    })
}

/// Run a study to completion: validate it, search, and report the best feasible design
/// (re-run at `verify_fidelity` when asked) or the least-violating one.
pub fn run_study(
    study: &Study,
    evaluator: &dyn Evaluator,
    hooks: &StudyHooks,
) -> Result<StudyResult, StudyError> {
    study::run(study, evaluator, hooks)
}
