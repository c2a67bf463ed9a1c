//! Lumped runs per second on the reference case (issue 2's target: ≥ 200 runs/s on one
//! core). `cargo bench --bench lumped`; criterion prints the time per run, and this
//! bench prints the rate.

use catapult::case::Case;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn reference(c: &mut Criterion) {
    let case = Case::reference();
    let mut group = c.benchmark_group("lumped");
    group.throughput(Throughput::Elements(1));
    group.bench_function("reference_case_run", |b| {
        b.iter(|| catapult::solver::run(std::hint::black_box(&case), &Default::default()).unwrap())
    });
    group.finish();
    // One explicit rate line, for the README: per wall second and per CPU second of this
    // (single-threaded) process, which stays meaningful on a loaded machine.
    let n = 400;
    let (wall, cpu) = (std::time::Instant::now(), cpu_seconds());
    for _ in 0..n {
        catapult::solver::run(&case, &Default::default()).unwrap();
    }
    let wall = wall.elapsed().as_secs_f64();
    let line = match (cpu, cpu_seconds()) {
        (Some(a), Some(b)) => format!(", {:.0} runs per CPU second", n as f64 / (b - a)),
        _ => String::new(),
    };
    println!(
        "lumped reference case: {:.0} runs/s wall{line}",
        n as f64 / wall
    );
}

/// User + system CPU time of this process (s), from /proc (Linux); None elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit(')').next()?.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

criterion_group!(benches, reference);
criterion_main!(benches);
