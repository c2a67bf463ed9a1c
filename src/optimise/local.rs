//! The evaluator of batch jobs without a server: runs the solver's batch entry point
//! ([`crate::solver::batch`], metrics only) on a rayon pool and caches results in memory
//! by the case's canonical hash.

use super::Evaluator;
use crate::case::Case;
use crate::solver::batch::{self, LaunchCache, SharedRun};
use crate::solver::RunResult;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Solver on a local thread pool, with an in-memory result cache.
pub struct LocalEvaluator {
    pool: rayon::ThreadPool,
    cache: Mutex<HashMap<String, Result<RunResult, String>>>,
    /// Launches kept at the reed switch for the cases that share them.
    launches: LaunchCache,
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
            launches: LaunchCache::default(),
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

    fn keep(&self, hash: String, run: &Result<RunResult, String>) {
        self.solver_runs.fetch_add(1, Ordering::Relaxed);
        self.cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(hash, run.clone());
    }
}

impl Evaluator for LocalEvaluator {
    /// The cases not in the result cache run as one [`batch::run_shared`] batch: cases
    /// that differ only after the reed switch (a design's scenarios over valve delays,
    /// designs apart only in RV1 or the re-open time) run their launch once.
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        self.pool.install(|| {
            let hashes: Vec<String> = cases.par_iter().map(Case::canonical_hash).collect();
            let mut results: Vec<Option<Result<RunResult, String>>> =
                hashes.iter().map(|h| self.cached(h)).collect();
            // A case twice in the batch runs once.
            let mut todo: Vec<usize> = Vec::new();
            let mut first: HashMap<&str, usize> = HashMap::new();
            for (i, hash) in hashes.iter().enumerate() {
                if results[i].is_none() && !first.contains_key(hash.as_str()) {
                    first.insert(hash, i);
                    todo.push(i);
                }
            }
            let runs: Vec<SharedRun> = todo
                .par_iter()
                .map(|&i| SharedRun::new(&cases[i], Some(hashes[i].clone())))
                .collect();
            let solved = batch::run_shared(&runs, &self.launches);
            for (&i, run) in todo.iter().zip(solved) {
                let run = run.map_err(|e| e.to_string());
                self.keep(hashes[i].clone(), &run);
                results[i] = Some(run);
            }
            results
                .into_iter()
                .zip(&hashes)
                .map(|(result, hash)| {
                    result
                        .or_else(|| self.cached(hash))
                        .unwrap_or_else(|| Err("the run was lost".to_string()))
                })
                .collect()
        })
    }

    fn solver_runs(&self) -> Option<usize> {
        Some(LocalEvaluator::solver_runs(self))
    }
}
