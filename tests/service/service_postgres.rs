//! Issue 17: several processes on one database. On a real PostgreSQL (the throw-away
//! cluster of scripts/pg-cluster.sh, its URL in CATAPULT_TEST_PG_URL; skipped with a
//! printed reason when unset): concurrent claims never hand one job to two owners and skip
//! locked rows, and one `serve --workers 0` with three `catapult worker` processes runs
//! every case exactly once although one worker is SIGKILLed mid-run; its job is re-run
//! after its lease lapses, not before. The same on one SQLite file with two workers.

use crate::support::{slow_case, with_braking_length};
use catapult::store::{JobKind, NewJob, NewPayload, Store, Suspects};
use serde_json::Value;
use sqlx::postgres::PgPool;
use std::collections::{HashMap, HashSet};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The cluster's URL, or None (and why) when the tests run without one.
fn cluster_url() -> Option<String> {
    match std::env::var("CATAPULT_TEST_PG_URL") {
        Ok(url) if !url.is_empty() => Some(url),
        _ => {
            eprintln!(
                "skipped: CATAPULT_TEST_PG_URL is unset (scripts/test.sh starts a throw-away \
                 PostgreSQL cluster with scripts/pg-cluster.sh and sets it)"
            );
            None
        }
    }
}

/// A fresh database on the cluster for one test; its URL.
async fn fresh_database(cluster: &str) -> String {
    let admin = PgPool::connect(cluster)
        .await
        .expect("connect to the cluster");
    let name = format!("catapult_{}", uuid::Uuid::new_v4().simple());
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&admin)
        .await
        .expect("create a database");
    admin.close().await;
    let (base, _) = cluster
        .rsplit_once('/')
        .expect("a URL of the form postgres://user@host:port/db");
    format!("{base}/{name}")
}

fn now_ms() -> i64 {
    catapult::store::now_ms()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_claims_on_postgres_hand_each_job_to_one_owner() {
    let Some(cluster) = cluster_url() else { return };
    let url = fresh_database(&cluster).await;
    let store = Store::open(&url).await.expect("open the PostgreSQL store");
    assert_eq!(store.dialect(), catapult::store::Dialect::Postgres);
    const JOBS: usize = 60;
    for i in 0..JOBS {
        let job = NewJob {
            id: format!("job-{i:03}"),
            name: format!("case {i}"),
            document: "{}".into(),
            payload: NewPayload::Case {
                case_hash: format!("hash-{i}"),
                fidelity: "lumped".into(),
            },
        };
        store.insert(&job, 1000, 100_000).await.expect("insert");
    }
    // Four claimers, each on its own pool (as separate processes would be).
    let mut tasks = Vec::new();
    for w in 0..4 {
        let url = url.clone();
        tasks.push(tokio::spawn(async move {
            let store = Store::open(&url).await.expect("open");
            let owner = format!("claimer-{w}");
            let mut got = Vec::new();
            while let Some(job) = store
                .claim(JobKind::Case, &owner, 60_000, 5, Suspects::Exclude)
                .await
                .expect("claim")
            {
                got.push(job.id);
            }
            (owner, got)
        }));
    }
    let mut seen = HashMap::new();
    for task in tasks {
        let (owner, got) = task.await.unwrap();
        for id in got {
            if let Some(other) = seen.insert(id.clone(), owner.clone()) {
                panic!("{id} claimed by {other} and {owner}");
            }
        }
    }
    assert_eq!(seen.len(), JOBS, "every job claimed once");
    let pool = PgPool::connect(&url).await.unwrap();

    // A claim skips a row another transaction holds locked (SKIP LOCKED) instead of
    // waiting on it: with the first two queued jobs locked, it takes the third at once.
    for id in ["late-0", "late-1", "late-2"] {
        let job = NewJob {
            id: id.into(),
            name: id.into(),
            document: "{}".into(),
            payload: NewPayload::Case {
                case_hash: format!("hash-{id}"),
                fidelity: "lumped".into(),
            },
        };
        store.insert(&job, 1000, 100_000).await.expect("insert");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let mut locker = pool.begin().await.unwrap();
    sqlx::query("SELECT id FROM jobs WHERE id IN ('late-0', 'late-1') FOR UPDATE")
        .execute(&mut *locker)
        .await
        .unwrap();
    let claimed = tokio::time::timeout(
        Duration::from_secs(5),
        store.claim(JobKind::Case, "skipper", 60_000, 5, Suspects::Exclude),
    )
    .await
    .expect("the claim waited on a locked row")
    .expect("claim");
    assert_eq!(claimed.map(|j| j.id).as_deref(), Some("late-2"));
    locker.rollback().await.unwrap();
    let next = store
        .claim(JobKind::Case, "skipper", 60_000, 5, Suspects::Exclude)
        .await
        .expect("claim");
    assert_eq!(next.map(|j| j.id).as_deref(), Some("late-0"));
    sqlx::query("UPDATE jobs SET status = 'cancelled' WHERE id LIKE 'late-%'")
        .execute(&pool)
        .await
        .unwrap();
    let rows: Vec<(String, Option<String>, i64)> =
        sqlx::query_as("SELECT id, lease_owner, attempts FROM jobs WHERE status = 'running'")
            .fetch_all(&pool)
            .await
            .unwrap();
    assert_eq!(rows.len(), JOBS);
    for (id, owner, attempts) in rows {
        assert_eq!(
            owner.as_ref(),
            seen.get(&id),
            "{id}'s lease names its claimer"
        );
        assert_eq!(attempts, 1, "{id}");
    }
}

/// A child process whose first stdout line was read.
struct Proc {
    child: Child,
    first_line: String,
}

fn spawn(args: &[&str], url: &str) -> Proc {
    let mut child = Command::new(env!("CARGO_BIN_EXE_catapult"))
        .args(args)
        .args(["--database", url, "--lease-seconds", "2"])
        .env_remove("CATAPULT_TOKEN")
        .env("RUST_LOG", "catapult=warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn catapult");
    let first_line = crate::support::first_line(&mut child);
    Proc { child, first_line }
}

fn sigterm(p: &mut Proc) {
    let status = Command::new("kill")
        .arg("-TERM")
        .arg(p.child.id().to_string())
        .status()
        .unwrap();
    assert!(status.success());
    let exit = p.child.wait().unwrap();
    assert!(exit.success(), "graceful stop exited with {exit}");
}

/// The database a scenario inspects directly, on either store.
enum Db {
    Pg(PgPool),
    Lite(sqlx::SqlitePool),
}

/// Run `$body` with `$pool` bound to the scenario's pool, whichever the store.
macro_rules! on_db {
    ($db:expr, $pool:ident => $body:expr) => {
        match $db {
            Db::Pg($pool) => $body,
            Db::Lite($pool) => $body,
        }
    };
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_workers_on_postgres_run_every_case_once_through_a_sigkill() {
    let Some(cluster) = cluster_url() else { return };
    let url = fresh_database(&cluster).await;
    let db = Db::Pg(PgPool::connect(&url).await.unwrap());
    workers_run_every_case_once_through_a_sigkill(&url, 3, db).await;
}

/// The same on SQLite: two worker processes and the server share one file (WAL, the busy
/// timeout), and nothing at start-up assumes a process is alone on it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_workers_on_one_sqlite_file_run_every_case_once_through_a_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shared.db");
    let url = path.to_str().unwrap().to_string();
    // Created (and migrated) before the processes start, so the test can read it.
    Store::open(&url).await.expect("create the SQLite store");
    let db = Db::Lite(
        sqlx::SqlitePool::connect(&format!("sqlite://{url}"))
            .await
            .unwrap(),
    );
    workers_run_every_case_once_through_a_sigkill(&url, 2, db).await;
}

/// One `serve --workers 0` and `n` `catapult worker` processes on `url`; 12 cases; the
/// worker holding a running job is SIGKILLed; its job is taken back once its lease lapsed
/// (not before, and within 2 s after); every case succeeds and every job ran once.
async fn workers_run_every_case_once_through_a_sigkill(url: &str, n: usize, db: Db) {
    let url = url.to_string();
    let mut serve = spawn(&["serve", "--bind", "127.0.0.1:0", "--workers", "0"], &url);
    let base = serve
        .first_line
        .strip_prefix("catapult listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {:?}", serve.first_line))
        .to_string();
    let mut workers: Vec<(String, Proc)> = (0..n)
        .map(|_| {
            let p = spawn(&["worker", "--workers", "1", "--study-runners", "1"], &url);
            let owner = p
                .first_line
                .strip_prefix("catapult worker ")
                .and_then(|l| l.strip_suffix(" ready"))
                .unwrap_or_else(|| panic!("unexpected first line {:?}", p.first_line))
                .to_string();
            (owner, p)
        })
        .collect();
    let client = reqwest::Client::new();
    let health: Value = client
        .get(format!("{base}/healthz"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(health["workers"], 0, "serve --workers 0 runs no solver");

    // Slow cases (≈ 2.3 s each) first, so that every worker is mid-run at the kill.
    let mut docs: Vec<Value> = (0..6).map(|i| slow_case(0.8 + 0.01 * i as f64)).collect();
    docs.extend((0..6).map(|i| with_braking_length(0.6 + 0.01 * i as f64)));
    let ids = crate::support::submit_cases(&client, &base, &docs).await;

    // A job running on a worker: kill that worker.
    let owners: HashSet<String> = workers.iter().map(|(o, _)| o.clone()).collect();
    let deadline = Instant::now() + Duration::from_secs(60);
    let (victim_job, victim_owner, expires_at) = loop {
        let running: Vec<(String, String, i64)> = on_db!(&db, pool => sqlx::query_as(
            "SELECT id, lease_owner, lease_expires_at FROM jobs WHERE status = 'running'
             AND lease_owner IS NOT NULL ORDER BY started_at",
        )
        .fetch_all(pool)
        .await
        .unwrap());
        if let Some(r) = running.into_iter().find(|r| owners.contains(&r.1)) {
            break r;
        }
        assert!(Instant::now() < deadline, "no job ran on a worker");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let at = workers
        .iter()
        .position(|(o, _)| *o == victim_owner)
        .unwrap();
    let (_, mut victim) = workers.remove(at);
    victim.child.kill().expect("SIGKILL");
    victim.child.wait().unwrap();
    // Its lease may have been renewed just before the kill: read the last one.
    let expires_at: i64 = on_db!(&db, pool => sqlx::query_scalar("SELECT COALESCE(lease_expires_at, $2) FROM jobs WHERE id = $1")
            .bind(&victim_job)
            .bind(expires_at)
            .fetch_one(pool)
            .await
            .unwrap());

    // The dead worker keeps its job until the lease lapses; then another takes it.
    let deadline = Instant::now() + Duration::from_secs(30);
    let taken_back_at = loop {
        let (status, owner): (String, Option<String>) = on_db!(&db, pool => sqlx::query_as("SELECT status, lease_owner FROM jobs WHERE id = $1")
                .bind(&victim_job)
                .fetch_one(pool)
                .await
                .unwrap());
        let t = now_ms();
        if owner.as_deref() != Some(victim_owner.as_str()) {
            assert_ne!(status, "succeeded", "the killed worker's job cannot finish");
            break t;
        }
        assert!(
            Instant::now() < deadline,
            "the lapsed lease was not taken back"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(
        taken_back_at >= expires_at,
        "taken back {} ms before its lease lapsed",
        expires_at - taken_back_at
    );
    // The reaper looks every lease/3 (≈ 0.67 s) in each of the four processes.
    assert!(
        taken_back_at - expires_at < 2_000,
        "taken back {} ms after its lease lapsed",
        taken_back_at - expires_at
    );

    // Every case ends, succeeded, once.
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let page: Value = client
            .get(format!("{base}/api/v1/cases?limit=100"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let items = page["items"].as_array().unwrap();
        if items.iter().all(|i| i["status"] == "succeeded") && items.len() == ids.len() {
            break;
        }
        assert!(
            items.iter().all(|i| i["status"] != "failed"),
            "a case failed: {items:?}"
        );
        assert!(Instant::now() < deadline, "cases did not finish: {items:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let jobs: Vec<(String, i64, i64, Option<String>)> = on_db!(&db, pool => sqlx::query_as("SELECT id, attempts, crashes, lease_owner FROM jobs ORDER BY id")
            .fetch_all(pool)
            .await
            .unwrap());
    assert_eq!(jobs.len(), ids.len());
    for (id, attempts, crashes, owner) in &jobs {
        assert_eq!(owner, &None, "{id}: a finished job holds no lease");
        if *id == victim_job {
            // Claimed twice: the killed run counts a crash, not an attempt.
            assert_eq!((*attempts, *crashes), (1, 1), "{id}");
        } else {
            assert_eq!((*attempts, *crashes), (1, 0), "{id} ran more than once");
        }
    }
    let results: i64 = on_db!(&db, pool => sqlx::query_scalar("SELECT COUNT(*) FROM results")
        .fetch_one(pool)
        .await
        .unwrap());
    assert_eq!(results, ids.len() as i64, "one result per distinct case");
    for (_, mut p) in workers {
        sigterm(&mut p);
    }
    sigterm(&mut serve);
}
