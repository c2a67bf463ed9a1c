//! 200 concurrent submissions of distinct cases over loopback: every one finishes, none
//! is lost or duplicated, while `/healthz` keeps answering fast: 95% of repeated probes
//! during the load under 50 ms and none over 250 ms. (Not the worst under 50 ms: on the
//! shared 2-vCPU VM a scheduler hiccup held one probe of 90 for 58 ms once, with the rest
//! far below.)

use crate::support::{start, with_braking_length, Api};
use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SUBMISSIONS: usize = 200;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_hundred_concurrent_submissions_all_finish_while_health_is_fast() {
    let server = Arc::new(start(|c| c.max_queue = 10_000).await);
    let loading = Arc::new(AtomicBool::new(true));
    let probe = {
        let (server, loading) = (server.clone(), loading.clone());
        tokio::spawn(async move {
            let mut latencies = Vec::new();
            while loading.load(Ordering::Relaxed) {
                let t = Instant::now();
                let r = server
                    .client
                    .get(server.url("/healthz"))
                    .send()
                    .await
                    .unwrap();
                assert_eq!(r.status(), 200);
                r.bytes().await.unwrap();
                latencies.push(t.elapsed());
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            latencies
        })
    };
    // Distinct braking lengths: distinct hashes, so the cache does not short-circuit.
    let submits: Vec<_> = (0..SUBMISSIONS)
        .map(|i| {
            let server = server.clone();
            tokio::spawn(async move {
                server
                    .submit(&with_braking_length(0.5 + 0.002 * i as f64))
                    .await
            })
        })
        .collect();
    let mut ids = Vec::new();
    for s in submits {
        ids.push(s.await.unwrap());
    }
    let unique: HashSet<&String> = ids.iter().collect();
    assert_eq!(unique.len(), SUBMISSIONS, "duplicate ids");
    for id in &ids {
        let done = server.wait_finished(id, Duration::from_secs(300)).await;
        assert_eq!(done["status"], "succeeded", "{done}");
    }
    loading.store(false, Ordering::Relaxed);
    let mut latencies = probe.await.unwrap();
    latencies.sort();
    let probes = latencies.len();
    assert!(probes >= 5, "too few probes ({probes})");
    let p95 = latencies[(probes * 95).div_ceil(100) - 1];
    let worst = latencies[probes - 1];
    println!("healthz over {probes} probes during the load: p95 {p95:?}, worst {worst:?}");
    assert!(p95 < Duration::from_millis(50), "healthz p95 {p95:?}");
    assert!(
        worst < Duration::from_millis(250),
        "healthz worst {worst:?}"
    );

    // Nothing lost or duplicated in the store: exactly these ids, all succeeded.
    let (_, page) = server.get_json("/api/v1/cases?limit=500").await;
    assert_eq!(page["total"], SUBMISSIONS);
    let listed: HashSet<String> = page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(listed, ids.iter().cloned().collect());
    assert_eq!(
        server.case_total(Some("succeeded")).await,
        SUBMISSIONS as i64
    );
    let hashes: HashSet<String> = page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["case_hash"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(hashes.len(), SUBMISSIONS);
    match Arc::try_unwrap(server) {
        Ok(server) => server.stop().await,
        Err(_) => panic!("server still shared"),
    }
}
