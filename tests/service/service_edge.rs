//! The HTTP edge and the process, over loopback: the request guard (415, 403, `Host`),
//! problem+json for 414 and bad paths, connection limits, frames streamed in pieces under
//! a byte cap, the crash loop (a real `catapult serve` process that aborts), and several
//! `catapult worker` processes on one SQLite file.

use super::service_bounded::with;
use crate::support::{reference, start, Api};
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
/// Raw request bytes over a fresh connection; the whole answer as text.
fn raw_http(base: &str, request: &[u8]) -> String {
    let addr = base.trim_start_matches("http://");
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    stream.write_all(request).unwrap();
    let mut out = Vec::new();
    let _ = stream.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_from_elsewhere_are_refused() {
    let server = start(|c| c.token = Some("t0ken".parse().unwrap())).await;
    let body = reference().to_string();
    let post = |ct: &'static str| {
        server
            .client
            .post(server.url("/api/v1/cases"))
            .header("authorization", "bearer t0ken")
            .header("content-type", ct)
            .body(body.clone())
    };
    let problem = |r: &reqwest::Response| {
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("application/problem+json")
    };
    // A simple (no-preflight) cross-site POST: text/plain.
    let r = post("text/plain").send().await.unwrap();
    assert_eq!(r.status(), 415);
    assert!(problem(&r));
    let r = post("application/json")
        .header("origin", "http://attacker.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    assert!(problem(&r));
    // Lower-case `bearer`, same origin, JSON: accepted.
    let r = post("application/json; charset=utf-8")
        .header("origin", server.base.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    // No token: 401.
    let r = server
        .client
        .post(server.url("/api/v1/cases"))
        .json(&reference())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    // A rebound name: refused on reads too.
    let r = server
        .client
        .get(server.url("/api/v1/cases"))
        .header("host", "rebind.attacker.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    // 414 and a path that is not UTF-8: problem+json.
    let long = format!("/api/v1/cases?status={}", "q".repeat(20_000));
    let r = server.client.get(server.url(&long)).send().await.unwrap();
    assert_eq!(r.status(), 414);
    assert!(problem(&r));
    let base = server.base.clone();
    let addr = base.trim_start_matches("http://").to_string();
    let answer = tokio::task::spawn_blocking(move || {
        raw_http(
            &base,
            format!(
                "GET /api/v1/cases/%FF%FE HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
            )
            .as_bytes(),
        )
    })
    .await
    .unwrap();
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    assert!(answer.contains("application/problem+json"), "{answer}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_are_bounded_and_partial_headers_time_out() {
    let server = start(|c| {
        c.max_connections = 20;
        c.header_timeout_seconds = 1.0;
        c.idle_timeout_seconds = 3.0;
    })
    .await;
    let addr = server.base.trim_start_matches("http://").to_string();
    // 40 clients that never finish their headers.
    let partial: Vec<std::net::TcpStream> = (0..40)
        .map(|_| {
            let mut s = std::net::TcpStream::connect(&addr).unwrap();
            s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x").unwrap();
            s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
            s
        })
        .collect();
    let started = Instant::now();
    let closed = tokio::task::spawn_blocking(move || {
        partial
            .into_iter()
            .map(|mut s| {
                let mut buf = [0u8; 256];
                // EOF, an answer or a reset: closed by the server, not our read timeout.
                match s.read(&mut buf) {
                    Ok(n) => n < buf.len(),
                    Err(e) => matches!(
                        e.kind(),
                        std::io::ErrorKind::ConnectionReset | std::io::ErrorKind::ConnectionAborted
                    ),
                }
            })
            .filter(|&c| c)
            .count()
    })
    .await
    .unwrap();
    assert_eq!(
        closed, 40,
        "every partial connection was closed by the server"
    );
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
    let (code, _) = server.get_json("/healthz").await;
    assert_eq!(code, 200);
    server.stop().await;
}

/// Frames are stored one by one and streamed; `?every=` thins them; a selection past
/// the byte cap is refused with the `every` that fits.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_are_streamed_in_pieces_under_a_byte_cap() {
    let server = start(|c| c.max_response_bytes = 40_000).await;
    let case = with(&[
        ("solver.fidelity", json!("axisymmetric")),
        ("solver.t_end", json!(0.02)),
        ("solver.cells_radial", json!(4)),
        ("solver.cell_size", json!(0.05)),
        ("solver.frames", json!(9)),
    ]);
    let id = server.submit(&case).await;
    let done = server.wait_finished(&id, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let frames = |q: &'static str| {
        let url = server.url(&format!("/api/v1/cases/{id}/frames{q}"));
        let client = server.client.clone();
        async move {
            let r = client.get(url).send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.json::<Value>().await.unwrap_or(Value::Null))
        }
    };
    let (status, all) = frames("?every=1").await;
    if status == 400 {
        // Over the cap: the answer names the `every` that fits.
        assert!(all["detail"].as_str().unwrap().contains("every="), "{all}");
    }
    let (status, thin) = frames("?every=4").await;
    assert_eq!(status, 200, "{thin}");
    let list = thin["frames"].as_array().unwrap();
    // 10 frames stored (t = 0 and 9 more): indices 0, 4, 8 and the last, 9.
    assert_eq!(list.len(), 4, "{}", list.len());
    assert_eq!(thin["bore_radius"], 0.16);
    let times: Vec<f64> = list.iter().map(|f| f["t"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    assert!((times[3] - 0.02).abs() < 1e-9, "{times:?}");
    // Without the cap, the whole document streams and parses.
    server.stop().await;
    let server = start(|_| {}).await;
    let id = server.submit(&case).await;
    server.wait_finished(&id, Duration::from_secs(120)).await;
    let (status, all) = server.get_json(&format!("/api/v1/cases/{id}/frames")).await;
    assert_eq!(status, 200, "{all}");
    assert_eq!(all["frames"].as_array().unwrap().len(), 10);
    assert_eq!(all["frames"][4], list[1]);
    server.stop().await;
}

/// The crash loop: a real `catapult serve` whose run aborts the process. The job is
/// run once more (alone), then ends failed with a reason; the job beside it, running
/// when the process died, keeps its attempts and succeeds.
#[test]
fn a_job_that_kills_its_process_is_retried_once_then_fails() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("crash.db");
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let base = format!("http://127.0.0.1:{port}");
    let spawn = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_catapult"))
            .args(["serve", "--bind", &format!("127.0.0.1:{port}")])
            .arg("--database")
            .arg(&db)
            .args(["--workers", "2"])
            .env("CATAPULT_TEST_ABORT_ON", "boom")
            .env("RUST_LOG", "catapult=warn")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let client = reqwest::Client::new();
    let get = |path: String| {
        let client = client.clone();
        let url = format!("{base}{path}");
        runtime.block_on(async move {
            match client.get(url).send().await {
                Ok(r) => Some(r.json::<Value>().await.unwrap_or(Value::Null)),
                Err(_) => None,
            }
        })
    };
    let healthy = |child: &mut std::process::Child| {
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if get("/healthz".into()).is_some() {
                return true;
            }
            if child.try_wait().unwrap().is_some() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    };
    let post = |case: Value| {
        let client = client.clone();
        let url = format!("{base}/api/v1/cases");
        runtime.block_on(async move {
            let r = client.post(url).json(&case).send().await.unwrap();
            assert_eq!(r.status(), 202);
            r.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_string()
        })
    };
    let wait_exit = |child: &mut std::process::Child| {
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            if let Some(status) = child.try_wait().unwrap() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    };

    // First life: a slow neighbour starts, then the case that aborts the process.
    let mut child = spawn();
    assert!(healthy(&mut child), "server did not start");
    let mut slow = with(&[("control.braking_length", json!(0.79))]);
    slow["solver"]["t_end"] = json!(10.0);
    slow["name"] = json!("neighbour");
    let neighbour = post(slow);
    std::thread::sleep(Duration::from_millis(300));
    let mut boom = with(&[("control.braking_length", json!(0.83))]);
    boom["name"] = json!("boom");
    let boom = post(boom);
    let died = wait_exit(&mut child).expect("the process aborted");
    assert!(!died.success());

    // Second life: the two suspects run one at a time; `boom` aborts again.
    let mut child = spawn();
    let died = wait_exit(&mut child).expect("the process aborted a second time");
    assert!(!died.success());

    // Third life: `boom` is not claimed again; the neighbour finishes.
    let mut child = spawn();
    assert!(healthy(&mut child), "server did not stay up");
    let deadline = Instant::now() + Duration::from_secs(90);
    let (b, n) = loop {
        let b = get(format!("/api/v1/cases/{boom}")).unwrap();
        let n = get(format!("/api/v1/cases/{neighbour}")).unwrap();
        let fin = |v: &Value| matches!(v["status"].as_str(), Some("succeeded" | "failed"));
        if fin(&b) && fin(&n) {
            break (b, n);
        }
        assert!(Instant::now() < deadline, "{b}\n{n}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(b["status"], "failed", "{b}");
    assert!(
        b["error"].as_str().unwrap().contains("ended its process"),
        "{b}"
    );
    assert_eq!(n["status"], "succeeded", "{n}");
    let _ = child.kill();
    let _ = child.wait();
    let (boom_attempts, neighbour_attempts) = runtime.block_on(async {
        let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
            .await
            .unwrap();
        let attempts = |id: String| {
            let pool = pool.clone();
            async move {
                sqlx::query_scalar::<_, i64>("SELECT attempts FROM jobs WHERE id = ?1")
                    .bind(id)
                    .fetch_one(&pool)
                    .await
                    .unwrap()
            }
        };
        (
            attempts(boom.clone()).await,
            attempts(neighbour.clone()).await,
        )
    });
    // Claims that ended in a crash are not counted as attempts: the neighbour's one
    // finished run is its only attempt.
    assert_eq!(neighbour_attempts, 1);
    assert_eq!(boom_attempts, 0);
}

/// A `catapult` process on `db` whose stdout's first line was read; its log goes to
/// `log` (every line is inspected at the end).
fn spawn_on(db: &std::path::Path, args: &[&str], log: &std::path::Path) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_catapult"))
        .args(args)
        .arg("--database")
        .arg(db)
        .args(["--lease-seconds", "2"])
        .env_remove("CATAPULT_TOKEN")
        .env("RUST_LOG", "catapult=info")
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .expect("spawn catapult");
    let line = crate::support::first_line(&mut child);
    (child, line)
}

/// The body of `r`, asserted to have `status` and not to say "locked".
async fn unlocked_reply(r: reqwest::Response, status: u16, what: &str) -> String {
    let got = r.status();
    let body = r.text().await.unwrap();
    assert_eq!(got, status, "{what}: {body}");
    assert!(!body.to_lowercase().contains("locked"), "{what}: {body}");
    body
}

/// Issue 17, several processes on one SQLite file: one `serve --workers 0` and three
/// `catapult worker` processes start together on a file none of them created (they race
/// to migrate it), 16 clients submit 60 cases at once and read the list meanwhile, with
/// 2 s leases (a renewal every 0.5 s from each worker) and every process's reaper
/// writing. Every request succeeds, every case succeeds having run exactly once (one
/// claim, no lapse, one result), and no reply and no log line says "locked".
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_worker_processes_share_one_sqlite_file_and_nothing_is_locked() {
    const CASES: usize = 60;
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("shared.db");
    let log = |name: &str| dir.path().join(format!("{name}.log"));
    let serve_args = ["serve", "--bind", "127.0.0.1:0", "--workers", "0"];
    let worker_args = ["worker", "--workers", "1", "--study-runners", "1"];
    let started: Vec<_> = std::thread::scope(|s| {
        let mut handles = vec![s.spawn(|| spawn_on(&db, &serve_args, &log("serve")))];
        for w in 0..3 {
            let path = log(&format!("worker-{w}"));
            let db = &db;
            handles.push(s.spawn(move || spawn_on(db, &worker_args, &path)));
        }
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let base = started[0]
        .1
        .strip_prefix("catapult listening on ")
        .unwrap_or_else(|| panic!("serve: unexpected first line {:?}", started[0].1))
        .to_string();
    for (_, line) in &started[1..] {
        assert!(
            line.starts_with("catapult worker ") && line.ends_with(" ready"),
            "worker: unexpected first line {line:?}"
        );
    }
    let mut children: Vec<Child> = started.into_iter().map(|(c, _)| c).collect();

    // 16 clients, each posting its share of the cases and listing between posts.
    let client = reqwest::Client::new();
    let next = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let clients: Vec<_> = (0..16)
        .map(|_| {
            let (client, base, next) = (client.clone(), base.clone(), next.clone());
            tokio::spawn(async move {
                let mut ids = Vec::new();
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= CASES {
                        return ids;
                    }
                    let case = crate::support::with_braking_length(0.5 + 0.01 * i as f64);
                    let r = client
                        .post(format!("{base}/api/v1/cases"))
                        .json(&case)
                        .send()
                        .await
                        .expect("submit reaches the server");
                    let body = unlocked_reply(r, 202, &format!("submit {i}")).await;
                    let id: Value = serde_json::from_str(&body).unwrap();
                    ids.push(id["id"].as_str().unwrap().to_string());
                    let r = client
                        .get(format!("{base}/api/v1/cases?limit=50"))
                        .send()
                        .await
                        .expect("list reaches the server");
                    unlocked_reply(r, 200, "list").await;
                }
            })
        })
        .collect();
    let mut ids = Vec::new();
    for c in clients {
        ids.extend(c.await.unwrap());
    }
    assert_eq!(ids.len(), CASES);

    // Every case ends succeeded.
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let r = client
            .get(format!("{base}/api/v1/cases?limit=100"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        let page: Value = r.json().await.unwrap();
        let items = page["items"].as_array().unwrap();
        assert!(
            items.iter().all(|i| i["status"] != "failed"),
            "a case failed: {items:?}"
        );
        if items.len() == CASES && items.iter().all(|i| i["status"] == "succeeded") {
            break;
        }
        assert!(Instant::now() < deadline, "cases did not finish: {items:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    for mut child in children.drain(..) {
        let pid = child.id().to_string();
        assert!(Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success());
        let exit = child.wait().unwrap();
        assert!(exit.success(), "graceful stop exited with {exit}");
    }

    // Each job was claimed once, never lapsed, and stored one result.
    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    let jobs: Vec<(String, String, i64, i64, Option<String>)> =
        sqlx::query_as("SELECT id, status, attempts, crashes, lease_owner FROM jobs ORDER BY id")
            .fetch_all(&pool)
            .await
            .unwrap();
    assert_eq!(jobs.len(), CASES);
    for (id, status, attempts, crashes, owner) in &jobs {
        assert_eq!(status, "succeeded", "{id}");
        assert_eq!(
            (*attempts, *crashes),
            (1, 0),
            "{id} did not run exactly once"
        );
        assert_eq!(owner, &None, "{id}: a finished job holds no lease");
    }
    let results: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM results")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(results, CASES as i64, "one result per case");

    // No log line of any process mentions a lock, and none is an error.
    for name in ["serve", "worker-0", "worker-1", "worker-2"] {
        let text = std::fs::read_to_string(log(name)).unwrap();
        for line in text.lines() {
            let lower = line.to_lowercase();
            assert!(!lower.contains("locked"), "{name}: {line}");
            assert!(!line.contains("ERROR"), "{name}: {line}");
        }
    }
}
