//! A run's start: the launcher, the controller and the integrator at t = 0.

use super::{
    ix, Chambers, Controller, Integrator, Launcher, Meter, Reach, Recorder, Run, Scratch, Series,
    FREE_WEIGHT, MAX_PREALLOCATED_ROWS, MIN_EVENT_ROWS, N, REACH_FREE_STEP,
};
use crate::case::Case;
use crate::solver::budget::RunBudget;
use crate::solver::integrate::Tolerances;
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
    if lumped {
        run.reach = Some(Reach {
            contact: tol.max_step,
            free: REACH_FREE_STEP
                .min(case.solver.t_end / 20.0)
                .max(tol.max_step),
            stroke: case.cylinder.stroke,
        });
    }
    if let Chambers::Field(field) = chambers {
        run.launcher.field = Some(field.view());
    }
    let (m0, e0) = run.chamber_books(&y, chambers);
    run.initial_mass = y[ix::RECEIVER_MASS] + m0;
    run.initial_energy = run.launcher.energy_invariant(&y, e0);
    let mut it = Integrator::new(&run.launcher, 0.0, y, tol);
    if lumped {
        it.keep_step_memory();
        it.allow_stiff(ix::DYNAMIC);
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
            reach: None,
        }
    }
}

/// The lumped or coupled run's tolerances: per-state scales, weights and step limits.
pub(super) fn tolerances(
    case: &Case,
    launcher: &Launcher,
    y0: &[f64; N],
    lumped: bool,
) -> Tolerances {
    let mut atol = [0.0; 32];
    let rtol = case.solver.rtol;
    let mass = y0[ix::RECEIVER_MASS] + y0[ix::DRIVE_MASS] + y0[ix::CUSHION_MASS];
    let energy = launcher.receiver_energy(y0[ix::RECEIVER_MASS]);
    atol[ix::X] = rtol * case.cylinder.stroke;
    atol[ix::V] = rtol * 10.0;
    for i in [
        ix::RECEIVER_MASS,
        ix::SUPPLY_MASS,
        ix::RV1_MASS,
        ix::RV2_MASS,
    ] {
        atol[i] = rtol * mass;
    }
    // Chamber masses are small next to the receiver's: scale them to the chamber.
    atol[ix::DRIVE_MASS] = rtol * y0[ix::DRIVE_MASS].max(1e-9);
    atol[ix::CUSHION_MASS] = rtol * y0[ix::CUSHION_MASS].max(1e-9);
    atol[ix::DRIVE_ENERGY] = rtol * y0[ix::DRIVE_ENERGY].max(1e-6);
    atol[ix::CUSHION_ENERGY] = rtol * y0[ix::CUSHION_ENERGY].max(1e-6);
    for i in [
        ix::SUPPLY_ENERGY,
        ix::RV1_ENERGY,
        ix::RV2_ENERGY,
        ix::ATMOSPHERE_WORK,
        ix::DISSIPATED,
        ix::STOP_WORK,
        ix::WALL_HEAT,
    ] {
        atol[i] = rtol * energy;
    }
    // A step must not jump over a whole end-stop contact (half a period of the piston on
    // the cover's spring), or the contact would go unseen.
    let stiffness = case.mechanics.end_stop.stiffness;
    let contact = if stiffness > 0.0 {
        std::f64::consts::PI * (launcher.mechanics.reduced_mass(true) / stiffness).sqrt()
    } else {
        f64::INFINITY
    };
    Tolerances {
        rtol,
        atol,
        weight: [if lumped { FREE_WEIGHT } else { 1.0 }; 32],
        max_step: (0.5 * contact).min(5e-3).min(case.solver.t_end / 20.0),
        min_step: 1e-13,
    }
}
