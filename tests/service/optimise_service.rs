//! Robust studies and the robustness check over loopback, with the real server and a real
//! SQLite file: field errors (422), every evaluation's scenarios stored, scenario runs from
//! the result cache on a second submission, and a study stopped mid-way that recomputes
//! nothing after a restart (counted in the store's `results` table).

use crate::support::{app, reference, start, Api};
use serde_json::{json, Value};
use std::time::Duration;

const RUN: Duration = Duration::from_secs(240);

fn finished(s: &str) -> bool {
    matches!(s, "succeeded" | "failed" | "cancelled")
}

fn block() -> Value {
    json!({
        "parameters": [
            {"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165},
            {"path": "receiver.pressure", "lower": 0.98e6, "upper": 1.02e6}
        ],
        "scenarios": "corners"
    })
}

fn robust_study(max_evaluations: usize) -> Value {
    let mut case = reference();
    case["control"]["rv2_reopen"] = json!({"trigger": "delay", "time": 0.015});
    json!({
        "name": "robust",
        "case": case,
        "variables": [
            {"path": "control.braking_length", "lower": 0.3, "upper": 4.0},
            {"path": "valves.rv2.diameter", "lower": 0.02, "upper": 0.1}
        ],
        "objective": {"metric": "uav_exit_speed", "sense": "maximize"},
        "method": "nelder-mead",
        "max_evaluations": max_evaluations,
        "robustness": block()
    })
}

fn error_paths(body: &Value) -> Vec<&str> {
    body["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["path"].as_str().unwrap())
        .collect()
}

async fn result_rows(database: &std::path::Path) -> Vec<(String, i64)> {
    let url = format!("sqlite://{}?mode=ro", database.display());
    let pool = sqlx::SqlitePool::connect(&url).await.unwrap();
    let rows: Vec<(String, i64)> =
        sqlx::query_as("SELECT case_hash, created_at FROM results ORDER BY case_hash")
            .fetch_all(&pool)
            .await
            .unwrap();
    pool.close().await;
    rows
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robustness_errors_are_422_naming_the_field() {
    let server = app(|_| {}).await;
    let mut study = robust_study(10);
    study["robustness"]["parameters"][1]["upper"] = json!(0.9e6);
    study["robustness"]["parameters"]
        .as_array_mut()
        .unwrap()
        .push(json!({"path": "valves.rv2.diameter", "lower": 0.03, "upper": 0.05}));
    study["robustness"]["parameters"]
        .as_array_mut()
        .unwrap()
        .push(json!({"path": "valves.rv4.delay", "lower": 0.0, "upper": 0.1}));
    let (code, body) = server.post_json("/api/v1/studies", &study).await;
    assert_eq!(code, 422, "{body}");
    let paths = error_paths(&body);
    assert_eq!(
        paths,
        vec![
            "robustness.parameters[1].upper",
            "robustness.parameters[2].path",
            "robustness.parameters[3].path"
        ],
        "{body}"
    );
    let mut check = json!({"case": reference(), "robustness": block()});
    check["robustness"]["scenarios"] = json!({"lhs": 1000});
    check["constraints"] = json!([{"metric": "impact_sped", "max": 1.1}]);
    let (code, body) = server.post_json("/api/v1/robustness", &check).await;
    assert_eq!(code, 422, "{body}");
    let paths = error_paths(&body);
    assert_eq!(
        paths,
        vec!["robustness.scenarios.lhs", "constraints[0].metric"],
        "{body}"
    );
    // Each end valid alone, one corner not (braking at 0.75 m with RV2 re-opening 0.9 m
    // before the end): refused when submitted, naming that scenario.
    let mut case = reference();
    case["control"]["braking_length"] = json!(1.0);
    case["control"]["rv2_reopen"] = json!({"trigger": "position", "braking_length": 0.7});
    let crossed = json!({"case": case, "robustness": {"parameters": [
        {"path": "control.braking_length", "lower": 0.75, "upper": 1.3},
        {"path": "control.rv2_reopen.braking_length", "lower": 0.5, "upper": 0.9}
    ]}});
    let (code, body) = server.post_json("/api/v1/robustness", &crossed).await;
    assert_eq!(code, 422, "{body}");
    assert_eq!(error_paths(&body), vec!["robustness.parameters"], "{body}");
    assert!(
        body.to_string()
            .contains("control.braking_length = 0.75, control.rv2_reopen.braking_length = 0.9"),
        "{body}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robust_study_stores_its_scenarios_and_a_second_submission_runs_nothing() {
    let server = start(|_| {}).await;
    let study = robust_study(24);
    let (code, accepted) = server.post_json("/api/v1/studies", &study).await;
    assert_eq!(code, 202, "{accepted}");
    let location = format!("/api/v1/studies/{}", accepted["id"].as_str().unwrap());
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let result = &done["result"];
    assert_eq!(result["evaluations"].as_array().unwrap().len(), 24);
    let (_, stored) = server.get_json(&format!("{location}/evaluations")).await;
    let stored = stored["items"].as_array().unwrap().clone();
    assert_eq!(stored.len(), 24);
    let mut hashes = std::collections::BTreeSet::new();
    for e in &stored {
        let scenarios = e["scenarios"].as_array().unwrap();
        assert_eq!(scenarios.len(), 5, "{e}");
        assert_eq!(scenarios[0]["kind"], "nominal");
        assert_eq!(scenarios[0]["case_hash"], e["case_hash"]);
        let mut worst = f64::NEG_INFINITY;
        for s in scenarios {
            assert!(s["metrics"].is_object(), "{s}");
            worst = worst.max(s["metrics"]["impact_speed"].as_f64().unwrap());
            hashes.insert(s["case_hash"].as_str().unwrap().to_string());
        }
        assert_eq!(e["spread"]["impact_speed"]["max"].as_f64(), Some(worst));
    }
    // Every scenario run is in the store's result cache, each solved once.
    let solved = result["solver_runs"].as_u64().unwrap() as usize;
    assert_eq!(solved, hashes.len());
    let rows = result_rows(&server.database).await;
    assert_eq!(rows.len(), hashes.len());

    // The same study again: every scenario run comes from the cache.
    let (_, again) = server.post_json("/api/v1/studies", &study).await;
    let again = format!("/api/v1/studies/{}", again["id"].as_str().unwrap());
    let second = server.wait_for(&again, finished, RUN).await;
    assert_eq!(second["status"], "succeeded", "{second}");
    assert_eq!(second["result"]["solver_runs"], 0);
    assert_eq!(second["result"]["evaluations"], result["evaluations"]);
    assert_eq!(result_rows(&server.database).await, rows);

    // The robustness check of one design (the nominal case of the study) also comes from
    // the cache, and agrees with the study's scenarios.
    let first = &stored[0];
    let mut case = study["case"].clone();
    case["control"]["braking_length"] = first["variables"][0].clone();
    case["valves"]["rv2"]["diameter"] = first["variables"][1].clone();
    let (code, checked) = server
        .post_json(
            "/api/v1/robustness",
            &json!({"case": case, "robustness": block()}),
        )
        .await;
    assert_eq!(code, 200, "{checked}");
    assert_eq!(checked["scenarios"], first["scenarios"]);
    assert_eq!(checked["feasible"], first["feasible"]);
    assert_eq!(result_rows(&server.database).await, rows);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robust_study_stopped_midway_recomputes_nothing_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("catapult.db");
    let db_path = db.to_str().unwrap().to_string();
    let server = start(|c| c.database = db_path.clone()).await;
    let study = robust_study(40);
    let (_, accepted) = server.post_json("/api/v1/studies", &study).await;
    let location = format!("/api/v1/studies/{}", accepted["id"].as_str().unwrap());
    let deadline = std::time::Instant::now() + RUN;
    loop {
        let (_, s) = server.get_json(&format!("{location}/evaluations")).await;
        if s["items"].as_array().unwrap().len() >= 10 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "no evaluations");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    server.stop().await;
    let before = result_rows(&db).await;
    assert!(before.len() >= 10 * 5 - 4, "{} results", before.len());

    let server = start(|c| c.database = db_path.clone()).await;
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let after = result_rows(&db).await;
    // Every run after the restart was a new result: nothing stored was solved again.
    assert_eq!(
        done["result"]["solver_runs"].as_u64().unwrap() as usize,
        after.len() - before.len()
    );
    for row in &before {
        assert!(after.contains(row), "result {} changed", row.0);
    }
    // The same study from scratch gives the same evaluations.
    let fresh = start(|_| {}).await;
    let (_, id) = fresh.post_json("/api/v1/studies", &study).await;
    let whole = fresh
        .wait_for(
            &format!("/api/v1/studies/{}", id["id"].as_str().unwrap()),
            finished,
            RUN,
        )
        .await;
    assert_eq!(
        whole["result"]["evaluations"],
        done["result"]["evaluations"]
    );
    assert_eq!(
        whole["result"]["solver_runs"].as_u64().unwrap() as usize,
        after.len()
    );
    fresh.stop().await;
    server.stop().await;
}
