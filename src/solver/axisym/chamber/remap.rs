//! The conservative remap onto a new axial cell count when the cells leave their band.

use super::{Chamber, REMAP_BAND};

impl Chamber {
    /// Whether a chamber of `length` (m) is remapped: its cells outside
    /// [`REMAP_BAND`], and another cell count wanted.
    pub(super) fn remap_due(&self, length: f64) -> bool {
        let ratio = length / self.nz as f64 / self.scheme.cell_size;
        !(REMAP_BAND.0..=REMAP_BAND.1).contains(&ratio) && self.target_cells(length) != self.nz
    }

    pub(super) fn remap_if_needed(&mut self) {
        let length = self.length();
        if self.remap_due(length) {
            self.remap(self.target_cells(length));
            self.fresh = false;
        }
    }

    /// Conservative remap of every radial column onto `nz_new` uniform axial cells:
    /// each new cell takes the overlap-weighted old averages, so Σ U·V is kept to
    /// round-off and every new state is a convex mix of old ones.
    pub(super) fn remap(&mut self, nz_new: usize) {
        let (nr, nz_old) = (self.nr, self.nz);
        let old = std::mem::take(&mut self.cons);
        let ratio = nz_new as f64 / nz_old as f64; // old cell length in new-cell units
        let mut new = vec![[0.0; 4]; nz_new * nr];
        // Sweep the overlaps of old cell k = [k, k+1]·(1/nz_old) and new cell m.
        let (mut k, mut m) = (0usize, 0usize);
        let mut pos = 0.0; // in new-cell units
        while k < nz_old && m < nz_new {
            let old_end = (k + 1) as f64 * ratio;
            let new_end = (m + 1) as f64;
            let end = old_end.min(new_end);
            let frac = end - pos; // overlap length in new-cell units
            for ir in 0..nr {
                let (src, dst) = (&old[k * nr + ir], &mut new[m * nr + ir]);
                for c in 0..4 {
                    dst[c] += src[c] * frac;
                }
            }
            pos = end;
            if old_end <= new_end {
                k += 1;
            }
            if new_end <= old_end {
                m += 1;
            }
        }
        self.cons = new;
        self.resize(nz_new);
    }
}
