//! The field (lock-step) path of the shared driver, exercised with the simplest field
//! model there is: each chamber one uniform cell, advanced explicitly with the deliveries
//! the driver hands it. Its results must converge to the lumped model's (the ODE with the
//! chambers inside), which checks the driver's freezing, deliveries, events and frames
//! independently of the axisymmetric grid.

use catapult::case::{Case, DriveSide};
use catapult::solver::chambers::{
    ChamberTotals, ChambersView, FieldChambers, GasState, PistonMotion, PortDeliveries,
};
use catapult::solver::driver::{simulate, Chambers};
use catapult::solver::{ChamberField, FieldFrame, SolverError};

struct Cell {
    mass: f64,
    energy: f64,
}

struct UniformChambers {
    drive: Cell,
    cushion: Cell,
    x: f64,
    dt: f64,
    cv: f64,
    r: f64,
    dead: (f64, f64),
    areas: (f64, f64),
    stroke: f64,
}

impl UniformChambers {
    fn new(case: &Case, dt: f64) -> Self {
        let cyl = &case.cylinder;
        let full = std::f64::consts::PI * cyl.bore * cyl.bore / 4.0;
        let annulus = full - std::f64::consts::PI * cyl.rod_diameter * cyl.rod_diameter / 4.0;
        let areas = match cyl.drive_side {
            DriveSide::Rod => (annulus, full),
            DriveSide::Cap => (full, annulus),
        };
        let r = case.gas.gas_constant;
        let cv = r / (case.gas.gamma - 1.0);
        let cell = |p: f64, t: f64, v: f64| {
            let m = p * v / (r * t);
            Cell {
                mass: m,
                energy: m * cv * t,
            }
        };
        let i = &case.initial;
        UniformChambers {
            drive: cell(
                i.drive_pressure.unwrap(),
                i.drive_temperature.unwrap(),
                cyl.dead_volume_drive,
            ),
            cushion: cell(
                i.cushion_pressure.unwrap(),
                i.cushion_temperature.unwrap(),
                cyl.dead_volume_cushion + areas.1 * cyl.stroke,
            ),
            x: 0.0,
            dt,
            cv,
            r,
            dead: (cyl.dead_volume_drive, cyl.dead_volume_cushion),
            areas,
            stroke: cyl.stroke,
        }
    }

    fn volumes(&self, x: f64) -> (f64, f64) {
        (
            self.dead.0 + self.areas.0 * x,
            self.dead.1 + self.areas.1 * (self.stroke - x),
        )
    }

    fn state(&self, cell: &Cell, volume: f64) -> GasState {
        let t = cell.energy / (cell.mass * self.cv);
        GasState {
            p: cell.mass * self.r * t / volume,
            t,
        }
    }
}

impl FieldChambers for UniformChambers {
    fn max_dt(&self) -> f64 {
        self.dt
    }

    fn view(&self) -> ChambersView {
        let (vd, vc) = self.volumes(self.x);
        let d = self.state(&self.drive, vd);
        let c = self.state(&self.cushion, vc);
        ChambersView {
            drive_face: d.p,
            cushion_face: c.p,
            supply_port: d,
            rv1_port: d,
            rv2_port: c,
            drive_mean: d,
            cushion_mean: c,
            cushion_peak: c.p,
        }
    }

    fn advance(
        &mut self,
        t: f64,
        _dt: f64,
        piston: &PistonMotion,
        del: &PortDeliveries,
    ) -> Result<u64, SolverError> {
        let (vd0, vc0) = self.volumes(piston.x0);
        let (vd1, vc1) = self.volumes(piston.x1);
        let pd = self.state(&self.drive, vd0).p;
        let pc = self.state(&self.cushion, vc0).p;
        // Trapezoidal p dV with the end pressure from the adiabat of the start state.
        self.drive.mass += del.supply.mass + del.rv1.mass;
        self.drive.energy += del.supply.energy + del.rv1.energy - pd * (vd1 - vd0);
        self.cushion.mass += del.rv2.mass;
        self.cushion.energy += del.rv2.energy - pc * (vc1 - vc0);
        self.x = piston.x1;
        if self.drive.mass <= 0.0 || self.cushion.mass <= 0.0 || vc1 <= 0.0 {
            return Err(SolverError::NonPhysical {
                t,
                location: "uniform cell".into(),
                detail: "emptied".into(),
            });
        }
        Ok(2)
    }

    fn frame(&self, t: f64, x: f64) -> FieldFrame {
        let (vd, vc) = self.volumes(x);
        let field = |name: &str, s: GasState, z: [f64; 2]| ChamberField {
            chamber: name.into(),
            r_faces: vec![0.0, 0.16],
            z_faces: z.to_vec(),
            p: vec![s.p],
            rho: vec![s.p / (self.r * s.t)],
            temperature: vec![s.t],
            u_r: vec![0.0],
            u_z: vec![0.0],
        };
        FieldFrame {
            t,
            piston_position: x,
            drive: field("drive", self.state(&self.drive, vd), [0.0, x]),
            cushion: field("cushion", self.state(&self.cushion, vc), [x, self.stroke]),
        }
    }

    fn totals(&self) -> (ChamberTotals, ChamberTotals) {
        (
            ChamberTotals {
                mass: self.drive.mass,
                energy: self.drive.energy,
            },
            ChamberTotals {
                mass: self.cushion.mass,
                energy: self.cushion.energy,
            },
        )
    }
}

/// First-order splitting converges to the lumped ODE: at dt = 5e-6 s the exit speed is
/// within 0.2% and the release time within 0.2%; halving dt halves the error (order 1
/// ± 0.3).
#[test]
fn uniform_field_chambers_converge_to_the_lumped_model() {
    let case = Case::reference();
    let mut short = case.clone();
    short.solver.t_end = 0.405;
    let lumped = catapult::solver::run(&short, &Default::default())
        .unwrap()
        .result;
    let exit = lumped.metrics.uav_exit_speed.unwrap();
    let err = |dt: f64| {
        let field = Box::new(UniformChambers::new(&short, dt));
        let out = simulate(&short, Chambers::Field(field), &Default::default()).unwrap();
        let frames = out.frames.expect("field runs keep frames");
        assert!(frames.frames.len() >= 100, "{}", frames.frames.len());
        assert!(out.result.stats.cell_updates > 0);
        let m = out.result.metrics;
        assert!(
            (m.release_time.unwrap() / lumped.metrics.release_time.unwrap() - 1.0).abs() < 2e-3
        );
        assert!(m.mass_balance_error < 1e-9, "mass {}", m.mass_balance_error);
        (m.uav_exit_speed.unwrap() / exit - 1.0).abs()
    };
    let coarse = err(1e-5);
    let fine = err(5e-6);
    assert!(fine < 2e-3, "exit speed error {fine}");
    let order = (coarse / fine).log2();
    assert!(
        (0.7..1.3).contains(&order),
        "order {order} ({coarse:e} → {fine:e})"
    );
}
