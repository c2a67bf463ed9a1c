//! The batch entry point: many runs, metrics only, with no per-run overhead beyond the
//! solve itself. For sweeps, robust scenarios and the live bench's preview.
//!
//! What a batch run skips, next to [`super::run`]:
//! - the time series, and every snapshot of the launcher it would take (the metrics are
//!   tracked on the integrator's continuous extension exactly as in a full run, so they
//!   are the same numbers);
//! - validation: a [`Case`] is validated when it is made ([`Case::from_value`] and the
//!   study's design cases), and the solver does not check it again;
//! - the canonical hash, when the caller already has it ([`run_metrics_hashed`]: a cache
//!   that looked the case up by its hash passes the hash on instead of recomputing it);
//! - allocation: a [`Workspace`] carries the run loop's buffers from one run to the next.
//!
//! ```
//! use catapult::case::Case;
//! use catapult::solver::batch::{run_metrics, Workspace};
//!
//! let base = Case::reference();
//! let mut workspace = Workspace::default();
//! for braking_length in [0.5, 0.72, 1.0] {
//!     let mut case = base.clone();
//!     case.control.braking_length = braking_length;
//!     let result = run_metrics(&case, &mut workspace).expect("the run succeeds");
//!     assert!(result.metrics.uav_exit_speed.is_some());
//! }
//! ```

use super::driver::{self, RunOptions, Scratch};
use super::{axisym, RunHooks, RunResult, SolverError};
use crate::case::{Case, Fidelity};
use rayon::prelude::*;

/// Buffers reused from one run to the next. One per thread; cheap to create.
#[derive(Debug, Default)]
pub struct Workspace {
    scratch: Scratch,
}

/// Run `case` (already validated) at its fidelity and return its result summary:
/// metrics, verdicts, events and statistics, the same as [`super::run`]'s `result`, but
/// without the time series. The canonical hash is computed here.
pub fn run_metrics(case: &Case, workspace: &mut Workspace) -> Result<RunResult, SolverError> {
    run_with(case, None, &RunHooks::default(), workspace)
}

/// [`run_metrics`] for a case whose canonical hash ([`Case::canonical_hash`]) the caller
/// already has; it goes into the result as is.
pub fn run_metrics_hashed(
    case: &Case,
    case_hash: String,
    workspace: &mut Workspace,
) -> Result<RunResult, SolverError> {
    run_with(case, Some(case_hash), &RunHooks::default(), workspace)
}

/// [`run_metrics`] with hooks (progress, cancel) and an optional known hash.
pub fn run_with(
    case: &Case,
    case_hash: Option<String>,
    hooks: &RunHooks,
    workspace: &mut Workspace,
) -> Result<RunResult, SolverError> {
    let options = RunOptions {
        metrics_only: true,
        case_hash,
    };
    let chambers = match case.solver.fidelity {
        Fidelity::Lumped => driver::Chambers::Lumped,
        Fidelity::Axisymmetric => {
            let mut field = axisym::AxisymChambers::new(case)?;
            field.set_parallel(hooks.parallel);
            driver::Chambers::Field(Box::new(field))
        }
    };
    driver::simulate_with(case, chambers, hooks, options, &mut workspace.scratch)
        .map(|output| output.result)
}

/// Run every case of `cases` on the current rayon pool (one [`Workspace`] per worker),
/// metrics only; the results come back in the order of `cases`.
pub fn run_all(cases: &[Case]) -> Vec<Result<RunResult, SolverError>> {
    cases
        .par_iter()
        .map_init(Workspace::default, |workspace, case| {
            run_metrics(case, workspace)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch run is the full run without its series: the same result, field for field
    /// (but the wall time), and a reused workspace changes nothing.
    #[test]
    fn batch_result_equals_full_run() {
        let mut workspace = Workspace::default();
        for (reopen, braking) in [(None, 0.72), (Some(0.004), 1.5)] {
            let mut case = Case::reference();
            case.control.braking_length = braking;
            if let Some(time) = reopen {
                case.control.rv2_reopen = crate::case::Rv2Reopen::Delay { time };
            }
            let full = super::super::run(&case, &RunHooks::default()).expect("full run");
            assert!(full.series.len() > 1000);
            for _ in 0..2 {
                let mut batch = run_metrics(&case, &mut workspace).expect("batch run");
                batch.stats.wall_time_s = full.result.stats.wall_time_s;
                assert_eq!(batch, full.result);
            }
            let hashed =
                run_metrics_hashed(&case, "known".into(), &mut workspace).expect("batch run");
            assert_eq!(hashed.case_hash, "known");
            assert_eq!(hashed.metrics, full.result.metrics);
        }
    }

    #[test]
    fn run_all_keeps_the_order() {
        let cases: Vec<Case> = [0.4, 0.72, 2.0]
            .iter()
            .map(|&b| {
                let mut c = Case::reference();
                c.control.braking_length = b;
                c
            })
            .collect();
        let results = run_all(&cases);
        let mut workspace = Workspace::default();
        for (case, result) in cases.iter().zip(results) {
            let one = run_metrics(case, &mut workspace).expect("run");
            assert_eq!(result.expect("run").metrics, one.metrics);
        }
    }
}
