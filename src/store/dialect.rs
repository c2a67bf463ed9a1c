//! What differs between SQLite and PostgreSQL, in one place: every statement of the store
//! is written once, with `$N` parameters (both drivers take them), and asks [`Dialect`]
//! for the few fragments that are not common SQL. [`with_pool!`] runs one body of code on
//! whichever pool the store holds (the body is compiled once per backend, so every row
//! type decodes natively on both).

/// The backend of a store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Sqlite,
    Postgres,
}

impl Dialect {
    /// The backend a `--database` value names: a `postgres://` or `postgresql://` URL is
    /// PostgreSQL; a file path or a `sqlite:` URL is SQLite.
    pub fn of_location(location: &str) -> Dialect {
        let lower = location.trim_start().to_ascii_lowercase();
        if lower.starts_with("postgres://") || lower.starts_with("postgresql://") {
            Dialect::Postgres
        } else {
            Dialect::Sqlite
        }
    }

    /// `location` fit for a log line: a URL's password replaced by `***`.
    pub fn redact(location: &str) -> String {
        let Some((scheme, rest)) = location.split_once("://") else {
            return location.to_string();
        };
        let (authority, path) = rest.split_at(rest.find('/').unwrap_or(rest.len()));
        match authority.rsplit_once('@') {
            Some((userinfo, host)) => match userinfo.split_once(':') {
                Some((user, _)) => format!("{scheme}://{user}:***@{host}{path}"),
                None => location.to_string(),
            },
            None => location.to_string(),
        }
    }

    /// The column that orders jobs created in the same millisecond by arrival.
    pub fn arrival(self) -> &'static str {
        match self {
            Dialect::Sqlite => "rowid",
            // migrations/postgres: an identity column (PostgreSQL has no rowid).
            Dialect::Postgres => "seq",
        }
    }

    /// What the claim's inner `SELECT` adds so that concurrent claims skip each other's
    /// candidate rows instead of queueing on them (SQLite has one writer at a time: its
    /// single-statement claim needs nothing).
    pub fn skip_locked(self) -> &'static str {
        match self {
            Dialect::Sqlite => "",
            Dialect::Postgres => " FOR UPDATE SKIP LOCKED",
        }
    }

    /// What a `SELECT` of a transaction adds to lock the rows it reads until the
    /// transaction ends (SQLite's writer holds the whole database already).
    pub fn for_update(self) -> &'static str {
        match self {
            Dialect::Sqlite => "",
            Dialect::Postgres => " FOR UPDATE",
        }
    }

    /// The text at `path` (dot-separated keys) of the JSON text column `column`.
    pub fn json_text(self, column: &str, path: &[&str]) -> String {
        match self {
            Dialect::Sqlite => format!("json_extract({column}, '$.{}')", path.join(".")),
            Dialect::Postgres => format!("({column}::jsonb #>> '{{{}}}')", path.join(",")),
        }
    }

    /// Length in bytes of the text (UTF-8) or blob column `column`.
    pub fn byte_length(self, column: &str) -> String {
        match self {
            Dialect::Sqlite => format!("LENGTH(CAST({column} AS BLOB))"),
            Dialect::Postgres => format!("CAST(octet_length({column}) AS BIGINT)"),
        }
    }

    /// The bytes of the text column `column` from 1-based byte `from`, `len` of them
    /// (parameters), as a blob.
    pub fn byte_substr(self, column: &str, from: &str, len: &str) -> String {
        match self {
            Dialect::Sqlite => format!("SUBSTR(CAST({column} AS BLOB), {from}, {len})"),
            Dialect::Postgres => {
                format!("substring(convert_to({column}, 'UTF8') FROM {from}::int FOR {len}::int)")
            }
        }
    }

    /// The bytes of the blob column `column` from 1-based byte `from`, `len` of them
    /// (parameters).
    pub fn blob_substr(self, column: &str, from: &str, len: &str) -> String {
        match self {
            Dialect::Sqlite => format!("SUBSTR({column}, {from}, {len})"),
            Dialect::Postgres => format!("substring({column} FROM {from}::int FOR {len}::int)"),
        }
    }
}

/// The PostgreSQL channel on which every process announces jobs it queued (the payload
/// is the kind), so that idle workers on other machines claim them at once.
pub const QUEUED_CHANNEL: &str = "catapult_queued";

impl super::Store {
    /// Tell every process listening ([`Store::listen_queued`]) that jobs of `kinds` were
    /// queued. PostgreSQL only (`pg_notify`); on SQLite the processes poll. Best effort:
    /// a failed notification leaves the job to the next poll.
    pub(crate) async fn announce_queued(&self, kinds: &[super::JobKind]) {
        if let super::Pool::Postgres(pool) = self.backend() {
            for kind in kinds {
                let sent = sqlx::query("SELECT pg_notify($1, $2)")
                    .bind(QUEUED_CHANNEL)
                    .bind(kind.as_str())
                    .execute(pool)
                    .await;
                if let Err(e) = sent {
                    tracing::warn!(error = %e, "announcing a queued job failed");
                }
            }
        }
    }

    /// PostgreSQL: a listener on `QUEUED_CHANNEL` (its own connection, re-established
    /// by sqlx when lost). None on SQLite.
    pub async fn listen_queued(
        &self,
    ) -> Result<Option<sqlx::postgres::PgListener>, super::StoreError> {
        let super::Pool::Postgres(pool) = self.backend() else {
            return Ok(None);
        };
        let mut listener = sqlx::postgres::PgListener::connect_with(pool).await?;
        listener.listen(QUEUED_CHANNEL).await?;
        Ok(Some(listener))
    }
}

/// Whether `e` is SQLite's "database is locked" or "database table is locked" (any of
/// their extended codes: `SQLITE_BUSY` 5, `SQLITE_LOCKED` 6 and their variants such as
/// `SQLITE_BUSY_SNAPSHOT` 517): another process held the lock past the busy timeout, or a
/// transaction could not take the write lock without a deadlock. The statement did
/// nothing and may be run again. Never true of a PostgreSQL error.
pub(crate) fn is_busy(e: &sqlx::Error) -> bool {
    let sqlx::Error::Database(db) = e else {
        return false;
    };
    if db.try_downcast_ref::<sqlx::sqlite::SqliteError>().is_none() {
        return false;
    }
    let code = db.code().and_then(|c| c.parse::<i32>().ok()).unwrap_or(0);
    matches!(code & 0xff, 5 | 6) || db.message().contains("database is locked")
}

/// The longest a statement is run again while SQLite answers busy (on top of each
/// connection's own busy timeout).
const BUSY_RETRY_FOR: std::time::Duration = std::time::Duration::from_secs(60);

/// Run `op` (one statement, or a transaction, that did nothing when it failed) until it
/// does not fail with [`is_busy`], waiting 5 ms, then twice as long each time up to
/// 250 ms, for at most [`BUSY_RETRY_FOR`]. On SQLite shared by several processes, a
/// claim, a lease renewal or the end of a job thus waits its turn instead of failing.
pub(crate) async fn retry_busy<T, E, F, Fut>(mut op: F) -> Result<T, E>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, E>>,
    E: BusyError,
{
    let start = std::time::Instant::now();
    let mut pause = std::time::Duration::from_millis(5);
    loop {
        match op().await {
            Err(e) if e.is_busy() && start.elapsed() < BUSY_RETRY_FOR => {
                tracing::debug!("SQLite busy: retrying in {pause:?}");
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(std::time::Duration::from_millis(250));
            }
            other => return other,
        }
    }
}

/// An error that may be SQLite's "busy" ([`is_busy`]).
pub(crate) trait BusyError {
    fn is_busy(&self) -> bool;
}

impl BusyError for sqlx::Error {
    fn is_busy(&self) -> bool {
        is_busy(self)
    }
}

impl BusyError for super::StoreError {
    fn is_busy(&self) -> bool {
        match self {
            super::StoreError::Database(e) => is_busy(e),
            super::StoreError::Migrate(sqlx::migrate::MigrateError::Execute(e)) => is_busy(e),
            _ => false,
        }
    }
}

/// Run `$body` with `$pool` bound to the store's pool, whichever the backend: the body is
/// written once and compiled for each.
macro_rules! with_pool {
    ($store:expr, $pool:ident => $body:expr) => {
        match $store.backend() {
            $crate::store::Pool::Sqlite($pool) => $body,
            $crate::store::Pool::Postgres($pool) => $body,
        }
    };
}
pub(crate) use with_pool;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_location_names_the_backend() {
        assert_eq!(Dialect::of_location("postgres://u@h/db"), Dialect::Postgres);
        assert_eq!(Dialect::of_location("postgresql://h/db"), Dialect::Postgres);
        assert_eq!(Dialect::of_location("catapult.db"), Dialect::Sqlite);
        assert_eq!(Dialect::of_location("sqlite://x.db"), Dialect::Sqlite);
        assert_eq!(Dialect::of_location(":memory:"), Dialect::Sqlite);
    }

    #[test]
    fn a_password_never_reaches_a_log() {
        assert_eq!(
            Dialect::redact("postgres://u:s3cret@h:5432/db?sslmode=require"),
            "postgres://u:***@h:5432/db?sslmode=require"
        );
        assert_eq!(Dialect::redact("postgres://u@h/db"), "postgres://u@h/db");
        assert_eq!(Dialect::redact("catapult.db"), "catapult.db");
    }

    #[test]
    fn json_paths_in_each_dialect() {
        assert_eq!(
            Dialect::Sqlite.json_text("d", &["objective", "metric"]),
            "json_extract(d, '$.objective.metric')"
        );
        assert_eq!(
            Dialect::Postgres.json_text("d", &["objective", "metric"]),
            "(d::jsonb #>> '{objective,metric}')"
        );
    }
}
