//! The store's queries on both backends, a real PostgreSQL (the throw-away cluster of
//! scripts/pg-cluster.sh, its URL in CATAPULT_TEST_PG_URL; skipped with a printed reason
//! when unset) and a SQLite file: the order and totals of a page of jobs, and a result's
//! compressed series read back in pieces. Shared with `service_postgres`: the cluster's
//! URL, a fresh database on it, a bare queued case.

use catapult::store::{JobKind, NewJob, NewPayload, Store, Suspects};
use sqlx::postgres::PgPool;

/// The cluster's URL, or None (and why) when the tests run without one.
pub(crate) fn cluster_url() -> Option<String> {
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
pub(crate) async fn fresh_database(cluster: &str) -> String {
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

/// Queue a bare case job (an empty document: nothing solves it) named by its id.
pub(crate) async fn queue_case(store: &Store, id: &str, case_hash: String) {
    let job = NewJob {
        id: id.into(),
        name: id.into(),
        document: "{}".into(),
        payload: NewPayload::Case {
            case_hash,
            fidelity: "lumped".into(),
        },
    };
    store.insert(&job, 1000, 100_000).await.expect("insert");
}

/// A page of jobs is newest first (ties of one millisecond by arrival), with and without
/// a status filter, and counts what it filters: the page's ids are chosen on `jobs` alone
/// and joined after (`Store::list`), on either store.
async fn pages_are_newest_first_filtered_or_not(store: &Store) {
    use catapult::store::{CasePayload, JobStatus};
    let ids: Vec<String> = (0..12).map(|i| format!("page-{i:02}")).collect();
    for (i, id) in ids.iter().enumerate() {
        queue_case(store, id, format!("hash-{i}")).await;
    }
    // The claim takes the oldest first: these four are then the running ones.
    for _ in 0..4 {
        store
            .claim(JobKind::Case, "pager", 60_000, 5, Suspects::Exclude)
            .await
            .expect("claim")
            .expect("a queued job");
    }
    let page = |rows: Vec<catapult::store::Job<CasePayload>>| -> Vec<String> {
        rows.into_iter().map(|j| j.header.id).collect()
    };
    let (rows, total) = store.list::<CasePayload>(None, 5, 2).await.expect("page");
    assert_eq!(total, 12);
    assert_eq!(
        page(rows),
        ["page-09", "page-08", "page-07", "page-06", "page-05"]
    );
    let (rows, total) = store
        .list::<CasePayload>(Some(JobStatus::Running), 2, 1)
        .await
        .expect("filtered page");
    assert_eq!(total, 4);
    assert_eq!(page(rows), ["page-02", "page-01"]);
    let (rows, total) = store
        .list::<CasePayload>(Some(JobStatus::Queued), 20, 0)
        .await
        .expect("filtered page");
    assert_eq!(total, 8);
    assert_eq!(
        page(rows),
        ids[4..].iter().rev().cloned().collect::<Vec<_>>()
    );
    let (rows, _) = store
        .list::<CasePayload>(None, 5, 12)
        .await
        .expect("past the end");
    assert!(rows.is_empty());
}

/// A store on a fresh database of the cluster (None, and why, without one).
async fn postgres_store() -> Option<Store> {
    let cluster = cluster_url()?;
    Some(
        Store::open(&fresh_database(&cluster).await)
            .await
            .expect("open"),
    )
}

/// A store on a fresh SQLite file in `dir`.
async fn sqlite_store(dir: &tempfile::TempDir) -> Store {
    let path = dir.path().join("store.db");
    Store::open(path.to_str().expect("a UTF-8 path"))
        .await
        .expect("open")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_are_newest_first_on_postgres() {
    let Some(store) = postgres_store().await else {
        return;
    };
    pages_are_newest_first_filtered_or_not(&store).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_are_newest_first_on_sqlite() {
    let dir = tempfile::tempdir().expect("temp dir");
    pages_are_newest_first_filtered_or_not(&sqlite_store(&dir).await).await;
}

/// A result's series is stored compressed and read back in pieces of bytes (what the
/// series endpoint streams) that join to the stored frame, which decompresses to the
/// JSON that was stored; on either store.
async fn series_is_stored_compressed_and_read_in_pieces(store: &Store) {
    use catapult::store::{compress, ResultPart, StoredOutput, StoredSeries};
    // A series-like JSON text of 20 000 numbers, not all alike.
    let numbers: Vec<String> = (0..20_000)
        .map(|i| format!("{}", (i as f64 * 0.37).sin() * 1e5))
        .collect();
    let json = format!("{{\"t\":[{}]}}", numbers.join(","));
    let out = StoredOutput {
        fidelity: "lumped".into(),
        feasible: true,
        metrics: "{}".into(),
        result: "{}".into(),
        series_zstd: Some(compress(&json)),
        frames: None,
        frame_parts: Vec::new(),
    };
    store.put_result("hash-series", &out).await.expect("put");
    let compressed = out.series_zstd.clone().expect("compressed");
    let len = store
        .result_part_len("hash-series", ResultPart::SeriesZstd)
        .await
        .expect("length")
        .expect("a compressed series");
    assert_eq!(len as usize, compressed.len());
    assert!(len as usize * 2 < json.len(), "{len} of {}", json.len());
    let mut joined = Vec::new();
    while (joined.len() as i64) < len {
        let piece = store
            .result_part_piece(
                "hash-series",
                ResultPart::SeriesZstd,
                joined.len() as i64,
                1000,
            )
            .await
            .expect("a piece");
        assert!(!piece.is_empty() && piece.len() <= 1000);
        joined.extend(piece);
    }
    assert_eq!(joined, compressed);
    let stored = store
        .series("hash-series")
        .await
        .expect("read")
        .expect("a row");
    assert!(matches!(stored, StoredSeries::Zstd(_)));
    assert_eq!(stored.into_json().expect("decompresses"), json);
    // No such result: no length, no series.
    assert_eq!(
        store
            .result_part_len("hash-none", ResultPart::SeriesZstd)
            .await
            .expect("length"),
        None
    );
    assert!(store.series("hash-none").await.expect("read").is_none());
    assert_eq!(store.series_kept("hash-none").await.expect("read"), None);
    assert_eq!(
        store.series_kept("hash-series").await.expect("read"),
        Some(true)
    );

    // A result stored without its series (a study's evaluation) says so, and takes one
    // later, once; a row that keeps its series is left as it is.
    let bare = StoredOutput {
        series_zstd: None,
        ..out.clone()
    };
    store.put_result("hash-bare", &bare).await.expect("put");
    assert_eq!(
        store.series_kept("hash-bare").await.expect("read"),
        Some(false)
    );
    assert_eq!(
        store
            .result_part_len("hash-bare", ResultPart::SeriesZstd)
            .await
            .expect("length"),
        None
    );
    store
        .put_series("hash-bare", &compressed)
        .await
        .expect("put series");
    assert_eq!(
        store.series_kept("hash-bare").await.expect("read"),
        Some(true)
    );
    let later = store
        .series("hash-bare")
        .await
        .expect("read")
        .expect("a row");
    assert_eq!(later.into_json().expect("decompresses"), json);
    store
        .put_series("hash-series", &compress("{}"))
        .await
        .expect("put series");
    let kept = store
        .series("hash-series")
        .await
        .expect("read")
        .expect("a row");
    assert_eq!(
        kept.into_json().expect("decompresses"),
        json,
        "not replaced"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn series_is_stored_compressed_on_postgres() {
    let Some(store) = postgres_store().await else {
        return;
    };
    series_is_stored_compressed_and_read_in_pieces(&store).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn series_is_stored_compressed_on_sqlite() {
    let dir = tempfile::tempdir().expect("temp dir");
    series_is_stored_compressed_and_read_in_pieces(&sqlite_store(&dir).await).await;
}
