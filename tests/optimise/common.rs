//! Helpers shared by the study modules: the example studies, a local evaluator, a
//! study document's field errors.

use catapult::case::{Budget, CaseError};
use catapult::optimise::{LocalEvaluator, Study};

pub fn example(name: &str) -> Study {
    let path = format!("{}/examples/study-{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("example study");
    Study::from_json(&text, &Budget::default()).expect("example study is valid")
}

pub fn evaluator() -> LocalEvaluator {
    LocalEvaluator::new(0).expect("thread pool")
}

pub fn field_errors(value: serde_json::Value) -> Vec<String> {
    match Study::from_value(value, &Budget::default()) {
        Err(CaseError::Invalid(errors)) => errors.0.into_iter().map(|e| e.path).collect(),
        other => panic!("expected field errors, got {other:?}"),
    }
}
