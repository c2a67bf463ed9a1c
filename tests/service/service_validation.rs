//! Bad input, in process (the router's `oneshot`) and, for bodies announced or streamed
//! past the limit and the raw routes, over loopback: malformed JSON (400), wrong types, unknown fields and every
//! invalid field class of docs/case-format.md (422 naming the path), oversized bodies (413),
//! unknown routes (404), a full queue (429). Each answer is problem+json, nothing is
//! stored, and the server keeps serving.

use crate::support::{app, reference, slow_case, start, Api, TestServer};
use serde_json::{json, Value};

/// POST raw bytes; (status, content type, body).
async fn post_raw(
    server: &TestServer,
    path: &str,
    body: impl Into<reqwest::Body>,
) -> (u16, String, Value) {
    let r = server
        .client
        .post(server.url(path))
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (status, ct, r.json().await.unwrap_or(Value::Null))
}

fn set(case: &mut Value, path: &str, value: Value) {
    let mut slot = case;
    for part in path.split('.') {
        slot = &mut slot[part];
    }
    *slot = value;
}

/// One case per invalid field class of docs/case-format.md, with the path it must name.
fn invalid_cases() -> Vec<(&'static str, Value, &'static str)> {
    let classes: Vec<(&str, Value, &str)> = vec![
        ("non-positive size", json!(0.0), "cylinder.bore"),
        ("non-positive stroke", json!(-1.0), "cylinder.stroke"),
        ("non-positive volume", json!(0.0), "receiver.volume"),
        ("non-positive pressure", json!(-5.0), "receiver.pressure"),
        (
            "non-positive temperature",
            json!(0.0),
            "environment.temperature",
        ),
        (
            "non-positive piston mass",
            json!(0.0),
            "mechanics.piston_mass",
        ),
        ("negative cart mass", json!(-1.0), "mechanics.cart_mass"),
        ("negative uav mass", json!(-1.0), "mechanics.uav_mass"),
        (
            "negative dead volume",
            json!(-1e-4),
            "cylinder.dead_volume_drive",
        ),
        ("negative friction", json!(-1.0), "mechanics.seal_friction"),
        ("gamma <= 1", json!(1.0), "gas.gamma"),
        (
            "rod outside [0, bore)",
            json!(0.32),
            "cylinder.rod_diameter",
        ),
        (
            "port outside the cover",
            json!(0.5),
            "valves.supply.port_radius",
        ),
        (
            "guide beyond cart travel",
            json!(11.12),
            "mechanics.guide_length",
        ),
        ("braking length 0", json!(0.0), "control.braking_length"),
        (
            "braking length beyond travel",
            json!(20.0),
            "control.braking_length",
        ),
        (
            "tackle efficiency > 1",
            json!(1.5),
            "mechanics.tackle_efficiency",
        ),
        (
            "discharge coefficient 0",
            json!(0.0),
            "valves.rv1.discharge_coefficient",
        ),
        ("unknown enum value", json!("cfd"), "solver.fidelity"),
        ("unknown drive side", json!("left"), "cylinder.drive_side"),
        (
            "unknown trigger",
            json!({"trigger": "sometimes"}),
            "control.rv2_reopen.trigger",
        ),
        ("wrong type", json!("wide"), "cylinder.bore"),
        ("wrong type (array)", json!([1, 2]), "valves.rv2.diameter"),
        ("t_end beyond the budget", json!(100.0), "solver.t_end"),
        ("frames beyond the budget", json!(100_000), "solver.frames"),
        ("grid beyond the budget", json!(1e-5), "solver.cell_size"),
    ];
    classes
        .into_iter()
        .map(|(label, value, path)| {
            let mut case = reference();
            // `control.rv2_reopen.trigger` is set through its parent.
            if path == "control.rv2_reopen.trigger" {
                set(&mut case, "control.rv2_reopen", value);
            } else {
                set(&mut case, path, value);
            }
            // The grid budgets apply to axisymmetric runs.
            if path.starts_with("solver.") && path != "solver.t_end" && path != "solver.fidelity" {
                case["solver"]["fidelity"] = json!("axisymmetric");
            }
            (label, case, path)
        })
        .collect()
}

/// POST raw JSON text through [`Api`]; (status, content type, body).
async fn post_text(
    server: &impl Api,
    path: &str,
    body: impl Into<Vec<u8>>,
) -> (u16, String, Value) {
    let a = server
        .send(
            "POST",
            path,
            &[("content-type", "application/json")],
            Some(body.into()),
        )
        .await;
    let ct = a.header("content-type").unwrap_or_default().to_string();
    (a.status, ct, a.json())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_invalid_field_class_is_422_naming_its_path() {
    let server = app(|_| {}).await;
    for (label, case, path) in invalid_cases() {
        let (status, ct, body) = post_text(&server, "/api/v1/cases", case.to_string()).await;
        assert_eq!(status, 422, "{label}: {body}");
        assert_eq!(ct, "application/problem+json", "{label}");
        assert_eq!(body["status"], 422);
        let errors = body["errors"].as_array().expect("errors");
        assert!(
            errors
                .iter()
                .any(|e| e["path"] == path && !e["message"].as_str().unwrap().is_empty()),
            "{label}: expected an error at {path}, got {body}"
        );
    }
    // Unknown field, by its path.
    let mut case = reference();
    case["valves"]["rv1"]["diamter"] = json!(0.03);
    let (status, _, body) = post_text(&server, "/api/v1/cases", case.to_string()).await;
    assert_eq!(status, 422);
    assert_eq!(body["errors"][0]["path"], "valves.rv1.diamter");
    // The budget error names the limit.
    let mut case = reference();
    case["solver"]["t_end"] = json!(100.0);
    let (_, _, body) = post_text(&server, "/api/v1/cases", case.to_string()).await;
    assert!(
        body["errors"][0]["message"]
            .as_str()
            .unwrap()
            .contains("max_t_end"),
        "{body}"
    );
    // Several bad fields: one entry each.
    let mut case = reference();
    case["cylinder"]["bore"] = json!(-1.0);
    case["mechanics"]["piston_mass"] = json!(0.0);
    case["valves"]["rv2"]["discharge_coefficient"] = json!(2.0);
    let (_, _, body) = post_text(&server, "/api/v1/cases", case.to_string()).await;
    let paths: Vec<&str> = body["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["path"].as_str().unwrap())
        .collect();
    for p in [
        "cylinder.bore",
        "mechanics.piston_mass",
        "valves.rv2.discharge_coefficient",
    ] {
        assert!(paths.contains(&p), "{p} missing from {paths:?}");
    }
    // A JSON value that is not a case document at all.
    let (status, _, _) = post_text(&server, "/api/v1/cases", "[1,2,3]").await;
    assert_eq!(status, 422);
    // Nothing was stored, and the server still works.
    assert_eq!(server.case_total(None).await, 0);
    let id = server.submit(&reference()).await;
    assert_eq!(
        server
            .wait_finished(&id, std::time::Duration::from_secs(60))
            .await["status"],
        "succeeded"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_oversized_and_unknown_routes() {
    let server = start(|c| c.max_body_bytes = 64 * 1024).await;
    for bad in ["{", "{\"name\": }", "not json", ""] {
        let (status, ct, body) = post_raw(&server, "/api/v1/cases", bad).await;
        assert_eq!(status, 400, "{bad:?}: {body}");
        assert_eq!(ct, "application/problem+json");
        assert_eq!(body["type"], "/problems/malformed-json");
    }
    let (status, _, _) = post_raw(&server, "/api/v1/studies", "{").await;
    assert_eq!(status, 400);

    // Over the body limit: 413, whether the length is announced or streamed.
    let mut big = reference();
    big["name"] = json!("x".repeat(100 * 1024));
    let (status, ct, body) = post_raw(&server, "/api/v1/cases", big.to_string()).await;
    assert_eq!(status, 413, "{body}");
    assert_eq!(ct, "application/problem+json");
    let chunks: Vec<Result<String, std::io::Error>> = vec![Ok(big.to_string())];
    let stream = reqwest::Body::wrap_stream(futures::stream::iter(chunks));
    let (status, _, _) = post_raw(&server, "/api/v1/cases", stream).await;
    assert_eq!(status, 413);

    for path in ["/nope", "/api/v1/casez", "/api/v1/cases/x/y/z"] {
        let r = server.client.get(server.url(path)).send().await.unwrap();
        assert_eq!(r.status(), 404, "{path}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
    }
    let (status, _) = server.get_json("/api/v1/cases/no-such-id").await;
    assert_eq!(status, 404);
    let r = server
        .client
        .delete(server.url("/api/v1/cases"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 405);

    assert_eq!(server.case_total(None).await, 0);
    let (code, health) = server.get_json("/healthz").await;
    assert_eq!((code, health["status"].as_str()), (200, Some("ok")));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_queue_answers_429_and_stores_nothing() {
    let server = app(|c| {
        c.workers = Some(1);
        c.max_queue = 2;
    })
    .await;
    // One running (it takes seconds), two queued: the queue is full.
    let running = server.submit(&slow_case(0.70)).await;
    server
        .wait_for(
            &format!("/api/v1/cases/{running}"),
            |s| s == "running",
            std::time::Duration::from_secs(30),
        )
        .await;
    let queued = [
        server.submit(&slow_case(0.71)).await,
        server.submit(&slow_case(0.72)).await,
    ];
    let (status, body) = server.post_json("/api/v1/cases", &slow_case(0.73)).await;
    assert_eq!(status, 429, "{body}");
    assert_eq!(body["type"], "/problems/queue-full");
    assert_eq!(server.case_total(None).await, 3);
    for id in queued.iter().chain([&running]) {
        let (code, _) = server
            .post_json(&format!("/api/v1/cases/{id}/cancel"), &json!({}))
            .await;
        assert_eq!(code, 200);
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_invalid_study_names_its_paths_with_the_case_prefix() {
    let server = app(|c| c.max_study_evaluations = 5).await;
    let mut case = reference();
    case["valves"]["rv1"]["diameter"] = json!(-1.0);
    let study = json!({
        "case": case,
        "variables": [{"path": "control.braking_length", "lower": 0.3, "upper": 4.0},
                      {"path": "valves.rv9.diameter", "lower": 0.01, "upper": 0.08}],
        "objective": {"metric": "uav_exit_sped", "sense": "maximize"},
        "method": "nelder-mead",
        "max_evaluations": 10
    });
    let (status, body) = server.post_json("/api/v1/studies", &study).await;
    assert_eq!(status, 422, "{body}");
    let paths: Vec<&str> = body["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["path"].as_str().unwrap())
        .collect();
    for p in [
        "case.valves.rv1.diameter",
        "variables[1].path",
        "objective.metric",
    ] {
        assert!(paths.contains(&p), "{p} missing from {paths:?}");
    }
    // Serde-level errors inside the case carry the prefix too.
    let mut study2 = study.clone();
    study2["case"] = reference();
    study2["case"]["cylinder"]["bore"] = json!("wide");
    let (status, body) = server.post_json("/api/v1/studies", &study2).await;
    assert_eq!(status, 422);
    assert_eq!(body["errors"][0]["path"], "case.cylinder.bore");
    let mut study3 = study.clone();
    study3["method"] = json!("simplex");
    let (status, body) = server.post_json("/api/v1/studies", &study3).await;
    assert_eq!(status, 422);
    assert_eq!(body["errors"][0]["path"], "method");
    // A valid study asking for more evaluations than the service allows.
    let mut study4 = study.clone();
    study4["case"] = reference();
    study4["variables"] = json!([{"path": "control.braking_length", "lower": 0.3, "upper": 4.0}]);
    study4["objective"]["metric"] = json!("uav_exit_speed");
    let (status, body) = server.post_json("/api/v1/studies", &study4).await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["errors"][0]["path"], "max_evaluations");
    assert!(body["errors"][0]["message"]
        .as_str()
        .unwrap()
        .contains("max_study_evaluations"));
    let (_, list) = server.get_json("/api/v1/studies").await;
    assert_eq!(list["total"], 0);
    server.stop().await;
}
