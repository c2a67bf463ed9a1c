//! Studies: a sweep runs through the result cache and the worker pool, stores every
//! evaluation as it finishes, is listed and streamed (over loopback); cancel; a study
//! stopped mid-way continues after a restart (in process, on a file) and recomputes
//! nothing, counted by a watched solver and the store; and the verification of the best
//! design matches a direct run of that case at the verification's fidelity.

use crate::support::{app_with, reference, Api, RunEnd, Watched};
use serde_json::{json, Value};
use std::time::Duration;

const RUN: Duration = Duration::from_secs(120);

fn sweep(samples: usize, t_end: f64) -> Value {
    let mut case = reference();
    case["solver"]["t_end"] = t_end.into();
    crate::support::sweep_study("braking sweep", case, samples)
}

/// A study's lumped evaluation stores its result alone; the series of the same case,
/// asked for as a case's, is computed then (and stored: a second read is the same), and is
/// the solver's own run's series.
async fn series_is_the_runs_own(server: &crate::support::TestApp, case: &Value, id: &str) {
    let parsed = catapult::case::Case::from_value(case.clone(), &Default::default()).unwrap();
    let state = server.service.as_ref().unwrap().state();
    let store = &state.store;
    let hash = parsed.canonical_hash();
    assert_eq!(
        store.series_kept(&hash).await.unwrap(),
        Some(false),
        "no series stored"
    );
    let own = catapult::solver::run(&parsed, &Default::default()).unwrap();
    let own = serde_json::to_value(&own.series).unwrap();
    let path = format!("/api/v1/cases/{id}/series");
    let (code, first) = server.get_json(&path).await;
    assert_eq!(code, 200, "{first}");
    assert!(
        first["t"].as_array().is_some_and(|t| t.len() > 100),
        "a series"
    );
    assert_eq!(first, own, "the series is the run's own");
    assert_eq!(
        store.series_kept(&hash).await.unwrap(),
        Some(true),
        "now stored"
    );
    let csv = server
        .send("GET", &format!("{path}?format=csv"), &[], None)
        .await;
    assert_eq!(csv.status, 200);
    assert_eq!(server.get_json(&path).await, (200, own));
}

fn finished(s: &str) -> bool {
    matches!(s, "succeeded" | "failed" | "cancelled")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_stores_every_evaluation_in_the_cache() {
    let server = crate::support::app(|_| {}).await;
    let r = server
        .send(
            "POST",
            "/api/v1/studies",
            &[("content-type", "application/json")],
            Some(sweep(4, 0.8).to_string().into_bytes()),
        )
        .await;
    assert_eq!(r.status, 202);
    let location = r.header("location").unwrap().to_string();
    let body: Value = r.json();
    assert_eq!(
        location,
        format!("/api/v1/studies/{}", body["id"].as_str().unwrap())
    );
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["evaluations"], 4);
    assert_eq!(done["method"], "sweep");
    // The summary names the objective's metric (the dashboard's unit comes from it).
    assert_eq!(
        done["objective_metric"],
        sweep(4, 0.8)["objective"]["metric"]
    );
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["result"]["evaluations"].as_array().unwrap().len(), 4);

    let (_, evals) = server.get_json(&format!("{location}/evaluations")).await;
    let items = evals["items"].as_array().unwrap();
    let indices: Vec<i64> = items.iter().map(|e| e["index"].as_i64().unwrap()).collect();
    assert_eq!(indices, vec![0, 1, 2, 3]);
    assert_eq!(items, done["result"]["evaluations"].as_array().unwrap());
    let (_, after) = server
        .get_json(&format!("{location}/evaluations?after=1"))
        .await;
    assert_eq!(after["items"].as_array().unwrap().len(), 2);

    // The best so far is the best feasible evaluation (or none).
    let feasible: Vec<&Value> = items.iter().filter(|e| e["feasible"] == true).collect();
    match feasible
        .iter()
        .map(|e| e["objective"].as_f64().unwrap())
        .reduce(f64::max)
    {
        Some(best) => assert_eq!(done["best"]["objective"].as_f64(), Some(best)),
        None => assert!(done["best"].is_null()),
    }

    // Every evaluation went through the result cache: the same design submitted as a
    // case is succeeded at once, with the metrics the study recorded.
    for e in items {
        let mut case = reference();
        case["control"]["braking_length"] = e["variables"][0].clone();
        let (code, accepted) = server.post_json("/api/v1/cases", &case).await;
        assert_eq!(code, 202);
        assert_eq!(
            accepted["status"], "succeeded",
            "evaluation {} not cached",
            e["index"]
        );
        assert_eq!(accepted["case_hash"], e["case_hash"]);
        let (_, c) = server
            .get_json(&format!(
                "/api/v1/cases/{}",
                accepted["id"].as_str().unwrap()
            ))
            .await;
        assert_eq!(c["metrics"], e["metrics"]);
        series_is_the_runs_own(&server, &case, accepted["id"].as_str().unwrap()).await;
    }
    let (_, list) = server.get_json("/api/v1/studies?status=succeeded").await;
    assert_eq!(list["total"], 1);
    let (code, _) = server
        .post_json(&format!("{location}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 409);
    server.stop().await;
}

/// Runs of the main study's designs that the watched solver finished.
fn solved_designs(solver: &Watched) -> usize {
    solver
        .ends()
        .iter()
        .filter(|(name, end)| name == "braking sweep-design" && *end == RunEnd::Solved)
        .count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_is_cancelled_and_one_stopped_midway_recomputes_nothing_after_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("catapult.db");
    let db_path = db.to_str().unwrap().to_string();
    // Evaluations of ≈ 0.7 s each (3 s simulated), two workers, in process on a file.
    let first = Watched::default();
    let server = app_with(|c| c.database = db_path.clone(), first.solver()).await;
    let (_, accepted) = server.post_json("/api/v1/studies", &sweep(8, 3.0)).await;
    let location = format!("/api/v1/studies/{}", accepted["id"].as_str().unwrap());
    let mut other = sweep(3, 2.5);
    other["name"] = "cancelled sweep".into();
    let (_, cancelled) = server.post_json("/api/v1/studies", &other).await;
    let cancelled = format!("/api/v1/studies/{}", cancelled["id"].as_str().unwrap());
    let (code, body) = server
        .post_json(&format!("{cancelled}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(body["status"], "cancelled");

    // Wait for a few evaluations, then stop the service (graceful: back to the queue).
    let deadline = std::time::Instant::now() + RUN;
    let before = loop {
        let (_, s) = server.get_json(&format!("{location}/evaluations")).await;
        if s["items"].as_array().unwrap().len() >= 2 {
            break s["items"].as_array().unwrap().clone();
        }
        assert!(std::time::Instant::now() < deadline, "no evaluations");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    server.stop().await;
    let solved_before = solved_designs(&first);
    assert!(solved_before >= 2, "{:?}", first.ends());
    let stored_before = result_count(&db_path).await;

    let second = Watched::default();
    let server = app_with(|c| c.database = db_path.clone(), second.solver()).await;
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["evaluations"], 8);
    // Nothing solved before the restart is solved again: the two runs of the service
    // together solved each of the 8 designs once, and the store gained one result per
    // design solved after the restart.
    let solved_after = solved_designs(&second);
    assert_eq!(
        solved_before + solved_after,
        8,
        "{:?} / {:?}",
        first.ends(),
        second.ends()
    );
    assert_eq!(second.count(), solved_after, "{:?}", second.ends());
    assert_eq!(
        result_count(&db_path).await,
        stored_before + solved_after as i64
    );
    let (_, after) = server.get_json(&format!("{location}/evaluations")).await;
    let after = after["items"].as_array().unwrap();
    for e in &before {
        let i = e["index"].as_u64().unwrap() as usize;
        assert_eq!(&after[i], e, "evaluation {i} changed across the restart");
    }
    let (_, c) = server.get_json(&cancelled).await;
    assert_eq!(c["status"], "cancelled");
    assert!(c["result"].is_null());
    // It may have started before the cancel arrived; runs it had cut short are not stored.
    let (_, evals) = server.get_json(&format!("{cancelled}/evaluations")).await;
    for e in evals["items"].as_array().unwrap() {
        assert_ne!(e["error"], "cancelled", "{e}");
    }
    server.stop().await;
}

/// Results stored in the database file (read apart from the service).
async fn result_count(db_path: &str) -> i64 {
    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{db_path}"))
        .await
        .unwrap();
    let n = sqlx::query_scalar("SELECT COUNT(*) FROM results")
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    n
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_verification_is_the_best_design_run_at_the_other_fidelity() {
    let server = crate::support::app(|_| {}).await;
    let mut case = reference();
    // A coarse grid keeps the axisymmetric re-run short (the lumped runs ignore it).
    case["solver"]["cells_radial"] = 4.into();
    case["solver"]["cell_size"] = 0.05.into();
    case["solver"]["frames"] = 10.into();
    let mut study = crate::support::sweep_study("verified sweep", case, 4);
    study["constraints"] = json!([{"metric": "impact_speed", "max": 20.0}]);
    study["verify_fidelity"] = "axisymmetric".into();
    let (code, accepted) = server.post_json("/api/v1/studies", &study).await;
    assert_eq!(code, 202, "{accepted}");
    let location = format!("/api/v1/studies/{}", accepted["id"].as_str().unwrap());
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let best = &done["result"]["best"];
    assert_eq!(best["case"]["solver"]["fidelity"], "lumped", "{best}");
    let verification = &best["verification"];
    assert_eq!(verification["fidelity"], "axisymmetric", "{best}");

    // Oracle: `catapult run` (a separate process) on the best design at that fidelity.
    let mut direct = best["case"].clone();
    direct["solver"]["fidelity"] = "axisymmetric".into();
    let direct = crate::service_api::cli_result(&direct);
    let (ours, theirs) = (&verification["metrics"], &direct["metrics"]);
    let names = ours.as_object().expect("metrics");
    assert!(names.len() >= 5, "{ours}");
    for (name, value) in names {
        match (value.as_f64(), theirs[name].as_f64()) {
            // Same solver, same case: equal to rounding (1e-9 relative).
            (Some(a), Some(b)) => assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                "{name}: verification {a}, direct run {b}"
            ),
            _ => assert_eq!(value, &theirs[name], "{name}"),
        }
    }
    assert_eq!(verification["feasible"], direct["feasible"]);
    server.stop().await;
}
