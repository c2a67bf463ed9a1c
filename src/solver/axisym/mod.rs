//! The axisymmetric finite-volume gas model of the power cylinder (the paper's model,
//! `solver.fidelity = "axisymmetric"`): both chambers on (r, z) grids, Godunov (HLLC)
//! fluxes, MUSCL–Hancock at order 2, the piston a moving wall, the ports sources and
//! sinks on the covers, and an eddy viscosity ([`eddy`]; the paper's model has none).
//! The launcher (mechanics, valves, control, metrics) drives it through
//! [`FieldChambers`].
//!
//! Coordinates are the cylinder's: the piston is at z = x; the drive chamber spans
//! z ∈ [−V_d0/A_drive, x], the cushion z ∈ [x, stroke + V_c0/A_cush]. The rod is an
//! inner wall at r = d/2 in the chamber that holds it, otherwise r = 0 is the axis.

pub mod chamber;
pub mod eddy;
pub mod euler;
pub mod muscl;
pub mod ports;
pub mod sides;
pub mod team;

use crate::case::{Case, DriveSide};
use crate::solver::chambers::{
    ChamberTotals, ChambersView, FieldChambers, GasState, PistonMotion, PortDeliveries,
};
use crate::solver::{FieldFrame, FieldFrames, SolverError};
use chamber::{Chamber, ChamberGeometry, PistonEnd, Scheme};
use euler::{IdealGas, Primitive};
use ports::PortFootprint;

/// Both chambers of the cylinder and the ports on their covers.
#[derive(Debug, Clone)]
pub struct AxisymChambers {
    drive: Chamber,
    cushion: Chamber,
    supply: PortFootprint,
    rv1: PortFootprint,
    rv2: PortFootprint,
    /// Courant number (–).
    cfl: f64,
    /// Atmospheric pressure (Pa): where RV1 and RV2 vent (for their ports' side of
    /// the orifice law, [`Chamber::port_state`]).
    atmosphere: f64,
    /// The two threads the chambers share (see [`AxisymChambers::set_parallel`]).
    team: Option<std::sync::Arc<team::Team>>,
}

impl AxisymChambers {
    /// Build both chambers from a (validated, defaulted) case at x = 0.
    pub fn new(case: &Case) -> Result<Self, SolverError> {
        let gas = IdealGas {
            gamma: case.gas.gamma,
            gas_constant: case.gas.gas_constant,
        };
        let s = &case.solver;
        let scheme = Scheme {
            order: s.order,
            cell_size: s.cell_size,
            eddy_viscosity: 0.0,
        };
        let cyl = &case.cylinder;
        if cyl.heat_transfer_coefficient != 0.0 {
            return Err(SolverError::Unsupported(
                "cylinder.heat_transfer_coefficient: the axisymmetric chambers have adiabatic \
                 walls; set it to 0 or use fidelity `lumped`"
                    .into(),
            ));
        }
        for (field, volume) in [
            ("cylinder.dead_volume_drive", cyl.dead_volume_drive),
            ("cylinder.dead_volume_cushion", cyl.dead_volume_cushion),
        ] {
            if volume <= 0.0 {
                return Err(SolverError::Unsupported(format!(
                    "{field}: the axisymmetric model needs a positive dead volume (its gas \
                     column at the cover), got {volume}"
                )));
            }
        }
        let (bore_radius, rod_radius) = (0.5 * cyl.bore, 0.5 * cyl.rod_diameter);
        let (drive_inner, cushion_inner) = match cyl.drive_side {
            DriveSide::Rod => (rod_radius, 0.0),
            DriveSide::Cap => (0.0, rod_radius),
        };
        let area = |inner: f64| std::f64::consts::PI * (bore_radius.powi(2) - inner.powi(2));
        // `cells_radial` spans the bore radius, as in the paper's single grid with the rod
        // a wall inside it: the rod's chamber keeps the cells outside the rod, so both
        // chambers have about the same radial cell size. Rounded down, so grids that
        // double `cells_radial` double the rod chamber's count too (the reference
        // cylinder: 7, 14, 28 rings for 10, 20, 40; rounding to nearest gave 29 at 40).
        let radial_cells = |inner: f64| {
            ((s.cells_radial as f64 * (bore_radius - inner) / bore_radius).floor() as usize).max(1)
        };
        let env = &case.environment;
        let init = &case.initial;
        let state = |p: Option<f64>, t: Option<f64>| {
            let (p, t) = (p.unwrap_or(env.pressure), t.unwrap_or(env.temperature));
            Primitive {
                rho: p / (gas.gas_constant * t),
                u_z: 0.0,
                u_r: 0.0,
                p,
            }
        };
        let drive_geometry = ChamberGeometry {
            name: "drive",
            inner_radius: drive_inner,
            outer_radius: bore_radius,
            cells_radial: radial_cells(drive_inner),
            cover_z: -cyl.dead_volume_drive / area(drive_inner),
            piston_end: PistonEnd::High,
        };
        let cushion_geometry = ChamberGeometry {
            name: "cushion",
            inner_radius: cushion_inner,
            outer_radius: bore_radius,
            cells_radial: radial_cells(cushion_inner),
            cover_z: cyl.stroke + cyl.dead_volume_cushion / area(cushion_inner),
            piston_end: PistonEnd::Low,
        };
        let nu = eddy::eddy_viscosities(case);
        let drive = Chamber::new(
            gas,
            Scheme {
                eddy_viscosity: nu.drive,
                ..scheme
            },
            &drive_geometry,
            0.0,
            state(init.drive_pressure, init.drive_temperature),
        )?;
        let cushion = Chamber::new(
            gas,
            Scheme {
                eddy_viscosity: nu.cushion,
                ..scheme
            },
            &cushion_geometry,
            0.0,
            state(init.cushion_pressure, init.cushion_temperature),
        )?;
        let (g, r) = (gas.gamma, gas.gas_constant);
        let v = &case.valves;
        Ok(AxisymChambers {
            supply: PortFootprint::of_valve(drive.r_faces(), &v.supply, g, r),
            rv1: PortFootprint::of_valve(drive.r_faces(), &v.rv1, g, r),
            rv2: PortFootprint::of_valve(cushion.r_faces(), &v.rv2, g, r),
            drive,
            cushion,
            cfl: s.cfl,
            atmosphere: env.pressure,
            team: None,
        })
    }

    /// Share each coupling step between this thread and a spinning helper
    /// ([`team::Team`]): the chamber with less work runs on the helper while this thread
    /// runs the other, whose sweeps' halves the helper takes once it is free. The
    /// results do not depend on it. For a single run on an idle machine: the helper
    /// keeps its core busy while the run lasts.
    pub fn set_parallel(&mut self, parallel: bool) {
        let team = if parallel {
            team::Team::new().map(std::sync::Arc::new)
        } else {
            None
        };
        self.drive.set_team(team.clone());
        self.cushion.set_team(team.clone());
        self.team = team;
    }

    /// The drive chamber.
    pub fn drive(&self) -> &Chamber {
        &self.drive
    }

    /// The cushion chamber.
    pub fn cushion(&self) -> &Chamber {
        &self.cushion
    }

    /// Total cells of both grids now.
    pub fn cells(&self) -> usize {
        self.drive.cells() + self.cushion.cells()
    }
}

/// The frames' header for a case (grid extents and arrangement).
pub fn frames_header(case: &Case) -> FieldFrames {
    let cyl = &case.cylinder;
    FieldFrames {
        bore_radius: 0.5 * cyl.bore,
        rod_radius: 0.5 * cyl.rod_diameter,
        stroke: cyl.stroke,
        drive_side: match cyl.drive_side {
            DriveSide::Rod => "rod",
            DriveSide::Cap => "cap",
        }
        .to_string(),
        frames: Vec::new(),
    }
}

fn mean(chamber: &Chamber) -> GasState {
    let (p, t) = chamber.mean_state();
    GasState { p, t }
}

/// Most substeps a chamber takes within one coupling step.
pub const MAX_SUBSTEPS: usize = 16;

/// Substeps of a chamber whose own Courant step is `own_dt` within a coupling step `dt`.
fn substeps(dt: f64, own_dt: f64) -> usize {
    ((dt / own_dt) * (1.0 - 1e-12))
        .ceil()
        .clamp(1.0, MAX_SUBSTEPS as f64) as usize
}

impl FieldChambers for AxisymChambers {
    /// The coupling step: the Courant step of the chamber with more cells, so the big
    /// chamber takes one substep and the small one subcycles (at most
    /// [`MAX_SUBSTEPS`]), within both chambers' coupling limits.
    fn max_dt(&self) -> f64 {
        let (drive, cushion) = (self.drive.cfl_dt(self.cfl), self.cushion.cfl_dt(self.cfl));
        let lead = if self.drive.cells() >= self.cushion.cells() {
            drive
        } else {
            cushion
        };
        lead.min(MAX_SUBSTEPS as f64 * drive.min(cushion))
            .min(self.drive.coupling_dt())
            .min(self.cushion.coupling_dt())
    }

    fn view(&self) -> ChambersView {
        ChambersView {
            drive_face: self.drive.piston_face_pressure(),
            cushion_face: self.cushion.piston_face_pressure(),
            supply_port: self.drive.port_state(&self.supply, f64::INFINITY),
            rv1_port: self.drive.port_state(&self.rv1, self.atmosphere),
            rv2_port: self.cushion.port_state(&self.rv2, self.atmosphere),
            drive_mean: mean(&self.drive),
            cushion_mean: mean(&self.cushion),
            cushion_peak: self.cushion.peak_pressure(),
        }
    }

    fn advance(
        &mut self,
        t: f64,
        dt: f64,
        piston: &PistonMotion,
        deliveries: &PortDeliveries,
    ) -> Result<u64, SolverError> {
        let drive_steps = substeps(dt, self.drive.cfl_dt(self.cfl));
        let cushion_steps = substeps(dt, self.cushion.cfl_dt(self.cfl));
        let AxisymChambers {
            drive,
            cushion,
            supply,
            rv1,
            rv2,
            team,
            ..
        } = self;
        let drive_ports = [(&*supply, &deliveries.supply), (&*rv1, &deliveries.rv1)];
        let cushion_ports = [(&*rv2, &deliveries.rv2)];
        let drive_work = drive.cells() * drive_steps;
        let cushion_work = cushion.cells() * cushion_steps;
        let mut drive_run = || drive.advance(t, dt, piston, &drive_ports, drive_steps);
        let mut cushion_run = || cushion.advance(t, dt, piston, &cushion_ports, cushion_steps);
        // Both chambers at once: the one with less work on the helper. The drive's error
        // comes first, as when they run in turn.
        let (drive_updates, cushion_updates) = match team.as_deref() {
            Some(team) if drive_work >= cushion_work => team.join(drive_run, cushion_run),
            Some(team) => {
                let (c, d) = team.join(cushion_run, drive_run);
                (d, c)
            }
            None => (drive_run(), cushion_run()),
        };
        Ok(drive_updates? + cushion_updates?)
    }

    fn close_step(&mut self, t: f64, work_length: f64, speed: f64) -> Result<bool, SolverError> {
        self.drive.close_piston_work(t, work_length, speed)?;
        self.cushion.close_piston_work(t, work_length, speed)?;
        Ok(true)
    }

    fn frame(&self, t: f64, piston_position: f64) -> FieldFrame {
        FieldFrame {
            t,
            piston_position,
            drive: self.drive.field(),
            cushion: self.cushion.field(),
        }
    }

    fn totals(&self) -> (ChamberTotals, ChamberTotals) {
        (self.drive.totals(), self.cushion.totals())
    }
}
