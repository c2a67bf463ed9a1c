//! The second-order (velocity-Verlet) coupling of a field model with the launcher.
//!
//! Over a coupling step the driver holds the chambers' view (the piston-face pressures,
//! the ports' states) at the step's start: the launcher's ODE then moves the piston as
//! the half kick and the drift of a kick–drift–kick step do (x₁ = x₀ + v₀Δt + ½a₀Δt²,
//! the face speed the gas sees over the step is v₀ + ½a₀Δt on average), and the gas
//! is advanced with the piston on that path, with no extrapolated pressure in it.
//! Left so, the end speed and the ports' deliveries are of the first order in Δt (the
//! force and the flows lag through the step). [`close_step`] is the second half kick,
//! read from the gas after its step: at the start of the next step the piston's speed
//! gets ½Δt (a(end view) − a(start view)), the supply's flow the trapezoid's
//! ½Δt (ṁ(end) − ṁ(start)) (on the receiver and the supply's books at once, into the
//! chamber with the next step's delivery), and the model does the matching piston work
//! ([`FieldChambers::close_step`]), so the energy books stay closed. Both differences
//! are taken at the step's end state (time, valve openings, position, speed), so they
//! hold only the change of the gas over the step.
//!
//! The relief valves' flows are not closed so. They vent to the atmosphere, and near
//! a small pressure difference the orifice law is stiff (ṁ ∝ √Δp): measured on
//! `examples/damper-issue-14.json` at 10 × 20 mm, RV2's flow read at the start and at
//! the end of one step differs by up to 25× (−0.01 against −0.28 kg/s), in a pattern
//! that repeats every few steps; the trapezoid of such a pair is no better than
//! either end, and closing RV1 and RV2 with it drove the reference case's squeeze film
//! to vacuum on 20 and 40 radial cells. (Those swings came from an approach region the
//! size of the opening, a few grams of gas against RV2's flow; the region now reaches
//! one diameter further, [`APPROACH_REACH`](super::axisym::ports::APPROACH_REACH), and
//! the cushion's launch pressure no longer depends on the Courant number.)
//!
//! A step is closed so only when no event cut it short (a release changes the reduced
//! mass, a reversal or a stop is located on the speed the correction would change) and
//! the correction does not move the speed across zero: such a step keeps its first-
//! order end, one step's O(Δt²) error. Nor while the piston is in contact with an end
//! stop: there the stiff stop spring, which the ODE integrates itself, sets the
//! motion, and the squeeze film between piston and cover is close to vacuum on the
//! rebound; closed there, the reference case's film went non-physical on 20 radial
//! cells (measured). The contact stays of the first order in time.

use super::chambers::{ChambersView, FieldChambers};
use super::launcher::{ix, Launcher, N};
use super::SolverError;

/// What [`close_step`] needs of the step before: the view it held, and its length (s).
#[derive(Debug, Clone, Copy)]
pub struct LastStep {
    pub view: ChambersView,
    pub dt: f64,
}

/// Close the last step at (t, y) (y: the launcher's state the step ended in), as the
/// module says: `y`'s speed, receiver mass and port books are corrected in place when
/// the model takes the close. Returns whether it did.
pub fn close_step(
    launcher: &mut Launcher,
    field: &mut dyn FieldChambers,
    last: &LastStep,
    t: f64,
    y: &mut [f64; N],
) -> Result<bool, SolverError> {
    if launcher.mode.contact.is_some() {
        return Ok(false);
    }
    let end_view = field.view();
    let held = launcher.field;
    launcher.field = Some(last.view);
    let start = launcher.snapshot(t, y);
    launcher.field = Some(end_view);
    let end = launcher.snapshot(t, y);
    launcher.field = held;
    let half = 0.5 * last.dt;
    let v = y[ix::V];
    let dv = half * (end.acceleration - start.acceleration);
    let speed = v + dv;
    if !(speed.is_finite() && dv.is_finite()) || v * speed < 0.0 {
        return Ok(false);
    }
    if !field.close_step(t, half * (v + 0.5 * dv), speed)? {
        return Ok(false);
    }
    y[ix::V] = speed;
    let supply = port_close(
        half,
        (start.mdot_supply, start.hdot_supply),
        (end.mdot_supply, end.hdot_supply),
    );
    y[ix::RECEIVER_MASS] -= supply.0;
    y[ix::SUPPLY_MASS] += supply.0;
    y[ix::SUPPLY_ENERGY] += supply.1;
    Ok(true)
}

/// Largest port close (`port_close`) against the step's own delivery (–).
pub const MAX_PORT_CLOSE: f64 = 0.5;

/// A port's trapezoid close over a step of `2·half` (s): the mass (kg) and enthalpy (J)
/// ½Δt (ṁ₁ − ṁ₀), ½Δt (Ḣ₁ − Ḣ₀) from its flow (ṁ, Ḣ) at the start and the end view.
/// None when the flow reverses over the step (a mass and an enthalpy of different
/// upstream states would be deposited together), and at most [`MAX_PORT_CLOSE`] of
/// the step's own delivery (a flow that changes so much within one step, as through
/// the squeeze film, is not resolved by it anyway).
fn port_close(half: f64, start: (f64, f64), end: (f64, f64)) -> (f64, f64) {
    if start.0 * end.0 <= 0.0 {
        return (0.0, 0.0);
    }
    let (mass, enthalpy) = (half * (end.0 - start.0), half * (end.1 - start.1));
    let bound = MAX_PORT_CLOSE * (2.0 * half * start.0).abs();
    let scale = if mass.abs() > bound {
        bound / mass.abs()
    } else {
        1.0
    };
    (scale * mass, scale * enthalpy)
}
