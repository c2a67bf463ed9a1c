//! Conservation and well-balancing of the axisymmetric chambers, through the
//! `FieldChambers` contract the launcher drives.

use catapult::case::Case;
use catapult::solver::axisym::chamber::{Chamber, ChamberGeometry, PistonEnd, Scheme};
use catapult::solver::axisym::euler::{IdealGas, Primitive};
use catapult::solver::axisym::AxisymChambers;
use catapult::solver::chambers::{Delivery, FieldChambers, PistonMotion, PortDeliveries};
use catapult::solver::SolverError;
use std::f64::consts::PI;

fn reference(order: u8) -> Case {
    let mut case = Case::reference();
    case.solver.order = order;
    case
}

/// A uniform gas at rest in an annulus (rod wall inside) and in a disc (axis inside)
/// stays uniform and at rest: the geometric source p·∂A/∂r balances the radial
/// pressure fluxes exactly. Source: the steady solution of the Euler equations;
/// tolerance round-off (1e-12 relative in p and ρ, 1e-9 m/s in velocity) after
/// 500 steps.
#[test]
fn uniform_state_stays_uniform_with_the_axisymmetric_source() {
    let gas = IdealGas {
        gamma: 1.4,
        gas_constant: 287.05,
    };
    let state = Primitive {
        rho: 5.9,
        u_z: 0.0,
        u_r: 0.0,
        p: 5e5,
    };
    for (inner, order) in [(0.045, 1u8), (0.045, 2), (0.0, 1), (0.0, 2)] {
        let geometry = ChamberGeometry {
            name: "drive",
            inner_radius: inner,
            outer_radius: 0.16,
            cells_radial: 20,
            cover_z: 0.0,
            piston_end: PistonEnd::High,
        };
        let scheme = Scheme {
            order,
            cell_size: 0.01,
            eddy_viscosity: 0.0,
        };
        let mut chamber = Chamber::new(gas, scheme, &geometry, 0.3, state).unwrap();
        let mut t = 0.0;
        for _ in 0..500 {
            let dt = chamber.max_dt(0.8);
            chamber.transport(t, dt, 0.3, 0.0).unwrap();
            chamber.finish(t + dt, 0.0).unwrap();
            t += dt;
        }
        for iz in 0..chamber.cells_axial() {
            for ir in 0..chamber.cells_radial() {
                let w = chamber.primitive(iz, ir);
                assert!(
                    (w.p / state.p - 1.0).abs() < 1e-12,
                    "p {w:?} at ({iz},{ir})"
                );
                assert!((w.rho / state.rho - 1.0).abs() < 1e-12, "ρ {w:?}");
                assert!(w.u_r.abs() < 1e-9 && w.u_z.abs() < 1e-9, "u {w:?}");
            }
        }
    }
}

/// With all ports closed, the piston pushed out 0.5 m (drive grows through several
/// remaps, cushion shrinks) and pulled back, each chamber keeps its mass to round-off,
/// and the gas energy changes only by the piston work the launcher computes from the
/// view's face pressures: E(t) + Σ (p_d A_d − p_c A_c)(x₁ − x₀) = E(0). Source:
/// conservation of mass and energy of the closed cylinder; tolerance 1e-12 relative.
#[test]
fn closed_ports_conserve_mass_and_energy_while_the_piston_moves() {
    for order in [1u8, 2] {
        let case = reference(order);
        let mut chambers = AxisymChambers::new(&case).unwrap();
        let (d0, c0) = chambers.totals();
        let bore = case.cylinder.bore;
        let rod = case.cylinder.rod_diameter;
        let a_drive = PI / 4.0 * (bore * bore - rod * rod);
        let a_cush = PI / 4.0 * bore * bore;
        let position = |t: f64| 0.25 * (1.0 - (2.0 * PI * t / 0.04).cos());
        let speed = |t: f64| 0.25 * 2.0 * PI / 0.04 * (2.0 * PI * t / 0.04).sin();
        let (mut t, mut work, mut peak_work) = (0.0, 0.0, 0.0f64);
        let (mut remaps, mut cells) = (0, chambers.cells());
        while t < 0.04 {
            let dt = chambers.max_dt().min(0.04 - t);
            let view = chambers.view();
            let motion = PistonMotion {
                x0: position(t),
                x1: position(t + dt),
                v0: speed(t),
                v1: speed(t + dt),
            };
            work +=
                (view.drive_face * a_drive - view.cushion_face * a_cush) * (motion.x1 - motion.x0);
            peak_work = peak_work.max(work.abs());
            chambers
                .advance(t, dt, &motion, &PortDeliveries::default())
                .unwrap();
            if chambers.cells() != cells {
                remaps += 1;
                cells = chambers.cells();
            }
            t += dt;
        }
        let (d1, c1) = chambers.totals();
        assert!(remaps >= 4, "the test must cross remaps, saw {remaps}");
        assert!((d1.mass / d0.mass - 1.0).abs() < 1e-12, "drive mass");
        assert!((c1.mass / c0.mass - 1.0).abs() < 1e-12, "cushion mass");
        let e0 = d0.energy + c0.energy;
        let closure = (d1.energy + c1.energy + work - e0) / e0;
        println!("order {order}: remaps {remaps}, peak work {peak_work:.1} J of {e0:.1} J, closure {closure:.2e}");
        assert!(closure.abs() < 1e-12, "energy closure {closure}");
        assert!(
            peak_work > 1e-3 * e0,
            "the piston must do real work: {peak_work} J"
        );
    }
}

/// Port deliveries add exactly their mass and energy to the chamber.
/// Source: the contract (chambers.rs); tolerance round-off.
#[test]
fn deliveries_add_their_mass_and_energy() {
    let case = reference(2);
    let mut chambers = AxisymChambers::new(&case).unwrap();
    let (d0, c0) = chambers.totals();
    let dt = chambers.max_dt();
    let deliveries = PortDeliveries {
        supply: Delivery {
            mass: 1e-4,
            energy: 1e-4 * 1004.5 * 293.15,
        },
        rv1: Delivery::default(),
        rv2: Delivery {
            mass: -2e-5,
            energy: -2e-5 * 1004.5 * 293.15,
        },
    };
    let still = PistonMotion::default();
    chambers.advance(0.0, dt, &still, &deliveries).unwrap();
    let (d1, c1) = chambers.totals();
    assert!(((d1.mass - d0.mass) / 1e-4 - 1.0).abs() < 1e-9);
    assert!(((c1.mass - c0.mass) / -2e-5 - 1.0).abs() < 1e-9);
    assert!(((d1.energy - d0.energy) / deliveries.supply.energy - 1.0).abs() < 1e-9);
    assert!(((c1.energy - c0.energy) / deliveries.rv2.energy - 1.0).abs() < 1e-9);
    // The inflow pressurises the gas the port reads: its approach region (1.5 port
    // diameters deep and wide) spans the whole 20 mm drive chamber at x = 0, so the
    // port's static state is the chamber's mean.
    let view = chambers.view();
    let initial = case.environment.pressure;
    assert!(view.supply_port.p > initial * (1.0 + 1e-6));
    assert!((view.supply_port.p / view.drive_mean.p - 1.0).abs() < 1e-3);
}

/// A cell driven non-physical fails the step with where and when, never NaN.
#[test]
fn a_non_physical_cell_fails_with_its_location() {
    let case = reference(1);
    let mut chambers = AxisymChambers::new(&case).unwrap();
    let (_, cushion) = chambers.totals();
    let drain = PortDeliveries {
        rv2: Delivery {
            mass: -0.5 * cushion.mass,
            energy: -0.9 * cushion.energy,
        },
        ..Default::default()
    };
    let err = chambers
        .advance(0.125, 1e-6, &PistonMotion::default(), &drain)
        .unwrap_err();
    match err {
        SolverError::NonPhysical { t, location, .. } => {
            assert!((t - (0.125 + 1e-6)).abs() < 1e-12);
            assert!(location.starts_with("cushion cell ("), "{location}");
        }
        other => panic!("expected NonPhysical, got {other:?}"),
    }
}

/// What the axisymmetric chambers cannot model is refused with the field named.
#[test]
fn unsupported_inputs_name_the_field() {
    let mut case = reference(1);
    case.cylinder.dead_volume_cushion = 0.0;
    let err = AxisymChambers::new(&case).unwrap_err();
    assert!(
        err.to_string().contains("cylinder.dead_volume_cushion"),
        "{err}"
    );
    let mut case = reference(1);
    case.cylinder.heat_transfer_coefficient = 50.0;
    let err = AxisymChambers::new(&case).unwrap_err();
    assert!(
        err.to_string()
            .contains("cylinder.heat_transfer_coefficient"),
        "{err}"
    );
}

/// Splitting the sweeps' rows across two threads (`RunHooks::parallel`) changes nothing:
/// every metric, the step and cell-update counts and every frame are identical to the
/// one-thread run, at both orders, on a grid big enough to split (10 × 140 cells in the
/// cushion). Source: the split does the same arithmetic per row; tolerance exact.
#[test]
fn a_run_split_across_two_threads_is_identical() {
    for order in [1u8, 2] {
        let mut case = reference(order);
        case.solver.fidelity = catapult::case::Fidelity::Axisymmetric;
        case.solver.cells_radial = 10;
        case.solver.t_end = 0.03;
        case.solver.frames = 5;
        let serial = catapult::solver::run(&case, &Default::default()).unwrap();
        let hooks = catapult::solver::RunHooks {
            parallel: true,
            ..Default::default()
        };
        let split = catapult::solver::run(&case, &hooks).unwrap();
        assert_eq!(split.result.metrics, serial.result.metrics, "order {order}");
        assert_eq!(split.result.stats.steps, serial.result.stats.steps);
        assert_eq!(
            split.result.stats.cell_updates,
            serial.result.stats.cell_updates
        );
        assert_eq!(split.frames, serial.frames, "order {order}");
        assert_eq!(split.series, serial.series, "order {order}");
    }
}
