use super::*;

struct Sphere {
    bounds: Vec<Bounds>,
    calls: Mutex<usize>,
}

impl Problem for Sphere {
    fn bounds(&self) -> &[Bounds] {
        &self.bounds
    }
    fn initial(&self) -> Vec<f64> {
        vec![0.5; self.bounds.len()]
    }
    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        *self.calls.lock().unwrap() += designs.len();
        designs
            .iter()
            .map(|d| Score {
                objective: d.iter().map(|x| x * x).sum(),
                constraints: vec![],
                failed: false,
                parts: Vec::new(),
            })
            .collect()
    }
}

fn sphere() -> Sphere {
    Sphere {
        bounds: vec![Bounds::new(-1.0, 1.0); 2],
        calls: Mutex::new(0),
    }
}

#[test]
fn memo_answers_repeats_and_cap_is_hard() {
    let p = sphere();
    let s = Session::new(&p, 3, None);
    let a = vec![0.5, 0.5];
    let b = vec![0.25, 0.5];
    s.score_unit(&[a.clone(), a.clone(), b.clone()]).unwrap();
    assert_eq!(*p.calls.lock().unwrap(), 2);
    s.score_unit(std::slice::from_ref(&b)).unwrap();
    assert_eq!(*p.calls.lock().unwrap(), 2);
    let over = s.score_unit(&[vec![0.0, 0.0], vec![1.0, 1.0]]);
    assert_eq!(over, Err(Stop::Budget));
    assert_eq!(s.evaluations(), 3);
    // Memo hits are still answered after the cap.
    assert!(s.score_unit(&[a]).is_ok());
    assert_eq!(s.score_one(&[0.7, 0.7]), Err(Stop::Budget));
}

#[test]
fn unit_coordinates_are_clamped_into_the_box() {
    let p = sphere();
    let s = Session::new(&p, 10, None);
    assert_eq!(s.design_at(&[-0.5, 1.5]), vec![-1.0, 1.0]);
    assert_eq!(s.design_at(&[0.5, 0.75]), vec![0.0, 0.5]);
}

#[test]
fn deb_rules_order() {
    let feas = |f: f64| Score {
        objective: f,
        constraints: vec![-0.1],
        failed: false,
        parts: Vec::new(),
    };
    let infeas = |g: f64| Score {
        objective: -100.0,
        constraints: vec![g],
        failed: false,
        parts: Vec::new(),
    };
    assert_eq!(feas(5.0).deb_cmp(&infeas(0.01)), Ordering::Less);
    assert_eq!(feas(1.0).deb_cmp(&feas(2.0)), Ordering::Less);
    assert_eq!(infeas(0.1).deb_cmp(&infeas(0.2)), Ordering::Less);
    assert_eq!(infeas(1e9).deb_cmp(&Score::failure(1)), Ordering::Less);
    assert_eq!(Score::failure(1).violation(), f64::INFINITY);
}

/// Feasible where `x₀ ≥ 0.5` (a unit box).
struct HalfPlane;

impl Problem for HalfPlane {
    fn bounds(&self) -> &[Bounds] {
        const B: [Bounds; 2] = [Bounds {
            lower: 0.0,
            upper: 1.0,
        }; 2];
        &B
    }
    fn initial(&self) -> Vec<f64> {
        vec![0.1, 0.1]
    }
    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        designs
            .iter()
            .map(|d| Score {
                objective: d[0] + d[1],
                constraints: vec![0.5 - d[0]],
                failed: false,
                parts: Vec::new(),
            })
            .collect()
    }
}

#[test]
fn a_local_run_without_a_feasible_design_ends_at_its_deadline() {
    let s = Session::new(&HalfPlane, 100, None);
    s.begin_local(vec![0.1, 0.1], usize::MAX, 100);
    s.set_deadline(3);
    // Three fresh infeasible designs (each a gain: the violation falls) are scored...
    for x in [0.1, 0.2, 0.3] {
        assert!(s.score_one(&[x, 0.0]).is_ok(), "{x}");
    }
    // ...and the fourth is refused: the run has stalled, memo hits still answer.
    assert_eq!(s.score_one(&[0.4, 0.0]), Err(Stop::Stalled));
    assert!(s.score_one(&[0.2, 0.0]).is_ok());
    assert_eq!(s.end_local(), Some(vec![0.3, 0.0]));
    // A run that has found a feasible design goes on past the deadline.
    s.begin_local(vec![0.6, 0.0], usize::MAX, 100);
    s.set_deadline(3);
    for x in [0.6, 0.7, 0.8, 0.9, 1.0] {
        assert!(s.score_one(&[x, 0.5]).is_ok(), "{x}");
    }
    assert_eq!(s.evaluations(), 8);
}

#[test]
fn a_run_back_in_a_known_pocket_ends_there() {
    // The pocket of HalfPlane (minimise x₀ + x₁ on x₀ ≥ 0.5) is at objective 0.5.
    let s = Session::new(&HalfPlane, 100, None);
    s.begin_local(vec![0.9, 0.3], usize::MAX, 100);
    s.set_known_pockets(vec![0.5], 2);
    // Gains down to the pocket's level are scored...
    for z in [[0.9, 0.3], [0.7, 0.1], [0.5, 0.0]] {
        assert!(s.score_one(&z).is_ok(), "{z:?}");
    }
    // ...then two designs without a significant gain, and the run has ended.
    assert!(s.score_one(&[0.6, 0.0]).is_ok());
    assert!(s.score_one(&[0.55, 0.0]).is_ok());
    assert_eq!(s.score_one(&[0.52, 0.0]), Err(Stop::Stalled));
    s.end_local();
    // The same designs with no pocket known at that level go on.
    let s = Session::new(&HalfPlane, 100, None);
    s.begin_local(vec![0.9, 0.3], usize::MAX, 100);
    s.set_known_pockets(vec![0.8], 2);
    for z in [[0.9, 0.3], [0.7, 0.1], [0.5, 0.0], [0.6, 0.0], [0.55, 0.0]] {
        assert!(s.score_one(&z).is_ok(), "{z:?}");
    }
    assert!(s.score_one(&[0.52, 0.0]).is_ok());
}

#[test]
fn a_restoring_run_whose_violation_halves_gets_another_deadline() {
    // Violations 0.4 then 0.15 over the first period of 2 fresh designs (more than
    // halved: another period), then 0.1 and 0.08 (not halved again: the run ends).
    let s = Session::new(&HalfPlane, 100, None);
    s.begin_local(vec![0.1, 0.0], usize::MAX, 100);
    s.set_deadline(2);
    s.extend_deadline_while_halving();
    for x in [0.1, 0.35, 0.4, 0.42] {
        assert!(s.score_one(&[x, 0.0]).is_ok(), "{x}");
    }
    assert_eq!(s.score_one(&[0.43, 0.0]), Err(Stop::Stalled));
    // Without the extension the same run ends at its deadline of 2.
    let s = Session::new(&HalfPlane, 100, None);
    s.begin_local(vec![0.1, 0.0], usize::MAX, 100);
    s.set_deadline(2);
    for x in [0.1, 0.35] {
        assert!(s.score_one(&[x, 0.0]).is_ok(), "{x}");
    }
    assert_eq!(s.score_one(&[0.4, 0.0]), Err(Stop::Stalled));
}

/// Two scenarios: the nominal one feasible where `x₀ ≥ 0.5`, the other where
/// `x₀ ≥ 0.8`.
struct TwoScenarios;

impl Problem for TwoScenarios {
    fn bounds(&self) -> &[Bounds] {
        const B: [Bounds; 1] = [Bounds {
            lower: 0.0,
            upper: 1.0,
        }];
        &B
    }
    fn initial(&self) -> Vec<f64> {
        vec![0.1]
    }
    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        designs
            .iter()
            .map(|d| {
                let parts = vec![0.5 - d[0], 0.8 - d[0]];
                Score {
                    objective: d[0],
                    constraints: vec![parts[1]],
                    failed: false,
                    parts,
                }
            })
            .collect()
    }
}

#[test]
fn the_nominal_view_sees_the_nominal_scenario_and_ends_on_reaching_it() {
    let s = Session::new(&TwoScenarios, 100, None);
    s.begin_local(vec![0.1], usize::MAX, 100);
    s.set_nominal_view();
    let seen = s.score_one(&[0.6]).unwrap();
    assert!(seen.feasible() && seen.parts.is_empty(), "{seen:?}");
    assert!((seen.constraints[0] + 0.1).abs() < 1e-12);
    // Nominal-feasible reached: the run takes no fresh design.
    assert_eq!(s.score_one(&[0.7]), Err(Stop::Stalled));
    assert_eq!(s.end_local(), Some(vec![0.6]));
    // Outside the view the same design is robust-infeasible (the second scenario).
    let robust = s.score_one(&[0.6]).unwrap();
    assert!(!robust.feasible());
    assert!((robust.constraints[0] - 0.2).abs() < 1e-12);
}

#[test]
fn the_feasibility_view_sees_the_constraints_alone_and_ends_on_reaching_them() {
    let s = Session::new(&TwoScenarios, 100, None);
    s.begin_local(vec![0.1], usize::MAX, 100);
    s.set_feasibility_view();
    // Every scenario's constraint is seen (robust-infeasible below 0.8), the objective not.
    let seen = s.score_one(&[0.5]).unwrap();
    assert!(!seen.feasible() && seen.objective == 0.0, "{seen:?}");
    assert!((seen.constraints[0] - 0.3).abs() < 1e-12);
    assert_eq!(seen.parts.len(), 2);
    // Two robust-feasible designs in one batch: the objective (x) would rank 0.85 first;
    // the view sees them equal and keeps the first.
    let both = s.score_unit(&[vec![0.95], vec![0.85]]).unwrap();
    assert!(both.iter().all(|b| b.feasible() && b.objective == 0.0));
    // Robust-feasible reached: the run takes no fresh design.
    assert_eq!(s.score_one(&[0.9]), Err(Stop::Stalled));
    assert_eq!(s.end_local(), Some(vec![0.95]));
    // Outside the view the designs keep their objective, and the best is by it.
    assert_eq!(s.score_one(&[0.85]).unwrap().objective, 0.85);
    assert_eq!(s.best_unit().map(|b| b.0), Some(vec![0.85]));
}

#[test]
fn cancel_stops_new_designs() {
    let p = sphere();
    let flag = AtomicBool::new(true);
    let s = Session::new(&p, 10, Some(&flag));
    assert_eq!(s.score_one(&[0.5, 0.5]), Err(Stop::Cancelled));
    assert_eq!(s.evaluations(), 0);
}
