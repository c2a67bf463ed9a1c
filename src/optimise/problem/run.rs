//! One local run of a multi-start search ([`super::Session::begin_local`]): its own best,
//! and the rules that end it (stall window, share, deadline, a pocket already found, the
//! nominal feasible set reached).

use super::Score;
use std::cmp::Ordering;

/// One local run of a multi-start search: its own best, and when it stalls.
pub(super) struct LocalRun {
    /// Best design asked for during the run (memo hits included) and its score.
    pub(super) best: Option<(Vec<f64>, Score)>,
    /// Fresh evaluations without a significant improvement that end the run.
    pub(super) stall: usize,
    /// Fresh evaluations since the last significant improvement.
    pub(super) since: usize,
    /// Most fresh evaluations of the run.
    pub(super) room: usize,
    pub(super) stalled: bool,
    /// Fresh evaluations after which a run that has found no feasible design ends
    /// ([`super::Session::set_deadline`]; `usize::MAX` = none).
    pub(super) deadline: usize,
    /// Fresh evaluations of the run so far.
    pub(super) used: usize,
    /// Objectives of the pockets earlier runs ended in, and the fresh evaluations
    /// without a significant gain after which a run at one of their levels ends
    /// ([`super::Session::set_known_pockets`]).
    pub(super) known: Vec<f64>,
    pub(super) revisit: usize,
    /// The deadline's period and the best largest violation at its last checkpoint:
    /// a run whose violation has at least halved over a period gets another one.
    pub(super) period: usize,
    pub(super) checkpoint: f64,
    /// The run sees each design at its nominal scenario only, and ends at its first
    /// feasible design ([`super::Session::set_nominal_view`]).
    pub(super) nominal: bool,
    /// The run sees no objective (the constraints alone) and ends at its first feasible
    /// design ([`super::Session::set_feasibility_view`]).
    pub(super) feasibility: bool,
    /// How far inside each normalised constraint a model run aims
    /// ([`super::Session::set_margin`]).
    pub(super) margin: f64,
}

/// Relative objective gain (or violation drop) that counts as progress of a local run.
const SIGNIFICANT: f64 = 1e-4;

/// Relative objective difference within which a run's best is at an earlier run's
/// pocket's level (the benchmark's pockets differ by more than 1 %).
pub(super) const SAME_POCKET: f64 = 2e-3;

/// Whether `new` improves on `old` by more than [`SIGNIFICANT`] under Deb's rules.
fn significant(new: &Score, old: &Score) -> bool {
    match (new.feasible(), old.feasible()) {
        (true, false) => true,
        (false, true) => false,
        (true, true) => {
            new.objective < old.objective - SIGNIFICANT * old.objective.abs().max(1e-12)
        }
        (false, false) => {
            new.worst_violation() < old.worst_violation() * (1.0 - SIGNIFICANT * 100.0)
        }
    }
}

impl LocalRun {
    /// A design's score as the run sees it: its nominal scenario alone
    /// ([`Score::nominal`]), its constraints alone (objective 0), or as it is.
    pub(super) fn view(&self, score: &Score) -> Score {
        if self.nominal {
            return score.nominal();
        }
        let mut seen = score.clone();
        if self.feasibility && !score.failed {
            seen.objective = 0.0;
        }
        seen
    }

    /// Take note of a design asked for during the run; `fresh` when it was just scored.
    pub(super) fn note(&mut self, design: &[f64], score: &Score, fresh: bool) {
        let improves = match &self.best {
            None => true,
            Some((_, best)) => score.deb_cmp(best) == Ordering::Less,
        };
        let progress = match &self.best {
            None => true,
            Some((_, best)) => significant(score, best),
        };
        if improves {
            self.best = Some((design.to_vec(), score.clone()));
        }
        if fresh {
            self.room = self.room.saturating_sub(1);
            self.used += 1;
            self.since = if progress { 0 } else { self.since + 1 };
            // A run whose largest violation has at least halved over the last deadline
            // period converges on the feasible set: it gets another period.
            let violation = self
                .best
                .as_ref()
                .map_or(f64::INFINITY, |(_, b)| b.worst_violation());
            if self.checkpoint.is_infinite() {
                self.checkpoint = violation;
            }
            if self.used >= self.deadline
                && violation > 0.0
                && self.period > 0
                && violation <= 0.5 * self.checkpoint
            {
                self.deadline = self.deadline.saturating_add(self.period);
                self.checkpoint = violation;
            }
            // A run still without a feasible design at its deadline is not going to
            // reach the feasible set: the budget is worth more at another start.
            let hopeless = self.used >= self.deadline
                && !self.best.as_ref().is_some_and(|(_, b)| b.feasible());
            // A run back at the level of a pocket an earlier run ended in, and no longer
            // gaining, is in that pocket again.
            let revisited = self.since >= self.revisit
                && self.best.as_ref().is_some_and(|(_, b)| {
                    b.feasible()
                        && self
                            .known
                            .iter()
                            .any(|k| (b.objective - k).abs() <= SAME_POCKET * k.abs())
                });
            // A run of the nominal view ends on reaching the nominal feasible set.
            let arrived = (self.nominal || self.feasibility)
                && self.best.as_ref().is_some_and(|(_, b)| b.feasible());
            if self.since >= self.stall || self.room == 0 || hopeless || revisited || arrived {
                self.stalled = true;
            }
        }
    }
}
