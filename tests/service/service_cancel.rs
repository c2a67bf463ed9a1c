//! Cancellation over loopback: a queued job is cancelled without running; a running job's
//! solver sees its cancel flag and stops, freeing its worker at once; a finished job
//! answers 409.

use crate::support::{reference, slow_case, start};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_reaches_queued_and_running_jobs() {
    let server = start(|c| c.workers = Some(1)).await;
    // `slow_case` takes ≈ 2.3 s of solver time (see its doc); one worker.
    let running = server.submit(&slow_case(0.70)).await;
    let queued = server.submit(&slow_case(0.71)).await;
    server
        .wait_for(
            &format!("/api/v1/cases/{running}"),
            |s| s == "running",
            Duration::from_secs(30),
        )
        .await;

    // Queued → cancelled; it never starts.
    let (code, body) = server
        .post_json(
            &format!("/api/v1/cases/{queued}/cancel"),
            &serde_json::json!({}),
        )
        .await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(body["status"], "cancelled");
    assert!(body["started_at"].is_null());

    // Running → cancelled; the solver stops (its worker takes the next job long before
    // the ≈ 2.3 s the run would need).
    let (code, body) = server
        .post_json(
            &format!("/api/v1/cases/{running}/cancel"),
            &serde_json::json!({}),
        )
        .await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(body["status"], "cancelled");
    let cancelled_at = Instant::now();
    let next = server.submit(&reference()).await;
    let done = server.wait_finished(&next, Duration::from_secs(30)).await;
    assert_eq!(done["status"], "succeeded");
    let freed_after = cancelled_at.elapsed();
    assert!(
        freed_after < Duration::from_millis(1500),
        "worker freed only after {freed_after:?}"
    );

    // Both stay cancelled, with no result; a finished job cannot be cancelled.
    for id in [&running, &queued] {
        let (_, body) = server.get_json(&format!("/api/v1/cases/{id}")).await;
        assert_eq!(body["status"], "cancelled");
        assert!(body["result"].is_null());
        let (code, _) = server.get_json(&format!("/api/v1/cases/{id}/series")).await;
        assert_eq!(code, 404);
    }
    let (code, body) = server
        .post_json(
            &format!("/api/v1/cases/{next}/cancel"),
            &serde_json::json!({}),
        )
        .await;
    assert_eq!(code, 409, "{body}");
    let (code, _) = server
        .post_json("/api/v1/cases/nope/cancel", &serde_json::json!({}))
        .await;
    assert_eq!(code, 404);
    server.stop().await;
}
