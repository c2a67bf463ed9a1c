//! The API in process (the router called with `oneshot` over an in-memory SQLite): a
//! case from submission to result, the result cache, series and frames, listing, the
//! bearer token; and health and the event stream over loopback (a real server).

use crate::support::{app, reference, start, with_braking_length, Api};
use futures::StreamExt;
use serde_json::{json, Value};
use std::time::Duration;

const RUN: Duration = Duration::from_secs(60);

/// Oracle: `catapult run` (the CLI, same solver, run as a subprocess) on the same
/// document; the service's metrics must be identical (tolerance: exact, the solver is
/// deterministic and JSON round-trips f64 exactly).
pub(crate) fn cli_result(case: &Value) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.json");
    std::fs::write(&path, case.to_string()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_catapult"))
        .arg("run")
        .arg(&path)
        .output()
        .expect("catapult run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("result JSON")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reference_case_succeeds_with_the_clis_metrics() {
    let server = app(|_| {}).await;
    let r = server
        .send(
            "POST",
            "/api/v1/cases",
            &[("content-type", "application/json")],
            Some(reference().to_string().into_bytes()),
        )
        .await;
    assert_eq!(r.status, 202);
    let location = r.header("location").unwrap().to_string();
    let body: Value = r.json();
    let id = body["id"].as_str().unwrap();
    assert_eq!(location, format!("/api/v1/cases/{id}"));
    assert_eq!(body["status"], "queued");

    let done = server.wait_finished(id, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert!(done["finished_at"].as_str().unwrap().ends_with('Z'));
    let cli = cli_result(&reference());
    assert_eq!(done["result"]["metrics"], cli["metrics"]);
    assert_eq!(done["metrics"], cli["metrics"]);
    assert_eq!(done["result"]["events"], cli["events"]);
    assert_eq!(done["result"]["case_hash"], body["case_hash"]);
    assert_eq!(done["feasible"], cli["feasible"]);
    // Defaults are filled in the stored document.
    assert_eq!(done["case"]["initial"]["drive_pressure"], 101_325.0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identical_case_is_computed_once_and_outputs_are_served() {
    let server = app(|_| {}).await;
    let first = server.submit(&reference()).await;
    let done = server.wait_finished(&first, RUN).await;
    assert_eq!(done["status"], "succeeded");

    // Same physics under another name: the same canonical hash, succeeded at once.
    let mut renamed = reference();
    renamed["name"] = "same physics".into();
    let (code, body) = server.post_json("/api/v1/cases", &renamed).await;
    assert_eq!(code, 202);
    assert_eq!(body["status"], "succeeded");
    assert_eq!(body["case_hash"], done["case_hash"]);
    let (_, second) = server
        .get_json(&format!("/api/v1/cases/{}", body["id"].as_str().unwrap()))
        .await;
    assert_eq!(second["name"], "same physics");
    // Same stored result, wall time included: it was not run again.
    assert_eq!(second["result"], done["result"]);

    // Series: JSON columns of equal length, and CSV with the documented header.
    let (code, series) = server
        .get_json(&format!("/api/v1/cases/{first}/series"))
        .await;
    assert_eq!(code, 200);
    let n = series["t"].as_array().unwrap().len();
    assert!(n > 100);
    assert_eq!(series["p_cushion"].as_array().unwrap().len(), n);
    let csv = server
        .send(
            "GET",
            &format!("/api/v1/cases/{first}/series?format=csv"),
            &[],
            None,
        )
        .await;
    assert!(csv.header("content-type").unwrap().starts_with("text/csv"));
    let csv = String::from_utf8(csv.body).unwrap();
    assert!(csv.starts_with(
        "t,x,v,a_cart_g,p_drive,p_cushion,p_receiver,f_supply,f_rv1,f_rv2,T_drive,T_cushion"
    ));
    assert_eq!(csv.lines().count(), n + 1);
    let via_accept = server
        .send(
            "GET",
            &format!("/api/v1/cases/{first}/series"),
            &[("accept", "text/csv")],
            None,
        )
        .await;
    assert_eq!(String::from_utf8(via_accept.body).unwrap(), csv);

    // Frames: a lumped run has none.
    let r = server
        .send("GET", &format!("/api/v1/cases/{first}/frames"), &[], None)
        .await;
    assert_eq!(r.status, 404);
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn list_pages_newest_first_and_filters_by_status() {
    let server = app(|_| {}).await;
    let mut ids = Vec::new();
    for i in 0..5 {
        ids.push(
            server
                .submit(&with_braking_length(0.6 + 0.01 * i as f64))
                .await,
        );
    }
    for id in &ids {
        server.wait_finished(id, RUN).await;
    }
    let (_, page) = server.get_json("/api/v1/cases?limit=2&offset=1").await;
    assert_eq!(page["total"], 5);
    assert_eq!(page["limit"], 2);
    assert_eq!(page["offset"], 1);
    let got: Vec<&str> = page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["id"].as_str().unwrap())
        .collect();
    assert_eq!(got, vec![ids[3].as_str(), ids[2].as_str()]);
    let item = &page["items"][0];
    for key in [
        "name",
        "status",
        "progress",
        "fidelity",
        "case_hash",
        "created_at",
        "started_at",
        "finished_at",
        "error",
        "feasible",
        "metrics",
    ] {
        assert!(item.get(key).is_some(), "summary lacks {key}: {item}");
    }
    assert_eq!(server.case_total(Some("succeeded")).await, 5);
    assert_eq!(server.case_total(Some("queued")).await, 0);
    let (code, body) = server.get_json("/api/v1/cases?status=done").await;
    assert_eq!(code, 400, "{body}");
    let (code, _) = server.get_json("/api/v1/cases?limit=0").await;
    assert_eq!(code, 400);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_example_and_events() {
    let server = start(|_| {}).await;
    let (code, health) = server.get_json("/healthz").await;
    assert_eq!(code, 200);
    assert_eq!(
        health,
        json!({"status": "ok", "queued": 0, "running": 0, "workers": 2})
    );
    let (code, example) = server.get_json("/api/v1/example").await;
    assert_eq!(code, 200);
    assert_eq!(example, reference());

    let events = server
        .client
        .get(server.url("/api/v1/events"))
        .send()
        .await
        .unwrap();
    assert_eq!(events.headers()["content-type"], "text/event-stream");
    let mut stream = events.bytes_stream();
    let id = server.submit(&with_braking_length(0.65)).await;
    let mut text = String::new();
    let wanted = format!("\"id\":\"{id}\"");
    let seen = tokio::time::timeout(RUN, async {
        while let Some(chunk) = stream.next().await {
            text.push_str(&String::from_utf8_lossy(&chunk.unwrap()));
            let done = text.split("\n\n").any(|e| {
                e.contains("event: case") && e.contains(&wanted) && e.contains("succeeded")
            });
            if done {
                return true;
            }
        }
        false
    })
    .await;
    assert_eq!(seen, Ok(true), "events seen: {text}");
    assert!(text.contains("\"status\":\"queued\""), "{text}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bearer_token_guards_every_post_and_reads_stay_open() {
    let server = app(|c| c.token = Some("tok-123".parse().unwrap())).await;
    let post = |path: &'static str, auth: Option<&'static str>, body: Option<Value>| {
        let mut headers = vec![("content-type", "application/json")];
        headers.extend(auth.map(|a| ("authorization", a)));
        let body = body.map(|b| b.to_string().into_bytes());
        let server = &server;
        async move { server.send("POST", path, &headers, body).await }
    };
    let r = post("/api/v1/cases", None, Some(reference())).await;
    assert_eq!(r.status, 401);
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    let wrong = post("/api/v1/cases", Some("Bearer wrong"), Some(reference())).await;
    assert_eq!(wrong.status, 401);
    let r = post("/api/v1/studies", None, Some(json!({}))).await;
    assert_eq!(r.status, 401);
    let r = post("/api/v1/cases/x/cancel", None, None).await;
    assert_eq!(r.status, 401);
    assert_eq!(server.case_total(None).await, 0);
    let ok = post("/api/v1/cases", Some("Bearer tok-123"), Some(reference())).await;
    assert_eq!(ok.status, 202);
    let (code, _) = server.get_json("/api/v1/cases").await;
    assert_eq!(code, 200);
    server.stop().await;
}

/// An axisymmetric case's frames over loopback: all of them, every N-th and the last
/// with `?every=N`, and a clear 400 for a bad stride.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_are_served_whole_or_thinned() {
    let server = app(|_| {}).await;
    let mut case = reference();
    case["solver"] = serde_json::json!({
        "fidelity": "axisymmetric", "t_end": 0.01, "cells_radial": 4, "cell_size": 0.05,
        "frames": 11
    });
    let id = server.submit(&case).await;
    let done = server.wait_finished(&id, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let (code, all) = server.get_json(&format!("/api/v1/cases/{id}/frames")).await;
    assert_eq!(code, 200);
    let times = |doc: &Value| -> Vec<f64> {
        doc["frames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["t"].as_f64().unwrap())
            .collect()
    };
    let every = times(&all);
    assert!(every.len() >= 11, "{} frames", every.len());
    let (code, thinned) = server
        .get_json(&format!("/api/v1/cases/{id}/frames?every=3"))
        .await;
    assert_eq!(code, 200);
    let mut want: Vec<f64> = every.iter().copied().step_by(3).collect();
    if (every.len() - 1) % 3 != 0 {
        want.push(*every.last().unwrap());
    }
    assert_eq!(times(&thinned), want);
    // The rest of the document is unchanged.
    assert_eq!(thinned["bore_radius"], all["bore_radius"]);
    assert_eq!(thinned["frames"][1], all["frames"][3]);
    for bad in ["every=0", "every=x", "stride=2"] {
        let (code, body) = server
            .get_json(&format!("/api/v1/cases/{id}/frames?{bad}"))
            .await;
        assert_eq!(code, 400, "{bad}: {body}");
        assert!(body["detail"].as_str().is_some(), "{bad}: {body}");
    }
    server.stop().await;
}

/// A series is stored zstd-compressed. A client that accepts zstd gets the stored bytes
/// (`Content-Encoding: zstd`), which decompress to exactly the JSON any other client
/// gets; CSV is converted from it; and a result stored before series were compressed
/// (its JSON in the `series` column, no `series_zstd`) is served as it was stored.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn series_goes_out_compressed_to_clients_that_accept_zstd() {
    let server = start(|_| {}).await;
    let id = server.submit(&reference()).await;
    let done = server.wait_finished(&id, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let path = format!("/api/v1/cases/{id}/series");
    let get =
        |headers: &'static [(&'static str, &'static str)]| server.send("GET", &path, headers, None);

    let plain = get(&[]).await;
    assert_eq!(plain.status, 200);
    assert_eq!(plain.header("content-encoding"), None);
    assert_eq!(plain.header("vary"), Some("accept-encoding"));
    let series: Value = serde_json::from_slice(&plain.body).expect("series JSON");
    let rows = series["t"].as_array().expect("t").len();
    assert!(rows > 100);

    // As a browser asks.
    let zst = get(&[("accept-encoding", "gzip, deflate, br, zstd")]).await;
    assert_eq!(zst.status, 200);
    assert_eq!(zst.header("content-encoding"), Some("zstd"));
    assert_eq!(zst.header("content-type"), Some("application/json"));
    assert_eq!(
        &zst.body[..4],
        &[0x28, 0xb5, 0x2f, 0xfd],
        "zstd's magic number"
    );
    let unpacked = zstd::stream::decode_all(&zst.body[..]).expect("a zstd frame");
    assert_eq!(unpacked, plain.body);
    assert!(
        zst.body.len() * 2 < plain.body.len(),
        "{} bytes compressed of {}",
        zst.body.len(),
        plain.body.len()
    );
    // Refused by q=0, or not offered: the JSON itself.
    for refused in [
        &[("accept-encoding", "zstd;q=0, br")][..],
        &[("accept-encoding", "gzip, deflate")],
    ] {
        let r = get(refused).await;
        assert_eq!(r.header("content-encoding"), None, "{refused:?}");
        assert_eq!(r.body, plain.body, "{refused:?}");
    }
    let csv = get(&[("accept", "text/csv"), ("accept-encoding", "zstd")]).await;
    assert_eq!(csv.header("content-encoding"), None);
    assert_eq!(
        String::from_utf8(csv.body).unwrap().lines().count(),
        rows + 1
    );

    // A result stored before series were compressed.
    let db = sqlx::SqlitePool::connect(&format!("sqlite://{}", server.database.display()))
        .await
        .expect("the server's database");
    let changed = sqlx::query("UPDATE results SET series = $1, series_zstd = NULL")
        .bind(String::from_utf8(plain.body.clone()).unwrap())
        .execute(&db)
        .await
        .unwrap();
    assert_eq!(changed.rows_affected(), 1);
    db.close().await;
    let old = get(&[("accept-encoding", "zstd")]).await;
    assert_eq!(old.status, 200);
    assert_eq!(old.header("content-encoding"), None);
    assert_eq!(old.body, plain.body);
    let csv = get(&[("accept", "text/csv")]).await;
    assert_eq!(
        String::from_utf8(csv.body).unwrap().lines().count(),
        rows + 1
    );
    server.stop().await;
}
