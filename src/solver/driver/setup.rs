//! A run's start: the launcher, the controller and the integrator at t = 0.

use super::{
    ix, tolerances, Chambers, Controller, Integrator, Launcher, Meter, Recorder, Run, Scratch,
    Series, MAX_PREALLOCATED_ROWS, MIN_EVENT_ROWS, N,
};
use crate::case::Case;
use crate::solver::budget::RunBudget;
use crate::solver::SolverError;

/// A run at t = 0: the launcher, the controller, the integrator and the books.
pub(super) fn start<'a>(
    case: &'a Case,
    chambers: &mut Chambers,
    budget: &'a RunBudget,
    recording: bool,
    scratch: &mut Scratch,
) -> Result<(Run<'a>, Integrator<N>), SolverError> {
    let mut launcher = Launcher::new(case);
    let y = launcher.initial_state(case);
    let mut control = Controller::new(case);
    let lumped = matches!(chambers, Chambers::Lumped);
    control.locate_push = lumped;
    control.start(&mut launcher, &y);
    let tol = tolerances(case, &launcher, &y, lumped);
    // The regular rows, counted up front so the columns never reallocate.
    let rows = if recording {
        (case.solver.t_end / case.solver.series_interval).ceil() as usize + 2
    } else {
        0
    };
    let mut run = Run::new(case, launcher, control, budget, scratch);
    run.recording = recording;
    run.series = Series::with_capacity(rows.min(MAX_PREALLOCATED_ROWS));
    run.event_row_cap = rows.max(MIN_EVENT_ROWS);
    if let Chambers::Field(field) = chambers {
        run.launcher.field = Some(field.view());
    }
    let (m0, e0) = run.chamber_books(&y, chambers);
    run.initial_mass = y[ix::RECEIVER_MASS] + m0;
    run.initial_energy = run.launcher.energy_invariant(&y, e0);
    let mut it = Integrator::new(&run.launcher, 0.0, y, tol);
    if lumped {
        it.keep_step_memory();
        run.contact_weights(&mut it);
    }
    let s0 = run.launcher.piston(&y);
    run.check_physical(0.0, &s0, y[ix::RECEIVER_MASS])?;
    let phase = run.phase();
    run.recorder.point(&s0, &phase);
    Ok((run, it))
}

impl<'a> Run<'a> {
    /// A run of `case` with these launcher and controller, recording nothing yet.
    pub(super) fn new(
        case: &'a Case,
        launcher: Launcher,
        control: Controller,
        budget: &'a RunBudget,
        scratch: &mut Scratch,
    ) -> Run<'a> {
        Run {
            case,
            recorder: Recorder::new(launcher.mechanics.tackle_ratio),
            control,
            recording: false,
            series: Series::with_capacity(0),
            event_rows: 0,
            event_row_cap: MIN_EVENT_ROWS,
            next_sample: 0.0,
            breakpoints: std::mem::take(&mut scratch.breakpoints),
            triggers: std::mem::take(&mut scratch.triggers),
            located: std::mem::take(&mut scratch.located),
            due: Vec::with_capacity(4),
            initial_mass: 0.0,
            initial_energy: 0.0,
            cell_updates: 0,
            meter: Meter::new(budget),
            launcher,
            capture: false,
            captured: None,
        }
    }
}
