//! Lumped run rates on the reference case (issue 12), per CPU second (the machine is
//! shared, so CPU time is the figure that means something) and per wall second:
//!
//! - full runs (`solver::run`, with the time series), and metrics-only runs through the
//!   batch entry point (`solver::batch::run_metrics`, one reused workspace);
//! - what a study pays per design on top of the solve: the canonical hash, the design's
//!   case (`Study::design_case`: a serde round trip and validation);
//! - a sweep study (the example's Latin hypercube over three damper variables, 4000
//!   samples by default) on the local evaluator, both cores;
//! - `catapult run examples/reference.json` as whole processes, in a loop; then as many
//!   variants of it as processes, and as one `catapult run` of them all.
//!
//! `cargo bench --bench lumped [-- --runs N --samples N --processes N --threads N --rtol K
//! --binary PATH]` (`--rtol K`: the in-process runs of the reference case at rtol 1e-K;
//! `--binary PATH`: the processes of another `catapult` build, e.g. the static one of
//! `cargo build-static`, instead of the bench's own; `--profile`: the metrics-only loop
//! alone, for `perf record`; `--sweep`: the sweep study alone, with a digest of its
//! evaluations to compare two builds' answers).
//!
//! `cargo bench --bench lumped -- --score [--detail] [--family]` prints what the
//! converged-values test checks: each oracle case's worst error at the default tolerance
//! as a multiple of its bar, and the steps and right-hand sides of the eleven cases
//! (`--family`: the same at ten multiples of the cases' rtol, 0.6 … 1.5).
//!
//! `cargo bench --bench lumped -- --metrics` prints every metric of the eleven cases to the
//! last bit (`{:?}`), to diff before and after a change that should move no answer.
//!
//! `cargo bench --bench lumped -- --trace [NAME [M]]` shows where the oracle case NAME run
//! at M × its rtol leaves its converged run: events and series differences over time.
//!
//! `cargo bench --bench lumped -- --converge [--from K]` instead tabulates the metrics of
//! the reference case and of the lumped oracle variants at rtol 1e-8 (or 1e-K) … 1e-12, as
//! relative distances from the value at 1e-12 (docs/performance.md, "The converged reference").

use catapult::case::{Budget, Case};
use catapult::optimise::{run_study, LocalEvaluator, Study, StudyHooks};
use catapult::solver::{self, batch, RunResult};
use sha2::{Digest, Sha256};
use std::hint::black_box;
use std::process::{Command, Stdio};
use std::time::Instant;

fn arg(name: &str) -> Option<usize> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

/// CPU time (s) of this process (all threads), or of its finished children.
fn rusage_cpu(who: libc::c_int) -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(who, &mut usage) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

/// CPU time (s) of this process, at nanosecond resolution.
fn process_cpu() -> f64 {
    // SAFETY: clock_gettime writes into the zeroed struct we own.
    let mut ts: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// (wall s, CPU s) of `f`.
fn measure(f: impl FnOnce()) -> (f64, f64) {
    let (wall, cpu0) = (Instant::now(), process_cpu());
    f();
    (wall.elapsed().as_secs_f64(), process_cpu() - cpu0)
}

fn report(what: &str, n: usize, unit: &str, (wall, cpu): (f64, f64)) {
    println!(
        "{what}: {n} {unit} in {wall:.2} s wall, {cpu:.2} s CPU: {:.0} {unit} per CPU second, \
         {:.0} per wall second",
        n as f64 / cpu,
        n as f64 / wall
    );
}

#[path = "../tests/physics/oracle_cases.rs"]
mod oracle_cases;
use oracle_cases::{
    converged, converged_tolerance, family_multipliers, family_runs, oracle_cases, quantile,
    worst_error, FamilyRun,
};

/// The score of the eleven cases at `multiplier` × their rtol: (steps, right-hand sides,
/// worst error / bar, where). `print` lists each case's line, `detail` every metric above
/// 0.3 of its bar.
fn score_at(
    cases: &[(&'static str, Case)],
    want: &[RunResult],
    multiplier: f64,
    print: bool,
    detail: bool,
    workspace: &mut batch::Workspace,
) -> (u64, u64, f64, String) {
    let (mut steps, mut rhs) = (0, 0);
    let mut worst = (0.0f64, String::new());
    for ((name, case), want) in cases.iter().zip(want) {
        let mut case = case.clone();
        case.solver.rtol *= multiplier;
        let got = batch::run_metrics(&case, workspace).expect("run");
        if detail {
            for metric in catapult::solver::Metrics::NAMES
                .into_iter()
                .filter(|n| !n.ends_with("balance_error"))
            {
                let (Some(g), Some(w)) = (got.metrics.get(metric), want.metrics.get(metric)) else {
                    continue;
                };
                let ratio = (g - w).abs() / w.abs() / converged_tolerance(metric);
                if ratio > 0.3 {
                    println!("    {name:24} {metric:32} {ratio:6.2}");
                }
            }
        }
        let case_worst = worst_error(&got.metrics, &want.metrics);
        if print {
            println!(
                "{name:24} steps/rhs {:5}/{:6}  worst {:5.2} of the bar ({})",
                got.stats.steps, got.stats.rhs_evaluations, case_worst.0, case_worst.1
            );
        }
        steps += got.stats.steps;
        rhs += got.stats.rhs_evaluations;
        if case_worst.0 > worst.0 {
            worst = (case_worst.0, format!("{name}: {}", case_worst.1));
        }
    }
    (steps, rhs, worst.0, worst.1)
}

/// `--score`: each case's metrics at the default tolerance against the same case at rtol
/// 1e-11, the worst error as a multiple of its bar (`converged_tolerance`), and the steps
/// and right-hand sides the eleven cases take at the default tolerance. `--family` instead
/// scores the cases with their rtol scaled by each of 0.6 … 1.5 (the bar is a lottery
/// at one tolerance: docs/performance.md, "Fourth session"); `--distribution` gives what
/// the test asserts on.
fn score() {
    // `--detail` also lists every metric above 0.3 of its bar.
    let detail = std::env::args().any(|a| a == "--detail");
    let mut workspace = batch::Workspace::default();
    let cases = oracle_cases();
    let want = converged(&cases, &mut workspace);
    if std::env::args().any(|a| a == "--distribution") {
        distribution(&cases, &want, detail, &mut workspace);
        return;
    }
    if std::env::args().any(|a| a == "--family") {
        let (mut passed, mut total, mut worst) = (0, 0, 0.0f64);
        for m in [0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.1, 1.2, 1.5] {
            let (steps, rhs, w, at) = score_at(&cases, &want, m, false, detail, &mut workspace);
            println!("rtol x {m:4}: {steps} steps, {rhs} right-hand sides; worst {w:6.2} of the bar ({at})");
            passed += usize::from(w <= 1.0);
            total += rhs;
            worst = worst.max(w);
        }
        println!("family: passes at {passed} of 10 multipliers, worst {worst:.2}, {total} right-hand sides in all");
        return;
    }
    let (steps, rhs, worst, at) = score_at(&cases, &want, 1.0, true, detail, &mut workspace);
    println!(
        "{} cases: {steps} steps, {rhs} right-hand sides; worst {worst:.3} of the bar ({at})",
        cases.len()
    );
}

/// `--score --distribution [--multipliers N]`: the bar as a distribution. The eleven
/// cases at N (default 48) rtol multipliers spread over 0.5 … 2 (`family_multipliers`),
/// at the cases' rtol and at a tenth of it: the quantiles of the runs' worst error / bar,
/// how many runs pass, and by how much the errors fall with the tolerance
/// (`lumped_oracles::metric_errors_are_a_distribution_that_scales_with_the_tolerance`
/// asserts on the same figures). `--detail`: each case's median and worst.
fn distribution(
    cases: &[(&'static str, Case)],
    want: &[RunResult],
    detail: bool,
    workspace: &mut batch::Workspace,
) {
    let multipliers = family_multipliers(arg("--multipliers").unwrap_or(48));
    let mut medians = Vec::new();
    for scale in [1.0, 0.1] {
        let runs = family_runs(cases, want, scale, &multipliers, workspace);
        let rhs: u64 = runs.iter().map(|r| r.rhs).sum();
        let passed = runs.iter().filter(|r| r.worst <= 1.0).count();
        let worst = runs
            .iter()
            .max_by(|a, b| a.worst.total_cmp(&b.worst))
            .expect("runs");
        println!(
            "rtol x {scale:3} x [0.5, 2): {} runs, {rhs} right-hand sides; worst / bar: median \
             {:.3}, p75 {:.3}, p90 {:.3}, p95 {:.3}, max {:.2} ({}: {} at x {:.3}); {passed} pass",
            runs.len(),
            quantile(&runs, 0.5),
            quantile(&runs, 0.75),
            quantile(&runs, 0.9),
            quantile(&runs, 0.95),
            worst.worst,
            worst.case,
            worst.metric,
            worst.multiplier
        );
        if detail {
            for (name, _) in cases {
                let of: Vec<FamilyRun> = runs.iter().filter(|r| r.case == *name).cloned().collect();
                println!(
                    "    {name:24} median {:.3}, max {:.3}",
                    quantile(&of, 0.5),
                    quantile(&of, 1.0)
                );
            }
        }
        medians.push((quantile(&runs, 0.5), quantile(&runs, 0.9)));
    }
    println!(
        "the errors fall with the tolerance: median x {:.1}, p90 x {:.1} at a tenth of the rtol",
        medians[0].0 / medians[1].0,
        medians[0].1 / medians[1].1
    );
}

/// `--metrics`: every metric, the steps and the right-hand sides of each oracle case at the
/// default tolerance, to the last bit (`{:?}`), to check that a change moves no answer.
fn dump_metrics() {
    let mut workspace = batch::Workspace::default();
    for (name, case) in oracle_cases() {
        let got = batch::run_metrics(&case, &mut workspace).expect("run");
        println!(
            "## {name}: steps/rhs {}/{}",
            got.stats.steps, got.stats.rhs_evaluations
        );
        for metric in catapult::solver::Metrics::NAMES {
            println!("{metric:32} {:?}", got.metrics.get(metric));
        }
    }
}

/// `--converge`: each oracle case's metrics at the default tolerance and at tighter
/// ones, as relative differences from the tightest (the converged value).
fn converge() {
    // `--from K` starts the table at rtol 1e-K (default 8, the case default).
    let from = arg("--from").unwrap_or(8).clamp(1, 12) as i32;
    let tolerances: Vec<f64> = (from..=12).map(|k| 10f64.powi(-k)).collect();
    let mut workspace = batch::Workspace::default();
    for (name, case) in oracle_cases() {
        let results: Vec<_> = tolerances
            .iter()
            .map(|&rtol| {
                let mut c = case.clone();
                c.solver.rtol = rtol;
                batch::run_metrics(&c, &mut workspace).expect("run")
            })
            .collect();
        let stats: Vec<String> = results
            .iter()
            .map(|r| format!("{}/{}", r.stats.steps, r.stats.rhs_evaluations))
            .collect();
        println!("## {name}: steps/rhs {}", stats.join(" "));
        let best = results.last().expect("a tolerance");
        for metric in catapult::solver::Metrics::NAMES {
            let Some(want) = best.metrics.get(metric) else {
                continue;
            };
            let errs: Vec<String> = results
                .iter()
                .map(|r| {
                    let got = r.metrics.get(metric).unwrap_or(f64::NAN);
                    format!("{:9.1e}", (got - want).abs() / want.abs().max(1e-300))
                })
                .collect();
            println!("{metric:32} {want:>22.15e} {}", errs.join(" "));
        }
    }
}

/// `--trace [NAME [M]]`: where a run at M × its rtol (default 0.85) leaves the converged
/// one (rtol 1e-11), for the oracle case NAME (default "rail losses"): both runs' logged
/// events side by side, then the differences of their series at every 40th row (and
/// every other row from 8 to 30 ms, the piston's start off the drive cover).
fn trace() {
    let args: Vec<String> = std::env::args().collect();
    let at = args.iter().position(|a| a == "--trace").unwrap_or(0);
    let which = args.get(at + 1).cloned().unwrap_or("rail losses".into());
    let m: f64 = args
        .get(at + 2)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.85);
    let (_, case) = oracle_cases()
        .into_iter()
        .find(|(n, _)| *n == which)
        .expect("an oracle case's name");
    let mut a = case.clone();
    a.solver.rtol *= m;
    let mut b = case.clone();
    b.solver.rtol = 1e-11;
    let ra = solver::run(&a, &Default::default()).expect("run");
    let rb = solver::run(&b, &Default::default()).expect("run");
    for (ea, eb) in ra.result.events.iter().zip(&rb.result.events) {
        println!(
            "event {:>16} {:.12} {:>16} {:.12} dt {:9.1e}",
            ea.detail,
            ea.t,
            eb.detail,
            eb.t,
            ea.t - eb.t
        );
    }
    let (sa, sb) = (&ra.series, &rb.series);
    let mut i = 0;
    let mut j = 0;
    while i < sa.t.len() && j < sb.t.len() {
        if (sa.t[i] - sb.t[j]).abs() < 1e-12 {
            if i % 40 == 0 || (sa.t[i] > 0.008 && sa.t[i] < 0.03 && i % 2 == 0) {
                println!("t {:.4} dx {:9.1e} dv {:9.1e} dpd {:9.1e} dpc {:9.1e} dpr {:9.1e} dTd {:9.1e} dTc {:9.1e} x {:.4} v {:8.3} pd {:8.0} pc {:8.0} fr2 {:.3}",
                    sa.t[i], sa.x[i]-sb.x[j], sa.v[i]-sb.v[j], (sa.p_drive[i]-sb.p_drive[j])/sb.p_drive[j],
                    (sa.p_cushion[i]-sb.p_cushion[j])/sb.p_cushion[j], (sa.p_receiver[i]-sb.p_receiver[j])/sb.p_receiver[j],
                    (sa.T_drive[i]-sb.T_drive[j])/sb.T_drive[j], (sa.T_cushion[i]-sb.T_cushion[j])/sb.T_cushion[j],
                    sb.x[j], sb.v[j], sb.p_drive[j], sb.p_cushion[j], sb.f_rv2[j]);
            }
            i += 1;
            j += 1;
        } else if sa.t[i] < sb.t[j] {
            i += 1;
        } else {
            j += 1;
        }
    }
}

/// A design's scenarios as one batch (`batch::run_all`: each launch once) against each
/// scenario on its own (`batch::run_metrics`), one thread: the reference case and the
/// damper of examples/damper-issue-14.json (lumped), each in two scenario sets of five
/// (the nominal point and the corners): the valves' delays (RV1 and RV2 ±10%: one launch)
/// and the robust example's (RV2's delay ±10%, the receiver ±2%: three launches).
fn scenario_batches(reference: &Case, runs: usize) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/damper-issue-14.json");
    let text = std::fs::read_to_string(path).expect("examples/damper-issue-14.json");
    let mut damper = Case::from_json(&text).expect("valid case");
    damper.solver.fidelity = catapult::case::Fidelity::Lumped;
    let corners = |base: &Case, edit: &dyn Fn(&mut Case, f64, f64)| -> Vec<Case> {
        let mut cases = vec![base.clone()];
        for (a, b) in [(0.9, 0.9), (0.9, 1.1), (1.1, 0.9), (1.1, 1.1)] {
            let mut case = base.clone();
            edit(&mut case, a, b);
            cases.push(case);
        }
        cases
    };
    let delays = |c: &mut Case, a: f64, b: f64| {
        c.valves.rv1.delay *= a;
        c.valves.rv2.delay *= b;
    };
    let robust = |c: &mut Case, a: f64, b: f64| {
        c.valves.rv2.delay *= a;
        c.receiver.pressure *= 1.0 + 0.2 * (b - 1.0);
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let batches = (runs / 25).max(4);
    for (name, base) in [("reference", reference), ("damper-issue-14", &damper)] {
        for (set, edit) in [
            ("valve delays", &delays as &dyn Fn(&mut Case, f64, f64)),
            ("RV2 delay and receiver", &robust),
        ] {
            let cases = corners(base, edit);
            let mut workspace = batch::Workspace::default();
            let own = measure(|| {
                for _ in 0..batches {
                    for case in &cases {
                        black_box(batch::run_metrics(case, &mut workspace).expect("run"));
                    }
                }
            });
            let shared = measure(|| {
                pool.install(|| {
                    for _ in 0..batches {
                        black_box(batch::run_all(&cases));
                    }
                })
            });
            let n = batches * cases.len();
            println!(
                "{name}, 5 scenarios over {set}: each on its own {:.0} runs per CPU s, as one batch (shared launch) {:.0} runs per CPU s: {:.2}x",
                n as f64 / own.1,
                n as f64 / shared.1,
                own.1 / shared.1
            );
        }
    }
}

/// `examples/NAME.json`, a study.
fn example_study(name: &str) -> Study {
    let path = format!("{}/examples/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("an example study");
    Study::from_json(&text, &Budget::default()).expect("valid study")
}

/// What `f`, one design's work beside its solve, costs: `k` calls, per call.
fn per_design(what: &str, k: usize, mut f: impl FnMut()) {
    let (wall, cpu) = measure(|| {
        for _ in 0..k {
            f();
        }
    });
    println!(
        "per-design overheads: {what} {:.1} µs CPU ({:.1} wall)",
        cpu / k as f64 * 1e6,
        wall / k as f64 * 1e6
    );
}

/// The sweep study of `--samples` (default 4000) on the local evaluator (`--threads`, 0 =
/// one per core): its rate, and a digest of every evaluation (the JSON of the study's
/// evaluations through SHA-256), so two builds can be checked to give the same answers.
fn sweep_study(mut study: Study) {
    let samples = arg("--samples").unwrap_or(4000);
    study.samples = Some(samples);
    study.max_evaluations = samples;
    let threads = arg("--threads").unwrap_or(0);
    let evaluator = LocalEvaluator::new(threads).expect("thread pool");
    let mut result = None;
    let t = measure(|| {
        result = Some(run_study(&study, &evaluator, &StudyHooks::default()).expect("sweep"));
    });
    let evaluations = result.iter().flat_map(|r| &r.evaluations);
    let failed = evaluations.clone().filter(|e| e.error.is_some()).count();
    let json = serde_json::to_vec(&evaluations.collect::<Vec<_>>()).expect("evaluations");
    let digest: String = Sha256::digest(&json)
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect();
    report(
        &format!(
            "sweep study ({samples} LHS samples, {failed} failed, {} threads, evaluations {digest})",
            if threads == 0 {
                rayon::current_num_threads()
            } else {
                threads
            }
        ),
        samples,
        "evaluations",
        t,
    );
}

fn main() {
    if std::env::args().any(|a| a == "--trace") {
        trace();
        return;
    }
    if std::env::args().any(|a| a == "--score") {
        score();
        return;
    }
    if std::env::args().any(|a| a == "--metrics") {
        dump_metrics();
        return;
    }
    if std::env::args().any(|a| a == "--converge") {
        converge();
        return;
    }
    // `--case FILE` runs that case (say a feasible design, whose rest on the cushion
    // cover is the stiff phase) instead of the reference.
    let args: Vec<String> = std::env::args().collect();
    let mut case = match args.iter().position(|a| a == "--case") {
        Some(i) => {
            let path = args.get(i + 1).expect("--case FILE");
            let text = std::fs::read_to_string(path).expect("a readable case file");
            Case::from_json(&text).expect("a valid case")
        }
        None => Case::reference(),
    };
    // `--rtol K` runs the reference case at rtol 1e-K instead of its own.
    if let Some(k) = arg("--rtol") {
        case.solver.rtol = 10f64.powi(-(k.min(14) as i32));
    }
    let runs = arg("--runs").unwrap_or(3000);
    if std::env::args().any(|a| a == "--sweep") {
        // `--sweep`: the sweep study alone (its rate and its evaluations' digest).
        sweep_study(example_study("study-sweep"));
        return;
    }
    if std::env::args().any(|a| a == "--profile") {
        // `--profile`: the metrics-only loop alone, for `perf record`.
        let mut workspace = batch::Workspace::default();
        let t = measure(|| {
            for _ in 0..runs {
                black_box(batch::run_metrics(black_box(&case), &mut workspace).expect("run"));
            }
        });
        report(
            &format!(
                "{}, metrics only",
                if args.iter().any(|a| a == "--case") {
                    "the --case"
                } else {
                    "reference case"
                }
            ),
            runs,
            "runs",
            t,
        );
        return;
    }

    let full = (runs / 4).max(1);
    let t = measure(|| {
        for _ in 0..full {
            black_box(solver::run(black_box(&case), &Default::default()).expect("run"));
        }
    });
    report("reference case, full runs (with series)", full, "runs", t);

    let mut workspace = batch::Workspace::default();
    let t = measure(|| {
        for _ in 0..runs {
            black_box(batch::run_metrics(black_box(&case), &mut workspace).expect("run"));
        }
    });
    report(
        "reference case, batch::run_metrics (metrics only)",
        runs,
        "runs",
        t,
    );
    let hash = case.canonical_hash();
    let t = measure(|| {
        for _ in 0..runs {
            black_box(
                batch::run_metrics_hashed(black_box(&case), hash.clone(), &mut workspace)
                    .expect("run"),
            );
        }
    });
    report(
        "reference case, batch::run_metrics_hashed (hash known)",
        runs,
        "runs",
        t,
    );

    scenario_batches(&case, runs);

    // The fixed cost of a run: the reference case to t_end = 1 µs (its 20 steps of at
    // most t_end / 20, and the set-up: model, controller, tolerances, hash, result).
    let mut short = case.clone();
    short.solver.t_end = 1e-6;
    let k = 20_000;
    let (wall, cpu) = measure(|| {
        for _ in 0..k {
            black_box(batch::run_metrics(black_box(&short), &mut workspace).expect("run"));
        }
    });
    println!(
        "per-run fixed cost: a run to t_end = 1 µs (20 steps) {:.1} µs CPU ({:.1} wall)",
        cpu / k as f64 * 1e6,
        wall / k as f64 * 1e6
    );

    let study = example_study("study-sweep");
    per_design("Case::canonical_hash", 20_000, || {
        black_box(black_box(&case).canonical_hash());
    });
    let values = [0.72, 0.03, 0.06];
    per_design("Study::design_case", 5_000, || {
        black_box(study.design_case(black_box(&values)).expect("design"));
    });

    // A robust design's cases: the design's, then its scenarios' (the robust example's
    // nominal point and four corners over RV2's delay and the supply pressure).
    let robust = example_study("study-robust");
    let tolerances = robust.robustness.clone().expect("a robust study");
    let values: Vec<f64> = robust
        .variables
        .iter()
        .map(|v| (v.lower + v.upper) / 2.0)
        .collect();
    let scenario_cases = || {
        let design = robust.design_case(black_box(&values)).expect("design");
        tolerances
            .scenario_cases(&design, &Budget::default())
            .expect("scenarios")
    };
    per_design(
        &format!(
            "a robust design's {} scenario cases",
            scenario_cases().len()
        ),
        2_000,
        || {
            black_box(scenario_cases());
        },
    );

    sweep_study(study);

    let processes = arg("--processes").unwrap_or(300);
    // `--binary PATH`: time another build of `catapult` (e.g. the static one of
    // `cargo build-static`) instead of the one cargo built for this bench.
    let args: Vec<String> = std::env::args().collect();
    let binary = args
        .iter()
        .position(|a| a == "--binary")
        .and_then(|i| args.get(i + 1))
        .map_or(env!("CARGO_BIN_EXE_catapult"), String::as_str);
    let reference = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/reference.json");
    processes_timed(
        &format!("`{binary} run examples/reference.json` as whole processes (CPU of the children)"),
        processes,
        || {
            for _ in 0..processes {
                catapult_run(binary, &[reference]);
            }
        },
    );
    several_cases(binary, processes);
}

/// Report `f`'s `n` runs of `catapult` processes: wall time and the children's CPU.
fn processes_timed(what: &str, n: usize, f: impl FnOnce()) {
    let (wall, children) = (Instant::now(), rusage_cpu(libc::RUSAGE_CHILDREN));
    f();
    report(
        what,
        n,
        "runs",
        (
            wall.elapsed().as_secs_f64(),
            rusage_cpu(libc::RUSAGE_CHILDREN) - children,
        ),
    );
}

/// One `binary run ARGS…` process, its output discarded; it must succeed.
fn catapult_run<S: AsRef<std::ffi::OsStr>>(binary: &str, args: &[S]) {
    let status = Command::new(binary)
        .arg("run")
        .args(args)
        .stdout(Stdio::null())
        .status()
        .expect("spawn catapult");
    assert!(status.success());
}

/// `n` variants of the reference case (RV2's diameter 30 mm + 0.1 mm steps, so no two
/// share a launch), run as `n` processes of `binary` and then as one `binary run` of
/// them all.
fn several_cases(binary: &str, n: usize) {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let files: Vec<std::ffi::OsString> = (0..n)
        .map(|i| {
            let mut case = Case::reference();
            case.name = format!("variant-{i}");
            case.valves.rv2.diameter = Some(0.03 + 1e-4 * i as f64);
            let path = dir.path().join(format!("{i:05}.json"));
            std::fs::write(&path, serde_json::to_vec(&case).expect("case JSON"))
                .expect("writing a case");
            path.into_os_string()
        })
        .collect();
    processes_timed(
        &format!("{n} variants of the reference case as {n} processes"),
        n,
        || {
            for file in &files {
                catapult_run(binary, std::slice::from_ref(file));
            }
        },
    );
    let mut all = files.clone();
    all.extend(["--threads".into(), "2".into()]);
    processes_timed(
        &format!("the same {n} variants as one `catapult run` of them all (2 threads)"),
        n,
        || catapult_run(binary, &all),
    );
}
