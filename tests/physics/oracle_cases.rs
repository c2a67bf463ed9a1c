//! The reference case and the variants that cover the lumped oracle tests
//! (`lumped_oracles`): the cases whose metrics are checked against their converged
//! values, and the cases `cargo bench --bench lumped -- --converge` tabulates (the bench
//! includes this file).

use catapult::case::{Budget, Case};
use serde_json::{json, Value};

/// The reference case with JSON patches applied (`("a.b.c", value)`), validated.
pub fn case_with(patches: &[(&str, Value)]) -> Case {
    let mut doc: Value =
        serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).expect("reference JSON");
    for (path, value) in patches {
        let mut slot = &mut doc;
        for part in path.split('.') {
            slot = slot
                .as_object_mut()
                .expect("patch path through objects")
                .entry(part)
                .or_insert(json!({}));
        }
        *slot = value.clone();
    }
    Case::from_value(doc, &Budget::default()).expect("patched case is valid")
}

/// An ISO 6358 valve with the conductance equivalent to a nozzle of diameter `d`
/// (C_d 0.8) in choked flow.
pub fn iso6358_equivalent(d: f64, port_radius: f64) -> Value {
    let gamma: f64 = 1.4;
    let area = 0.8 * std::f64::consts::PI * d * d / 4.0;
    let psi = (2.0 / (gamma + 1.0)).powf((gamma + 1.0) / (2.0 * (gamma - 1.0)));
    json!({"sonic_conductance": area * (gamma / (287.05 * 293.15)).sqrt() * psi / 1.185,
           "critical_ratio": 0.528, "delay": 0.015, "stroke_time": 0.005,
           "port_radius": port_radius})
}

/// The bar of `lumped_oracles::metrics_agree_with_their_converged_values` for a metric:
/// the largest relative distance at the default tolerance from the value at rtol 1e-11
/// (docs/performance.md, "The converged reference", says where each figure comes from).
#[allow(dead_code)] // the bench includes this file too
pub fn converged_tolerance(name: &str) -> f64 {
    match name {
        "bounce_back" => 1.1e-5,
        "min_drive_pressure_after_switch" => 1.4e-5,
        "final_position" => 1.0e-5,
        "peak_cushion_pressure" => 5e-5,
        _ => 1e-6,
    }
}

/// The reference case and ten variants: the three other RV2 re-open triggers, the lock,
/// the cap-side drive, ISO 6358 valves, a rail with friction and tackle losses, wall
/// heat, braking lengths 0.35 and 2.0 m.
pub fn oracle_cases() -> Vec<(&'static str, Case)> {
    let reopen = |v: Value| case_with(&[("control.rv2_reopen", v)]);
    vec![
        ("reference", Case::reference()),
        (
            "reopen delay",
            reopen(json!({"trigger": "delay", "time": 0.004})),
        ),
        (
            "reopen position",
            reopen(json!({"trigger": "position", "braking_length": 0.2})),
        ),
        ("reopen never", reopen(json!({"trigger": "never"}))),
        (
            "lock",
            case_with(&[("control.lock_release_pressure", json!(3.0e5))]),
        ),
        (
            "cap side",
            case_with(&[
                ("cylinder.drive_side", json!("cap")),
                ("valves.rv2.port_radius", json!(0.1)),
            ]),
        ),
        (
            "iso 6358",
            case_with(&[
                ("valves.supply", iso6358_equivalent(0.05, 0.1)),
                ("valves.rv1", iso6358_equivalent(0.03, 0.1)),
                ("valves.rv2", iso6358_equivalent(0.06, 0.0)),
            ]),
        ),
        (
            "rail losses",
            case_with(&[
                ("mechanics.rail_friction", json!(0.05)),
                ("mechanics.tackle_efficiency", json!(0.9)),
                ("mechanics.rail_angle_deg", json!(10.0)),
            ]),
        ),
        (
            "wall heat",
            case_with(&[("cylinder.heat_transfer_coefficient", json!(50.0))]),
        ),
        (
            "braking 0.35",
            case_with(&[("control.braking_length", json!(0.35))]),
        ),
        (
            "braking 2.0",
            case_with(&[("control.braking_length", json!(2.0))]),
        ),
    ]
}
