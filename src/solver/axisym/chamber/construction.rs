//! A new chamber: its rings, its per-cell tables and its first axial cell count.

use super::{
    Chamber, ChamberGeometry, Scheme, BORE_CELLS_PER_MIN, MIN_AXIAL_CELLS, MIN_AXIAL_FLOOR,
};
use crate::solver::axisym::euler::{IdealGas, Primitive};
use crate::solver::axisym::sides::SideArrays;
use crate::solver::axisym::team::Team;
use crate::solver::SolverError;
use std::f64::consts::PI;
use std::sync::Arc;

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
                .max(MIN_AXIAL_FLOOR),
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
            backup: Vec::new(),
            axial_first: true,
            max_rate: 0.0,
            source_rate: 0.0,
            peak_pressure: 0.0,
            deposits: Vec::new(),
            wall_flux: Vec::new(),
            viscous: Default::default(),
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

    pub(super) fn target_cells(&self, length: f64) -> usize {
        ((length / self.scheme.cell_size).round() as usize).max(self.min_axial)
    }

    pub(super) fn resize(&mut self, nz: usize) {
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
    /// at least [`PARALLEL_MIN_CELLS`](super::PARALLEL_MIN_CELLS) cells (`None`: one
    /// thread). The results do not depend on it.
    pub fn set_team(&mut self, team: Option<Arc<Team>>) {
        self.team = team;
    }
}
