//! Second order: MUSCL–Hancock. Limited slopes of the primitive variables in z and r,
//! a half-step predictor from the quasi-linear axisymmetric Euler equations (with the
//! `u_r/r` divergence term and the grid speed in the axial advection), and the
//! extrapolated face states the Riemann solver then sees.

use super::euler::{IdealGas, Primitive};

/// Face-state slots of a cell: the two axial faces and the two radial faces.
pub const Z_LO: usize = 0;
pub const Z_HI: usize = 1;
pub const R_LO: usize = 2;
pub const R_HI: usize = 3;

/// The states a cell presents at its four faces.
pub type FaceStates = [Primitive; 4];

/// The monotonised-central limiter of one difference pair (in cell units).
#[inline(always)]
fn limited(back: f64, fwd: f64) -> f64 {
    if back * fwd <= 0.0 {
        0.0
    } else {
        let s = back.signum();
        s * (0.5 * (back + fwd).abs())
            .min(2.0 * back.abs())
            .min(2.0 * fwd.abs())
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

/// Geometry a cell needs for its predictor.
#[derive(Debug, Clone, Copy)]
pub struct CellGeometry {
    /// Axial length (m).
    pub dz: f64,
    /// Radial width (m).
    pub dr: f64,
    /// Centroid radius (m).
    pub r_c: f64,
    /// Axial grid speed at the centre (m/s).
    pub grid_speed: f64,
}

/// Reconstruct and predict one cell over `half_dt` (s). Slopes at a chamber boundary
/// are zero (first order next to the walls). Returns the face states and the
/// half-step centre pressure (the geometric source uses it), or `None` if an
/// extrapolated state is not physical (the caller then falls back to first order).
#[inline]
pub fn predict_cell(
    gas: &IdealGas,
    centre: &Primitive,
    z_neighbours: (Option<&Primitive>, Option<&Primitive>),
    r_neighbours: (Option<&Primitive>, Option<&Primitive>),
    geom: &CellGeometry,
    half_dt: f64,
) -> Option<(FaceStates, f64)> {
    let zero = Primitive::default();
    let sz = match z_neighbours {
        (Some(b), Some(f)) => limited_slope(b, centre, f),
        _ => zero,
    };
    let sr = match r_neighbours {
        (Some(b), Some(f)) => limited_slope(b, centre, f),
        _ => zero,
    };
    let w = centre;
    let (kz, kr) = (half_dt / geom.dz, half_dt / geom.dr);
    let div = kz * sz.u_z + kr * sr.u_r + half_dt * w.u_r / geom.r_c.max(f64::MIN_POSITIVE);
    let uz_rel = w.u_z - geom.grid_speed;
    let inv_rho = 1.0 / w.rho;
    let pred = Primitive {
        rho: w.rho - (uz_rel * kz * sz.rho + w.u_r * kr * sr.rho) - w.rho * div,
        u_z: w.u_z - (uz_rel * kz * sz.u_z + w.u_r * kr * sr.u_z) - kz * sz.p * inv_rho,
        u_r: w.u_r - (uz_rel * kz * sz.u_r + w.u_r * kr * sr.u_r) - kr * sr.p * inv_rho,
        p: w.p - (uz_rel * kz * sz.p + w.u_r * kr * sr.p) - gas.gamma * w.p * div,
    };
    let shifted = |s: &Primitive, sign: f64| Primitive {
        rho: pred.rho + sign * 0.5 * s.rho,
        u_z: pred.u_z + sign * 0.5 * s.u_z,
        u_r: pred.u_r + sign * 0.5 * s.u_r,
        p: pred.p + sign * 0.5 * s.p,
    };
    let faces = [
        shifted(&sz, -1.0),
        shifted(&sz, 1.0),
        shifted(&sr, -1.0),
        shifted(&sr, 1.0),
    ];
    let physical = faces.iter().all(|f| f.rho > 0.0 && f.p > 0.0) && pred.p > 0.0;
    physical.then_some((faces, pred.p))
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
}
