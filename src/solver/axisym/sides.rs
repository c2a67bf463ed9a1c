//! The Riemann sides of a chamber's cells as a structure of arrays (the cells' only
//! primitive states: order 2 keeps just the first four quantities): one
//! array per quantity of [`RiemannSide`], so the four neighbouring cells that a flux
//! batch needs load as one SIMD vector per quantity (axially: four rings of one row;
//! radially: four consecutive rings), and a refresh stores its four cells the same way,
//! instead of gathering and scattering them field by field.

use super::euler::{Primitive, RiemannSide, SideLanes, LANES};
use super::muscl::PrimLanes;
use wide::f64x4;

/// The quantities of a side, in the order of the arrays.
const FIELDS: usize = 9;

/// Every cell's side, one array per quantity (cell index `iz · nr + ir`).
#[derive(Debug, Clone, Default)]
pub struct SideArrays {
    fields: [Vec<f64>; FIELDS],
}

/// Four values from `at`.
#[inline(always)]
pub fn load(values: &[f64], at: usize) -> f64x4 {
    let four: [f64; LANES] = values[at..at + LANES]
        .try_into()
        .expect("a range of LANES values");
    f64x4::new(four)
}

impl SideArrays {
    /// Hold `cells` cells (new ones zero).
    pub fn resize(&mut self, cells: usize) {
        for field in &mut self.fields {
            field.resize(cells, 0.0);
        }
    }

    /// A read view of every cell.
    pub fn view(&self) -> SidesRef<'_> {
        SidesRef {
            fields: std::array::from_fn(|k| self.fields[k].as_slice()),
        }
    }

    /// One cell's side.
    pub fn get(&self, cell: usize) -> RiemannSide {
        self.view().get(cell)
    }

    /// A writable view of every cell, `per_row` cells to a row.
    pub fn view_mut(&mut self, per_row: usize) -> SidesMut<'_> {
        let [a, b, c, d, e, f, g, h, i] = &mut self.fields;
        SidesMut {
            fields: [a, b, c, d, e, f, g, h, i].map(|v| v.as_mut_slice()),
            per_row,
        }
    }
}

/// A read view of a run of cells of a [`SideArrays`] (indices relative to its start).
#[derive(Clone, Copy)]
pub struct SidesRef<'a> {
    fields: [&'a [f64]; FIELDS],
}

impl SidesRef<'_> {
    /// One cell's side.
    pub fn get(&self, cell: usize) -> RiemannSide {
        let f = &self.fields;
        RiemannSide {
            rho: f[0][cell],
            u_z: f[1][cell],
            u_r: f[2][cell],
            p: f[3][cell],
            e: f[4][cell],
            a: f[5][cell],
            sqrt_rho: f[6][cell],
            h: f[7][cell],
            e_per_mass: f[8][cell],
        }
    }

    /// The sides of the four cells from `first`, in lanes.
    #[inline(always)]
    pub fn lanes_at(&self, first: usize) -> SideLanes {
        let f = &self.fields;
        SideLanes {
            rho: load(f[0], first),
            u_z: load(f[1], first),
            u_r: load(f[2], first),
            p: load(f[3], first),
            e: load(f[4], first),
            a: load(f[5], first),
            sqrt_rho: load(f[6], first),
            h: load(f[7], first),
            e_per_mass: load(f[8], first),
        }
    }

    /// The primitive states (the first four quantities) of the four cells from `first`,
    /// in lanes: all that order 2 keeps of its cells and face states.
    #[inline(always)]
    pub fn prim_lanes_at(&self, first: usize) -> PrimLanes {
        let f = &self.fields;
        PrimLanes {
            rho: load(f[0], first),
            u_z: load(f[1], first),
            u_r: load(f[2], first),
            p: load(f[3], first),
        }
    }

    /// The primitive states of four cells anywhere, in lanes.
    #[inline(always)]
    pub fn prim_lanes(&self, cells: [usize; LANES]) -> PrimLanes {
        let lane = |k: usize| self.gather(k, cells);
        PrimLanes {
            rho: lane(0),
            u_z: lane(1),
            u_r: lane(2),
            p: lane(3),
        }
    }

    /// Quantity `k` of four cells anywhere, in lanes.
    #[inline(always)]
    fn gather(&self, k: usize, cells: [usize; LANES]) -> f64x4 {
        let v = self.fields[k];
        f64x4::new(cells.map(|c| v[c]))
    }

    /// Every cell's density (kg/m³).
    pub fn densities(&self) -> &[f64] {
        self.fields[0]
    }

    /// Every cell's pressure (Pa).
    pub fn pressures(&self) -> &[f64] {
        self.fields[3]
    }

    /// One cell's primitive state.
    pub fn primitive(&self, cell: usize) -> Primitive {
        let f = &self.fields;
        Primitive {
            rho: f[0][cell],
            u_z: f[1][cell],
            u_r: f[2][cell],
            p: f[3][cell],
        }
    }

    /// The sides of four cells anywhere, in lanes.
    #[inline(always)]
    pub fn lanes(&self, cells: [usize; LANES]) -> SideLanes {
        let lane = |k: usize| self.gather(k, cells);
        SideLanes {
            rho: lane(0),
            u_z: lane(1),
            u_r: lane(2),
            p: lane(3),
            e: lane(4),
            a: lane(5),
            sqrt_rho: lane(6),
            h: lane(7),
            e_per_mass: lane(8),
        }
    }
}

/// A writable run of rows of a [`SideArrays`] (cell indices relative to its start).
pub struct SidesMut<'a> {
    fields: [&'a mut [f64]; FIELDS],
    per_row: usize,
}

impl<'a> SidesMut<'a> {
    /// Whether it holds no cells.
    pub fn is_empty(&self) -> bool {
        self.fields[0].is_empty()
    }

    /// A read view of its cells (same indices).
    pub fn view(&self) -> SidesRef<'_> {
        SidesRef {
            fields: std::array::from_fn(|k| &*self.fields[k]),
        }
    }

    /// Split before row `row`.
    pub fn split_at_row(self, row: usize) -> (SidesMut<'a>, SidesMut<'a>) {
        let at = row * self.per_row;
        let mut low: [&'a mut [f64]; FIELDS] = Default::default();
        let mut high: [&'a mut [f64]; FIELDS] = Default::default();
        for (k, field) in self.fields.into_iter().enumerate() {
            let (a, b) = field.split_at_mut(at.min(field.len()));
            low[k] = a;
            high[k] = b;
        }
        let per_row = self.per_row;
        (
            SidesMut {
                fields: low,
                per_row,
            },
            SidesMut {
                fields: high,
                per_row,
            },
        )
    }

    /// Store four cells' sides from `first`.
    #[inline(always)]
    pub fn store_lanes(&mut self, first: usize, s: &SideLanes) {
        let values = [
            s.rho,
            s.u_z,
            s.u_r,
            s.p,
            s.e,
            s.a,
            s.sqrt_rho,
            s.h,
            s.e_per_mass,
        ];
        self.store_fields(first, values);
    }

    /// Store four cells' primitive states (the first four quantities) from `first`.
    #[inline(always)]
    pub fn store_prim_lanes(&mut self, first: usize, w: &PrimLanes) {
        self.store_fields(first, [w.rho, w.u_z, w.u_r, w.p]);
    }

    /// Store the first `N` quantities of four cells from `first`.
    #[inline(always)]
    fn store_fields<const N: usize>(&mut self, first: usize, values: [f64x4; N]) {
        for (field, v) in self.fields.iter_mut().zip(values) {
            let dst: &mut [f64; LANES] = (&mut field[first..first + LANES])
                .try_into()
                .expect("a range of LANES values");
            *dst = v.to_array();
        }
    }

    /// Store one cell's primitive state.
    #[inline(always)]
    pub fn set_primitive(&mut self, cell: usize, w: &Primitive) {
        for (field, v) in self.fields.iter_mut().zip([w.rho, w.u_z, w.u_r, w.p]) {
            field[cell] = v;
        }
    }

    /// Store one cell's side.
    #[inline(always)]
    pub fn set(&mut self, cell: usize, s: &RiemannSide) {
        let values = [
            s.rho,
            s.u_z,
            s.u_r,
            s.p,
            s.e,
            s.a,
            s.sqrt_rho,
            s.h,
            s.e_per_mass,
        ];
        for (field, v) in self.fields.iter_mut().zip(values) {
            field[cell] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(x: f64) -> RiemannSide {
        RiemannSide {
            rho: x,
            u_z: x + 1.0,
            u_r: x + 2.0,
            p: x + 3.0,
            e: x + 4.0,
            a: x + 5.0,
            sqrt_rho: x + 6.0,
            h: x + 7.0,
            e_per_mass: x + 8.0,
        }
    }

    /// What is stored one by one or four at a time reads back the same, in lanes from
    /// any start and from any four cells, across a split view.
    #[test]
    fn sides_round_trip_through_lanes_and_splits() {
        let mut arrays = SideArrays::default();
        arrays.resize(12);
        {
            let (mut low, mut high) = arrays.view_mut(4).split_at_row(1);
            for cell in 0..4 {
                low.set(cell, &side(10.0 * cell as f64));
            }
            let four = SideLanes::gather(&[side(40.0), side(50.0), side(60.0), side(70.0)]);
            high.store_lanes(0, &four);
            for cell in 4..8 {
                high.set(cell, &side(10.0 * (cell + 4) as f64));
            }
        }
        for cell in 0..12 {
            assert_eq!(arrays.get(cell), side(10.0 * cell as f64), "cell {cell}");
        }
        let at = arrays.view().lanes_at(3);
        assert_eq!(at.rho.to_array(), [30.0, 40.0, 50.0, 60.0]);
        assert_eq!(at.e_per_mass.to_array(), [38.0, 48.0, 58.0, 68.0]);
        let any = arrays.view().lanes([11, 0, 5, 5]);
        assert_eq!(any.u_r.to_array(), [112.0, 2.0, 52.0, 52.0]);
    }
}
