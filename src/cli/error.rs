//! The CLI's one error type: each variant is an exit status (docs/case-format.md: a bad
//! document exits with status 2 and its field errors on stderr).

use std::process::ExitCode;

/// Why a command ended without success, and so its exit status.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input: a case, study, robustness block or flag value the user gave, with
    /// every offending field. Exit status 2 (as clap's own usage errors).
    #[error("{0}")]
    Invalid(String),
    /// The input was valid but the run, study or benchmark failed. Exit status 1.
    #[error("{0}")]
    Failed(String),
    /// Anything else (a file that cannot be read or written, the solver threads, the
    /// server). Exit status 1, reported with its causes.
    #[error(transparent)]
    Other(#[from] anyhow::Error),
}

impl CliError {
    /// Exit status of bad input.
    pub const INVALID: u8 = 2;
    /// Exit status of a failure.
    pub const FAILED: u8 = 1;

    /// The exit status.
    pub fn code(&self) -> u8 {
        match self {
            CliError::Invalid(_) => Self::INVALID,
            CliError::Failed(_) | CliError::Other(_) => Self::FAILED,
        }
    }

    /// Report on stderr and give the exit status.
    pub fn report(self) -> ExitCode {
        match &self {
            CliError::Invalid(message) | CliError::Failed(message) => eprintln!("{message}"),
            // As Rust reports an error returned from `main`: the message and its causes.
            CliError::Other(e) => eprintln!("Error: {e:?}"),
        }
        ExitCode::from(self.code())
    }
}

impl From<serde_json::Error> for CliError {
    fn from(e: serde_json::Error) -> Self {
        CliError::Other(e.into())
    }
}

/// What a command returns.
pub type CliResult = Result<(), CliError>;
