//! Throughput of a design-of-experiments sweep: the example study's 1000-sample Latin
//! hypercube over the three damper variables, lumped solver, on the local evaluator.
//! Prints evaluations per second. Then the robust study (`examples/study-robust.json`:
//! 600 designs × 5 scenarios = 3000 lumped runs, Nelder–Mead with its global search),
//! wall time and CPU time (the process's user + system time, which other load on the
//! machine does not inflate).
//!
//! `cargo bench --bench optimise` (or `-- --samples N --threads N --designs N`).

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
    robust_study(threads);
}

/// The 1-, 5- and 15-minute load averages (`/proc/loadavg`), to read the wall time by.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// CPU seconds (user + system) of this process so far.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command's closing parenthesis: utime is the 12th, stime the 13th.
    let rest = stat.rsplit(')').next().unwrap_or("");
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn robust_study(threads: usize) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/study-robust.json");
    let text = std::fs::read_to_string(path).expect("examples/study-robust.json");
    let mut study = Study::from_json(&text, &Budget::default()).expect("valid study");
    if let Some(n) = arg("--designs") {
        study.max_evaluations = n;
    }
    let evaluator = LocalEvaluator::new(threads).expect("thread pool");
    let (cpu, started) = (cpu_seconds(), Instant::now());
    let result = run_study(&study, &evaluator, &StudyHooks::default()).expect("study runs");
    let (seconds, cpu) = (started.elapsed().as_secs_f64(), cpu_seconds() - cpu);
    let runs = evaluator.solver_runs();
    println!(
        "robust study: {} designs, {runs} lumped runs in {seconds:.2} s wall, {cpu:.2} s CPU \
         ({:.0} runs per CPU second), load average {} (wall time is shared with whatever \
         else runs on the machine; CPU time is this process's own)",
        result.evaluations.len(),
        runs as f64 / cpu,
        load_average()
    );
    println!("{}", result.message);
}
