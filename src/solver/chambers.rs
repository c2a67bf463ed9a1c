//! The interface between the shared launcher code (mechanics, valves, control, metrics,
//! the ODE driver) and a spatially resolved gas model of the two chambers.
//!
//! The lumped chambers live inside the driver's ODE state. A field model (the
//! axisymmetric finite-volume grid) is advanced in lock-step instead: for each of its
//! steps the driver freezes a [`ChambersView`], integrates mechanics, receiver and port
//! flows over the step (locating events inside it, which may shorten it), and hands the
//! model the piston motion and the mass and energy each port delivered.

use super::{FieldFrame, SolverError};

/// The gas state a port or the piston sees.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GasState {
    /// Pressure (Pa).
    pub p: f64,
    /// Temperature (K).
    pub t: f64,
}

/// What the launcher sees of both chambers at the start of a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChambersView {
    /// Mean pressure on the piston's drive face (Pa).
    pub drive_face: f64,
    /// Mean pressure on the piston's cushion face (Pa).
    pub cushion_face: f64,
    /// State in the cells next to the supply port (drive cover).
    pub supply_port: GasState,
    /// State in the cells next to RV1 (drive cover).
    pub rv1_port: GasState,
    /// State in the cells next to RV2 (cushion cover).
    pub rv2_port: GasState,
    /// Mass-weighted mean state of the drive chamber (for the series).
    pub drive_mean: GasState,
    /// Mass-weighted mean state of the cushion chamber (for the series).
    pub cushion_mean: GasState,
    /// Largest cell pressure in the cushion chamber (Pa) (the metric's 2-D definition).
    pub cushion_peak: f64,
}

/// Mass and energy a port delivered over one step; positive into the chamber.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Delivery {
    /// Mass (kg).
    pub mass: f64,
    /// Total enthalpy (J): Σ ṁ·h₀ of the upstream state, dt-integrated.
    pub energy: f64,
}

/// What each port delivered over one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PortDeliveries {
    pub supply: Delivery,
    pub rv1: Delivery,
    pub rv2: Delivery,
}

/// The piston's motion over one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PistonMotion {
    /// Position at the start and the end of the step (m).
    pub x0: f64,
    pub x1: f64,
    /// Speed at the start and the end of the step (m/s).
    pub v0: f64,
    pub v1: f64,
}

/// Totals of a chamber, for the conservation checks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChamberTotals {
    /// Mass (kg).
    pub mass: f64,
    /// Total energy, internal + kinetic (J).
    pub energy: f64,
}

/// A spatially resolved model of both chambers.
pub trait FieldChambers: Send {
    /// The largest stable step from the current state (s).
    fn max_dt(&self) -> f64;
    /// What the launcher sees now.
    fn view(&self) -> ChambersView;
    /// Advance by `dt` with the piston moving as given and the ports' deliveries as
    /// sources. Returns the number of cell updates done. `t` is the time at the start of
    /// the step (for error reports).
    fn advance(
        &mut self,
        t: f64,
        dt: f64,
        piston: &PistonMotion,
        deliveries: &PortDeliveries,
    ) -> Result<u64, SolverError>;
    /// The velocity-Verlet close of the last step (see [`super::coupling`]), for a
    /// model that takes it: the piston's end speed is corrected to `speed` (m/s) and
    /// each chamber does the work of the change of its face pressure over the step,
    /// (p_end − p_start)·A·`work_length` (`work_length`, m: half the step times the
    /// piston's mean speed over the correction), so the energy books stay closed.
    /// Returns whether the model took it; the default does not, and the coupling of
    /// that model stays of the first order in time.
    fn close_step(&mut self, _t: f64, _work_length: f64, _speed: f64) -> Result<bool, SolverError> {
        Ok(false)
    }
    /// A snapshot of both chambers for the dashboard.
    fn frame(&self, t: f64, piston_position: f64) -> FieldFrame;
    /// (drive, cushion) totals.
    fn totals(&self) -> (ChamberTotals, ChamberTotals);
}
