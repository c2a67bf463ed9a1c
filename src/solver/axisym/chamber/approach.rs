//! A port's approach region on a chamber (see [`crate::solver::axisym::ports`]): the cells a
//! delivery goes into, the state the port's orifice law sees, and what a step's delivery
//! deposits cell by cell.

use super::Chamber;
use crate::solver::axisym::euler::{Conserved, AXIAL, RADIAL};
use crate::solver::axisym::ports::{stagnation, PortFootprint};
use crate::solver::chambers::{Delivery, GasState};

impl Chamber {
    /// The cells of a port's approach region when the cells are `dz` (m) long, as
    /// (row, ring, share of the region's volume); shares sum to 1. The region is the
    /// footprint's rings and a fixed depth of gas from the cover ([`PortFootprint::depth`],
    /// at most the chamber's length): rows that straddle its end count by the part
    /// inside, so the region is the same body of gas on every grid.
    pub fn approach_cells(&self, port: &PortFootprint, dz: f64) -> Vec<(usize, usize, f64)> {
        let nz = self.cells_axial();
        let depth = port.depth().min(nz as f64 * dz).max(f64::MIN_POSITIVE);
        let rows = ((depth / dz).ceil() as usize).clamp(1, nz);
        let mut cells = Vec::with_capacity(rows * port.rings().len());
        for k in 0..rows {
            let inside = ((depth - k as f64 * dz).min(dz) / depth).max(0.0);
            if inside == 0.0 {
                continue;
            }
            let iz = match self.inward_from_cover() > 0.0 {
                true => k,
                false => nz - 1 - k,
            };
            cells.extend(
                port.rings()
                    .iter()
                    .map(|&(ir, share)| (iz, ir, share * inside)),
            );
        }
        cells
    }

    /// The static and the stagnation state of the gas in a port's approach region
    /// ([`Chamber::approach_cells`]): the static state a volume mean (the pressure a
    /// jet discharges into), the stagnation state a mass mean (what leaves: outflow
    /// takes the same fraction of each cell's mass, each with its own total enthalpy
    /// `c_p T₀`, so the delivered energy `ṁ c_p T₀` is exactly what the cells give).
    pub fn port_states(&self, port: &PortFootprint) -> (GasState, GasState) {
        let (mut fixed, mut total, mut mass) = (GasState::default(), GasState::default(), 0.0);
        for (iz, ir, weight) in self.approach_cells(port, self.dz()) {
            let w = self.primitive(iz, ir);
            let s0 = stagnation(self.gas(), &w);
            fixed.p += weight * w.p;
            fixed.t += weight * self.gas().temperature(&w);
            let m = weight * w.rho;
            total.p += m * s0.p;
            total.t += m * s0.t;
            mass += m;
        }
        total.p /= mass;
        total.t /= mass;
        (fixed, total)
    }

    /// The chamber-side state a port's orifice law sees, for an orifice to a space at
    /// `outside` (Pa): an orifice law relates the *upstream stagnation* state to the
    /// downstream pressure, so when the gas over the footprint leaves (its stagnation
    /// pressure above `outside`) the port sees that stagnation state; gas that has
    /// already sped up toward the sink in the cells next to the port has not lost the
    /// pressure it will leave with. Otherwise (inflow, the chamber downstream) it sees
    /// the static state the jet discharges into. The supply (check valve: inflow
    /// only) passes `f64::INFINITY`.
    pub fn port_state(&self, port: &PortFootprint, outside: f64) -> GasState {
        let (fixed, total) = self.port_states(port);
        if total.p > outside {
            total
        } else {
            fixed
        }
    }

    /// What a port delivered over a step of `dt` (s), cell by cell, appended to `out`
    /// as (flat cell index, conserved × volume: kg, kg·m/s, kg·m/s, J), from the cells'
    /// states now, into the port's approach region for cells `dz` (m) long (see
    /// [`Chamber::approach_cells`]). Inflow is shared by volume; outflow takes the same
    /// fraction of every cell's mass, each with its own enthalpy (scaled so the total is
    /// the delivered energy exactly), so a cold cell is never drained of more energy
    /// than it holds. The sweep that follows adds them (`Then`).
    pub fn port_deposits(
        &self,
        port: &PortFootprint,
        delivery: &Delivery,
        dt: f64,
        dz: f64,
        out: &mut Vec<(usize, Conserved)>,
    ) {
        if delivery.mass == 0.0 && delivery.energy == 0.0 {
            return;
        }
        let region = self.approach_cells(port, dz);
        let cells = || region.iter().copied();
        let inflow = delivery.mass > 0.0;
        // Mass weights: cover area for inflow, cell mass for outflow.
        let weight = |iz: usize, ir: usize, share: f64| {
            if inflow {
                share
            } else {
                share * self.primitive(iz, ir).rho
            }
        };
        let total_weight: f64 = cells().map(|(iz, ir, s)| weight(iz, ir, s)).sum();
        // Outflow: each cell gives its own total enthalpy c_p T₀ (its kinetic energy leaves
        // with the momentum it gives).
        let t0 = |iz: usize, ir: usize| stagnation(self.gas(), &self.primitive(iz, ir)).t;
        let enthalpy: f64 = cells()
            .map(|(iz, ir, s)| weight(iz, ir, s) * t0(iz, ir))
            .sum();
        let inward = self.inward_from_cover();
        let nr = self.cells_radial();
        out.extend(cells().map(|(iz, ir, s)| {
            let w = self.primitive(iz, ir);
            let part = weight(iz, ir, s) / total_weight;
            let mass = part * delivery.mass;
            let mut delta = [mass, 0.0, 0.0, 0.0];
            if inflow {
                let jet = (delivery.mass / (dt * w.rho * port.flow_area()))
                    .min(self.gas().sound_speed(&w));
                delta[AXIAL] = mass * jet * inward;
                delta[3] = part * delivery.energy;
            } else {
                delta[AXIAL] = mass * w.u_z;
                delta[RADIAL] = mass * w.u_r;
                delta[3] = delivery.energy * weight(iz, ir, s) * t0(iz, ir) / enthalpy;
            }
            (iz * nr + ir, delta)
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ChamberGeometry, PistonEnd, Scheme};
    use super::*;
    use crate::solver::axisym::euler::{IdealGas, Primitive};

    /// The approach region is the same body of gas on every grid: 1.5 port
    /// diameters deep, rows straddling its end counted by the part inside, shares
    /// summing to 1, at the cover of either chamber.
    #[test]
    fn approach_region_has_a_fixed_depth() {
        let gas = IdealGas {
            gamma: 1.4,
            gas_constant: 287.05,
        };
        let rest = Primitive {
            rho: 1.2,
            u_z: 0.0,
            u_r: 0.0,
            p: 1e5,
        };
        for (end, cover_z) in [(PistonEnd::High, 0.0), (PistonEnd::Low, 0.5)] {
            for cell_size in [0.04, 0.02, 0.01, 0.005] {
                let geometry = ChamberGeometry {
                    name: "test",
                    inner_radius: 0.0,
                    outer_radius: 0.16,
                    cells_radial: 8,
                    cover_z,
                    piston_end: end,
                };
                let piston = if end == PistonEnd::High { 0.4 } else { 0.1 };
                let scheme = Scheme {
                    order: 1,
                    cell_size,
                    eddy_viscosity: 0.0,
                };
                let chamber = Chamber::new(gas, scheme, &geometry, piston, rest).expect("chamber");
                let fp = PortFootprint::new(chamber.r_faces(), 0.0, 0.02, 1e-3);
                let dz = chamber.dz();
                let cells = chamber.approach_cells(&fp, dz);
                let total: f64 = cells.iter().map(|c| c.2).sum();
                assert!((total - 1.0).abs() < 1e-12);
                // Depth: Σ share × (distance of the row's middle part from the cover)
                // integrates to depth/2 for a uniform slab.
                let cover = chamber.cover_row() as f64;
                let mean_depth: f64 = cells
                    .iter()
                    .map(|&(iz, ir, w)| {
                        let k = (iz as f64 - cover).abs();
                        let share: f64 = fp.rings().iter().find(|r| r.0 == ir).map_or(0.0, |r| r.1);
                        let inside = (w / share) * 0.03 / dz; // part of the row inside, 0..1 (depth 0.03)
                        w * (k + 0.5 * inside) * dz
                    })
                    .sum();
                assert!(
                    (mean_depth - 0.015).abs() < 1e-12,
                    "{cell_size}: {mean_depth}"
                );
            }
        }
    }
}
