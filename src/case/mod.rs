//! The case document (docs/case-format.md): what users submit through the CLI,
//! the REST API and the dashboard. SI units, absolute pressures.
//!
//! Parsing rejects unknown fields and wrong types (naming the path); [`Case::validate`]
//! then returns every offending value with its dot path at once.

mod path;
mod run_budget;
mod validate;

pub use path::{PathError, SetError, StudyPath};
pub use run_budget::{RunBudget, FRAME_CELL_BYTES, SERIES_ROW_BYTES};
pub use validate::{check_name_length, Budget, FieldError, ValidationErrors, MAX_NAME_CHARS};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The reference case of the paper (`examples/reference.json`), embedded.
pub const REFERENCE_CASE_JSON: &str = include_str!("../../examples/reference.json");

/// A complete catapult case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Free-form label; not part of the canonical hash.
    #[serde(default = "default_name")]
    pub name: String,
    #[serde(default)]
    pub gas: Gas,
    #[serde(default)]
    pub environment: Environment,
    pub cylinder: Cylinder,
    #[serde(default)]
    pub initial: Initial,
    pub receiver: Receiver,
    pub mechanics: Mechanics,
    pub valves: Valves,
    pub control: Control,
    #[serde(default)]
    pub limits: Limits,
    #[serde(default)]
    pub solver: SolverSettings,
}

fn default_name() -> String {
    "case".to_string()
}

/// Ideal-gas properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gas {
    /// Ratio of specific heats γ (–).
    pub gamma: f64,
    /// Specific gas constant R (J/(kg·K)).
    pub gas_constant: f64,
}

impl Default for Gas {
    fn default() -> Self {
        Gas {
            gamma: 1.4,
            gas_constant: 287.05,
        }
    }
}

/// The atmosphere the relief valves vent to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Environment {
    /// Atmospheric pressure (Pa).
    pub pressure: f64,
    /// Atmospheric temperature (K); inflow from atmosphere enters at it.
    pub temperature: f64,
}

impl Default for Environment {
    fn default() -> Self {
        Environment {
            pressure: 101_325.0,
            temperature: 293.15,
        }
    }
}

/// Which chamber holds the rod.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DriveSide {
    /// The paper's arrangement: the rod is in the drive chamber (rod in tension).
    #[default]
    Rod,
    /// Push arrangement: the rod is in the cushion chamber.
    Cap,
}

/// The power cylinder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    /// Bore diameter D (m).
    pub bore: f64,
    /// Rod diameter d (m), in [0, bore).
    pub rod_diameter: f64,
    /// Piston stroke (m).
    pub stroke: f64,
    #[serde(default)]
    pub drive_side: DriveSide,
    /// Dead volume of the drive chamber at x = 0 (m³).
    pub dead_volume_drive: f64,
    /// Dead volume of the cushion chamber at x = stroke (m³).
    pub dead_volume_cushion: f64,
    /// Wall heat-transfer coefficient h (W/(m²·K)); 0 = adiabatic chambers.
    #[serde(default)]
    pub heat_transfer_coefficient: f64,
    /// Wall temperature (K); defaults to the environment temperature.
    #[serde(default)]
    pub wall_temperature: Option<f64>,
}

/// Initial chamber states; default to the environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Drive chamber pressure at t = 0 (Pa).
    pub drive_pressure: Option<f64>,
    /// Drive chamber temperature at t = 0 (K).
    pub drive_temperature: Option<f64>,
    /// Cushion chamber pressure at t = 0 (Pa).
    pub cushion_pressure: Option<f64>,
    /// Cushion chamber temperature at t = 0 (K).
    pub cushion_temperature: Option<f64>,
}

/// The compressed-air receiver (the paper's "balloon").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Receiver {
    /// Volume (m³).
    pub volume: f64,
    /// Initial pressure (Pa).
    pub pressure: f64,
    /// Initial temperature (K); defaults to the environment temperature.
    #[serde(default)]
    pub temperature: Option<f64>,
}

/// The cover's elastic damper, active at both ends of the stroke.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EndStop {
    /// Stiffness k (N/m).
    pub stiffness: f64,
    /// Damping c (N·s/m).
    pub damping: f64,
}

impl Default for EndStop {
    fn default() -> Self {
        EndStop {
            stiffness: 2e8,
            damping: 2e4,
        }
    }
}

/// The moving system and the tackle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mechanics {
    /// Tackle ratio n: cart travel = n × piston travel (–).
    pub tackle_ratio: f64,
    /// Tackle efficiency η in (0, 1] (–).
    #[serde(default = "one")]
    pub tackle_efficiency: f64,
    /// Piston + rod + moving blocks (kg).
    pub piston_mass: f64,
    /// Cart (kg).
    pub cart_mass: f64,
    /// UAV, carried until release (kg).
    pub uav_mass: f64,
    /// Cart travel at which the UAV leaves the guide (m).
    pub guide_length: f64,
    /// Rail inclination θ (degrees).
    #[serde(default)]
    pub rail_angle_deg: f64,
    /// Rail friction coefficient μ (–).
    #[serde(default)]
    pub rail_friction: f64,
    /// Seal (Coulomb) friction force F_s (N).
    #[serde(default)]
    pub seal_friction: f64,
    /// Regularisation speed v_s of the seal friction (m/s).
    #[serde(default = "default_friction_velocity")]
    pub friction_velocity: f64,
    /// Viscous friction b (N·s/m).
    #[serde(default)]
    pub viscous_friction: f64,
    #[serde(default)]
    pub end_stop: EndStop,
}

fn one() -> f64 {
    1.0
}

fn default_friction_velocity() -> f64 {
    0.01
}

/// One valve: either an orifice (`diameter`, `discharge_coefficient`) or ISO 6358 data
/// (`sonic_conductance`, `critical_ratio`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Valve {
    /// Orifice diameter (m).
    #[serde(default)]
    pub diameter: Option<f64>,
    /// Discharge coefficient C_d in (0, 1] (–).
    #[serde(default = "default_discharge")]
    pub discharge_coefficient: f64,
    /// ISO 6358 sonic conductance C (m³/(s·Pa)).
    #[serde(default)]
    pub sonic_conductance: Option<f64>,
    /// ISO 6358 critical pressure ratio b (–).
    #[serde(default)]
    pub critical_ratio: Option<f64>,
    /// Time from a command until the valve starts moving (s).
    #[serde(default)]
    pub delay: f64,
    /// Time for a full stroke, closed ↔ open (s); 0 = instant.
    #[serde(default)]
    pub stroke_time: f64,
    /// Radius of the port on its cover (m) (axisymmetric model).
    #[serde(default)]
    pub port_radius: f64,
}

fn default_discharge() -> f64 {
    0.8
}

/// The three valves of the damper circuit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Valves {
    /// Main supply valve (the paper's electric crane) behind a check valve: receiver → drive.
    pub supply: Valve,
    /// Quick exhaust of the drive chamber to atmosphere (closed until the reed switch).
    pub rv1: Valve,
    /// Quick exhaust of the cushion chamber to atmosphere (open until the reed switch).
    pub rv2: Valve,
}

/// When RV2 re-opens after the reed switch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "trigger", rename_all = "lowercase", deny_unknown_fields)]
pub enum Rv2Reopen {
    /// When the piston first comes to rest after the switch (v ≤ 0).
    #[default]
    Stop,
    /// At switch time + `time` (s).
    Delay { time: f64 },
    /// When the cart travel reaches n·stroke − `braking_length` (m of cart travel).
    Position { braking_length: f64 },
    /// Never.
    Never,
}

/// The damper control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Control {
    /// Reed switch: cart travel before the end at which the valves switch (m of cart travel).
    pub braking_length: f64,
    #[serde(default)]
    pub rv2_reopen: Rv2Reopen,
    /// Hold the piston until the drive pressure reaches this (Pa); none = free at t = 0.
    #[serde(default)]
    pub lock_release_pressure: Option<f64>,
}

/// The design limits that make a result feasible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Largest admissible piston speed at end-stop contact (m/s).
    pub impact_speed: f64,
    /// Largest admissible reverse travel after the stop (m).
    pub bounce_back: f64,
    /// Rated cylinder pressure (Pa); none = not a constraint.
    pub max_pressure: Option<f64>,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            impact_speed: 1.1,
            bounce_back: 0.005,
            max_pressure: None,
        }
    }
}

/// Gas model fidelity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Fidelity {
    /// Uniform-state (0-D) chambers.
    #[default]
    Lumped,
    /// (r, z) finite-volume chambers (the paper's model).
    Axisymmetric,
}

impl Fidelity {
    pub fn as_str(self) -> &'static str {
        match self {
            Fidelity::Lumped => "lumped",
            Fidelity::Axisymmetric => "axisymmetric",
        }
    }
}

impl std::str::FromStr for Fidelity {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lumped" => Ok(Fidelity::Lumped),
            "axisymmetric" => Ok(Fidelity::Axisymmetric),
            other => Err(format!(
                "unknown fidelity `{other}` (expected `lumped` or `axisymmetric`)"
            )),
        }
    }
}

/// Goes into the canonical hash of every axisymmetric case. Changed when the model's
/// answers change for an unchanged case, so a store's results of an older model are not
/// served for it (the lumped model's hashes are unchanged).
pub const AXISYMMETRIC_MODEL_REVISION: &str = "axisymmetric model 2: the eddy viscosity\n";

/// Numerical settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    pub fidelity: Fidelity,
    /// End of the simulation (s).
    pub t_end: f64,
    /// Radial cells of the axisymmetric grid across the bore radius (–). The chamber
    /// with the rod keeps the cells outside the rod (the paper's one grid with the rod
    /// a wall in it), so both chambers have the same radial cell size.
    pub cells_radial: usize,
    /// Target axial cell size of the axisymmetric grid (m).
    pub cell_size: f64,
    /// Courant number of the axisymmetric scheme (–).
    pub cfl: f64,
    /// Kinematic eddy viscosity of the axisymmetric chambers (m²/s): the turbulent
    /// mixing that bounds the jets' recirculation. Absent: each chamber's from its
    /// largest port as a round jet's (docs/model.md, "The eddy viscosity"); 0: the
    /// inviscid (Euler) model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eddy_viscosity: Option<f64>,
    /// Spatial order of the axisymmetric scheme: 1 or 2.
    pub order: u8,
    /// Field snapshots kept by an axisymmetric run.
    pub frames: usize,
    /// Relative tolerance of the adaptive ODE integrator (–).
    pub rtol: f64,
    /// Sampling interval of the time series (s); events add their own rows.
    pub series_interval: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            fidelity: Fidelity::Lumped,
            t_end: 0.8,
            cells_radial: 20,
            cell_size: 0.01,
            cfl: 0.8,
            eddy_viscosity: None,
            order: 2,
            frames: 200,
            rtol: 1e-8,
            series_interval: 2e-4,
        }
    }
}

/// Why a document could not be read as a case.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    /// Not JSON at all (syntax).
    #[error("malformed JSON: {0}")]
    Syntax(String),
    /// JSON, but a field has the wrong type, is unknown or missing.
    #[error("{0}")]
    Invalid(ValidationErrors),
}

/// Deserialize a document, turning a type error, unknown or missing field into a
/// [`FieldError`] that names its dot path.
pub fn deserialize_document<T: serde::de::DeserializeOwned>(
    value: serde_json::Value,
) -> Result<T, CaseError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        CaseError::Invalid(ValidationErrors(vec![FieldError {
            path,
            message: e.into_inner().to_string(),
        }]))
    })
}

impl Case {
    /// Parse a case document, fill defaults that depend on other fields, and validate it
    /// against the default [`Budget`].
    pub fn from_json(text: &str) -> Result<Case, CaseError> {
        Self::from_json_with_budget(text, &Budget::default())
    }

    /// Like [`Case::from_json`] with an explicit work budget.
    pub fn from_json_with_budget(text: &str, budget: &Budget) -> Result<Case, CaseError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| CaseError::Syntax(e.to_string()))?;
        Self::from_value(value, budget)
    }

    /// Parse an already-decoded JSON value (the HTTP layer's path).
    pub fn from_value(value: serde_json::Value, budget: &Budget) -> Result<Case, CaseError> {
        let mut case: Case = deserialize_document(value)?;
        case.fill_defaults();
        case.validate(budget).map_err(CaseError::Invalid)?;
        Ok(case)
    }

    /// The reference case of the paper.
    pub fn reference() -> Case {
        // The embedded document is tested to parse.
        Case::from_json(REFERENCE_CASE_JSON).expect("embedded reference case is valid")
    }

    /// Resolve the defaults that are other fields' values (initial states, receiver and
    /// wall temperature default to the environment), so the canonical form is explicit.
    pub fn fill_defaults(&mut self) {
        let env = &self.environment;
        let init = &mut self.initial;
        init.drive_pressure.get_or_insert(env.pressure);
        init.drive_temperature.get_or_insert(env.temperature);
        init.cushion_pressure.get_or_insert(env.pressure);
        init.cushion_temperature.get_or_insert(env.temperature);
        self.receiver.temperature.get_or_insert(env.temperature);
        self.cylinder
            .wall_temperature
            .get_or_insert(env.temperature);
    }

    /// Canonical hash: SHA-256 of the defaulted document without its `name`, so two
    /// submissions of the same physics and numerics share one result.
    pub fn canonical_hash(&self) -> String {
        let mut copy = self.clone();
        copy.fill_defaults();
        copy.name = String::new();
        // Struct serialisation order is fixed by the type, so this is canonical.
        let bytes = serde_json::to_vec(&copy).unwrap_or_default();
        let mut hash = Sha256::new();
        if copy.solver.fidelity == Fidelity::Axisymmetric {
            hash.update(AXISYMMETRIC_MODEL_REVISION.as_bytes());
        }
        hash.update(&bytes);
        hex::encode(hash.finalize())
    }

    /// The number `n·stroke`: total cart travel (m).
    pub fn cart_travel(&self) -> f64 {
        self.mechanics.tackle_ratio * self.cylinder.stroke
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_parses_and_defaults() {
        let c = Case::reference();
        assert_eq!(c.name, "reference");
        assert_eq!(c.initial.drive_pressure, Some(101_325.0));
        assert_eq!(c.control.rv2_reopen, Rv2Reopen::Stop);
        assert_eq!(c.solver.frames, 200);
        assert!((c.cart_travel() - 11.12).abs() < 1e-12);
    }

    #[test]
    fn hash_ignores_name_but_not_physics() {
        let a = Case::reference();
        let mut b = a.clone();
        b.name = "other".into();
        assert_eq!(a.canonical_hash(), b.canonical_hash());
        b.control.braking_length = 0.8;
        assert_ne!(a.canonical_hash(), b.canonical_hash());
    }

    #[test]
    fn unknown_field_is_named() {
        let mut v: serde_json::Value = serde_json::from_str(REFERENCE_CASE_JSON).unwrap();
        v["valves"]["rv1"]["diamter"] = serde_json::json!(0.03);
        match Case::from_value(v, &Budget::default()) {
            Err(CaseError::Invalid(errs)) => {
                assert_eq!(errs.0[0].path, "valves.rv1.diamter");
                assert!(
                    errs.0[0].message.contains("diamter"),
                    "{}",
                    errs.0[0].message
                );
            }
            other => panic!("expected a field error, got {other:?}"),
        }
    }

    #[test]
    fn wrong_type_and_enum_are_named() {
        let mut v: serde_json::Value = serde_json::from_str(REFERENCE_CASE_JSON).unwrap();
        v["cylinder"]["bore"] = serde_json::json!("wide");
        let Err(CaseError::Invalid(errs)) = Case::from_value(v, &Budget::default()) else {
            panic!("accepted a string bore")
        };
        assert_eq!(errs.0[0].path, "cylinder.bore");

        let mut v: serde_json::Value = serde_json::from_str(REFERENCE_CASE_JSON).unwrap();
        v["control"]["rv2_reopen"] = serde_json::json!({"trigger": "sometimes"});
        let Err(CaseError::Invalid(errs)) = Case::from_value(v, &Budget::default()) else {
            panic!("accepted an unknown trigger")
        };
        assert_eq!(errs.0[0].path, "control.rv2_reopen.trigger");
    }

    #[test]
    fn triggers_parse() {
        for (json, want) in [
            (
                r#"{"trigger":"delay","time":0.01}"#,
                Rv2Reopen::Delay { time: 0.01 },
            ),
            (
                r#"{"trigger":"position","braking_length":0.1}"#,
                Rv2Reopen::Position {
                    braking_length: 0.1,
                },
            ),
            (r#"{"trigger":"never"}"#, Rv2Reopen::Never),
        ] {
            let got: Rv2Reopen = serde_json::from_str(json).unwrap();
            assert_eq!(got, want);
        }
    }
}
