//! `catapult serve`: the REST API and the dashboard.

use super::error::CliResult;
use super::signals::shutdown_signal;
use anyhow::Context;

/// The arguments of `catapult serve` (the service's configuration).
pub type ServeArgs = Box<catapult::service::ServiceConfig>;

/// Log with `tracing` (`RUST_LOG`) on stderr.
pub(super) fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "catapult=info,tower_http=info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

/// Log with `tracing` (`RUST_LOG`), print the address, run until SIGTERM or Ctrl-C.
pub fn serve(config: ServeArgs) -> CliResult {
    let config = *config;
    init_logging();
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.bind)
            .await
            .with_context(|| format!("binding {}", config.bind))?;
        let url = format!(
            "http://{}",
            listener.local_addr().map_err(anyhow::Error::from)?
        );
        println!("catapult listening on {url}");
        let workers = if config.runs_jobs() {
            config.worker_count()
        } else {
            0
        };
        let database = catapult::store::Dialect::redact(&config.database);
        tracing::info!(%url, %database, workers, "serving");
        if config.open {
            // Best effort: no browser is not an error.
            let _ = std::process::Command::new("xdg-open").arg(&url).spawn();
        }
        catapult::http::serve(config, listener, shutdown_signal())
            .await
            .map_err(anyhow::Error::from)?;
        Ok(())
    })
}
