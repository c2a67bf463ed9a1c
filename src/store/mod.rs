//! The store: the only place SQL lives. Jobs (one header table for every kind, each
//! kind's payload beside it), study evaluations, run results (keyed by canonical case
//! hash) and the durable job queue, in SQLite (WAL).
//!
//! The API is narrow on purpose: plain structs in, typed rows out (`sqlx::FromRow`), JSON
//! documents as text. The database is SQLite (a file, the embedded default) or
//! PostgreSQL (a `postgres://` URL, shared by many processes): one [`Store`] over either
//! pool, the same statements on both (`$N` parameters, `UPDATE … RETURNING`,
//! `ON CONFLICT`), and what differs between the two written once, in [`Dialect`].

mod dialect;
mod inflight;
mod jobs;
mod queue;
mod results;

pub use inflight::{Ended, Queued};
pub use jobs::{
    CasePayload, CaseRow, Insert, Job, JobHeader, NewJob, NewPayload, Payload, StudyPayload,
    StudyRow,
};
pub use queue::{
    CancelOutcome, ClaimedJob, Crashed, JobKind, Suspects, MAX_CRASHES, MAX_DRIVER_CRASHES,
};
pub use results::{compress, decompress, ResultPart, StoredOutput, StoredSeries};

pub(crate) use dialect::with_pool;
pub use dialect::Dialect;

use serde::{Deserialize, Serialize};
use sqlx::postgres::{PgConnectOptions, PgPoolOptions};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{PgPool, SqlitePool};
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

/// Why the store could not do something.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migrations: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("bad database location `{0}`")]
    Location(String),
    #[error(transparent)]
    Status(#[from] UnknownStatus),
    /// A stored value that does not decode (a series that does not decompress).
    #[error("{0}")]
    Corrupt(String),
}

/// A status name that is none of [`JobStatus::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown status `{0}` (expected queued, running, succeeded, failed or cancelled)")]
pub struct UnknownStatus(pub String);

/// Life cycle of a case or a study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// Whether the job can still change (queued or running).
    pub fn is_active(self) -> bool {
        matches!(self, JobStatus::Queued | JobStatus::Running)
    }
}

impl FromStr for JobStatus {
    type Err = UnknownStatus;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        JobStatus::ALL
            .into_iter()
            .find(|st| st.as_str() == s)
            .ok_or_else(|| UnknownStatus(s.to_string()))
    }
}

impl TryFrom<String> for JobStatus {
    type Error = UnknownStatus;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

/// The pool of one backend.
#[derive(Clone, Debug)]
pub(crate) enum Pool {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// Handle to the database; cheap to clone.
#[derive(Clone, Debug)]
pub struct Store {
    pool: Pool,
    /// For an in-memory SQLite database, a connection held open beside the pool: the
    /// database lives as long as one connection to it does, and the pool may close its
    /// connection (sqlx closes one a cancelled query left in an unknown state).
    _anchor: Option<Arc<std::sync::Mutex<sqlx::SqliteConnection>>>,
}

impl Store {
    /// Open the database at `location`: a `postgres://…` (or `postgresql://…`) URL is a
    /// PostgreSQL database (its migrations are those of `migrations/postgres/`); anything
    /// else is SQLite ([`Store::open_sqlite`]).
    pub async fn open(location: &str) -> Result<Store, StoreError> {
        if Dialect::of_location(location) == Dialect::Postgres {
            Self::open_postgres(location).await
        } else {
            Self::open_sqlite(location).await
        }
    }

    /// Connect to the PostgreSQL database of the URL `location` and apply the migrations
    /// of `migrations/postgres/` (concurrent starts are serialised by the migrator's
    /// advisory lock).
    async fn open_postgres(location: &str) -> Result<Store, StoreError> {
        let options = PgConnectOptions::from_str(location)
            .map_err(|_| StoreError::Location(location.to_string()))?;
        let pool_options = || {
            PgPoolOptions::new()
                .max_connections(10)
                .acquire_timeout(Duration::from_secs(30))
        };
        // A result's series is megabytes of JSON text: PostgreSQL compresses it (TOAST)
        // in the backend that inserts it, with pglz by default, ~6 times the CPU of lz4
        // (measured: 200 ms against 35 ms for a 3.6 MB series), which every other query
        // of a 2-core server then waits behind. A server without lz4 (or before 14)
        // refuses the setting: keep its default then.
        let lz4 = options
            .clone()
            .options([("default_toast_compression", "lz4")]);
        let pool = match pool_options().connect_with(lz4).await {
            Ok(pool) => pool,
            Err(sqlx::Error::Database(e)) => {
                tracing::info!(error = %e, "PostgreSQL without lz4 compression: its default");
                pool_options().connect_with(options).await?
            }
            Err(e) => return Err(e.into()),
        };
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        Ok(Store {
            pool: Pool::Postgres(pool),
            _anchor: None,
        })
    }

    /// Open (creating if missing) the SQLite database at `location` — a file path or a
    /// `sqlite://…` URL — in WAL mode with a busy timeout, and apply the migrations of
    /// `migrations/`. `sqlite::memory:` (or `:memory:`) is a private in-memory database
    /// on one connection, for tests.
    pub async fn open_sqlite(location: &str) -> Result<Store, StoreError> {
        let memory = matches!(location, ":memory:" | "sqlite::memory:");
        let options = if memory {
            SqliteConnectOptions::from_str("sqlite::memory:")
                .map_err(|_| StoreError::Location(location.to_string()))?
        } else if location.starts_with("sqlite:") {
            SqliteConnectOptions::from_str(location)
                .map_err(|_| StoreError::Location(location.to_string()))?
        } else {
            SqliteConnectOptions::new().filename(location)
        };
        let options = options
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(30))
            .foreign_keys(true);
        // An in-memory database (sqlx names it, shared-cache, per options) lives as long
        // as a connection to it: one is held open beside the pool, which keeps its own.
        let anchor = if memory {
            let connection = sqlx::ConnectOptions::connect(&options).await?;
            Some(Arc::new(std::sync::Mutex::new(connection)))
        } else {
            None
        };
        let pool_options = || {
            if memory {
                SqlitePoolOptions::new()
                    .max_connections(1)
                    .min_connections(1)
                    .idle_timeout(None)
                    .max_lifetime(None)
            } else {
                SqlitePoolOptions::new().max_connections(8)
            }
        };
        // Processes opening a new file together: a connection's set-up (the switch to
        // WAL) can find the file locked by another's, and SQLite answers that at once
        // rather than through the busy timeout (seen as a worker that exited at start,
        // one start in about two hundred on a loaded machine). Try again, as the queue's
        // statements do.
        let pool = dialect::retry_busy(|| pool_options().connect_with(options.clone())).await?;
        // SQLite's migrator takes no lock: processes starting together on a new file may
        // race to apply the same migration, and the loser's transaction (rolled back)
        // fails. Run again, it finds the migration applied.
        let mut attempt = 0;
        while let Err(e) = sqlx::migrate!("./migrations").run(&pool).await {
            attempt += 1;
            if attempt == 3 {
                return Err(e.into());
            }
            tracing::debug!(error = %e, "migrating: run again (another process migrating?)");
            tokio::time::sleep(Duration::from_millis(100 * attempt)).await;
        }
        Ok(Store {
            pool: Pool::Sqlite(pool),
            _anchor: anchor,
        })
    }

    /// Which backend this store is on (the SQL that differs between them).
    pub fn dialect(&self) -> Dialect {
        match self.pool {
            Pool::Sqlite(_) => Dialect::Sqlite,
            Pool::Postgres(_) => Dialect::Postgres,
        }
    }

    pub(crate) fn backend(&self) -> &Pool {
        &self.pool
    }
}

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// RFC 3339 UTC timestamp (`2026-12-12T05:01:02.345Z`) of milliseconds since the epoch.
pub fn rfc3339(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let millis = ms.rem_euclid(1000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// Proleptic Gregorian date of a day count since 1970-01-01 (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_matches_known_instants() {
        // Source: `date -u -d @0` and `date -u -d @1781240462.345 +%FT%T.%3NZ`.
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(1_781_240_462_345), "2026-06-12T05:01:02.345Z");
        assert_eq!(rfc3339(951_782_400_000), "2000-02-29T00:00:00.000Z");
    }

    #[test]
    fn status_round_trips() {
        for st in JobStatus::ALL {
            assert_eq!(st.as_str().parse::<JobStatus>(), Ok(st));
        }
        assert!("done".parse::<JobStatus>().is_err());
    }
}
