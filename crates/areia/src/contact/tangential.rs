//! Tangential contact with history: a spring–dashpot in the tangent plane,
//! limited by Coulomb friction (Cundall & Strack, Géotechnique 29, 47,
//! 1979), with a constant stiffness (LAMMPS `gran/hooke/history`) or the
//! Mindlin no-slip stiffness `k_t = 8 G* √(R* ξ)` (Mindlin 1949; LIGGGHTS
//! `tangential history` with `model hertz`).
//!
//! Conventions (those of LAMMPS `pair gran/*/history`): the spring `s` is
//! the tangential displacement of particle 1 relative to particle 2 at the
//! contact, accumulated as `s ← s + v_t Δt` and projected onto the current
//! tangent plane, `s ← s − (s·N) N`. The force on particle 1 is
//! `F_t = −(k_t s + c_t v_t)`; when `|F_t| > μ |F_n|` the force is scaled
//! down to `μ |F_n|` and the spring reset to the length that gives it
//! ([`SlipRule`]). Particle 2 gets `−F_t`; the torques are
//! `T_1 = a_1 N × F_t` and `T_2 = a_2 N × F_t` with the lever arms `a`
//! ([`Lever`]). Swapping the particles negates `s`.

use crate::math::Vector;

/// Which tangential stiffness.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TangentialModel {
    /// No tangential force (smooth grains, the report's model).
    None,
    /// Constant stiffness `k_t` (N/m): the linear Cundall–Strack slider.
    Linear {
        /// Tangential stiffness (N/m).
        k_t: f64,
    },
    /// Mindlin's no-slip stiffness `k_t = 8 G* √(R* ξ)` (N/m), with the
    /// effective shear modulus `1/G* = 2(2−ν₁)(1+ν₁)/E₁ + 2(2−ν₂)(1+ν₂)/E₂`.
    Mindlin {
        /// Effective shear modulus G* (Pa).
        g_star: f64,
    },
}

/// The tangential dashpot `c_t v_t`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TangentialDamping {
    /// No dashpot (LAMMPS `dampflag = 0`).
    None,
    /// `c_t = m_eff γ_t` with the rate γ_t (1/s) (LAMMPS `gran/hooke/history`
    /// with `dampflag = 1`).
    MassScaled(f64),
    /// `c_t = c √(k_t m_eff)` (dimensionless `c`): LIGGGHTS's
    /// `γ_t = 2√(5/6)|β|√(S_t m*)` with `S_t = k_t` is `c = 2√(5/6)|β|`.
    Sqrt(f64),
}

/// The lever arm from a particle's centre to the contact point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Lever {
    /// The radius `R` (LAMMPS).
    Radius,
    /// `R − ξ/2`, to the middle of the overlap (LIGGGHTS).
    ContactPoint,
}

/// What the Coulomb limit does to the spring and the dashpot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SlipRule {
    /// LAMMPS `gran/*/history`: the dashpot is inside the limit; when
    /// sliding, `F_t ← F_t μ|F_n|/|F_t|` and
    /// `s ← (μ|F_n|/|F_t|)(s + c_t v_t/k_t) − c_t v_t/k_t` (also when
    /// `s = 0`, where LAMMPS drops the force).
    Lammps,
    /// LIGGGHTS `tangential history`: the limit acts on the spring force
    /// alone; when sliding, `F_t = −μ|F_n| s/|s|` and `s = −F_t/k_t` (no
    /// dashpot), otherwise `F_t = −k_t s − c_t v_t`.
    Liggghts,
}

/// A tangential contact law; see the module docs.
///
/// ```
/// use areia::contact::{TangentialLaw, TangentialModel};
/// use glam::DVec2;
/// let law = TangentialLaw::linear(1e4, 0.5);
/// // sliding at 1 m/s along x under a normal force of 2 N: the force is the
/// // Coulomb limit, 1 N, against the motion
/// let mut s = DVec2::ZERO;
/// let t = law.eval(DVec2::Y, 1e-4, 1.0, 1.0, DVec2::X, 2.0, &mut s, 1e-3);
/// assert!((t.force - DVec2::new(-1.0, 0.0)).length() < 1e-12);
/// // the spring holds the displacement that gives the limit: k_t |s| = 1 N
/// assert!((s.x - 1e-4).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TangentialLaw {
    /// Stiffness model.
    pub model: TangentialModel,
    /// Dashpot.
    pub damping: TangentialDamping,
    /// Coulomb friction coefficient μ ≥ 0.
    pub friction: f64,
    /// Lever arm of the torques and of the rotational velocity.
    pub lever: Lever,
    /// Behaviour at the Coulomb limit.
    pub slip: SlipRule,
    /// Keep the springs of a particle pair that separates until the next
    /// list build, so that a contact that closes again before it starts
    /// from its old spring (LIGGGHTS: a pair's history is dropped only by a
    /// neighbour build at which the pair does not overlap). By default
    /// (false, LAMMPS) a contact that opens forgets its history. Wall
    /// contacts always forget theirs.
    #[serde(default)]
    pub keep_open_history: bool,
}

/// The result of [`TangentialLaw::eval`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TangentialForce<V> {
    /// Tangential force on particle 1 (N).
    pub force: V,
    /// Energy stored in the spring after the update, `½ k_t |s|²` (J).
    pub energy: f64,
}

impl TangentialLaw {
    /// No tangential force.
    pub const NONE: Self = Self {
        model: TangentialModel::None,
        damping: TangentialDamping::None,
        friction: 0.0,
        lever: Lever::Radius,
        slip: SlipRule::Lammps,
        keep_open_history: false,
    };

    /// The linear slider with stiffness `k_t` (N/m) and friction μ, no
    /// dashpot, LAMMPS conventions.
    pub fn linear(k_t: f64, friction: f64) -> Self {
        Self {
            model: TangentialModel::Linear { k_t },
            friction,
            ..Self::NONE
        }
    }

    /// True when the law gives a force (a stiffness and μ > 0).
    pub fn is_active(&self) -> bool {
        !matches!(self.model, TangentialModel::None) && self.friction > 0.0
    }

    /// `k_t` at overlap `xi` and reduced radius `r_eff` (N/m).
    #[inline]
    pub fn k_t(&self, xi: f64, r_eff: f64) -> f64 {
        match self.model {
            TangentialModel::None => 0.0,
            TangentialModel::Linear { k_t } => k_t,
            TangentialModel::Mindlin { g_star } => 8.0 * g_star * (r_eff * xi).sqrt(),
        }
    }

    /// The lever arm of a particle of radius `r` at overlap `xi` (m).
    #[inline]
    pub fn lever(&self, r: f64, xi: f64) -> f64 {
        match self.lever {
            Lever::Radius => r,
            Lever::ContactPoint => r - 0.5 * xi,
        }
    }

    /// Updates the spring `s` with the relative tangential velocity `vt`
    /// (m/s) at the contact over `dt`, for a contact of normal `n`, overlap
    /// `xi`, reduced mass `m_eff` and radius `r_eff` carrying a normal force
    /// of magnitude `fn_abs` (N), and returns the tangential force on
    /// particle 1.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn eval<V: Vector>(
        &self,
        n: V,
        xi: f64,
        m_eff: f64,
        r_eff: f64,
        vt: V,
        fn_abs: f64,
        s: &mut V,
        dt: f64,
    ) -> TangentialForce<V> {
        let k_t = self.k_t(xi, r_eff);
        let c_t = match self.damping {
            TangentialDamping::None => 0.0,
            TangentialDamping::MassScaled(g) => m_eff * g,
            TangentialDamping::Sqrt(c) => c * (k_t * m_eff).sqrt(),
        };
        // accumulate, then project onto the current tangent plane
        let mut sh = *s + vt * dt;
        sh -= n * sh.dot(n);
        let limit = self.friction * fn_abs;
        let force = match self.slip {
            SlipRule::Lammps => {
                let mut f = -(sh * k_t + vt * c_t);
                let fs = f.length();
                if fs > limit {
                    // (LAMMPS sets the force to zero when the spring is
                    // zero, as at the first evaluation of a contact whose
                    // dashpot alone exceeds the limit; the rescale below
                    // needs no such exception: fs > limit ≥ 0)
                    let ratio = limit / fs;
                    let d = vt * (c_t / k_t);
                    sh = (sh + d) * ratio - d;
                    f *= ratio;
                }
                f
            }
            SlipRule::Liggghts => {
                let shrmag = sh.length();
                let fe = k_t * shrmag;
                if fe > limit {
                    if shrmag != 0.0 {
                        let f = sh * (-k_t * (limit / fe));
                        sh = f * (-1.0 / k_t);
                        f
                    } else {
                        V::ZERO
                    }
                } else {
                    -(sh * k_t) - vt * c_t
                }
            }
        };
        *s = sh;
        TangentialForce {
            force,
            energy: 0.5 * k_t * sh.length_squared(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, DVec3};

    #[test]
    fn sticking_spring_is_elastic_and_sliding_is_capped() {
        let law = TangentialLaw::linear(1e4, 0.3);
        let n = DVec3::Z;
        let mut s = DVec3::ZERO;
        // small displacement: below the limit, F = -k s
        let t = law.eval(n, 1e-4, 1.0, 1.0, DVec3::X * 0.01, 10.0, &mut s, 1e-3);
        assert_eq!(s, DVec3::new(1e-5, 0.0, 0.0));
        assert!((t.force + s * 1e4).length() < 1e-15);
        assert!((t.energy - 0.5 * 1e4 * 1e-10).abs() < 1e-20);
        // a spring with a normal component is projected into the plane
        let mut s = DVec3::new(1e-5, 0.0, 4e-6);
        law.eval(n, 1e-4, 1.0, 1.0, DVec3::ZERO, 10.0, &mut s, 1e-3);
        assert_eq!(s, DVec3::new(1e-5, 0.0, 0.0));
        // large: capped at mu |F_n| = 3 N, spring reset to 3e-4
        for slip in [SlipRule::Lammps, SlipRule::Liggghts] {
            let law = TangentialLaw { slip, ..law };
            let mut s = DVec3::ZERO;
            let t = law.eval(n, 1e-4, 1.0, 1.0, DVec3::Y, 10.0, &mut s, 1e-3);
            assert!((t.force.length() - 3.0).abs() < 1e-12, "{slip:?}");
            assert!((s.y - 3e-4).abs() < 1e-16);
            assert!(t.force.y < 0.0);
        }
    }

    #[test]
    fn swapping_the_particles_negates_spring_and_force() {
        // the same contact seen from particle 2: n -> -n, vt -> -vt, s -> -s
        let law = TangentialLaw {
            damping: TangentialDamping::MassScaled(50.0),
            ..TangentialLaw::linear(2e4, 0.4)
        };
        let n = DVec2::new(0.6, 0.8);
        let vt = DVec2::new(0.8, -0.6) * 0.3;
        let (mut s1, mut s2) = (DVec2::new(1e-5, -0.75e-5), DVec2::new(-1e-5, 0.75e-5));
        let a = law.eval(n, 2e-4, 0.5, 0.01, vt, 5.0, &mut s1, 1e-4);
        let b = law.eval(-n, 2e-4, 0.5, 0.01, -vt, 5.0, &mut s2, 1e-4);
        assert!((a.force + b.force).length() < 1e-14);
        assert!((s1 + s2).length() < 1e-20);
    }

    #[test]
    fn mindlin_stiffness() {
        let law = TangentialLaw {
            model: TangentialModel::Mindlin { g_star: 1e6 },
            ..TangentialLaw::linear(0.0, 0.5)
        };
        assert_eq!(law.k_t(1e-4, 0.01), 8.0 * 1e6 * (1e-6_f64).sqrt());
    }
}
