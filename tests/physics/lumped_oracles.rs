//! Physics oracles for the lumped coupled model. Each test names its source and
//! tolerance. The reference metrics come from an independent implementation of
//! docs/model.md (`tests/data/reference.expected.json`).

use catapult::case::Case;
use catapult::solver::batch;
use catapult::solver::{self, EventKind, RunOutput, SolverError};
use serde_json::{json, Value};

const GAMMA: f64 = 1.4;

use super::oracle_cases::{
    case_with, converged, family_multipliers, family_runs, iso6358_equivalent, oracle_cases,
    quantile, FamilyRun,
};

fn run(case: &Case) -> RunOutput {
    solver::run(case, &Default::default()).expect("run succeeds")
}

fn event_time(out: &RunOutput, kind: EventKind) -> Option<f64> {
    out.result
        .events
        .iter()
        .find(|e| e.kind == kind)
        .map(|e| e.t)
}

/// Source: reference.expected.json, an independent implementation (LSODA, rtol 1e-8).
/// Measured agreement (relative): exit speed 1.8e-7, release and switch time 7.0e-6 (the
/// file gives 6 digits: 0.401228 against 0.4012308), peak rod and impact speed 9.9e-8,
/// bounce-back 3.5e-6, after-release overload 7.8e-8, peak cushion pressure 1.4e-6,
/// minimum drive pressure 9.9e-6, final position 4.2e-6, air used 2.8e-7: 2e-5 on these;
/// the launch overload 2.0e-4 (its peak is at the supply valve's opening, where the two
/// implementations' valve start differs most): 3e-4 on it. Both far inside the 0.1% that
/// issue 16 asks for.
#[test]
fn reference_agrees_with_independent_implementation() {
    let expected: Value =
        serde_json::from_str(include_str!("../data/reference.expected.json")).unwrap();
    let got = run(&Case::reference()).result.metrics;
    for (name, want) in expected["metrics"].as_object().unwrap() {
        let want = want.as_f64().unwrap();
        let value = got
            .get(name)
            .unwrap_or_else(|| panic!("metric {name} missing"));
        let tol = if name == "peak_overload_launch_g" {
            3e-4
        } else {
            2e-5
        };
        let err = (value - want).abs() / want.abs();
        assert!(
            err <= tol,
            "{name}: got {value}, expected {want} (rel. error {err:.2e} > {tol})"
        );
    }
}

/// Issue 12's "the answers are unchanged", restated against converged values and as a
/// distribution. Each metric of the reference case and of the ten oracle variants
/// (`oracle_cases`) is compared with the same case at rtol 1e-11 (converged: it differs
/// from rtol 1e-12 by at most 4e-9 relative, `cargo bench --bench lumped -- --converge`),
/// as a multiple of its bar (`converged_tolerance`: 1e-6 relative, or for the four metrics
/// set in the rebound after the stop, the integration error they had at rtol 1e-8 when
/// the bar was set: bounce-back 1.1e-5, minimum drive pressure after the switch 1.4e-5,
/// final position 1.0e-5, peak cushion pressure 5e-5).
///
/// The rebound amplifies the local errors of its steps by ~10⁴ with a factor that depends
/// on the step sequence, so one run's error is a draw: the worst of a few runs lands
/// anywhere between 0.3 and 2 times the bar when the last bits of the right-hand side
/// move (docs/performance.md, "Fourth session" and "Sixth session"). The test therefore
/// runs every case at 48 rtol multipliers spread evenly in log over [0.5, 2) (528 runs)
/// and asserts on the distribution of the runs' worst error / bar:
/// - half the runs within a quarter of the bar, nine in ten within half of it, nineteen
///   in twenty within it (measured: median 0.12–0.13, p90 0.28–0.29, p95 0.34, 526 of
///   528 within the bar);
/// - the errors are the tolerance's: the same family at a tenth of the rtol has its
///   median and its 90th percentile at least 2.5 times smaller (measured 4.7–5.8 and
///   3.6), and 99% of its runs within the bar (528 of 528). A step limit that sets part
///   of the error fails here even where the default's quantiles pass (a 5 ms free step
///   limit: p90 only 1.7–1.9 times smaller).
#[test]
fn metric_errors_are_a_distribution_that_scales_with_the_tolerance() {
    let mut workspace = batch::Workspace::default();
    let cases = oracle_cases();
    for (name, case) in &cases {
        assert_eq!(case.solver.rtol, 1e-8, "{name}: the default tolerance");
    }
    let want = converged(&cases, &mut workspace);
    let multipliers = family_multipliers(48);
    assert!(
        multipliers.contains(&1.0),
        "the default itself is in the family"
    );
    let default = family_runs(&cases, &want, 1.0, &multipliers, &mut workspace);
    let tenth = family_runs(&cases, &want, 0.1, &multipliers, &mut workspace);
    let share_within = |runs: &[FamilyRun]| {
        runs.iter().filter(|r| r.worst <= 1.0).count() as f64 / runs.len() as f64
    };
    let worst = |runs: &[FamilyRun]| {
        let w = runs
            .iter()
            .max_by(|a, b| a.worst.total_cmp(&b.worst))
            .expect("runs");
        format!(
            "{:.2} ({}: {} at rtol × {:.3})",
            w.worst, w.case, w.metric, w.multiplier
        )
    };
    let (median, p90, p95) = (
        quantile(&default, 0.5),
        quantile(&default, 0.9),
        quantile(&default, 0.95),
    );
    let summary = format!(
        "median {median:.3}, p90 {p90:.3}, p95 {p95:.3}, {:.1}% within the bar, worst {}; \
         at a tenth of the rtol median {:.3}, p90 {:.3}, {:.1}% within, worst {}",
        100.0 * share_within(&default),
        worst(&default),
        quantile(&tenth, 0.5),
        quantile(&tenth, 0.9),
        100.0 * share_within(&tenth),
        worst(&tenth)
    );
    println!("{summary}");
    assert!(median <= 0.25, "median: {summary}");
    assert!(p90 <= 0.5, "90th percentile: {summary}");
    assert!(p95 <= 1.0, "95th percentile: {summary}");
    assert!(
        median >= 2.5 * quantile(&tenth, 0.5),
        "the median does not fall with the tolerance: {summary}"
    );
    assert!(
        p90 >= 2.5 * quantile(&tenth, 0.9),
        "the 90th percentile does not fall with the tolerance: {summary}"
    );
    assert!(share_within(&tenth) >= 0.99, "at a tenth: {summary}");
}

/// The paper's 0.72 m braking length with its valves does not protect a standard cylinder:
/// the piston still reaches the cover far above the 1.1 m/s rating.
#[test]
fn reference_design_violates_the_limits() {
    let r = run(&Case::reference()).result;
    assert!(!r.feasible);
    assert!(!r.constraints.impact_speed.ok);
    assert!(
        r.metrics.impact_speed > 5.0 * 1.1,
        "{}",
        r.metrics.impact_speed
    );
    assert_eq!(r.constraints.impact_speed.limit, 1.1);
}

/// Source: the adiabatic law for a closed ideal-gas volume, pV^γ = const. Both chambers
/// sealed (supply never opens, RV1 never commanded, RV2 a 1 nm orifice): the expanding
/// drive chamber and the compressed cushion each keep pV^γ to 1e-6 relative.
#[test]
fn sealed_chambers_follow_the_adiabat() {
    let case = case_with(&[
        ("valves.supply.delay", json!(5.0)),
        ("valves.rv2.diameter", json!(1e-9)),
        ("initial.drive_pressure", json!(4.0e5)),
        ("cylinder.dead_volume_drive", json!(0.05)),
        ("mechanics.viscous_friction", json!(2.0e3)),
        ("control.braking_length", json!(0.01)),
        ("solver.t_end", json!(0.3)),
    ]);
    let out = run(&case);
    let s = &out.series;
    let cyl = &case.cylinder;
    let full = std::f64::consts::PI * cyl.bore * cyl.bore / 4.0;
    let annulus = full - std::f64::consts::PI * cyl.rod_diameter * cyl.rod_diameter / 4.0;
    let adiabat = |i: usize| {
        let vd = cyl.dead_volume_drive + annulus * s.x[i];
        let vc = cyl.dead_volume_cushion + full * (cyl.stroke - s.x[i]);
        (
            s.p_drive[i] * vd.powf(GAMMA),
            s.p_cushion[i] * vc.powf(GAMMA),
        )
    };
    let (d0, c0) = adiabat(0);
    let travel = s.x.iter().cloned().fold(0.0, f64::max);
    assert!(
        travel > 0.2,
        "the piston must move for the test to mean anything: {travel}"
    );
    for i in 0..s.len() {
        let (d, c) = adiabat(i);
        assert!(
            (d / d0 - 1.0).abs() < 1e-6,
            "drive pV^γ drifts at t = {}: {}",
            s.t[i],
            d / d0
        );
        assert!(
            (c / c0 - 1.0).abs() < 1e-6,
            "cushion pV^γ drifts at t = {}: {}",
            s.t[i],
            c / c0
        );
    }
}

/// Source: energy of an adiabatic receiver discharging: dU_B = −c_p T_B dm. The solver
/// gives T_B from the isentropic law; here U_B = p_B V_B/(γ−1) is checked against
/// U_B0 − ∫ c_p T_B ṁ dt integrated (trapezoid) from the series: 1e-4 of the change.
#[test]
fn receiver_blowdown_is_isentropic() {
    let case = Case::reference();
    let out = run(&case);
    let s = &out.series;
    let cp = GAMMA * 287.05 / (GAMMA - 1.0);
    let vol = case.receiver.volume;
    let u = |i: usize| s.p_receiver[i] * vol / (GAMMA - 1.0);
    let mut integral = 0.0;
    let mut worst: f64 = 0.0;
    for i in 1..s.len() {
        let dt = s.t[i] - s.t[i - 1];
        let h = |k: usize| cp * s.T_receiver[k] * s.mdot_supply[k];
        integral += 0.5 * dt * (h(i) + h(i - 1));
        worst = worst.max((u(0) - integral - u(i)).abs());
    }
    let change = u(0) - u(s.len() - 1);
    assert!(change > 0.0);
    assert!(
        worst / change < 1e-4,
        "receiver energy mismatch {:.3e} of {change:.3e}",
        worst
    );
    // And p/p0 = (T/T0)^(γ/(γ−1)) at the end.
    let n = s.len() - 1;
    let want = (s.T_receiver[n] / s.T_receiver[0]).powf(GAMMA / (GAMMA - 1.0));
    assert!((s.p_receiver[n] / s.p_receiver[0] / want - 1.0).abs() < 1e-9);
}

/// With friction off, mechanical + internal energy + enthalpy flows balance: relative
/// closure ≤ 1e-6 (issue 2). Mass closes to round-off.
#[test]
fn energy_and_mass_balance_close() {
    let case = case_with(&[
        ("mechanics.seal_friction", json!(0.0)),
        ("mechanics.viscous_friction", json!(0.0)),
    ]);
    let m = run(&case).result.metrics;
    assert!(m.energy_balance_error <= 1e-6, "{}", m.energy_balance_error);
    assert!(m.mass_balance_error <= 1e-12, "{}", m.mass_balance_error);
    // With friction, dissipation is booked: the balance still closes.
    let m = run(&Case::reference()).result.metrics;
    assert!(m.energy_balance_error <= 1e-6, "{}", m.energy_balance_error);
}

/// Cart travel = n × piston travel: release at n·x = guide_length, the switch at
/// n·x = n·stroke − braking_length, exit speed = n × piston speed (1e-9 relative).
#[test]
fn cart_travel_is_tackle_ratio_times_piston_travel() {
    for n in [6.0, 8.0] {
        let case = case_with(&[
            ("mechanics.tackle_ratio", json!(n)),
            ("mechanics.guide_length", json!(7.5)),
            ("control.braking_length", json!(0.5)),
            // Room for the cover damper's penetration at the harder impact.
            ("cylinder.dead_volume_cushion", json!(0.003)),
        ]);
        let out = run(&case);
        let ev = |k| {
            out.result
                .events
                .iter()
                .find(|e| e.kind == k)
                .unwrap()
                .clone()
        };
        let release = ev(EventKind::Release);
        assert!(
            (n * release.x - 7.5).abs() < 1e-8,
            "n = {n}: {}",
            n * release.x
        );
        let exit = out.result.metrics.uav_exit_speed.unwrap();
        assert!((exit / (n * release.v) - 1.0).abs() < 1e-12);
        let switch = ev(EventKind::Switch);
        assert!((n * switch.x - (n * 1.39 - 0.5)).abs() < 1e-8);
    }
}

/// The speed is continuous through the release (the UAV leaves, momentum of the rest is
/// kept), while the overload jumps up as the reduced mass drops by an order of magnitude.
#[test]
fn release_keeps_speed_continuous() {
    let case = case_with(&[
        ("solver.series_interval", json!(1e-5)),
        ("solver.t_end", json!(0.41)),
        ("control.braking_length", json!(0.3)),
    ]);
    let out = run(&case);
    let s = &out.series;
    let tr = event_time(&out, EventKind::Release).unwrap();
    let i =
        s.t.iter()
            .position(|&t| t == tr)
            .expect("an event row at release");
    let (before, at, after) = (s.v[i - 1], s.v[i], s.v[i + 1]);
    let dt = s.t[i + 1] - s.t[i - 1];
    let accel = s.a_cart_g[i + 1] * 9.80665 / 8.0;
    assert!(
        (after - before).abs() <= 1.5 * accel.abs() * dt,
        "{before} {at} {after}"
    );
    assert!(
        s.a_cart_g[i + 1] > 4.0 * s.a_cart_g[i - 1],
        "overload must jump at release"
    );
}

/// Source: energy of a free piston driven by a closed ideal-gas charge into vacuum,
/// ½Mu² = p₀V₀/(γ−1)·(1 − (V₀/V)^(γ−1)), frictionless, no rod (so no atmosphere term):
/// 1e-6 relative at every series row over the first half of the stroke.
#[test]
fn free_piston_energy_matches_the_adiabatic_work() {
    let p0 = 6.0e5;
    let case = case_with(&[
        ("cylinder.rod_diameter", json!(0.0)),
        ("mechanics.seal_friction", json!(0.0)),
        ("mechanics.viscous_friction", json!(0.0)),
        ("mechanics.tackle_ratio", json!(1.0)),
        ("mechanics.cart_mass", json!(0.0)),
        ("mechanics.uav_mass", json!(0.0)),
        ("mechanics.guide_length", json!(1.0)),
        ("control.braking_length", json!(0.01)),
        ("valves.supply.delay", json!(5.0)),
        ("valves.rv2.diameter", json!(1e-9)),
        ("initial.drive_pressure", json!(p0)),
        ("initial.cushion_pressure", json!(1e-3)),
        ("solver.rtol", json!(1e-10)),
        ("solver.t_end", json!(0.2)),
    ]);
    let out = run(&case);
    let s = &out.series;
    let area = std::f64::consts::PI * 0.32 * 0.32 / 4.0;
    let v0 = case.cylinder.dead_volume_drive;
    let m = 25.0;
    let mut checked = 0;
    for i in 1..s.len() {
        if s.x[i] > 0.5 * case.cylinder.stroke || s.x[i] < 1e-3 {
            continue;
        }
        let vol = v0 + area * s.x[i];
        let want = p0 * v0 / (GAMMA - 1.0) * (1.0 - (v0 / vol).powf(GAMMA - 1.0));
        let got = 0.5 * m * s.v[i] * s.v[i];
        assert!(
            (got / want - 1.0).abs() < 1e-6,
            "x = {}: {got} vs {want}",
            s.x[i]
        );
        checked += 1;
    }
    assert!(checked > 10, "only {checked} rows checked");
}

/// Every `rv2_reopen` trigger re-opens RV2 where docs/model.md says (1e-7 s / 1e-8 m).
#[test]
fn rv2_reopen_triggers() {
    let reopen = |trigger: Value| {
        let out = run(&case_with(&[("control.rv2_reopen", trigger)]));
        let switch = event_time(&out, EventKind::Switch).unwrap();
        let e = out
            .result
            .events
            .iter()
            .find(|e| e.kind == EventKind::Reopen)
            .cloned();
        (out, switch, e)
    };
    let (out, _, e) = reopen(json!({"trigger": "stop"}));
    assert_eq!(e.unwrap().t, event_time(&out, EventKind::Stop).unwrap());
    let (_, switch, e) = reopen(json!({"trigger": "delay", "time": 0.004}));
    assert!((e.unwrap().t - (switch + 0.004)).abs() < 1e-7);
    let (_, _, e) = reopen(json!({"trigger": "position", "braking_length": 0.2}));
    assert!((8.0 * e.unwrap().x - (8.0 * 1.39 - 0.2)).abs() < 1e-8);
    let (out, _, e) = reopen(json!({"trigger": "never"}));
    assert!(e.is_none());
    assert_eq!(out.series.f_rv2.last(), Some(&0.0), "RV2 stays shut");
}

/// The lock holds the piston until the drive pressure reaches the release pressure; the
/// first acceleration is then F/M from the documented force law (1e-6 relative).
#[test]
fn lock_release_and_initial_force() {
    let p_lock = 3.0e5;
    let case = case_with(&[("control.lock_release_pressure", json!(p_lock))]);
    let out = run(&case);
    let unlock = out
        .result
        .events
        .iter()
        .find(|e| e.kind == EventKind::Unlock)
        .unwrap();
    let s = &out.series;
    let i = s.t.iter().position(|&t| t == unlock.t).unwrap();
    assert!(
        s.x[..i].iter().all(|&x| x == 0.0),
        "the locked piston moved"
    );
    assert!((s.p_drive[i] / p_lock - 1.0).abs() < 1e-6);
    let full = std::f64::consts::PI * 0.32 * 0.32 / 4.0;
    let ad = full - std::f64::consts::PI * 0.09 * 0.09 / 4.0;
    let force = p_lock * ad - s.p_cushion[i] * full + 101_325.0 * (full - ad);
    let mass = 25.0 + 64.0 * (4.6 + 45.0);
    let want_g = 8.0 * force / mass / 9.80665;
    assert!(
        (s.a_cart_g[i] / want_g - 1.0).abs() < 1e-6,
        "{} vs {want_g}",
        s.a_cart_g[i]
    );
}

/// The push arrangement (`drive_side: cap`) puts the full bore on the drive side: more
/// force, a faster launch than the rod arrangement with the same air.
#[test]
fn cap_side_drive_launches_faster() {
    let rod = run(&Case::reference())
        .result
        .metrics
        .uav_exit_speed
        .unwrap();
    let cap = run(&case_with(&[
        ("cylinder.drive_side", json!("cap")),
        // RV2 moves to the rod side: its port must clear the rod.
        ("valves.rv2.port_radius", json!(0.1)),
    ]))
    .result
    .metrics
    .uav_exit_speed
    .unwrap();
    assert!(cap > rod * 1.01, "cap {cap} vs rod {rod}");
}

/// ISO 6358 valves with the conductance equivalent to each nozzle in choked flow
/// (C = C_d A sqrt(γ/(R T₀)) (2/(γ+1))^((γ+1)/(2(γ−1))) / ρ₀, b = r*) launch within 2% of
/// the nozzle valves (the laws differ only in the subsonic shape).
#[test]
fn iso6358_valves_match_equivalent_nozzles() {
    let case = case_with(&[
        ("valves.supply", iso6358_equivalent(0.05, 0.1)),
        ("valves.rv1", iso6358_equivalent(0.03, 0.1)),
        ("valves.rv2", iso6358_equivalent(0.06, 0.0)),
    ]);
    let iso = run(&case).result.metrics.uav_exit_speed.unwrap();
    let nozzle = run(&Case::reference())
        .result
        .metrics
        .uav_exit_speed
        .unwrap();
    assert!((iso / nozzle - 1.0).abs() < 0.02, "{iso} vs {nozzle}");
}

/// Smoothness (issue 2): over 200 braking lengths in the study's range, each step of
/// uav_exit_speed, impact_speed and peak_cushion_pressure is commensurate with its
/// neighbours' (ratio < 4): no steps, so finite differences mean something. A metric
/// taken at step boundaries instead of located events shows ratios of 10–1000 here.
#[test]
fn metrics_are_smooth_in_the_braking_length() {
    let base = Case::reference();
    let runs: Vec<_> = (0..200)
        .map(|i| {
            let mut c = base.clone();
            c.control.braking_length = 0.3 + 3.7 * i as f64 / 199.0;
            run(&c).result.metrics
        })
        .collect();
    for name in ["uav_exit_speed", "impact_speed", "peak_cushion_pressure"] {
        let f: Vec<f64> = runs.iter().map(|m| m.get(name).unwrap()).collect();
        let scale = f.iter().fold(0.0_f64, |a, &b| a.max(b.abs()));
        for i in 1..f.len() - 2 {
            if (runs[i].impact_speed > 0.0) != (runs[i + 1].impact_speed > 0.0) {
                continue; // contact appears or disappears: the physics changes here
            }
            let step = (f[i + 1] - f[i]).abs();
            let neighbours = 0.5 * ((f[i] - f[i - 1]).abs() + (f[i + 2] - f[i + 1]).abs());
            let ratio = step / (neighbours + 1e-7 * scale);
            assert!(
                ratio < 4.0,
                "{name} steps at braking length #{i}: ratio {ratio:.1}"
            );
        }
    }
}

/// A chamber that collapses (no cushion dead volume, RV2 shut, the piston driven into
/// the cover) is a failed run with a reason, never a NaN result or a panic.
#[test]
fn collapsing_chamber_fails_with_a_reason() {
    let case = case_with(&[
        ("cylinder.dead_volume_cushion", json!(0.0)),
        ("control.rv2_reopen", json!({"trigger": "never"})),
        (
            "mechanics.end_stop",
            json!({"stiffness": 0.0, "damping": 0.0}),
        ),
    ]);
    match solver::run(&case, &Default::default()) {
        Err(SolverError::NonPhysical { location, .. }) => assert!(!location.is_empty()),
        Err(SolverError::StepUnderflow { .. }) => {}
        other => panic!(
            "expected a failed run, got {:?}",
            other.map(|o| o.result.metrics)
        ),
    }
}

/// The cancel flag stops a run.
#[test]
fn cancel_flag_stops_the_run() {
    let flag = std::sync::atomic::AtomicBool::new(true);
    let hooks = solver::RunHooks {
        cancel: Some(&flag),
        ..Default::default()
    };
    assert!(matches!(
        solver::run(&Case::reference(), &hooks),
        Err(SolverError::Cancelled { .. })
    ));
}
