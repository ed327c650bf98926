//! What defines a simulation besides its particles: [`SimParams`].

use crate::body::Fields;
use crate::contact::{ContactLaw, LawTable, NormalLaw};
use crate::integrate::Integrator;
use crate::math::{Dim, Vector};
use crate::neighbor::Periodicity;
use crate::pairlist::Bounds;
use crate::wall::Wall;

/// Which contact search to use.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SearchKind {
    /// O(N²) test of all pairs.
    BruteForce,
    /// The report's cell grid; cell side `cell_size` (m), default 2 R_max.
    CellGrid {
        /// Requested cell side (m); must be ≥ 2 R_max.
        cell_size: Option<f64>,
    },
}

/// Everything that defines a simulation except its particles.
///
/// Build it with [`SimParams::new`] and set the fields that differ from the
/// defaults; new fields get defaults, so that they break no caller.
///
/// ```
/// use areia::prelude::*;
/// use glam::DVec2;
/// let law = NormalLaw::linear(1e5, Damping::None);
/// let mut p = SimParams::<D2>::new(DVec2::ZERO, DVec2::splat(1.0), 1e-5, law.into());
/// p.fields.gravity = DVec2::new(0.0, -9.81);
/// p.skin = 0.001;
/// assert_eq!(p.integrator, Integrator::VelocityVerlet);
/// ```
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
#[non_exhaustive]
pub struct SimParams<D: Dim> {
    /// Lower corner of the box (m). Mobile particles whose centre leaves the
    /// box through a non-periodic face are removed and counted as escaped.
    pub box_min: D::Vector,
    /// Upper corner of the box (m).
    pub box_max: D::Vector,
    /// Periodic axes (x, y, z): a particle leaving through one face comes
    /// back through the opposite one, and contacts act across them.
    pub periodic: [bool; 3],
    /// Time step Δt (s).
    pub dt: f64,
    /// Time integrator.
    pub integrator: Integrator,
    /// The contact laws by material pair.
    pub laws: LawTable,
    /// Uniform body-force fields.
    pub fields: Fields<D::Vector>,
    /// Analytic walls.
    pub walls: Vec<Wall<D::Vector>>,
    /// Outlets: regions that remove the particles entering them.
    #[serde(default)]
    pub outlets: Vec<crate::wall::Outlet<D::Vector>>,
    /// Inserters: regions that add particles at a rate.
    #[serde(default)]
    pub inserters: Vec<crate::insert::Inserter<D::Vector>>,
    /// Rigid bodies of frozen particles with a prescribed motion (a
    /// particle's [`crate::particles::Particles::body`] indexes them).
    #[serde(default)]
    pub bodies: Vec<crate::rigid::RigidMotion<D::Vector>>,
    /// Contact search.
    pub search: SearchKind,
    /// Verlet skin (m): the pair list holds pairs closer than
    /// `R_i + R_j + skin` and is rebuilt when a particle has moved more than
    /// `skin / 2`. 0 rebuilds it at every step (the report's scheme).
    pub skin: f64,
    /// A step whose largest relative overlap ξ / min(R1, R2) exceeds this
    /// stops the run with [`crate::sim::StepError::RunawayOverlap`].
    pub overlap_limit: f64,
}

impl<D: Dim> SimParams<D> {
    /// A box `[box_min, box_max]`, time step `dt` (s) and one contact law
    /// for every pair and wall ([`LawTable::uniform`]); velocity Verlet, no
    /// body force, no wall, no periodic axis, the cell grid, skin 0,
    /// overlap limit 0.5.
    pub fn new(box_min: D::Vector, box_max: D::Vector, dt: f64, law: ContactLaw) -> Self {
        Self {
            box_min,
            box_max,
            periodic: [false; 3],
            dt,
            integrator: Integrator::VelocityVerlet,
            laws: LawTable::uniform(law),
            fields: Fields {
                gravity: D::Vector::ZERO,
                electric: D::Vector::ZERO,
            },
            walls: Vec::new(),
            outlets: Vec::new(),
            inserters: Vec::new(),
            bodies: Vec::new(),
            search: SearchKind::CellGrid { cell_size: None },
            skin: 0.0,
            overlap_limit: 0.5,
        }
    }

    /// The normal law between two grains of material 0.
    pub fn particle_law(&self) -> &NormalLaw {
        &self.laws.get(0, 0).normal
    }

    /// The normal law of material 0 against material 1 (the walls of
    /// [`LawTable::two`]).
    pub fn wall_law(&self) -> &NormalLaw {
        let w = (self.laws.materials() > 1) as u16;
        &self.laws.get(0, w).normal
    }

    /// The box lengths along the periodic axes (0 along the others).
    pub fn periodicity(&self) -> Periodicity<D::Vector> {
        let mut lengths = D::Vector::ZERO;
        for k in 0..D::DIM {
            if self.periodic[k] {
                lengths.set(k, self.box_max.get(k) - self.box_min.get(k));
            }
        }
        Periodicity { lengths }
    }

    /// The box that particles escape from: the box, unbounded along the
    /// periodic axes.
    pub fn escape_box(&self) -> (D::Vector, D::Vector) {
        let (mut lo, mut hi) = (self.box_min, self.box_max);
        for k in 0..D::DIM {
            if self.periodic[k] {
                lo.set(k, f64::NEG_INFINITY);
                hi.set(k, f64::INFINITY);
            }
        }
        (lo, hi)
    }

    /// The walls and the box, as the pair list keeps them.
    pub fn bounds(&self) -> Bounds<'_, D::Vector> {
        Bounds {
            walls: &self.walls,
            box_min: self.box_min,
            box_max: self.box_max,
            periodic: self.periodicity(),
        }
    }
}
