//! The SIMD batches shared by the sweeps: face fluxes [`LANES`] at a time from two
//! sides' arrays, and each thread's scratch of face fluxes.

use crate::solver::axisym::euler::{Conserved, IdealGas, LANES};
use crate::solver::axisym::sides::SidesRef;

/// The fluxes of `out.len()` faces at grid speed 0 from sides, [`LANES`] at a time:
/// face `i` between cell `left.1 + i` of `left.0` and cell `right.1 + i` of `right.0`
/// (with `derive`, from their primitive states only, the rest derived here). Whole
/// batches load their sides as vectors; a last partial batch repeats its last face in
/// the spare lanes.
#[inline(always)]
pub(super) fn batch_side_fluxes(
    gas: &IdealGas,
    normal: usize,
    derive: bool,
    (left, left_at): (SidesRef<'_>, usize),
    (right, right_at): (SidesRef<'_>, usize),
    out: &mut [Conserved],
) {
    let count = out.len();
    for (batch, chunk) in out.chunks_mut(LANES).enumerate() {
        let first = batch * LANES;
        let whole = first + LANES <= count;
        let face = |lane: usize| (first + lane).min(count - 1);
        let cells = |base: usize| std::array::from_fn(|lane| base + face(lane));
        let (l, r) = if derive {
            let (l, r) = if whole {
                (
                    left.prim_lanes_at(left_at + first),
                    right.prim_lanes_at(right_at + first),
                )
            } else {
                (
                    left.prim_lanes(cells(left_at)),
                    right.prim_lanes(cells(right_at)),
                )
            };
            (l.sides(gas), r.sides(gas))
        } else if whole {
            (
                left.lanes_at(left_at + first),
                right.lanes_at(right_at + first),
            )
        } else {
            (left.lanes(cells(left_at)), right.lanes(cells(right_at)))
        };
        let fluxes = gas.hllc_flux_x4_lanes(&l, &r, normal, [0.0; LANES]);
        for (dst, src) in chunk.iter_mut().zip(&fluxes) {
            *dst = *src;
        }
    }
}

thread_local! {
    /// Each thread's face fluxes for the sweeps, kept between sweeps so that none
    /// allocates (or zeroes) a buffer.
    static FLUX_SCRATCH: std::cell::RefCell<Vec<Conserved>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// `work` on this thread's scratch of `len` fluxes (stale values: `work` writes every
/// flux it reads).
pub(super) fn with_scratch<R>(len: usize, work: impl FnOnce(&mut [Conserved]) -> R) -> R {
    FLUX_SCRATCH.with_borrow_mut(|scratch| {
        if scratch.len() < len {
            scratch.resize(len, [0.0; 4]);
        }
        work(&mut scratch[..len])
    })
}
