//! Each chamber's eddy viscosity (m²/s): the case's `solver.eddy_viscosity` when set,
//! otherwise a round jet's from the chamber's largest port.
//!
//! In a self-similar round jet the turbulent viscosity is ν_T ≈ 0.028 U₀ r½, and the
//! centreline speed U₀ and the half-width r½ grow and fall so that U₀ r½ = B S U_J d
//! stays constant along it (B ≈ 5.8, S ≈ 0.094; Pope, *Turbulent Flows*, 2000, §5.1–5.2).
//! A chamber's jets are choked ports, U_J the critical speed a* = √(2γRT/(γ+1)) at the
//! atmosphere's temperature and d the opening's diameter, so
//! ν = 0.028 · 5.8 · 0.094 · a* · d ≈ 0.0153 a* d: 0.24 m²/s in the reference case's
//! drive (the 50 mm supply) and 0.29 m²/s in its cushion (the 60 mm RV2).

use super::ports::valve_diameter;
use crate::case::{Case, Valve};
use crate::solver::EddyViscosity;

/// ν_T / (a* d) of a round jet: 0.028 · 5.8 · 0.094 (Pope 2000, §5.2).
pub const JET_EDDY_COEFFICIENT: f64 = 0.028 * 5.8 * 0.094;

/// The drive's and the cushion's eddy viscosities of `case` (m²/s).
pub fn eddy_viscosities(case: &Case) -> EddyViscosity {
    if let Some(nu) = case.solver.eddy_viscosity {
        return EddyViscosity {
            drive: nu,
            cushion: nu,
        };
    }
    let g = &case.gas;
    let critical_speed =
        (2.0 * g.gamma * g.gas_constant * case.environment.temperature / (g.gamma + 1.0)).sqrt();
    let jet = |valves: &[&Valve]| {
        let d = valves
            .iter()
            .map(|v| valve_diameter(v, g.gamma, g.gas_constant))
            .fold(0.0, f64::max);
        JET_EDDY_COEFFICIENT * critical_speed * d
    };
    let v = &case.valves;
    // The supply and RV1 are on the drive's cover, RV2 on the cushion's.
    EddyViscosity {
        drive: jet(&[&v.supply, &v.rv1]),
        cushion: jet(&[&v.rv2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_case_takes_a_round_jets_viscosity_from_its_largest_ports() {
        let case = Case::reference();
        let EddyViscosity { drive, cushion } = eddy_viscosities(&case);
        // a* at 293.15 K in air: √(2 · 1.4 · 287.05 · 293.15 / 2.4) = 313.3 m/s.
        let a = (2.0 * 1.4 * 287.05 * 293.15 / 2.4_f64).sqrt();
        assert!((a - 313.3).abs() < 0.1);
        assert!(
            (drive - 0.0152656 * a * 0.05).abs() < 1e-5 * drive,
            "{drive}"
        );
        assert!(
            (cushion - 0.0152656 * a * 0.06).abs() < 1e-5 * cushion,
            "{cushion}"
        );
        let mut inviscid = case.clone();
        inviscid.solver.eddy_viscosity = Some(0.0);
        assert_eq!(
            eddy_viscosities(&inviscid),
            EddyViscosity {
                drive: 0.0,
                cushion: 0.0
            }
        );
    }
}
