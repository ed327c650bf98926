//! # areia — soft-sphere DEM for granular matter, in 2D and 3D
//!
//! Grains are elastic discs (2D) or spheres (3D) that may overlap slightly;
//! the overlap gives the report's normal force
//! `f_n = −(k_v ξ^α ξ̇ + k_r ξ^β)` ([`contact::NormalLaw`]), Newton's law moves
//! them ([`integrate`]). Physics is generic over [`math::Dim`]; scenario
//! files ([`scenario`]) are parsed outside the core and turned into a
//! [`sim::Simulation`].
//!
//! ```
//! use areia::prelude::*;
//! use glam::DVec2;
//!
//! // two discs meeting head-on, linear spring without damping
//! let law = NormalLaw::linear(1e4, Damping::None);
//! let mut params = SimParams::<D2>::new(DVec2::ZERO, DVec2::splat(1.0), 1e-5, law.into());
//! params.skin = 0.002;
//! let mut p = Particles::new();
//! p.push(ParticleInit::new(DVec2::new(0.45, 0.5), 0.01, 1e-3).with_vel(DVec2::new(1.0, 0.0)));
//! p.push(ParticleInit::new(DVec2::new(0.55, 0.5), 0.01, 1e-3).with_vel(DVec2::new(-1.0, 0.0)));
//! let mut sim = Simulation::new(params, p).unwrap();
//! let e0 = sim.energies().total();
//! sim.run(10_000).unwrap();
//! assert!(sim.particles.vel[0].x < -0.99); // bounced back elastically
//! // energy returns to its initial value up to the O((Δt/t_c)²) error of the
//! // discrete contact (t_c = 0.70 ms is resolved in 70 steps)
//! let err = (sim.energies().total() - e0).abs() / e0;
//! assert!(err < 1e-3, "{err}");
//! ```
#![warn(missing_docs)]

pub mod average;
pub mod body;
pub mod cg;
pub mod checkpoint;
pub mod contact;
pub mod domain;
pub mod insert;
pub mod integrate;
pub mod math;
pub mod measure;
pub mod mesh;
pub mod neighbor;
pub mod output;
pub mod pairlist;
pub mod particles;
pub mod render;
pub mod rigid;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod simd;
pub mod sizes;
pub mod wall;

/// The vector library of areia's API (`glam::DVec2`, `glam::DVec3`), at
/// the version areia was built with.
pub use glam;

/// The README's code, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;

/// The types most programs need.
pub mod prelude {
    pub use crate::body::{BodyForce, BodyInput, Fields};
    pub use crate::contact::{Damping, NormalLaw, Stiffness};
    pub use crate::integrate::Integrator;
    pub use crate::math::{D2, D3, Dim, Vector};
    pub use crate::particles::{ParticleInit, Particles};
    pub use crate::sim::{Sample, SearchKind, SimParams, Simulation, StepError};
    pub use crate::wall::{BoxSide, Wall};
    pub use glam::{DVec2, DVec3};
}
