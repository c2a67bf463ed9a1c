//! `POST /api/v1/preview`, in process (in-memory SQLite) but for the 429 test, which
//! holds a real server over loopback busy: its metrics
//! are `catapult run`'s for the same case (the CLI binary, run beside it), its series is
//! a thinning of the CLI's, nothing is queued or stored, bad input gets a 422 naming the
//! field, previews past `--max-previews` get 429 while the API stays responsive, and a
//! robustness block runs every scenario with the worst one's verdict.

use crate::support::{app, reference, start, Api};
use serde_json::{json, Value};
use std::process::Command;
use std::time::{Duration, Instant};

/// RV2 re-opening 50 ms after the switch with large relief valves (the design of
/// `examples/study-nelder-mead-rv2-delay.json`'s optimum): feasible at a braking length
/// of 3.02 m, infeasible at 2.72 m (both found with `catapult run`).
fn delayed_reopen(braking_length: f64) -> Value {
    let mut case = reference();
    case["control"]["braking_length"] = json!(braking_length);
    case["control"]["rv2_reopen"] = json!({"trigger": "delay", "time": 0.05});
    case["valves"]["rv1"]["diameter"] = json!(0.0545);
    case["valves"]["rv2"]["diameter"] = json!(0.0949);
    case
}

/// `catapult run` of a case: the result JSON and the series CSV's rows.
fn cli_run(case: &Value) -> (Value, Vec<Vec<f64>>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("case.json");
    let csv = dir.path().join("series.csv");
    std::fs::write(&path, case.to_string()).expect("write case");
    let out = Command::new(env!("CARGO_BIN_EXE_catapult"))
        .arg("run")
        .arg(&path)
        .arg("--series")
        .arg(&csv)
        .output()
        .expect("run the CLI");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let result = serde_json::from_slice(&out.stdout).expect("result JSON");
    let text = std::fs::read_to_string(&csv).expect("series CSV");
    let rows = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    (result, rows)
}

fn errors_at(body: &Value) -> Vec<String> {
    body["errors"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|e| e["path"].as_str().unwrap_or("").to_string())
                .collect()
        })
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn preview_metrics_are_catapult_runs_and_nothing_is_stored() {
    let server = app(|_| {}).await;
    for (braking_length, feasible) in [(3.02, true), (2.72, false)] {
        let case = delayed_reopen(braking_length);
        let (status, preview) = server
            .post_json("/api/v1/preview", &json!({"case": case}))
            .await;
        assert_eq!(status, 200, "{preview}");
        let (cli, _) = cli_run(&case);
        assert_eq!(
            preview["metrics"], cli["metrics"],
            "metrics at {braking_length}"
        );
        assert_eq!(preview["constraints"], cli["constraints"]);
        assert_eq!(preview["events"], cli["events"]);
        assert_eq!(preview["feasible"], json!(feasible), "at {braking_length}");
        assert_eq!(preview["case_hash"], cli["case_hash"]);

        // The series: at most 1000 rows, each one of the CLI's rows (single precision)
        // at the preview's sampling interval, the first and the last kept, and the rows
        // at events. The interval changes no metric.
        let interval = preview["series_interval"]
            .as_f64()
            .expect("series_interval");
        assert!(interval >= 2e-4, "never finer than the case's: {interval}");
        let mut sampled = case.clone();
        sampled["solver"]["series_interval"] = json!(interval);
        let (cli_sampled, rows) = cli_run(&sampled);
        assert_eq!(cli_sampled["metrics"], cli["metrics"]);
        let series = &preview["series"];
        let t: Vec<f64> = serde_json::from_value(series["t"].clone()).expect("t");
        let x: Vec<f64> = serde_json::from_value(series["x"].clone()).expect("x");
        let p: Vec<f64> = serde_json::from_value(series["p_cushion"].clone()).expect("p");
        assert!(t.len() <= 1000 && t.len() > 800, "{} rows", t.len());
        assert_eq!(
            t.len(),
            rows.len(),
            "fits in 1000 rows: nothing thinned away"
        );
        assert_eq!(t[0], rows[0][0]);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1e-3);
        assert!(close(*t.last().unwrap(), rows.last().unwrap()[0]));
        let mut at = 0;
        for i in 0..t.len() {
            while at < rows.len() && !close(t[i], rows[at][0]) {
                at += 1;
            }
            assert!(at < rows.len(), "row {i} (t = {}) is not a CLI row", t[i]);
            assert!(close(x[i], rows[at][1]), "x at t = {}", t[i]);
            assert!(close(p[i], rows[at][5]), "p_cushion at t = {}", t[i]);
        }
        let switch = cli["events"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["kind"] == "switch")
            .expect("a switch");
        let ts = switch["t"].as_f64().unwrap();
        assert!(t.iter().any(|&r| close(r, ts)), "the switch row is kept");
    }
    let (status, small) = server
        .post_json(
            "/api/v1/preview",
            &json!({"case": delayed_reopen(3.02), "rows": 50}),
        )
        .await;
    assert_eq!(status, 200);
    assert!(small["series"]["t"].as_array().unwrap().len() <= 50);
    assert_eq!(server.case_total(None).await, 0, "a preview stores no case");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_422_naming_the_field() {
    let server = app(|_| {}).await;
    let mut bad = reference();
    bad["valves"]["rv1"]["diameter"] = json!(-0.01);
    let mut axisym = reference();
    axisym["solver"]["fidelity"] = json!("axisymmetric");
    let mut long = reference();
    long["solver"]["t_end"] = json!(5.0);
    let mut typo = reference();
    typo["valves"]["rv2"]["diamter"] = json!(0.05);
    for (body, path) in [
        (json!({"case": bad}), "case.valves.rv1.diameter"),
        (json!({"case": axisym}), "case.solver.fidelity"),
        (json!({"case": long}), "case.solver.t_end"),
        (json!({"case": typo}), "case.valves.rv2.diamter"),
        (json!({"case": reference(), "rows": 1}), "rows"),
        (json!({"case": reference(), "rows": 5000}), "rows"),
        (
            json!({"case": reference(), "scenario_rows": 0}),
            "scenario_rows",
        ),
        (json!({"case": reference(), "colour": "red"}), "colour"),
        (json!({"rows": 10}), ""),
        (
            json!({"case": reference(), "robustness": {"parameters": [
                {"path": "valves.rv2.delay", "lower": 0.01, "upper": 0.02},
                {"path": "receiver.pressure", "lower": 1.1e6, "upper": 1.0e6}]}}),
            "robustness.parameters[1].upper",
        ),
        (
            json!({"case": reference(), "robustness": {"parameters": [
                {"path": "valves.rv9.delay", "lower": 0.01, "upper": 0.02}]}}),
            "robustness.parameters[0].path",
        ),
        (
            // six parameters' corners: 65 scenarios, past the preview's 33
            json!({"case": reference(), "robustness": {"parameters": [
                {"path": "valves.supply.delay", "lower": 0.014, "upper": 0.016},
                {"path": "valves.rv1.delay", "lower": 0.014, "upper": 0.016},
                {"path": "valves.rv2.delay", "lower": 0.014, "upper": 0.016},
                {"path": "receiver.pressure", "lower": 0.99e6, "upper": 1.01e6},
                {"path": "mechanics.uav_mass", "lower": 44.0, "upper": 46.0},
                {"path": "valves.rv2.diameter", "lower": 0.059, "upper": 0.061}],
                "scenarios": "corners"}}),
            "robustness.scenarios",
        ),
    ] {
        let (status, problem) = server.post_json("/api/v1/preview", &body).await;
        assert_eq!(status, 422, "{body} → {problem}");
        assert!(
            errors_at(&problem).iter().any(|p| p == path),
            "expected an error at `{path}`: {problem}"
        );
    }
    let malformed = server
        .send(
            "POST",
            "/api/v1/preview",
            &[("content-type", "application/json")],
            Some(b"{\"case\":".to_vec()),
        )
        .await;
    assert_eq!(malformed.status, 400);
    server.stop().await;
}

/// A preview that takes a while: every corner of four toleranced parameters (17 runs).
fn slow_preview() -> Value {
    json!({
        "case": delayed_reopen(3.02),
        "robustness": {"parameters": [
            {"path": "valves.supply.delay", "lower": 0.0135, "upper": 0.0165},
            {"path": "valves.rv1.delay", "lower": 0.0135, "upper": 0.0165},
            {"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165},
            {"path": "receiver.pressure", "lower": 0.98e6, "upper": 1.02e6}
        ], "scenarios": "corners"}
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn previews_past_the_limit_get_429_and_the_api_stays_responsive() {
    let server = start(|c| c.max_previews = 1).await;
    let body = slow_preview();
    let started = Instant::now();
    let requests: Vec<_> = (0..6)
        .map(|_| {
            let request = server
                .client
                .post(server.url("/api/v1/preview"))
                .json(&body);
            tokio::spawn(async move { request.send().await })
        })
        .collect();
    // While the previews run, the API answers at once.
    tokio::time::sleep(Duration::from_millis(20)).await;
    let asked = Instant::now();
    let (status, _) = server.get_json("/healthz").await;
    let health_latency = asked.elapsed();
    assert_eq!(status, 200);
    let mut ok = 0;
    let mut busy = 0;
    for r in requests {
        let response = r.await.expect("task").expect("response");
        match response.status().as_u16() {
            200 => ok += 1,
            429 => {
                busy += 1;
                assert_eq!(
                    response.headers().get("retry-after").map(|v| v.as_bytes()),
                    Some(&b"1"[..])
                );
                let problem: Value = response.json().await.expect("problem");
                assert_eq!(problem["status"], 429);
            }
            other => panic!("unexpected status {other}"),
        }
    }
    let elapsed = started.elapsed();
    eprintln!(
        "6 concurrent previews, limit 1: {ok} answered, {busy} refused, in {elapsed:?}; \
         /healthz meanwhile in {health_latency:?}"
    );
    assert!(ok >= 1, "the first preview is computed");
    assert!(busy >= 1, "previews past the limit are refused");
    assert!(
        health_latency < Duration::from_millis(500),
        "/healthz took {health_latency:?} while previews ran"
    );
    // Once the running one is done, a new preview is computed again.
    let (status, _) = server.post_json("/api/v1/preview", &body).await;
    assert_eq!(status, 200);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robustness_block_runs_every_scenario_and_the_worst_decides() {
    let server = app(|_| {}).await;
    let mut body = slow_preview();
    body["scenario_rows"] = json!(100);
    let (status, preview) = server.post_json("/api/v1/preview", &body).await;
    assert_eq!(status, 200, "{preview}");
    let robust = &preview["robust"];
    let scenarios = robust["scenarios"].as_array().expect("scenarios");
    assert_eq!(scenarios.len(), 17, "the nominal point and 2^4 corners");
    // The nominal scenario is the case itself.
    assert_eq!(scenarios[0]["metrics"], preview["metrics"]);
    let rows = |v: &Value| v["series"]["t"].as_array().map_or(0, Vec::len);
    assert!(
        rows(&preview) > 500,
        "the nominal series keeps `rows` (1000) rows"
    );
    assert!(
        scenarios.iter().all(|s| (50..=100).contains(&rows(s))),
        "scenario_rows"
    );
    // Each scenario is the CLI's run of the case with its values set.
    let params = body["robustness"]["parameters"].as_array().unwrap();
    for index in [0usize, 5, 16] {
        let s = &scenarios[index];
        let mut case = body["case"].clone();
        for (p, v) in params.iter().zip(s["values"].as_array().unwrap()) {
            let path: Vec<&str> = p["path"].as_str().unwrap().split('.').collect();
            let mut slot = &mut case;
            for key in path {
                slot = &mut slot[key];
            }
            *slot = v.clone();
        }
        let (cli, _) = cli_run(&case);
        assert_eq!(s["metrics"], cli["metrics"], "scenario {index}");
        assert_eq!(s["feasible"], cli["feasible"], "scenario {index}");
    }
    // The verdict is the worst scenario's: feasible only if every scenario is, each
    // constraint's value the largest over the scenarios.
    let all = scenarios.iter().all(|s| s["feasible"] == json!(true));
    assert_eq!(robust["feasible"], json!(all));
    for key in ["impact_speed", "bounce_back"] {
        let worst = scenarios
            .iter()
            .map(|s| s["constraints"][key]["value"].as_f64().unwrap())
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(robust["constraints"][key]["value"].as_f64(), Some(worst));
    }
    let worst = robust["worst_scenario"].as_u64().expect("index") as usize;
    assert!(worst < scenarios.len());
    if !all {
        assert_eq!(scenarios[worst]["feasible"], json!(false));
    }
    eprintln!(
        "nominal feasible {}, robust feasible {}, worst scenario {worst}",
        preview["feasible"], robust["feasible"]
    );
    server.stop().await;
}
