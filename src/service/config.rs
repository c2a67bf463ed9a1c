//! Service configuration: one clap struct, every option also an environment variable.

use crate::case::Budget;
use crate::solver::RunBudget;
use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

/// A bearer token; never printed (its `Debug` and `Display` are redacted).
#[derive(Clone, PartialEq, Eq)]
pub struct BearerToken(String);

impl BearerToken {
    /// Whether `presented` is this token (compared in constant time).
    pub fn matches(&self, presented: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), presented.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

impl FromStr for BearerToken {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.is_empty() {
            Err("the token must not be empty".into())
        } else {
            Ok(BearerToken(s.to_string()))
        }
    }
}

impl fmt::Debug for BearerToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("BearerToken(<redacted>)")
    }
}

impl fmt::Display for BearerToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("<redacted>")
    }
}

/// How the solver threads are scheduled (`--solver-priority`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SolverPriority {
    /// `SCHED_IDLE`: the core goes to any other runnable thread first, at once.
    Idle,
    /// Nice +10: a tenth of the weight of a normal thread.
    Low,
    /// As every other thread.
    Normal,
}

/// Where a study's evaluations run (`--distribute-studies`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DistributeStudies {
    /// `on` for PostgreSQL, `off` for SQLite.
    Auto,
    /// As batch jobs in the queue, claimed by every worker on the database.
    On,
    /// On the solver pool of the process that runs the study.
    Off,
}

/// `catapult serve`: the REST API, the dashboard and the workers.
#[derive(Debug, Clone, clap::Parser)]
#[command(name = "serve")]
pub struct ServiceConfig {
    /// Address to listen on.
    #[arg(long, env = "CATAPULT_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// The database: a SQLite file path (created if missing) or `sqlite://…` URL, or a
    /// PostgreSQL `postgres://user@host:port/db` URL (shared by any number of `serve`
    /// and `worker` processes).
    #[arg(long, env = "CATAPULT_DATABASE", default_value = "catapult.db")]
    pub database: String,
    /// Solver worker threads; default: the number of cores. 0: no local solver (the API
    /// and the dashboard only; `catapult worker` processes on the same database run the
    /// jobs).
    #[arg(long, env = "CATAPULT_WORKERS")]
    pub workers: Option<usize>,
    /// How the solver threads are scheduled beside the API's: `idle` (SCHED_IDLE: they
    /// run only when no other thread of the machine wants the core, so a request never
    /// waits behind a solve), `low` (nice +10) or `normal`. Linux; elsewhere ignored.
    #[arg(long, env = "CATAPULT_SOLVER_PRIORITY", value_enum, default_value_t = SolverPriority::Idle)]
    pub solver_priority: SolverPriority,
    /// Studies run at once (their evaluations share the solver workers).
    #[arg(long, env = "CATAPULT_STUDY_RUNNERS", default_value_t = 2)]
    pub study_runners: usize,
    /// Where a study's evaluations (its cache misses) run: `on`, as batch jobs in the
    /// queue that every `serve` and `worker` on the database claims; `off`, on the solver
    /// pool of the process running the study (the faster one on one machine); `auto`:
    /// `on` for PostgreSQL, `off` for SQLite. Identical cases in flight are computed
    /// once either way.
    #[arg(long, env = "CATAPULT_DISTRIBUTE_STUDIES", value_enum, default_value_t = DistributeStudies::Auto)]
    pub distribute_studies: DistributeStudies,
    /// Bearer token every POST must present; none = open. Prefer the environment
    /// variable or `--token-file`: a command-line argument shows in `ps`.
    #[arg(long, env = "CATAPULT_TOKEN", hide_env_values = true)]
    pub token: Option<BearerToken>,
    /// Read the bearer token from this file (its first line).
    #[arg(long, env = "CATAPULT_TOKEN_FILE", conflicts_with = "token")]
    pub token_file: Option<PathBuf>,
    /// `Host` names (with port) the service answers besides its bound address
    /// (`localhost:PORT` too when bound to loopback); comma-separated. Bound to an
    /// unspecified address (0.0.0.0) with none given, any host is accepted.
    #[arg(long, env = "CATAPULT_ALLOWED_HOSTS", value_delimiter = ',')]
    pub allowed_hosts: Vec<String>,
    /// Origins (`scheme://host:port`) besides the service's own that may POST;
    /// comma-separated.
    #[arg(long, env = "CATAPULT_ALLOWED_ORIGINS", value_delimiter = ',')]
    pub allowed_origins: Vec<String>,
    /// Most open connections; more are closed at once (and logged).
    #[arg(long, env = "CATAPULT_MAX_CONNECTIONS", default_value_t = 256)]
    pub max_connections: usize,
    /// Longest time a client may take to send a request's headers (s); the connection is
    /// closed then. It also bounds an idle keep-alive connection's wait for its next request.
    #[arg(long, env = "CATAPULT_HEADER_TIMEOUT_SECONDS", default_value_t = 10.0)]
    pub header_timeout_seconds: f64,
    /// Longest a connection may stay open without a request in progress (s).
    #[arg(long, env = "CATAPULT_IDLE_TIMEOUT_SECONDS", default_value_t = 60.0)]
    pub idle_timeout_seconds: f64,
    /// Longest request target (bytes); longer ones get 414.
    #[arg(long, env = "CATAPULT_MAX_URI_BYTES", default_value_t = 8192)]
    pub max_uri_bytes: usize,
    /// Most new cases (and, separately, studies) recorded in any hour, cached or not;
    /// more get 429.
    #[arg(long, env = "CATAPULT_MAX_NEW_PER_HOUR", default_value_t = 20_000)]
    pub max_new_per_hour: i64,
    /// Largest body of one read of stored output (frames); more needs `?every=N`.
    #[arg(long, env = "CATAPULT_MAX_RESPONSE_BYTES", default_value_t = 256 << 20)]
    pub max_response_bytes: u64,
    /// Largest request body (bytes).
    #[arg(long, env = "CATAPULT_MAX_BODY_BYTES", default_value_t = 1 << 20)]
    pub max_body_bytes: usize,
    /// Most queued cases (and, separately, studies); more get 429.
    #[arg(long, env = "CATAPULT_MAX_QUEUE", default_value_t = 1000)]
    pub max_queue: i64,
    /// Lease of a running job (s); renewed while it runs, taken back when it lapses.
    #[arg(long, env = "CATAPULT_LEASE_SECONDS", default_value_t = 15.0)]
    pub lease_seconds: f64,
    /// Budget: longest `solver.t_end` of a case (s).
    #[arg(long, env = "CATAPULT_MAX_T_END", default_value_t = Budget::default().max_t_end)]
    pub max_t_end: f64,
    /// Budget: most field frames of an axisymmetric run.
    #[arg(long, env = "CATAPULT_MAX_FRAMES", default_value_t = Budget::default().max_frames)]
    pub max_frames: usize,
    /// Budget: most cell updates (cells × estimated steps) of an axisymmetric run.
    #[arg(long, env = "CATAPULT_MAX_CELL_UPDATES", default_value_t = Budget::default().max_cell_updates)]
    pub max_cell_updates: f64,
    /// Budget: most cells of one axisymmetric chamber grid.
    #[arg(long, env = "CATAPULT_MAX_CELLS", default_value_t = Budget::default().max_cells)]
    pub max_cells: usize,
    /// Run budget: most integrator steps of one run.
    #[arg(long, env = "CATAPULT_MAX_STEPS", default_value_t = RunBudget::default().max_steps)]
    pub max_steps: u64,
    /// Run budget: longest wall-clock time of one run (s).
    #[arg(long, env = "CATAPULT_MAX_RUN_SECONDS", default_value_t = RunBudget::default().max_wall_seconds)]
    pub max_run_seconds: f64,
    /// Run budget: most control events of one run.
    #[arg(long, env = "CATAPULT_MAX_EVENTS", default_value_t = RunBudget::default().max_events)]
    pub max_events: usize,
    /// Run budget: most rows of one run's time series.
    #[arg(long, env = "CATAPULT_MAX_SERIES_SAMPLES", default_value_t = RunBudget::default().max_series_samples)]
    pub max_series_samples: usize,
    /// Run budget: most cells over all the field frames of one run (frames × cells).
    #[arg(long, env = "CATAPULT_MAX_FRAME_CELLS", default_value_t = RunBudget::default().max_frame_cells)]
    pub max_frame_cells: u64,
    /// Run budget: largest serialised result of one run (bytes).
    #[arg(long, env = "CATAPULT_MAX_RESULT_BYTES", default_value_t = RunBudget::default().max_result_bytes)]
    pub max_result_bytes: u64,
    /// Most evaluations one study may ask for.
    #[arg(long, env = "CATAPULT_MAX_STUDY_EVALUATIONS", default_value_t = 5000)]
    pub max_study_evaluations: usize,
    /// Previews (`POST /api/v1/preview`, the dashboard's live bench) computed at once;
    /// more get 429.
    #[arg(long, env = "CATAPULT_MAX_PREVIEWS", default_value_t = 2)]
    pub max_previews: usize,
    /// Open the dashboard in a browser (xdg-open) once listening.
    #[arg(long)]
    pub open: bool,
}

impl ServiceConfig {
    /// The defaults (and environment) with another database.
    pub fn with_database(database: &str) -> ServiceConfig {
        <ServiceConfig as clap::Parser>::parse_from(["serve", "--database", database])
    }

    /// Whether studies run on this `dialect` send their evaluations to the queue.
    pub fn distributes_studies(&self, dialect: crate::store::Dialect) -> bool {
        match self.distribute_studies {
            DistributeStudies::On => true,
            DistributeStudies::Off => false,
            DistributeStudies::Auto => dialect == crate::store::Dialect::Postgres,
        }
    }

    /// The per-case work budget.
    pub fn budget(&self) -> Budget {
        Budget {
            max_t_end: self.max_t_end,
            max_frames: self.max_frames,
            max_cell_updates: self.max_cell_updates,
            max_cells: self.max_cells,
            run: RunBudget {
                max_steps: self.max_steps,
                max_wall_seconds: self.max_run_seconds,
                max_events: self.max_events,
                max_series_samples: self.max_series_samples,
                max_frame_cells: self.max_frame_cells,
                max_result_bytes: self.max_result_bytes,
            },
        }
    }

    /// The bearer token: `--token` / `CATAPULT_TOKEN`, or the first line of
    /// `--token-file` / `CATAPULT_TOKEN_FILE`.
    pub fn resolve_token(&self) -> Result<Option<BearerToken>, String> {
        if let Some(token) = &self.token {
            return Ok(Some(token.clone()));
        }
        let Some(path) = &self.token_file else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("reading the token file {}: {e}", path.display()))?;
        let line = text.lines().next().unwrap_or("").trim();
        line.parse()
            .map(Some)
            .map_err(|e| format!("token file {}: {e}", path.display()))
    }

    /// Header-read timeout.
    pub fn header_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.header_timeout_seconds.clamp(0.1, 3600.0))
    }

    /// Idle-connection timeout.
    pub fn idle_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.idle_timeout_seconds.clamp(0.1, 86_400.0))
    }

    /// Whether this process claims and runs jobs (`--workers` is not 0).
    pub fn runs_jobs(&self) -> bool {
        self.workers != Some(0)
    }

    /// Worker threads, resolving the default (at least one: previews run there).
    pub fn worker_count(&self) -> usize {
        self.workers
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
            .max(1)
    }

    /// Lease length (ms).
    pub fn lease_ms(&self) -> i64 {
        (self.lease_seconds.max(0.5) * 1000.0) as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_is_never_printed() {
        let token: BearerToken = "s3cret".parse().unwrap();
        assert!(!format!("{token:?} {token}").contains("s3cret"));
        assert!(token.matches("s3cret"));
        assert!(!token.matches("s3cre"));
        assert!(!token.matches("s3creT"));
    }

    #[test]
    fn defaults_follow_the_contract() {
        let c = <ServiceConfig as clap::Parser>::parse_from(["serve"]);
        assert_eq!(c.bind.to_string(), "127.0.0.1:8080");
        assert_eq!(c.database, "catapult.db");
        assert_eq!(c.budget(), Budget::default());
    }

    #[test]
    fn token_from_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("token");
        std::fs::write(&path, "fr0m-file\nignored\n").unwrap();
        let c = <ServiceConfig as clap::Parser>::parse_from([
            "serve",
            "--token-file",
            path.to_str().unwrap(),
        ]);
        let token = c.resolve_token().unwrap().unwrap();
        assert!(token.matches("fr0m-file"));
        std::fs::write(&path, "\n").unwrap();
        assert!(c.resolve_token().is_err());
    }
}
