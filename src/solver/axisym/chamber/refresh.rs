//! After a sweep: the ports' deposits into the rows, then the primitives (and the
//! Riemann sides), the signal rates and the peak pressure, failing on a non-physical cell.

use super::{Chamber, Found, Refresh, Then};
use crate::solver::axisym::euler::{Conserved, IdealGas, NonPhysicalCell, LANES};
use crate::solver::axisym::muscl::PrimLanes;
use crate::solver::axisym::sides::{load, SidesMut};
use crate::solver::SolverError;
use wide::f64x4;

impl Chamber {
    /// Deposit `then`'s deliveries that fall in the rows from flat cell `first`
    /// (`cons`, `sides` from there; cell length `dz`, m), then refresh the rows as
    /// `then` says. Returns the largest port source rate, and when refreshed fully the
    /// rows' largest signal rate and pressure.
    pub(super) fn then_rows(
        &self,
        then: &Then,
        first: usize,
        dz: f64,
        cons: &mut [Conserved],
        sides: &mut SidesMut,
    ) -> Result<Found, SolverError> {
        let dt = then.dt;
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
            let cells = RowCells { first, cons, sides };
            (found.rate, found.peak) = self.refresh_rows(r, cells, 1.0 / dz)?;
        }
        Ok(found)
    }

    /// Recompute primitives (and the Riemann sides); when `FULL`, also the CFL rate
    /// and the peak pressure. Fails on the first non-physical cell, naming it.
    pub(super) fn refresh<const FULL: bool>(&mut self, t: f64) -> Result<(), SolverError> {
        self.refresh_with(Refresh {
            t,
            full: FULL,
            piston_speed: self.piston_speed,
        })
        .map(|_| ())
    }

    /// [`Chamber::refresh`] as `r` says (the grid speeds from `r.piston_speed`).
    pub(super) fn refresh_with(&mut self, r: Refresh) -> Result<Found, SolverError> {
        let nr = self.nr;
        let inv_dz = 1.0 / self.dz();
        let mut sides = std::mem::take(&mut self.sides);
        let this = &*self;
        let found = this.over_rows((), sides.view_mut(nr), |rows, (), mut sides| {
            let (first, end) = (rows.start * nr, rows.end * nr);
            let cons = &this.cons[first..end];
            let cells = RowCells {
                first,
                cons,
                sides: &mut sides,
            };
            let (rate, peak) = this.refresh_rows(r, cells, inv_dz)?;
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
        cells: RowCells,
        inv_dz: f64,
    ) -> Result<(f64, f64), SolverError> {
        if r.full {
            self.refresh_cells::<true>(r.t, r.piston_speed, cells, inv_dz)
        } else {
            self.refresh_cells::<false>(r.t, r.piston_speed, cells, inv_dz)
        }
    }

    /// [`Chamber::refresh`] of `cells` (whole rows): their conserved states into their
    /// sides, [`LANES`]
    /// cells at a time across the rows. When `FULL`, returns their largest signal rate
    /// ([`IdealGas::signal_rate`], with the grid speeds of `piston_speed`, m/s, and the
    /// axial cell length `1/inv_dz`) and pressure (zeros otherwise).
    fn refresh_cells<const FULL: bool>(
        &self,
        t: f64,
        piston_speed: f64,
        cells: RowCells,
        inv_dz: f64,
    ) -> Result<(f64, f64), SolverError> {
        let RowCells { first, cons, sides } = cells;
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
}

/// Whole rows of a chamber's cells from flat cell `first`: their conserved states and
/// their sides (both from `first`).
struct RowCells<'r, 's> {
    first: usize,
    cons: &'r [Conserved],
    sides: &'r mut SidesMut<'s>,
}
