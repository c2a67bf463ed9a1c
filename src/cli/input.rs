//! Reading the documents a command is given: a path or `-` (stdin), one JSON loader
//! with command-line overrides for cases and studies alike.

use super::error::CliError;
use anyhow::Context;
use catapult::case::{Case, CaseError, Fidelity};
use catapult::optimise::Study;
use serde_json::Value;
use std::path::Path;

/// The text at `path`; `-` reads stdin.
pub fn read_input(path: &Path) -> anyhow::Result<String> {
    if path.as_os_str() == "-" {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s)?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
    }
}

/// A command-line override of one field of a document: its key path and its value.
pub struct Override {
    pub path: &'static [&'static str],
    pub value: Value,
}

/// Set `path` to `value` in `document`, making the objects on the way; a part of the
/// path that is not an object is left alone (validation then names it).
fn apply(document: &mut Value, path: &[&str], value: Value) {
    let Some((last, parents)) = path.split_last() else {
        return;
    };
    let mut at = document;
    for key in parents {
        let Some(obj) = at.as_object_mut() else {
            return;
        };
        at = obj
            .entry(key.to_string())
            .or_insert_with(|| serde_json::json!({}));
    }
    if let Some(obj) = at.as_object_mut() {
        obj.insert(last.to_string(), value);
    }
}

/// The document at `path` (JSON; `-` reads stdin) with `overrides` applied, parsed by
/// `parse`: `Ok(Err(..))` for a document that is not valid (malformed JSON, or its field
/// errors), `Err` when it cannot be read.
pub fn load_document<T>(
    path: &Path,
    overrides: impl IntoIterator<Item = Override>,
    parse: impl FnOnce(Value) -> Result<T, CaseError>,
) -> anyhow::Result<Result<T, CaseError>> {
    let text = read_input(path)?;
    let mut value: Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return Ok(Err(CaseError::Syntax(e.to_string()))),
    };
    for o in overrides {
        apply(&mut value, o.path, o.value);
    }
    Ok(parse(value))
}

/// The case at `path`, `solver.fidelity` overridden by `fidelity`.
pub fn valid_case(path: &Path, fidelity: Option<Fidelity>) -> Result<Case, CliError> {
    let fidelity = fidelity.map(|f| Override {
        path: &["solver", "fidelity"],
        value: serde_json::json!(f.as_str()),
    });
    load_document(path, fidelity, |v| Case::from_value(v, &Default::default()))?
        .map_err(|e| CliError::Invalid(format!("invalid case {}:\n{e}", path.display())))
}

/// The study at `path`, `max_evaluations` overridden.
pub fn valid_study(path: &Path, max_evaluations: Option<usize>) -> Result<Study, CliError> {
    let cap = max_evaluations.map(|n| Override {
        path: &["max_evaluations"],
        value: serde_json::json!(n),
    });
    load_document(path, cap, |v| Study::from_value(v, &Default::default()))?
        .map_err(|e| CliError::Invalid(format!("invalid study {}:\n{e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_make_the_objects_on_the_way_and_leave_non_objects_alone() {
        let mut doc = serde_json::json!({"name": "x"});
        apply(
            &mut doc,
            &["solver", "fidelity"],
            serde_json::json!("lumped"),
        );
        assert_eq!(doc["solver"]["fidelity"], "lumped");
        apply(&mut doc, &["max_evaluations"], serde_json::json!(5));
        assert_eq!(doc["max_evaluations"], 5);
        // `solver` given as a string: not replaced, so validation reports it.
        let mut doc = serde_json::json!({"solver": "fast"});
        apply(
            &mut doc,
            &["solver", "fidelity"],
            serde_json::json!("lumped"),
        );
        assert_eq!(doc, serde_json::json!({"solver": "fast"}));
        let mut doc = serde_json::json!([1]);
        apply(&mut doc, &["max_evaluations"], serde_json::json!(5));
        assert_eq!(doc, serde_json::json!([1]));
    }
}
