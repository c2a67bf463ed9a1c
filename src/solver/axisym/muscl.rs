//! Second order: MUSCL–Hancock along one sweep direction. The scheme is dimensionally
//! split (see `grid.rs`), so each sweep reconstructs limited slopes of the primitive
//! variables in its own direction, predicts the cell over half a step from the
//! one-dimensional quasi-linear equations (the axial sweep with the grid speed in the
//! advection, the radial sweep with the `u_r/r` divergence of the axisymmetric
//! equations), and extrapolates the two face states the Riemann solver then sees.

use super::euler::{IdealGas, Primitive};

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
/// `half_dt / dr` (–) and its centroid radius `r_c` (m). Returns the face states and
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
    r_c: f64,
) -> Option<(FaceStates, f64)> {
    let s = slope(back, w, fwd);
    let div = k * s.u_r + half_dt * w.u_r / r_c.max(f64::MIN_POSITIVE);
    let pred = Primitive {
        rho: w.rho - w.u_r * k * s.rho - w.rho * div,
        u_z: w.u_z - w.u_r * k * s.u_z,
        u_r: w.u_r - w.u_r * k * s.u_r - k * s.p / w.rho,
        p: w.p - w.u_r * k * s.p - gas.gamma * w.p * div,
    };
    faces(&pred, &s).map(|f| (f, pred.p))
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
        let (f, p) = predict_radial(&gas, Some(&w), &w, Some(&w), 0.3, 1e-5, 0.05).unwrap();
        assert_eq!((f, p), ([w, w], w.p));
    }
}
