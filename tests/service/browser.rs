//! The dashboard in a real browser against the real server: starts the `catapult serve`
//! binary on a free loopback port with a temporary database, then runs a Node test
//! (playwright-core driving Debian's headless Chromium) with the server's URL in
//! `CATAPULT_URL`, and fails if it fails: `tests/browser/dashboard.test.mjs` (cases,
//! charts, field, studies) and `tests/browser/bench.test.mjs` (the live bench; it prints
//! the p50 and p95 input-to-redraw times: `cargo test --test service browser::bench -- --nocapture`).
//!
//! Needs `node`/`npm` and `/usr/bin/chromium` (or `CHROMIUM=/path`); `.ci/run` installs
//! them (`apt-get install -y nodejs npm chromium`). npm dependencies are installed with
//! `npm ci` from the lockfile when `tests/browser/node_modules` is missing.

use std::fs::File;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The running server; killed when dropped.
struct Server {
    child: Child,
    url: String,
    log: PathBuf,
    _dir: tempfile::TempDir,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Server {
    /// The last few kilobytes of the server's output, for failure messages.
    fn log_tail(&self) -> String {
        let bytes = std::fs::read(&self.log).unwrap_or_default();
        let start = bytes.len().saturating_sub(4000);
        String::from_utf8_lossy(&bytes[start..]).into_owned()
    }
}

fn browser_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser")
}

fn chromium_path() -> PathBuf {
    std::env::var_os("CHROMIUM").map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from)
}

/// Fails with how to install what is missing.
fn require_tools() {
    let node = Command::new("node").arg("--version").output();
    assert!(
        node.is_ok_and(|o| o.status.success()),
        "the browser test needs Node.js: `apt-get install -y nodejs npm` (.ci/run installs it)"
    );
    let chromium = chromium_path();
    assert!(
        chromium.exists(),
        "the browser test needs Chromium at {}: `apt-get install -y chromium` (Debian's package; \
         .ci/run installs it), or set CHROMIUM=/path/to/chromium",
        chromium.display()
    );
}

fn install_npm_deps(dir: &Path) {
    if dir.join("node_modules/playwright-core").exists() {
        return;
    }
    let status = Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund"])
        .current_dir(dir)
        .status()
        .expect("running `npm ci` in tests/browser (is npm installed? `apt-get install -y npm`)");
    assert!(status.success(), "`npm ci` in tests/browser failed");
}

fn free_loopback_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("binding a loopback port");
    listener.local_addr().expect("local address").port()
}

/// `GET /healthz` answered 200.
fn healthy(addr: SocketAddr) -> bool {
    let Ok(mut stream) = TcpStream::connect_timeout(&addr, Duration::from_millis(500)) else {
        return false;
    };
    let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
    let request = format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    if stream.write_all(request.as_bytes()).is_err() {
        return false;
    }
    let mut response = String::new();
    let _ = stream.read_to_string(&mut response);
    response.starts_with("HTTP/1.1 200")
}

fn start_server() -> Server {
    let dir = tempfile::tempdir().expect("temp dir");
    let port = free_loopback_port();
    let addr: SocketAddr = format!("127.0.0.1:{port}").parse().expect("address");
    let log = dir.path().join("server.log");
    let log_file = File::create(&log).expect("server log");
    let child = Command::new(env!("CARGO_BIN_EXE_catapult"))
        .arg("serve")
        .args(["--bind", &addr.to_string()])
        .arg("--database")
        .arg(dir.path().join("catapult.db"))
        .args(["--workers", "2"])
        .env_remove("CATAPULT_TOKEN")
        .env("RUST_LOG", "info")
        .stdout(Stdio::from(log_file.try_clone().expect("log handle")))
        .stderr(Stdio::from(log_file))
        .spawn()
        .expect("starting `catapult serve`");
    let mut server = Server {
        child,
        url: format!("http://{addr}"),
        log,
        _dir: dir,
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    while !healthy(addr) {
        if let Ok(Some(status)) = server.child.try_wait() {
            panic!("`catapult serve` exited ({status}):\n{}", server.log_tail());
        }
        assert!(
            Instant::now() < deadline,
            "`catapult serve` did not answer /healthz within 30 s:\n{}",
            server.log_tail()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    server
}

/// One browser test at a time: the bench test measures latencies, which a second
/// Chromium and server beside it would distort.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Run `tests/browser/<script>` against a fresh server.
fn run_browser_test(script: &str) {
    let _turn = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    require_tools();
    let dir = browser_dir();
    install_npm_deps(&dir);
    let server = start_server();
    let status = Command::new("node")
        .arg(script)
        .current_dir(&dir)
        .env("CATAPULT_URL", &server.url)
        .env("CHROMIUM", chromium_path())
        .status()
        .unwrap_or_else(|e| panic!("running node tests/browser/{script}: {e}"));
    assert!(
        status.success(),
        "the browser test {script} failed ({status}); screenshots in tests/browser/screenshots/. \
         Server log tail:\n{}",
        server.log_tail()
    );
}

#[test]
fn dashboard_in_headless_chromium() {
    run_browser_test("dashboard.test.mjs");
}

#[test]
fn bench_in_headless_chromium() {
    run_browser_test("bench.test.mjs");
}
