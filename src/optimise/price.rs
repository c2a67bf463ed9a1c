//! The price of robustness: one robust study run at several tolerance widths (its
//! robustness ranges scaled about the nominal point), the best objective against the
//! width, as a table and an SVG plot.
//!
//! Each width's search is independent, so one of them may miss the pocket another found.
//! The scenario sets of the widths do not nest (the corners of a ±20 % box are not those
//! of a ±10 % box), so a design robust at one width is not robust at a narrower one by
//! construction. After the searches, every width's best design is therefore re-checked
//! under every other width's scenarios, and a width adopts any that holds in all of its
//! scenarios with a better objective (`found_at` says where it came from). With that the
//! curve only falls as the width grows whenever a wider width's design survives the
//! narrower width's scenarios, which is what the physics says a robust design does.

use super::{run_study, Evaluator, Method, Sense, Study, StudyError, StudyHooks, StudyResult};
use serde::{Deserialize, Serialize};

/// One tolerance width's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PriceRow {
    /// Width factor: 1 = the study's own ranges, 0 = the nominal study alone.
    pub width: f64,
    /// Each uncertain parameter's range at this width.
    pub ranges: Vec<(f64, f64)>,
    /// Best feasible objective (None when no design is feasible in every scenario).
    pub best: Option<f64>,
    /// The best design's variables.
    pub variables: Option<Vec<f64>>,
    /// Designs evaluated.
    pub evaluations: usize,
    /// Solver runs asked for (designs × scenarios), the re-checks included.
    pub runs: usize,
    /// The width whose search found `variables` (this row's own width unless a design of
    /// another width, re-checked under this width's scenarios, was better).
    pub found_at: f64,
}

/// Run `study` (which must have a `robustness` block) at each width of `widths`.
pub fn price(
    study: &Study,
    widths: &[f64],
    evaluator: &dyn Evaluator,
    on_row: &dyn Fn(&PriceRow),
) -> Result<Vec<PriceRow>, StudyError> {
    let Some(block) = &study.robustness else {
        return Err(StudyError::Invalid(crate::case::ValidationErrors(vec![
            crate::case::FieldError {
                path: "robustness".into(),
                message: "the price of robustness needs a robustness block".into(),
            },
        ])));
    };
    let nominal = block
        .nominal(&study.case)
        .map_err(|e| StudyError::Optimiser(e.to_string()))?;
    let at_width = |width: f64| {
        let mut s = study.clone();
        s.robustness = (width > 0.0).then(|| block.scaled(&nominal, width));
        s
    };
    let mut rows = Vec::new();
    for &width in widths {
        let s = at_width(width);
        let result = run_study(&s, evaluator, &StudyHooks::default())?;
        let per_design = s.robustness.as_ref().map_or(1, |r| r.scenario_count());
        let row = PriceRow {
            width,
            ranges: block
                .scaled(&nominal, width)
                .parameters
                .iter()
                .map(|p| (p.lower, p.upper))
                .collect(),
            best: result.best.as_ref().and_then(|b| b.evaluation.objective),
            variables: result.best.as_ref().map(|b| b.evaluation.variables.clone()),
            evaluations: result.evaluations.len(),
            runs: result.evaluations.len() * per_design,
            found_at: width,
        };
        on_row(&row);
        rows.push(row);
    }
    // The cross-check: each width's best design under every other width's scenarios.
    let found: Vec<(f64, Vec<f64>)> = rows
        .iter()
        .filter_map(|r| Some((r.width, r.variables.clone()?)))
        .collect();
    for row in &mut rows {
        let s = at_width(row.width);
        let per_design = s.robustness.as_ref().map_or(1, |r| r.scenario_count());
        for (width, variables) in &found {
            if *width == row.found_at || row.variables.as_ref() == Some(variables) {
                continue;
            }
            let checked = check_design(&s, variables, evaluator)?;
            row.runs += per_design;
            let Some(f) = checked
                .best
                .as_ref()
                .filter(|b| b.evaluation.feasible)
                .and_then(|b| b.evaluation.objective)
            else {
                continue;
            };
            if row.best.is_none_or(|b| better(study.objective.sense, f, b)) {
                row.best = Some(f);
                row.variables = Some(variables.clone());
                row.found_at = *width;
            }
        }
    }
    Ok(rows)
}

fn better(sense: Sense, a: f64, b: f64) -> bool {
    match sense {
        Sense::Maximize => a > b,
        Sense::Minimize => a < b,
    }
}

/// `study` evaluated at one design only (its scenarios included).
fn check_design(
    study: &Study,
    variables: &[f64],
    evaluator: &dyn Evaluator,
) -> Result<StudyResult, StudyError> {
    let mut s = study.clone();
    s.method = Method::NelderMead;
    s.max_evaluations = 1;
    s.nelder_mead.global = false;
    s.nelder_mead.start_samples = 0;
    for (v, &x) in s.variables.iter_mut().zip(variables) {
        v.initial = Some(x);
    }
    run_study(&s, evaluator, &StudyHooks::default())
}

/// The rows as a Markdown table; `paths` name the uncertain parameters.
pub fn table(study: &Study, rows: &[PriceRow]) -> String {
    let paths: Vec<String> = study
        .robustness
        .iter()
        .flat_map(|r| r.parameters.iter().map(|p| p.path.clone()))
        .collect();
    let metric = &study.objective.metric;
    let first = rows.iter().find(|r| r.width == 0.0).and_then(|r| r.best);
    let mut out = format!(
        "| width | {} | best {metric} | found at | price | designs | runs |\n|---|{}---|---|---|---|---|\n",
        paths.join(" | "),
        "---|".repeat(paths.len())
    );
    for r in rows {
        let ranges: Vec<String> = r
            .ranges
            .iter()
            .map(|(lo, hi)| format!("{} – {}", short(*lo), short(*hi)))
            .collect();
        let price = match (first, r.best) {
            (Some(f), Some(b)) => match study.objective.sense {
                Sense::Maximize => format!("{:.3}", f - b),
                Sense::Minimize => format!("{:.3}", b - f),
            },
            _ => "–".into(),
        };
        out.push_str(&format!(
            "| ×{} | {} | {} | ×{} | {price} | {} | {} |\n",
            r.width,
            ranges.join(" | "),
            r.best.map_or("none feasible".into(), |b| format!("{b:.3}")),
            r.found_at,
            r.evaluations,
            r.runs
        ));
    }
    out
}

fn short(x: f64) -> String {
    if x.abs() >= 1e4 {
        format!("{x:.4e}")
    } else {
        format!("{x:.5}")
    }
}

/// An SVG plot of the best objective against the width.
pub fn svg(study: &Study, rows: &[PriceRow]) -> String {
    let (w, h, left, right, top, bottom) = (560.0, 340.0, 70.0, 20.0, 30.0, 50.0);
    let points: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| r.best.map(|b| (r.width, b)))
        .collect();
    let xmax = rows.iter().map(|r| r.width).fold(0.0, f64::max).max(1e-9);
    let (mut ymin, mut ymax) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &(_, y)| {
            (a.min(y), b.max(y))
        });
    if !ymin.is_finite() {
        (ymin, ymax) = (0.0, 1.0);
    }
    let pad = ((ymax - ymin) * 0.15).max(0.05 * ymax.abs().max(1e-9));
    let (ymin, ymax) = (ymin - pad, ymax + pad);
    let px = |x: f64| left + x / xmax * (w - left - right);
    let py = |y: f64| top + (ymax - y) / (ymax - ymin) * (h - top - bottom);
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
         viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"18\" text-anchor=\"middle\" font-size=\"14\">Price of robustness: {}</text>\n",
        w / 2.0,
        escape(&study.name)
    );
    let (x0, x1, y0, y1) = (px(0.0), px(xmax), py(ymin), py(ymax));
    out.push_str(&format!(
        "<path d=\"M{x0:.1},{y1:.1} V{y0:.1} H{x1:.1}\" fill=\"none\" stroke=\"black\"/>\n"
    ));
    for k in 0..=4 {
        let y = ymin + (ymax - ymin) * k as f64 / 4.0;
        out.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{y:.2}</text>\n\
             <line x1=\"{x0:.1}\" x2=\"{x1:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>\n",
            x0 - 6.0,
            py(y) + 4.0,
            py(y),
            py(y)
        ));
    }
    for r in rows {
        out.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">×{}</text>\n",
            px(r.width),
            y0 + 18.0,
            r.width
        ));
    }
    out.push_str(&format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">tolerance width (× the study's ranges)</text>\n\
         <text x=\"16\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {:.1})\">best {}</text>\n",
        (x0 + x1) / 2.0,
        h - 10.0,
        (y0 + y1) / 2.0,
        (y0 + y1) / 2.0,
        escape(&study.objective.metric)
    ));
    let line: Vec<String> = points
        .iter()
        .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
        .collect();
    if !line.is_empty() {
        out.push_str(&format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#1f6feb\" stroke-width=\"2\"/>\n",
            line.join(" ")
        ));
    }
    for &(x, y) in &points {
        out.push_str(&format!(
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"#1f6feb\"/>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{y:.2}</text>\n",
            px(x),
            py(y),
            px(x),
            py(y) - 9.0
        ));
    }
    for r in rows.iter().filter(|r| r.best.is_none()) {
        out.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" fill=\"#c00\">none feasible</text>\n",
            px(r.width),
            y0 - 8.0
        ));
    }
    out.push_str("</svg>\n");
    out
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
