//! Ports as sources and sinks (the paper's "method of singularities"): the mass and
//! total enthalpy a valve delivered over a step go into the port's *approach region*:
//! the gas within one opening diameter of the opening ([`APPROACH_REACH`]): the rings it
//! overlaps on the cover (weighted by the overlapped area) and a fixed depth from the
//! cover ([`approach_cells`](super::chamber::Chamber::approach_cells)), so the source is
//! the same body of gas on every grid. (A source one cell deep shrinks
//! to a sheet under refinement and has no grid-converged solution: issue 14,
//! docs/validation-axisymmetric.md.) The orifice law reads the region's mass-mean
//! stagnation state when the gas leaves ([`port_state`](super::chamber::Chamber::port_state)).
//!
//! Momentum: inflow enters as a jet along the chamber axis, directed into the chamber,
//! with the speed `w = ṁ/(ρ_cell A_port)` (A_port the valve's flow area, from its
//! diameter or its ISO 6358 conductance), capped at the cell's sound speed; outflow
//! takes the cell's own momentum per unit mass (it leaves the velocity unchanged). The
//! kinetic energy of the jet is part of the delivered total enthalpy. Outflow takes
//! the same fraction of each region cell's mass, each cell giving its own total
//! enthalpy.

use super::euler::{IdealGas, Primitive};
use crate::case::Valve;
use crate::solver::chambers::GasState;
use std::f64::consts::PI;

/// ISO 6358 reference density (kg/m³) and temperature (K) (docs/model.md).
const ISO_RHO0: f64 = 1.185;
const ISO_T0: f64 = 293.15;

/// How far a port's approach region reaches beyond its opening, in opening diameters
/// ([`PortFootprint::new`]). Measured on `examples/damper-issue-14.json`
/// (docs/validation-axisymmetric.md): with the region only the opening (half its
/// diameter wide and deep) it held a few grams of gas against RV2's 0.6 kg/s, and the
/// explicit orifice law (ṁ ∝ √Δp, held over a step) swung RV2's flow between 0 and
/// three times its mean from one step to the next; the cushion's launch pressure
/// (what sets the gas RV2 traps, and so the peak) then moved by 1.5% with the Courant
/// number at a fixed grid and by ±1.3% with the ring count at a fixed axial cell size,
/// and the peak diverged under refinement at 40 rings. One diameter further (1.5
/// diameters from the opening's centre), where a sink's approach speed `Q/(2πr²)` is a
/// tenth of the opening's, both are gone.
pub const APPROACH_REACH: f64 = 1.0;

/// The approach region's radial edge is soft: the weight of the gas falls linearly from 1
/// to 0 over `(0.5 + APPROACH_REACH) · d ± APPROACH_TAPER · d` from the opening's centre
/// (each ring's share the exact integral of that weight over its cover area), not a
/// step that each grid resolves only to its own ring width. Measured with `catapult
/// converge` on the reference and four dampers (docs/validation-axisymmetric.md,
/// "A soft edge of the approach region"): at 0.25 the reference's peak cushion pressure
/// converges at order 1.06 (0.78 with a step), three dampers meet every convergence
/// target (two with a step), and no exit speed or peak loses its order; at 0.5 two
/// dampers' lowest drive pressure fell below order 1.
pub const APPROACH_TAPER: f64 = 0.25;
const _: () = assert!(APPROACH_TAPER > 0.0, "the weight divides by the taper");

/// Where a port sits on its chamber's cover: the rings it overlaps and their weights.
#[derive(Debug, Clone, PartialEq)]
pub struct PortFootprint {
    /// (ring index, share of the delivery); shares sum to 1.
    rings: Vec<(usize, f64)>,
    /// Flow area of the port (m²), for the inflow jet speed.
    flow_area: f64,
    /// Cover area of the approach region (m²).
    area: f64,
    /// Depth of the port's approach region from the cover (m): `d/2 + APPROACH_REACH · d`.
    depth: f64,
}

impl PortFootprint {
    /// The approach region of the opening of diameter `d` = `diameter` (m) centred at
    /// `port_radius` (m): the gas within [`APPROACH_REACH`] `· d` of the opening, taken
    /// as the rings of `r_faces` over `port_radius ± (d/2 + APPROACH_REACH · d)` (a disc
    /// on the axis; elsewhere an annulus, one circumferential segment of the grid
    /// standing for the whole ring), weighted by their overlapped cover area, and
    /// `d/2 + APPROACH_REACH · d` deep. A region outside the gas falls back to the ring
    /// that holds the clamped radius.
    pub fn new(r_faces: &[f64], port_radius: f64, diameter: f64, flow_area: f64) -> Self {
        let half = (0.5 + APPROACH_REACH) * diameter;
        let taper = APPROACH_TAPER * diameter;
        let (inner, outer) = (r_faces[0], r_faces[r_faces.len() - 1]);
        let lo = (port_radius - half - taper).clamp(inner, outer);
        let hi = (port_radius + half + taper).clamp(inner, outer);
        let mut rings: Vec<(usize, f64)> = (0..r_faces.len() - 1)
            .filter_map(|j| {
                let (a, b) = (r_faces[j].max(lo), r_faces[j + 1].min(hi));
                if b <= a {
                    return None;
                }
                let share = tapered_share(a, b, port_radius, half, taper);
                (share > 0.0).then_some((j, share))
            })
            .collect();
        if rings.is_empty() {
            // Covered whole.
            let r = port_radius.clamp(inner, outer);
            let j = r_faces[1..]
                .iter()
                .position(|&f| r <= f)
                .unwrap_or(r_faces.len() - 2);
            rings.push((j, r_faces[j + 1].powi(2) - r_faces[j].powi(2)));
        }
        let total: f64 = rings.iter().map(|(_, w)| w).sum();
        for (_, w) in &mut rings {
            *w /= total;
        }
        PortFootprint {
            rings,
            flow_area: flow_area.max(f64::MIN_POSITIVE),
            area: PI * total,
            depth: half,
        }
    }

    /// Depth of the approach region (m).
    pub fn depth(&self) -> f64 {
        self.depth
    }

    /// Cover area of the footprint (m²).
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Flow area of the port (m²).
    pub fn flow_area(&self) -> f64 {
        self.flow_area
    }

    /// The footprint of a case valve on a cover with radial faces `r_faces` (m).
    pub fn of_valve(r_faces: &[f64], valve: &Valve, gamma: f64, gas_constant: f64) -> Self {
        let area = valve_flow_area(valve, gamma, gas_constant);
        PortFootprint::new(r_faces, valve.port_radius, diameter_of(area), area)
    }

    /// The rings and shares.
    pub fn rings(&self) -> &[(usize, f64)] {
        &self.rings
    }
}

/// `2 ∫_a^b w(r) r dr` for the weight `w` falling linearly from 1 at `|r − c| = half −
/// taper` to 0 at `half + taper`: Simpson's rule on each piece between the weight's
/// kinks, exact for its piecewise-quadratic integrand.
fn tapered_share(a: f64, b: f64, c: f64, half: f64, taper: f64) -> f64 {
    let w = |r: f64| ((half + taper - (r - c).abs()) / (2.0 * taper)).clamp(0.0, 1.0);
    let mut cuts = vec![a, b];
    for k in [
        c - half - taper,
        c - half + taper,
        c,
        c + half - taper,
        c + half + taper,
    ] {
        if k > a && k < b {
            cuts.push(k);
        }
    }
    cuts.sort_by(f64::total_cmp);
    cuts.windows(2)
        .map(|p| {
            let (x, y) = (p[0], p[1]);
            let m = 0.5 * (x + y);
            (y - x) / 3.0 * (w(x) * x + 4.0 * w(m) * m + w(y) * y)
        })
        .sum()
}

/// The diameter (m) of a circle of `area` (m²).
fn diameter_of(area: f64) -> f64 {
    (4.0 * area / PI).sqrt()
}

/// A valve's opening diameter (m): the circle of its flow area ([`valve_flow_area`]).
pub fn valve_diameter(valve: &Valve, gamma: f64, gas_constant: f64) -> f64 {
    diameter_of(valve_flow_area(valve, gamma, gas_constant))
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

/// The stagnation state of a cell's gas: what an orifice fed by it sees upstream.
/// T₀ = T + |u|²/(2 c_p); p₀ isentropic, `p (T₀/T)^(γ/(γ−1))`, for subsonic gas, and
/// for supersonic gas the pitot pressure behind a normal shock (Rayleigh's formula),
/// since gas that reaches a port faster than sound is brought to rest through a shock.
pub fn stagnation(gas: &IdealGas, w: &Primitive) -> GasState {
    let g = gas.gamma;
    let t = gas.temperature(w);
    let mach2 = (w.u_z * w.u_z + w.u_r * w.u_r) / (g * w.p / w.rho);
    let t0 = t * (1.0 + 0.5 * (g - 1.0) * mach2);
    let p0 = if mach2 <= 1.0 {
        w.p * (t0 / t).powf(g / (g - 1.0))
    } else {
        let a = (0.5 * (g + 1.0) * mach2).powf(g / (g - 1.0));
        let b = ((g + 1.0) / (2.0 * g * mach2 - (g - 1.0))).powf(1.0 / (g - 1.0));
        w.p * a * b
    };
    GasState { p: p0, t: t0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_shares_are_the_soft_edge_weight_over_cover_area() {
        let faces = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06];
        // A 20 mm axis port: the weight is 1 to R − t = 0.025 and falls to 0 at R + t =
        // 0.035 (R = 0.01 + 0.02, t = 0.25 · 0.02): rings 0–3, the cover area of the
        // weighted disc π (R² + t²/3), ring 0 whole.
        let (r, t) = ((0.5 + APPROACH_REACH) * 0.02, APPROACH_TAPER * 0.02);
        assert!((r - 0.03).abs() < 1e-15 && (t - 0.005).abs() < 1e-15);
        let fp = PortFootprint::new(&faces, 0.0, 0.02, 1e-3);
        assert_eq!(fp.rings().len(), 4);
        let total = r * r + t * t / 3.0;
        assert!((fp.area() - PI * total).abs() < 1e-15, "{}", fp.area());
        assert!((fp.rings()[0].1 - 0.01f64.powi(2) / total).abs() < 1e-12);
        assert!((fp.rings().iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((fp.depth() - 0.03).abs() < 1e-15);
        // A 10 mm annular port at c = 0.0275 reaches 0.01–0.045 (R 0.015, t 0.0025):
        // rings 1–4; the weight is symmetric about c and integrates to 2R across, so the
        // cover area is π · 4 c R.
        let fp = PortFootprint::new(&faces, 0.0275, 0.01, 1e-3);
        assert_eq!(
            fp.rings().iter().map(|x| x.0).collect::<Vec<_>>(),
            [1, 2, 3, 4]
        );
        assert!(
            (fp.area() - PI * 4.0 * 0.0275 * 0.015).abs() < 1e-15,
            "{}",
            fp.area()
        );
        // Rings 2 and 3 lie where the weight is 1 (0.0150–0.0400): shares ∝ their areas.
        let whole = |j: usize| (faces[j + 1].powi(2) - faces[j].powi(2)) / (4.0 * 0.0275 * 0.015);
        assert!((fp.rings()[1].1 - whole(2)).abs() < 1e-12);
        assert!((fp.rings()[2].1 - whole(3)).abs() < 1e-12);
        // A port inside a rod falls back to the innermost ring, covered whole.
        let rod = [0.05, 0.06, 0.07];
        let fp = PortFootprint::new(&rod, 0.0, 0.01, 1e-3);
        assert_eq!(fp.rings(), &[(0, 1.0)]);
        assert!((fp.area() - PI * (0.06f64.powi(2) - 0.05f64.powi(2))).abs() < 1e-15);
    }

    /// Textbook values for γ = 1.4 (NACA 1135 tables): p₀/p = 1.18621 and
    /// T₀/T = 1.05 at M = 0.5; behind a normal shock at M = 2 the pitot pressure is
    /// p₀₂/p₁ = 5.6404 (Rayleigh), at M = 1 both forms give 1.89293.
    #[test]
    fn stagnation_state_matches_the_tables() {
        let gas = IdealGas {
            gamma: 1.4,
            gas_constant: 287.05,
        };
        let at = |mach: f64| {
            let w = Primitive {
                rho: 1.2,
                u_z: 0.6 * mach * (1.4f64 * 1e5 / 1.2).sqrt(),
                u_r: 0.8 * mach * (1.4f64 * 1e5 / 1.2).sqrt(),
                p: 1e5,
            };
            (stagnation(&gas, &w), gas.temperature(&w))
        };
        let (s, t) = at(0.5);
        assert!((s.p / 1e5 - 1.18621).abs() < 1e-5, "{}", s.p);
        assert!((s.t / t - 1.05).abs() < 1e-12);
        let (s, _) = at(2.0);
        assert!((s.p / 1e5 - 5.6404).abs() < 1e-4, "{}", s.p);
        let (below, _) = at(1.0 - 1e-9);
        let (above, _) = at(1.0 + 1e-9);
        assert!((below.p / 1e5 - 1.89293).abs() < 1e-5);
        assert!((above.p - below.p).abs() < 1e-3);
    }
}
