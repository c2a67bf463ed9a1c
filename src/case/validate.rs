//! Field-by-field validation of a case: every offending value is reported with its path.

use super::RunBudget;
use super::{Case, DriveSide, Fidelity, Gas, Rv2Reopen, Valve};
use serde::{Deserialize, Serialize};
use std::fmt;

/// One rejected field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldError {
    /// Dot path of the field (`valves.rv1.diameter`); empty for the document itself.
    pub path: String,
    /// Why it was rejected.
    pub message: String,
}

/// All the rejected fields of one document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationErrors(pub Vec<FieldError>);

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            if e.path.is_empty() {
                write!(f, "{}", e.message)?;
            } else {
                write!(f, "{}: {}", e.path, e.message)?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for ValidationErrors {}

/// The work one case may ask for. Service configuration; the CLI uses the defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    /// Longest simulated time (s).
    pub max_t_end: f64,
    /// Most field frames an axisymmetric run may keep.
    pub max_frames: usize,
    /// Most cell updates (cells × estimated steps) an axisymmetric run may need.
    pub max_cell_updates: f64,
    /// Most axial + radial cells of one axisymmetric chamber grid.
    pub max_cells: usize,
    /// What one run may spend (checked here from estimates, enforced during the run).
    #[serde(default)]
    pub run: RunBudget,
}

/// Longest `name` of a case or a study (characters).
pub const MAX_NAME_CHARS: usize = 200;

impl Default for Budget {
    fn default() -> Self {
        Budget {
            max_t_end: 10.0,
            max_frames: 2000,
            max_cell_updates: 2e10,
            max_cells: 200_000,
            run: RunBudget::default(),
        }
    }
}

struct Checker {
    errors: Vec<FieldError>,
}

impl Checker {
    fn fail(&mut self, path: &str, message: impl Into<String>) {
        self.errors.push(FieldError {
            path: path.to_string(),
            message: message.into(),
        });
    }

    /// Finite; returns whether it is, so range checks do not pile up on a NaN.
    fn finite(&mut self, path: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(path, format!("must be a finite number, got {v}"));
            false
        }
    }

    fn positive(&mut self, path: &str, v: f64) {
        if self.finite(path, v) && v <= 0.0 {
            self.fail(path, format!("must be > 0, got {v}"));
        }
    }

    fn non_negative(&mut self, path: &str, v: f64) {
        if self.finite(path, v) && v < 0.0 {
            self.fail(path, format!("must be ≥ 0, got {v}"));
        }
    }

    /// lo < v ≤ hi.
    fn half_open(&mut self, path: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(path, v) && !(v > lo && v <= hi) {
            self.fail(path, format!("must be in ({lo}, {hi}], got {v}"));
        }
    }

    fn opt_positive(&mut self, path: &str, v: Option<f64>) {
        if let Some(v) = v {
            self.positive(path, v);
        }
    }
}

impl Case {
    /// Check every field; `Err` lists each offending one with its path.
    pub fn validate(&self, budget: &Budget) -> Result<(), ValidationErrors> {
        let mut c = Checker { errors: Vec::new() };
        check_name(&mut c, "name", &self.name);
        let g = &self.gas;
        if c.finite("gas.gamma", g.gamma) && g.gamma <= 1.0 {
            c.fail("gas.gamma", format!("must be > 1, got {}", g.gamma));
        }
        c.positive("gas.gas_constant", g.gas_constant);
        c.positive("environment.pressure", self.environment.pressure);
        c.positive("environment.temperature", self.environment.temperature);

        let cyl = &self.cylinder;
        c.positive("cylinder.bore", cyl.bore);
        if c.finite("cylinder.rod_diameter", cyl.rod_diameter)
            && cyl.bore.is_finite()
            && !(cyl.rod_diameter >= 0.0 && cyl.rod_diameter < cyl.bore)
        {
            c.fail(
                "cylinder.rod_diameter",
                format!(
                    "must be in [0, bore = {}), got {}",
                    cyl.bore, cyl.rod_diameter
                ),
            );
        }
        c.positive("cylinder.stroke", cyl.stroke);
        c.non_negative("cylinder.dead_volume_drive", cyl.dead_volume_drive);
        c.non_negative("cylinder.dead_volume_cushion", cyl.dead_volume_cushion);
        c.non_negative(
            "cylinder.heat_transfer_coefficient",
            cyl.heat_transfer_coefficient,
        );
        c.opt_positive("cylinder.wall_temperature", cyl.wall_temperature);

        let i = &self.initial;
        c.opt_positive("initial.drive_pressure", i.drive_pressure);
        c.opt_positive("initial.drive_temperature", i.drive_temperature);
        c.opt_positive("initial.cushion_pressure", i.cushion_pressure);
        c.opt_positive("initial.cushion_temperature", i.cushion_temperature);

        c.positive("receiver.volume", self.receiver.volume);
        c.positive("receiver.pressure", self.receiver.pressure);
        c.opt_positive("receiver.temperature", self.receiver.temperature);

        self.validate_mechanics(&mut c);
        let bore_radius = cyl.bore / 2.0;
        let rod_radius = cyl.rod_diameter / 2.0;
        // The supply and RV1 are on the drive chamber's cover, RV2 on the cushion's.
        let (drive_inner, cushion_inner) = match cyl.drive_side {
            DriveSide::Rod => (rod_radius, 0.0),
            DriveSide::Cap => (0.0, rod_radius),
        };
        for (path, valve, inner) in [
            ("valves.supply", &self.valves.supply, drive_inner),
            ("valves.rv1", &self.valves.rv1, drive_inner),
            ("valves.rv2", &self.valves.rv2, cushion_inner),
        ] {
            validate_valve(&mut c, path, valve, inner, bore_radius);
            validate_valve_size(&mut c, path, valve, &self.gas, inner, bore_radius);
        }
        self.validate_control(&mut c);

        c.positive("limits.impact_speed", self.limits.impact_speed);
        c.non_negative("limits.bounce_back", self.limits.bounce_back);
        c.opt_positive("limits.max_pressure", self.limits.max_pressure);

        self.validate_solver(&mut c, budget);

        if c.errors.is_empty() {
            Ok(())
        } else {
            Err(ValidationErrors(c.errors))
        }
    }

    fn validate_mechanics(&self, c: &mut Checker) {
        let m = &self.mechanics;
        c.positive("mechanics.tackle_ratio", m.tackle_ratio);
        c.half_open("mechanics.tackle_efficiency", m.tackle_efficiency, 0.0, 1.0);
        c.positive("mechanics.piston_mass", m.piston_mass);
        c.non_negative("mechanics.cart_mass", m.cart_mass);
        c.non_negative("mechanics.uav_mass", m.uav_mass);
        let travel = self.cart_travel();
        if c.finite("mechanics.guide_length", m.guide_length) {
            if m.guide_length <= 0.0 {
                c.fail("mechanics.guide_length", "must be > 0");
            } else if travel.is_finite() && m.guide_length >= travel {
                c.fail(
                    "mechanics.guide_length",
                    format!(
                        "must be below the cart travel n·stroke = {travel:.4} m, got {}",
                        m.guide_length
                    ),
                );
            }
        }
        if c.finite("mechanics.rail_angle_deg", m.rail_angle_deg) && m.rail_angle_deg.abs() >= 90.0
        {
            c.fail("mechanics.rail_angle_deg", "must be in (-90, 90) degrees");
        }
        c.non_negative("mechanics.rail_friction", m.rail_friction);
        c.non_negative("mechanics.seal_friction", m.seal_friction);
        c.positive("mechanics.friction_velocity", m.friction_velocity);
        c.non_negative("mechanics.viscous_friction", m.viscous_friction);
        c.non_negative("mechanics.end_stop.stiffness", m.end_stop.stiffness);
        c.non_negative("mechanics.end_stop.damping", m.end_stop.damping);
    }

    fn validate_control(&self, c: &mut Checker) {
        let travel = self.cart_travel();
        let ctl = &self.control;
        let in_travel = |c: &mut Checker, path: &str, v: f64| {
            if c.finite(path, v) && travel.is_finite() && !(v > 0.0 && v < travel) {
                c.fail(
                    path,
                    format!("must be in (0, n·stroke = {travel:.4} m), got {v}"),
                );
            }
        };
        in_travel(c, "control.braking_length", ctl.braking_length);
        match ctl.rv2_reopen {
            Rv2Reopen::Delay { time } => c.non_negative("control.rv2_reopen.time", time),
            Rv2Reopen::Position { braking_length } => {
                in_travel(c, "control.rv2_reopen.braking_length", braking_length);
                if braking_length.is_finite() && braking_length >= ctl.braking_length {
                    c.fail(
                        "control.rv2_reopen.braking_length",
                        format!(
                            "must be below control.braking_length = {} (RV2 re-opens after the switch)",
                            ctl.braking_length
                        ),
                    );
                }
            }
            Rv2Reopen::Stop | Rv2Reopen::Never => {}
        }
        c.opt_positive("control.lock_release_pressure", ctl.lock_release_pressure);
    }

    fn validate_solver(&self, c: &mut Checker, budget: &Budget) {
        let s = &self.solver;
        if c.finite("solver.t_end", s.t_end) {
            if s.t_end <= 0.0 {
                c.fail("solver.t_end", format!("must be > 0, got {}", s.t_end));
            } else if s.t_end > budget.max_t_end {
                c.fail(
                    "solver.t_end",
                    format!(
                        "exceeds the budget: max_t_end = {} s, got {}",
                        budget.max_t_end, s.t_end
                    ),
                );
            }
        }
        if c.finite("solver.rtol", s.rtol) && !(s.rtol >= 1e-12 && s.rtol <= 1e-2) {
            c.fail(
                "solver.rtol",
                format!("must be in [1e-12, 1e-2], got {}", s.rtol),
            );
        }
        // Sampled rows: at most half the budget's rows (the events' rows get the rest).
        let rows = s.t_end / s.series_interval;
        let max_rows = budget.run.max_series_samples / 2;
        if c.finite("solver.series_interval", s.series_interval)
            && !(s.series_interval > 0.0 && rows.is_finite() && rows <= max_rows as f64)
        {
            c.fail(
                "solver.series_interval",
                format!(
                    "must be > 0 and give at most max_series_samples / 2 = {max_rows} sampled \
                     rows over t_end, got {rows:.3e}"
                ),
            );
        }
        if s.fidelity != Fidelity::Axisymmetric {
            return;
        }
        self.validate_axisymmetric(c);
        if s.cells_radial == 0 {
            c.fail("solver.cells_radial", "must be ≥ 1");
        }
        c.positive("solver.cell_size", s.cell_size);
        if c.finite("solver.cfl", s.cfl) && !(s.cfl > 0.0 && s.cfl <= 1.0) {
            c.fail("solver.cfl", format!("must be in (0, 1], got {}", s.cfl));
        }
        if let Some(nu) = s.eddy_viscosity {
            if c.finite("solver.eddy_viscosity", nu) && !(0.0..=MAX_EDDY_VISCOSITY).contains(&nu) {
                c.fail(
                    "solver.eddy_viscosity",
                    format!("must be in [0, {MAX_EDDY_VISCOSITY}] m²/s, got {nu}"),
                );
            }
        }
        if !(s.order == 1 || s.order == 2) {
            c.fail("solver.order", format!("must be 1 or 2, got {}", s.order));
        }
        if s.frames > budget.max_frames {
            c.fail(
                "solver.frames",
                format!(
                    "exceeds the budget: max_frames = {}, got {}",
                    budget.max_frames, s.frames
                ),
            );
        }
        let Some((cells, updates)) = self.estimated_work() else {
            // A non-finite estimate (e.g. cfl = 1e-300) is over budget, never skipped.
            // (Only when nothing else is wrong: a bad input field is the cause then.)
            if c.errors.is_empty() {
                c.fail(
                    "solver",
                    "the estimated work of this grid is not a finite number: over budget",
                );
            }
            return;
        };
        let steps = updates / cells;
        let frame_cells = cells * s.frames.max(1) as f64;
        let bytes = RunBudget::estimated_bytes(rows, frame_cells);
        {
            if cells > budget.max_cells as f64 {
                c.fail(
                    "solver.cell_size",
                    format!(
                        "grid too fine: about {cells:.0} cells exceeds the budget max_cells = {}",
                        budget.max_cells
                    ),
                );
            } else if updates > budget.max_cell_updates {
                c.fail(
                    "solver",
                    format!(
                        "estimated work of {updates:.3e} cell updates exceeds the budget max_cell_updates = {:.3e}",
                        budget.max_cell_updates
                    ),
                );
            } else if steps > budget.run.max_steps as f64 {
                c.fail(
                    "solver.cfl",
                    format!(
                        "about {steps:.3e} time steps exceeds the budget max_steps = {}",
                        budget.run.max_steps
                    ),
                );
            } else if frame_cells > budget.run.max_frame_cells as f64 {
                c.fail(
                    "solver.frames",
                    format!(
                        "{} frames of about {cells:.0} cells ({frame_cells:.3e} cells) exceed \
                         the budget max_frame_cells = {}",
                        s.frames, budget.run.max_frame_cells
                    ),
                );
            } else if bytes > budget.run.max_result_bytes as f64 {
                c.fail(
                    "solver.frames",
                    format!(
                        "the result would take about {bytes:.3e} bytes, more than the budget \
                         max_result_bytes = {}",
                        budget.run.max_result_bytes
                    ),
                );
            }
        }
    }

    /// What the axisymmetric model needs of the cylinder: a gas column at each cover
    /// (positive dead volumes) and adiabatic walls.
    fn validate_axisymmetric(&self, c: &mut Checker) {
        let cyl = &self.cylinder;
        for (path, volume) in [
            ("cylinder.dead_volume_drive", cyl.dead_volume_drive),
            ("cylinder.dead_volume_cushion", cyl.dead_volume_cushion),
        ] {
            if volume.is_finite() && volume <= 0.0 {
                c.fail(
                    path,
                    format!(
                        "must be > 0 for fidelity `axisymmetric` (its gas column at the cover), \
                         got {volume}"
                    ),
                );
            }
        }
        if cyl.heat_transfer_coefficient.is_finite() && cyl.heat_transfer_coefficient != 0.0 {
            c.fail(
                "cylinder.heat_transfer_coefficient",
                "must be 0 for fidelity `axisymmetric` (adiabatic walls); use `lumped` for \
                 wall heat transfer",
            );
        }
    }

    /// Estimated (cells, cell updates) of an axisymmetric run, from the grid and an
    /// acoustic CFL step at the hottest initial temperature. `None` if the inputs are
    /// not finite and positive (other checks report those).
    pub fn estimated_work(&self) -> Option<(f64, f64)> {
        let s = &self.solver;
        let cyl = &self.cylinder;
        let area = std::f64::consts::PI * cyl.bore * cyl.bore / 4.0;
        let length = cyl.stroke + (cyl.dead_volume_drive + cyl.dead_volume_cushion) / area;
        let cells = s.cells_radial as f64 * length / s.cell_size;
        let t_hot = [
            self.receiver
                .temperature
                .unwrap_or(self.environment.temperature),
            self.environment.temperature,
            self.initial.drive_temperature.unwrap_or(0.0),
            self.initial.cushion_temperature.unwrap_or(0.0),
        ]
        .into_iter()
        .fold(0.0, f64::max);
        let sound = (self.gas.gamma * self.gas.gas_constant * t_hot).sqrt();
        let dr = cyl.bore / 2.0 / s.cells_radial.max(1) as f64;
        let dx = dr.min(0.5 * s.cell_size);
        let dt = s.cfl * dx / (2.0 * sound);
        // The eddy viscosity's explicit cycles in each step (a cycle costs about what a
        // step's update does).
        let nu = crate::solver::axisym::eddy::eddy_viscosities(self);
        let nu = nu.drive.max(nu.cushion).clamp(0.0, MAX_EDDY_VISCOSITY);
        let cycles = (nu * dt * 4.0 * (1.0 / (dr * dr) + 1.0 / (s.cell_size * s.cell_size))).ceil();
        let updates = cells * s.t_end / dt * (1.0 + cycles);
        (cells.is_finite() && updates.is_finite() && cells > 0.0).then_some((cells, updates))
    }
}

/// Largest `solver.eddy_viscosity` a case may set (m²/s): ten times a round jet's
/// from a 0.2 m port.
pub const MAX_EDDY_VISCOSITY: f64 = 10.0;

/// A name (of a case or a study): at most `max` characters.
pub fn check_name_length(name: &str, max: usize) -> Result<(), String> {
    let chars = name.chars().count();
    if chars > max {
        Err(format!("must be at most {max} characters, got {chars}"))
    } else {
        Ok(())
    }
}

fn check_name(c: &mut Checker, path: &str, name: &str) {
    if let Err(message) = check_name_length(name, MAX_NAME_CHARS) {
        c.fail(path, message);
    }
}

/// ISO 6358 reference state: density (kg/m³) at the reference temperature (K).
const ISO_RHO0: f64 = 1.185;
const ISO_T0: f64 = 293.15;

/// A valve's port must fit on its cover: its orifice area (ISO 6358 data: the nozzle area
/// with the same choked flow) at most the cover's annulus π(outer² − inner²).
fn validate_valve_size(c: &mut Checker, path: &str, v: &Valve, gas: &Gas, inner: f64, outer: f64) {
    let cover = std::f64::consts::PI * (outer * outer - inner * inner);
    if !(cover.is_finite() && cover > 0.0) {
        return;
    }
    let (field, area) = match (v.diameter, v.sonic_conductance) {
        (Some(d), None) if d.is_finite() && d > 0.0 => {
            ("diameter", std::f64::consts::PI * d * d / 4.0)
        }
        (None, Some(cond)) if cond.is_finite() && cond > 0.0 => {
            let g = gas.gamma;
            let choked = (g / gas.gas_constant).sqrt()
                * (2.0 / (g + 1.0)).powf((g + 1.0) / (2.0 * (g - 1.0)));
            if !(choked.is_finite() && choked > 0.0) {
                return;
            }
            (
                "sonic_conductance",
                cond * ISO_RHO0 * ISO_T0.sqrt() / choked,
            )
        }
        _ => return,
    };
    if area > cover {
        c.fail(
            &format!("{path}.{field}"),
            format!(
                "the valve is larger than its cover: its orifice area {area:.4e} m² exceeds \
                 the cover's {cover:.4e} m²"
            ),
        );
    }
}

fn validate_valve(c: &mut Checker, path: &str, v: &Valve, inner: f64, outer: f64) {
    let p = |field: &str| format!("{path}.{field}");
    match (v.diameter, v.sonic_conductance) {
        (Some(d), None) => {
            c.positive(&p("diameter"), d);
            c.half_open(&p("discharge_coefficient"), v.discharge_coefficient, 0.0, 1.0);
            if v.critical_ratio.is_some() {
                c.fail(
                    &p("critical_ratio"),
                    "belongs with sonic_conductance (ISO 6358), not with diameter",
                );
            }
        }
        (None, Some(cond)) => {
            c.positive(&p("sonic_conductance"), cond);
            match v.critical_ratio {
                Some(b) => {
                    if c.finite(&p("critical_ratio"), b) && !(0.0..1.0).contains(&b) {
                        c.fail(&p("critical_ratio"), format!("must be in [0, 1), got {b}"));
                    }
                }
                None => c.fail(&p("critical_ratio"), "required with sonic_conductance"),
            }
        }
        (Some(_), Some(_)) => c.fail(
            path,
            "give either diameter/discharge_coefficient or sonic_conductance/critical_ratio, not both",
        ),
        (None, None) => c.fail(&p("diameter"), "required (or sonic_conductance)"),
    }
    c.non_negative(&p("delay"), v.delay);
    c.non_negative(&p("stroke_time"), v.stroke_time);
    if c.finite(&p("port_radius"), v.port_radius)
        && outer.is_finite()
        && !(v.port_radius >= inner && v.port_radius < outer)
    {
        c.fail(
            &p("port_radius"),
            format!(
                "must lie on the cover, in [{inner}, {outer}) m, got {}",
                v.port_radius
            ),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::Case;

    fn paths(case: &Case) -> Vec<String> {
        match case.validate(&Budget::default()) {
            Ok(()) => vec![],
            Err(e) => e.0.into_iter().map(|f| f.path).collect(),
        }
    }

    #[test]
    fn reference_is_valid() {
        assert!(paths(&Case::reference()).is_empty());
    }

    #[test]
    fn every_offending_field_is_reported() {
        let mut c = Case::reference();
        c.gas.gamma = 1.0;
        c.cylinder.bore = -0.3;
        c.cylinder.dead_volume_drive = -1.0;
        c.mechanics.piston_mass = 0.0;
        c.mechanics.cart_mass = -1.0;
        c.mechanics.tackle_efficiency = 1.5;
        c.mechanics.guide_length = 20.0;
        c.valves.rv1.diameter = Some(f64::NAN);
        c.valves.rv2.discharge_coefficient = 0.0;
        c.control.braking_length = 12.0;
        let got = paths(&c);
        for want in [
            "gas.gamma",
            "cylinder.bore",
            "cylinder.dead_volume_drive",
            "mechanics.piston_mass",
            "mechanics.cart_mass",
            "mechanics.tackle_efficiency",
            "mechanics.guide_length",
            "valves.rv1.diameter",
            "valves.rv2.discharge_coefficient",
            "control.braking_length",
        ] {
            assert!(got.iter().any(|p| p == want), "{want} missing from {got:?}");
        }
    }

    #[test]
    fn rod_and_port_geometry() {
        let mut c = Case::reference();
        c.cylinder.rod_diameter = 0.32;
        c.valves.rv2.port_radius = 0.2;
        let got = paths(&c);
        assert!(got.contains(&"cylinder.rod_diameter".to_string()));
        assert!(got.contains(&"valves.rv2.port_radius".to_string()));
    }

    #[test]
    fn budget_names_the_limit() {
        let mut c = Case::reference();
        c.solver.t_end = 100.0;
        let err = c.validate(&Budget::default()).unwrap_err();
        assert!(err.0[0].message.contains("max_t_end"));
        let mut c = Case::reference();
        c.solver.fidelity = Fidelity::Axisymmetric;
        c.solver.cell_size = 1e-4;
        let err = c.validate(&Budget::default()).unwrap_err();
        assert!(err.to_string().contains("max_cells"), "{err}");
    }

    /// `solver.eddy_viscosity` in [0, 10] m²/s, named when outside; its explicit cycles
    /// count in the work estimate (the largest one at 5 mm cells: about 20 cycles a step).
    #[test]
    fn eddy_viscosity_is_bounded_and_costs_work() {
        let mut c = Case::reference();
        c.solver.fidelity = Fidelity::Axisymmetric;
        for bad in [-0.1, 10.5] {
            c.solver.eddy_viscosity = Some(bad);
            assert_eq!(
                paths(&c),
                vec!["solver.eddy_viscosity".to_string()],
                "{bad}"
            );
        }
        c.solver.cell_size = 0.005;
        c.solver.cells_radial = 40;
        let work = |nu: Option<f64>| {
            let mut case = c.clone();
            case.solver.eddy_viscosity = nu;
            case.estimated_work().expect("finite").1
        };
        let (inviscid, jet, most) = (work(Some(0.0)), work(None), work(Some(10.0)));
        assert_eq!(
            jet,
            2.0 * inviscid,
            "one cycle a step at the jet's viscosity"
        );
        assert!(most > 10.0 * inviscid, "{most} against {inviscid}");
    }
}
