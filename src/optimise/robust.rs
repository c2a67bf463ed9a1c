//! Robustness: uncertain case parameters and the scenarios a design must survive.
//!
//! A `robustness` block names numeric case fields (dot paths) with a range each, and how
//! scenarios are drawn from the box of those ranges:
//!
//! - `"corners"`: the nominal point (the case's own values) and all 2ᵏ corners (k ≤ 8);
//! - `{"lhs": N, "seed": S}`: the nominal point, the corners while k ≤ 4, and N Latin
//!   hypercube points (seeded).
//!
//! A design is feasible only if every constraint holds in every scenario; its normalised
//! constraint values are the worst scenario's. Its objective is the nominal scenario's
//! (`"objective": "nominal"`) or the worst scenario's (`"worst"`).
//!
//! Everything here is pure: [`Robustness::validate`] checks a block against a case (field
//! paths `robustness.parameters[1].upper`), [`Robustness::scenarios`] lists the scenario
//! values and [`Robustness::scenario_cases`] expands a case into its scenario cases,
//! nominal first. [`Spread`] summarises the scenarios' metrics.

use super::study::normalised_violation;
use super::{ConstraintSpec, Evaluator};
use crate::case::{Budget, Case, FieldError, StudyPath};
use crate::solver::{Metrics, RunResult};
use serde::{Deserialize, Serialize};

/// Most uncertain parameters of a `"corners"` block (2⁸ = 256 corners).
pub const MAX_CORNER_PARAMETERS: usize = 8;
/// Most parameters whose corners a `{"lhs": …}` block adds.
pub const MAX_LHS_CORNER_PARAMETERS: usize = 4;
/// Most Latin-hypercube scenarios of a block.
pub const MAX_LHS_SCENARIOS: usize = 256;

/// One uncertain parameter: a numeric case field and the range it may take.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Uncertain {
    pub path: String,
    pub lower: f64,
    pub upper: f64,
}

/// How the scenarios are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(try_from = "serde_json::Value", into = "serde_json::Value")]
pub enum Scenarios {
    /// The nominal point and all 2ᵏ corners.
    #[default]
    Corners,
    /// The nominal point, the corners while k ≤ 4, and `samples` Latin-hypercube points.
    Lhs { samples: usize, seed: u64 },
}

impl TryFrom<serde_json::Value> for Scenarios {
    type Error = String;

    fn try_from(value: serde_json::Value) -> Result<Self, String> {
        const EXPECTED: &str = "expected \"corners\" or {\"lhs\": N, \"seed\": S}";
        match value {
            serde_json::Value::String(s) if s == "corners" => Ok(Scenarios::Corners),
            serde_json::Value::Object(map) => {
                if let Some(unknown) = map.keys().find(|k| *k != "lhs" && *k != "seed") {
                    return Err(format!("unknown field `{unknown}`, {EXPECTED}"));
                }
                let samples = map
                    .get("lhs")
                    .ok_or_else(|| format!("missing field `lhs`, {EXPECTED}"))?
                    .as_u64()
                    .ok_or("`lhs` must be a non-negative integer")?;
                let seed = match map.get("seed") {
                    None => 0,
                    Some(s) => s.as_u64().ok_or("`seed` must be a non-negative integer")?,
                };
                Ok(Scenarios::Lhs {
                    samples: usize::try_from(samples).map_err(|e| e.to_string())?,
                    seed,
                })
            }
            other => Err(format!("{EXPECTED}, got {other}")),
        }
    }
}

impl From<Scenarios> for serde_json::Value {
    fn from(s: Scenarios) -> serde_json::Value {
        match s {
            Scenarios::Corners => serde_json::json!("corners"),
            Scenarios::Lhs { samples, seed } => serde_json::json!({"lhs": samples, "seed": seed}),
        }
    }
}

/// Which scenario's objective a robust design is ranked by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RobustObjective {
    /// The objective at the case's own values.
    #[default]
    Nominal,
    /// The worst scenario's objective (in the objective's sense).
    Worst,
}

/// The `robustness` block of a study (or of a robustness check of one design).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robustness {
    pub parameters: Vec<Uncertain>,
    #[serde(default)]
    pub scenarios: Scenarios,
    #[serde(default)]
    pub objective: RobustObjective,
}

/// One scenario: the value of each uncertain parameter, in the order of `parameters`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// `nominal`, `corner`, or `lhs`.
    pub kind: ScenarioKind,
    pub values: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScenarioKind {
    Nominal,
    Corner,
    Lhs,
}

impl Robustness {
    /// Every offending field of the block, with paths under `prefix` (`robustness`).
    /// `case` is the (defaults-filled) base case, `variables` the design variables' paths
    /// (an uncertain parameter may not be one of them).
    pub fn validate(
        &self,
        prefix: &str,
        case: &Case,
        variables: &[&str],
        budget: &Budget,
    ) -> Vec<FieldError> {
        let mut errors = Vec::new();
        let mut fail = |path: String, message: String| errors.push(FieldError { path, message });
        let k = self.parameters.len();
        if k == 0 {
            fail(
                format!("{prefix}.parameters"),
                "a robustness block needs at least one parameter".into(),
            );
        }
        for (i, p) in self.parameters.iter().enumerate() {
            let at = |field: &str| format!("{prefix}.parameters[{i}].{field}");
            if self.parameters[..i].iter().any(|q| q.path == p.path) {
                fail(at("path"), format!("`{}` is already a parameter", p.path));
                continue;
            }
            if variables.contains(&p.path.as_str()) {
                fail(
                    at("path"),
                    format!(
                        "`{}` is a design variable; it cannot also be uncertain",
                        p.path
                    ),
                );
                continue;
            }
            if let Err(e) = StudyPath::parse(case, &p.path) {
                fail(at("path"), e.to_string());
                continue;
            }
            if !(p.lower.is_finite() && p.upper.is_finite()) {
                fail(at("upper"), "bounds must be finite numbers".into());
                continue;
            }
            if p.lower >= p.upper {
                fail(
                    at("upper"),
                    format!("must be > lower ({}), got {}", p.lower, p.upper),
                );
                continue;
            }
            if let Ok(nominal) = case.number_at(&p.path) {
                if !(nominal >= p.lower && nominal <= p.upper) {
                    fail(
                        at("lower"),
                        format!(
                            "the case's own value {nominal} (the nominal scenario) is outside \
                             [{}, {}]",
                            p.lower, p.upper
                        ),
                    );
                }
            }
            for (field, x) in [("lower", p.lower), ("upper", p.upper)] {
                if let Err(e) = case.with_number(&p.path, x, budget) {
                    fail(at(field), e.to_string());
                }
            }
        }
        match self.scenarios {
            Scenarios::Corners if k > MAX_CORNER_PARAMETERS => fail(
                format!("{prefix}.scenarios"),
                format!(
                    "\"corners\" takes at most {MAX_CORNER_PARAMETERS} parameters (2^{k} corners \
                     asked for); use {{\"lhs\": N}}"
                ),
            ),
            Scenarios::Lhs { samples, .. } if !(1..=MAX_LHS_SCENARIOS).contains(&samples) => fail(
                format!("{prefix}.scenarios.lhs"),
                format!("must be in [1, {MAX_LHS_SCENARIOS}], got {samples}"),
            ),
            _ => {}
        }
        errors
    }

    /// How many scenarios each design runs (the nominal one included).
    pub fn scenario_count(&self) -> usize {
        let k = self.parameters.len();
        match self.scenarios {
            Scenarios::Corners => 1 + (1usize << k.min(MAX_CORNER_PARAMETERS)),
            Scenarios::Lhs { samples, .. } => {
                let corners = if k <= MAX_LHS_CORNER_PARAMETERS {
                    1usize << k
                } else {
                    0
                };
                1 + corners + samples
            }
        }
    }

    /// The scenarios of the block around `nominal` (the case's own values of the
    /// parameters): the nominal point first, then the corners (the first parameter
    /// varies fastest: corner `c` takes `upper` where bit i of c is set), then the Latin
    /// hypercube points.
    pub fn scenarios(&self, nominal: &[f64]) -> Vec<Scenario> {
        let k = self.parameters.len();
        let mut out = vec![Scenario {
            kind: ScenarioKind::Nominal,
            values: nominal.to_vec(),
        }];
        let corners = match self.scenarios {
            Scenarios::Corners => k <= MAX_CORNER_PARAMETERS,
            Scenarios::Lhs { .. } => k <= MAX_LHS_CORNER_PARAMETERS,
        };
        if corners {
            for c in 0..(1usize << k) {
                let values = self
                    .parameters
                    .iter()
                    .enumerate()
                    .map(|(i, p)| if c >> i & 1 == 1 { p.upper } else { p.lower })
                    .collect();
                out.push(Scenario {
                    kind: ScenarioKind::Corner,
                    values,
                });
            }
        }
        if let Scenarios::Lhs { samples, seed } = self.scenarios {
            for z in latin_hypercube(k, samples, seed) {
                let values = self
                    .parameters
                    .iter()
                    .zip(z)
                    .map(|(p, z)| p.lower + z * (p.upper - p.lower))
                    .collect();
                out.push(Scenario {
                    kind: ScenarioKind::Lhs,
                    values,
                });
            }
        }
        out
    }

    /// The parameters' values in `case` (the nominal point).
    pub fn nominal(&self, case: &Case) -> Result<Vec<f64>, String> {
        self.parameters
            .iter()
            .map(|p| case.number_at(&p.path).map_err(|e| e.to_string()))
            .collect()
    }

    /// The scenario cases of `case`, nominal first (the nominal one is `case` itself,
    /// unchanged, so it shares its result-cache entry with a run of the case alone).
    /// Each scenario case is validated against `budget`.
    pub fn scenario_cases(&self, case: &Case, budget: &Budget) -> Result<Vec<Case>, String> {
        let nominal = self.nominal(case)?;
        self.scenarios(&nominal)
            .into_iter()
            .map(|s| self.apply(case, &s, budget))
            .collect()
    }

    /// `case` with the values of `scenario`.
    pub fn apply(&self, case: &Case, scenario: &Scenario, budget: &Budget) -> Result<Case, String> {
        if scenario.kind == ScenarioKind::Nominal {
            return Ok(case.clone());
        }
        let mut out = case.clone();
        for (p, &x) in self.parameters.iter().zip(&scenario.values) {
            out = out
                .with_number(&p.path, x, budget)
                .map_err(|e| e.to_string())?;
        }
        out.name = case.name.clone();
        Ok(out)
    }

    /// The same block with every range scaled about `nominal` by `factor` (the price
    /// of robustness: 0.5 halves each tolerance). The ranges keep their nominal point.
    pub fn scaled(&self, nominal: &[f64], factor: f64) -> Robustness {
        let mut out = self.clone();
        for (p, &x) in out.parameters.iter_mut().zip(nominal) {
            p.lower = x - factor * (x - p.lower);
            p.upper = x + factor * (p.upper - x);
        }
        out
    }
}

/// Points of a Latin hypercube in `[0, 1]ᵏ` (one per stratum of each axis, seeded): the
/// sweeps' own.
pub fn latin_hypercube(dimension: usize, samples: usize, seed: u64) -> Vec<Vec<f64>> {
    super::sweep::unit_points(super::SweepKind::Lhs, dimension, samples, seed)
}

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
    let mut values = Vec::with_capacity(constraints.len());
    let mut margins = Vec::with_capacity(constraints.len());
    for c in constraints {
        let (scenario, g) = runs
            .iter()
            .map(|r| normalised_violation(c, r.metrics.as_ref().and_then(|m| m.get(&c.metric))))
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
            let (metrics, error) = match results.next() {
                Some(Ok(r)) => (Some(r.metrics), None),
                Some(Err(e)) => (None, Some(e)),
                None => (None, Some("the evaluator returned no result".into())),
            };
            ScenarioRun {
                kind: s.kind,
                values: s.values.clone(),
                case_hash: c.canonical_hash(),
                metrics,
                error,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(json: serde_json::Value) -> Result<Robustness, crate::case::CaseError> {
        crate::case::deserialize_document(json)
    }

    /// The reference case at the issue's 11 bar.
    fn issue_case() -> Case {
        let mut case = Case::reference();
        case.receiver.pressure = 1.1e6;
        case
    }

    fn issue_block() -> Robustness {
        block(serde_json::json!({
            "parameters": [
                {"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165},
                {"path": "receiver.pressure", "lower": 1.078e6, "upper": 1.122e6}
            ],
            "scenarios": "corners",
            "objective": "nominal"
        }))
        .unwrap()
    }

    #[test]
    fn the_issues_block_parses_and_round_trips() {
        let r = issue_block();
        assert_eq!(r.scenarios, Scenarios::Corners);
        assert_eq!(r.objective, RobustObjective::Nominal);
        let back: Robustness = serde_json::from_value(serde_json::to_value(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        let lhs = block(serde_json::json!({
            "parameters": [{"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165}],
            "scenarios": {"lhs": 6, "seed": 3},
            "objective": "worst"
        }))
        .unwrap();
        assert_eq!(
            lhs.scenarios,
            Scenarios::Lhs {
                samples: 6,
                seed: 3
            }
        );
        let back: Robustness = serde_json::from_value(serde_json::to_value(&lhs).unwrap()).unwrap();
        assert_eq!(back, lhs);
    }

    #[test]
    fn bad_documents_name_the_field() {
        let err = block(serde_json::json!({
            "parameters": [{"path": "valves.rv2.delay", "lower": 0.0, "upper": 1.0}],
            "scenarios": {"lhs": 4, "sed": 1}
        }))
        .unwrap_err();
        assert!(err.to_string().contains("scenarios"), "{err}");
        assert!(err.to_string().contains("sed"), "{err}");
        let err = block(serde_json::json!({
            "parameters": [{"path": "valves.rv2.delay", "lower": 0.0, "upper": 1.0, "x": 1}]
        }))
        .unwrap_err();
        assert!(err.to_string().contains("parameters[0]"), "{err}");
        assert!(block(serde_json::json!({"parameters": [], "scenarios": "edges"})).is_err());
    }

    #[test]
    fn corners_come_after_the_nominal_point() {
        let r = issue_block();
        let case = issue_case();
        let nominal = r.nominal(&case).unwrap();
        assert_eq!(nominal, vec![0.015, 1.1e6]);
        let s = r.scenarios(&nominal);
        assert_eq!(s.len(), 5);
        assert_eq!(r.scenario_count(), 5);
        assert_eq!(s[0].kind, ScenarioKind::Nominal);
        assert_eq!(s[0].values, nominal);
        let corners: Vec<Vec<f64>> = s[1..].iter().map(|s| s.values.clone()).collect();
        assert_eq!(
            corners,
            vec![
                vec![0.0135, 1.078e6],
                vec![0.0165, 1.078e6],
                vec![0.0135, 1.122e6],
                vec![0.0165, 1.122e6]
            ]
        );
        let cases = r.scenario_cases(&case, &Budget::default()).unwrap();
        assert_eq!(cases[0], case);
        assert_eq!(cases[0].canonical_hash(), case.canonical_hash());
        assert_eq!(cases[4].valves.rv2.delay, 0.0165);
        assert_eq!(cases[4].receiver.pressure, 1.122e6);
        assert_eq!(cases[1].valves.rv2.delay, 0.0135);
        assert_eq!(cases[1].receiver.pressure, 1.078e6);
        // Everything else is the case's own.
        let mut back = cases[4].clone();
        back.valves.rv2.delay = 0.015;
        back.receiver.pressure = 1.1e6;
        assert_eq!(back.canonical_hash(), case.canonical_hash());
    }

    #[test]
    fn lhs_scenarios_fill_each_stratum_and_keep_the_corners_for_few_parameters() {
        let mut r = issue_block();
        r.scenarios = Scenarios::Lhs {
            samples: 10,
            seed: 1,
        };
        let s = r.scenarios(&[0.015, 1.1e6]);
        assert_eq!(s.len(), 1 + 4 + 10);
        assert_eq!(r.scenario_count(), 15);
        let lhs: Vec<&Scenario> = s.iter().filter(|s| s.kind == ScenarioKind::Lhs).collect();
        assert_eq!(lhs.len(), 10);
        for (i, p) in r.parameters.iter().enumerate() {
            let mut strata: Vec<usize> = lhs
                .iter()
                .map(|s| ((s.values[i] - p.lower) / (p.upper - p.lower) * 10.0).floor() as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        // Five parameters: no corners with lhs.
        r.parameters = (0..5)
            .map(|i| Uncertain {
                path: format!("p{i}"),
                lower: 0.0,
                upper: 1.0,
            })
            .collect();
        assert_eq!(r.scenarios(&[0.5; 5]).len(), 11);
        assert_eq!(r.scenario_count(), 11);
    }

    #[test]
    fn validation_names_each_offending_field() {
        let case = issue_case();
        let budget = Budget::default();
        let r = block(serde_json::json!({
            "parameters": [
                {"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165},
                {"path": "receiver.pressure", "lower": 1.2e6, "upper": 1.15e6},
                {"path": "valves.rv9.delay", "lower": 0.0, "upper": 1.0},
                {"path": "cylinder.drive_side", "lower": 0.0, "upper": 1.0},
                {"path": "control.braking_length", "lower": 0.5, "upper": 1.0},
                {"path": "valves.rv1.delay", "lower": 0.02, "upper": 0.03},
                {"path": "valves.rv1.diameter", "lower": -0.01, "upper": 0.04},
                {"path": "valves.rv2.delay", "lower": 0.01, "upper": 0.02}
            ]
        }))
        .unwrap();
        let errors = r.validate("robustness", &case, &["control.braking_length"], &budget);
        let paths: Vec<&str> = errors.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            vec![
                "robustness.parameters[1].upper",
                "robustness.parameters[2].path",
                "robustness.parameters[3].path",
                "robustness.parameters[4].path",
                "robustness.parameters[5].lower",
                "robustness.parameters[6].lower",
                "robustness.parameters[7].path",
            ],
            "{errors:?}"
        );
        assert!(issue_block()
            .validate("robustness", &case, &[], &budget)
            .is_empty());
        let nine = Robustness {
            parameters: (0..9)
                .map(|i| Uncertain {
                    path: format!("valves.{}.delay", ["supply", "rv1", "rv2"][i % 3]),
                    lower: 0.01,
                    upper: 0.02,
                })
                .collect(),
            scenarios: Scenarios::Corners,
            objective: RobustObjective::Nominal,
        };
        let errors = nine.validate("robustness", &case, &[], &budget);
        assert!(errors.iter().any(|e| e.path == "robustness.scenarios"));
    }

    #[test]
    fn scaling_keeps_the_nominal_point() {
        let r = issue_block().scaled(&[0.015, 1.1e6], 2.0);
        assert!((r.parameters[0].lower - 0.012).abs() < 1e-12);
        assert!((r.parameters[0].upper - 0.018).abs() < 1e-12);
        assert!((r.parameters[1].upper - 1.144e6).abs() < 1e-6);
        assert!((r.parameters[1].lower - 1.056e6).abs() < 1e-6);
    }
}
