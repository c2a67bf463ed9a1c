//! Sweeps for design-of-experiments batch jobs: a full-factorial grid or a Latin hypercube,
//! scored in batches (each batch runs in parallel on the evaluator).

use super::problem::Session;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// How a sweep places its samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SweepKind {
    /// Full factorial: k levels per variable (bounds included), the largest k with
    /// kⁿ ≤ samples; the last variable varies fastest.
    Grid,
    /// Latin hypercube: each variable's range cut into `samples` equal strata, each
    /// stratum sampled once, the pairing random (seeded).
    #[default]
    Lhs,
}

/// Designs scored per batch (progress and cancel act between batches).
pub const BATCH: usize = 64;

/// Levels per variable of a grid of at most `samples` points in `dimension` variables.
pub fn grid_levels(dimension: usize, samples: usize) -> usize {
    let mut k = 1usize;
    while (k + 1)
        .checked_pow(dimension as u32)
        .is_some_and(|total| total <= samples)
    {
        k += 1;
    }
    k
}

/// The sample points of a sweep in unit coordinates, in evaluation order.
pub fn unit_points(kind: SweepKind, dimension: usize, samples: usize, seed: u64) -> Vec<Vec<f64>> {
    match kind {
        SweepKind::Grid => grid(dimension, grid_levels(dimension, samples)),
        SweepKind::Lhs => latin_hypercube(dimension, samples, seed),
    }
}

fn grid(dimension: usize, levels: usize) -> Vec<Vec<f64>> {
    let level = |i: usize| {
        if levels == 1 {
            0.5
        } else {
            i as f64 / (levels - 1) as f64
        }
    };
    let total = levels.pow(dimension as u32);
    (0..total)
        .map(|mut k| {
            let mut z = vec![0.0; dimension];
            for slot in z.iter_mut().rev() {
                *slot = level(k % levels);
                k /= levels;
            }
            z
        })
        .collect()
}

fn latin_hypercube(dimension: usize, samples: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut points = vec![vec![0.0; dimension]; samples];
    for d in 0..dimension {
        let mut strata: Vec<usize> = (0..samples).collect();
        strata.shuffle(&mut rng);
        for (point, stratum) in points.iter_mut().zip(strata) {
            point[d] = (stratum as f64 + rng.random::<f64>()) / samples as f64;
        }
    }
    points
}

/// Score every point of the sweep, batch by batch, until done, the cap, or a cancel.
pub fn run(session: &Session, kind: SweepKind, samples: usize, seed: u64) {
    let points = unit_points(kind, session.dimension(), samples, seed);
    for batch in points.chunks(BATCH) {
        if session.score_unit(batch).is_err() {
            return;
        }
    }
}

/// Score the start design and a Latin hypercube of `samples` designs (seed 0) in one
/// batch, then start the search from the best of them: a space-filling first look for the
/// local methods on a landscape with several basins. Nothing happens for `samples = 0`.
pub fn presample(session: &Session, samples: usize) {
    if samples == 0 {
        return;
    }
    let mut points = vec![session.initial_unit()];
    points.extend(unit_points(SweepKind::Lhs, session.dimension(), samples, 0));
    if session.score_unit(&points).is_ok() {
        session.start_from_best();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latin_hypercube_hits_every_stratum_once() {
        let n = 50;
        let points = unit_points(SweepKind::Lhs, 3, n, 7);
        assert_eq!(points.len(), n);
        for d in 0..3 {
            let mut strata: Vec<usize> = points
                .iter()
                .map(|p| (p[d] * n as f64).floor() as usize)
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..n).collect::<Vec<_>>());
        }
        assert_eq!(points, unit_points(SweepKind::Lhs, 3, n, 7));
        assert_ne!(points, unit_points(SweepKind::Lhs, 3, n, 8));
    }

    #[test]
    fn grid_is_full_factorial_with_bounds() {
        assert_eq!(grid_levels(3, 1000), 10);
        assert_eq!(grid_levels(3, 999), 9);
        assert_eq!(grid_levels(2, 3), 1);
        let points = unit_points(SweepKind::Grid, 2, 9, 0);
        assert_eq!(points.len(), 9);
        assert_eq!(points[0], vec![0.0, 0.0]);
        assert_eq!(points[1], vec![0.0, 0.5]);
        assert_eq!(points[8], vec![1.0, 1.0]);
    }
}
