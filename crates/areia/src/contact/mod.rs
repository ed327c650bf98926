//! Contact mechanics: the geometry of a touching pair, computed once, and
//! the small laws evaluated on it (LAMMPS GRANULAR's split into sub-models,
//! without its virtual call per sub-model per pair).
//!
//! * [`normal`]: the report's normal law `f_n = −(k_v ξ^α ξ̇ + k_r ξ^β)`.
//! * [`tangential`]: the Coulomb-limited tangential spring–dashpot with
//!   history (Cundall–Strack, Mindlin).
//! * [`rolling`]: rolling and twisting resistance.
//! * [`law`]: a contact law (the sub-models together) and the table of laws
//!   by material pair.
//! * [`store`]: contact history keyed by particle ids, carried across list
//!   rebuilds, reorders, removals and checkpoints.
//!
//! Sign convention of the report (SPEC §1): the normal `N` points from
//! particle 1 to particle 2, `ξ̇ = (v1 − v2)·N` is positive while the
//! particles approach, and forces are those on particle 1 (particle 2 gets
//! the opposite force).

pub mod law;
pub mod normal;
pub mod rolling;
pub mod store;
pub mod tangential;

pub use law::{ContactLaw, LawTable, Material, WALL_MATERIAL};
pub use normal::*;
pub use rolling::{RollingLaw, TwistingLaw};
pub use store::ContactStore;
pub use tangential::{Lever, SlipRule, TangentialDamping, TangentialLaw, TangentialModel};

use crate::math::Vector;

/// Geometry of one touching pair (or of a particle and a wall), computed once
/// and shared by every sub-model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairGeometry<V> {
    /// Overlap ξ = R1 + R2 − |x2 − x1| (m), > 0.
    pub overlap: f64,
    /// Unit normal N from particle 1 towards particle 2 (towards the wall).
    pub normal: V,
    /// Normal approach velocity ξ̇ = (v1 − v2)·N (m/s), > 0 while approaching.
    pub normal_velocity: f64,
    /// Reduced mass m1 m2 / (m1 + m2) (kg); the mobile particle's mass against
    /// a wall or a frozen particle.
    pub m_eff: f64,
    /// Reduced radius R1 R2 / (R1 + R2) (m); R1 against a wall.
    pub r_eff: f64,
}

/// Geometry of particles 1 and 2, or `None` if they do not overlap
/// (ξ ≤ 0) or both are immobile (`inv_m1 + inv_m2 == 0`).
///
/// Coincident centres (no defined normal) get the zero normal, so no force
/// (LAMMPS divides by the distance and gets NaN); the overlap check of the
/// simulation reports such a state as a blow-up.
///
/// ```
/// use glam::DVec2;
/// let g = areia::contact::pair_geometry(
///     DVec2::new(0.0, 0.0), DVec2::new(1.5, 0.0), 1.0, 1.0,
///     DVec2::new(1.0, 0.0), DVec2::ZERO, 1.0, 1.0).unwrap();
/// assert_eq!(g.overlap, 0.5);
/// assert_eq!(g.normal_velocity, 1.0);
/// assert_eq!(g.m_eff, 0.5);
/// ```
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn pair_geometry<V: Vector>(
    x1: V,
    x2: V,
    r1: f64,
    r2: f64,
    v1: V,
    v2: V,
    inv_m1: f64,
    inv_m2: f64,
) -> Option<PairGeometry<V>> {
    let d = x2 - x1;
    let rsum = r1 + r2;
    let d2 = d.length_squared();
    if d2 >= rsum * rsum {
        return None;
    }
    let inv_sum = inv_m1 + inv_m2;
    if inv_sum == 0.0 {
        return None;
    }
    let dist = d2.sqrt();
    // coincident centres (dist = 0, so d = 0) get the zero normal; a
    // compare-and-set (one maxsd), no branch and no select per pair
    let den = if dist > f64::MIN_POSITIVE {
        dist
    } else {
        f64::MIN_POSITIVE
    };
    let normal = d / den;
    Some(PairGeometry {
        overlap: rsum - dist,
        normal,
        normal_velocity: (v1 - v2).dot(normal),
        m_eff: 1.0 / inv_sum,
        r_eff: r1 * r2 / rsum,
    })
}
