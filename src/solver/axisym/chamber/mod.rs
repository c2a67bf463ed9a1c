//! One chamber's (r, z) grid: fixed radial faces, axial faces moving linearly between
//! the fixed cover and the moving piston (every cell stretches uniformly, so the
//! geometric conservation law holds by construction), the dimensionally split Godunov
//! update, and the conservative remap onto a new axial cell count when the cells get
//! too long or too short.
//!
//! Splitting: each step is an axial sweep (the moving grid, the cover and the piston)
//! and a radial sweep (the rod or axis, the bore, the geometric source), in alternating
//! order. Each sweep is a one-dimensional Godunov (order 1) or MUSCL–Hancock (order 2)
//! update and conservative on its own, so mass and energy are kept to round-off, and
//! the step is bounded by the larger of the two directions' Courant rates instead of
//! their sum (Toro, *Riemann Solvers and Numerical Methods for Fluid Dynamics*, §16.2).
//!
//! The files, one concern each: `construction` (a new chamber, its per-cell tables),
//! `accessors` (sizes, states, totals, the stable step, frames), `stepping` (a coupling
//! step and its split substeps), `walls` (the cover, the piston, the rod and the bore),
//! `axial` and `radial` (the two sweeps), `refresh` (primitives, rates and the ports'
//! deposits after a sweep), `remap` (a new axial cell count), `approach` (the ports'
//! approach regions), `viscous` (the eddy viscosity's update after each substep),
//! `batch` (the SIMD face batches) and `rows` (the split of rows between two threads).

mod accessors;
mod approach;
mod axial;
mod batch;
mod construction;
mod radial;
mod refresh;
mod remap;
mod rows;
mod stepping;
mod viscous;
mod walls;

use super::euler::{Conserved, IdealGas};
use super::sides::SideArrays;
use super::team::Team;
use std::sync::Arc;

/// Which axial end of a chamber is the piston.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PistonEnd {
    /// The piston is the high-z end (the drive chamber: cover … piston).
    High,
    /// The piston is the low-z end (the cushion chamber: piston … cover).
    Low,
}

/// Fewest cells for which a chamber with a team splits its rows across two threads.
pub const PARALLEL_MIN_CELLS: usize = 1024;

/// Fewest axial cells a chamber keeps, however short it gets: this many for every
/// [`BORE_CELLS_PER_MIN`] radial cells across the bore radius, and never fewer than
/// [`MIN_AXIAL_FLOOR`], so a squeezed cushion refines with finer grids in both
/// directions (2 rows at 10 radial cells, 4 at the paper's 20, 8 at 40), as a
/// grid-convergence study needs.
pub const MIN_AXIAL_CELLS: usize = 4;

/// The fewest axial cells of any chamber. At 4 (the 10- and the 20-cell grids both
/// kept 4 rows in the squeezed cushion, the 40-cell grid 8) the dampers' peak cushion
/// pressure converged at p 0.24–0.44; at 2 (rows 2 / 4 / 8) at p 1.34 / 1.25 / 0.53
/// (issue 14 / early switch / fast valves, docs/validation-axisymmetric.md). (2 rows at
/// 10 radial cells drove the reference case's 3 mm cushion non-physical while the ports'
/// approach region was the size of the opening; with it one diameter wider the run
/// completes.)
pub const MIN_AXIAL_FLOOR: usize = 2;

/// Radial cells across the bore radius that keep [`MIN_AXIAL_CELLS`]: the paper's 20.
pub const BORE_CELLS_PER_MIN: usize = 20;

/// The band of axial cell lengths, in units of `cell_size`, outside which a chamber is
/// remapped onto `length / cell_size` cells. A shrinking chamber is remapped at 0.75
/// rather than docs/model.md's "about 0.5": its squeezed cells set the axial Courant step
/// of the whole coupled run while the cushion is long (on the reference case, cells of
/// 5–7.5 mm set it for a tenth of a second before the switch), and at 0.75 its cells
/// stay as long as the radial ones. A stretching chamber goes to 2 (long cells cost
/// nothing in the step).
pub const REMAP_BAND: (f64, f64) = (0.75, 2.0);

/// Largest fraction of a cell's mass a port may take or add in one coupling step.
/// Outflow takes enthalpy with the mass, so on its own it leaves a cell `1 − γf` of its
/// internal energy; but the same step's face fluxes drain the cell too, and 0.4 drove
/// the reference case's 4 mm cushion non-physical at order 1, so the bound stays at a
/// fifth.
pub const PORT_MASS_FRACTION: f64 = 0.2;

/// Settings of the scheme.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scheme {
    /// Spatial order, 1 or 2.
    pub order: u8,
    /// Target axial cell length (m); the grid is remapped when cells leave
    /// [`REMAP_BAND`] × this.
    pub cell_size: f64,
    /// Kinematic eddy viscosity (m²/s) diffusing the momentum inside each chamber
    /// (`viscous`); 0: the inviscid (Euler) model.
    pub eddy_viscosity: f64,
}

/// A chamber's fixed geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct ChamberGeometry {
    /// `drive` or `cushion` (for frames and error reports).
    pub name: &'static str,
    /// Inner radius: the rod's (a wall) or 0 (the axis) (m).
    pub inner_radius: f64,
    /// Bore radius (m).
    pub outer_radius: f64,
    /// Radial cells.
    pub cells_radial: usize,
    /// Axial position of the cover, fixed (m).
    pub cover_z: f64,
    pub piston_end: PistonEnd,
}

/// One chamber's gas on its moving grid.
#[derive(Debug, Clone)]
pub struct Chamber {
    name: &'static str,
    gas: IdealGas,
    scheme: Scheme,
    piston_end: PistonEnd,
    /// Radial faces (m), nr + 1.
    r_faces: Vec<f64>,
    /// Axial face area of each ring, π(r₊² − r₋²) (m²).
    ring_area: Vec<f64>,
    /// Centroid radius of each ring (m).
    ring_centroid: Vec<f64>,
    /// The radial sweep's face-area-over-volume weights of each ring, with
    /// `m = 2/(r₊² − r₋²)`: `[m r₋, m r₊, m (r₊ − r₋)]` (1/m) for the inner face, the
    /// outer face and the geometric source.
    radial_weights: Vec<[f64; 3]>,
    /// 1/(r₊ − r₋) of each ring (1/m).
    inv_dr: Vec<f64>,
    /// Per cell (z-major, as the states): 1/(r₊ − r₋) of its ring (1/m), and its
    /// centre's grid speed per unit piston speed (–), so flat SIMD loops over the
    /// cells need no row and ring indices.
    cell_inv_dr: Vec<f64>,
    cell_speed: Vec<f64>,
    /// Per cell: 1 inside, 0 in the first and last ring (the radial slope's walls),
    /// and 1/r of its ring's centroid (1/m).
    cell_radial_mask: Vec<f64>,
    cell_inv_rc: Vec<f64>,
    /// Per axial face `k · nr + ir` (0 ..= nz rows): its grid speed per unit piston
    /// speed (–).
    face_speed: Vec<f64>,
    nr: usize,
    nz: usize,
    /// Fewest axial cells (see [`MIN_AXIAL_CELLS`]).
    min_axial: usize,
    cover_z: f64,
    piston_z: f64,
    /// Piston speed at the last step's end (m/s).
    piston_speed: f64,
    /// Conserved state per cell, z-major (iz · nr + ir).
    cons: Vec<Conserved>,
    /// Each cell's primitive state and (order 1) the rest of its Riemann-problem side,
    /// consistent with `cons` between steps.
    sides: SideArrays,
    /// Second order: each cell's low and high face states in the current sweep
    /// direction as Riemann sides, and its half-step pressure in the radial sweep.
    face_lo: SideArrays,
    face_hi: SideArrays,
    half_pressure: Vec<f64>,
    /// The two threads that split each sweep's rows (see [`Chamber::set_team`]).
    team: Option<Arc<Team>>,
    /// The piston-face wall pressure per ring at the start of the current coupling
    /// step (Pa): the piston's energy flux (see [`Chamber::advance`]).
    frozen_piston: Vec<f64>,
    /// The states at the start of the current substep, for its retry
    /// ([`Chamber::substep_retrying`]; reused storage).
    backup: Vec<Conserved>,
    /// Whether the next step sweeps axially first.
    axial_first: bool,
    /// Largest CFL rate (1/s) of the current state.
    max_rate: f64,
    /// Largest relative mass change rate a port gave a cell in the last step (1/s).
    source_rate: f64,
    /// Largest cell pressure of the current state (Pa).
    peak_pressure: f64,
    /// The ports' deliveries of the current step, cell by cell (reused storage).
    deposits: Vec<(usize, Conserved)>,
    /// The cover's and the piston's axial fluxes of the current sweep, `nr` each.
    wall_flux: Vec<Conserved>,
    /// The eddy viscosity's storage (`viscous`).
    viscous: viscous::Viscous,
    /// The last sweep refreshed every cell fully (states, rates, peak), so
    /// [`Chamber::finish`] need not.
    fresh: bool,
}

/// What a pass over rows found: the largest signal rate (1/s), cell pressure (Pa) and
/// port source rate (1/s) of its rows, each zero where the pass did not look.
#[derive(Debug, Clone, Copy, Default)]
struct Found {
    rate: f64,
    peak: f64,
    source: f64,
}

impl Found {
    fn max(self, other: Found) -> Found {
        Found {
            rate: self.rate.max(other.rate),
            peak: self.peak.max(other.peak),
            source: self.source.max(other.source),
        }
    }
}

/// A refresh of the states after a sweep: at `t` (s, for a failure's report), fully
/// (also the rates, with the grid speeds of `piston_speed`, m/s, and the peak) or not.
#[derive(Debug, Clone, Copy)]
struct Refresh {
    t: f64,
    full: bool,
    piston_speed: f64,
}

/// What a sweep does to its rows after their update, in the same pass: add the ports'
/// deliveries that fall in them (flat cell, conserved × volume, in order), then
/// refresh them.
#[derive(Debug, Clone, Copy)]
struct Then<'a> {
    /// The sweep's step (s): the deliveries came over it.
    dt: f64,
    deposits: &'a [(usize, Conserved)],
    refresh: Option<Refresh>,
}
