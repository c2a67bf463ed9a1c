//! The stiff mode of the integrator: the linearly implicit Rosenbrock W-method ROS34PW2
//! (Rang & Angermann 2005; order 3 with an embedded order-2 estimate, L-stable), with a
//! forward-difference Jacobian of the dynamic block reused over several steps and a small
//! LU factorisation with partial pivoting. [`Integrator::step`] hands over to it when the
//! explicit method is held by its stability rather than its accuracy.

#![allow(clippy::needless_range_loop)] // stage loops index several arrays at once

use super::*;

/// The stiff mode's state: whether it may be and is on, the Jacobian it reuses, and the
/// explicit step it replaced.
#[derive(Debug, Clone)]
pub(super) struct Stiff<const N: usize> {
    pub(super) allowed: bool,
    /// The first `dynamic` components are the system's states; the others are
    /// quadratures (no derivative reads them), so W = I − hγJ is block lower-triangular
    /// and only the dynamic block is factored.
    pub(super) dynamic: usize,
    pub(super) active: bool,
    /// Consecutive accepted explicit steps at the stability boundary.
    count: u32,
    /// ∂f_i/∂y_j, every row i and the dynamic columns j, stored by column (`jac[j][i]`:
    /// the products with it then run down whole columns, every row's sum in its own
    /// accumulator, instead of one dependent chain of sums a row), and the steps it has
    /// served (`None`: to form).
    jac: [[f64; N]; N],
    age: Option<u32>,
    /// The explicit step when the stiff mode took over.
    entry_h: f64,
    /// Accepted steps taken in the stiff mode.
    pub(super) steps: u64,
    /// Stiff steps in a row before the mode takes over: [`STIFF_STEPS`], doubled after
    /// each stiff stretch that handed back within [`STIFF_SHORT`] steps (a stiff but
    /// accuracy-held phase, the piston ringing on a cover's spring), reset after a
    /// stretch that paid.
    patience: u32,
    /// Steps of the stiff stretch under way.
    stretch: u32,
    /// Non-stiff explicit steps in a row.
    calm: u32,
}

/// An explicit step whose h·ρ (the step times the Jacobian's spectral radius estimated
/// from the last two stages, Hairer's test in DOPRI5) exceeds this sits on the
/// Dormand–Prince stability boundary (≈ 3.3 on the negative real axis).
const STIFF_H_RHO: f64 = 3.0;
/// Consecutive such steps before the stiff mode takes over.
const STIFF_STEPS: u32 = 20;
/// A stiff stretch this short did not pay for its Jacobian.
const STIFF_SHORT: u32 = 5;
/// The most explicit steps in a row the stiff mode waits for.
const STIFF_PATIENCE: u32 = 160;
/// Steps one Jacobian serves in the stiff mode (a W-method keeps its order with a stale
/// one; a rejected step forms a fresh one).
const JACOBIAN_REUSE: u32 = 20;
/// The stiff mode hands back to the explicit pair when its next step is less than this
/// many times the explicit step it replaced (a ROS34PW2 step costs four right-hand
/// sides and four solves against Dormand–Prince's six, but is of order 3, not 5).
const STIFF_GAIN: f64 = 1.0;

impl<const N: usize> Stiff<N> {
    pub(super) fn new() -> Self {
        Stiff {
            allowed: false,
            dynamic: N,
            active: false,
            count: 0,
            jac: [[0.0; N]; N],
            age: None,
            entry_h: 0.0,
            steps: 0,
            patience: STIFF_STEPS,
            stretch: 0,
            calm: 0,
        }
    }

    /// After a discontinuity the right-hand side may have changed its form (a contact, a
    /// valve): a new Jacobian, and a fresh count toward the stiff mode.
    pub(super) fn restart(&mut self) {
        self.age = None;
        self.count = 0;
    }

    /// Hairer's stiffness test after an accepted explicit step of size `h`: k7 and k6 are
    /// both at t + h, at `y_new` and at the sixth stage's state `ys`, so their difference
    /// over the states' estimates h·ρ. [`STIFF_STEPS`] (or `patience`) such steps in a row
    /// turn the stiff mode on; six non-stiff ones in a row end the count.
    pub(super) fn observe(
        &mut self,
        h: f64,
        k6: &[f64; N],
        k7: &[f64; N],
        ys: &[f64; N],
        y_new: &[f64; N],
    ) {
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..N {
            num += (k7[i] - k6[i]) * (k7[i] - k6[i]);
            den += (y_new[i] - ys[i]) * (y_new[i] - ys[i]);
        }
        if den > 0.0 && h * h * num > STIFF_H_RHO * STIFF_H_RHO * den {
            self.count += 1;
            self.calm = 0;
            if self.count >= self.patience {
                self.active = true;
                self.stretch = 0;
                self.entry_h = h;
                self.age = None;
                self.count = 0;
            }
        } else {
            self.calm += 1;
            if self.calm >= 6 {
                self.count = 0;
                self.calm = 0;
            }
        }
    }
}

impl<const N: usize> Integrator<N> {
    /// The Jacobian of the dynamic block at (t, y) by forward differences from the FSAL
    /// derivative there.
    fn jacobian<S: System<N>>(&mut self, sys: &S) {
        let n = self.stiff.dynamic;
        let mut yp = self.y;
        let mut fp = [0.0; N];
        for j in 0..n {
            let y = self.y[j];
            let delta = f64::EPSILON.sqrt() * y.abs().max(self.scale(j, y, y) / self.tol.rtol);
            yp[j] = y + delta;
            let delta = yp[j] - y;
            sys.rhs(self.t, &yp, &mut fp);
            yp[j] = y;
            // Every row, the quadratures' too: their dependence on the dynamic block
            // keeps W block lower-triangular and the linear invariants (the mass books
            // against the chambers) exact, as the explicit pair keeps them.
            for i in 0..N {
                self.stiff.jac[j][i] = (fp[i] - self.dy[i]) / delta;
            }
        }
        self.evaluations += n as u64;
        self.stiff.age = Some(0);
    }

    /// One accepted step of the Rosenbrock W-method ROS34PW2 (Rang & Angermann 2005:
    /// four stages, order 3 with an embedded order 2, L-stable and stiffly accurate, its
    /// order kept with an approximate Jacobian), not past `t_stop`; the dense output is
    /// the cubic Hermite interpolant of the step's ends.
    pub(super) fn rosenbrock_step<S: System<N>>(
        &mut self,
        sys: &S,
        t_stop: f64,
    ) -> Result<&Dense<N>, StepError> {
        let n = self.stiff.dynamic;
        let mut k = [[0.0; N]; 4];
        let (mut ys, mut fs, mut y_new, mut f_new) = ([0.0; N], [0.0; N], [0.0; N], [0.0; N]);
        loop {
            let (h, lands) = self.trial_step(t_stop)?;
            if self.stiff.age.is_none() {
                self.jacobian(sys);
            }
            let mut w = Lu::<N>::new(n);
            for i in 0..n {
                for j in 0..n {
                    w.a[i][j] = -h * ROS_GAMMA * self.stiff.jac[j][i];
                }
                w.a[i][i] += 1.0;
            }
            if !w.factor() {
                // A singular W: the explicit pair takes over.
                self.stiff.active = false;
                return self.step(sys, t_stop);
            }
            let (t, y) = (self.t, self.y);
            for stage in 0..4 {
                // f at the stage's state, plus h J Σ γ_ij k_j on the dynamic block.
                if stage == 0 {
                    fs = self.dy;
                } else {
                    for c in 0..N {
                        let mut sum = 0.0;
                        for j in 0..stage {
                            sum += ROS_A[stage][j] * k[j][c];
                        }
                        ys[c] = y[c] + sum;
                    }
                    sys.rhs(t + ROS_ALPHA[stage] * h, &ys, &mut fs);
                }
                let mut g = [0.0; N];
                for c in 0..n {
                    for j in 0..stage {
                        g[c] += ROS_G[stage][j] * k[j][c];
                    }
                }
                // J g, every row's sum over the columns in column order (as a row's
                // own loop would add them, so the same bits), the rows side by side.
                let mut jg = [0.0; N];
                for c in 0..n {
                    let (column, gc) = (&self.stiff.jac[c], g[c]);
                    for r in 0..N {
                        jg[r] += column[r] * gc;
                    }
                }
                let mut rhs = [0.0; N];
                for r in 0..N {
                    rhs[r] = h * fs[r] + h * jg[r];
                }
                w.solve(&mut rhs);
                // W's quadrature rows, [−hγ J_qd, I]: forward substitution.
                let mut jx = [0.0; N];
                for c in 0..n {
                    let (column, xc) = (&self.stiff.jac[c], rhs[c]);
                    for r in n..N {
                        jx[r] += column[r] * xc;
                    }
                }
                for r in n..N {
                    rhs[r] += h * ROS_GAMMA * jx[r];
                }
                k[stage] = rhs;
            }
            let mut err = 0.0;
            let mut finite = true;
            for c in 0..N {
                let mut sum = 0.0;
                let mut e = 0.0;
                for j in 0..4 {
                    sum += ROS_B[j] * k[j][c];
                    e += (ROS_B[j] - ROS_BHAT[j]) * k[j][c];
                }
                y_new[c] = y[c] + sum;
                let q = e / self.scale(c, y[c], y_new[c]);
                err += q * q;
                finite &= y_new[c].is_finite();
            }
            let t_new = if lands { t_stop } else { t + h };
            if finite {
                sys.rhs(t_new, &y_new, &mut f_new);
                finite = f_new.iter().all(|v| v.is_finite());
            }
            self.evaluations += 4;
            let err = (err / N as f64).sqrt();
            if !finite || !err.is_finite() {
                self.stiff.age = None;
                self.retry_smaller(t, h)?;
                continue;
            }
            let factor = step_factor(err, 1.0 / 3.0);
            if err <= 1.0 {
                let f0 = &self.dy;
                let r = &mut self.dense.r;
                for i in 0..N {
                    let dy = y_new[i] - y[i];
                    let bspl = h * f0[i] - dy;
                    r[0][i] = y[i];
                    r[1][i] = dy;
                    r[2][i] = bspl;
                    r[3][i] = dy - h * f_new[i] - bspl;
                    r[4][i] = 0.0;
                }
                self.accept(t, h, factor, t_new, y_new, f_new);
                self.stiff.steps += 1;
                let age = self.stiff.age.map_or(0, |a| a + 1);
                self.stiff.age = (age < JACOBIAN_REUSE).then_some(age);
                self.stiff.stretch += 1;
                if self.h.min(self.tol.max_step) < STIFF_GAIN * self.stiff.entry_h {
                    self.stiff.active = false;
                    self.stiff.count = 0;
                    self.stiff.patience = if self.stiff.stretch <= STIFF_SHORT {
                        (2 * self.stiff.patience).min(STIFF_PATIENCE)
                    } else {
                        STIFF_STEPS
                    };
                }
                return Ok(&self.dense);
            }
            self.reject(h, factor);
            if self.stiff.age != Some(0) {
                self.stiff.age = None;
            }
        }
    }
}

// ROS34PW2 (Rang & Angermann, BIT 45 (2005) 761–787), in the form
// (I − hγJ) k_i = h f(y0 + Σ a_ij k_j) + h J Σ γ_ij k_j, y1 = y0 + Σ b_i k_i.
const ROS_GAMMA: f64 = 4.358_665_215_084_59e-1;
const ROS_A: [[f64; 4]; 4] = [
    [0.0; 4],
    [8.717_330_430_169_18e-1, 0.0, 0.0, 0.0],
    [
        8.445_706_001_536_942e-1,
        -1.129_906_423_648_418_5e-1,
        0.0,
        0.0,
    ],
    [0.0, 0.0, 1.0, 0.0],
];
const ROS_ALPHA: [f64; 4] = [0.0, 8.717_330_430_169_18e-1, 7.315_799_577_888_524e-1, 1.0];
const ROS_G: [[f64; 4]; 4] = [
    [0.0; 4],
    [-8.717_330_430_169_18e-1, 0.0, 0.0, 0.0],
    [
        -9.033_805_701_304_408e-1,
        5.418_067_238_809_533e-2,
        0.0,
        0.0,
    ],
    [
        2.421_238_070_609_534_6e-1,
        -1.223_250_583_904_514_7,
        5.452_602_553_351_021e-1,
        0.0,
    ],
];
const ROS_B: [f64; 4] = [
    2.421_238_070_609_534_6e-1,
    -1.223_250_583_904_514_7,
    1.545_260_255_335_102,
    4.358_665_215_084_59e-1,
];
const ROS_BHAT: [f64; 4] = [
    3.781_090_314_581_937e-1,
    -9.604_229_221_242_318e-2,
    0.5,
    2.179_332_607_542_295e-1,
];

/// A small dense LU factorisation with partial pivoting of the leading `n × n` block;
/// the components from `n` on are solved with the identity.
struct Lu<const N: usize> {
    a: [[f64; N]; N],
    pivot: [usize; N],
    n: usize,
}

impl<const N: usize> Lu<N> {
    fn new(n: usize) -> Self {
        Lu {
            a: [[0.0; N]; N],
            pivot: [0; N],
            n,
        }
    }

    /// Factor in place; false if a pivot is zero or not finite.
    fn factor(&mut self) -> bool {
        let n = self.n;
        for k in 0..n {
            let mut p = k;
            for i in k + 1..n {
                if self.a[i][k].abs() > self.a[p][k].abs() {
                    p = i;
                }
            }
            let pivot = self.a[p][k];
            if pivot == 0.0 || !pivot.is_finite() {
                return false;
            }
            self.pivot[k] = p;
            self.a.swap(k, p);
            for i in k + 1..n {
                let m = self.a[i][k] / pivot;
                self.a[i][k] = m;
                for j in k + 1..n {
                    self.a[i][j] -= m * self.a[k][j];
                }
            }
        }
        true
    }

    /// Solve A x = b in place.
    fn solve(&self, b: &mut [f64; N]) {
        let n = self.n;
        // The row interchanges in order (whole rows were swapped, multipliers too),
        // then the two triangular solves.
        for k in 0..n {
            b.swap(k, self.pivot[k]);
        }
        for k in 0..n {
            for i in k + 1..n {
                b[i] -= self.a[i][k] * b[k];
            }
        }
        // Each unknown's sum kept in a register (the same subtractions in the same
        // order: the same bits), not stored and reloaded at every term.
        for k in (0..n).rev() {
            let mut x = b[k];
            for j in k + 1..n {
                x -= self.a[k][j] * b[j];
            }
            b[k] = x / self.a[k][k];
        }
    }
}

#[cfg(test)]
mod stiff_tests {
    use super::*;

    /// y0' = −λ (y0 − cos t), y1' = y0 (a quadrature of it): stiff for λ h ≫ 1, with
    /// the exact solution y0 = (λ² cos t + λ sin t) / (λ² + 1) + C e^(−λt).
    struct Relaxation {
        lambda: f64,
    }
    impl System<2> for Relaxation {
        fn rhs(&self, t: f64, y: &[f64; 2], dy: &mut [f64; 2]) {
            dy[0] = -self.lambda * (y[0] - t.cos());
            dy[1] = y[0];
        }
    }

    fn exact(lambda: f64, t: f64) -> [f64; 2] {
        let l2 = lambda * lambda;
        let c = 1.0 - l2 / (l2 + 1.0);
        let y0 = (l2 * t.cos() + lambda * t.sin()) / (l2 + 1.0) + c * (-lambda * t).exp();
        let y1 = (l2 * t.sin() - lambda * t.cos() + lambda) / (l2 + 1.0)
            + c * (1.0 - (-lambda * t).exp()) / lambda;
        [y0, y1]
    }

    fn run(lambda: f64, rtol: f64, stiff: bool) -> (Integrator<2>, f64) {
        let sys = Relaxation { lambda };
        let tol = Tolerances {
            rtol,
            atol: [rtol; 32],
            weight: [1.0; 32],
            max_step: 1.0,
            min_step: 1e-14,
        };
        let mut it = Integrator::new(&sys, 0.0, [1.0, 0.0], tol);
        it.keep_step_memory();
        if stiff {
            it.allow_stiff(1);
        }
        let mut worst: f64 = 0.0;
        while it.t < 10.0 {
            it.step(&sys, 10.0).unwrap();
            let e = exact(lambda, it.t);
            worst = worst
                .max((it.y[0] - e[0]).abs())
                .max((it.y[1] - e[1]).abs());
        }
        (it, worst)
    }

    #[test]
    fn a_stiff_relaxation_is_taken_over_by_the_rosenbrock_method() {
        let (explicit, e_explicit) = run(1e4, 1e-6, false);
        let (stiff, e_stiff) = run(1e4, 1e-6, true);
        // Dormand–Prince is held to h ≈ 3.3 / λ: ~10⁴ steps over 10 s.
        assert!(explicit.steps > 9_000, "{}", explicit.steps);
        assert!(stiff.stiff_steps() > 0);
        assert!(
            stiff.evaluations * 20 < explicit.evaluations,
            "{} against {}",
            stiff.evaluations,
            explicit.evaluations
        );
        // Both within a small multiple of the tolerance of the exact solution.
        assert!(e_explicit < 1e-5, "{e_explicit}");
        assert!(e_stiff < 1e-5, "{e_stiff}");
    }

    #[test]
    fn the_rosenbrock_method_is_of_order_three() {
        // Fixed steps of the W-method alone (in the stiff mode from the start, its step
        // controller off by a huge tolerance): the error at t = 1 falls by 2³ per halving.
        let sys = Relaxation { lambda: 2.0 };
        let error = |h: f64| {
            let tol = Tolerances {
                rtol: 1e3,
                atol: [1e3; 32],
                weight: [1.0; 32],
                max_step: h,
                min_step: 1e-14,
            };
            let mut it = Integrator::new(&sys, 0.0, [1.0, 0.0], tol);
            it.allow_stiff(1);
            it.stiff.active = true;
            it.stiff.entry_h = 0.0;
            while it.t < 1.0 - 1e-12 {
                it.h = h;
                it.step(&sys, 1.0).unwrap();
            }
            assert_eq!(it.stiff_steps(), it.steps);
            let e = exact(2.0, 1.0);
            (it.y[0] - e[0]).abs().max((it.y[1] - e[1]).abs())
        };
        let (e1, e2, e3) = (error(0.02), error(0.01), error(0.005));
        for ratio in [e1 / e2, e2 / e3] {
            assert!((6.5..10.0).contains(&ratio), "{e1} {e2} {e3}");
        }
    }
}
