//! CMA-ES (Hansen's covariance matrix adaptation evolution strategy) under Deb's
//! feasibility rules, with restarts of a doubled population (IPOP). The global phase of
//! the default search ([`super::global`]).
//!
//! Why: the damper's feasible set is a few thin sheets in the design box. A simplex or a
//! finite-difference model shrinks to the sheet's thickness and then crawls along it;
//! CMA-ES learns the sheet's orientation in its covariance (short across, long along), so
//! its steps along the sheet stay long. Ranking each generation by Deb's rules (feasible
//! by objective, then infeasible by violation) needs no penalty weight: the infeasible
//! samples closest to feasibility pull the mean onto a sheet, the feasible ones along it.
//!
//! Everything is in unit coordinates; a sample outside `[0, 1]ⁿ` is scored (and enters
//! the update) at its projection onto the box, so a bound is reached exactly. Each
//! generation is one parallel batch. Standard parameters (Hansen, "The CMA Evolution
//! Strategy: A Tutorial", 2016, table 1).

use super::problem::{Score, Session};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::cmp::Ordering;

/// How one CMA-ES run is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct CmaOptions {
    /// Initial step size (unit coordinates).
    pub sigma: f64,
    /// Population of the first run (0 = `4 + ⌊3 ln n⌋`); each restart doubles it.
    pub population: usize,
    /// A run ends when `σ · √(largest eigenvalue of C)` falls below this.
    pub tolerance: f64,
    /// A run ends after this many generations without a better best (Deb's rules).
    pub stagnation: usize,
    pub seed: u64,
    /// Restart from a uniformly random point instead of the best design.
    pub restart_random: bool,
}

impl Default for CmaOptions {
    fn default() -> Self {
        CmaOptions {
            sigma: 0.3,
            population: 0,
            tolerance: 1e-5,
            stagnation: 30,
            seed: 0,
            restart_random: false,
        }
    }
}

fn standard_normal(rng: &mut StdRng) -> f64 {
    // Box–Muller: two uniforms in (0, 1].
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The strategy's state.
struct Cma {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mueff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
    mean: DVector<f64>,
    sigma: f64,
    c: DMatrix<f64>,
    pc: DVector<f64>,
    ps: DVector<f64>,
    /// Eigenvectors (columns) and square roots of the eigenvalues of `c`.
    b: DMatrix<f64>,
    d: DVector<f64>,
    generation: usize,
}

impl Cma {
    fn new(mean: Vec<f64>, sigma: f64, lambda: usize) -> Cma {
        let n = mean.len();
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (0..mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - ((i + 1) as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Cma {
            n,
            lambda,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
            mean: DVector::from_vec(mean),
            sigma,
            c: DMatrix::identity(n, n),
            pc: DVector::zeros(n),
            ps: DVector::zeros(n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            generation: 0,
        }
    }

    /// λ samples, projected onto the box.
    fn sample(&self, rng: &mut StdRng) -> Vec<DVector<f64>> {
        (0..self.lambda)
            .map(|_| {
                let z = DVector::from_fn(self.n, |_, _| standard_normal(rng));
                let y = &self.b * z.component_mul(&self.d);
                (&self.mean + y * self.sigma).map(|x| x.clamp(0.0, 1.0))
            })
            .collect()
    }

    /// Update from the samples sorted best first.
    fn update(&mut self, sorted: &[&DVector<f64>]) {
        let old = self.mean.clone();
        let mut mean = DVector::zeros(self.n);
        for (w, x) in self.weights.iter().zip(sorted) {
            mean += *x * *w;
        }
        self.mean = mean;
        let y_w = (&self.mean - &old) / self.sigma;
        // C^{-1/2} y_w = B D⁻¹ Bᵀ y_w
        let inv_sqrt = {
            let t = self.b.transpose() * &y_w;
            &self.b * t.component_div(&self.d)
        };
        self.ps =
            &self.ps * (1.0 - self.cs) + inv_sqrt * (self.cs * (2.0 - self.cs) * self.mueff).sqrt();
        self.generation += 1;
        let norm_ps = self.ps.norm();
        let hsig =
            norm_ps / (1.0 - (1.0 - self.cs).powi(2 * self.generation as i32)).sqrt() / self.chi_n
                < 1.4 + 2.0 / (self.n as f64 + 1.0);
        let h = if hsig { 1.0 } else { 0.0 };
        self.pc = &self.pc * (1.0 - self.cc)
            + &y_w * (h * (self.cc * (2.0 - self.cc) * self.mueff).sqrt());
        let mut rank_mu = DMatrix::zeros(self.n, self.n);
        for (w, x) in self.weights.iter().zip(sorted) {
            let y = (*x - &old) / self.sigma;
            rank_mu += &y * y.transpose() * *w;
        }
        let correction = (1.0 - h) * self.cc * (2.0 - self.cc);
        self.c = &self.c * (1.0 - self.c1 - self.cmu)
            + (&self.pc * self.pc.transpose() + &self.c * correction) * self.c1
            + rank_mu * self.cmu;
        self.sigma *= ((self.cs / self.damps) * (norm_ps / self.chi_n - 1.0)).exp();
        self.sigma = self.sigma.min(1.0);
        self.decompose();
    }

    fn decompose(&mut self) {
        // Keep C symmetric against rounding before the eigen-decomposition.
        let sym = (&self.c + self.c.transpose()) * 0.5;
        let eigen = sym.symmetric_eigen();
        self.b = eigen.eigenvectors;
        self.d = eigen.eigenvalues.map(|e| e.max(1e-20).sqrt());
        self.c = &self.b * DMatrix::from_diagonal(&self.d.map(|d| d * d)) * self.b.transpose();
    }

    /// Largest standard deviation of the search distribution along any axis.
    fn spread(&self) -> f64 {
        self.sigma * self.d.max()
    }
}

/// Run CMA-ES from `start` (unit coordinates) until the session stops taking designs or
/// fewer than `keep` evaluations of the budget are left, restarting with a doubled
/// population from the best design when a run converges or stagnates. The first run
/// starts at `start`; each restart at the best design so far with the initial step.
pub fn run(session: &Session, start: Vec<f64>, keep: usize, options: &CmaOptions) {
    let n = session.dimension();
    let mut rng = StdRng::seed_from_u64(options.seed ^ 0x00C3_A0E5);
    let mut lambda = if options.population == 0 {
        4 + (3.0 * (n as f64).ln()).floor() as usize
    } else {
        options.population
    }
    .max(4);
    let mut mean = start;
    let stop_at = session.max_evaluations().saturating_sub(keep);
    'runs: loop {
        let mut cma = Cma::new(mean.clone(), options.sigma, lambda);
        let mut best: Option<Score> = None;
        let mut since = 0;
        loop {
            if session.evaluations() + cma.lambda > stop_at {
                break 'runs;
            }
            let samples = cma.sample(&mut rng);
            let points: Vec<Vec<f64>> = samples
                .iter()
                .map(|x| x.iter().copied().collect())
                .collect();
            let Ok(scores) = session.score_unit(&points) else {
                break 'runs;
            };
            let mut order: Vec<usize> = (0..samples.len()).collect();
            order.sort_by(|&a, &b| scores[a].deb_cmp(&scores[b]).then(Ordering::Equal));
            let top = &scores[order[0]];
            if best
                .as_ref()
                .is_none_or(|b| top.deb_cmp(b) == Ordering::Less)
            {
                best = Some(top.clone());
                since = 0;
            } else {
                since += 1;
            }
            let sorted: Vec<&DVector<f64>> = order.iter().map(|&i| &samples[i]).collect();
            cma.update(&sorted);
            if cma.spread() < options.tolerance || since >= options.stagnation {
                break;
            }
        }
        if options.restart_random {
            mean = (0..n).map(|_| rng.random::<f64>()).collect();
        } else {
            match session.best_unit() {
                Some((z, _)) => mean = z,
                None => break,
            }
        }
        lambda *= 2;
    }
}
