//! The optimiser's view of a study: a box-bounded problem whose designs score an objective
//! (to minimise) and normalised constraint values, and the [`Session`] every method asks
//! for designs through (memo of what was scored, the hard evaluation cap, the cancel flag).
//!
//! The methods work in unit coordinates `z ∈ [0, 1]ⁿ` (`x = lower + z·(upper − lower)`), so
//! step sizes are relative to each variable's range. A design is clamped into the box
//! before it is scored: nothing outside the bounds is ever evaluated.

mod run;

use run::LocalRun;
use std::cmp::Ordering;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering as AtomicOrdering};
use std::sync::Mutex;

/// Bounds of one design variable, `lower < upper` (the variable's own unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub lower: f64,
    pub upper: f64,
}

impl Bounds {
    pub fn new(lower: f64, upper: f64) -> Bounds {
        Bounds { lower, upper }
    }

    pub fn width(&self) -> f64 {
        self.upper - self.lower
    }

    pub fn contains(&self, x: f64) -> bool {
        x >= self.lower && x <= self.upper
    }

    /// The design value at unit coordinate `z` (clamped to [0, 1]).
    pub fn from_unit(&self, z: f64) -> f64 {
        (self.lower + z.clamp(0.0, 1.0) * self.width()).clamp(self.lower, self.upper)
    }

    /// The unit coordinate of design value `x` (clamped to [0, 1]).
    pub fn to_unit(&self, x: f64) -> f64 {
        ((x - self.lower) / self.width()).clamp(0.0, 1.0)
    }
}

/// What one design scored, in the optimiser's terms.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Objective in the minimising sense (a maximised metric enters negated); NaN when
    /// the evaluation failed.
    pub objective: f64,
    /// Normalised constraint values `g = (value − limit)/|limit|` (`(limit − value)/|limit|`
    /// for a lower limit): `g ≤ 0` holds. +∞ when the metric is missing.
    pub constraints: Vec<f64>,
    /// The evaluation failed (solver error, invalid design, objective missing).
    pub failed: bool,
    /// A robust design's constraint values per scenario (scenario-major,
    /// `constraints.len()` a scenario), whose maximum per constraint is `constraints`;
    /// empty for a design without scenarios. A model-based run models each part (as
    /// smooth as the nominal problem) rather than their maximum (kinked where the binding
    /// scenario changes).
    pub parts: Vec<f64>,
}

impl Score {
    /// The score of a failed evaluation: infeasible with infinite violation.
    pub fn failure(constraint_count: usize) -> Score {
        Score {
            objective: f64::NAN,
            constraints: vec![f64::INFINITY; constraint_count],
            failed: true,
            parts: Vec::new(),
        }
    }

    /// Σ max(0, gᵢ): 0 when every constraint holds, +∞ for a failed evaluation.
    pub fn violation(&self) -> f64 {
        if self.failed {
            return f64::INFINITY;
        }
        self.constraints.iter().map(|g| g.max(0.0)).sum()
    }

    /// maxᵢ max(0, gᵢ): the largest normalised violation (0 when feasible, +∞ for a
    /// failed evaluation). Deb's rules rank infeasible designs by it rather than by the
    /// sum: with one constraint scaled far larger than another (a bounce-back of 0.3 m
    /// against a 5 mm limit is 59, an impact of 4.8 m/s against 1.1 m/s is 3.4) the sum
    /// follows the large one alone and leads a search away from designs that nearly meet
    /// both.
    pub fn worst_violation(&self) -> f64 {
        if self.failed {
            return f64::INFINITY;
        }
        self.constraints
            .iter()
            .map(|g| g.max(0.0))
            .fold(0.0, f64::max)
    }

    pub fn feasible(&self) -> bool {
        !self.failed && self.violation() == 0.0
    }

    /// A robust design's score at its nominal scenario alone (the first scenario's
    /// parts); a design without scenarios as it is.
    pub fn nominal(&self) -> Score {
        let m = self.constraints.len();
        if self.parts.len() < m || self.parts.is_empty() {
            return self.clone();
        }
        Score {
            objective: self.objective,
            constraints: self.parts[..m].to_vec(),
            failed: self.failed,
            parts: Vec::new(),
        }
    }

    /// Deb's feasibility rules as a total order (smaller is better): a feasible design
    /// beats an infeasible one; two feasible ones compare by objective; two infeasible
    /// ones by their largest violation ([`Score::worst_violation`]), then by the sum.
    pub fn deb_cmp(&self, other: &Score) -> Ordering {
        match (self.feasible(), other.feasible()) {
            (true, false) => Ordering::Less,
            (false, true) => Ordering::Greater,
            (true, true) => self.objective.total_cmp(&other.objective),
            (false, false) => self
                .worst_violation()
                .total_cmp(&other.worst_violation())
                .then(self.violation().total_cmp(&other.violation())),
        }
    }
}

/// A box-bounded design problem. The case-based study is one implementation; tests use
/// analytic ones.
pub trait Problem: Sync {
    /// Bounds of each variable, in order.
    fn bounds(&self) -> &[Bounds];
    /// The start design (inside the bounds).
    fn initial(&self) -> Vec<f64>;
    /// Score a batch of designs (all inside the bounds), returned in the same order. An
    /// implementation may run the batch in parallel.
    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score>;
}

/// Why a method stopped asking for designs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Stop {
    #[error("the evaluation budget is used up")]
    Budget,
    #[error("cancelled")]
    Cancelled,
    /// The current local run of a multi-start search stopped improving (or used up its
    /// share); the search goes on from another start.
    #[error("the local run stalled")]
    Stalled,
}

/// One scored design of a session.
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    /// Design values, in the order of the problem's variables.
    pub design: Vec<f64>,
    pub score: Score,
}

#[derive(Default)]
struct Ledger {
    scored: Vec<Scored>,
    index: HashMap<Vec<u64>, usize>,
    stop: Option<Stop>,
    local: Option<LocalRun>,
}

/// The designs a method has asked for: every distinct design is scored once, at most
/// `max_evaluations` of them (a hard cap), in a deterministic order.
pub struct Session<'a> {
    problem: &'a dyn Problem,
    max_evaluations: usize,
    cancel: Option<&'a AtomicBool>,
    ledger: Mutex<Ledger>,
    /// Where the search starts instead of the problem's initial design (unit coordinates).
    start: Mutex<Option<Vec<f64>>>,
}

fn key(design: &[f64]) -> Vec<u64> {
    design.iter().map(|x| x.to_bits()).collect()
}

impl<'a> Session<'a> {
    pub fn new(
        problem: &'a dyn Problem,
        max_evaluations: usize,
        cancel: Option<&'a AtomicBool>,
    ) -> Session<'a> {
        Session {
            problem,
            max_evaluations,
            cancel,
            ledger: Mutex::new(Ledger::default()),
            start: Mutex::new(None),
        }
    }

    pub fn bounds(&self) -> &[Bounds] {
        self.problem.bounds()
    }

    /// The hard cap on designs.
    pub fn max_evaluations(&self) -> usize {
        self.max_evaluations
    }

    pub fn dimension(&self) -> usize {
        self.bounds().len()
    }

    /// The start design in unit coordinates: the problem's initial design, or the best
    /// design so far after [`Session::start_from_best`].
    pub fn initial_unit(&self) -> Vec<f64> {
        if let Some(start) = self.start.lock().unwrap_or_else(|e| e.into_inner()).clone() {
            return start;
        }
        let initial = self.problem.initial();
        self.bounds()
            .iter()
            .zip(&initial)
            .map(|(b, &x)| b.to_unit(x))
            .collect()
    }

    /// The design at unit coordinates `z`.
    pub fn design_at(&self, z: &[f64]) -> Vec<f64> {
        self.bounds()
            .iter()
            .zip(z)
            .map(|(b, &z)| b.from_unit(z))
            .collect()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Ledger> {
        // A panic inside a problem's evaluate poisons nothing we rely on: the ledger is
        // only written after a batch returns.
        self.ledger.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Score a batch of designs given in unit coordinates. Designs already scored are
    /// answered from the memo; the new ones go to the problem in one batch. When the
    /// batch would pass the cap, the designs that fit are scored and `Stop::Budget` is
    /// returned.
    pub fn score_unit(&self, points: &[Vec<f64>]) -> Result<Vec<Score>, Stop> {
        let designs: Vec<Vec<f64>> = points.iter().map(|z| self.design_at(z)).collect();
        self.score(&designs)
    }

    fn score(&self, designs: &[Vec<f64>]) -> Result<Vec<Score>, Stop> {
        let mut ledger = self.lock();
        let local_stop = ledger
            .local
            .as_ref()
            .and_then(|l| l.stalled.then_some(Stop::Stalled));
        if let Some(stop) = ledger.stop.or(local_stop) {
            if designs.iter().any(|d| !ledger.index.contains_key(&key(d))) {
                return Err(stop);
            }
        }
        let mut fresh: Vec<Vec<f64>> = Vec::new();
        for d in designs {
            if !ledger.index.contains_key(&key(d)) && !fresh.contains(d) {
                fresh.push(d.clone());
            }
        }
        if !fresh.is_empty() && self.cancel.is_some_and(|c| c.load(AtomicOrdering::Relaxed)) {
            ledger.stop = Some(Stop::Cancelled);
            return Err(Stop::Cancelled);
        }
        let room = self.max_evaluations.saturating_sub(ledger.scored.len());
        let local_room = ledger.local.as_ref().map_or(usize::MAX, |l| l.room);
        let over_budget = fresh.len() > room;
        let over_local = fresh.len() > local_room;
        fresh.truncate(room.min(local_room));
        let first_fresh = ledger.scored.len();
        if !fresh.is_empty() {
            let scores = self.problem.evaluate(&fresh);
            for (design, score) in fresh.into_iter().zip(scores) {
                let at = ledger.scored.len();
                ledger.index.insert(key(&design), at);
                ledger.scored.push(Scored { design, score });
            }
        }
        if ledger.local.is_some() {
            let Ledger {
                scored,
                index,
                local,
                ..
            } = &mut *ledger;
            if let Some(local) = local.as_mut() {
                let mut noted = std::collections::HashSet::new();
                for d in designs {
                    if let Some(&at) = index.get(&key(d)) {
                        if noted.insert(at) {
                            let score = local.view(&scored[at].score);
                            local.note(&scored[at].design, &score, at >= first_fresh);
                        }
                    }
                }
            }
        }
        if over_budget {
            ledger.stop = Some(Stop::Budget);
            return Err(Stop::Budget);
        }
        if over_local {
            if let Some(local) = ledger.local.as_mut() {
                local.stalled = true;
            }
            return Err(Stop::Stalled);
        }
        Ok(designs
            .iter()
            .map(|d| {
                let score = &ledger.scored[ledger.index[&key(d)]].score;
                match &ledger.local {
                    Some(local) => local.view(score),
                    None => score.clone(),
                }
            })
            .collect())
    }

    /// Begin a local run from `start` (unit coordinates): from now on the search starts
    /// there, [`Session::best_unit`] is the run's own best, and the run stops
    /// ([`Stop::Stalled`]) after `stall` fresh evaluations without a significant gain
    /// or `room` fresh evaluations in all.
    pub fn begin_local(&self, start: Vec<f64>, stall: usize, room: usize) {
        *self.start.lock().unwrap_or_else(|e| e.into_inner()) = Some(start);
        self.lock().local = Some(LocalRun {
            best: None,
            stall: stall.max(1),
            since: 0,
            room: room.max(1),
            stalled: false,
            deadline: usize::MAX,
            used: 0,
            known: Vec::new(),
            revisit: usize::MAX,
            period: 0,
            checkpoint: f64::INFINITY,
            nominal: false,
            feasibility: false,
            margin: 0.0,
        });
    }

    /// Let the current local run's model steps aim `margin` inside every normalised
    /// constraint (see [`super::trust_region`]).
    pub fn set_margin(&self, margin: f64) {
        if let Some(local) = self.lock().local.as_mut() {
            local.margin = margin;
        }
    }

    /// The current local run's margin (0 outside a run).
    pub fn margin(&self) -> f64 {
        self.lock().local.as_ref().map_or(0.0, |l| l.margin)
    }

    /// Let the current local run see no objective (every design's objective 0: the
    /// constraints alone), and end it at its first feasible design: a robust run's way
    /// down a valley of falling violation, without the objective pulling it back up
    /// (see [`super::global`]).
    pub fn set_feasibility_view(&self) {
        if let Some(local) = self.lock().local.as_mut() {
            local.feasibility = true;
        }
    }

    /// Let the current local run see every design at its nominal scenario only
    /// ([`Score::nominal`]), and end it at its first feasible design (there).
    pub fn set_nominal_view(&self) {
        if let Some(local) = self.lock().local.as_mut() {
            local.nominal = true;
        }
    }

    /// End the current local run ([`Stop::Stalled`]) once its best is feasible, at the
    /// level of one of `objectives` (the pockets earlier runs ended in, within
    /// `run::SAME_POCKET` relative) and has not gained significantly for `window` fresh
    /// designs: the run has come back to a pocket already found.
    pub fn set_known_pockets(&self, objectives: Vec<f64>, window: usize) {
        if let Some(local) = self.lock().local.as_mut() {
            local.known = objectives;
            local.revisit = window.max(1);
        }
    }

    /// End the current local run ([`Stop::Stalled`]) once it has scored `deadline` fresh
    /// designs without finding a feasible one (a run that has found one goes on).
    pub fn set_deadline(&self, deadline: usize) {
        if let Some(local) = self.lock().local.as_mut() {
            local.deadline = deadline.max(1);
        }
    }

    /// Give the current local run another deadline period each time its largest
    /// violation has at least halved over the last one (a run converging on the
    /// feasible set, not crawling toward it).
    pub fn extend_deadline_while_halving(&self) {
        if let Some(local) = self.lock().local.as_mut() {
            local.period = local.deadline;
        }
    }

    /// End the local run; its best design in unit coordinates (None when it asked for
    /// nothing).
    pub fn end_local(&self) -> Option<Vec<f64>> {
        *self.start.lock().unwrap_or_else(|e| e.into_inner()) = None;
        let local = self.lock().local.take()?;
        let (design, _) = local.best?;
        Some(self.unit_of(&design))
    }

    /// Unit coordinates of a design.
    pub fn unit_of(&self, design: &[f64]) -> Vec<f64> {
        self.bounds()
            .iter()
            .zip(design)
            .map(|(b, &x)| b.to_unit(x))
            .collect()
    }

    /// Every design scored so far with its score, in unit coordinates, in order.
    pub fn scored_unit(&self) -> Vec<(Vec<f64>, Score)> {
        self.lock()
            .scored
            .iter()
            .map(|s| (self.unit_of(&s.design), s.score.clone()))
            .collect()
    }

    /// Score one design in unit coordinates.
    pub fn score_one(&self, z: &[f64]) -> Result<Score, Stop> {
        self.score_unit(&[z.to_vec()])
            .map(|mut v| v.pop().unwrap_or_else(|| Score::failure(0)))
    }

    /// How many designs have been scored.
    pub fn evaluations(&self) -> usize {
        self.lock().scored.len()
    }

    /// Why the session stopped taking new designs, if it did (a stalled local run
    /// counts while it lasts).
    pub fn stopped(&self) -> Option<Stop> {
        let ledger = self.lock();
        ledger.stop.or(ledger
            .local
            .as_ref()
            .and_then(|l| l.stalled.then_some(Stop::Stalled)))
    }

    /// Whether the session takes no more designs at all (budget or cancel).
    pub fn finished(&self) -> bool {
        self.lock().stop.is_some()
    }

    /// The best design so far by Deb's rules (the first of equals), in unit coordinates;
    /// during a local run, that run's own best.
    pub fn best_unit(&self) -> Option<(Vec<f64>, Score)> {
        let ledger = self.lock();
        if let Some(local) = &ledger.local {
            return local
                .best
                .as_ref()
                .map(|(d, s)| (self.unit_of(d), s.clone()));
        }
        best_of(&ledger.scored).map(|s| {
            let z = self
                .bounds()
                .iter()
                .zip(&s.design)
                .map(|(b, &x)| b.to_unit(x))
                .collect();
            (z, s.score.clone())
        })
    }

    /// Start the search from the best design scored so far (Deb's rules).
    pub fn start_from_best(&self) {
        if let Some((z, _)) = self.best_unit() {
            *self.start.lock().unwrap_or_else(|e| e.into_inner()) = Some(z);
        }
    }

    /// Everything scored, in order.
    pub fn into_scored(self) -> Vec<Scored> {
        self.ledger
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .scored
    }
}

/// The best of `scored` by Deb's rules; the earliest wins a tie.
pub fn best_of(scored: &[Scored]) -> Option<&Scored> {
    scored.iter().reduce(|best, s| {
        if s.score.deb_cmp(&best.score) == Ordering::Less {
            s
        } else {
            best
        }
    })
}

#[cfg(test)]
mod tests;
