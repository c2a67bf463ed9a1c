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
//!    10⁻⁴ relative, violation by 1%), or `room` fresh evaluations in all; on a problem
//!    without scenarios also when it has found no feasible design after its deadline
//!    (`8 (n + 1)` fresh evaluations, [`Plan::deadline`]); and when it comes back to a
//!    pocket an earlier run ended in (its feasible best within 2·10⁻³ of such a run's
//!    objective, `n + 1` fresh evaluations without a gain): a sheet may be flat along a
//!    variable, so two ends far apart in coordinates can be one pocket. On a robust
//!    problem each run first reaches the nominal feasible set (it sees the designs at
//!    the nominal scenario only and ends at the first feasible one there, or after
//!    `8 (n + 1)`), then the robust feasible set with the constraints alone (it sees
//!    no objective, and ends at its first robust-feasible design; a run that finds none
//!    ends there, unless it stalled just outside the robust set, when it goes on from
//!    its best aiming a margin inside the constraints, [`super::trust_region::MARGIN`]),
//!    and the robust run goes on from there. The search goes back to 2
//!    until the budget is used up but for a quarter.
//! 4. Restoration, while no design is feasible (a problem without scenarios): from each
//!    exploring run's own best, best first and distinct by `radius`, a restoring run
//!    (Nelder–Mead) with the same stall window and deadline, until one finds a feasible
//!    design; a restoring run whose violation has at least halved over a deadline
//!    period gets another period. A thin sheet behind a cliff (the bounce-back jumps where the impact speed
//!    falls below its limit) is met by several runs at several places on the cliff; the
//!    best of them is not always the one next to the feasible slit.
//! 5. The polish from the best design found, to its own convergence or the end of the
//!    budget (no stall window: an augmented-Lagrangian run approaches the constraint from
//!    outside, which Deb's rules do not count as progress): see [`run_with_models`] for
//!    which runs (a model run then the study's own method from a feasible best,
//!    Nelder–Mead then the own method from an infeasible one; on a robust problem a model
//!    run then the own method from an infeasible best, and a model run alone from a
//!    feasible one, which hands the rest of the budget back to 6).
//! 6. A polish that converges before the budget ends hands the rest back: back to 2 with
//!    a quarter of what is left kept for the next polish, until the budget is used up or
//!    a round asks for no new design.
//!
//! Each run's share and stall window are small against the budget, so a budget of a few
//! hundred designs tries several basins; the first run starts from the best sample, so a
//! single-basin problem is solved as fast as by the local method alone.

use super::problem::{Score, Session};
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
    /// Fresh evaluations after which a run that has found no feasible design ends
    /// (exploring and restoring runs of a problem without scenarios).
    pub deadline: usize,
}

impl Plan {
    /// The default plan for `session`'s budget: `samples` (0 = a fifth of the budget, a
    /// tenth on a robust problem, at least 2 per variable) first, runs of at most a third
    /// of the budget, a new start at least 0.1 from the others. A robust problem's
    /// samples are starts only (1 in 20 000 of the robust reference problem's box is
    /// robust-feasible), and its runs are long: the designs go to the runs.
    pub fn new(session: &Session, samples: usize, seed: u64, stall: usize) -> Plan {
        let budget = session.max_evaluations();
        let share = if nominal(session) {
            NOMINAL_SAMPLES
        } else {
            ROBUST_SAMPLES
        };
        let samples = if samples == 0 {
            (budget / share)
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
            deadline: DEADLINE_PER_VERTEX * (session.dimension() + 1),
        }
    }
}

/// The default space-filling start is a fifth of the budget, a tenth on a robust problem
/// (measured in the seventh round, see docs/optimisation.md).
const NOMINAL_SAMPLES: usize = 5;
const ROBUST_SAMPLES: usize = 10;

/// A run's deadline per vertex of a simplex (`n + 1` designs): measured on the benchmark
/// set, the exploring runs that reach the feasible set do so within 1 to 36 fresh
/// designs; those that do not crawl on for 40 to 90 at a violation that never reaches 0.
pub const DEADLINE_PER_VERTEX: usize = 8;

/// Whether the problem has no scenarios (judged by its first scored design). A robust
/// problem's feasible set (every scenario at once) is reached by long runs whose
/// violation falls slowly but steadily: it keeps the runs without a deadline.
fn nominal(session: &Session) -> bool {
    session
        .score_one(&session.initial_unit())
        .is_ok_and(|s| s.parts.is_empty())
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
/// (or a cancel), `restore` from their ends while nothing is feasible, then `polish` from
/// the best design found.
pub fn run(
    session: &Session,
    plan: &Plan,
    explore: &dyn Fn(&Session) -> Result<(), String>,
    polish: &dyn Fn(&Session) -> Result<(), String>,
    restore: &dyn Fn(&Session) -> Result<(), String>,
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
    let mut pockets: Vec<f64> = Vec::new();
    // Every exploring run's own best, for the restoration below.
    let mut ends: Vec<(Vec<f64>, Score)> = Vec::new();
    // Deadlines and restoration for a problem without scenarios (see [`Plan::deadline`]).
    let deadline = nominal(session).then_some(plan.deadline);
    // A polish that converges before the budget ends leaves designs over: they go to
    // another round of exploring runs (from starts not taken yet) and another polish.
    let mut polish_share = plan.polish;
    loop {
        let before = session.evaluations();
        let explore_until = session.max_evaluations().saturating_sub(polish_share);
        // The next run's share: its room, within what exploring has left (None: nothing).
        let share = || {
            Some(
                plan.room
                    .min(explore_until.saturating_sub(session.evaluations())),
            )
            .filter(|&room| room > 0)
        };
        while !session.finished() && session.evaluations() < explore_until {
            let Some(start) = next_start(session, &samples, &taken, plan.radius) else {
                break;
            };
            taken.push(start.clone());
            let mut from = start;
            if deadline.is_none() {
                // A robust problem: the run first reaches the nominal feasible set (the
                // designs robust ones are found from), then goes on robustly from there.
                let Some(room) = share() else { break };
                session.begin_local(from.clone(), plan.stall, room);
                session.set_nominal_view();
                session.set_deadline(plan.deadline);
                let outcome = explore(session);
                let end = session.end_local();
                outcome?;
                match end {
                    Some(end) if !session.finished() => from = end,
                    _ => break,
                }
                // Then down to the robust feasible set with the constraints alone: the
                // way there is a long valley of falling violation along which the
                // objective rises, and a run that weighs both crawls (seventh round).
                // Its best and end, at a margin inside the constraints.
                let feasibility_run = |start: Vec<f64>, room: usize, margin: f64| {
                    session.begin_local(start, plan.stall, room);
                    session.set_feasibility_view();
                    session.set_margin(margin);
                    let outcome = explore(session);
                    let best = session.best_unit().map(|(_, b)| b);
                    let end = session.end_local();
                    outcome.map(|()| (best, end))
                };
                let Some(room) = share() else { break };
                let (mut best, mut end) = feasibility_run(from, room, 0.0)?;
                // A run that stalled just outside the robust set (its models converge
                // onto the sheet from outside) goes on from its best, aiming a margin
                // inside the constraints ([`super::trust_region::MARGIN`]).
                let near_miss = best.as_ref().is_some_and(super::trust_region::is_near_miss);
                if let (true, false, Some(near), Some(room)) =
                    (near_miss, session.finished(), end.clone(), share())
                {
                    let (again, last) = feasibility_run(near, room, super::trust_region::MARGIN)?;
                    best = again;
                    end = last.or(end);
                }
                let reached = best.is_some_and(|b| b.feasible());
                match end {
                    Some(end) if reached && !session.finished() => from = end,
                    Some(end) => {
                        // No robust design: the run ends here (a start for no one else).
                        taken.push(end);
                        continue;
                    }
                    None => break,
                }
            }
            let Some(room) = share() else { break };
            session.begin_local(from, plan.stall, room);
            if let Some(deadline) = deadline {
                session.set_deadline(deadline);
            }
            // A run that comes back to a pocket an earlier run ended in ends there.
            session.set_known_pockets(pockets.clone(), session.dimension() + 1);
            let outcome = explore(session);
            if let Some(best) = session.best_unit() {
                if best.1.feasible() {
                    pockets.push(best.1.objective);
                }
                ends.push(best);
            }
            if let Some(end) = session.end_local() {
                taken.push(end);
            }
            outcome?;
        }
        // Restoration while nothing is feasible: from each run's end, best first
        // (distinct by `radius`), a run of `restore` with the exploring runs' stall
        // window and deadline, until one finds a feasible design.
        if let Some(deadline) = deadline {
            ends.sort_by(|a, b| a.1.deb_cmp(&b.1));
            let mut tried: Vec<Vec<f64>> = Vec::new();
            for (z, _) in ends.clone() {
                let found = session.best_unit().is_some_and(|(_, s)| s.feasible());
                if found || session.finished() {
                    break;
                }
                if tried.iter().any(|t| distance(t, &z) < plan.radius) {
                    continue;
                }
                tried.push(z.clone());
                let room = session
                    .max_evaluations()
                    .saturating_sub(session.evaluations());
                session.begin_local(z, plan.stall, room);
                session.set_deadline(deadline);
                session.extend_deadline_while_halving();
                let outcome = restore(session);
                session.end_local();
                outcome?;
            }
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
/// onto. On a robust problem the polish is a model run whatever the best (its way to
/// the robust set is a valley that the per-scenario models follow and a simplex crawls
/// along), then `own` from an infeasible best only: from a feasible one the model run
/// has converged in its pocket, and the rest of the budget goes to more exploring
/// rounds, which may find a better pocket. A problem without constraints keeps `own`
/// throughout (a linear model has no curvature to follow a valley with).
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
            let first = s.score_one(&s.initial_unit());
            let feasible = first.as_ref().is_ok_and(|f| f.feasible());
            let robust = first.is_ok_and(|f| !f.parts.is_empty());
            match feasible || robust {
                true => model(s)?,
                false => restore(s)?,
            }
            if feasible && robust {
                // The model run has converged in its pocket: the rest of the budget
                // goes back to exploring rounds, which may find a better pocket.
                return Ok(());
            }
            s.start_from_best();
        }
        own(s)
    };
    let restoring = |s: &Session| match constrained(s) {
        true => restore(s),
        false => Ok(()),
    };
    run(session, plan, &explore, &polish, &restoring)
}
