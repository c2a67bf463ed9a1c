//! Robust studies through the library: closed-form robust problems, the price of
//! robustness, the robustness document's field errors, a robust study's scenarios and
//! restart, and the benchmark trial's scaled tolerance.

use catapult::case::{Budget, Case};
use catapult::optimise::{run_study, Evaluation, Evaluator, Method, Study, StudyError, StudyHooks};
use catapult::solver::{self, RunResult};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::common::{evaluator, example, field_errors};

/// Answers every case with closed-form metrics (on a template result of a real run):
/// exit speed `x − 100 (y − 0.03)²` (× 45/m with `scaled_exit`), impact speed
/// `x · m / 45`, bounce-back 0; x = braking length, y = RV1 diameter, m = UAV mass.
struct ClosedForm {
    template: RunResult,
    scaled_exit: bool,
    asked: AtomicUsize,
}

impl ClosedForm {
    fn new(scaled_exit: bool) -> ClosedForm {
        let template = solver::run(&Case::reference(), &Default::default())
            .unwrap()
            .result;
        ClosedForm {
            template,
            scaled_exit,
            asked: AtomicUsize::new(0),
        }
    }
}

impl Evaluator for ClosedForm {
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        self.asked.fetch_add(cases.len(), Ordering::Relaxed);
        cases
            .iter()
            .map(|c| {
                let x = c.control.braking_length;
                let y = c.valves.rv1.diameter.unwrap_or(f64::NAN);
                let m = c.mechanics.uav_mass;
                let mut r = self.template.clone();
                let exit = x - 100.0 * (y - 0.03).powi(2);
                r.metrics.uav_exit_speed = Some(if self.scaled_exit {
                    exit * 45.0 / m
                } else {
                    exit
                });
                r.metrics.impact_speed = x * m / 45.0;
                r.metrics.bounce_back = 0.0;
                r.case_hash = c.canonical_hash();
                Ok(r)
            })
            .collect()
    }
}

fn closed_form_study(method: &str, objective: &str) -> Study {
    let value = serde_json::json!({
        "name": "closed-form",
        "case": serde_json::to_value(Case::reference()).unwrap(),
        "variables": [
            {"path": "control.braking_length", "lower": 0.3, "upper": 4.0},
            {"path": "valves.rv1.diameter", "lower": 0.01, "upper": 0.08}
        ],
        "objective": {"metric": "uav_exit_speed", "sense": "maximize"},
        "constraints": [{"metric": "impact_speed", "max": 1.1}, {"metric": "bounce_back", "max": 0.005}],
        "method": method,
        "max_evaluations": 600,
        "robustness": {
            "parameters": [{"path": "mechanics.uav_mass", "lower": 40.0, "upper": 50.0}],
            "scenarios": "corners",
            "objective": objective
        }
    });
    Study::from_value(value, &Budget::default()).expect("valid study")
}

// maximise x − 100 (y − 0.03)² subject to x·m/45 ≤ 1.1 for every m in [40, 50]: the worst
// scenario is m = 50, so the robust optimum is x = 1.1·45/50 = 0.99, y = 0.03 (exit 0.99);
// the nominal optimum (m = 45 only) is x = 1.1. With the worst objective (exit × 45/m,
// worst at m = 50) the robust optimum is the same design with exit 0.99·0.9 = 0.891.
#[test]
fn a_robust_quadratic_reaches_its_closed_form_optimum() {
    for method in ["nelder-mead", "gradient"] {
        for (objective, scaled, exit) in [("nominal", false, 0.99), ("worst", true, 0.891)] {
            let study = closed_form_study(method, objective);
            let evaluator = ClosedForm::new(scaled);
            let result = run_study(&study, &evaluator, &StudyHooks::default()).unwrap();
            let best = result.best.expect("a feasible design");
            let e = &best.evaluation;
            let what = format!(
                "{method}/{objective}: {:?} → {:?} at {} of {}",
                e.variables,
                e.objective,
                e.index,
                result.evaluations.len()
            );
            assert!((e.variables[0] - 0.99).abs() < 2e-3, "{what}");
            assert!((e.variables[1] - 0.03).abs() < 3e-3, "{what}");
            assert!((e.objective.unwrap() - exit).abs() < 2e-3, "{what}");
            // Three scenarios per design (nominal, m = 40, m = 50), all kept.
            assert_eq!(e.scenarios.len(), 3);
            assert_eq!(
                evaluator.asked.load(Ordering::Relaxed),
                3 * result.evaluations.len()
            );
            let masses: Vec<f64> = e.scenarios.iter().map(|s| s.values[0]).collect();
            assert_eq!(masses, vec![45.0, 40.0, 50.0]);
            // The impact binds at m = 50 (scenario 2) with a margin ≥ 0 and near 0.
            let margins = best.worst_case.expect("worst case of the best design");
            let impact = margins.iter().find(|m| m.metric == "impact_speed").unwrap();
            assert_eq!(impact.scenario, 2, "{what}");
            assert_eq!(impact.values, vec![50.0]);
            assert!(
                impact.margin >= 0.0 && impact.margin < 2e-3,
                "{what}: {impact:?}"
            );
            assert!((impact.worst.unwrap() - e.variables[0] * 50.0 / 45.0).abs() < 1e-12);
            let spread = e.spread.as_ref().unwrap();
            let range = &spread.0["impact_speed"];
            assert!((range.max / range.min - 50.0 / 40.0).abs() < 1e-9);
            // Every evaluation is judged by its worst scenario.
            for ev in &result.evaluations {
                let worst = ev.variables[0] * 50.0 / 45.0;
                assert_eq!(ev.feasible, worst <= 1.1, "{ev:?}");
            }
        }
    }
    // Without the robustness block the nominal optimum is x = 1.1.
    let mut nominal = closed_form_study("nelder-mead", "nominal");
    nominal.robustness = None;
    let result = run_study(&nominal, &ClosedForm::new(false), &StudyHooks::default()).unwrap();
    let x = result.best.unwrap().evaluation.variables[0];
    assert!((x - 1.1).abs() < 2e-3, "nominal optimum {x}");
}

// The price of robustness on the same quadratic: at width w the mass ranges over
// 45 ± 5w, so the robust optimum is x = 1.1·45/(45 + 5w): 1.1, 1.0421, 0.99, 0.9 at
// w = 0, 0.5, 1, 2, and the best exit speed falls with the width. Each width's best
// design is re-checked under every other width's scenarios (3 scenarios a design, one
// at w = 0): the wider widths' designs hold at the narrower ones but are worse, so no
// width adopts another's.
#[test]
fn the_price_of_robustness_follows_the_closed_form_and_falls_with_the_width() {
    let study = closed_form_study("nelder-mead", "nominal");
    let evaluator = ClosedForm::new(false);
    let widths = [0.0, 0.5, 1.0, 2.0];
    let rows = catapult::optimise::price::price(&study, &widths, &evaluator, &|_| {}).unwrap();
    assert_eq!(rows.len(), 4);
    for (row, &w) in rows.iter().zip(&widths) {
        let expected = 1.1 * 45.0 / (45.0 + 5.0 * w);
        let best = row.best.expect("a robust design at every width");
        assert!(
            (best - expected).abs() < 2e-3,
            "×{w}: {best} against {expected}"
        );
        assert_eq!(row.found_at, w, "×{w}: its own search's design is the best");
        assert_eq!(row.ranges, vec![(45.0 - 5.0 * w, 45.0 + 5.0 * w)]);
        let per_design = if w == 0.0 { 1 } else { 3 };
        assert_eq!(row.runs, per_design * (row.evaluations + 3), "×{w}");
    }
    for pair in rows.windows(2) {
        assert!(pair[1].best.unwrap() < pair[0].best.unwrap(), "{pair:?}");
    }
}

#[test]
fn robustness_errors_name_their_fields() {
    let mut case = serde_json::to_value(Case::reference()).unwrap();
    case["receiver"]["pressure"] = 1.1e6.into();
    let study = |robustness: serde_json::Value| {
        serde_json::json!({
            "case": case.clone(),
            "variables": [{"path": "control.braking_length", "lower": 0.3, "upper": 4.0}],
            "objective": {"metric": "uav_exit_speed", "sense": "maximize"},
            "method": "nelder-mead",
            "robustness": robustness
        })
    };
    let paths = field_errors(study(serde_json::json!({
        "parameters": [
            {"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165},
            {"path": "receiver.pressure", "lower": 1.122e6, "upper": 1.078e6},
            {"path": "valves.rv7.delay", "lower": 0.0, "upper": 0.1},
            {"path": "cylinder.drive_side", "lower": 0.0, "upper": 1.0},
            {"path": "control.braking_length", "lower": 0.5, "upper": 0.9},
            {"path": "valves.rv1.diameter", "lower": -0.02, "upper": 0.05}
        ]
    })));
    assert_eq!(
        paths,
        vec![
            "robustness.parameters[1].upper",
            "robustness.parameters[2].path",
            "robustness.parameters[3].path",
            "robustness.parameters[4].path",
            "robustness.parameters[5].lower",
        ]
    );
    let nine: Vec<serde_json::Value> = ["supply", "rv1", "rv2"]
        .iter()
        .flat_map(|v| {
            [
                serde_json::json!({"path": format!("valves.{v}.delay"), "lower": 0.01, "upper": 0.02}),
                serde_json::json!({"path": format!("valves.{v}.stroke_time"), "lower": 0.001, "upper": 0.01}),
                serde_json::json!({"path": format!("valves.{v}.discharge_coefficient"), "lower": 0.7, "upper": 0.9}),
            ]
        })
        .collect();
    assert_eq!(
        field_errors(study(serde_json::json!({"parameters": nine}))),
        vec!["robustness.scenarios"]
    );
    assert_eq!(
        field_errors(study(serde_json::json!({
            "parameters": [{"path": "valves.rv2.delay", "lower": 0.01, "upper": 0.02}],
            "scenarios": {"lhs": 0}
        }))),
        vec!["robustness.scenarios.lhs"]
    );
    assert_eq!(
        field_errors(study(serde_json::json!({
            "parameters": [{"path": "valves.rv2.delay", "lower": 0.01, "upper": 0.02}],
            "scenarios": "edges"
        }))),
        vec!["robustness.scenarios"]
    );
    assert_eq!(
        field_errors(study(serde_json::json!({
            "parameters": [{"path": "valves.rv2.delay", "lower": 0.01, "upper": 0.02}],
            "objective": "median"
        }))),
        vec!["robustness.objective"]
    );
}

/// The reference problem (four variables) with RV2's delay ±10% and the receiver
/// ±2%, every corner: 5 scenarios per design.
fn robust_reference(max_evaluations: usize) -> Study {
    let path = format!("{}/examples/study-robust.json", env!("CARGO_MANIFEST_DIR"));
    let mut study =
        Study::from_json(&std::fs::read_to_string(path).unwrap(), &Budget::default()).unwrap();
    study.max_evaluations = max_evaluations;
    study
}

#[test]
fn a_robust_study_keeps_every_scenario_and_a_restart_recomputes_nothing() {
    let study = robust_reference(40);
    // A study stopped after 12 evaluations, then run again on the same cache.
    let cache = evaluator();
    let cancel = AtomicBool::new(false);
    let stop = |e: &Evaluation| {
        if e.index == 11 {
            cancel.store(true, Ordering::Relaxed);
        }
    };
    let hooks = StudyHooks {
        on_evaluation: Some(&stop),
        cancel: Some(&cancel),
    };
    assert!(matches!(
        run_study(&study, &cache, &hooks),
        Err(StudyError::Cancelled { .. })
    ));
    let before = cache.solver_runs();
    assert!(before >= 12 * 5, "{before}");
    let resumed = run_study(&study, &cache, &StudyHooks::default()).unwrap();
    // The same study on a fresh cache, uninterrupted.
    let fresh = evaluator();
    let whole = run_study(&study, &fresh, &StudyHooks::default()).unwrap();
    assert_eq!(resumed.evaluations, whole.evaluations);
    assert_eq!(
        before + resumed.solver_runs.unwrap(),
        whole.solver_runs.unwrap(),
        "the resumed study recomputed scenario runs"
    );
    assert_eq!(whole.solver_runs, Some(fresh.solver_runs()));
    let again = run_study(&study, &cache, &StudyHooks::default()).unwrap();
    assert_eq!(again.solver_runs, Some(0));

    for e in &whole.evaluations {
        assert_eq!(e.scenarios.len(), 5, "evaluation {}", e.index);
        assert_eq!(e.scenarios[0].case_hash, e.case_hash);
        assert_eq!(e.metrics, e.scenarios[0].metrics);
        let worst_impact = e
            .scenarios
            .iter()
            .filter_map(|s| s.metrics.as_ref().map(|m| m.impact_speed))
            .fold(f64::NEG_INFINITY, f64::max);
        let worst_bounce = e
            .scenarios
            .iter()
            .filter_map(|s| s.metrics.as_ref().map(|m| m.bounce_back))
            .fold(f64::NEG_INFINITY, f64::max);
        if e.error.is_none() {
            assert_eq!(
                e.feasible,
                worst_impact <= 1.1 && worst_bounce <= 0.005,
                "{e:?}"
            );
            let spread = &e.spread.as_ref().unwrap().0;
            assert_eq!(spread["impact_speed"].max, worst_impact);
        }
    }
}

/// A design that never launches the UAV (a supply valve too small to move the piston
/// within t_end) meets impact and bounce-back limits trivially and uses almost no air.
/// Minimising the air used, a sweep over the supply diameter must still never call it
/// feasible: the best design launches.
#[test]
fn a_design_that_never_launches_is_never_feasible() {
    let mut study = example("sweep");
    study.variables = vec![catapult::optimise::Variable {
        path: "valves.supply.diameter".into(),
        lower: 1e-5,
        upper: 0.05,
        initial: None,
        values: None,
    }];
    study.objective = catapult::optimise::Objective {
        metric: "air_used".into(),
        sense: catapult::optimise::Sense::Minimize,
    };
    study.constraints = Some(vec![catapult::optimise::ConstraintSpec {
        metric: "impact_speed".into(),
        max: Some(20.0),
        min: None,
    }]);
    study.samples = Some(8);
    study.max_evaluations = 8;
    study.sweep = catapult::optimise::SweepKind::Grid;
    let result = run_study(&study, &evaluator(), &StudyHooks::default()).expect("study runs");
    let unlaunched: Vec<_> = result
        .evaluations
        .iter()
        .filter(|e| e.metrics.as_ref().is_some_and(|m| m.release_time.is_none()))
        .collect();
    assert!(
        !unlaunched.is_empty(),
        "the grid's smallest valve must not launch"
    );
    assert!(unlaunched.iter().all(|e| !e.feasible), "{unlaunched:?}");
    let best = result.best.expect("a launching design is feasible");
    assert!(best.evaluation.metrics.unwrap().release_time.is_some());
}

/// The digit-perturbation gate (`benchmark::trial` with an rtol multiplier): every case
/// the trial asks for, each scenario of each robust design included, carries the study's
/// `solver.rtol` times the multiplier; the summary counts the trials per multiplier; a
/// multiplier that takes the tolerance out of the case's range is refused by its path.
#[test]
fn a_benchmark_trial_runs_every_case_at_the_scaled_rtol() {
    use catapult::optimise::benchmark;
    struct Recording {
        inner: ClosedForm,
        rtols: Mutex<Vec<f64>>,
    }
    impl Evaluator for Recording {
        fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
            let mut rtols = self.rtols.lock().unwrap();
            rtols.extend(cases.iter().map(|c| c.solver.rtol));
            drop(rtols);
            self.inner.evaluate(cases)
        }
    }
    let study = closed_form_study("nelder-mead", "nominal");
    let rtol = study.case.solver.rtol;
    let mut trials = Vec::new();
    for scale in [0.9, 1.25] {
        let evaluator = Recording {
            inner: ClosedForm::new(false),
            rtols: Mutex::new(Vec::new()),
        };
        let t = benchmark::trial(
            "closed-form",
            &study,
            Method::NelderMead,
            true,
            0,
            scale,
            600,
            0.99,
            0.01,
            &evaluator,
        )
        .unwrap();
        let rtols = evaluator.rtols.into_inner().unwrap();
        // Three scenarios (nominal, m = 40, m = 50) for each design of the trial.
        assert_eq!(rtols.len(), 3 * t.evaluations);
        assert!(
            rtols.iter().all(|&r| r == rtol * scale),
            "{scale}: {rtols:?}"
        );
        assert_eq!(t.rtol_scale, scale);
        // The closed form does not depend on the solver's digits: the optimum 0.99.
        assert!(t.pass, "{t:?}");
        trials.push(t);
    }
    trials[1].pass = false;
    trials[1].ratio = None;
    let summary = benchmark::summary(&trials);
    assert!(
        summary.contains(&format!(
            "| closed-form | nelder-mead | 1 of 1 | 0 of 1 | 1 of 2 | {:.4}, 1 none feasible |",
            trials[0].ratio.unwrap()
        )),
        "{summary}"
    );
    let table = benchmark::table(&trials, true);
    assert!(
        table.contains("| closed-form | nelder-mead | 0 | 0.9 | 0.990 |"),
        "{table}"
    );

    match benchmark::with_rtol_scale(&study, 1e7) {
        Err(StudyError::Invalid(errors)) => assert_eq!(errors.0[0].path, "case.solver.rtol"),
        other => panic!("expected a field error, got {other:?}"),
    }
}

/// `examples/study-robust.json` with its tolerances halved about their middles (RV2's
/// delay ±5 %, the receiver ±1 %): its robust set is a thin sheet that the model runs
/// converge onto. Without the near-miss runs (a margin inside the constraints) they
/// converged onto it from outside: seeds 0, 2 and 3 of 0–5 ended with their best designs
/// 10⁻⁶–10⁻⁴ over a limit and none feasible (the price-of-robustness curve then showed
/// the ×1 design at ×0.5). Seed 0's runs converged there (the retry inside a model run),
/// seed 3's stalled there (the retry of the feasibility phase). The design returned must
/// hold in each of its scenarios, re-run through the solver, and beat the full-width
/// optimum (44.4 m/s): a narrower tolerance costs less.
#[test]
fn a_robust_study_at_half_its_tolerances_ends_inside_every_limit() {
    let path = format!("{}/examples/study-robust.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(path).expect("example study");
    for seed in [0u64, 3] {
        let mut value: serde_json::Value = serde_json::from_str(&text).expect("json");
        value["seed"] = serde_json::json!(seed);
        for p in value["robustness"]["parameters"]
            .as_array_mut()
            .expect("parameters")
        {
            let (lower, upper) = (p["lower"].as_f64().unwrap(), p["upper"].as_f64().unwrap());
            let (middle, half) = (0.5 * (lower + upper), 0.25 * (upper - lower));
            p["lower"] = serde_json::json!(middle - half);
            p["upper"] = serde_json::json!(middle + half);
        }
        let study = Study::from_value(value, &Budget::default()).expect("valid study");
        let result = run_study(&study, &evaluator(), &StudyHooks::default()).expect("runs");
        let best = result
            .best
            .unwrap_or_else(|| panic!("seed {seed}: no robust design"));
        let exit = best.evaluation.metrics.as_ref().map(|m| m.uav_exit_speed);
        assert!(
            exit.flatten().is_some_and(|e| e > 45.0),
            "seed {seed}: exit {exit:?}"
        );
        let robustness = study.robustness.as_ref().expect("robust study");
        let cases = robustness
            .scenario_cases(&best.case, &Budget::default())
            .expect("scenario cases");
        assert_eq!(cases.len(), 5, "nominal and four corners");
        for case in &cases {
            let m = solver::run(case, &Default::default())
                .expect("solver")
                .result
                .metrics;
            assert!(
                m.impact_speed <= 1.1 && m.bounce_back <= 0.005,
                "seed {seed}, RV2 delay {} s, receiver {} Pa: impact {} m/s, bounce-back {} m",
                case.valves.rv2.delay,
                case.receiver.pressure,
                m.impact_speed,
                m.bounce_back
            );
        }
    }
}
