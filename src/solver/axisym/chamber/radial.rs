//! The radial sweep on the fixed rings, with the geometric source and the order-2
//! prediction along r.

use super::batch::{batch_side_fluxes, with_scratch};
use super::rows::Rows;
use super::{Chamber, Found, Then};
use crate::solver::axisym::euler::{Conserved, LANES, RADIAL};
use crate::solver::axisym::muscl::{predict_radial, predict_radial_x4};
use crate::solver::axisym::sides::{load, SidesMut};
use crate::solver::SolverError;
use std::ops::Range;
use wide::f64x4;

impl Chamber {
    /// The radial sweep on the fixed radial faces, with the geometric source `p ∂A/∂r`:
    /// `U₁ = U₀ − Δt·2/(r₊² − r₋²)·(r₊F₊ − r₋F₋ − p (r₊ − r₋) ê_r)` (the axial cell
    /// length cancels); then `then` on the rows. Each row needs only its own cells, so
    /// the prediction (order 2), the update and `then` are one pass.
    pub(super) fn radial_sweep(&mut self, dt: f64, then: &Then) -> Result<Found, SolverError> {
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
                let out = RadialFaces {
                    lo: &mut lo,
                    hi: &mut hi,
                    pressures,
                };
                this.predict_radial_rows(dt, first, &sides, out);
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
            this.then_rows(then, first, dz, out, &mut sides)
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

    /// Order 2, radial sweep: the face states (MUSCL–Hancock, see `muscl.rs`) of the
    /// rows from flat cell `first` (`sides` and `out` from there) into `out`: four cells
    /// at a time along the rings (the rings next to the walls get no slope), the first
    /// and the last few one by one.
    fn predict_radial_rows(&self, dt: f64, first: usize, sides: &SidesMut, out: RadialFaces) {
        let RadialFaces { lo, hi, pressures } = out;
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
}

/// Where the order-2 radial prediction of some rows goes: each cell's low and high face
/// states and its half-step pressure.
struct RadialFaces<'r, 's> {
    lo: &'r mut SidesMut<'s>,
    hi: &'r mut SidesMut<'s>,
    pressures: &'r mut [f64],
}
