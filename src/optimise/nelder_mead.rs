//! Nelder–Mead (argmin's `NelderMead`) under Deb's feasibility rules, with restarts.
//!
//! Bounds by transform: the simplex lives in `u ∈ ℝⁿ` and the design is
//! `z = (1 + sin u)/2` in unit coordinates, so every vertex maps inside the box.
//! Constraints by feasibility-first comparison: argmin's Nelder–Mead only ever compares
//! costs, so any strictly monotone encoding of Deb's total order is exact. A feasible
//! design costs `atan(f/s)/π − ½ ∈ (−1, 0)` (s = the objective's scale), an infeasible one
//! its largest violation (> 0, +∞ for a failed run): every feasible design beats every infeasible
//! one, feasible ones rank by objective, infeasible ones by violation.
//!
//! The initial simplex (the start and one step along each axis) is scored as one batch,
//! so it runs in parallel; argmin then finds it in the session's memo. When the simplex
//! has collapsed (spread of costs below `sd_tolerance`) the search restarts from the best
//! design with a fresh simplex, until a restart no longer improves or the cap is reached.

use super::problem::{Score, Session};
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Options of the Nelder–Mead method (`"nelder_mead": {…}` in a study).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NelderMeadOptions {
    /// Edge of the initial simplex as a fraction of each variable's range (–).
    pub initial_step: f64,
    /// Stop a round when the standard deviation of the simplex's encoded costs falls
    /// below this (–).
    pub sd_tolerance: f64,
    /// Fresh simplices around the best design after the first round.
    pub restarts: usize,
    /// Latin-hypercube designs scored first (one parallel batch); the search starts from
    /// the best of them and the start design. 0 = automatic: a fifth of the budget with
    /// `global`, none without.
    pub start_samples: usize,
    /// Global search (the default): a feasibility-first space-filling start and
    /// multi-start local runs from the best distinct designs when a run stalls
    /// ([`super::global`]). `false`: one local search from the start (or the best sample).
    pub global: bool,
    /// Seed of the space-filling start: the study's `seed`.
    #[serde(skip)]
    pub seed: u64,
}

impl Default for NelderMeadOptions {
    fn default() -> Self {
        NelderMeadOptions {
            initial_step: 0.1,
            sd_tolerance: 1e-10,
            restarts: 4,
            start_samples: 0,
            global: true,
            seed: 0,
        }
    }
}

/// Unit coordinate of simplex coordinate `u`.
fn unit_of(u: f64) -> f64 {
    (1.0 + u.sin()) / 2.0
}

/// Simplex coordinate of unit coordinate `z` (the branch in [−π/2, π/2]).
fn simplex_of(z: f64) -> f64 {
    (2.0 * z - 1.0).clamp(-1.0, 1.0).asin()
}

/// Deb's order as a cost: see the module documentation.
fn encode(score: &Score, scale: f64) -> f64 {
    if score.feasible() {
        (score.objective / scale).atan() / PI - 0.5
    } else {
        score.worst_violation()
    }
}

struct EncodedCost<'s, 'a> {
    session: &'s Session<'a>,
    scale: f64,
}

impl CostFunction for EncodedCost<'_, '_> {
    type Param = DVector<f64>;
    type Output = f64;

    fn cost(&self, u: &DVector<f64>) -> Result<f64, argmin::core::Error> {
        let z: Vec<f64> = u.iter().map(|&u| unit_of(u)).collect();
        let score = self.session.score_one(&z)?;
        Ok(encode(&score, self.scale))
    }
}

/// The initial simplex in unit coordinates: the start and one step along each axis
/// (backwards where a forward step would leave the box).
fn initial_simplex(start: &[f64], step: f64) -> Vec<Vec<f64>> {
    let mut vertices = vec![start.to_vec()];
    for i in 0..start.len() {
        let mut v = start.to_vec();
        v[i] = if start[i] + step <= 1.0 {
            start[i] + step
        } else {
            start[i] - step
        };
        vertices.push(v);
    }
    vertices
}

/// Run Nelder–Mead (globally by default: [`super::global`]) until converged, the cap, or
/// a cancel.
pub fn minimise(session: &Session, options: &NelderMeadOptions) -> Result<(), String> {
    if options.global {
        let n = session.dimension();
        let plan =
            super::global::Plan::new(session, options.start_samples, options.seed, 10 * (n + 1));
        let own = NelderMeadOptions {
            global: false,
            start_samples: 0,
            ..options.clone()
        };
        let run = |s: &Session| local(s, &own);
        return super::global::run_with_models(session, &plan, &run, &run);
    }
    super::sweep::presample(session, options.start_samples);
    local(session, options)
}

/// Nelder–Mead rounds from the session's start.
pub fn local(session: &Session, options: &NelderMeadOptions) -> Result<(), String> {
    let mut start = session.initial_unit();
    let first = match session.score_one(&start) {
        Ok(s) => s,
        Err(_) => return Ok(()),
    };
    let scale = if first.objective.is_finite() && first.objective != 0.0 {
        first.objective.abs()
    } else {
        1.0
    };
    let initial_step = options.initial_step;
    let mut step = initial_step.clamp(1e-6, 0.5);
    for _round in 0..=options.restarts {
        let vertices: Vec<DVector<f64>> = initial_simplex(&start, step)
            .iter()
            .map(|z| DVector::from_iterator(z.len(), z.iter().map(|&z| simplex_of(z))))
            .collect();
        // Score the vertices exactly as argmin will ask for them, in one batch: its
        // initialisation then only meets the memo (and cannot fail).
        let simplex: Vec<Vec<f64>> = vertices
            .iter()
            .map(|u| u.iter().map(|&u| unit_of(u)).collect())
            .collect();
        if session.score_unit(&simplex).is_err() {
            return Ok(());
        }
        let solver = NelderMead::new(vertices)
            .with_sd_tolerance(options.sd_tolerance)
            .map_err(|e| e.to_string())?;
        let cost = EncodedCost { session, scale };
        let run = Executor::new(cost, solver)
            .configure(|state| state.max_iters(u64::MAX))
            .run();
        if let Err(e) = run {
            return match session.stopped() {
                Some(_) => Ok(()),
                None => Err(e.to_string()),
            };
        }
        let Some((best, _)) = session.best_unit() else {
            return Ok(());
        };
        if best == start {
            // No progress from this start: look closer once more, then stop.
            if step < initial_step * 0.2 {
                return Ok(());
            }
            step *= 0.1;
        }
        start = best;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transform_round_trips_and_stays_in_the_box() {
        for z in [0.0, 0.1, 0.5, 0.9, 1.0] {
            assert!((unit_of(simplex_of(z)) - z).abs() < 1e-12);
        }
        for u in [-10.0, -2.0, 0.0, 1.6, 3.0, 100.0] {
            let z = unit_of(u);
            assert!((0.0..=1.0).contains(&z));
        }
    }

    #[test]
    fn encoding_keeps_debs_order() {
        let feasible = |f| Score {
            objective: f,
            constraints: vec![-1.0],
            failed: false,
            parts: Vec::new(),
        };
        let infeasible = |g| Score {
            objective: -1e9,
            constraints: vec![g],
            failed: false,
            parts: Vec::new(),
        };
        let ordered = [
            feasible(-1e6),
            feasible(-3.0),
            feasible(0.0),
            feasible(1e6),
            infeasible(1e-9),
            infeasible(2.0),
            Score::failure(1),
        ];
        for pair in ordered.windows(2) {
            assert!(encode(&pair[0], 1.0) < encode(&pair[1], 1.0), "{pair:?}");
        }
    }
}
