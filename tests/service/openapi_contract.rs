//! Keeps `openapi.yaml` true: the routes the router serves are exactly the spec's paths
//! and methods, every `$ref` resolves, and responses of the real server (loopback, real
//! SQLite) validate against the spec's schemas for their status and content type.
//! (`tests/contract/run.sh` runs schemathesis against the server as well.)

use crate::support::{reference, start, Api};
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::time::Duration;

fn spec() -> Value {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    serde_yaml_ng::from_str(&text).expect("openapi.yaml parses")
}

/// axum's `{*path}` is OpenAPI's `{path}`.
fn openapi_path(axum_path: &str) -> String {
    axum_path.replace("{*", "{")
}

#[test]
fn every_route_is_in_the_spec_and_nothing_else() {
    let spec = spec();
    assert_eq!(spec["openapi"].as_str().unwrap(), "3.1.0");
    let in_spec: BTreeSet<(String, String)> = spec["paths"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(path, item)| {
            item.as_object()
                .unwrap()
                .keys()
                .filter(|k| ["get", "post", "put", "delete", "patch"].contains(&k.as_str()))
                .map(move |m| (m.clone(), path.clone()))
        })
        .collect();
    let served: BTreeSet<(String, String)> = catapult::http::routes()
        .into_iter()
        .map(|(verb, path)| (verb.as_str().to_string(), openapi_path(path)))
        .collect();
    assert_eq!(served, in_spec);
}

fn resolve<'a>(spec: &'a Value, reference: &str) -> &'a Value {
    let pointer = reference
        .strip_prefix('#')
        .unwrap_or_else(|| panic!("external $ref {reference}"));
    spec.pointer(pointer)
        .unwrap_or_else(|| panic!("unresolved $ref {reference}"))
}

fn collect_refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(map) => {
            if let Some(Value::String(r)) = map.get("$ref") {
                out.push(r.clone());
            }
            map.values().for_each(|x| collect_refs(x, out));
        }
        Value::Array(items) => items.iter().for_each(|x| collect_refs(x, out)),
        _ => {}
    }
}

#[test]
fn every_ref_resolves() {
    let spec = spec();
    let mut refs = Vec::new();
    collect_refs(&spec, &mut refs);
    assert!(refs.len() > 50);
    for r in refs {
        resolve(&spec, &r);
    }
}

/// A validator for the JSON Schema subset openapi.yaml uses: `$ref`, `type` (one or a
/// list), `enum`, `const`, `required`, `properties`, `additionalProperties`, `items`,
/// `oneOf`, `allOf`, `minimum`/`maximum`/`exclusiveMinimum`/`exclusiveMaximum`,
/// `minItems`. Errors name the instance path.
fn validate(spec: &Value, schema: &Value, v: &Value, at: &str, errors: &mut Vec<String>) {
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        return validate(spec, resolve(spec, r), v, at, errors);
    }
    if let Some(types) = schema.get("type") {
        let types: Vec<&str> = match types {
            Value::String(t) => vec![t.as_str()],
            Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let ok = types.iter().any(|t| match *t {
            "null" => v.is_null(),
            "boolean" => v.is_boolean(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_i64() || v.is_u64(),
            "array" => v.is_array(),
            "object" => v.is_object(),
            _ => false,
        });
        if !ok {
            errors.push(format!("{at}: {v} is not of type {types:?}"));
            return;
        }
    }
    if let Some(Value::Array(options)) = schema.get("enum") {
        if !options.contains(v) {
            errors.push(format!("{at}: {v} not in {options:?}"));
        }
    }
    if let Some(c) = schema.get("const") {
        if c != v {
            errors.push(format!("{at}: {v} ≠ const {c}"));
        }
    }
    if let Some(Value::Array(all)) = schema.get("allOf") {
        for s in all {
            validate(spec, s, v, at, errors);
        }
    }
    if let Some(Value::Array(one)) = schema.get("oneOf") {
        let passing = one
            .iter()
            .filter(|s| {
                let mut e = Vec::new();
                validate(spec, s, v, at, &mut e);
                e.is_empty()
            })
            .count();
        if passing != 1 {
            errors.push(format!("{at}: {passing} oneOf branches match {v}"));
        }
    }
    if let Some(x) = v.as_f64() {
        let bound = |k: &str| schema.get(k).and_then(Value::as_f64);
        let bad = bound("minimum").is_some_and(|m| x < m)
            || bound("maximum").is_some_and(|m| x > m)
            || bound("exclusiveMinimum").is_some_and(|m| x <= m)
            || bound("exclusiveMaximum").is_some_and(|m| x >= m);
        if bad {
            errors.push(format!("{at}: {x} out of bounds"));
        }
    }
    if let Value::Array(items) = v {
        if let Some(min) = schema.get("minItems").and_then(Value::as_u64) {
            if (items.len() as u64) < min {
                errors.push(format!("{at}: fewer than {min} items"));
            }
        }
        if let Some(item_schema) = schema.get("items") {
            for (i, item) in items.iter().enumerate() {
                validate(spec, item_schema, item, &format!("{at}[{i}]"), errors);
            }
        }
    }
    if let Value::Object(map) = v {
        for key in schema
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            if !map.contains_key(key.as_str().unwrap()) {
                errors.push(format!("{at}: missing required {key}"));
            }
        }
        let props = schema.get("properties").and_then(Value::as_object);
        for (key, value) in map {
            let path = format!("{at}.{key}");
            match (
                props.and_then(|p| p.get(key)),
                schema.get("additionalProperties"),
            ) {
                (Some(s), _) => validate(spec, s, value, &path, errors),
                (None, Some(Value::Bool(false))) => errors.push(format!("{path}: not allowed")),
                (None, Some(extra @ Value::Object(_))) => {
                    validate(spec, extra, value, &path, errors)
                }
                _ => {}
            }
        }
    }
}

/// Check one response against the spec's entry for (method, path template, status).
async fn check(spec: &Value, method: &str, template: &str, response: reqwest::Response) -> Value {
    let status = response.status().as_u16().to_string();
    let content_type = response
        .headers()
        .get("content-type")
        .map(|v| {
            v.to_str()
                .unwrap()
                .split(';')
                .next()
                .unwrap()
                .trim()
                .to_string()
        })
        .unwrap_or_default();
    let body: Value = response.json().await.unwrap_or(Value::Null);
    let op = &spec["paths"][template][method];
    assert!(op.is_object(), "{method} {template} not in the spec");
    let mut resp = &op["responses"][&status];
    assert!(
        resp.is_object(),
        "{method} {template} → {status} not documented: {body}"
    );
    if let Some(r) = resp.get("$ref").and_then(Value::as_str) {
        resp = resolve(spec, r);
    }
    let schema = &resp["content"][&content_type]["schema"];
    assert!(
        schema.is_object(),
        "{method} {template} → {status}: content type {content_type} not documented"
    );
    let mut errors = Vec::new();
    validate(spec, schema, &body, "$", &mut errors);
    assert!(
        errors.is_empty(),
        "{method} {template} → {status}: {errors:#?}\n{body}"
    );
    body
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn responses_of_the_real_server_validate_against_the_spec() {
    let spec = spec();
    let server = start(|_| {}).await;
    let c = &server.client;
    let get = |p: &str| c.get(server.url(p)).send();
    let post = |p: &str, body: Value| c.post(server.url(p)).json(&body).send();

    check(&spec, "get", "/healthz", get("/healthz").await.unwrap()).await;
    let example = check(
        &spec,
        "get",
        "/api/v1/example",
        get("/api/v1/example").await.unwrap(),
    )
    .await;
    assert_eq!(example, reference());
    // The live bench's preview: a plain one, one with a robustness block, 422 and 400.
    let preview = check(
        &spec,
        "post",
        "/api/v1/preview",
        post("/api/v1/preview", json!({"case": reference(), "rows": 200}))
            .await
            .unwrap(),
    )
    .await;
    assert!(preview["robust"].is_null());
    let robust = json!({"case": reference(), "scenario_rows": 50, "robustness": {
        "parameters": [{"path": "valves.rv2.delay", "lower": 0.012, "upper": 0.018}],
        "scenarios": "corners"}});
    let preview = check(
        &spec,
        "post",
        "/api/v1/preview",
        post("/api/v1/preview", robust).await.unwrap(),
    )
    .await;
    assert_eq!(preview["robust"]["scenarios"].as_array().unwrap().len(), 3);
    let mut axisym = reference();
    axisym["solver"]["fidelity"] = json!("axisymmetric");
    let problem = check(
        &spec,
        "post",
        "/api/v1/preview",
        post("/api/v1/preview", json!({"case": axisym}))
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(problem["errors"][0]["path"], "case.solver.fidelity");
    let malformed = c
        .post(server.url("/api/v1/preview"))
        .body("{")
        .send()
        .await
        .unwrap();
    check(&spec, "post", "/api/v1/preview", malformed).await;
    let accepted = check(
        &spec,
        "post",
        "/api/v1/cases",
        post("/api/v1/cases", reference()).await.unwrap(),
    )
    .await;
    let id = accepted["id"].as_str().unwrap();
    server.wait_finished(id, Duration::from_secs(60)).await;
    let case = format!("/api/v1/cases/{id}");
    check(
        &spec,
        "get",
        "/api/v1/cases/{id}",
        get(&case).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/cases",
        get("/api/v1/cases").await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/cases",
        get("/api/v1/cases?status=succeeded&limit=1").await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/cases",
        get("/api/v1/cases?limit=9999").await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/cases/{id}/series",
        get(&format!("{case}/series")).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/cases/{id}/frames",
        get(&format!("{case}/frames")).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "post",
        "/api/v1/cases/{id}/cancel",
        post(&format!("{case}/cancel"), json!({})).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/cases/{id}",
        get("/api/v1/cases/nope").await.unwrap(),
    )
    .await;
    let mut bad = reference();
    bad["cylinder"]["bore"] = json!(-1);
    let problem = check(
        &spec,
        "post",
        "/api/v1/cases",
        post("/api/v1/cases", bad).await.unwrap(),
    )
    .await;
    assert_eq!(problem["errors"][0]["path"], "cylinder.bore");
    let malformed = c
        .post(server.url("/api/v1/cases"))
        .body("{")
        .send()
        .await
        .unwrap();
    check(&spec, "post", "/api/v1/cases", malformed).await;

    // A queued case's summary (nulls where nothing happened yet).
    let queued = check(
        &spec,
        "post",
        "/api/v1/cases",
        post("/api/v1/cases", crate::support::slow_case(0.9))
            .await
            .unwrap(),
    )
    .await;
    let qid = queued["id"].as_str().unwrap();
    check(
        &spec,
        "get",
        "/api/v1/cases/{id}",
        get(&format!("/api/v1/cases/{qid}")).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "post",
        "/api/v1/cases/{id}/cancel",
        post(&format!("/api/v1/cases/{qid}/cancel"), json!({}))
            .await
            .unwrap(),
    )
    .await;

    let study = json!({
        "name": "contract",
        "case": reference(),
        "variables": [{"path": "control.braking_length", "lower": 0.5, "upper": 1.5}],
        "objective": {"metric": "uav_exit_speed", "sense": "maximize"},
        "method": "sweep", "samples": 3, "max_evaluations": 3,
        "robustness": {"parameters": [{"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165}]}
    });
    let accepted = check(
        &spec,
        "post",
        "/api/v1/studies",
        post("/api/v1/studies", study).await.unwrap(),
    )
    .await;
    let sid = accepted["id"].as_str().unwrap();
    let path = format!("/api/v1/studies/{sid}");
    server
        .wait_for(
            &path,
            |s| matches!(s, "succeeded" | "failed" | "cancelled"),
            Duration::from_secs(60),
        )
        .await;
    check(
        &spec,
        "get",
        "/api/v1/studies/{id}",
        get(&path).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/studies",
        get("/api/v1/studies").await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/studies/{id}/evaluations",
        get(&format!("{path}/evaluations")).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "get",
        "/api/v1/studies/{id}/evaluations",
        get(&format!("{path}/evaluations?after=0")).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "post",
        "/api/v1/studies/{id}/cancel",
        post(&format!("{path}/cancel"), json!({})).await.unwrap(),
    )
    .await;
    check(
        &spec,
        "post",
        "/api/v1/studies",
        post("/api/v1/studies", json!({"case": 1})).await.unwrap(),
    )
    .await;
    // The robustness check of one design: 200 with every scenario, and 422.
    let robustness = json!({
        "parameters": [
            {"path": "valves.rv2.delay", "lower": 0.0135, "upper": 0.0165},
            {"path": "receiver.pressure", "lower": 0.98e6, "upper": 1.02e6}
        ],
        "scenarios": {"lhs": 2, "seed": 1}
    });
    let checked = check(
        &spec,
        "post",
        "/api/v1/robustness",
        post(
            "/api/v1/robustness",
            json!({"case": reference(), "robustness": robustness}),
        )
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(checked["scenarios"].as_array().unwrap().len(), 1 + 4 + 2);
    let mut bad = robustness.clone();
    bad["parameters"][1]["upper"] = json!(0.9e6);
    let refused = check(
        &spec,
        "post",
        "/api/v1/robustness",
        post(
            "/api/v1/robustness",
            json!({"case": reference(), "robustness": bad}),
        )
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(
        refused["errors"][0]["path"],
        "robustness.parameters[1].upper"
    );
    server.stop().await;
}

#[test]
fn the_validator_rejects_what_the_spec_forbids() {
    let spec = spec();
    let schema = json!({"$ref": "#/components/schemas/CaseSummary"});
    let good = json!({"id": "a", "name": "n", "status": "queued", "progress": 0.0,
        "fidelity": "lumped", "case_hash": "h", "created_at": "2026-01-01T00:00:00.000Z",
        "started_at": null, "finished_at": null, "error": null, "feasible": null, "metrics": null});
    let mut errors = Vec::new();
    validate(&spec, &schema, &good, "$", &mut errors);
    assert!(errors.is_empty(), "{errors:?}");
    for (key, bad) in [
        ("status", json!("done")),
        ("progress", json!(1.5)),
        ("feasible", json!("yes")),
        ("fidelity", json!("cfd")),
    ] {
        let mut v = good.clone();
        v[key] = bad;
        let mut errors = Vec::new();
        validate(&spec, &schema, &v, "$", &mut errors);
        assert!(!errors.is_empty(), "{key} accepted");
    }
    let mut case = reference();
    case["cylinder"]["colour"] = json!("red");
    let mut errors = Vec::new();
    validate(
        &spec,
        &json!({"$ref": "#/components/schemas/Case"}),
        &case,
        "$",
        &mut errors,
    );
    assert_eq!(errors, vec!["$.cylinder.colour: not allowed".to_string()]);
}
