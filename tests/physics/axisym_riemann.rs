//! Gas-dynamics oracles of the axisymmetric scheme on a single radial ring (with one
//! radial cell and zero radial velocity the (r, z) scheme is exactly planar in z).

use catapult::solver::axisym::chamber::{Chamber, ChamberGeometry, PistonEnd, Scheme};
use catapult::solver::axisym::euler::{IdealGas, Primitive};

const GAMMA: f64 = 1.4;

fn tube(
    name: &'static str,
    cells: usize,
    length: f64,
    order: u8,
    piston_end: PistonEnd,
) -> Chamber {
    let geometry = ChamberGeometry {
        name,
        inner_radius: 0.0,
        outer_radius: 0.05,
        cells_radial: 1,
        cover_z: match piston_end {
            PistonEnd::High => 0.0,
            PistonEnd::Low => length,
        },
        piston_end,
    };
    let gas = IdealGas {
        gamma: GAMMA,
        gas_constant: 287.05,
    };
    let scheme = Scheme {
        order,
        cell_size: length / cells as f64,
        eddy_viscosity: 0.0,
    };
    let piston_z = match piston_end {
        PistonEnd::High => length,
        PistonEnd::Low => 0.0,
    };
    let rest = Primitive {
        rho: 1.0,
        u_z: 0.0,
        u_r: 0.0,
        p: 1.0,
    };
    Chamber::new(gas, scheme, &geometry, piston_z, rest).unwrap()
}

/// March a chamber to `t_end` with the piston at constant speed `piston_speed`.
fn march(chamber: &mut Chamber, t_end: f64, piston_speed: f64, cfl: f64) {
    let mut t = 0.0;
    let mut z = match chamber.cover_row() {
        0 => chamber.z_faces().last().copied().unwrap(),
        _ => chamber.z_faces()[0],
    };
    while t < t_end {
        let dt = chamber.max_dt(cfl).min(t_end - t);
        z += piston_speed * dt;
        chamber.transport(t, dt, z, piston_speed).unwrap();
        chamber.finish(t + dt, piston_speed).unwrap();
        t += dt;
    }
}

// ---------- the exact Riemann solution (Toro, "Riemann Solvers and Numerical
// Methods for Fluid Dynamics", ch. 4), independent of the scheme ----------

fn pressure_function(p: f64, rho: f64, pk: f64) -> (f64, f64) {
    let a = (GAMMA * pk / rho).sqrt();
    if p > pk {
        let ak = 2.0 / ((GAMMA + 1.0) * rho);
        let bk = (GAMMA - 1.0) / (GAMMA + 1.0) * pk;
        let q = (ak / (p + bk)).sqrt();
        ((p - pk) * q, q * (1.0 - 0.5 * (p - pk) / (bk + p)))
    } else {
        let e = (GAMMA - 1.0) / (2.0 * GAMMA);
        let f = 2.0 * a / (GAMMA - 1.0) * ((p / pk).powf(e) - 1.0);
        (f, (p / pk).powf(-(GAMMA + 1.0) / (2.0 * GAMMA)) / (rho * a))
    }
}

/// Exact density at x/t = s for the Riemann problem (ρ, u, p)_L | (ρ, u, p)_R with
/// zero velocities.
fn exact_density(l: (f64, f64), r: (f64, f64), s: f64) -> (f64, f64, f64) {
    let (rl, pl) = l;
    let (rr, pr) = r;
    let mut p = 0.5 * (pl + pr);
    for _ in 0..50 {
        let (fl, dl) = pressure_function(p, rl, pl);
        let (fr, dr) = pressure_function(p, rr, pr);
        p -= (fl + fr) / (dl + dr);
    }
    let u = 0.5 * (pressure_function(p, rr, pr).0 - pressure_function(p, rl, pl).0);
    let g = GAMMA;
    let (al, ar) = ((g * pl / rl).sqrt(), (g * pr / rr).sqrt());
    let rho = if s <= u {
        // Left rarefaction (Sod: p* < p_L).
        let head = -al;
        let a_star = al * (p / pl).powf((g - 1.0) / (2.0 * g));
        let tail = u - a_star;
        if s <= head {
            rl
        } else if s >= tail {
            rl * (p / pl).powf(1.0 / g)
        } else {
            let a = 2.0 / (g + 1.0) * (al - 0.5 * (g - 1.0) * s);
            rl * (a / al).powf(2.0 / (g - 1.0))
        }
    } else {
        // Right shock (Sod: p* > p_R).
        let ratio = p / pr;
        let shock = ar * ((g + 1.0) / (2.0 * g) * ratio + (g - 1.0) / (2.0 * g)).sqrt();
        if s >= shock {
            rr
        } else {
            let k = (g - 1.0) / (g + 1.0);
            rr * (ratio + k) / (k * ratio + 1.0)
        }
    };
    (rho, p, u)
}

fn sod_l1(cells: usize, order: u8) -> f64 {
    let mut tube = tube("drive", cells, 1.0, order, PistonEnd::High);
    tube.fill(|z, _| {
        let (rho, p) = if z < 0.5 { (1.0, 1.0) } else { (0.125, 0.1) };
        Primitive {
            rho,
            u_z: 0.0,
            u_r: 0.0,
            p,
        }
    })
    .unwrap();
    march(&mut tube, 0.2, 0.0, 0.8);
    let dz = tube.dz();
    (0..tube.cells_axial())
        .map(|iz| {
            let s = (tube.cell_centre_z(iz) - 0.5) / 0.2;
            let exact = exact_density((1.0, 1.0), (0.125, 0.1), s).0;
            (tube.primitive(iz, 0).rho - exact).abs() * dz
        })
        .sum()
}

/// Source: Toro (2009) §4.3.3, Test 1 (Sod): p* = 0.30313, u* = 0.92745 (docs/model.md).
#[test]
fn exact_sod_star_state_matches_the_published_values() {
    let (_, p, u) = exact_density((1.0, 1.0), (0.125, 0.1), 0.0);
    assert!((p - 0.30313).abs() < 1e-5, "p* = {p}");
    assert!((u - 0.92745).abs() < 1e-5, "u* = {u}");
}

/// Sod shock tube at t = 0.2 against the exact solution: the L1 density error falls
/// under refinement at the expected rates. Expected (Toro ch. 6/14; LeVeque §8.7):
/// a first-order scheme converges at ≈ 1 on the shock and ≈ 1/2 on the contact, so the
/// measured L1 rate lies in [0.5, 1.05]; second order converges faster than first
/// order (larger rate or smaller error at every resolution). Measured rates are
/// printed.
#[test]
fn sod_l1_error_falls_at_the_expected_rate() {
    let cells = [100, 200, 400, 800];
    let mut rates = [[0.0; 3]; 2];
    let mut errors = [[0.0; 4]; 2];
    for (o, order) in [1u8, 2].into_iter().enumerate() {
        for (i, &n) in cells.iter().enumerate() {
            errors[o][i] = sod_l1(n, order);
        }
        for i in 0..3 {
            rates[o][i] = (errors[o][i] / errors[o][i + 1]).log2();
        }
        println!("order {order}: L1 {:?} rates {:?}", errors[o], rates[o]);
    }
    let mean = |r: &[f64; 3]| r.iter().sum::<f64>() / 3.0;
    let (r1, r2) = (mean(&rates[0]), mean(&rates[1]));
    assert!((0.5..=1.05).contains(&r1), "first-order rate {r1}");
    for i in 0..4 {
        assert!(
            errors[1][i] < errors[0][i],
            "order 2 not better at {}",
            cells[i]
        );
    }
    assert!(r2 > r1, "second-order rate {r2} not above first-order {r1}");
    // Absolute level: first order at 400 cells is within a few 1e-3 (Toro fig. 6.x).
    assert!(errors[0][2] < 1e-2 && errors[1][2] < 5e-3, "{errors:?}");
}

/// A piston driven into gas at rest at u_p: the shock runs ahead at
/// W_s = (γ+1)u_p/4 + √(((γ+1)u_p/4)² + a₁²) and leaves p₂ = p₁ + ρ₁ W_s u_p
/// (docs/model.md; Anderson, "Modern Compressible Flow", §7.2). Tolerance 1% on both,
/// and on the piston-face pressure the mechanics would see.
#[test]
fn piston_driven_shock_speed_and_pressure() {
    for order in [1u8, 2] {
        let (p1, rho1) = (1.0, 1.0);
        let up = 0.5; // a₁ = 1.183, piston Mach ≈ 0.42
        let mut tube = tube("cushion", 800, 2.0, order, PistonEnd::Low);
        let a1 = (GAMMA * p1 / rho1).sqrt();
        let c = (GAMMA + 1.0) * up / 4.0;
        let ws = c + (c * c + a1 * a1).sqrt();
        let p2 = p1 + rho1 * ws * up;
        let shock_at = |tube: &Chamber| {
            let mid = 0.5 * (p1 + p2);
            (1..tube.cells_axial())
                .rev()
                .find_map(|iz| {
                    let (pa, pb) = (tube.primitive(iz - 1, 0).p, tube.primitive(iz, 0).p);
                    (pa >= mid && pb < mid).then(|| {
                        let (za, zb) = (tube.cell_centre_z(iz - 1), tube.cell_centre_z(iz));
                        za + (zb - za) * (pa - mid) / (pa - pb)
                    })
                })
                .expect("no shock found")
        };
        let (t1, t2) = (0.4, 1.0);
        march(&mut tube, t1, up, 0.8);
        let z1 = shock_at(&tube);
        let mut t = t1;
        let mut z = up * t1;
        while t < t2 {
            let dt = tube.max_dt(0.8).min(t2 - t);
            z += up * dt;
            tube.transport(t, dt, z, up).unwrap();
            tube.finish(t + dt, up).unwrap();
            t += dt;
        }
        let z2 = shock_at(&tube);
        let speed = (z2 - z1) / (t2 - t1);
        // Plateau: between the piston and 80% of the way to the shock.
        let plateau: Vec<f64> = (0..tube.cells_axial())
            .filter(|&iz| tube.cell_centre_z(iz) < up * t2 + 0.8 * (z2 - up * t2))
            .map(|iz| tube.primitive(iz, 0).p)
            .collect();
        let p_plateau = plateau.iter().sum::<f64>() / plateau.len() as f64;
        println!(
            "order {order}: W_s {speed:.5} (exact {ws:.5}), p2 {p_plateau:.5} (exact {p2:.5}), face {:.5}",
            tube.piston_face_pressure()
        );
        assert!(
            (speed / ws - 1.0).abs() < 0.01,
            "order {order}: W_s {speed} vs {ws}"
        );
        assert!(
            (p_plateau / p2 - 1.0).abs() < 0.01,
            "order {order}: p2 {p_plateau} vs {p2}"
        );
        assert!((tube.piston_face_pressure() / p2 - 1.0).abs() < 0.01);
    }
}
