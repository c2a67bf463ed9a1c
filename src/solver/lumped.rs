//! The lumped (0-D) chambers: each chamber a uniform open adiabatic system,
//! dm/dt = Σṁ, dU/dt = Σṁ_in c_p T_up − Σṁ_out c_p T − p dV/dt (+ wall heat), U = m c_v T.
//! Their states live in the launcher's ODE vector (see [`super::launcher`]).

use super::chambers::GasState;
use super::valves::GasProps;
use crate::case::Case;

/// Fixed geometry of a lumped chamber.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LumpedChamber {
    /// Dead volume (m³).
    pub dead_volume: f64,
    /// Piston area on this side (m²).
    pub piston_area: f64,
    /// Bore (m), for the wall area.
    pub bore: f64,
    /// Wall heat-transfer coefficient (W/(m²·K)).
    pub heat_transfer: f64,
    /// Wall temperature (K).
    pub wall_temperature: f64,
}

impl LumpedChamber {
    /// The two chambers (drive, cushion) of a case.
    pub fn pair(case: &Case, area_drive: f64, area_cushion: f64) -> (LumpedChamber, LumpedChamber) {
        let cyl = &case.cylinder;
        let wall = cyl.wall_temperature.unwrap_or(case.environment.temperature);
        let make = |dead_volume, piston_area| LumpedChamber {
            dead_volume,
            piston_area,
            bore: cyl.bore,
            heat_transfer: cyl.heat_transfer_coefficient,
            wall_temperature: wall,
        };
        (
            make(cyl.dead_volume_drive, area_drive),
            make(cyl.dead_volume_cushion, area_cushion),
        )
    }

    /// Volume (m³) at piston travel `length` into this chamber's side (x for the drive
    /// chamber, stroke − x for the cushion).
    #[inline]
    pub fn volume(&self, length: f64) -> f64 {
        self.dead_volume + self.piston_area * length
    }

    /// Uniform state from mass (kg) and internal energy (J) at volume `volume` (m³).
    #[inline]
    pub fn state(gas: &GasProps, mass: f64, energy: f64, volume: f64) -> GasState {
        // p = m R T / V = (γ − 1) U / V: formed from the energy, not from T, so the
        // two divisions do not wait for each other.
        GasState {
            p: (gas.gamma - 1.0) * energy / volume,
            t: energy / (mass * gas.cv),
        }
    }

    /// Wall heat flow into the gas (W) at temperature `t` (K), chamber length `length`.
    #[inline]
    pub fn wall_heat(&self, length: f64, t: f64) -> f64 {
        if self.heat_transfer == 0.0 {
            return 0.0;
        }
        let lateral = std::f64::consts::PI
            * self.bore
            * (length.max(0.0) + self.dead_volume / self.piston_area.max(1e-12));
        let area = lateral + 2.0 * self.piston_area;
        self.heat_transfer * area * (self.wall_temperature - t)
    }

    /// Initial (mass, internal energy) for pressure `p`, temperature `t`, volume `v`.
    pub fn initial(gas: &GasProps, p: f64, t: f64, v: f64) -> (f64, f64) {
        let m = p * v / (gas.r * t);
        (m, m * gas.cv * t)
    }
}
