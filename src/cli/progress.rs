//! A study's progress on stderr: a bar on a terminal, a plain line every tenth of the
//! cap otherwise, with the best feasible objective so far.

use anyhow::Context;
use catapult::optimise::{Evaluation, Sense, Study};
use std::sync::Mutex;

/// The best feasible objective value seen so far, in the study's sense.
#[derive(Debug)]
pub struct BestSoFar {
    sense: Sense,
    best: Mutex<Option<f64>>,
}

impl BestSoFar {
    pub fn new(sense: Sense) -> Self {
        BestSoFar {
            sense,
            best: Mutex::new(None),
        }
    }

    /// Record `e`; its objective when it is feasible and better than every one before.
    pub fn improve(&self, e: &Evaluation) -> Option<f64> {
        let (true, Some(v)) = (e.feasible, e.objective) else {
            return None;
        };
        let mut best = self.best.lock().unwrap_or_else(|p| p.into_inner());
        let better = best.is_none_or(|b| match self.sense {
            Sense::Maximize => v > b,
            Sense::Minimize => v < b,
        });
        better.then(|| {
            *best = Some(v);
            v
        })
    }
}

/// The progress of one study: the bar (hidden when stderr is not a terminal) and the
/// best so far.
pub struct StudyProgress<'a> {
    study: &'a Study,
    bar: indicatif::ProgressBar,
    best: BestSoFar,
}

impl<'a> StudyProgress<'a> {
    pub fn new(study: &'a Study) -> anyhow::Result<Self> {
        let bar = indicatif::ProgressBar::new(study.max_evaluations as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} evaluations [{elapsed_precise}] {msg}",
            )
            .context("progress bar template")?,
        );
        Ok(StudyProgress {
            study,
            bar,
            best: BestSoFar::new(study.objective.sense),
        })
    }

    /// One evaluation done.
    pub fn evaluated(&self, e: &Evaluation) {
        let bar = &self.bar;
        bar.inc(1);
        let counts = self.study.on_catalogue(&e.variables);
        if let Some(v) = counts.then(|| self.best.improve(e)).flatten() {
            bar.set_message(format!(
                "best feasible {} = {v:.4}",
                self.study.objective.metric
            ));
        }
        // Not a terminal (a batch job's log): a plain line every tenth of the cap.
        let (done, cap) = (e.index + 1, self.study.max_evaluations);
        if bar.is_hidden() && (done % (cap / 10).max(1) == 0) {
            eprintln!("{done}/{cap} evaluations {}", bar.message());
        }
    }

    pub fn finish(&self) {
        self.bar.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evaluation(feasible: bool, objective: Option<f64>) -> Evaluation {
        Evaluation {
            index: 0,
            variables: Vec::new(),
            case_hash: String::new(),
            metrics: None,
            objective,
            feasible,
            violation: 0.0,
            error: None,
            scenarios: Vec::new(),
            spread: None,
        }
    }

    #[test]
    fn best_so_far_keeps_the_best_feasible_value_in_the_sense() {
        let best = BestSoFar::new(Sense::Minimize);
        assert_eq!(best.improve(&evaluation(true, Some(3.0))), Some(3.0));
        assert_eq!(best.improve(&evaluation(true, Some(4.0))), None);
        assert_eq!(best.improve(&evaluation(false, Some(1.0))), None);
        assert_eq!(best.improve(&evaluation(true, None)), None);
        assert_eq!(best.improve(&evaluation(true, Some(2.5))), Some(2.5));
        let best = BestSoFar::new(Sense::Maximize);
        assert_eq!(best.improve(&evaluation(true, Some(3.0))), Some(3.0));
        assert_eq!(best.improve(&evaluation(true, Some(2.0))), None);
        assert_eq!(best.improve(&evaluation(true, Some(5.0))), Some(5.0));
    }
}
