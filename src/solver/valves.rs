//! Valves: orifice mass flow (Saint-Venant–Wantzel nozzle or ISO 6358) and the actuator
//! (command delay, constant-rate stroke). Shared by both gas models.

use crate::case::{Gas, Valve};

/// Above this pressure ratio the flow is linearised to zero at r = 1 (a laminar zone), so
/// dṁ/dr stays finite and the integrator does not chatter as two volumes equalise.
pub const LAMINAR_RATIO: f64 = 0.999;

/// ISO 6358 reference density (kg/m³) and temperature (K).
pub const ISO_RHO0: f64 = 1.185;
pub const ISO_T0: f64 = 293.15;

/// Properties of the ideal gas, derived once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasProps {
    /// γ (–).
    pub gamma: f64,
    /// R (J/(kg·K)).
    pub r: f64,
    /// c_v = R/(γ−1) (J/(kg·K)).
    pub cv: f64,
    /// c_p = γR/(γ−1) (J/(kg·K)).
    pub cp: f64,
    /// Critical pressure ratio r* = (2/(γ+1))^(γ/(γ−1)).
    pub critical_ratio: f64,
    /// sqrt(2γ/((γ−1)R)).
    nozzle_coef: f64,
    /// ψ(r*): the nozzle's choked flow function, constant below the critical ratio.
    psi_critical: f64,
    /// ψ at the laminar-zone edge [`LAMINAR_RATIO`].
    psi_laminar: f64,
}

impl GasProps {
    pub fn new(gas: &Gas) -> GasProps {
        let g = gas.gamma;
        let r = gas.gas_constant;
        let critical_ratio = (2.0 / (g + 1.0)).powf(g / (g - 1.0));
        GasProps {
            gamma: g,
            r,
            cv: r / (g - 1.0),
            cp: g * r / (g - 1.0),
            critical_ratio,
            nozzle_coef: (2.0 * g / ((g - 1.0) * r)).sqrt(),
            psi_critical: psi_at(g, critical_ratio),
            psi_laminar: psi_at(g, LAMINAR_RATIO.max(critical_ratio)),
        }
    }

    /// ψ(max(r, r*)): the choked value and the laminar edge are precomputed, so only a
    /// subsonic ratio strictly inside (r*, 1) costs its power r^(1/γ), from `power`
    /// (a [`Power`] of exponent 1/γ) when given, else from one `powf`.
    #[inline]
    fn psi(&self, ratio: f64, power: Option<&Power>) -> f64 {
        if ratio <= self.critical_ratio {
            self.psi_critical
        } else {
            let s = power.map_or_else(|| ratio.powf(1.0 / self.gamma), |p| p.pow(ratio));
            psi_from(ratio, s)
        }
    }
}

/// Terms of [`Power`]'s binomial series (its evaluation is written out for eight).
const POWER_TERMS: usize = 8;
/// How far (relative) [`Power`] takes an argument from its last exact power.
const POWER_RADIUS: f64 = 1e-2;

/// x^a for a fixed exponent a and x > 0, without `powf` while x stays within 1% of the
/// last argument it computed exactly: x^a = x₀^a (1 + d)^a with d = x/x₀ − 1, the
/// binomial series to d⁸ (truncation below C(a, 9)·1e-18, far under an ulp; the result
/// is within a few ulp of `powf`). A right-hand side evaluates its valves' ratios and
/// the receiver's mass at nearby states, so most of its powers come from the series.
#[derive(Debug, Clone)]
pub struct Power {
    exponent: f64,
    /// C(a, k) for k = 1..=POWER_TERMS.
    coefficients: [f64; POWER_TERMS],
    /// (1/x₀, x₀^a) of the last exact power x₀ (NaN before the first).
    last: std::cell::Cell<(f64, f64)>,
}

impl Power {
    pub fn new(exponent: f64) -> Power {
        let mut coefficients = [0.0; POWER_TERMS];
        let mut c = 1.0;
        for (k, slot) in coefficients.iter_mut().enumerate() {
            c *= (exponent - k as f64) / (k + 1) as f64;
            *slot = c;
        }
        Power {
            exponent,
            coefficients,
            last: std::cell::Cell::new((f64::NAN, f64::NAN)),
        }
    }

    #[inline]
    pub fn pow(&self, x: f64) -> f64 {
        let (inverse, y0) = self.last.get();
        // x/x₀ − 1 by the stored 1/x₀ (a product instead of a division on the
        // right-hand side's critical path).
        let d = x * inverse - 1.0;
        if d.abs() <= POWER_RADIUS {
            // The series 1 + d (c₁ + c₂ d + … + c₈ d⁷) in Estrin's form: four pairs and
            // d², d⁴ in parallel, a dependency chain of five products and sums where
            // Horner's has fourteen.
            let c = &self.coefficients;
            let d2 = d * d;
            let d4 = d2 * d2;
            let q0 = (c[0] + c[1] * d) + d2 * (c[2] + c[3] * d);
            let q1 = (c[4] + c[5] * d) + d2 * (c[6] + c[7] * d);
            let sum = q0 + d4 * q1;
            return y0 + y0 * (d * sum);
        }
        self.exact(x)
    }

    /// The exact power, kept as the series' new centre (out of line: most calls take
    /// the series).
    #[cold]
    #[inline(never)]
    fn exact(&self, x: f64) -> f64 {
        let y = x.powf(self.exponent);
        self.last.set((1.0 / x, y));
        y
    }
}

/// ψ(r) = sqrt(r^(2/γ) − r^((γ+1)/γ)) for r* ≤ r ≤ 1: both powers from one `powf`
/// (r^(2/γ) = s², r^((γ+1)/γ) = r·s with s = r^(1/γ)).
fn psi_at(gamma: f64, ratio: f64) -> f64 {
    psi_from(ratio, ratio.powf(1.0 / gamma))
}

/// ψ(r) from s = r^(1/γ).
#[inline]
fn psi_from(ratio: f64, s: f64) -> f64 {
    (s * s - ratio * s).max(0.0).sqrt()
}

/// How a valve's flow is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orifice {
    /// Nozzle of effective area C_d·πd²/4 (m²) when fully open.
    Nozzle { area: f64 },
    /// ISO 6358 sonic conductance C (m³/(s·Pa)) and critical ratio b.
    Iso6358 {
        conductance: f64,
        critical_ratio: f64,
    },
}

impl Orifice {
    pub fn from_valve(v: &Valve) -> Orifice {
        match (v.diameter, v.sonic_conductance) {
            (_, Some(conductance)) => Orifice::Iso6358 {
                conductance,
                critical_ratio: v.critical_ratio.unwrap_or(0.5),
            },
            (d, None) => {
                let d = d.unwrap_or(0.0);
                Orifice::Nozzle {
                    area: v.discharge_coefficient * std::f64::consts::PI * d * d / 4.0,
                }
            }
        }
    }

    /// Mass flow (kg/s, ≥ 0) from upstream (`p_up` Pa, `t_up` K) to downstream `p_down`
    /// at open fraction `f`. Zero when `p_down ≥ p_up`.
    pub fn mass_flow(&self, gas: &GasProps, f: f64, p_up: f64, t_up: f64, p_down: f64) -> f64 {
        self.mass_flow_with(gas, None, f, p_up, t_up, p_down)
    }

    /// [`Orifice::mass_flow`] with the nozzle's power r^(1/γ) from `power` (exponent 1/γ).
    #[inline(always)]
    pub fn mass_flow_with(
        &self,
        gas: &GasProps,
        power: Option<&Power>,
        f: f64,
        p_up: f64,
        t_up: f64,
        p_down: f64,
    ) -> f64 {
        if f <= 0.0 || p_up <= 0.0 || p_down >= p_up {
            return 0.0;
        }
        let ratio = (p_down / p_up).max(0.0);
        if ratio > LAMINAR_RATIO {
            // Linear in (1 − r) from the value at the laminar-zone edge.
            let edge = self.turbulent_flow(gas, None, f, p_up, t_up, LAMINAR_RATIO, true);
            return edge * (1.0 - ratio) / (1.0 - LAMINAR_RATIO);
        }
        self.turbulent_flow(gas, power, f, p_up, t_up, ratio, false)
    }

    /// The turbulent law at `ratio`; `edge` says `ratio` is the laminar-zone edge (whose
    /// ψ is precomputed).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn turbulent_flow(
        &self,
        gas: &GasProps,
        power: Option<&Power>,
        f: f64,
        p_up: f64,
        t_up: f64,
        ratio: f64,
        edge: bool,
    ) -> f64 {
        match *self {
            Orifice::Nozzle { area } => {
                let psi = if edge {
                    gas.psi_laminar
                } else {
                    gas.psi(ratio, power)
                };
                f * area * p_up * gas.nozzle_coef / t_up.sqrt() * psi
            }
            Orifice::Iso6358 {
                conductance,
                critical_ratio: b,
            } => {
                let choked = f * conductance * ISO_RHO0 * p_up * (ISO_T0 / t_up).sqrt();
                if ratio <= b {
                    choked
                } else {
                    let q = (ratio - b) / (1.0 - b);
                    choked * (1.0 - q * q).max(0.0).sqrt()
                }
            }
        }
    }

    /// Signed mass flow (kg/s) from side a to side b, either way (a valve to atmosphere).
    pub fn exchange(&self, gas: &GasProps, f: f64, p_a: f64, t_a: f64, p_b: f64, t_b: f64) -> f64 {
        self.exchange_with(gas, None, f, p_a, t_a, p_b, t_b)
    }

    /// [`Orifice::exchange`] with the nozzle's power from `power` (exponent 1/γ).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn exchange_with(
        &self,
        gas: &GasProps,
        power: Option<&Power>,
        f: f64,
        p_a: f64,
        t_a: f64,
        p_b: f64,
        t_b: f64,
    ) -> f64 {
        if p_a >= p_b {
            self.mass_flow_with(gas, power, f, p_a, t_a, p_b)
        } else {
            -self.mass_flow_with(gas, power, f, p_b, t_b, p_a)
        }
    }
}

/// A valve's actuator: the open fraction starts moving `delay` after a command and moves
/// at 1/`stroke_time` toward the last commanded target.
#[derive(Debug, Clone)]
pub struct Actuator {
    delay: f64,
    stroke_time: f64,
    initial: f64,
    /// (time the motion starts = command time + delay, target), in command order.
    moves: Vec<(f64, f64)>,
    /// The stretch of time the last [`Actuator::fraction`] fell in (see [`Segment`]).
    segment: std::cell::Cell<Segment>,
}

/// The actuators compare by their settings and commands, not by what they cached.
impl PartialEq for Actuator {
    fn eq(&self, other: &Actuator) -> bool {
        (self.delay, self.stroke_time, self.initial)
            == (other.delay, other.stroke_time, other.initial)
            && self.moves == other.moves
    }
}

/// A stretch (lo, hi] of time between two move starts, over which the open fraction is
/// one move's `approach(from, target, t − start)` (or the constant `from` before the first
/// move): the moves before it are folded into `from` once, so a right-hand side's
/// fraction costs one division, and none once the move has reached its target (from
/// `settled` on: the fraction of a move only grows toward its target, and once it
/// equals it, it stays). The same operations as the fold over every move, so the same
/// value to the bit.
#[derive(Debug, Clone, Copy)]
struct Segment {
    lo: f64,
    hi: f64,
    moving: bool,
    start: f64,
    from: f64,
    target: f64,
    settled: f64,
}

impl Segment {
    /// A segment no time falls in.
    const NONE: Segment = Segment {
        lo: f64::NAN,
        hi: f64::NAN,
        moving: false,
        start: 0.0,
        from: 0.0,
        target: 0.0,
        settled: f64::INFINITY,
    };
}

impl Actuator {
    pub fn new(valve: &Valve, initial: f64) -> Actuator {
        Actuator {
            delay: valve.delay,
            stroke_time: valve.stroke_time,
            initial,
            moves: Vec::with_capacity(4),
            segment: std::cell::Cell::new(Segment::NONE),
        }
    }

    /// Whether the valve has never been commanded (it rests at its initial fraction).
    pub fn is_idle(&self) -> bool {
        self.moves.is_empty()
    }

    /// Command the valve at time `t` toward `target` (0 closed, 1 open).
    pub fn command(&mut self, t: f64, target: f64) {
        self.moves.push((t + self.delay, target));
        self.segment.set(Segment::NONE);
    }

    /// Open fraction at `t`.
    #[inline]
    pub fn fraction(&self, t: f64) -> f64 {
        let s = self.segment.get();
        if !(t > s.lo && t <= s.hi) {
            return self.locate(t);
        }
        if !s.moving {
            return s.from;
        }
        if t >= s.settled {
            return s.target;
        }
        let f = self.approach(s.from, s.target, t - s.start);
        if f == s.target {
            self.segment.set(Segment { settled: t, ..s });
        }
        f
    }

    /// [`Actuator::fraction`] by folding the moves up to `t`, keeping the segment `t` is
    /// in.
    #[cold]
    fn locate(&self, t: f64) -> f64 {
        let mut f = self.initial;
        let mut segment = Segment {
            lo: f64::NEG_INFINITY,
            hi: self.moves.first().map_or(f64::INFINITY, |m| m.0),
            from: f,
            ..Segment::NONE
        };
        for (i, &(start, target)) in self.moves.iter().enumerate() {
            if t <= start {
                break;
            }
            let next = self.moves.get(i + 1).map(|m| m.0);
            match next {
                Some(next) if t > next => f = self.approach(f, target, next - start),
                _ => {
                    segment = Segment {
                        lo: start,
                        hi: next.unwrap_or(f64::INFINITY),
                        moving: true,
                        start,
                        from: f,
                        target,
                        settled: f64::INFINITY,
                    };
                    f = self.approach(f, target, t - start);
                    if f == target {
                        segment.settled = t;
                    }
                }
            }
        }
        // A NaN time falls in no segment; its fraction is the fold's.
        if !t.is_nan() {
            self.segment.set(segment);
        }
        f
    }

    #[inline]
    fn approach(&self, f: f64, target: f64, elapsed: f64) -> f64 {
        if self.stroke_time <= 0.0 {
            return target;
        }
        let travel = elapsed / self.stroke_time;
        if target > f {
            (f + travel).min(target)
        } else {
            (f - travel).max(target)
        }
    }

    /// The times after `t` at which the fraction's motion starts or stops (kinks of the
    /// flow law): the integrator steps exactly onto them.
    pub fn breakpoints(&self, t: f64, out: &mut Vec<f64>) {
        for (i, &(start, target)) in self.moves.iter().enumerate() {
            if start > t {
                out.push(start);
            }
            let f0 = self.fraction(start);
            let finish = start + (target - f0).abs() * self.stroke_time;
            let next = self.moves.get(i + 1).map_or(f64::INFINITY, |m| m.0);
            if finish > t && finish < next && finish > start {
                out.push(finish);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_series_agrees_with_powf() {
        // Arguments that drift slowly (as a right-hand side's do), jump, and come back:
        // every power within 1e-15 relative of powf, from the series or exact.
        for a in [1.0 / 1.4, 0.4, 1.0 / 1.67] {
            let p = Power::new(a);
            let mut x: f64 = 0.6;
            for i in 0..2000 {
                x *= if i % 500 == 499 { 1.7 } else { 1.0 - 3e-4 };
                let want = x.powf(a);
                assert!((p.pow(x) / want - 1.0).abs() < 1e-15, "{x}^{a}");
            }
        }
    }

    fn air() -> GasProps {
        GasProps::new(&Gas::default())
    }

    fn valve(d: f64) -> Valve {
        Valve {
            diameter: Some(d),
            discharge_coefficient: 0.8,
            sonic_conductance: None,
            critical_ratio: None,
            delay: 0.01,
            stroke_time: 0.005,
            port_radius: 0.0,
        }
    }

    /// Choked flow: ṁ = C_d A p₀ sqrt(γ/(R T₀)) (2/(γ+1))^((γ+1)/(2(γ−1))) — the textbook
    /// form, independent of the ψ-based code path (tolerance 1e-12 relative).
    #[test]
    fn choked_flow_matches_textbook() {
        let g = air();
        let o = Orifice::from_valve(&valve(0.01));
        let area = 0.8 * std::f64::consts::PI * 1e-4 / 4.0;
        let (p0, t0) = (1e6, 300.0);
        let gm = 1.4_f64;
        let want = area
            * p0
            * (gm / (287.05 * t0)).sqrt()
            * (2.0 / (gm + 1.0)).powf((gm + 1.0) / (2.0 * (gm - 1.0)));
        for p_down in [1e5, 3e5, 0.5e6] {
            let got = o.mass_flow(&g, 1.0, p0, t0, p_down);
            assert!((got / want - 1.0).abs() < 1e-12, "{got} vs {want}");
        }
    }

    /// Subsonic: ṁ = C_d A p₀ sqrt(2γ/((γ−1) R T₀) (r^(2/γ) − r^((γ+1)/γ))), evaluated with
    /// two independent `powf`s (tolerance 1e-12 relative).
    #[test]
    fn subsonic_flow_matches_formula() {
        let g = air();
        let o = Orifice::from_valve(&valve(0.02));
        let area = 0.8 * std::f64::consts::PI * 4e-4 / 4.0;
        let (p0, t0, r) = (2e5, 293.15, 0.8_f64);
        let gm = 1.4_f64;
        let want = area
            * p0
            * (2.0 * gm / ((gm - 1.0) * 287.05 * t0)
                * (r.powf(2.0 / gm) - r.powf((gm + 1.0) / gm)))
            .sqrt();
        let got = o.mass_flow(&g, 1.0, p0, t0, r * p0);
        assert!((got / want - 1.0).abs() < 1e-12);
        assert_eq!(o.mass_flow(&g, 1.0, p0, t0, p0), 0.0);
        assert_eq!(o.mass_flow(&g, 1.0, p0, t0, 1.1 * p0), 0.0);
        assert!((o.mass_flow(&g, 0.25, p0, t0, r * p0) / want - 0.25).abs() < 1e-12);
    }

    #[test]
    fn laminar_zone_is_continuous_and_linear() {
        let g = air();
        let o = Orifice::from_valve(&valve(0.02));
        let p0 = 2e5;
        let edge = o.mass_flow(&g, 1.0, p0, 293.15, LAMINAR_RATIO * p0);
        let just_in = o.mass_flow(&g, 1.0, p0, 293.15, (LAMINAR_RATIO + 1e-12) * p0);
        assert!((edge - just_in).abs() / edge < 1e-6);
        let half = o.mass_flow(&g, 1.0, p0, 293.15, (1.0 + LAMINAR_RATIO) / 2.0 * p0);
        assert!((half / edge - 0.5).abs() < 1e-9);
    }

    #[test]
    fn iso6358_choked_and_subsonic() {
        let g = air();
        let o = Orifice::Iso6358 {
            conductance: 1e-8,
            critical_ratio: 0.3,
        };
        let choked = 1e-8 * ISO_RHO0 * 6e5 * (ISO_T0 / 293.15_f64).sqrt();
        assert!((o.mass_flow(&g, 1.0, 6e5, 293.15, 1e5) / choked - 1.0).abs() < 1e-12);
        let r = 0.65_f64;
        let q = (r - 0.3) / 0.7;
        let want = choked * (1.0 - q * q).sqrt();
        assert!((o.mass_flow(&g, 1.0, 6e5, 293.15, r * 6e5) / want - 1.0).abs() < 1e-12);
    }

    #[test]
    fn exchange_is_antisymmetric() {
        let g = air();
        let o = Orifice::from_valve(&valve(0.03));
        let a = o.exchange(&g, 1.0, 3e5, 300.0, 1e5, 290.0);
        let b = o.exchange(&g, 1.0, 1e5, 290.0, 3e5, 300.0);
        assert!(a > 0.0);
        assert_eq!(a, -b);
    }

    #[test]
    fn actuator_delay_and_stroke() {
        let mut a = Actuator::new(&valve(0.01), 0.0);
        a.command(0.0, 1.0);
        assert_eq!(a.fraction(0.005), 0.0);
        assert!((a.fraction(0.0125) - 0.5).abs() < 1e-12);
        assert_eq!(a.fraction(0.02), 1.0);
        a.command(0.1, 0.0);
        assert_eq!(a.fraction(0.11), 1.0);
        assert!((a.fraction(0.112) - 0.6).abs() < 1e-12);
        assert_eq!(a.fraction(0.2), 0.0);
        let mut bp = Vec::new();
        a.breakpoints(0.0, &mut bp);
        let want = [0.01, 0.015, 0.11, 0.115];
        assert_eq!(bp.len(), 4);
        for (g, w) in bp.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{bp:?}");
        }
    }

    /// The open fraction by the fold over every move (what [`Actuator::fraction`] computed
    /// before it kept its segment): the cached one agrees with it to the bit, at times
    /// that go forward, jump back and land on the move starts, across commands.
    #[test]
    fn actuator_segment_is_the_fold_to_the_bit() {
        fn fold(a: &Actuator, t: f64) -> f64 {
            let mut f = a.initial;
            for (i, &(start, target)) in a.moves.iter().enumerate() {
                if t <= start {
                    break;
                }
                let end = a.moves.get(i + 1).map_or(t, |m| m.0.min(t));
                f = a.approach(f, target, end - start);
            }
            f
        }
        for stroke_time in [0.005, 0.0, 0.0137] {
            let mut a = Actuator::new(
                &Valve {
                    stroke_time,
                    ..valve(0.01)
                },
                1.0,
            );
            let mut seed = 0x2545_f491_4f6c_dd1d_u64;
            let mut t = 0.0;
            for i in 0..4000 {
                if i % 700 == 350 {
                    a.command(t, if a.moves.len() % 2 == 0 { 0.0 } else { 1.0 });
                }
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
                t = match i % 9 {
                    0 => t - 0.01 * u,
                    1 => a.moves.last().map_or(t, |m| m.0),
                    _ => t + 2e-4 * u,
                };
                let (got, want) = (a.fraction(t), fold(&a, t));
                assert_eq!(got.to_bits(), want.to_bits(), "t {t}, {:?}", a.moves);
            }
        }
    }

    #[test]
    fn actuator_reversal_mid_stroke() {
        let mut a = Actuator::new(&valve(0.01), 0.0);
        a.command(0.0, 1.0); // moves from 0.01
        a.command(0.002, 0.0); // reverses at 0.012 (f = 0.4)
        assert!((a.fraction(0.012) - 0.4).abs() < 1e-12);
        assert!((a.fraction(0.013) - 0.2).abs() < 1e-12);
        assert_eq!(a.fraction(0.02), 0.0);
    }
}
