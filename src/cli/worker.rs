//! `catapult worker`: the job loops with no HTTP side, for any machine that reaches the
//! database (a PostgreSQL URL, or a SQLite file shared on one machine).

use super::error::{CliError, CliResult};
use super::serve::{init_logging, ServeArgs};
use super::signals::shutdown_signal;
use anyhow::Context;
use catapult::service::Service;

/// Claim and run jobs until SIGTERM or Ctrl-C, then return the running ones to the queue.
/// Prints `catapult worker OWNER ready` on stdout once it claims.
pub fn worker(config: ServeArgs) -> CliResult {
    let config = *config;
    if !config.runs_jobs() {
        return Err(CliError::Invalid(
            "--workers: a worker needs at least one solver thread".to_string(),
        ));
    }
    init_logging();
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let service = Service::start(config)
            .await
            .map_err(anyhow::Error::from)
            .context("starting the worker")?;
        let state = service.state();
        println!("catapult worker {} ready", state.owner);
        tracing::info!(
            owner = %state.owner,
            database = ?state.store.dialect(),
            workers = state.pool.workers(),
            "working"
        );
        shutdown_signal().await;
        tracing::info!("shutting down");
        service.shutdown().await;
        Ok(())
    })
}
