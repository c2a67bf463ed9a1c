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

use super::euler::{Conserved, IdealGas, NonPhysicalCell, Primitive, AXIAL, LANES, RADIAL};
use super::muscl::{
    predict_axial, predict_axial_x4, predict_radial, predict_radial_x4, PrimLanes, HI, LO,
};
use super::ports::PortFootprint;
use super::sides::{load, SideArrays, SidesMut, SidesRef};
use super::team::Team;
use crate::solver::chambers::{ChamberTotals, Delivery, PistonMotion};
use crate::solver::{ChamberField, SolverError};
use std::f64::consts::PI;
use std::ops::Range;
use std::sync::Arc;
use wide::f64x4;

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
/// [`BORE_CELLS_PER_MIN`] radial cells across the bore radius, and never fewer, so a
/// squeezed cushion refines with finer grids in both directions (4 rows at the paper's
/// 20 radial cells and below, 8 at 40), as a grid-convergence study needs. (2 rows at
/// 10 radial cells drove the reference case's 3 mm cushion non-physical.)
pub const MIN_AXIAL_CELLS: usize = 4;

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
    /// The last sweep refreshed every cell fully (states, rates, peak), so
    /// [`Chamber::finish`] need not.
    fresh: bool,
}

impl Chamber {
    /// A chamber filled with a uniform gas state, with the axial cell count chosen
    /// from the scheme's cell size.
    pub fn new(
        gas: IdealGas,
        scheme: Scheme,
        geometry: &ChamberGeometry,
        piston_z: f64,
        initial: Primitive,
    ) -> Result<Chamber, SolverError> {
        let nr = geometry.cells_radial.max(1);
        let (ri, ro) = (geometry.inner_radius, geometry.outer_radius);
        let r_faces: Vec<f64> = (0..=nr)
            .map(|j| ri + (ro - ri) * j as f64 / nr as f64)
            .collect();
        let ring_area = (0..nr)
            .map(|j| PI * (r_faces[j + 1].powi(2) - r_faces[j].powi(2)))
            .collect();
        let ring_centroid = (0..nr)
            .map(|j| {
                let (a, b) = (r_faces[j], r_faces[j + 1]);
                2.0 / 3.0 * (b.powi(3) - a.powi(3)) / (b * b - a * a)
            })
            .collect();
        let radial_weights = (0..nr)
            .map(|j| {
                let (lo, hi) = (r_faces[j], r_faces[j + 1]);
                let m = 2.0 / (hi * hi - lo * lo);
                [m * lo, m * hi, m * (hi - lo)]
            })
            .collect();
        let inv_dr = (0..nr)
            .map(|j| 1.0 / (r_faces[j + 1] - r_faces[j]))
            .collect();
        let mut chamber = Chamber {
            name: geometry.name,
            gas,
            scheme,
            piston_end: geometry.piston_end,
            r_faces,
            ring_area,
            ring_centroid,
            radial_weights,
            inv_dr,
            cell_inv_dr: Vec::new(),
            cell_speed: Vec::new(),
            cell_radial_mask: Vec::new(),
            cell_inv_rc: Vec::new(),
            face_speed: Vec::new(),
            nr,
            nz: 0,
            min_axial: (MIN_AXIAL_CELLS * (nr as f64 * ro / (ro - ri)).round() as usize)
                .div_ceil(BORE_CELLS_PER_MIN)
                .max(MIN_AXIAL_CELLS),
            cover_z: geometry.cover_z,
            piston_z,
            piston_speed: 0.0,
            cons: Vec::new(),
            sides: SideArrays::default(),
            face_lo: SideArrays::default(),
            face_hi: SideArrays::default(),
            half_pressure: Vec::new(),
            team: None,
            frozen_piston: Vec::new(),
            axial_first: true,
            max_rate: 0.0,
            source_rate: 0.0,
            peak_pressure: 0.0,
            deposits: Vec::new(),
            wall_flux: Vec::new(),
            fresh: false,
        };
        let length = chamber.length();
        if !(length > 0.0 && length.is_finite()) {
            return Err(SolverError::Unsupported(format!(
                "the {} chamber has no length at the start (m): {length}; the axisymmetric \
                 model needs a positive dead volume at the cover",
                chamber.name
            )));
        }
        let nz = chamber.target_cells(length);
        chamber.resize(nz);
        let u0 = gas.to_conserved(&initial);
        chamber.cons.fill(u0);
        chamber.refresh::<true>(0.0)?;
        Ok(chamber)
    }

    /// Set every cell from a function of its centre `(z, r)` (m) (initial data for
    /// the gas-dynamics tests).
    pub fn fill(&mut self, state: impl Fn(f64, f64) -> Primitive) -> Result<(), SolverError> {
        for iz in 0..self.nz {
            let z = self.cell_centre_z(iz);
            for ir in 0..self.nr {
                let w = state(z, self.ring_centroid[ir]);
                self.cons[iz * self.nr + ir] = self.gas.to_conserved(&w);
            }
        }
        self.refresh::<true>(0.0)
    }

    fn target_cells(&self, length: f64) -> usize {
        ((length / self.scheme.cell_size).round() as usize).max(self.min_axial)
    }

    fn resize(&mut self, nz: usize) {
        self.nz = nz;
        let n = nz * self.nr;
        self.cons.resize(n, [0.0; 4]);
        let nr = self.nr;
        self.cell_inv_dr.clear();
        self.cell_speed.clear();
        self.cell_radial_mask.clear();
        self.cell_inv_rc.clear();
        for iz in 0..nz {
            let speed = self.grid_speed((iz as f64 + 0.5) / nz as f64, 1.0);
            self.cell_inv_dr.extend_from_slice(&self.inv_dr);
            self.cell_speed.extend(std::iter::repeat_n(speed, nr));
            self.cell_radial_mask
                .extend((0..nr).map(|ir| f64::from(ir > 0 && ir + 1 < nr)));
            self.cell_inv_rc.extend(
                self.ring_centroid
                    .iter()
                    .map(|r| 1.0 / r.max(f64::MIN_POSITIVE)),
            );
        }
        self.face_speed.clear();
        for k in 0..=nz {
            let speed = self.grid_speed(k as f64 / nz as f64, 1.0);
            self.face_speed.extend(std::iter::repeat_n(speed, nr));
        }
        // Order 2 reads its cells' states from the sides too (as lanes).
        self.sides.resize(n);
        if self.scheme.order >= 2 {
            self.face_lo.resize(n);
            self.face_hi.resize(n);
            self.half_pressure.resize(n, 0.0);
        }
    }

    /// Split each sweep's rows between the two threads of `team` when the chamber has
    /// at least [`PARALLEL_MIN_CELLS`] cells (`None`: one thread). The results do not
    /// depend on it.
    pub fn set_team(&mut self, team: Option<Arc<Team>>) {
        self.team = team;
    }

    /// Chamber name (`drive` or `cushion`).
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Axial length (m).
    pub fn length(&self) -> f64 {
        self.length_at(self.piston_z)
    }

    fn length_at(&self, piston_z: f64) -> f64 {
        match self.piston_end {
            PistonEnd::High => piston_z - self.cover_z,
            PistonEnd::Low => self.cover_z - piston_z,
        }
    }

    fn low_z(&self) -> f64 {
        self.cover_z.min(self.piston_z)
    }

    /// Axial cells.
    pub fn cells_axial(&self) -> usize {
        self.nz
    }

    /// Radial cells.
    pub fn cells_radial(&self) -> usize {
        self.nr
    }

    /// Cells in all.
    pub fn cells(&self) -> usize {
        self.nz * self.nr
    }

    /// Axial cell length (m).
    pub fn dz(&self) -> f64 {
        self.length() / self.nz as f64
    }

    /// Radial faces (m).
    pub fn r_faces(&self) -> &[f64] {
        &self.r_faces
    }

    /// Axial face area of each radial ring (m²).
    pub fn ring_areas(&self) -> &[f64] {
        &self.ring_area
    }

    /// Axial centre of cell row `iz` (m).
    pub fn cell_centre_z(&self, iz: usize) -> f64 {
        self.low_z() + (iz as f64 + 0.5) * self.dz()
    }

    /// Primitive state of cell (iz, ir).
    pub fn primitive(&self, iz: usize, ir: usize) -> Primitive {
        self.sides.view().primitive(iz * self.nr + ir)
    }

    /// The gas model.
    pub fn gas(&self) -> &IdealGas {
        &self.gas
    }

    /// The cell row next to the cover.
    pub fn cover_row(&self) -> usize {
        match self.piston_end {
            PistonEnd::High => 0,
            PistonEnd::Low => self.nz - 1,
        }
    }

    /// The unit axial direction pointing from the cover into the chamber (±1).
    pub fn inward_from_cover(&self) -> f64 {
        match self.piston_end {
            PistonEnd::High => 1.0,
            PistonEnd::Low => -1.0,
        }
    }

    fn piston_row(&self) -> usize {
        match self.piston_end {
            PistonEnd::High => self.nz - 1,
            PistonEnd::Low => 0,
        }
    }

    /// Gas speed into the piston relative to it (m/s), for the wall problem.
    fn speed_into_piston(&self, w: &Primitive, piston_speed: f64) -> f64 {
        match self.piston_end {
            PistonEnd::High => w.u_z - piston_speed,
            PistonEnd::Low => piston_speed - w.u_z,
        }
    }

    /// The wall-problem pressure of each piston-face ring at the given piston speed.
    fn piston_ring_pressure(&self, ir: usize, piston_speed: f64) -> f64 {
        let w = &self
            .sides
            .view()
            .primitive(self.piston_row() * self.nr + ir);
        self.gas
            .wall_pressure(w, self.speed_into_piston(w, piston_speed))
    }

    /// Area-weighted mean wall pressure on the piston face at the current piston
    /// speed (Pa): what the mechanics sees, and what the next step's piston work uses.
    pub fn piston_face_pressure(&self) -> f64 {
        let force: f64 = (0..self.nr)
            .map(|ir| self.piston_ring_pressure(ir, self.piston_speed) * self.ring_area[ir])
            .sum();
        force / self.ring_area.iter().sum::<f64>()
    }

    /// Largest cell pressure (Pa).
    pub fn peak_pressure(&self) -> f64 {
        self.peak_pressure
    }

    /// Largest stable step (s) for the given Courant number: what one step of the
    /// gas update allows ([`Chamber::cfl_dt`]) and what the coupling to the piston and
    /// the ports allows ([`Chamber::coupling_dt`]).
    pub fn max_dt(&self, cfl: f64) -> f64 {
        self.cfl_dt(cfl).min(self.coupling_dt())
    }

    /// The Courant step of the split scheme (s): `cfl` over the largest of each cell's
    /// axial and radial signal rates.
    pub fn cfl_dt(&self, cfl: f64) -> f64 {
        cfl / self.max_rate
    }

    /// The longest coupling step (s) (substeps do not relax it): the piston may close
    /// at most a quarter of the chamber's length, and a port may take or add at most
    /// [`PORT_MASS_FRACTION`] of a cell's mass.
    pub fn coupling_dt(&self) -> f64 {
        let collapse = 0.25 * self.length() / self.piston_speed.abs().max(1e-300);
        let source = PORT_MASS_FRACTION / self.source_rate.max(1e-300);
        collapse.min(source)
    }

    /// Volume (m³) of a cell in ring `ir` at axial length `dz`.
    fn cell_volume(&self, ir: usize, dz: f64) -> f64 {
        self.ring_area[ir] * dz
    }

    /// Mass and total energy.
    pub fn totals(&self) -> ChamberTotals {
        let dz = self.dz();
        let mut totals = ChamberTotals::default();
        for (i, u) in self.cons.iter().enumerate() {
            let v = self.cell_volume(i % self.nr, dz);
            totals.mass += u[0] * v;
            totals.energy += u[3] * v;
        }
        totals
    }

    /// Volume-mean pressure (Pa) and mass-mean temperature (K).
    pub fn mean_state(&self) -> (f64, f64) {
        // Every row has the same cell length, so ring areas weigh the cells; and the
        // mass-weighted temperature is Σ ρV·p/(ρR) / Σ ρV = Σ pV / (R Σ ρV).
        let (mut pa, mut ra) = (0.0, 0.0);
        let sides = self.sides.view();
        let rows = sides.pressures().chunks_exact(self.nr);
        for (p, rho) in rows.zip(sides.densities().chunks_exact(self.nr)) {
            for ((p, rho), &area) in p.iter().zip(rho).zip(&self.ring_area) {
                pa += p * area;
                ra += rho * area;
            }
        }
        let area = self.nz as f64 * self.ring_area.iter().sum::<f64>();
        (pa / area, pa / (self.gas.gas_constant * ra))
    }

    /// Move the piston to `piston_z1` over `dt` (s) and update every cell by the
    /// finite-volume balance (no ports). `piston_speed0` (m/s) is the piston's speed at
    /// the step's start: the piston-face wall problem uses it with the start state, so
    /// the work the gas does equals what the mechanics integrates from
    /// [`Chamber::piston_face_pressure`]. Call [`Chamber::finish`] afterwards.
    pub fn transport(
        &mut self,
        t: f64,
        dt: f64,
        piston_z1: f64,
        piston_speed0: f64,
    ) -> Result<(), SolverError> {
        self.source_rate = 0.0;
        self.transport_with(t, dt, piston_z1, piston_speed0, false, &[], None)
    }

    /// Advance over one coupling step of `dt` (s) in `substeps` equal substeps: the
    /// piston moves linearly from its position to `piston.x1` (its speed interpolated
    /// linearly from `v0` to `v1` for the wall problem), and each port's delivery is
    /// shared equally among the substeps. The piston face's energy flux is the wall
    /// pressure of the step's start state for the whole step, so the work the gas
    /// does is exactly what the mechanics integrated from
    /// [`Chamber::piston_face_pressure`]; its momentum flux follows each substep's
    /// state. Returns the cell updates done.
    pub fn advance(
        &mut self,
        t: f64,
        dt: f64,
        piston: &PistonMotion,
        deliveries: &[(&PortFootprint, &Delivery)],
        substeps: usize,
    ) -> Result<u64, SolverError> {
        let k = substeps.max(1);
        let nr = self.nr;
        let mut frozen = std::mem::take(&mut self.frozen_piston);
        frozen.clear();
        frozen.extend((0..nr).map(|ir| self.piston_ring_pressure(ir, piston.v0)));
        self.frozen_piston = frozen;
        self.source_rate = 0.0;
        let (z0, h) = (self.piston_z, dt / k as f64);
        let shares: Vec<(&PortFootprint, Delivery)> = deliveries
            .iter()
            .map(|&(port, d)| {
                let share = Delivery {
                    mass: d.mass / k as f64,
                    energy: d.energy / k as f64,
                };
                (port, share)
            })
            .collect();
        let mut updates = 0u64;
        for j in 0..k {
            let s1 = (j + 1) as f64 / k as f64;
            let (z1, v1) = if j + 1 == k {
                (piston.x1, piston.v1)
            } else {
                (
                    z0 + (piston.x1 - z0) * s1,
                    piston.v0 + (piston.v1 - piston.v0) * s1,
                )
            };
            let v_start = piston.v0 + (piston.v1 - piston.v0) * (j as f64 / k as f64);
            let t_start = t + j as f64 * h;
            updates += self.cells() as u64;
            self.transport_with(t_start, h, z1, v_start, true, &shares, Some(v1))?;
            self.finish(t_start + h, v1)?;
        }
        Ok(updates)
    }

    /// One split step: the axial and the radial sweep, in alternating order from step
    /// to step (Strang's second-order pairing over two steps), with the ports'
    /// deliveries deposited between them (mid-step) and the primitives recomputed
    /// before the second sweep. `frozen` takes the piston's energy flux from
    /// `frozen_piston` (see [`Chamber::advance`]). Each sweep deposits and refreshes
    /// its rows in the same pass as their update (fewer joins of the two threads, and
    /// the rows still in cache); with `finish` (the piston speed at the step's end,
    /// m/s) the second sweep also does [`Chamber::finish`]'s full refresh when no remap
    /// comes between.
    #[allow(clippy::too_many_arguments)]
    fn transport_with(
        &mut self,
        t: f64,
        dt: f64,
        piston_z1: f64,
        piston_speed0: f64,
        frozen: bool,
        deliveries: &[(&PortFootprint, Delivery)],
        finish: Option<f64>,
    ) -> Result<(), SolverError> {
        let length1 = self.length_at(piston_z1);
        if length1.is_nan() || length1 <= 0.0 {
            return Err(SolverError::NonPhysical {
                t,
                location: format!("{} chamber", self.name),
                detail: format!("the piston reached the cover (length {length1:.3e} m)"),
            });
        }
        self.piston_speed = piston_speed0;
        self.fresh = false;
        // The deliveries from the states at the step's start (as the sweeps leave the
        // primitives alone until their refresh).
        // They go into the rows next to the cover as long as the cells when deposited:
        // after the axial sweep when it comes first.
        let deposit_dz = if self.axial_first {
            length1 / self.nz as f64
        } else {
            self.dz()
        };
        let mut deposits = std::mem::take(&mut self.deposits);
        deposits.clear();
        for (port, delivery) in deliveries {
            self.port_deposits(port, delivery, dt, deposit_dz, &mut deposits);
        }
        // A cell that fails here failed within the step ending at t + dt.
        let mid = Then {
            deposits: &deposits,
            refresh: Some(Refresh {
                t: t + dt,
                full: false,
                piston_speed: piston_speed0,
            }),
        };
        let last = Then {
            deposits: &[],
            refresh: finish
                .filter(|_| !self.remap_due(length1))
                .map(|v1| Refresh {
                    t: t + dt,
                    full: true,
                    piston_speed: v1,
                }),
        };
        let mut sweeps = || -> Result<(Found, Found), SolverError> {
            if self.axial_first {
                let first = self.axial_sweep(dt, piston_z1, frozen, &mid)?;
                Ok((first, self.radial_sweep(dt, &last)?))
            } else {
                let first = self.radial_sweep(dt, &mid)?;
                Ok((first, self.axial_sweep(dt, piston_z1, frozen, &last)?))
            }
        };
        let swept = sweeps();
        self.deposits = deposits;
        let (first, second) = swept?;
        self.source_rate = self.source_rate.max(first.source);
        if last.refresh.is_some() {
            self.max_rate = second.rate;
            self.peak_pressure = second.peak;
            self.fresh = true;
        }
        self.axial_first = !self.axial_first;
        Ok(())
    }

    /// Finish a step at time `t_end` (s): record the piston speed, remap if the cells
    /// left their size band, and recompute the primitives (failing on a non-physical
    /// cell) unless the step's last sweep did.
    pub fn finish(&mut self, t_end: f64, piston_speed: f64) -> Result<(), SolverError> {
        self.piston_speed = piston_speed;
        self.remap_if_needed();
        if std::mem::take(&mut self.fresh) {
            return Ok(());
        }
        self.refresh::<true>(t_end)
    }

    /// Axial grid speed (m/s) at a fraction `s` ∈ [0, 1] of the length from the low end.
    #[inline]
    fn grid_speed(&self, s: f64, piston_velocity: f64) -> f64 {
        match self.piston_end {
            PistonEnd::High => s * piston_velocity,
            PistonEnd::Low => (1.0 - s) * piston_velocity,
        }
    }

    /// The state cell `idx` presents at its low (`LO`) or high (`HI`) face in the
    /// current sweep direction.
    #[inline(always)]
    fn face_state(&self, idx: usize, slot: usize) -> Primitive {
        if self.scheme.order >= 2 {
            let faces = if slot == LO {
                &self.face_lo
            } else {
                &self.face_hi
            };
            faces.view().primitive(idx)
        } else {
            self.sides.view().primitive(idx)
        }
    }

    /// The flux through the cover (a fixed wall) in ring `ir`, in +z.
    fn cover_flux(&self, ir: usize) -> Conserved {
        let cover_low = self.piston_end == PistonEnd::High;
        let idx = self.cover_row() * self.nr + ir;
        let w = self.face_state(idx, if cover_low { LO } else { HI });
        let into = if cover_low { -w.u_z } else { w.u_z };
        [0.0, self.gas.wall_pressure(&w, into), 0.0, 0.0]
    }

    /// The ALE flux through the piston face (a wall moving at `piston_velocity`) in
    /// ring `ir`, in +z: momentum from the wall problem now, energy from the frozen
    /// pressure when `frozen`.
    fn piston_flux(&self, ir: usize, piston_velocity: f64, frozen: bool) -> Conserved {
        let p = self.piston_ring_pressure(ir, self.piston_speed);
        let p_work = if frozen { self.frozen_piston[ir] } else { p };
        [0.0, p, 0.0, p_work * piston_velocity]
    }

    /// The flux through the boundary axial face `k` (0 or nz: the cover or the piston)
    /// of every ring into `out`, in +z.
    fn boundary_face_fluxes(
        &self,
        k: usize,
        piston_velocity: f64,
        frozen: bool,
        out: &mut [Conserved],
    ) {
        let piston_face = (k == 0) == (self.piston_end == PistonEnd::Low);
        for (ir, f) in out.iter_mut().enumerate() {
            *f = if piston_face {
                self.piston_flux(ir, piston_velocity, frozen)
            } else {
                self.cover_flux(ir)
            };
        }
    }

    /// The sides a face sees of the cell below it and of the cell above it in the sweep
    /// direction: each cell's own (order 1), or its high and its low face states
    /// (order 2).
    fn sweep_sides(&self) -> (SidesRef<'_>, SidesRef<'_>) {
        if self.scheme.order >= 2 {
            (self.face_hi.view(), self.face_lo.view())
        } else {
            (self.sides.view(), self.sides.view())
        }
    }

    /// The fluxes through the interior axial faces `faces` (flat indices `k · nr + ir`,
    /// 0 < k < nz) into `out`, in +z, [`LANES`] faces at a time across ring and row
    /// boundaries: face `f` lies between cells `f − nr` and `f`. A last partial batch
    /// repeats its last face in the spare lanes.
    fn interior_axial_fluxes(
        &self,
        faces: Range<usize>,
        piston_velocity: f64,
        out: &mut [Conserved],
    ) {
        let nr = self.nr;
        let order2 = self.scheme.order >= 2;
        let (first_face, count) = (faces.start, faces.len());
        let (lower, upper) = self.sweep_sides();
        for (batch, chunk) in out.chunks_mut(LANES).enumerate() {
            let first = first_face + batch * LANES;
            let whole = (batch + 1) * LANES <= count;
            let face: [usize; LANES] =
                std::array::from_fn(|lane| (first + lane).min(first_face + count - 1));
            let w = face.map(|f| self.face_speed[f] * piston_velocity);
            let (l, r) = if order2 {
                // Face states keep their primitives only: each is used by one face.
                let (l, r) = if whole {
                    (lower.prim_lanes_at(first - nr), upper.prim_lanes_at(first))
                } else {
                    (
                        lower.prim_lanes(face.map(|f| f - nr)),
                        upper.prim_lanes(face),
                    )
                };
                (l.sides(&self.gas), r.sides(&self.gas))
            } else if whole {
                (lower.lanes_at(first - nr), upper.lanes_at(first))
            } else {
                (lower.lanes(face.map(|f| f - nr)), upper.lanes(face))
            };
            let fluxes = self.gas.hllc_flux_x4_lanes(&l, &r, AXIAL, w);
            for (dst, src) in chunk.iter_mut().zip(&fluxes) {
                *dst = *src;
            }
        }
    }

    /// Where to split the rows between the two threads of the chamber's team: a
    /// chamber with a team and at least [`PARALLEL_MIN_CELLS`] cells.
    fn halves(&self) -> Option<(&Team, usize)> {
        let team = self.team.as_deref()?;
        (self.nz >= 2 && self.cells() >= PARALLEL_MIN_CELLS).then_some((team, self.nz / 2))
    }

    /// Run `work(rows, a, b)` over all rows: on two halves at once when
    /// [`Chamber::halves`] says so, else in one go. `a` and `b` are per-cell storage
    /// (`()` for none) split between the halves. Returns the larger of the halves'
    /// findings, or the first half's error before the second's. The halves do the same
    /// arithmetic as one pass, so the results do not depend on the split.
    fn over_rows<A: RowSplit, B: RowSplit>(
        &self,
        a: A,
        b: B,
        work: impl Fn(Range<usize>, A, B) -> Result<Found, SolverError> + Sync,
    ) -> Result<Found, SolverError> {
        let nz = self.nz;
        match self.halves() {
            Some((team, m)) => {
                let (a0, a1) = a.split_at_row(m);
                let (b0, b1) = b.split_at_row(m);
                let work = &work;
                let (r0, r1) = team.join(|| work(0..m, a0, b0), || work(m..nz, a1, b1));
                Ok(r0?.max(r1?))
            }
            None => work(0..nz, a, b),
        }
    }

    /// The axial sweep: the piston moves to `piston_z1` over `dt`, every cell stretches
    /// with the grid, `U₁Δz₁ = U₀Δz₀ − Δt (F₊ − F₋)` (the ring area cancels); then
    /// `then` on the rows.
    fn axial_sweep(
        &mut self,
        dt: f64,
        piston_z1: f64,
        frozen: bool,
        then: &Then,
    ) -> Result<Found, SolverError> {
        let nr = self.nr;
        let order2 = self.scheme.order >= 2;
        let dz0 = self.length() / self.nz as f64;
        let dz1 = self.length_at(piston_z1) / self.nz as f64;
        let piston_velocity = (piston_z1 - self.piston_z) / dt;
        if order2 {
            self.reconstruct_axial(dt, dz0, piston_velocity);
        }
        // The cover's and the piston's fluxes, before a row's refresh changes the
        // states they read.
        let mut walls = std::mem::take(&mut self.wall_flux);
        walls.resize(2 * nr, [0.0; 4]);
        let (low_wall, high_wall) = walls.split_at_mut(nr);
        self.boundary_face_fluxes(0, piston_velocity, frozen, low_wall);
        self.boundary_face_fluxes(self.nz, piston_velocity, frozen, high_wall);
        // At order 1 the face fluxes read the neighbouring rows' own sides, which the
        // other half's refresh would overwrite: the refresh is a pass of its own.
        let fused = if order2 {
            *then
        } else {
            Then {
                refresh: None,
                ..*then
            }
        };
        let (ratio, k_dt) = (dz0 / dz1, dt / dz1);
        let mut cons = std::mem::take(&mut self.cons);
        let mut sides = if order2 {
            std::mem::take(&mut self.sides)
        } else {
            SideArrays::default()
        };
        let this = &*self;
        let nz = self.nz;
        let wall_flux = &walls;
        let sweep = |rows: Range<usize>, Rows(out, _): Rows<Conserved>, mut sides: SidesMut| {
            // The face rows k0 ..= k1 around these cell rows, flat from face k0 · nr.
            let (k0, k1) = (rows.start, rows.end);
            with_scratch((k1 - k0 + 1) * nr, |flux| {
                for (k, wall) in [(0, &wall_flux[..nr]), (nz, &wall_flux[nr..])] {
                    if (k0..=k1).contains(&k) {
                        let at = (k - k0) * nr;
                        flux[at..at + nr].copy_from_slice(wall);
                    }
                }
                let interior = k0.max(1) * nr..k1.min(nz - 1) * nr + nr;
                if !interior.is_empty() {
                    let at = interior.start - k0 * nr..interior.end - k0 * nr;
                    this.interior_axial_fluxes(interior, piston_velocity, &mut flux[at]);
                }
                // Cell i (from the first row's start) has face i below and i + nr above.
                let (ratio, k_dt) = (f64x4::splat(ratio), f64x4::splat(k_dt));
                for (u, (lo, hi)) in out.iter_mut().zip(flux.iter().zip(&flux[nr..])) {
                    let (lo, hi) = (f64x4::new(*lo), f64x4::new(*hi));
                    *u = (f64x4::new(*u) * ratio - k_dt * (hi - lo)).to_array();
                }
            });
            this.then_rows(&fused, k0 * nr, dz1, dt, out, &mut sides)
        };
        let found = this.over_rows(Rows(&mut cons, nr), sides.view_mut(nr), sweep);
        self.wall_flux = walls;
        self.cons = cons;
        if order2 {
            self.sides = sides;
        }
        self.piston_z = piston_z1;
        let mut found = found?;
        if let (false, Some(refresh)) = (order2, then.refresh) {
            let refreshed = self.refresh_with(refresh)?;
            found.rate = refreshed.rate;
            found.peak = refreshed.peak;
        }
        Ok(found)
    }

    /// The radial sweep on the fixed radial faces, with the geometric source `p ∂A/∂r`:
    /// `U₁ = U₀ − Δt·2/(r₊² − r₋²)·(r₊F₊ − r₋F₋ − p (r₊ − r₋) ê_r)` (the axial cell
    /// length cancels); then `then` on the rows. Each row needs only its own cells, so
    /// the prediction (order 2), the update and `then` are one pass.
    fn radial_sweep(&mut self, dt: f64, then: &Then) -> Result<Found, SolverError> {
        let nr = self.nr;
        let order2 = self.scheme.order >= 2;
        let dz = self.dz();
        let mut cons = std::mem::take(&mut self.cons);
        let mut sides = std::mem::take(&mut self.sides);
        let mut face_lo = std::mem::take(&mut self.face_lo);
        let mut face_hi = std::mem::take(&mut self.face_hi);
        let mut half_pressure = std::mem::take(&mut self.half_pressure);
        let this = &*self;
        let sweep = |rows: Range<usize>,
                     Rows(out, _): Rows<Conserved>,
                     (mut sides, (mut lo, (mut hi, Rows(pressures, _)))): (
            SidesMut,
            (SidesMut, (SidesMut, Rows<f64>)),
        )| {
            let (first, n) = (rows.start * nr, out.len());
            if order2 {
                this.predict_radial_rows(dt, first, &sides, &mut lo, &mut hi, pressures);
            }
            // The faces between consecutive cells, flat across the rows (`flux[c + 1]`
            // between cells c and c + 1 from the first row's start), so the batches
            // fill their lanes; the faces that cross from one row to the next are walls
            // instead, set row by row in order: slot `i · nr` is row i's rod (or axis)
            // face after it was row i − 1's bore.
            let (lower, upper) = if order2 {
                (hi.view(), lo.view())
            } else {
                (sides.view(), sides.view())
            };
            with_scratch(n + 1, |flux| {
                batch_side_fluxes(
                    &this.gas,
                    RADIAL,
                    order2,
                    (lower, 0),
                    (upper, 1),
                    &mut flux[1..n],
                );
                for (i, cells) in out.chunks_exact_mut(nr).enumerate() {
                    let row = i * nr;
                    let faces = &mut flux[row..=row + nr];
                    let (inner, outer) = if order2 {
                        (lo.view().primitive(row), hi.view().primitive(row + nr - 1))
                    } else {
                        (
                            sides.view().primitive(row),
                            sides.view().primitive(row + nr - 1),
                        )
                    };
                    this.radial_wall_fluxes(&inner, &outer, faces);
                    if order2 {
                        this.radial_update(cells, faces, dt, &pressures[row..row + nr]);
                    } else {
                        let view = sides.view();
                        this.radial_update(cells, faces, dt, &view.pressures()[row..row + nr]);
                    }
                }
            });
            this.then_rows(then, first, dz, dt, out, &mut sides)
        };
        let found = this.over_rows(
            Rows(&mut cons, nr),
            (
                sides.view_mut(nr),
                (
                    face_lo.view_mut(nr),
                    (face_hi.view_mut(nr), Rows(&mut half_pressure, nr)),
                ),
            ),
            sweep,
        );
        self.cons = cons;
        self.sides = sides;
        self.face_lo = face_lo;
        self.face_hi = face_hi;
        self.half_pressure = half_pressure;
        found
    }

    /// The wall fluxes of a row into `flux[0]` (the rod, or nothing on the axis) and
    /// `flux[nr]` (the bore), from the states next to them.
    #[inline]
    fn radial_wall_fluxes(&self, inner: &Primitive, outer: &Primitive, flux: &mut [Conserved]) {
        let nr = self.nr;
        flux[0] = if self.r_faces[0] > 0.0 {
            [0.0, 0.0, self.gas.wall_pressure(inner, -inner.u_r), 0.0]
        } else {
            [0.0; 4]
        };
        flux[nr] = [0.0, 0.0, self.gas.wall_pressure(outer, outer.u_r), 0.0];
    }

    /// One row's radial update over `dt` from its face fluxes (`nr + 1`) and its cells'
    /// pressures (the geometric source).
    #[inline]
    fn radial_update(
        &self,
        cells: &mut [Conserved],
        flux: &[Conserved],
        dt: f64,
        pressures: impl IntoIterator<Item = impl std::borrow::Borrow<f64>>,
    ) {
        let dt4 = f64x4::splat(dt);
        for (j, (u, p)) in cells.iter_mut().zip(pressures).enumerate() {
            let [w_lo, w_hi, w_source] = self.radial_weights[j];
            let mut source = [0.0; 4];
            source[RADIAL] = w_source * *p.borrow();
            let (lo, hi) = (f64x4::new(flux[j]), f64x4::new(flux[j + 1]));
            let net = hi * f64x4::splat(w_hi) - lo * f64x4::splat(w_lo);
            *u = (f64x4::new(*u) - dt4 * (net - f64x4::new(source))).to_array();
        }
    }

    /// Order 2, axial sweep: every cell's face states (MUSCL–Hancock, see `muscl.rs`)
    /// into `face_lo` and `face_hi`, four cells at a time where both axial neighbours
    /// exist, one by one in the rows next to the cover and the piston.
    fn reconstruct_axial(&mut self, dt: f64, dz: f64, piston_velocity: f64) {
        let (nr, nz) = (self.nr, self.nz);
        let k = 0.5 * dt / dz;
        let mut face_lo = std::mem::take(&mut self.face_lo);
        let mut face_hi = std::mem::take(&mut self.face_hi);
        let this = &*self;
        let work = |rows: Range<usize>, (mut lo, mut hi): (SidesMut, SidesMut), ()| {
            let (start, end) = (rows.start * nr, rows.end * nr);
            let inner_end = rows.end.min(nz - 1) * nr;
            let (gas, sides) = (&this.gas, this.sides.view());
            let speed = f64x4::splat(piston_velocity);
            let mut c = rows.start.max(1) * nr;
            let simd_start = c;
            while c + LANES <= inner_end {
                let lanes = |at: usize| sides.prim_lanes_at(at);
                let grid_speed = load(&this.cell_speed, c) * speed;
                let (l, h) = predict_axial_x4(
                    gas,
                    lanes(c - nr),
                    lanes(c),
                    lanes(c + nr),
                    f64x4::ONE,
                    k,
                    grid_speed,
                );
                lo.store_prim_lanes(c - start, &l);
                hi.store_prim_lanes(c - start, &h);
                c += LANES;
            }
            for g in (start..simd_start.min(end)).chain(c.max(simd_start)..end) {
                let iz = g / nr;
                let centre = sides.primitive(g);
                let back = (iz > 0).then(|| sides.primitive(g - nr));
                let fwd = (iz + 1 < nz).then(|| sides.primitive(g + nr));
                let grid_speed = this.cell_speed[g] * piston_velocity;
                let [l, h] =
                    predict_axial(gas, back.as_ref(), &centre, fwd.as_ref(), k, grid_speed)
                        .unwrap_or([centre; 2]);
                lo.set_primitive(g - start, &l);
                hi.set_primitive(g - start, &h);
            }
            Ok(Found::default())
        };
        let _ = this.over_rows((face_lo.view_mut(nr), face_hi.view_mut(nr)), (), work);
        self.face_lo = face_lo;
        self.face_hi = face_hi;
    }

    /// Order 2, radial sweep: the face states (MUSCL–Hancock, see `muscl.rs`) of the
    /// rows from flat cell `first` (`sides` and the outputs from there) into
    /// `lo` and `hi`, and each cell's half-step pressure into `pressures`: four cells
    /// at a time along the rings (the rings next to the walls get no slope), the first
    /// and the last few one by one.
    #[allow(clippy::too_many_arguments)]
    fn predict_radial_rows(
        &self,
        dt: f64,
        first: usize,
        sides: &SidesMut,
        lo: &mut SidesMut,
        hi: &mut SidesMut,
        pressures: &mut [f64],
    ) {
        let (nr, n) = (self.nr, pressures.len());
        let half_dt = 0.5 * dt;
        let (gas, sides) = (&self.gas, sides.view());
        // Four cells at a time while both neighbours lie in the arrays (the mask
        // zeroes the slope across a row's walls), the first and the rest one by one.
        let mut c = 1;
        while c + LANES < n {
            let lanes = |at: usize| sides.prim_lanes_at(at);
            let g = first + c;
            let k = load(&self.cell_inv_dr, g) * f64x4::splat(half_dt);
            let (l, h, p) = predict_radial_x4(
                gas,
                lanes(c - 1),
                lanes(c),
                lanes(c + 1),
                load(&self.cell_radial_mask, g),
                k,
                half_dt,
                load(&self.cell_inv_rc, g),
            );
            lo.store_prim_lanes(c, &l);
            hi.store_prim_lanes(c, &h);
            let dst: &mut [f64; LANES] = (&mut pressures[c..c + LANES])
                .try_into()
                .expect("a range of LANES cells");
            *dst = p.to_array();
            c += LANES;
        }
        for g in (0..1.min(n)).chain(c..n) {
            let ir = g % nr;
            let centre = sides.primitive(g);
            let back = (ir > 0).then(|| sides.primitive(g - 1));
            let fwd = (ir + 1 < nr).then(|| sides.primitive(g + 1));
            let k = half_dt * self.inv_dr[ir];
            let inv_rc = self.cell_inv_rc[first + g];
            let ([l, h], p) = predict_radial(
                gas,
                back.as_ref(),
                &centre,
                fwd.as_ref(),
                k,
                half_dt,
                inv_rc,
            )
            .unwrap_or(([centre; 2], centre.p));
            lo.set_primitive(g, &l);
            hi.set_primitive(g, &h);
            pressures[g] = p;
        }
    }

    /// Deposit `then`'s deliveries that fall in the rows from flat cell `first`
    /// (`cons`, `sides` from there; cell length `dz`, m, over `dt`, s), then
    /// refresh the rows as `then` says. Returns the largest port source rate, and when
    /// refreshed fully the rows' largest signal rate and pressure.
    #[allow(clippy::too_many_arguments)]
    fn then_rows(
        &self,
        then: &Then,
        first: usize,
        dz: f64,
        dt: f64,
        cons: &mut [Conserved],
        sides: &mut SidesMut,
    ) -> Result<Found, SolverError> {
        let mut found = Found::default();
        let cells = first..first + cons.len();
        for (cell, delta) in then.deposits.iter().filter(|(c, _)| cells.contains(c)) {
            let v = self.cell_volume(cell % self.nr, dz);
            let u = &mut cons[cell - first];
            found.source = found.source.max((delta[0] / (u[0] * v * dt)).abs());
            for k in 0..4 {
                u[k] += delta[k] / v;
            }
        }
        if let Some(r) = then.refresh {
            (found.rate, found.peak) = self.refresh_rows(r, first, cons, sides, 1.0 / dz)?;
        }
        Ok(found)
    }

    /// Recompute primitives (and the Riemann sides); when `FULL`, also the CFL rate
    /// and the peak pressure. Fails on the first non-physical cell, naming it.
    fn refresh<const FULL: bool>(&mut self, t: f64) -> Result<(), SolverError> {
        self.refresh_with(Refresh {
            t,
            full: FULL,
            piston_speed: self.piston_speed,
        })
        .map(|_| ())
    }

    /// [`Chamber::refresh`] as `r` says (the grid speeds from `r.piston_speed`).
    fn refresh_with(&mut self, r: Refresh) -> Result<Found, SolverError> {
        let nr = self.nr;
        let inv_dz = 1.0 / self.dz();
        let mut sides = std::mem::take(&mut self.sides);
        let this = &*self;
        let found = this.over_rows((), sides.view_mut(nr), |rows, (), mut sides| {
            let (first, end) = (rows.start * nr, rows.end * nr);
            let cons = &this.cons[first..end];
            let (rate, peak) = this.refresh_rows(r, first, cons, &mut sides, inv_dz)?;
            Ok(Found {
                rate,
                peak,
                source: 0.0,
            })
        });
        self.sides = sides;
        let found = found?;
        if r.full {
            self.max_rate = found.rate;
            self.peak_pressure = found.peak;
        }
        Ok(found)
    }

    /// [`Chamber::refresh_cells`] as `r` says, fully or not.
    fn refresh_rows(
        &self,
        r: Refresh,
        first: usize,
        cons: &[Conserved],
        sides: &mut SidesMut<'_>,
        inv_dz: f64,
    ) -> Result<(f64, f64), SolverError> {
        if r.full {
            self.refresh_cells::<true>(r.t, first, cons, sides, r.piston_speed, inv_dz)
        } else {
            self.refresh_cells::<false>(r.t, first, cons, sides, r.piston_speed, inv_dz)
        }
    }

    /// [`Chamber::refresh`] of the cells from flat index `first` (whole rows): their
    /// conserved states `cons` into `sides` (both from `first`), [`LANES`]
    /// cells at a time across the rows. When `FULL`, returns their largest signal rate
    /// ([`IdealGas::signal_rate`], with the grid speeds of `piston_speed`, m/s, and the
    /// axial cell length `1/inv_dz`) and pressure (zeros otherwise).
    #[allow(clippy::too_many_arguments)]
    fn refresh_cells<const FULL: bool>(
        &self,
        t: f64,
        first: usize,
        cons: &[Conserved],
        sides: &mut SidesMut<'_>,
        piston_speed: f64,
        inv_dz: f64,
    ) -> Result<(f64, f64), SolverError> {
        let n = cons.len();
        // Order 2 reads only its cells' primitive states from the sides (its face states
        // are predicted from them), so it keeps no more, and forms the sound speed only
        // for the rates.
        let order2 = self.scheme.order >= 2;
        let (mut rate4, mut peak4) = (f64x4::ZERO, f64x4::ZERO);
        let (mut rate, mut peak) = (0.0f64, 0.0f64);
        let mut c = 0;
        while c < n {
            let batch = (c + LANES <= n)
                .then(|| self.gas.try_to_primitive_x4(&cons[c..c + LANES]))
                .flatten();
            let Some([rho, u_z, u_r, p, e, inv_rho]) = batch else {
                // A partial batch, or one with a non-physical cell: one by one, which
                // names the failing cell.
                for (k, u) in cons.iter().enumerate().take((c + LANES).min(n)).skip(c) {
                    let g = first + k;
                    let (w, side) = match self.gas.try_to_side(u) {
                        Ok(found) => found,
                        Err(e) => return Err(self.non_physical(t, g / self.nr, g % self.nr, &e)),
                    };
                    if FULL {
                        let speed = self.cell_speed[g] * piston_speed;
                        let inv_dr = self.cell_inv_dr[g];
                        rate = rate.max(IdealGas::signal_rate(&w, side.a, speed, inv_dz, inv_dr));
                        peak = peak.max(w.p);
                    }
                    sides.set(k, &side);
                }
                c += LANES;
                continue;
            };
            let a = if order2 {
                sides.store_prim_lanes(c, &PrimLanes { rho, u_z, u_r, p });
                FULL.then(|| self.gas.sound_speed_lanes(p, inv_rho))
            } else {
                let s4 = self.gas.derived_lanes(rho, u_z, u_r, p, e, inv_rho);
                sides.store_lanes(c, &s4);
                Some(s4.a)
            };
            if let (true, Some(a)) = (FULL, a) {
                let g = first + c;
                let speed = load(&self.cell_speed, g) * f64x4::splat(piston_speed);
                let axial = ((u_z - speed).abs() + a) * f64x4::splat(inv_dz);
                let radial = (u_r.abs() + a) * load(&self.cell_inv_dr, g);
                rate4 = rate4.fast_max(axial.fast_max(radial));
                peak4 = peak4.fast_max(p);
            }
            c += LANES;
        }
        let fold = |m: f64, x: f64x4| x.to_array().iter().fold(m, |a, &b| a.max(b));
        Ok((fold(rate, rate4), fold(peak, peak4)))
    }

    #[cold]
    fn non_physical(&self, t: f64, iz: usize, ir: usize, e: &NonPhysicalCell) -> SolverError {
        SolverError::NonPhysical {
            t,
            location: format!("{} cell ({iz}, {ir})", self.name),
            detail: format!(
                "{e} (chamber {:.4e} m long in {} × {} cells, piston at {:.6} m moving {:.4} m/s)",
                self.length(),
                self.nz,
                self.nr,
                self.piston_z,
                self.piston_speed
            ),
        }
    }

    /// Whether a chamber of `length` (m) is remapped: its cells outside
    /// [`REMAP_BAND`], and another cell count wanted.
    fn remap_due(&self, length: f64) -> bool {
        let ratio = length / self.nz as f64 / self.scheme.cell_size;
        !(REMAP_BAND.0..=REMAP_BAND.1).contains(&ratio) && self.target_cells(length) != self.nz
    }

    fn remap_if_needed(&mut self) {
        let length = self.length();
        if self.remap_due(length) {
            self.remap(self.target_cells(length));
            self.fresh = false;
        }
    }

    /// Conservative remap of every radial column onto `nz_new` uniform axial cells:
    /// each new cell takes the overlap-weighted old averages, so Σ U·V is kept to
    /// round-off and every new state is a convex mix of old ones.
    fn remap(&mut self, nz_new: usize) {
        let (nr, nz_old) = (self.nr, self.nz);
        let old = std::mem::take(&mut self.cons);
        let ratio = nz_new as f64 / nz_old as f64; // old cell length in new-cell units
        let mut new = vec![[0.0; 4]; nz_new * nr];
        // Sweep the overlaps of old cell k = [k, k+1]·(1/nz_old) and new cell m.
        let (mut k, mut m) = (0usize, 0usize);
        let mut pos = 0.0; // in new-cell units
        while k < nz_old && m < nz_new {
            let old_end = (k + 1) as f64 * ratio;
            let new_end = (m + 1) as f64;
            let end = old_end.min(new_end);
            let frac = end - pos; // overlap length in new-cell units
            for ir in 0..nr {
                let (src, dst) = (&old[k * nr + ir], &mut new[m * nr + ir]);
                for c in 0..4 {
                    dst[c] += src[c] * frac;
                }
            }
            pos = end;
            if old_end <= new_end {
                k += 1;
            }
            if new_end <= old_end {
                m += 1;
            }
        }
        self.cons = new;
        self.resize(nz_new);
    }

    /// Axial faces (m), nz + 1.
    pub fn z_faces(&self) -> Vec<f64> {
        let (z0, dz) = (self.low_z(), self.dz());
        (0..=self.nz).map(|k| z0 + k as f64 * dz).collect()
    }

    /// A snapshot for the dashboard.
    pub fn field(&self) -> ChamberField {
        let n = self.cells();
        let mut field = ChamberField {
            chamber: self.name.to_string(),
            r_faces: self.r_faces.clone(),
            z_faces: self.z_faces(),
            p: Vec::with_capacity(n),
            rho: Vec::with_capacity(n),
            temperature: Vec::with_capacity(n),
            u_r: Vec::with_capacity(n),
            u_z: Vec::with_capacity(n),
        };
        for w in (0..n).map(|i| self.sides.view().primitive(i)) {
            field.p.push(w.p);
            field.rho.push(w.rho);
            field.temperature.push(self.gas.temperature(&w));
            field.u_r.push(w.u_r);
            field.u_z.push(w.u_z);
        }
        field
    }
}

/// The fluxes of `out.len()` faces at grid speed 0 from sides, [`LANES`] at a time:
/// face `i` between cell `left.1 + i` of `left.0` and cell `right.1 + i` of `right.0`
/// (with `derive`, from their primitive states only, the rest derived here). Whole
/// batches load their sides as vectors; a last partial batch repeats its last face in
/// the spare lanes.
#[inline(always)]
fn batch_side_fluxes(
    gas: &IdealGas,
    normal: usize,
    derive: bool,
    (left, left_at): (SidesRef<'_>, usize),
    (right, right_at): (SidesRef<'_>, usize),
    out: &mut [Conserved],
) {
    let count = out.len();
    for (batch, chunk) in out.chunks_mut(LANES).enumerate() {
        let first = batch * LANES;
        let whole = first + LANES <= count;
        let face = |lane: usize| (first + lane).min(count - 1);
        let cells = |base: usize| std::array::from_fn(|lane| base + face(lane));
        let (l, r) = if derive {
            let (l, r) = if whole {
                (
                    left.prim_lanes_at(left_at + first),
                    right.prim_lanes_at(right_at + first),
                )
            } else {
                (
                    left.prim_lanes(cells(left_at)),
                    right.prim_lanes(cells(right_at)),
                )
            };
            (l.sides(gas), r.sides(gas))
        } else if whole {
            (
                left.lanes_at(left_at + first),
                right.lanes_at(right_at + first),
            )
        } else {
            (left.lanes(cells(left_at)), right.lanes(cells(right_at)))
        };
        let fluxes = gas.hllc_flux_x4_lanes(&l, &r, normal, [0.0; LANES]);
        for (dst, src) in chunk.iter_mut().zip(&fluxes) {
            *dst = *src;
        }
    }
}

thread_local! {
    /// Each thread's face fluxes for the sweeps, kept between sweeps so that none
    /// allocates (or zeroes) a buffer.
    static FLUX_SCRATCH: std::cell::RefCell<Vec<Conserved>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// `work` on this thread's scratch of `len` fluxes (stale values: `work` writes every
/// flux it reads).
fn with_scratch<R>(len: usize, work: impl FnOnce(&mut [Conserved]) -> R) -> R {
    FLUX_SCRATCH.with_borrow_mut(|scratch| {
        if scratch.len() < len {
            scratch.resize(len, [0.0; 4]);
        }
        work(&mut scratch[..len])
    })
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
    deposits: &'a [(usize, Conserved)],
    refresh: Option<Refresh>,
}

/// Per-cell storage that [`Chamber::over_rows`] splits between two threads by rows.
trait RowSplit: Send + Sized {
    /// Split before row `row`.
    fn split_at_row(self, row: usize) -> (Self, Self);
}

/// A slice of per-cell items, the second field per row.
struct Rows<'a, T>(&'a mut [T], usize);

impl<T: Send> RowSplit for Rows<'_, T> {
    fn split_at_row(self, row: usize) -> (Self, Self) {
        let (low, high) = self.0.split_at_mut((row * self.1).min(self.0.len()));
        (Rows(low, self.1), Rows(high, self.1))
    }
}

impl<A: RowSplit, B: RowSplit> RowSplit for (A, B) {
    fn split_at_row(self, row: usize) -> (Self, Self) {
        let ((a0, a1), (b0, b1)) = (self.0.split_at_row(row), self.1.split_at_row(row));
        ((a0, b0), (a1, b1))
    }
}

impl RowSplit for () {
    fn split_at_row(self, _: usize) -> (Self, Self) {
        ((), ())
    }
}

impl RowSplit for SidesMut<'_> {
    fn split_at_row(self, row: usize) -> (Self, Self) {
        SidesMut::split_at_row(self, row)
    }
}
