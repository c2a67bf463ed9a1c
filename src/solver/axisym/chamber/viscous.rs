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
use crate::solver::SolverError;

/// Largest fraction of the explicit diffusion limit a cycle takes.
const DIFFUSION_SAFETY: f64 = 0.5;

impl Chamber {
    /// The eddy viscosity's update over `dt` (s), then the primitives refreshed (at the
    /// step's end `t`, s). Nothing when the scheme has none.
    pub(super) fn diffuse(&mut self, t: f64, dt: f64) -> Result<(), SolverError> {
        let nu = self.scheme.eddy_viscosity;
        if nu <= 0.0 || dt <= 0.0 {
            return Ok(());
        }
        let cycles = self.diffusion_cycles(dt, nu);
        let h = dt / cycles as f64;
        for _ in 0..cycles {
            self.diffusion_cycle(h, nu);
        }
        self.fresh = false;
        self.refresh::<true>(t)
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
        let n = nr * nz;
        // Velocities from the conserved states.
        let mut w = std::mem::take(&mut self.viscous_velocity);
        w.clear();
        w.extend(
            self.cons
                .iter()
                .map(|u| [u[AXIAL] / u[0], u[RADIAL] / u[0]]),
        );
        let mut delta = std::mem::take(&mut self.viscous_delta);
        delta.clear();
        delta.resize(n, [0.0; 3]);
        let two_pi = 2.0 * std::f64::consts::PI;
        // Radial faces between rings ir and ir + 1 (the bore, the rod and the axis take
        // no flux).
        for ir in 0..nr.saturating_sub(1) {
            let r_f = self.r_faces[ir + 1];
            let d = self.ring_centroid[ir + 1] - self.ring_centroid[ir];
            let coef = h * nu * two_pi * r_f / d;
            let (inv_a, inv_b) = (1.0 / self.ring_area[ir], 1.0 / self.ring_area[ir + 1]);
            for iz in 0..nz {
                let (a, b) = (iz * nr + ir, iz * nr + ir + 1);
                let rho_f = 0.5 * (self.cons[a][0] + self.cons[b][0]);
                let g = coef * rho_f;
                face(&mut delta, &w, a, b, g * inv_a, g * inv_b);
            }
        }
        // Axial faces between rows iz and iz + 1 (the cover and the piston take none).
        let coef = h * nu / (dz * dz);
        for iz in 0..nz.saturating_sub(1) {
            for ir in 0..nr {
                let (a, b) = (iz * nr + ir, (iz + 1) * nr + ir);
                let rho_f = 0.5 * (self.cons[a][0] + self.cons[b][0]);
                let g = coef * rho_f;
                face(&mut delta, &w, a, b, g, g);
            }
        }
        for (i, (u, d)) in self.cons.iter_mut().zip(&delta).enumerate() {
            let rc = self.ring_centroid[i % nr];
            // The hoop term: momentum only, its kinetic energy turns into heat.
            let hoop = if rc > 0.0 {
                let k = h * nu / (rc * rc);
                k / (1.0 + k)
            } else {
                0.0
            };
            u[AXIAL] += d[0];
            u[RADIAL] += d[1];
            u[RADIAL] -= hoop * u[RADIAL];
            u[3] += d[2];
        }
        self.viscous_velocity = w;
        self.viscous_delta = delta;
    }
}

/// One face's viscous exchange between cells `a` and `b`: `ga`, `gb` the flux
/// coefficient over each cell's volume (kg/(m³·s) · s per m/s of velocity difference).
fn face(delta: &mut [[f64; 3]], w: &[[f64; 2]], a: usize, b: usize, ga: f64, gb: f64) {
    let (wa, wb) = (w[a], w[b]);
    let (dzv, drv) = (wb[0] - wa[0], wb[1] - wa[1]);
    // The work through the face: the face velocity times the momentum flux.
    let work = 0.5 * ((wa[0] + wb[0]) * dzv + (wa[1] + wb[1]) * drv);
    let da = &mut delta[a];
    da[0] += ga * dzv;
    da[1] += ga * drv;
    da[2] += ga * work;
    let db = &mut delta[b];
    db[0] -= gb * dzv;
    db[1] -= gb * drv;
    db[2] -= gb * work;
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
                        c.diffuse((k + 1) as f64 * dt, dt).expect("diffuse");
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
            c.diffuse(k as f64 * 1e-3, 1e-3).expect("diffuse");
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
