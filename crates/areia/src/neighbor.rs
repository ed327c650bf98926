//! Contact search: the O(N²) brute force and the report's cell grid (SPEC §2).
//!
//! Both produce the same list of touching pairs `[i, j]` with `i < j`
//! (overlap ξ > 0, not both frozen), in different orders.

use crate::math::{Dim, Vector};
use crate::particles::Particles;

/// A touching pair of particle slots, `i < j`.
pub type Pair = [u32; 2];

/// True when slots `i` and `j` overlap and are not both frozen.
#[inline]
fn touching<D: Dim>(p: &Particles<D>, i: usize, j: usize) -> bool {
    if p.frozen[i] && p.frozen[j] {
        return false;
    }
    let rs = p.radius[i] + p.radius[j];
    (p.pos[j] - p.pos[i]).length_squared() < rs * rs
}

#[inline]
fn ordered(i: usize, j: usize) -> Pair {
    if i < j {
        [i as u32, j as u32]
    } else {
        [j as u32, i as u32]
    }
}

/// Tests every pair: N(N−1)/2 distance checks per call.
pub fn brute_force<D: Dim>(p: &Particles<D>, out: &mut Vec<Pair>) {
    out.clear();
    let n = p.len();
    for i in 0..n {
        for j in i + 1..n {
            if touching(p, i, j) {
                out.push([i as u32, j as u32]);
            }
        }
    }
}

/// The report's cell grid ("hash table"): the box is cut into cells of side
/// ≥ the requested size (≥ 2 R_max, so touching particles are in the same or
/// adjacent cells); a particle with centre x lies in cell
/// `c_k = ⌊(x_k − min_k)/h_k⌋`; the cell's flat index is `i·m_y + j` in 2D
/// and `(i·m_y + j)·m_z + k` in 3D (the report's `p(i, j) = i·m + j`).
///
/// The per-cell lists of particle indices are stored as one array sorted by
/// cell (counting sort), rebuilt from scratch at every call, with no
/// allocation once the buffers have grown. Pairs are found through a half
/// stencil (each adjacent cell pair visited once).
#[derive(Clone, Debug)]
pub struct CellGrid<D: Dim> {
    min: D::Vector,
    inv_h: [f64; 3],
    h: [f64; 3],
    dims: [usize; 3],
    start: Vec<u32>,
    sorted: Vec<u32>,
    cell_of: Vec<u32>,
}

/// Why a [`CellGrid`] cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The box has a non-positive or non-finite extent.
    #[error("the box has a non-positive extent along axis {axis}")]
    EmptyBox {
        /// Axis index (0 = x).
        axis: usize,
    },
    /// The requested cell size is not positive or not finite.
    #[error("cell size must be positive and finite, got {0}")]
    BadCellSize(f64),
    /// Too many cells for memory.
    #[error("the grid would have {0} cells; use a larger cell size")]
    TooManyCells(u128),
}

impl<D: Dim> CellGrid<D> {
    /// A grid over the box `[min, max]` with cells of side at least `cell`.
    pub fn new(min: D::Vector, max: D::Vector, cell: f64) -> Result<Self, GridError> {
        if !(cell > 0.0 && cell.is_finite()) {
            return Err(GridError::BadCellSize(cell));
        }
        let mut dims = [1usize; 3];
        let mut h = [1.0; 3];
        let mut inv_h = [0.0; 3];
        let mut total: u128 = 1;
        for k in 0..D::DIM {
            let len = max.get(k) - min.get(k);
            if !(len > 0.0 && len.is_finite()) {
                return Err(GridError::EmptyBox { axis: k });
            }
            let m = ((len / cell).floor() as u128).max(1);
            total = total.saturating_mul(m);
            dims[k] = m.min(u32::MAX as u128) as usize;
            h[k] = len / dims[k] as f64;
            inv_h[k] = 1.0 / h[k];
        }
        if total > 1 << 28 {
            return Err(GridError::TooManyCells(total));
        }
        Ok(Self {
            min,
            inv_h,
            h,
            dims,
            start: vec![0; total as usize + 1],
            sorted: Vec::new(),
            cell_of: Vec::new(),
        })
    }

    /// Number of cells along each axis (1 beyond `D::DIM`).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Cell side along each axis (m).
    pub fn cell_size(&self) -> [f64; 3] {
        self.h
    }

    /// Integer cell coordinates of a position inside the box (clamped to the
    /// grid so that a point on the upper face belongs to the last cell).
    #[inline]
    pub fn cell_coords(&self, x: D::Vector) -> [usize; 3] {
        let mut c = [0usize; 3];
        for (k, ck) in c.iter_mut().enumerate().take(D::DIM) {
            let f = ((x.get(k) - self.min.get(k)) * self.inv_h[k]).floor();
            *ck = if f <= 0.0 {
                0
            } else {
                (f as usize).min(self.dims[k] - 1)
            };
        }
        c
    }

    /// Flat cell index `(i·m_y + j)·m_z + k` (`i·m_y + j` in 2D).
    #[inline]
    pub fn flat(&self, c: [usize; 3]) -> usize {
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    /// Rebuilds the cell lists and writes every touching pair to `out`.
    /// All particles must be inside the box (the simulation removes the
    /// others first).
    pub fn pairs(&mut self, p: &Particles<D>, out: &mut Vec<Pair>) {
        out.clear();
        let n = p.len();
        let ncell = self.start.len() - 1;
        self.cell_of.clear();
        self.start.iter_mut().for_each(|s| *s = 0);
        for x in &p.pos {
            let c = self.flat(self.cell_coords(*x)) as u32;
            self.cell_of.push(c);
            self.start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.start[c + 1] += self.start[c];
        }
        self.sorted.resize(n, 0);
        // place each particle at its cell's cursor; afterwards start[c] is
        // the end of cell c, so shift it back by one cell
        for (i, &c) in self.cell_of.iter().enumerate() {
            let s = &mut self.start[c as usize];
            self.sorted[*s as usize] = i as u32;
            *s += 1;
        }
        for c in (1..=ncell).rev() {
            self.start[c] = self.start[c - 1];
        }
        self.start[0] = 0;
        let [mx, my, mz] = self.dims;
        let stencil = D::half_stencil();
        for cx in 0..mx {
            for cy in 0..my {
                for cz in 0..mz {
                    let c = self.flat([cx, cy, cz]);
                    let (a0, a1) = (self.start[c] as usize, self.start[c + 1] as usize);
                    if a0 == a1 {
                        continue;
                    }
                    let here = &self.sorted[a0..a1];
                    for (ai, &i) in here.iter().enumerate() {
                        for &j in &here[ai + 1..] {
                            if touching(p, i as usize, j as usize) {
                                out.push(ordered(i as usize, j as usize));
                            }
                        }
                    }
                    for o in stencil {
                        let nx = cx as i64 + o[0] as i64;
                        let ny = cy as i64 + o[1] as i64;
                        let nz = cz as i64 + o[2] as i64;
                        if nx < 0
                            || ny < 0
                            || nz < 0
                            || nx >= mx as i64
                            || ny >= my as i64
                            || nz >= mz as i64
                        {
                            continue;
                        }
                        let d = self.flat([nx as usize, ny as usize, nz as usize]);
                        let there = &self.sorted[self.start[d] as usize..self.start[d + 1] as usize];
                        for &i in here {
                            for &j in there {
                                if touching(p, i as usize, j as usize) {
                                    out.push(ordered(i as usize, j as usize));
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The contact search a simulation uses.
#[derive(Clone, Debug)]
pub enum Search<D: Dim> {
    /// O(N²): every pair tested.
    BruteForce,
    /// The report's cell grid, rebuilt every step.
    CellGrid(CellGrid<D>),
}

impl<D: Dim> Search<D> {
    /// Writes every touching pair (`i < j`) to `out`.
    pub fn pairs(&mut self, p: &Particles<D>, out: &mut Vec<Pair>) {
        match self {
            Search::BruteForce => brute_force(p, out),
            Search::CellGrid(g) => g.pairs(p, out),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{D2, D3};
    use crate::particles::ParticleInit;

    fn lattice<D: Dim>(n: usize, r: f64) -> Particles<D> {
        let mut p = Particles::new();
        for i in 0..n {
            let mut x = D::Vector::ZERO;
            x.set(0, r + 2.0 * r * (i as f64) * 0.999);
            x.set(1, r);
            p.push(ParticleInit::new(x, r, 1.0));
        }
        p
    }

    fn chain_has_all_links<D: Dim>() {
        let p = lattice::<D>(10, 0.5);
        let mut max = D::Vector::splat(1.0);
        max.set(0, 10.0);
        let mut g = CellGrid::<D>::new(D::Vector::ZERO, max, 1.0).unwrap();
        let mut pairs = Vec::new();
        g.pairs(&p, &mut pairs);
        pairs.sort();
        let expect: Vec<Pair> = (0..9).map(|i| [i, i + 1]).collect();
        assert_eq!(pairs, expect);
        brute_force(&p, &mut pairs);
        assert_eq!(pairs, expect);
    }

    #[test]
    fn chain_2d() {
        chain_has_all_links::<D2>();
    }

    #[test]
    fn chain_3d() {
        chain_has_all_links::<D3>();
    }

    #[test]
    fn flat_index_is_the_reports() {
        let g = CellGrid::<D2>::new(glam::DVec2::ZERO, glam::DVec2::splat(1.0), 0.1).unwrap();
        assert_eq!(g.dims(), [10, 10, 1]);
        let c = g.cell_coords(glam::DVec2::new(0.35, 0.72));
        assert_eq!(c, [3, 7, 0]);
        assert_eq!(g.flat(c), 3 * 10 + 7);
        // upper face belongs to the last cell
        assert_eq!(g.cell_coords(glam::DVec2::splat(1.0)), [9, 9, 0]);
    }

    #[test]
    fn bad_grids_are_errors() {
        let z = glam::DVec3::ZERO;
        assert!(CellGrid::<D3>::new(z, glam::DVec3::ONE, 0.0).is_err());
        assert!(CellGrid::<D3>::new(z, glam::DVec3::new(1.0, 0.0, 1.0), 0.1).is_err());
        assert!(matches!(
            CellGrid::<D3>::new(z, glam::DVec3::ONE, 1e-4),
            Err(GridError::TooManyCells(_))
        ));
    }

    #[test]
    fn frozen_pairs_are_skipped() {
        let mut p = Particles::<D2>::new();
        p.push(ParticleInit::new(glam::DVec2::new(0.5, 0.5), 0.3, 1.0).frozen());
        p.push(ParticleInit::new(glam::DVec2::new(0.8, 0.5), 0.3, 1.0).frozen());
        p.push(ParticleInit::new(glam::DVec2::new(0.5, 0.8), 0.3, 1.0));
        let mut out = Vec::new();
        brute_force(&p, &mut out);
        out.sort();
        assert_eq!(out, vec![[0, 2], [1, 2]]);
    }
}
