//! The walls: the cover (fixed), the piston (moving), the rod or the axis, and the bore.

use super::{Chamber, PistonEnd};
use crate::solver::axisym::euler::{Conserved, Primitive};
use crate::solver::axisym::muscl::{HI, LO};
use crate::solver::SolverError;

/// Largest fraction of its internal energy a piston-row cell gives up to
/// [`Chamber::close_piston_work`].
pub const MAX_CLOSE_FRACTION: f64 = 0.1;

impl Chamber {
    /// Gas speed into the piston relative to it (m/s), for the wall problem.
    fn speed_into_piston(&self, w: &Primitive, piston_speed: f64) -> f64 {
        match self.piston_end {
            PistonEnd::High => w.u_z - piston_speed,
            PistonEnd::Low => piston_speed - w.u_z,
        }
    }

    /// The wall-problem pressure of each piston-face ring at the given piston speed.
    pub(super) fn piston_ring_pressure(&self, ir: usize, piston_speed: f64) -> f64 {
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

    /// The velocity-Verlet close of a coupling step (second order in time): the piston
    /// force the mechanics held at the step's start pressure is replaced by the mean of
    /// the start and end pressures, so the gas does the matching extra work on the
    /// piston: `Σ ±(p₁ − p₀)·a·work_length` over the rings, with p₀ a ring's frozen
    /// start pressure, p₁ its wall pressure now and `work_length` (m) half the step
    /// times the piston's mean speed over the kick, the sign that of the work the gas
    /// receives (the cushion, whose piston is its low end, gains when the piston moves
    /// +z). The work goes into the piston row's cells in proportion to their internal
    /// energy, so each loses the same fraction when it is taken, at most
    /// `MAX_CLOSE_FRACTION` (a cell by a receding piston in a squeeze film holds
    /// little energy; beyond the bound the work is not taken, never met in the
    /// studies). Then the piston's speed is set to `speed` (m/s, its corrected end
    /// speed) and the primitives recomputed. Returns the energy added (J).
    pub fn close_piston_work(
        &mut self,
        t: f64,
        work_length: f64,
        speed: f64,
    ) -> Result<f64, SolverError> {
        let sign = match self.piston_end {
            PistonEnd::High => -1.0,
            PistonEnd::Low => 1.0,
        };
        let (row, dz, nr) = (self.piston_row(), self.dz(), self.nr);
        let mut work = 0.0;
        let mut internal = 0.0;
        for ir in 0..nr {
            let p1 = self.piston_ring_pressure(ir, self.piston_speed);
            let p0 = self.frozen_piston.get(ir).copied().unwrap_or(p1);
            work += sign * (p1 - p0) * self.ring_area[ir] * work_length;
            let p = self.sides.view().primitive(row * nr + ir).p;
            internal += p / (self.gas.gamma - 1.0) * self.cell_volume(ir, dz);
        }
        let fraction = (work / internal).max(-MAX_CLOSE_FRACTION);
        let mut added = 0.0;
        if fraction.is_finite() {
            for ir in 0..nr {
                let idx = row * nr + ir;
                let p = self.sides.view().primitive(idx).p;
                let gain = fraction * p / (self.gas.gamma - 1.0);
                self.cons[idx][3] += gain;
                added += gain * self.cell_volume(ir, dz);
            }
        }
        self.piston_speed = speed;
        self.refresh::<true>(t)?;
        Ok(added)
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

    /// The ALE flux through the piston face (a wall moving at `piston_velocity`, its
    /// mean speed over the sweep) in ring `ir`, in +z: momentum from the wall problem
    /// at that mean speed (the speed at the sweep's start would leave an error of the
    /// first order in the step on an accelerating piston), energy from the frozen
    /// pressure when `frozen`.
    fn piston_flux(&self, ir: usize, piston_velocity: f64, frozen: bool) -> Conserved {
        let p = self.piston_ring_pressure(ir, piston_velocity);
        let p_work = if frozen { self.frozen_piston[ir] } else { p };
        [0.0, p, 0.0, p_work * piston_velocity]
    }

    /// The flux through the boundary axial face `k` (0 or nz: the cover or the piston)
    /// of every ring into `out`, in +z.
    pub(super) fn boundary_face_fluxes(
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

    /// The wall fluxes of a row into `flux[0]` (the rod, or nothing on the axis) and
    /// `flux[nr]` (the bore), from the states next to them.
    #[inline]
    pub(super) fn radial_wall_fluxes(
        &self,
        inner: &Primitive,
        outer: &Primitive,
        flux: &mut [Conserved],
    ) {
        let nr = self.nr;
        flux[0] = if self.r_faces[0] > 0.0 {
            [0.0, 0.0, self.gas.wall_pressure(inner, -inner.u_r), 0.0]
        } else {
            [0.0; 4]
        };
        flux[nr] = [0.0, 0.0, self.gas.wall_pressure(outer, outer.u_r), 0.0];
    }
}
