//! Both optimisers on analytic problems with known optima, through the generic core
//! (`catapult::optimise::search`) that studies use. Every design asked for is checked
//! against the bounds.

use catapult::optimise::{
    search, Bounds, GradientOptions, NelderMeadOptions, Problem, Score, Strategy, SweepKind,
};
use std::sync::Mutex;

type Objective = fn(&[f64]) -> f64;
type Constraints = fn(&[f64]) -> Vec<f64>;

/// An analytic problem that records every design it is asked to score.
struct Analytic {
    bounds: Vec<Bounds>,
    start: Vec<f64>,
    objective: Objective,
    constraints: Constraints,
    /// Designs at which the "solver" fails.
    fails: fn(&[f64]) -> bool,
    asked: Mutex<Vec<Vec<f64>>>,
}

impl Analytic {
    fn new(bounds: &[(f64, f64)], start: &[f64], objective: Objective) -> Analytic {
        Analytic {
            bounds: bounds.iter().map(|&(l, u)| Bounds::new(l, u)).collect(),
            start: start.to_vec(),
            objective,
            constraints: |_| vec![],
            fails: |_| false,
            asked: Mutex::new(vec![]),
        }
    }

    fn out_of_bounds(&self) -> Vec<Vec<f64>> {
        self.asked
            .lock()
            .unwrap()
            .iter()
            .filter(|d| !d.iter().zip(&self.bounds).all(|(&x, b)| b.contains(x)))
            .cloned()
            .collect()
    }
}

impl Problem for Analytic {
    fn bounds(&self) -> &[Bounds] {
        &self.bounds
    }
    fn initial(&self) -> Vec<f64> {
        self.start.clone()
    }
    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        self.asked.lock().unwrap().extend(designs.iter().cloned());
        designs
            .iter()
            .map(|d| {
                let constraints = (self.constraints)(d);
                if (self.fails)(d) {
                    Score::failure(constraints.len())
                } else {
                    Score {
                        objective: (self.objective)(d),
                        constraints,
                        failed: false,
                        parts: Vec::new(),
                    }
                }
            })
            .collect()
    }
}

fn rosenbrock(x: &[f64]) -> f64 {
    (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2)
}

fn nelder_mead() -> Strategy {
    Strategy::NelderMead(NelderMeadOptions::default())
}

fn gradient() -> Strategy {
    Strategy::Gradient(GradientOptions::default())
}

/// Run, check the bounds and the cap, return the best design and the evaluation count.
fn solve(problem: &Analytic, strategy: &Strategy, cap: usize) -> (Vec<f64>, Score, usize) {
    let outcome = search(problem, strategy, cap, None).expect("optimiser fault");
    assert!(
        problem.out_of_bounds().is_empty(),
        "evaluated outside the bounds: {:?}",
        problem.out_of_bounds()
    );
    assert!(outcome.scored.len() <= cap);
    assert_eq!(outcome.scored.len(), problem.asked.lock().unwrap().len());
    let best = outcome.best().expect("some design").clone();
    (best.design, best.score, outcome.scored.len())
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

// Rosenbrock's valley, minimum f = 0 at (1, 1) (Rosenbrock 1960), from the classic start
// (−1.2, 1) in [−2, 2]². Tolerance: 1e-3 in x for both methods.
#[test]
fn nelder_mead_finds_the_rosenbrock_minimum() {
    let p = Analytic::new(&[(-2.0, 2.0), (-2.0, 2.0)], &[-1.2, 1.0], rosenbrock);
    let (x, score, n) = solve(&p, &nelder_mead(), 3000);
    assert!(
        distance(&x, &[1.0, 1.0]) < 1e-3,
        "x = {x:?}, {n} evaluations"
    );
    assert!(score.objective < 1e-6, "f = {}", score.objective);
}

// The gradient method with a finite-difference step of 1e-5 of the range: the central
// difference's O(h²) bias (h²·f‴/6) would otherwise shift the stationary point along the
// valley's flat direction (by ~3e-3 at the default step 1e-3).
#[test]
fn gradient_finds_the_rosenbrock_minimum() {
    let p = Analytic::new(&[(-2.0, 2.0), (-2.0, 2.0)], &[-1.2, 1.0], rosenbrock);
    let fine = Strategy::Gradient(GradientOptions {
        step: 1e-5,
        ..GradientOptions::default()
    });
    let (x, score, n) = solve(&p, &fine, 3000);
    assert!(
        distance(&x, &[1.0, 1.0]) < 1e-3,
        "x = {x:?}, {n} evaluations"
    );
    assert!(score.objective < 1e-6, "f = {}", score.objective);
}

/// min (x−2)² + (y−1)² subject to x + y ≤ 2 (normalised: (x + y − 2)/2 ≤ 0), in [0, 3]².
/// The unconstrained minimum (2, 1) is infeasible; the constrained one is its projection
/// onto the line, (1.5, 0.5), f = 0.5 (KKT: λ = 1 on x + y ≤ 2).
fn constrained_quadratic() -> Analytic {
    let mut p = Analytic::new(&[(0.0, 3.0), (0.0, 3.0)], &[0.5, 0.5], |x| {
        (x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2)
    });
    p.constraints = |x| vec![(x[0] + x[1] - 2.0) / 2.0];
    p
}

// Tolerance: 1e-2 in x, 1e-2 in f, and the reported best is feasible.
#[test]
fn nelder_mead_finds_the_constrained_quadratic_optimum() {
    let p = constrained_quadratic();
    let (x, score, n) = solve(&p, &nelder_mead(), 2000);
    assert!(score.feasible());
    assert!(
        distance(&x, &[1.5, 0.5]) < 1e-2,
        "x = {x:?}, {n} evaluations"
    );
    assert!(
        (score.objective - 0.5).abs() < 1e-2,
        "f = {}",
        score.objective
    );
}

#[test]
fn gradient_finds_the_constrained_quadratic_optimum() {
    let p = constrained_quadratic();
    let (x, score, n) = solve(&p, &gradient(), 2000);
    assert!(score.feasible());
    assert!(
        distance(&x, &[1.5, 0.5]) < 1e-3,
        "x = {x:?}, {n} evaluations"
    );
    assert!(
        (score.objective - 0.5).abs() < 1e-3,
        "f = {}",
        score.objective
    );
}

/// min (x+1)² + (y−0.5)² in [0, 2] × [0, 1]: the optimum (0, 0.5) sits on the lower
/// bound of x. Tolerance 1e-3.
fn bound_active() -> Analytic {
    Analytic::new(&[(0.0, 2.0), (0.0, 1.0)], &[1.5, 0.9], |x| {
        (x[0] + 1.0).powi(2) + (x[1] - 0.5).powi(2)
    })
}

#[test]
fn both_methods_stop_at_an_active_bound_without_crossing_it() {
    for strategy in [nelder_mead(), gradient()] {
        let p = bound_active();
        let (x, _, n) = solve(&p, &strategy, 1000);
        assert!(
            distance(&x, &[0.0, 0.5]) < 1e-3,
            "{strategy:?}: x = {x:?}, {n} evaluations"
        );
    }
}

// Maximise x (minimise −x) on [0, 2] where the "solver" fails for x > 1.5: failures are
// infeasible, not a crash, and the best design is the largest x that ran.
#[test]
fn failed_evaluations_are_infeasible_not_fatal() {
    for strategy in [nelder_mead(), gradient()] {
        let mut p = Analytic::new(&[(0.0, 2.0), (0.0, 1.0)], &[0.5, 0.5], |x| -x[0]);
        p.fails = |x| x[0] > 1.5;
        let outcome = search(&p, &strategy, 400, None).unwrap();
        assert!(
            outcome.scored.iter().any(|s| s.score.failed),
            "{strategy:?}"
        );
        let best = outcome.best().unwrap();
        assert!(best.score.feasible());
        assert!(
            best.design[0] > 1.4 && best.design[0] <= 1.5,
            "{strategy:?}: {:?}",
            best.design
        );
    }
}

#[test]
fn the_evaluation_cap_is_hard() {
    for (strategy, cap) in [
        (nelder_mead(), 17),
        (gradient(), 23),
        (
            Strategy::Sweep {
                kind: SweepKind::Lhs,
                samples: 100,
                seed: 3,
            },
            40,
        ),
    ] {
        let p = Analytic::new(&[(-2.0, 2.0), (-2.0, 2.0)], &[-1.2, 1.0], rosenbrock);
        let outcome = search(&p, &strategy, cap, None).unwrap();
        assert_eq!(outcome.scored.len(), cap, "{strategy:?}");
        assert_eq!(p.asked.lock().unwrap().len(), cap, "{strategy:?}");
    }
}

#[test]
fn the_same_problem_gives_the_same_sequence_of_designs() {
    for strategy in [nelder_mead(), gradient()] {
        let designs = || {
            let p = constrained_quadratic();
            search(&p, &strategy, 300, None).unwrap();
            p.asked.into_inner().unwrap()
        };
        assert_eq!(designs(), designs(), "{strategy:?}");
    }
}

// A 10 × 10 grid over [−2, 2]² contains the corners and never leaves the box; an LHS of
// 200 points stays inside too.
#[test]
fn sweeps_cover_the_box_and_stay_in_it() {
    let p = Analytic::new(&[(-2.0, 2.0), (-1.0, 3.0)], &[0.0, 0.0], rosenbrock);
    let grid = Strategy::Sweep {
        kind: SweepKind::Grid,
        samples: 100,
        seed: 0,
    };
    let (_, _, n) = solve(&p, &grid, 100);
    assert_eq!(n, 100);
    let asked = p.asked.lock().unwrap().clone();
    for corner in [[-2.0, -1.0], [-2.0, 3.0], [2.0, -1.0], [2.0, 3.0]] {
        assert!(
            asked.iter().any(|d| d == &corner),
            "corner {corner:?} missing"
        );
    }
    let p = Analytic::new(&[(-2.0, 2.0), (-1.0, 3.0)], &[0.0, 0.0], rosenbrock);
    let lhs = Strategy::Sweep {
        kind: SweepKind::Lhs,
        samples: 200,
        seed: 11,
    };
    let (_, _, n) = solve(&p, &lhs, 200);
    assert_eq!(n, 200);
}

// Two basins on [0, 1]: f = min((x−0.2)², (x−0.8)² − 0.5), global minimum −0.5 at x = 0.8,
// a local one (0 at 0.2) next to the start 0.1. With a 20-design Latin hypercube first
// (`start_samples`), both methods end in the global basin. Tolerance 1e-3 in x.
#[test]
fn start_samples_lead_both_methods_to_the_global_basin() {
    let two_basins: Objective = |x| ((x[0] - 0.2).powi(2)).min((x[0] - 0.8).powi(2) - 0.5);
    let strategies = [
        Strategy::NelderMead(NelderMeadOptions {
            start_samples: 20,
            ..NelderMeadOptions::default()
        }),
        Strategy::Gradient(GradientOptions {
            start_samples: 20,
            ..GradientOptions::default()
        }),
    ];
    for strategy in strategies {
        let p = Analytic::new(&[(0.0, 1.0)], &[0.1], two_basins);
        let (x, score, n) = solve(&p, &strategy, 500);
        assert!(
            (x[0] - 0.8).abs() < 1e-3,
            "{strategy:?}: x = {x:?}, {n} evaluations"
        );
        assert!((score.objective + 0.5).abs() < 1e-6);
        assert_eq!(
            p.asked.lock().unwrap()[0],
            vec![0.1],
            "the start is scored first"
        );
    }
}

/// A thin feasible sheet, 0.01 thick (`1.495 ≤ x + y + z ≤ 1.505` in the unit cube), and
/// an objective that pulls along it: the optimum of `−(x + y/2)` on it is the corner
/// (1, 0.505, 0), f = −1.2525 (x at its bound, then y takes the sheet's upper face).
fn thin_sheet() -> Analytic {
    let mut p = Analytic::new(&[(0.0, 1.0); 3], &[0.2, 0.2, 0.2], |x| -(x[0] + 0.5 * x[1]));
    p.constraints = |x| {
        let s = x[0] + x[1] + x[2];
        vec![(s - 1.505) / 1.505, (1.495 - s) / 1.495]
    };
    p
}

// The model step (COBYLA) from an infeasible start: restores feasibility on a sheet far
// thinner than its first step (0.1) and follows it to the corner. Tolerance 1e-3 in x.
#[test]
fn the_model_step_restores_feasibility_and_follows_a_thin_sheet() {
    let p = thin_sheet();
    let session = catapult::optimise::Session::new(&p, 200, None);
    catapult::optimise::trust_region::local(&session, 0.1).expect("no fault");
    let (z, score) = session.best_unit().expect("some design");
    let n = session.evaluations();
    assert!(score.feasible(), "{score:?} after {n} evaluations");
    assert!(
        distance(&z, &[1.0, 0.505, 0.0]) < 1e-3,
        "z = {z:?}, {n} evaluations"
    );
    assert!(
        (score.objective + 1.2525).abs() < 1e-3,
        "f = {}",
        score.objective
    );
    assert!(p.out_of_bounds().is_empty());
    assert!(
        n < 200,
        "{n} evaluations: it should converge well within the cap"
    );
}

/// A robust problem in closed form: maximise `x + y` in the unit square under one
/// constraint with two scenarios, `x + 2y ≤ 1.5` and `2x + y ≤ 1.5`. The design's
/// constraint value is the worst scenario's (kinked along `x = y`); its `parts` are the
/// two scenarios' (each linear). The robust optimum is where both hold with equality:
/// (0.5, 0.5), f = −1.
struct TwoScenarios;

impl Problem for TwoScenarios {
    fn bounds(&self) -> &[Bounds] {
        const B: [Bounds; 2] = [
            Bounds {
                lower: 0.0,
                upper: 1.0,
            },
            Bounds {
                lower: 0.0,
                upper: 1.0,
            },
        ];
        &B
    }
    fn initial(&self) -> Vec<f64> {
        vec![0.1, 0.2]
    }
    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        designs
            .iter()
            .map(|d| {
                let parts = vec![
                    (d[0] + 2.0 * d[1] - 1.5) / 1.5,
                    (2.0 * d[0] + d[1] - 1.5) / 1.5,
                ];
                Score {
                    objective: -(d[0] + d[1]),
                    constraints: vec![parts[0].max(parts[1])],
                    failed: false,
                    parts,
                }
            })
            .collect()
    }
}

// The model step models each scenario's constraint (`Score::parts`), not their kinked
// maximum: from (0.1, 0.2) it ends feasible in both scenarios next to the robust optimum
// (0.5, 0.5), where both bind, well within its cap. Tolerance 1e-2: COBYLA's own
// stopping ends this run 5e-3 short along the active constraint (measured: 29
// evaluations, (0.5001, 0.4954)).
#[test]
fn the_model_step_meets_every_scenarios_constraint_at_the_robust_optimum() {
    let p = TwoScenarios;
    let session = catapult::optimise::Session::new(&p, 200, None);
    catapult::optimise::trust_region::local(&session, 0.1).expect("no fault");
    let (z, score) = session.best_unit().expect("some design");
    let n = session.evaluations();
    assert!(score.feasible(), "{score:?} after {n} evaluations");
    assert!(
        distance(&z, &[0.5, 0.5]) < 1e-2,
        "z = {z:?}, {n} evaluations"
    );
    assert!(
        (score.objective + 1.0).abs() < 1e-2,
        "f = {}",
        score.objective
    );
    assert!(
        n < 200,
        "{n} evaluations: it should converge well within the cap"
    );
}
