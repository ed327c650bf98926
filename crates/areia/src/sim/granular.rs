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
use super::passes::{Counted, Next, TALLY_BLOCK};
use crate::contact::ContactLaw;
use crate::contact::store::History;
use crate::math::{Angular, Vector};
use crate::pairlist::PairList;
use crate::wall::Wall;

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
    /// Number of particles read (the per-particle arrays are cut to it,
    /// so that one bounds check on an index covers all of them).
    fn len(&self) -> usize;
    /// The half-step velocities and angular velocities read (`len` each).
    fn read(&self) -> (&[V], &[V::Angular]);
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
    #[inline(always)]
    fn len(&self) -> usize {
        self.v.len()
    }
    #[inline(always)]
    fn read(&self) -> (&[V], &[V::Angular]) {
        (self.v, self.w)
    }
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
    #[inline(always)]
    fn len(&self) -> usize {
        self.rv.len()
    }
    #[inline(always)]
    fn read(&self) -> (&[V], &[V::Angular]) {
        (self.rv, self.rw)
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
    /// The tangential spring alone (no rolling or twisting history kept).
    fn get_t(&self, k: usize) -> V;
    /// Sets the tangential spring alone.
    fn put_t(&mut self, k: usize, t: V);
    /// Pair `k` keeps its tangential spring (a pair apart under LIGGGHTS's
    /// rule): nothing to do in place, a copy into the new array otherwise.
    fn keep_t(&mut self, k: usize);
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
    #[inline(always)]
    fn get_t(&self, k: usize) -> V {
        self.0.t[k - self.0.k0]
    }
    #[inline(always)]
    fn put_t(&mut self, k: usize, t: V) {
        self.0.t[k - self.0.k0] = t;
    }
    #[inline(always)]
    fn keep_t(&mut self, _: usize) {}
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
    #[inline(always)]
    fn get_t(&self, k: usize) -> V {
        self.read.t[k]
    }
    #[inline(always)]
    fn put_t(&mut self, k: usize, t: V) {
        self.out.t[k - self.out.k0] = t;
    }
    #[inline(always)]
    fn keep_t(&mut self, k: usize) {
        self.out.t[k - self.out.k0] = self.read.t[k];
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
    /// the compiled law table by material pair (`materials²` entries)
    pub laws: &'a [Compiled],
    pub materials: usize,
    /// one law for every pair: no per-pair look-up
    pub uniform: bool,
    /// some law has a dashpot `∝ √(k m*)` ([`Compiled::has_roots`]): the
    /// lean pairs take their copy with those terms
    pub roots: bool,
    pub walls: &'a [Wall<V>],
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
    /// some law has rolling or twisting resistance: the histories have
    /// those parts, and the torques of the tangential forces are kept apart
    pub roll: bool,
    /// a pair that does not touch keeps its history (LIGGGHTS)
    pub keep_open: bool,
    /// every pair through [`contact`], even without rolling or twisting
    /// (the reference the lean path is tested against)
    pub general: bool,
    /// per wall: its displacement over the step that led here and over
    /// the next one (zero at rest)
    pub wall_steps: &'a [(V, V)],
    /// the moving rigid bodies of frozen particles (`None`: none)
    pub bodies: Option<&'a Bodies<'a, V>>,
    /// take the AVX2 copy of the pass where the CPU has it
    /// ([`crate::simd`]; the same bits either way)
    pub avx2: bool,
    /// the slots whose particles the ledger counts (a subdomain's own)
    pub counted: Counted<'a>,
}

/// What the pass reads of the moving rigid bodies.
pub(super) struct Bodies<'a, V: Vector> {
    /// their motions
    pub motions: &'a [crate::rigid::RigidMotion<V>],
    /// each particle's body ([`crate::rigid::NO_BODY`]: none) and anchor
    pub body: &'a [u32],
    pub anchor: &'a [V],
    /// the time the state is at (s)
    pub time: f64,
}

/// One touching contact: force on particle 1, torques on both, the
/// non-conservative parts and the energies.
struct Out<V: Vector> {
    force: V,
    f_n: f64,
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

/// The normal law's shape, fixed per copy of the loop: the linear law with
/// a constant `k_r`, Hertz (`β = 3/2`, `k_r = k √R*`, `α = 0` or `1/4`),
/// or any other (the general [`crate::contact::NormalLaw::eval`]).
pub(super) const SHAPE_LINEAR: u8 = 0;
/// See [`SHAPE_LINEAR`].
pub(super) const SHAPE_HERTZ: u8 = 1;
/// See [`SHAPE_LINEAR`].
pub(super) const SHAPE_ANY: u8 = 2;

/// A contact law compiled for the pair loop: the numbers of its sub-models
/// in the form the loop uses, and the full law for the general paths.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Compiled {
    pub law: ContactLaw,
    /// which [`SHAPE_LINEAR`], [`SHAPE_HERTZ`] or [`SHAPE_ANY`] fits
    pub shape: u8,
    /// linear: `k_r`; Hertz: `k` of `k_r = k √R*` (4/3 E*)
    k: f64,
    /// Hertz: the dashpot goes with ξ^{1/4}
    quarter: bool,
    /// Hertz with `k_v ξ^{1/4} = kvs √(k_r m_eff) ξ^{1/4}` alone (LAMMPS
    /// `hertz/material`, LIGGGHTS): computed as `kvs √(k m_eff √(R* ξ))`
    root_damped: bool,
    /// `k_v = kv0 + kvm m_eff + kvs √(k_r m_eff)`
    kv0: f64,
    kvm: f64,
    kvs: f64,
    /// the largest `f_n` (0: repulsive only)
    cap: f64,
    /// tangential: on, Mindlin, `k_t` (linear) or `8 G*` (Mindlin),
    /// `c_t = ctm m_eff + cts √(k_t m_eff)`, μ, lever `R − half ξ`
    tan: bool,
    mindlin: bool,
    kt: f64,
    ctm: f64,
    cts: f64,
    mu: f64,
    half: f64,
    liggghts: bool,
    rolling: bool,
    twisting: bool,
}

impl Compiled {
    /// The compiled form of `law`.
    pub fn new(law: &ContactLaw) -> Self {
        use crate::contact::{
            Damping, Lever, SlipRule, Stiffness, TangentialDamping, TangentialModel,
        };
        let n = &law.normal;
        let (kv0, kvm, kvs, dash_ok) = match n.damping {
            Damping::None => (0.0, 0.0, 0.0, true),
            Damping::Viscous(v) => (v, 0.0, 0.0, true),
            Damping::MassScaled(g) => (0.0, g, 0.0, true),
            Damping::Ratio(z) => (0.0, 0.0, 2.0 * z, true),
            Damping::Sqrt(c) => (0.0, 0.0, c, true),
            Damping::Restitution { .. } => (0.0, 0.0, 0.0, false),
        };
        let (shape, k) = match n.stiffness {
            Stiffness::Constant(k) if n.alpha == 0.0 && n.beta == 1.0 && dash_ok => {
                (SHAPE_LINEAR, k)
            }
            Stiffness::Hertz { e_star }
                if n.beta == 1.5 && (n.alpha == 0.0 || n.alpha == 0.25) && dash_ok =>
            {
                (SHAPE_HERTZ, 4.0 / 3.0 * e_star)
            }
            _ => (SHAPE_ANY, 0.0),
        };
        let t = &law.tangential;
        let (mindlin, kt) = match t.model {
            TangentialModel::None => (false, 0.0),
            TangentialModel::Linear { k_t } => (false, k_t),
            TangentialModel::Mindlin { g_star } => (true, 8.0 * g_star),
        };
        let (ctm, cts) = match t.damping {
            TangentialDamping::None => (0.0, 0.0),
            TangentialDamping::MassScaled(g) => (g, 0.0),
            TangentialDamping::Sqrt(c) => (0.0, c),
        };
        Self {
            law: *law,
            shape,
            k,
            quarter: n.alpha == 0.25,
            root_damped: n.alpha == 0.25 && kv0 == 0.0 && kvm == 0.0 && kvs != 0.0,
            kv0,
            kvm,
            kvs,
            cap: if n.repulsive_only { 0.0 } else { f64::INFINITY },
            tan: t.is_active(),
            mindlin,
            kt,
            ctm,
            cts,
            mu: t.friction,
            half: if t.lever == Lever::ContactPoint {
                0.5
            } else {
                0.0
            },
            liggghts: t.slip == SlipRule::Liggghts,
            rolling: law.rolling.is_active(),
            twisting: law.twisting.is_active(),
        }
    }
}

impl Compiled {
    /// Some dashpot of the law goes with `√(k m*)` (the normal one's
    /// `kvs` or the tangential one's `cts`): the loops compiled with
    /// `ROOT = false` leave those terms out.
    pub(super) fn has_roots(&self) -> bool {
        self.kvs != 0.0 || self.cts > 0.0
    }
}

/// The normal force of law `c` in shape `SHAPE` at overlap `xi` and
/// approach speed `xi_dot`: `(f_n, f_el, elastic energy, √(R* ξ))`, the
/// last only for Hertz (0 otherwise). `f_n = −(k_v ξ^α ξ̇ + k_r ξ^β)`,
/// capped by the law; `f_el` its spring part. `ROOT = false`: no law of
/// the pass has a dashpot `∝ √(k_r m*)` ([`Compiled::has_roots`]).
#[inline(always)]
fn normal_force<const SHAPE: u8, const ROOT: bool>(
    c: &Compiled,
    xi: f64,
    xi_dot: f64,
    m_eff: f64,
    r_eff: f64,
) -> (f64, f64, f64, f64) {
    match SHAPE {
        SHAPE_LINEAR => {
            let k_r = c.k;
            let mut k_v = c.kv0 + c.kvm * m_eff;
            if ROOT && c.kvs != 0.0 {
                k_v += c.kvs * (k_r * m_eff).sqrt();
            }
            let f_el = -k_r * xi;
            let mut f_n = f_el - k_v * xi_dot;
            if f_n > c.cap {
                f_n = c.cap;
            }
            (f_n, f_el, 0.5 * k_r * xi * xi, 0.0)
        }
        SHAPE_HERTZ => {
            // k_r xi^{3/2} = k xi sqrt(R* xi)
            let sr = (r_eff * xi).sqrt();
            let f_el = -c.k * xi * sr;
            // the dashpot's k_v ξ^α
            let kv_xa = if ROOT && c.root_damped {
                // k_v ξ^{1/4} = c √(k √R* m*) ξ^{1/4} = c √(k m* √(R* ξ)):
                // one square root instead of three
                c.kvs * (c.k * m_eff * sr).sqrt()
            } else {
                let k_r = c.k * r_eff.sqrt();
                let mut k_v = c.kv0 + c.kvm * m_eff;
                if ROOT && c.kvs != 0.0 {
                    k_v += c.kvs * (k_r * m_eff).sqrt();
                }
                let xa = if c.quarter { xi.sqrt().sqrt() } else { 1.0 };
                k_v * xa
            };
            let mut f_n = f_el - kv_xa * xi_dot;
            if f_n > c.cap {
                f_n = c.cap;
            }
            (f_n, f_el, -0.4 * f_el * xi, sr)
        }
        _ => {
            let nf = c.law.normal.eval(xi, xi_dot, m_eff, r_eff);
            (nf.f_n, nf.f_n - nf.f_damp, nf.elastic_energy, 0.0)
        }
    }
}

/// The tangential part of a contact (law `c` has one): the force on body
/// 1, the new spring and its energy, and the levers `a₁`, `a₂` of the
/// force's torques.
struct Tangential<V> {
    force: V,
    spring: V,
    energy: f64,
    levers: (f64, f64),
}

/// The Coulomb-limited spring–dashpot of law `c` (shape `SHAPE`, `sr` =
/// √(R* ξ) from [`normal_force`] for Hertz): the relative velocity `vrel`
/// of body 1 to 2 at the contact point (with spins `w`), the spring
/// `spring` advanced by it over `dt` and turned into the tangent plane,
/// the force `−(k_t s + c_t v_t)` capped at `μ|f_n|` by the LAMMPS or the
/// LIGGGHTS rule. `ROOT` as in [`normal_force`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn tangential<V: Vector, const SHAPE: u8, const ROOT: bool>(
    c: &Compiled,
    n: V,
    (xi, xi_dot, f_n): (f64, f64, f64),
    (m_eff, r_eff, sr): (f64, f64, f64),
    (ri, rj): (f64, f64),
    vrel: V,
    (wi, wj): (V::Angular, V::Angular),
    spring: V,
    dt: f64,
) -> Tangential<V> {
    let (ai, aj) = (ri - c.half * xi, rj - c.half * xi);
    // velocity of 1 relative to 2 at the contact, tangential part
    let vt = vrel - n * xi_dot + V::ang_cross(wi * ai + wj * aj, n);
    let k_t = if c.mindlin {
        let sr = if SHAPE == SHAPE_HERTZ {
            sr
        } else {
            (r_eff * xi).sqrt()
        };
        c.kt * sr
    } else {
        c.kt
    };
    let c_t = c.ctm * m_eff
        + if ROOT && c.cts > 0.0 {
            c.cts * (k_t * m_eff).sqrt()
        } else {
            0.0
        };
    // accumulate, then project onto the current tangent plane
    let mut sh = spring + vt * dt;
    sh -= n * sh.dot(n);
    let limit = c.mu * f_n.abs();
    let f = if c.liggghts {
        let s2 = sh.length_squared();
        let fe2 = k_t * k_t * s2;
        if fe2 > limit * limit {
            if s2 > 0.0 {
                let f = sh * (-limit / s2.sqrt());
                sh = f * (-1.0 / k_t);
                f
            } else {
                V::ZERO
            }
        } else {
            -(sh * k_t) - vt * c_t
        }
    } else {
        let mut f = -(sh * k_t + vt * c_t);
        let fs2 = f.length_squared();
        if fs2 > limit * limit {
            let ratio = limit / fs2.sqrt();
            if c_t > 0.0 {
                let d = vt * (c_t / k_t);
                sh = (sh + d) * ratio - d;
            } else {
                sh *= ratio;
            }
            f *= ratio;
        }
        f
    };
    Tangential {
        force: f,
        spring: sh,
        energy: 0.5 * k_t * sh.length_squared(),
        levers: (ai, aj),
    }
}

/// The contact of two bodies (1, 2) with normal `n` (from 1 to 2) and
/// overlap `xi`, under law `c` evaluated in shape `SHAPE`; the history `h`
/// updated. `ROT`: some law has rolling or twisting resistance.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn contact<V: Vector, const SHAPE: u8>(
    c: &Compiled,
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
    let (f_n, f_el, elastic, sr) = normal_force::<SHAPE, true>(c, xi, xi_dot, m_eff, r_eff);
    let fn_abs = f_n.abs();
    let mut out = Out {
        force: n * f_n,
        f_n,
        damp: n * (f_n - f_el),
        ft: V::ZERO,
        ti: V::Angular::ZERO,
        tj: V::Angular::ZERO,
        tti: V::Angular::ZERO,
        ttj: V::Angular::ZERO,
        elastic,
        ut: 0.0,
        ur: 0.0,
        overlap: xi,
    };
    if c.tan {
        let t = tangential::<V, SHAPE, true>(
            c,
            n,
            (xi, xi_dot, f_n),
            (m_eff, r_eff, sr),
            (ri, rj),
            vrel,
            (wi, wj),
            h.t,
            dt,
        );
        h.t = t.spring;
        out.force += t.force;
        out.ft = t.force;
        let nxf = n.cross(t.force);
        out.tti = nxf * t.levers.0;
        out.ttj = nxf * t.levers.1;
        out.ut = t.energy;
    }
    out.ti = out.tti;
    out.tj = out.ttj;
    if c.rolling || c.twisting {
        rolling_twisting(c, n, xi, m_eff, r_eff, wi - wj, fn_abs, h, dt, &mut out);
    }
    out
}

/// The rolling and twisting torques of a contact (out of the hot path).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn rolling_twisting<V: Vector>(
    c: &Compiled,
    n: V,
    xi: f64,
    m_eff: f64,
    r_eff: f64,
    w_rel: V::Angular,
    fn_abs: f64,
    h: &mut History<V>,
    dt: f64,
    out: &mut Out<V>,
) {
    let law = &c.law;
    if c.rolling {
        let r = law.rolling.eval(n, r_eff, w_rel, fn_abs, &mut h.r, dt);
        out.ti += r.torque;
        out.tj -= r.torque;
        out.ur += r.energy;
    }
    if V::DIM == 3 && c.twisting {
        let tl = &law.tangential;
        let k_t = tl.k_t(xi, r_eff);
        let c_t = match tl.damping {
            crate::contact::TangentialDamping::None => 0.0,
            crate::contact::TangentialDamping::MassScaled(g) => m_eff * g,
            crate::contact::TangentialDamping::Sqrt(c) => c * (k_t * m_eff).sqrt(),
        };
        let a = (r_eff * xi).sqrt();
        let tw = law
            .twisting
            .eval(n, w_rel, fn_abs, (k_t, c_t, tl.friction, a), &mut h.tw, dt);
        out.ti += tw.torque;
        out.tj -= tw.torque;
        out.ur += tw.energy;
    }
}

impl<V: Vector> Granular<'_, V> {
    /// The history of pair `k` (the tangential spring alone when no law
    /// keeps more).
    #[inline(always)]
    fn hist_get<H: HistAccess<V>>(&self, hist: &H, k: usize) -> History<V> {
        if self.roll {
            hist.get(k)
        } else {
            History {
                t: hist.get_t(k),
                r: V::ZERO,
                tw: 0.0,
            }
        }
    }

    /// Sets the history of pair `k`.
    #[inline(always)]
    fn hist_put<H: HistAccess<V>>(&self, hist: &mut H, k: usize, h: History<V>) {
        if self.roll {
            hist.put(k, h);
        } else {
            hist.put_t(k, h.t);
        }
    }

    /// The compiled law of particles (slots) `i` and `j`.
    #[inline(always)]
    fn law(&self, i: usize, j: usize) -> &Compiled {
        if self.uniform {
            &self.laws[0]
        } else {
            &self.laws[self.material[i] as usize * self.materials + self.material[j] as usize]
        }
    }

    /// Pair `k` = `(i, j)`: `None` when apart (the history is then zero).
    #[inline(always)]
    fn pair<A: MotionAccess<V>, const SHAPE: u8>(
        &self,
        k: usize,
        i: usize,
        j: usize,
        mot: &A,
        h: &mut History<V>,
    ) -> Option<Out<V>> {
        let images = self.list.images();
        let mut xj = self.pos[j];
        if !images.is_empty() {
            let c = images[k];
            // most pairs do not cross a periodic face
            if c != crate::neighbor::NO_IMAGE {
                xj += self.shifts[c as usize];
            }
        }
        let d = xj - self.pos[i];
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
        let n = d * (1.0 / den);
        let dt = if self.update { self.dt } else { 0.0 };
        Some(contact::<V, SHAPE>(
            self.law(i, j),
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

    /// [`Self::range_with`] in the shape of the laws. Without moving rigid
    /// bodies it takes the AVX2 copy where the CPU has it and
    /// [`Self::avx2`] asks for it ([`crate::simd`]: the same bits either
    /// way).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn range<A: MotionAccess<V>, H: HistAccess<V>>(
        &self,
        shape: u8,
        lo: usize,
        hi: usize,
        acc: Acc<'_, V>,
        mot: &mut A,
        hist: &mut H,
        walls: &mut HistMut<'_, V>,
        tallies: &mut [Tally],
    ) {
        if self.bodies.is_some() {
            // moving rigid bodies: one copy, every law in its general form
            // (the copies without bodies stay as they are)
            return self
                .range_with::<A, H, SHAPE_ANY, true>(lo, hi, acc, mot, hist, walls, tallies);
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 && crate::simd::avx2() {
            // SAFETY: the CPU has AVX2 (`crate::simd::avx2` detected it)
            return unsafe { self.range_avx2(shape, lo, hi, acc, mot, hist, walls, tallies) };
        }
        self.range_shape(shape, lo, hi, acc, mot, hist, walls, tallies)
    }

    /// The copy of [`Self::range_with`] without rigid bodies for the shape
    /// of the laws.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn range_shape<A: MotionAccess<V>, H: HistAccess<V>>(
        &self,
        shape: u8,
        lo: usize,
        hi: usize,
        acc: Acc<'_, V>,
        mot: &mut A,
        hist: &mut H,
        walls: &mut HistMut<'_, V>,
        tallies: &mut [Tally],
    ) {
        match shape {
            SHAPE_LINEAR => {
                self.range_with::<A, H, SHAPE_LINEAR, false>(lo, hi, acc, mot, hist, walls, tallies)
            }
            SHAPE_HERTZ => {
                self.range_with::<A, H, SHAPE_HERTZ, false>(lo, hi, acc, mot, hist, walls, tallies)
            }
            _ => self.range_with::<A, H, SHAPE_ANY, false>(lo, hi, acc, mot, hist, walls, tallies),
        }
    }

    /// The copies of [`Self::range_with`] without rigid bodies compiled
    /// with AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn range_avx2<A: MotionAccess<V>, H: HistAccess<V>>(
        &self,
        shape: u8,
        lo: usize,
        hi: usize,
        acc: Acc<'_, V>,
        mot: &mut A,
        hist: &mut H,
        walls: &mut HistMut<'_, V>,
        tallies: &mut [Tally],
    ) {
        self.range_shape(shape, lo, hi, acc, mot, hist, walls, tallies)
    }

    /// The pass over particles `lo..hi`; `acc` holds the range's
    /// accumulators, `walls` the histories of the range's wall candidates
    /// (from the range's first candidate on), `tallies` one entry per block.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn range_with<A: MotionAccess<V>, H: HistAccess<V>, const SHAPE: u8, const BODIES: bool>(
        &self,
        lo: usize,
        hi: usize,
        acc: Acc<'_, V>,
        mot: &mut A,
        hist: &mut H,
        walls: &mut HistMut<'_, V>,
        tallies: &mut [Tally],
    ) {
        // the per-particle arrays cut to one length, so that one bounds
        // check on a pair's index covers all of them (and the velocities)
        let n_all = mot.len();
        let this = Granular {
            pos: &self.pos[..n_all],
            radius: &self.radius[..n_all],
            mass: &self.mass[..n_all],
            inv_mass: &self.inv_mass[..n_all],
            inv_inertia: &self.inv_inertia[..n_all],
            material: &self.material[..n_all],
            ..*self
        };
        let s = &this;
        let list = s.list;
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
                if !s.roll && !s.general {
                    let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft);
                    let mut none = Tally::default();
                    s.lean::<A, H, SHAPE, true, true>(
                        k as usize,
                        a,
                        j,
                        (lo, hi),
                        mot,
                        list.images(),
                        hist,
                        acc,
                        &mut none,
                    );
                    continue;
                }
                let mut h = s.hist_get(hist, k as usize);
                if let Some(o) = s.pair::<A, SHAPE>(k as usize, a, j, mot, &mut h) {
                    let q = j - lo;
                    f[q] -= o.force;
                    t[q] += o.tj;
                    fd[q] -= o.damp;
                    ft[q] -= o.ft;
                    if s.roll {
                        tt[q] += o.ttj;
                    }
                }
            }
            for a in near_start..lo {
                for k in list.first(a) {
                    let j = list.second(k);
                    if j < lo || j >= hi {
                        continue;
                    }
                    if !s.roll && !s.general {
                        let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft);
                        let mut none = Tally::default();
                        s.lean::<A, H, SHAPE, true, true>(
                            k,
                            a,
                            j,
                            (lo, hi),
                            mot,
                            list.images(),
                            hist,
                            acc,
                            &mut none,
                        );
                        continue;
                    }
                    let mut h = s.hist_get(hist, k);
                    if let Some(o) = s.pair::<A, SHAPE>(k, a, j, mot, &mut h) {
                        let q = j - lo;
                        f[q] -= o.force;
                        t[q] += o.tj;
                        fd[q] -= o.damp;
                        ft[q] -= o.ft;
                        if s.roll {
                            tt[q] += o.ttj;
                        }
                    }
                }
            }
        }
        let nr = hi - lo;
        // the range's accumulators cut to its length: with the bound on
        // each run below, the compiler checks no index of theirs
        let (f, t, fd) = (&mut f[..nr], &mut t[..nr], &mut fd[..nr]);
        let (ft, tt) = (&mut ft[..nr], &mut tt[..nr]);
        let offsets = &list.offsets()[lo..=hi];
        let pairs = list.pairs();
        let (wall_offsets, wall_indices) = (list.wall_offsets(), list.wall_indices());
        let with_walls = list.wall_particles();
        let mut next_wall = with_walls.partition_point(|&p| (p as usize) < lo);
        // mesh facets are walked per mesh; without them, one by one
        let meshes = s.walls.iter().any(|w| w.mesh().is_some());
        let dt = s.dt;
        let (kick, vv, next) = (s.kick, s.vv, s.next);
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
                // `min`s)
                unsafe { std::hint::assert_unchecked(seg < stop && stop <= nr) };
                let mut tl = Tally::default();
                let (k0, k1) = (offsets[seg] as usize, offsets[stop] as usize);
                if !s.roll && !s.general {
                    let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft);
                    s.lean_pairs::<A, H, SHAPE>((k0, k1), (lo, hi), mot, hist, acc, &mut tl);
                } else {
                    for (k, &[i, j]) in (k0..k1).zip(&pairs[k0..k1]) {
                        let (i, j) = (i as usize, j as usize);
                        let mut h = s.hist_get(hist, k);
                        let Some(o) = s.pair::<A, SHAPE>(k, i, j, mot, &mut h) else {
                            if s.update {
                                let kept = if s.keep_open { h } else { History::default() };
                                s.hist_put(hist, k, kept);
                            }
                            continue;
                        };
                        if s.update {
                            s.hist_put(hist, k, h);
                        }
                        let q = i - lo;
                        f[q] += o.force;
                        t[q] += o.ti;
                        fd[q] += o.damp;
                        ft[q] += o.ft;
                        if s.roll {
                            tt[q] += o.tti;
                        }
                        if j < hi {
                            let q = j - lo;
                            f[q] -= o.force;
                            t[q] += o.tj;
                            fd[q] -= o.damp;
                            ft[q] -= o.ft;
                            if s.roll {
                                tt[q] += o.ttj;
                            }
                        }
                        s.tally_pair(&mut tl, i, j, &o);
                    }
                }
                for li in seg..stop {
                    let i = lo + li;
                    let (vi, wi) = (mot.v(i), mot.w(i));
                    let im = s.inv_mass[i];
                    if im == 0.0 {
                        if BODIES {
                            s.body_end(i, li, (&*f, &*t, &*fd, &*ft, &*tt), &mut tl);
                        }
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
                        if meshes {
                            let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft, &mut *tt);
                            s.walls_with_meshes::<SHAPE>(
                                i,
                                (q0, q1),
                                (vi, wi),
                                walls,
                                acc,
                                li,
                                &mut tl,
                            );
                        } else {
                            for (q, &w) in (q0..q1).zip(&wall_indices[q0..q1]) {
                                let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft, &mut *tt);
                                s.wall::<SHAPE>(
                                    i,
                                    w as usize,
                                    q,
                                    (vi, wi),
                                    walls,
                                    acc,
                                    li,
                                    &mut tl,
                                );
                            }
                        }
                    }
                    let ii = s.inv_inertia[i];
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
                        (s.disp[i], s.dtheta[i])
                    };
                    let (dx_next, dth_next) = match next {
                        Next::Verlet => (
                            (v_end + fi * (0.5 * dt * im)) * dt,
                            (w_end + ti * (0.5 * dt * ii)) * dt,
                        ),
                        Next::Euler => (v_end * dt, w_end * dt),
                        Next::Central => (
                            s.x_prev[i] + v_end * (2.0 * dt) - s.pos[i],
                            w_end * (2.0 * dt) - s.dtheta[i],
                        ),
                    };
                    // without rolling or twisting every torque is tangential
                    let (fdi, fti) = (fd[li], ft[li]);
                    let tti = if s.roll { tt[li] } else { ti };
                    let tri = ti - tti;
                    tl.work_new += fdi.dot(dx);
                    tl.work_next += fdi.dot(dx_next);
                    tl.work_t_new += fti.dot(dx) + tti.dot(dth);
                    tl.work_t_next += fti.dot(dx_next) + tti.dot(dth_next);
                    tl.work_r_new += tri.dot(dth);
                    tl.work_r_next += tri.dot(dth_next);
                    fd[li] = V::ZERO;
                    ft[li] = V::ZERO;
                    if s.roll {
                        tt[li] = V::Angular::ZERO;
                    }
                }
                block.take(tl, counted, stop - seg == end - start);
                seg = stop;
            }
            *tally = block;
        }
    }

    /// The contact of particle `i` with analytic wall `w` (candidate slot
    /// `q`), added to the accumulators at `li`.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(never)]
    fn wall<const SHAPE: u8>(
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
        let (s, inward) = self.walls[w].surface(self.pos[i]);
        if s >= self.radius[i] {
            if self.update {
                hist.put(q, History::default());
            }
            return;
        }
        let h = hist.get(q);
        self.wall_at::<SHAPE>(
            i,
            w,
            q,
            (s, inward, h),
            (vi, wi),
            hist,
            (f, t, fd, ft, tt),
            li,
            tl,
        );
    }

    /// The wall contacts of particle `i` (candidate slots `q0..q1`) when
    /// some walls are mesh facets: each mesh's candidates together
    /// ([`Self::facets`]), the other walls one by one.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(never)]
    fn walls_with_meshes<const SHAPE: u8>(
        &self,
        i: usize,
        (q0, q1): (usize, usize),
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
        let wall_indices = self.list.wall_indices();
        let mut q = q0;
        while q < q1 {
            let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft, &mut *tt);
            // the candidates on one mesh, together
            match crate::wall::mesh_run(self.walls, &wall_indices[q..q1]) {
                0 => {
                    let w = wall_indices[q] as usize;
                    self.wall::<SHAPE>(i, w, q, (vi, wi), hist, acc, li, tl);
                    q += 1;
                }
                n => {
                    let cands = &wall_indices[q..q + n];
                    self.facets::<SHAPE>(i, q, cands, (vi, wi), hist, acc, li, tl);
                    q += n;
                }
            }
        }
    }

    /// The contacts of particle `i` with the facets of one mesh, its
    /// candidates `q0..q1` (slots) with walls `cands`: the contacts
    /// [`crate::wall::facet_contacts`] keeps, each added as a wall's is.
    /// A new contact takes over the springs of a contact with the same
    /// mesh that ended at this step (the particle rolled or slid across an
    /// edge from one facet to the next: LIGGGHTS's mesh history does the
    /// same), so friction sees one surface where a flat face is made of
    /// many facets.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(never)]
    fn facets<const SHAPE: u8>(
        &self,
        i: usize,
        q0: usize,
        cands: &[u16],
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
        use crate::wall::{FacetHit, MAX_FACET_HITS, facet_contacts};
        let mut hits = [FacetHit::NONE; MAX_FACET_HITS];
        let n = facet_contacts(self.walls, cands, self.pos[i], self.radius[i], &mut hits);
        let hits = &hits[..n];
        // the springs of the candidates no longer in contact
        let mut ended: Option<History<V>> = None;
        for k in 0..cands.len() {
            if hits.iter().any(|h| h.k == k) {
                continue;
            }
            let old = hist.get(q0 + k);
            if old != History::default() {
                ended.get_or_insert(old);
                if self.update {
                    hist.put(q0 + k, History::default());
                }
            }
        }
        for hit in hits {
            let q = q0 + hit.k;
            let mut h = hist.get(q);
            if h == History::default()
                && let Some(old) = ended.take()
            {
                h = old;
            }
            let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft, &mut *tt);
            let w = cands[hit.k] as usize;
            self.wall_at::<SHAPE>(i, w, q, (hit.s, hit.inward, h), (vi, wi), hist, acc, li, tl);
        }
    }

    /// The contact of particle `i` with wall `w` (slot `q`) at distance
    /// `s` < its radius along the unit normal `inward` (wall to centre),
    /// with history `h`.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(always)]
    fn wall_at<const SHAPE: u8>(
        &self,
        i: usize,
        w: usize,
        q: usize,
        (s, inward, mut h): (f64, V, History<V>),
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
        let wall = &self.walls[w];
        let (xi, ri) = (self.pos[i], self.radius[i]);
        let law = &self.laws[self.material[i] as usize * self.materials + wall.material as usize];
        let dt = if self.update { self.dt } else { 0.0 };
        let foot = xi - inward * s;
        let o = contact::<V, SHAPE>(
            law,
            -inward,
            ri - s,
            self.mass[i],
            ri,
            (ri, 0.0),
            (vi, wall.surface_velocity(foot)),
            (wi, V::Angular::ZERO),
            &mut h,
            dt,
        );
        if self.update {
            hist.put(q, h);
        }
        if wall.is_moving() {
            // the wall's work, and the non-conservative work along the
            // displacement relative to the wall (the ledger's parts count
            // the particle's displacement alone): its translation over
            // the half steps, plus its spin's surface velocity at the
            // contact point times the step
            let (mut prev, mut next) = self.wall_steps[w];
            if wall.spin != 0.0 {
                let turn = (wall.surface_velocity(foot) - wall.velocity) * self.dt;
                prev += turn;
                next += turn;
            }
            tl.wall_new += o.force.dot(prev);
            tl.wall_next += o.force.dot(next);
            tl.work_new -= o.damp.dot(prev);
            tl.work_next -= o.damp.dot(next);
            tl.work_t_new -= o.ft.dot(prev);
            tl.work_t_next -= o.ft.dot(next);
        }
        f[li] += o.force;
        t[li] += o.ti;
        fd[li] += o.damp;
        ft[li] += o.ft;
        if self.roll {
            tt[li] += o.tti;
        }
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

    /// The pairs `k0..k1` of a block through [`Self::lean`], in a
    /// function of their own (compiled for AVX2 where the CPU has it and
    /// [`Self::avx2`] asks for it, as [`Self::range`]): the loop then has
    /// the registers to itself instead of sharing them with the rest of
    /// the pass (the flags, slices and law it reads stay in registers
    /// rather than being reloaded from the stack at every pair).
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(always)]
    fn lean_pairs<A: MotionAccess<V>, H: HistAccess<V>, const SHAPE: u8>(
        &self,
        ks: (usize, usize),
        range: (usize, usize),
        mot: &A,
        hist: &mut H,
        (f, t, fd, ft): (&mut [V], &mut [V::Angular], &mut [V], &mut [V]),
        tl: &mut Tally,
    ) {
        // without a law whose dashpot goes with `√(k m*)` (normal or
        // tangential) the loop is compiled without those terms, which
        // would otherwise be computed and thrown away at every contact
        // (LLVM turns the test into a select, keeping a square root on the
        // contact's critical path)
        let roots = self.roots;
        let (v, w) = mot.read();
        #[cfg(target_arch = "x86_64")]
        if self.avx2 && crate::simd::avx2() {
            // SAFETY: the CPU has AVX2 (`crate::simd::avx2` detected it)
            return unsafe {
                if roots {
                    self.lean_pairs_avx2::<H, SHAPE, true>(
                        ks,
                        range,
                        (v, w),
                        hist,
                        f,
                        t,
                        fd,
                        ft,
                        tl,
                    )
                } else {
                    self.lean_pairs_avx2::<H, SHAPE, false>(
                        ks,
                        range,
                        (v, w),
                        hist,
                        f,
                        t,
                        fd,
                        ft,
                        tl,
                    )
                }
            };
        }
        if roots {
            self.lean_pairs_base::<H, SHAPE, true>(ks, range, (v, w), hist, f, t, fd, ft, tl)
        } else {
            self.lean_pairs_base::<H, SHAPE, false>(ks, range, (v, w), hist, f, t, fd, ft, tl)
        }
    }

    /// [`Self::lean_pairs`] for the baseline CPU (the accumulators apart,
    /// so that the compiler knows they alias nothing else).
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(never)]
    fn lean_pairs_base<H: HistAccess<V>, const SHAPE: u8, const ROOT: bool>(
        &self,
        ks: (usize, usize),
        range: (usize, usize),
        vw: (&[V], &[V::Angular]),
        hist: &mut H,
        f: &mut [V],
        t: &mut [V::Angular],
        fd: &mut [V],
        ft: &mut [V],
        tl: &mut Tally,
    ) {
        self.lean_pairs_body::<H, SHAPE, ROOT>(ks, range, vw, hist, (f, t, fd, ft), tl)
    }

    /// [`Self::lean_pairs`] compiled with AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(never)]
    fn lean_pairs_avx2<H: HistAccess<V>, const SHAPE: u8, const ROOT: bool>(
        &self,
        ks: (usize, usize),
        range: (usize, usize),
        vw: (&[V], &[V::Angular]),
        hist: &mut H,
        f: &mut [V],
        t: &mut [V::Angular],
        fd: &mut [V],
        ft: &mut [V],
        tl: &mut Tally,
    ) {
        self.lean_pairs_body::<H, SHAPE, ROOT>(ks, range, vw, hist, (f, t, fd, ft), tl)
    }

    /// The loop of [`Self::lean_pairs`], with the per-particle arrays cut
    /// to one length, and the accumulators to another (one bounds check
    /// on an index covers each group), and the list's image codes taken
    /// out of the list once.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(always)]
    fn lean_pairs_body<H: HistAccess<V>, const SHAPE: u8, const ROOT: bool>(
        &self,
        (k0, k1): (usize, usize),
        range: (usize, usize),
        (v, w): (&[V], &[V::Angular]),
        hist: &mut H,
        (f, t, fd, ft): (&mut [V], &mut [V::Angular], &mut [V], &mut [V]),
        tl: &mut Tally,
    ) {
        let n_all = v.len();
        let this = Granular {
            pos: &self.pos[..n_all],
            radius: &self.radius[..n_all],
            inv_mass: &self.inv_mass[..n_all],
            ..*self
        };
        // a read-only view: the lean pairs only read velocities
        let mot = Split {
            rv: v,
            rw: &w[..n_all],
            ov: &mut [],
            ow: &mut [],
            lo: 0,
        };
        let nr = f.len();
        let (t, fd, ft) = (&mut t[..nr], &mut fd[..nr], &mut ft[..nr]);
        let images = self.list.images();
        let pairs = &self.list.pairs()[k0..k1];
        let mut local = *tl;
        for (k, &[i, j]) in (k0..k1).zip(pairs) {
            let (i, j) = (i as usize, j as usize);
            let acc = (&mut *f, &mut *t, &mut *fd, &mut *ft);
            this.lean::<Split<'_, V>, H, SHAPE, false, ROOT>(
                k, i, j, range, &mot, images, hist, acc, &mut local,
            );
        }
        *tl = local;
    }

    /// Pair `k` = `(i, j)` of a block, for laws without rolling or
    /// twisting: [`contact`]'s arithmetic in the same order, scattered to
    /// the range's accumulators (`j` only when `j < hi`) and tallied, with
    /// no intermediate record. `INCOMING`: a pair of an earlier range that
    /// ends in this one: only `j`'s share is added, the history is that
    /// range's to write and the tally its to count.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[inline(always)]
    fn lean<
        A: MotionAccess<V>,
        H: HistAccess<V>,
        const SHAPE: u8,
        const INCOMING: bool,
        const ROOT: bool,
    >(
        &self,
        k: usize,
        i: usize,
        j: usize,
        (lo, hi): (usize, usize),
        mot: &A,
        images: &[u8],
        hist: &mut H,
        (f, t, fd, ft): (&mut [V], &mut [V::Angular], &mut [V], &mut [V]),
        tl: &mut Tally,
    ) {
        let mut xj = self.pos[j];
        if !images.is_empty() {
            let c = images[k];
            if c != crate::neighbor::NO_IMAGE {
                xj += self.shifts[c as usize];
            }
        }
        let d = xj - self.pos[i];
        let (ri, rj) = (self.radius[i], self.radius[j]);
        let rsum = ri + rj;
        let d2 = d.length_squared();
        let inv_sum = self.inv_mass[i] + self.inv_mass[j];
        let write = self.update && !INCOMING;
        if d2 >= rsum * rsum || inv_sum == 0.0 {
            if write {
                if self.keep_open {
                    hist.keep_t(k);
                } else {
                    hist.put_t(k, V::ZERO);
                }
            }
            return;
        }
        let dist = d2.sqrt();
        let n = d * (1.0 / dist.max(f64::MIN_POSITIVE));
        let c = self.law(i, j);
        let xi = rsum - dist;
        let m_eff = 1.0 / inv_sum;
        let vrel = mot.v(i) - mot.v(j);
        let xi_dot = vrel.dot(n);
        let r_eff = ri * rj / rsum;
        let (f_n, f_el, elastic, sr) = normal_force::<SHAPE, ROOT>(c, xi, xi_dot, m_eff, r_eff);
        let mut force = n * f_n;
        let damp = n * (f_n - f_el);
        let (qi, qj) = (i.wrapping_sub(lo), j.wrapping_sub(lo));
        let mut ut = 0.0;
        if c.tan {
            let tan = tangential::<V, SHAPE, ROOT>(
                c,
                n,
                (xi, xi_dot, f_n),
                (m_eff, r_eff, sr),
                (ri, rj),
                vrel,
                (mot.w(i), mot.w(j)),
                hist.get_t(k),
                self.step_dt(),
            );
            let (fs, sh, (ai, aj)) = (tan.force, tan.spring, tan.levers);
            if write {
                hist.put_t(k, sh);
            }
            force += fs;
            let nxf = n.cross(fs);
            if !INCOMING {
                t[qi] += nxf * ai;
                ft[qi] += fs;
            }
            if j < hi {
                t[qj] += nxf * aj;
                ft[qj] -= fs;
            }
            ut = tan.energy;
        } else if write {
            hist.put_t(k, V::ZERO);
        }
        if !INCOMING {
            f[qi] += force;
            fd[qi] += damp;
        }
        if j < hi {
            f[qj] -= force;
            fd[qj] -= damp;
        }
        if INCOMING {
            return;
        }
        tl.elastic += elastic;
        tl.tangential += ut;
        tl.contacts += 1;
        self.tally_overlap(tl, i, j, xi);
    }

    /// The work of particle `i` (range slot `li`, frozen) if it moves with
    /// a rigid body, from the range's accumulators ([`Self::body_work`]).
    #[allow(clippy::type_complexity)]
    #[inline(never)]
    fn body_end(
        &self,
        i: usize,
        li: usize,
        (f, t, fd, ft, tt): (&[V], &[V::Angular], &[V], &[V], &[V::Angular]),
        tl: &mut Tally,
    ) {
        let Some(b) = self.bodies else { return };
        if b.body[i] != crate::rigid::NO_BODY {
            let tti = if self.roll { tt[li] } else { t[li] };
            self.body_work(b, i, (f[li], fd[li], ft[li]), (t[li], tti), tl);
        }
    }

    /// The ledger's share of rigid body particle `b`: `(F, F_d, F_t)` the
    /// contacts' force on it and its dashpot and tangential parts, `(T,
    /// T_t)` their torque and the tangential forces'. The body does the
    /// work `−(F·Δx + T·Δθ)` on the grains (counted with the walls'), and
    /// the non-conservative parts work along `Δx` and `Δθ` as on a mobile
    /// particle (so that the dissipation counts the motion relative to
    /// the body): over the step that led here and over the next one, from
    /// the body's prescribed motion.
    #[allow(clippy::type_complexity)]
    #[inline]
    fn body_work(
        &self,
        bodies: &Bodies<'_, V>,
        b: usize,
        (force, damp, f_t): (V, V, V),
        (torque, t_t): (V::Angular, V::Angular),
        tl: &mut Tally,
    ) {
        let m = &bodies.motions[bodies.body[b] as usize];
        let (t, dt, x0) = (bodies.time, self.dt, bodies.anchor[b]);
        let x = m.place(x0, t);
        let prev = x - m.place(x0, t - dt);
        let next = m.place(x0, t + dt) - x;
        let dth = m.angular() * dt;
        let t_r = torque - t_t;
        tl.wall_new -= force.dot(prev) + torque.dot(dth);
        tl.wall_next -= force.dot(next) + torque.dot(dth);
        tl.work_new += damp.dot(prev);
        tl.work_next += damp.dot(next);
        tl.work_t_new += f_t.dot(prev) + t_t.dot(dth);
        tl.work_t_next += f_t.dot(next) + t_t.dot(dth);
        tl.work_r_new += t_r.dot(dth);
        tl.work_r_next += t_r.dot(dth);
    }

    /// The step's Δt for the springs (0 for a force evaluation between
    /// steps).
    #[inline(always)]
    fn step_dt(&self) -> f64 {
        if self.update { self.dt } else { 0.0 }
    }

    /// Adds a touching pair to the block's sums and worst overlap.
    #[inline(always)]
    fn tally_pair(&self, t: &mut Tally, i: usize, j: usize, o: &Out<V>) {
        t.elastic += o.elastic;
        t.tangential += o.ut;
        t.rolling += o.ur;
        t.contacts += 1;
        self.tally_overlap(t, i, j, o.overlap);
    }

    /// The worst overlaps, with pair `(i, j)`'s `overlap`.
    #[inline(always)]
    fn tally_overlap(&self, t: &mut Tally, i: usize, j: usize, overlap: f64) {
        if overlap > t.worst.overlap {
            t.worst.overlap = overlap;
        }
        let (ri, rj) = (self.radius[i], self.radius[j]);
        let (slot, other, r_ref) = if self.inv_mass[i] == 0.0 {
            (j, i, rj)
        } else if self.inv_mass[j] == 0.0 {
            (i, j, ri)
        } else {
            (i, j, ri.min(rj))
        };
        if overlap > t.worst.rel * r_ref {
            let rel = overlap / r_ref;
            if rel > t.worst.rel {
                t.worst.rel = rel;
                t.worst.slot = slot;
                t.worst.partner = Partner::Particle(other);
            }
        }
    }
}

/// The force and torque a wall receives from the particles touching it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct WallLoad<V: Vector> {
    /// Force on the wall (N): minus the sum of its contact forces on the
    /// particles.
    pub force: V,
    /// Torque on the wall about its reference point (N m): the plane's
    /// `point`, or the centroid of a wall of frozen particles.
    pub torque: V::Angular,
    /// Contacts.
    pub contacts: usize,
}

/// Each analytic wall's elastic normal load (N): the sum over its
/// touching contacts of the normal law's elastic force on the particle
/// along the wall's inward normal (positive when the particles push the
/// wall outwards; the dashpot's share left out), evaluated as
/// [`contacts`] evaluates them, over the particles whose slot passes
/// `own`, of the walls numbered in `walls` (in that order). Exact sums
/// ([`SumF64`]), so that the subdomains of a cut system
/// add up to the whole system's bits. One pass over the particles with
/// wall candidates only.
pub(super) fn wall_normal_loads<V: Vector>(
    st: &ContactState<'_, V>,
    own: impl Fn(usize) -> bool,
    walls: &[usize],
) -> Vec<SumF64> {
    let mut loads = vec![SumF64::new(); walls.len()];
    for i in st.list.wall_particles() {
        let i = *i as usize;
        if !own(i) {
            continue;
        }
        wall_touches(st, i, |q, w, s, inward| {
            let Some(k) = walls.iter().position(|&x| x == w) else {
                return;
            };
            let (o, _) = wall_contact(st, i, (q, w), (s, inward));
            // the elastic part of the normal force: the dashpot's share
            // answers the wall's own velocity at once (see `Servo`)
            loads[k].add((o.force - o.ft - o.damp).dot(inward));
        });
    }
    loads
}

/// The loads of the analytic walls (in order) and of the walls of frozen
/// particles (by wall index).
pub type WallLoads<V> = (Vec<WallLoad<V>>, Vec<(u32, WallLoad<V>)>);

/// What particle `a` of a [`ContactForce`] touches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Touching {
    /// Another particle (its slot); frozen when `a` is mobile and the pair
    /// has one frozen partner.
    Particle(usize),
    /// Analytic wall `k` (index into [`crate::sim::SimParams::walls`]).
    Wall(usize),
}

/// One touching contact at the current state, evaluated from the state
/// (end-of-step velocities, the springs as the last step left them)
/// without advancing its history: what force chains are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct ContactForce<V: Vector> {
    /// Slot of particle `a`: the first of a mobile pair in list order, the
    /// mobile one of a pair with a frozen partner.
    pub a: usize,
    /// What `a` touches.
    pub b: Touching,
    /// Centre of `a` (m).
    pub xa: V,
    /// Centre of `b` as `a` sees it (its periodic image), or, for an
    /// analytic wall, the foot of `a` on the plane (m).
    pub xb: V,
    /// Contact point (m): from `xa` along the normal by `a`'s radius less
    /// half the overlap (on the plane for a wall).
    pub point: V,
    /// Unit normal from `a` to `b`.
    pub normal: V,
    /// Overlap ξ (m, > 0).
    pub overlap: f64,
    /// Total contact force on `a` (N); `b` receives its opposite.
    pub force: V,
    /// Normal force `f_n` (N) along `normal`, the normal law's sign:
    /// negative when it pushes `a` away from `b`.
    pub f_n: f64,
    /// Tangential force on `a` (N), perpendicular to `normal`.
    pub tangential: V,
}

/// The state the contacts are evaluated from ([`contacts`], [`wall_loads`]).
pub(super) struct ContactState<'a, V: Vector> {
    pub pos: &'a [V],
    pub vel: &'a [V],
    pub omega: &'a [V::Angular],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_mass: &'a [f64],
    pub material: &'a [u16],
    pub list: &'a PairList<V>,
    pub hist: &'a HistArrays<V>,
    pub wall_hist: &'a HistArrays<V>,
    pub laws: &'a [Compiled],
    pub materials: usize,
    pub walls: &'a [Wall<V>],
    pub shifts: [V; 27],
}

/// Calls `f(q, w, s, inward)` for each touching contact of particle `i`
/// with an analytic wall (candidate slot `q`, wall `w`, distance `s`,
/// unit normal wall to centre), a mesh's facets sorted out as the force
/// pass sorts them ([`crate::wall::facet_contacts`]).
fn wall_touches<V: Vector>(
    st: &ContactState<'_, V>,
    i: usize,
    mut f: impl FnMut(usize, usize, f64, V),
) {
    use crate::wall::{FacetHit, MAX_FACET_HITS, facet_contacts, mesh_run};
    let (wo, wi) = (st.list.wall_offsets(), st.list.wall_indices());
    let (q0, q1) = (wo[i] as usize, wo[i + 1] as usize);
    let mut q = q0;
    while q < q1 {
        let n = mesh_run(st.walls, &wi[q..q1]);
        if n > 0 {
            let mut hits = [FacetHit::NONE; MAX_FACET_HITS];
            let m = facet_contacts(st.walls, &wi[q..q + n], st.pos[i], st.radius[i], &mut hits);
            for h in &hits[..m] {
                f(q + h.k, wi[q + h.k] as usize, h.s, h.inward);
            }
            q += n;
            continue;
        }
        let w = wi[q] as usize;
        let (s, inward) = st.walls[w].surface(st.pos[i]);
        if s < st.radius[i] {
            f(q, w, s, inward);
        }
        q += 1;
    }
}

/// The contact of particle `i` with wall `w` (candidate slot `q`) at
/// distance `s` along `inward` (wall to centre), evaluated from the state
/// without advancing its springs, and its foot on the wall.
fn wall_contact<V: Vector>(
    st: &ContactState<'_, V>,
    i: usize,
    (q, w): (usize, usize),
    (s, inward): (f64, V),
) -> (Out<V>, V) {
    let wall = &st.walls[w];
    let mut h = if st.wall_hist.t.len() > q {
        st.wall_hist.get(q)
    } else {
        History::default()
    };
    let foot = st.pos[i] - inward * s;
    let o = contact::<V, SHAPE_ANY>(
        &st.laws[st.material[i] as usize * st.materials + wall.material as usize],
        -inward,
        st.radius[i] - s,
        st.mass[i],
        st.radius[i],
        (st.radius[i], 0.0),
        (st.vel[i], wall.surface_velocity(foot)),
        (st.omega[i], V::Angular::ZERO),
        &mut h,
        0.0,
    );
    (o, foot)
}

/// Every touching contact of `st`, analytic walls first (by particle, in
/// candidate order), then the listed pairs in list order.
pub(super) fn contacts<V: Vector>(st: &ContactState<'_, V>) -> Vec<ContactForce<V>> {
    let law = |a: u16, b: u16| &st.laws[a as usize * st.materials + b as usize];
    let (pos, vel, omega, radius) = (st.pos, st.vel, st.omega, st.radius);
    let mut out = Vec::new();
    for i in st.list.wall_particles() {
        let i = *i as usize;
        wall_touches(st, i, |q, w, s, inward| {
            let (o, foot) = wall_contact(st, i, (q, w), (s, inward));
            let normal = -inward;
            out.push(ContactForce {
                a: i,
                b: Touching::Wall(w),
                xa: pos[i],
                xb: foot,
                point: foot,
                normal,
                overlap: o.overlap,
                force: o.force,
                f_n: o.f_n,
                tangential: o.ft,
            });
        });
    }
    let images = st.list.images();
    let inv_mass = st.inv_mass;
    for (k, &[i, j]) in st.list.pairs().iter().enumerate() {
        let (i, j) = (i as usize, j as usize);
        // `a` first, `b` second: list order, or the mobile one first
        let (a, b) = if inv_mass[i] == 0.0 && inv_mass[j] > 0.0 {
            (j, i)
        } else if inv_mass[i] == 0.0 {
            continue;
        } else {
            (i, j)
        };
        let mut xb = pos[b];
        if let Some(&c) = images.get(k) {
            // the image code is of j seen from i
            let shift = st.shifts[c as usize];
            if b == j {
                xb += shift;
            } else {
                xb -= shift;
            }
        }
        let d = xb - pos[a];
        let rsum = radius[a] + radius[b];
        let d2 = d.length_squared();
        if d2 >= rsum * rsum {
            continue;
        }
        let dist = d2.sqrt();
        let n = d * (1.0 / dist.max(f64::MIN_POSITIVE));
        let mut h = if st.hist.t.len() > k {
            st.hist.get(k)
        } else {
            History::default()
        };
        if a == j {
            h = h.flipped();
        }
        let m_eff = 1.0 / (inv_mass[a] + inv_mass[b]);
        let o = contact::<V, SHAPE_ANY>(
            law(st.material[a], st.material[b]),
            n,
            rsum - dist,
            m_eff,
            radius[a] * radius[b] / rsum,
            (radius[a], radius[b]),
            (vel[a], vel[b]),
            (omega[a], omega[b]),
            &mut h,
            0.0,
        );
        out.push(ContactForce {
            a,
            b: Touching::Particle(b),
            xa: pos[a],
            xb,
            point: pos[a] + n * (radius[a] - 0.5 * (rsum - dist)),
            normal: n,
            overlap: o.overlap,
            force: o.force,
            f_n: o.f_n,
            tangential: o.ft,
        });
    }
    out
}

/// The loads of the analytic walls (in order) and of the walls of frozen
/// particles (by their [`crate::particles::Particles::wall`] index) at the
/// current state, from [`contacts`].
pub(super) fn wall_loads<V: Vector>(st: &ContactState<'_, V>, wall_of: &[u32]) -> WallLoads<V> {
    finish_wall_loads(wall_load_parts(st, wall_of, |_| true))
}

/// The sums [`wall_loads`] is made of, over the contacts whose particle
/// (the mobile one, first in the list's order) passes `own` and the frozen
/// particles that pass it: the loads with the frozen walls' torques about
/// the origin, and each frozen wall's sum of positions and count. The sums
/// are exact ([`LoadSums`]), so the parts of a cut system's subdomains add
/// up to the whole system's, bit for bit.
pub(crate) fn wall_load_parts<V: Vector>(
    st: &ContactState<'_, V>,
    wall_of: &[u32],
    own: impl Fn(usize) -> bool,
) -> WallParts {
    let mut planes = vec![LoadSums::default(); st.walls.len()];
    let mut groups: Vec<(u32, LoadSums)> = Vec::new();
    for c in contacts(st) {
        if !own(c.a) {
            continue;
        }
        match c.b {
            Touching::Wall(w) => {
                let lever = c.point - st.walls[w].point;
                planes[w].add(-c.force, lever.cross(-c.force).to_array3());
            }
            Touching::Particle(b) => {
                if st.inv_mass[b] != 0.0 {
                    continue;
                }
                let g = wall_of[b];
                if g == crate::particles::NO_WALL {
                    continue;
                }
                let e = match groups.iter_mut().position(|e| e.0 == g) {
                    Some(p) => &mut groups[p],
                    None => {
                        groups.push((g, LoadSums::default()));
                        groups.last_mut().expect("pushed")
                    }
                };
                e.1.add(-c.force, c.point.cross(-c.force).to_array3());
            }
        }
    }
    // every wall of frozen particles gets its row, touched or not
    let mut centroids: Vec<(u32, [SumF64; 3], u64)> = Vec::new();
    for (f, &g) in wall_of.iter().enumerate() {
        if g == crate::particles::NO_WALL || !own(f) {
            continue;
        }
        let e = match centroids.iter_mut().position(|e| e.0 == g) {
            Some(p) => &mut centroids[p],
            None => {
                centroids.push((g, Default::default(), 0));
                centroids.last_mut().expect("pushed")
            }
        };
        for (s, x) in e.1.iter_mut().zip(st.pos[f].to_array3()) {
            s.add(x);
        }
        e.2 += 1;
    }
    centroids.sort_by_key(|e| e.0);
    WallParts {
        planes,
        groups,
        centroids,
    }
}

// one exact sum (a superaccumulator rounded once): the same bits in any
// order of its terms and any split of them
use bitrep::SumF64;

/// A wall's load as exact sums: force and torque components (padded to
/// three) and the contacts.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct LoadSums {
    force: [SumF64; 3],
    torque: [SumF64; 3],
    contacts: usize,
}

impl LoadSums {
    /// Adds one contact's force and torque on the wall.
    fn add<V: Vector>(&mut self, force: V, torque: [f64; 3]) {
        for (s, x) in self.force.iter_mut().zip(force.to_array3()) {
            s.add(x);
        }
        for (s, x) in self.torque.iter_mut().zip(torque) {
            s.add(x);
        }
        self.contacts += 1;
    }

    /// Adds another subdomain's sums.
    fn merge(&mut self, o: &Self) {
        for (a, b) in self.force.iter_mut().zip(&o.force) {
            a.merge(b);
        }
        for (a, b) in self.torque.iter_mut().zip(&o.torque) {
            a.merge(b);
        }
        self.contacts += o.contacts;
    }

    /// The load, each sum rounded once.
    fn value<V: Vector>(&self) -> WallLoad<V> {
        let mut force = V::ZERO;
        for (a, s) in self.force.iter().enumerate().take(V::DIM) {
            force.set(a, s.value());
        }
        WallLoad {
            force,
            torque: V::Angular::from_array3(self.torque.each_ref().map(SumF64::value)),
            contacts: self.contacts,
        }
    }
}

/// The parts of [`wall_loads`] ([`wall_load_parts`]).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct WallParts {
    /// the analytic walls' loads, in order
    pub planes: Vec<LoadSums>,
    /// the frozen walls' loads, torques about the origin
    pub groups: Vec<(u32, LoadSums)>,
    /// per frozen wall: the sums of its particles' positions, and their
    /// number
    pub centroids: Vec<(u32, [SumF64; 3], u64)>,
}

impl WallParts {
    /// Adds another subdomain's parts.
    pub fn add(&mut self, o: &Self) {
        for (a, b) in self.planes.iter_mut().zip(&o.planes) {
            a.merge(b);
        }
        for (g, l) in &o.groups {
            match self.groups.iter_mut().find(|e| e.0 == *g) {
                Some(e) => e.1.merge(l),
                None => self.groups.push((*g, l.clone())),
            }
        }
        for (g, x, n) in &o.centroids {
            match self.centroids.iter_mut().find(|e| e.0 == *g) {
                Some(e) => {
                    for (a, b) in e.1.iter_mut().zip(x) {
                        a.merge(b);
                    }
                    e.2 += n;
                }
                None => self.centroids.push((*g, x.clone(), *n)),
            }
        }
        self.centroids.sort_by_key(|e| e.0);
    }

    /// The load of frozen wall `g` (torque about the origin), `None`
    /// when nothing touches it.
    pub fn group<V: Vector>(&self, g: u32) -> Option<WallLoad<V>> {
        let e = self.groups.iter().find(|e| e.0 == g)?;
        Some(e.1.value())
    }

    /// Each frozen wall's centroid (m), by wall index.
    pub fn centroids<V: Vector>(&self) -> Vec<(u32, V)> {
        self.centroids
            .iter()
            .map(|(g, sum, n)| {
                let mut c = V::ZERO;
                for (a, s) in sum.iter().enumerate().take(V::DIM) {
                    c.set(a, s.value() * (1.0 / *n as f64));
                }
                (*g, c)
            })
            .collect()
    }
}

/// The loads of [`wall_loads`] from its parts: every frozen wall's torque
/// about its centroid, `T_c = T_0 − c × F`.
pub(crate) fn finish_wall_loads<V: Vector>(parts: WallParts) -> WallLoads<V> {
    let zero = WallLoad {
        force: V::ZERO,
        torque: V::Angular::ZERO,
        contacts: 0,
    };
    let mut out = Vec::with_capacity(parts.centroids.len());
    for (g, c) in parts.centroids::<V>() {
        let mut l = parts.group(g).unwrap_or(zero);
        l.torque -= c.cross(l.force);
        out.push((g, l));
    }
    (parts.planes.iter().map(LoadSums::value).collect(), out)
}
