//! Body forces: gravity, a uniform electric field acting on charges, and
//! user-defined forces through the library API.

use crate::math::Dim;

/// What a body force sees of one particle.
#[derive(Clone, Copy, Debug)]
pub struct BodyInput<V> {
    /// Stable particle id.
    pub id: u64,
    /// Position (m).
    pub pos: V,
    /// Velocity (m/s) at the force evaluation.
    pub vel: V,
    /// Mass (kg).
    pub mass: f64,
    /// Charge (C).
    pub charge: f64,
    /// Simulated time (s).
    pub time: f64,
}

/// A user-defined force on each mobile particle.
///
/// If the force derives from a potential, return it from
/// [`BodyForce::potential`] so that it enters the energy ledger (the
/// `potential` column); otherwise the ledger does not close.
pub trait BodyForce<D: Dim>: Send + Sync {
    /// Force on the particle (N).
    fn force(&self, p: &BodyInput<D::Vector>) -> D::Vector;
    /// Potential energy of the particle in this field (J); 0 by default.
    fn potential(&self, _p: &BodyInput<D::Vector>) -> f64 {
        0.0
    }
}

/// A shared force is a force: a [`crate::scenario::Setup`] keeps its user
/// forces as `Arc`s, so that each simulation it builds gets them.
impl<D: Dim, T: BodyForce<D> + ?Sized> BodyForce<D> for std::sync::Arc<T> {
    fn force(&self, p: &BodyInput<D::Vector>) -> D::Vector {
        (**self).force(p)
    }
    fn potential(&self, p: &BodyInput<D::Vector>) -> f64 {
        (**self).potential(p)
    }
}

/// The built-in uniform fields.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fields<V> {
    /// Gravitational acceleration g (m/s²): force `m g`, potential `−m g·x`.
    pub gravity: V,
    /// Uniform electric field E (V/m): force `q E`, potential `−q E·x`.
    pub electric: V,
}
