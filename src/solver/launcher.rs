//! The launcher as one ODE system: mechanics, receiver, valves and (lumped) chambers, with
//! the accumulators the balances need. In field mode (axisymmetric chambers) the chamber
//! states come from a frozen [`ChambersView`] and the port accumulators collect what each
//! port delivers over the step.

use super::chambers::{ChambersView, GasState};
use super::integrate::System;
use super::lumped::LumpedChamber;
use super::mechanics::{Forces, Mechanics, MechanicsMode};
use super::valves::{Actuator, GasProps, Orifice, Power};
use crate::case::Case;

/// Length of the state vector.
pub const N: usize = 17;

/// Indices into the state vector.
pub mod ix {
    /// Piston position (m).
    pub const X: usize = 0;
    /// Piston speed (m/s).
    pub const V: usize = 1;
    /// Receiver mass (kg).
    pub const RECEIVER_MASS: usize = 2;
    /// Lumped drive chamber mass (kg) and internal energy (J).
    pub const DRIVE_MASS: usize = 3;
    pub const DRIVE_ENERGY: usize = 4;
    /// Lumped cushion chamber mass (kg) and internal energy (J).
    pub const CUSHION_MASS: usize = 5;
    pub const CUSHION_ENERGY: usize = 6;
    /// Mass (kg) and total enthalpy (J) delivered into the chambers by each port.
    pub const SUPPLY_MASS: usize = 7;
    pub const SUPPLY_ENERGY: usize = 8;
    pub const RV1_MASS: usize = 9;
    pub const RV1_ENERGY: usize = 10;
    pub const RV2_MASS: usize = 11;
    pub const RV2_ENERGY: usize = 12;
    /// Work of the atmosphere on the rod end (J).
    pub const ATMOSPHERE_WORK: usize = 13;
    /// Energy dissipated by friction and rail resistance (J).
    pub const DISSIPATED: usize = 14;
    /// Work of the end stops on the piston (J).
    pub const STOP_WORK: usize = 15;
    /// Wall heat into the gas (J).
    pub const WALL_HEAT: usize = 16;
    /// The states before this index (the piston, the receiver, the lumped chambers) are
    /// all that [`super::Launcher::piston`] and the event functions read.
    pub const DYNAMIC: usize = 7;
}

/// Everything derived from a state at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    pub x: f64,
    pub v: f64,
    /// Piston acceleration (m/s²).
    pub acceleration: f64,
    pub receiver: GasState,
    pub drive: GasState,
    pub cushion: GasState,
    /// Largest cushion pressure anywhere in the chamber (Pa).
    pub cushion_peak: f64,
    pub f_supply: f64,
    pub f_rv1: f64,
    pub f_rv2: f64,
    /// Mass flows into the chambers (kg/s): supply (≥ 0), RV1 and RV2 (signed).
    pub mdot_supply: f64,
    pub mdot_rv1: f64,
    pub mdot_rv2: f64,
    /// Their total-enthalpy flows (W).
    pub hdot_supply: f64,
    pub hdot_rv1: f64,
    pub hdot_rv2: f64,
    /// Wall heat into drive and cushion (W).
    pub heat_drive: f64,
    pub heat_cushion: f64,
    pub forces: Forces,
    /// Chamber volumes (m³) (lumped).
    pub volume_drive: f64,
    pub volume_cushion: f64,
}

/// What the mechanics, the metrics and the physical checks need at an instant (see
/// [`Launcher::piston`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Piston {
    pub x: f64,
    pub v: f64,
    /// Piston acceleration (m/s²).
    pub acceleration: f64,
    /// Mean chamber states.
    pub drive: GasState,
    pub cushion: GasState,
    /// Largest cushion pressure anywhere in the chamber (Pa).
    pub cushion_peak: f64,
    pub forces: Forces,
}

/// The chambers as the piston and the ports see them.
#[derive(Debug, Clone, Copy)]
struct ChamberStates {
    /// Mean pressures on the piston's faces (Pa).
    face_drive: f64,
    face_cushion: f64,
    /// States at the ports.
    port_supply: GasState,
    port_rv1: GasState,
    port_rv2: GasState,
    /// Mean states.
    drive: GasState,
    cushion: GasState,
    cushion_peak: f64,
    /// Volumes (m³) (lumped).
    volume_drive: f64,
    volume_cushion: f64,
}

/// The ports' flows at an instant (signs as in [`Snapshot`]).
#[derive(Debug, Clone, Copy)]
struct Flows {
    /// The receiver's state; zero when it was not needed (supply shut).
    receiver: GasState,
    f_supply: f64,
    f_rv1: f64,
    f_rv2: f64,
    mdot_supply: f64,
    mdot_rv1: f64,
    mdot_rv2: f64,
    hdot_supply: f64,
    hdot_rv1: f64,
    hdot_rv2: f64,
}

/// The valves' flow laws and actuators.
#[derive(Debug, Clone)]
pub struct ValveSet {
    pub supply: (Orifice, Actuator),
    pub rv1: (Orifice, Actuator),
    pub rv2: (Orifice, Actuator),
}

/// The launcher system.
#[derive(Debug, Clone)]
pub struct Launcher {
    pub gas: GasProps,
    pub mechanics: Mechanics,
    pub mode: MechanicsMode,
    pub valves: ValveSet,
    pub drive: LumpedChamber,
    pub cushion: LumpedChamber,
    /// Atmosphere (Pa, K).
    pub atmosphere: GasState,
    receiver_volume: f64,
    receiver_mass0: f64,
    receiver_temperature0: f64,
    /// Frozen chamber states of a field model; `None` for lumped chambers.
    pub field: Option<ChambersView>,
    /// The right-hand side's powers (the valves' r^(1/γ), the receiver's (m/m₀)^(γ−1)),
    /// each from the last exact one by a series while its argument stays near it.
    powers: Powers,
}

#[derive(Debug, Clone)]
struct Powers {
    supply: Power,
    rv1: Power,
    rv2: Power,
    receiver: Power,
}

impl Launcher {
    pub fn new(case: &Case) -> Launcher {
        let gas = GasProps::new(&case.gas);
        let mechanics = Mechanics::new(case);
        let (drive, cushion) =
            LumpedChamber::pair(case, mechanics.area_drive, mechanics.area_cushion);
        let env = &case.environment;
        let rec = &case.receiver;
        let t_rec = rec.temperature.unwrap_or(env.temperature);
        let v = &case.valves;
        Launcher {
            gas,
            mode: MechanicsMode {
                released: false,
                locked: case.control.lock_release_pressure.is_some(),
                contact: None,
                forward: true,
            },
            mechanics,
            valves: ValveSet {
                supply: (
                    Orifice::from_valve(&v.supply),
                    Actuator::new(&v.supply, 0.0),
                ),
                rv1: (Orifice::from_valve(&v.rv1), Actuator::new(&v.rv1, 0.0)),
                rv2: (Orifice::from_valve(&v.rv2), Actuator::new(&v.rv2, 1.0)),
            },
            drive,
            cushion,
            atmosphere: GasState {
                p: env.pressure,
                t: env.temperature,
            },
            receiver_volume: rec.volume,
            receiver_mass0: rec.pressure * rec.volume / (gas.r * t_rec),
            receiver_temperature0: t_rec,
            field: None,
            powers: Powers {
                supply: Power::new(1.0 / gas.gamma),
                rv1: Power::new(1.0 / gas.gamma),
                rv2: Power::new(1.0 / gas.gamma),
                receiver: Power::new(gas.gamma - 1.0),
            },
        }
    }

    /// The initial state vector: piston at x = 0 at rest, chambers as `case.initial`.
    pub fn initial_state(&self, case: &Case) -> [f64; N] {
        let i = &case.initial;
        let env = &case.environment;
        let mut y = [0.0; N];
        y[ix::RECEIVER_MASS] = self.receiver_mass0;
        let (md, ud) = LumpedChamber::initial(
            &self.gas,
            i.drive_pressure.unwrap_or(env.pressure),
            i.drive_temperature.unwrap_or(env.temperature),
            self.drive.volume(0.0),
        );
        let (mc, uc) = LumpedChamber::initial(
            &self.gas,
            i.cushion_pressure.unwrap_or(env.pressure),
            i.cushion_temperature.unwrap_or(env.temperature),
            self.cushion.volume(self.mechanics.stroke),
        );
        y[ix::DRIVE_MASS] = md;
        y[ix::DRIVE_ENERGY] = ud;
        y[ix::CUSHION_MASS] = mc;
        y[ix::CUSHION_ENERGY] = uc;
        y
    }

    /// Receiver state from its mass: isentropic blowdown T = T₀ (m/m₀)^(γ−1).
    pub fn receiver_state(&self, mass: f64) -> GasState {
        self.receiver_state_with(mass, None)
    }

    /// [`Launcher::receiver_state`] with the power from `power` (exponent γ − 1).
    #[inline]
    fn receiver_state_with(&self, mass: f64, power: Option<&Power>) -> GasState {
        let ratio = mass.max(0.0) / self.receiver_mass0;
        let t = self.receiver_temperature0
            * power.map_or_else(|| ratio.powf(self.gas.gamma - 1.0), |p| p.pow(ratio));
        GasState {
            p: mass * self.gas.r * t / self.receiver_volume,
            t,
        }
    }

    /// Receiver internal energy (J) at mass `mass`.
    pub fn receiver_energy(&self, mass: f64) -> f64 {
        mass * self.gas.cv * self.receiver_state(mass).t
    }

    /// Initial receiver mass (kg).
    pub fn receiver_mass0(&self) -> f64 {
        self.receiver_mass0
    }

    /// The chambers as the piston and the ports see them at (x, y): the lumped states
    /// from the ODE vector, or the frozen view of a field model.
    #[inline]
    fn chamber_states(&self, y: &[f64; N]) -> ChamberStates {
        let x = y[ix::X];
        let volume_drive = self.drive.volume(x);
        let volume_cushion = self.cushion.volume(self.mechanics.stroke - x);
        match &self.field {
            None => {
                let d = LumpedChamber::state(
                    &self.gas,
                    y[ix::DRIVE_MASS],
                    y[ix::DRIVE_ENERGY],
                    volume_drive,
                );
                let c = LumpedChamber::state(
                    &self.gas,
                    y[ix::CUSHION_MASS],
                    y[ix::CUSHION_ENERGY],
                    volume_cushion,
                );
                ChamberStates {
                    face_drive: d.p,
                    face_cushion: c.p,
                    port_supply: d,
                    port_rv1: d,
                    port_rv2: c,
                    drive: d,
                    cushion: c,
                    cushion_peak: c.p,
                    volume_drive,
                    volume_cushion,
                }
            }
            Some(view) => ChamberStates {
                face_drive: view.drive_face,
                face_cushion: view.cushion_face,
                port_supply: view.supply_port,
                port_rv1: view.rv1_port,
                port_rv2: view.rv2_port,
                drive: view.drive_mean,
                cushion: view.cushion_mean,
                cushion_peak: view.cushion_peak,
                volume_drive,
                volume_cushion,
            },
        }
    }

    #[inline]
    fn piston_from(&self, y: &[f64; N], ch: &ChamberStates) -> Piston {
        let (x, v) = (y[ix::X], y[ix::V]);
        let forces = self
            .mechanics
            .forces(x, v, ch.face_drive, ch.face_cushion, &self.mode);
        Piston {
            x,
            v,
            acceleration: self.mechanics.acceleration(&forces, &self.mode),
            drive: ch.drive,
            cushion: ch.cushion,
            cushion_peak: ch.cushion_peak,
            forces,
        }
    }

    /// The piston and the chambers at y: what the mechanics, the metrics and the
    /// physical checks need, without the valve flows or the receiver.
    #[inline]
    pub fn piston(&self, y: &[f64; N]) -> Piston {
        self.piston_from(y, &self.chamber_states(y))
    }

    /// The ports' flows at t. The receiver's state (one `powf`) is computed when the
    /// supply is open or `receiver` asks for it; a shut supply does not need it.
    #[inline(always)]
    fn flows(&self, t: f64, y: &[f64; N], ch: &ChamberStates, receiver: bool) -> Flows {
        let g = &self.gas;
        let atm = self.atmosphere;
        let (supply, supply_act) = &self.valves.supply;
        let (rv1, rv1_act) = &self.valves.rv1;
        let (rv2, rv2_act) = &self.valves.rv2;
        let f_supply = supply_act.fraction(t);
        let f_rv1 = rv1_act.fraction(t);
        let f_rv2 = rv2_act.fraction(t);
        // The right-hand side (`receiver` false) takes its powers from the series; the
        // series rows (`receiver` true) from `powf`, so recording a series does not
        // change the run.
        let powers = (!receiver).then_some(&self.powers);
        let receiver = if receiver || f_supply > 0.0 {
            self.receiver_state_with(y[ix::RECEIVER_MASS], powers.map(|p| &p.receiver))
        } else {
            GasState::default()
        };
        // The check valve makes the supply one-way: receiver → drive only.
        let mdot_supply = supply.mass_flow_with(
            g,
            powers.map(|p| &p.supply),
            f_supply,
            receiver.p,
            receiver.t,
            ch.port_supply.p,
        );
        let (p1, p2) = (ch.port_rv1, ch.port_rv2);
        let mdot_rv1 =
            rv1.exchange_with(g, powers.map(|p| &p.rv1), f_rv1, atm.p, atm.t, p1.p, p1.t);
        let mdot_rv2 =
            rv2.exchange_with(g, powers.map(|p| &p.rv2), f_rv2, atm.p, atm.t, p2.p, p2.t);
        let enthalpy = |mdot: f64, inside: GasState| {
            let t_up = if mdot > 0.0 { atm.t } else { inside.t };
            mdot * g.cp * t_up
        };
        Flows {
            receiver,
            f_supply,
            f_rv1,
            f_rv2,
            mdot_supply,
            mdot_rv1,
            mdot_rv2,
            hdot_supply: mdot_supply * g.cp * receiver.t,
            hdot_rv1: enthalpy(mdot_rv1, p1),
            hdot_rv2: enthalpy(mdot_rv2, p2),
        }
    }

    /// Every derived quantity at (t, y), for the series.
    pub fn snapshot(&self, t: f64, y: &[f64; N]) -> Snapshot {
        let x = y[ix::X];
        let ch = self.chamber_states(y);
        let piston = self.piston_from(y, &ch);
        let flows = self.flows(t, y, &ch, true);
        Snapshot {
            x,
            v: piston.v,
            acceleration: piston.acceleration,
            receiver: flows.receiver,
            drive: ch.drive,
            cushion: ch.cushion,
            cushion_peak: ch.cushion_peak,
            f_supply: flows.f_supply,
            f_rv1: flows.f_rv1,
            f_rv2: flows.f_rv2,
            mdot_supply: flows.mdot_supply,
            mdot_rv1: flows.mdot_rv1,
            mdot_rv2: flows.mdot_rv2,
            hdot_supply: flows.hdot_supply,
            hdot_rv1: flows.hdot_rv1,
            hdot_rv2: flows.hdot_rv2,
            heat_drive: self.drive.wall_heat(x, ch.drive.t),
            heat_cushion: self
                .cushion
                .wall_heat(self.mechanics.stroke - x, ch.cushion.t),
            forces: piston.forces,
            volume_drive: ch.volume_drive,
            volume_cushion: ch.volume_cushion,
        }
    }

    /// Total energy of the launcher's own books (J): kinetic + spring-free mechanics +
    /// gas internal energies, less what entered from outside. Constant up to the
    /// integration error; exported energies (the UAV's kinetic energy at release) are
    /// added by the caller.
    pub fn energy_invariant(&self, y: &[f64; N], chamber_energy: f64) -> f64 {
        let v = y[ix::V];
        let kinetic = 0.5 * self.mechanics.reduced_mass(self.mode.released) * v * v;
        kinetic + self.receiver_energy(y[ix::RECEIVER_MASS]) + chamber_energy
            - y[ix::ATMOSPHERE_WORK]
            - y[ix::STOP_WORK]
            + y[ix::DISSIPATED]
            - y[ix::RV1_ENERGY]
            - y[ix::RV2_ENERGY]
            - y[ix::WALL_HEAT]
    }
}

impl System<N> for Launcher {
    /// The derivatives only: no [`Snapshot`], no receiver state while the supply is shut.
    fn rhs(&self, t: f64, y: &[f64; N], dy: &mut [f64; N]) {
        let x = y[ix::X];
        let ch = self.chamber_states(y);
        let piston = self.piston_from(y, &ch);
        let s = self.flows(t, y, &ch, false);
        let forces = &piston.forces;
        let v = if self.mode.locked { 0.0 } else { piston.v };
        dy[ix::X] = v;
        dy[ix::V] = piston.acceleration;
        dy[ix::RECEIVER_MASS] = -s.mdot_supply;
        let heat_drive = self.drive.wall_heat(x, ch.drive.t);
        let heat_cushion = self
            .cushion
            .wall_heat(self.mechanics.stroke - x, ch.cushion.t);
        if self.field.is_none() {
            let nan_if_empty = |vol: f64| if vol > 0.0 { 0.0 } else { f64::NAN };
            dy[ix::DRIVE_MASS] = s.mdot_supply + s.mdot_rv1 + nan_if_empty(ch.volume_drive);
            dy[ix::DRIVE_ENERGY] =
                s.hdot_supply + s.hdot_rv1 - ch.drive.p * self.drive.piston_area * v + heat_drive;
            dy[ix::CUSHION_MASS] = s.mdot_rv2 + nan_if_empty(ch.volume_cushion);
            dy[ix::CUSHION_ENERGY] =
                s.hdot_rv2 + ch.cushion.p * self.cushion.piston_area * v + heat_cushion;
        } else {
            dy[ix::DRIVE_MASS] = 0.0;
            dy[ix::DRIVE_ENERGY] = 0.0;
            dy[ix::CUSHION_MASS] = 0.0;
            dy[ix::CUSHION_ENERGY] = 0.0;
        }
        dy[ix::SUPPLY_MASS] = s.mdot_supply;
        dy[ix::SUPPLY_ENERGY] = s.hdot_supply;
        dy[ix::RV1_MASS] = s.mdot_rv1;
        dy[ix::RV1_ENERGY] = s.hdot_rv1;
        dy[ix::RV2_MASS] = s.mdot_rv2;
        dy[ix::RV2_ENERGY] = s.hdot_rv2;
        dy[ix::ATMOSPHERE_WORK] = forces.atmosphere * v;
        dy[ix::DISSIPATED] = -forces.resistance * v;
        dy[ix::STOP_WORK] = forces.stop * v;
        dy[ix::WALL_HEAT] = heat_drive + heat_cushion;
    }
}
