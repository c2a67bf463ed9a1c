//! Throughput of a design-of-experiments sweep: the example study's 1000-sample Latin
//! hypercube over the three damper variables, lumped solver, on the local evaluator.
//! Prints evaluations per second.
//!
//! `cargo bench --bench optimise` (or `-- --samples N --threads N`).

use catapult::case::Budget;
use catapult::optimise::{run_study, LocalEvaluator, Study, StudyHooks};
use std::time::Instant;

fn arg(name: &str) -> Option<usize> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/study-sweep.json");
    let text = std::fs::read_to_string(path).expect("examples/study-sweep.json");
    let mut study = Study::from_json(&text, &Budget::default()).expect("valid study");
    if let Some(n) = arg("--samples") {
        study.samples = Some(n);
        study.max_evaluations = n;
    }
    let threads = arg("--threads").unwrap_or(0);
    let evaluator = LocalEvaluator::new(threads).expect("thread pool");
    let started = Instant::now();
    let result = run_study(&study, &evaluator, &StudyHooks::default()).expect("sweep runs");
    let seconds = started.elapsed().as_secs_f64();
    let n = result.evaluations.len();
    let failed = result
        .evaluations
        .iter()
        .filter(|e| e.error.is_some())
        .count();
    println!(
        "sweep: {n} lumped evaluations ({failed} failed) in {seconds:.2} s on {} threads: \
         {:.1} evaluations/s",
        if threads == 0 {
            rayon::current_num_threads()
        } else {
            threads
        },
        n as f64 / seconds
    );
    println!("{}", result.message);
}
