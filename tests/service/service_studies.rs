//! Studies over loopback: a sweep runs through the result cache and the worker pool,
//! stores every evaluation as it finishes, is listed and streamed; cancel; and a study
//! stopped mid-way continues after a restart without losing what it had.

use crate::support::{reference, start};
use serde_json::{json, Value};
use std::time::Duration;

const RUN: Duration = Duration::from_secs(120);

fn sweep(samples: usize, t_end: f64) -> Value {
    let mut case = reference();
    case["solver"]["t_end"] = t_end.into();
    crate::support::sweep_study("braking sweep", case, samples)
}

fn finished(s: &str) -> bool {
    matches!(s, "succeeded" | "failed" | "cancelled")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_stores_every_evaluation_in_the_cache() {
    let server = start(|_| {}).await;
    let r = server
        .client
        .post(server.url("/api/v1/studies"))
        .json(&sweep(4, 0.8))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let body: Value = r.json().await.unwrap();
    assert_eq!(
        location,
        format!("/api/v1/studies/{}", body["id"].as_str().unwrap())
    );
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["evaluations"], 4);
    assert_eq!(done["method"], "sweep");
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
    }
    let (_, list) = server.get_json("/api/v1/studies?status=succeeded").await;
    assert_eq!(list["total"], 1);
    let (code, _) = server
        .post_json(&format!("{location}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 409);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_is_cancelled_and_one_stopped_midway_continues_after_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("catapult.db");
    let db_path = db.to_str().unwrap().to_string();
    // Evaluations of ≈ 0.7 s each (3 s simulated), two workers.
    let server = start(|c| c.database = db_path.clone()).await;
    let (_, accepted) = server.post_json("/api/v1/studies", &sweep(8, 3.0)).await;
    let location = format!("/api/v1/studies/{}", accepted["id"].as_str().unwrap());
    let (_, cancelled) = server.post_json("/api/v1/studies", &sweep(3, 2.5)).await;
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

    let server = start(|c| c.database = db_path.clone()).await;
    let done = server.wait_for(&location, finished, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["evaluations"], 8);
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
