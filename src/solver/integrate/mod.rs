//! Adaptive Dormand–Prince 5(4) integration with dense output and event location.
//!
//! Written here rather than taken from a crate because the launcher needs three things
//! together that the maintained ODE crates do not offer in one piece: a fixed-size state
//! with no allocation per step, steps that stop exactly on known breakpoints (valve
//! motion kinks), and root-finding of state events on the continuous extension so that
//! events are located to 1e-10 s inside a step (docs/model.md asks for 1e-7 s).

#![allow(clippy::needless_range_loop)] // stage loops index several arrays at once

mod rosenbrock;

use rosenbrock::Stiff;

/// A first-order system y' = f(t, y) of fixed size.
pub trait System<const N: usize> {
    fn rhs(&self, t: f64, y: &[f64; N], dy: &mut [f64; N]);
}

/// Tolerances and limits of the integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance (–).
    pub rtol: f64,
    /// Absolute tolerance per component (units of that component).
    pub atol: [f64; 32],
    /// Per-component weight of both tolerances: component i is held to
    /// `weight[i] · (atol[i] + rtol · |y_i|)` (1 for all: the plain mixed tolerance).
    pub weight: [f64; 32],
    /// Largest step (s).
    pub max_step: f64,
    /// Smallest step before giving up (s).
    pub min_step: f64,
}

// Dormand–Prince coefficients.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
// Error coefficients (5th − 4th order).
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer's contd5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// The continuous extension of one accepted step, valid on [t0, t0 + h].
#[derive(Debug, Clone, Copy)]
pub struct Dense<const N: usize> {
    pub t0: f64,
    pub h: f64,
    r: [[f64; N]; 5],
}

impl<const N: usize> Dense<N> {
    /// The interpolated state at `t` in [t0, t0 + h].
    pub fn at(&self, t: f64, out: &mut [f64; N]) {
        let s = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let s1 = 1.0 - s;
        for i in 0..N {
            let r = &self.r;
            out[i] = r[0][i] + s * (r[1][i] + s1 * (r[2][i] + s * (r[3][i] + s1 * r[4][i])));
        }
    }

    /// The first `count` components at `t` (the rest of `out` is left as it is): for the
    /// probes that read only those (event functions, peak searches).
    #[inline]
    pub fn at_first(&self, t: f64, count: usize, out: &mut [f64; N]) {
        let s = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let s1 = 1.0 - s;
        let r = &self.r;
        for i in 0..count.min(N) {
            out[i] = r[0][i] + s * (r[1][i] + s1 * (r[2][i] + s * (r[3][i] + s1 * r[4][i])));
        }
    }

    /// One component at `t`.
    pub fn component(&self, t: f64, i: usize) -> f64 {
        let s = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let s1 = 1.0 - s;
        let r = &self.r;
        r[0][i] + s * (r[1][i] + s1 * (r[2][i] + s * (r[3][i] + s1 * r[4][i])))
    }

    /// The state at the step's start, `t0` (the interpolant's first row: that state
    /// itself, not a value formed from it).
    pub fn start(&self) -> &[f64; N] {
        &self.r[0]
    }

    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }
}

/// Why a step could not be taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// The step size fell below `min_step` at time `t`.
    Underflow { t: f64, h: f64 },
    /// The right-hand side produced a non-finite value at time `t`.
    NonFinite { t: f64 },
}

/// The integrator's running state: time, solution, the derivative there (FSAL) and the
/// next step size.
#[derive(Debug, Clone)]
pub struct Integrator<const N: usize> {
    pub t: f64,
    pub y: [f64; N],
    dy: [f64; N],
    h: f64,
    pub tol: Tolerances,
    /// Accepted steps so far.
    pub steps: u64,
    /// Right-hand-side evaluations so far.
    pub evaluations: u64,
    /// Rejected step attempts so far.
    pub rejected: u64,
    /// The controller's memory (see [`Integrator::keep_step_memory`]): whether the last
    /// attempt was rejected, and the last accepted step (0 before the first).
    memory: bool,
    last_rejected: bool,
    last_h: f64,
    /// The last accepted step's continuous extension, written in place (returning its
    /// 700 bytes by value cost a copy a step: 1.4% of a run).
    dense: Dense<N>,
    /// The stiff mode (see [`Integrator::allow_stiff`]).
    stiff: Stiff<N>,
}

impl<const N: usize> Integrator<N> {
    /// The derivative at `t` (the last step's FSAL stage).
    #[inline]
    pub fn derivative(&self) -> &[f64; N] {
        &self.dy
    }

    pub fn new<S: System<N>>(sys: &S, t: f64, y: [f64; N], tol: Tolerances) -> Self {
        let mut me = Integrator {
            t,
            y,
            dy: [0.0; N],
            h: 0.0,
            tol,
            steps: 0,
            evaluations: 0,
            rejected: 0,
            memory: false,
            last_rejected: false,
            last_h: 0.0,
            dense: Dense {
                t0: t,
                h: 0.0,
                r: [[0.0; N]; 5],
            },
            stiff: Stiff::new(),
        };
        me.restart(sys, t, y);
        me
    }

    /// Give the step controller a memory (the lumped run's integrator; a field model's
    /// coupling restarts every step and keeps today's controller):
    /// - a step accepted right after a rejection does not grow the next one (Hairer's
    ///   rule in DOPRI5: a step that has just failed is not followed by a bolder one),
    ///   which saves the rejections of a step that grows back past where it failed;
    /// - a restart after an event or a valve kink starts from the last accepted step
    ///   instead of the starting-step heuristic (one right-hand side less per restart;
    ///   the error control shrinks it where the new regime needs a shorter step).
    pub fn keep_step_memory(&mut self) {
        self.memory = true;
    }

    /// Let the integrator switch to a stiff solver where the explicit pair's steps are
    /// held by its stability, not its accuracy: after twenty accepted steps in a
    /// row with h·ρ > 3, it takes the linearly implicit Rosenbrock W-method
    /// ROS34PW2 (Rang & Angermann: order 3, an order-2 error estimate, L-stable) with a
    /// finite-difference Jacobian of the first `dynamic` components, until its steps no
    /// longer beat the explicit one (the thresholds are `rosenbrock.rs`'s). The piston at
    /// rest on a cover with RV2 open is such a phase: the cushion's few hundred
    /// millilitres relax to the atmosphere through the open valve at ~2·10⁴ s⁻¹.
    pub fn allow_stiff(&mut self, dynamic: usize) {
        self.stiff.allowed = true;
        self.stiff.dynamic = dynamic.min(N);
    }

    /// Accepted steps taken in the stiff mode.
    pub fn stiff_steps(&self) -> u64 {
        self.stiff.steps
    }

    /// Restart from a new state (after a discontinuity): re-evaluate the derivative and
    /// guess a fresh initial step (or, with [`Integrator::keep_step_memory`], take the
    /// last accepted one).
    pub fn restart<S: System<N>>(&mut self, sys: &S, t: f64, y: [f64; N]) {
        self.t = t;
        self.y = y;
        sys.rhs(t, &self.y, &mut self.dy);
        self.evaluations += 1;
        self.last_rejected = false;
        // The right-hand side may have changed its form (a contact, a valve): a new
        // Jacobian, and a fresh count toward the stiff mode.
        self.stiff.restart();
        self.h = if self.memory && self.last_h > 0.0 {
            self.last_h
        } else {
            self.initial_step(sys)
        };
    }

    #[inline]
    fn scale(&self, i: usize, a: f64, b: f64) -> f64 {
        self.tol.weight[i] * (self.tol.atol[i] + self.tol.rtol * a.abs().max(b.abs()))
    }

    fn initial_step<S: System<N>>(&mut self, sys: &S) -> f64 {
        // Hairer, Nørsett & Wanner, II.4 (the standard starting-step heuristic).
        let mut d0 = 0.0;
        let mut d1 = 0.0;
        for i in 0..N {
            let sc = self.scale(i, self.y[i], self.y[i]);
            d0 += (self.y[i] / sc).powi(2);
            d1 += (self.dy[i] / sc).powi(2);
        }
        let (d0, d1) = ((d0 / N as f64).sqrt(), (d1 / N as f64).sqrt());
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        let h0 = h0.min(self.tol.max_step);
        let mut y1 = [0.0; N];
        for i in 0..N {
            y1[i] = self.y[i] + h0 * self.dy[i];
        }
        let mut f1 = [0.0; N];
        sys.rhs(self.t + h0, &y1, &mut f1);
        self.evaluations += 1;
        let mut d2 = 0.0;
        for i in 0..N {
            let sc = self.scale(i, self.y[i], self.y[i]);
            d2 += ((f1[i] - self.dy[i]) / sc).powi(2);
        }
        let d2 = (d2 / N as f64).sqrt() / h0;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(1.0 / 5.0)
        };
        (100.0 * h0)
            .min(h1)
            .min(self.tol.max_step)
            .max(self.tol.min_step)
    }

    /// The next trial step toward `t_stop`, and whether it lands on it: the controller's
    /// step within `max_step`, halved rather than leave a sliver of a last step before
    /// the stop.
    fn trial_step(&self, t_stop: f64) -> Result<(f64, bool), StepError> {
        let remaining = t_stop - self.t;
        let mut h = self.h.min(self.tol.max_step);
        let lands = h >= remaining * (1.0 - 1e-12);
        if lands {
            h = remaining;
        } else if h > 0.5 * remaining {
            h = 0.5 * remaining;
        }
        if h < self.tol.min_step && !lands {
            return Err(StepError::Underflow { t: self.t, h });
        }
        Ok((h, lands))
    }

    /// Take one accepted step, not past `t_stop`. Returns the step's continuous extension;
    /// `self.t`, `self.y` are then at its end.
    pub fn step<S: System<N>>(&mut self, sys: &S, t_stop: f64) -> Result<&Dense<N>, StepError> {
        if self.stiff.active {
            return self.rosenbrock_step(sys, t_stop);
        }
        let mut k2 = [0.0; N];
        let mut k3 = [0.0; N];
        let mut k4 = [0.0; N];
        let mut k5 = [0.0; N];
        let mut k6 = [0.0; N];
        let mut k7 = [0.0; N];
        let mut ys = [0.0; N];
        let mut y_new = [0.0; N];
        loop {
            let (h, lands) = self.trial_step(t_stop)?;
            let (t, y, k1) = (self.t, &self.y, &self.dy);
            for i in 0..N {
                ys[i] = y[i] + h * A21 * k1[i];
            }
            sys.rhs(t + C2 * h, &ys, &mut k2);
            for i in 0..N {
                ys[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
            }
            sys.rhs(t + C3 * h, &ys, &mut k3);
            for i in 0..N {
                ys[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
            }
            sys.rhs(t + C4 * h, &ys, &mut k4);
            for i in 0..N {
                ys[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
            }
            sys.rhs(t + C5 * h, &ys, &mut k5);
            for i in 0..N {
                ys[i] = y[i]
                    + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
            }
            sys.rhs(t + h, &ys, &mut k6);
            for i in 0..N {
                y_new[i] = y[i]
                    + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
            }
            let t_new = if lands { t_stop } else { t + h };
            sys.rhs(t_new, &y_new, &mut k7);
            self.evaluations += 6;
            // The scaled errors component by component (a loop without a carried
            // dependency, so it vectorises: 17 divisions in three AVX-512 instructions),
            // then their squares summed in index order (the same sum, to the bit).
            let mut scaled = [0.0; N];
            let mut finite = true;
            for i in 0..N {
                let e = h
                    * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
                scaled[i] = e / self.scale(i, y[i], y_new[i]);
                finite &= y_new[i].is_finite() & k7[i].is_finite();
            }
            let mut err = 0.0;
            for q in scaled {
                err += q * q;
            }
            let err = (err / N as f64).sqrt();
            if !finite || !err.is_finite() {
                self.retry_smaller(t, h)?;
                continue;
            }
            let factor = step_factor(err, 0.2);
            if err <= 1.0 {
                let r = &mut self.dense.r;
                for i in 0..N {
                    let dy = y_new[i] - y[i];
                    let bspl = h * k1[i] - dy;
                    r[0][i] = y[i];
                    r[1][i] = dy;
                    r[2][i] = bspl;
                    r[3][i] = dy - h * k7[i] - bspl;
                    r[4][i] = h
                        * (D1 * k1[i]
                            + D3 * k3[i]
                            + D4 * k4[i]
                            + D5 * k5[i]
                            + D6 * k6[i]
                            + D7 * k7[i]);
                }
                if self.stiff.allowed {
                    self.stiff.observe(h, &k6, &k7, &ys, &y_new);
                }
                self.accept(t, h, factor, t_new, y_new, k7);
                return Ok(&self.dense);
            }
            self.reject(h, factor);
        }
    }

    /// After a step whose state or error is not finite: retry at a tenth of it; a NaN
    /// that persists at tiny steps is the model's.
    fn retry_smaller(&mut self, t: f64, h: f64) -> Result<(), StepError> {
        self.h = h * 0.1;
        if self.h < self.tol.min_step {
            return Err(StepError::NonFinite { t });
        }
        Ok(())
    }

    /// Book an accepted step of size `h` from `t` to (`t_new`, `y_new`), whose
    /// derivative there is `dy_new` (the continuous extension's coefficients already
    /// written): the next step is h·`factor`, not grown right after a rejection under
    /// [`Integrator::keep_step_memory`].
    fn accept(
        &mut self,
        t: f64,
        h: f64,
        factor: f64,
        t_new: f64,
        y_new: [f64; N],
        dy_new: [f64; N],
    ) {
        let factor = if self.memory && self.last_rejected {
            factor.min(1.0)
        } else {
            factor
        };
        self.last_rejected = false;
        self.last_h = h;
        self.t = t_new;
        self.y = y_new;
        self.dy = dy_new;
        self.h = h * factor;
        self.steps += 1;
        self.dense.t0 = t;
        self.dense.h = h;
    }

    /// Book a rejected step of size `h`: retry at h·`factor`, never larger.
    fn reject(&mut self, h: f64, factor: f64) {
        self.rejected += 1;
        self.last_rejected = true;
        self.h = h * factor.min(1.0);
    }
}

/// The step controller's factor for an error norm `err` whose estimate is of local
/// order h^(1/`exponent`): 0.9·err^(−`exponent`), within [0.2, 5].
fn step_factor(err: f64, exponent: f64) -> f64 {
    if err == 0.0 {
        5.0
    } else {
        (0.9 * err.powf(-exponent)).clamp(0.2, 5.0)
    }
}

/// Find t in [a, b] where `g` changes sign (g(a)·g(b) ≤ 0), to within `tol` (s): the
/// Illinois variant of regula falsi, which converges superlinearly and never leaves the
/// bracket. Returns the right end of the final bracket, so the event has happened there.
pub fn locate_root(
    mut g: impl FnMut(f64) -> f64,
    a: f64,
    b: f64,
    ga: f64,
    gb: f64,
    tol: f64,
) -> f64 {
    let (mut a, mut b, mut ga, mut gb) = (a, b, ga, gb);
    let mut side = 0;
    for _ in 0..200 {
        if (b - a).abs() <= tol {
            break;
        }
        let mut c = (a * gb - b * ga) / (gb - ga);
        if !c.is_finite() || c <= a || c >= b {
            c = 0.5 * (a + b);
        }
        let gc = g(c);
        if gc == 0.0 {
            return c;
        }
        if (gc > 0.0) == (gb > 0.0) {
            b = c;
            gb = gc;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        } else {
            a = c;
            ga = gc;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Oscillator;
    impl System<2> for Oscillator {
        fn rhs(&self, _t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
            dy[0] = y[1];
            dy[1] = -y[0];
        }
    }

    fn tol(rtol: f64) -> Tolerances {
        Tolerances {
            rtol,
            atol: [rtol; 32],
            weight: [1.0; 32],
            max_step: 1.0,
            min_step: 1e-14,
        }
    }

    #[test]
    fn harmonic_oscillator_to_tolerance() {
        // y = cos t: after 10 periods the error is within a few × rtol.
        let mut it = Integrator::new(&Oscillator, 0.0, [1.0, 0.0], tol(1e-10));
        let t_end = 20.0 * std::f64::consts::PI;
        while it.t < t_end {
            it.step(&Oscillator, t_end).unwrap();
        }
        assert!((it.y[0] - 1.0).abs() < 1e-8, "{}", it.y[0]);
        assert!(it.y[1].abs() < 1e-8);
    }

    /// A component's weight scales its tolerance: at weight 0.01 on both components the
    /// oscillator takes more steps and ends closer to cos t than at weight 1.
    #[test]
    fn a_weight_below_one_tightens_the_error_control() {
        let t_end = 20.0 * std::f64::consts::PI;
        let solve = |weight: f64| {
            let tol = Tolerances {
                weight: [weight; 32],
                ..tol(1e-7)
            };
            let mut it = Integrator::new(&Oscillator, 0.0, [1.0, 0.0], tol);
            while it.t < t_end {
                it.step(&Oscillator, t_end).unwrap();
            }
            (it.steps, (it.y[0] - 1.0).abs())
        };
        let (loose_steps, loose_err) = solve(1.0);
        let (tight_steps, tight_err) = solve(0.01);
        assert!(tight_steps > loose_steps, "{tight_steps} vs {loose_steps}");
        assert!(
            tight_err < 0.1 * loose_err,
            "{tight_err:e} vs {loose_err:e}"
        );
    }

    #[test]
    fn dense_output_is_accurate_inside_steps() {
        let mut it = Integrator::new(&Oscillator, 0.0, [1.0, 0.0], tol(1e-9));
        let mut worst: f64 = 0.0;
        while it.t < 5.0 {
            let d = it.step(&Oscillator, 5.0).unwrap();
            let mut y = [0.0; 2];
            for k in 0..=10 {
                let t = d.t0 + d.h * k as f64 / 10.0;
                d.at(t, &mut y);
                worst = worst.max((y[0] - t.cos()).abs());
            }
        }
        assert!(worst < 1e-7, "{worst}");
    }

    /// The partial interpolation is the full one on the components it fills, to the
    /// bit, and leaves the others alone.
    #[test]
    fn partial_interpolation_is_the_full_one_on_its_components() {
        let mut it = Integrator::new(&Oscillator, 0.0, [1.0, 0.0], tol(1e-9));
        let d = it.step(&Oscillator, 5.0).unwrap();
        for k in 0..=8 {
            let t = d.t0 + d.h * k as f64 / 8.0;
            let (mut full, mut part) = ([0.0; 2], [7.0; 2]);
            d.at(t, &mut full);
            d.at_first(t, 1, &mut part);
            assert_eq!(part[0].to_bits(), full[0].to_bits());
            assert_eq!(part[1], 7.0);
            d.at_first(t, 5, &mut part);
            assert_eq!(part, full);
        }
    }

    #[test]
    fn root_location() {
        let r = locate_root(|t: f64| t.cos(), 0.0, 3.0, 1.0, 3f64.cos(), 1e-12);
        assert!((r - std::f64::consts::FRAC_PI_2).abs() < 1e-11);
    }

    #[test]
    fn a_restart_with_memory_takes_the_last_step() {
        // Without memory a restart costs two right-hand sides (the derivative and the
        // starting-step probe); with it one, and the step is the last accepted one.
        let mut plain = Integrator::new(&Oscillator, 0.0, [1.0, 0.0], tol(1e-8));
        let mut kept = plain.clone();
        kept.keep_step_memory();
        for it in [&mut plain, &mut kept] {
            while it.t < 1.0 {
                it.step(&Oscillator, 1.0).unwrap();
            }
        }
        let last = kept.step(&Oscillator, 2.0).unwrap().h;
        plain.step(&Oscillator, 2.0).unwrap();
        let (e_plain, e_kept) = (plain.evaluations, kept.evaluations);
        let (t, y) = (kept.t, kept.y);
        plain.restart(&Oscillator, t, y);
        kept.restart(&Oscillator, t, y);
        assert_eq!(plain.evaluations - e_plain, 2);
        assert_eq!(kept.evaluations - e_kept, 1);
        assert_eq!(kept.step(&Oscillator, 10.0).unwrap().h, last);
        // The answers stay within the tolerance either way.
        while kept.t < 10.0 {
            kept.step(&Oscillator, 10.0).unwrap();
        }
        assert!((kept.y[0] - 10f64.cos()).abs() < 1e-6, "{}", kept.y[0]);
    }

    /// y' = −k y with k jumping from 1 to 1000 at t = 0.5: the steps are rejected at the
    /// jump and then at the explicit method's stability edge.
    struct Stiffening;
    impl System<1> for Stiffening {
        fn rhs(&self, t: f64, y: &[f64; 1], dy: &mut [f64; 1]) {
            dy[0] = -(if t < 0.5 { 1.0 } else { 1e3 }) * y[0];
        }
    }

    #[test]
    fn with_memory_a_step_after_a_rejection_does_not_grow() {
        let tol = Tolerances {
            atol: [1e-14; 32],
            ..tol(1e-8)
        };
        let mut it = Integrator::new(&Stiffening, 0.0, [1.0], tol);
        it.keep_step_memory();
        let (mut checked, mut last, mut at_051) = (0, None, None);
        while it.t < 1.0 {
            let stop = if it.t < 0.51 { 0.51 } else { 1.0 };
            let rejected = it.rejected;
            let h = it.step(&Stiffening, stop).unwrap().h;
            if let Some(h_prev) = last {
                assert!(h <= h_prev * (1.0 + 1e-12), "{h} after {h_prev}");
                checked += 1;
            }
            last = (it.rejected > rejected).then_some(h);
            if it.t == 0.51 {
                at_051 = Some(it.y[0]);
            }
        }
        assert!(checked > 5, "the test needs rejections: {checked}");
        // y(0.51) = e^(−0.5 − 1000·0.01).
        let want = (-10.5f64).exp();
        let got = at_051.expect("a step lands on 0.51");
        assert!((got / want - 1.0).abs() < 1e-5, "{got} against {want}");
    }

    #[test]
    fn lands_exactly_on_stop() {
        let mut it = Integrator::new(&Oscillator, 0.0, [1.0, 0.0], tol(1e-6));
        while it.t < 0.123 {
            it.step(&Oscillator, 0.123).unwrap();
        }
        assert_eq!(it.t, 0.123);
    }
}
