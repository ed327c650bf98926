//! The two passes of a step over the particle arrays (ARCHITECTURE.md,
//! "One step").
//!
//! * **Advance** (per particle): velocity Verlet's opening half-kick and
//!   drift, the list's displacement test (whose sum also catches
//!   non-finite positions), the escape tests of the particles that can
//!   have escaped while the list is fresh (near a box face, or with a
//!   candidate wall; without a matching list every particle), and the
//!   reset of the force to the body force.
//! * **Scatter** (per tally block of particles): first the block's
//!   half-list pairs `(i, j)`, `j > i`, in list order, in one flat loop:
//!   each pair's force is computed once and added to `i` and subtracted
//!   from `j` (Newton's third law); then each particle `i` of the block:
//!   its analytic walls (only the particles that have candidates are
//!   visited), velocity Verlet's closing half-kick, and its dashpot work
//!   along this step's displacement and along the next one (predicted
//!   with the same arithmetic the next step will do). When the block's
//!   pairs are done every pair that touches one of its particles has been
//!   added (the other pairs of `i` belong to earlier particles), so the
//!   block is finished in the same visit, while it is in cache.
//!
//! Both passes stop at the last mobile particle: the cell sort puts frozen
//! particles behind the mobile ones, and a frozen particle has neither own
//! pairs nor a force.
//!
//! **Threads.** The particles are cut into contiguous ranges of whole
//! [`TALLY_BLOCK`]s, several per thread. A range writes only its own forces: a
//! pair whose second particle lies in a later range is left to that range,
//! which computes it again ("incoming" pairs) before its own pairs. The
//! force on each particle is then the same sequence of additions for any
//! cut: body force, the pairs `(a, j)` in list order (incoming first, since
//! their `a` is smaller), its own pairs, its walls. Sums over particles
//! (energies, work, contacts) are taken per tally block and added in block
//! order. So the result is bitwise independent of the number of threads.
//! Velocities read by the pairs are the half-step ones: on one thread the
//! closing kick of `i` happens after every pair that reads `v_i`, so it is
//! done in place ([`InPlace`]); with several ranges a neighbour range may
//! still read `v_i`, so the kicked velocities go to a second array
//! ([`Split`]) swapped in after the pass.

use super::Tally;
use super::ledger::Partner;
use crate::body::{BodyForce, BodyInput, Fields};
use crate::contact::{LawKernel, pair_geometry};
use crate::math::{Angular, Dim, Vector};
use crate::pairlist::PairList;
use crate::wall::Wall;

/// Particles per tally block. Every floating-point sum over particles is
/// taken per block and the blocks are added in order, so the block, not
/// the thread, fixes the rounding.
pub const TALLY_BLOCK: usize = 256;

/// Length of each thread's range of particles (a whole number of tally
/// blocks) when `n` particles are shared by `threads` threads.
pub(super) fn range_len(n: usize, threads: usize) -> usize {
    let blocks = n.div_ceil(TALLY_BLOCK).max(1);
    blocks.div_ceil(threads.max(1)) * TALLY_BLOCK
}

/// The slots whose particles a subdomain's ledger counts (its own:
/// [`crate::domain`]), so that the subdomains' ledgers add up to the
/// whole system's. A pair counts with its first particle. The passes
/// take each tally block in runs of slots counted, or not, as a whole:
/// one run per block when every slot counts (one process: the same sums
/// as without runs), more where a block mixes a subdomain's own particles
/// with ghosts. The default: every slot counts.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Counted<'a> {
    /// per slot: counted; empty: every slot is
    pub mask: &'a [bool],
    /// the slots `i > 0` with `mask[i] != mask[i - 1]`, ascending
    pub cuts: &'a [u32],
}

impl Counted<'_> {
    /// The run of slots `lo + from..lo + stop` (`stop ≤ end`) counted,
    /// or not, as a whole: `(stop, counted)`.
    #[inline(always)]
    pub fn run(&self, lo: usize, from: usize, end: usize) -> (usize, bool) {
        if self.mask.is_empty() {
            return (end, true);
        }
        let c = self.cuts.partition_point(|&c| c as usize <= lo + from);
        let stop = self
            .cuts
            .get(c)
            .map_or(end, |&c| (c as usize - lo).min(end));
        (stop, self.mask[lo + from])
    }
}

/// Read and write access to the velocities during the scatter pass.
pub(super) trait VelAccess<V> {
    /// The half-step velocity of particle `j`.
    fn get(&self, j: usize) -> V;
    /// Sets the end-of-step velocity of particle `i` (of this range).
    fn put(&mut self, i: usize, v: V);
    /// Particle `i` keeps the velocity `v` (no kick).
    fn keep(&mut self, i: usize, v: V);
    /// Number of particles `get` reads.
    fn len(&self) -> usize;
}

/// One range holding every particle: velocities updated in place.
pub(super) struct InPlace<'a, V>(pub &'a mut [V]);

impl<V: Vector> VelAccess<V> for InPlace<'_, V> {
    #[inline(always)]
    fn get(&self, j: usize) -> V {
        self.0[j]
    }
    #[inline(always)]
    fn put(&mut self, i: usize, v: V) {
        self.0[i] = v;
    }
    #[inline(always)]
    fn keep(&mut self, _: usize, _: V) {}
    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }
}

/// One of several ranges: reads all half-step velocities, writes its own
/// end-of-step velocities to a separate array.
pub(super) struct Split<'a, V> {
    /// Half-step velocities of every particle.
    pub read: &'a [V],
    /// End-of-step velocities of this range.
    pub out: &'a mut [V],
    /// First particle of the range.
    pub lo: usize,
}

impl<V: Vector> VelAccess<V> for Split<'_, V> {
    #[inline(always)]
    fn get(&self, j: usize) -> V {
        self.read[j]
    }
    #[inline(always)]
    fn put(&mut self, i: usize, v: V) {
        self.out[i - self.lo] = v;
    }
    #[inline(always)]
    fn keep(&mut self, i: usize, v: V) {
        self.out[i - self.lo] = v;
    }
    #[inline(always)]
    fn len(&self) -> usize {
        self.read.len()
    }
}

/// The integrator of the next step, for its predicted displacement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Next {
    /// `Δx = (v + F/m Δt/2) Δt`.
    Verlet,
    /// `Δx = v Δt`.
    Euler,
    /// `Δx = x_prev + 2 v Δt − x`.
    Central,
}

/// What the scatter pass reads; `L` is the contact laws' kernel.
pub(super) struct Scatter<'a, V, L> {
    pub pos: &'a [V],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    /// 0 for frozen particles.
    pub inv_mass: &'a [f64],
    pub list: &'a PairList<V>,
    pub particle_law: L,
    pub wall_law: L,
    pub walls: &'a [Wall<V>],
    /// `Some(h)`: velocity Verlet's closing half-kick `v += F/m h`.
    pub kick: Option<f64>,
    /// The step's displacement is `v Δt` (velocity Verlet) rather than `disp`.
    pub vv: bool,
    pub dt: f64,
    pub disp: &'a [V],
    /// The next step's integrator.
    pub next: Next,
    /// Positions of the previous step (central difference).
    pub x_prev: &'a [V],
    /// Take the AVX2 copy of the pass where the CPU has it
    /// ([`crate::simd`]; the same bits either way).
    pub avx2: bool,
    /// The slots whose particles the ledger counts (a subdomain's own).
    pub counted: Counted<'a>,
}

/// The force of one pair on its first particle, with its dashpot part.
struct PairForce<V> {
    force: V,
    damp: V,
    elastic: f64,
    overlap: f64,
}

impl<V: Vector, L: LawKernel> Scatter<'_, V, L> {
    /// `FROZEN`: the pair may have a frozen particle (then it takes the
    /// wall law); otherwise both particles are mobile.
    #[inline(always)]
    fn pair<A: VelAccess<V>, const FROZEN: bool>(
        &self,
        i: usize,
        j: usize,
        xi: V,
        vi: V,
        vel: &A,
    ) -> Option<PairForce<V>> {
        let g = pair_geometry(
            xi,
            self.pos[j],
            self.radius[i],
            self.radius[j],
            vi,
            vel.get(j),
            self.inv_mass[i],
            self.inv_mass[j],
        )?;
        // frozen particles (walls) have inv_mass = 0
        let law = if FROZEN && (self.inv_mass[i] == 0.0 || self.inv_mass[j] == 0.0) {
            &self.wall_law
        } else {
            &self.particle_law
        };
        let f = law.eval_geometry(&g);
        Some(PairForce {
            force: g.normal * f.f_n,
            damp: g.normal * f.f_damp,
            elastic: f.elastic_energy,
            overlap: g.overlap,
        })
    }

    /// The scatter pass over particles `lo..hi`: `f` holds the body forces
    /// of that range on entry and the total forces on exit; `fd` is scratch
    /// for the dashpot forces (zero on entry and on exit), used only when
    /// `DAMPED` (a law has a dashpot or a clamp); `tallies` has one entry per
    /// tally block of the range.
    ///
    /// A velocity-Verlet step takes the AVX2 copy where the CPU has it
    /// and [`Self::avx2`] asks for it ([`crate::simd`]: the same bits
    /// either way).
    pub(super) fn range<A: VelAccess<V>, const DAMPED: bool>(
        &self,
        lo: usize,
        hi: usize,
        f: &mut [V],
        fd: &mut [V],
        vel: &mut A,
        tallies: &mut [Tally],
    ) {
        // the usual step, velocity Verlet, gets its own copy of the loop;
        // so do lists without frozen particles (no wall law to select)
        let verlet = self.vv && self.kick.is_some() && self.next == Next::Verlet;
        #[cfg(target_arch = "x86_64")]
        if verlet && self.avx2 && crate::simd::avx2() {
            // SAFETY: the CPU has AVX2 (`crate::simd::avx2` detected it)
            return unsafe { self.range_avx2::<A, DAMPED>(lo, hi, f, fd, vel, tallies) };
        }
        if verlet {
            self.range_verlet::<A, DAMPED>(lo, hi, f, fd, vel, tallies)
        } else if self.list.has_frozen_pairs() {
            self.range_with::<A, DAMPED, false, true>(lo, hi, f, fd, vel, tallies)
        } else {
            self.range_with::<A, DAMPED, false, false>(lo, hi, f, fd, vel, tallies)
        }
    }

    /// The velocity-Verlet copies of [`Self::range_with`], with and
    /// without frozen pairs.
    #[inline(always)]
    fn range_verlet<A: VelAccess<V>, const DAMPED: bool>(
        &self,
        lo: usize,
        hi: usize,
        f: &mut [V],
        fd: &mut [V],
        vel: &mut A,
        tallies: &mut [Tally],
    ) {
        if self.list.has_frozen_pairs() {
            self.range_with::<A, DAMPED, true, true>(lo, hi, f, fd, vel, tallies)
        } else {
            self.range_with::<A, DAMPED, true, false>(lo, hi, f, fd, vel, tallies)
        }
    }

    /// The velocity-Verlet copies of [`Self::range_with`] compiled with
    /// AVX2 (the other integrators stay on the baseline copies).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn range_avx2<A: VelAccess<V>, const DAMPED: bool>(
        &self,
        lo: usize,
        hi: usize,
        f: &mut [V],
        fd: &mut [V],
        vel: &mut A,
        tallies: &mut [Tally],
    ) {
        self.range_verlet::<A, DAMPED>(lo, hi, f, fd, vel, tallies)
    }

    /// [`Self::range`]; `VERLET`: a velocity-Verlet step (closing kick,
    /// displacement `v Δt`, the next step velocity Verlet too); `FROZEN`:
    /// some listed pair has a frozen particle.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn range_with<A: VelAccess<V>, const DAMPED: bool, const VERLET: bool, const FROZEN: bool>(
        &self,
        lo: usize,
        hi: usize,
        f: &mut [V],
        fd: &mut [V],
        vel: &mut A,
        tallies: &mut [Tally],
    ) {
        // the per-particle arrays cut to one length, so that one bounds
        // check on a pair's index covers all of them
        // (the velocities' length too, so `vel.get` needs no check of its own)
        let n_all = vel.len();
        let this = Scatter {
            pos: &self.pos[..n_all],
            radius: &self.radius[..n_all],
            mass: &self.mass[..n_all],
            inv_mass: &self.inv_mass[..n_all],
            ..*self
        };
        let s = &this;
        let (kick, vv, next) = if VERLET {
            (Some(0.5 * s.dt), true, Next::Verlet)
        } else {
            (s.kick, s.vv, s.next)
        };
        let list = s.list;
        if lo > 0 {
            // pairs of earlier ranges that end in this one, in list order
            for a in lo.saturating_sub(list.span())..lo {
                let (xa, va) = (s.pos[a], vel.get(a));
                for k in list.first(a) {
                    let j = list.second(k);
                    if j < lo || j >= hi {
                        continue;
                    }
                    if let Some(p) = s.pair::<A, FROZEN>(a, j, xa, va, vel) {
                        f[j - lo] -= p.force;
                        if DAMPED {
                            fd[j - lo] -= p.damp;
                        }
                    }
                }
            }
        }
        // the range's slices: indices below are checked once, here
        let nr = hi - lo;
        let (f, fd) = (&mut f[..nr], &mut fd[..if DAMPED { nr } else { 0 }]);
        let offsets = &list.offsets()[lo..=hi];
        let pairs = list.pairs();
        let (wall_offsets, wall_indices) = (&list.wall_offsets()[lo..=hi], list.wall_indices());
        // the particles of the range that have wall candidates, in order
        // (mobile ones only, so the frozen `continue` below never skips one)
        let with_walls = list.wall_particles();
        let mut next_wall = with_walls.partition_point(|&p| (p as usize) < lo);
        let mut next_wall_particle = with_walls
            .get(next_wall)
            .map_or(usize::MAX, |&p| p as usize);
        let inv_mass = &s.inv_mass[lo..hi];
        let (pos, radius) = (s.pos, s.radius);
        let dt = s.dt;
        for (b, tally) in tallies.iter_mut().enumerate() {
            let start = b * TALLY_BLOCK;
            let end = (start + TALLY_BLOCK).min(nr);
            // the block in runs that the ledger counts or not as a whole
            // (one run but in a subdomain: [`Counted`])
            let mut block = Tally::default();
            let mut seg = start;
            while seg < end {
                let (stop, counted) = s.counted.run(lo, seg, end);
                let stop = stop.min(end);
                // SAFETY: `seg < stop ≤ end ≤ nr` (the loop's condition, the
                // `min`s): said to the compiler, which then checks no index
                // of the range's slices below, as with whole blocks
                unsafe { std::hint::assert_unchecked(seg < stop && stop <= nr) };
                let mut t = Tally::default();
                // the block's own pairs in list order, in one flat loop (no
                // inner loop per particle whose varying trip count the branch
                // predictor misses)
                for &[i, j] in &pairs[offsets[seg] as usize..offsets[stop] as usize] {
                    let (i, j) = (i as usize, j as usize);
                    let xi = pos[i];
                    let rsum = radius[i] + radius[j];
                    // the cheap test first: most listed pairs do not touch
                    if (pos[j] - xi).length_squared() >= rsum * rsum {
                        continue;
                    }
                    let Some(p) = s.pair::<A, FROZEN>(i, j, xi, vel.get(i), vel) else {
                        continue;
                    };
                    f[i - lo] += p.force;
                    if DAMPED {
                        fd[i - lo] += p.damp;
                    }
                    if j < hi {
                        f[j - lo] -= p.force;
                        if DAMPED {
                            fd[j - lo] -= p.damp;
                        }
                    }
                    s.tally_pair::<FROZEN>(&mut t, i, j, &p);
                }
                // then each particle of the block, whose pairs are all added:
                // walls, kick, dashpot work
                for li in seg..stop {
                    let i = lo + li;
                    let (xi, ri, vi) = (pos[i], radius[i], vel.get(i));
                    let mut fi = f[li];
                    let mut fdi = if DAMPED { fd[li] } else { V::ZERO };
                    let im = inv_mass[li];
                    if im == 0.0 {
                        // frozen
                        f[li] = V::ZERO;
                        if DAMPED {
                            fd[li] = V::ZERO;
                        }
                        vel.keep(i, vi);
                        continue;
                    }
                    // most particles have no candidate wall: one compare, and
                    // the wall loop out of line (the particle loop keeps its
                    // registers)
                    if i == next_wall_particle {
                        next_wall += 1;
                        next_wall_particle = with_walls
                            .get(next_wall)
                            .map_or(usize::MAX, |&p| p as usize);
                        let walls =
                            &wall_indices[wall_offsets[li] as usize..wall_offsets[li + 1] as usize];
                        // values in, values out: no pointer to the block's
                        // sums escapes, so they stay in registers
                        (fi, fdi, t) = s.add_walls::<DAMPED>(i, walls, (xi, ri, vi), (fi, fdi), t);
                    }
                    f[li] = fi;
                    let v_end = match kick {
                        Some(h) => {
                            let v = vi + fi * (h * im);
                            vel.put(i, v);
                            v
                        }
                        None => {
                            vel.keep(i, vi);
                            vi
                        }
                    };
                    if DAMPED {
                        fd[li] = V::ZERO;
                        let dx = if vv { vi * dt } else { s.disp[i] };
                        t.work_new += fdi.dot(dx);
                        let dx_next = match next {
                            Next::Verlet => (v_end + fi * (0.5 * dt * im)) * dt,
                            Next::Euler => v_end * dt,
                            Next::Central => s.x_prev[i] + v_end * (2.0 * dt) - xi,
                        };
                        t.work_next += fdi.dot(dx_next);
                    }
                }
                block.take(t, counted, stop - seg == end - start);
                seg = stop;
            }
            *tally = block;
        }
    }

    /// Adds the analytic walls `walls` touching particle `i` (at `xi`, of
    /// radius `ri` and velocity `vi`) to its force `fi` and dashpot force
    /// `fdi` and to the block's sums `t`, and returns the three.
    #[inline(never)]
    fn add_walls<const DAMPED: bool>(
        &self,
        i: usize,
        walls: &[u16],
        (xi, ri, vi): (V, f64, V),
        (mut fi, mut fdi): (V, V),
        mut t: Tally,
    ) -> (V, V, Tally) {
        for &w in walls {
            let w = w as usize;
            let Some(g) = self.walls[w].geometry(xi, ri, vi, self.mass[i]) else {
                continue;
            };
            let fw = self.wall_law.eval_geometry(&g);
            fi += g.normal * fw.f_n;
            if DAMPED {
                fdi += g.normal * fw.f_damp;
            }
            t.elastic += fw.elastic_energy;
            t.contacts += 1;
            t.worst.overlap = t.worst.overlap.max(g.overlap);
            let rel = g.overlap / ri;
            if rel > t.worst.rel {
                t.worst.rel = rel;
                t.worst.slot = i;
                t.worst.partner = Partner::Wall(w);
            }
        }
        (fi, fdi, t)
    }

    /// Adds a touching pair to the block's sums and worst overlap
    /// (`FROZEN`: the pair may have a frozen particle).
    #[inline(always)]
    fn tally_pair<const FROZEN: bool>(&self, t: &mut Tally, i: usize, j: usize, p: &PairForce<V>) {
        t.elastic += p.elastic;
        t.contacts += 1;
        // compare-and-set rather than f64::max / min, whose NaN rules cost
        // instructions: neither overlaps nor radii are NaN here
        if p.overlap > t.worst.overlap {
            t.worst.overlap = p.overlap;
        }
        // against a frozen (wall) particle the overlap is measured
        // relative to the mobile particle, as against an analytic wall
        let (ri, rj) = (self.radius[i], self.radius[j]);
        let (slot, other, r_ref) = if FROZEN && self.inv_mass[i] == 0.0 {
            (j, i, rj)
        } else if FROZEN && self.inv_mass[j] == 0.0 {
            (i, j, ri)
        } else {
            (i, j, if rj < ri { rj } else { ri })
        };
        // a product first, the division only for a candidate worst pair
        if p.overlap > t.worst.rel * r_ref {
            let rel = p.overlap / r_ref;
            if rel > t.worst.rel {
                t.worst.rel = rel;
                t.worst.slot = slot;
                t.worst.partner = Partner::Particle(other);
            }
        }
    }
}

/// The body forces: uniform fields and user forces.
pub(super) struct Body<'a, D: Dim> {
    pub fields: Fields<D::Vector>,
    pub custom: &'a [Box<dyn BodyForce<D>>],
    pub mass: &'a [f64],
    pub charge: &'a [f64],
    pub id: &'a [u64],
    /// Time of the state (s).
    pub time: f64,
}

impl<D: Dim> Body<'_, D> {
    /// The body force on particle `i` at `x`, `v` (N).
    #[inline(always)]
    pub(super) fn force(&self, i: usize, x: D::Vector, v: D::Vector) -> D::Vector {
        let mut total = self.fields.gravity * self.mass[i] + self.fields.electric * self.charge[i];
        if !self.custom.is_empty() {
            let input = BodyInput {
                id: self.id[i],
                pos: x,
                vel: v,
                mass: self.mass[i],
                charge: self.charge[i],
                time: self.time,
            };
            for c in self.custom {
                total += c.force(&input);
            }
        }
        total
    }
}

/// What the advance pass reads.
pub(super) struct Advance<'a, D: Dim> {
    pub body: Body<'a, D>,
    /// 0 for frozen particles.
    pub inv_mass: &'a [f64],
    /// The list's reference positions and wall candidates, `None` when the
    /// list no longer matches the particles (then every wall is tested).
    pub list: Option<&'a PairList<D::Vector>>,
    pub walls: &'a [Wall<D::Vector>],
    pub box_min: D::Vector,
    pub box_max: D::Vector,
    pub dt: f64,
    /// Velocity Verlet: kick and drift here; otherwise the integrator has
    /// moved the particles already.
    pub vv: bool,
    /// Velocity Verlet with rotation: the inverse moments of inertia
    /// (1/(kg m²)) when this pass also gives the particles of its ranges
    /// their rotational half-kick `ω += T/I Δt/2` and resets their torque
    /// (otherwise [`super::Simulation::rotate_first`] does, alone).
    pub spin: Option<&'a [f64]>,
}

/// Order-independent results of the advance pass over a range.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Advanced {
    /// Some mobile particle is outside the box (this includes every
    /// non-finite position: the box is finite) or behind a candidate wall.
    pub escaped: bool,
    /// Largest squared displacement since the list build.
    pub max_sq: f64,
    /// Some angular velocity of the pass's half-kick is not finite.
    pub spin_nonfinite: bool,
}

impl Advanced {
    pub(super) fn merge(self, o: Self) -> Self {
        Self {
            escaped: self.escaped || o.escaped,
            max_sq: self.max_sq.max(o.max_sq),
            spin_nonfinite: self.spin_nonfinite || o.spin_nonfinite,
        }
    }
}

impl<D: Dim> Advance<'_, D> {
    /// The rotational half-kick of velocity Verlet over particles `lo..`
    /// (the length of `w`, their angular velocities; `t` their torques):
    /// `ω += T (Δt/2) / I`, then `T = 0`, in
    /// [`super::Simulation::rotate_first`]'s arithmetic, when
    /// [`Self::spin`] is set (nothing otherwise). Returns whether every new
    /// ω is finite.
    fn spin_range(&self, lo: usize, w: &mut [D::Angular], t: &mut [D::Angular]) -> bool {
        let Some(inv_inertia) = self.spin else {
            return true;
        };
        let n = w.len();
        let (t, ii) = (&mut t[..n], &inv_inertia[lo..lo + n]);
        let mut finite = true;
        for ((w, t), &ii) in w.iter_mut().zip(t.iter_mut()).zip(ii) {
            let wh = spin_half_kick(*w, *t, ii, self.dt);
            *w = wh;
            *t = D::Angular::ZERO;
            finite &= wh.is_finite();
        }
        finite
    }

    /// [`Self::range`] and then [`Self::spin_range`] over the same
    /// particles.
    #[inline]
    #[allow(clippy::type_complexity)]
    pub(super) fn range_and_spin(
        &self,
        lo: usize,
        (x, v, f): (&mut [D::Vector], &mut [D::Vector], &mut [D::Vector]),
        (w, t): (&mut [D::Angular], &mut [D::Angular]),
    ) -> Advanced {
        let mut done = self.range(lo, x, v, f);
        done.spin_nonfinite = !self.spin_range(lo, w, t);
        done
    }

    /// The advance pass over particles `lo..` (the length of `x`).
    pub(super) fn range(
        &self,
        lo: usize,
        x: &mut [D::Vector],
        v: &mut [D::Vector],
        f: &mut [D::Vector],
    ) -> Advanced {
        // the loop-invariant choices, made once: integrator, list, body force
        let body = if !self.body.custom.is_empty() {
            BODY_CUSTOM
        } else if self.body.fields.electric != D::Vector::ZERO {
            BODY_FIELDS
        } else {
            BODY_GRAVITY
        };
        match (self.vv, self.list.is_some(), body) {
            (true, true, BODY_GRAVITY) => self.range_with::<true, true, BODY_GRAVITY>(lo, x, v, f),
            (true, true, BODY_FIELDS) => self.range_with::<true, true, BODY_FIELDS>(lo, x, v, f),
            (true, true, _) => self.range_with::<true, true, BODY_CUSTOM>(lo, x, v, f),
            (true, false, _) => self.range_with::<true, false, BODY_CUSTOM>(lo, x, v, f),
            (false, true, _) => self.range_with::<false, true, BODY_CUSTOM>(lo, x, v, f),
            (false, false, _) => self.range_with::<false, false, BODY_CUSTOM>(lo, x, v, f),
        }
    }

    /// [`Self::range`] for one integrator (`VV`), list state (`LIST`: the
    /// list matches the particles) and kind of body force (`BODY`).
    fn range_with<const VV: bool, const LIST: bool, const BODY: u8>(
        &self,
        lo: usize,
        x: &mut [D::Vector],
        v: &mut [D::Vector],
        f: &mut [D::Vector],
    ) -> Advanced {
        let n = x.len();
        // the range's slices, all of length n, walked together (no index,
        // no bounds check in the loop)
        let (v, f) = (&mut v[..n], &mut f[..n]);
        let inv_mass = &self.inv_mass[lo..lo + n];
        let mass = &self.body.mass[lo..lo + n];
        let charge = &self.body.charge[lo..lo + n];
        let (g, e) = (self.body.fields.gravity, self.body.fields.electric);
        let (blo, bhi) = (self.box_min, self.box_max);
        let (dt, h) = (self.dt, 0.5 * self.dt);
        let mut escaped = false;
        let mut max_sq: f64 = 0.0;
        // one particle: kick, drift, escape test, body force; the squared
        // displacement since the list build is returned (0 without a list)
        let mut one = |li: usize, x: &mut D::Vector, v: &mut D::Vector, f: &mut D::Vector| {
            let im = inv_mass[li];
            // frozen particles (inv_mass = 0) never move and feel no force
            if im == 0.0 {
                *f = D::Vector::ZERO;
                return false;
            }
            let mut vi = *v;
            if VV {
                vi += *f * (h * im);
                *x += vi * dt;
                *v = vi;
            }
            let xi = *x;
            if !LIST {
                escaped |= !xi.within(blo, bhi);
                for w in self.walls {
                    escaped |= w.distance(xi) < 0.0;
                }
            }
            *f = match BODY {
                BODY_GRAVITY => g * mass[li],
                BODY_FIELDS => g * mass[li] + e * charge[li],
                _ => self.body.force(lo + li, xi, vi),
            };
            true
        };
        match self.list {
            Some(l) if LIST => {
                let refs = &l.ref_pos()[lo..lo + n];
                let it = x.iter_mut().zip(v.iter_mut()).zip(f.iter_mut());
                // the sum of the squared displacements is not finite
                // when a position is not
                let mut probe = 0.0;
                for (li, (((x, v), f), r)) in it.zip(refs).enumerate() {
                    if one(li, x, v, f) {
                        let d2 = (*x - *r).length_squared();
                        probe += d2;
                        if d2 > max_sq {
                            max_sq = d2;
                        }
                    }
                }
                escaped |= !probe.is_finite();
            }
            _ => {
                let it = x.iter_mut().zip(v.iter_mut()).zip(f.iter_mut());
                for (li, ((x, v), f)) in it.enumerate() {
                    one(li, x, v, f);
                }
            }
        }
        if let Some(l) = self.list.filter(|_| LIST) {
            // the candidate walls, visited only for the few particles that
            // have any (at their new positions)
            let (wo, wi, with) = (l.wall_offsets(), l.wall_indices(), l.wall_particles());
            let first = with.partition_point(|&p| (p as usize) < lo);
            let last = with.partition_point(|&p| (p as usize) < lo + n);
            for &p in &with[first..last] {
                let p = p as usize;
                for &w in &wi[wo[p] as usize..wo[p + 1] as usize] {
                    escaped |= self.walls[w as usize].distance(x[p - lo]) < 0.0;
                }
            }
            // the box, likewise, only for the particles near its faces
            let near = l.box_particles();
            let first = near.partition_point(|&p| (p as usize) < lo);
            let last = near.partition_point(|&p| (p as usize) < lo + n);
            for &p in &near[first..last] {
                escaped |= !x[p as usize - lo].within(blo, bhi);
            }
        }
        Advanced {
            escaped,
            max_sq,
            spin_nonfinite: false,
        }
    }
}

/// Velocity Verlet's rotational half-kick of one particle: `ω + T (Δt/2)
/// / I` (rad/s) from its angular velocity `w`, torque `t` (N m) and
/// inverse moment of inertia `inv_inertia` (1/(kg m²)). The one
/// expression for the advance pass's ranges and for
/// [`super::Simulation::rotate_first`], so that both give the same bits.
#[inline(always)]
pub(super) fn spin_half_kick<A: Angular>(w: A, t: A, inv_inertia: f64, dt: f64) -> A {
    w + t * (0.5 * dt * inv_inertia)
}

/// Body force: gravity only.
const BODY_GRAVITY: u8 = 0;
/// Body force: gravity and the electric field.
const BODY_FIELDS: u8 = 1;
/// Body force: with user forces.
const BODY_CUSTOM: u8 = 2;

#[cfg(test)]
mod tests {
    //! The scatter pass cut into ranges at any tally-block boundaries gives
    //! bitwise the result of one range: forces, dashpot forces, velocities
    //! and every block's tally.
    use super::*;
    use crate::contact::{Damping, NormalLaw};
    use crate::math::D2;
    use crate::neighbor::Search;
    use crate::pairlist::Bounds;
    use crate::particles::{ParticleInit, Particles};
    use glam::DVec2;
    use rand_xoshiro::rand_core::{Rng, SeedableRng};

    fn bits(v: &[DVec2]) -> Vec<u64> {
        v.iter()
            .flat_map(|x| [x.x.to_bits(), x.y.to_bits()])
            .collect()
    }

    #[test]
    fn any_cut_into_ranges_gives_the_same_bits() {
        // a dense random polydisperse packing, one particle in ten frozen,
        // in a box with four walls; the brute-force list is in creation
        // order, so pairs reach far back (large span)
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut u =
            |a: f64, b: f64| a + (b - a) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let mut p = Particles::<D2>::new();
        let n = 1500;
        for k in 0..n {
            let x = DVec2::new(u(0.0, 1.0), u(0.0, 1.0));
            let r = u(0.008, 0.014);
            let v = DVec2::new(u(-1.0, 1.0), u(-1.0, 1.0));
            let q = ParticleInit::new(x, r, 1e-3 * (1.0 + r)).with_vel(v);
            p.push(if k % 10 == 3 { q.frozen() } else { q });
        }
        let walls: Vec<Wall<DVec2>> = crate::wall::BoxSide::all::<D2>()
            .iter()
            .map(|s| s.plane(DVec2::ZERO, DVec2::ONE))
            .collect();
        let mut list = PairList::new();
        list.rebuild(&p, &mut Search::BruteForce, Bounds::walls(&walls), 0.002);
        assert!(list.span() > n / 2, "span {}", list.span());
        let pl = NormalLaw::linear(1e4, Damping::MassScaled(300.0));
        let wl = NormalLaw::linear(2e4, Damping::Ratio(0.3));
        // the velocity-Verlet copy of the loop, and the general one (a
        // central-difference step: no kick, recorded displacements)
        let disp: Vec<DVec2> = (0..n).map(|i| p.vel[i] * 1e-5).collect();
        let x_prev: Vec<DVec2> = (0..n).map(|i| p.pos[i] - disp[i]).collect();
        let verlet = Scatter {
            pos: &p.pos,
            radius: &p.radius,
            mass: &p.mass,
            inv_mass: &p.inv_mass,
            list: &list,
            particle_law: pl,
            wall_law: wl,
            walls: &walls,
            kick: Some(5e-6),
            vv: true,
            dt: 1e-5,
            disp: &disp,
            next: Next::Verlet,
            x_prev: &x_prev,
            avx2: true,
            counted: Counted::default(),
        };
        let central = Scatter {
            kick: None,
            vv: false,
            next: Next::Central,
            ..verlet
        };
        let f0: Vec<DVec2> = (0..n).map(|i| DVec2::new(0.0, -9.81 * p.mass[i])).collect();
        let blocks = n.div_ceil(TALLY_BLOCK);
        let run = |s: &Scatter<DVec2, NormalLaw>, cuts: &[usize]| {
            let (mut f, mut fd) = (f0.clone(), vec![DVec2::ZERO; n]);
            let mut t = vec![Tally::default(); blocks];
            let mut v = p.vel.clone();
            if cuts.is_empty() {
                s.range::<_, true>(0, n, &mut f, &mut fd, &mut InPlace(&mut v), &mut t);
            } else {
                let mut bounds = vec![0];
                bounds.extend(cuts.iter().map(|c| c * TALLY_BLOCK));
                bounds.push(n);
                for w in bounds.windows(2) {
                    let (lo, hi) = (w[0], w[1]);
                    let mut a = Split {
                        read: &p.vel,
                        out: &mut v[lo..hi],
                        lo,
                    };
                    let tb = lo / TALLY_BLOCK..hi.div_ceil(TALLY_BLOCK);
                    s.range::<_, true>(lo, hi, &mut f[lo..hi], &mut fd[lo..hi], &mut a, &mut t[tb]);
                }
            }
            assert!(fd.iter().all(|x| *x == DVec2::ZERO), "scratch left zero");
            let sums: Vec<_> = t
                .iter()
                .map(|t| {
                    let w = (t.work_new.to_bits(), t.work_next.to_bits());
                    (t.elastic.to_bits(), t.contacts, w)
                })
                .collect();
            (bits(&f), bits(&v), sums)
        };
        for s in [&verlet, &central] {
            let one = run(s, &[]);
            assert!(one.2.iter().map(|s| s.1).sum::<usize>() > 500, "contacts");
            for cuts in [&[3][..], &[1, 2], &[1, 3, 5], &[5]] {
                assert!(run(s, cuts) == one, "cut at blocks {cuts:?}");
            }
            // the baseline copy of the loop gives the AVX2 copy's bits
            let plain = Scatter { avx2: false, ..*s };
            assert!(run(&plain, &[]) == one, "AVX2 and baseline differ");
            assert!(
                run(&plain, &[1, 3, 5]) == one,
                "AVX2 and baseline differ (cut)"
            );
        }
        assert!(
            run(&verlet, &[]) != run(&central, &[]),
            "two different loops"
        );
    }
}
