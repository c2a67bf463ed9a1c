//! Second order: MUSCL–Hancock along one sweep direction. The scheme is dimensionally
//! split (see `chamber/`), so each sweep reconstructs limited slopes of the primitive
//! variables in its own direction, predicts the cell over half a step from the
//! one-dimensional quasi-linear equations (the axial sweep with the grid speed in the
//! advection, the radial sweep with the `u_r/r` divergence of the axisymmetric
//! equations), and extrapolates the two face states the Riemann solver then sees.

use super::euler::{IdealGas, Primitive, SideLanes};
use wide::{f64x4, CmpGt, CmpLt};

/// Face-state slot of the low face of a cell in the sweep direction.
pub const LO: usize = 0;
/// Face-state slot of the high face.
pub const HI: usize = 1;

/// The states a cell presents at its two faces in the sweep direction.
pub type FaceStates = [Primitive; 2];

/// The monotonised-central limiter of one difference pair (in cell units).
#[inline(always)]
fn limited(back: f64, fwd: f64) -> f64 {
    // Without branches: the signs of neighbouring differences are data, and a
    // mispredicted branch per variable per cell cost more than the arithmetic.
    let magnitude = (0.5 * (back + fwd).abs())
        .min(2.0 * back.abs())
        .min(2.0 * fwd.abs());
    let slope = magnitude.copysign(back);
    if back * fwd > 0.0 {
        slope
    } else {
        0.0
    }
}

#[inline(always)]
fn limited_slope(back: &Primitive, c: &Primitive, fwd: &Primitive) -> Primitive {
    Primitive {
        rho: limited(c.rho - back.rho, fwd.rho - c.rho),
        u_z: limited(c.u_z - back.u_z, fwd.u_z - c.u_z),
        u_r: limited(c.u_r - back.u_r, fwd.u_r - c.u_r),
        p: limited(c.p - back.p, fwd.p - c.p),
    }
}

/// The slope of a cell from its neighbours along the sweep; zero at a chamber boundary
/// (first order next to the walls).
#[inline(always)]
fn slope(back: Option<&Primitive>, c: &Primitive, fwd: Option<&Primitive>) -> Primitive {
    match (back, fwd) {
        (Some(b), Some(f)) => limited_slope(b, c, f),
        _ => Primitive::default(),
    }
}

/// The two face states of a predicted centre with slope `s`, or `None` if one is not
/// physical (the caller then falls back to first order in that cell).
#[inline(always)]
fn faces(pred: &Primitive, s: &Primitive) -> Option<FaceStates> {
    let shifted = |sign: f64| Primitive {
        rho: pred.rho + sign * 0.5 * s.rho,
        u_z: pred.u_z + sign * 0.5 * s.u_z,
        u_r: pred.u_r + sign * 0.5 * s.u_r,
        p: pred.p + sign * 0.5 * s.p,
    };
    let out = [shifted(-1.0), shifted(1.0)];
    let physical = out.iter().all(|f| f.rho > 0.0 && f.p > 0.0) && pred.p > 0.0;
    physical.then_some(out)
}

/// Axial sweep: reconstruct and predict one cell over `half_dt` (s) with `k` =
/// `half_dt / dz` (–) and the axial grid speed at its centre (m/s). Returns the face
/// states, or `None` if an extrapolated state is not physical.
#[inline]
pub fn predict_axial(
    gas: &IdealGas,
    back: Option<&Primitive>,
    w: &Primitive,
    fwd: Option<&Primitive>,
    k: f64,
    grid_speed: f64,
) -> Option<FaceStates> {
    let s = slope(back, w, fwd);
    let rel = w.u_z - grid_speed;
    let div = k * s.u_z;
    let pred = Primitive {
        rho: w.rho - rel * k * s.rho - w.rho * div,
        u_z: w.u_z - rel * k * s.u_z - k * s.p / w.rho,
        u_r: w.u_r - rel * k * s.u_r,
        p: w.p - rel * k * s.p - gas.gamma * w.p * div,
    };
    faces(&pred, &s)
}

/// Radial sweep: reconstruct and predict one cell over `half_dt` (s) with `k` =
/// `half_dt / dr` (–) and `inv_rc` the inverse of its centroid radius (1/m). Returns the face states and
/// the half-step centre pressure (the geometric source uses it), or `None` if an
/// extrapolated state is not physical.
#[inline]
pub fn predict_radial(
    gas: &IdealGas,
    back: Option<&Primitive>,
    w: &Primitive,
    fwd: Option<&Primitive>,
    k: f64,
    half_dt: f64,
    inv_rc: f64,
) -> Option<(FaceStates, f64)> {
    let s = slope(back, w, fwd);
    let div = k * s.u_r + half_dt * w.u_r * inv_rc;
    let pred = Primitive {
        rho: w.rho - w.u_r * k * s.rho - w.rho * div,
        u_z: w.u_z - w.u_r * k * s.u_z,
        u_r: w.u_r - w.u_r * k * s.u_r - k * s.p / w.rho,
        p: w.p - w.u_r * k * s.p - gas.gamma * w.p * div,
    };
    faces(&pred, &s).map(|f| (f, pred.p))
}

/// Four cells' primitive states, one per SIMD lane.
#[derive(Debug, Clone, Copy)]
pub struct PrimLanes {
    pub rho: f64x4,
    pub u_z: f64x4,
    pub u_r: f64x4,
    pub p: f64x4,
}

impl PrimLanes {
    #[inline(always)]
    fn map2(self, o: PrimLanes, f: impl Fn(f64x4, f64x4) -> f64x4) -> PrimLanes {
        PrimLanes {
            rho: f(self.rho, o.rho),
            u_z: f(self.u_z, o.u_z),
            u_r: f(self.u_r, o.u_r),
            p: f(self.p, o.p),
        }
    }

    /// The four lanes' sides (energy, sound speed, √ρ, H, E/ρ).
    #[inline(always)]
    pub fn sides(self, gas: &IdealGas) -> SideLanes {
        gas.side_lanes(self.rho, self.u_z, self.u_r, self.p)
    }
}

/// [`limited`] in lanes (the same arithmetic, lane by lane).
#[inline(always)]
fn limited4(back: f64x4, fwd: f64x4) -> f64x4 {
    let two = f64x4::splat(2.0);
    let magnitude = (f64x4::splat(0.5) * (back + fwd))
        .abs()
        .fast_min(two * back.abs())
        .fast_min(two * fwd.abs());
    let slope = back.cmp_lt(f64x4::ZERO).blend(-magnitude, magnitude);
    (back * fwd).cmp_gt(f64x4::ZERO).blend(slope, f64x4::ZERO)
}

/// [`limited_slope`] in lanes, times `mask` (1 inside, 0 next to a wall: first order
/// there, as [`slope`]).
#[inline(always)]
fn slope4(back: PrimLanes, c: PrimLanes, fwd: PrimLanes, mask: f64x4) -> PrimLanes {
    let d_back = c.map2(back, |c, b| c - b);
    let d_fwd = fwd.map2(c, |f, c| f - c);
    d_back.map2(d_fwd, |b, f| limited4(b, f) * mask)
}

/// [`faces`] in lanes: the two face states of the predicted centres, and the lanes
/// where they are physical (elsewhere the caller falls back to the cell's own state).
#[inline(always)]
fn faces4(pred: PrimLanes, s: PrimLanes) -> (PrimLanes, PrimLanes, f64x4) {
    let half = f64x4::splat(0.5);
    let lo = pred.map2(s, |w, s| w + f64x4::splat(-1.0) * half * s);
    let hi = pred.map2(s, |w, s| w + half * s);
    let zero = f64x4::ZERO;
    let ok = lo.rho.cmp_gt(zero)
        & lo.p.cmp_gt(zero)
        & hi.rho.cmp_gt(zero)
        & hi.p.cmp_gt(zero)
        & pred.p.cmp_gt(zero);
    (lo, hi, ok)
}

/// Where `ok`, `x`; elsewhere `w`.
#[inline(always)]
fn keep(ok: f64x4, x: PrimLanes, w: PrimLanes) -> PrimLanes {
    x.map2(w, |x, w| ok.blend(x, w))
}

/// [`predict_axial`] of four cells at once (`back`, `w`, `fwd` their axial neighbours
/// and themselves; `mask` 0 in a lane next to a cover or the piston). Returns the low
/// and high face states, the cell's own state in a lane where they are not physical.
#[inline(always)]
pub fn predict_axial_x4(
    gas: &IdealGas,
    back: PrimLanes,
    w: PrimLanes,
    fwd: PrimLanes,
    mask: f64x4,
    k: f64,
    grid_speed: f64x4,
) -> (PrimLanes, PrimLanes) {
    let s = slope4(back, w, fwd, mask);
    let k = f64x4::splat(k);
    let rel = w.u_z - grid_speed;
    let div = k * s.u_z;
    let pred = PrimLanes {
        rho: w.rho - rel * k * s.rho - w.rho * div,
        u_z: w.u_z - rel * k * s.u_z - k * s.p / w.rho,
        u_r: w.u_r - rel * k * s.u_r,
        p: w.p - rel * k * s.p - f64x4::splat(gas.gamma) * w.p * div,
    };
    let (lo, hi, ok) = faces4(pred, s);
    (keep(ok, lo, w), keep(ok, hi, w))
}

/// [`predict_radial`] of four cells at once (`k` = `half_dt / dr` and `inv_rc` = 1/r_c
/// per lane; `mask` 0 next to the rod, the axis or the bore). Returns the face states
/// and the half-step centre pressures, the cell's own where they are not physical.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn predict_radial_x4(
    gas: &IdealGas,
    back: PrimLanes,
    w: PrimLanes,
    fwd: PrimLanes,
    mask: f64x4,
    k: f64x4,
    half_dt: f64,
    inv_rc: f64x4,
) -> (PrimLanes, PrimLanes, f64x4) {
    let s = slope4(back, w, fwd, mask);
    let div = k * s.u_r + f64x4::splat(half_dt) * w.u_r * inv_rc;
    let pred = PrimLanes {
        rho: w.rho - w.u_r * k * s.rho - w.rho * div,
        u_z: w.u_z - w.u_r * k * s.u_z,
        u_r: w.u_r - w.u_r * k * s.u_r - k * s.p / w.rho,
        p: w.p - w.u_r * k * s.p - f64x4::splat(gas.gamma) * w.p * div,
    };
    let (lo, hi, ok) = faces4(pred, s);
    (keep(ok, lo, w), keep(ok, hi, w), ok.blend(pred.p, w.p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limiter_is_tvd() {
        assert_eq!(limited(1.0, -1.0), 0.0);
        assert_eq!(limited(1.0, 1.0), 1.0);
        assert_eq!(limited(0.1, 10.0), 0.2);
        assert_eq!(limited(-3.0, -1.0), -2.0);
    }

    /// A uniform state predicts itself on both faces (and in the radial sweep, its own
    /// pressure when at rest).
    #[test]
    fn uniform_state_predicts_itself() {
        let gas = IdealGas {
            gamma: 1.4,
            gas_constant: 287.05,
        };
        let w = Primitive {
            rho: 1.2,
            u_z: 3.0,
            u_r: 0.0,
            p: 1e5,
        };
        let f = predict_axial(&gas, Some(&w), &w, Some(&w), 0.3, 1.0).unwrap();
        assert_eq!(f, [w, w]);
        let (f, p) = predict_radial(&gas, Some(&w), &w, Some(&w), 0.3, 1e-5, 1.0 / 0.05).unwrap();
        assert_eq!((f, p), ([w, w], w.p));
    }

    /// The four-lane predictions equal the scalar ones cell by cell, bit for bit: in a
    /// smooth lane, at an extremum (no slope), next to a wall (mask 0 against `None`),
    /// and where the extrapolation is not physical (the cell's own state).
    #[test]
    fn lanes_predict_as_the_scalar_cells() {
        let gas = IdealGas {
            gamma: 1.4,
            gas_constant: 287.05,
        };
        let state = |rho: f64, u_z: f64, u_r: f64, p: f64| Primitive { rho, u_z, u_r, p };
        let back = [
            state(1.0, 10.0, 2.0, 1.0e5),
            state(1.3, 0.0, 1.0, 1.3e5),
            state(0.8, -5.0, 0.0, 0.9e5),
            state(5.0, 0.0, 0.0, 9.0e5),
        ];
        let centre = [
            state(1.1, 12.0, 3.0, 1.1e5),
            state(1.2, 4.0, 0.5, 1.2e5),
            state(0.9, -4.0, 0.5, 1.0e5),
            state(0.5, 300.0, 200.0, 1.0e4),
        ];
        let fwd = [
            state(1.25, 15.0, 3.5, 1.2e5),
            state(1.3, 2.0, 0.0, 1.25e5),
            state(1.0, -2.0, 1.0, 1.1e5),
            state(0.01, 0.0, 0.0, 1.0e2),
        ];
        let mask = [1.0, 1.0, 0.0, 1.0];
        let lanes = |cells: &[Primitive; 4]| PrimLanes {
            rho: f64x4::new(cells.map(|w| w.rho)),
            u_z: f64x4::new(cells.map(|w| w.u_z)),
            u_r: f64x4::new(cells.map(|w| w.u_r)),
            p: f64x4::new(cells.map(|w| w.p)),
        };
        let lane = |x: &PrimLanes, i: usize| Primitive {
            rho: x.rho.to_array()[i],
            u_z: x.u_z.to_array()[i],
            u_r: x.u_r.to_array()[i],
            p: x.p.to_array()[i],
        };
        let (b, c, f) = (lanes(&back), lanes(&centre), lanes(&fwd));
        let (k, speed, half_dt, inv_rc) =
            (0.3, [0.0, 5.0, -3.0, 1.0], 2e-5, [40.0, 20.0, 10.0, 5.0]);
        let (lo, hi) = predict_axial_x4(&gas, b, c, f, f64x4::new(mask), k, f64x4::new(speed));
        let (rlo, rhi, rp) = predict_radial_x4(
            &gas,
            b,
            c,
            f,
            f64x4::new(mask),
            f64x4::splat(k),
            half_dt,
            f64x4::new(inv_rc),
        );
        let mut fallbacks = 0;
        for i in 0..crate::solver::axisym::euler::LANES {
            let inside = mask[i] == 1.0;
            let (bk, fw) = (inside.then_some(&back[i]), inside.then_some(&fwd[i]));
            let axial = predict_axial(&gas, bk, &centre[i], fw, k, speed[i]);
            fallbacks += usize::from(axial.is_none());
            let axial = axial.unwrap_or([centre[i]; 2]);
            assert_eq!([lane(&lo, i), lane(&hi, i)], axial, "axial, lane {i}");
            let (radial, p) = predict_radial(&gas, bk, &centre[i], fw, k, half_dt, inv_rc[i])
                .unwrap_or(([centre[i]; 2], centre[i].p));
            assert_eq!([lane(&rlo, i), lane(&rhi, i)], radial, "radial, lane {i}");
            assert_eq!(rp.to_array()[i], p, "half-step pressure, lane {i}");
        }
        assert!(
            fallbacks >= 1,
            "one lane must exercise the first-order fallback"
        );
    }
}
