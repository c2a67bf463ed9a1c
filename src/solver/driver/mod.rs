//! The run loop shared by both gas models: integrate the launcher, locate and act on
//! events, sample the series, track the metrics, close the balances.
//!
//! Lumped chambers are part of the ODE. A field model ([`FieldChambers`]) is advanced in
//! lock-step: each of its steps freezes a view of the chambers, integrates the launcher
//! over the step (events may shorten it) and hands the model the piston motion and the
//! ports' deliveries.

use super::budget::{Meter, RunBudget};
use super::chambers::{Delivery, FieldChambers, PistonMotion, PortDeliveries};
use super::control::{Controller, Trigger};
use super::coupling::{close_step, LastStep};
use super::integrate::{locate_root, Dense, Integrator, StepError};
use super::launcher::{ix, Launcher, Piston, Snapshot, N};
use super::metrics::{Phase, Recorder};
use super::output::{Constraints, Metrics, RunOutput, RunResult, Sample, Series, Stats, Verdict};
use super::{RunHooks, SolverError};
use crate::case::{Case, Fidelity};
use frames::FrameLog;
use setup::start;
use std::time::Instant;

mod frames;
mod launch;
mod setup;

pub use launch::{launch_key, SwitchState};

/// Events are located to this time tolerance (s); docs/model.md asks for 1e-7.
const EVENT_TOLERANCE: f64 = 1e-10;

/// Series rows reserved up front at most (a longer series grows as it goes).
const MAX_PREALLOCATED_ROWS: usize = 100_000;

/// Event rows a series may hold beyond its regular rows, at least (at most as many as
/// the regular rows otherwise).
const MIN_EVENT_ROWS: usize = 1_000;

/// Where the chambers' gas lives.
pub enum Chambers {
    Lumped,
    Field(Box<dyn FieldChambers>),
}

/// What a run records besides the result summary.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunOptions {
    /// Skip the time series (and every snapshot it would take): a metrics-only run, for
    /// sweeps, scenarios and previews that only read the metrics.
    pub metrics_only: bool,
    /// The case's canonical hash when the caller already has it (else it is computed).
    pub case_hash: Option<String>,
}

/// Buffers a run reuses from the last one (see [`super::batch::Workspace`]).
#[derive(Debug, Default)]
pub struct Scratch {
    breakpoints: Vec<f64>,
    triggers: Vec<Trigger>,
    located: Vec<(f64, Trigger)>,
}

struct Run<'a> {
    case: &'a Case,
    launcher: Launcher,
    control: Controller,
    recorder: Recorder,
    /// Whether the series is recorded at all.
    recording: bool,
    series: Series,
    /// Rows logged at events, and their cap (a chattering event cannot grow the series
    /// without bound; the regular rows are not affected).
    event_rows: usize,
    event_row_cap: usize,
    next_sample: f64,
    breakpoints: Vec<f64>,
    triggers: Vec<Trigger>,
    /// The state events located inside the current step, and those of them that fire
    /// together (within [`EVENT_TOLERANCE`] of the earliest), in the triggers' order.
    located: Vec<(f64, Trigger)>,
    due: Vec<Trigger>,
    initial_mass: f64,
    initial_energy: f64,
    cell_updates: u64,
    meter: Meter<'a>,
    /// Keep the state at the reed switch in `captured` ([`Launch::Capture`]).
    capture: bool,
    captured: Option<SwitchState>,
    /// The lumped run's step limit by reach (see [`Run::reach_limit`]).
    reach: Option<Reach>,
}

/// The step limit of a lumped run: half an end-stop contact period (`contact`, the limit
/// of every step before) only on a cover or while one can be reached within a step,
/// else `free` ([`REACH_FREE_STEP`]).
#[derive(Debug, Clone, Copy)]
struct Reach {
    contact: f64,
    free: f64,
    stroke: f64,
}

/// The lumped run's step limit while no cover is within reach (s). Chosen by the bar's
/// distribution (docs/performance.md, "Seventh session"): at 4 ms the errors'
/// quantiles at the default rtol and at a tenth of it match those of the fixed limit
/// (−7% right-hand sides); at 5 ms the errors at a tenth of the rtol no longer fall with
/// it (the step limit, not the tolerance, sets them), at 10 ms the upper tail grows.
const REACH_FREE_STEP: f64 = 4e-3;

/// The lumped run's error weights (see [`Tolerances::weight`]): every component is held to
/// `FREE_WEIGHT` times its tolerance, and the piston's position and speed to
/// `CONTACT_WEIGHT` times theirs while it is in contact with a cover. On the end-stop
/// spring the piston moves by micrometres (a rest on the drive cover before the launch,
/// the stop after the impact): the phase and amplitude of that motion set the launch's
/// start and the rebound, and a position tolerance scaled to the stroke leaves them to
/// the step sequence (docs/performance.md, "Fifth session"). Measured over the rtol
/// family 0.6 … 1.5 of the eleven oracle cases: the converged-values bar passes at all
/// ten multipliers (4 before), at the same number of right-hand sides.
const FREE_WEIGHT: f64 = 1.5;
const CONTACT_WEIGHT: f64 = 0.1;

fn sample(s: &Snapshot, t: f64, tackle_ratio: f64) -> Sample {
    Sample {
        t,
        x: s.x,
        v: s.v,
        a_cart_g: tackle_ratio * s.acceleration / super::mechanics::G,
        p_drive: s.drive.p,
        p_cushion: s.cushion.p,
        p_receiver: s.receiver.p,
        f_supply: s.f_supply,
        f_rv1: s.f_rv1,
        f_rv2: s.f_rv2,
        t_drive: s.drive.t,
        t_cushion: s.cushion.t,
        mdot_supply: s.mdot_supply,
        mdot_rv1: -s.mdot_rv1,
        mdot_rv2: -s.mdot_rv2,
        t_receiver: s.receiver.t,
    }
}

impl<'a> Run<'a> {
    fn phase(&self) -> Phase {
        Phase {
            released: self.launcher.mode.released,
            switched: self.control.switch_time.is_some(),
            stop_position: self.control.stop.map(|s| s.1),
        }
    }

    /// The chambers', the receiver's and the piston's states at `t` are physical. The
    /// receiver's isentropic state T₀ (m/m₀)^(γ−1), p = m R T / V is positive and finite
    /// exactly when its mass `receiver_mass` is, so its state (a `powf`) is formed only
    /// when the mass is not.
    fn check_physical(&self, t: f64, s: &Piston, receiver_mass: f64) -> Result<(), SolverError> {
        let bad = |location: &str, what: &str, value: f64| SolverError::NonPhysical {
            t,
            location: location.to_string(),
            detail: format!("{what} = {value:e}"),
        };
        let receiver = if receiver_mass > 0.0 && receiver_mass.is_finite() {
            None
        } else {
            Some(self.launcher.receiver_state(receiver_mass))
        };
        for (location, gas) in [
            ("drive chamber", Some(s.drive)),
            ("cushion chamber", Some(s.cushion)),
            ("receiver", receiver),
        ] {
            let Some(gas) = gas else {
                continue;
            };
            if !(gas.p > 0.0 && gas.p.is_finite()) {
                return Err(bad(location, "pressure (Pa)", gas.p));
            }
            if !(gas.t > 0.0 && gas.t.is_finite()) {
                return Err(bad(location, "temperature (K)", gas.t));
            }
        }
        if !(s.x.is_finite() && s.v.is_finite() && s.acceleration.is_finite()) {
            return Err(bad("piston", "position (m)", s.x));
        }
        Ok(())
    }

    /// The time the next step must not pass: the next valve kink, time event, or `t_end`.
    fn next_stop(&mut self, t: f64) -> f64 {
        self.breakpoints.clear();
        let v = &self.launcher.valves;
        v.supply.1.breakpoints(t, &mut self.breakpoints);
        v.rv1.1.breakpoints(t, &mut self.breakpoints);
        v.rv2.1.breakpoints(t, &mut self.breakpoints);
        let mut stop = self.case.solver.t_end;
        for &b in &self.breakpoints {
            if b > t + 1e-15 {
                stop = stop.min(b);
            }
        }
        if let Some(te) = self.control.next_time_event(t) {
            stop = stop.min(te);
        }
        stop
    }

    /// Series rows at the sample times in (t0, end] of the step.
    fn emit_samples(&mut self, dense: &Dense<N>, end: f64) -> Result<(), SolverError> {
        if !self.recording {
            return Ok(());
        }
        let interval = self.case.solver.series_interval;
        let n = self.launcher.mechanics.tackle_ratio;
        let mut y = [0.0; N];
        while self.next_sample <= end + 1e-15 {
            let t = self.next_sample;
            self.meter.series_row(self.series.len(), t)?;
            dense.at(t, &mut y);
            let s = self.launcher.snapshot(t, &y);
            self.series.push(&sample(&s, t, n));
            self.next_sample = (self.series.len() as f64) * interval;
        }
        Ok(())
    }

    /// The earliest state event inside the step, if any: its time; `self.due` holds the
    /// triggers that fire then. Each event function is sampled at the step's ends and
    /// midpoint (`ym`, `y1`: the states there), so a crossing that goes and comes back
    /// within the second half of a step is still seen. Events located within
    /// [`EVENT_TOLERANCE`] of the earliest fire with it, at its time, in the triggers'
    /// fixed order: two events that coincide by design (the release and the reed switch
    /// of the reference case) then fire together whatever the last digits of their
    /// located times, and the step sequence after them does not depend on those digits.
    fn earliest_event(
        &mut self,
        dense: &Dense<N>,
        y0: &[f64; N],
        ym: &[f64; N],
        y1: &[f64; N],
    ) -> Option<f64> {
        self.control.active(&self.launcher, &mut self.triggers);
        self.located.clear();
        let (t0, t1) = (dense.t0, dense.t1());
        let tm = 0.5 * (t0 + t1);
        for &trig in &self.triggers {
            let g = |t: f64, y: &[f64; N]| self.control.g(trig, &self.launcher, t, y);
            let g0 = g(t0, y0);
            if g0 > 0.0 {
                continue;
            }
            let gm = g(tm, ym);
            let bracket = if gm > 0.0 {
                (t0, tm, g0, gm)
            } else {
                let g1 = g(t1, y1);
                if g1 <= 0.0 {
                    continue;
                }
                (tm, t1, gm, g1)
            };
            let mut y = [0.0; N];
            let te = locate_root(
                |t| {
                    dense.at_first(t, ix::DYNAMIC, &mut y);
                    g(t, &y)
                },
                bracket.0,
                bracket.1,
                bracket.2,
                bracket.3,
                EVENT_TOLERANCE,
            );
            self.located.push((te, trig));
        }
        let first = self.located.iter().map(|&(te, _)| te).reduce(f64::min)?;
        self.due.clear();
        self.due.extend(
            self.located
                .iter()
                .filter(|&&(te, _)| te <= first + EVENT_TOLERANCE)
                .map(|&(_, trig)| trig),
        );
        Some(first)
    }

    /// Fire the located triggers (`self.due`, when `located`) and every other trigger
    /// already positive at (t, y); log a series row.
    fn fire_events(&mut self, located: bool, t: f64, y: &[f64; N]) -> Result<(), SolverError> {
        let logged_before = self.control.events.len();
        if located {
            for i in 0..self.due.len() {
                let trig = self.due[i];
                self.control.fire(trig, &mut self.launcher, t, y);
            }
        }
        self.control.fire_time_events(&mut self.launcher, t, y);
        // Cascades: an event may arm another that already holds (switch ⇒ stop).
        for _ in 0..8 {
            self.control.active(&self.launcher, &mut self.triggers);
            let due = self
                .triggers
                .iter()
                .copied()
                .find(|&trig| self.control.g(trig, &self.launcher, t, y) > 0.0);
            match due {
                Some(trig) => self.control.fire(trig, &mut self.launcher, t, y),
                None => break,
            }
        }
        self.meter.event(self.control.events.len(), t)?;
        // A logged event gets its row; an unlogged one (a contact at rest, a reversal:
        // they chatter once the piston rests) only a series interval after the last row.
        let logged = self.control.events.len() > logged_before;
        let interval = self.case.solver.series_interval;
        if self.recording
            && self.event_rows < self.event_row_cap
            && self
                .series
                .t
                .last()
                .is_none_or(|&last| last < t && (logged || t - last >= interval))
        {
            self.meter.series_row(self.series.len(), t)?;
            let s = self.launcher.snapshot(t, y);
            let n = self.launcher.mechanics.tackle_ratio;
            self.series.push(&sample(&s, t, n));
            self.event_rows += 1;
        }
        let phase = self.phase();
        self.recorder.point(&self.launcher.piston(y), &phase);
        Ok(())
    }

    /// Advance the launcher from the integrator's time toward `until`, stopping early at
    /// the first state event (which is then fired). Returns whether an event fired.
    fn advance(
        &mut self,
        it: &mut Integrator<N>,
        until: f64,
        hooks: &RunHooks,
    ) -> Result<bool, SolverError> {
        while it.t < until {
            if hooks.cancelled() {
                return Err(SolverError::Cancelled { t: it.t });
            }
            self.meter.step(it.t)?;
            if let Some(reach) = self.reach {
                it.tol.max_step = self.reach_limit(&reach, &it.y, it.derivative());
            }
            let dense = it.step(&self.launcher, until).map_err(|e| match e {
                StepError::Underflow { t, h } => SolverError::StepUnderflow { t, dt: h },
                StepError::NonFinite { t } => SolverError::NonPhysical {
                    t,
                    location: "launcher state".into(),
                    detail:
                        "the equations gave a non-finite value (a chamber emptied or collapsed)"
                            .into(),
                },
            })?;
            // The states at the step's midpoint and end serve the event search, and the
            // metrics too when no event cuts the step short: only the states the event
            // functions, the metrics and the physical check read ([`ix::DYNAMIC`]), but
            // the whole state at an event, which the integrator restarts from.
            let (t0, t1) = (dense.t0, dense.t1());
            let (mut ym, mut y) = ([0.0; N], [0.0; N]);
            dense.at_first(0.5 * (t0 + t1), ix::DYNAMIC, &mut ym);
            dense.at_first(t1, ix::DYNAMIC, &mut y);
            let event = self.earliest_event(dense, dense.start(), &ym, &y);
            let end = event.unwrap_or(t1);
            if end != t1 {
                dense.at_first(0.5 * (t0 + end), ix::DYNAMIC, &mut ym);
                dense.at(end, &mut y);
            }
            let phase = self.phase();
            let (mid, last) = (self.launcher.piston(&ym), self.launcher.piston(&y));
            self.recorder
                .step(&self.launcher, dense, end, &phase, &mid, &last);
            self.emit_samples(dense, end)?;
            self.check_physical(end, &last, y[ix::RECEIVER_MASS])?;
            if let Some(te) = event {
                if self.capture && self.due.contains(&Trigger::Switch) {
                    self.captured = SwitchState::capture(self, it, te, &y);
                }
                self.take_event(it, te, &y)?;
                return Ok(true);
            }
            if self
                .control
                .next_time_event(it.t - 1e-12)
                .is_some_and(|te| te <= it.t + 1e-12)
            {
                let y = it.y;
                self.fire_events(false, it.t, &y)?;
                it.restart(&self.launcher, it.t, y);
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Fire the state events located at `te` (the state there `y`) and restart the
    /// integrator after them.
    fn take_event(
        &mut self,
        it: &mut Integrator<N>,
        te: f64,
        y: &[f64; N],
    ) -> Result<(), SolverError> {
        self.fire_events(true, te, y)?;
        if self.control.locate_push {
            self.contact_weights(it);
        }
        it.restart(&self.launcher, te, *y);
        Ok(())
    }

    /// The step limit now: `reach.contact` on a cover, else the time the piston takes to
    /// reach the nearer cover at its speed and acceleration now, clamped to
    /// [`reach.contact`, `reach.free`] (a contact cannot start and end unseen inside a
    /// step: one within reach holds the step to the contact limit).
    fn reach_limit(&self, reach: &Reach, y: &[f64; N], dy: &[f64; N]) -> f64 {
        if self.launcher.mode.contact.is_some() {
            return reach.contact;
        }
        let (x, v, a) = (y[ix::X], y[ix::V], dy[ix::V]);
        // The first time t > 0 with d = u t + a t² / 2, at speed u and acceleration a
        // toward a cover d away (2d / (u + sqrt(u² + 2ad)), no cancellation), else ∞.
        let time = |d: f64, u: f64, a: f64| {
            if d <= 0.0 {
                return 0.0;
            }
            let disc = u * u + 2.0 * a * d;
            let s = if disc >= 0.0 { u + disc.sqrt() } else { -1.0 };
            if s > 0.0 {
                2.0 * d / s
            } else {
                f64::INFINITY
            }
        };
        let t = time(x, -v, -a).min(time(reach.stroke - x, v, a));
        t.clamp(reach.contact, reach.free)
    }

    /// The lumped run's weights of the piston's position and speed for the contact
    /// mode now ([`CONTACT_WEIGHT`] on a cover, else [`FREE_WEIGHT`]).
    fn contact_weights(&self, it: &mut Integrator<N>) {
        let w = match self.launcher.mode.contact {
            Some(_) => CONTACT_WEIGHT,
            None => FREE_WEIGHT,
        };
        it.tol.weight[ix::X] = w;
        it.tol.weight[ix::V] = w;
    }

    fn chamber_books(&self, y: &[f64; N], chambers: &Chambers) -> (f64, f64) {
        match chambers {
            Chambers::Lumped => (
                y[ix::DRIVE_MASS] + y[ix::CUSHION_MASS],
                y[ix::DRIVE_ENERGY] + y[ix::CUSHION_ENERGY],
            ),
            Chambers::Field(field) => {
                let (d, c) = field.totals();
                (d.mass + c.mass, d.energy + c.energy)
            }
        }
    }
}

/// Run a case with the given chambers to `solver.t_end`, with its series.
pub fn simulate(
    case: &Case,
    chambers: Chambers,
    hooks: &RunHooks,
) -> Result<RunOutput, SolverError> {
    simulate_with(
        case,
        chambers,
        hooks,
        RunOptions::default(),
        &mut Scratch::default(),
    )
}

/// [`simulate`] with options, reusing `scratch`'s buffers.
pub fn simulate_with(
    case: &Case,
    chambers: Chambers,
    hooks: &RunHooks,
    options: RunOptions,
    scratch: &mut Scratch,
) -> Result<RunOutput, SolverError> {
    simulate_launch(case, chambers, hooks, options, scratch, Launch::Fresh).map(|(run, _)| run)
}

/// How a run comes by its launch: the part before the reed switch.
#[derive(Debug, Clone)]
pub enum Launch {
    /// It runs it.
    Fresh,
    /// It runs it and keeps its state at the switch (a lumped run; `None` when the
    /// switch never comes or the run is of another kind).
    Capture,
    /// It starts from the state another case's run kept at the switch, which must have
    /// the same [`launch_key`] (a lumped run that records a series exactly when the kept
    /// one did; else it runs its own launch).
    Resume(Box<SwitchState>),
}

/// [`simulate_with`] whose launch may be kept for, or taken from, another case's run with
/// the same [`launch_key`]: the result is the one [`simulate_with`] gives, to the bit.
pub fn simulate_launch(
    case: &Case,
    mut chambers: Chambers,
    hooks: &RunHooks,
    options: RunOptions,
    scratch: &mut Scratch,
    launch: Launch,
) -> Result<(RunOutput, Option<SwitchState>), SolverError> {
    let started = Instant::now();
    let default_budget = RunBudget::default();
    let budget = hooks.budget.unwrap_or(&default_budget);
    let lumped = matches!(chambers, Chambers::Lumped);
    let recording = !options.metrics_only;
    let t_end = case.solver.t_end;
    let (mut run, mut it) = match launch {
        Launch::Resume(state) if lumped && state.records() == recording => {
            state.resume(case, budget, scratch)?
        }
        launch => {
            let (mut run, it) = start(case, &mut chambers, budget, recording, scratch)?;
            run.capture = lumped && matches!(launch, Launch::Capture);
            (run, it)
        }
    };
    let mut frames = FrameLog::new(case, &chambers);
    frames.capture(&chambers, 0.0, 0.0, &mut run.meter)?;
    let mut next_progress = 0.0;
    let mut last_step: Option<LastStep> = None;
    while it.t < t_end {
        match &mut chambers {
            Chambers::Lumped => {
                let until = run.next_stop(it.t);
                if !run.advance(&mut it, until, hooks)? && it.t >= until && until < t_end {
                    // A valve kink: restart so the step does not straddle it.
                    let y = it.y;
                    it.restart(&run.launcher, it.t, y);
                }
            }
            Chambers::Field(field) => {
                let t0 = it.t;
                // `y0` as the last step ended (the deliveries count from it), `start`
                // after its second-order close (see [`super::coupling`]).
                let y0 = it.y;
                let mut start = y0;
                if let Some(last) = last_step.take() {
                    close_step(&mut run.launcher, field.as_mut(), &last, t0, &mut start)?;
                }
                let until = run.next_stop(t0).min(t0 + field.max_dt());
                let view = field.view();
                run.launcher.field = Some(view);
                it.restart(&run.launcher, t0, start);
                let fired = run.advance(&mut it, until, hooks)?;
                last_step = (!fired).then_some(LastStep {
                    view,
                    dt: it.t - t0,
                });
                let y1 = it.y;
                let delivered = |m: usize, e: usize| Delivery {
                    mass: y1[m] - y0[m],
                    energy: y1[e] - y0[e],
                };
                let deliveries = PortDeliveries {
                    supply: delivered(ix::SUPPLY_MASS, ix::SUPPLY_ENERGY),
                    rv1: delivered(ix::RV1_MASS, ix::RV1_ENERGY),
                    rv2: delivered(ix::RV2_MASS, ix::RV2_ENERGY),
                };
                let motion = PistonMotion {
                    x0: start[ix::X],
                    x1: y1[ix::X],
                    v0: start[ix::V],
                    v1: y1[ix::V],
                };
                run.cell_updates += field.advance(t0, it.t - t0, &motion, &deliveries)?;
                run.meter.check_clock(it.t)?;
            }
        }
        frames.capture(&chambers, it.t, it.y[ix::X], &mut run.meter)?;
        if it.t >= next_progress {
            hooks.report(it.t / t_end);
            next_progress = it.t + 0.01 * t_end;
        }
    }
    let y = it.y;
    if run.recording && run.series.t.last().is_none_or(|&last| last < t_end) {
        let s = run.launcher.snapshot(t_end, &y);
        run.series
            .push(&sample(&s, t_end, run.launcher.mechanics.tackle_ratio));
    }
    let (m1, e1) = run.chamber_books(&y, &chambers);
    // Mass: receiver + chambers − what the relief valves let in.
    let mass_now = y[ix::RECEIVER_MASS] + m1 - y[ix::RV1_MASS] - y[ix::RV2_MASS];
    let energy_now = run.launcher.energy_invariant(&y, e1) + run.control.exported_energy;
    let metrics = Metrics {
        uav_exit_speed: run.control.release_speed,
        release_time: run.control.release_time,
        switch_time: run.control.switch_time,
        peak_rod_speed: run.recorder.peak_speed(),
        impact_speed: run.control.impact_speed,
        bounce_back: run.recorder.bounce_back(),
        peak_overload_launch_g: run.recorder.peak_launch_overload(),
        peak_overload_after_release_g: run.recorder.peak_after_release_overload(),
        min_overload_g: run.recorder.min_overload(),
        peak_cushion_pressure: run.recorder.peak_cushion_pressure(),
        min_drive_pressure_after_switch: run.recorder.min_drive_pressure_after_switch(),
        final_position: y[ix::X],
        air_used: run.launcher.receiver_mass0() - y[ix::RECEIVER_MASS],
        mass_balance_error: ((mass_now - run.initial_mass) / run.initial_mass).abs(),
        energy_balance_error: ((energy_now - run.initial_energy) / run.initial_energy).abs(),
    };
    let constraints = constraints(case, &metrics);
    hooks.report(1.0);
    let result = RunResult {
        case_hash: options.case_hash.unwrap_or_else(|| case.canonical_hash()),
        fidelity: case.solver.fidelity,
        // No launch (no release, no exit speed) is never a feasible design.
        feasible: constraints.all_ok()
            && metrics.release_time.is_some()
            && metrics.uav_exit_speed.is_some(),
        constraints,
        metrics,
        events: run.control.events,
        stats: Stats {
            steps: it.steps,
            cell_updates: run.cell_updates,
            rhs_evaluations: it.evaluations,
            wall_time_s: started.elapsed().as_secs_f64(),
            eddy_viscosity: (case.solver.fidelity == Fidelity::Axisymmetric)
                .then(|| crate::solver::axisym::eddy::eddy_viscosities(case)),
        },
    };
    scratch.breakpoints = std::mem::take(&mut run.breakpoints);
    scratch.triggers = std::mem::take(&mut run.triggers);
    scratch.located = std::mem::take(&mut run.located);
    let output = RunOutput {
        result,
        series: run.series,
        frames: frames.finish(),
    };
    Ok((output, run.captured))
}

/// The verdicts of the mission's constraints for these metrics.
pub fn constraints(case: &Case, m: &Metrics) -> Constraints {
    Constraints {
        impact_speed: Verdict::at_most(m.impact_speed, case.limits.impact_speed),
        bounce_back: Verdict::at_most(m.bounce_back, case.limits.bounce_back),
        max_pressure: case
            .limits
            .max_pressure
            .map(|limit| Verdict::at_most(m.peak_cushion_pressure, limit)),
    }
}
