//! Escapes, errors, and the complete state of a simulation (checkpoints).

use crate::contact::ContactStore;
use crate::math::Dim;
use crate::neighbor::{GridError, Pair};
use crate::particles::Particles;

use super::ledger::Worst;

/// A mobile particle that left the box or tunnelled through a wall.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Escape<V> {
    /// Stable particle id.
    pub id: u64,
    /// Step at which it was removed.
    pub step: u64,
    /// Time at which it was removed (s).
    pub time: f64,
    /// Its position when removed (m).
    pub pos: V,
    /// Its velocity when removed (m/s).
    pub vel: V,
    /// Why: `"box"` (left the box), `"wall N"` (crossed analytic wall N)
    /// or `"outlet N"` (entered outlet N).
    pub through: EscapeRoute,
    /// Its mass (kg); 0 in checkpoints written before it was recorded.
    #[serde(default)]
    pub mass: f64,
}

/// How a particle escaped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EscapeRoute {
    /// Its centre left the box.
    Box,
    /// Its centre crossed analytic wall number `n` (0-based).
    Wall(usize),
    /// Its centre entered outlet number `n` (0-based): discharged.
    Outlet(usize),
}

/// Why a simulation could not be set up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SetupError {
    /// The cell grid cannot be built.
    #[error("cell grid: {0}")]
    Grid(#[from] GridError),
    /// The grid's cells are smaller than a particle diameter.
    #[error(
        "grid cell size {cell} m is smaller than 2 R_max + skin = {two_r} m: contacts would be missed"
    )]
    CellTooSmall {
        /// Requested cell side (m).
        cell: f64,
        /// Largest particle diameter plus the skin (m).
        two_r: f64,
    },
    /// The skin is negative or not finite.
    #[error("the Verlet skin must be >= 0 and finite, got {0}")]
    BadSkin(f64),
    /// The box is not finite or has no volume.
    #[error("the box must be finite with max > min along every axis")]
    BadBox,
    /// Δt is not positive and finite.
    #[error("time step must be positive and finite, got {0}")]
    BadTimeStep(f64),
    /// A particle or wall refers to a material the law table lacks.
    #[error("material {material} of {what} is not in the law table of {materials} materials")]
    BadMaterial {
        /// The material index.
        material: u16,
        /// Which particle or wall.
        what: String,
        /// Materials in the table.
        materials: usize,
    },
    /// A state read from a checkpoint is inconsistent.
    #[error("inconsistent state: {0}")]
    BadState(String),
    /// The system cannot be cut into subdomains as asked.
    #[error("domain decomposition: {0}")]
    Decomposition(String),
}

/// Why a step failed. The state is left as it was after the failing step.
#[derive(Clone, Debug, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
pub enum StepError {
    /// A position or velocity became NaN or infinite.
    #[error(
        "non-finite state at step {step} (t = {time:.6e} s), particle id {id}: the time step is \
         too large for the stiffest contact, or a force is unbounded; try dt <= {suggested_dt:.3e} s"
    )]
    NonFinite {
        /// Step number.
        step: u64,
        /// Time (s).
        time: f64,
        /// Id of the first offending particle.
        id: u64,
        /// Suggested Δt (s): t_c / 50.
        suggested_dt: f64,
    },
    /// A relative overlap exceeded the configured limit.
    #[error(
        "runaway overlap at step {step} (t = {time:.6e} s): particle id {id} overlaps {other} by \
         {rel:.3} of its radius (limit {limit}); the time step is too large or the contact too \
         soft for the impact speeds; try dt <= {suggested_dt:.3e} s or a stiffer k_r"
    )]
    RunawayOverlap {
        /// Step number.
        step: u64,
        /// Time (s).
        time: f64,
        /// Id of one particle of the pair.
        id: u64,
        /// The other partner ("particle id N" or "wall N").
        other: String,
        /// The relative overlap reached.
        rel: f64,
        /// The configured limit.
        limit: f64,
        /// Suggested Δt (s): t_c / 50.
        suggested_dt: f64,
    },
    /// A particle of a moving rigid body left the box through a face that
    /// is not periodic (its prescribed motion carries it out).
    #[error(
        "at step {step} (t = {time:.6e} s) particle id {id} of rigid body {body} left the box at \
         {pos:?}: its prescribed motion carries it out; enlarge the box, make that axis \
         periodic, or shorten the motion or the run"
    )]
    BodyLeftBox {
        /// Step number.
        step: u64,
        /// Time (s).
        time: f64,
        /// Id of the particle.
        id: u64,
        /// The body's index.
        body: u32,
        /// Where it is (m; x, y, z).
        pos: [f64; 3],
    },
}

/// What one step did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Number of particles removed in this step.
    pub escaped: usize,
}

/// The complete mutable state of a [`super::Simulation`], for checkpoints:
/// with the same parameters, [`super::Simulation::from_state`] continues bit
/// for bit.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct SimState<D: Dim> {
    pub(super) particles: Particles<D>,
    pub(super) pairs: Vec<Pair>,
    pub(super) images: Vec<u8>,
    pub(super) list_ref_pos: Vec<D::Vector>,
    pub(super) list_builds: u64,
    /// contact history by particle ids
    pub(super) contacts: ContactStore<D::Vector>,
    pub(super) aux: super::Aux<D>,
    pub(super) work_next: [f64; 3],
    pub(super) work_generation: u64,
    pub(super) started: bool,
    pub(super) step: u64,
    pub(super) time: f64,
    pub(super) elastic: f64,
    pub(super) springs: [f64; 2],
    pub(super) dissipated: [f64; 3],
    pub(super) removed: f64,
    /// particles placed by each inserter, and their energy
    #[serde(default)]
    pub(super) inserted: Vec<u64>,
    #[serde(default)]
    pub(super) inserted_energy: f64,
    /// work of the moving walls on the particles, and its predicted share
    /// of the next step
    #[serde(default)]
    pub(super) wall_work: f64,
    #[serde(default)]
    pub(super) wall_work_next: f64,
    /// the walls' points at the last list build
    #[serde(default)]
    pub(super) wall_ref: Vec<D::Vector>,
    /// the time of the last list build (s)
    #[serde(default)]
    pub(super) list_time: f64,
    /// the servo walls as they are now (point, velocity, measured load),
    /// in wall order: their motion follows the loads, not a formula
    #[serde(default)]
    pub(super) servo_walls: Vec<crate::wall::Wall<D::Vector>>,
    pub(super) contact_count: usize,
    pub(super) worst_step: Worst,
    pub(super) interval_overlap: f64,
    pub(super) interval_rel: f64,
    pub(super) escapes: Vec<Escape<D::Vector>>,
    pub(super) suggested_dt: f64,
    /// the cell side resolved when the run started (2 R_max + skin of the
    /// particles then): later escapes change R_max, the grid must not
    pub(super) cell_size: Option<f64>,
}

impl<D: Dim> SimState<D> {
    /// Step number of the state.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The particles of the state.
    pub fn particles(&self) -> &Particles<D> {
        &self.particles
    }

    /// The contact history of the state.
    pub fn contacts(&self) -> &ContactStore<D::Vector> {
        &self.contacts
    }
}
