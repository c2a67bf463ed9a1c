//! The run's metrics (docs/model.md names): extrema tracked on the integrator's continuous
//! extension — a peak inside a step is found by golden-section search, not taken at a
//! step boundary — so that every metric is a smooth function of the design.

use super::integrate::Dense;
use super::launcher::{ix, Launcher, Piston, N};
use super::mechanics::G;

/// The extremal quantities, each tracked as a maximum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
enum Quantity {
    /// |v| (m/s).
    Speed,
    /// Cart overload before release (g).
    LaunchOverload,
    /// Cart overload after release (g).
    AfterReleaseOverload,
    /// −(cart overload) (g).
    NegativeOverload,
    /// Cushion pressure (Pa).
    CushionPressure,
    /// −(drive pressure) after the switch (Pa).
    NegativeDrivePressure,
    /// Reverse travel from the first stop after the switch (m).
    BounceBack,
}

const COUNT: usize = 7;
const ALL: [Quantity; COUNT] = [
    Quantity::Speed,
    Quantity::LaunchOverload,
    Quantity::AfterReleaseOverload,
    Quantity::NegativeOverload,
    Quantity::CushionPressure,
    Quantity::NegativeDrivePressure,
    Quantity::BounceBack,
];

/// Where the ends of a span are probed for a peak next to them (fraction of the span): a
/// peak closer to an end than this is missed by at most ½|f''|(0.01 h)².
const NEAR_END: f64 = 0.01;

/// What the quantities depend on beyond the state: the phase of the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Phase {
    pub released: bool,
    pub switched: bool,
    /// Position of the first stop after the switch (m).
    pub stop_position: Option<f64>,
}

/// Running extrema.
#[derive(Debug, Clone)]
pub struct Recorder {
    best: [f64; COUNT],
    tackle_ratio: f64,
    /// Quantities at the end of the last step.
    last: [f64; COUNT],
}

fn values(s: &Piston, phase: &Phase, tackle_ratio: f64) -> [f64; COUNT] {
    let overload = tackle_ratio * s.acceleration / G;
    let off = f64::NEG_INFINITY;
    [
        s.v.abs(),
        if phase.released { off } else { overload },
        if phase.released { overload } else { off },
        -overload,
        s.cushion_peak,
        if phase.switched { -s.drive.p } else { off },
        phase.stop_position.map_or(off, |x0| x0 - s.x),
    ]
}

impl Recorder {
    pub fn new(tackle_ratio: f64) -> Recorder {
        Recorder {
            best: [f64::NEG_INFINITY; COUNT],
            tackle_ratio,
            last: [f64::NEG_INFINITY; COUNT],
        }
    }

    /// Record an instant (the start of the run, or the state right after an event).
    pub fn point(&mut self, s: &Piston, phase: &Phase) {
        self.last = values(s, phase, self.tackle_ratio);
        for (b, v) in self.best.iter_mut().zip(self.last) {
            *b = b.max(v);
        }
    }

    /// Record one accepted step, over [dense.t0, end], with its continuous extension;
    /// `mid` and `last` are the piston's states at the middle and the end of that span.
    pub fn step(
        &mut self,
        launcher: &Launcher,
        dense: &Dense<N>,
        end: f64,
        phase: &Phase,
        mid: &Piston,
        last: &Piston,
    ) {
        let eval = |t: f64| {
            let mut y = [0.0; N];
            dense.at_first(t, ix::DYNAMIC, &mut y);
            values(&launcher.piston(&y), phase, self.tackle_ratio)
        };
        let (t0, t1) = (dense.t0, end);
        let mid = values(mid, phase, self.tackle_ratio);
        let end = values(last, phase, self.tackle_ratio);
        // The values just inside the span's ends, taken once a quantity may set a new
        // extremum: a quantity that rises from the start and falls toward the end has
        // its peak inside the span even when the midpoint is below an end (the peak lies
        // between the midpoint and that end), and is searched too, so its peak is found
        // wherever it falls in the step.
        let edge = NEAR_END * (t1 - t0);
        let (mut near0, mut near1) = (None, None);
        for q in ALL {
            let k = q as usize;
            let (a, m, b) = (self.last[k], mid[k], end[k]);
            let top = a.max(m).max(b);
            // A quantity whose extremum so far is the start of this span may rise above
            // it inside the span even if the three samples do not.
            let best = self.best[k];
            if top > best || (a == best && a > f64::NEG_INFINITY) {
                let interior = (m >= a && m >= b && (top > best || m > a))
                    || (near1.get_or_insert_with(|| eval(t1 - edge))[k] > b
                        && near0.get_or_insert_with(|| eval(t0 + edge))[k] > a);
                self.best[k] = if interior {
                    golden_max(|t| eval(t)[k], t0, t1).max(top)
                } else {
                    top
                };
            }
        }
        self.last = end;
    }

    fn get(&self, q: Quantity) -> f64 {
        self.best[q as usize]
    }

    /// Max |v| (m/s).
    pub fn peak_speed(&self) -> f64 {
        self.get(Quantity::Speed).max(0.0)
    }
    /// Max cart overload before release (g).
    pub fn peak_launch_overload(&self) -> f64 {
        finite_or_zero(self.get(Quantity::LaunchOverload))
    }
    /// Max cart overload after release (g).
    pub fn peak_after_release_overload(&self) -> f64 {
        finite_or_zero(self.get(Quantity::AfterReleaseOverload))
    }
    /// Most negative cart overload (g).
    pub fn min_overload(&self) -> f64 {
        -finite_or_zero(self.get(Quantity::NegativeOverload))
    }
    /// Max cushion pressure (Pa).
    pub fn peak_cushion_pressure(&self) -> f64 {
        finite_or_zero(self.get(Quantity::CushionPressure))
    }
    /// Min drive pressure after the switch (Pa), if switched.
    pub fn min_drive_pressure_after_switch(&self) -> Option<f64> {
        let v = self.get(Quantity::NegativeDrivePressure);
        v.is_finite().then_some(-v)
    }
    /// Largest reverse travel after the first stop (m).
    pub fn bounce_back(&self) -> f64 {
        finite_or_zero(self.get(Quantity::BounceBack)).max(0.0)
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// Maximum of a unimodal `f` on [a, b] by golden-section search (to 1e-4 of the interval).
fn golden_max(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    const INV_PHI: f64 = 0.618_033_988_749_894_8;
    let (mut a, mut b) = (a, b);
    let mut c = b - INV_PHI * (b - a);
    let mut d = a + INV_PHI * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..20 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - INV_PHI * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + INV_PHI * (b - a);
            fd = f(d);
        }
    }
    fc.max(fd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_finds_parabola_peak() {
        let m = golden_max(|t| 3.0 - (t - 0.3).powi(2), 0.0, 1.0);
        assert!((m - 3.0).abs() < 1e-8);
    }
}
