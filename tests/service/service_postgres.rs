//! Issue 17: several processes on one database. On a real PostgreSQL (the throw-away
//! cluster of scripts/pg-cluster.sh, its URL in CATAPULT_TEST_PG_URL; skipped with a
//! printed reason when unset): concurrent claims never hand one job to two owners and skip
//! locked rows; identical cases in flight at once are computed once; and one `serve
//! --workers 0` with three `catapult worker` processes runs a 60-evaluation study and 30
//! cases, every job and every evaluation exactly once, although the worker driving the
//! study is SIGKILLed mid-run: its jobs are re-run after their lease lapses, not before,
//! and the study's new driver joins the evaluations in flight. The same on one SQLite
//! file with two workers (and the in-flight de-duplication on SQLite).

use crate::store_both::{cluster_url, fresh_database, queue_case};
use crate::support::{app_with, slow_case, sweep_study, with_braking_length, Api, Remote, Watched};
use catapult::case::Case;
use catapult::service::DistributeStudies;
use catapult::store::{JobKind, Store, Suspects};
use serde_json::Value;
use sqlx::postgres::PgPool;
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
        queue_case(&store, &format!("job-{i:03}"), format!("hash-{i}")).await;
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
        queue_case(&store, id, format!("hash-{id}")).await;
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

/// Spawn `catapult ARGS` on `url` with 2 s leases, its log (debug: every claim, renewal
/// and reaper pass, timestamped) in a file of `logs`.
fn spawn(args: &[&str], url: &str, logs: &Path) -> Proc {
    let n = std::fs::read_dir(logs).map(|d| d.count()).unwrap_or(0);
    let log = std::fs::File::create(logs.join(format!("{n}-{}.log", args[0]))).expect("a log file");
    let mut child = Command::new(env!("CARGO_BIN_EXE_catapult"))
        .args(args)
        .args(["--database", url, "--lease-seconds", "2"])
        .env_remove("CATAPULT_TOKEN")
        .env("RUST_LOG", "catapult=debug")
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("spawn catapult");
    let first_line = crate::support::first_line(&mut child);
    Proc { child, first_line }
}

/// The lines of the processes' logs (in `logs`) that say how leases moved: claims,
/// renewals and reaper passes of job `id`, and every warning and error.
fn lease_log(logs: &Path, id: &str) -> String {
    let mut out = String::new();
    let mut files: Vec<_> = std::fs::read_dir(logs)
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    files.sort();
    let kept = std::env::temp_dir().join(format!("catapult-sigkill-{}", now_ms()));
    if std::fs::create_dir_all(&kept).is_ok() {
        out.push_str(&format!(
            "(the whole logs are kept in {})\n",
            kept.display()
        ));
    }
    for file in files {
        if let Some(name) = file.file_name() {
            let _ = std::fs::copy(&file, kept.join(name));
        }
        let text = std::fs::read_to_string(&file).unwrap_or_default();
        out.push_str(&format!("--- {}\n", file.display()));
        for line in text.lines() {
            if line.contains(id)
                || line.contains("reaper")
                || line.contains("WARN")
                || line.contains("ERROR")
            {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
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
    // `--distribute-studies auto`: on, for PostgreSQL.
    workers_run_every_case_once_through_a_sigkill(&url, 3, db, &[]).await;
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
    // On SQLite a study runs on its driver's solver pool unless asked otherwise.
    workers_run_every_case_once_through_a_sigkill(&url, 2, db, &["--distribute-studies", "on"])
        .await;
}

/// A lumped case of a few hundred ms (3 s simulated).
fn costly_case(braking_length: f64) -> Value {
    let mut case = with_braking_length(braking_length);
    case["solver"]["t_end"] = 3.0.into();
    case
}

/// Two identical cases submitted at once, and two studies of the same designs at once, on
/// the store `database`: each distinct case is solved once (the later submission follows
/// the job in flight), and both jobs of each pair end with the same result.
async fn identical_work_in_flight_is_computed_once(database: &str) {
    let watched = Watched::default();
    let app = app_with(
        |c| {
            c.database = database.to_string();
            c.workers = Some(2);
            c.study_runners = 2;
            // The studies' evaluations meet in flight only as queued batches.
            c.distribute_studies = DistributeStudies::On;
        },
        watched.solver(),
    )
    .await;
    let case = costly_case(0.77);
    let (a, b) = tokio::join!(app.submit(&case), app.submit(&case));
    let a = app.wait_finished(&a, Duration::from_secs(60)).await;
    let b = app.wait_finished(&b, Duration::from_secs(60)).await;
    assert_eq!(a["status"], "succeeded", "{a}");
    assert_eq!(b["status"], "succeeded", "{b}");
    assert_eq!(a["case_hash"], b["case_hash"]);
    assert_eq!(a["metrics"], b["metrics"], "the same result");
    assert!(a["metrics"]["uav_exit_speed"].as_f64().is_some(), "{a}");
    assert_eq!(watched.count(), 1, "one solver run: {:?}", watched.ends());

    // Two studies of the same 6 designs at once: 6 runs, not 12.
    let study = |name: &str| sweep_study(name, costly_case(0.7), 6);
    let (first, second) = (study("first"), study("second"));
    let (s1, s2) = tokio::join!(
        app.post_json("/api/v1/studies", &first),
        app.post_json("/api/v1/studies", &second)
    );
    assert_eq!((s1.0, s2.0), (202, 202), "{s1:?} {s2:?}");
    let mut bests = Vec::new();
    for (_, body) in [s1, s2] {
        let path = format!("/api/v1/studies/{}", body["id"].as_str().expect("id"));
        let done = app
            .wait_for(
                &path,
                |s| s != "queued" && s != "running",
                Duration::from_secs(120),
            )
            .await;
        assert_eq!(done["status"], "succeeded", "{done}");
        assert_eq!(done["evaluations"], 6, "{done}");
        bests.push(done["best"]["objective"].clone());
    }
    assert_eq!(bests[0], bests[1], "the same designs, the same best");
    assert_eq!(
        watched.count(),
        1 + 6,
        "each design solved once: {:?}",
        watched.ends()
    );
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identical_work_in_flight_is_computed_once_on_postgres() {
    let Some(cluster) = cluster_url() else { return };
    let url = fresh_database(&cluster).await;
    identical_work_in_flight_is_computed_once(&url).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identical_work_in_flight_is_computed_once_on_sqlite() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dedup.db");
    identical_work_in_flight_is_computed_once(path.to_str().unwrap()).await;
}

/// The canonical hashes of the cases of a batch job's document.
fn batch_hashes(document: &str) -> Vec<String> {
    let cases: Vec<Case> = serde_json::from_str(document).expect("a batch holds cases");
    cases.iter().map(Case::canonical_hash).collect()
}

/// One `serve --workers 0` and `n` `catapult worker` processes on `url`; 30 cases (the
/// first `n` of seconds, so every solver thread is busy) and a 60-evaluation sweep study;
/// the worker driving the study is SIGKILLed while it runs; its jobs are taken back once
/// their lease lapsed (not before, and within 2 s after); another worker replays the
/// study, joining its evaluations in flight; every case and the study succeed, every job
/// ran once, every design was queued and solved once, and the study holds 60 evaluations.
/// `worker_args` are added to each worker's command line.
async fn workers_run_every_case_once_through_a_sigkill(
    url: &str,
    n: usize,
    db: Db,
    worker_args: &[&str],
) {
    let url = url.to_string();
    let logs = tempfile::tempdir().unwrap();
    let logs = logs.path();
    let mut serve = spawn(
        &["serve", "--bind", "127.0.0.1:0", "--workers", "0"],
        &url,
        logs,
    );
    let base = serve
        .first_line
        .strip_prefix("catapult listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {:?}", serve.first_line))
        .to_string();
    let mut workers: Vec<(String, Proc)> = (0..n)
        .map(|_| {
            let mut args = vec!["worker", "--workers", "1", "--study-runners", "1"];
            args.extend_from_slice(worker_args);
            let p = spawn(&args, &url, logs);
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
    let remote = Remote {
        client: client.clone(),
        base: base.clone(),
    };
    let (_, health) = remote.get_json("/healthz").await;
    assert_eq!(health["workers"], 0, "serve --workers 0 runs no solver");

    // Slow cases (≈ 2.3 s each) first, so that every worker is mid-run at the kill and the
    // study's batches wait behind them; then quick ones, and the study.
    const CASES: usize = 30;
    const EVALUATIONS: usize = 60;
    let mut docs: Vec<Value> = (0..n).map(|i| slow_case(0.8 + 0.01 * i as f64)).collect();
    docs.extend((n..CASES).map(|i| with_braking_length(0.6 + 0.001 * i as f64)));
    let ids = crate::support::submit_cases(&client, &base, &docs).await;
    let r = client
        .post(format!("{base}/api/v1/studies"))
        .json(&sweep_study(
            "spread",
            crate::support::reference(),
            EVALUATIONS,
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let study_id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();

    // The study running on a worker, its batches queued: kill that worker.
    let owners: HashSet<String> = workers.iter().map(|(o, _)| o.clone()).collect();
    let deadline = Instant::now() + Duration::from_secs(60);
    let (victim_owner, expires_at) = loop {
        let row: Option<(Option<String>, Option<i64>, i64)> = on_db!(&db, pool => sqlx::query_as(
            "SELECT lease_owner, lease_expires_at,
                    (SELECT COUNT(*) FROM batches WHERE study_id = $1)
             FROM jobs WHERE id = $1 AND status = 'running'",
        )
        .bind(&study_id)
        .fetch_optional(pool)
        .await
        .unwrap());
        if let Some((Some(owner), Some(expires), batches)) = row {
            if owners.contains(&owner) && batches > 0 {
                break (owner, expires);
            }
        }
        assert!(
            Instant::now() < deadline,
            "the study did not run on a worker"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    let at = workers
        .iter()
        .position(|(o, _)| *o == victim_owner)
        .unwrap();
    let (_, mut victim) = workers.remove(at);
    victim.child.kill().expect("SIGKILL");
    victim.child.wait().unwrap();
    // Everything the dead worker held; its study lease may have been renewed just before
    // the kill: read the last one.
    let held: Vec<String> = on_db!(&db, pool => sqlx::query_scalar(
        "SELECT id FROM jobs WHERE status = 'running' AND lease_owner = $1",
    )
    .bind(&victim_owner)
    .fetch_all(pool)
    .await
    .unwrap());
    assert!(held.contains(&study_id), "the victim drove the study");
    let expires_at: i64 = on_db!(&db, pool => sqlx::query_scalar("SELECT COALESCE(lease_expires_at, $2) FROM jobs WHERE id = $1")
            .bind(&study_id)
            .bind(expires_at)
            .fetch_one(pool)
            .await
            .unwrap());

    // The dead worker keeps the study until its lease lapses; then another takes it: the
    // bound below is 2 s after the lapse; look for 10 s, then say what the logs say.
    let deadline = expires_at + 10_000;
    let taken_back_at = loop {
        let (status, owner): (String, Option<String>) = on_db!(&db, pool => sqlx::query_as("SELECT status, lease_owner FROM jobs WHERE id = $1")
                .bind(&study_id)
                .fetch_one(pool)
                .await
                .unwrap());
        let t = now_ms();
        if owner.as_deref() != Some(victim_owner.as_str()) {
            // Replayed from stored evaluations, the study may have ended on another worker
            // between two looks; that it was taken back (not finished by the dead one) is
            // checked below (`crashes = 1`).
            assert!(
                status == "queued" || status == "running" || status == "succeeded",
                "{status}"
            );
            break t;
        }
        assert!(
            t < deadline,
            "the lapsed lease (until {expires_at}) was not taken back by {t}; the logs:\n{}",
            lease_log(logs, &study_id)
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(
        taken_back_at >= expires_at,
        "taken back {} ms before its lease lapsed",
        expires_at - taken_back_at
    );
    // The reaper looks every lease/3 (≈ 0.67 s) in each of the processes.
    assert!(
        taken_back_at - expires_at < 2_000,
        "taken back {} ms after its lease lapsed; the logs:\n{}",
        taken_back_at - expires_at,
        lease_log(logs, &study_id)
    );

    // Every case ends, succeeded, once; and the study.
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let (_, page) = remote.get_json("/api/v1/cases?limit=100").await;
        let items = page["items"].as_array().unwrap();
        let (_, study) = remote
            .get_json(&format!("/api/v1/studies/{study_id}"))
            .await;
        if items.iter().all(|i| i["status"] == "succeeded")
            && items.len() == ids.len()
            && study["status"] == "succeeded"
        {
            assert_eq!(study["evaluations"], EVALUATIONS);
            break;
        }
        assert!(
            items.iter().all(|i| i["status"] != "failed"),
            "a case failed: {items:?}"
        );
        assert!(
            study["status"] != "failed" && study["status"] != "cancelled",
            "the study ended: {} {}",
            study["status"],
            study["error"]
        );
        assert!(
            Instant::now() < deadline,
            "jobs did not finish: {items:?} {}",
            study["status"]
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let jobs: Vec<(String, String, String, i64, i64, Option<String>)> = on_db!(&db, pool => sqlx::query_as("SELECT id, kind, status, attempts, crashes, lease_owner FROM jobs ORDER BY id")
            .fetch_all(pool)
            .await
            .unwrap());
    let batches = jobs.iter().filter(|j| j.1 == "batch").count();
    assert_eq!(jobs.len(), ids.len() + 1 + batches);
    assert!(
        batches > 1,
        "the study's evaluations were spread: {batches} batches"
    );
    for (id, kind, status, attempts, crashes, owner) in &jobs {
        assert_eq!(status, "succeeded", "{kind} {id}");
        assert_eq!(owner, &None, "{id}: a finished job holds no lease");
        if held.contains(id) {
            // Claimed twice: the killed run counts a crash, not an attempt.
            assert_eq!((*attempts, *crashes), (1, 1), "{kind} {id}");
        } else {
            assert_eq!(
                (*attempts, *crashes),
                (1, 0),
                "{kind} {id} ran more than once"
            );
        }
    }
    // Every design was queued once (the new driver joined those in flight) and stored
    // once; the study holds one evaluation per design.
    let documents: Vec<String> = on_db!(&db, pool => sqlx::query_scalar(
        "SELECT document FROM jobs WHERE kind = 'batch'",
    )
    .fetch_all(pool)
    .await
    .unwrap());
    let queued: Vec<String> = documents.iter().flat_map(|d| batch_hashes(d)).collect();
    let distinct: HashSet<&String> = queued.iter().collect();
    assert_eq!(queued.len(), EVALUATIONS, "each design queued once");
    assert_eq!(distinct.len(), EVALUATIONS);
    let (evaluations, indices): (i64, i64) = on_db!(&db, pool => sqlx::query_as(
        "SELECT COUNT(*), COUNT(DISTINCT idx) FROM evaluations WHERE study_id = $1",
    )
    .bind(&study_id)
    .fetch_one(pool)
    .await
    .unwrap());
    assert_eq!(
        (evaluations, indices),
        (EVALUATIONS as i64, EVALUATIONS as i64)
    );
    let results: i64 = on_db!(&db, pool => sqlx::query_scalar("SELECT COUNT(*) FROM results")
        .fetch_one(pool)
        .await
        .unwrap());
    assert_eq!(
        results,
        (ids.len() + EVALUATIONS) as i64,
        "one result per distinct case"
    );
    for (_, mut p) in workers {
        sigterm(&mut p);
    }
    sigterm(&mut serve);
}
