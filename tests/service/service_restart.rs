//! Durability with the real `catapult serve` binary: SIGKILL while jobs run, start again
//! on the same database: every job finishes and no finished result is lost or
//! recomputed. Then SIGTERM: a graceful stop that returns running jobs to the queue.

use crate::support::{slow_case, with_braking_length};
use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Serve {
    child: Child,
    base: String,
}

/// Start `catapult serve` on an ephemeral port; its first stdout line names the URL.
fn serve(database: &Path) -> Serve {
    let mut child = Command::new(env!("CARGO_BIN_EXE_catapult"))
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--workers",
            "2",
            "--lease-seconds",
            "2",
        ])
        .arg("--database")
        .arg(database)
        .env_remove("CATAPULT_TOKEN")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn catapult serve");
    let line = crate::support::first_line(&mut child);
    let base = line
        .strip_prefix("catapult listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    Serve { child, base }
}

async fn get(client: &reqwest::Client, url: String) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

async fn cases(client: &reqwest::Client, s: &Serve) -> Vec<Value> {
    let page = get(client, format!("{}/api/v1/cases?limit=500", s.base)).await;
    page["items"].as_array().unwrap().clone()
}

async fn wait_until(
    client: &reqwest::Client,
    s: &Serve,
    what: &str,
    pred: impl Fn(&[Value]) -> bool,
) -> Vec<Value> {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let items = cases(client, s).await;
        if pred(&items) {
            return items;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {items:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn count(items: &[Value], status: &str) -> usize {
    items.iter().filter(|i| i["status"] == status).count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_then_restart_loses_nothing_and_sigterm_requeues() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("catapult.db");
    let client = reqwest::Client::new();
    let mut first = serve(&db);

    // Fast cases first, then slow ones (≈ 2.3 s each, see `slow_case`).
    let mut docs: Vec<Value> = (0..6)
        .map(|i| with_braking_length(0.6 + 0.01 * i as f64))
        .collect();
    docs.extend((0..4).map(|i| slow_case(0.8 + 0.01 * i as f64)));
    let mut ids = crate::support::submit_cases(&client, &first.base, &docs).await;
    let before = wait_until(&client, &first, "a slow job running", |items| {
        count(items, "succeeded") >= 1 && count(items, "running") >= 1
    })
    .await;
    // The results finished before the kill, to compare after it.
    let mut finished = Vec::new();
    for item in before.iter().filter(|i| i["status"] == "succeeded") {
        let id = item["id"].as_str().unwrap();
        finished.push((
            id.to_string(),
            get(&client, format!("{}/api/v1/cases/{id}", first.base)).await["result"].clone(),
        ));
    }
    first.child.kill().expect("SIGKILL"); // std's kill is SIGKILL on Unix
    first.child.wait().unwrap();

    let mut second = serve(&db);
    // Leave the restarted server running jobs, then stop it gracefully mid-run.
    wait_until(&client, &second, "a job running after restart", |items| {
        count(items, "running") >= 1
    })
    .await;
    let t = Instant::now();
    let status = Command::new("kill")
        .arg("-TERM")
        .arg(second.child.id().to_string())
        .status()
        .unwrap();
    assert!(status.success());
    let exit = second.child.wait().unwrap();
    assert!(exit.success(), "graceful stop exited with {exit}");
    assert!(
        t.elapsed() < Duration::from_secs(8),
        "graceful stop took {:?}",
        t.elapsed()
    );

    let third = serve(&db);
    let items = wait_until(&client, &third, "every job succeeded", |items| {
        count(items, "succeeded") == docs.len()
    })
    .await;
    assert_eq!(items.len(), docs.len(), "jobs lost or duplicated");
    let mut listed: Vec<String> = items
        .iter()
        .map(|i| i["id"].as_str().unwrap().to_string())
        .collect();
    listed.sort();
    ids.sort();
    assert_eq!(listed, ids);
    // What had finished before the kill is the same stored result (same wall time: not rerun).
    for (id, result) in finished {
        let now = get(&client, format!("{}/api/v1/cases/{id}", third.base)).await;
        assert_eq!(now["result"], result, "result of {id} changed");
    }
    let mut third = third;
    third.child.kill().unwrap();
    third.child.wait().unwrap();
}

/// A database written before the job header (migrations 0001–0002 only) opens: its
/// cases, studies and evaluations are served as before, and its queued case runs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_of_the_old_layout_opens_with_its_jobs() {
    use crate::support::{app, Api};
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("migrations");
    std::fs::create_dir(&old).unwrap();
    for name in ["0001_init.sql", "0002_bounded.sql"] {
        let from = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("migrations")
            .join(name);
        std::fs::copy(from, old.join(name)).unwrap();
    }
    let db = dir.path().join("old.db");
    let url = format!("sqlite://{}?mode=rwc", db.display());
    let pool = sqlx::SqlitePool::connect(&url).await.unwrap();
    sqlx::migrate::Migrator::new(old.as_path())
        .await
        .unwrap()
        .run(&pool)
        .await
        .unwrap();
    let mut case: serde_json::Value =
        serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).unwrap();
    case["name"] = "from before".into();
    for (id, status, created) in [
        ("old-done", "failed", 1_000),
        ("old-queued", "queued", 2_000),
    ] {
        sqlx::query(
            "INSERT INTO cases (id, name, case_hash, fidelity, document, status, error,
                                created_at, finished_at)
             VALUES (?1, 'from before', 'h-' || ?1, 'lumped', ?2, ?3,
                     CASE WHEN ?3 = 'failed' THEN 'it failed then' END, ?4, ?4)",
        )
        .bind(id)
        .bind(case.to_string())
        .bind(status)
        .bind(created)
        .execute(&pool)
        .await
        .unwrap();
    }
    sqlx::query(
        "INSERT INTO studies (id, name, method, max_evaluations, document, status, best,
                              created_at, finished_at)
         VALUES ('old-study', 'old sweep', 'sweep', 2, '{}', 'cancelled', '{\"objective\": 3.5}',
                 3000, 3000)",
    )
    .execute(&pool)
    .await
    .unwrap();
    sqlx::query("INSERT INTO evaluations VALUES ('old-study', 0, '{\"index\": 0}')")
        .execute(&pool)
        .await
        .unwrap();
    pool.close().await;

    let server = app(|c| c.database = db.to_str().unwrap().to_string()).await;
    let (code, failed) = server.get_json("/api/v1/cases/old-done").await;
    assert_eq!(code, 200, "{failed}");
    assert_eq!(failed["status"], "failed");
    assert_eq!(failed["error"], "it failed then");
    assert_eq!(failed["created_at"], "1970-01-01T00:00:01.000Z");
    assert_eq!(failed["case"]["name"], "from before");
    let (_, list) = server.get_json("/api/v1/cases").await;
    let ids: Vec<&str> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["old-queued", "old-done"], "newest first");
    let (_, study) = server.get_json("/api/v1/studies/old-study").await;
    assert_eq!(study["status"], "cancelled");
    assert_eq!(study["evaluations"], 1);
    assert_eq!(study["best"]["objective"], 3.5);
    let (_, evals) = server
        .get_json("/api/v1/studies/old-study/evaluations")
        .await;
    assert_eq!(evals["items"], serde_json::json!([{"index": 0}]));
    // The old queued case is a job of the new queue: it runs.
    let done = server
        .wait_finished("old-queued", std::time::Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    server.stop().await;
}
