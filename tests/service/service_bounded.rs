//! Issue 18: no valid document can crash, stall or flood the service. Each finding gets
//! a document of its own: a 422 naming the field, or a run that fails in bounded time
//! with a reason naming the limit, while the server stays up, its RSS stays under a bound,
//! and the job beside it succeeds. Also: storage bounds, honest verdicts, and a
//! property-based test over the case document. The HTTP edge is `service_edge`.

use crate::support::{app, reference, start, Api};
use catapult::case::{Budget, Case, CaseError};
use catapult::solver::{self, RunBudget, RunHooks, SolverError};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// The RSS bound the service must stay under (bytes).
pub(crate) const RSS_BOUND: u64 = 1 << 30;

/// Resident set of this process (the in-process server's), from /proc/self/status.
pub(crate) fn rss_bytes(pid: Option<u32>) -> u64 {
    let path = match pid {
        Some(p) => format!("/proc/{p}/status"),
        None => "/proc/self/status".into(),
    };
    let status = std::fs::read_to_string(path).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

fn set(case: &mut Value, path: &str, value: Value) {
    let mut slot = case;
    for part in path.split('.') {
        slot = &mut slot[part];
    }
    *slot = value;
}

pub(crate) fn with(changes: &[(&str, Value)]) -> Value {
    let mut case = reference();
    for (path, value) in changes {
        set(&mut case, path, value.clone());
    }
    case
}

/// POST a document; (status, body) with the paths of a 422's errors.
pub(crate) async fn post(server: &impl Api, path: &str, body: &Value) -> (u16, Value, Vec<String>) {
    let (status, body) = server.post_json(path, body).await;
    let paths = body["errors"]
        .as_array()
        .map(|list| {
            list.iter()
                .filter_map(|e| e["path"].as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    (status, body, paths)
}

/// Findings answered at submission: each document gets a 422 naming its field.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_budget_and_inconsistent_documents_get_422_naming_the_field() {
    let server = app(|_| {}).await;
    let axisym = |extra: &[(&str, Value)]| {
        let mut changes = vec![("solver.fidelity", json!("axisymmetric"))];
        changes.extend_from_slice(extra);
        with(&changes)
    };
    let cases: Vec<(&str, Value, &str)> = vec![
        // A relief valve wider than the whole bore (the cover is π·0.16² m²).
        (
            "valve larger than its cover",
            with(&[("valves.rv2.diameter", json!(0.7))]),
            "valves.rv2.diameter",
        ),
        (
            "ISO 6358 valve larger than its cover",
            with(&[(
                "valves.supply",
                json!({"sonic_conductance": 1e-3, "critical_ratio": 0.3,
                       "delay": 0.015, "stroke_time": 0.005, "port_radius": 0.1}),
            )]),
            "valves.supply.sonic_conductance",
        ),
        // The work estimate overflows: a non-finite estimate is over budget.
        (
            "vanishing Courant number",
            axisym(&[("solver.cfl", json!(1e-200))]),
            "solver",
        ),
        (
            "frames × cells",
            axisym(&[
                ("solver.t_end", json!(2e-4)),
                ("solver.cell_size", json!(2e-4)),
                ("solver.frames", json!(1500)),
            ]),
            "solver.frames",
        ),
        (
            "axisymmetric without a drive dead volume",
            axisym(&[("cylinder.dead_volume_drive", json!(0.0))]),
            "cylinder.dead_volume_drive",
        ),
        (
            "axisymmetric without a cushion dead volume",
            axisym(&[("cylinder.dead_volume_cushion", json!(0.0))]),
            "cylinder.dead_volume_cushion",
        ),
        (
            "axisymmetric with wall heat transfer",
            axisym(&[("cylinder.heat_transfer_coefficient", json!(50.0))]),
            "cylinder.heat_transfer_coefficient",
        ),
        (
            "a series past max_series_samples",
            with(&[
                ("solver.t_end", json!(9.0)),
                ("solver.series_interval", json!(3e-5)),
            ]),
            "solver.series_interval",
        ),
        (
            "a name of 300 characters",
            with(&[("name", json!("n".repeat(300)))]),
            "name",
        ),
    ];
    for (what, case, field) in cases {
        let (status, body, paths) = post(&server, "/api/v1/cases", &case).await;
        assert_eq!(status, 422, "{what}: {body}");
        assert!(
            paths.iter().any(|p| p == field),
            "{what}: {field} not in {paths:?}"
        );
    }

    // Studies: the verification grid and the variables' whole range pass the same checks.
    let study = |variables: Value, verify: Option<&str>| {
        let mut s = json!({
            "name": "bounded",
            "case": reference(),
            "variables": variables,
            "objective": {"metric": "uav_exit_speed", "sense": "maximize"},
            "method": "sweep", "samples": 4, "max_evaluations": 4
        });
        if let Some(f) = verify {
            s["verify_fidelity"] = json!(f);
        }
        s
    };
    // The reference case verified with 0.1 mm cells would need about 280 000 cells
    // (max_cells = 200 000): the verification is refused at submission.
    let mut fine = study(
        json!([{"path": "control.braking_length", "lower": 0.6, "upper": 0.9}]),
        Some("axisymmetric"),
    );
    fine["case"]["solver"]["cell_size"] = json!(1e-4);
    let (status, body, paths) = post(&server, "/api/v1/studies", &fine).await;
    assert_eq!(status, 422, "{body}");
    assert!(paths.iter().any(|p| p == "verify_fidelity"), "{paths:?}");
    // Each bound alone is valid for a valve on a bigger bore; the corner of both is not.
    let mut wide = study(
        json!([
            {"path": "valves.rv1.diameter", "lower": 0.02, "upper": 0.28},
            {"path": "cylinder.rod_diameter", "lower": 0.05, "upper": 0.2}
        ]),
        None,
    );
    wide["case"]["valves"]["rv1"]["diameter"] = json!(0.03);
    let (status, body, paths) = post(&server, "/api/v1/studies", &wide).await;
    assert_eq!(status, 422, "{body}");
    assert!(paths.iter().any(|p| p == "variables"), "{paths:?}: {body}");
    assert!(body.to_string().contains("corner"), "{body}");
    // The same study over a range whose corners are valid is accepted.
    let ok = study(
        json!([{"path": "valves.rv1.diameter", "lower": 0.02, "upper": 0.05}]),
        None,
    );
    let (status, body, _) = post(&server, "/api/v1/studies", &ok).await;
    assert_eq!(status, 202, "{body}");
    server.stop().await;
}

/// Findings that only show while running: each fails within 10 s past its budget with a
/// reason naming the limit; the server stays up under the RSS bound and the case beside
/// them succeeds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn runs_past_their_budget_fail_in_bounded_time_and_the_neighbour_succeeds() {
    let budget_s = 3.0;
    let server = start(|c| {
        c.workers = Some(2);
        c.max_run_seconds = budget_s;
    })
    .await;
    let peak = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(rss_bytes(None)));
    let watch = {
        let peak = peak.clone();
        tokio::spawn(async move {
            loop {
                peak.fetch_max(rss_bytes(None), std::sync::atomic::Ordering::Relaxed);
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
    };
    let runaway: Vec<(&str, Value, &[&str])> = vec![
        // Seal friction regularised to nothing: event rows pile up (memory before).
        (
            "friction velocity",
            with(&[("mechanics.friction_velocity", json!(3e-14))]),
            &[
                "max_series_samples",
                "max_events",
                "max_steps",
                "max_wall_seconds",
            ],
        ),
        // A stiff gas: millions of steps.
        (
            "stiff gas",
            with(&[("gas.gamma", json!(3e5))]),
            &["max_steps", "max_wall_seconds"],
        ),
    ];
    let started = Instant::now();
    let mut ids = Vec::new();
    for (what, case, _) in &runaway {
        let (status, body) = server.post_json("/api/v1/cases", case).await;
        assert_eq!(status, 202, "{what}: {body}");
        ids.push(body["id"].as_str().unwrap().to_string());
    }
    let neighbour = server
        .submit(&with(&[("control.braking_length", json!(0.77))]))
        .await;
    for ((what, _, limits), id) in runaway.iter().zip(&ids) {
        let done = server
            .wait_finished(id, Duration::from_secs_f64(2.0 * budget_s + 10.0 + 10.0))
            .await;
        // The regularised friction no longer piles up event rows (they are capped), so
        // that run may finish inside its budget; what it must not do is outgrow the RSS
        // bound or the time bound (both checked below). A run that does not finish must
        // fail naming a limit.
        if *what == "friction velocity" && done["status"] == "succeeded" {
            continue;
        }
        assert_eq!(done["status"], "failed", "{what}: {done}");
        let error = done["error"].as_str().unwrap_or("");
        assert!(
            limits.iter().any(|l| error.contains(l)),
            "{what}: reason {error:?} names none of {limits:?}"
        );
    }
    // Two runs on two workers, one after the other at worst: each within 10 s past the
    // wall-clock budget.
    assert!(
        started.elapsed() < Duration::from_secs_f64(2.0 * (budget_s + 10.0)),
        "took {:?}",
        started.elapsed()
    );
    let done = server
        .wait_finished(&neighbour, Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let (code, _) = server.get_json("/healthz").await;
    assert_eq!(code, 200);
    watch.abort();
    let peak = peak.load(std::sync::atomic::Ordering::Relaxed);
    assert!(peak < RSS_BOUND, "peak RSS {peak} bytes");
    eprintln!("peak RSS {:.0} MB", peak as f64 / 1e6);
    server.stop().await;
}

/// A design that never launches is infeasible, whatever its other constraints say.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_with_no_launch_is_infeasible() {
    let server = app(|_| {}).await;
    let id = server
        .submit(&with(&[("valves.supply.diameter", json!(3e-6))]))
        .await;
    let done = server.wait_finished(&id, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["result"]["metrics"]["uav_exit_speed"], Value::Null);
    assert_eq!(done["feasible"], false, "{done}");
    assert_eq!(done["result"]["feasible"], false);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn new_records_are_bounded_and_a_storage_error_fails_the_job() {
    let server = app(|c| c.max_new_per_hour = 3).await;
    // The same physics under new names: each a record, each counted.
    for i in 0..3 {
        let case = with(&[("name", json!(format!("copy {i}")))]);
        let (status, body) = server.post_json("/api/v1/cases", &case).await;
        assert_eq!(status, 202, "{body}");
    }
    let (status, body) = server
        .post_json("/api/v1/cases", &with(&[("name", json!("copy 4"))]))
        .await;
    assert_eq!(status, 429, "{body}");
    assert_eq!(server.case_total(None).await, 3);
    server.stop().await;

    // A store that refuses results: the job fails with the storage error, once.
    let server = start(|_| {}).await;
    let url = format!("sqlite://{}", server.database.display());
    let db = sqlx::SqlitePool::connect(&url).await.unwrap();
    sqlx::query(
        "CREATE TRIGGER refuse_results BEFORE INSERT ON results
         BEGIN SELECT RAISE(ABORT, 'no room for results (test)'); END",
    )
    .execute(&db)
    .await
    .unwrap();
    let id = server
        .submit(&with(&[("control.braking_length", json!(0.81))]))
        .await;
    let done = server.wait_finished(&id, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap_or("");
    assert!(error.contains("no room for results (test)"), "{error}");
    let attempts: i64 = sqlx::query_scalar("SELECT attempts FROM jobs WHERE id = ?1")
        .bind(&id)
        .fetch_one(&db)
        .await
        .unwrap();
    assert_eq!(attempts, 1, "run once, not again and again");
    db.close().await;
    server.stop().await;
}

fn sweep_study(samples: usize, case: Value) -> Value {
    crate::support::sweep_study("verdicts", case, samples)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn study_verdicts_do_not_lie() {
    // Every evaluation over its step budget: the study fails, naming the reason.
    let server = app(|c| c.max_steps = 40).await;
    let (status, body) = server
        .post_json("/api/v1/studies", &sweep_study(5, reference()))
        .await;
    assert_eq!(status, 202, "{body}");
    let path = format!("/api/v1/studies/{}", body["id"].as_str().unwrap());
    let done = server
        .wait_for(
            &path,
            |s| matches!(s, "succeeded" | "failed" | "cancelled"),
            Duration::from_secs(60),
        )
        .await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap_or("");
    assert!(error.contains("every evaluation failed"), "{error}");
    assert!(error.contains("max_steps"), "{error}");
    server.stop().await;

    // A cancelled study adds no evaluations after the cancel.
    let server = app(|_| {}).await;
    let mut slow = reference();
    slow["solver"]["t_end"] = json!(2.0);
    let (_, body) = server
        .post_json("/api/v1/studies", &sweep_study(400, slow))
        .await;
    let path = format!("/api/v1/studies/{}", body["id"].as_str().unwrap());
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, s) = server.get_json(&path).await;
        if s["evaluations"].as_i64().unwrap_or(0) >= 4 {
            break;
        }
        assert!(Instant::now() < deadline, "no evaluations: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (code, cancelled) = server
        .post_json(&format!("{path}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 200, "{cancelled}");
    let at_cancel = cancelled["evaluations"].as_i64().unwrap();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let (_, later) = server.get_json(&path).await;
    assert_eq!(later["status"], "cancelled");
    assert_eq!(later["evaluations"].as_i64().unwrap(), at_cancel, "{later}");
    server.stop().await;
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// A budget small enough that every run of the property ends fast.
    fn budget() -> Budget {
        Budget {
            run: RunBudget {
                max_steps: 200_000,
                max_wall_seconds: 2.0,
                ..RunBudget::default()
            },
            ..Budget::default()
        }
    }

    /// A factor: half the time within ×0.5–2 (mostly valid, so the run happens), else
    /// over six decades, negative or zero (around and past the validation ranges).
    fn factor() -> impl Strategy<Value = f64> {
        prop_oneof![
            5 => 0.5f64..2.0,
            3 => (-3.0f64..3.0).prop_map(|e| 10f64.powf(e)),
            1 => (-3.0f64..3.0).prop_map(|e| -(10f64.powf(e))),
            1 => Just(0.0),
        ]
    }

    const FIELDS: [(&str, f64); 16] = [
        ("gas.gamma", 1.4),
        ("cylinder.bore", 0.32),
        ("cylinder.stroke", 1.39),
        ("cylinder.dead_volume_drive", 0.0015),
        ("receiver.pressure", 1e6),
        ("receiver.volume", 0.4),
        ("mechanics.piston_mass", 25.0),
        ("mechanics.uav_mass", 45.0),
        ("mechanics.friction_velocity", 0.01),
        ("mechanics.end_stop.stiffness", 2e8),
        ("valves.supply.diameter", 0.05),
        ("valves.rv1.diameter", 0.03),
        ("valves.rv2.delay", 0.015),
        ("control.braking_length", 0.72),
        ("solver.t_end", 0.8),
        ("solver.rtol", 1e-8),
    ];

    proptest! {
        #![proptest_config(ProptestConfig { cases: 40, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn every_document_is_refused_or_finishes_within_its_budget(
            picks in proptest::collection::vec(0..FIELDS.len(), 1..4),
            values in proptest::collection::vec(factor(), 3),
        ) {
            let mut doc = reference();
            for (i, scale) in picks.iter().zip(&values) {
                let (path, centre) = FIELDS[*i];
                set(&mut doc, path, json!(centre * scale));
            }
            let budget = budget();
            match Case::from_value(doc.clone(), &budget) {
                Err(CaseError::Invalid(errors)) => {
                    prop_assert!(!errors.0.is_empty());
                    prop_assert!(errors.0.iter().all(|e| !e.message.is_empty()));
                }
                Err(CaseError::Syntax(s)) => prop_assert!(false, "syntax error on a value: {s}"),
                Ok(case) => {
                    let started = Instant::now();
                    let hooks = RunHooks { budget: Some(&budget.run), ..Default::default() };
                    // A panic here fails the property.
                    let outcome = solver::run(&case, &hooks);
                    let took = started.elapsed();
                    prop_assert!(
                        took < Duration::from_secs_f64(budget.run.max_wall_seconds + 10.0),
                        "{took:?} for {doc}"
                    );
                    if let Err(e) = outcome {
                        prop_assert!(!matches!(e, SolverError::Cancelled { .. }), "{e}");
                    }
                }
            }
        }
    }
}
