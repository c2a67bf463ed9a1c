//! API benchmark on a real server over a loopback port, on SQLite (a file in a temp dir,
//! the default) or PostgreSQL (`--database postgres://…`: a fresh database is created on
//! that server for the run and dropped after it).
//!
//! - default part: submissions per second (32 concurrent clients), then the latency of
//!   reads while every worker is busy, with what the reads waited on: the run-queue wait
//!   of each group of the process's threads (`/proc/self/task/*/schedstat`), the lateness
//!   of a 1 ms timer on the async runtime, and the same reads straight from the store
//!   (no HTTP) on a pool of the bench's own;
//! - `--claims`: claims per second of the queue (no solving): N jobs queued, then claimed
//!   and finished by K concurrent claimers, each on a pool of its own (as a worker
//!   process would be).
//!
//! - `--wakeup`: how soon an idle worker claims a job another process queued (on
//!   PostgreSQL it is told by `NOTIFY`; on SQLite it polls every 0.5 s).
//! - `--study FILE`: one study (e.g. `examples/study-robust.json`) posted to the real
//!   server: the wall time to its end, its evaluations and solver runs, and what the
//!   store holds after it (the SQLite file's bytes, or the PostgreSQL database's size).
//!
//! `cargo bench --bench api [-- --database URL] [--solver-priority idle|low|normal]
//! [--submissions N] [--rounds N]`; `cargo bench --bench api -- --claims [--database URL]
//! [--jobs N] [--claimers 1,2,4,8]`. `API_BENCH_SUBMISSIONS` sets the default of
//! `--submissions`.

use catapult::service::{ServiceConfig, SolverPriority};
use catapult::store::{CasePayload, Dialect, JobKind, JobStatus, NewJob, NewPayload, Store};
use catapult::store::{ResultPart, Suspects};
use clap::Parser;
use serde_json::Value;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

const CONCURRENCY: usize = 32;

#[derive(Debug, Parser)]
struct Args {
    /// The store: a PostgreSQL server URL (a fresh database is made on it), or none for
    /// a SQLite file in a temp dir.
    #[arg(long)]
    database: Option<String>,
    /// Measure claims per second of the queue instead of the API.
    #[arg(long)]
    claims: bool,
    /// Cases submitted before the reads.
    #[arg(long, env = "API_BENCH_SUBMISSIONS", default_value_t = 1000)]
    submissions: usize,
    /// Rounds of reads (each round reads every url once).
    #[arg(long, default_value_t = 500)]
    rounds: usize,
    /// Scheduling of the server's solver threads.
    #[arg(long, value_enum, default_value_t = SolverPriority::Idle)]
    solver_priority: SolverPriority,
    /// Measure how soon an idle worker claims a job queued by another process.
    #[arg(long)]
    wakeup: bool,
    /// Jobs queued one at a time by the wake-up part.
    #[arg(long, default_value_t = 20)]
    wakeups: usize,
    /// Jobs queued for each run of the claims part.
    #[arg(long, default_value_t = 2000)]
    jobs: usize,
    /// Concurrent claimers, one run each.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8")]
    claimers: Vec<usize>,
    /// Post this study (a JSON file) and report its wall time and the store's size.
    #[arg(long)]
    study: Option<std::path::PathBuf>,
    /// Keep the database (PostgreSQL) after the run and print its URL, to inspect it.
    #[arg(long)]
    keep: bool,
    // `cargo bench` passes `--bench`.
    #[arg(long, hide = true)]
    bench: bool,
}

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// `p50 …, p99 …, max …` of sorted latencies.
fn spread(sorted: &[Duration]) -> String {
    format!(
        "p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} samples)",
        ms(percentile(sorted, 0.5)),
        ms(percentile(sorted, 0.99)),
        ms(*sorted.last().unwrap()),
        sorted.len()
    )
}

/// GET `url` and its JSON body.
async fn get_json(client: &reqwest::Client, url: &str) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

/// A queued case job with its own hash (nothing stored for it) and a document that is
/// no case: a worker claims it and fails it at once.
fn queued_job(id: String) -> NewJob {
    NewJob {
        name: id.clone(),
        document: "{}".into(),
        payload: NewPayload::Case {
            case_hash: format!("hash-{id}"),
            fidelity: "lumped".into(),
        },
        id,
    }
}

fn case(i: usize) -> Value {
    let mut case: Value = serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).unwrap();
    // Distinct hashes (no cache hits), and long enough runs to keep the workers busy.
    case["control"]["braking_length"] = (0.5 + 1e-4 * i as f64).into();
    case["solver"]["t_end"] = 3.0.into();
    case
}

/// The real server on a loopback port, answering `/healthz`.
struct Server {
    base: String,
    client: reqwest::Client,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<Result<(), catapult::service::ServiceError>>,
}

impl Server {
    async fn start(config: ServiceConfig) -> Server {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(catapult::http::serve(config, listener, async {
            let _ = stopped.await;
        }));
        let client = reqwest::Client::new();
        while client.get(format!("{base}/healthz")).send().await.is_err() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        Server {
            base,
            client,
            stop,
            task,
        }
    }

    async fn stop(self) {
        let _ = self.stop.send(());
        self.task.await.unwrap().unwrap();
    }
}

/// A throw-away database for the run: a fresh one on a PostgreSQL server (dropped by
/// [`Database::drop_it`]), or a SQLite file in a temp dir.
struct Database {
    url: String,
    admin: Option<(String, String)>,
    _dir: tempfile::TempDir,
}

impl Database {
    async fn new(server: Option<&str>) -> Database {
        let dir = tempfile::tempdir().unwrap();
        match server {
            Some(server) if Dialect::of_location(server) == Dialect::Postgres => {
                let name = format!("catapult_bench_{}", uuid::Uuid::new_v4().simple());
                let admin = sqlx::PgPool::connect(server)
                    .await
                    .expect("connect to PostgreSQL");
                sqlx::query(&format!("CREATE DATABASE {name}"))
                    .execute(&admin)
                    .await
                    .expect("create the bench database");
                admin.close().await;
                find_postmaster(server).await;
                let (base, _) = server
                    .rsplit_once('/')
                    .expect("postgres://user@host:port/db");
                Database {
                    url: format!("{base}/{name}"),
                    admin: Some((server.to_string(), name)),
                    _dir: dir,
                }
            }
            Some(file) => Database {
                url: file.to_string(),
                admin: None,
                _dir: dir,
            },
            None => Database {
                url: dir.path().join("bench.db").to_str().unwrap().to_string(),
                admin: None,
                _dir: dir,
            },
        }
    }

    fn label(&self) -> &'static str {
        match Dialect::of_location(&self.url) {
            Dialect::Sqlite => "sqlite",
            Dialect::Postgres => "postgres",
        }
    }

    /// Bytes the store holds: the SQLite file with its WAL, or the PostgreSQL database.
    async fn size(&self) -> u64 {
        if self.admin.is_some() {
            let pool = sqlx::PgPool::connect(&self.url).await.unwrap();
            let n: i64 = sqlx::query_scalar("SELECT pg_database_size(current_database())")
                .fetch_one(&pool)
                .await
                .unwrap();
            pool.close().await;
            return n as u64;
        }
        ["", "-wal"]
            .iter()
            .filter_map(|suffix| std::fs::metadata(format!("{}{suffix}", self.url)).ok())
            .map(|m| m.len())
            .sum()
    }

    async fn drop_it(self, keep: bool) {
        if keep {
            println!("kept: {}", self.url);
            let _ = self._dir.keep();
            return;
        }
        if let Some((server, name)) = &self.admin {
            let admin = sqlx::PgPool::connect(server).await.unwrap();
            sqlx::query(&format!("DROP DATABASE {name} WITH (FORCE)"))
                .execute(&admin)
                .await
                .unwrap();
        }
    }
}

/// The PostgreSQL server's postmaster, when it runs on this machine (its processes are
/// measured with ours).
static POSTMASTER: std::sync::OnceLock<u32> = std::sync::OnceLock::new();

/// The pid of the postmaster serving `url`, if it runs here.
async fn find_postmaster(url: &str) {
    let Ok(pool) = sqlx::PgPool::connect(url).await else {
        return;
    };
    let backend: Option<i32> = sqlx::query_scalar("SELECT pg_backend_pid()")
        .fetch_one(&pool)
        .await
        .ok();
    if let Some(stat) =
        backend.and_then(|b| std::fs::read_to_string(format!("/proc/{b}/stat")).ok())
    {
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, r)| r.split_whitespace().nth(1))
            .and_then(|x| x.parse().ok());
        if let Some(ppid) = ppid {
            let _ = POSTMASTER.set(ppid);
        }
    }
    pool.close().await;
}

/// Run-queue wait (ns), run time (ns) and time slices of each thread of this process, by
/// thread name with its number stripped (`solver-`, `tokio-runtime-w`, `sqlx-sqlite-wor`).
///
/// The processes of a PostgreSQL server on this machine count too, as `postgres (server)`.
fn schedstat() -> BTreeMap<String, [u64; 3]> {
    let mut groups = BTreeMap::new();
    let mut paths: Vec<std::path::PathBuf> = std::fs::read_dir("/proc/self/task")
        .map(|d| d.flatten().map(|t| t.path()).collect())
        .unwrap_or_default();
    if let (Some(postmaster), Ok(procs)) = (POSTMASTER.get(), std::fs::read_dir("/proc")) {
        for p in procs.flatten() {
            let stat = std::fs::read_to_string(p.path().join("stat")).unwrap_or_default();
            // `pid (comm) state ppid …`: the server's processes are the postmaster's children.
            let mut after = stat
                .rsplit_once(')')
                .map_or("", |(_, r)| r)
                .split_whitespace();
            let ppid = after.nth(1).and_then(|x| x.parse::<u32>().ok());
            let pid = p.file_name().to_str().and_then(|x| x.parse::<u32>().ok());
            if ppid == Some(*postmaster) || pid == Some(*postmaster) {
                paths.push(p.path());
            }
        }
    }
    for path in paths {
        let (Ok(comm), Ok(stat)) = (
            std::fs::read_to_string(path.join("comm")),
            std::fs::read_to_string(path.join("schedstat")),
        ) else {
            continue;
        };
        let name = match comm.trim() {
            "postgres" => "postgres (server)".to_string(),
            comm => comm
                .trim_end_matches(|c: char| c.is_ascii_digit())
                .to_string(),
        };
        let v: Vec<u64> = stat
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if let [run, wait, slices] = v[..] {
            let g: &mut [u64; 3] = groups.entry(name).or_default();
            g[0] += wait;
            g[1] += run;
            g[2] += slices;
        }
    }
    groups
}

fn print_schedstat(before: &BTreeMap<String, [u64; 3]>, after: &BTreeMap<String, [u64; 3]>) {
    for (name, a) in after {
        let b = before.get(name).copied().unwrap_or_default();
        let (wait, run, slices) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        if slices == 0 {
            continue;
        }
        println!(
            "api/sched {name:<16} ran {:>8.1} ms, waited for a core {:>8.1} ms over {:>6} slices \
             ({:.3} ms a slice)",
            run as f64 / 1e6,
            wait as f64 / 1e6,
            slices,
            wait as f64 / 1e6 / slices as f64
        );
    }
}

/// Lateness of a 1 ms sleep on the runtime until `stop`: how long a ready task waits for
/// a runtime thread.
async fn timer_lateness(stop: Arc<std::sync::atomic::AtomicBool>) -> Vec<Duration> {
    let mut late = Vec::new();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let t = Instant::now();
        tokio::time::sleep(Duration::from_millis(1)).await;
        late.push(t.elapsed().saturating_sub(Duration::from_millis(1)));
    }
    late.sort();
    late
}

/// Latencies of GETs of each url, interleaved round by round with a read of the case
/// straight from `store` (its row and result), sorted per url (the store's last).
async fn read_latencies(
    client: &reqwest::Client,
    urls: &[String],
    store: &Store,
    id: &str,
    rounds: usize,
) -> Vec<Vec<Duration>> {
    let mut out = vec![Vec::with_capacity(rounds); urls.len() + 1];
    for _ in 0..rounds {
        for (url, lat) in urls.iter().zip(out.iter_mut()) {
            let t = Instant::now();
            let r = client.get(url).send().await.unwrap();
            assert!(r.status().is_success(), "{url}: {}", r.status());
            r.bytes().await.unwrap();
            lat.push(t.elapsed());
        }
        let t = Instant::now();
        let job = store.get::<CasePayload>(id).await.unwrap().unwrap();
        if job.header.status == JobStatus::Succeeded {
            store
                .result_part(&job.payload.case_hash, ResultPart::Result)
                .await
                .unwrap();
        }
        out[urls.len()].push(t.elapsed());
    }
    out.iter_mut().for_each(|l| l.sort());
    out
}

async fn api(args: &Args, db: &Database) {
    let mut config = ServiceConfig::with_database(&db.url);
    config.max_queue = 1_000_000;
    config.token = None;
    config.solver_priority = args.solver_priority;
    let workers = config.worker_count();
    let server = Server::start(config).await;
    let (client, base) = (server.client.clone(), server.base.clone());

    // Submissions per second: CONCURRENCY clients posting distinct cases.
    let submissions = args.submissions;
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
        "api/submit ({}): {submissions} submissions in {:.3} s = {:.0} submissions/s ({CONCURRENCY} concurrent clients)",
        db.label(),
        elapsed.as_secs_f64(),
        submissions as f64 / elapsed.as_secs_f64()
    );

    // Reads while the workers are saturated (the queue holds all of the above).
    let health: Value = get_json(&client, &format!("{base}/healthz")).await;
    println!(
        "api/reads ({}): while {} running on {workers} workers ({:?} priority), {} queued",
        db.label(),
        health["running"],
        args.solver_priority,
        health["queued"]
    );
    let labels = [
        "GET /api/v1/cases/{id} (queued)",
        "GET /api/v1/cases/{id} (succeeded)",
        "GET /api/v1/cases?limit=50",
        "GET /healthz",
        "store: a succeeded case's row and result (no HTTP)",
    ];
    let done = loop {
        let page: Value = get_json(
            &client,
            &format!("{base}/api/v1/cases?status=succeeded&limit=1"),
        )
        .await;
        if let Some(id) = page["items"][0]["id"].as_str() {
            break id.to_string();
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let urls = [
        format!("{base}/api/v1/cases/{}", ids[ids.len() / 2]),
        format!("{base}/api/v1/cases/{done}"),
        format!("{base}/api/v1/cases?limit=50"),
        format!("{base}/healthz"),
    ];
    let id = &done;
    let store = Store::open(&db.url).await.unwrap();
    let stop_timer = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let timer = tokio::spawn(timer_lateness(stop_timer.clone()));
    let before = schedstat();
    let latencies = read_latencies(&client, &urls, &store, id, args.rounds).await;
    let after = schedstat();
    stop_timer.store(true, std::sync::atomic::Ordering::Relaxed);
    let late = timer.await.unwrap();
    for (label, lat) in labels.iter().zip(latencies) {
        println!("api/read {label}: {}", spread(&lat));
    }
    println!("api/runtime 1 ms timer, lateness: {}", spread(&late));
    print_schedstat(&before, &after);
    let health: Value = get_json(&client, &format!("{base}/healthz")).await;
    println!(
        "api/reads: after them {} running, {} queued",
        health["running"], health["queued"]
    );
    drop(store);
    server.stop().await;
}

/// `jobs` queued cases with distinct hashes (nothing stored for them).
async fn fill(store: &Store, run: usize, jobs: usize) {
    for i in 0..jobs {
        let job = queued_job(format!("claims-{run}-{i:06}"));
        store
            .insert(&job, i64::MAX, i64::MAX)
            .await
            .expect("queue a job");
    }
}

/// CPU time of the PostgreSQL server's processes (zero when not measured).
fn server_cpu() -> Duration {
    let run = schedstat().get("postgres (server)").map_or(0, |g| g[1]);
    Duration::from_nanos(run)
}

/// CPU time (user + system) of this process.
fn cpu_time() -> Duration {
    // SAFETY: getrusage writes into the zeroed struct we pass.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut usage);
        usage
    };
    let tv = |t: libc::timeval| Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
    tv(usage.ru_utime) + tv(usage.ru_stime)
}

async fn claims(args: &Args, db: &Database) {
    let store = Store::open(&db.url).await.expect("open the store");
    for (run, &k) in args.claimers.iter().enumerate() {
        fill(&store, run, args.jobs).await;
        let mut claimers = Vec::new();
        for _ in 0..k {
            claimers.push(Store::open(&db.url).await.expect("open the store"));
        }
        let server_before = server_cpu();
        let (t, cpu) = (Instant::now(), cpu_time());
        let tasks: Vec<_> = claimers
            .into_iter()
            .enumerate()
            .map(|(w, store)| {
                tokio::spawn(async move {
                    let owner = format!("claimer-{w}");
                    let mut n = 0usize;
                    while let Some(job) = store
                        .claim(JobKind::Case, &owner, 60_000, 5, Suspects::Exclude)
                        .await
                        .expect("claim")
                    {
                        let done = store
                            .finish(&job.id, &owner, JobStatus::Succeeded, None)
                            .await
                            .expect("finish");
                        assert!(done, "{} was not {owner}'s to finish", job.id);
                        n += 1;
                    }
                    // Kept open until measured: a closed connection's server process
                    // exits, and its CPU time with it.
                    (n, store)
                })
            })
            .collect();
        let mut total = 0;
        let mut open = Vec::new();
        for task in tasks {
            let (n, store) = task.await.unwrap();
            total += n;
            open.push(store);
        }
        let (wall, cpu) = (t.elapsed(), cpu_time() - cpu);
        let server = server_cpu().saturating_sub(server_before);
        drop(open);
        assert_eq!(total, args.jobs, "every job claimed once");
        println!(
            "queue/claims ({}): {k} claimers, {total} jobs claimed and finished in {:.3} s = \
             {:.0} claims/s; CPU: this process {:.0} ms{}",
            db.label(),
            wall.as_secs_f64(),
            total as f64 / wall.as_secs_f64(),
            ms(cpu),
            match (db.admin.is_some(), POSTMASTER.get().is_some()) {
                (true, true) => format!(
                    ", the server {:.0} ms: {:.0} claims per CPU second",
                    ms(server),
                    total as f64 / (cpu + server).as_secs_f64()
                ),
                (true, false) => ", the server's not counted (not on this machine)".into(),
                _ => format!(
                    ": {:.0} claims per CPU second",
                    total as f64 / cpu.as_secs_f64()
                ),
            }
        );
    }
    drop(store);
}

/// Pick-up delay: a service with one idle solver thread, and jobs queued one at a time
/// through a store of the bench's own (as another process would: the service is not told
/// in-process), at irregular intervals; the delay from the start of each insert to the
/// claim (`started_at`, same clock).
async fn wakeup(args: &Args, db: &Database) {
    let mut config = ServiceConfig::with_database(&db.url);
    config.workers = Some(1);
    config.token = None;
    let service = catapult::service::Service::start(config)
        .await
        .expect("start the service");
    let store = Store::open(&db.url).await.expect("open the store");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut delays = Vec::new();
    for i in 0..args.wakeups {
        let id = format!("wake-{i:03}");
        let job = queued_job(id.clone());
        let t0 = catapult::store::now_ms();
        store.insert(&job, i64::MAX, i64::MAX).await.expect("queue");
        let started = loop {
            let j = store.get::<CasePayload>(&id).await.unwrap().unwrap();
            if let Some(at) = j.header.started_at {
                break at;
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        };
        delays.push(Duration::from_millis((started - t0).max(0) as u64));
        // Irregular gaps (150–650 ms), so the submissions fall anywhere in a poll period.
        tokio::time::sleep(Duration::from_millis(150 + (i as u64 * 137) % 500)).await;
    }
    delays.sort();
    println!(
        "queue/wakeup ({}): an idle worker claimed a job queued elsewhere after {}",
        db.label(),
        spread(&delays)
    );
    drop(store);
    service.shutdown().await;
}

/// One study through the real server, to its end: wall time, evaluations, solver runs
/// and the store's size after it.
async fn study(path: &std::path::Path, db: &Database) {
    let document: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("the study"))
        .expect("the study is JSON");
    let mut config = ServiceConfig::with_database(&db.url);
    config.token = None;
    let workers = config.worker_count();
    let server = Server::start(config).await;
    let (client, base) = (server.client.clone(), server.base.clone());
    let t = Instant::now();
    let r = client
        .post(format!("{base}/api/v1/studies"))
        .json(&document)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let done = loop {
        let s = get_json(&client, &format!("{base}/api/v1/studies/{id}")).await;
        if !matches!(s["status"].as_str(), Some("queued" | "running")) {
            break s;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let wall = t.elapsed();
    assert_eq!(done["status"], "succeeded", "{done}");
    server.stop().await;
    let bytes = db.size().await;
    println!(
        "study {} ({}, {workers} solver threads): {:.2} s wall to its end, {} evaluations, \
         {} solver runs, best {}; the store holds {:.1} MB after it",
        path.display(),
        db.label(),
        wall.as_secs_f64(),
        done["evaluations"],
        done["result"]["solver_runs"],
        done["best"]["objective"],
        bytes as f64 / 1e6,
    );
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let args = Args::parse();
    let db = Database::new(args.database.as_deref()).await;
    if args.claims {
        claims(&args, &db).await;
    } else if args.wakeup {
        wakeup(&args, &db).await;
    } else if let Some(path) = &args.study {
        study(path, &db).await;
    } else {
        api(&args, &db).await;
    }
    db.drop_it(args.keep).await;
}
