//! Gradient search: finite-difference gradients (central by default, the step relative to
//! each variable's range), a projected quasi-Newton (BFGS) direction with a backtracking
//! Armijo line search along the projection arc, inside an augmented-Lagrangian loop for
//! the constraints.
//!
//! This is our own projected method rather than argmin's `LBFGS`/`SteepestDescent`:
//! bounds by projection need the line search to run along the projected path
//! `P(z + α d)` and the direction to drop variables held at a bound, which argmin's line
//! searches (More–Thuente, backtracking over an unconstrained step) do not do; and a
//! failed evaluation (+∞ merit) must simply shorten the step, where More–Thuente's
//! interpolation breaks down.
//!
//! Merit (PHR augmented Lagrangian on normalised constraints `gᵢ ≤ 0`):
//! `φ(z) = f(z)/s + Σ (ρ/2)·(max(0, gᵢ + m + λᵢ/ρ)² − (λᵢ/ρ)²)`, s = |f(start)| (or 1),
//! m = `margin`. After each inner solve `λᵢ ← max(0, λᵢ + ρ(gᵢ + m))`, and ρ grows ×10
//! when the violation did not fall by ×4.
//!
//! Every gradient's stencil (2n designs central, n forward) is scored as one batch, so it
//! runs in parallel. Near a bound the stencil turns one-sided rather than step outside.

use super::problem::{Score, Session};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Finite-difference scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Difference {
    #[default]
    Central,
    Forward,
}

/// Options of the gradient method (`"gradient": {…}` in a study).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GradientOptions {
    /// Finite-difference step as a fraction of each variable's range (–).
    pub step: f64,
    pub difference: Difference,
    /// Constraints are aimed at `g ≤ −margin` (normalised), so the optimiser converges a
    /// little inside the feasible region (–).
    pub margin: f64,
    /// Initial penalty weight ρ (–).
    pub penalty: f64,
    /// Inner convergence: largest projected gradient component of the merit (–).
    pub gradient_tolerance: f64,
    /// Most augmented-Lagrangian rounds.
    pub max_rounds: usize,
    /// Most quasi-Newton iterations per round.
    pub max_iterations: usize,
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

impl Default for GradientOptions {
    fn default() -> Self {
        GradientOptions {
            step: 1e-3,
            difference: Difference::Central,
            margin: 0.0,
            penalty: 10.0,
            gradient_tolerance: 1e-6,
            max_rounds: 12,
            max_iterations: 200,
            start_samples: 0,
            global: true,
            seed: 0,
        }
    }
}

/// The augmented-Lagrangian merit of a score.
struct Merit {
    scale: f64,
    multipliers: Vec<f64>,
    penalty: f64,
    margin: f64,
}

impl Merit {
    fn value(&self, score: &Score) -> f64 {
        if score.failed || !score.objective.is_finite() {
            return f64::INFINITY;
        }
        let rho = self.penalty;
        let augmented: f64 = score
            .constraints
            .iter()
            .zip(&self.multipliers)
            .map(|(&g, &lambda)| {
                let shifted = (g + self.margin + lambda / rho).max(0.0);
                0.5 * rho * (shifted * shifted - (lambda / rho) * (lambda / rho))
            })
            .sum();
        score.objective / self.scale + augmented
    }

    /// The normalised violation the merit aims at (with the margin).
    fn aimed_violation(&self, score: &Score) -> f64 {
        score
            .constraints
            .iter()
            .map(|&g| (g + self.margin).max(0.0))
            .fold(0.0, f64::max)
    }

    fn update(&mut self, score: &Score, previous_violation: f64) -> f64 {
        for (lambda, &g) in self.multipliers.iter_mut().zip(&score.constraints) {
            if g.is_finite() {
                *lambda = (*lambda + self.penalty * (g + self.margin)).max(0.0);
            }
        }
        let violation = self.aimed_violation(score);
        if violation > 0.25 * previous_violation {
            self.penalty *= 10.0;
        }
        violation
    }
}

/// Merit value and its finite-difference gradient at `z`.
struct Probe {
    value: f64,
    gradient: DVector<f64>,
}

type Halt = ();

fn probe(
    session: &Session,
    merit: &Merit,
    options: &GradientOptions,
    z: &[f64],
) -> Result<Probe, Halt> {
    let n = z.len();
    let h = options.step.clamp(1e-12, 0.25);
    // Stencil offsets (−h or +h) per variable, one-sided near a bound.
    let mut points = vec![z.to_vec()];
    let mut plan = Vec::with_capacity(n);
    for i in 0..n {
        let up_fits = z[i] + h <= 1.0;
        let down_fits = z[i] - h >= 0.0;
        let (up, down) = match options.difference {
            Difference::Central if up_fits && down_fits => (true, true),
            _ if up_fits => (true, false),
            _ => (false, true),
        };
        let mut idx = (None, None);
        if up {
            let mut p = z.to_vec();
            p[i] += h;
            idx.0 = Some(points.len());
            points.push(p);
        }
        if down {
            let mut p = z.to_vec();
            p[i] -= h;
            idx.1 = Some(points.len());
            points.push(p);
        }
        plan.push(idx);
    }
    let scores = session.score_unit(&points).map_err(|_| ())?;
    let values: Vec<f64> = scores.iter().map(|s| merit.value(s)).collect();
    let centre = values[0];
    let gradient = DVector::from_iterator(
        n,
        plan.iter().map(|&(up, down)| {
            let up = up.map(|k| values[k]).filter(|v| v.is_finite());
            let down = down.map(|k| values[k]).filter(|v| v.is_finite());
            match (up, down) {
                (Some(u), Some(d)) => (u - d) / (2.0 * h),
                (Some(u), None) if centre.is_finite() => (u - centre) / h,
                (None, Some(d)) if centre.is_finite() => (centre - d) / h,
                _ => 0.0,
            }
        }),
    );
    Ok(Probe {
        value: centre,
        gradient,
    })
}

/// Components free to move: not held at a bound by a gradient pointing outwards.
fn free_mask(z: &[f64], gradient: &DVector<f64>) -> Vec<bool> {
    z.iter()
        .zip(gradient.iter())
        .map(|(&z, &g)| !((z <= 0.0 && g > 0.0) || (z >= 1.0 && g < 0.0)))
        .collect()
}

fn masked(v: &DVector<f64>, free: &[bool]) -> DVector<f64> {
    DVector::from_iterator(
        v.len(),
        v.iter().zip(free).map(|(&x, &f)| if f { x } else { 0.0 }),
    )
}

fn project(z: &[f64], d: &DVector<f64>, alpha: f64) -> Vec<f64> {
    z.iter()
        .zip(d.iter())
        .map(|(&z, &d)| (z + alpha * d).clamp(0.0, 1.0))
        .collect()
}

/// Largest step of a first (steepest-descent) move, in unit coordinates.
const FIRST_STEP: f64 = 0.1;
const ARMIJO: f64 = 1e-4;
const BACKTRACKS: usize = 30;

/// One round: minimise the merit from `z` by projected BFGS. Returns the final point.
fn inner(
    session: &Session,
    merit: &Merit,
    options: &GradientOptions,
    mut z: Vec<f64>,
) -> Result<Vec<f64>, Halt> {
    let n = z.len();
    let mut inverse_hessian: Option<DMatrix<f64>> = None;
    let mut here = probe(session, merit, options, &z)?;
    for _ in 0..options.max_iterations {
        if !here.value.is_finite() {
            break;
        }
        let free = free_mask(&z, &here.gradient);
        let g = masked(&here.gradient, &free);
        if g.amax() < options.gradient_tolerance {
            break;
        }
        let mut direction = match &inverse_hessian {
            Some(h) => masked(&(-(h * &g)), &free),
            None => -g.clone(),
        };
        if direction.dot(&g) >= 0.0 {
            inverse_hessian = None;
            direction = -g.clone();
        }
        let alpha0 = if inverse_hessian.is_none() {
            FIRST_STEP / direction.amax()
        } else {
            1.0
        };
        let Some((next, value)) = line_search(session, merit, &z, &here, &direction, alpha0)?
        else {
            if inverse_hessian.is_some() {
                inverse_hessian = None;
                continue;
            }
            break;
        };
        let there = probe(session, merit, options, &next)?;
        let s = DVector::from_iterator(n, next.iter().zip(&z).map(|(a, b)| a - b));
        let y = &there.gradient - &here.gradient;
        inverse_hessian = bfgs_update(inverse_hessian, &s, &y);
        let stalled = (here.value - value).abs() <= 1e-14 * (1.0 + value.abs());
        z = next;
        here = there;
        if stalled || s.amax() < 1e-12 {
            break;
        }
    }
    Ok(z)
}

/// Backtracking Armijo search along the projection arc `P(z + α d)`.
fn line_search(
    session: &Session,
    merit: &Merit,
    z: &[f64],
    here: &Probe,
    direction: &DVector<f64>,
    mut alpha: f64,
) -> Result<Option<(Vec<f64>, f64)>, Halt> {
    for _ in 0..BACKTRACKS {
        let trial = project(z, direction, alpha);
        let moved: f64 = trial
            .iter()
            .zip(z)
            .zip(here.gradient.iter())
            .map(|((t, z), g)| g * (t - z))
            .sum();
        if trial.iter().zip(z).all(|(t, z)| (t - z).abs() < 1e-14) {
            return Ok(None);
        }
        let score = session.score_one(&trial).map_err(|_| ())?;
        let value = merit.value(&score);
        if value <= here.value + ARMIJO * moved {
            return Ok(Some((trial, value)));
        }
        alpha *= 0.5;
    }
    Ok(None)
}

/// BFGS update of the inverse Hessian; skipped when the curvature `sᵀy` is not positive.
fn bfgs_update(
    h: Option<DMatrix<f64>>,
    s: &DVector<f64>,
    y: &DVector<f64>,
) -> Option<DMatrix<f64>> {
    let sy = s.dot(y);
    if !sy.is_finite() || sy <= 1e-12 * s.norm() * y.norm() {
        return h;
    }
    let n = s.len();
    let h = h.unwrap_or_else(|| DMatrix::identity(n, n) * (sy / y.dot(y)));
    let rho = 1.0 / sy;
    let left = DMatrix::identity(n, n) - s * y.transpose() * rho;
    let right = DMatrix::identity(n, n) - y * s.transpose() * rho;
    Some(&left * h * &right + s * s.transpose() * rho)
}

/// Run the gradient search (globally by default: [`super::global`]) until converged, the
/// cap, or a cancel.
pub fn minimise(session: &Session, options: &GradientOptions) -> Result<(), String> {
    if options.global {
        let n = session.dimension();
        let plan = super::global::Plan::new(
            session,
            options.start_samples,
            options.seed,
            6 * (2 * n + 1),
        );
        let own = GradientOptions {
            global: false,
            start_samples: 0,
            ..options.clone()
        };
        // Feasibility restoration for the polish: Nelder–Mead with its defaults.
        let restore = super::NelderMeadOptions {
            global: false,
            ..Default::default()
        };
        return super::global::run_with_models(session, &plan, &|s| local(s, &own), &|s| {
            super::nelder_mead::local(s, &restore)
        });
    }
    super::sweep::presample(session, options.start_samples);
    local(session, options)
}

/// The augmented-Lagrangian loop from the session's start.
fn local(session: &Session, options: &GradientOptions) -> Result<(), String> {
    let start = session.initial_unit();
    let Ok(first) = session.score_one(&start) else {
        return Ok(());
    };
    let scale = if first.objective.is_finite() && first.objective != 0.0 {
        first.objective.abs()
    } else {
        1.0
    };
    let mut merit = Merit {
        scale,
        multipliers: vec![0.0; first.constraints.len()],
        penalty: options.penalty,
        margin: options.margin,
    };
    let mut z = start;
    let mut violation = f64::INFINITY;
    for _ in 0..options.max_rounds.max(1) {
        let Ok(next) = inner(session, &merit, options, z.clone()) else {
            return Ok(());
        };
        let Ok(score) = session.score_one(&next) else {
            return Ok(());
        };
        let converged = next == z && violation < 1e-8;
        z = next;
        if merit.multipliers.is_empty() || converged {
            break;
        }
        violation = merit.update(&score, violation);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bfgs_update_satisfies_the_secant_condition() {
        let s = DVector::from_vec(vec![0.3, -0.1]);
        let y = DVector::from_vec(vec![1.0, 0.2]);
        let h = bfgs_update(None, &s, &y).unwrap();
        // Secant condition H y = s (Nocedal & Wright eq. 6.17).
        assert!((&h * &y - &s).amax() < 1e-12);
        // Negative curvature: no update.
        assert!(bfgs_update(None, &s, &(-&y)).is_none());
    }

    #[test]
    fn merit_is_the_objective_when_constraints_hold() {
        let merit = Merit {
            scale: 2.0,
            multipliers: vec![0.0],
            penalty: 10.0,
            margin: 0.0,
        };
        let holds = Score {
            objective: 3.0,
            constraints: vec![-0.5],
            failed: false,
            parts: Vec::new(),
        };
        assert_eq!(merit.value(&holds), 1.5);
        let violated = Score {
            constraints: vec![0.5],
            ..holds
        };
        assert!((merit.value(&violated) - (1.5 + 5.0 * 0.25)).abs() < 1e-12);
        assert_eq!(merit.value(&Score::failure(1)), f64::INFINITY);
    }
}
