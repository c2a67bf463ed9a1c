//! The ideal gun (Lagrange problem) through the whole launcher: a case document with a
//! long gas column behind a free 1 kg piston, near-vacuum ahead, the supply never
//! opening, solved by `solver::run` at `fidelity = "axisymmetric"`.

use catapult::case::Case;
use catapult::solver::{run, RunHooks, RunOutput};

const P0: f64 = 1e5;
const RHO0: f64 = 1.0;
const GAMMA: f64 = 1.4;
const MASS: f64 = 1.0;
const BORE: f64 = 0.4;

fn area() -> f64 {
    std::f64::consts::PI * BORE * BORE / 4.0
}

/// Exact ideal-gun position (m) and speed (m/s) (docs/model.md; Seigel, "The Theory of
/// High Speed Guns", AGARDograph 91, 1965).
fn ideal_gun(t: f64) -> (f64, f64) {
    let a0 = (GAMMA * P0 / RHO0).sqrt();
    let tb = P0 * area() * t / (MASS * a0);
    let g = GAMMA;
    let base = 1.0 + 0.5 * (g + 1.0) * tb;
    let u = 2.0 * a0 / (g - 1.0) * (1.0 - base.powf(-(g - 1.0) / (g + 1.0)));
    let x = 2.0 / (g - 1.0)
        * (MASS * a0 * a0 / (P0 * area()))
        * (1.0 + tb - base.powf(2.0 / (g + 1.0)));
    (x, u)
}

/// The case: a 10 m column of gas (p₀ = 1e5 Pa, ρ₀ = 1 kg/m³) as the drive dead
/// volume, so the rarefaction reflected at the cover cannot reach the piston before
/// 40 ms; 1 Pa ahead and outside; no friction; tackle 1; supply delayed past t_end.
fn gun_case(order: u8, cell_size: f64) -> Case {
    let r = 287.05;
    let t0 = P0 / (RHO0 * r);
    let column = 10.0 * area();
    let json = serde_json::json!({
        "name": "ideal-gun",
        "gas": {"gamma": GAMMA, "gas_constant": r},
        "environment": {"pressure": 1.0, "temperature": 293.15},
        "cylinder": {"bore": BORE, "rod_diameter": 0.0, "stroke": 8.0, "drive_side": "rod",
                     "dead_volume_drive": column, "dead_volume_cushion": 0.01 * area()},
        "initial": {"drive_pressure": P0, "drive_temperature": t0,
                    "cushion_pressure": 1.0, "cushion_temperature": 293.15},
        "receiver": {"volume": 0.1, "pressure": P0, "temperature": t0},
        "mechanics": {"tackle_ratio": 1, "piston_mass": MASS, "cart_mass": 0.0,
                      "uav_mass": 0.0, "guide_length": 7.5, "seal_friction": 0.0,
                      "viscous_friction": 0.0},
        "valves": {
            "supply": {"diameter": 0.01, "delay": 1.0, "port_radius": 0.0},
            "rv1": {"diameter": 0.01, "delay": 1.0, "port_radius": 0.0},
            "rv2": {"diameter": 0.001, "port_radius": 0.0}
        },
        "control": {"braking_length": 0.1, "rv2_reopen": {"trigger": "never"}},
        "solver": {"fidelity": "axisymmetric", "t_end": 0.04, "cells_radial": 1,
                   "cell_size": cell_size, "cfl": 0.8, "order": order, "frames": 4}
    });
    Case::from_json(&json.to_string()).expect("the ideal-gun case is valid")
}

fn at(out: &RunOutput, t: f64) -> (f64, f64) {
    let s = &out.series;
    let i =
        s.t.iter()
            .position(|&ti| (ti - t).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no series row at t = {t}"));
    (s.x[i], s.v[i])
}

/// Position and speed within 1% of the exact solution at 10, 20 and 40 ms.
/// Source: docs/model.md (x = 6.550 m, u = 276.65 m/s at 40 ms); tolerance 1%.
#[test]
fn ideal_gun_matches_the_lagrange_solution() {
    let (x40, u40) = ideal_gun(0.04);
    assert!(
        (x40 - 6.550).abs() < 1e-3 && (u40 - 276.65).abs() < 1e-2,
        "{x40} {u40}"
    );
    for order in [1u8, 2] {
        let out = run(&gun_case(order, 0.01), &RunHooks::default()).expect("run");
        for t in [0.01, 0.02, 0.04] {
            let (x, v) = at(&out, t);
            let (xe, ve) = ideal_gun(t);
            println!("order {order}, t = {t}: x {x:.4} (exact {xe:.4}), v {v:.3} (exact {ve:.3})");
            assert!(
                (x / xe - 1.0).abs() < 0.01,
                "order {order} t {t}: x {x} vs {xe}"
            );
            assert!(
                (v / ve - 1.0).abs() < 0.01,
                "order {order} t {t}: v {v} vs {ve}"
            );
        }
        let stats = &out.result.stats;
        assert!(stats.cell_updates > stats.steps * 1000, "{stats:?}");
        let frames = out.frames.expect("axisymmetric runs keep frames");
        assert!(frames.frames.len() >= 4);
        let last = frames.frames.last().unwrap();
        assert_eq!(
            last.drive.p.len(),
            last.drive.z_faces.len().saturating_sub(1) * (last.drive.r_faces.len() - 1)
        );
    }
}
