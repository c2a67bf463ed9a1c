//! The optimiser's benchmark set: design problems (study documents) with brute-force
//! references, and the check that each method with its defaults comes within a tolerance
//! of the reference in a budget (`catapult bench-problems`).
//!
//! A reference is a seeded Latin hypercube of the problem's box (every sample a lumped
//! run), whose best distinct designs (Deb's rules, at least 0.05 apart in unit
//! coordinates) are then refined by local Nelder–Mead runs. The best of all of it is the
//! reference's best feasible objective. A robust problem (a study with a `robustness`
//! block) is referenced the same way with every design judged over its scenarios: the
//! samples and the refinements are robust evaluations (designs × scenarios lumped runs).

use super::{run_study, Evaluator, Method, Sense, Study, StudyError, StudyHooks, SweepKind};
use serde::{Deserialize, Serialize};

/// A problem's brute-force reference, as kept beside its study document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub problem: String,
    /// Latin-hypercube samples of the box.
    pub samples: usize,
    pub seed: u64,
    /// How many of the samples are feasible.
    pub feasible_samples: usize,
    /// The best feasible sample's objective (before refinement).
    pub best_sample: Option<f64>,
    /// Local refinements run, and the evaluations they used.
    pub refinements: usize,
    pub refinement_evaluations: usize,
    /// The best feasible design found (variables in the study's order) and its objective.
    pub best_variables: Vec<f64>,
    pub best_objective: f64,
    /// The command that regenerates this file.
    pub command: String,
}

/// Designs per local refinement of a reference.
pub const REFINE_EVALUATIONS: usize = 300;

fn unit(study: &Study, x: &[f64]) -> Vec<f64> {
    study
        .variables
        .iter()
        .zip(x)
        .map(|(v, &x)| (x - v.lower) / (v.upper - v.lower))
        .collect()
}

fn better(sense: Sense, a: f64, b: f64) -> bool {
    match sense {
        Sense::Maximize => a > b,
        Sense::Minimize => a < b,
    }
}

/// Compute the brute-force reference of `study`: `samples` Latin-hypercube designs
/// (seed `seed`), then `refine` local Nelder–Mead runs from the best distinct samples.
pub fn reference(
    name: &str,
    study: &Study,
    samples: usize,
    seed: u64,
    refine: usize,
    evaluator: &dyn Evaluator,
    command: &str,
) -> Result<Reference, StudyError> {
    let mut sweep = study.clone();
    sweep.method = Method::Sweep;
    sweep.sweep = SweepKind::Lhs;
    sweep.samples = Some(samples);
    sweep.max_evaluations = samples;
    sweep.seed = seed;
    let swept = run_study(&sweep, evaluator, &StudyHooks::default())?;
    let sense = study.objective.sense;
    let mut ranked: Vec<&super::Evaluation> = swept
        .evaluations
        .iter()
        .filter(|e| e.error.is_none())
        .collect();
    // Deb's rules: feasible by objective first, then infeasible by violation.
    ranked.sort_by(|a, b| match (a.feasible, b.feasible) {
        (true, false) => std::cmp::Ordering::Less,
        (false, true) => std::cmp::Ordering::Greater,
        (true, true) => {
            let (fa, fb) = (
                a.objective.unwrap_or(f64::NAN),
                b.objective.unwrap_or(f64::NAN),
            );
            match sense {
                Sense::Maximize => fb.total_cmp(&fa),
                Sense::Minimize => fa.total_cmp(&fb),
            }
        }
        (false, false) => a.violation.total_cmp(&b.violation),
    });
    let feasible_samples = ranked.iter().filter(|e| e.feasible).count();
    let best_sample = ranked
        .first()
        .filter(|e| e.feasible)
        .and_then(|e| e.objective);
    let mut starts: Vec<Vec<f64>> = Vec::new();
    for e in &ranked {
        if starts.len() >= refine {
            break;
        }
        let z = unit(study, &e.variables);
        let far = starts.iter().all(|s| {
            let u = unit(study, s);
            u.iter()
                .zip(&z)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
                >= 0.05
        });
        if far {
            starts.push(e.variables.clone());
        }
    }
    let mut best: Option<(Vec<f64>, f64)> = ranked
        .first()
        .filter(|e| e.feasible)
        .and_then(|e| Some((e.variables.clone(), e.objective?)));
    let mut refinement_evaluations = 0;
    for start in &starts {
        let mut local = study.clone();
        local.method = Method::NelderMead;
        local.max_evaluations = REFINE_EVALUATIONS;
        local.nelder_mead.global = false;
        local.nelder_mead.start_samples = 0;
        local.nelder_mead.initial_step = 0.02;
        for (v, &x) in local.variables.iter_mut().zip(start) {
            v.initial = Some(x);
        }
        let result = run_study(&local, evaluator, &StudyHooks::default())?;
        refinement_evaluations += result.evaluations.len();
        if let Some(b) = &result.best {
            let f = b.evaluation.objective.unwrap_or(f64::NAN);
            if best.as_ref().is_none_or(|(_, g)| better(sense, f, *g)) {
                best = Some((b.evaluation.variables.clone(), f));
            }
        }
    }
    let (best_variables, best_objective) = best.unwrap_or((Vec::new(), f64::NAN));
    Ok(Reference {
        problem: name.to_string(),
        samples,
        seed,
        feasible_samples,
        best_sample,
        refinements: starts.len(),
        refinement_evaluations,
        best_variables,
        best_objective,
        command: command.to_string(),
    })
}

/// One method's run on one problem for one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub problem: String,
    pub method: Method,
    /// The global search (the default) or the local method alone.
    pub global: bool,
    pub seed: u64,
    pub evaluations: usize,
    /// Best feasible objective (None when nothing feasible was found).
    pub best: Option<f64>,
    /// The evaluation (from 0) at which the best was found.
    pub best_at: Option<usize>,
    pub reference: f64,
    /// `best / reference` in the objective's sense (1 = as good as the reference).
    pub ratio: Option<f64>,
    /// Within `tolerance` of the reference.
    pub pass: bool,
    /// The multiplier of every case's `solver.rtol` the trial ran at (1 = the problem's
    /// own digits): the digit-perturbation gate (`bench-problems --rtol-scale`).
    #[serde(default = "unit_scale")]
    pub rtol_scale: f64,
}

fn unit_scale() -> f64 {
    1.0
}

/// `study` with its case's `solver.rtol` multiplied by `scale` (the robustness block's
/// scenarios are built from that case, so they carry it too): the same problem solved
/// with other last digits. The scaled tolerance must stay one the case validation
/// accepts (`solver.rtol` in [1e-12, 1e-2]).
pub fn with_rtol_scale(study: &Study, scale: f64) -> Result<Study, StudyError> {
    let mut s = study.clone();
    let rtol = study.case.solver.rtol * scale;
    if !(scale.is_finite() && scale > 0.0 && (1e-12..=1e-2).contains(&rtol)) {
        return Err(StudyError::Invalid(crate::case::ValidationErrors(vec![
            crate::case::FieldError {
                path: "case.solver.rtol".into(),
                message: format!(
                    "scaled by {scale}: {rtol} is outside [1e-12, 1e-2] (the scale must be > 0)"
                ),
            },
        ])));
    }
    s.case.solver.rtol = rtol;
    Ok(s)
}

/// Run `study` with `method` and its default options, `seed`, at most `max_evaluations`
/// designs: a problem whose study asks for fewer (its own `max_evaluations`) keeps its own
/// budget (`global = false`: the local method alone, as before the global search), every
/// case's `solver.rtol` multiplied by `rtol_scale` ([`with_rtol_scale`]).
#[allow(clippy::too_many_arguments)]
pub fn trial(
    name: &str,
    study: &Study,
    method: Method,
    global: bool,
    seed: u64,
    rtol_scale: f64,
    max_evaluations: usize,
    reference: f64,
    tolerance: f64,
    evaluator: &dyn Evaluator,
) -> Result<Trial, StudyError> {
    let mut s = with_rtol_scale(study, rtol_scale)?;
    s.method = method;
    s.seed = seed;
    s.max_evaluations = max_evaluations.min(study.max_evaluations);
    s.nelder_mead = Default::default();
    s.gradient = Default::default();
    s.nelder_mead.global = global;
    s.gradient.global = global;
    let result = run_study(&s, evaluator, &StudyHooks::default())?;
    let best = result.best.as_ref().and_then(|b| b.evaluation.objective);
    let ratio = best.map(|f| match study.objective.sense {
        Sense::Maximize => f / reference,
        Sense::Minimize => reference / f,
    });
    Ok(Trial {
        problem: name.to_string(),
        method,
        global,
        seed,
        evaluations: result.evaluations.len(),
        best,
        best_at: result.best.as_ref().map(|b| b.evaluation.index),
        reference,
        ratio,
        pass: ratio.is_some_and(|r| r >= 1.0 - tolerance),
        rtol_scale,
    })
}

/// The trials as a Markdown table; with `scales`, a column of each trial's rtol multiplier.
pub fn table(trials: &[Trial], scales: bool) -> String {
    let mut out = String::from(match scales {
        false => "| problem | method | seed | reference | best | best / reference | best at / used | within 1% |\n|---|---|---|---|---|---|---|---|\n",
        true => "| problem | method | seed | rtol × | reference | best | best / reference | best at / used | within 1% |\n|---|---|---|---|---|---|---|---|---|\n",
    });
    for t in trials {
        let method = method_name(t);
        let scale = match scales {
            true => format!(" {} |", t.rtol_scale),
            false => String::new(),
        };
        out.push_str(&format!(
            "| {} | {method} | {} |{scale} {:.3} | {} | {} | {} / {} | {} |\n",
            t.problem,
            t.seed,
            t.reference,
            t.best.map_or("–".into(), |b| format!("{b:.3}")),
            t.ratio.map_or("–".into(), |r| format!("{r:.4}")),
            t.best_at.map_or("–".into(), |i| i.to_string()),
            t.evaluations,
            if t.pass { "yes" } else { "**no**" },
        ));
    }
    out
}

fn method_name(t: &Trial) -> &'static str {
    match (t.method, t.global) {
        (Method::NelderMead, true) => "nelder-mead",
        (Method::Gradient, true) => "gradient",
        (Method::NelderMead, false) => "nelder-mead, local only",
        (Method::Gradient, false) => "gradient, local only",
        (Method::Sweep, _) => "sweep",
    }
}

/// The digit-perturbation gate's summary (Markdown): per problem and method, the trials
/// within the tolerance at each rtol multiplier, in all, and the worst ratio of those
/// that found a feasible design (and how many found none); then the same per multiplier
/// over every problem.
pub fn summary(trials: &[Trial]) -> String {
    let mut scales: Vec<f64> = Vec::new();
    let mut rows: Vec<(&str, &str)> = Vec::new();
    for t in trials {
        if !scales.contains(&t.rtol_scale) {
            scales.push(t.rtol_scale);
        }
        let row = (t.problem.as_str(), method_name(t));
        if !rows.contains(&row) {
            rows.push(row);
        }
    }
    // (passed, trials, worst ratio of those that found a feasible design, none found)
    type Count = (usize, usize, f64, usize);
    let count = |of: &dyn Fn(&Trial) -> bool| -> Count {
        let chosen: Vec<&Trial> = trials.iter().filter(|t| of(t)).collect();
        let passed = chosen.iter().filter(|t| t.pass).count();
        let worst = chosen
            .iter()
            .filter_map(|t| t.ratio)
            .fold(f64::INFINITY, f64::min);
        let none = chosen.iter().filter(|t| t.ratio.is_none()).count();
        (passed, chosen.len(), worst, none)
    };
    let cell = |(passed, n, _, _): Count| format!("{passed} of {n}");
    let worst = |(_, _, w, none): Count| {
        let w = match w.is_finite() {
            true => format!("{w:.4}"),
            false => "–".into(),
        };
        match none {
            0 => w,
            k => format!("{w}, {k} none feasible"),
        }
    };
    let mut out = String::from("| problem | method |");
    for s in &scales {
        out.push_str(&format!(" rtol × {s} |"));
    }
    out.push_str(" all | worst ratio |\n|---|---|");
    out.push_str(&"---|".repeat(scales.len() + 2));
    out.push('\n');
    for &(problem, method) in &rows {
        let of_row = |t: &Trial| t.problem == problem && method_name(t) == method;
        out.push_str(&format!("| {problem} | {method} |"));
        for &s in &scales {
            out.push_str(&format!(
                " {} |",
                cell(count(&|t: &Trial| of_row(t) && t.rtol_scale == s))
            ));
        }
        let all = count(&of_row);
        out.push_str(&format!(" {} | {} |\n", cell(all), worst(all)));
    }
    out.push_str("| all | all |");
    for &s in &scales {
        out.push_str(&format!(
            " {} |",
            cell(count(&|t: &Trial| t.rtol_scale == s))
        ));
    }
    let all = count(&|_| true);
    out.push_str(&format!(" {} | {} |\n", cell(all), worst(all)));
    out
}
