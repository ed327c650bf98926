//! Rolling and twisting resistance: torques that oppose the relative
//! rotation of two grains in contact (a stand-in for the non-sphericity and
//! the finite contact area that smooth spheres lack).
//!
//! Rolling (conventions of LAMMPS `pair granular`, `rolling sds`; Wang et
//! al., Particuology 23, 49, 2015, eq. 31): the rolling velocity of
//! particle 1 relative to 2 is `v_r = −R* (ω₁ − ω₂) × N`; a spring
//! `s_r ← s_r + v_r Δt`, projected on the tangent plane, gives
//! `F_r = −(k_r s_r + γ_r v_r)`, limited to `μ_r |F_n|` with the spring
//! reset as the LAMMPS tangential slider. The torques are
//! `T₁ = −R* N × F_r` and `T₂ = −T₁`. Swapping the particles leaves
//! `s_r` unchanged.
//!
//! The constant-torque model (Ai et al., Powder Technol. 206, 269, 2011,
//! model A; LIGGGHTS `rolling_friction cdt`): `T₁ = −μ_r |F_n| R* ŵ` with
//! `ŵ` the unit tangential part of `ω₁ − ω₂`, `T₂ = −T₁`. It needs no
//! history and does not stop exactly (it flips sign about ω = 0).
//!
//! Twisting (3D; LAMMPS `twisting sds` and `twisting marshall`): the twist
//! rate `Ω = (ω₁ − ω₂)·N` winds an angle `θ ← θ + Ω Δt`,
//! `M = −(k_tw θ + γ_tw Ω)` limited to `μ_tw |F_n|`; `T₁ = M N`, `T₂ = −M N`.
//! Marshall's coefficients (J. Comput. Phys. 228, 1541, 2009) follow from
//! the tangential law and the contact radius `a = √(R* ξ)`:
//! `k_tw = ½ k_t a²`, `γ_tw = ½ c_t a²`, `μ_tw = ⅔ a μ`.

use crate::math::{Angular, Vector};

/// Rolling resistance.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum RollingLaw {
    /// None.
    None,
    /// Spring–dashpot–slider: stiffness `k` (N/m), damping `gamma`
    /// (N s/m), rolling friction coefficient `mu` (–).
    Sds {
        /// Rolling stiffness (N/m).
        k: f64,
        /// Rolling damping (N s/m).
        gamma: f64,
        /// Rolling friction coefficient μ_r.
        mu: f64,
    },
    /// Constant torque `μ_r |F_n| R*` against the relative rolling.
    ConstantTorque {
        /// Rolling friction coefficient μ_r.
        mu: f64,
    },
}

/// Twisting resistance (3D only; ignored in 2D, where there is no twist).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TwistingLaw {
    /// None.
    None,
    /// Spring–dashpot–slider: stiffness `k` (N m/rad), damping `gamma`
    /// (N m s/rad), limit `mu` (m: the torque limit is `mu |F_n|`).
    Sds {
        /// Twisting stiffness (N m/rad).
        k: f64,
        /// Twisting damping (N m s/rad).
        gamma: f64,
        /// Torque limit per unit normal force (m).
        mu: f64,
    },
    /// Marshall's coefficients from the tangential law (module docs).
    Marshall,
}

/// Torque of the rolling resistance on particle 1 (particle 2 gets the
/// opposite) and the energy of its spring.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollingTorque<W> {
    /// Torque on particle 1 (N m).
    pub torque: W,
    /// Energy of the rolling spring `½ k |s_r|²` (J).
    pub energy: f64,
}

impl RollingLaw {
    /// True when the law gives a torque.
    pub fn is_active(&self) -> bool {
        match *self {
            RollingLaw::None => false,
            RollingLaw::Sds { mu, .. } | RollingLaw::ConstantTorque { mu } => mu > 0.0,
        }
    }

    /// True when the law keeps a spring (history).
    pub fn has_history(&self) -> bool {
        matches!(self, RollingLaw::Sds { .. })
    }

    /// The rolling torque on particle 1 for the relative angular velocity
    /// `w_rel = ω₁ − ω₂`, normal `n`, reduced radius `r_eff` and normal
    /// force magnitude `fn_abs`; updates the spring `s`.
    #[inline]
    pub fn eval<V: Vector>(
        &self,
        n: V,
        r_eff: f64,
        w_rel: V::Angular,
        fn_abs: f64,
        s: &mut V,
        dt: f64,
    ) -> RollingTorque<V::Angular> {
        match *self {
            RollingLaw::None => RollingTorque {
                torque: V::Angular::ZERO,
                energy: 0.0,
            },
            RollingLaw::Sds { k, gamma, mu } => {
                let vr = -(V::ang_cross(w_rel, n) * r_eff);
                let mut sr = *s + vr * dt;
                sr -= n * sr.dot(n);
                let mut f = -(sr * k + vr * gamma);
                let fs = f.length();
                let limit = mu * fn_abs;
                if fs > limit {
                    if sr != V::ZERO {
                        let ratio = limit / fs;
                        let d = vr * (gamma / k);
                        sr = (sr + d) * ratio - d;
                        f *= ratio;
                    } else {
                        f = V::ZERO;
                    }
                }
                *s = sr;
                RollingTorque {
                    torque: -(n.cross(f) * r_eff),
                    energy: 0.5 * k * sr.length_squared(),
                }
            }
            RollingLaw::ConstantTorque { mu } => {
                // the tangential part of w_rel: remove its twist along n
                let w = w_rel - V::ang_along(n, V::ang_dot(w_rel, n));
                let m = w.dot(w).sqrt();
                let torque = if m > 0.0 {
                    w * (-(mu * fn_abs * r_eff) / m)
                } else {
                    V::Angular::ZERO
                };
                RollingTorque {
                    torque,
                    energy: 0.0,
                }
            }
        }
    }
}

impl TwistingLaw {
    /// True when the law gives a torque.
    pub fn is_active(&self) -> bool {
        !matches!(self, TwistingLaw::None)
    }

    /// The twisting torque on particle 1 for the relative angular velocity
    /// `w_rel`, normal `n`, normal force magnitude `fn_abs`, and Marshall's
    /// inputs (`k_t`, `c_t`, `mu_t` of the tangential law, contact radius
    /// `a`); updates the twist angle `theta`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn eval<V: Vector>(
        &self,
        n: V,
        w_rel: V::Angular,
        fn_abs: f64,
        (k_t, c_t, mu_t, a): (f64, f64, f64, f64),
        theta: &mut f64,
        dt: f64,
    ) -> RollingTorque<V::Angular> {
        let (k, gamma, mu) = match *self {
            TwistingLaw::None => {
                return RollingTorque {
                    torque: V::Angular::ZERO,
                    energy: 0.0,
                };
            }
            TwistingLaw::Sds { k, gamma, mu } => (k, gamma, mu),
            TwistingLaw::Marshall => (0.5 * k_t * a * a, 0.5 * c_t * a * a, 2.0 / 3.0 * a * mu_t),
        };
        let rate = V::ang_dot(w_rel, n);
        let mut th = *theta + rate * dt;
        let mut m = -(k * th + gamma * rate);
        let limit = mu * fn_abs;
        if m.abs() > limit {
            let sign = if m > 0.0 { 1.0 } else { -1.0 };
            th = if k > 0.0 {
                (-limit * sign - gamma * rate) / k
            } else {
                0.0
            };
            m = limit * sign;
        }
        *theta = th;
        RollingTorque {
            torque: V::ang_along(n, m),
            energy: 0.5 * k * th * th,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, DVec3};

    #[test]
    fn rolling_torque_opposes_relative_rotation() {
        let law = RollingLaw::Sds {
            k: 1e3,
            gamma: 0.0,
            mu: 0.1,
        };
        let n = DVec3::Z;
        let w = DVec3::new(0.0, 2.0, 0.0); // particle 1 rolls about y
        let mut s = DVec3::ZERO;
        let t = law.eval(n, 0.01, w, 10.0, &mut s, 1e-4);
        // power T·w < 0
        assert!(t.torque.dot(w) < 0.0, "{:?}", t.torque);
        // 2D: the same sign rule
        let mut s2 = DVec2::ZERO;
        let t2 = law.eval(DVec2::Y, 0.01, 2.0, 10.0, &mut s2, 1e-4);
        assert!(t2.torque * 2.0 < 0.0);
        // the cap: mu |F_n| R* = 0.01 N m at most
        let mut s = DVec3::ZERO;
        let t = law.eval(n, 0.01, w * 1e6, 10.0, &mut s, 1e-4);
        assert!((t.torque.length() - 0.1 * 10.0 * 0.01).abs() < 1e-15);
        let c = RollingLaw::ConstantTorque { mu: 0.1 };
        let t = c.eval(n, 0.01, w, 10.0, &mut s, 1e-4);
        assert!((t.torque - DVec3::new(0.0, -0.01, 0.0)).length() < 1e-15);
    }

    #[test]
    fn twisting_is_capped_and_zero_in_2d() {
        let law = TwistingLaw::Sds {
            k: 1.0,
            gamma: 0.0,
            mu: 1e-3,
        };
        let mut th = 0.0;
        let t = law.eval(
            DVec3::Z,
            DVec3::Z * 1e3,
            2.0,
            (0.0, 0.0, 0.0, 0.0),
            &mut th,
            1e-3,
        );
        assert!((t.torque.z + 2e-3).abs() < 1e-15);
        let mut th = 0.0;
        let t = law.eval(DVec2::X, 5.0, 2.0, (0.0, 0.0, 0.0, 0.0), &mut th, 1e-3);
        assert_eq!(t.torque, 0.0);
    }
}
