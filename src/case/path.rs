//! Numeric fields of a case addressed by dot path (`valves.rv1.diameter`): the design
//! variables of a study.

use super::{Budget, Case, CaseError, Rv2Reopen};

/// A dot path that does not name a numeric field of the case.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("`{0}` is not a field of the case")]
    Unknown(String),
    #[error("`{0}` is not a number")]
    NotNumeric(String),
    #[error("setting `{path}` to {value} gives an invalid case: {reason}")]
    Invalid {
        path: String,
        value: f64,
        reason: String,
    },
}

/// A validated dot path to a numeric case field.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct StudyPath(String);

impl StudyPath {
    /// Check that `path` names a numeric field of `case`.
    pub fn parse(case: &Case, path: &str) -> Result<StudyPath, PathError> {
        case.number_at(path)?;
        Ok(StudyPath(path.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

fn pointer(path: &str) -> String {
    path.split('.').fold(String::new(), |mut acc, part| {
        acc.push('/');
        acc.push_str(part);
        acc
    })
}

/// The error of setting `path` to `value` when the case it gives is invalid.
fn invalid_case(path: &str, value: f64, e: CaseError) -> PathError {
    PathError::Invalid {
        path: path.into(),
        value,
        reason: match e {
            CaseError::Syntax(s) => s,
            CaseError::Invalid(errs) => errs.to_string(),
        },
    }
}

/// A numeric field of a case, in place: a number, or an optional number (null while
/// unset).
enum Slot<'a> {
    Number(&'a mut f64),
    Optional(&'a mut Option<f64>),
}

/// The typed numeric fields, addressed as in the case's JSON form. `Case::slot` and
/// `Case::number` resolve these paths on the struct itself; any other path (an integer
/// or enum field, the eddy viscosity, which the JSON form omits while unset, a path
/// that names nothing) goes through the JSON form, which defines what a path means.
macro_rules! numeric_fields {
    ($($path:literal => $($field:ident).+ : $kind:ident),* $(,)?) => {
        #[cfg(test)]
        const TYPED_PATHS: &[&str] = &[$($path,)* RV2_REOPEN_TIME, RV2_REOPEN_POSITION];

        impl Case {
            fn slot(&mut self, path: &str) -> Option<Slot<'_>> {
                match path {
                    $($path => Some(Slot::$kind(&mut self.$($field).+)),)*
                    RV2_REOPEN_TIME => match &mut self.control.rv2_reopen {
                        Rv2Reopen::Delay { time } => Some(Slot::Number(time)),
                        _ => None,
                    },
                    RV2_REOPEN_POSITION => match &mut self.control.rv2_reopen {
                        Rv2Reopen::Position { braking_length } => {
                            Some(Slot::Number(braking_length))
                        }
                        _ => None,
                    },
                    _ => None,
                }
            }

            /// The finite value at a typed path; `None` where the JSON form must answer
            /// (an unset optional number reads as null there: not a number).
            fn number(&self, path: &str) -> Option<f64> {
                let value = match path {
                    $($path => numeric_fields!(@read $kind, self.$($field).+),)*
                    RV2_REOPEN_TIME => match &self.control.rv2_reopen {
                        Rv2Reopen::Delay { time } => Some(*time),
                        _ => None,
                    },
                    RV2_REOPEN_POSITION => match &self.control.rv2_reopen {
                        Rv2Reopen::Position { braking_length } => Some(*braking_length),
                        _ => None,
                    },
                    _ => None,
                };
                value.filter(|v| v.is_finite())
            }
        }
    };
    (@read Number, $place:expr) => { Some($place) };
    (@read Optional, $place:expr) => { $place };
}

const RV2_REOPEN_TIME: &str = "control.rv2_reopen.time";
const RV2_REOPEN_POSITION: &str = "control.rv2_reopen.braking_length";

numeric_fields! {
    "gas.gamma" => gas.gamma: Number,
    "gas.gas_constant" => gas.gas_constant: Number,
    "environment.pressure" => environment.pressure: Number,
    "environment.temperature" => environment.temperature: Number,
    "cylinder.bore" => cylinder.bore: Number,
    "cylinder.rod_diameter" => cylinder.rod_diameter: Number,
    "cylinder.stroke" => cylinder.stroke: Number,
    "cylinder.dead_volume_drive" => cylinder.dead_volume_drive: Number,
    "cylinder.dead_volume_cushion" => cylinder.dead_volume_cushion: Number,
    "cylinder.heat_transfer_coefficient" => cylinder.heat_transfer_coefficient: Number,
    "cylinder.wall_temperature" => cylinder.wall_temperature: Optional,
    "initial.drive_pressure" => initial.drive_pressure: Optional,
    "initial.drive_temperature" => initial.drive_temperature: Optional,
    "initial.cushion_pressure" => initial.cushion_pressure: Optional,
    "initial.cushion_temperature" => initial.cushion_temperature: Optional,
    "receiver.volume" => receiver.volume: Number,
    "receiver.pressure" => receiver.pressure: Number,
    "receiver.temperature" => receiver.temperature: Optional,
    "mechanics.tackle_ratio" => mechanics.tackle_ratio: Number,
    "mechanics.tackle_efficiency" => mechanics.tackle_efficiency: Number,
    "mechanics.piston_mass" => mechanics.piston_mass: Number,
    "mechanics.cart_mass" => mechanics.cart_mass: Number,
    "mechanics.uav_mass" => mechanics.uav_mass: Number,
    "mechanics.guide_length" => mechanics.guide_length: Number,
    "mechanics.rail_angle_deg" => mechanics.rail_angle_deg: Number,
    "mechanics.rail_friction" => mechanics.rail_friction: Number,
    "mechanics.seal_friction" => mechanics.seal_friction: Number,
    "mechanics.friction_velocity" => mechanics.friction_velocity: Number,
    "mechanics.viscous_friction" => mechanics.viscous_friction: Number,
    "mechanics.end_stop.stiffness" => mechanics.end_stop.stiffness: Number,
    "mechanics.end_stop.damping" => mechanics.end_stop.damping: Number,
    "valves.supply.diameter" => valves.supply.diameter: Optional,
    "valves.supply.discharge_coefficient" => valves.supply.discharge_coefficient: Number,
    "valves.supply.sonic_conductance" => valves.supply.sonic_conductance: Optional,
    "valves.supply.critical_ratio" => valves.supply.critical_ratio: Optional,
    "valves.supply.delay" => valves.supply.delay: Number,
    "valves.supply.stroke_time" => valves.supply.stroke_time: Number,
    "valves.supply.port_radius" => valves.supply.port_radius: Number,
    "valves.rv1.diameter" => valves.rv1.diameter: Optional,
    "valves.rv1.discharge_coefficient" => valves.rv1.discharge_coefficient: Number,
    "valves.rv1.sonic_conductance" => valves.rv1.sonic_conductance: Optional,
    "valves.rv1.critical_ratio" => valves.rv1.critical_ratio: Optional,
    "valves.rv1.delay" => valves.rv1.delay: Number,
    "valves.rv1.stroke_time" => valves.rv1.stroke_time: Number,
    "valves.rv1.port_radius" => valves.rv1.port_radius: Number,
    "valves.rv2.diameter" => valves.rv2.diameter: Optional,
    "valves.rv2.discharge_coefficient" => valves.rv2.discharge_coefficient: Number,
    "valves.rv2.sonic_conductance" => valves.rv2.sonic_conductance: Optional,
    "valves.rv2.critical_ratio" => valves.rv2.critical_ratio: Optional,
    "valves.rv2.delay" => valves.rv2.delay: Number,
    "valves.rv2.stroke_time" => valves.rv2.stroke_time: Number,
    "valves.rv2.port_radius" => valves.rv2.port_radius: Number,
    "control.braking_length" => control.braking_length: Number,
    "control.lock_release_pressure" => control.lock_release_pressure: Optional,
    "limits.impact_speed" => limits.impact_speed: Number,
    "limits.bounce_back" => limits.bounce_back: Number,
    "limits.max_pressure" => limits.max_pressure: Optional,
    "solver.t_end" => solver.t_end: Number,
    "solver.cell_size" => solver.cell_size: Number,
    "solver.cfl" => solver.cfl: Number,
    "solver.rtol" => solver.rtol: Number,
    "solver.series_interval" => solver.series_interval: Number,
}

impl Case {
    /// The value of the numeric field at `path`.
    pub fn number_at(&self, path: &str) -> Result<f64, PathError> {
        match self.number(path) {
            Some(value) => Ok(value),
            None => self.number_at_json(path),
        }
    }

    fn number_at_json(&self, path: &str) -> Result<f64, PathError> {
        let value = serde_json::to_value(self).map_err(|_| PathError::Unknown(path.into()))?;
        match value.pointer(&pointer(path)) {
            None => Err(PathError::Unknown(path.into())),
            Some(v) => v.as_f64().ok_or_else(|| PathError::NotNumeric(path.into())),
        }
    }

    /// A copy of the case with the numeric field at `path` set to `value`, validated
    /// against `budget`.
    pub fn with_number(&self, path: &str, value: f64, budget: &Budget) -> Result<Case, PathError> {
        self.with_numbers(&[(path, value)], budget)
            .map_err(|e| e.for_one(path, value))
    }

    /// A copy with every `(path, value)` set, then defaults filled and the case validated
    /// once against `budget`: a design's variables or a scenario's parameters, of which
    /// only the whole set need give a valid case (a braking length and RV2's re-open
    /// length below it may move together past each other's old value).
    pub fn with_numbers(&self, changes: &[(&str, f64)], budget: &Budget) -> Result<Case, SetError> {
        match self.with_numbers_typed(changes.iter().copied(), budget) {
            Some(case) => case.map_err(SetError::Invalid),
            // Not all typed paths, or a value not finite: the JSON form says which error.
            None => self.with_numbers_json(changes, budget),
        }
    }

    /// [`Case::with_numbers`] on the struct's own fields: `None` when a path is not a
    /// typed numeric field or a value is not finite.
    pub(crate) fn with_numbers_typed<'p>(
        &self,
        changes: impl IntoIterator<Item = (&'p str, f64)>,
        budget: &Budget,
    ) -> Option<Result<Case, CaseError>> {
        let mut case = self.clone();
        for (path, value) in changes {
            if !value.is_finite() || !case.set_typed(path, value) {
                return None;
            }
        }
        case.fill_defaults();
        Some(
            case.validate(budget)
                .map(|()| case)
                .map_err(CaseError::Invalid),
        )
    }

    /// Set the typed numeric field at `path` (a finite `value` or not); false, touching
    /// nothing, when `path` is not one.
    fn set_typed(&mut self, path: &str, value: f64) -> bool {
        match self.slot(path) {
            Some(Slot::Number(x)) => *x = value,
            Some(Slot::Optional(x)) => *x = Some(value),
            None => return false,
        }
        true
    }

    /// [`Case::with_numbers`] through the JSON form, the definition of a path.
    fn with_numbers_json(
        &self,
        changes: &[(&str, f64)],
        budget: &Budget,
    ) -> Result<Case, SetError> {
        let unknown = |path: &str| SetError::Path(PathError::Unknown(path.into()));
        let mut doc = serde_json::to_value(self).map_err(|_| unknown(""))?;
        for &(path, value) in changes {
            let slot = doc
                .pointer_mut(&pointer(path))
                .ok_or_else(|| unknown(path))?;
            if !(slot.is_number() || slot.is_null()) {
                return Err(SetError::Path(PathError::NotNumeric(path.into())));
            }
            *slot = serde_json::Number::from_f64(value)
                .map(serde_json::Value::Number)
                .ok_or_else(|| {
                    SetError::Path(PathError::Invalid {
                        path: path.into(),
                        value,
                        reason: "not a finite number".into(),
                    })
                })?;
        }
        Case::from_value(doc, budget).map_err(SetError::Invalid)
    }
}

/// Why [`Case::with_numbers`] gave no case.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// A path names no numeric field, or a value is not a finite number.
    #[error(transparent)]
    Path(PathError),
    /// Every field was set, and the case they give is invalid.
    #[error("{0}")]
    Invalid(CaseError),
}

impl SetError {
    /// The error of setting the one field `path` to `value`.
    fn for_one(self, path: &str, value: f64) -> PathError {
        match self {
            SetError::Path(e) => e,
            SetError::Invalid(e) => invalid_case(path, value, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn get_and_set() {
        let c = Case::reference();
        assert_eq!(c.number_at("valves.rv1.diameter").unwrap(), 0.03);
        let d = c
            .with_number("valves.rv1.diameter", 0.04, &Budget::default())
            .unwrap();
        assert_eq!(d.valves.rv1.diameter, Some(0.04));
        assert_eq!(c.number_at("mechanics.tackle_ratio").unwrap(), 8.0);
        assert!(matches!(
            c.number_at("valves.rv9.diameter"),
            Err(PathError::Unknown(_))
        ));
        assert!(matches!(
            c.number_at("cylinder.drive_side"),
            Err(PathError::NotNumeric(_))
        ));
        assert!(matches!(
            c.with_number("control.braking_length", -1.0, &Budget::default()),
            Err(PathError::Invalid { .. })
        ));
    }

    /// The cases the typed paths are checked on: the reference, and variants that give
    /// the optional numbers and RV2's re-open rules their values.
    fn variants() -> Vec<Case> {
        let reference = Case::reference();
        let mut delay = reference.clone();
        delay.control.rv2_reopen = Rv2Reopen::Delay { time: 0.01 };
        delay.control.lock_release_pressure = Some(3e5);
        delay.limits.max_pressure = Some(4e6);
        let mut position = reference.clone();
        position.control.rv2_reopen = Rv2Reopen::Position {
            braking_length: 0.4,
        };
        let mut iso = reference.clone();
        for v in [&mut iso.valves.rv1, &mut iso.valves.rv2] {
            v.diameter = None;
            v.sonic_conductance = Some(4e-8);
            v.critical_ratio = Some(0.4);
        }
        let mut unfilled = reference.clone();
        unfilled.initial.drive_temperature = None;
        unfilled.receiver.temperature = None;
        vec![reference, delay, position, iso, unfilled]
    }

    /// The dot paths of every number and null of a JSON document.
    fn numeric_leaves(value: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
        match value {
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    numeric_leaves(v, &prefixed(prefix, k), out);
                }
            }
            serde_json::Value::Number(_) | serde_json::Value::Null => out.push(prefix.into()),
            _ => {}
        }
    }

    fn prefixed(prefix: &str, key: &str) -> String {
        if prefix.is_empty() {
            key.into()
        } else {
            format!("{prefix}.{key}")
        }
    }

    /// Every number of the JSON form is a typed path but the integers; every typed path
    /// is a number of some variant's JSON form (no misspelt path).
    #[test]
    fn the_typed_paths_are_the_json_forms_numbers() {
        const INTEGERS: [&str; 3] = ["solver.cells_radial", "solver.order", "solver.frames"];
        let mut seen = std::collections::HashSet::new();
        for case in variants() {
            let mut leaves = Vec::new();
            numeric_leaves(&serde_json::to_value(&case).unwrap(), "", &mut leaves);
            for leaf in leaves {
                assert!(
                    TYPED_PATHS.contains(&leaf.as_str()) || INTEGERS.contains(&leaf.as_str()),
                    "{leaf} is a number of the JSON form but not a typed path"
                );
                seen.insert(leaf);
            }
        }
        for path in TYPED_PATHS {
            assert!(seen.contains(*path), "{path} is no number of any variant");
        }
    }

    /// Read and set through the struct, every typed path gives what the JSON form gives:
    /// the same value, the same case (and canonical hash), the same error, for a value
    /// that keeps the case valid, ones that break it, and non-finite ones.
    #[test]
    fn typed_paths_read_and_set_as_the_json_form() {
        let budget = Budget::default();
        let mut paths: Vec<&str> = TYPED_PATHS.to_vec();
        paths.extend([
            "solver.frames",
            "solver.eddy_viscosity",
            "valves.rv9.delay",
            "gas",
        ]);
        for case in variants() {
            for path in &paths {
                let read = case.number_at(path);
                assert_eq!(read, case.number_at_json(path), "{path}");
                let x = read.clone().unwrap_or(1.0);
                for value in [x * 1.1 + 1e-3, -x - 1.0, 0.0, 1e30, f64::NAN, f64::INFINITY] {
                    let typed = case.with_number(path, value, &budget);
                    let json = case
                        .with_numbers_json(&[(path, value)], &budget)
                        .map_err(|e| e.for_one(path, value));
                    match (&typed, &json) {
                        (Ok(a), Ok(b)) => {
                            assert_eq!(a, b, "{path} = {value}");
                            assert_eq!(a.canonical_hash(), b.canonical_hash());
                        }
                        // Debug, not ==: an error's value may be NaN.
                        _ => assert_eq!(format!("{typed:?}"), format!("{json:?}"), "{path}"),
                    }
                }
            }
        }
    }

    /// Several fields set at once and validated once, as a study's design sets its
    /// variables: the case the JSON form gives with the same values.
    #[test]
    fn several_typed_fields_set_as_the_json_form() {
        let budget = Budget::default();
        let paths = [
            "control.braking_length",
            "valves.rv1.diameter",
            "valves.rv2.delay",
        ];
        for case in variants() {
            for values in [
                [0.7, 0.05, 0.02],
                [2.0, 0.01, 0.0],
                [-1.0, 0.05, 0.02],
                [0.7, -0.05, 1.0],
            ] {
                let typed = case
                    .with_numbers_typed(paths.iter().copied().zip(values), &budget)
                    .expect("typed paths");
                let mut doc = serde_json::to_value(&case).unwrap();
                for (path, x) in paths.iter().zip(values) {
                    *doc.pointer_mut(&pointer(path)).unwrap() = serde_json::json!(x);
                }
                let json = Case::from_value(doc, &budget);
                match (&typed, &json) {
                    (Ok(a), Ok(b)) => assert_eq!(a, b),
                    (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                    _ => panic!("{values:?}: {typed:?} against {json:?}"),
                }
                // The JSON form of the set, validated once, is the same case or error.
                let changes: Vec<(&str, f64)> = paths.iter().copied().zip(values).collect();
                let set = case.with_numbers_json(&changes, &budget);
                match (&typed, &set) {
                    (Ok(a), Ok(b)) => assert_eq!(a, b),
                    (Err(a), Err(SetError::Invalid(b))) => assert_eq!(a.to_string(), b.to_string()),
                    _ => panic!("{values:?}: {typed:?} against {set:?}"),
                }
            }
            assert!(case
                .with_numbers_typed([("solver.frames", 3.0)], &budget)
                .is_none());
            assert!(case
                .with_numbers_typed([("control.braking_length", f64::NAN)], &budget)
                .is_none());
        }
    }
}
