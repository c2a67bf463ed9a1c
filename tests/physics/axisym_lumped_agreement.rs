//! Slow cases: where the piston is slow against the sound speed the axisymmetric and
//! lumped gas models must agree (docs/model.md). Source: the lumped model (same
//! mechanics, valves and control code); tolerances from issue 3: exit speed 2%, peak
//! cushion pressure 10%.
//!
//! Measured (10 radial cells across the bore radius, 7 in the rod's annulus, the paper's
//! 10 mm axial grid, order 2, t_end 0.45 s,
//! `cargo nextest run --test physics axisym_lumped_agreement:: --no-capture`), with the ports
//! reading the stagnation state of their approach region, one opening diameter beyond
//! the opening (issue 14, docs/validation-axisymmetric.md):
//! - reference: exit speed 48.546 vs 48.512 m/s (+0.07%, holds); peak cushion 2.64 vs
//!   2.46 bar at the end stop (see the test below).
//! - stopping damper: exit speed 46.404 vs 46.372 m/s (+0.07%); peak cushion within 10%
//!   (asserted).
//!
//! (Before issue 14 the supply and RV2 orifices read the static state of the cover row,
//! which cost 0.9–1.4% of exit speed and 4–5% of peak cushion pressure here and grew with
//! refinement.)

use catapult::case::{Case, Fidelity};
use catapult::solver::converge::Behaviour;
use catapult::solver::{run, Metrics, RunHooks};

fn both(case: &Case) -> (Metrics, Metrics) {
    let mut lumped = case.clone();
    lumped.solver.fidelity = Fidelity::Lumped;
    let mut field = case.clone();
    field.solver.fidelity = Fidelity::Axisymmetric;
    let hooks = RunHooks::default();
    let l = run(&lumped, &hooks).expect("lumped run");
    let f = run(&field, &hooks).expect("axisymmetric run");
    println!(
        "lumped {:?}\naxisym {:?}",
        l.result.metrics, f.result.metrics
    );
    (l.result.metrics, f.result.metrics)
}

fn exit_ratio(l: &Metrics, f: &Metrics) -> f64 {
    f.uav_exit_speed.expect("axisymmetric releases") / l.uav_exit_speed.expect("lumped releases")
}

fn peak_ratio(l: &Metrics, f: &Metrics) -> f64 {
    f.peak_cushion_pressure / l.peak_cushion_pressure
}

/// The grid of these runs: the paper's 10 mm axial cells, 10 radial cells (half the
/// paper's, to keep the test near a minute; the benchmark runs the paper's grid).
fn on_test_grid(mut case: Case) -> Case {
    case.solver.cells_radial = 10;
    case.solver.order = 2;
    case.solver.t_end = 0.45; // past release (0.40 s) and the end of the stroke
    case
}

/// A damper that stops the piston before the cover: early switch (2.5 m of cart
/// travel), a large drive exhaust (RV1 80 mm) and RV2 shutting at once, so the cushion
/// is a closed gas spring that brings the piston to rest (lumped: no end-stop contact).
fn stopping_damper() -> Case {
    let mut case = Case::reference();
    case.control.braking_length = 2.5;
    case.valves.supply.delay = 0.0;
    case.valves.rv1.diameter = Some(0.08);
    case.valves.rv1.delay = 0.0;
    case.valves.rv1.stroke_time = 0.002;
    case.valves.rv2.delay = 0.0;
    case.valves.rv2.stroke_time = 0.002;
    on_test_grid(case)
}

/// Reference case: exit speed within 2%.
#[test]
fn reference_case_exit_speed_agrees_with_the_lumped_model() {
    let (l, f) = both(&on_test_grid(Case::reference()));
    let r = exit_ratio(&l, &f);
    assert!((r - 1.0).abs() < 0.02, "exit speed ratio {r}");
}

/// Stopping damper: exit speed within 2% and peak cushion pressure within 10%, and
/// both models stop the piston before the cover.
#[test]
fn stopping_damper_agrees_with_the_lumped_model() {
    let (l, f) = both(&stopping_damper());
    assert_eq!(
        l.impact_speed, 0.0,
        "the lumped design must stop before the cover"
    );
    assert_eq!(
        f.impact_speed, 0.0,
        "the axisymmetric run must stop before the cover"
    );
    let r = exit_ratio(&l, &f);
    assert!((r - 1.0).abs() < 0.02, "exit speed ratio {r}");
    let r = peak_ratio(&l, &f);
    assert!((r - 1.0).abs() < 0.10, "peak cushion pressure ratio {r}");
}

/// The reference case's cushion peak, where the piston runs into the end stop with RV2
/// shutting. The ports' approach region reaches one opening diameter beyond the opening
/// (`APPROACH_REACH`: 1.5 d = 90 mm from RV2's centre on the axis), so a cushion thinner
/// than that is one region: RV2 draws its gas from all of r < 90 mm, no film has to
/// carry it to the opening, and at its peak the cushion is a near-uniform spring as the
/// lumped chamber is. (With a region the size of the opening the peak was a radially
/// supersonic squeeze film at 8.3 bar; docs/validation-axisymmetric.md says why that
/// went.) Checked on every frame within 2% of the peak (frames every 0.5 ms): two, at
/// 0.4150 and 0.4155 s. Measured: films 6.60 / 3.67 mm, radial Mach 0.20 / 0.38, cover
/// 2.41 / 2.16 bar at the axis and 2.64 / 2.66 bar at the bore (RV2 still open at the
/// axis, so the thinner film carries a faster radial outflow), lumped 2.46 bar. (The
/// inviscid model's two frames are 2.633 / 2.616 bar, so its peak frame is the thicker
/// film.) Source: the run's own frames and the lumped model; tolerances are bounds on
/// the measured values.
#[test]
fn reference_cushion_peak_spans_the_approach_region() {
    let mut case = on_test_grid(Case::reference());
    case.solver.fidelity = Fidelity::Axisymmetric;
    case.solver.frames = 900; // one every 0.5 ms
    let out = run(&case, &RunHooks::default()).expect("axisymmetric run");
    // The result names the eddy viscosities the run used (the case's round jets').
    let nu = catapult::solver::axisym::eddy::eddy_viscosities(&case);
    assert_eq!(out.result.stats.eddy_viscosity, Some(nu));
    let frames = out.frames.expect("frames").frames;
    let peak = |f: &catapult::solver::FieldFrame| f.cushion.p.iter().copied().fold(0.0, f64::max);
    let highest = frames.iter().map(peak).fold(0.0, f64::max);
    let near_peak: Vec<_> = frames
        .iter()
        .filter(|f| peak(f) >= 0.98 * highest)
        .collect();
    assert!(!near_peak.is_empty(), "no frame");
    let gamma = case.gas.gamma;
    let rv2 = case.valves.rv2.diameter.expect("RV2 is an orifice");
    let reach = (0.5 + catapult::solver::axisym::ports::APPROACH_REACH) * rv2;
    for frame in &near_peak {
        let c = &frame.cushion;
        let (nr, nz) = (c.r_faces.len() - 1, c.z_faces.len() - 1);
        let film = c.z_faces[nz] - c.z_faces[0];
        let mach = (0..nr * nz)
            .map(|i| c.u_r[i].abs() / (gamma * c.p[i] / c.rho[i]).sqrt())
            .fold(0.0, f64::max);
        let cover = (nz - 1) * nr;
        let (axis, rim) = (c.p[cover], c.p[cover + nr - 1]);
        println!(
            "t {:.4} s: film {:.2} mm, radial Mach {mach:.2}, cover pressure {:.2} bar at the axis, {:.2} bar at the bore",
            frame.t,
            film * 1e3,
            axis / 1e5,
            rim / 1e5
        );
        assert!(
            frame.piston_position > case.cylinder.stroke,
            "in the end stop"
        );
        assert!(
            film < reach,
            "film {film} m vs the region's reach {reach} m"
        );
        assert!(mach < 0.5, "radial Mach {mach}");
        assert!(rim < 1.3 * axis, "bore {rim} Pa vs axis {axis} Pa");
    }
    let lumped = {
        let mut l = case.clone();
        l.solver.fidelity = Fidelity::Lumped;
        let result = run(&l, &RunHooks::default()).expect("lumped run").result;
        assert_eq!(result.stats.eddy_viscosity, None, "a lumped run has none");
        result.metrics
    };
    let ratio = highest / lumped.peak_cushion_pressure;
    assert!(
        (ratio - 1.0).abs() < 0.15,
        "peak against the lumped: {ratio}"
    );
}

/// Issue 14's grid dependence, on a cheap coarse sequence: the damper of
/// `examples/damper-early-switch.json` (switch at 2.0 m of cart travel, 6 ms valves,
/// RV2 shut for good) on 4 × 50 mm, 8 × 25 mm and 16 × 12.5 mm grids through
/// `converge::run_study`. With the orifice read at the static state of the cover row,
/// issue 14's damper lost 8% of its peak cushion pressure from 10 to 20 radial cells
/// (48.4 → 44.3 bar) and 0.7% of its exit speed, away from the lumped model. With the
/// ports' approach region reaching one opening diameter beyond the opening
/// (`APPROACH_REACH`) and the squeezed cushion's fewest axial cells 2 / 2 / 4 on these
/// grids (`MIN_AXIAL_FLOOR`; a consistent 2 / 4 / 8 on the study's 10 / 20 / 40), all
/// three metrics converge monotonically: exit speed 47.349 / 47.390 / 47.407 m/s
/// (p = 1.24), peak cushion pressure 42.91 / 43.15 / 43.34 bar (p = 0.34; 0.88 with the
/// floor at 4, whose 4 / 4 / 4 rows refine these grids consistently but not the
/// study's), lowest drive pressure after the switch 3.2052 / 3.2021 / 3.2001 bar
/// (p = 0.64), every grid within 1% (exit) and 3% (peak, lumped 43.37 bar) of the
/// lumped model. The test asserts order ≥ 1 for the exit speed, ≥ 0.5 for the lowest
/// drive pressure and ≥ 0.25 for the peak, and that the study's noise floor (the 16 ×
/// 12.5 mm grid again at half the Courant number, `converge::time_step_check`: exit
/// 0.0041 m/s, peak 1.7 kPa, lowest drive 82 Pa here) stays below half of the exit
/// speed's and the peak's refinement differences, so neither is passed off as
/// grid-independent. Sources: issue 14's table, the lumped model. The
/// full study on 10 / 20 / 40 cells is `catapult converge`
/// (docs/validation-axisymmetric.md).
#[test]
fn coarse_grid_sequence_converges_on_the_lumped_damper() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/damper-early-switch.json"
    ))
    .expect("example case");
    let mut case = Case::from_value(
        serde_json::from_str(&text).expect("json"),
        &Default::default(),
    )
    .expect("valid case");
    case.solver.cells_radial = 16;
    case.solver.cell_size = 0.0125;
    let grids = catapult::solver::converge::grids(&case, 3, 0).expect("grids");
    assert_eq!(
        grids.iter().map(|g| g.cells_radial).collect::<Vec<_>>(),
        [4, 8, 16]
    );
    let study = catapult::solver::converge::run_study(
        &case,
        &grids,
        &[
            "uav_exit_speed",
            "peak_cushion_pressure",
            "min_drive_pressure_after_switch",
        ],
        &RunHooks::default(),
        &mut |_| {},
    )
    .expect("study");
    println!("{}", study.table());
    // The study names the eddy viscosities its grids ran with: the case's round jets'.
    let nu = study.eddy_viscosity.expect("the study's eddy viscosity");
    let jet = catapult::solver::axisym::eddy::eddy_viscosities(&case);
    assert_eq!(nu, jet);
    assert!(jet.drive > 0.1 && jet.cushion > 0.1, "{jet:?}");
    assert!(study.table().contains("eddy viscosity: drive"));
    let mut lumped = case.clone();
    lumped.solver.fidelity = Fidelity::Lumped;
    let l = run(&lumped, &RunHooks::default())
        .expect("lumped")
        .result
        .metrics;
    let values = |k: usize| -> Vec<f64> {
        study.metrics[k]
            .values
            .iter()
            .map(|v| v.expect("value"))
            .collect()
    };
    let monotonic = |v: &[f64]| (v[2] - v[1]) * (v[1] - v[0]) > 0.0;
    let order = |k: usize| study.metrics[k].observed_order.expect("an observed order");
    for (k, name, least) in [
        (0, "exit speed", 1.0),
        (1, "peak cushion pressure", 0.25),
        (2, "lowest drive pressure", 0.5),
    ] {
        let v = values(k);
        assert!(monotonic(&v), "{name} not monotonic: {v:?}");
        assert!(
            order(k) >= least,
            "{name}'s observed order {} ({v:?})",
            order(k)
        );
    }
    let (exit, peak) = (values(0), values(1));
    let lumped_exit = l.uav_exit_speed.expect("lumped releases");
    for x in &exit {
        assert!(
            (x / lumped_exit - 1.0).abs() < 0.01,
            "exit {x} vs {lumped_exit}"
        );
    }
    for x in &peak {
        let lumped_peak = l.peak_cushion_pressure;
        assert!(
            (x / lumped_peak - 1.0).abs() < 0.03,
            "peak {x} vs {lumped_peak}"
        );
    }
    // The noise floor (`catapult converge`'s time-step check: the finest grid again at
    // half the Courant number) is well below the refinement differences of the exit
    // speed and the peak, so they keep their order: the floor does not hide a grid
    // dependence.
    let differences: Vec<f64> = [0, 1]
        .iter()
        .map(|&k| {
            let v = values(k);
            (v[2] - v[1]).abs().min((v[1] - v[0]).abs())
        })
        .collect();
    let mut study = study;
    let check = catapult::solver::converge::time_step_check(&case, &grids[2], &RunHooks::default())
        .expect("time-step check");
    study.apply_time_step_check(check);
    println!("{}", study.table());
    for (m, smaller) in study.metrics.iter().zip(differences) {
        let floor = m.noise_floor.expect("a noise floor");
        assert!(
            floor > 0.0 && floor < 0.5 * smaller,
            "{}: floor {floor} against the smaller refinement difference {smaller}",
            m.metric
        );
        assert_eq!(m.behaviour, Behaviour::Monotonic, "{}", m.metric);
    }
}
