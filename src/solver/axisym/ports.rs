//! Ports as sources and sinks (the paper's "method of singularities"): the mass and
//! total enthalpy a valve delivered over a step go into the cells next to the cover
//! that its opening overlaps, weighted by the overlapped cover area (and spread over
//! the rows within one `cell_size` of the cover when the chamber's cells are short).
//!
//! Momentum: inflow enters as a jet along the chamber axis, directed into the chamber,
//! with the speed `w = ṁ/(ρ_cell A_port)` (A_port the valve's flow area, from its
//! diameter or its ISO 6358 conductance), capped at the cell's sound speed; outflow
//! takes the cell's own momentum per unit mass (it leaves the velocity unchanged). The
//! kinetic energy of the jet is part of the delivered total enthalpy. Outflow takes
//! the same fraction of each footprint cell's mass, each cell giving its own enthalpy.

use super::euler::{Conserved, AXIAL, RADIAL};
use super::grid::Chamber;
use crate::case::Valve;
use crate::solver::chambers::{Delivery, GasState};
use std::f64::consts::PI;

/// ISO 6358 reference density (kg/m³) and temperature (K) (physics.md).
const ISO_RHO0: f64 = 1.185;
const ISO_T0: f64 = 293.15;

/// Where a port sits on its chamber's cover: the rings it overlaps and their weights.
#[derive(Debug, Clone, PartialEq)]
pub struct PortFootprint {
    /// (ring index, share of the delivery); shares sum to 1.
    rings: Vec<(usize, f64)>,
    /// Flow area of the port (m²), for the inflow jet speed.
    flow_area: f64,
}

impl PortFootprint {
    /// The rings of `r_faces` that the opening of diameter `diameter` (m) centred at
    /// `port_radius` (m) overlaps. A port on the axis is a disc; elsewhere the
    /// opening is taken as the annulus `port_radius ± diameter/2` (one circumferential
    /// segment of the grid stands for the whole ring). An opening outside the gas
    /// region falls back to the ring that holds the clamped radius.
    pub fn new(r_faces: &[f64], port_radius: f64, diameter: f64, flow_area: f64) -> Self {
        let (inner, outer) = (r_faces[0], r_faces[r_faces.len() - 1]);
        let lo = (port_radius - 0.5 * diameter).clamp(inner, outer);
        let hi = (port_radius + 0.5 * diameter).clamp(inner, outer);
        let mut rings: Vec<(usize, f64)> = (0..r_faces.len() - 1)
            .filter_map(|j| {
                let (a, b) = (r_faces[j].max(lo), r_faces[j + 1].min(hi));
                (b > a).then_some((j, b * b - a * a))
            })
            .collect();
        if rings.is_empty() {
            let r = port_radius.clamp(inner, outer);
            let j = r_faces[1..]
                .iter()
                .position(|&f| r <= f)
                .unwrap_or(r_faces.len() - 2);
            rings.push((j, 1.0));
        }
        let total: f64 = rings.iter().map(|(_, w)| w).sum();
        for (_, w) in &mut rings {
            *w /= total;
        }
        PortFootprint {
            rings,
            flow_area: flow_area.max(f64::MIN_POSITIVE),
        }
    }

    /// The footprint of a case valve on a chamber.
    pub fn of_valve(chamber: &Chamber, valve: &Valve, gamma: f64, gas_constant: f64) -> Self {
        let area = valve_flow_area(valve, gamma, gas_constant);
        let diameter = (4.0 * area / PI).sqrt();
        PortFootprint::new(chamber.r_faces(), valve.port_radius, diameter, area)
    }

    /// The rings and shares.
    pub fn rings(&self) -> &[(usize, f64)] {
        &self.rings
    }
}

/// A valve's flow area (m²): `πd²/4` for an orifice; for ISO 6358 data the orifice
/// area with the same choked flow (`C ρ₀ √(R T₀/γ) / ((2/(γ+1))^((γ+1)/(2(γ−1))))`).
pub fn valve_flow_area(valve: &Valve, gamma: f64, gas_constant: f64) -> f64 {
    if let Some(d) = valve.diameter {
        return PI * d * d / 4.0;
    }
    let c = valve.sonic_conductance.unwrap_or(0.0);
    let choke = (2.0 / (gamma + 1.0)).powf((gamma + 1.0) / (2.0 * (gamma - 1.0)));
    c * ISO_RHO0 * (gas_constant * ISO_T0 / gamma).sqrt() / choke
}

impl Chamber {
    /// Volume-weighted pressure and temperature of the cells next to the port.
    pub fn port_state(&self, port: &PortFootprint) -> GasState {
        let rows = self.cover_rows();
        let per_row = 1.0 / rows.len() as f64;
        let (mut p, mut t) = (0.0, 0.0);
        for iz in rows {
            for &(ir, share) in &port.rings {
                let w = self.primitive(iz, ir);
                p += per_row * share * w.p;
                t += per_row * share * self.gas().temperature(&w);
            }
        }
        GasState { p, t }
    }

    /// What a port delivered over a step of `dt` (s), cell by cell, appended to `out`
    /// as (flat cell index, conserved × volume: kg, kg·m/s, kg·m/s, J), from the cells'
    /// states now, into the rows next to the cover for cells `dz` (m) long (see
    /// [`Chamber::cover_rows`]). Inflow is shared by cover area; outflow takes the same fraction of
    /// every footprint cell's mass, each with its own enthalpy (scaled so the total is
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
        let rows = self.cover_rows_at(dz);
        let per_row = 1.0 / rows.len() as f64;
        let cells = || {
            rows.clone().flat_map(|iz| {
                port.rings
                    .iter()
                    .map(move |&(ir, share)| (iz, ir, share * per_row))
            })
        };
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
        let enthalpy: f64 = cells()
            .map(|(iz, ir, s)| weight(iz, ir, s) * self.gas().temperature(&self.primitive(iz, ir)))
            .sum();
        let inward = self.inward_from_cover();
        let nr = self.cells_radial();
        out.extend(cells().map(|(iz, ir, s)| {
            let w = self.primitive(iz, ir);
            let part = weight(iz, ir, s) / total_weight;
            let mass = part * delivery.mass;
            let mut delta = [mass, 0.0, 0.0, 0.0];
            if inflow {
                let jet =
                    (delivery.mass / (dt * w.rho * port.flow_area)).min(self.gas().sound_speed(&w));
                delta[AXIAL] = mass * jet * inward;
                delta[3] = part * delivery.energy;
            } else {
                delta[AXIAL] = mass * w.u_z;
                delta[RADIAL] = mass * w.u_r;
                delta[3] =
                    delivery.energy * weight(iz, ir, s) * self.gas().temperature(&w) / enthalpy;
            }
            (iz * nr + ir, delta)
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_shares_are_cover_area_overlaps() {
        let faces = [0.0, 0.01, 0.02, 0.03, 0.04];
        // Axis disc of radius 0.015: rings 0 (area ∝ 1e-4) and 1 (∝ 2.25e-4 − 1e-4).
        let fp = PortFootprint::new(&faces, 0.0, 0.03, 1e-3);
        assert_eq!(fp.rings().len(), 2);
        assert!((fp.rings()[0].1 - 1.0 / 2.25).abs() < 1e-12);
        // A port inside a rod falls back to the innermost ring.
        let rod = [0.05, 0.06, 0.07];
        let fp = PortFootprint::new(&rod, 0.0, 0.02, 1e-3);
        assert_eq!(fp.rings(), &[(0, 1.0)]);
    }
}
