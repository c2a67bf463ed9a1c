//! The split of a pass over the rows between the two threads of a chamber's team.

use super::{Chamber, Found, PARALLEL_MIN_CELLS};
use crate::solver::axisym::sides::SidesMut;
use crate::solver::axisym::team::Team;
use crate::solver::SolverError;
use std::ops::Range;

impl Chamber {
    /// Where to split the rows between the two threads of the chamber's team: a
    /// chamber with a team and at least [`PARALLEL_MIN_CELLS`] cells.
    fn halves(&self) -> Option<(&Team, usize)> {
        let team = self.team.as_deref()?;
        (self.nz >= 2 && self.cells() >= PARALLEL_MIN_CELLS).then_some((team, self.nz / 2))
    }

    /// Run `work(rows, a, b)` over all rows: on two halves at once when
    /// [`Chamber::halves`] says so, else in one go. `a` and `b` are per-cell storage
    /// (`()` for none) split between the halves. Returns the larger of the halves'
    /// findings, or the first half's error before the second's. The halves do the same
    /// arithmetic as one pass, so the results do not depend on the split.
    pub(super) fn over_rows<A: RowSplit, B: RowSplit>(
        &self,
        a: A,
        b: B,
        work: impl Fn(Range<usize>, A, B) -> Result<Found, SolverError> + Sync,
    ) -> Result<Found, SolverError> {
        let nz = self.nz;
        match self.halves() {
            Some((team, m)) => {
                let (a0, a1) = a.split_at_row(m);
                let (b0, b1) = b.split_at_row(m);
                let work = &work;
                let (r0, r1) = team.join(|| work(0..m, a0, b0), || work(m..nz, a1, b1));
                Ok(r0?.max(r1?))
            }
            None => work(0..nz, a, b),
        }
    }
}

/// Per-cell storage that [`Chamber::over_rows`] splits between two threads by rows.
pub(super) trait RowSplit: Send + Sized {
    /// Split before row `row`.
    fn split_at_row(self, row: usize) -> (Self, Self);
}

/// A slice of per-cell items, the second field per row.
pub(super) struct Rows<'a, T>(pub(super) &'a mut [T], pub(super) usize);

impl<T: Send> RowSplit for Rows<'_, T> {
    fn split_at_row(self, row: usize) -> (Self, Self) {
        let (low, high) = self.0.split_at_mut((row * self.1).min(self.0.len()));
        (Rows(low, self.1), Rows(high, self.1))
    }
}

impl<A: RowSplit, B: RowSplit> RowSplit for (A, B) {
    fn split_at_row(self, row: usize) -> (Self, Self) {
        let ((a0, a1), (b0, b1)) = (self.0.split_at_row(row), self.1.split_at_row(row));
        ((a0, b0), (a1, b1))
    }
}

impl RowSplit for () {
    fn split_at_row(self, _: usize) -> (Self, Self) {
        ((), ())
    }
}

impl RowSplit for SidesMut<'_> {
    fn split_at_row(self, row: usize) -> (Self, Self) {
        SidesMut::split_at_row(self, row)
    }
}
