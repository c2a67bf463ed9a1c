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
    // One explicit rate line, for the README.
    let n = 200;
    let start = std::time::Instant::now();
    for _ in 0..n {
        catapult::solver::run(&case, &Default::default()).unwrap();
    }
    let rate = n as f64 / start.elapsed().as_secs_f64();
    println!("lumped reference case: {rate:.0} runs/s on one core");
}

criterion_group!(benches, reference);
criterion_main!(benches);
