//! The evaluator of batch jobs without a server: runs the solver's batch entry point
//! ([`crate::solver::batch`], metrics only) on a rayon pool and caches results in memory
//! by the case's canonical hash.

use super::Evaluator;
use crate::case::Case;
use crate::solver::batch::{self, Workspace};
use crate::solver::RunResult;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Solver on a local thread pool, with an in-memory result cache.
pub struct LocalEvaluator {
    pool: rayon::ThreadPool,
    cache: Mutex<HashMap<String, Result<RunResult, String>>>,
    solver_runs: AtomicUsize,
}

impl LocalEvaluator {
    /// A pool of `threads` workers (0 = one per core).
    pub fn new(threads: usize) -> Result<LocalEvaluator, rayon::ThreadPoolBuildError> {
        Ok(LocalEvaluator {
            pool: rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?,
            cache: Mutex::new(HashMap::new()),
            solver_runs: AtomicUsize::new(0),
        })
    }

    /// How many cases were actually solved (cache misses).
    pub fn solver_runs(&self) -> usize {
        self.solver_runs.load(Ordering::Relaxed)
    }

    fn cached(&self, hash: &str) -> Option<Result<RunResult, String>> {
        self.cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(hash)
            .cloned()
    }

    fn one(&self, case: &Case, workspace: &mut Workspace) -> Result<RunResult, String> {
        let hash = case.canonical_hash();
        if let Some(hit) = self.cached(&hash) {
            return hit;
        }
        let run =
            batch::run_metrics_hashed(case, hash.clone(), workspace).map_err(|e| e.to_string());
        self.solver_runs.fetch_add(1, Ordering::Relaxed);
        self.cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(hash, run.clone());
        run
    }
}

impl Evaluator for LocalEvaluator {
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        self.pool.install(|| {
            cases
                .par_iter()
                .map_init(Workspace::default, |workspace, case| {
                    self.one(case, workspace)
                })
                .collect()
        })
    }

    fn solver_runs(&self) -> Option<usize> {
        Some(LocalEvaluator::solver_runs(self))
    }
}
