//! The Verlet pair list: candidate pairs within `R_i + R_j + skin`, kept
//! across steps and rebuilt only when some particle has moved more than
//! half the skin since the last build (or particles were added, removed or
//! reordered). Stored as a half list sorted by `(i, j)`, with a CSR index by
//! first particle; `span` bounds `j − i`, so that the pairs reaching into a
//! range of particles from earlier ones are found without a reverse index.
//!
//! With `skin = 0` the list is rebuilt at every step that moves a particle
//! and holds exactly the touching pairs: the report's scheme.

use std::ops::Range;

use crate::math::{Dim, Vector};
use crate::neighbor::{NO_IMAGE, Pair, Periodicity, Search};
use crate::particles::Particles;
use crate::wall::Wall;

/// What bounds the particles: the analytic walls, the box
/// `[box_min, box_max]` (the list keeps the mobile particles that may
/// reach either before it goes stale) and its periodic axes (through which
/// particles do not escape, and pairs carry an image).
#[derive(Clone, Copy, Debug)]
pub struct Bounds<'a, V> {
    /// The analytic walls.
    pub walls: &'a [Wall<V>],
    /// Lower corner of the box (m).
    pub box_min: V,
    /// Upper corner of the box (m).
    pub box_max: V,
    /// Periodic axes.
    pub periodic: Periodicity<V>,
}

impl<'a, V: Vector> Bounds<'a, V> {
    /// Walls and no box (an infinite one).
    pub fn walls(walls: &'a [Wall<V>]) -> Self {
        let mut box_min = V::ZERO;
        let mut box_max = V::ZERO;
        for k in 0..V::DIM {
            box_min.set(k, f64::NEG_INFINITY);
            box_max.set(k, f64::INFINITY);
        }
        Self {
            walls,
            box_min,
            box_max,
            periodic: Periodicity { lengths: V::ZERO },
        }
    }
}

/// A half pair list with per-particle indices; see the module docs.
#[derive(Clone, Debug, Default)]
pub struct PairList<V> {
    /// the pairs `[i, j]`, `i < j`, sorted: grouped by first particle, the
    /// pairs of `i` are `first[i]..first[i + 1]` (CSR)
    found: Vec<Pair>,
    /// the image code of each pair (empty without periodic axes)
    images: Vec<u8>,
    /// the pairs (indices into `found`) farther apart in slot order than
    /// `span`, sorted by second particle then first: pairs through a
    /// periodic face join the two ends of the cell order
    far: Vec<u32>,
    first: Vec<u32>,
    span: usize,
    ref_pos: Vec<V>,
    wall_start: Vec<u32>,
    wall_idx: Vec<u16>,
    /// The particles with at least one wall candidate, ascending.
    wall_particles: Vec<u32>,
    /// The mobile particles within the skin of a box face, ascending.
    box_particles: Vec<u32>,
    /// Some listed pair has a frozen particle.
    frozen_pairs: bool,
    generation: Option<u64>,
    builds: u64,
}

impl<V: Vector> PairList<V> {
    /// An empty list that will be built on first use.
    pub fn new() -> Self {
        Self {
            found: Vec::new(),
            images: Vec::new(),
            far: Vec::new(),
            first: Vec::new(),
            span: 0,
            ref_pos: Vec::new(),
            wall_start: Vec::new(),
            wall_idx: Vec::new(),
            wall_particles: Vec::new(),
            box_particles: Vec::new(),
            frozen_pairs: false,
            generation: None,
            builds: 0,
        }
    }

    /// The candidate pairs `[i, j]`, `i < j`, in increasing order (list
    /// order): pair `k` is `[i, second(k)]` for `k` in `first(i)`.
    #[inline]
    pub fn pairs(&self) -> &[Pair] {
        &self.found
    }

    /// Number of listed pairs.
    pub fn len(&self) -> usize {
        self.found.len()
    }

    /// True when no pair is listed.
    pub fn is_empty(&self) -> bool {
        self.found.is_empty()
    }

    /// The second particle of pair `k` (an index from [`Self::first`]).
    #[inline]
    pub fn second(&self, k: usize) -> usize {
        self.found[k][1] as usize
    }

    /// Indices `k` of the pairs whose first particle is `i`.
    #[inline]
    pub fn first(&self, i: usize) -> Range<usize> {
        self.first[i] as usize..self.first[i + 1] as usize
    }

    /// The CSR offsets: the pairs of particle `i` are `offsets[i]..offsets[i + 1]`.
    #[inline]
    pub fn offsets(&self) -> &[u32] {
        &self.first
    }

    /// The CSR offsets of the wall candidates (see [`Self::walls`]).
    #[inline]
    pub fn wall_offsets(&self) -> &[u32] {
        &self.wall_start
    }

    /// The particles that have at least one wall candidate, ascending: the
    /// force and advance loops visit only these for walls.
    #[inline]
    pub fn wall_particles(&self) -> &[u32] {
        &self.wall_particles
    }

    /// The mobile particles closer than the skin to a face of the box at
    /// the build, ascending: a particle farther inside cannot leave the box
    /// before it has moved more than half the skin, which makes the list
    /// stale, so the advance pass tests only these against the box.
    #[inline]
    pub fn box_particles(&self) -> &[u32] {
        &self.box_particles
    }

    /// The wall candidates of every particle, in particle order.
    #[inline]
    pub fn wall_indices(&self) -> &[u16] {
        &self.wall_idx
    }

    /// True when some listed pair has a frozen particle (a wall of
    /// particles): the force loop then selects the wall law per pair.
    #[inline]
    pub fn has_frozen_pairs(&self) -> bool {
        self.frozen_pairs
    }

    /// The largest `j − i` of the listed pairs that are not
    /// [`Self::far`] (0 when there are none): every such pair with second
    /// particle `j` has its first in `j − span..j`.
    #[inline]
    pub fn span(&self) -> usize {
        self.span
    }

    /// The pairs whose particles are farther apart in slot order than
    /// [`Self::span`] (indices into [`Self::pairs`]), sorted by second
    /// particle, then first. Only pairs through periodic faces are far.
    #[inline]
    pub fn far(&self) -> &[u32] {
        &self.far
    }

    /// The image code of every pair ([`crate::neighbor::Periodicity`]),
    /// empty when no axis is periodic.
    #[inline]
    pub fn images(&self) -> &[u8] {
        &self.images
    }

    /// The analytic walls (indices) that mobile particle `i` may touch.
    #[inline]
    pub fn walls(&self, i: usize) -> &[u16] {
        &self.wall_idx[self.wall_start[i] as usize..self.wall_start[i + 1] as usize]
    }

    /// The positions at the last build.
    pub fn ref_pos(&self) -> &[V] {
        &self.ref_pos
    }

    /// Restores a list saved with [`Self::pairs`], [`Self::ref_pos`] and
    /// [`Self::builds`] (for checkpoints): the indices are rebuilt from the
    /// pairs, the wall candidates from the reference positions, exactly as
    /// the original build made them.
    #[allow(clippy::too_many_arguments)]
    pub fn restore<D: Dim<Vector = V>>(
        &mut self,
        pairs: Vec<Pair>,
        images: Vec<u8>,
        ref_pos: Vec<V>,
        builds: u64,
        p: &Particles<D>,
        bounds: Bounds<V>,
        skin: f64,
    ) {
        self.found = pairs;
        self.images = images;
        self.index(p);
        self.bounds_from(&ref_pos, p, bounds, skin);
        self.ref_pos = ref_pos;
        self.generation = Some(p.generation());
        self.builds = builds;
    }

    /// Sets the count of builds (a subdomain resumed from a cut state).
    pub(crate) fn set_builds(&mut self, n: u64) {
        self.builds = n;
    }

    /// How many times the list was built.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// True when the list no longer covers every possible contact: the
    /// particles changed (`generation`), or a particle moved more than
    /// `skin / 2` since the build.
    pub fn stale(&self, pos: &[V], generation: u64, skin: f64) -> bool {
        if self.changed(pos, generation) {
            return true;
        }
        let worst = max_sq_displacement(pos, &self.ref_pos);
        moved_too_far(worst, skin)
    }

    /// The particles were added, removed or reordered since the build.
    pub(crate) fn changed(&self, pos: &[V], generation: u64) -> bool {
        self.generation != Some(generation) || self.ref_pos.len() != pos.len()
    }

    /// CSR index by first particle from the sorted `found`, the span of
    /// the pairs that do not cross a periodic face, and the far pairs.
    /// Pairs with a frozen second particle are left out of the span:
    /// frozen particles at rest are in no range of the passes (or take no
    /// force), so such a pair is never recomputed by another range; those
    /// whose second particle moves with a rigid body are far pairs (the
    /// pass sums the forces on a body's particles, in their range).
    fn index<D: Dim<Vector = V>>(&mut self, p: &Particles<D>) {
        let (n, frozen) = (p.len(), &p.frozen);
        let moving = |j: usize| p.body.get(j).is_some_and(|&b| b != crate::rigid::NO_BODY);
        self.first.clear();
        self.first.resize(n + 1, 0);
        self.span = 0;
        let imaged = |k: usize| self.images.get(k).is_some_and(|&c| c != NO_IMAGE);
        for (k, &[i, j]) in self.found.iter().enumerate() {
            self.first[i as usize + 1] += 1;
            if !imaged(k) && !frozen[j as usize] {
                self.span = self.span.max((j - i) as usize);
            }
        }
        for i in 0..n {
            self.first[i + 1] += self.first[i];
        }
        self.far.clear();
        for (k, &[i, j]) in self.found.iter().enumerate() {
            let j_ = j as usize;
            if (j - i) as usize > self.span && (!frozen[j_] || moving(j_)) {
                self.far.push(k as u32);
            }
        }
        let found = &self.found;
        self.far
            .sort_unstable_by_key(|&k| (found[k as usize][1], found[k as usize][0]));
    }

    /// Wall candidates (mobile particles closer than `R + skin` to a wall
    /// at `pos`), the mobile particles closer than `skin` to a box face,
    /// and whether a listed pair has a frozen particle.
    fn bounds_from<D: Dim<Vector = V>>(
        &mut self,
        pos: &[V],
        p: &Particles<D>,
        bounds: Bounds<V>,
        skin: f64,
    ) {
        let (walls, lo, hi) = (bounds.walls, bounds.box_min, bounds.box_max);
        self.frozen_pairs =
            (self.found.iter()).any(|&[i, j]| p.frozen[i as usize] || p.frozen[j as usize]);
        self.wall_start.clear();
        self.wall_idx.clear();
        self.wall_particles.clear();
        self.box_particles.clear();
        self.wall_start.push(0);
        // a mesh facet's box, grown by the largest reach: most particles
        // are outside most facets' boxes, and the box test is cheap
        let reach = p.max_radius() + skin;
        let boxes: Vec<Option<(V, V)>> = walls
            .iter()
            .map(|w| {
                w.mesh().map(|_| {
                    let [a, b, c] = w.facet_vertices();
                    let c = if V::DIM == 2 { a } else { c };
                    let g = V::splat(reach);
                    (a.min(b).min(c) - g, a.max(b).max(c) + g)
                })
            })
            .collect();
        for (i, x) in pos.iter().enumerate() {
            if !p.frozen[i] {
                for (w, wall) in walls.iter().enumerate() {
                    if let Some((lo, hi)) = boxes[w]
                        && !x.within(lo, hi)
                    {
                        continue;
                    }
                    if wall.distance(*x) < p.radius[i] + skin {
                        self.wall_idx.push(w as u16);
                    }
                }
                let per = bounds.periodic.lengths;
                let inside = |k| {
                    per.get(k) > 0.0 || (x.get(k) - lo.get(k) > skin && hi.get(k) - x.get(k) > skin)
                };
                if !(0..V::DIM).all(inside) {
                    self.box_particles.push(i as u32);
                }
            }
            let end = self.wall_idx.len() as u32;
            if end > self.wall_start[i] {
                self.wall_particles.push(i as u32);
            }
            self.wall_start.push(end);
        }
    }

    /// [`Self::stale`] on the thread pool.
    pub fn stale_par(&self, pos: &[V], generation: u64, skin: f64) -> bool {
        use rayon::prelude::*;
        if self.changed(pos, generation) {
            return true;
        }
        let worst = pos
            .par_chunks(4096)
            .zip(self.ref_pos.par_chunks(4096))
            .map(|(x, r)| max_sq_displacement(x, r))
            .reduce(|| 0.0, f64::max);
        moved_too_far(worst, skin)
    }

    /// Rebuilds from the particles' current positions with `search`; the
    /// wall candidates are the mobile particles closer than `R + skin` to
    /// each wall, the box candidates those closer than `skin` to a face.
    pub fn rebuild<D: Dim<Vector = V>>(
        &mut self,
        p: &Particles<D>,
        search: &mut Search<D>,
        bounds: Bounds<V>,
        skin: f64,
    ) {
        self.rebuild_keeping(p, search, bounds, skin, None);
    }

    /// [`Self::rebuild`], keeping with `keep` only the pairs of which at
    /// least one particle's slot it marks: a subdomain leaves out the
    /// pairs of two ghosts, whose forces it would compute only for their
    /// owners to overwrite.
    pub(crate) fn rebuild_keeping<D: Dim<Vector = V>>(
        &mut self,
        p: &Particles<D>,
        search: &mut Search<D>,
        bounds: Bounds<V>,
        skin: f64,
        keep: Option<&[bool]>,
    ) {
        let kept = |pair: &Pair| keep.is_none_or(|k| k[pair[0] as usize] || k[pair[1] as usize]);
        if bounds.periodic.any() {
            search.pairs_periodic(p, skin, &bounds.periodic, &mut self.found, &mut self.images);
            let mut both: Vec<(Pair, u8)> = self
                .found
                .iter()
                .copied()
                .zip(self.images.iter().copied())
                .filter(|(pair, _)| kept(pair))
                .collect();
            both.sort_unstable();
            self.found.clear();
            self.images.clear();
            for (pair, c) in both {
                self.found.push(pair);
                self.images.push(c);
            }
        } else {
            self.images.clear();
            search.pairs(p, skin, &mut self.found);
            if keep.is_some() {
                self.found.retain(kept);
            }
            self.found.sort_unstable();
        }
        if self.found.capacity() > self.found.len() + self.found.len() / 4 {
            // the search grew the vector by doubling: give back the slack
            self.found.shrink_to_fit();
        }
        self.index(p);
        self.bounds_from(&p.pos, p, bounds, skin);
        self.ref_pos.clone_from(&p.pos);
        self.generation = Some(p.generation());
        self.builds += 1;
    }
}

/// Largest squared distance between `pos[i]` and `reference[i]`.
fn max_sq_displacement<V: Vector>(pos: &[V], reference: &[V]) -> f64 {
    pos.iter()
        .zip(reference)
        .map(|(x, r)| (*x - *r).length_squared())
        .fold(0.0, f64::max)
}

/// The rebuild rule: some particle moved more than half the skin (any
/// motion at all when the skin is 0).
pub(crate) fn moved_too_far(max_sq: f64, skin: f64) -> bool {
    max_sq > 0.25 * skin * skin || (skin == 0.0 && max_sq > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::D2;
    use crate::particles::ParticleInit;
    use glam::DVec2;

    #[test]
    fn index_covers_every_pair_once_and_span_bounds_them() {
        let mut p = Particles::<D2>::new();
        for k in 0..30 {
            let x = DVec2::new((k % 6) as f64 * 0.02 + 0.1, (k / 6) as f64 * 0.02 + 0.1);
            p.push(ParticleInit::new(x, 0.0101, 1.0));
        }
        let mut l = PairList::new();
        l.rebuild(&p, &mut Search::BruteForce, Bounds::walls(&[]), 0.001);
        assert!(!l.is_empty());
        let pairs = l.pairs();
        let mut seen = vec![0; l.len()];
        for i in 0..p.len() {
            for k in l.first(i) {
                assert_eq!(pairs[k], [i as u32, l.second(k) as u32]);
                seen[k] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        let span = pairs.iter().map(|&[i, j]| j - i).max().unwrap();
        assert_eq!(l.span(), span as usize);
        assert!(span >= 6, "a lattice row apart");
        assert!(!l.stale(&p.pos, p.generation(), 0.001));
        let mut moved = p.pos.clone();
        moved[3].x += 0.0006;
        assert!(
            l.stale(&moved, p.generation(), 0.001),
            "moved more than skin/2"
        );
        moved[3].x -= 0.0002;
        assert!(!l.stale(&moved, p.generation(), 0.001));
    }

    #[test]
    fn wall_particles_match_the_wall_index() {
        // a 6 x 5 lattice in the corner of two walls; particle 2 (bottom
        // row) frozen: a frozen particle has no wall candidates
        let mut p = Particles::<D2>::new();
        for k in 0..30 {
            let x = DVec2::new((k % 6) as f64 * 0.02 + 0.011, (k / 6) as f64 * 0.02 + 0.011);
            let mut init = ParticleInit::new(x, 0.0101, 1.0);
            init.frozen = k == 2;
            p.push(init);
        }
        let walls = [
            Wall::new(DVec2::ZERO, DVec2::X).unwrap(),
            Wall::new(DVec2::ZERO, DVec2::Y).unwrap(),
        ];
        let mut l = PairList::new();
        l.rebuild(&p, &mut Search::BruteForce, Bounds::walls(&walls), 0.001);
        let with: Vec<u32> = (0..p.len() as u32)
            .filter(|&i| !l.walls(i as usize).is_empty())
            .collect();
        assert_eq!(l.wall_particles(), &with[..]);
        // the bottom row and the left column, less the frozen particle
        let expected: Vec<u32> = (0..30)
            .filter(|&k| (k < 6 || k % 6 == 0) && k != 2)
            .collect();
        assert_eq!(with, expected);
        assert_eq!(l.walls(0), &[0, 1]);
        // particle 2 touches its lattice neighbours: frozen pairs listed
        assert!(l.pairs().iter().any(|&[i, j]| i == 2 || j == 2));
        assert!(l.has_frozen_pairs());
    }

    #[test]
    fn frozen_pairs_flag_follows_the_listed_pairs() {
        // two touching mobile discs, and a frozen one far from both
        let mut p = Particles::<D2>::new();
        let frozen = |x: f64| {
            let mut init = ParticleInit::new(DVec2::new(x, 0.5), 0.01, 1.0);
            init.frozen = true;
            init
        };
        p.push(ParticleInit::new(DVec2::new(0.1, 0.5), 0.01, 1.0));
        p.push(ParticleInit::new(DVec2::new(0.119, 0.5), 0.01, 1.0));
        p.push(frozen(0.8));
        let mut l = PairList::new();
        l.rebuild(&p, &mut Search::BruteForce, Bounds::walls(&[]), 0.001);
        assert_eq!(l.pairs(), &[[0, 1]]);
        assert!(!l.has_frozen_pairs());
        // a frozen disc next to the second one: now a listed pair has it,
        // also after a restore from the saved pairs
        p.push(frozen(0.138));
        l.rebuild(&p, &mut Search::BruteForce, Bounds::walls(&[]), 0.001);
        assert_eq!(l.pairs(), &[[0, 1], [1, 3]]);
        assert!(l.has_frozen_pairs());
        let mut r = PairList::new();
        r.restore(
            l.pairs().to_vec(),
            Vec::new(),
            l.ref_pos().to_vec(),
            1,
            &p,
            Bounds::walls(&[]),
            0.001,
        );
        assert!(r.has_frozen_pairs());
    }
}
