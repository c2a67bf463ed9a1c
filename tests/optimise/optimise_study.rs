//! Studies over the real lumped solver, through the library: the example studies on the
//! reference case, the cache and restart, failures, verification, cancel, and the study
//! document's field errors.

use catapult::case::{Budget, Case};
use catapult::optimise::{
    run_study, Evaluation, Evaluator, LocalEvaluator, Method, Study, StudyError, StudyHooks,
};
use catapult::solver::{self, RunResult};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::common::{evaluator, example, field_errors};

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

/// Catalogue values: the study's best takes catalogue values (the ones bracketing the
/// search's own best, reported as `off_catalogue`), and its free variables are tuned for
/// them: a dense sweep of the braking length × RV2's re-open time at each of the two
/// bracketing RV2 diameters (the brute-force reference) finds no feasible design more
/// than 0.5% better.
#[test]
fn catalogue_variables_give_a_best_on_the_catalogue_tuned_for_it() {
    let mut study = example("rv2-reopen-time");
    study.variables.retain(|v| v.path != "valves.rv1.diameter");
    assert_eq!(study.variables[1].path, "valves.rv2.diameter");
    let catalogue = vec![0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1];
    study.variables[1].values = Some(catalogue.clone());
    study.max_evaluations = 300;
    let study = Study::from_value(serde_json::to_value(&study).unwrap(), &Budget::default())
        .expect("valid study");
    let result = run_study(&study, &evaluator(), &StudyHooks::default()).unwrap();
    assert!(result.evaluations.len() <= 300);
    let off = result
        .off_catalogue
        .as_ref()
        .expect("the search's own best");
    let best = result
        .best
        .as_ref()
        .expect("a feasible design on the catalogue");
    let d = best.evaluation.variables[1];
    assert!(catalogue.contains(&d), "{d}");
    let below = catalogue.iter().rev().find(|&&c| c <= off.variables[1]);
    let above = catalogue.iter().find(|&&c| c >= off.variables[1]);
    assert!(
        Some(&d) == below || Some(&d) == above,
        "{d} against {off:?}"
    );
    assert_eq!(best.case.valves.rv2.diameter, Some(d));
    assert!(
        result.message.contains("on the catalogue values"),
        "{}",
        result.message
    );
    // The brute-force reference: 40 × 40 braking lengths × re-open times at each
    // bracketing diameter.
    let axis = |k: usize, i: usize| {
        let v = &study.variables[k];
        v.lower + (v.upper - v.lower) * i as f64 / 39.0
    };
    let mut designs = Vec::new();
    for &diameter in [below, above].iter().flatten() {
        for i in 0..40 {
            for j in 0..40 {
                designs.push(vec![axis(0, i), *diameter, axis(2, j)]);
            }
        }
    }
    let cases: Vec<Case> = designs
        .iter()
        .map(|x| study.design_case(x).unwrap())
        .collect();
    let mut reference = f64::NEG_INFINITY;
    for run in evaluator().evaluate(&cases).into_iter().flatten() {
        let metric = |name: &str| run.metrics.get(name).unwrap_or(f64::NAN);
        if metric("impact_speed") <= 1.1 && metric("bounce_back") <= 0.005 {
            reference = reference.max(metric("uav_exit_speed"));
        }
    }
    assert!(reference.is_finite(), "the sweep finds a feasible design");
    let found = best.evaluation.objective.unwrap();
    assert!(
        found >= reference * 0.995,
        "tuned {found} against the sweep's {reference}"
    );
    // Bad catalogues are named.
    let good = serde_json::to_value(&study).unwrap();
    let mut v = good.clone();
    v["variables"][1]["values"] = serde_json::json!([0.03, 0.02]);
    assert_eq!(field_errors(v), vec!["variables[1].values"]);
    let mut v = good.clone();
    v["variables"][1]["values"] = serde_json::json!([0.03, 0.2]);
    assert_eq!(field_errors(v), vec!["variables[1].values"]);
    let mut v = good;
    v["max_evaluations"] = serde_json::json!(3);
    assert_eq!(field_errors(v), vec!["max_evaluations"]);
}
