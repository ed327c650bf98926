//! Contact search: the O(N²) brute force and the report's cell grid (SPEC §2).
//!
//! Both produce the same list of candidate pairs `[i, j]` with `i < j`:
//! pairs closer than `R_i + R_j + skin` and not both frozen, in different
//! orders. With `skin = 0` these are exactly the touching pairs (ξ > 0).

use crate::math::{Dim, Vector};
use crate::particles::Particles;

/// A touching pair of particle slots, `i < j`.
pub type Pair = [u32; 2];

/// The image code of a pair that does not cross a periodic face.
pub const NO_IMAGE: u8 = 13;

/// Periodic boundaries: the box lengths along the periodic axes (0 along
/// the others). A pair `[i, j]` with image code `c` is at the separation
/// `x_j + shift(c) − x_i`, with `shift(c) = Σ_k (c_k − 1) L_k e_k` for the
/// base-3 digits `c_k` of `c` ([`NO_IMAGE`] = 13: no shift).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Periodicity<V> {
    /// Box length along each periodic axis, 0 along the others (m).
    pub lengths: V,
}

impl<V: Vector> Periodicity<V> {
    /// The shift vector of image code `c`.
    #[inline]
    pub fn shift(&self, c: u8) -> V {
        let mut s = V::ZERO;
        let mut c = c as i32;
        for k in 0..V::DIM {
            s.set(k, ((c % 3) - 1) as f64 * self.lengths.get(k));
            c /= 3;
        }
        s
    }

    /// The 27 shift vectors, by image code.
    pub fn shifts(&self) -> [V; 27] {
        std::array::from_fn(|c| self.shift(c as u8))
    }

    /// True when some axis is periodic.
    pub fn any(&self) -> bool {
        (0..V::DIM).any(|k| self.lengths.get(k) > 0.0)
    }

    /// The image code of the copy of `x_j` nearest to `x_i`.
    #[inline]
    pub fn nearest(&self, xi: V, xj: V) -> u8 {
        let mut code = 0i32;
        let mut w = 1;
        for k in 0..3 {
            let l = if k < V::DIM { self.lengths.get(k) } else { 0.0 };
            let c = if l > 0.0 {
                (-((xj.get(k) - xi.get(k)) / l).round() as i32).clamp(-1, 1)
            } else {
                0
            };
            code += (c + 1) * w;
            w *= 3;
        }
        code as u8
    }
}

/// The image code of the reversed pair (`shift(reversed(c)) = −shift(c)`).
#[inline]
pub fn reversed(c: u8) -> u8 {
    26 - c
}

/// True when slots `i` and `j` are closer than `R_i + R_j + skin` and not
/// both frozen (`j` shifted by `shift`).
#[inline]
fn within<D: Dim>(p: &Particles<D>, i: usize, j: usize, skin: f64, shift: D::Vector) -> bool {
    if p.frozen[i] && p.frozen[j] {
        return false;
    }
    let rs = p.radius[i] + p.radius[j] + skin;
    (p.pos[j] + shift - p.pos[i]).length_squared() < rs * rs
}

#[inline]
fn ordered(i: usize, j: usize) -> Pair {
    if i < j {
        [i as u32, j as u32]
    } else {
        [j as u32, i as u32]
    }
}

/// `ordered(i, j)` with the image code of `j` seen from `i`, reversed when
/// the pair is stored as `[j, i]`.
#[inline]
fn ordered_image(i: usize, j: usize, c: u8) -> (Pair, u8) {
    if i < j {
        ([i as u32, j as u32], c)
    } else {
        ([j as u32, i as u32], reversed(c))
    }
}

/// Tests every pair that can interact: each mobile particle against every
/// other particle (N_mobile · N distance checks; N(N−1)/2 without frozen
/// particles).
pub fn brute_force<D: Dim>(p: &Particles<D>, skin: f64, out: &mut Vec<Pair>) {
    out.clear();
    let n = p.len();
    for i in 0..n {
        if p.frozen[i] {
            continue;
        }
        for j in 0..n {
            if (j > i || p.frozen[j]) && j != i && within(p, i, j, skin, D::Vector::ZERO) {
                out.push(ordered(i, j));
            }
        }
    }
}

/// [`brute_force`] with periodic boundaries: each pair at its nearest
/// image, whose code goes to `images` (one per pair). The periodic lengths
/// must exceed twice the interaction range, so that no pair has two
/// images in range.
pub fn brute_force_periodic<D: Dim>(
    p: &Particles<D>,
    skin: f64,
    per: &Periodicity<D::Vector>,
    out: &mut Vec<Pair>,
    images: &mut Vec<u8>,
) {
    out.clear();
    images.clear();
    let n = p.len();
    for i in 0..n {
        if p.frozen[i] {
            continue;
        }
        for j in 0..n {
            if (j > i || p.frozen[j]) && j != i {
                let c = per.nearest(p.pos[i], p.pos[j]);
                if within(p, i, j, skin, per.shift(c)) {
                    let (pair, c) = ordered_image(i, j, c);
                    out.push(pair);
                    images.push(c);
                }
            }
        }
    }
}

/// Particle indices grouped by cell: cell `c` holds
/// `items[start[c]..end[c]]`. Only the occupied cells are touched when the
/// lists are rebuilt, so the cost is O(N) however many cells the box has.
#[derive(Clone, Debug, Default)]
struct CellLists {
    start: Vec<u32>,
    end: Vec<u32>,
    items: Vec<u32>,
    /// occupied cells, in order of first appearance
    occupied: Vec<u32>,
}

impl CellLists {
    fn build(&mut self, ncell: usize, cells: impl Iterator<Item = (usize, usize)> + Clone) {
        if cells.clone().next().is_none() {
            // nothing to store: keep no per-cell arrays (a run without frozen
            // particles never allocates their lists)
            self.start = Vec::new();
            self.end = Vec::new();
            self.items.clear();
            self.occupied.clear();
            return;
        }
        if self.start.len() != ncell {
            self.start = vec![0; ncell];
            self.end = vec![0; ncell];
            self.occupied.clear();
        }
        // forget the previous build (only the cells it touched)
        for &c in &self.occupied {
            self.start[c as usize] = 0;
            self.end[c as usize] = 0;
        }
        self.occupied.clear();
        // count per cell into `end`
        let mut n = 0;
        for (_, c) in cells.clone() {
            if self.end[c] == 0 {
                self.occupied.push(c as u32);
            }
            self.end[c] += 1;
            n += 1;
        }
        // offsets; `end` becomes the fill cursor
        let mut running = 0;
        for &c in &self.occupied {
            let c = c as usize;
            let count = self.end[c];
            self.start[c] = running;
            self.end[c] = running;
            running += count;
        }
        self.items.clear();
        self.items.resize(n, 0);
        for (i, c) in cells {
            self.items[self.end[c] as usize] = i as u32;
            self.end[c] += 1;
        }
    }

    #[inline]
    fn cell(&self, c: usize) -> &[u32] {
        &self.items[self.start[c] as usize..self.end[c] as usize]
    }
}

/// The report's cell grid ("hash table"): the box is cut into cells of side
/// ≥ the requested size (≥ 2 R_max, so touching particles are in the same or
/// adjacent cells); a particle with centre x lies in cell
/// `c_k = ⌊(x_k − min_k)/h_k⌋`; the cell's flat index is `i·m_y + j` in 2D
/// and `(i·m_y + j)·m_z + k` in 3D (the report's `p(i, j) = i·m + j`).
///
/// The per-cell lists of particle indices are stored as arrays sorted by
/// cell (counting sort). The lists of mobile particles are rebuilt from
/// scratch at every call; those of frozen particles only when particles were
/// added or removed, since frozen particles never move. Mobile pairs are
/// found through a half stencil (each adjacent cell pair visited once), mobile
/// –frozen pairs through the full stencil, and frozen–frozen pairs are never
/// visited, so walls of many frozen particles cost almost nothing.
#[derive(Clone, Debug)]
pub struct CellGrid<D: Dim> {
    min: D::Vector,
    inv_h: [f64; 3],
    h: [f64; 3],
    dims: [usize; 3],
    /// periodic axes (neighbour cells wrap around)
    periodic: [bool; 3],
    /// box lengths along the periodic axes, 0 along the others
    per: Periodicity<D::Vector>,
    mobile: CellLists,
    frozen: CellLists,
    frozen_generation: Option<u64>,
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
    /// A periodic axis holds fewer than 3 cells: a pair would be found
    /// through two images.
    #[error(
        "the box is too short along periodic axis {axis} ({cells} cell(s) of 2 R_max + skin): \
         make it at least 3 cells long"
    )]
    PeriodicTooShort {
        /// Axis index (0 = x).
        axis: usize,
        /// Cells along it.
        cells: usize,
    },
}

impl<D: Dim> CellGrid<D> {
    /// A grid over the box `[min, max]` with cells of side at least `cell`.
    pub fn new(min: D::Vector, max: D::Vector, cell: f64) -> Result<Self, GridError> {
        Self::with_periodic(min, max, cell, [false; 3])
    }

    /// [`CellGrid::new`] with periodic axes: the neighbour cells of the
    /// first and last cells along a periodic axis wrap around, and pairs
    /// found through a wrap carry their image code ([`Periodicity`]).
    pub fn with_periodic(
        min: D::Vector,
        max: D::Vector,
        cell: f64,
        periodic: [bool; 3],
    ) -> Result<Self, GridError> {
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
        let mut lengths = D::Vector::ZERO;
        let mut periodic = periodic;
        for (k, p) in periodic.iter_mut().enumerate() {
            if k >= D::DIM {
                *p = false;
            } else if *p {
                if dims[k] < 3 {
                    return Err(GridError::PeriodicTooShort {
                        axis: k,
                        cells: dims[k],
                    });
                }
                lengths.set(k, max.get(k) - min.get(k));
            }
        }
        Ok(Self {
            min,
            inv_h,
            h,
            dims,
            periodic,
            per: Periodicity { lengths },
            mobile: CellLists::default(),
            frozen: CellLists::default(),
            frozen_generation: None,
        })
    }

    /// Number of cells along each axis (1 beyond `D::DIM`).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Total number of cells.
    pub fn cell_count(&self) -> usize {
        self.dims.iter().product()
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

    /// Integer coordinates of flat index `c`.
    #[inline]
    fn unflat(&self, c: usize) -> [usize; 3] {
        let k = c % self.dims[2];
        let ij = c / self.dims[2];
        [ij / self.dims[1], ij % self.dims[1], k]
    }

    /// The cell at `c + o` if it lies in the grid (wrapped along periodic
    /// axes), with the image code of a particle in it seen from cell `c`.
    #[inline]
    fn offset(&self, c: [usize; 3], o: [i32; 3]) -> Option<(usize, u8)> {
        let mut q = [0usize; 3];
        let mut code = 0;
        let mut w = 1;
        for k in 0..3 {
            let m = self.dims[k] as i64;
            let mut v = c[k] as i64 + o[k] as i64;
            let mut image = 1;
            if v < 0 || v >= m {
                if !self.periodic[k] {
                    return None;
                }
                // a neighbour through the lower face lies one length below
                image = if v < 0 { 0 } else { 2 };
                v = v.rem_euclid(m);
            }
            q[k] = v as usize;
            code += image * w;
            w *= 3;
        }
        Some((self.flat(q), code))
    }

    /// The periodic lengths of the grid.
    pub fn periodicity(&self) -> Periodicity<D::Vector> {
        self.per
    }

    /// Forgets the frozen particles' cell lists, so that the next
    /// [`CellGrid::pairs`] builds them again: frozen particles that move
    /// (rigid bodies with a prescribed motion) change cells.
    pub fn forget_frozen(&mut self) {
        self.frozen_generation = None;
    }

    /// The particle slots sorted by cell (flat index, then slot), mobile
    /// particles first, frozen ones after them: applied with
    /// [`Particles::permute`], it puts particles that are close in space
    /// close in memory.
    pub fn spatial_order(&self, p: &Particles<D>) -> Vec<u32> {
        self.spatial_order_with(p, false)
    }

    /// [`CellGrid::spatial_order`] with ties in a cell broken by particle
    /// id instead of slot (`by_id`). That order is a function of the
    /// positions and ids alone, not of the slots the particles held
    /// before: any subset of the particles (a subdomain with its ghosts)
    /// sorted on the same grid comes out in the order the whole set has,
    /// restricted to it, so each particle meets its contacts in the same
    /// order and its force sum has the same bits ([`crate::domain`]).
    pub fn spatial_order_with(&self, p: &Particles<D>, by_id: bool) -> Vec<u32> {
        // frozen particles last (in cell order): they never move, so later
        // sorts leave them in place, and the force passes can stop at the
        // last mobile particle
        let mut keyed: Vec<(bool, usize, u64, u32)> = p
            .pos
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let cell = self.flat(self.cell_coords(*x));
                let tie = if by_id { p.id[i] } else { i as u64 };
                (p.frozen[i], cell, tie, i as u32)
            })
            .collect();
        keyed.sort_unstable();
        keyed.into_iter().map(|(.., i)| i).collect()
    }

    /// Rebuilds the cell lists and writes every pair closer than
    /// `R_i + R_j + skin` to `out`; the cells must be at least
    /// `2 R_max + skin` wide. All particles must be inside the box (the
    /// simulation removes the others first, and wraps them through the
    /// periodic faces).
    pub fn pairs(&mut self, p: &Particles<D>, skin: f64, out: &mut Vec<Pair>) {
        self.pairs_with_images(p, skin, out, None);
    }

    /// [`CellGrid::pairs`], with the image code of every pair written to
    /// `images` when some axis is periodic (it stays empty otherwise).
    pub fn pairs_with_images(
        &mut self,
        p: &Particles<D>,
        skin: f64,
        out: &mut Vec<Pair>,
        mut images: Option<&mut Vec<u8>>,
    ) {
        out.clear();
        if let Some(im) = images.as_deref_mut() {
            im.clear();
        }
        let periodic = self.per.any() && images.is_some();
        let ncell = self.cell_count();
        let mut mobile = std::mem::take(&mut self.mobile);
        let mut frozen = std::mem::take(&mut self.frozen);
        {
            let cell_of = |i: usize| self.flat(self.cell_coords(p.pos[i]));
            mobile.build(
                ncell,
                (0..p.len())
                    .filter(|&i| !p.frozen[i])
                    .map(|i| (i, cell_of(i))),
            );
            if self.frozen_generation != Some(p.generation()) {
                frozen.build(
                    ncell,
                    (0..p.len())
                        .filter(|&i| p.frozen[i])
                        .map(|i| (i, cell_of(i))),
                );
            }
        }
        self.mobile = mobile;
        self.frozen = frozen;
        self.frozen_generation = Some(p.generation());
        let has_frozen = !self.frozen.items.is_empty();
        let half = D::half_stencil();
        let shifts = self.per.shifts();
        let mut push = |i: u32, j: u32, code: u8| {
            let (i, j) = (i as usize, j as usize);
            if periodic {
                if within(p, i, j, skin, shifts[code as usize]) {
                    let (pair, c) = ordered_image(i, j, code);
                    out.push(pair);
                    if let Some(im) = images.as_deref_mut() {
                        im.push(c);
                    }
                }
            } else if within(p, i, j, skin, D::Vector::ZERO) {
                out.push(ordered(i, j));
            }
        };
        for &c in &self.mobile.occupied {
            let c = c as usize;
            let c3 = self.unflat(c);
            let here = self.mobile.cell(c);
            for (ai, &i) in here.iter().enumerate() {
                for &j in &here[ai + 1..] {
                    push(i, j, NO_IMAGE);
                }
            }
            for &o in half {
                if let Some((d, code)) = self.offset(c3, o) {
                    for &i in here {
                        for &j in self.mobile.cell(d) {
                            push(i, j, code);
                        }
                    }
                }
            }
            if has_frozen {
                let own = std::iter::once([0, 0, 0]);
                let both = half.iter().flat_map(|o| [*o, [-o[0], -o[1], -o[2]]]);
                for o in own.chain(both) {
                    if let Some((d, code)) = self.offset(c3, o) {
                        for &i in here {
                            for &j in self.frozen.cell(d) {
                                push(i, j, code);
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
    CellGrid(Box<CellGrid<D>>),
}

impl<D: Dim> Search<D> {
    /// Writes every pair (`i < j`) closer than `R_i + R_j + skin` to `out`.
    pub fn pairs(&mut self, p: &Particles<D>, skin: f64, out: &mut Vec<Pair>) {
        match self {
            Search::BruteForce => brute_force(p, skin, out),
            Search::CellGrid(g) => g.pairs(p, skin, out),
        }
    }

    /// [`Search::pairs`] through the periodic faces of `per`, with each
    /// pair's image code in `images`.
    pub fn pairs_periodic(
        &mut self,
        p: &Particles<D>,
        skin: f64,
        per: &Periodicity<D::Vector>,
        out: &mut Vec<Pair>,
        images: &mut Vec<u8>,
    ) {
        match self {
            Search::BruteForce => brute_force_periodic(p, skin, per, out, images),
            Search::CellGrid(g) => g.pairs_with_images(p, skin, out, Some(images)),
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

    /// The cell sort by id depends on positions and ids only: the same
    /// particles in another slot order, or a subset of them, come out in
    /// the same (restricted) order of ids.
    fn spatial_order_is_a_function_of_position_and_id<D: Dim>() {
        let mut p = Particles::<D>::new();
        // a 7 x 5 block of particles with two per cell and ids out of cell order
        for k in 0..35 {
            let mut x = D::Vector::splat(0.3);
            x.set(0, 0.25 + 0.5 * ((k * 3) % 7) as f64);
            x.set(1, 0.25 + 0.5 * ((k * 2) % 5) as f64);
            p.push(ParticleInit::new(x, 0.1, 1.0));
        }
        p.set_frozen(4, true);
        let mut max = D::Vector::splat(1.0);
        max.set(0, 3.5);
        max.set(1, 2.5);
        let g = CellGrid::<D>::new(D::Vector::ZERO, max, 1.0).unwrap();
        let ids = |p: &Particles<D>, order: &[u32]| -> Vec<u64> {
            order.iter().map(|&i| p.id[i as usize]).collect()
        };
        let whole = ids(&p, &g.spatial_order_with(&p, true));
        // the frozen particle last, the cells in order, ties by id
        assert_eq!(*whole.last().unwrap(), 4);
        // the same particles reversed in memory
        let rev: Vec<u32> = (0..p.len() as u32).rev().collect();
        let mut q = p.clone();
        q.permute(&rev);
        assert_eq!(ids(&q, &g.spatial_order_with(&q, true)), whole);
        // by slot, the reversed particles come out otherwise
        assert_ne!(ids(&q, &g.spatial_order(&q)), whole);
        // a subset: every third particle
        let keep: Vec<bool> = (0..q.len()).map(|i| i % 3 == 0).collect();
        q.retain(&keep);
        let sub = ids(&q, &g.spatial_order_with(&q, true));
        let kept: std::collections::HashSet<u64> = q.id.iter().copied().collect();
        let restricted: Vec<u64> = whole.into_iter().filter(|i| kept.contains(i)).collect();
        assert_eq!(sub, restricted);
    }

    #[test]
    fn spatial_order_is_a_function_of_position_and_id_2d() {
        spatial_order_is_a_function_of_position_and_id::<D2>();
    }

    #[test]
    fn spatial_order_is_a_function_of_position_and_id_3d() {
        spatial_order_is_a_function_of_position_and_id::<D3>();
    }

    fn chain_has_all_links<D: Dim>() {
        let p = lattice::<D>(10, 0.5);
        let mut max = D::Vector::splat(1.0);
        max.set(0, 10.0);
        let mut g = CellGrid::<D>::new(D::Vector::ZERO, max, 1.0).unwrap();
        let mut pairs = Vec::new();
        g.pairs(&p, 0.0, &mut pairs);
        pairs.sort();
        let expect: Vec<Pair> = (0..9).map(|i| [i, i + 1]).collect();
        assert_eq!(pairs, expect);
        brute_force(&p, 0.0, &mut pairs);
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
        brute_force(&p, 0.0, &mut out);
        out.sort();
        assert_eq!(out, vec![[0, 2], [1, 2]]);
    }
}
