//! The reference case and the variants that cover the lumped oracle tests
//! (`lumped_oracles`): the cases whose metrics are checked against their converged
//! values, and the cases `cargo bench --bench lumped -- --converge` tabulates (the bench
//! includes this file).

use catapult::case::{Budget, Case};
use catapult::solver::{batch, Metrics, RunResult};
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

/// The bar of a metric in `lumped_oracles::metric_errors_are_a_distribution_that_scales_with_the_tolerance`:
/// the relative distance from the value at rtol 1e-11 it is held to at the default
/// tolerance (docs/performance.md, "The converged reference", says where each figure
/// comes from).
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

/// The rtol of the converged values the bar compares against.
#[allow(dead_code)]
pub const CONVERGED_RTOL: f64 = 1e-11;

/// Each case's metrics at [`CONVERGED_RTOL`].
#[allow(dead_code)]
pub fn converged(
    cases: &[(&'static str, Case)],
    workspace: &mut batch::Workspace,
) -> Vec<RunResult> {
    cases
        .iter()
        .map(|(_, case)| {
            let mut tight = case.clone();
            tight.solver.rtol = CONVERGED_RTOL;
            batch::run_metrics(&tight, workspace).expect("run")
        })
        .collect()
}

/// A run's worst metric error against the converged run, as a multiple of its bar
/// ([`converged_tolerance`]), and that metric. The balance errors are round-off
/// measures, checked on their own.
#[allow(dead_code)]
pub fn worst_error(got: &Metrics, want: &Metrics) -> (f64, &'static str) {
    let mut worst = (0.0f64, "");
    for metric in Metrics::NAMES
        .into_iter()
        .filter(|n| !n.ends_with("balance_error"))
    {
        let (Some(g), Some(w)) = (got.get(metric), want.get(metric)) else {
            continue;
        };
        let ratio = (g - w).abs() / w.abs() / converged_tolerance(metric);
        // NaN (a metric gone non-finite) is the worst there is.
        let ratio = if ratio.is_nan() { f64::INFINITY } else { ratio };
        if ratio > worst.0 {
            worst = (ratio, metric);
        }
    }
    worst
}

/// The family of tolerances a bar is judged over: `n` multipliers spaced evenly in
/// log between 0.5 and 2 (2 excluded), each scaling a case's rtol.
#[allow(dead_code)]
pub fn family_multipliers(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 0.5 * 4f64.powf(k as f64 / n as f64))
        .collect()
}

/// One run of a family: its case, its rtol multiplier, its worst error / bar and that
/// metric, its right-hand sides.
#[allow(dead_code)]
#[derive(Debug, Clone)]
pub struct FamilyRun {
    pub case: &'static str,
    pub multiplier: f64,
    pub worst: f64,
    pub metric: &'static str,
    pub rhs: u64,
}

/// Every case at rtol × `scale` × m for each multiplier m, scored against `want` (the
/// cases' [`converged`] runs).
#[allow(dead_code)]
pub fn family_runs(
    cases: &[(&'static str, Case)],
    want: &[RunResult],
    scale: f64,
    multipliers: &[f64],
    workspace: &mut batch::Workspace,
) -> Vec<FamilyRun> {
    let mut runs = Vec::with_capacity(cases.len() * multipliers.len());
    for &m in multipliers {
        for ((name, case), want) in cases.iter().zip(want) {
            let mut case = case.clone();
            case.solver.rtol *= scale * m;
            let got = batch::run_metrics(&case, workspace).expect("run");
            let (worst, metric) = worst_error(&got.metrics, &want.metrics);
            runs.push(FamilyRun {
                case: name,
                multiplier: m,
                worst,
                metric,
                rhs: got.stats.rhs_evaluations,
            });
        }
    }
    runs
}

/// The q-quantile (0 ≤ q ≤ 1, nearest rank) of the runs' worst errors / bar.
#[allow(dead_code)]
pub fn quantile(runs: &[FamilyRun], q: f64) -> f64 {
    let mut w: Vec<f64> = runs.iter().map(|r| r.worst).collect();
    w.sort_by(f64::total_cmp);
    let rank = ((q * w.len() as f64).ceil() as usize).clamp(1, w.len());
    w[rank - 1]
}
