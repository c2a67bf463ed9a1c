//! Queue benchmark: a study's wall time through the real service processes.
//!
//! - **one machine:** one `catapult serve --workers W` (W = `QUEUE_BENCH_THREADS`, default
//!   2) on a SQLite file runs a sweep study of `QUEUE_BENCH_SAMPLES` (default 4000) lumped
//!   designs (examples/study-sweep.json), with `--distribute-studies off` (the local solver
//!   pool) and `on` (batch jobs in the queue): wall time, the server's CPU time, and runs
//!   per CPU second — what the queue's evaluation batches cost over solving in-process;
//! - **1 and 2 workers:** one `serve --workers 0` and 1, then 2, `catapult worker
//!   --workers 1 --distribute-studies on` processes run a sweep of `QUEUE_BENCH_SPREAD`
//!   (default 24) designs that run axisymmetric (2-D) on a coarse grid (a few hundred ms
//!   of solver each, so the evaluations, not the queue, cost the time): wall time, the
//!   workers' CPU time, and the speed-up. On SQLite, and on PostgreSQL too when
//!   `CATAPULT_TEST_PG_URL` names a cluster (each run on a fresh database).
//!
//! `cargo bench --bench queue` (`QUEUE_BENCH_BIN` runs another `catapult` binary, e.g.
//! an older build to compare with; `QUEUE_BENCH_PARTS=sweep` or `spread` runs one part).
//! Wall times on a shared machine vary with its load (the load average is printed); the
//! CPU times are the steadier figure.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A child process; its first stdout line.
struct Proc {
    child: Child,
    first_line: String,
}

impl Proc {
    fn spawn(args: &[&str], database: &str) -> Proc {
        let bin = std::env::var("QUEUE_BENCH_BIN")
            .unwrap_or_else(|_| env!("CARGO_BIN_EXE_catapult").to_string());
        let mut child = Command::new(bin)
            .args(args)
            .args(["--database", database])
            .env_remove("CATAPULT_TOKEN")
            .env("RUST_LOG", "catapult=error")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn catapult");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("read stdout");
        Proc {
            child,
            first_line: line.trim().to_string(),
        }
    }

    /// User + system CPU time so far (Linux `/proc`), in seconds.
    fn cpu_seconds(&self) -> f64 {
        let stat =
            std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).unwrap_or_default();
        // Fields after the parenthesised command: utime and stime are the 12th and 13th.
        let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let ticks: f64 = fields.get(11..13).map_or(0.0, |f| {
            f.iter().filter_map(|v| v.parse::<f64>().ok()).sum()
        });
        // SAFETY: sysconf takes an integer and touches no memory of ours.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
        ticks / hz.max(1.0)
    }

    fn stop(mut self) {
        let _ = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status();
        let _ = self.child.wait();
    }
}

fn sweep(samples: usize, t_end: f64) -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/study-sweep.json");
    let mut study: Value =
        serde_json::from_str(&std::fs::read_to_string(path).expect("examples/study-sweep.json"))
            .expect("study JSON");
    study["samples"] = samples.into();
    study["max_evaluations"] = samples.into();
    study["case"]["solver"]["t_end"] = t_end.into();
    study
}

/// The sweep of `samples` designs run axisymmetric on a coarse grid (6 radial cells of
/// 5 cm, first order, 0.8 s simulated).
fn sweep_2d(samples: usize) -> Value {
    let mut study = sweep(samples, 0.8);
    study["case"]["solver"] = serde_json::json!({
        "fidelity": "axisymmetric",
        "t_end": 0.8,
        "cells_radial": 6,
        "cell_size": 0.05,
        "order": 1
    });
    study
}

/// Submit `study` to `base` and wait for it to succeed; its wall time.
async fn run_study(client: &reqwest::Client, base: &str, study: &Value) -> Duration {
    let t = Instant::now();
    let r = client
        .post(format!("{base}/api/v1/studies"))
        .json(study)
        .send()
        .await
        .expect("submit");
    assert_eq!(r.status(), 202, "{:?}", r.text().await);
    let id = r.json::<Value>().await.expect("JSON")["id"]
        .as_str()
        .expect("id")
        .to_string();
    loop {
        let s: Value = client
            .get(format!("{base}/api/v1/studies/{id}"))
            .send()
            .await
            .expect("get")
            .json()
            .await
            .expect("JSON");
        match s["status"].as_str() {
            Some("succeeded") => return t.elapsed(),
            Some("failed") | Some("cancelled") => panic!("study ended: {s}"),
            _ => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    }
}

/// The server's base URL, once it answers (its store is open and migrated: workers may
/// start on it).
async fn base_of(client: &reqwest::Client, serve: &Proc) -> String {
    let base = serve
        .first_line
        .strip_prefix("catapult listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {:?}", serve.first_line))
        .to_string();
    let health = client.get(format!("{base}/healthz")).send().await;
    assert!(
        health.is_ok_and(|r| r.status().is_success()),
        "the server answers"
    );
    base
}

/// The 1-minute load average (Linux `/proc/loadavg`), as text.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into())
}

/// A fresh database for one run: a SQLite file in `dir`, or a new database on the cluster.
async fn fresh_database(kind: &str, dir: &std::path::Path, n: usize) -> String {
    if kind == "sqlite" {
        return dir
            .join(format!("bench-{n}.db"))
            .to_str()
            .expect("path")
            .into();
    }
    let cluster = std::env::var("CATAPULT_TEST_PG_URL").expect("cluster URL");
    let admin = sqlx::PgPool::connect(&cluster).await.expect("connect");
    let name = format!("catapult_bench_{}", uuid::Uuid::new_v4().simple());
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&admin)
        .await
        .expect("create database");
    admin.close().await;
    let (base, _) = cluster.rsplit_once('/').expect("URL with a database");
    format!("{base}/{name}")
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let client = reqwest::Client::new();
    let dir = tempfile::tempdir().expect("temp dir");

    // One machine: the 4000-sample sweep in one serve process, on each route.
    let samples = env_or("QUEUE_BENCH_SAMPLES", 4000);
    let threads = env_or("QUEUE_BENCH_THREADS", 2).to_string();
    let parts = std::env::var("QUEUE_BENCH_PARTS").unwrap_or_else(|_| "sweep,spread".into());
    let routes = if parts.contains("sweep") {
        vec!["off", "on"]
    } else {
        Vec::new()
    };
    for (n, route) in routes.into_iter().enumerate() {
        let db = fresh_database("sqlite", dir.path(), n).await;
        let serve = Proc::spawn(
            &[
                "serve",
                "--bind",
                "127.0.0.1:0",
                "--workers",
                &threads,
                "--distribute-studies",
                route,
            ],
            &db,
        );
        let base = base_of(&client, &serve).await;
        let cpu0 = serve.cpu_seconds();
        let load = load_average();
        let wall = run_study(&client, &base, &sweep(samples, 0.8)).await;
        let cpu = serve.cpu_seconds() - cpu0;
        println!(
            "sweep study, {samples} lumped designs, one `serve --workers {threads} \
             --distribute-studies {route}` on SQLite: {:.2} s wall, {cpu:.2} s CPU, {:.0} runs \
             per CPU second (load average before: {})",
            wall.as_secs_f64(),
            samples as f64 / cpu.max(1e-9),
            load
        );
        serve.stop();
    }

    // The same study with 1 and 2 worker processes.
    let spread = env_or("QUEUE_BENCH_SPREAD", 32);
    let repeats = env_or("QUEUE_BENCH_REPEATS", 3).max(1);
    let mut stores = vec!["sqlite"];
    if !parts.contains("spread") {
        stores.clear();
    } else if std::env::var("CATAPULT_TEST_PG_URL").is_ok_and(|u| !u.is_empty()) {
        stores.push("postgres");
    }
    for (s, store) in stores.into_iter().enumerate() {
        // Per worker count: wall times, and the busiest worker's CPU time (what the wall
        // time would be with a free core per worker), over interleaved repeats.
        let mut walls: [Vec<f64>; 2] = Default::default();
        let mut busiest: [Vec<f64>; 2] = Default::default();
        for r in 0..repeats {
            for n in [1usize, 2] {
                let db = fresh_database(store, dir.path(), 100 * (s + 1) + 10 * r + n).await;
                let serve = Proc::spawn(&["serve", "--bind", "127.0.0.1:0", "--workers", "0"], &db);
                let base = base_of(&client, &serve).await;
                // Normal priority: SCHED_IDLE solver threads (the default) would get only
                // what the other sessions of a shared machine leave.
                let workers: Vec<Proc> = (0..n)
                    .map(|_| {
                        Proc::spawn(
                            &[
                                "worker",
                                "--workers",
                                "1",
                                "--distribute-studies",
                                "on",
                                "--solver-priority",
                                "normal",
                            ],
                            &db,
                        )
                    })
                    .collect();
                let load = load_average();
                let wall = run_study(&client, &base, &sweep_2d(spread)).await;
                let cpus: Vec<f64> = workers.iter().map(Proc::cpu_seconds).collect();
                let max_cpu = cpus.iter().copied().fold(0.0, f64::max);
                println!(
                    "sweep study, {spread} axisymmetric designs (coarse grid), {store}, {n} \
                     worker process(es) of 1 solver thread: {:.2} s wall, CPU per worker {} s \
                     (load average before: {load})",
                    wall.as_secs_f64(),
                    cpus.iter()
                        .map(|c| format!("{c:.2}"))
                        .collect::<Vec<_>>()
                        .join(" + ")
                );
                walls[n - 1].push(wall.as_secs_f64());
                busiest[n - 1].push(max_cpu);
                workers.into_iter().for_each(Proc::stop);
                serve.stop();
            }
        }
        println!(
            "speed-up with 2 workers on {store}: {:.2}x (median wall time, {repeats} interleaved \
             runs each), {:.2}x (median busiest worker's CPU time)",
            median(&walls[0]) / median(&walls[1]),
            median(&busiest[0]) / median(&busiest[1])
        );
    }
}

/// The median of `v` (not empty).
fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}
