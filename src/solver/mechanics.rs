//! The moving system reduced to the piston: masses, tackle, rail resistance, seal and
//! viscous friction, the end stops. Shared by both gas models.

use crate::case::{Case, DriveSide};

/// Standard gravity (m/s²), also the unit of reported overloads.
pub const G: f64 = 9.80665;

/// Which end stop the piston is in contact with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cover {
    /// The drive chamber's cover at x = 0.
    Drive,
    /// The cushion chamber's cover at x = stroke.
    Cushion,
}

impl Cover {
    pub fn name(self) -> &'static str {
        match self {
            Cover::Drive => "drive cover",
            Cover::Cushion => "cushion cover",
        }
    }
}

/// The discrete state of the mechanics, constant within an integration step and changed
/// only at located events (so the right-hand side is smooth inside every step).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MechanicsMode {
    /// The UAV has left the guide.
    pub released: bool,
    /// Held by the lock until the drive pressure reaches `lock_release_pressure`.
    pub locked: bool,
    /// In contact with an end stop.
    pub contact: Option<Cover>,
    /// Moving forward (v ≥ 0): selects the tackle efficiency law.
    pub forward: bool,
}

/// Forces on the piston, positive in the direction of travel (N).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Forces {
    /// p_d A_drive − p_c A_cush.
    pub gas: f64,
    /// p_atm (A_cush − A_drive): atmosphere on the rod end.
    pub atmosphere: f64,
    /// Cart resistance, seal and viscous friction (≤ 0 · sign of v).
    pub resistance: f64,
    /// End-stop force.
    pub stop: f64,
}

impl Forces {
    pub fn total(&self) -> f64 {
        self.gas + self.atmosphere + self.resistance + self.stop
    }
}

/// Parameters of the mechanics, derived from a case once.
#[derive(Debug, Clone, PartialEq)]
pub struct Mechanics {
    /// Tackle ratio n (–).
    pub tackle_ratio: f64,
    efficiency: f64,
    piston_mass: f64,
    cart_mass: f64,
    uav_mass: f64,
    /// g (sin θ + μ cos θ) (m/s²): cart resistance per kg.
    resistance_per_kg: f64,
    seal_friction: f64,
    friction_velocity: f64,
    viscous_friction: f64,
    stiffness: f64,
    damping: f64,
    /// Piston stroke (m).
    pub stroke: f64,
    /// Piston area on the drive side (m²).
    pub area_drive: f64,
    /// Piston area on the cushion side (m²).
    pub area_cushion: f64,
    atmosphere: f64,
    /// Constants of the force law, derived once (the same arithmetic as the formulas
    /// they replace, so the same bits): the tackle's resistance indexed by
    /// [released][forward], the reduced mass by [released], p_atm (A_cush − A_drive).
    tackle: [[f64; 2]; 2],
    reduced: [f64; 2],
    atmosphere_force: f64,
}

impl Mechanics {
    pub fn new(case: &Case) -> Mechanics {
        let m = &case.mechanics;
        let cyl = &case.cylinder;
        let full = std::f64::consts::PI * cyl.bore * cyl.bore / 4.0;
        let annulus = full - std::f64::consts::PI * cyl.rod_diameter * cyl.rod_diameter / 4.0;
        let (area_drive, area_cushion) = match cyl.drive_side {
            DriveSide::Rod => (annulus, full),
            DriveSide::Cap => (full, annulus),
        };
        let theta = m.rail_angle_deg.to_radians();
        let mut me = Mechanics {
            tackle_ratio: m.tackle_ratio,
            efficiency: m.tackle_efficiency,
            piston_mass: m.piston_mass,
            cart_mass: m.cart_mass,
            uav_mass: m.uav_mass,
            resistance_per_kg: G * (theta.sin() + m.rail_friction * theta.cos()),
            seal_friction: m.seal_friction,
            friction_velocity: m.friction_velocity,
            viscous_friction: m.viscous_friction,
            stiffness: m.end_stop.stiffness,
            damping: m.end_stop.damping,
            stroke: cyl.stroke,
            area_drive,
            area_cushion,
            atmosphere: case.environment.pressure,
            tackle: [[0.0; 2]; 2],
            reduced: [0.0; 2],
            atmosphere_force: 0.0,
        };
        for released in [false, true] {
            let n = me.tackle_ratio;
            let cart = me.rail_mass(released) * me.resistance_per_kg;
            me.tackle[usize::from(released)] = [n * cart * me.efficiency, n * cart / me.efficiency];
            me.reduced[usize::from(released)] = me.piston_mass + n * n * me.rail_mass(released);
        }
        me.atmosphere_force = me.atmosphere * (me.area_cushion - me.area_drive);
        me
    }

    /// Mass carried on the rail (kg).
    fn rail_mass(&self, released: bool) -> f64 {
        if released {
            self.cart_mass
        } else {
            self.cart_mass + self.uav_mass
        }
    }

    /// Mass reduced to the piston: m_piston + n²·(rail mass) (kg).
    #[inline]
    pub fn reduced_mass(&self, released: bool) -> f64 {
        self.reduced[usize::from(released)]
    }

    /// Kinetic energy the UAV takes away at release (J), at piston speed `v`.
    pub fn uav_kinetic_energy(&self, v: f64) -> f64 {
        let cart_speed = self.tackle_ratio * v;
        0.5 * self.uav_mass * cart_speed * cart_speed
    }

    /// Penetration into the cover of `cover` at position `x` (m), and its rate (m/s).
    pub fn penetration(&self, cover: Cover, x: f64, v: f64) -> (f64, f64) {
        match cover {
            Cover::Drive => (-x, -v),
            Cover::Cushion => (x - self.stroke, v),
        }
    }

    /// The end stop's spring-and-damper force on the piston while in contact with
    /// `cover`, before it is clamped at zero (N, positive pushing the piston out): it
    /// crosses zero where the piston leaves the damper while still inside the cover's
    /// depth, a kink in the force law the run locates as an event.
    pub fn stop_push(&self, cover: Cover, x: f64, v: f64) -> f64 {
        let (depth, rate) = self.penetration(cover, x, v);
        self.stiffness * depth + self.damping * rate
    }

    /// Forces at position `x` (m), speed `v` (m/s), face pressures (Pa), in `mode`.
    #[inline]
    pub fn forces(
        &self,
        x: f64,
        v: f64,
        p_drive: f64,
        p_cushion: f64,
        mode: &MechanicsMode,
    ) -> Forces {
        let tackle = self.tackle[usize::from(mode.released)][usize::from(mode.forward)];
        // No seal friction (a case without it) needs no tanh: 0·tanh is 0.
        let seal = if self.seal_friction == 0.0 {
            0.0
        } else {
            self.seal_friction * saturating_tanh(v / self.friction_velocity)
        };
        let resistance = -tackle - seal - self.viscous_friction * v;
        let stop = match mode.contact {
            None => 0.0,
            Some(cover) => {
                let push = self.stop_push(cover, x, v).max(0.0);
                match cover {
                    Cover::Drive => push,
                    Cover::Cushion => -push,
                }
            }
        };
        Forces {
            gas: p_drive * self.area_drive - p_cushion * self.area_cushion,
            atmosphere: self.atmosphere_force,
            resistance,
            stop,
        }
    }

    /// Piston acceleration (m/s²) from the forces; zero while locked.
    #[inline]
    pub fn acceleration(&self, forces: &Forces, mode: &MechanicsMode) -> f64 {
        if mode.locked {
            return 0.0;
        }
        forces.total() / self.reduced_mass(mode.released)
    }

    /// Cart overload (g) for a piston acceleration (m/s²).
    pub fn cart_overload_g(&self, piston_acceleration: f64) -> f64 {
        self.tackle_ratio * piston_acceleration / G
    }
}

/// tanh(x), with ±1 for |x| ≥ 22 without the call: there tanh(x) is 1 − 2/(e^(2|x|) + 1),
/// within 2⁻⁶² of 1, and the C library returns exactly ±1 from |x| ≥ 22 on (so the
/// value is the library's to the bit: `saturating_tanh_is_the_library_tanh`). A piston
/// faster than 22 friction velocities (0.22 m/s on the reference case) skips the call.
#[inline]
fn saturating_tanh(x: f64) -> f64 {
    if x.abs() >= 22.0 {
        1f64.copysign(x)
    } else {
        x.tanh()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn free() -> MechanicsMode {
        MechanicsMode {
            released: false,
            locked: false,
            contact: None,
            forward: true,
        }
    }

    #[test]
    fn saturating_tanh_is_the_library_tanh() {
        let mut x = 1e-3_f64;
        while x < 1e3 {
            for v in [x, -x, 22.0, -22.0, 21.999_999_999_999_996, f64::INFINITY] {
                assert_eq!(saturating_tanh(v).to_bits(), v.tanh().to_bits(), "{v}");
            }
            x *= 1.001;
        }
        assert!(saturating_tanh(f64::NAN).is_nan());
    }

    #[test]
    fn areas_follow_drive_side() {
        let mut case = Case::reference();
        let m = Mechanics::new(&case);
        let full = std::f64::consts::PI * 0.32f64.powi(2) / 4.0;
        let rod = std::f64::consts::PI * 0.09f64.powi(2) / 4.0;
        assert!((m.area_drive - (full - rod)).abs() < 1e-15);
        assert!((m.area_cushion - full).abs() < 1e-15);
        case.cylinder.drive_side = DriveSide::Cap;
        let m = Mechanics::new(&case);
        assert!((m.area_drive - full).abs() < 1e-15);
    }

    #[test]
    fn balanced_at_atmosphere() {
        // Both chambers at atmosphere, at rest: no net force (the rod's atmosphere term
        // cancels the area difference).
        let case = Case::reference();
        let m = Mechanics::new(&case);
        let p = case.environment.pressure;
        let f = m.forces(0.1, 0.0, p, p, &free());
        assert!(f.total().abs() < 1e-9, "{f:?}");
    }

    #[test]
    fn reduced_mass_and_rail_resistance() {
        let mut case = Case::reference();
        case.mechanics.rail_angle_deg = 30.0;
        case.mechanics.rail_friction = 0.1;
        case.mechanics.tackle_efficiency = 0.9;
        case.mechanics.seal_friction = 0.0;
        case.mechanics.viscous_friction = 0.0;
        let m = Mechanics::new(&case);
        assert!((m.reduced_mass(false) - (25.0 + 64.0 * 49.6)).abs() < 1e-12);
        assert!((m.reduced_mass(true) - (25.0 + 64.0 * 4.6)).abs() < 1e-12);
        let p = case.environment.pressure;
        let f_cart = 49.6 * G * (0.5 + 0.1 * 30f64.to_radians().cos());
        let fwd = m.forces(0.1, 1.0, p, p, &free());
        assert!((fwd.resistance + 8.0 * f_cart / 0.9).abs() < 1e-9);
        let back = m.forces(
            0.1,
            -1.0,
            p,
            p,
            &MechanicsMode {
                forward: false,
                ..free()
            },
        );
        assert!((back.resistance + 8.0 * f_cart * 0.9).abs() < 1e-9);
    }

    #[test]
    fn end_stops_push_back_only() {
        let case = Case::reference();
        let m = Mechanics::new(&case);
        let p = case.environment.pressure;
        let mode = MechanicsMode {
            contact: Some(Cover::Cushion),
            ..free()
        };
        let f = m.forces(1.39 + 1e-4, 1.0, p, p, &mode);
        assert!((f.stop + (2e8 * 1e-4 + 2e4 * 1.0)).abs() < 1e-6);
        // Leaving fast: spring + damper would pull, the stop does not.
        let f = m.forces(1.39 + 1e-6, -5.0, p, p, &mode);
        assert_eq!(f.stop, 0.0);
    }

    /// The unclamped push k·depth + c·rate, whose zero inside the cover's depth the run
    /// locates: leaving the cushion cover at 5 m/s it is zero at depth c·5/k = 0.5 mm.
    #[test]
    fn the_push_crosses_zero_inside_the_depth() {
        let case = Case::reference();
        let m = Mechanics::new(&case);
        let depth = 2e4 * 5.0 / 2e8;
        assert!(m.stop_push(Cover::Cushion, 1.39 + depth, -5.0).abs() < 1e-6);
        assert!(m.stop_push(Cover::Cushion, 1.39 + 1.01 * depth, -5.0) > 0.0);
        assert!(m.stop_push(Cover::Cushion, 1.39 + 0.99 * depth, -5.0) < 0.0);
        // The drive cover mirrors it.
        assert!(m.stop_push(Cover::Drive, -depth, 5.0).abs() < 1e-9);
    }
}
