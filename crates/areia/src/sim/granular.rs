//! The scatter pass of the general contact model: normal, tangential,
//! rolling and twisting forces from the law table by material pair,
//! rotation, contact history, periodic images.
//!
//! The structure is that of the frictionless pass ([`super::passes`]): per
//! tally block, first the block's listed pairs in list order, each computed
//! once and scattered to both particles (force, and torque `T₁`, `T₂`);
//! then each particle of the block: its analytic walls, the closing
//! half-kick of `v` and `ω`, and its share of the ledger work (translation
//! and rotation). The choice of sub-models is made per pair from the law
//! (a well-predicted branch), not by a generic parameter: one copy of the
//! loop serves every model, periodic or not, 2D and 3D aside. Frozen
//! particles have zero inverse mass and inertia; particles that must not
//! rotate have zero inverse inertia.
//!
//! History: the pair list keeps each contact's springs beside its slot
//! ([`HistAccess`]). A range writes the history of its own pairs only; the
//! pairs it recomputes for a later range ("incoming", and the far pairs
//! through periodic faces) read the old value. With one range the history
//! is updated in place; with several, the new values go to a second array
//! swapped in after the pass (as the velocities). A pair that no longer
//! touches gets a zero history.

use super::Tally;
use super::ledger::Partner;
use super::passes::{Next, TALLY_BLOCK};
use crate::contact::store::History;
use crate::contact::{ContactLaw, LawTable};
use crate::math::{Angular, Vector};
use crate::pairlist::PairList;
use crate::wall::Plane;

/// Read and write access to velocities and angular velocities.
pub(super) trait MotionAccess<V: Vector> {
    /// The half-step velocity of particle `j`.
    fn v(&self, j: usize) -> V;
    /// The half-step angular velocity of particle `j`.
    fn w(&self, j: usize) -> V::Angular;
    /// Sets the end-of-step velocities of particle `i` (of this range).
    fn put(&mut self, i: usize, v: V, w: V::Angular);
    /// Particle `i` keeps its velocities.
    fn keep(&mut self, i: usize, v: V, w: V::Angular);
}

/// One range: velocities updated in place.
pub(super) struct InPlace<'a, V: Vector> {
    pub v: &'a mut [V],
    pub w: &'a mut [V::Angular],
}

impl<V: Vector> MotionAccess<V> for InPlace<'_, V> {
    #[inline(always)]
    fn v(&self, j: usize) -> V {
        self.v[j]
    }
    #[inline(always)]
    fn w(&self, j: usize) -> V::Angular {
        self.w[j]
    }
    #[inline(always)]
    fn put(&mut self, i: usize, v: V, w: V::Angular) {
        self.v[i] = v;
        self.w[i] = w;
    }
    #[inline(always)]
    fn keep(&mut self, _: usize, _: V, _: V::Angular) {}
}

/// One of several ranges: reads all half-step velocities, writes its own
/// end-of-step velocities apart.
pub(super) struct Split<'a, V: Vector> {
    pub rv: &'a [V],
    pub rw: &'a [V::Angular],
    pub ov: &'a mut [V],
    pub ow: &'a mut [V::Angular],
    pub lo: usize,
}

impl<V: Vector> MotionAccess<V> for Split<'_, V> {
    #[inline(always)]
    fn v(&self, j: usize) -> V {
        self.rv[j]
    }
    #[inline(always)]
    fn w(&self, j: usize) -> V::Angular {
        self.rw[j]
    }
    #[inline(always)]
    fn put(&mut self, i: usize, v: V, w: V::Angular) {
        self.ov[i - self.lo] = v;
        self.ow[i - self.lo] = w;
    }
    #[inline(always)]
    fn keep(&mut self, i: usize, v: V, w: V::Angular) {
        self.put(i, v, w);
    }
}

/// The history arrays of some contacts: tangential springs, and, when a
/// law uses them, rolling springs and twist angles (else empty).
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct HistArrays<V> {
    pub t: Vec<V>,
    pub r: Vec<V>,
    pub tw: Vec<f64>,
}

impl<V: Vector> HistArrays<V> {
    /// `n` zero histories, with rolling/twisting parts when asked.
    pub fn reset(&mut self, n: usize, rolling: bool, twisting: bool) {
        self.t.clear();
        self.t.resize(n, V::ZERO);
        self.r.clear();
        self.r.resize(if rolling { n } else { 0 }, V::ZERO);
        self.tw.clear();
        self.tw.resize(if twisting { n } else { 0 }, 0.0);
    }

    /// Same shape as `o`.
    pub fn shape_like(&mut self, o: &Self) {
        self.t.resize(o.t.len(), V::ZERO);
        self.r.resize(o.r.len(), V::ZERO);
        self.tw.resize(o.tw.len(), 0.0);
    }

    #[inline(always)]
    pub fn get(&self, k: usize) -> History<V> {
        History {
            t: self.t[k],
            r: self.r.get(k).copied().unwrap_or(V::ZERO),
            tw: self.tw.get(k).copied().unwrap_or(0.0),
        }
    }

    #[inline(always)]
    pub fn set(&mut self, k: usize, h: History<V>) {
        self.t[k] = h.t;
        if let Some(r) = self.r.get_mut(k) {
            *r = h.r;
        }
        if let Some(tw) = self.tw.get_mut(k) {
            *tw = h.tw;
        }
    }
}

/// Mutable views of a part of some history arrays, from index `k0`.
pub(super) struct HistMut<'a, V> {
    pub t: &'a mut [V],
    pub r: &'a mut [V],
    pub tw: &'a mut [f64],
    pub k0: usize,
}

impl<V: Vector> HistMut<'_, V> {
    #[inline(always)]
    fn get(&self, k: usize) -> History<V> {
        let k = k - self.k0;
        History {
            t: self.t[k],
            r: self.r.get(k).copied().unwrap_or(V::ZERO),
            tw: self.tw.get(k).copied().unwrap_or(0.0),
        }
    }
    #[inline(always)]
    fn put(&mut self, k: usize, h: History<V>) {
        let k = k - self.k0;
        self.t[k] = h.t;
        if let Some(r) = self.r.get_mut(k) {
            *r = h.r;
        }
        if let Some(tw) = self.tw.get_mut(k) {
            *tw = h.tw;
        }
    }
}

/// Access to the pair histories during the pass.
pub(super) trait HistAccess<V: Vector> {
    /// The history of pair `k` at the start of the step.
    fn get(&self, k: usize) -> History<V>;
    /// The new history of pair `k` (of this range).
    fn put(&mut self, k: usize, h: History<V>);
}

/// One range: in place.
pub(super) struct HistInPlace<'a, V>(pub HistMut<'a, V>);

impl<V: Vector> HistAccess<V> for HistInPlace<'_, V> {
    #[inline(always)]
    fn get(&self, k: usize) -> History<V> {
        self.0.get(k)
    }
    #[inline(always)]
    fn put(&mut self, k: usize, h: History<V>) {
        self.0.put(k, h);
    }
}

/// One of several ranges: reads the old histories, writes its own apart.
pub(super) struct HistSplit<'a, V> {
    pub read: &'a HistArrays<V>,
    pub out: HistMut<'a, V>,
}

impl<V: Vector> HistAccess<V> for HistSplit<'_, V> {
    #[inline(always)]
    fn get(&self, k: usize) -> History<V> {
        self.read.get(k)
    }
    #[inline(always)]
    fn put(&mut self, k: usize, h: History<V>) {
        self.out.put(k, h);
    }
}

/// The per-particle accumulators of a range (forces, torques and the
/// non-conservative parts the ledger needs), all of the range's length.
pub(super) struct Acc<'a, V: Vector> {
    /// total force (body force on entry)
    pub f: &'a mut [V],
    /// total torque (zero on entry)
    pub t: &'a mut [V::Angular],
    /// normal dashpot force (scratch, zero on entry and exit)
    pub fd: &'a mut [V],
    /// tangential force (scratch)
    pub ft: &'a mut [V],
    /// torque of the tangential forces (scratch)
    pub tt: &'a mut [V::Angular],
}

/// What the pass reads.
pub(super) struct Granular<'a, V: Vector> {
    pub pos: &'a [V],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub material: &'a [u16],
    pub list: &'a PairList<V>,
    pub laws: &'a LawTable,
    pub walls: &'a [Plane<V>],
    /// image shift vectors by code (periodic runs; unused otherwise)
    pub shifts: [V; 27],
    /// `Some(h)`: velocity Verlet's closing half-kick.
    pub kick: Option<f64>,
    /// The step's displacement is `v Δt` (velocity Verlet).
    pub vv: bool,
    pub dt: f64,
    /// Δx and Δθ of the step (other integrators).
    pub disp: &'a [V],
    pub dtheta: &'a [V::Angular],
    pub next: Next,
    pub x_prev: &'a [V],
    /// update the histories (false for a force evaluation between steps)
    pub update: bool,
}

/// One touching contact: force on particle 1, torques on both, the
/// non-conservative parts and the energies.
struct Out<V: Vector> {
    force: V,
    damp: V,
    ft: V,
    ti: V::Angular,
    tj: V::Angular,
    tti: V::Angular,
    ttj: V::Angular,
    elastic: f64,
    ut: f64,
    ur: f64,
    overlap: f64,
}

/// The contact of two bodies: geometry given, the law's sub-models
/// evaluated, the history `h` updated.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn contact<V: Vector>(
    law: &ContactLaw,
    n: V,
    xi: f64,
    m_eff: f64,
    r_eff: f64,
    (ri, rj): (f64, f64),
    (vi, vj): (V, V),
    (wi, wj): (V::Angular, V::Angular),
    h: &mut History<V>,
    dt: f64,
) -> Out<V> {
    let vrel = vi - vj;
    let xi_dot = vrel.dot(n);
    let nf = law.normal.eval(xi, xi_dot, m_eff, r_eff);
    let fn_abs = nf.f_n.abs();
    let mut out = Out {
        force: n * nf.f_n,
        damp: n * nf.f_damp,
        ft: V::ZERO,
        ti: V::Angular::ZERO,
        tj: V::Angular::ZERO,
        tti: V::Angular::ZERO,
        ttj: V::Angular::ZERO,
        elastic: nf.elastic_energy,
        ut: 0.0,
        ur: 0.0,
        overlap: xi,
    };
    let tl = &law.tangential;
    if tl.is_active() {
        let (ai, aj) = (tl.lever(ri, xi), tl.lever(rj, xi));
        // velocity of 1 relative to 2 at the contact, tangential part
        let vt = vrel - n * xi_dot + V::ang_cross(wi * ai + wj * aj, n);
        let t = tl.eval(n, xi, m_eff, r_eff, vt, fn_abs, &mut h.t, dt);
        out.force += t.force;
        out.ft = t.force;
        let nxf = n.cross(t.force);
        out.tti = nxf * ai;
        out.ttj = nxf * aj;
        out.ut = t.energy;
    }
    out.ti = out.tti;
    out.tj = out.ttj;
    if law.rolling.is_active() {
        let r = law.rolling.eval(n, r_eff, wi - wj, fn_abs, &mut h.r, dt);
        out.ti += r.torque;
        out.tj -= r.torque;
        out.ur += r.energy;
    }
    if V::DIM == 3 && law.twisting.is_active() {
        let k_t = tl.k_t(xi, r_eff);
        let c_t = match tl.damping {
            crate::contact::TangentialDamping::None => 0.0,
            crate::contact::TangentialDamping::MassScaled(g) => m_eff * g,
            crate::contact::TangentialDamping::Sqrt(c) => c * (k_t * m_eff).sqrt(),
        };
        let a = (r_eff * xi).sqrt();
        let tw = law.twisting.eval(
            n,
            wi - wj,
            fn_abs,
            (k_t, c_t, tl.friction, a),
            &mut h.tw,
            dt,
        );
        out.ti += tw.torque;
        out.tj -= tw.torque;
        out.ur += tw.energy;
    }
    out
}

impl<V: Vector> Granular<'_, V> {
    /// Pair `k` = `(i, j)`: `None` when apart (the history is then zero).
    #[inline(always)]
    fn pair<A: MotionAccess<V>>(
        &self,
        k: usize,
        i: usize,
        j: usize,
        mot: &A,
        h: &mut History<V>,
    ) -> Option<Out<V>> {
        let xi_ = self.pos[i];
        let xj = if self.list.images().is_empty() {
            self.pos[j]
        } else {
            self.pos[j] + self.shifts[self.list.images()[k] as usize]
        };
        let d = xj - xi_;
        let (ri, rj) = (self.radius[i], self.radius[j]);
        let rsum = ri + rj;
        let d2 = d.length_squared();
        if d2 >= rsum * rsum {
            return None;
        }
        let inv_sum = self.inv_mass[i] + self.inv_mass[j];
        if inv_sum == 0.0 {
            return None;
        }
        let dist = d2.sqrt();
        let den = if dist > f64::MIN_POSITIVE {
            dist
        } else {
            f64::MIN_POSITIVE
        };
        let n = d / den;
        let law = self.laws.get(self.material[i], self.material[j]);
        let dt = if self.update { self.dt } else { 0.0 };
        Some(contact(
            law,
            n,
            rsum - dist,
            1.0 / inv_sum,
            ri * rj / rsum,
            (ri, rj),
            (mot.v(i), mot.v(j)),
            (mot.w(i), mot.w(j)),
            h,
            dt,
        ))
    }

    /// The pass over particles `lo..hi`; `acc` holds the range's
    /// accumulators, `walls` the histories of the range's wall candidates
    /// (from the range's first candidate on), `tallies` one entry per block.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn range<A: MotionAccess<V>, H: HistAccess<V>>(
        &self,
        lo: usize,
        hi: usize,
        acc: Acc<'_, V>,
        mot: &mut A,
        hist: &mut H,
        walls: &mut HistMut<'_, V>,
        tallies: &mut [Tally],
    ) {
        let list = self.list;
        let Acc { f, t, fd, ft, tt } = acc;
        // incoming pairs of earlier ranges that end in this one, each
        // particle's in list order: the far ones (smaller first particle)
        // before the near ones
        if lo > 0 {
            let far = list.far();
            let first = far.partition_point(|&k| (list.pairs()[k as usize][1] as usize) < lo);
            let near_start = lo.saturating_sub(list.span());
            for &k in &far[first..] {
                let [a, j] = list.pairs()[k as usize];
                let (a, j) = (a as usize, j as usize);
                if j >= hi {
                    break;
                }
                if a >= near_start {
                    continue;
                }
                let mut h = hist.get(k as usize);
                if let Some(o) = self.pair(k as usize, a, j, mot, &mut h) {
                    let q = j - lo;
                    f[q] -= o.force;
                    t[q] += o.tj;
                    fd[q] -= o.damp;
                    ft[q] -= o.ft;
                    tt[q] += o.ttj;
                }
            }
            for a in near_start..lo {
                for k in list.first(a) {
                    let j = list.second(k);
                    if j < lo || j >= hi {
                        continue;
                    }
                    let mut h = hist.get(k);
                    if let Some(o) = self.pair(k, a, j, mot, &mut h) {
                        let q = j - lo;
                        f[q] -= o.force;
                        t[q] += o.tj;
                        fd[q] -= o.damp;
                        ft[q] -= o.ft;
                        tt[q] += o.ttj;
                    }
                }
            }
        }
        let nr = hi - lo;
        let offsets = &list.offsets()[lo..=hi];
        let pairs = list.pairs();
        let (wall_offsets, wall_indices) = (list.wall_offsets(), list.wall_indices());
        let with_walls = list.wall_particles();
        let mut next_wall = with_walls.partition_point(|&p| (p as usize) < lo);
        let dt = self.dt;
        let (kick, vv, next) = (self.kick, self.vv, self.next);
        for (b, tally) in tallies.iter_mut().enumerate() {
            let mut tl = Tally::default();
            let start = b * TALLY_BLOCK;
            let end = (start + TALLY_BLOCK).min(nr);
            let (k0, k1) = (offsets[start] as usize, offsets[end] as usize);
            for (k, &[i, j]) in (k0..k1).zip(&pairs[k0..k1]) {
                let (i, j) = (i as usize, j as usize);
                let mut h = hist.get(k);
                let Some(o) = self.pair(k, i, j, mot, &mut h) else {
                    if self.update {
                        hist.put(k, History::default());
                    }
                    continue;
                };
                if self.update {
                    hist.put(k, h);
                }
                let q = i - lo;
                f[q] += o.force;
                t[q] += o.ti;
                fd[q] += o.damp;
                ft[q] += o.ft;
                tt[q] += o.tti;
                if j < hi {
                    let q = j - lo;
                    f[q] -= o.force;
                    t[q] += o.tj;
                    fd[q] -= o.damp;
                    ft[q] -= o.ft;
                    tt[q] += o.ttj;
                }
                self.tally_pair(&mut tl, i, j, &o);
            }
            for li in start..end {
                let i = lo + li;
                let (vi, wi) = (mot.v(i), mot.w(i));
                let im = self.inv_mass[i];
                if im == 0.0 {
                    f[li] = V::ZERO;
                    t[li] = V::Angular::ZERO;
                    fd[li] = V::ZERO;
                    ft[li] = V::ZERO;
                    tt[li] = V::Angular::ZERO;
                    mot.keep(i, vi, wi);
                    continue;
                }
                if with_walls.get(next_wall).is_some_and(|&p| p as usize == i) {
                    next_wall += 1;
                    let (q0, q1) = (wall_offsets[i] as usize, wall_offsets[i + 1] as usize);
                    for (q, &w) in (q0..q1).zip(&wall_indices[q0..q1]) {
                        let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft, &mut *tt);
                        self.wall(i, w as usize, q, (vi, wi), walls, acc, li, &mut tl);
                    }
                }
                let ii = self.inv_inertia[i];
                let (fi, ti) = (f[li], t[li]);
                let (v_end, w_end) = match kick {
                    Some(h) => {
                        let v = vi + fi * (h * im);
                        let w = wi + ti * (h * ii);
                        mot.put(i, v, w);
                        (v, w)
                    }
                    None => {
                        mot.keep(i, vi, wi);
                        (vi, wi)
                    }
                };
                let (dx, dth) = if vv {
                    (vi * dt, wi * dt)
                } else {
                    (self.disp[i], self.dtheta[i])
                };
                let (dx_next, dth_next) = match next {
                    Next::Verlet => (
                        (v_end + fi * (0.5 * dt * im)) * dt,
                        (w_end + ti * (0.5 * dt * ii)) * dt,
                    ),
                    Next::Euler => (v_end * dt, w_end * dt),
                    Next::Central => (
                        self.x_prev[i] + v_end * (2.0 * dt) - self.pos[i],
                        w_end * (2.0 * dt) - self.dtheta[i],
                    ),
                };
                let (fdi, fti, tti) = (fd[li], ft[li], tt[li]);
                let tri = ti - tti;
                tl.work_new += fdi.dot(dx);
                tl.work_next += fdi.dot(dx_next);
                tl.work_t_new += fti.dot(dx) + tti.dot(dth);
                tl.work_t_next += fti.dot(dx_next) + tti.dot(dth_next);
                tl.work_r_new += tri.dot(dth);
                tl.work_r_next += tri.dot(dth_next);
                fd[li] = V::ZERO;
                ft[li] = V::ZERO;
                tt[li] = V::Angular::ZERO;
            }
            *tally = tl;
        }
    }

    /// The contact of particle `i` with analytic wall `w` (candidate slot
    /// `q`), added to the accumulators at `li`.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(never)]
    fn wall(
        &self,
        i: usize,
        w: usize,
        q: usize,
        (vi, wi): (V, V::Angular),
        hist: &mut HistMut<'_, V>,
        (f, t, fd, ft, tt): (
            &mut [V],
            &mut [V::Angular],
            &mut [V],
            &mut [V],
            &mut [V::Angular],
        ),
        li: usize,
        tl: &mut Tally,
    ) {
        let plane = &self.walls[w];
        let (xi, ri) = (self.pos[i], self.radius[i]);
        let s = plane.distance(xi);
        if s >= ri {
            if self.update {
                hist.put(q, History::default());
            }
            return;
        }
        let law = self.laws.get(self.material[i], plane.material);
        let mut h = hist.get(q);
        let dt = if self.update { self.dt } else { 0.0 };
        let o = contact(
            law,
            -plane.normal,
            ri - s,
            self.mass[i],
            ri,
            (ri, 0.0),
            (vi, V::ZERO),
            (wi, V::Angular::ZERO),
            &mut h,
            dt,
        );
        if self.update {
            hist.put(q, h);
        }
        f[li] += o.force;
        t[li] += o.ti;
        fd[li] += o.damp;
        ft[li] += o.ft;
        tt[li] += o.tti;
        tl.elastic += o.elastic;
        tl.tangential += o.ut;
        tl.rolling += o.ur;
        tl.contacts += 1;
        if o.overlap > tl.worst.overlap {
            tl.worst.overlap = o.overlap;
        }
        let rel = o.overlap / ri;
        if rel > tl.worst.rel {
            tl.worst.rel = rel;
            tl.worst.slot = i;
            tl.worst.partner = Partner::Wall(w);
        }
    }

    /// Adds a touching pair to the block's sums and worst overlap.
    #[inline(always)]
    fn tally_pair(&self, t: &mut Tally, i: usize, j: usize, o: &Out<V>) {
        t.elastic += o.elastic;
        t.tangential += o.ut;
        t.rolling += o.ur;
        t.contacts += 1;
        if o.overlap > t.worst.overlap {
            t.worst.overlap = o.overlap;
        }
        let (ri, rj) = (self.radius[i], self.radius[j]);
        let (slot, other, r_ref) = if self.inv_mass[i] == 0.0 {
            (j, i, rj)
        } else if self.inv_mass[j] == 0.0 {
            (i, j, ri)
        } else {
            (i, j, ri.min(rj))
        };
        if o.overlap > t.worst.rel * r_ref {
            let rel = o.overlap / r_ref;
            if rel > t.worst.rel {
                t.worst.rel = rel;
                t.worst.slot = slot;
                t.worst.partner = Partner::Particle(other);
            }
        }
    }
}
