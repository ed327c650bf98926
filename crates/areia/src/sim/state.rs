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
    pub(crate) particles: Particles<D>,
    pub(crate) pairs: Vec<Pair>,
    pub(crate) images: Vec<u8>,
    pub(crate) list_ref_pos: Vec<D::Vector>,
    pub(crate) list_builds: u64,
    /// contact history by particle ids
    pub(crate) contacts: ContactStore<D::Vector>,
    pub(crate) aux: super::Aux<D>,
    pub(crate) work_next: [f64; 3],
    pub(crate) work_generation: u64,
    pub(crate) started: bool,
    pub(crate) step: u64,
    pub(crate) time: f64,
    pub(crate) elastic: f64,
    pub(crate) springs: [f64; 2],
    pub(crate) dissipated: [f64; 3],
    pub(crate) removed: f64,
    /// particles placed by each inserter, and their energy
    #[serde(default)]
    pub(crate) inserted: Vec<u64>,
    #[serde(default)]
    pub(crate) inserted_energy: f64,
    /// work of the moving walls on the particles, and its predicted share
    /// of the next step
    #[serde(default)]
    pub(crate) wall_work: f64,
    #[serde(default)]
    pub(crate) wall_work_next: f64,
    /// the walls' points at the last list build
    #[serde(default)]
    pub(crate) wall_ref: Vec<D::Vector>,
    /// the time of the last list build (s)
    #[serde(default)]
    pub(crate) list_time: f64,
    /// the servo walls as they are now (point, velocity, measured load),
    /// in wall order: their motion follows the loads, not a formula
    #[serde(default)]
    pub(crate) servo_walls: Vec<crate::wall::Wall<D::Vector>>,
    pub(crate) contact_count: usize,
    pub(crate) worst_step: Worst,
    pub(crate) interval_overlap: f64,
    pub(crate) interval_rel: f64,
    pub(crate) escapes: Vec<Escape<D::Vector>>,
    pub(crate) suggested_dt: f64,
    /// the cell side resolved when the run started (2 R_max + skin of the
    /// particles then): later escapes change R_max, the grid must not
    pub(crate) cell_size: Option<f64>,
    /// written by a decomposed run ([`crate::domain`]): the particles in
    /// id order, `list_ref_pos` their positions at the last list build,
    /// no pair list (each subdomain rebuilds its own there), the ledger
    /// summed over the subdomains
    #[serde(default)]
    pub(crate) cut: bool,
}

/// The ledger's accumulators of a state, and the interval's largest
/// overlaps: what the subdomains of a decomposed run sum into a cut state.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct CutLedger {
    pub elastic: f64,
    pub springs: [f64; 2],
    pub dissipated: [f64; 3],
    pub removed: f64,
    pub wall_work: f64,
    pub wall_work_next: f64,
    pub work_next: [f64; 3],
    pub contact_count: usize,
    pub interval: [f64; 2],
    /// energy brought in by the inserted particles this subdomain owned
    pub inserted_energy: f64,
}

impl CutLedger {
    /// Adds another subdomain's (the largest overlaps: the larger).
    pub fn add(&mut self, o: &Self) {
        self.elastic += o.elastic;
        for k in 0..2 {
            self.springs[k] += o.springs[k];
        }
        for k in 0..3 {
            self.dissipated[k] += o.dissipated[k];
            self.work_next[k] += o.work_next[k];
        }
        self.removed += o.removed;
        self.wall_work += o.wall_work;
        self.wall_work_next += o.wall_work_next;
        self.contact_count += o.contact_count;
        self.inserted_energy += o.inserted_energy;
        for k in 0..2 {
            self.interval[k] = self.interval[k].max(o.interval[k]);
        }
    }
}

/// What a cut state is made of ([`SimState::cut`]).
pub(crate) struct CutParts<D: Dim> {
    pub particles: Particles<D>,
    pub ref_pos: Vec<D::Vector>,
    pub contacts: ContactStore<D::Vector>,
    pub ledger: CutLedger,
    pub escapes: Vec<Escape<D::Vector>>,
    /// the integrator's arrays that travel with the particles
    /// ([`super::Simulation::carried_aux`]), in the particles' order
    pub aux: super::Aux<D>,
    /// the particles each inserter placed (in the whole system)
    pub inserted: Vec<u64>,
    pub step: u64,
    pub time: f64,
    pub started: bool,
    pub list_builds: u64,
    pub list_time: f64,
    pub wall_ref: Vec<D::Vector>,
    /// the servo walls as they are now (the same on every subdomain)
    pub servo_walls: Vec<crate::wall::Wall<D::Vector>>,
    pub suggested_dt: f64,
    pub cell_size: Option<f64>,
}

impl<D: Dim> SimState<D> {
    /// The state of a decomposed system from its gathered parts.
    pub(crate) fn cut(c: CutParts<D>) -> Self {
        let l = c.ledger;
        Self {
            particles: c.particles,
            pairs: Vec::new(),
            images: Vec::new(),
            list_ref_pos: c.ref_pos,
            list_builds: c.list_builds,
            contacts: c.contacts,
            aux: c.aux,
            work_next: l.work_next,
            work_generation: 0,
            started: c.started,
            step: c.step,
            time: c.time,
            elastic: l.elastic,
            springs: l.springs,
            dissipated: l.dissipated,
            removed: l.removed,
            inserted: c.inserted,
            inserted_energy: l.inserted_energy,
            wall_work: l.wall_work,
            wall_work_next: l.wall_work_next,
            wall_ref: c.wall_ref,
            list_time: c.list_time,
            servo_walls: c.servo_walls,
            contact_count: l.contact_count,
            worst_step: Default::default(),
            interval_overlap: l.interval[0],
            interval_rel: l.interval[1],
            escapes: c.escapes,
            suggested_dt: c.suggested_dt,
            cell_size: c.cell_size,
            cut: true,
        }
    }

    /// The ledger's accumulators of the state.
    pub(crate) fn cut_ledger(&self) -> CutLedger {
        CutLedger {
            elastic: self.elastic,
            springs: self.springs,
            dissipated: self.dissipated,
            removed: self.removed,
            wall_work: self.wall_work,
            wall_work_next: self.wall_work_next,
            work_next: self.work_next,
            contact_count: self.contact_count,
            interval: [self.interval_overlap, self.interval_rel],
            inserted_energy: self.inserted_energy,
        }
    }

    /// True when a decomposed run wrote this state: it resumes on any
    /// number of processes (or on one, cut into one subdomain), not with
    /// [`crate::sim::Simulation::from_state`].
    pub fn is_cut(&self) -> bool {
        self.cut
    }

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
