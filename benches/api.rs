//! API benchmark: submissions per second, and the latency of reads while every worker
//! is busy. A real server on a loopback port with a real SQLite file in a temp dir.
//!
//! `cargo bench --bench api` (env `API_BENCH_SUBMISSIONS`, default 1000).

use catapult::service::ServiceConfig;
use serde_json::Value;
use std::sync::Arc;
use std::time::{Duration, Instant};

const CONCURRENCY: usize = 32;

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn case(i: usize) -> Value {
    let mut case: Value = serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).unwrap();
    // Distinct hashes (no cache hits), and long enough runs to keep the workers busy.
    case["control"]["braking_length"] = (0.5 + 1e-4 * i as f64).into();
    case["solver"]["t_end"] = 3.0.into();
    case
}

/// Latencies of GETs of each url, interleaved round by round, sorted per url.
async fn read_latencies(
    client: &reqwest::Client,
    urls: &[String],
    rounds: usize,
) -> Vec<Vec<Duration>> {
    let mut out = vec![Vec::with_capacity(rounds); urls.len()];
    for _ in 0..rounds {
        for (url, lat) in urls.iter().zip(out.iter_mut()) {
            let t = Instant::now();
            let r = client.get(url).send().await.unwrap();
            assert!(r.status().is_success(), "{url}: {}", r.status());
            r.bytes().await.unwrap();
            lat.push(t.elapsed());
        }
    }
    out.iter_mut().for_each(|l| l.sort());
    out
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let submissions: usize = std::env::var("API_BENCH_SUBMISSIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("bench.db");
    let mut config = ServiceConfig::with_database(db.to_str().unwrap());
    config.max_queue = 1_000_000;
    config.token = None;
    let workers = config.worker_count();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(catapult::http::serve(config, listener, async {
        let _ = stopped.await;
    }));
    let client = reqwest::Client::new();
    while client.get(format!("{base}/healthz")).send().await.is_err() {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    // Submissions per second: CONCURRENCY clients posting distinct cases.
    let next = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let t = Instant::now();
    let clients: Vec<_> = (0..CONCURRENCY)
        .map(|_| {
            let (client, base, next) = (client.clone(), base.clone(), next.clone());
            tokio::spawn(async move {
                let mut ids = Vec::new();
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= submissions {
                        return ids;
                    }
                    let r = client
                        .post(format!("{base}/api/v1/cases"))
                        .json(&case(i))
                        .send()
                        .await
                        .unwrap();
                    assert_eq!(r.status(), 202);
                    ids.push(
                        r.json::<Value>().await.unwrap()["id"]
                            .as_str()
                            .unwrap()
                            .to_string(),
                    );
                }
            })
        })
        .collect();
    let mut ids = Vec::new();
    for c in clients {
        ids.extend(c.await.unwrap());
    }
    let elapsed = t.elapsed();
    println!(
        "api/submit: {submissions} submissions in {:.3} s = {:.0} submissions/s ({CONCURRENCY} concurrent clients)",
        elapsed.as_secs_f64(),
        submissions as f64 / elapsed.as_secs_f64()
    );

    // Reads while the workers are saturated (the queue holds all of the above).
    let health: Value = client
        .get(format!("{base}/healthz"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    println!(
        "api/reads: while {} running on {workers} workers, {} queued",
        health["running"], health["queued"]
    );
    let labels = [
        "GET /api/v1/cases/{id}",
        "GET /api/v1/cases?limit=50",
        "GET /healthz",
    ];
    let urls = [
        format!("{base}/api/v1/cases/{}", ids[ids.len() / 2]),
        format!("{base}/api/v1/cases?limit=50"),
        format!("{base}/healthz"),
    ];
    let latencies = read_latencies(&client, &urls, 500).await;
    for (label, lat) in labels.iter().zip(latencies) {
        println!(
            "api/read {label}: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} requests)",
            percentile(&lat, 0.5).as_secs_f64() * 1e3,
            percentile(&lat, 0.99).as_secs_f64() * 1e3,
            lat.last().unwrap().as_secs_f64() * 1e3,
            lat.len()
        );
    }
    let _ = stop.send(());
    server.await.unwrap().unwrap();
}
