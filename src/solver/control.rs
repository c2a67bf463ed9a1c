//! The damper's control sequence (docs/model.md "Sequence") as a hybrid system: state events
//! (release, reed switch, first stop, RV2 re-open by position, end-stop contact, lock
//! release, direction reversal) whose crossings are located on the integrator's
//! continuous extension, and time events (RV2 re-open by delay, valve motion kinks) that
//! the integrator steps exactly onto.

use super::launcher::{ix, Launcher, N};
use super::mechanics::Cover;
use super::output::{Event, EventKind};
use crate::case::{Case, Rv2Reopen};

/// A state event: the controller acts when `g(t, y)` becomes positive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    Unlock,
    Release,
    Switch,
    Stop,
    ReopenPosition,
    ContactStart(Cover),
    ContactEnd(Cover),
    /// The end stop's push crosses zero inside a contact (the piston leaves the
    /// damper, or presses into it again): a kink of the force law, located so that no
    /// step straddles it. It changes nothing but the integrator's restart.
    Push(Cover),
    Reverse,
}

/// The sequence's discrete state and the event log.
#[derive(Debug, Clone)]
pub struct Controller {
    tackle_ratio: f64,
    stroke: f64,
    guide_length: f64,
    switch_travel: f64,
    reopen: Rv2Reopen,
    lock_pressure: Option<f64>,
    /// Whether direction reversals change the force law (tackle efficiency with a
    /// non-zero rail resistance).
    reverse_matters: bool,
    pub release_time: Option<f64>,
    pub release_speed: Option<f64>,
    pub switch_time: Option<f64>,
    /// (time, position) of the first stop after the switch.
    pub stop: Option<(f64, f64)>,
    pub reopened: bool,
    /// Whether the end stop in contact pushes (its unclamped force is positive).
    pushing: bool,
    /// Whether [`Trigger::Push`] is located (the lumped run; a field model's coupling
    /// steps keep their own sequence).
    pub locate_push: bool,
    /// Largest piston speed at a contact onset (m/s).
    pub impact_speed: f64,
    /// Kinetic energy the UAV took away (J).
    pub exported_energy: f64,
    pub events: Vec<Event>,
}

impl Controller {
    pub fn new(case: &Case) -> Controller {
        let n = case.mechanics.tackle_ratio;
        let m = &case.mechanics;
        let resistance = m.rail_angle_deg != 0.0 || m.rail_friction != 0.0;
        Controller {
            tackle_ratio: n,
            stroke: case.cylinder.stroke,
            guide_length: m.guide_length,
            switch_travel: n * case.cylinder.stroke - case.control.braking_length,
            reopen: case.control.rv2_reopen.clone(),
            lock_pressure: case.control.lock_release_pressure,
            reverse_matters: resistance && m.tackle_efficiency != 1.0,
            release_time: None,
            release_speed: None,
            switch_time: None,
            stop: None,
            reopened: false,
            pushing: false,
            locate_push: false,
            impact_speed: 0.0,
            exported_energy: 0.0,
            events: Vec::with_capacity(16),
        }
    }

    /// Take RV2's re-open rule of `case` (a run resumed at the reed switch, before the
    /// rule is first read: [`super::driver::SwitchState`]).
    pub fn set_reopen(&mut self, case: &Case) {
        self.reopen = case.control.rv2_reopen.clone();
    }

    /// t = 0: the supply valve is commanded open; the piston rests on the drive cover.
    pub fn start(&mut self, launcher: &mut Launcher, y: &[f64; N]) {
        launcher.valves.supply.1.command(0.0, 1.0);
        self.log(0.0, y, EventKind::Valve, "supply open");
        if y[ix::X] <= 0.0 {
            launcher.mode.contact = Some(Cover::Drive);
            self.pushing = launcher
                .mechanics
                .stop_push(Cover::Drive, y[ix::X], y[ix::V])
                > 0.0;
        }
    }

    fn log(&mut self, t: f64, y: &[f64; N], kind: EventKind, detail: &str) {
        self.events.push(Event {
            t,
            kind,
            detail: detail.to_string(),
            x: y[ix::X],
            v: y[ix::V],
        });
    }

    /// The state events that can happen next, in the current discrete state.
    pub fn active(&self, launcher: &Launcher, out: &mut Vec<Trigger>) {
        out.clear();
        let mode = &launcher.mode;
        if mode.locked {
            out.push(Trigger::Unlock);
            return;
        }
        if !mode.released {
            out.push(Trigger::Release);
        }
        if self.switch_time.is_none() {
            out.push(Trigger::Switch);
        } else {
            if self.stop.is_none() {
                out.push(Trigger::Stop);
            }
            if !self.reopened && matches!(self.reopen, Rv2Reopen::Position { .. }) {
                out.push(Trigger::ReopenPosition);
            }
        }
        match mode.contact {
            None => {
                out.push(Trigger::ContactStart(Cover::Drive));
                out.push(Trigger::ContactStart(Cover::Cushion));
            }
            Some(c) => {
                out.push(Trigger::ContactEnd(c));
                if self.locate_push {
                    out.push(Trigger::Push(c));
                }
            }
        }
        if self.reverse_matters {
            out.push(Trigger::Reverse);
        }
    }

    /// The event function of `trigger` (fires when it becomes positive).
    pub fn g(&self, trigger: Trigger, launcher: &Launcher, _t: f64, y: &[f64; N]) -> f64 {
        let x = y[ix::X];
        let v = y[ix::V];
        let n = self.tackle_ratio;
        match trigger {
            Trigger::Unlock => {
                let p = launcher.piston(y).drive.p;
                p - self.lock_pressure.unwrap_or(0.0)
            }
            Trigger::Release => n * x - self.guide_length,
            Trigger::Switch => n * x - self.switch_travel,
            Trigger::Stop => -v,
            Trigger::ReopenPosition => match self.reopen {
                Rv2Reopen::Position { braking_length } => {
                    n * x - (n * self.stroke - braking_length)
                }
                _ => -1.0,
            },
            Trigger::ContactStart(Cover::Drive) => -x,
            Trigger::ContactStart(Cover::Cushion) => x - self.stroke,
            Trigger::ContactEnd(Cover::Drive) => x,
            Trigger::ContactEnd(Cover::Cushion) => self.stroke - x,
            Trigger::Push(cover) => {
                let push = launcher.mechanics.stop_push(cover, x, v);
                if self.pushing {
                    -push
                } else {
                    push
                }
            }
            Trigger::Reverse => {
                if launcher.mode.forward {
                    -v
                } else {
                    v
                }
            }
        }
    }

    /// The next time event after `t` (RV2 re-open by delay), if any.
    pub fn next_time_event(&self, t: f64) -> Option<f64> {
        match (self.reopen.clone(), self.switch_time, self.reopened) {
            (Rv2Reopen::Delay { time }, Some(ts), false) if ts + time > t => Some(ts + time),
            _ => None,
        }
    }

    /// Act on the time event due at `t` (if it is due).
    pub fn fire_time_events(&mut self, launcher: &mut Launcher, t: f64, y: &[f64; N]) -> bool {
        if let (Rv2Reopen::Delay { time }, Some(ts), false) =
            (self.reopen.clone(), self.switch_time, self.reopened)
        {
            if t >= ts + time - 1e-12 {
                self.reopen_rv2(launcher, t, y);
                return true;
            }
        }
        false
    }

    fn reopen_rv2(&mut self, launcher: &mut Launcher, t: f64, y: &[f64; N]) {
        self.reopened = true;
        launcher.valves.rv2.1.command(t, 1.0);
        self.log(t, y, EventKind::Reopen, "rv2 re-open");
        self.log(t, y, EventKind::Valve, "rv2 open");
    }

    /// Act on a fired state event at (t, y).
    pub fn fire(&mut self, trigger: Trigger, launcher: &mut Launcher, t: f64, y: &[f64; N]) {
        let v = y[ix::V];
        match trigger {
            Trigger::Unlock => {
                launcher.mode.locked = false;
                self.log(t, y, EventKind::Unlock, "lock released");
            }
            Trigger::Release => {
                launcher.mode.released = true;
                self.release_time = Some(t);
                self.release_speed = Some(self.tackle_ratio * v);
                self.exported_energy += launcher.mechanics.uav_kinetic_energy(v);
                self.log(t, y, EventKind::Release, "uav released");
            }
            Trigger::Switch => {
                self.switch_time = Some(t);
                self.log(t, y, EventKind::Switch, "reed switch");
                launcher.valves.supply.1.command(t, 0.0);
                self.log(t, y, EventKind::Valve, "supply close");
                launcher.valves.rv1.1.command(t, 1.0);
                self.log(t, y, EventKind::Valve, "rv1 open");
                launcher.valves.rv2.1.command(t, 0.0);
                self.log(t, y, EventKind::Valve, "rv2 close");
                if v <= 0.0 {
                    self.fire(Trigger::Stop, launcher, t, y);
                }
                self.fire_time_events(launcher, t, y);
            }
            Trigger::Stop => {
                self.stop = Some((t, y[ix::X]));
                self.log(t, y, EventKind::Stop, "piston at rest");
                if self.reopen == Rv2Reopen::Stop && !self.reopened {
                    self.reopen_rv2(launcher, t, y);
                }
            }
            Trigger::ReopenPosition => self.reopen_rv2(launcher, t, y),
            Trigger::ContactStart(cover) => {
                launcher.mode.contact = Some(cover);
                self.pushing = launcher.mechanics.stop_push(cover, y[ix::X], v) > 0.0;
                self.impact_speed = self.impact_speed.max(v.abs());
                // Resting on a cover (re-touching it at zero speed) is no impact to report.
                if v.abs() > 1e-6 {
                    let detail = format!("{} at {:.3} m/s", cover.name(), v.abs());
                    self.log(t, y, EventKind::Contact, &detail);
                }
            }
            Trigger::ContactEnd(_) => launcher.mode.contact = None,
            Trigger::Push(_) => self.pushing = !self.pushing,
            Trigger::Reverse => launcher.mode.forward = !launcher.mode.forward,
        }
    }
}
