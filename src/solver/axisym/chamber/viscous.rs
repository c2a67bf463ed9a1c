//! The eddy viscosity: a constant kinematic viscosity ν (m²/s) that diffuses momentum
//! inside a chamber, operator-split after each substep of the inviscid update.
//!
//! Each velocity component w diffuses as ∂(ρw)/∂t = ∇·(ρν ∇w) (the vector Laplacian of
//! the incompressible stress, in cylindrical coordinates with the −ρν u_r/r² term of the
//! radial component). The walls (cover, piston, bore, rod) take no viscous stress: free
//! slip, as the inviscid walls, so the operator only moves momentum between cells and
//! dissipates kinetic energy. The energy moves with the momentum (the viscous work
//! w̄·F through each face), so the total energy of the chamber is unchanged to
//! round-off and the kinetic energy lost becomes internal energy where it is lost.
//! Explicit, subcycled so each cycle is within half its stability limit.

use super::Chamber;
use crate::solver::axisym::euler::{AXIAL, RADIAL};

/// Largest fraction of the explicit diffusion limit a cycle takes.
const DIFFUSION_SAFETY: f64 = 0.5;

impl Chamber {
    /// The eddy viscosity's update of the conserved states over `dt` (s); the
    /// primitives are left stale (`fresh` cleared) for the caller's refresh, which also
    /// finds a cell the update left non-physical. Nothing when the scheme has none.
    pub(super) fn diffuse(&mut self, dt: f64) {
        let nu = self.scheme.eddy_viscosity;
        if nu <= 0.0 || dt <= 0.0 {
            return;
        }
        let cycles = self.diffusion_cycles(dt, nu);
        let h = dt / cycles as f64;
        for _ in 0..cycles {
            self.diffusion_cycle(h, nu);
        }
        self.fresh = false;
    }

    /// Cycles for `dt` at `nu` within [`DIFFUSION_SAFETY`] of the explicit limit.
    fn diffusion_cycles(&self, dt: f64, nu: f64) -> usize {
        let dz = self.dz();
        let dr = self
            .r_faces
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        // Forward Euler on a 5-point Laplacian: ν dt (4/Δr² + 4/Δz²) ≤ 2 (the hoop
        // term is implicit).
        let rate = nu * (4.0 / (dr * dr) + 4.0 / (dz * dz));
        ((dt * rate / (2.0 * DIFFUSION_SAFETY)).ceil() as usize).max(1)
    }

    fn diffusion_cycle(&mut self, h: f64, nu: f64) {
        let (nr, nz) = (self.nr, self.nz);
        let dz = self.dz();
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut v = std::mem::take(&mut self.viscous);
        // Per ring: the coefficient of its radial face to the next ring (0 for the
        // last: the bore, the rod and the axis take no flux), 1/its area, and the
        // implicit hoop term's share of the radial momentum.
        v.face.clear();
        v.face.extend((0..nr).map(|ir| {
            if ir + 1 < nr {
                let d = self.ring_centroid[ir + 1] - self.ring_centroid[ir];
                h * nu * two_pi * self.r_faces[ir + 1] / d
            } else {
                0.0
            }
        }));
        v.inv_area.clear();
        v.inv_area.extend(self.ring_area.iter().map(|a| 1.0 / a));
        v.hoop.clear();
        v.hoop.extend(self.ring_centroid.iter().map(|&rc| {
            if rc > 0.0 {
                let k = h * nu / (rc * rc);
                k / (1.0 + k)
            } else {
                0.0
            }
        }));
        // Density and velocities from the conserved states, before any update.
        v.rho.clear();
        v.rho.extend(self.cons.iter().map(|u| u[0]));
        v.uz.clear();
        v.uz.extend(self.cons.iter().map(|u| u[AXIAL] / u[0]));
        v.ur.clear();
        v.ur.extend(self.cons.iter().map(|u| u[RADIAL] / u[0]));
        // The three fluxes (axial momentum, radial momentum, energy) of the radial faces
        // of a row, with a zero face before the first ring, and of the axial faces below
        // and above it (zero at the cover and the piston).
        for f in v.radial.iter_mut().chain(&mut v.below).chain(&mut v.above) {
            f.clear();
            f.resize(nr + 1, 0.0);
        }
        let axial = h * nu / (dz * dz);
        let Viscous {
            face,
            inv_area,
            hoop,
            rho,
            uz,
            ur,
            radial,
            below,
            above,
        } = &mut v;
        let m = nr - 1;
        for iz in 0..nz {
            let row = iz * nr;
            let cells = row..row + nr;
            let (rho_c, uz_c, ur_c) = (&rho[cells.clone()], &uz[cells.clone()], &ur[cells]);
            {
                // Face ir between rings ir and ir + 1: the sides' slices, all m long.
                let (ra, rb) = (&rho_c[..m], &rho_c[1..]);
                let (za, zb) = (&uz_c[..m], &uz_c[1..]);
                let (wa, wb) = (&ur_c[..m], &ur_c[1..]);
                let [fz, fr, fe] = radial;
                let (fz, fr, fe) = (&mut fz[1..nr], &mut fr[1..nr], &mut fe[1..nr]);
                let c = &face[..m];
                for i in 0..m {
                    let g = c[i] * 0.5 * (ra[i] + rb[i]);
                    let (dzv, drv) = (zb[i] - za[i], wb[i] - wa[i]);
                    fz[i] = g * dzv;
                    fr[i] = g * drv;
                    fe[i] = g * 0.5 * ((za[i] + zb[i]) * dzv + (wa[i] + wb[i]) * drv);
                }
            }
            let [az, ar, ae] = above;
            let (az, ar, ae) = (&mut az[..nr], &mut ar[..nr], &mut ae[..nr]);
            if iz + 1 < nz {
                let next = row + nr..row + 2 * nr;
                let (rb, zb, wb) = (&rho[next.clone()], &uz[next.clone()], &ur[next]);
                for i in 0..nr {
                    let g = axial * 0.5 * (rho_c[i] + rb[i]);
                    let (dzv, drv) = (zb[i] - uz_c[i], wb[i] - ur_c[i]);
                    az[i] = g * dzv;
                    ar[i] = g * drv;
                    ae[i] = g * 0.5 * ((uz_c[i] + zb[i]) * dzv + (ur_c[i] + wb[i]) * drv);
                }
            } else {
                az.fill(0.0);
                ar.fill(0.0);
                ae.fill(0.0);
            }
            let [bz, br, be] = &*below;
            let (bz, br, be) = (&bz[..nr], &br[..nr], &be[..nr]);
            let [fz, fr, fe] = &*radial;
            let (fz, fr, fe) = (&fz[..=nr], &fr[..=nr], &fe[..=nr]);
            let (inv_area, hoop) = (&inv_area[..nr], &hoop[..nr]);
            for (i, u) in self.cons[row..row + nr].iter_mut().enumerate() {
                u[AXIAL] += (fz[i + 1] - fz[i]) * inv_area[i] + az[i] - bz[i];
                // The hoop term: momentum only, its kinetic energy turns into heat.
                let radial_momentum = u[RADIAL] + (fr[i + 1] - fr[i]) * inv_area[i] + ar[i] - br[i];
                u[RADIAL] = radial_momentum - hoop[i] * radial_momentum;
                u[3] += (fe[i + 1] - fe[i]) * inv_area[i] + ae[i] - be[i];
            }
            std::mem::swap(below, above);
        }
        self.viscous = v;
    }
}

/// The eddy viscosity's per-cycle storage, reused.
#[derive(Debug, Clone, Default)]
pub(super) struct Viscous {
    face: Vec<f64>,
    inv_area: Vec<f64>,
    hoop: Vec<f64>,
    rho: Vec<f64>,
    uz: Vec<f64>,
    ur: Vec<f64>,
    radial: [Vec<f64>; 3],
    below: [Vec<f64>; 3],
    above: [Vec<f64>; 3],
}

#[cfg(test)]
mod tests {
    use super::super::{ChamberGeometry, PistonEnd, Scheme};
    use super::*;
    use crate::solver::axisym::euler::{IdealGas, Primitive};

    const GAS: IdealGas = IdealGas {
        gamma: 1.4,
        gas_constant: 287.05,
    };

    /// J₀ and J₁ by their power series (|x| < 4 here).
    fn bessel(n: i32, x: f64) -> f64 {
        let (mut term, mut sum) = ((0.5 * x).powi(n), 0.0);
        for k in 1..40 {
            sum += term;
            term *= -(0.25 * x * x) / (k as f64 * (k + n) as f64);
        }
        sum
    }

    /// A chamber of radius 0.16 m and length 0.4 m (cover at 0, piston at 0.4) with
    /// `nr` rings and cells of 0.4/`nr` m, at rest but for the velocity field `u`.
    fn chamber(nr: usize, nu: f64, u: impl Fn(f64, f64) -> (f64, f64)) -> Chamber {
        let geometry = ChamberGeometry {
            name: "test",
            inner_radius: 0.0,
            outer_radius: 0.16,
            cells_radial: nr,
            cover_z: 0.0,
            piston_end: PistonEnd::High,
        };
        let scheme = Scheme {
            order: 2,
            cell_size: 0.4 / nr as f64,
            eddy_viscosity: nu,
        };
        let rest = Primitive {
            rho: 1.2,
            u_z: 0.0,
            u_r: 0.0,
            p: 1e5,
        };
        let mut c = Chamber::new(GAS, scheme, &geometry, 0.4, rest).expect("chamber");
        c.fill(|z, r| {
            let (u_z, u_r) = u(z, r);
            Primitive {
                rho: 1.2,
                u_z,
                u_r,
                p: 1e5,
            }
        })
        .expect("fill");
        c
    }

    /// Projection of a velocity component on a mode shape, Σ V w φ / Σ V φ².
    fn amplitude(c: &Chamber, shape: impl Fn(f64, f64) -> f64, component: usize) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for iz in 0..c.nz {
            for ir in 0..c.nr {
                let w = c.primitive(iz, ir);
                let v = if component == AXIAL { w.u_z } else { w.u_r };
                let phi = shape(c.cell_centre_z(iz), c.ring_centroid[ir]);
                let vol = c.ring_area[ir];
                num += vol * v * phi;
                den += vol * phi * phi;
            }
        }
        num / den
    }

    /// The slip walls' decaying modes: u_z = J₀(λ₀ r/R) with J₀'(λ₀) = 0 (λ₀ = 3.8317)
    /// decays at ν λ₀²/R²; u_r = J₁(λ₁ r/R) with J₁'(λ₁) = 0 (λ₁ = 1.8412) at ν λ₁²/R²
    /// (the hoop term); u_z = cos(π z/L) at ν π²/L². Each within 1% on 40 rings, and
    /// the error falls at least 3× from 20 to 40.
    #[test]
    fn the_slip_walls_modes_decay_at_their_analytic_rates() {
        let (radius, length, nu) = (0.16, 0.4, 0.1);
        let l0 = 3.831_705_970_207_512;
        let l1 = 1.841_183_781_340_659;
        type Shape = Box<dyn Fn(f64, f64) -> f64>;
        let modes: [(usize, Shape, f64); 3] = [
            (
                AXIAL,
                Box::new(move |_, r| bessel(0, l0 * r / radius)),
                nu * (l0 / radius).powi(2),
            ),
            (
                RADIAL,
                Box::new(move |_, r| bessel(1, l1 * r / radius)),
                nu * (l1 / radius).powi(2),
            ),
            (
                AXIAL,
                Box::new(move |z, _| (std::f64::consts::PI * z / length).cos()),
                nu * (std::f64::consts::PI / length).powi(2),
            ),
        ];
        for (component, shape, rate) in modes {
            let t_end = 1.0 / rate;
            let errors: Vec<f64> = [20, 40]
                .into_iter()
                .map(|nr| {
                    let mut c = chamber(nr, nu, |z, r| {
                        let w = 0.5 * shape(z, r);
                        if component == AXIAL {
                            (w, 0.0)
                        } else {
                            (0.0, w)
                        }
                    });
                    let a0 = amplitude(&c, &shape, component);
                    let steps = 50;
                    for k in 0..steps {
                        let dt = t_end / steps as f64;
                        c.diffuse(dt);
                        c.refresh::<true>((k + 1) as f64 * dt).expect("physical");
                    }
                    let decay = amplitude(&c, &shape, component) / a0;
                    (decay / (-1.0f64).exp() - 1.0).abs()
                })
                .collect();
            assert!(errors[1] < 0.01, "rate {rate}: errors {errors:?}");
            assert!(
                errors[0] > 3.0 * errors[1],
                "rate {rate}: errors {errors:?}"
            );
        }
    }

    /// The operator moves momentum and energy between cells and takes none through the
    /// walls: mass and total energy unchanged to round-off, the axial momentum too, the
    /// kinetic energy lower and the internal energy higher by as much.
    #[test]
    fn viscosity_conserves_mass_energy_and_axial_momentum_and_dissipates() {
        let mut c = chamber(16, 0.3, |z, r| {
            (
                40.0 * (9.0 * z).sin() * (1.0 - r / 0.16) + 5.0,
                20.0 * (r / 0.16) * (1.0 - r / 0.16) * (7.0 * z).cos(),
            )
        });
        let sums = |c: &Chamber| {
            let dz = c.dz();
            let (mut momentum, mut kinetic) = (0.0, 0.0);
            for iz in 0..c.nz {
                for ir in 0..c.nr {
                    let w = c.primitive(iz, ir);
                    let v = c.cell_volume(ir, dz);
                    momentum += w.rho * w.u_z * v;
                    kinetic += 0.5 * w.rho * (w.u_z * w.u_z + w.u_r * w.u_r) * v;
                }
            }
            (c.totals(), momentum, kinetic)
        };
        let (before, p0, k0) = sums(&c);
        for k in 0..20 {
            c.diffuse(1e-3);
            c.refresh::<true>(k as f64 * 1e-3).expect("physical");
        }
        let (after, p1, k1) = sums(&c);
        assert_eq!(after.mass, before.mass);
        assert!((after.energy / before.energy - 1.0).abs() < 1e-14);
        assert!((p1 - p0).abs() < 1e-13 * p0.abs().max(1.0), "{p0} → {p1}");
        assert!(k1 < 0.8 * k0, "kinetic energy {k0} → {k1}");
    }

    /// The explicit cycles stay within half the stability limit.
    #[test]
    fn the_cycles_keep_within_the_explicit_limit() {
        let c = chamber(20, 1.0, |_, _| (0.0, 0.0));
        let (dr, dz) = (0.16 / 20.0, c.dz());
        let dt = 1e-3;
        let cycles = c.diffusion_cycles(dt, 1.0);
        let h = dt / cycles as f64;
        assert!(1.0 * h * (4.0 / (dr * dr) + 4.0 / (dz * dz)) <= 1.0 + 1e-12);
        assert!(cycles > 1);
    }
}
