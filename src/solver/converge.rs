//! Grid-convergence studies of the axisymmetric model (ASME V&V 20, Roache's grid
//! convergence index).
//!
//! A study runs one case on grids refined by a constant ratio `r` (2: both the radial
//! cell count and the axial cell size) and, per metric, computes from the three finest
//! grids (φ₁ finest, φ₂, φ₃; ε₂₁ = φ₂ − φ₁, ε₃₂ = φ₃ − φ₂):
//!
//! - the convergence ratio R = ε₂₁/ε₃₂: monotonic for 0 < R < 1, oscillatory for
//!   R < 0, divergent for R ≥ 1;
//! - the observed order p = ln(ε₃₂/ε₂₁)/ln r (Celik et al., *J. Fluids Eng.* 130, 2008,
//!   eq. 3 with a constant ratio), reported with its sign: negative means divergence;
//! - the Richardson-extrapolated value φ_ext = φ₁ + (φ₁ − φ₂)/(r^p − 1);
//! - the grid-convergence index of each grid (Roache, *Verification and Validation in
//!   Computational Science and Engineering*, 1998, §5.6, with the safety factor
//!   Fs = 1.25 of three or more grids): for a grid k with a coarser neighbour k+1,
//!   GCI_k = Fs |(φ_{k+1} − φ_k)/φ_k| / (r^p − 1) (the fine-grid index of that pair);
//!   for the coarsest grid, the coarse-grid index of the last pair,
//!   Fs |(φ_N − φ_{N−1})/φ_{N−1}| r^p / (r^p − 1). One p (the finest triplet's) serves
//!   every grid.
//!
//! Richardson values and GCIs are given only for a positive observed order. The
//! computation ([`analyse`]) is pure; [`run_study`] runs the grids.

use crate::case::{Case, Fidelity};
use crate::solver::{run, Metrics, RunHooks, SolverError};
use serde::{Deserialize, Serialize};

/// Roache's safety factor for studies of three or more grids.
pub const SAFETY_FACTOR: f64 = 1.25;

/// The refinement ratio of a study (both directions).
pub const REFINEMENT: f64 = 2.0;

/// Metrics a study reports by default (docs/model.md names).
pub const DEFAULT_METRICS: [&str; 4] = [
    "uav_exit_speed",
    "peak_cushion_pressure",
    "impact_speed",
    "min_drive_pressure_after_switch",
];

/// Two grid values closer than this (relative to their size) count as equal.
const EXACT: f64 = 1e-12;

/// How a metric behaves over the three finest grids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Behaviour {
    /// 0 < R < 1: each refinement changes the value less, in the same direction.
    Monotonic,
    /// R < 0: the changes alternate in sign.
    Oscillatory,
    /// R ≥ 1: the changes do not shrink.
    Divergent,
    /// The three values are equal (to 1e-12): nothing to extrapolate.
    Exact,
    /// A value is missing on some grid (e.g. no release), or fewer than three grids.
    Undefined,
}

/// One metric's convergence over the grids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricConvergence {
    /// docs/model.md name.
    pub metric: String,
    /// Value on each grid, coarsest first (`null` where the run has none).
    pub values: Vec<Option<f64>>,
    pub behaviour: Behaviour,
    /// R = ε₂₁/ε₃₂ of the three finest grids.
    pub ratio: Option<f64>,
    /// Observed order p of the three finest grids (negative: diverging).
    pub observed_order: Option<f64>,
    /// Observed order of every consecutive triplet, coarsest triplet first (N − 2 of
    /// them): whether the order has settled.
    pub triplet_orders: Vec<Option<f64>>,
    /// Richardson-extrapolated value (p > 0 only).
    pub richardson: Option<f64>,
    /// GCI of each grid, coarsest first, as a fraction (0.01 = 1%) (p > 0 only).
    pub gci: Vec<Option<f64>>,
}

/// Observed order from three values of a constant-ratio sequence, finest first, and
/// the convergence ratio R = ε₂₁/ε₃₂; `None` for the order when it is undefined
/// (equal values).
fn order_of(f1: f64, f2: f64, f3: f64, r: f64) -> (Behaviour, Option<f64>, Option<f64>) {
    let scale = f1.abs().max(f2.abs()).max(f3.abs()).max(f64::MIN_POSITIVE);
    let (e21, e32) = (f2 - f1, f3 - f2);
    let zero = |e: f64| e.abs() <= EXACT * scale;
    if zero(e21) && zero(e32) {
        return (Behaviour::Exact, None, None);
    }
    if zero(e32) {
        // The coarse pair agrees and the fine pair does not: no order to speak of.
        return (Behaviour::Divergent, None, None);
    }
    let ratio = e21 / e32;
    if zero(e21) {
        return (Behaviour::Monotonic, Some(ratio), None);
    }
    let behaviour = if ratio < 0.0 {
        Behaviour::Oscillatory
    } else if ratio < 1.0 {
        Behaviour::Monotonic
    } else {
        Behaviour::Divergent
    };
    (
        behaviour,
        Some(ratio),
        Some((e32 / e21).abs().ln() / r.ln()),
    )
}

/// Analyse one metric's values on grids refined by `r`, coarsest first.
pub fn analyse(metric: &str, values: &[Option<f64>], r: f64) -> MetricConvergence {
    let n = values.len();
    let triplet_orders = (0..n.saturating_sub(2))
        .map(|k| match (values[k], values[k + 1], values[k + 2]) {
            (Some(f3), Some(f2), Some(f1)) => order_of(f1, f2, f3, r).2,
            _ => None,
        })
        .collect();
    let mut out = MetricConvergence {
        metric: metric.to_string(),
        values: values.to_vec(),
        behaviour: Behaviour::Undefined,
        ratio: None,
        observed_order: None,
        triplet_orders,
        richardson: None,
        gci: vec![None; n],
    };
    let all: Option<Vec<f64>> = values.iter().copied().collect();
    let Some(all) = all.filter(|v| v.len() >= 3) else {
        return out;
    };
    let (f1, f2, f3) = (all[n - 1], all[n - 2], all[n - 3]);
    let (behaviour, ratio, order) = order_of(f1, f2, f3, r);
    out.behaviour = behaviour;
    out.ratio = ratio;
    out.observed_order = order;
    if behaviour == Behaviour::Exact {
        out.richardson = Some(f1);
        out.gci = vec![Some(0.0); n];
        return out;
    }
    let Some(p) = order.filter(|p| *p > 0.0 && p.is_finite()) else {
        return out;
    };
    let rp = r.powf(p);
    out.richardson = Some(f1 + (f1 - f2) / (rp - 1.0));
    let relative = |fine: f64, coarse: f64| ((coarse - fine) / fine).abs();
    for k in 1..n {
        // Grid k's coarser neighbour is k − 1 (coarsest first).
        out.gci[k] = Some(SAFETY_FACTOR * relative(all[k], all[k - 1]) / (rp - 1.0));
    }
    out.gci[0] = Some(SAFETY_FACTOR * relative(all[1], all[0]) * rp / (rp - 1.0));
    out
}

/// One grid of a study.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// `solver.cells_radial`.
    pub cells_radial: usize,
    /// `solver.cell_size` (m).
    pub cell_size: f64,
    /// Refinement relative to the case's own grid (2 = twice as fine in both directions).
    pub refinement: f64,
}

/// Why a study could not be set up or run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvergeError {
    /// The grids asked for are not possible for this case.
    #[error("{field}: {message}")]
    Grid { field: String, message: String },
    /// A grid's run failed.
    #[error("grid {cells_radial} × {cell_size} m: {error}")]
    Run {
        cells_radial: usize,
        cell_size: f64,
        error: SolverError,
    },
}

/// The grids of a study of `count` grids whose finest is the case's grid refined
/// `finest` times by 2 (negative: coarsened), coarsest first.
pub fn grids(case: &Case, count: usize, finest: i32) -> Result<Vec<Grid>, ConvergeError> {
    if count < 3 {
        return Err(ConvergeError::Grid {
            field: "grids".into(),
            message: format!("a grid-convergence index needs at least 3 grids, got {count}"),
        });
    }
    let s = &case.solver;
    (0..count)
        .map(|k| {
            let level = finest - (count - 1 - k) as i32;
            let refinement = REFINEMENT.powi(level);
            let cells = s.cells_radial as f64 * refinement;
            if cells < 1.0 || cells.fract() != 0.0 {
                return Err(ConvergeError::Grid {
                    field: "solver.cells_radial".into(),
                    message: format!(
                        "{} cannot be coarsened {} times by 2 (grid {} of {count} would have \
                         {cells} radial cells); use a multiple of {} or fewer grids",
                        s.cells_radial,
                        -level,
                        k + 1,
                        1 << (-level).max(0)
                    ),
                });
            }
            Ok(Grid {
                cells_radial: cells as usize,
                cell_size: s.cell_size / refinement,
                refinement,
            })
        })
        .collect()
}

/// One grid's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridRun {
    pub grid: Grid,
    pub metrics: Metrics,
    /// Coupling steps and cell updates of the run.
    pub steps: u64,
    pub cell_updates: u64,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
}

/// A study's result: the runs and each metric's convergence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Study {
    pub case_name: String,
    pub refinement_ratio: f64,
    pub safety_factor: f64,
    pub runs: Vec<GridRun>,
    pub metrics: Vec<MetricConvergence>,
}

/// Run `case` (at the axisymmetric fidelity) on each grid, coarsest first, and analyse
/// `metrics`. `on_run` sees each run as it finishes.
pub fn run_study(
    case: &Case,
    grids: &[Grid],
    metrics: &[&str],
    hooks: &RunHooks,
    on_run: &mut dyn FnMut(&GridRun),
) -> Result<Study, ConvergeError> {
    let mut runs = Vec::with_capacity(grids.len());
    for grid in grids {
        let mut c = case.clone();
        c.solver.fidelity = Fidelity::Axisymmetric;
        c.solver.cells_radial = grid.cells_radial;
        c.solver.cell_size = grid.cell_size;
        c.solver.frames = 0;
        let out = run(&c, hooks).map_err(|error| ConvergeError::Run {
            cells_radial: grid.cells_radial,
            cell_size: grid.cell_size,
            error,
        })?;
        let r = out.result;
        let run = GridRun {
            grid: *grid,
            metrics: r.metrics,
            steps: r.stats.steps,
            cell_updates: r.stats.cell_updates,
            wall_time_s: r.stats.wall_time_s,
        };
        on_run(&run);
        runs.push(run);
    }
    Ok(analyse_runs(case.name.clone(), runs, metrics))
}

/// The convergence of `metrics` over finished runs, coarsest first.
pub fn analyse_runs(case_name: String, runs: Vec<GridRun>, metrics: &[&str]) -> Study {
    let metrics = metrics
        .iter()
        .map(|m| {
            let values: Vec<Option<f64>> = runs.iter().map(|r| r.metrics.get(m)).collect();
            analyse(m, &values, REFINEMENT)
        })
        .collect();
    Study {
        case_name,
        refinement_ratio: REFINEMENT,
        safety_factor: SAFETY_FACTOR,
        runs,
        metrics,
    }
}

impl Study {
    /// The study as a text table: one block per metric, a row per grid.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "grid convergence of `{}`: r = {}, Fs = {}",
            self.case_name, self.refinement_ratio, self.safety_factor
        );
        for m in &self.metrics {
            let opt = |v: Option<f64>, digits: usize| {
                v.map_or("–".to_string(), |v| format!("{v:.digits$}"))
            };
            let _ = writeln!(
                s,
                "\n{}: {:?}, R = {}, observed order p = {} (triplets {}), Richardson {}",
                m.metric,
                m.behaviour,
                opt(m.ratio, 3),
                opt(m.observed_order, 2),
                m.triplet_orders
                    .iter()
                    .map(|p| opt(*p, 2))
                    .collect::<Vec<_>>()
                    .join(", "),
                opt(m.richardson, 6),
            );
            let _ = writeln!(
                s,
                "  {:>12} {:>12} {:>16} {:>10} {:>9}",
                "cells_radial", "cell_size mm", "value", "GCI %", "wall s"
            );
            for (k, run) in self.runs.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  {:>12} {:>12.3} {:>16} {:>10} {:>9.1}",
                    run.grid.cells_radial,
                    run.grid.cell_size * 1e3,
                    opt(m.values[k], 6),
                    opt(m.gci[k].map(|g| 100.0 * g), 3),
                    run.wall_time_s
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// φ(h) = φ₀ + C h^p on h = 4, 2, 1 (coarsest first): the analysis must recover p,
    /// φ₀, and GCIs equal to Fs |φ_k − φ₀|/|φ_k| on the finer grids (the Richardson
    /// error of a sequence that is exactly in its asymptotic range).
    #[test]
    fn manufactured_power_law_sequence() {
        for (phi0, c, p) in [(48.0, -0.7, 1.0), (2.5e6, 3.0e5, 2.0), (1.0, 0.01, 1.5)] {
            let h = [8.0, 4.0, 2.0, 1.0];
            let values: Vec<Option<f64>> =
                h.iter().map(|h: &f64| Some(phi0 + c * h.powf(p))).collect();
            let m = analyse("x", &values, 2.0);
            assert_eq!(m.behaviour, Behaviour::Monotonic);
            let order = m.observed_order.expect("order");
            assert!((order - p).abs() < 1e-9, "p {order} vs {p}");
            for t in &m.triplet_orders {
                assert!((t.expect("triplet order") - p).abs() < 1e-9);
            }
            let ext = m.richardson.expect("richardson");
            assert!((ext - phi0).abs() < 1e-9 * phi0.abs(), "{ext} vs {phi0}");
            let ratio = m.ratio.expect("ratio");
            assert!((ratio - 2f64.powf(-p)).abs() < 1e-9);
            for (k, value) in values.iter().enumerate().skip(1) {
                let f = value.expect("value");
                let exact = SAFETY_FACTOR * ((f - phi0) / f).abs();
                let gci = m.gci[k].expect("gci");
                assert!(
                    (gci - exact).abs() < 1e-9 * exact,
                    "grid {k}: {gci} vs {exact}"
                );
            }
            // Coarsest grid: Roache's coarse-grid index Fs |ε| r^p/(r^p − 1), ε relative
            // to the finer grid of the pair.
            let (f0, f1) = (values[0].expect("v"), values[1].expect("v"));
            let rp = 2f64.powf(p);
            let coarse = SAFETY_FACTOR * ((f0 - f1) / f1).abs() * rp / (rp - 1.0);
            assert!((m.gci[0].expect("gci") - coarse).abs() < 1e-12);
            // Which is Fs |φ_coarse − φ₀| / |φ_fine|.
            assert!((coarse - SAFETY_FACTOR * ((f0 - phi0) / f1).abs()).abs() < 1e-9 * coarse);
        }
    }

    /// A triplet worked by hand: 10.0, 10.4, 11.2 (fine to coarse), r = 2 → ε₂₁ = 0.4,
    /// ε₃₂ = 0.8, R = 0.5, p = 1, φ_ext = 9.6, GCI_fine = 1.25 · 0.04 / 1 = 5%, the medium
    /// grid's 1.25 · 0.8/10.4.
    #[test]
    fn hand_checked_triplet() {
        let m = analyse("x", &[Some(11.2), Some(10.4), Some(10.0)], 2.0);
        assert!((m.observed_order.expect("p") - 1.0).abs() < 1e-12);
        assert!((m.richardson.expect("ext") - 9.6).abs() < 1e-12);
        assert!((m.gci[2].expect("gci") - 0.05).abs() < 1e-12);
        assert!((m.gci[1].expect("gci") - 1.25 * 0.8 / 10.4).abs() < 1e-12);
        assert!((m.ratio.expect("R") - 0.5).abs() < 1e-12);
    }

    #[test]
    fn oscillatory_divergent_exact_and_missing() {
        let osc = analyse("x", &[Some(1.0), Some(2.0), Some(1.5)], 2.0);
        assert_eq!(osc.behaviour, Behaviour::Oscillatory);
        assert!(osc.ratio.expect("R") < 0.0);
        let div = analyse("x", &[Some(1.0), Some(1.1), Some(1.3)], 2.0);
        assert_eq!(div.behaviour, Behaviour::Divergent);
        assert!(div.observed_order.expect("p") < 0.0);
        assert_eq!(div.richardson, None);
        assert!(div.gci.iter().all(Option::is_none));
        let exact = analyse("x", &[Some(0.0), Some(0.0), Some(0.0)], 2.0);
        assert_eq!(exact.behaviour, Behaviour::Exact);
        assert_eq!(exact.richardson, Some(0.0));
        let missing = analyse("x", &[Some(1.0), None, Some(1.5)], 2.0);
        assert_eq!(missing.behaviour, Behaviour::Undefined);
        assert_eq!(missing.richardson, None);
    }

    #[test]
    fn grids_refine_both_directions_and_name_the_field() {
        let case = Case::reference();
        let g = grids(&case, 3, 1).expect("grids");
        let cells: Vec<usize> = g.iter().map(|g| g.cells_radial).collect();
        assert_eq!(cells, [10, 20, 40]);
        assert!((g[0].cell_size - 0.02).abs() < 1e-15);
        assert!((g[2].cell_size - 0.005).abs() < 1e-15);
        let err = grids(&case, 5, 1).expect_err("20 cells cannot be halved 3 times");
        assert!(err.to_string().starts_with("solver.cells_radial:"), "{err}");
        let err = grids(&case, 2, 0).expect_err("two grids");
        assert!(err.to_string().starts_with("grids:"), "{err}");
    }
}
