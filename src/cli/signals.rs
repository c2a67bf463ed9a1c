//! The process's signals: a batch command ends quietly on a broken pipe, the server
//! stops on Ctrl-C or SIGTERM.

/// A batch command piped into `head` ends quietly, as Unix tools do, instead of
/// panicking on a broken pipe. (The server keeps Rust's default: sockets report EPIPE
/// as an error.) Call before any thread starts.
pub fn default_sigpipe() {
    // SAFETY: restoring the default disposition of one signal before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = terminate => {}
    }
}
