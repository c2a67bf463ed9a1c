//! The coupled launcher solver: pure Rust, no async, no I/O. A case in, a result out,
//! with a progress callback and a cancel flag.
//!
//! One code path for mechanics ([`mechanics`]), valves ([`valves`]), control and events
//! ([`control`]) and metrics ([`metrics`]) serves both gas models: the lumped (0-D)
//! chambers ([`lumped`]) and the axisymmetric finite-volume chambers ([`axisym`]).
//! [`batch`] runs many cases for their metrics only (sweeps, scenarios, previews).

pub mod axisym;
pub mod batch;
pub mod budget;
pub mod chambers;
pub mod control;
pub mod converge;
pub mod coupling;
pub mod driver;
pub mod integrate;
pub mod launcher;
pub mod lumped;
pub mod mechanics;
pub mod metrics;
pub mod output;
pub mod valves;

pub use budget::RunBudget;
pub use output::{
    ChamberField, Constraints, EddyViscosity, Event, EventKind, FieldFrame, FieldFrames, Metrics,
    RunOutput, RunResult, Sample, Series, Stats, Verdict,
};

use crate::case::{Case, Fidelity};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why a run did not produce a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolverError {
    /// The cancel flag was raised.
    #[error("cancelled at t = {t:.6} s")]
    Cancelled { t: f64 },
    /// A state went non-physical (negative pressure or density, NaN).
    #[error("non-physical state at t = {t:.6} s in {location}: {detail}")]
    NonPhysical {
        t: f64,
        location: String,
        detail: String,
    },
    /// The integrator could not make progress.
    #[error("time step underflow at t = {t:.6} s (dt = {dt:.3e} s)")]
    StepUnderflow { t: f64, dt: f64 },
    /// The case asks for something this build cannot do.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// The run went past a limit of its [`RunBudget`] (named by `limit`).
    #[error("over budget: {limit}: {detail}")]
    OverBudget { limit: &'static str, detail: String },
}

/// Callbacks a caller passes into a run.
#[derive(Default, Clone, Copy)]
pub struct RunHooks<'a> {
    /// Called now and then with the fraction of `t_end` done, in [0, 1].
    pub progress: Option<&'a (dyn Fn(f64) + Sync)>,
    /// Raised by the caller to stop the run; the run returns [`SolverError::Cancelled`].
    pub cancel: Option<&'a AtomicBool>,
    /// Let a field model split its sweeps across two threads (one of them spinning).
    /// For a single run on an otherwise idle machine (the CLI); the service and studies
    /// run cases side by side instead and leave it off. The results do not depend on it.
    pub parallel: bool,
    /// What the run may spend; `None` = [`RunBudget::default`].
    pub budget: Option<&'a RunBudget>,
}

impl RunHooks<'_> {
    pub fn report(&self, fraction: f64) {
        if let Some(p) = self.progress {
            p(fraction.clamp(0.0, 1.0));
        }
    }

    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

/// Run a validated case to `solver.t_end` at its `solver.fidelity`.
pub fn run(case: &Case, hooks: &RunHooks) -> Result<RunOutput, SolverError> {
    match case.solver.fidelity {
        Fidelity::Lumped => driver::simulate(case, driver::Chambers::Lumped, hooks),
        Fidelity::Axisymmetric => {
            let mut field = axisym::AxisymChambers::new(case)?;
            field.set_parallel(hooks.parallel);
            driver::simulate(case, driver::Chambers::Field(Box::new(field)), hooks)
        }
    }
}
