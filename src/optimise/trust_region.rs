//! A model-based local run: COBYLA (Powell's Constrained Optimisation BY Linear
//! Approximations, the `cobyla` crate's port of NLopt's implementation).
//!
//! COBYLA keeps a simplex of `n + 1` designs, interpolates a linear model of the
//! objective and of every constraint through it, and steps to the best point of the
//! linearised feasible set inside a trust region of radius ρ (a merit function with an
//! adaptive penalty decides between the objective and the violation). On the damper's
//! thin feasible sheets that is what a simplex method lacks: a step of the linear model
//! of the impact speed and the bounce-back lands on the sheet (feasibility restoration)
//! and then moves *along* it, instead of shrinking onto it and crawling. ρ shrinks from
//! `rhobeg` to `rhoend` as the model stops predicting well.
//!
//! The run works in unit coordinates (the box is `[0, 1]ⁿ`), asks the session for each
//! design (memo, cap, stall window and cancel as for every method) and sees the
//! objective scaled by its start value and the normalised constraints `g ≤ 0`. A design
//! the session refuses (budget, stall, cancel) or a failed run reads as heavily
//! infeasible, so COBYLA ends its run on its own within `maxeval` calls.

use super::problem::{Score, Session};
use std::cell::Cell;

/// Value a failed or refused design reads as: a violation far beyond any real one.
const REFUSED: f64 = 1e3;

/// Trust-region radius at which a run ends, relative to its first one.
const RHO_END: f64 = 1e-4;

/// A run that converges just outside the feasible set (its best's largest normalised
/// violation at most `NEAR_MISS`) runs again from that best, aiming `MARGIN` inside
/// every constraint (COBYLA sees `g + MARGIN ≤ 0`). COBYLA converges onto an active
/// constraint within its own tolerance, from either side: on a thin robust sheet every
/// design of a run can read `g` = 10⁻⁶–10⁻⁴ and none be feasible
/// (`examples/study-robust.json` at half its tolerances, seeds 0, 2 and 3 of 0–5). A
/// ten-thousandth of a limit is 0.11 mm/s of a 1.1 m/s impact. Only such a run is
/// affected: one that ends feasible, or far from the feasible set, or stopped by the
/// session, runs once, as before (a margin in every run moved the other problems'
/// searches and cost 4 of 42 benchmark trials).
pub const MARGIN: f64 = 1e-4;
/// The largest normalised violation of a run's best that counts as a near miss (see
/// `MARGIN`).
pub const NEAR_MISS: f64 = 1e-2;

/// One COBYLA run from the session's start with a first trust-region radius `rhobeg`
/// (unit coordinates), until it converges or the session stops taking designs; a run
/// that converged to a near miss goes on from its best with the margin (`MARGIN`).
pub fn local(session: &Session, rhobeg: f64) -> Result<(), String> {
    minimize(session, &session.initial_unit(), rhobeg);
    let near_miss = session.best_unit().filter(|(_, best)| is_near_miss(best));
    if let Some((best, _)) = near_miss {
        if session.stopped().is_none() {
            session.set_margin(MARGIN);
            minimize(session, &best, FEASIBLE_RHO);
        }
    }
    Ok(())
}

/// Whether `score` is a near miss: infeasible, by at most `NEAR_MISS`.
pub fn is_near_miss(score: &Score) -> bool {
    !score.feasible() && score.worst_violation() <= NEAR_MISS
}

/// One COBYLA run from `start` with a first radius `rhobeg`, aiming the local run's
/// margin ([`Session::margin`]) inside every normalised constraint.
fn minimize(session: &Session, start: &[f64], rhobeg: f64) {
    let Ok(first) = session.score_one(start) else {
        return;
    };
    let margin = session.margin();
    // A robust design's constraints are modelled per scenario (each part as smooth as
    // the nominal problem), not as their maximum.
    let parts = !first.parts.is_empty();
    let m = if parts {
        first.parts.len()
    } else {
        first.constraints.len()
    };
    let scale = if first.objective.is_finite() && first.objective != 0.0 {
        first.objective.abs()
    } else {
        1.0
    };
    // Once the session refuses, every later call is answered without asking it.
    let refused = Cell::new(false);
    let read = |z: &[f64]| -> Option<Score> {
        if refused.get() {
            return None;
        }
        let score = session.score_one(z).ok();
        refused.set(score.is_none());
        score
    };
    let objective = |z: &[f64], _: &mut ()| -> f64 {
        match read(z) {
            Some(s) if !s.failed && s.objective.is_finite() => s.objective / scale,
            _ => REFUSED,
        }
    };
    // COBYLA's constraints hold when c(z) ≥ 0: c = −g.
    let constraint = |i: usize| {
        move |z: &[f64], _: &mut ()| -> f64 {
            match read(z) {
                Some(s) if !s.failed => {
                    let values = if parts { &s.parts } else { &s.constraints };
                    let g = values.get(i).copied().unwrap_or(f64::INFINITY);
                    if g.is_finite() {
                        -g - margin
                    } else {
                        -REFUSED
                    }
                }
                _ => -REFUSED,
            }
        }
    };
    let constraints: Vec<_> = (0..m).map(constraint).collect();
    let bounds = vec![(0.0, 1.0); start.len()];
    // The session's own share and stall window end the run; this only bounds the calls
    // COBYLA makes after the session has refused (each answered at once).
    let maxeval = session.max_evaluations().saturating_mul(4).max(64);
    let tolerances = cobyla::StopTols {
        xtol_abs: vec![rhobeg * RHO_END; start.len()],
        ..Default::default()
    };
    let _ = cobyla::minimize(
        objective,
        start,
        &bounds,
        &constraints,
        (),
        maxeval,
        cobyla::RhoBeg::All(rhobeg),
        Some(tolerances),
    );
}

/// First trust-region radius of a run from a feasible start: such a start lies on a thin
/// sheet, and a small first simplex keeps the model's designs on it.
pub const FEASIBLE_RHO: f64 = 0.02;

/// First trust-region radius of a run from an infeasible start: it may have far to go to
/// reach a sheet, and a wide first simplex sees the constraints' trend, not their kinks.
pub const INFEASIBLE_RHO: f64 = 0.25;

/// The global search's exploring run from the session's start: [`local`] with a first
/// radius by the start's feasibility ([`FEASIBLE_RHO`], [`INFEASIBLE_RHO`]).
pub fn explore(session: &Session) -> Result<(), String> {
    let Ok(first) = session.score_one(&session.initial_unit()) else {
        return Ok(());
    };
    local(
        session,
        if first.feasible() {
            FEASIBLE_RHO
        } else {
            INFEASIBLE_RHO
        },
    )
}

/// Whether the session's problem has constraints (judged by its first scored design).
pub fn constrained(session: &Session) -> bool {
    session
        .score_one(&session.initial_unit())
        .is_ok_and(|s| !s.constraints.is_empty())
}
