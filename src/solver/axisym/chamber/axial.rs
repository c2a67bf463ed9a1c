//! The axial sweep on the moving grid, with the order-2 reconstruction along z.

use super::batch::with_scratch;
use super::rows::Rows;
use super::{Chamber, Found, Then};
use crate::solver::axisym::euler::{Conserved, AXIAL, LANES};
use crate::solver::axisym::muscl::{predict_axial, predict_axial_x4};
use crate::solver::axisym::sides::{load, SideArrays, SidesMut, SidesRef};
use crate::solver::SolverError;
use std::ops::Range;
use wide::f64x4;

impl Chamber {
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

    /// The axial sweep: the piston moves to `piston_z1` over `dt`, every cell stretches
    /// with the grid, `U₁Δz₁ = U₀Δz₀ − Δt (F₊ − F₋)` (the ring area cancels); then
    /// `then` on the rows.
    pub(super) fn axial_sweep(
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
            this.then_rows(&fused, k0 * nr, dz1, out, &mut sides)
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
}
