//! One chamber's (r, z) grid: fixed radial faces, axial faces moving linearly between
//! the fixed cover and the moving piston (every cell stretches uniformly, so the
//! geometric conservation law holds by construction), the unsplit Godunov update, and
//! the conservative remap onto a new axial cell count when the cells get too long or
//! too short.

use super::euler::{Conserved, IdealGas, Primitive, RiemannSide, AXIAL, RADIAL};
use super::muscl::{predict_cell, CellGeometry, FaceStates, R_HI, R_LO, Z_HI, Z_LO};
use crate::solver::chambers::ChamberTotals;
use crate::solver::{ChamberField, SolverError};
use std::f64::consts::PI;

/// Which axial end of a chamber is the piston.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PistonEnd {
    /// The piston is the high-z end (the drive chamber: cover … piston).
    High,
    /// The piston is the low-z end (the cushion chamber: piston … cover).
    Low,
}

/// Fewest axial cells a chamber keeps, however short it gets.
pub const MIN_AXIAL_CELLS: usize = 4;

/// Settings of the scheme.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scheme {
    /// Spatial order, 1 or 2.
    pub order: u8,
    /// Target axial cell length (m); the grid is remapped when cells leave
    /// [0.5, 2] × this.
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
    nr: usize,
    nz: usize,
    cover_z: f64,
    piston_z: f64,
    /// Piston speed at the last step's end (m/s).
    piston_speed: f64,
    /// Conserved state per cell, z-major (iz · nr + ir).
    cons: Vec<Conserved>,
    /// Primitive state per cell, consistent with `cons` between steps.
    prim: Vec<Primitive>,
    /// First order: each cell's Riemann-problem side, consistent with `prim`.
    sides: Vec<RiemannSide>,
    /// Per-cell accumulator of the step's change of conserved × volume.
    change: Vec<Conserved>,
    /// Second order: face states and half-step pressure per cell.
    faces: Vec<FaceStates>,
    half_pressure: Vec<f64>,
    /// Largest CFL rate (1/s) of the current state.
    max_rate: f64,
    /// Largest relative mass change rate a port gave a cell in the last step (1/s).
    source_rate: f64,
    /// Largest cell pressure of the current state (Pa).
    peak_pressure: f64,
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
        let mut chamber = Chamber {
            name: geometry.name,
            gas,
            scheme,
            piston_end: geometry.piston_end,
            r_faces,
            ring_area,
            ring_centroid,
            nr,
            nz: 0,
            cover_z: geometry.cover_z,
            piston_z,
            piston_speed: 0.0,
            cons: Vec::new(),
            prim: Vec::new(),
            sides: Vec::new(),
            change: Vec::new(),
            faces: Vec::new(),
            half_pressure: Vec::new(),
            max_rate: 0.0,
            source_rate: 0.0,
            peak_pressure: 0.0,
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
        chamber.refresh(0.0)?;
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
        self.refresh(0.0)
    }

    fn target_cells(&self, length: f64) -> usize {
        ((length / self.scheme.cell_size).round() as usize).max(MIN_AXIAL_CELLS)
    }

    fn resize(&mut self, nz: usize) {
        self.nz = nz;
        let n = nz * self.nr;
        self.cons.resize(n, [0.0; 4]);
        self.prim.resize(n, Primitive::default());
        self.change.resize(n, [0.0; 4]);
        if self.scheme.order >= 2 {
            self.faces.resize(n, [Primitive::default(); 4]);
            self.half_pressure.resize(n, 0.0);
        } else {
            self.sides.resize(n, RiemannSide::default());
        }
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
        self.prim[iz * self.nr + ir]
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
        let w = &self.prim[self.piston_row() * self.nr + ir];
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

    /// Largest stable step (s) for the given Courant number.
    pub fn max_dt(&self, cfl: f64) -> f64 {
        let collapse = 0.25 * self.length() / self.piston_speed.abs().max(1e-300);
        // A port may take or add at most a fifth of a cell's mass per step.
        let source = 0.2 / self.source_rate.max(1e-300);
        (cfl / self.max_rate).min(collapse).min(source)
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
        let (mut pv, mut v, mut mt, mut m) = (0.0, 0.0, 0.0, 0.0);
        for (i, w) in self.prim.iter().enumerate() {
            let vol = self.ring_area[i % self.nr];
            pv += w.p * vol;
            v += vol;
            mt += w.rho * vol * self.gas.temperature(w);
            m += w.rho * vol;
        }
        (pv / v, mt / m)
    }

    /// Add `delta` (conserved × volume: kg, kg·m/s, kg·m/s, J) over `dt` (s) to cell
    /// (iz, ir). The caller must call [`Chamber::finish`] afterwards.
    pub fn deposit(&mut self, iz: usize, ir: usize, delta: &Conserved, dt: f64) {
        let v = self.cell_volume(ir, self.dz());
        let u = &mut self.cons[iz * self.nr + ir];
        self.source_rate = self.source_rate.max((delta[0] / (u[0] * v * dt)).abs());
        for k in 0..4 {
            u[k] += delta[k] / v;
        }
    }

    /// The cell rows next to the cover that a port's source fills: those within one
    /// `cell_size` of the cover (at least one), so a chamber squeezed into short cells
    /// still spreads a port's flow over the same gas depth.
    pub fn cover_rows(&self) -> std::ops::Range<usize> {
        let rows = ((self.scheme.cell_size / self.dz()).round() as usize).clamp(1, self.nz);
        match self.piston_end {
            PistonEnd::High => 0..rows,
            PistonEnd::Low => self.nz - rows..self.nz,
        }
    }

    /// Move the piston to `piston_z1` over `dt` (s) and update every cell by the
    /// finite-volume balance (no ports). `piston_speed0` (m/s) is the piston's speed at
    /// the step's start: the piston-face wall problem uses it with the start state, so
    /// the work the gas does equals what the mechanics integrates from
    /// [`Chamber::piston_face_pressure`]. Call [`Chamber::finish`] after any deposits.
    pub fn transport(
        &mut self,
        t: f64,
        dt: f64,
        piston_z1: f64,
        piston_speed0: f64,
    ) -> Result<(), SolverError> {
        let length0 = self.length();
        let length1 = self.length_at(piston_z1);
        if length1.is_nan() || length1 <= 0.0 {
            return Err(SolverError::NonPhysical {
                t,
                location: format!("{} chamber", self.name),
                detail: format!("the piston reached the cover (length {length1:.3e} m)"),
            });
        }
        self.piston_speed = piston_speed0;
        self.source_rate = 0.0;
        let nz = self.nz as f64;
        let (dz0, dz1) = (length0 / nz, length1 / nz);
        let dz_mid = 0.5 * (dz0 + dz1);
        let piston_velocity = (piston_z1 - self.piston_z) / dt;
        if self.scheme.order >= 2 {
            self.reconstruct(dt, dz0, piston_velocity);
        }
        self.change.fill([0.0; 4]);
        self.axial_fluxes(dt, piston_velocity);
        self.radial_fluxes(dt, dz_mid);
        let nr = self.nr;
        for (row, changes) in self
            .cons
            .chunks_exact_mut(nr)
            .zip(self.change.chunks_exact(nr))
        {
            for ((u, d), &area) in row.iter_mut().zip(changes).zip(&self.ring_area) {
                let (v0, inv_v1) = (area * dz0, 1.0 / (area * dz1));
                for k in 0..4 {
                    u[k] = (u[k] * v0 + d[k]) * inv_v1;
                }
            }
        }
        self.piston_z = piston_z1;
        Ok(())
    }

    /// Finish a step at time `t_end` (s): record the piston speed, remap if the cells
    /// left their size band, and recompute the primitives (failing on a non-physical
    /// cell).
    pub fn finish(&mut self, t_end: f64, piston_speed: f64) -> Result<(), SolverError> {
        self.piston_speed = piston_speed;
        self.remap_if_needed();
        self.refresh(t_end)
    }

    /// Axial grid speed (m/s) at a fraction `s` ∈ [0, 1] of the length from the low end.
    fn grid_speed(&self, s: f64, piston_velocity: f64) -> f64 {
        match self.piston_end {
            PistonEnd::High => s * piston_velocity,
            PistonEnd::Low => (1.0 - s) * piston_velocity,
        }
    }

    /// The Riemann-problem side cell `idx` presents at face `slot`.
    #[inline]
    fn face_side(&self, idx: usize, slot: usize) -> RiemannSide {
        if self.scheme.order >= 2 {
            self.gas.riemann_side(&self.faces[idx][slot])
        } else {
            self.sides[idx]
        }
    }

    fn face_state(&self, idx: usize, slot: usize) -> &Primitive {
        if self.scheme.order >= 2 {
            &self.faces[idx][slot]
        } else {
            &self.prim[idx]
        }
    }

    fn axial_fluxes(&mut self, dt: f64, piston_velocity: f64) {
        let (nr, nz) = (self.nr, self.nz);
        for k in 1..nz {
            let w = self.grid_speed(k as f64 / nz as f64, piston_velocity);
            for ir in 0..nr {
                let (lo, hi) = ((k - 1) * nr + ir, k * nr + ir);
                let f = self.gas.hllc_flux_sides(
                    &self.face_side(lo, Z_HI),
                    &self.face_side(hi, Z_LO),
                    AXIAL,
                    w,
                );
                let a = self.ring_area[ir] * dt;
                transfer(&mut self.change, lo, hi, &f, a);
            }
        }
        // The cover (fixed wall) and the piston (moving wall).
        let cover_row = self.cover_row();
        let piston_row = self.piston_row();
        let cover_sign = self.inward_from_cover();
        for ir in 0..nr {
            let a = self.ring_area[ir] * dt;
            let idx = cover_row * nr + ir;
            let slot = if cover_sign > 0.0 { Z_LO } else { Z_HI };
            let w = self.face_state(idx, slot);
            let p_cover = self.gas.wall_pressure(w, -cover_sign * w.u_z);
            self.change[idx][AXIAL] += cover_sign * p_cover * a;

            let idx = piston_row * nr + ir;
            let p_piston = self.piston_ring_pressure(ir, self.piston_speed);
            // The piston pushes the gas toward the cover side: −inward of the cover.
            self.change[idx][AXIAL] -= cover_sign * p_piston * a;
            self.change[idx][3] -= cover_sign * p_piston * piston_velocity * a;
        }
    }

    fn radial_fluxes(&mut self, dt: f64, dz_mid: f64) {
        let nr = self.nr;
        let side_area = 2.0 * PI * dz_mid * dt;
        for iz in 0..self.nz {
            let row = iz * nr;
            for j in 1..nr {
                let (lo, hi) = (row + j - 1, row + j);
                let f = self.gas.hllc_flux_sides(
                    &self.face_side(lo, R_HI),
                    &self.face_side(hi, R_LO),
                    RADIAL,
                    0.0,
                );
                let a = self.r_faces[j] * side_area;
                transfer(&mut self.change, lo, hi, &f, a);
            }
            let inner = self.r_faces[0];
            if inner > 0.0 {
                let w = self.face_state(row, R_LO);
                let p = self.gas.wall_pressure(w, -w.u_r);
                self.change[row][RADIAL] += p * inner * side_area;
            }
            let last = row + nr - 1;
            let w = self.face_state(last, R_HI);
            let p = self.gas.wall_pressure(w, w.u_r);
            self.change[last][RADIAL] -= p * self.r_faces[nr] * side_area;
            // The geometric source p·∂A/∂r: balances the pressure part of the radial
            // fluxes exactly for a uniform state.
            for j in 0..nr {
                let p = if self.scheme.order >= 2 {
                    self.half_pressure[row + j]
                } else {
                    self.prim[row + j].p
                };
                self.change[row + j][RADIAL] +=
                    p * (self.r_faces[j + 1] - self.r_faces[j]) * side_area;
            }
        }
    }

    fn reconstruct(&mut self, dt: f64, dz: f64, piston_velocity: f64) {
        let (nr, nz) = (self.nr, self.nz);
        for iz in 0..nz {
            let grid_speed = self.grid_speed((iz as f64 + 0.5) / nz as f64, piston_velocity);
            for ir in 0..nr {
                let idx = iz * nr + ir;
                let centre = &self.prim[idx];
                let zn = (
                    (iz > 0).then(|| &self.prim[idx - nr]),
                    (iz + 1 < nz).then(|| &self.prim[idx + nr]),
                );
                let rn = (
                    (ir > 0).then(|| &self.prim[idx - 1]),
                    (ir + 1 < nr).then(|| &self.prim[idx + 1]),
                );
                let geom = CellGeometry {
                    dz,
                    dr: self.r_faces[ir + 1] - self.r_faces[ir],
                    r_c: self.ring_centroid[ir],
                    grid_speed,
                };
                let (faces, p) = predict_cell(&self.gas, centre, zn, rn, &geom, 0.5 * dt)
                    .unwrap_or(([*centre; 4], centre.p));
                self.faces[idx] = faces;
                self.half_pressure[idx] = p;
            }
        }
    }

    /// Recompute primitives, the CFL rate and the peak pressure; fail on the first
    /// non-physical cell, naming it.
    fn refresh(&mut self, t: f64) -> Result<(), SolverError> {
        let (nr, nz) = (self.nr, self.nz);
        let dz = self.dz();
        let mut max_rate: f64 = 0.0;
        let mut peak: f64 = 0.0;
        let order1 = self.scheme.order < 2;
        for iz in 0..nz {
            let grid_speed = self.grid_speed((iz as f64 + 0.5) / nz as f64, self.piston_speed);
            for ir in 0..nr {
                let idx = iz * nr + ir;
                let w = self.gas.try_to_primitive(&self.cons[idx]).map_err(|e| {
                    SolverError::NonPhysical {
                        t,
                        location: format!("{} cell ({iz}, {ir})", self.name),
                        detail: format!(
                            "{e} (chamber {:.4e} m long in {nz} × {nr} cells, piston at {:.6} m moving {:.4} m/s)",
                            self.length(),
                            self.piston_z,
                            self.piston_speed
                        ),
                    }
                })?;
                let dr = self.r_faces[ir + 1] - self.r_faces[ir];
                max_rate = max_rate.max(self.gas.signal_rate(&w, grid_speed, dz, dr));
                peak = peak.max(w.p);
                self.prim[idx] = w;
                if order1 {
                    self.sides[idx] = self.gas.riemann_side(&w);
                }
            }
        }
        self.max_rate = max_rate;
        self.peak_pressure = peak;
        Ok(())
    }

    fn remap_if_needed(&mut self) {
        let length = self.length();
        let ratio = length / self.nz as f64 / self.scheme.cell_size;
        if (0.5..=2.0).contains(&ratio) {
            return;
        }
        let target = self.target_cells(length);
        if target != self.nz {
            self.remap(target);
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
        let n = self.prim.len();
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
        for w in &self.prim {
            field.p.push(w.p);
            field.rho.push(w.rho);
            field.temperature.push(self.gas.temperature(w));
            field.u_r.push(w.u_r);
            field.u_z.push(w.u_z);
        }
        field
    }
}

/// Move `flux × area_dt` out of cell `lo` and into cell `hi`.
fn transfer(change: &mut [Conserved], lo: usize, hi: usize, flux: &Conserved, area_dt: f64) {
    for (c, f) in flux.iter().enumerate() {
        change[lo][c] -= f * area_dt;
        change[hi][c] += f * area_dt;
    }
}
