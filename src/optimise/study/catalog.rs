//! Catalogue variables: a design that can be bought. A variable with `values` (a valve
//! catalogue's diameters) is searched over its whole range like any other; then, for
//! each combination of the catalogue values that bracket the search's best design (the
//! nearest below and above each: at most 2ᵏ combinations), the other variables (the
//! braking length, RV2's re-open timing: settings, not parts) are tuned by a local
//! Nelder–Mead from the search's best, and the study's best is the best of those tuned
//! designs. Half the evaluation budget goes to the search, half to the combinations.

use super::*;

/// Most variables with catalogue values (2⁴ = 16 bracketing combinations).
pub const MAX_VARIABLES: usize = 4;
/// Most values of one catalogue.
pub const MAX_VALUES: usize = 256;

/// A catalogue's values are finite, strictly ascending and inside `[lower, upper]`.
pub fn check_values(values: &[f64], lower: f64, upper: f64) -> Result<(), String> {
    if values.is_empty() || values.len() > MAX_VALUES {
        return Err(format!(
            "a catalogue needs 1 to {MAX_VALUES} values, got {}",
            values.len()
        ));
    }
    if let Some(x) = values.iter().find(|x| !x.is_finite()) {
        return Err(format!("values must be finite numbers, got {x}"));
    }
    if let Some(w) = values.windows(2).find(|w| w[0] >= w[1]) {
        return Err(format!(
            "values must be strictly ascending, got {} then {}",
            w[0], w[1]
        ));
    }
    if let Some(x) = values.iter().find(|&&x| !(x >= lower && x <= upper)) {
        return Err(format!("value {x} is outside [{lower}, {upper}]"));
    }
    Ok(())
}

impl Study {
    /// Whether `design` takes a catalogue value for every variable that has a catalogue
    /// (always, without catalogue variables): the designs a study's best may be.
    pub fn on_catalogue(&self, design: &[f64]) -> bool {
        self.variables
            .iter()
            .zip(design)
            .all(|(v, x)| v.values.as_ref().is_none_or(|values| values.contains(x)))
    }

    /// The evaluations the search may ask for: all of `max_evaluations`, or half of
    /// them when some variable takes catalogue values (the rest tune the combinations).
    pub fn search_evaluations(&self) -> usize {
        if self.variables.iter().any(|v| v.values.is_some()) {
            self.max_evaluations - self.max_evaluations / 2
        } else {
            self.max_evaluations
        }
    }
}

/// The catalogue values next to `x`: the largest at or below it and the smallest at or
/// above it (one value when `x` is one, or lies beyond an end).
fn bracket(values: &[f64], x: f64) -> Vec<f64> {
    let below = values.iter().rev().find(|&&v| v <= x).copied();
    let above = values.iter().find(|&&v| v >= x).copied();
    match (below, above) {
        (Some(b), Some(a)) if a == b => vec![b],
        (Some(b), Some(a)) => vec![b, a],
        (Some(b), None) => vec![b],
        (None, Some(a)) => vec![a],
        (None, None) => Vec::new(),
    }
}

/// Every combination of the bracketing values of the catalogue variables around
/// `design` (`None` for a free variable), the first variable's choice varying fastest.
pub(super) fn combinations(study: &Study, design: &[f64]) -> Vec<Vec<Option<f64>>> {
    let choices: Vec<Vec<Option<f64>>> = study
        .variables
        .iter()
        .zip(design)
        .map(
            |(v, &x)| match v.values.as_deref().map(|values| bracket(values, x)) {
                Some(near) if !near.is_empty() => near.into_iter().map(Some).collect(),
                _ => vec![None],
            },
        )
        .collect();
    let total: usize = choices.iter().map(Vec::len).product();
    (0..total)
        .map(|mut n| {
            choices
                .iter()
                .map(|c| {
                    let pick = c[n % c.len()];
                    n /= c.len();
                    pick
                })
                .collect()
        })
        .collect()
}

/// The study's problem with the catalogue variables held at one combination: the
/// search sees only the free variables.
struct Held<'p, 'a> {
    inner: &'p CaseProblem<'a>,
    held: Vec<Option<f64>>,
    bounds: Vec<Bounds>,
    initial: Vec<f64>,
}

impl Held<'_, '_> {
    fn full(&self, free: &[f64]) -> Vec<f64> {
        let mut free = free.iter();
        self.held
            .iter()
            .map(|h| h.unwrap_or_else(|| free.next().copied().unwrap_or(f64::NAN)))
            .collect()
    }
}

impl Problem for Held<'_, '_> {
    fn bounds(&self) -> &[Bounds] {
        &self.bounds
    }

    fn initial(&self) -> Vec<f64> {
        self.initial.clone()
    }

    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        let full: Vec<Vec<f64>> = designs.iter().map(|d| self.full(d)).collect();
        self.inner.evaluate(&full)
    }
}

/// Tune every bracketing combination around `best` (the search's best design) within
/// `budget` evaluations in all. Returns whether a cancel stopped it.
pub(super) fn tune(
    problem: &CaseProblem,
    best: &[f64],
    budget: usize,
    cancel: Option<&std::sync::atomic::AtomicBool>,
) -> Result<bool, StudyError> {
    let combos = combinations(problem.study, best);
    let share = (budget / combos.len().max(1)).max(1);
    for held in combos {
        let free: Vec<usize> = (0..held.len()).filter(|&i| held[i].is_none()).collect();
        let problem = Held {
            inner: problem,
            bounds: free.iter().map(|&i| problem.bounds[i]).collect(),
            initial: free.iter().map(|&i| best[i]).collect(),
            held,
        };
        if free.is_empty() {
            if cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed)) {
                return Ok(true);
            }
            problem.evaluate(&[Vec::new()]);
            continue;
        }
        let local = Strategy::NelderMead(NelderMeadOptions {
            global: false,
            seed: problem.inner.study.seed,
            ..NelderMeadOptions::default()
        });
        let outcome = search(&problem, &local, share, cancel).map_err(StudyError::Optimiser)?;
        if outcome.stopped == Some(Stop::Cancelled) {
            return Ok(true);
        }
    }
    Ok(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_checked() {
        assert!(check_values(&[0.02, 0.025, 0.032], 0.02, 0.04).is_ok());
        for (values, needle) in [
            (vec![], "1 to 256"),
            (vec![0.02, 0.02], "strictly ascending"),
            (vec![0.03, 0.02], "strictly ascending"),
            (vec![0.02, f64::NAN], "finite"),
            (vec![0.02, 0.05], "outside [0.02, 0.04]"),
        ] {
            let e = check_values(&values, 0.02, 0.04).unwrap_err();
            assert!(e.contains(needle), "{values:?}: {e}");
        }
    }

    #[test]
    fn the_bracketing_values_are_the_nearest_below_and_above() {
        let v = [0.025, 0.032, 0.04, 0.05];
        assert_eq!(bracket(&v, 0.035), vec![0.032, 0.04]);
        assert_eq!(bracket(&v, 0.04), vec![0.04]);
        assert_eq!(bracket(&v, 0.02), vec![0.025]);
        assert_eq!(bracket(&v, 0.06), vec![0.05]);
    }
}
