//! Global search around a local method: a feasibility-first space-filling start and
//! multi-start restarts.
//!
//! 1. The start design and a Latin hypercube of `samples` designs are scored in one
//!    parallel batch.
//! 2. The space-filling designs are ranked by Deb's rules (feasible first, by objective;
//!    then infeasible by violation). The best one farther than `radius` (unit
//!    coordinates, Euclidean) from every earlier start and every earlier run's end starts
//!    the next local run. A local run's own designs are not starts while a sample is
//!    left: they lie in the basin that run explored (on a sheet it followed, a start
//!    0.1 along it would only follow the same sheet again). When no sample is far
//!    enough, every design scored is a candidate, the radius halving while none is.
//! 3. The local runs of this phase are model steps whatever the method
//!    ([`super::trust_region`], COBYLA: linear models of the objective and the
//!    constraints from the run's simplex, solved in a trust region), a small first radius
//!    from a feasible start, a wide one from an infeasible start. On the damper's thin
//!    sheets the model step lands on a sheet and follows it; a simplex method shrinks
//!    onto it and crawls, and a finite-difference model holds over a step of the sheet's
//!    thickness only. A robust design's constraints are modelled per scenario
//!    ([`super::problem::Score::parts`]). A local run ends when it converges, or when
//!    it stalls: `stall` fresh evaluations without a significant gain (objective by
//!    10⁻⁴ relative, violation by 1%), or `room` fresh evaluations in all. The search goes back to 2
//!    until the budget is used up but for a quarter.
//! 4. The polish from the best design found, to its own convergence or the end of the
//!    budget (no stall window: an augmented-Lagrangian run approaches the constraint from
//!    outside, which Deb's rules do not count as progress): see [`run_with_models`] for
//!    which runs (a model run then the study's own method from a feasible best,
//!    Nelder–Mead then the own method from an infeasible one).
//! 5. A polish that converges before the budget ends hands the rest back: back to 2 with
//!    a quarter of what is left kept for the next polish, until the budget is used up or
//!    a round asks for no new design.
//!
//! Each run's share and stall window are small against the budget, so a budget of a few
//! hundred designs tries several basins; the first run starts from the best sample, so a
//! single-basin problem is solved as fast as by the local method alone.

use super::problem::Session;
use super::sweep::{unit_points, SweepKind};
use std::cmp::Ordering;

/// How a multi-start search spends its budget.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Latin-hypercube designs scored first.
    pub samples: usize,
    /// Seed of the hypercube.
    pub seed: u64,
    /// Fresh evaluations without a significant gain that end a local run.
    pub stall: usize,
    /// Most fresh evaluations of one local run.
    pub room: usize,
    /// Least distance (unit coordinates) of a new start from earlier starts and ends.
    pub radius: f64,
    /// Evaluations kept for the final polish from the best design.
    pub polish: usize,
}

impl Plan {
    /// The default plan for `session`'s budget: `samples` (0 = a fifth of the budget, at
    /// least 2 per variable) first, runs of at most a third of the budget, a new start at
    /// least 0.1 from the others.
    pub fn new(session: &Session, samples: usize, seed: u64, stall: usize) -> Plan {
        let budget = session.max_evaluations();
        let samples = if samples == 0 {
            (budget / 5)
                .max(2 * session.dimension())
                .min(budget.saturating_sub(1))
        } else {
            samples
        };
        Plan {
            samples,
            seed,
            stall,
            room: (budget / 3).max(stall),
            radius: 0.1,
            polish: budget / 4,
        }
    }
}

/// Smallest radius tried before the search gives up looking for new starts.
const MIN_RADIUS: f64 = 1e-3;

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The best scored design (Deb's rules) at least `radius` from every point of `taken`:
/// first among the space-filling `samples` (a local run's own designs belong to the basin
/// it explored), then among all designs, halving the radius while none is far enough.
fn next_start(
    session: &Session,
    samples: &[Vec<f64>],
    taken: &[Vec<f64>],
    mut radius: f64,
) -> Option<Vec<f64>> {
    let mut scored = session.scored_unit();
    scored.sort_by(|a, b| a.1.deb_cmp(&b.1).then(Ordering::Equal));
    let far = |z: &Vec<f64>, radius: f64| taken.iter().all(|t| distance(z, t) >= radius);
    if let Some((z, _)) = scored
        .iter()
        .filter(|(z, s)| !s.failed && samples.contains(z))
        .find(|(z, _)| far(z, radius))
    {
        return Some(z.clone());
    }
    while radius >= MIN_RADIUS {
        if let Some((z, _)) = scored
            .iter()
            .filter(|(_, s)| !s.failed)
            .find(|(z, _)| far(z, radius))
        {
            return Some(z.clone());
        }
        radius *= 0.5;
    }
    None
}

/// Run `explore` from successive starts until the budget is used up but for the polish
/// (or a cancel), then `polish` from the best design found.
pub fn run(
    session: &Session,
    plan: &Plan,
    explore: &dyn Fn(&Session) -> Result<(), String>,
    polish: &dyn Fn(&Session) -> Result<(), String>,
) -> Result<(), String> {
    let mut points = vec![session.initial_unit()];
    points.extend(unit_points(
        SweepKind::Lhs,
        session.dimension(),
        plan.samples,
        plan.seed,
    ));
    if session.score_unit(&points).is_err() {
        return Ok(());
    }
    // The samples as the session sees them (clamped into the box, as scored).
    let samples: Vec<Vec<f64>> = points
        .iter()
        .map(|z| session.unit_of(&session.design_at(z)))
        .collect();
    let mut taken: Vec<Vec<f64>> = Vec::new();
    // A polish that converges before the budget ends leaves designs over: they go to
    // another round of exploring runs (from starts not taken yet) and another polish.
    let mut polish_share = plan.polish;
    loop {
        let before = session.evaluations();
        let explore_until = session.max_evaluations().saturating_sub(polish_share);
        while !session.finished() && session.evaluations() < explore_until {
            let Some(start) = next_start(session, &samples, &taken, plan.radius) else {
                break;
            };
            taken.push(start.clone());
            let room = plan.room.min(explore_until - session.evaluations());
            session.begin_local(start, plan.stall, room);
            let outcome = explore(session);
            if let Some(end) = session.end_local() {
                taken.push(end);
            }
            outcome?;
        }
        // The polish: a run from the best design found to its convergence or the budget.
        if let (false, Some((best, _))) = (session.finished(), session.best_unit()) {
            let room = session
                .max_evaluations()
                .saturating_sub(session.evaluations());
            session.begin_local(best, usize::MAX, room);
            let outcome = polish(session);
            session.end_local();
            outcome?;
        }
        if session.finished() || session.evaluations() == before {
            break;
        }
        polish_share = session
            .max_evaluations()
            .saturating_sub(session.evaluations())
            / 4;
    }
    Ok(())
}

/// The global search of both methods. Exploring runs are model steps
/// ([`super::trust_region`]). The polish from a feasible best is a model run to its
/// convergence and then `own` (the study's own method) from its best; from an infeasible
/// best (no run has found a feasible design yet) it is `restore` and then `own`:
/// a thin sheet behind a cliff in the constraints (the bounce-back jumps where the impact
/// speed falls below its limit) defeats a linear model, which a simplex method steps
/// onto. A problem without constraints keeps `own` throughout (a linear model has no
/// curvature to follow a valley with).
pub fn run_with_models(
    session: &Session,
    plan: &Plan,
    own: &dyn Fn(&Session) -> Result<(), String>,
    restore: &dyn Fn(&Session) -> Result<(), String>,
) -> Result<(), String> {
    use super::trust_region::{constrained, explore as model};
    let explore = |s: &Session| match constrained(s) {
        true => model(s),
        false => own(s),
    };
    let polish = |s: &Session| {
        if constrained(s) {
            let feasible = s.score_one(&s.initial_unit()).is_ok_and(|f| f.feasible());
            match feasible {
                true => model(s)?,
                false => restore(s)?,
            }
            s.start_from_best();
        }
        own(s)
    };
    run(session, plan, &explore, &polish)
}
