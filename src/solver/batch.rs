//! The batch entry point: many runs, metrics only, with no per-run overhead beyond the
//! solve itself. For sweeps, robust scenarios and the live bench's preview.
//!
//! What a batch run skips, next to [`super::run`]:
//! - the time series, and every snapshot of the launcher it would take (the metrics are
//!   tracked on the integrator's continuous extension exactly as in a full run, so they
//!   are the same numbers);
//! - validation: a [`Case`] is validated when it is made ([`Case::from_value`] and the
//!   study's design cases), and the solver does not check it again;
//! - the canonical hash, when the caller already has it ([`run_metrics_hashed`]: a cache
//!   that looked the case up by its hash passes the hash on instead of recomputing it);
//! - allocation: a [`Workspace`] carries the run loop's buffers from one run to the next.
//!
//! ```
//! use catapult::case::Case;
//! use catapult::solver::batch::{run_metrics, Workspace};
//!
//! let base = Case::reference();
//! let mut workspace = Workspace::default();
//! for braking_length in [0.5, 0.72, 1.0] {
//!     let mut case = base.clone();
//!     case.control.braking_length = braking_length;
//!     let result = run_metrics(&case, &mut workspace).expect("the run succeeds");
//!     assert!(result.metrics.uav_exit_speed.is_some());
//! }
//! ```

use super::driver::{self, Chambers, Launch, RunOptions, Scratch, SwitchState};
use super::{axisym, RunHooks, RunOutput, RunResult, SolverError};
use crate::case::{Case, Fidelity};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Buffers reused from one run to the next. One per thread; cheap to create.
#[derive(Debug, Default)]
pub struct Workspace {
    scratch: Scratch,
}

/// Run `case` (already validated) at its fidelity and return its result summary:
/// metrics, verdicts, events and statistics, the same as [`super::run`]'s `result`, but
/// without the time series. The canonical hash is computed here.
pub fn run_metrics(case: &Case, workspace: &mut Workspace) -> Result<RunResult, SolverError> {
    run_with(case, None, &RunHooks::default(), workspace)
}

/// [`run_metrics`] for a case whose canonical hash ([`Case::canonical_hash`]) the caller
/// already has; it goes into the result as is.
pub fn run_metrics_hashed(
    case: &Case,
    case_hash: String,
    workspace: &mut Workspace,
) -> Result<RunResult, SolverError> {
    run_with(case, Some(case_hash), &RunHooks::default(), workspace)
}

/// [`run_metrics`] with hooks (progress, cancel) and an optional known hash.
pub fn run_with(
    case: &Case,
    case_hash: Option<String>,
    hooks: &RunHooks,
    workspace: &mut Workspace,
) -> Result<RunResult, SolverError> {
    let options = RunOptions {
        metrics_only: true,
        case_hash,
    };
    let chambers = chambers(case, hooks)?;
    driver::simulate_with(case, chambers, hooks, options, &mut workspace.scratch)
        .map(|output| output.result)
}

/// Where `case`'s gas lives.
fn chambers(case: &Case, hooks: &RunHooks) -> Result<Chambers, SolverError> {
    Ok(match case.solver.fidelity {
        Fidelity::Lumped => Chambers::Lumped,
        Fidelity::Axisymmetric => {
            let mut field = axisym::AxisymChambers::new(case)?;
            field.set_parallel(hooks.parallel);
            Chambers::Field(Box::new(field))
        }
    })
}

/// Run every case of `cases` on the current rayon pool (one [`Workspace`] per worker),
/// metrics only, each launch once ([`run_shared`] with a cache of its own); the results
/// come back in the order of `cases`.
pub fn run_all(cases: &[Case]) -> Vec<Result<RunResult, SolverError>> {
    let cache = LaunchCache::default();
    let jobs: Vec<_> = cases
        .iter()
        .map(|case| SharedRun::new(case, None))
        .collect();
    run_shared(&jobs, &cache)
}

/// Launches kept at the reed switch, by [`driver::launch_key`], for the cases that share
/// them (see `driver::launch`). Bounded: past [`LaunchCache::CAPACITY`] states it starts
/// afresh.
#[derive(Debug, Default)]
pub struct LaunchCache {
    states: Mutex<HashMap<String, SwitchState>>,
    resumed: AtomicUsize,
}

impl LaunchCache {
    /// States kept at most (each a few kilobytes).
    pub const CAPACITY: usize = 1024;

    fn get(&self, key: &str) -> Option<SwitchState> {
        let states = self.states.lock().unwrap_or_else(|e| e.into_inner());
        states.get(key).cloned()
    }

    fn contains(&self, key: &str) -> bool {
        let states = self.states.lock().unwrap_or_else(|e| e.into_inner());
        states.contains_key(key)
    }

    fn insert(&self, key: String, state: SwitchState) {
        let mut states = self.states.lock().unwrap_or_else(|e| e.into_inner());
        if states.len() >= Self::CAPACITY {
            states.clear();
        }
        states.insert(key, state);
    }

    /// Launches kept now.
    pub fn len(&self) -> usize {
        self.states.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Runs that resumed from a kept launch so far.
    pub fn resumed(&self) -> usize {
        self.resumed.load(Ordering::Relaxed)
    }

    /// Whether none is kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One case of [`run_shared`]: the case, its canonical hash if the caller has it, and its
/// launch key.
#[derive(Debug, Clone)]
pub struct SharedRun<'c> {
    pub case: &'c Case,
    pub case_hash: Option<String>,
    launch: Option<String>,
}

impl<'c> SharedRun<'c> {
    pub fn new(case: &'c Case, case_hash: Option<String>) -> SharedRun<'c> {
        SharedRun {
            case,
            case_hash,
            launch: driver::launch_key(case),
        }
    }

    /// The case's launch key ([`driver::launch_key`]): cases with the same one share their
    /// run up to the reed switch. None: it shares with no other case.
    pub fn launch_key(&self) -> Option<&str> {
        self.launch.as_deref()
    }
}

/// [`run_metrics`] of each of `runs` on the current rayon pool, every launch once: the
/// first case of each launch that more than one of them (or none in `cache`) runs keeps
/// its state at the switch in `cache`, then every other case of that launch resumes from
/// it. The results are [`run_metrics`]'s to the bit (but the wall time), in the order of
/// `runs`.
pub fn run_shared(runs: &[SharedRun], cache: &LaunchCache) -> Vec<Result<RunResult, SolverError>> {
    run_shared_with(runs, cache, &RunHooks::default())
}

/// [`run_shared`] with hooks: every run under the hooks' budget and cancel flag (the
/// service's evaluations).
pub fn run_shared_with(
    runs: &[SharedRun],
    cache: &LaunchCache,
    hooks: &RunHooks,
) -> Vec<Result<RunResult, SolverError>> {
    shared(runs, cache, hooks, true)
        .into_iter()
        .map(|run| run.map(|output| output.result))
        .collect()
}

/// [`run_shared`] of full runs, with their series: each output is [`super::run`]'s to
/// the bit (but the wall time). For the live bench's scenarios.
pub fn run_series_shared(
    runs: &[SharedRun],
    cache: &LaunchCache,
    hooks: &RunHooks,
) -> Vec<Result<RunOutput, SolverError>> {
    shared(runs, cache, hooks, false)
}

fn shared(
    runs: &[SharedRun],
    cache: &LaunchCache,
    hooks: &RunHooks,
    metrics_only: bool,
) -> Vec<Result<RunOutput, SolverError>> {
    // A kept launch holds the series up to the switch or not: the key says which.
    let keys: Vec<Option<String>> = runs
        .iter()
        .map(|run| run.launch.as_ref().map(|k| format!("{k}/{metrics_only}")))
        .collect();
    let mut count: HashMap<&str, usize> = HashMap::new();
    for key in keys.iter().flatten() {
        *count.entry(key).or_default() += 1;
    }
    // The leaders: the first case of each launch that others will resume from.
    let mut led: HashMap<&str, usize> = HashMap::new();
    for (i, key) in keys.iter().enumerate() {
        if let Some(key) = key.as_deref() {
            if count[key] > 1 && !cache.contains(key) {
                led.entry(key).or_insert(i);
            }
        }
    }
    let mut leaders: Vec<usize> = led.into_values().collect();
    leaders.sort_unstable();
    let one = |workspace: &mut Workspace, i: usize| {
        let key = keys[i].as_deref();
        (
            i,
            run_keeping(&runs[i], key, workspace, cache, hooks, metrics_only),
        )
    };
    let first: Vec<_> = leaders
        .par_iter()
        .map_init(Workspace::default, |workspace, &i| one(workspace, i))
        .collect();
    let mut results: Vec<Option<Result<RunOutput, SolverError>>> =
        (0..runs.len()).map(|_| None).collect();
    for (i, result) in first {
        results[i] = Some(result);
    }
    let rest: Vec<_> = (0..runs.len())
        .into_par_iter()
        .filter(|&i| results[i].is_none())
        .map_init(Workspace::default, one)
        .collect();
    for (i, result) in rest {
        results[i] = Some(result);
    }
    results
        .into_iter()
        .map(|r| r.unwrap_or(Err(SolverError::Cancelled { t: 0.0 })))
        .collect()
}

/// One run that resumes from `cache`'s launch `key` when it has it, and else keeps its
/// own there.
fn run_keeping(
    run: &SharedRun,
    key: Option<&str>,
    workspace: &mut Workspace,
    cache: &LaunchCache,
    hooks: &RunHooks,
    metrics_only: bool,
) -> Result<RunOutput, SolverError> {
    let options = RunOptions {
        metrics_only,
        case_hash: run.case_hash.clone(),
    };
    let scratch = &mut workspace.scratch;
    let Some(key) = key else {
        let chambers = chambers(run.case, hooks)?;
        return driver::simulate_with(run.case, chambers, hooks, options, scratch);
    };
    if let Some(state) = cache.get(key) {
        cache.resumed.fetch_add(1, Ordering::Relaxed);
        let launch = Launch::Resume(Box::new(state));
        return driver::simulate_launch(
            run.case,
            Chambers::Lumped,
            hooks,
            options,
            scratch,
            launch,
        )
        .map(|(output, _)| output);
    }
    let (output, state) = driver::simulate_launch(
        run.case,
        Chambers::Lumped,
        hooks,
        options,
        scratch,
        Launch::Capture,
    )?;
    if let Some(state) = state {
        cache.insert(key.to_string(), state);
    }
    Ok(output)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch run is the full run without its series: the same result, field for field
    /// (but the wall time), and a reused workspace changes nothing.
    #[test]
    fn batch_result_equals_full_run() {
        let mut workspace = Workspace::default();
        for (reopen, braking) in [(None, 0.72), (Some(0.004), 1.5)] {
            let mut case = Case::reference();
            case.control.braking_length = braking;
            if let Some(time) = reopen {
                case.control.rv2_reopen = crate::case::Rv2Reopen::Delay { time };
            }
            let full = super::super::run(&case, &RunHooks::default()).expect("full run");
            assert!(full.series.len() > 1000);
            for _ in 0..2 {
                let mut batch = run_metrics(&case, &mut workspace).expect("batch run");
                batch.stats.wall_time_s = full.result.stats.wall_time_s;
                assert_eq!(batch, full.result);
            }
            let hashed =
                run_metrics_hashed(&case, "known".into(), &mut workspace).expect("batch run");
            assert_eq!(hashed.case_hash, "known");
            assert_eq!(hashed.metrics, full.result.metrics);
        }
    }

    /// The damper of examples/damper-issue-14.json, lumped: it stops the piston before
    /// the cover, so most of its run is the launch.
    fn damper() -> Case {
        let text = include_str!("../../examples/damper-issue-14.json");
        let value: serde_json::Value = serde_json::from_str(text).expect("json");
        let budget = crate::case::Budget::default();
        let mut case = Case::from_value(value, &budget).expect("a valid case");
        case.solver.fidelity = Fidelity::Lumped;
        case
    }

    /// Cases that differ from `base` only after the reed switch: RV1's valve, RV2's delay
    /// and stroke, RV2's re-open rule, the limits.
    fn after_the_switch(base: &Case) -> Vec<Case> {
        use crate::case::Rv2Reopen;
        type Edit = Box<dyn Fn(&mut Case)>;
        let edits: Vec<Edit> = vec![
            Box::new(|c| c.valves.rv1.diameter = c.valves.rv1.diameter.map(|d| 0.5 * d)),
            Box::new(|c| c.valves.rv1.diameter = c.valves.rv1.diameter.map(|d| 2.0 * d)),
            Box::new(|c| c.valves.rv1.delay *= 1.1),
            Box::new(|c| c.valves.rv1.stroke_time = 0.0),
            Box::new(|c| c.valves.rv1.discharge_coefficient = 0.6),
            Box::new(|c| c.valves.rv2.delay *= 0.9),
            Box::new(|c| c.valves.rv2.delay = 0.0),
            Box::new(|c| c.valves.rv2.stroke_time *= 2.0),
            Box::new(|c| c.control.rv2_reopen = Rv2Reopen::Delay { time: 0.004 }),
            Box::new(|c| c.control.rv2_reopen = Rv2Reopen::Never),
            Box::new(|c| {
                c.control.rv2_reopen = Rv2Reopen::Position {
                    braking_length: 0.5 * c.control.braking_length,
                }
            }),
            Box::new(|c| c.limits.impact_speed = 8.0),
            Box::new(|c| c.limits.max_pressure = Some(1e6)),
            Box::new(|c| {
                c.valves.rv1.delay *= 0.9;
                c.valves.rv2.delay *= 1.1;
                c.control.rv2_reopen = Rv2Reopen::Delay { time: 0.01 };
            }),
        ];
        edits
            .iter()
            .map(|edit| {
                let mut case = base.clone();
                edit(&mut case);
                case
            })
            .collect()
    }

    /// A run resumed from another case's launch gives the result of its own run, to the
    /// bit: metrics, verdicts, events, steps and right-hand sides (but the wall time). The
    /// oracle is each case's own run ([`run_metrics`]); the cache's count shows that every
    /// case but the first did resume.
    #[test]
    fn a_shared_launch_gives_each_case_its_own_result() {
        for base in [Case::reference(), damper()] {
            let mut cases = vec![base.clone()];
            cases.extend(after_the_switch(&base));
            let key = driver::launch_key(&base);
            assert!(key.is_some());
            for case in &cases {
                assert_eq!(driver::launch_key(case), key, "{:?}", case.valves);
            }
            let cache = LaunchCache::default();
            let jobs: Vec<_> = cases.iter().map(|c| SharedRun::new(c, None)).collect();
            let shared = run_shared(&jobs, &cache);
            assert_eq!(cache.resumed(), cases.len() - 1);
            let mut workspace = Workspace::default();
            let mut distinct = std::collections::HashSet::new();
            for (case, shared) in cases.iter().zip(shared) {
                let own = run_metrics(case, &mut workspace).expect("run");
                let mut shared = shared.expect("shared run");
                shared.stats.wall_time_s = own.stats.wall_time_s;
                assert_eq!(shared, own);
                distinct.insert(format!("{:?}", own.metrics));
            }
            // The edits do change the runs after the switch.
            assert!(distinct.len() > cases.len() / 2, "{}", distinct.len());
        }
    }

    /// The same with the series: a resumed full run's output, series and all, is the
    /// case's own [`super::super::run`]'s (but the wall time).
    #[test]
    fn a_shared_launch_gives_each_case_its_own_series() {
        let base = damper();
        let mut cases = vec![base.clone()];
        cases.extend(after_the_switch(&base).into_iter().take(6));
        let cache = LaunchCache::default();
        let jobs: Vec<_> = cases.iter().map(|c| SharedRun::new(c, None)).collect();
        let shared = run_series_shared(&jobs, &cache, &RunHooks::default());
        assert_eq!(cache.resumed(), cases.len() - 1);
        for (case, shared) in cases.iter().zip(shared) {
            let own = super::super::run(case, &RunHooks::default()).expect("run");
            let mut shared = shared.expect("shared run");
            assert!(shared.series.len() > 1000);
            shared.result.stats.wall_time_s = own.result.stats.wall_time_s;
            assert_eq!(shared, own);
        }
    }

    /// Cases whose launches differ do not share one; a case whose run never reaches the
    /// switch keeps nothing, and the cases of its launch run on their own.
    #[test]
    fn different_launches_are_not_shared() {
        let base = damper();
        let mut before = base.clone();
        before.receiver.pressure *= 0.95;
        let mut heavier = base.clone();
        heavier.mechanics.uav_mass += 5.0;
        let mut wider = base.clone();
        wider.valves.rv2.diameter = wider.valves.rv2.diameter.map(|d| 1.1 * d);
        let mut later = base.clone();
        later.control.braking_length *= 0.9;
        for other in [&before, &heavier, &wider, &later] {
            assert_ne!(driver::launch_key(other), driver::launch_key(&base));
        }
        let mut short = base.clone();
        short.solver.t_end = 0.1;
        let mut short_rv1 = short.clone();
        short_rv1.valves.rv1.delay *= 2.0;
        let cases = [base, before, heavier, wider, later, short, short_rv1];
        let cache = LaunchCache::default();
        let jobs: Vec<_> = cases.iter().map(|c| SharedRun::new(c, None)).collect();
        let shared = run_shared(&jobs, &cache);
        assert_eq!(cache.resumed(), 0);
        let mut workspace = Workspace::default();
        for (case, shared) in cases.iter().zip(shared) {
            let own = run_metrics(case, &mut workspace).expect("run");
            assert_eq!(shared.expect("run").metrics, own.metrics);
        }
    }

    #[test]
    fn run_all_keeps_the_order() {
        let cases: Vec<Case> = [0.4, 0.72, 2.0]
            .iter()
            .map(|&b| {
                let mut c = Case::reference();
                c.control.braking_length = b;
                c
            })
            .collect();
        let results = run_all(&cases);
        let mut workspace = Workspace::default();
        for (case, result) in cases.iter().zip(results) {
            let one = run_metrics(case, &mut workspace).expect("run");
            assert_eq!(result.expect("run").metrics, one.metrics);
        }
    }
}
