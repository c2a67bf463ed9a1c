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

use super::{case_hash_of, ConstraintSpec, Evaluator};
use crate::case::{Budget, Case, FieldError, SetError, StudyPath};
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

mod evaluate;
mod validate;

pub use evaluate::*;

impl Robustness {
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
        // Every parameter set, then the case validated once: only the scenario as a
        // whole need be a valid case.
        let changes: Vec<(&str, f64)> = self
            .parameters
            .iter()
            .zip(&scenario.values)
            .map(|(p, &x)| (p.path.as_str(), x))
            .collect();
        case.with_numbers(&changes, budget).map_err(|e| match e {
            SetError::Invalid(e) => {
                let values: Vec<String> =
                    changes.iter().map(|(p, x)| format!("{p} = {x}")).collect();
                format!(
                    "the scenario {} gives an invalid case: {e}",
                    values.join(", ")
                )
            }
            e => e.to_string(),
        })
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

    /// A scenario is its values, not a sequence of edits: the braking length and RV2's
    /// re-open length below it may both move past the other's old value, though the case
    /// half-way (the braking length set, the re-open length not yet) is invalid.
    #[test]
    fn a_scenario_is_validated_as_a_whole() {
        let mut case = Case::reference();
        case.control.braking_length = 1.0;
        case.control.rv2_reopen = crate::case::Rv2Reopen::Position {
            braking_length: 0.8,
        };
        let r = block(serde_json::json!({
            "parameters": [
                {"path": "control.braking_length", "lower": 0.7, "upper": 1.3},
                {"path": "control.rv2_reopen.braking_length", "lower": 0.5, "upper": 1.1}
            ]
        }))
        .unwrap();
        let budget = Budget::default();
        let low = Scenario {
            kind: ScenarioKind::Corner,
            values: vec![0.7, 0.5],
        };
        // Half-way, the case is invalid (0.8 is not below 0.7) ...
        assert!(case
            .with_number("control.braking_length", 0.7, &budget)
            .is_err());
        // ... and the scenario's case is the case with both values.
        let moved = r.apply(&case, &low, &budget).unwrap();
        assert_eq!(moved.control.braking_length, 0.7);
        assert_eq!(
            moved.control.rv2_reopen,
            crate::case::Rv2Reopen::Position {
                braking_length: 0.5
            }
        );
        let mut expected = case.clone();
        expected.control.braking_length = 0.7;
        expected.control.rv2_reopen = crate::case::Rv2Reopen::Position {
            braking_length: 0.5,
        };
        assert_eq!(moved.canonical_hash(), expected.canonical_hash());
        // A scenario whose whole is invalid names its values and the field.
        let crossed = Scenario {
            kind: ScenarioKind::Corner,
            values: vec![0.7, 1.1],
        };
        let e = r.apply(&case, &crossed, &budget).unwrap_err();
        assert!(
            e.contains("control.braking_length = 0.7, control.rv2_reopen.braking_length = 1.1")
                && e.contains("must be below control.braking_length = 0.7"),
            "{e}"
        );
    }

    /// Each end valid on its own, one corner not: the block is refused when it is
    /// submitted, naming that scenario, not design by design once the study runs.
    #[test]
    fn a_block_with_an_invalid_scenario_is_refused() {
        let mut case = Case::reference();
        case.control.braking_length = 1.0;
        case.control.rv2_reopen = crate::case::Rv2Reopen::Position {
            braking_length: 0.7,
        };
        let budget = Budget::default();
        let mut r = block(serde_json::json!({
            "parameters": [
                {"path": "control.braking_length", "lower": 0.75, "upper": 1.3},
                {"path": "control.rv2_reopen.braking_length", "lower": 0.5, "upper": 0.9}
            ]
        }))
        .unwrap();
        for (path, x) in [
            ("control.braking_length", 0.75),
            ("control.rv2_reopen.braking_length", 0.9),
        ] {
            assert!(case.with_number(path, x, &budget).is_ok(), "{path} = {x}");
        }
        let errors = r.validate("robustness", &case, &[], &budget);
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert_eq!(errors[0].path, "robustness.parameters");
        assert!(
            errors[0]
                .message
                .contains("control.braking_length = 0.75, control.rv2_reopen.braking_length = 0.9"),
            "{}",
            errors[0].message
        );
        // Latin hypercube points are checked too (five parameters: no corners, and the
        // crossing lies inside the box).
        r.parameters[1].upper = 0.74;
        assert!(r.validate("robustness", &case, &[], &budget).is_empty());
        r.parameters[1].upper = 0.9;
        r.parameters.extend(
            [
                "valves.rv1.delay",
                "valves.supply.delay",
                "valves.rv2.delay",
            ]
            .map(|path| Uncertain {
                path: path.into(),
                lower: 0.0135,
                upper: 0.0165,
            }),
        );
        r.scenarios = Scenarios::Lhs {
            samples: 64,
            seed: 3,
        };
        let errors = r.validate("robustness", &case, &[], &budget);
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert!(
            errors[0].message.contains("gives an invalid case"),
            "{errors:?}"
        );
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
