//! The energy ledger and the diagnostics of a state.

/// The energy ledger (J), SPEC §1, extended with rotation, friction and
/// rolling resistance.
///
/// Conserved quantity: [`Energies::total`]. The dissipated terms are the
/// work of the non-conservative forces along the particles' displacements
/// (translations and rotations), by the trapezoidal rule, less the change
/// of the energy stored in their springs.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Energies {
    /// Σ ½ m v² over mobile particles.
    pub kinetic: f64,
    /// Σ (−m g·x − q E·x) + user potentials, over mobile particles (x
    /// unwrapped through periodic faces).
    pub potential: f64,
    /// Σ k_r ξ^{β+1}/(β+1) over contacts.
    pub elastic: f64,
    /// Energy removed by the normal dashpots since the start.
    pub dissipated: f64,
    /// Σ ½ I ω² over mobile particles.
    pub rotational: f64,
    /// Energy of the tangential springs, Σ ½ k_t |s|².
    pub tangential: f64,
    /// Energy of the rolling and twisting springs.
    pub rolling: f64,
    /// Energy removed by friction (sliding and the tangential dashpot)
    /// since the start.
    pub friction: f64,
    /// Energy removed by rolling and twisting resistance since the start.
    pub rolling_dissipated: f64,
    /// Kinetic and potential energy of the particles removed (escaped)
    /// since the start: it left the system.
    pub removed: f64,
    /// Work done on the particles by the moving walls since the start
    /// (their contact forces along the walls' displacements): energy put
    /// in, so [`Energies::total`] subtracts it.
    #[serde(default)]
    pub wall_work: f64,
    /// Kinetic and potential energy of the particles inserted since the
    /// start: energy put in, so [`Energies::total`] subtracts it.
    #[serde(default)]
    pub inserted: f64,
}

impl Energies {
    /// Everything: conserved by the exact dynamics.
    pub fn total(&self) -> f64 {
        self.kinetic
            + self.potential
            + self.elastic
            + self.dissipated
            + self.rotational
            + self.tangential
            + self.rolling
            + self.friction
            + self.rolling_dissipated
            + self.removed
            - self.wall_work
            - self.inserted
    }

    /// All energy dissipated so far (normal dashpot, friction, rolling).
    pub fn all_dissipated(&self) -> f64 {
        self.dissipated + self.friction + self.rolling_dissipated
    }
}

/// One row of diagnostics (the CSV columns of `diagnostics.csv`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Step number.
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Energies.
    pub energies: Energies,
    /// Largest overlap ξ seen in any step since the previous sample (m).
    pub max_overlap: f64,
    /// Largest ξ / min(R1, R2) since the previous sample; against a wall or
    /// a frozen (wall) particle, ξ / R of the mobile particle.
    pub max_overlap_rel: f64,
    /// Contacts (pair and wall) at this step.
    pub contacts: usize,
    /// Mobile particles in the simulation.
    pub particles: usize,
    /// Mobile particles removed so far.
    pub escaped: usize,
}

/// The worst contact of a step.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct Worst {
    pub overlap: f64,
    pub rel: f64,
    /// slot of a particle in the worst (relative) contact, and its partner
    pub slot: usize,
    pub partner: Partner,
}

#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub(crate) enum Partner {
    #[default]
    None,
    Particle(usize),
    Wall(usize),
}

/// Sums over one tally block of the scatter pass.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Tally {
    pub elastic: f64,
    pub contacts: usize,
    pub worst: Worst,
    /// work of the dashpot forces along the step's displacement
    pub work_new: f64,
    /// work of the dashpot forces along the next step's displacement
    pub work_next: f64,
    /// tangential spring energy
    pub tangential: f64,
    /// rolling and twisting spring energy
    pub rolling: f64,
    /// work of the tangential forces and their torques, this step and next
    pub work_t_new: f64,
    pub work_t_next: f64,
    /// work of the rolling and twisting torques, this step and next
    pub work_r_new: f64,
    pub work_r_next: f64,
    /// work of the moving walls' contact forces along the walls'
    /// displacement, this step and next
    pub wall_new: f64,
    pub wall_next: f64,
}

impl Tally {
    /// Takes run `t` of a block into the block's sums when the ledger
    /// counts it ([`super::passes::Counted`]); `whole`: the run is the
    /// whole block (then the block's sums are `t`'s, bit for bit).
    #[inline(always)]
    pub fn take(&mut self, t: Tally, counted: bool, whole: bool) {
        if counted {
            if whole {
                *self = t;
            } else {
                self.merge(&t);
            }
        }
    }

    /// Adds `o`, a later block: ties in the worst overlap keep the earlier.
    pub fn merge(&mut self, o: &Tally) {
        self.elastic += o.elastic;
        self.contacts += o.contacts;
        self.work_new += o.work_new;
        self.work_next += o.work_next;
        self.tangential += o.tangential;
        self.rolling += o.rolling;
        self.work_t_new += o.work_t_new;
        self.work_t_next += o.work_t_next;
        self.work_r_new += o.work_r_new;
        self.work_r_next += o.work_r_next;
        self.wall_new += o.wall_new;
        self.wall_next += o.wall_next;
        self.worst.overlap = self.worst.overlap.max(o.worst.overlap);
        if o.worst.rel > self.worst.rel {
            self.worst.rel = o.worst.rel;
            self.worst.slot = o.worst.slot;
            self.worst.partner = o.worst.partner;
        }
    }
}
