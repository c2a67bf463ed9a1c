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
//!
//! **A noise floor.** A metric that hardly depends on the grid has refinement differences
//! of the size of the run's other numerical errors, and an order read from them means
//! nothing (ASME V&V 20-2009 §5.4; Roache 1998 §5.7: the GCI presumes the differences are
//! the discretisation's, well above round-off and iteration noise). The study therefore
//! measures the time step's own error at a fixed grid ([`time_step_check`]: the case's
//! grid again at half the Courant number) and takes as each metric's floor the
//! Richardson estimate of the time-step error of the study's run from that pair,
//! `2^q/(2^q − 1) |φ(ν) − φ(ν/2)|` with q = 1 (the coupling is of the first order at its
//! events and in contact, `coupling.rs`), that is twice the change. A metric whose two
//! refinement differences (the three finest grids) are both at most its floor is
//! [`Behaviour::GridIndependent`]: within the larger of the grids' spread and the floor
//! ([`GridIndependence`]), with no order, Richardson value or GCI.

use crate::case::{Case, Fidelity};
use crate::solver::{run, EddyViscosity, Metrics, RunHooks, SolverError};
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

/// Two grid values closer than this in the metric's SI unit count as equal too: a metric
/// that is zero on some grids and round-off on others (an impact speed of 0 / 0 /
/// 8.6e-18 m/s: a damper that touches the cover at rest on one grid) is zero, not a
/// divergent sequence. Every metric of a run is far above it when it is not zero (the
/// balance errors are round-off measures themselves).
const NEGLIGIBLE: f64 = 1e-12;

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
    /// The three values are equal (to 1e-12 of their size, or 1e-12 in the metric's SI
    /// unit: a metric that is zero on every grid): nothing to extrapolate.
    Exact,
    /// A value is missing on some grid (e.g. no release), or fewer than three grids.
    Undefined,
    /// Both refinement differences are within the time step's own error at a fixed
    /// grid (the module's noise floor): no order can be read, the grids agree within
    /// [`GridIndependence::within`].
    #[serde(rename = "grid_independent")]
    GridIndependent,
}

/// Why a metric counts as grid-independent, and within what (see the module's noise
/// floor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridIndependence {
    /// The larger of the three finest grids' spread (max − min) and the noise floor,
    /// relative to the finest grid's value (0.0001 = 0.01%).
    pub within: f64,
    /// max − min of the three finest grids' values (the metric's unit).
    pub spread: f64,
    /// The noise floor: the estimated time-step error at the checked grid (the
    /// metric's unit).
    pub noise_floor: f64,
    /// The reason, in words.
    pub reason: String,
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
    /// The metric's noise floor, when the study measured one ([`time_step_check`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_floor: Option<f64>,
    /// Set when the metric is [`Behaviour::GridIndependent`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_independent: Option<GridIndependence>,
}

/// Observed order from three values of a constant-ratio sequence, finest first, and
/// the convergence ratio R = ε₂₁/ε₃₂; `None` for the order when it is undefined
/// (equal values).
fn order_of(f1: f64, f2: f64, f3: f64, r: f64) -> (Behaviour, Option<f64>, Option<f64>) {
    let scale = f1.abs().max(f2.abs()).max(f3.abs()).max(f64::MIN_POSITIVE);
    let (e21, e32) = (f2 - f1, f3 - f2);
    let zero = |e: f64| e.abs() <= (EXACT * scale).max(NEGLIGIBLE);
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
        noise_floor: None,
        grid_independent: None,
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

/// Multiplies a change under halving the time step into the estimated time-step error
/// of the coarser step, `2^q/(2^q − 1)` for an error of order q = 1 (the module's noise
/// floor).
pub const TIME_STEP_ERROR_FACTOR: f64 = 2.0;

/// [`analyse`], then the noise floor `floor` (the metric's unit; see the module): both
/// refinement differences of the three finest grids at most `floor` make the metric
/// [`Behaviour::GridIndependent`] (its order and ratio kept for the record, no
/// Richardson value or GCI). `checked` names the grid the floor was measured on, for
/// the reason.
pub fn analyse_with_floor(
    metric: &str,
    values: &[Option<f64>],
    r: f64,
    floor: Option<f64>,
    checked: &str,
) -> MetricConvergence {
    let mut out = analyse(metric, values, r);
    out.noise_floor = floor;
    let (Some(floor), n) = (floor.filter(|f| f.is_finite()), values.len()) else {
        return out;
    };
    let finest: Option<Vec<f64>> = values[n.saturating_sub(3)..].iter().copied().collect();
    let Some(v) = finest.filter(|v| v.len() == 3) else {
        return out;
    };
    if out.behaviour == Behaviour::Exact {
        return out;
    }
    let (e32, e21) = ((v[1] - v[0]).abs(), (v[2] - v[1]).abs());
    if e21.max(e32) > floor {
        return out;
    }
    let spread = v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - v.iter().copied().fold(f64::INFINITY, f64::min);
    let scale = v[2].abs().max(f64::MIN_POSITIVE);
    out.behaviour = Behaviour::GridIndependent;
    out.richardson = None;
    out.gci = vec![None; n];
    out.grid_independent = Some(GridIndependence {
        within: spread.max(floor) / scale,
        spread,
        noise_floor: floor,
        reason: format!(
            "the refinement differences ({e32:.4e}, {e21:.4e}) are within the time step's own \
             error at {checked} ({floor:.4e}: {TIME_STEP_ERROR_FACTOR} × the change from \
             halving the Courant number), so no order can be read"
        ),
    });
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
    /// The time-step check the metrics' noise floors come from, if the study ran one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_step_check: Option<TimeStepCheck>,
    /// The eddy viscosities (m²/s) of the drive and the cushion on every grid
    /// ([`crate::solver::axisym::eddy::eddy_viscosities`]), when the study ran a case.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eddy_viscosity: Option<EddyViscosity>,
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
        let run = run_grid(case, grid, case.solver.cfl, hooks)?;
        on_run(&run);
        runs.push(run);
    }
    Ok(Study {
        eddy_viscosity: Some(crate::solver::axisym::eddy::eddy_viscosities(case)),
        ..analyse_runs(case.name.clone(), runs, metrics)
    })
}

/// One run of `case` on `grid` at the Courant number `cfl`.
fn run_grid(
    case: &Case,
    grid: &Grid,
    cfl: f64,
    hooks: &RunHooks,
) -> Result<GridRun, ConvergeError> {
    let mut c = case.clone();
    c.solver.fidelity = Fidelity::Axisymmetric;
    c.solver.cells_radial = grid.cells_radial;
    c.solver.cell_size = grid.cell_size;
    c.solver.cfl = cfl;
    c.solver.frames = 0;
    let out = run(&c, hooks).map_err(|error| ConvergeError::Run {
        cells_radial: grid.cells_radial,
        cell_size: grid.cell_size,
        error,
    })?;
    let r = out.result;
    Ok(GridRun {
        grid: *grid,
        metrics: r.metrics,
        steps: r.stats.steps,
        cell_updates: r.stats.cell_updates,
        wall_time_s: r.stats.wall_time_s,
    })
}

/// The time step's own error at a fixed grid (the module's noise floor): `grid` run
/// again at half the case's Courant number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimeStepCheck {
    /// The study's Courant number (the run at half of it is `run`).
    pub cfl: f64,
    /// The grid at half the Courant number.
    pub run: GridRun,
}

impl TimeStepCheck {
    /// The Courant number of the check's run: half the study's.
    pub fn checked_cfl(&self) -> f64 {
        0.5 * self.cfl
    }
}

/// The grid a study checks its time step on: the case's own grid when it is one of
/// `grids` (the grid the GCI is quoted on), otherwise the finest.
pub fn check_grid(grids: &[Grid]) -> Option<Grid> {
    grids
        .iter()
        .find(|g| g.refinement == 1.0)
        .or(grids.last())
        .copied()
}

/// Run `case` on `grid` at half its Courant number ([`TimeStepCheck`]).
pub fn time_step_check(
    case: &Case,
    grid: &Grid,
    hooks: &RunHooks,
) -> Result<TimeStepCheck, ConvergeError> {
    Ok(TimeStepCheck {
        cfl: case.solver.cfl,
        run: run_grid(case, grid, 0.5 * case.solver.cfl, hooks)?,
    })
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
        time_step_check: None,
        eddy_viscosity: None,
    }
}

impl Study {
    /// Re-analyse the metrics with the noise floors of `check` (see the module): each
    /// metric's floor is [`TIME_STEP_ERROR_FACTOR`] × the change between this study's
    /// run on the check's grid and the check's run at half the Courant number. A check
    /// on a grid the study did not run, or a metric missing from either run, leaves
    /// that metric without a floor.
    pub fn apply_time_step_check(&mut self, check: TimeStepCheck) {
        let base = self.runs.iter().find(|r| r.grid == check.run.grid);
        let checked = format!(
            "{} × {:.3} mm (cfl {} against {})",
            check.run.grid.cells_radial,
            check.run.grid.cell_size * 1e3,
            check.cfl,
            check.checked_cfl()
        );
        for m in &mut self.metrics {
            let floor = base.and_then(|b| {
                let (coarse, fine) = (b.metrics.get(&m.metric)?, check.run.metrics.get(&m.metric)?);
                Some(TIME_STEP_ERROR_FACTOR * (coarse - fine).abs())
            });
            *m = analyse_with_floor(&m.metric, &m.values, self.refinement_ratio, floor, &checked);
        }
        self.time_step_check = Some(check);
    }

    /// The study as a text table: one block per metric, a row per grid.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "grid convergence of `{}`: r = {}, Fs = {}",
            self.case_name, self.refinement_ratio, self.safety_factor
        );
        if let Some(nu) = &self.eddy_viscosity {
            let _ = writeln!(
                s,
                "eddy viscosity: drive {:.4} m²/s, cushion {:.4} m²/s",
                nu.drive, nu.cushion
            );
        }
        if let Some(c) = &self.time_step_check {
            let _ = writeln!(
                s,
                "time-step check: {} × {:.3} mm at cfl {} ({} steps, {:.1} s)",
                c.run.grid.cells_radial,
                c.run.grid.cell_size * 1e3,
                c.checked_cfl(),
                c.run.steps,
                c.run.wall_time_s
            );
        }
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
            if let Some(floor) = m.noise_floor {
                let _ = writeln!(s, "  noise floor (time-step error): {floor:.6e}");
            }
            if let Some(g) = &m.grid_independent {
                let _ = writeln!(
                    s,
                    "  grid-independent within {:.4}%: {}",
                    100.0 * g.within,
                    g.reason
                );
            }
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
mod tests;
