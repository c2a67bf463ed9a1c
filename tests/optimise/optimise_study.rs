//! Studies over the real lumped solver, through the library: the example studies on the
//! reference case, the cache and restart, failures, verification, cancel, and the study
//! document's field errors.

use catapult::case::{Budget, Case, CaseError};
use catapult::optimise::{
    run_study, Evaluation, Evaluator, LocalEvaluator, Method, Study, StudyError, StudyHooks,
};
use catapult::solver::{self, RunResult};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

fn example(name: &str) -> Study {
    let path = format!("{}/examples/study-{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("example study");
    Study::from_json(&text, &Budget::default()).expect("example study is valid")
}

fn evaluator() -> LocalEvaluator {
    LocalEvaluator::new(0).expect("thread pool")
}

fn field_errors(value: serde_json::Value) -> Vec<String> {
    match Study::from_value(value, &Budget::default()) {
        Err(CaseError::Invalid(errors)) => errors.0.into_iter().map(|e| e.path).collect(),
        other => panic!("expected field errors, got {other:?}"),
    }
}

#[test]
fn bad_studies_get_one_error_per_field_with_its_path() {
    let good = serde_json::to_value(example("nelder-mead")).unwrap();

    let mut v = good.clone();
    v["variables"][1]["upper"] = serde_json::json!(0.005);
    v["case"]["valves"]["rv1"]["diameter"] = serde_json::json!(-0.03);
    v["objective"]["metric"] = serde_json::json!("exit_speed");
    v["constraints"][0]["max"] = serde_json::Value::Null;
    v["variables"][2]["path"] = serde_json::json!("valves.rv9.diameter");
    let paths = field_errors(v);
    for want in [
        "variables[1].upper",
        "case.valves.rv1.diameter",
        "objective.metric",
        "constraints[0].max",
        "variables[2].path",
    ] {
        assert!(
            paths.iter().any(|p| p == want),
            "{want} missing in {paths:?}"
        );
    }

    let mut v = good.clone();
    v["method"] = serde_json::json!("simulated-annealing");
    assert_eq!(field_errors(v), vec!["method"]);

    let mut v = good.clone();
    v["variables"][0]["lower"] = serde_json::json!(0.8);
    assert_eq!(field_errors(v), vec!["variables[0].initial"]);

    let mut v = good.clone();
    v["method"] = serde_json::json!("sweep");
    v["samples"] = serde_json::json!(5000);
    assert_eq!(field_errors(v), vec!["samples"]);

    // A bound that makes the case itself invalid: braking length ≥ n·stroke = 11.12 m.
    let mut v = good;
    v["variables"][0]["upper"] = serde_json::json!(12.0);
    assert_eq!(field_errors(v), vec!["variables[0].upper"]);
}

/// The best design re-run through `solver::run` gives the same metrics, and
/// its case is the study's case with the design's variables.
fn check_reproducible(study: &Study, evaluation: &Evaluation, case: &Case) {
    for (v, &x) in study.variables.iter().zip(&evaluation.variables) {
        assert_eq!(case.number_at(&v.path).unwrap(), x, "{}", v.path);
    }
    let rerun = solver::run(case, &Default::default()).expect("re-run");
    assert_eq!(Some(&rerun.result.metrics), evaluation.metrics.as_ref());
    assert_eq!(rerun.result.case_hash, evaluation.case_hash);
}

/// The example studies (docs/case-format.md's three variables, maximise UAV exit speed,
/// impact ≤ 1.1 m/s, bounce-back ≤ 5 mm) from the paper's 0.72 m braking length.
/// Start: impact 7.30 m/s, bounce-back 0.155 m, normalised violation 35.6.
///
/// The braking-length lower bound is 0.05 m, not docs/case-format.md's 0.3 m: with RV2
/// re-opening at the first stop the 0.3 m box holds no feasible design (see
/// `the_original_box_has_no_feasible_design`). Both methods must
/// end with a feasible best design within the study's `max_evaluations`, the same metrics and case hash
/// when the best case is re-run through `solver::run`, and feasible there too.
fn reference_study(method: &str) -> (Study, catapult::optimise::StudyResult) {
    let study = example(method);
    let result = run_study(&study, &evaluator(), &StudyHooks::default()).expect("study runs");
    assert!(result.evaluations.len() <= study.max_evaluations);
    let start = &result.evaluations[0];
    assert_eq!(start.variables, vec![0.72, 0.03, 0.06]);
    assert!(!start.feasible);
    let best = result.best.as_ref().unwrap_or_else(|| {
        panic!(
            "{method}: no feasible design in {} evaluations, closest {:?}",
            result.evaluations.len(),
            result.closest
        )
    });
    assert!(result.closest.is_none(), "a best design and a closest one");
    assert!(best.evaluation.feasible);
    check_reproducible(&study, &best.evaluation, &best.case);
    let rerun = solver::run(&best.case, &Default::default()).unwrap();
    assert!(rerun.result.feasible, "{:?}", rerun.result.constraints);
    let m = &rerun.result.metrics;
    assert!(m.impact_speed <= 1.1 && m.bounce_back <= 0.005, "{m:?}");
    eprintln!(
        "{method}: best design {:?} (evaluation {} of {}): exit {:.3} m/s, impact {:.4} m/s, \
         bounce back {:.2} mm, peak cushion pressure {:.2} bar",
        best.evaluation.variables,
        best.evaluation.index,
        result.evaluations.len(),
        m.uav_exit_speed.unwrap_or(f64::NAN),
        m.impact_speed,
        m.bounce_back * 1e3,
        m.peak_cushion_pressure / 1e5,
    );
    (study, result)
}

#[test]
fn nelder_mead_on_the_reference_case() {
    let (study, _) = reference_study("nelder-mead");
    assert_eq!(study.nelder_mead.initial_step, 0.25);
}

#[test]
fn gradient_on_the_reference_case() {
    reference_study("gradient");
}

/// Why the example studies' braking-length bound is 0.05 m and not docs/case-format.md's 0.3 m.
/// Measured: a 20 000-sample Latin hypercube (seed 7) over the 0.3–4 m box finds no
/// feasible design (least normalised violation 0.65, at braking 0.314 m, impact 1.82 m/s):
/// with RV2 re-opening at the first stop and 15 ms valve delays, the trapped cushion is a
/// gas spring that throws the piston back before RV2 opens. The feasible designs lie in a
/// thin sheet (RV2 ≈ 34 mm) at braking lengths 0.05–0.25 m, where both methods find one
/// (`nelder_mead_on_the_reference_case`, `gradient_on_the_reference_case`). Here: a
/// 1500-sample hypercube over the original box finds none.
#[test]
fn the_original_box_has_no_feasible_design() {
    let mut study = small_sweep(1500);
    study.seed = 3;
    study.variables[0].lower = 0.3;
    let original = run_study(&study, &evaluator(), &StudyHooks::default()).unwrap();
    assert_eq!(original.evaluations.len(), 1500);
    assert!(
        original.best.is_none(),
        "a feasible design in the 0.3 m box: {:?}",
        original.best.map(|b| b.evaluation)
    );
    assert!(original.evaluations.iter().all(|e| !e.feasible));
    let closest = original.closest.expect("the closest design");
    eprintln!(
        "0.3 m box: no feasible design, closest {:?} violation {:.3}",
        closest.variables, closest.violation
    );
    assert!(closest.variables[0] >= 0.3);
}

/// Counts the cases it solves, fails those with a large RV1 diameter.
struct Flaky {
    inner: LocalEvaluator,
    asked: AtomicUsize,
}

impl Evaluator for Flaky {
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        self.asked.fetch_add(cases.len(), Ordering::Relaxed);
        let (bad, good): (Vec<usize>, Vec<usize>) =
            (0..cases.len()).partition(|&i| cases[i].valves.rv1.diameter > Some(0.06));
        let good_cases: Vec<Case> = good.iter().map(|&i| cases[i].clone()).collect();
        let mut ran = self.inner.evaluate(&good_cases).into_iter();
        (0..cases.len())
            .map(|i| {
                if bad.contains(&i) {
                    Err("time step underflow (test)".into())
                } else {
                    ran.next().unwrap()
                }
            })
            .collect()
    }
}

fn small_sweep(samples: usize) -> Study {
    let mut study = example("sweep");
    study.samples = Some(samples);
    study.max_evaluations = samples;
    study
}

#[test]
fn failed_runs_are_infeasible_evaluations_with_their_reason() {
    let flaky = Flaky {
        inner: evaluator(),
        asked: AtomicUsize::new(0),
    };
    let result = run_study(&small_sweep(30), &flaky, &StudyHooks::default()).unwrap();
    assert_eq!(result.evaluations.len(), 30);
    let failed: Vec<&Evaluation> = result
        .evaluations
        .iter()
        .filter(|e| e.error.is_some())
        .collect();
    assert!(!failed.is_empty());
    for e in failed {
        assert!(e.variables[1] > 0.06);
        assert!(!e.feasible && e.violation.is_infinite() && e.metrics.is_none());
    }
}

#[test]
fn a_restarted_study_recomputes_nothing_and_repeats_itself() {
    let cache = evaluator();
    let study = example("gradient");
    let mut study = study;
    study.max_evaluations = 60;
    let seen = Mutex::new(Vec::new());
    let record = |e: &Evaluation| seen.lock().unwrap().push(e.index);
    let hooks = StudyHooks {
        on_evaluation: Some(&record),
        cancel: None,
    };
    let first = run_study(&study, &cache, &hooks).unwrap();
    let solved = cache.solver_runs();
    assert_eq!(solved, 60);
    assert_eq!(*seen.lock().unwrap(), (0..60).collect::<Vec<_>>());
    let second = run_study(&study, &cache, &StudyHooks::default()).unwrap();
    assert_eq!(
        cache.solver_runs(),
        solved,
        "the restart recomputed designs"
    );
    assert_eq!(first.solver_runs, Some(60));
    assert_eq!(second.solver_runs, Some(0));
    assert_eq!(first.evaluations, second.evaluations);
    assert_eq!(first.best, second.best);
}

#[test]
fn cancel_ends_the_study_with_the_count_done() {
    let cancel = AtomicBool::new(false);
    let stop_after_five = |e: &Evaluation| {
        if e.index == 4 {
            cancel.store(true, Ordering::Relaxed);
        }
    };
    let hooks = StudyHooks {
        on_evaluation: Some(&stop_after_five),
        cancel: Some(&cancel),
    };
    let mut study = example("nelder-mead");
    study.method = Method::NelderMead;
    // The local method alone: its batches are a simplex (the global search's first batch
    // is its whole space-filling start, and a cancel acts between batches).
    study.nelder_mead.global = false;
    match run_study(&study, &evaluator(), &hooks) {
        Err(StudyError::Cancelled { evaluations }) => assert!((5..=8).contains(&evaluations)),
        other => panic!("expected a cancel, got {other:?}"),
    }
}

#[test]
fn the_best_design_is_verified_at_the_other_fidelity() {
    // Loose limits so that the sweep has feasible designs.
    let mut study = small_sweep(8);
    study.constraints = Some(vec![catapult::optimise::ConstraintSpec {
        metric: "impact_speed".into(),
        max: Some(20.0),
        min: None,
    }]);
    study.verify_fidelity = Some(catapult::case::Fidelity::Axisymmetric);
    // A coarse grid keeps the axisymmetric re-run short (the lumped runs ignore it).
    study.case.solver.cells_radial = 4;
    study.case.solver.cell_size = 0.05;
    study.case.solver.frames = 10;
    let result = run_study(&study, &evaluator(), &StudyHooks::default()).unwrap();
    let best = result.best.expect("a feasible design");
    assert_eq!(best.case.solver.fidelity, catapult::case::Fidelity::Lumped);
    match (&best.verification, &best.verification_error) {
        (Some(r), None) => {
            assert_eq!(r.fidelity, catapult::case::Fidelity::Axisymmetric);
        }
        (None, Some(reason)) => assert!(!reason.is_empty()),
        other => panic!("verification missing: {other:?}"),
    }
    // The lumped best is the feasible evaluation with the highest exit speed.
    let top = result
        .evaluations
        .iter()
        .filter(|e| e.feasible)
        .map(|e| e.objective.unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(best.evaluation.objective, Some(top));
}

/// The example sweep: 1000 Latin-hypercube samples over the three variables on the lumped
/// solver. Every evaluation is handed to the hook as it finishes, in order, and every
/// sample is a distinct case inside the bounds.
#[test]
fn the_thousand_sample_sweep_finishes_and_reports_every_evaluation() {
    let study = example("sweep");
    assert_eq!(study.samples, Some(1000));
    let seen = Mutex::new(Vec::new());
    let record = |e: &Evaluation| seen.lock().unwrap().push(e.index);
    let hooks = StudyHooks {
        on_evaluation: Some(&record),
        cancel: None,
    };
    let result = run_study(&study, &evaluator(), &hooks).unwrap();
    assert_eq!(result.evaluations.len(), 1000);
    assert_eq!(*seen.lock().unwrap(), (0..1000).collect::<Vec<_>>());
    let mut hashes: Vec<&str> = result
        .evaluations
        .iter()
        .map(|e| e.case_hash.as_str())
        .collect();
    hashes.sort_unstable();
    hashes.dedup();
    assert_eq!(hashes.len(), 1000);
    for e in &result.evaluations {
        for (v, &x) in study.variables.iter().zip(&e.variables) {
            assert!(x >= v.lower && x <= v.upper, "{} = {x}", v.path);
        }
        assert!(e.metrics.is_some(), "{:?}", e.error);
    }
}

/// The reference case with RV2 re-opening 50 ms after the reed switch instead of at the
/// first stop: here the box does hold feasible designs (near braking 3 m, large valves).
/// Nelder–Mead with its defaults (the global search) ends with a feasible design within
/// 600 evaluations (the benchmark budget; 300 proved too few for this thin feasible band:
/// 4 of 6 trials of `benches/problems/rv2-delay-3var-300` find nothing), feasible again
/// when re-run through `solver::run` with the same metrics.
#[test]
fn nelder_mead_finds_a_feasible_design_when_rv2_reopens_after_a_delay() {
    let (study, result) = reference_study("nelder-mead-rv2-delay");
    let best = result.best.expect("a feasible design");
    assert!(best.evaluation.metrics.as_ref().unwrap().impact_speed <= 1.1);
    assert!(best.evaluation.metrics.as_ref().unwrap().bounce_back <= 0.005);
    assert_eq!(
        best.case.control.rv2_reopen, study.case.control.rv2_reopen,
        "the case reproduces the study's control"
    );
}

// ---------------------------------------------------------------------------------------
// Robust studies.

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
