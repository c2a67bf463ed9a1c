//! A design's scenario runs and what they add up to: the spread of each metric, each
//! constraint's worst case and binding scenario ([`assess`]), and the check of one design
//! without a study ([`check`]).

use super::*;

/// The spread of one metric over a design's scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    pub min: f64,
    pub max: f64,
    /// Index (in scenario order) of the scenario with the smallest value.
    pub argmin: usize,
    /// Index of the scenario with the largest value.
    pub argmax: usize,
}

/// Spread of the named metrics over scenarios (`None` where a scenario has no value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Spread(pub std::collections::BTreeMap<String, Range>);

impl Spread {
    /// The range of each of `names` over the scenarios' metrics (failed scenarios and
    /// missing values are skipped).
    pub fn of(names: &[&str], metrics: &[Option<&Metrics>]) -> Spread {
        let mut out = std::collections::BTreeMap::new();
        for &name in names {
            let mut range: Option<Range> = None;
            for (i, m) in metrics.iter().enumerate() {
                let Some(v) = m.and_then(|m| m.get(name)).filter(|v| v.is_finite()) else {
                    continue;
                };
                let r = range.get_or_insert(Range {
                    min: v,
                    max: v,
                    argmin: i,
                    argmax: i,
                });
                if v < r.min {
                    r.min = v;
                    r.argmin = i;
                }
                if v > r.max {
                    r.max = v;
                    r.argmax = i;
                }
            }
            if let Some(r) = range {
                out.insert(name.to_string(), r);
            }
        }
        Spread(out)
    }
}

/// The error of a run cut short by a cancel (the service's).
pub const CANCELLED: &str = "cancelled";

/// One scenario's run of a design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioRun {
    pub kind: ScenarioKind,
    /// The uncertain parameters' values, in the order of `parameters`.
    pub values: Vec<f64>,
    pub case_hash: String,
    /// None when the run failed.
    pub metrics: Option<Metrics>,
    /// Why the run failed.
    #[serde(default)]
    pub error: Option<String>,
}

/// One constraint's worst case over a design's scenarios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Margin {
    pub metric: String,
    #[serde(default)]
    pub max: Option<f64>,
    #[serde(default)]
    pub min: Option<f64>,
    /// The metric in the scenario where the constraint binds (None when that run failed).
    pub worst: Option<f64>,
    /// Worst-case margin, normalised like the violations: `−g` of the binding scenario
    /// (`(max − worst)/|max|`); ≥ 0 when the constraint holds in every scenario.
    pub margin: f64,
    /// Index (in scenario order, 0 = nominal) of the scenario where it binds.
    pub scenario: usize,
    /// That scenario's parameter values.
    pub values: Vec<f64>,
}

/// A design's scenario runs judged against its constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessment {
    /// Normalised constraint values, each the worst scenario's (`g ≤ 0` holds).
    pub constraints: Vec<f64>,
    /// Every scenario's normalised constraint values (scenario-major).
    pub parts: Vec<f64>,
    /// Each constraint's worst case.
    pub margins: Vec<Margin>,
    /// The first failed scenario's reason (a failed scenario fails the design).
    pub failure: Option<String>,
}

/// Judge scenario runs against `constraints`: each constraint's value is its worst
/// scenario's, and the scenario where it binds is reported.
pub fn assess(constraints: &[ConstraintSpec], runs: &[ScenarioRun]) -> Assessment {
    // A run cut short by a cancel is no result: its design's evaluation is "cancelled"
    // as a whole (the service does not store it, a resumed study runs it again).
    let cancelled = runs.iter().any(|r| r.error.as_deref() == Some(CANCELLED));
    let failure = runs
        .iter()
        .enumerate()
        .find_map(|(i, r)| match (&r.metrics, &r.error) {
            (None, _) if cancelled => Some(CANCELLED.to_string()),
            (None, e) => Some(format!(
                "scenario {i} {:?}: {}",
                r.values,
                e.as_deref().unwrap_or("no metrics")
            )),
            (Some(_), _) => None,
        });
    let parts = runs
        .iter()
        .flat_map(|r| {
            constraints
                .iter()
                .map(|c| c.normalised_violation(r.metrics.as_ref().and_then(|m| m.get(&c.metric))))
        })
        .collect();
    let mut values = Vec::with_capacity(constraints.len());
    let mut margins = Vec::with_capacity(constraints.len());
    for c in constraints {
        let (scenario, g) = runs
            .iter()
            .map(|r| c.normalised_violation(r.metrics.as_ref().and_then(|m| m.get(&c.metric))))
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |(bi, bg), (i, g)| {
                if g > bg {
                    (i, g)
                } else {
                    (bi, bg)
                }
            });
        let run = runs.get(scenario);
        values.push(g);
        margins.push(Margin {
            metric: c.metric.clone(),
            max: c.max,
            min: c.min,
            worst: run
                .and_then(|r| r.metrics.as_ref())
                .and_then(|m| m.get(&c.metric)),
            margin: -g,
            scenario,
            values: run.map(|r| r.values.clone()).unwrap_or_default(),
        });
    }
    Assessment {
        constraints: values,
        parts,
        margins,
        failure,
    }
}

/// The constraints of a case's `limits`: impact speed, bounce-back, and the peak
/// cushion pressure when `max_pressure` is set.
pub fn limit_constraints(limits: &crate::case::Limits) -> Vec<ConstraintSpec> {
    let at_most = |metric: &str, max: f64| ConstraintSpec {
        metric: metric.into(),
        max: Some(max),
        min: None,
    };
    let mut list = vec![
        at_most("impact_speed", limits.impact_speed),
        at_most("bounce_back", limits.bounce_back),
    ];
    if let Some(p) = limits.max_pressure {
        list.push(at_most("peak_cushion_pressure", p));
    }
    list
}

/// The metrics whose spread over scenarios a study reports: the objective's and the
/// constraints'.
pub fn spread_metrics<'a>(objective: &'a str, constraints: &'a [ConstraintSpec]) -> Vec<&'a str> {
    let mut names = vec![objective];
    for c in constraints {
        if !names.contains(&c.metric.as_str()) {
            names.push(&c.metric);
        }
    }
    names
}

/// One design checked over a robustness block (`catapult run --robustness`, the REST
/// robustness check).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustCheck {
    /// Every constraint holds in every scenario.
    pub feasible: bool,
    /// Σ of the constraints' worst normalised violations (+∞ when a scenario failed).
    pub violation: f64,
    /// The uncertain parameters' paths, the order of every `values`.
    pub parameters: Vec<String>,
    pub scenarios: Vec<ScenarioRun>,
    /// Each constraint's worst case.
    pub margins: Vec<Margin>,
    /// Objective-free spread of every constrained metric (and the exit speed).
    pub spread: Spread,
    /// Why the check is infeasible when a scenario failed.
    #[serde(default)]
    pub error: Option<String>,
}

/// Run `case` in every scenario of `robustness` and judge the runs against
/// `constraints` (runs go through `evaluator`: in parallel and through its cache).
pub fn check(
    case: &Case,
    robustness: &Robustness,
    constraints: &[ConstraintSpec],
    evaluator: &dyn Evaluator,
    budget: &Budget,
) -> Result<RobustCheck, String> {
    let nominal = robustness.nominal(case)?;
    let scenarios = robustness.scenarios(&nominal);
    let cases = scenarios
        .iter()
        .map(|s| robustness.apply(case, s, budget))
        .collect::<Result<Vec<Case>, String>>()?;
    let results = evaluator.evaluate(&cases);
    let runs = scenario_runs(&scenarios, &cases, results);
    let judged = assess(constraints, &runs);
    let names = spread_metrics("uav_exit_speed", constraints);
    let metrics: Vec<Option<&Metrics>> = runs.iter().map(|r| r.metrics.as_ref()).collect();
    let violation = if judged.failure.is_some() {
        f64::INFINITY
    } else {
        judged.constraints.iter().map(|g| g.max(0.0)).sum()
    };
    Ok(RobustCheck {
        feasible: violation == 0.0,
        violation,
        parameters: robustness
            .parameters
            .iter()
            .map(|p| p.path.clone())
            .collect(),
        spread: Spread::of(&names, &metrics),
        scenarios: runs,
        margins: judged.margins,
        error: judged.failure,
    })
}

/// Pair scenarios, their cases and their results.
pub fn scenario_runs(
    scenarios: &[Scenario],
    cases: &[Case],
    results: Vec<Result<RunResult, String>>,
) -> Vec<ScenarioRun> {
    let mut results = results.into_iter();
    scenarios
        .iter()
        .zip(cases)
        .map(|(s, c)| {
            let run = results
                .next()
                .unwrap_or_else(|| Err("the evaluator returned no result".into()));
            let case_hash = case_hash_of(c, &run);
            let (metrics, error) = match run {
                Ok(r) => (Some(r.metrics), None),
                Err(e) => (None, Some(e)),
            };
            ScenarioRun {
                kind: s.kind,
                values: s.values.clone(),
                case_hash,
                metrics,
                error,
            }
        })
        .collect()
}
