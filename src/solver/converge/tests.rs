//! The convergence analysis on hand-made sequences: orders, Richardson values, GCIs and
//! the noise floor.

use super::*;

/// φ(h) = φ₀ + C h^p on h = 4, 2, 1 (coarsest first): the analysis must recover p,
/// φ₀, and GCIs equal to Fs |φ_k − φ₀|/|φ_k| on the finer grids (the Richardson
/// error of a sequence that is exactly in its asymptotic range).
#[test]
fn manufactured_power_law_sequence() {
    for (phi0, c, p) in [(48.0, -0.7, 1.0), (2.5e6, 3.0e5, 2.0), (1.0, 0.01, 1.5)] {
        let h = [8.0, 4.0, 2.0, 1.0];
        let values: Vec<Option<f64>> = h.iter().map(|h: &f64| Some(phi0 + c * h.powf(p))).collect();
        let m = analyse("x", &values, 2.0);
        assert_eq!(m.behaviour, Behaviour::Monotonic);
        let order = m.observed_order.expect("order");
        assert!((order - p).abs() < 1e-9, "p {order} vs {p}");
        for t in &m.triplet_orders {
            assert!((t.expect("triplet order") - p).abs() < 1e-9);
        }
        let ext = m.richardson.expect("richardson");
        assert!((ext - phi0).abs() < 1e-9 * phi0.abs(), "{ext} vs {phi0}");
        let ratio = m.ratio.expect("ratio");
        assert!((ratio - 2f64.powf(-p)).abs() < 1e-9);
        for (k, value) in values.iter().enumerate().skip(1) {
            let f = value.expect("value");
            let exact = SAFETY_FACTOR * ((f - phi0) / f).abs();
            let gci = m.gci[k].expect("gci");
            assert!(
                (gci - exact).abs() < 1e-9 * exact,
                "grid {k}: {gci} vs {exact}"
            );
        }
        // Coarsest grid: Roache's coarse-grid index Fs |ε| r^p/(r^p − 1), ε relative
        // to the finer grid of the pair.
        let (f0, f1) = (values[0].expect("v"), values[1].expect("v"));
        let rp = 2f64.powf(p);
        let coarse = SAFETY_FACTOR * ((f0 - f1) / f1).abs() * rp / (rp - 1.0);
        assert!((m.gci[0].expect("gci") - coarse).abs() < 1e-12);
        // Which is Fs |φ_coarse − φ₀| / |φ_fine|.
        assert!((coarse - SAFETY_FACTOR * ((f0 - phi0) / f1).abs()).abs() < 1e-9 * coarse);
    }
}

/// A triplet worked by hand: 10.0, 10.4, 11.2 (fine to coarse), r = 2 → ε₂₁ = 0.4,
/// ε₃₂ = 0.8, R = 0.5, p = 1, φ_ext = 9.6, GCI_fine = 1.25 · 0.04 / 1 = 5%, the medium
/// grid's 1.25 · 0.8/10.4.
#[test]
fn hand_checked_triplet() {
    let m = analyse("x", &[Some(11.2), Some(10.4), Some(10.0)], 2.0);
    assert!((m.observed_order.expect("p") - 1.0).abs() < 1e-12);
    assert!((m.richardson.expect("ext") - 9.6).abs() < 1e-12);
    assert!((m.gci[2].expect("gci") - 0.05).abs() < 1e-12);
    assert!((m.gci[1].expect("gci") - 1.25 * 0.8 / 10.4).abs() < 1e-12);
    assert!((m.ratio.expect("R") - 0.5).abs() < 1e-12);
}

#[test]
fn oscillatory_divergent_exact_and_missing() {
    let osc = analyse("x", &[Some(1.0), Some(2.0), Some(1.5)], 2.0);
    assert_eq!(osc.behaviour, Behaviour::Oscillatory);
    assert!(osc.ratio.expect("R") < 0.0);
    let div = analyse("x", &[Some(1.0), Some(1.1), Some(1.3)], 2.0);
    assert_eq!(div.behaviour, Behaviour::Divergent);
    assert!(div.observed_order.expect("p") < 0.0);
    assert_eq!(div.richardson, None);
    assert!(div.gci.iter().all(Option::is_none));
    let exact = analyse("x", &[Some(0.0), Some(0.0), Some(0.0)], 2.0);
    assert_eq!(exact.behaviour, Behaviour::Exact);
    assert_eq!(exact.richardson, Some(0.0));
    // Zero but for round-off on one grid (a damper touching its cover at rest): zero on
    // every grid, not a divergent sequence; a small but real value still converges.
    let touch = analyse("impact_speed", &[Some(0.0), Some(0.0), Some(8.6e-18)], 2.0);
    assert_eq!(touch.behaviour, Behaviour::Exact);
    assert_eq!(touch.gci, vec![Some(0.0); 3]);
    let small = analyse("x", &[Some(1.0e-3), Some(1.2e-3), Some(1.25e-3)], 2.0);
    assert_eq!(small.behaviour, Behaviour::Monotonic);
    let missing = analyse("x", &[Some(1.0), None, Some(1.5)], 2.0);
    assert_eq!(missing.behaviour, Behaviour::Undefined);
    assert_eq!(missing.richardson, None);
}

/// The noise floor: refinement differences of 12 and 19 (Pa) under a floor of 33
/// (twice a measured 16.4 Pa change from halving the Courant number; issue 14's
/// lowest drive pressure, docs/validation-axisymmetric.md) make the metric
/// grid-independent within max(spread 31, floor 33)/327 310 ≈ 0.01%, with no
/// order, Richardson value or GCI; the same differences above a floor of 10 keep
/// their analysis; a floor never touches an exact or an incomplete sequence.
#[test]
fn differences_within_the_noise_floor_are_grid_independent() {
    let values = [Some(327_279.0), Some(327_291.0), Some(327_310.0)];
    let m = analyse_with_floor("p", &values, 2.0, Some(33.0), "the paper grid");
    assert_eq!(m.behaviour, Behaviour::GridIndependent);
    let g = m.grid_independent.as_ref().expect("grid independence");
    assert!((g.spread - 31.0).abs() < 1e-9);
    assert!((g.within - 33.0 / 327_310.0).abs() < 1e-15);
    assert!(g.reason.contains("the paper grid"), "{}", g.reason);
    assert_eq!(m.richardson, None);
    assert!(m.gci.iter().all(Option::is_none));
    assert_eq!(m.noise_floor, Some(33.0));
    // Its order is kept for the record: the differences grow (R = 19/12 > 1).
    assert!(m.observed_order.expect("p") < 0.0);

    let above = analyse_with_floor("p", &values, 2.0, Some(10.0), "x");
    assert_eq!(
        above,
        MetricConvergence {
            noise_floor: Some(10.0),
            ..analyse("p", &values, 2.0)
        }
    );
    assert_eq!(above.behaviour, Behaviour::Divergent);

    let exact = analyse_with_floor("p", &[Some(1.0); 3], 2.0, Some(1.0), "x");
    assert_eq!(exact.behaviour, Behaviour::Exact);
    let missing = analyse_with_floor("p", &[Some(1.0), None, Some(1.0)], 2.0, Some(1.0), "x");
    assert_eq!(missing.behaviour, Behaviour::Undefined);
}

/// `apply_time_step_check` takes the floor from the study's own run on the checked
/// grid: twice |φ(ν) − φ(ν/2)|, per metric.
#[test]
fn time_step_check_sets_each_metrics_floor() {
    let grid = |k: usize| Grid {
        cells_radial: 10 << k,
        cell_size: 0.02 / f64::from(1u32 << k),
        refinement: 0.5 * f64::from(1u32 << k),
    };
    let run = |k: usize, exit: f64, drive: f64| {
        let metrics = Metrics {
            uav_exit_speed: Some(exit),
            min_drive_pressure_after_switch: Some(drive),
            ..Default::default()
        };
        GridRun {
            grid: grid(k),
            metrics,
            steps: 0,
            cell_updates: 0,
            wall_time_s: 0.0,
        }
    };
    let runs = vec![
        run(0, 45.7020, 160_520.0),
        run(1, 45.7146, 160_515.0),
        run(2, 45.7185, 160_505.0),
    ];
    let names = ["uav_exit_speed", "min_drive_pressure_after_switch"];
    let mut study = analyse_runs("fast valves".into(), runs, &names);
    assert_eq!(
        check_grid(&study.runs.iter().map(|r| r.grid).collect::<Vec<_>>()),
        Some(grid(1))
    );
    study.apply_time_step_check(TimeStepCheck {
        cfl: 0.8,
        run: run(1, 45.7140, 160_523.6),
    });
    let (exit, drive) = (&study.metrics[0], &study.metrics[1]);
    assert!((exit.noise_floor.expect("floor") - 2.0 * 0.0006).abs() < 1e-9);
    assert_eq!(exit.behaviour, Behaviour::Monotonic);
    assert!(exit.gci[1].is_some());
    assert!((drive.noise_floor.expect("floor") - 17.2).abs() < 1e-6);
    assert_eq!(drive.behaviour, Behaviour::GridIndependent);
    assert!(study.table().contains("grid-independent within"));
    let json = serde_json::to_value(&study).expect("json");
    assert_eq!(json["metrics"][1]["behaviour"], "grid_independent");
    assert!(json["time_step_check"]["run"]["grid"]["cells_radial"] == 20);
}

#[test]
fn grids_refine_both_directions_and_name_the_field() {
    let case = Case::reference();
    let g = grids(&case, 3, 1).expect("grids");
    let cells: Vec<usize> = g.iter().map(|g| g.cells_radial).collect();
    assert_eq!(cells, [10, 20, 40]);
    assert!((g[0].cell_size - 0.02).abs() < 1e-15);
    assert!((g[2].cell_size - 0.005).abs() < 1e-15);
    let err = grids(&case, 5, 1).expect_err("20 cells cannot be halved 3 times");
    assert!(err.to_string().starts_with("solver.cells_radial:"), "{err}");
    let err = grids(&case, 2, 0).expect_err("two grids");
    assert!(err.to_string().starts_with("grids:"), "{err}");
}
