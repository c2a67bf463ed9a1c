//! Throughput of the axisymmetric gas model: million cell updates per second on the
//! paper's grid (20 radial × 155 axial cells of 10 mm, one chamber of the reference
//! cylinder with the rod inside), first and second order, one core; then the wall time
//! of the reference case at `fidelity = "axisymmetric"` through `solver::run`.
//!
//! `cargo bench --bench axisym` (add `-- --quick` to skip the reference case, `-- --order 1`
//! for one order only, `-- --inviscid` for the reference case with `solver.eddy_viscosity`
//! 0 (the paper's inviscid model), `-- --serial` or `-- --parallel` for the reference case on one core
//! or split across two threads only).

use catapult::case::{Case, Fidelity};
use catapult::solver::axisym::chamber::{Chamber, ChamberGeometry, PistonEnd, Scheme};
use catapult::solver::axisym::euler::{IdealGas, Primitive};
use catapult::solver::{run, RunHooks};
use std::time::Instant;

fn paper_chamber(order: u8) -> Chamber {
    let geometry = ChamberGeometry {
        name: "drive",
        inner_radius: 0.045,
        outer_radius: 0.16,
        cells_radial: 20,
        cover_z: 0.0,
        piston_end: PistonEnd::High,
    };
    let gas = IdealGas {
        gamma: 1.4,
        gas_constant: 287.05,
    };
    let scheme = Scheme {
        order,
        cell_size: 0.01,
        eddy_viscosity: 0.0,
    };
    let rest = Primitive {
        rho: 1.2,
        u_z: 0.0,
        u_r: 0.0,
        p: 1e5,
    };
    let mut chamber = Chamber::new(gas, scheme, &geometry, 1.55, rest).expect("chamber");
    // A pressure pulse near the cover, off-axis, so every face carries real flux.
    chamber
        .fill(|z, r| {
            let bump = (-((z - 0.3).powi(2) + (r - 0.1).powi(2)) / 0.002).exp();
            Primitive {
                rho: 1.2 * (1.0 + bump),
                u_z: 0.0,
                u_r: 0.0,
                p: 1e5 * (1.0 + 4.0 * bump),
            }
        })
        .expect("fill");
    chamber
}

/// CPU time of this process so far (s), from /proc/self/stat (Linux; `None`
/// elsewhere), so a rate is per core even when other jobs share the machine.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Million cell updates per second of wall time and of CPU time over `steps` steps
/// of a moving piston.
fn cell_rate(order: u8, steps: usize) -> (f64, Option<f64>) {
    let mut chamber = paper_chamber(order);
    let speed = 5.0;
    let (mut t, mut z) = (0.0, 1.55);
    let mut updates = 0u64;
    let started = Instant::now();
    let cpu0 = cpu_seconds();
    for _ in 0..steps {
        let dt = chamber.max_dt(0.8);
        z += speed * dt;
        updates += chamber.cells() as u64;
        chamber.transport(t, dt, z, speed).expect("step");
        chamber.finish(t + dt, speed).expect("step");
        t += dt;
    }
    let wall = started.elapsed().as_secs_f64();
    let cpu = cpu_seconds().zip(cpu0).map(|(c1, c0)| c1 - c0);
    let mega = updates as f64 / 1e6;
    (mega / wall, cpu.filter(|&c| c > 0.0).map(|c| mega / c))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    // `--order N` measures one order only.
    let orders: Vec<u8> = match args.iter().position(|a| a == "--order") {
        Some(i) => args
            .get(i + 1)
            .and_then(|o| o.parse().ok())
            .into_iter()
            .collect(),
        None => vec![1, 2],
    };
    println!("paper grid: 20 × 155 cells of 10 mm, one core");
    for &order in &orders {
        let _ = cell_rate(order, 50); // warm-up
        let (wall, cpu) = cell_rate(order, 2000);
        let cpu = cpu.map_or("n/a".to_string(), |c| format!("{c:.2}"));
        println!("order {order}: {wall:.2} M cell updates/s (wall), {cpu} M/s per CPU second");
    }
    if quick {
        return;
    }
    // `--serial` or `--parallel` measures the reference case one way only.
    let modes: Vec<bool> = if args.iter().any(|a| a == "--serial") {
        vec![false]
    } else if args.iter().any(|a| a == "--parallel") {
        vec![true]
    } else {
        vec![false, true]
    };
    for &order in &orders {
        for &parallel in &modes {
            let mut case = Case::reference();
            case.solver.fidelity = Fidelity::Axisymmetric;
            case.solver.order = order;
            let inviscid = args.iter().any(|a| a == "--inviscid");
            if inviscid {
                case.solver.eddy_viscosity = Some(0.0);
            }
            let hooks = RunHooks {
                parallel,
                ..Default::default()
            };
            let cpu0 = cpu_seconds();
            let out = match run(&case, &hooks) {
                Ok(out) => out,
                Err(e) => {
                    println!("reference case, order {order}: failed: {e}");
                    continue;
                }
            };
            let cpu = cpu_seconds().zip(cpu0).map_or(f64::NAN, |(c1, c0)| c1 - c0);
            let s = &out.result.stats;
            let m = &out.result.metrics;
            let threads = if parallel { "2 threads" } else { "one core" };
            let model = if inviscid { ", inviscid" } else { "" };
            println!(
                "reference case (axisymmetric, order {order}{model}, {threads}): wall {:.2} s (CPU {cpu:.2} s), {} steps, {:.3e} cell updates, {:.2} M cell updates/s; exit speed {:.3} m/s, peak cushion {:.3} bar",
                s.wall_time_s,
                s.steps,
                s.cell_updates as f64,
                s.cell_updates as f64 / s.wall_time_s / 1e6,
                m.uav_exit_speed.unwrap_or(f64::NAN),
                m.peak_cushion_pressure / 1e5
            );
        }
    }
}
