//! What a chamber tells: its sizes, cell states, totals, the stable step and frames.

use super::{Chamber, PistonEnd, PORT_MASS_FRACTION};
use crate::solver::axisym::euler::{IdealGas, Primitive};
use crate::solver::chambers::ChamberTotals;
use crate::solver::ChamberField;

impl Chamber {
    /// Chamber name (`drive` or `cushion`).
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Axial length (m).
    pub fn length(&self) -> f64 {
        self.length_at(self.piston_z)
    }

    pub(super) fn length_at(&self, piston_z: f64) -> f64 {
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

    pub(super) fn piston_row(&self) -> usize {
        match self.piston_end {
            PistonEnd::High => self.nz - 1,
            PistonEnd::Low => 0,
        }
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
    pub(super) fn cell_volume(&self, ir: usize, dz: f64) -> f64 {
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

    /// Axial grid speed (m/s) at a fraction `s` ∈ [0, 1] of the length from the low end.
    #[inline]
    pub(super) fn grid_speed(&self, s: f64, piston_velocity: f64) -> f64 {
        match self.piston_end {
            PistonEnd::High => s * piston_velocity,
            PistonEnd::Low => (1.0 - s) * piston_velocity,
        }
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
