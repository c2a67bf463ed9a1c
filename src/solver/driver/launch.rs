//! A shared launch: cases that differ only in what acts after the reed switch run the
//! launch once (a lumped run, with or without its series).
//!
//! Before the switch RV1 is shut and RV2 has not moved, so RV1's valve, RV2's delay and
//! stroke, RV2's re-open rule and the limits change nothing a run computes up to the
//! switch: not a flow (a shut valve's flow is exactly 0), not a breakpoint (an idle
//! actuator has none), not an event. A run can therefore keep its state at the switch,
//! just before the switch fires ([`SwitchState`]), and a case whose [`launch_key`] is
//! the same resumes from it: it fires the switch with its own valves and rule and runs
//! on. Nothing differs from its own run to the bit (the step sequence, the located
//! events, the metrics' extrema and the counters are the state's), so a resumed result
//! is the result, at the cost of the run after the switch alone. On a damper that stops
//! the piston that is about a fifth of the run (`cargo bench --bench lumped`).

use super::{Integrator, Reach, Run, Scratch, N};
use crate::case::{Case, Fidelity, Limits, Rv2Reopen, Valve};
use crate::solver::budget::RunBudget;
use crate::solver::control::{Controller, Trigger};
use crate::solver::launcher::Launcher;
use crate::solver::metrics::Recorder;
use crate::solver::output::Series;
use crate::solver::valves::{Actuator, Orifice};
use crate::solver::SolverError;

/// A lumped run's state at its reed switch, the instant before the switch fires.
#[derive(Debug, Clone)]
pub struct SwitchState {
    launcher: Launcher,
    control: Controller,
    recorder: Recorder,
    it: Integrator<N>,
    /// The switch's time and the state then; the state events that fire with it.
    te: f64,
    y: [f64; N],
    due: Vec<Trigger>,
    initial_mass: f64,
    initial_energy: f64,
    steps: u64,
    reach: Option<Reach>,
    /// The series so far, for a run that records one (its rows up to the switch).
    recording: Option<Recording>,
}

/// A recording run's series at the switch, and where its sampling stands.
#[derive(Debug, Clone)]
struct Recording {
    series: Series,
    next_sample: f64,
    event_rows: usize,
    event_row_cap: usize,
}

/// The key of a case's launch: equal for two lumped cases exactly when they run the same
/// launch (the canonical hash of the case with RV1's valve, RV2's delay and stroke time,
/// RV2's re-open rule and the limits set to fixed values). `None` for a case of another
/// fidelity.
pub fn launch_key(case: &Case) -> Option<String> {
    if case.solver.fidelity != Fidelity::Lumped {
        return None;
    }
    let mut launch = case.clone();
    launch.valves.rv1 = Valve {
        diameter: None,
        discharge_coefficient: 0.0,
        sonic_conductance: None,
        critical_ratio: None,
        delay: 0.0,
        stroke_time: 0.0,
        port_radius: 0.0,
    };
    launch.valves.rv2.delay = 0.0;
    launch.valves.rv2.stroke_time = 0.0;
    launch.control.rv2_reopen = Rv2Reopen::Never;
    launch.limits = Limits::default();
    Some(launch.canonical_hash())
}

impl SwitchState {
    /// Whether the run it was kept from recorded a series (a resumed run records one
    /// exactly when the kept one did).
    pub fn records(&self) -> bool {
        self.recording.is_some()
    }

    /// The state of `run` at the switch `te` (the state `y`), which the integrator `it`
    /// has just located; `None` if a valve that a resumed case may change has moved.
    pub(super) fn capture(
        run: &Run,
        it: &Integrator<N>,
        te: f64,
        y: &[f64; N],
    ) -> Option<SwitchState> {
        let valves = &run.launcher.valves;
        if !(valves.rv1.1.is_idle() && valves.rv2.1.is_idle()) || run.control.switch_time.is_some()
        {
            return None;
        }
        Some(SwitchState {
            launcher: run.launcher.clone(),
            control: run.control.clone(),
            recorder: run.recorder.clone(),
            it: it.clone(),
            te,
            y: *y,
            due: run.due.clone(),
            initial_mass: run.initial_mass,
            initial_energy: run.initial_energy,
            steps: run.meter.steps(),
            reach: run.reach,
            recording: run.recording.then(|| Recording {
                series: run.series.clone(),
                next_sample: run.next_sample,
                event_rows: run.event_rows,
                event_row_cap: run.event_row_cap,
            }),
        })
    }

    /// `case`'s run from this state (its [`launch_key`] is the state's): its valves after
    /// the switch and its re-open rule put in, the switch fired, the integrator restarted.
    pub(super) fn resume<'a>(
        self,
        case: &'a Case,
        budget: &'a RunBudget,
        scratch: &mut Scratch,
    ) -> Result<(Run<'a>, Integrator<N>), SolverError> {
        let mut launcher = self.launcher;
        let valves = &case.valves;
        launcher.valves.rv1 = (
            Orifice::from_valve(&valves.rv1),
            Actuator::new(&valves.rv1, 0.0),
        );
        launcher.valves.rv2.1 = Actuator::new(&valves.rv2, 1.0);
        let mut control = self.control;
        control.set_reopen(case);
        let mut run = Run::new(case, launcher, control, budget, scratch);
        run.recorder = self.recorder;
        run.due = self.due;
        run.initial_mass = self.initial_mass;
        run.initial_energy = self.initial_energy;
        run.meter.resume_steps(self.steps);
        run.reach = self.reach;
        if let Some(recording) = self.recording {
            run.recording = true;
            run.series = recording.series;
            run.next_sample = recording.next_sample;
            run.event_rows = recording.event_rows;
            run.event_row_cap = recording.event_row_cap;
        }
        let mut it = self.it;
        run.take_event(&mut it, self.te, &self.y)?;
        Ok((run, it))
    }
}
