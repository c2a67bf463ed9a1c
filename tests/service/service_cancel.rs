//! Jobs that end early, in process with a watched solver: a queued job is cancelled
//! without ever reaching the solver; a running job's solver sees its cancel flag and
//! stops (the solver says so, not a clock); a finished job answers 409. A job whose solver
//! fails or panics ends `failed` with its reason, and the worker goes on to the next job.

use crate::support::{app_with, named, reference, slow_case, Api, RunEnd, Watched};
use serde_json::json;
use std::time::{Duration, Instant};

const RUN: Duration = Duration::from_secs(60);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_reaches_queued_and_running_jobs() {
    let solver = Watched::default();
    let server = app_with(|c| c.workers = Some(1), solver.solver()).await;
    // `slow_case` takes ≈ 2.3 s of solver time (see its doc); one worker.
    let running = server.submit(&named("running", slow_case(0.70))).await;
    let queued = server.submit(&named("queued", slow_case(0.71))).await;
    // In the solver: it has reported progress.
    let deadline = Instant::now() + RUN;
    loop {
        let (_, body) = server.get_json(&format!("/api/v1/cases/{running}")).await;
        if body["status"] == "running" && body["progress"].as_f64() > Some(0.0) {
            break;
        }
        assert!(Instant::now() < deadline, "never ran: {body}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }

    // Queued → cancelled; it never starts.
    let (code, body) = server
        .post_json(&format!("/api/v1/cases/{queued}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(body["status"], "cancelled");
    assert!(body["started_at"].is_null());

    // Running → cancelled; its solver run ends as cancelled (not solved).
    let (code, body) = server
        .post_json(&format!("/api/v1/cases/{running}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(body["status"], "cancelled");
    let deadline = Instant::now() + RUN;
    while solver.count() == 0 {
        assert!(Instant::now() < deadline, "the cancelled run never ended");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(
        solver.ends(),
        vec![("running".to_string(), RunEnd::Cancelled)]
    );
    // The worker is free: the next job runs and succeeds.
    let next = server.submit(&named("next", reference())).await;
    let done = server.wait_finished(&next, RUN).await;
    assert_eq!(done["status"], "succeeded");
    let names: Vec<String> = solver.ends().into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, ["running", "next"], "the queued job never ran");

    // Both stay cancelled, with no result; a finished job cannot be cancelled.
    for id in [&running, &queued] {
        let (_, body) = server.get_json(&format!("/api/v1/cases/{id}")).await;
        assert_eq!(body["status"], "cancelled");
        assert_eq!(body["error"], "cancelled by request");
        assert!(body["result"].is_null());
        let (code, _) = server.get_json(&format!("/api/v1/cases/{id}/series")).await;
        assert_eq!(code, 404);
    }
    let (code, body) = server
        .post_json(&format!("/api/v1/cases/{next}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 409, "{body}");
    let (code, _) = server
        .post_json("/api/v1/cases/nope/cancel", &json!({}))
        .await;
    assert_eq!(code, 404);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failing_or_panicking_solver_fails_the_job_and_the_worker_goes_on() {
    let solver = Watched::default();
    // One worker, and a step budget the reference case (≈ 1 800 steps at t_end = 0.5 s,
    // far more at 10 s) cannot meet at 10 s simulated.
    let server = app_with(
        |c| {
            c.workers = Some(1);
            c.max_steps = 2_000;
        },
        solver.solver(),
    )
    .await;
    let over = server.submit(&named("over budget", slow_case(0.9))).await;
    let panics = server.submit(&named("panic", reference())).await;
    let fine = server.submit(&named("fine", with_short_end())).await;

    let failed = server.wait_finished(&over, RUN).await;
    assert_eq!(failed["status"], "failed", "{failed}");
    let reason = failed["error"].as_str().expect("a reason");
    assert!(reason.contains("step"), "the solver's reason: {reason}");
    let panicked = server.wait_finished(&panics, RUN).await;
    assert_eq!(panicked["status"], "failed", "{panicked}");
    assert_eq!(
        panicked["error"],
        "solver panicked: the test's solver panics on `panic`"
    );
    // The same (only) worker went on to the next job.
    let done = server.wait_finished(&fine, RUN).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let ends = solver.ends();
    assert_eq!(ends.len(), 2, "{ends:?}");
    assert!(matches!(&ends[0], (n, RunEnd::Failed(why)) if n == "over budget" && why == reason));
    assert_eq!(ends[1], ("fine".to_string(), RunEnd::Solved));
    server.stop().await;
}

/// The reference case, shortened to 0.2 s simulated (within the small step budget).
fn with_short_end() -> serde_json::Value {
    let mut case = reference();
    case["solver"]["t_end"] = 0.2.into();
    case
}
