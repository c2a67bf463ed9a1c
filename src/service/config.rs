//! Service configuration: one clap struct, every option also an environment variable.

use crate::case::Budget;
use std::fmt;
use std::net::SocketAddr;
use std::str::FromStr;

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

/// `catapult serve`: the REST API, the dashboard and the workers.
#[derive(Debug, Clone, clap::Parser)]
#[command(name = "serve")]
pub struct ServiceConfig {
    /// Address to listen on.
    #[arg(long, env = "CATAPULT_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// SQLite database: a file path (created if missing) or a `sqlite://…` URL.
    #[arg(long, env = "CATAPULT_DATABASE", default_value = "catapult.db")]
    pub database: String,
    /// Solver worker threads; default: the number of cores.
    #[arg(long, env = "CATAPULT_WORKERS")]
    pub workers: Option<usize>,
    /// Studies run at once (their evaluations share the solver workers).
    #[arg(long, env = "CATAPULT_STUDY_RUNNERS", default_value_t = 2)]
    pub study_runners: usize,
    /// Bearer token every POST must present; none = open.
    #[arg(long, env = "CATAPULT_TOKEN", hide_env_values = true)]
    pub token: Option<BearerToken>,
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

    /// The per-case work budget.
    pub fn budget(&self) -> Budget {
        Budget {
            max_t_end: self.max_t_end,
            max_frames: self.max_frames,
            max_cell_updates: self.max_cell_updates,
            max_cells: self.max_cells,
        }
    }

    /// Worker threads, resolving the default.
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
}
