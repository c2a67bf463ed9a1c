//! What a run produces: the result summary (docs/case-format.md), the time series and, for
//! axisymmetric runs, the field frames.

use crate::case::Fidelity;
use serde::{Deserialize, Serialize};

/// The metrics of docs/model.md, with their exact names. SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Metrics {
    /// Cart speed at release (m/s); null if never released.
    pub uav_exit_speed: Option<f64>,
    /// Time of release (s).
    pub release_time: Option<f64>,
    /// Time of the reed switch (s).
    pub switch_time: Option<f64>,
    /// Max piston speed over the run (m/s).
    pub peak_rod_speed: f64,
    /// Max piston speed at the onset of any end-stop contact (m/s); 0 if none.
    pub impact_speed: f64,
    /// Largest reverse piston travel after the first stop following the switch (m).
    pub bounce_back: f64,
    /// Max cart overload before release (g).
    pub peak_overload_launch_g: f64,
    /// Max cart overload after release (g).
    pub peak_overload_after_release_g: f64,
    /// Most negative cart overload (g).
    pub min_overload_g: f64,
    /// Max cushion pressure (Pa): chamber (lumped) or max cell pressure (axisymmetric).
    pub peak_cushion_pressure: f64,
    /// Min drive pressure after the switch (Pa); null if no switch.
    pub min_drive_pressure_after_switch: Option<f64>,
    /// Piston position at t_end (m).
    pub final_position: f64,
    /// Mass drawn from the receiver (kg).
    pub air_used: f64,
    /// Relative closure of the mass balance (–).
    pub mass_balance_error: f64,
    /// Relative closure of the energy balance (–).
    pub energy_balance_error: f64,
}

impl Metrics {
    /// A metric by its docs/model.md name (for study objectives and constraints).
    pub fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "uav_exit_speed" => self.uav_exit_speed?,
            "release_time" => self.release_time?,
            "switch_time" => self.switch_time?,
            "peak_rod_speed" => self.peak_rod_speed,
            "impact_speed" => self.impact_speed,
            "bounce_back" => self.bounce_back,
            "peak_overload_launch_g" => self.peak_overload_launch_g,
            "peak_overload_after_release_g" => self.peak_overload_after_release_g,
            "min_overload_g" => self.min_overload_g,
            "peak_cushion_pressure" => self.peak_cushion_pressure,
            "min_drive_pressure_after_switch" => self.min_drive_pressure_after_switch?,
            "final_position" => self.final_position,
            "air_used" => self.air_used,
            "mass_balance_error" => self.mass_balance_error,
            "energy_balance_error" => self.energy_balance_error,
            _ => return None,
        })
    }

    /// Every metric name [`Metrics::get`] knows.
    pub const NAMES: [&'static str; 15] = [
        "uav_exit_speed",
        "release_time",
        "switch_time",
        "peak_rod_speed",
        "impact_speed",
        "bounce_back",
        "peak_overload_launch_g",
        "peak_overload_after_release_g",
        "min_overload_g",
        "peak_cushion_pressure",
        "min_drive_pressure_after_switch",
        "final_position",
        "air_used",
        "mass_balance_error",
        "energy_balance_error",
    ];
}

/// One constraint's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub value: f64,
    pub limit: f64,
    pub ok: bool,
}

impl Verdict {
    pub fn at_most(value: f64, limit: f64) -> Verdict {
        Verdict {
            value,
            limit,
            ok: value <= limit,
        }
    }
}

/// The mission's constraints (docs/model.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Constraints {
    pub impact_speed: Verdict,
    pub bounce_back: Verdict,
    /// Present when `limits.max_pressure` is set: peak cushion pressure ≤ rating.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub max_pressure: Option<Verdict>,
}

impl Constraints {
    pub fn all_ok(&self) -> bool {
        self.impact_speed.ok
            && self.bounce_back.ok
            && self.max_pressure.as_ref().is_none_or(|v| v.ok)
    }
}

/// What happened at an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The lock let the piston go (`control.lock_release_pressure`).
    Unlock,
    /// The UAV left the guide.
    Release,
    /// The reed switch closed: supply close, RV1 open, RV2 close commanded.
    Switch,
    /// A valve command (`detail` names the valve and the target).
    Valve,
    /// The piston first came to rest after the switch.
    Stop,
    /// RV2 re-open commanded.
    Reopen,
    /// Onset of contact with an end stop (`detail` names the cover, `value` the speed).
    Contact,
}

/// One located event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Time (s).
    pub t: f64,
    pub kind: EventKind,
    /// Human-readable detail (`rv2 open`, `cushion cover`).
    pub detail: String,
    /// Piston position at the event (m).
    pub x: f64,
    /// Piston speed at the event (m/s).
    pub v: f64,
}

/// Cost of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Stats {
    /// Accepted time steps.
    pub steps: u64,
    /// Σ cells updated over all steps (0 for lumped runs).
    pub cell_updates: u64,
    /// Wall-clock time of the solve (s).
    pub wall_time_s: f64,
    /// Right-hand-side evaluations of the launcher's ODE (rejected steps included).
    #[serde(default)]
    pub rhs_evaluations: u64,
    /// The axisymmetric chambers' eddy viscosities the run used; none for a lumped run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eddy_viscosity: Option<EddyViscosity>,
}

/// The drive's and the cushion's eddy viscosities (m²/s) of an axisymmetric run
/// (`solver::axisym::eddy`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EddyViscosity {
    pub drive: f64,
    pub cushion: f64,
}

/// The result summary of a finished case (docs/case-format.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub case_hash: String,
    pub fidelity: Fidelity,
    pub metrics: Metrics,
    pub constraints: Constraints,
    pub feasible: bool,
    pub events: Vec<Event>,
    pub stats: Stats,
}

/// The time series, column by column (SI). Rows at `solver.series_interval` plus one row
/// at each event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[allow(non_snake_case)]
pub struct Series {
    /// Time (s).
    pub t: Vec<f64>,
    /// Piston position (m).
    pub x: Vec<f64>,
    /// Piston speed (m/s).
    pub v: Vec<f64>,
    /// Cart overload (g).
    pub a_cart_g: Vec<f64>,
    /// Drive chamber pressure (Pa) (axisymmetric: mean over the piston face).
    pub p_drive: Vec<f64>,
    /// Cushion chamber pressure (Pa) (axisymmetric: mean over the piston face).
    pub p_cushion: Vec<f64>,
    /// Receiver pressure (Pa).
    pub p_receiver: Vec<f64>,
    /// Supply valve open fraction (–).
    pub f_supply: Vec<f64>,
    /// RV1 open fraction (–).
    pub f_rv1: Vec<f64>,
    /// RV2 open fraction (–).
    pub f_rv2: Vec<f64>,
    /// Drive chamber temperature (K).
    pub T_drive: Vec<f64>,
    /// Cushion chamber temperature (K).
    pub T_cushion: Vec<f64>,
    /// Mass flow receiver → drive (kg/s).
    pub mdot_supply: Vec<f64>,
    /// Mass flow drive → atmosphere through RV1 (kg/s).
    pub mdot_rv1: Vec<f64>,
    /// Mass flow cushion → atmosphere through RV2 (kg/s).
    pub mdot_rv2: Vec<f64>,
    /// Receiver temperature (K).
    pub T_receiver: Vec<f64>,
}

/// One row of the series.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    pub t: f64,
    pub x: f64,
    pub v: f64,
    pub a_cart_g: f64,
    pub p_drive: f64,
    pub p_cushion: f64,
    pub p_receiver: f64,
    pub f_supply: f64,
    pub f_rv1: f64,
    pub f_rv2: f64,
    pub t_drive: f64,
    pub t_cushion: f64,
    pub mdot_supply: f64,
    pub mdot_rv1: f64,
    pub mdot_rv2: f64,
    pub t_receiver: f64,
}

impl Series {
    /// The CSV header; the first twelve columns are the documented contract.
    pub const COLUMNS: [&'static str; 16] = [
        "t",
        "x",
        "v",
        "a_cart_g",
        "p_drive",
        "p_cushion",
        "p_receiver",
        "f_supply",
        "f_rv1",
        "f_rv2",
        "T_drive",
        "T_cushion",
        "mdot_supply",
        "mdot_rv1",
        "mdot_rv2",
        "T_receiver",
    ];

    fn columns(&self) -> [&Vec<f64>; 16] {
        [
            &self.t,
            &self.x,
            &self.v,
            &self.a_cart_g,
            &self.p_drive,
            &self.p_cushion,
            &self.p_receiver,
            &self.f_supply,
            &self.f_rv1,
            &self.f_rv2,
            &self.T_drive,
            &self.T_cushion,
            &self.mdot_supply,
            &self.mdot_rv1,
            &self.mdot_rv2,
            &self.T_receiver,
        ]
    }

    /// An empty series with room for `rows` rows in every column.
    pub fn with_capacity(rows: usize) -> Series {
        let column = || Vec::with_capacity(rows);
        Series {
            t: column(),
            x: column(),
            v: column(),
            a_cart_g: column(),
            p_drive: column(),
            p_cushion: column(),
            p_receiver: column(),
            f_supply: column(),
            f_rv1: column(),
            f_rv2: column(),
            T_drive: column(),
            T_cushion: column(),
            mdot_supply: column(),
            mdot_rv1: column(),
            mdot_rv2: column(),
            T_receiver: column(),
        }
    }

    pub fn push(&mut self, s: &Sample) {
        self.t.push(s.t);
        self.x.push(s.x);
        self.v.push(s.v);
        self.a_cart_g.push(s.a_cart_g);
        self.p_drive.push(s.p_drive);
        self.p_cushion.push(s.p_cushion);
        self.p_receiver.push(s.p_receiver);
        self.f_supply.push(s.f_supply);
        self.f_rv1.push(s.f_rv1);
        self.f_rv2.push(s.f_rv2);
        self.T_drive.push(s.t_drive);
        self.T_cushion.push(s.t_cushion);
        self.mdot_supply.push(s.mdot_supply);
        self.mdot_rv1.push(s.mdot_rv1);
        self.mdot_rv2.push(s.mdot_rv2);
        self.T_receiver.push(s.t_receiver);
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The series as CSV with a header row.
    pub fn to_csv(&self) -> String {
        use std::fmt::Write;
        let cols = self.columns();
        let mut out = Self::COLUMNS.join(",");
        out.push('\n');
        for row in 0..self.len() {
            for (i, col) in cols.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                let _ = write!(out, "{}", col[row]);
            }
            out.push('\n');
        }
        out
    }
}

/// The field of one chamber at one instant, on its (r, z) grid. Cell values are stored
/// z-major: index = iz · nr + ir.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChamberField {
    /// `drive` or `cushion`.
    pub chamber: String,
    /// Radial cell faces (m), nr + 1 values, from the inner wall (rod or axis) to the bore.
    pub r_faces: Vec<f64>,
    /// Axial cell faces (m), nz + 1 values, in cylinder coordinates: the piston is at
    /// z = x; a chamber's dead volume extends it beyond its cover (z < 0 for the drive
    /// chamber, z > stroke for the cushion).
    pub z_faces: Vec<f64>,
    /// Pressure (Pa).
    #[serde(serialize_with = "single_precision")]
    pub p: Vec<f64>,
    /// Density (kg/m³).
    #[serde(serialize_with = "single_precision")]
    pub rho: Vec<f64>,
    /// Temperature (K).
    #[serde(rename = "T", serialize_with = "single_precision")]
    pub temperature: Vec<f64>,
    /// Radial velocity (m/s).
    #[serde(serialize_with = "single_precision")]
    pub u_r: Vec<f64>,
    /// Axial velocity (m/s), positive in the direction of piston travel.
    #[serde(serialize_with = "single_precision")]
    pub u_z: Vec<f64>,
}

/// Cell values go out in single precision, 7 significant digits (the shortest text
/// that reads back to the same `f32`): a frame is a picture of the field, and in
/// double precision one frame of the paper's grid was about 0.3 MB of JSON, most of it
/// digits beyond what the scheme resolves. The grid's faces keep double precision.
fn single_precision<S: serde::Serializer>(values: &[f64], out: S) -> Result<S::Ok, S::Error> {
    out.collect_seq(values.iter().map(|&v| v as f32))
}

/// One snapshot of both chambers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldFrame {
    /// Time (s).
    pub t: f64,
    /// Piston position (m).
    pub piston_position: f64,
    pub drive: ChamberField,
    pub cushion: ChamberField,
}

/// The field frames of an axisymmetric run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FieldFrames {
    /// Bore radius (m).
    pub bore_radius: f64,
    /// Rod radius (m).
    pub rod_radius: f64,
    /// Stroke (m).
    pub stroke: f64,
    /// `rod` or `cap`: which chamber holds the rod.
    pub drive_side: String,
    pub frames: Vec<FieldFrame>,
}

/// Everything a run produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunOutput {
    pub result: RunResult,
    pub series: Series,
    /// Present for axisymmetric runs.
    pub frames: Option<FieldFrames>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cell values read back to within f32's epsilon (1.2e-7 relative: the shortest
    /// text of the f32, read as f64), the faces exactly, and the text is a third
    /// shorter than double precision's.
    #[test]
    fn frame_cells_go_out_in_single_precision() {
        let values: Vec<f64> = (0..200)
            .map(|i| 101_325.0 * (1.0 + 0.013 * i as f64).ln_1p() + 1e-3 / 7.0)
            .collect();
        let field = ChamberField {
            chamber: "cushion".into(),
            r_faces: vec![0.0, 0.1 / 3.0, 0.2 / 3.0],
            z_faces: vec![1.39, 1.4 + 1.0 / 3.0],
            p: values.clone(),
            rho: values.clone(),
            temperature: values.clone(),
            u_r: values.clone(),
            u_z: values.clone(),
        };
        let text = serde_json::to_string(&field).expect("serialise");
        let back: ChamberField = serde_json::from_str(&text).expect("parse");
        assert_eq!(back.r_faces, field.r_faces);
        assert_eq!(back.z_faces, field.z_faces);
        for (x, y) in values.iter().zip(&back.u_z) {
            assert!(
                ((x - y) / x).abs() < f32::EPSILON as f64,
                "{x} read back as {y}"
            );
        }
        let double: usize = values.iter().map(|v| v.to_string().len() + 1).sum();
        let single: usize = back
            .p
            .iter()
            .map(|v| (*v as f32).to_string().len() + 1)
            .sum();
        assert!(single * 3 < double * 2, "{single} vs {double} characters");
    }
}
