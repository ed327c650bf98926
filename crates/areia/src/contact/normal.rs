//! The report's generalized normal contact law
//! `f_n = −(k_v ξ^α ξ̇ + k_r ξ^β)` (SPEC §1), its stiffness and damping
//! variants, closed forms and a numerical head-on collision.
//!
//! Sign convention of the report: the normal `N` points from particle 1 to
//! particle 2, `ξ̇ = (v1 − v2)·N` is positive while the particles approach,
//! and the scalar force `f_n` acts on particle 1 along `N` (particle 2 gets
//! `−f_n N`), so a repulsive force has `f_n < 0`.

use super::PairGeometry;
use crate::math::pow;

/// How the elastic constant `k_r` of a pair is obtained.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Stiffness {
    /// The same `k_r` for every pair (N/m^β).
    Constant(f64),
    /// Hertz: `k_r = 4/3 E* √R*` (N/m^{3/2}) from the effective modulus
    /// `E*` (Pa), `1/E* = (1−ν1²)/E1 + (1−ν2²)/E2`, and the reduced radius
    /// R* of the pair (Johnson, *Contact Mechanics*, 1985, §4.2).
    Hertz {
        /// Effective Young's modulus E* (Pa).
        e_star: f64,
    },
}

/// How the viscous constant `k_v` of a pair is obtained.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Damping {
    /// No dashpot, `k_v = 0`.
    None,
    /// The report's `k_v`, the same for every pair (N s/m^{α+1}).
    Viscous(f64),
    /// Mass-scaled rate γ_n (1/s): `k_v = m_eff γ_n`, the LAMMPS `gran/hooke`
    /// convention (force term `m_eff γ_n ξ̇`).
    MassScaled(f64),
    /// Damping ratio ζ (dimensionless) of the linear law:
    /// `k_v = 2 ζ √(k_r m_eff)`. Obtained from a restitution coefficient with
    /// [`damping_ratio_from_restitution`].
    Ratio(f64),
    /// `k_v = c √(k_r m_eff)` (dimensionless `c`): for the linear law
    /// (`c = 2ζ`) and for Hertz with `α = 1/4` (the Tsuji / LIGGGHTS
    /// `hertz` damping, `γ_n = 2√(5/6)|β|√(S_n m*)` with `S_n = 2E*√(R*ξ)`,
    /// is `c = √5 |β|`) the restitution does not depend on the impact
    /// speed. [`restitution_coefficient`] finds the `c` that gives a
    /// requested restitution exactly.
    Sqrt(f64),
    /// The damping that gives restitution `e` at the impact speed `v_ref`
    /// for any `α, β`: `k_v = Γ k_r ξ₀^{β−α} / v_ref` with
    /// `ξ₀ = (m_eff v_ref² / k_r)^{1/(β+1)}`, `Γ` the dimensionless damping
    /// of `X'' = −X^β − Γ X^α X'` found by [`restitution_coefficient`]. For
    /// Kuwabara–Kono (α = ½) the restitution then varies with the speed as
    /// the law says, and equals `e` at `v_ref`.
    Restitution {
        /// Dimensionless damping Γ.
        gamma: f64,
        /// Reference impact speed (m/s).
        v_ref: f64,
    },
}

/// The report's normal law `f_n = −(k_v ξ^α ξ̇ + k_r ξ^β)` (SPEC §1, eq. 2).
///
/// `α = 0, β = 1` is the linear spring-dashpot; `β = 3/2` Hertzian
/// elasticity; `α = 1/2, β = 3/2` the Kuwabara–Kono law. By default the force
/// is not clamped: at the end of a damped contact `f_n` can turn slightly
/// attractive (as in LAMMPS `gran/hooke` and LIGGGHTS); `repulsive_only`
/// clamps it to `f_n ≤ 0`.
///
/// ```
/// use areia::contact::{NormalLaw, Damping};
/// let law = NormalLaw::linear(1e5, Damping::None);
/// let f = law.eval(1e-4, 0.0, 1.0, 0.005);
/// assert!((f.f_n + 10.0).abs() < 1e-12);            // −k_r ξ = −10 N (repulsive)
/// assert!((f.elastic_energy - 5e-4).abs() < 1e-16);  // k_r ξ²/2
/// ```
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NormalLaw {
    /// Elastic constant k_r.
    pub stiffness: Stiffness,
    /// Exponent α of the viscous term.
    pub alpha: f64,
    /// Exponent β of the elastic term.
    pub beta: f64,
    /// Viscous constant k_v.
    pub damping: Damping,
    /// Clamp `f_n` to be repulsive only (`f_n ≤ 0`). Default false.
    pub repulsive_only: bool,
}

/// Result of one evaluation of a [`NormalLaw`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalForce {
    /// Scalar normal force on particle 1 along N (N); negative is repulsive.
    pub f_n: f64,
    /// The non-elastic (dashpot) part of `f_n` as applied, after any clamp:
    /// `f_n + k_r ξ^β` (N).
    pub f_damp: f64,
    /// Elastic energy stored in the contact, `k_r ξ^{β+1}/(β+1)` (J).
    pub elastic_energy: f64,
    /// Rate at which the dashpot removes mechanical energy,
    /// `−f_d ξ̇` with `f_d` the applied non-elastic part of `f_n` (W);
    /// `k_v ξ^α ξ̇²` when unclamped.
    pub dissipation_rate: f64,
}

impl NormalLaw {
    /// Linear spring-dashpot: α = 0, β = 1, `k_r` in N/m.
    pub fn linear(k_r: f64, damping: Damping) -> Self {
        Self {
            stiffness: Stiffness::Constant(k_r),
            alpha: 0.0,
            beta: 1.0,
            damping,
            repulsive_only: false,
        }
    }

    /// Hertz elasticity (β = 3/2) with a linear-in-ξ̇ dashpot (α = 0).
    pub fn hertz(stiffness: Stiffness, damping: Damping) -> Self {
        Self {
            stiffness,
            alpha: 0.0,
            beta: 1.5,
            damping,
            repulsive_only: false,
        }
    }

    /// Kuwabara–Kono: α = 1/2, β = 3/2
    /// (Kuwabara & Kono, Jpn. J. Appl. Phys. 26, 1230, 1987).
    pub fn kuwabara_kono(stiffness: Stiffness, damping: Damping) -> Self {
        Self {
            stiffness,
            alpha: 0.5,
            beta: 1.5,
            damping,
            repulsive_only: false,
        }
    }

    /// True for the linear law (α = 0, β = 1), the one with closed forms.
    pub fn is_linear(&self) -> bool {
        self.alpha == 0.0 && self.beta == 1.0
    }

    /// `k_r` for a pair of reduced radius `r_eff`.
    #[inline]
    pub fn k_r(&self, r_eff: f64) -> f64 {
        match self.stiffness {
            Stiffness::Constant(k) => k,
            Stiffness::Hertz { e_star } => 4.0 / 3.0 * e_star * r_eff.sqrt(),
        }
    }

    /// `k_v` for a pair of reduced mass `m_eff` and stiffness `k_r`.
    #[inline]
    pub fn k_v(&self, k_r: f64, m_eff: f64) -> f64 {
        match self.damping {
            Damping::None => 0.0,
            Damping::Viscous(kv) => kv,
            Damping::MassScaled(g) => g * m_eff,
            Damping::Ratio(z) => 2.0 * z * (k_r * m_eff).sqrt(),
            Damping::Sqrt(c) => c * (k_r * m_eff).sqrt(),
            Damping::Restitution { gamma, v_ref } => {
                let b1 = self.beta + 1.0;
                let xi0 = (m_eff * v_ref * v_ref / k_r).powf(1.0 / b1);
                gamma * k_r * xi0.powf(self.beta - self.alpha) / v_ref
            }
        }
    }

    /// True when the law has a dashpot (k_v > 0 for some pair).
    pub fn is_damped(&self) -> bool {
        match self.damping {
            Damping::None => false,
            Damping::Viscous(v)
            | Damping::MassScaled(v)
            | Damping::Ratio(v)
            | Damping::Sqrt(v)
            | Damping::Restitution { gamma: v, .. } => v > 0.0,
        }
    }

    /// Evaluates the law at overlap `xi` (m, ≥ 0), approach velocity `xi_dot`
    /// (m/s), reduced mass `m_eff` (kg) and reduced radius `r_eff` (m).
    #[inline]
    pub fn eval(&self, xi: f64, xi_dot: f64, m_eff: f64, r_eff: f64) -> NormalForce {
        let k_r = self.k_r(r_eff);
        let k_v = self.k_v(k_r, m_eff);
        let (xa, xb) = (pow(xi, self.alpha), pow(xi, self.beta));
        let cap = self.cap();
        Self::combine(k_r, k_v, xa, xb, xi, xi_dot, self.beta + 1.0, cap)
    }

    /// The largest `f_n` the law gives: 0 when `repulsive_only`, else +∞
    /// (`f_n > cap` then never holds, NaN included).
    #[inline]
    fn cap(&self) -> f64 {
        if self.repulsive_only {
            0.0
        } else {
            f64::INFINITY
        }
    }

    /// The law from its parts: `k_r`, `k_v`, `ξ^α`, `ξ^β`, `ξ`, `ξ̇`,
    /// `β + 1` and the cap on `f_n` ([`Self::cap`]). [`Self::eval`] and
    /// the simulation's linear kernel ([`LinearKernel`]) both go through
    /// here, so they agree bit for bit.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn combine(
        k_r: f64,
        k_v: f64,
        xa: f64,
        xb: f64,
        xi: f64,
        xi_dot: f64,
        beta1: f64,
        cap: f64,
    ) -> NormalForce {
        let f_el = -k_r * xb;
        let mut f_n = f_el - k_v * xa * xi_dot;
        if f_n > cap {
            f_n = cap;
        }
        NormalForce {
            f_n,
            f_damp: f_n - f_el,
            elastic_energy: k_r * xb * xi / beta1,
            dissipation_rate: -(f_n - f_el) * xi_dot,
        }
    }

    /// Evaluates the law on a [`PairGeometry`].
    #[inline]
    pub fn eval_geometry<V>(&self, g: &PairGeometry<V>) -> NormalForce {
        self.eval(g.overlap, g.normal_velocity, g.m_eff, g.r_eff)
    }

    /// Numerically integrated head-on collision of a pair of reduced mass
    /// `m_eff` and radius `r_eff` meeting at approach speed `v` (> 0) under this
    /// law alone: contact time, restitution and peak overlap.
    ///
    /// Classical RK4 on `m_eff ξ̈ = f_n(ξ, ξ̇)` with 20 000 steps across the
    /// contact (the step is re-sized from a first pass), the exit time
    /// interpolated linearly. Used for `areia check` and the suggested time
    /// step, for any α, β; tests check it against the closed forms.
    pub fn collision(&self, m_eff: f64, r_eff: f64, v: f64) -> Collision {
        // first guess of the duration from the undamped law
        let k_r = self.k_r(r_eff);
        let b = self.beta;
        let xi_max = ((b + 1.0) * m_eff * v * v / (2.0 * k_r)).powf(1.0 / (b + 1.0));
        let mut h = 4.0 * xi_max / v / 20_000.0;
        let mut out = Collision {
            duration: f64::NAN,
            restitution: f64::NAN,
            max_overlap: 0.0,
        };
        for _pass in 0..2 {
            let acc = |x: f64, u: f64| self.eval(x.max(0.0), u, m_eff, r_eff).f_n / m_eff;
            let (mut x, mut u, mut t) = (0.0_f64, v, 0.0_f64);
            let mut max_x = 0.0_f64;
            let mut ended = false;
            // an overdamped contact creeps back to zero overlap without
            // ever leaving it: after 50 times the undamped duration it is
            // called stuck
            let limit = (50.0 * 4.0 * xi_max / v / h).min(2e6) as usize;
            for _ in 0..limit.max(1000) {
                let (k1x, k1u) = (u, acc(x, u));
                let (k2x, k2u) = (u + 0.5 * h * k1u, acc(x + 0.5 * h * k1x, u + 0.5 * h * k1u));
                let (k3x, k3u) = (u + 0.5 * h * k2u, acc(x + 0.5 * h * k2x, u + 0.5 * h * k2u));
                let (k4x, k4u) = (u + h * k3u, acc(x + h * k3x, u + h * k3u));
                let nx = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                let nu = u + h / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u);
                if nx <= 0.0 && t > 0.0 {
                    let s = x / (x - nx);
                    out.duration = t + s * h;
                    out.restitution = -(u + s * (nu - u)) / v;
                    ended = true;
                    break;
                }
                // a clamped law gives no force to a separating pair: it
                // leaves the overlap in free flight
                if nu < 0.0 && nx > 0.0 && self.eval(nx, nu, m_eff, r_eff).f_n == 0.0 {
                    out.duration = t + h + nx / -nu;
                    out.restitution = -nu / v;
                    ended = true;
                    max_x = max_x.max(nx);
                    break;
                }
                // or stop it inside the overlap
                if nu == 0.0 && nx > 0.0 && self.eval(nx, nu, m_eff, r_eff).f_n == 0.0 {
                    out.duration = f64::INFINITY;
                    out.restitution = 0.0;
                    ended = true;
                    max_x = max_x.max(nx);
                    break;
                }
                x = nx;
                u = nu;
                t += h;
                max_x = max_x.max(x);
            }
            out.max_overlap = max_x;
            if !ended {
                out.duration = f64::INFINITY;
                out.restitution = 0.0;
                break;
            }
            if !out.duration.is_finite() {
                break;
            }
            h = out.duration / 20_000.0;
        }
        out
    }

    /// The restitution of a head-on collision of reduced mass `m_eff` and
    /// radius `r_eff` at approach speed `v`, integrated as the simulation
    /// does it (velocity Verlet, the dashpot seeing the half-step
    /// velocity) with time step `dt`, the contact starting at the fraction
    /// `phase` ∈ [0, 1) of a step; NaN if the pair has not separated after
    /// 100 000 steps.
    pub fn discrete_restitution(&self, m_eff: f64, r_eff: f64, v: f64, dt: f64, phase: f64) -> f64 {
        // x = overlap (> 0 in contact), u = d(overlap)/dt (approach > 0)
        let acc = |x: f64, u: f64| {
            if x > 0.0 {
                self.eval(x, u, m_eff, r_eff).f_n / m_eff
            } else {
                0.0
            }
        };
        let mut x = -phase * v * dt;
        let mut u = v;
        let mut a = acc(x, u);
        let mut touched = false;
        for _ in 0..100_000 {
            let uh = u + 0.5 * dt * a;
            x += uh * dt;
            a = acc(x, uh);
            u = uh + 0.5 * dt * a;
            touched |= x > 0.0;
            if touched && x <= 0.0 && u < 0.0 {
                return -u / v;
            }
        }
        f64::NAN
    }

    /// The largest time step at which the discrete collision of
    /// [`Self::discrete_restitution`] rebounds with the law's restitution
    /// (that of [`Self::collision`], the requested one when the damping was
    /// matched to it) within the relative tolerance `tol`, at the worst of
    /// 16 contact-onset phases: `t_c / n` for the smallest `n` of 20, 25,
    /// 30, ... (steps by 25 %) up to 20 000 that passes. `None` for a
    /// contact that does not rebound (overdamped) or when no such step
    /// passes.
    pub fn recommended_dt(
        &self,
        m_eff: f64,
        r_eff: f64,
        v: f64,
        tol: f64,
    ) -> Option<RecommendedDt> {
        let c = self.collision(m_eff, r_eff, v);
        if !(c.duration.is_finite() && c.duration > 0.0 && c.restitution > 0.0) {
            return None;
        }
        let mut n = 20.0_f64;
        while n <= 20_000.0 {
            let dt = c.duration / n;
            let mut worst = 0.0_f64;
            for k in 0..16 {
                let e = self.discrete_restitution(m_eff, r_eff, v, dt, (k as f64 + 0.5) / 16.0);
                let err = (e - c.restitution).abs() / c.restitution;
                worst = if err.is_nan() {
                    f64::INFINITY
                } else {
                    worst.max(err)
                };
                if worst > tol {
                    break;
                }
            }
            if worst <= tol {
                return Some(RecommendedDt {
                    dt,
                    steps_per_contact: n,
                    restitution: c.restitution,
                    worst_error: worst,
                    contact_time: c.duration,
                });
            }
            n = (n * 1.25).round();
        }
        None
    }
}

/// A contact law as the force loop evaluates it: either a [`NormalLaw`]
/// itself, or a specialisation of it that gives the same bits faster.
pub trait LawKernel: Copy + Send + Sync {
    /// The force of the law on a touching pair.
    fn eval_geometry<V>(&self, g: &PairGeometry<V>) -> NormalForce;
}

impl LawKernel for NormalLaw {
    #[inline(always)]
    fn eval_geometry<V>(&self, g: &PairGeometry<V>) -> NormalForce {
        NormalLaw::eval_geometry(self, g)
    }
}

/// The linear law with a constant `k_r` (α = 0, β = 1), with the exponents
/// known at compile time: `ξ^α = 1`, `ξ^β = ξ`, `β + 1 = 2`. The same
/// arithmetic as [`NormalLaw::eval`] (multiplying by 1 and dividing by 2
/// are exact), without the tests on α and β, and without `R*`, which a
/// constant `k_r` does not use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearKernel {
    k_r: f64,
    /// [`NormalLaw::cap`].
    cap: f64,
    /// `k_v = kv_0 + kv_m m_eff` (no damping, viscous, mass-scaled), or,
    /// when `ratio`, `k_v = kv_0 √(k_r m_eff)` with `kv_0 = 2ζ`: the
    /// damping variant is chosen here once, not per pair.
    kv_0: f64,
    kv_m: f64,
    ratio: bool,
}

impl LinearKernel {
    /// The kernel of `law`, if it is linear with a constant `k_r`.
    pub fn new(law: &NormalLaw) -> Option<Self> {
        let (kv_0, kv_m, ratio) = match law.damping {
            Damping::None => (0.0, 0.0, false),
            Damping::Viscous(kv) => (kv, 0.0, false),
            Damping::MassScaled(g) => (0.0, g, false),
            Damping::Ratio(z) => (2.0 * z, 0.0, true),
            Damping::Sqrt(c) => (c, 0.0, true),
            Damping::Restitution { .. } => return None,
        };
        match law.stiffness {
            Stiffness::Constant(k_r) if law.is_linear() => Some(Self {
                k_r,
                cap: law.cap(),
                kv_0,
                kv_m,
                ratio,
            }),
            _ => None,
        }
    }
}

impl LawKernel for LinearKernel {
    #[inline(always)]
    fn eval_geometry<V>(&self, g: &PairGeometry<V>) -> NormalForce {
        // the bits of NormalLaw::k_v: 0 + x and x + 0 are exact (x ≠ −0)
        let k_v = if self.ratio {
            self.kv_0 * (self.k_r * g.m_eff).sqrt()
        } else {
            self.kv_0 + self.kv_m * g.m_eff
        };
        let xi = g.overlap;
        let xi_dot = g.normal_velocity;
        NormalLaw::combine(self.k_r, k_v, 1.0, xi, xi, xi_dot, 2.0, self.cap)
    }
}

/// The time step [`NormalLaw::recommended_dt`] finds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecommendedDt {
    /// The time step (s).
    pub dt: f64,
    /// Steps per contact `t_c / Δt`.
    pub steps_per_contact: f64,
    /// The restitution of the continuous law.
    pub restitution: f64,
    /// The largest relative error of the discrete restitution over the
    /// contact-onset phases at this step.
    pub worst_error: f64,
    /// The contact time `t_c` (s).
    pub contact_time: f64,
}

/// A head-on collision under one law: see [`NormalLaw::collision`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collision {
    /// Contact duration t_c (s); infinite if the particles stay stuck.
    pub duration: f64,
    /// Coefficient of restitution e = −ξ̇_out / ξ̇_in.
    pub restitution: f64,
    /// Peak overlap (m).
    pub max_overlap: f64,
}

/// Damping ratio ζ of the linear spring-dashpot that gives restitution `e`
/// (0 < e ≤ 1): `ζ = −ln e / √(π² + ln² e)`, inverse of
/// `e = exp(−π ζ / √(1 − ζ²))`.
///
/// ```
/// let z = areia::contact::damping_ratio_from_restitution(1.0);
/// assert_eq!(z, 0.0);
/// let e = 0.5_f64;
/// let z = areia::contact::damping_ratio_from_restitution(e);
/// let back = (-std::f64::consts::PI * z / (1.0 - z * z).sqrt()).exp();
/// assert!((back - e).abs() < 1e-14);
/// ```
pub fn damping_ratio_from_restitution(e: f64) -> f64 {
    let l = e.ln();
    -l / (std::f64::consts::PI.powi(2) + l * l).sqrt()
}

/// The dimensionless damping Γ of `X'' = −X^β − Γ X^α X'` (unit mass,
/// stiffness and impact speed) whose head-on collision
/// ([`NormalLaw::collision`]) rebounds with restitution `e` (0 < e ≤ 1),
/// found by bisection to 1e-10 in e; `None` if no Γ below 100 gives `e`
/// (the contact sticks first). With `k_v = Γ √(k_r m_eff)` it is the
/// [`Damping::Sqrt`] coefficient of the laws whose restitution does not
/// depend on the speed (linear: `Γ = 2ζ`; Hertz with α = 1/4).
///
/// ```
/// use areia::contact::{restitution_coefficient, damping_ratio_from_restitution};
/// let g = restitution_coefficient(0.0, 1.0, 0.5, false).unwrap();
/// assert!((g - 2.0 * damping_ratio_from_restitution(0.5)).abs() < 1e-8);
/// ```
pub fn restitution_coefficient(alpha: f64, beta: f64, e: f64, repulsive_only: bool) -> Option<f64> {
    if !(e > 0.0 && e <= 1.0) {
        return None;
    }
    if e == 1.0 {
        return Some(0.0);
    }
    let e_of = |g: f64| {
        let law = NormalLaw {
            stiffness: Stiffness::Constant(1.0),
            alpha,
            beta,
            damping: Damping::Viscous(g),
            repulsive_only,
        };
        let c = law.collision(1.0, 1.0, 1.0);
        if c.duration.is_finite() {
            c.restitution
        } else {
            0.0
        }
    };
    if e_of(0.0) < e {
        return None;
    }
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while e_of(hi) > e {
        hi *= 2.0;
        if hi > 100.0 {
            return None;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let em = e_of(mid);
        if (em - e).abs() < 1e-10 {
            return Some(mid);
        }
        if em > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Closed forms of the linear spring-dashpot (unclamped) for reduced mass
/// `m_eff`, stiffness `k_r`, viscous constant `k_v`: `(ζ, t_c, e)` with
/// `ω₀ = √(k_r/m_eff)`, `ζ = k_v / (2√(k_r m_eff))`,
/// `t_c = π / (ω₀√(1−ζ²))`, `e = exp(−πζ/√(1−ζ²))`. `None` when overdamped
/// (ζ ≥ 1).
pub fn linear_closed_form(m_eff: f64, k_r: f64, k_v: f64) -> Option<(f64, f64, f64)> {
    let w0 = (k_r / m_eff).sqrt();
    let z = k_v / (2.0 * (k_r * m_eff).sqrt());
    if z >= 1.0 {
        return None;
    }
    let s = (1.0 - z * z).sqrt();
    Some((
        z,
        std::f64::consts::PI / (w0 * s),
        (-std::f64::consts::PI * z / s).exp(),
    ))
}

/// Effective Young's modulus of two materials:
/// `1/E* = (1−ν1²)/E1 + (1−ν2²)/E2` (Pa). A rigid wall is `E2 = ∞`.
pub fn effective_modulus(e1: f64, nu1: f64, e2: f64, nu2: f64) -> f64 {
    let inv2 = if e2.is_infinite() {
        0.0
    } else {
        (1.0 - nu2 * nu2) / e2
    };
    1.0 / ((1.0 - nu1 * nu1) / e1 + inv2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::pair_geometry;
    use glam::{DVec2, DVec3};

    #[test]
    fn coincident_centres_get_the_zero_normal() {
        let x = DVec2::new(0.3, -0.2);
        let g = pair_geometry(x, x, 0.01, 0.02, DVec2::X, DVec2::ZERO, 1.0, 1.0).unwrap();
        assert_eq!(g.normal, DVec2::ZERO);
        assert_eq!(g.overlap, 0.03);
        assert_eq!(g.normal_velocity, 0.0);
        let law = NormalLaw::linear(1e5, Damping::Viscous(1.0));
        let f = law.eval_geometry(&g);
        assert!((g.normal * f.f_n).is_finite() && g.normal * f.f_n == DVec2::ZERO);
    }

    #[test]
    fn linear_kernel_gives_the_laws_bits() {
        let hertz = NormalLaw::hertz(Stiffness::Hertz { e_star: 1e7 }, Damping::None);
        assert!(LinearKernel::new(&hertz).is_none());
        let kk = NormalLaw::kuwabara_kono(Stiffness::Constant(1e4), Damping::Viscous(2.0));
        assert!(LinearKernel::new(&kk).is_none());
        for damping in [
            Damping::None,
            Damping::Viscous(0.7),
            Damping::MassScaled(5000.0),
            Damping::Ratio(0.3),
        ] {
            for clamp in [false, true] {
                let mut law = NormalLaw::linear(1e5, damping);
                law.repulsive_only = clamp;
                let kernel = LinearKernel::new(&law).unwrap();
                for (xi, rate) in [(1e-4, 0.3), (3e-7, -2.0), (2e-3, -40.0), (1e-17, 1e-3)] {
                    let g = PairGeometry {
                        overlap: xi,
                        normal: DVec2::X,
                        normal_velocity: rate,
                        m_eff: 6.5e-4,
                        r_eff: 2.5e-3,
                    };
                    let (a, b) = (law.eval_geometry(&g), LawKernel::eval_geometry(&kernel, &g));
                    let bits = |f: NormalForce| {
                        [f.f_n, f.f_damp, f.elastic_energy, f.dissipation_rate].map(f64::to_bits)
                    };
                    assert_eq!(
                        bits(a),
                        bits(b),
                        "{damping:?} clamp {clamp} xi {xi} rate {rate}"
                    );
                }
            }
        }
    }

    #[test]
    fn zero_when_apart_and_symmetric() {
        let a = DVec3::new(0.0, 0.0, 0.0);
        let b = DVec3::new(2.0, 0.0, 0.0);
        assert!(pair_geometry(a, b, 1.0, 1.0, DVec3::X, DVec3::ZERO, 1.0, 1.0).is_none());
        let b = DVec3::new(1.2, 0.9, -0.3);
        let (v1, v2) = (DVec3::new(0.3, -1.0, 2.0), DVec3::new(-0.5, 0.1, 0.0));
        let g12 = pair_geometry(a, b, 1.0, 0.7, v1, v2, 2.0, 0.5).unwrap();
        let g21 = pair_geometry(b, a, 0.7, 1.0, v2, v1, 0.5, 2.0).unwrap();
        assert_eq!(g12.overlap, g21.overlap);
        assert!((g12.normal + g21.normal).length() < 1e-15);
        assert!((g12.normal_velocity - g21.normal_velocity).abs() < 1e-15);
        let law = NormalLaw::kuwabara_kono(Stiffness::Constant(3.0), Damping::Viscous(0.4));
        let f12 = law.eval_geometry(&g12);
        let f21 = law.eval_geometry(&g21);
        // force on 1 = f12 N12, force on 2 = f21 N21 = -(force on 1)
        let force1 = g12.normal * f12.f_n;
        let force2 = g21.normal * f21.f_n;
        assert!((force1 + force2).length() < 1e-14);
    }

    #[test]
    fn sign_convention_repulsive_and_damping_opposes_approach() {
        let law = NormalLaw::linear(100.0, Damping::Viscous(2.0));
        // approaching: more repulsive than the spring alone
        assert!(law.eval(0.01, 1.0, 1.0, 1.0).f_n < -1.0);
        // separating fast: attractive (unclamped default)
        assert!(law.eval(0.01, -1.0, 1.0, 1.0).f_n > 0.0);
        let clamped = NormalLaw {
            repulsive_only: true,
            ..law
        };
        let f = clamped.eval(0.01, -1.0, 1.0, 1.0);
        assert_eq!(f.f_n, 0.0);
        // the clamped dashpot still dissipates: -(0 - (-1)) * (-1) = 1 W
        assert!((f.dissipation_rate - 1.0).abs() < 1e-12);
    }

    #[test]
    fn elastic_force_is_minus_energy_gradient() {
        for (alpha, beta) in [(0.0, 1.0), (0.0, 1.5), (0.5, 1.5), (0.3, 2.2)] {
            let law = NormalLaw {
                stiffness: Stiffness::Hertz { e_star: 1e7 },
                alpha,
                beta,
                damping: Damping::None,
                repulsive_only: false,
            };
            let (xi, h, r) = (2e-4, 1e-9, 0.003);
            let u = |x| law.eval(x, 0.0, 1.0, r).elastic_energy;
            let dudxi = (u(xi + h) - u(xi - h)) / (2.0 * h);
            let f = law.eval(xi, 0.0, 1.0, r).f_n;
            assert!(
                (f + dudxi).abs() < 1e-6 * f.abs(),
                "alpha={alpha} beta={beta}"
            );
        }
    }

    #[test]
    fn dissipation_rate_of_unclamped_law() {
        let law = NormalLaw::kuwabara_kono(Stiffness::Constant(10.0), Damping::Viscous(3.0));
        let f = law.eval(0.04, 0.7, 1.0, 1.0);
        let expect = 3.0 * 0.04_f64.sqrt() * 0.7 * 0.7;
        assert!((f.dissipation_rate - expect).abs() < 1e-14);
    }

    #[test]
    fn numerical_collision_matches_linear_closed_form() {
        for z in [0.0, 0.1, 0.4, 0.8] {
            let (m, k) = (2e-3, 1e5);
            let law = NormalLaw::linear(k, Damping::Ratio(z));
            let c = law.collision(m, 0.005, 0.5);
            let (_, tc, e) = linear_closed_form(m, k, law.k_v(k, m)).unwrap();
            assert!(
                (c.duration / tc - 1.0).abs() < 1e-6,
                "z={z} {} {tc}",
                c.duration
            );
            assert!((c.restitution - e).abs() < 1e-6, "z={z}");
        }
    }

    #[test]
    fn numerical_collision_matches_hertz_closed_form() {
        // elastic Hertz: xi_max = (15 m* v^2 / (16 E* sqrt R*))^(2/5),
        // t_c = 2.9432 xi_max / v (Johnson 1985, §11.1)
        let (m, r, e_star, v) = (0.01, 0.01, 1e8, 1.0);
        let law = NormalLaw::hertz(Stiffness::Hertz { e_star }, Damping::None);
        let c = law.collision(m, r, v);
        let xi_max = (15.0 * m * v * v / (16.0 * e_star * r.sqrt())).powf(0.4);
        assert!((c.max_overlap / xi_max - 1.0).abs() < 1e-6);
        assert!((c.duration / (2.9432 * xi_max / v) - 1.0).abs() < 1e-4);
        assert!((c.restitution - 1.0).abs() < 1e-6);
    }

    #[test]
    fn geometry_2d_normal_is_unit() {
        let g = pair_geometry(
            DVec2::ZERO,
            DVec2::new(0.3, 0.4),
            0.3,
            0.3,
            DVec2::ZERO,
            DVec2::ZERO,
            1.0,
            0.0,
        )
        .unwrap();
        assert!((g.normal.length() - 1.0).abs() < 1e-15);
        assert!((g.overlap - 0.1).abs() < 1e-15);
        assert_eq!(g.m_eff, 1.0);
    }
}
