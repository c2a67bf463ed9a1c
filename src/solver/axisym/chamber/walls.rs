//! The walls: the cover (fixed), the piston (moving), the rod or the axis, and the bore.

use super::{Chamber, PistonEnd};
use crate::solver::axisym::euler::{Conserved, Primitive};
use crate::solver::axisym::muscl::{HI, LO};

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
