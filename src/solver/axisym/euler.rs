//! The physics of the axisymmetric Euler equations, apart from any mesh: conserved ↔
//! primitive, the HLLC Riemann flux on a moving face, the exact wall (reflection)
//! problem, and the signal speed for the CFL step.
//!
//! Conserved per unit volume: `[ρ, ρu_z, ρu_r, E]` (kg/m³, kg/(m²·s), kg/(m²·s), J/m³).
//! Primitive: `[ρ, u_z, u_r, p]` (kg/m³, m/s, m/s, Pa).

use wide::{f64x4, CmpGe, CmpGt, CmpLe, CmpLt};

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
    /// The primitive state of this side.
    #[inline(always)]
    pub fn primitive(&self) -> Primitive {
        Primitive {
            rho: self.rho,
            u_z: self.u_z,
            u_r: self.u_r,
            p: self.p,
        }
    }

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
        self.try_to_side(u).map(|(w, _)| w)
    }

    /// Primitive and Riemann side from conserved (one reciprocal of ρ for both), or an
    /// error as [`IdealGas::try_to_primitive`].
    #[inline(always)]
    pub fn try_to_side(&self, u: &Conserved) -> Result<(Primitive, RiemannSide), NonPhysicalCell> {
        let rho = u[0];
        let inv_rho = 1.0 / rho;
        let (u_z, u_r) = (u[AXIAL] * inv_rho, u[RADIAL] * inv_rho);
        let p = (self.gamma - 1.0) * (u[3] - 0.5 * rho * (u_z * u_z + u_r * u_r));
        if rho > 0.0 && p > 0.0 && rho.is_finite() && p.is_finite() {
            let e = u[3];
            let side = RiemannSide {
                rho,
                u_z,
                u_r,
                p,
                e,
                a: (self.gamma * p * inv_rho).sqrt(),
                sqrt_rho: rho.sqrt(),
                h: (e + p) * inv_rho,
                e_per_mass: e * inv_rho,
            };
            Ok((Primitive { rho, u_z, u_r, p }, side))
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
    /// shock (`p₂ = p₁ + ρ₁ W_s u`, docs/model.md), expansion the rarefaction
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
                // 2γ/(γ − 1) is a whole number for air (7): powi is several times faster.
                let exponent = 2.0 * g / (g - 1.0);
                let whole = exponent.round();
                if (exponent - whole).abs() < 1e-9 && whole.abs() < 64.0 {
                    w.p * base.powi(whole as i32)
                } else {
                    w.p * base.powf(exponent)
                }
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

    /// The scalar reference of [`IdealGas::hllc_flux_x4`], which the sweeps use (the
    /// tests hold the two equal). The ALE Godunov flux `F(U) − w U` through a face of
    /// normal `normal` ([`AXIAL`]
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
        } else {
            let side = |k: &RiemannSide, un: f64, ut: f64, d: f64, s_k: f64| StarSide {
                rho: k.rho,
                un,
                ut,
                p: k.p,
                e: k.e,
                e_per_mass: k.e_per_mass,
                d,
                s_k,
            };
            if w <= s_star {
                star_flux(&side(left, unl, utl, dl, s_l), s_star, w)
            } else {
                star_flux(&side(right, unr, utr, dr, s_r), s_star, w)
            }
        };
        let mut flux = [local[0], 0.0, 0.0, local[3]];
        flux[normal] = local[1];
        flux[tangent] = local[2];
        flux
    }

    /// Largest signal rate of a cell for the dimensionally split scheme (each sweep is
    /// one-dimensional): `max((|u_z − w| + a)/Δz, (|u_r| + a)/Δr)` (1/s), with `w` the
    /// grid speed, from the sound speed `a` and the inverse cell sizes.
    #[inline(always)]
    pub fn signal_rate(w: &Primitive, a: f64, grid_speed: f64, inv_dz: f64, inv_dr: f64) -> f64 {
        (((w.u_z - grid_speed).abs() + a) * inv_dz).max((w.u_r.abs() + a) * inv_dr)
    }
}

/// Faces solved together by [`IdealGas::hllc_flux_x4`].
pub const LANES: usize = 4;

/// One side of the Riemann problems of four faces, one face per lane: the fields of
/// [`RiemannSide`] in SIMD lanes (loaded straight from [`super::sides::SideArrays`]).
#[derive(Debug, Clone, Copy)]
pub struct SideLanes {
    pub rho: f64x4,
    pub u_z: f64x4,
    pub u_r: f64x4,
    pub p: f64x4,
    pub e: f64x4,
    pub a: f64x4,
    pub sqrt_rho: f64x4,
    pub h: f64x4,
    pub e_per_mass: f64x4,
}

impl SideLanes {
    /// Four scalar sides in lanes (the tests' way in; the sweeps load lanes from
    /// [`super::sides::SideArrays`]).
    #[cfg(test)]
    pub fn gather(sides: &[RiemannSide; LANES]) -> SideLanes {
        let lane = |f: fn(&RiemannSide) -> f64| {
            f64x4::new([f(&sides[0]), f(&sides[1]), f(&sides[2]), f(&sides[3])])
        };
        SideLanes {
            rho: lane(|s| s.rho),
            u_z: lane(|s| s.u_z),
            u_r: lane(|s| s.u_r),
            p: lane(|s| s.p),
            e: lane(|s| s.e),
            a: lane(|s| s.a),
            sqrt_rho: lane(|s| s.sqrt_rho),
            h: lane(|s| s.h),
            e_per_mass: lane(|s| s.e_per_mass),
        }
    }

    /// (normal, tangential) velocity for faces of normal `normal`.
    #[inline(always)]
    fn oriented(&self, normal: usize) -> (f64x4, f64x4) {
        if normal == AXIAL {
            (self.u_z, self.u_r)
        } else {
            (self.u_r, self.u_z)
        }
    }
}

impl IdealGas {
    /// [`IdealGas::try_to_primitive`] of four cells at once, in lanes `[ρ, u_z, u_r, p,
    /// E, 1/ρ]`, or `None` if any of them is not physical (the caller then finds which,
    /// one by one); [`IdealGas::derived_lanes`] completes their sides.
    #[inline(always)]
    pub fn try_to_primitive_x4(&self, cells: &[Conserved]) -> Option<[f64x4; 6]> {
        let lane = |c: usize| f64x4::new([cells[0][c], cells[1][c], cells[2][c], cells[3][c]]);
        let (rho, m_z, m_r, e) = (lane(0), lane(1), lane(2), lane(3));
        let inv_rho = f64x4::ONE / rho;
        let (u_z, u_r) = (m_z * inv_rho, m_r * inv_rho);
        let p = f64x4::splat(self.gamma - 1.0)
            * (e - f64x4::splat(0.5) * rho * (u_z * u_z + u_r * u_r));
        // Positive and finite: p > 0 fails for NaN; p·ρ < ∞ fails for infinities.
        let ok = rho.cmp_gt(f64x4::ZERO)
            & p.cmp_gt(f64x4::ZERO)
            & (rho + p).cmp_lt(f64x4::splat(f64::INFINITY));
        (ok.move_mask() == 0b1111).then_some([rho, u_z, u_r, p, e, inv_rho])
    }

    /// The sound speed in lanes from `p` and `1/ρ` (as in the sides).
    #[inline(always)]
    pub fn sound_speed_lanes(&self, p: f64x4, inv_rho: f64x4) -> f64x4 {
        (f64x4::splat(self.gamma) * p * inv_rho).sqrt()
    }

    /// Four primitive states as sides in lanes.
    #[inline(always)]
    fn side_x4(&self, states: &[Primitive; LANES]) -> SideLanes {
        let lane = |f: fn(&Primitive) -> f64| {
            f64x4::new([f(&states[0]), f(&states[1]), f(&states[2]), f(&states[3])])
        };
        let rho = lane(|w| w.rho);
        let (u_z, u_r) = (lane(|w| w.u_z), lane(|w| w.u_r));
        let p = lane(|w| w.p);
        self.side_lanes(rho, u_z, u_r, p)
    }

    /// Sides in lanes from primitive states in lanes.
    #[inline(always)]
    pub fn side_lanes(&self, rho: f64x4, u_z: f64x4, u_r: f64x4, p: f64x4) -> SideLanes {
        let inv_rho = f64x4::ONE / rho;
        let e = p * f64x4::splat(1.0 / (self.gamma - 1.0))
            + f64x4::splat(0.5) * rho * (u_z * u_z + u_r * u_r);
        self.derived_lanes(rho, u_z, u_r, p, e, inv_rho)
    }

    /// Sides in lanes from the state and `1/ρ`: the sound speed, √ρ, H and E/ρ.
    #[inline(always)]
    pub fn derived_lanes(
        &self,
        rho: f64x4,
        u_z: f64x4,
        u_r: f64x4,
        p: f64x4,
        e: f64x4,
        inv_rho: f64x4,
    ) -> SideLanes {
        SideLanes {
            rho,
            u_z,
            u_r,
            p,
            e,
            a: self.sound_speed_lanes(p, inv_rho),
            sqrt_rho: rho.sqrt(),
            h: (e + p) * inv_rho,
            e_per_mass: e * inv_rho,
        }
    }

    /// [`IdealGas::hllc_flux`] of four faces at once, one per SIMD lane (`left[i]`,
    /// `right[i]`, grid speed `w[i]`), without branches: every lane computes the star
    /// flux and the two supersonic fluxes and keeps the one its wave speeds select.
    /// Solving four independent faces together hides the latency of the divisions
    /// and square roots that a single face's flux waits on.
    #[inline(always)]
    pub fn hllc_flux_x4(
        &self,
        left: &[Primitive; LANES],
        right: &[Primitive; LANES],
        normal: usize,
        w: [f64; LANES],
    ) -> [Conserved; LANES] {
        let l = self.side_x4(left);
        let r = self.side_x4(right);
        self.hllc_flux_x4_lanes(&l, &r, normal, w)
    }

    /// [`IdealGas::hllc_flux_x4`] from sides already in lanes.
    #[inline(always)]
    pub fn hllc_flux_x4_lanes(
        &self,
        l: &SideLanes,
        r: &SideLanes,
        normal: usize,
        w: [f64; LANES],
    ) -> [Conserved; LANES] {
        let w = f64x4::new(w);
        let (l_un, l_ut) = l.oriented(normal);
        let (r_un, r_ut) = r.oriented(normal);
        let half = f64x4::splat(0.5);
        let inv = f64x4::ONE / (l.sqrt_rho + r.sqrt_rho);
        let u_roe = (l.sqrt_rho * l_un + r.sqrt_rho * r_un) * inv;
        let h_roe = (l.sqrt_rho * l.h + r.sqrt_rho * r.h) * inv;
        let ut_roe = (l.sqrt_rho * l_ut + r.sqrt_rho * r_ut) * inv;
        let v2_roe = u_roe * u_roe + ut_roe * ut_roe;
        let a_roe = (f64x4::splat(self.gamma - 1.0) * (h_roe - half * v2_roe))
            .fast_max(f64x4::ZERO)
            .sqrt();
        let s_l = (l_un - l.a).fast_min(u_roe - a_roe);
        let s_r = (r_un + r.a).fast_max(u_roe + a_roe);
        let dl = l.rho * (s_l - l_un);
        let dr = r.rho * (s_r - r_un);
        let s_star = (r.p - l.p + l_un * dl - r_un * dr) / (dl - dr);

        // The star flux on the face's side of the contact.
        // Each side's conserved state and physical flux in the face frame, without the
        // grid speed: `F − wU` is the supersonic flux on that side, and the star flux
        // `F_K + S_K (U*_K − U_K) − w U*_K` is `(F_K − S_K U_K) + (S_K − w) U*_K`.
        let state_and_flux = |k: &SideLanes, un: f64x4, ut: f64x4| {
            let m = k.rho * un;
            (
                [k.rho, m, k.rho * ut, k.e],
                [m, m * un + k.p, m * ut, (k.e + k.p) * un],
            )
        };
        let (ul, fl) = state_and_flux(l, l_un, l_ut);
        let (ur, fr) = state_and_flux(r, r_un, r_ut);

        // The star state on the face's side of the contact.
        let left_star = w.cmp_le(s_star);
        let pick = |a: f64x4, b: f64x4| left_star.blend(a, b);
        let (un, ut, p) = (pick(l_un, r_un), pick(l_ut, r_ut), pick(l.p, r.p));
        let (epm, d, s_k) = (
            pick(l.e_per_mass, r.e_per_mass),
            pick(dl, dr),
            pick(s_l, s_r),
        );
        let inv_k = f64x4::ONE / (s_k - s_star);
        let factor = d * inv_k;
        let star = [
            factor,
            factor * s_star,
            factor * ut,
            factor * epm + (s_star - un) * (s_star * d + p) * inv_k,
        ];
        let (all_left, all_right) = (w.cmp_le(s_l), w.cmp_ge(s_r));
        let mut local = [f64x4::ZERO; 4];
        for i in 0..4 {
            let star_flux = (pick(fl[i], fr[i]) - s_k * pick(ul[i], ur[i])) + (s_k - w) * star[i];
            let (left, right) = (fl[i] - w * ul[i], fr[i] - w * ur[i]);
            local[i] = all_left.blend(left, all_right.blend(right, star_flux));
        }
        let tangent = AXIAL + RADIAL - normal;
        let (mass, nor, tan, energy) = (
            local[0].to_array(),
            local[1].to_array(),
            local[2].to_array(),
            local[3].to_array(),
        );
        let mut out = [[0.0; 4]; LANES];
        for (i, flux) in out.iter_mut().enumerate() {
            flux[0] = mass[i];
            flux[normal] = nor[i];
            flux[tangent] = tan[i];
            flux[3] = energy[i];
        }
        out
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

/// The side K of the contact whose star state a face sees, in the face's frame:
/// `d = ρ_K (S_K − u_K)`, `s_k` = S_K.
struct StarSide {
    rho: f64,
    un: f64,
    ut: f64,
    p: f64,
    e: f64,
    e_per_mass: f64,
    d: f64,
    s_k: f64,
}

/// `F_K + S_K (U*_K − U_K) − w U*_K` for the star region on side K (Toro (10.38)–(10.39),
/// with `ρ*_K = d/(S_K − S*)` and `E*_K = ρ*_K E_K/ρ_K + (S* − u_K)(S* d + p_K)/(S_K − S*)`,
/// one division).
#[inline(always)]
fn star_flux(k: &StarSide, s_star: f64, w: f64) -> [f64; 4] {
    let f = physical_minus_w(k.rho, k.un, k.ut, k.p, k.e, 0.0);
    let inv = 1.0 / (k.s_k - s_star);
    let factor = k.d * inv;
    let star = [
        factor,
        factor * s_star,
        factor * k.ut,
        factor * k.e_per_mass + (s_star - k.un) * (s_star * k.d + k.p) * inv,
    ];
    let u = [k.rho, k.rho * k.un, k.rho * k.ut, k.e];
    let mut out = [0.0; 4];
    for i in 0..4 {
        out[i] = f[i] + k.s_k * (star[i] - u[i]) - w * star[i];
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

    /// The four-lane flux equals the scalar flux face by face, in every wave
    /// configuration (subsonic either side of the contact, supersonic either way, a
    /// moving face).
    #[test]
    fn hllc_x4_matches_the_scalar_flux() {
        let state = |rho: f64, u_z: f64, u_r: f64, p: f64| Primitive { rho, u_z, u_r, p };
        let pairs = [
            (state(1.0, 0.0, 0.0, 1e5), state(0.125, 0.0, 0.0, 1e4), 0.0),
            (
                state(1.2, 30.0, -5.0, 1e5),
                state(1.1, 20.0, 4.0, 1.2e5),
                -10.0,
            ),
            (
                state(1.2, 800.0, 3.0, 1e5),
                state(1.0, 700.0, 1.0, 1e5),
                0.0,
            ),
            (
                state(1.2, -800.0, 3.0, 1e5),
                state(1.0, -700.0, 1.0, 1e5),
                0.0,
            ),
            (state(2.0, 1.0, 0.5, 3e5), state(2.0, -1.0, 0.5, 3e5), 150.0),
            (
                state(0.9, -2.0, 0.0, 0.9e5),
                state(1.3, 3.0, 0.1, 1.3e5),
                2.5,
            ),
            (state(1.0, 0.0, 0.0, 1e5), state(1.0, 0.0, 0.0, 1e5), -400.0),
            (state(5.0, 10.0, 1.0, 9e5), state(0.5, -10.0, 2.0, 5e4), 1.0),
        ];
        for normal in [AXIAL, RADIAL] {
            for chunk in pairs.chunks(LANES) {
                let left = [chunk[0].0, chunk[1].0, chunk[2].0, chunk[3].0];
                let right = [chunk[0].1, chunk[1].1, chunk[2].1, chunk[3].1];
                let w = [chunk[0].2, chunk[1].2, chunk[2].2, chunk[3].2];
                let lanes = AIR.hllc_flux_x4(&left, &right, normal, w);
                for i in 0..LANES {
                    let scalar = AIR.hllc_flux(&left[i], &right[i], normal, w[i]);
                    for c in 0..4 {
                        let tol = 1e-12 * (1.0 + scalar[c].abs());
                        assert!(
                            (lanes[i][c] - scalar[c]).abs() < tol,
                            "normal {normal} face {i} component {c}: {} vs {}",
                            lanes[i][c],
                            scalar[c]
                        );
                    }
                }
            }
        }
    }

    /// The wall pressure matches the piston-shock formula of docs/model.md and the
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
