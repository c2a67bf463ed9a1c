//! `POST /api/v1/preview`: one lumped case run at once, for the dashboard's live bench.
//! No queue and nothing stored: the case is validated as a submitted one is, run on a
//! blocking thread (never an async worker), and answered with its metrics, verdicts,
//! events and a series thinned to at most [`MAX_ROWS`] rows.
//!
//! With a robustness block (the studies' format: uncertain parameters and how scenarios
//! are drawn from their box) every scenario is run and answered the same way, and the
//! robust verdict is the worst scenario's: feasible only if every scenario is, each
//! constraint at its largest value over the scenarios.
//!
//! Limits: lumped fidelity only, `solver.t_end` at most [`MAX_T_END`] (or the service's
//! budget, if lower), at most [`MAX_SCENARIOS`] scenarios, at most `--max-previews`
//! previews at once (429 beyond it, without waiting), and a wall-clock limit of
//! [`WALL_LIMIT`] per preview.

use super::{json_body, ApiError, AppState};
use crate::case::{deserialize_document, Budget, Case, CaseError, FieldError, ValidationErrors};
use crate::optimise::robust::{Robustness, ScenarioKind};
use crate::solver::batch::{self, LaunchCache, SharedRun};
use crate::solver::{
    self, Constraints, Event, Metrics, RunHooks, RunOutput, Series, SolverError, Verdict,
};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::State;
use axum::Json;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Most rows of a preview's series (and the default).
pub const MAX_ROWS: usize = 1000;
/// Longest simulated time of a preview (s): the reference launch takes 0.8 s.
pub const MAX_T_END: f64 = 2.0;
/// Wall-clock limit of one preview; past it the run is stopped and answered 422.
pub const WALL_LIMIT: Duration = Duration::from_secs(10);
/// Most scenarios of a preview's robustness block (the nominal point and the corners of
/// five parameters).
pub const MAX_SCENARIOS: usize = 33;

/// The request: a case (and the rows wanted).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreviewRequest {
    pub case: Case,
    /// Most rows of the series, 2..=1000 (default 1000).
    #[serde(default)]
    pub rows: Option<usize>,
    /// Tolerances: run every scenario of this block too.
    #[serde(default)]
    pub robustness: Option<Robustness>,
    /// Most rows of each scenario's series, 2..=1000 (default `rows`).
    #[serde(default)]
    pub scenario_rows: Option<usize>,
}

/// A series thinned for drawing: the contract's columns, single precision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[allow(non_snake_case)]
pub struct PreviewSeries {
    pub t: Vec<f32>,
    pub x: Vec<f32>,
    pub v: Vec<f32>,
    pub a_cart_g: Vec<f32>,
    pub p_drive: Vec<f32>,
    pub p_cushion: Vec<f32>,
    pub p_receiver: Vec<f32>,
    pub f_supply: Vec<f32>,
    pub f_rv1: Vec<f32>,
    pub f_rv2: Vec<f32>,
    pub T_drive: Vec<f32>,
    pub T_cushion: Vec<f32>,
}

/// What one run of a preview gives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreviewRun {
    pub metrics: Metrics,
    pub constraints: Constraints,
    pub feasible: bool,
    pub events: Vec<Event>,
    pub series: PreviewSeries,
    /// Accepted time steps and the solve's wall time (s).
    pub steps: u64,
    pub wall_time_s: f64,
    /// Sampling interval of the series (s): the case's, or coarser so that about `rows`
    /// samples cover `t_end` (the samples come from the integrator's dense output, so
    /// the interval changes no step and no metric).
    pub series_interval: f64,
}

/// One scenario of a robustness block and its run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioPreview {
    pub kind: ScenarioKind,
    /// The uncertain parameters' values, in the block's order.
    pub values: Vec<f64>,
    #[serde(flatten)]
    pub run: PreviewRun,
}

/// The runs of every scenario, and the worst case over them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustPreview {
    /// Every scenario is feasible.
    pub feasible: bool,
    /// Each constraint at its largest value over the scenarios; ok when it holds in all.
    pub constraints: Constraints,
    /// Index of the worst scenario: the one furthest past (or nearest to) a limit.
    pub worst_scenario: usize,
    /// Nominal first.
    pub scenarios: Vec<ScenarioPreview>,
}

/// The answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preview {
    pub case_hash: String,
    #[serde(flatten)]
    pub nominal: PreviewRun,
    /// Present with a robustness block.
    pub robust: Option<RobustPreview>,
}

/// The worst of each verdict over the scenarios' constraints.
fn worst_verdict<'a>(verdicts: impl Iterator<Item = &'a Verdict>) -> Option<Verdict> {
    verdicts.fold(None, |worst: Option<Verdict>, v| {
        Some(match worst {
            None => v.clone(),
            Some(w) => Verdict {
                value: w.value.max(v.value),
                limit: w.limit,
                ok: w.ok && v.ok,
            },
        })
    })
}

/// How far a run is past its tightest limit (normalised, < 0 when within all).
fn excess(c: &Constraints) -> f64 {
    let over = |v: &Verdict| (v.value - v.limit) / v.limit.abs().max(f64::MIN_POSITIVE);
    [
        Some(&c.impact_speed),
        Some(&c.bounce_back),
        c.max_pressure.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(over)
    .fold(f64::NEG_INFINITY, f64::max)
}

impl RobustPreview {
    fn of(scenarios: Vec<ScenarioPreview>) -> Option<RobustPreview> {
        let runs = || scenarios.iter().map(|s| &s.run.constraints);
        let constraints = Constraints {
            impact_speed: worst_verdict(runs().map(|c| &c.impact_speed))?,
            bounce_back: worst_verdict(runs().map(|c| &c.bounce_back))?,
            max_pressure: worst_verdict(runs().filter_map(|c| c.max_pressure.as_ref())),
        };
        let worst_scenario = (0..scenarios.len())
            .max_by(|&a, &b| {
                excess(&scenarios[a].run.constraints)
                    .total_cmp(&excess(&scenarios[b].run.constraints))
            })
            .unwrap_or(0);
        Some(RobustPreview {
            feasible: scenarios.iter().all(|s| s.run.feasible),
            constraints,
            worst_scenario,
            scenarios,
        })
    }
}

/// Indices of the rows of `series` to keep: at most `max_rows`, evenly strided, always
/// the first and the last, and the rows at events (where the curves have their corners)
/// while they fit.
pub fn thin_rows(series: &Series, events: &[Event], max_rows: usize) -> Vec<usize> {
    let n = series.len();
    let max_rows = max_rows.max(2);
    if n <= max_rows {
        return (0..n).collect();
    }
    let event_times: std::collections::HashSet<u64> =
        events.iter().map(|e| e.t.to_bits()).collect();
    let event_rows: Vec<usize> = (0..n)
        .filter(|&i| event_times.contains(&series.t[i].to_bits()))
        .collect();
    // Keep the event rows only when they leave room for the strided ones.
    let event_rows = if event_rows.len() * 2 <= max_rows {
        event_rows
    } else {
        Vec::new()
    };
    let room = max_rows - event_rows.len() - 1; // the last row is added below
    let stride = n.div_ceil(room);
    let mut keep: Vec<usize> = (0..n).step_by(stride).collect();
    keep.extend(event_rows);
    keep.push(n - 1);
    keep.sort_unstable();
    keep.dedup();
    keep
}

fn thin(series: &Series, rows: &[usize]) -> PreviewSeries {
    let pick = |col: &[f64]| rows.iter().map(|&i| col[i] as f32).collect();
    PreviewSeries {
        t: pick(&series.t),
        x: pick(&series.x),
        v: pick(&series.v),
        a_cart_g: pick(&series.a_cart_g),
        p_drive: pick(&series.p_drive),
        p_cushion: pick(&series.p_cushion),
        p_receiver: pick(&series.p_receiver),
        f_supply: pick(&series.f_supply),
        f_rv1: pick(&series.f_rv1),
        f_rv2: pick(&series.f_rv2),
        T_drive: pick(&series.T_drive),
        T_cushion: pick(&series.T_cushion),
    }
}

/// Why a preview gave no answer.
#[derive(Debug, thiserror::Error)]
pub enum PreviewError {
    /// The run failed, or was stopped past the wall-clock limit.
    #[error("{0}")]
    Failed(String),
}

fn field(path: &str, message: impl Into<String>) -> ValidationErrors {
    ValidationErrors(vec![FieldError {
        path: path.to_string(),
        message: message.into(),
    }])
}

fn prefixed(errors: ValidationErrors, prefix: &str) -> ValidationErrors {
    ValidationErrors(
        errors
            .0
            .into_iter()
            .map(|e| FieldError {
                path: if e.path.is_empty() {
                    prefix.to_string()
                } else {
                    format!("{prefix}.{}", e.path)
                },
                message: e.message,
            })
            .collect(),
    )
}

/// A checked preview request: the case (defaults filled), the rows wanted and the
/// scenario cases of the robustness block, if any.
#[derive(Debug, Clone)]
pub struct PreviewPlan {
    pub case: Case,
    pub rows: usize,
    pub scenario_rows: usize,
    /// (kind, values, case) of each scenario, nominal first.
    pub scenarios: Vec<(ScenarioKind, Vec<f64>, Case)>,
}

impl PreviewPlan {
    /// Read and check a request document against the service's budget: every offending
    /// field named by its path (`case.valves.rv1.diameter`, `rows`).
    pub fn from_value(
        value: serde_json::Value,
        budget: &Budget,
    ) -> Result<PreviewPlan, ValidationErrors> {
        let request: PreviewRequest = deserialize_document(value).map_err(|e| match e {
            CaseError::Invalid(errors) => errors,
            CaseError::Syntax(message) => field("", message),
        })?;
        let mut case = request.case;
        case.fill_defaults();
        let budget = Budget {
            max_t_end: budget.max_t_end.min(MAX_T_END),
            ..budget.clone()
        };
        let mut errors = match case.validate(&budget) {
            Ok(()) => Vec::new(),
            Err(errors) => prefixed(errors, "case").0,
        };
        if case.solver.fidelity != crate::case::Fidelity::Lumped {
            errors.push(FieldError {
                path: "case.solver.fidelity".into(),
                message: format!(
                    "the preview runs the lumped model only, got `{}`: submit the case to \
                     /api/v1/cases for an axisymmetric run",
                    case.solver.fidelity.as_str()
                ),
            });
        }
        let rows = request.rows.unwrap_or(MAX_ROWS);
        let scenario_rows = request.scenario_rows.unwrap_or(rows);
        for (path, n) in [("rows", rows), ("scenario_rows", scenario_rows)] {
            if !(2..=MAX_ROWS).contains(&n) {
                errors.push(FieldError {
                    path: path.into(),
                    message: format!("must be in 2..={MAX_ROWS}, got {n}"),
                });
            }
        }
        let mut scenarios = Vec::new();
        if let (Some(robustness), true) = (&request.robustness, errors.is_empty()) {
            let found = robustness.validate("robustness", &case, &[], &budget);
            if !found.is_empty() {
                return Err(ValidationErrors(found));
            }
            let count = robustness.scenario_count();
            if count > MAX_SCENARIOS {
                return Err(field(
                    "robustness.scenarios",
                    format!(
                        "a preview runs at most {MAX_SCENARIOS} scenarios, this block asks \
                         for {count}: submit a study for more"
                    ),
                ));
            }
            let nominal = robustness
                .nominal(&case)
                .map_err(|e| field("robustness.parameters", e))?;
            for scenario in robustness.scenarios(&nominal) {
                let scenario_case = robustness
                    .apply(&case, &scenario, &budget)
                    .map_err(|e| field("robustness.parameters", e))?;
                scenarios.push((scenario.kind, scenario.values, scenario_case));
            }
        }
        if errors.is_empty() {
            Ok(PreviewPlan {
                case,
                rows,
                scenario_rows,
                scenarios,
            })
        } else {
            Err(ValidationErrors(errors))
        }
    }
}

/// Rows left for the event rows (switch, release, valve commands, contacts, …) when the
/// sampling interval is chosen for a series of `rows` rows.
const EVENT_ROOM: usize = 100;

/// The sampling interval of a preview's series: the case's, or coarser so that about
/// `rows` samples cover `t_end` (fewer rows recorded than thinned away).
pub fn sampling_interval(case: &Case, rows: usize) -> f64 {
    let samples = rows.saturating_sub(EVENT_ROOM).max(rows / 2).max(1);
    case.solver
        .series_interval
        .max(case.solver.t_end / samples as f64)
}

/// `case` sampled for a series of `rows` rows (see [`sampling_interval`]).
fn sampled(case: &Case, rows: usize) -> Case {
    let mut sampled = case.clone();
    sampled.solver.series_interval = sampling_interval(case, rows);
    sampled
}

/// Run one case (on the calling thread), sampled for `rows` rows.
fn run_case(case: &Case, rows: usize, cancel: &AtomicBool) -> Result<RunOutput, SolverError> {
    let hooks = RunHooks {
        cancel: Some(cancel),
        ..Default::default()
    };
    if sampling_interval(case, rows) == case.solver.series_interval {
        return solver::run(case, &hooks);
    }
    solver::run(&sampled(case, rows), &hooks)
}

impl PreviewRun {
    /// A run's answer with its series (sampled every `series_interval`) thinned to `rows`.
    fn of(output: &RunOutput, rows: usize, series_interval: f64) -> PreviewRun {
        let keep = thin_rows(&output.series, &output.result.events, rows);
        let result = &output.result;
        PreviewRun {
            series: thin(&output.series, &keep),
            series_interval,
            metrics: result.metrics.clone(),
            constraints: result.constraints.clone(),
            feasible: result.feasible,
            events: result.events.clone(),
            steps: result.stats.steps,
            wall_time_s: result.stats.wall_time_s,
        }
    }
}

/// Compute a checked preview (on the calling thread; the scenarios on rayon's pool).
pub fn compute(plan: &PreviewPlan, cancel: &AtomicBool) -> Result<Preview, PreviewError> {
    let started = Instant::now();
    let failed = |e: SolverError| match e {
        SolverError::Cancelled { .. } => PreviewError::Failed(format!(
            "the preview was stopped after {:.1} s (its limit is {} s): submit the case to \
             /api/v1/cases instead",
            started.elapsed().as_secs_f64(),
            WALL_LIMIT.as_secs()
        )),
        other => PreviewError::Failed(format!("the run failed: {other}")),
    };
    let case_hash = plan.case.canonical_hash();
    if plan.scenarios.is_empty() {
        let output = run_case(&plan.case, plan.rows, cancel).map_err(failed)?;
        let interval = sampling_interval(&plan.case, plan.rows);
        let nominal = PreviewRun::of(&output, plan.rows, interval);
        return Ok(Preview {
            case_hash,
            nominal,
            robust: None,
        });
    }
    // The scenarios side by side, each launch once (scenarios that differ only in the
    // valves after the switch, RV2's re-open or the limits share it: the outputs are their
    // own runs' to the bit); the first is the nominal one (the case itself), whose run is
    // also the answer's nominal run.
    let cases: Vec<Case> = plan
        .scenarios
        .iter()
        .enumerate()
        .map(|(i, (_, _, case))| {
            let rows = if i == 0 {
                plan.rows
            } else {
                plan.scenario_rows
            };
            sampled(case, rows)
        })
        .collect();
    let jobs: Vec<SharedRun> = cases.iter().map(|c| SharedRun::new(c, None)).collect();
    let hooks = RunHooks {
        cancel: Some(cancel),
        ..Default::default()
    };
    let outputs = batch::run_series_shared(&jobs, &LaunchCache::default(), &hooks);
    let runs = plan
        .scenarios
        .iter()
        .zip(&cases)
        .zip(outputs)
        .enumerate()
        .map(|(i, (((kind, values, _), case), output))| {
            let output = output.map_err(|e| match e {
                SolverError::Cancelled { .. } => failed(e),
                other => PreviewError::Failed(format!(
                    "scenario {i} {values:?}: the run failed: {other}"
                )),
            })?;
            let interval = case.solver.series_interval;
            let nominal = (i == 0).then(|| PreviewRun::of(&output, plan.rows, interval));
            let scenario = ScenarioPreview {
                kind: *kind,
                values: values.clone(),
                run: PreviewRun::of(&output, plan.scenario_rows, interval),
            };
            Ok((nominal, scenario))
        })
        .collect::<Result<Vec<_>, PreviewError>>()?;
    let mut nominal = None;
    let mut scenarios = Vec::with_capacity(runs.len());
    for (n, scenario) in runs {
        nominal = nominal.or(n);
        scenarios.push(scenario);
    }
    let nominal = nominal.ok_or_else(|| PreviewError::Failed("no nominal scenario".into()))?;
    Ok(Preview {
        case_hash,
        nominal,
        robust: RobustPreview::of(scenarios),
    })
}

/// Raises the cancel flag when dropped: a preview whose request is gone (timed out, or
/// the client hung up) stops computing.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// `POST /api/v1/preview`.
pub(super) async fn preview(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<Preview>, ApiError> {
    if state.shutting_down() {
        return Err(ApiError::Unavailable);
    }
    let value = json_body(&state, body)?;
    let plan = PreviewPlan::from_value(value, &state.config.budget()).map_err(ApiError::Invalid)?;
    let permit = state.previews.clone().try_acquire_owned().map_err(|_| {
        ApiError::Busy(format!(
            "{} previews are running, the most this service computes at once; retry shortly",
            state.config.max_previews.max(1)
        ))
    })?;
    let cancel = Arc::new(AtomicBool::new(false));
    let _guard = CancelOnDrop(cancel.clone());
    let task = tokio::task::spawn_blocking(move || {
        let _permit = permit; // held until the computation really ends
        compute(&plan, &cancel)
    });
    let outcome = match tokio::time::timeout(WALL_LIMIT, task).await {
        Ok(joined) => joined.map_err(|e| ApiError::Internal(format!("preview task: {e}")))?,
        Err(_) => Err(PreviewError::Failed(format!(
            "the preview took longer than its limit of {} s: submit the case to \
             /api/v1/cases instead",
            WALL_LIMIT.as_secs()
        ))),
    };
    match outcome {
        Ok(preview) => Ok(Json(preview)),
        Err(PreviewError::Failed(message)) => Err(ApiError::Invalid(field("case", message))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(n: usize) -> Series {
        let mut s = Series::default();
        for i in 0..n {
            s.push(&solver::Sample {
                t: i as f64 * 1e-3,
                x: i as f64,
                ..Default::default()
            });
        }
        s
    }

    fn event(t: f64) -> Event {
        Event {
            t,
            kind: solver::EventKind::Switch,
            detail: String::new(),
            x: 0.0,
            v: 0.0,
        }
    }

    #[test]
    fn short_series_are_kept_whole() {
        assert_eq!(thin_rows(&series(7), &[], 1000), (0..7).collect::<Vec<_>>());
    }

    #[test]
    fn thinning_keeps_the_ends_and_the_event_rows_within_the_limit() {
        let s = series(4321);
        let events = [event(1.234), event(3.999), event(7.0)]; // the last is no row
        for max in [2, 3, 10, 999, 1000] {
            let rows = thin_rows(&s, &events, max);
            assert!(rows.len() <= max, "{} rows > {max}", rows.len());
            assert_eq!(rows[0], 0);
            assert_eq!(*rows.last().unwrap(), 4320);
            assert!(rows.windows(2).all(|w| w[0] < w[1]), "sorted, no repeats");
            if max >= 10 {
                assert!(
                    rows.contains(&1234) && rows.contains(&3999),
                    "event rows kept"
                );
                // evenly spread: no gap wider than two strides
                let stride = 4321usize.div_ceil(max - 3);
                assert!(rows.windows(2).all(|w| w[1] - w[0] <= stride));
                assert!(rows.len() * 2 > max, "uses the room it has: {}", rows.len());
            }
        }
    }
}
