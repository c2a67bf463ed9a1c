//! The physics of the axisymmetric Euler equations, apart from any mesh: conserved ↔
//! primitive, the HLLC Riemann flux on a moving face, the exact wall (reflection)
//! problem, and the signal speed for the CFL step.
//!
//! Conserved per unit volume: `[ρ, ρu_z, ρu_r, E]` (kg/m³, kg/(m²·s), kg/(m²·s), J/m³).
//! Primitive: `[ρ, u_z, u_r, p]` (kg/m³, m/s, m/s, Pa).

/// Conserved state of a cell per unit volume: `[ρ, ρu_z, ρu_r, E]`.
pub type Conserved = [f64; 4];

/// Index of the axial momentum (and axial velocity) component.
pub const AXIAL: usize = 1;
/// Index of the radial momentum (and radial velocity) component.
pub const RADIAL: usize = 2;

/// Primitive state of a cell.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Primitive {
    /// Density (kg/m³).
    pub rho: f64,
    /// Axial velocity (m/s).
    pub u_z: f64,
    /// Radial velocity (m/s).
    pub u_r: f64,
    /// Pressure (Pa).
    pub p: f64,
}

/// Why a conserved state has no physical primitive.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("ρ = {rho:.6e} kg/m³, p = {p:.6e} Pa")]
pub struct NonPhysicalCell {
    /// Density found (kg/m³).
    pub rho: f64,
    /// Pressure found (Pa).
    pub p: f64,
}

/// One side of a Riemann problem with the derived quantities the HLLC flux needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RiemannSide {
    pub rho: f64,
    pub u_z: f64,
    pub u_r: f64,
    pub p: f64,
    /// Total energy per unit volume (J/m³).
    pub e: f64,
    /// Sound speed (m/s).
    pub a: f64,
    /// √ρ.
    pub sqrt_rho: f64,
    /// Total specific enthalpy (J/kg).
    pub h: f64,
    /// Total energy per unit mass, E/ρ (J/kg).
    pub e_per_mass: f64,
}

impl RiemannSide {
    #[inline(always)]
    fn normal_tangential(&self, normal: usize) -> (f64, f64) {
        if normal == AXIAL {
            (self.u_z, self.u_r)
        } else {
            (self.u_r, self.u_z)
        }
    }
}

/// The ideal gas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdealGas {
    /// Ratio of specific heats γ (–).
    pub gamma: f64,
    /// Specific gas constant R (J/(kg·K)).
    pub gas_constant: f64,
}

impl IdealGas {
    /// Primitive from conserved, or an error if density or pressure is not positive
    /// and finite.
    #[inline]
    pub fn try_to_primitive(&self, u: &Conserved) -> Result<Primitive, NonPhysicalCell> {
        let rho = u[0];
        let inv_rho = 1.0 / rho;
        let (u_z, u_r) = (u[AXIAL] * inv_rho, u[RADIAL] * inv_rho);
        let p = (self.gamma - 1.0) * (u[3] - 0.5 * rho * (u_z * u_z + u_r * u_r));
        if rho > 0.0 && p > 0.0 && rho.is_finite() && p.is_finite() {
            Ok(Primitive { rho, u_z, u_r, p })
        } else {
            Err(NonPhysicalCell { rho, p })
        }
    }

    /// Conserved from primitive.
    #[inline]
    pub fn to_conserved(&self, w: &Primitive) -> Conserved {
        let kinetic = 0.5 * w.rho * (w.u_z * w.u_z + w.u_r * w.u_r);
        [
            w.rho,
            w.rho * w.u_z,
            w.rho * w.u_r,
            w.p / (self.gamma - 1.0) + kinetic,
        ]
    }

    /// Temperature (K).
    #[inline]
    pub fn temperature(&self, w: &Primitive) -> f64 {
        w.p / (w.rho * self.gas_constant)
    }

    /// Sound speed (m/s).
    #[inline]
    pub fn sound_speed(&self, w: &Primitive) -> f64 {
        (self.gamma * w.p / w.rho).sqrt()
    }

    /// Pressure on a wall from the exact reflection problem: `u_into` is the gas speed
    /// toward the wall relative to the wall (m/s). Compression gives the reflected
    /// shock (`p₂ = p₁ + ρ₁ W_s u`, physics.md), expansion the rarefaction
    /// (vacuum-limited at 0).
    #[inline]
    pub fn wall_pressure(&self, w: &Primitive, u_into: f64) -> f64 {
        let g = self.gamma;
        let a = self.sound_speed(w);
        if u_into >= 0.0 {
            let c = 0.25 * (g + 1.0) * u_into;
            w.p + w.rho * u_into * (c + (c * c + a * a).sqrt())
        } else {
            let base = 1.0 + 0.5 * (g - 1.0) * u_into / a;
            if base <= 0.0 {
                0.0
            } else {
                w.p * base.powf(2.0 * g / (g - 1.0))
            }
        }
    }

    /// The quantities of one side of a Riemann problem that the HLLC flux needs,
    /// computed once per state (a first-order cell's state serves four faces).
    #[inline(always)]
    pub fn riemann_side(&self, w: &Primitive) -> RiemannSide {
        // 1/(γ − 1) is loop-invariant where this is inlined: one division fewer.
        let e = w.p * (1.0 / (self.gamma - 1.0)) + 0.5 * w.rho * (w.u_z * w.u_z + w.u_r * w.u_r);
        let inv_rho = 1.0 / w.rho;
        RiemannSide {
            rho: w.rho,
            u_z: w.u_z,
            u_r: w.u_r,
            p: w.p,
            e,
            a: (self.gamma * w.p * inv_rho).sqrt(),
            sqrt_rho: w.rho.sqrt(),
            h: (e + w.p) * inv_rho,
            e_per_mass: e * inv_rho,
        }
    }

    /// The ALE Godunov flux `F(U) − w U` through a face of normal `normal` ([`AXIAL`]
    /// or [`RADIAL`]) moving at `w` (m/s) along that normal, from the HLLC solution of
    /// the Riemann problem between `left` (the lower side) and `right`, with Einfeldt
    /// wave-speed bounds.
    #[inline]
    pub fn hllc_flux(
        &self,
        left: &Primitive,
        right: &Primitive,
        normal: usize,
        w: f64,
    ) -> Conserved {
        self.hllc_flux_sides(
            &self.riemann_side(left),
            &self.riemann_side(right),
            normal,
            w,
        )
    }

    /// [`IdealGas::hllc_flux`] from precomputed sides.
    #[inline(always)]
    pub fn hllc_flux_sides(
        &self,
        left: &RiemannSide,
        right: &RiemannSide,
        normal: usize,
        w: f64,
    ) -> Conserved {
        let g = self.gamma;
        let tangent = AXIAL + RADIAL - normal;
        let (unl, utl) = left.normal_tangential(normal);
        let (unr, utr) = right.normal_tangential(normal);
        let (el, er) = (left.e, right.e);
        let (al, ar) = (left.a, right.a);
        // Roe averages for the Einfeldt bounds.
        let (sl_rho, sr_rho) = (left.sqrt_rho, right.sqrt_rho);
        let inv = 1.0 / (sl_rho + sr_rho);
        let u_roe = (sl_rho * unl + sr_rho * unr) * inv;
        let h_roe = (sl_rho * left.h + sr_rho * right.h) * inv;
        let v2_roe = u_roe * u_roe + {
            let ut = (sl_rho * utl + sr_rho * utr) * inv;
            ut * ut
        };
        let a_roe = ((g - 1.0) * (h_roe - 0.5 * v2_roe)).max(0.0).sqrt();
        let s_l = (unl - al).min(u_roe - a_roe);
        let s_r = (unr + ar).max(u_roe + a_roe);
        let dl = left.rho * (s_l - unl);
        let dr = right.rho * (s_r - unr);
        let s_star = (right.p - left.p + unl * dl - unr * dr) / (dl - dr);

        // Local frame flux: [mass, normal momentum, tangential momentum, energy].
        let local = if w <= s_l {
            physical_minus_w(left.rho, unl, utl, left.p, el, w)
        } else if w >= s_r {
            physical_minus_w(right.rho, unr, utr, right.p, er, w)
        } else if w <= s_star {
            star_flux(left, unl, utl, dl, s_l, s_star, w)
        } else {
            star_flux(right, unr, utr, dr, s_r, s_star, w)
        };
        let mut flux = [local[0], 0.0, 0.0, local[3]];
        flux[normal] = local[1];
        flux[tangent] = local[2];
        flux
    }

    /// Largest signal rate of a cell for the dimensionally split scheme (each sweep is
    /// one-dimensional): `max((|u_z − w| + a)/Δz, (|u_r| + a)/Δr)` (1/s), with `w` the
    /// grid speed.
    #[inline]
    pub fn signal_rate(&self, w: &Primitive, grid_speed: f64, dz: f64, dr: f64) -> f64 {
        let a = self.sound_speed(w);
        (((w.u_z - grid_speed).abs() + a) / dz).max((w.u_r.abs() + a) / dr)
    }
}

/// `F(U) − wU` of one state, in the face's local frame.
#[inline(always)]
fn physical_minus_w(rho: f64, un: f64, ut: f64, p: f64, e: f64, w: f64) -> [f64; 4] {
    let rel = un - w;
    [
        rho * rel,
        rho * un * rel + p,
        rho * ut * rel,
        e * rel + p * un,
    ]
}

/// `F_K + S_K (U*_K − U_K) − w U*_K` for the star region on side K, with
/// `d = ρ_K (S_K − u_K)`.
#[inline(always)]
fn star_flux(
    side: &RiemannSide,
    un: f64,
    ut: f64,
    d: f64,
    s_k: f64,
    s_star: f64,
    w: f64,
) -> [f64; 4] {
    let (rho, p, e) = (side.rho, side.p, side.e);
    let f = physical_minus_w(rho, un, ut, p, e, 0.0);
    let factor = d / (s_k - s_star);
    let star = [
        factor,
        factor * s_star,
        factor * ut,
        factor * (side.e_per_mass + (s_star - un) * (s_star + p / d)),
    ];
    let u = [rho, rho * un, rho * ut, e];
    let mut out = [0.0; 4];
    for i in 0..4 {
        out[i] = f[i] + s_k * (star[i] - u[i]) - w * star[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const AIR: IdealGas = IdealGas {
        gamma: 1.4,
        gas_constant: 287.05,
    };

    #[test]
    fn primitive_round_trip_and_rejection() {
        let w = Primitive {
            rho: 1.2,
            u_z: 30.0,
            u_r: -4.0,
            p: 2e5,
        };
        let back = AIR.try_to_primitive(&AIR.to_conserved(&w)).unwrap();
        assert!((back.p - w.p).abs() < 1e-9 * w.p && (back.u_r - w.u_r).abs() < 1e-12);
        let mut u = AIR.to_conserved(&w);
        u[3] = 0.0;
        assert!(AIR.try_to_primitive(&u).is_err());
        u[0] = f64::NAN;
        assert!(AIR.try_to_primitive(&u).is_err());
    }

    /// A uniform state gives the physical flux on a fixed face, and its ALE flux on a
    /// moving one (consistency of the Riemann solver).
    #[test]
    fn hllc_is_consistent() {
        let w = Primitive {
            rho: 1.1,
            u_z: 50.0,
            u_r: 7.0,
            p: 1.5e5,
        };
        let u = AIR.to_conserved(&w);
        for (normal, un) in [(AXIAL, w.u_z), (RADIAL, w.u_r)] {
            for grid in [0.0, 20.0, -300.0, 900.0] {
                let f = AIR.hllc_flux(&w, &w, normal, grid);
                let mut want = [0.0; 4];
                for i in 0..4 {
                    want[i] = u[i] * (un - grid);
                }
                want[normal] += w.p;
                want[3] += w.p * un;
                for i in 0..4 {
                    assert!((f[i] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()));
                }
            }
        }
    }

    /// The wall pressure matches the piston-shock formula of physics.md and the
    /// isentropic expansion.
    #[test]
    fn wall_pressure_formulas() {
        let w = Primitive {
            rho: 1.2,
            u_z: 0.0,
            u_r: 0.0,
            p: 1e5,
        };
        let a = AIR.sound_speed(&w);
        let up = 100.0;
        let ws = 2.4 * up / 4.0 + ((2.4 * up / 4.0f64).powi(2) + a * a).sqrt();
        assert!((AIR.wall_pressure(&w, up) - (1e5 + 1.2 * ws * up)).abs() < 1e-6);
        let pe = 1e5 * (1.0 - 0.2 * up / a).powf(7.0);
        assert!((AIR.wall_pressure(&w, -up) - pe).abs() < 1e-6);
        assert_eq!(AIR.wall_pressure(&w, -10.0 * a), 0.0);
    }
}
