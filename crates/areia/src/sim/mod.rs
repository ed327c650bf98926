//! The simulation: state, one time step, energy ledger and blow-up checks.
//!
//! One step, top to bottom: the advance pass (integrator first half, escape
//! and list tests, body forces) → finiteness check → removal of escaped
//! particles → pair-list rebuild if stale (particles wrapped through
//! periodic faces, contact history carried over by particle ids) → the
//! scatter pass (pair and wall forces and torques, integrator second half,
//! ledger work) → overlap check.
//!
//! Modules: [`params`] (what defines a run), [`state`] (errors, escapes,
//! checkpointed state), [`ledger`] (energies and diagnostics); the passes
//! are private: `passes` (advance, and the frictionless scatter pass the
//! report's smooth grains take) and `granular` (the scatter pass of the
//! general model: friction, rotation, rolling, materials, periodicity).

use crate::body::{BodyForce, BodyInput};
use crate::contact::store::{ContactStore, History};
use crate::contact::{LawKernel, LinearKernel, NormalLaw};
use crate::integrate::{self, Integrator};
use crate::math::{Angular, Dim, Vector};
use crate::neighbor::{CellGrid, Pair, Search};
use crate::pairlist::{PairList, moved_too_far};
use crate::particles::{FieldOp, ParticleInit, Particles, Permute, Retain};
use granular::HistArrays;
use passes::TALLY_BLOCK;
use rayon::prelude::*;

mod granular;
pub(crate) use granular::{WallParts, finish_wall_loads};
pub mod ledger;
pub mod params;
mod passes;
pub mod state;

pub use granular::{ContactForce, Touching, WallLoad, WallLoads};
pub use ledger::{Energies, Sample};
pub use params::{SearchKind, SimParams};
pub(crate) use state::{CutLedger, CutParts};
pub use state::{Escape, EscapeRoute, SetupError, SimState, StepError, StepReport};

use ledger::{Partner, Tally, Worst};

/// The simulation's own per-particle arrays, aligned with the particles'
/// slots: they are reordered and filtered with the particles through the
/// same [`FieldOp`] (`Aux::visit`).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Aux<D: Dim> {
    /// positions and velocities of the previous step (central difference)
    x_prev: Vec<D::Vector>,
    v_prev: Vec<D::Vector>,
    w_prev: Vec<D::Angular>,
    /// displacement and rotation over the last step (integrators other
    /// than velocity Verlet)
    disp: Vec<D::Vector>,
    dtheta: Vec<D::Angular>,
    /// scratch of the scatter passes, zero between passes
    #[serde(skip)]
    f_damp: Vec<D::Vector>,
    #[serde(skip)]
    f_tan: Vec<D::Vector>,
    #[serde(skip)]
    t_tan: Vec<D::Angular>,
}

impl<D: Dim> Default for Aux<D> {
    fn default() -> Self {
        Self {
            x_prev: Vec::new(),
            v_prev: Vec::new(),
            w_prev: Vec::new(),
            disp: Vec::new(),
            dtheta: Vec::new(),
            f_damp: Vec::new(),
            f_tan: Vec::new(),
            t_tan: Vec::new(),
        }
    }
}

impl<D: Dim> Aux<D> {
    fn visit(&mut self, op: &mut impl FieldOp) {
        op.apply(&mut self.x_prev);
        op.apply(&mut self.v_prev);
        op.apply(&mut self.w_prev);
        op.apply(&mut self.disp);
        op.apply(&mut self.dtheta);
        op.apply(&mut self.f_damp);
        op.apply(&mut self.f_tan);
        op.apply(&mut self.t_tan);
    }
}

/// Which scatter pass the current particles and laws take.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kernel {
    /// The report's smooth grains: one particle law, one wall law (against
    /// analytic walls and frozen particles), no periodic axis.
    Normal {
        particle: NormalLaw,
        wall: NormalLaw,
    },
    /// The general model.
    Granular,
}

/// True when the particles and walls use the report's two materials (0 for
/// mobile particles, 1 for frozen ones and walls): one of the conditions of
/// the frictionless pass.
pub(crate) fn legacy_materials<D: Dim>(params: &SimParams<D>, p: &Particles<D>) -> bool {
    params.laws.materials() == 2
        && (0..p.len()).all(|i| p.material[i] == u16::from(p.frozen[i]))
        && params.walls.iter().all(|w| w.material == 1)
}

/// What the first part of a step ([`Simulation::step_begin`]) leaves for
/// the rest of it.
pub(crate) struct HalfStep<V: Vector> {
    fresh: bool,
    work_old: [f64; 3],
    springs_old: [f64; 2],
    wall_old: f64,
    verlet: bool,
    /// the pair list is stale (this subdomain's particles)
    pub(crate) stale: bool,
    /// a particle may have escaped or entered an outlet
    flagged: bool,
    /// the histories by ids, gathered before the escapes were removed
    pub(crate) store: Option<ContactStore<V>>,
}

/// A DEM simulation in `D` dimensions.
pub struct Simulation<D: Dim> {
    /// The particles.
    pub particles: Particles<D>,
    params: SimParams<D>,
    search: Search<D>,
    /// the grid's cell side, fixed when the simulation is built
    cell_size: Option<f64>,
    list: PairList<D::Vector>,
    custom: Vec<Box<dyn BodyForce<D>>>,
    aux: Aux<D>,
    kernel: Kernel,
    /// the general pass takes every pair through its full contact record
    /// (tests compare it with the lean path, bit for bit)
    general_pass: bool,
    /// the scatter passes take their AVX2 copies where the CPU has them
    /// ([`crate::simd`]; tests compare the two, bit for bit)
    avx2_pass: bool,
    /// history of the listed pairs (granular kernel), by list slot
    hist: HistArrays<D::Vector>,
    /// scratch: the new pair histories of the parallel pass
    hist_next: HistArrays<D::Vector>,
    /// history of the wall candidates, by candidate slot
    wall_hist: HistArrays<D::Vector>,
    /// the law table compiled for the general pass, its shape, and
    /// whether every particle and wall has the same material pair law
    compiled: Vec<granular::Compiled>,
    shape: u8,
    uniform_law: bool,
    /// work of the current non-conservative forces along the next step's
    /// displacement (normal dashpot, tangential, rolling), predicted at the
    /// end of the scatter pass
    work_next: [f64; 3],
    /// particle generation at that prediction
    work_generation: u64,
    started: bool,
    step: u64,
    time: f64,
    elastic: f64,
    /// tangential and rolling spring energies
    springs: [f64; 2],
    /// dissipated by the normal dashpots, friction, rolling resistance
    dissipated: [f64; 3],
    /// energy of the particles removed
    removed: f64,
    /// particles placed by each inserter so far, and their energy (J)
    inserted: Vec<u64>,
    inserted_energy: f64,
    contact_count: usize,
    /// work of the moving walls on the particles since the start (J)
    wall_work: f64,
    /// this step's wall work, with the displacement of the step that led
    /// here and with the next one (trapezoid, as the dashpot work)
    wall_work_new: f64,
    wall_work_next: f64,
    /// the walls' points at the last list build
    wall_ref: Vec<D::Vector>,
    /// the time of the last list build (s): how far turning walls turned
    list_time: f64,
    /// per wall: its displacement over the step that led here and over
    /// the next step (zero for a wall at rest)
    wall_steps: Vec<(D::Vector, D::Vector)>,
    worst_step: Worst,
    interval_overlap: f64,
    interval_rel: f64,
    escapes: Vec<Escape<D::Vector>>,
    keep: Vec<bool>,
    suggested_dt: f64,
    /// the passes visit particles `0..active`: beyond the last mobile
    /// particle all are frozen (the cell sort puts them last), and they
    /// have neither own pairs nor a force
    active: usize,
    /// scratch: end-of-step velocities of the parallel scatter pass
    vel_next: Vec<D::Vector>,
    omega_next: Vec<D::Angular>,
    /// scratch: per tally block sums of the scatter pass
    tallies: Vec<Tally>,
    /// the materials condition of the pass choice, fixed for the whole
    /// system when this is one subdomain of it ([`crate::domain`]), so
    /// that every subdomain takes the pass the whole would
    legacy_pin: Option<bool>,
    /// the cell sort breaks ties by particle id, not by slot (the order a
    /// decomposed run reproduces: [`Simulation::new_by_id`])
    id_order: bool,
    /// a subdomain's own particles (by id): its ledger counts their
    /// energies, their walls and the pairs whose first particle is one of
    /// them, so that the subdomains' ledgers add up to the whole system's;
    /// `None`: every particle
    pub(crate) counted: Option<rustc_hash::FxHashSet<u64>>,
    /// `counted` by slot ([`passes::Counted`]), for the particles'
    /// generation it was made for
    counted_slots: CountedSlots,
}

/// [`Simulation::counted`] by slot: the mask and its cuts of
/// [`passes::Counted`], for one arrangement of the particles.
#[derive(Clone, Debug, Default)]
struct CountedSlots {
    generation: Option<u64>,
    mask: Vec<bool>,
    cuts: Vec<u32>,
}

impl CountedSlots {
    /// Made for the arrangement of `generation` (slots `id`) when it is
    /// not yet; empty when every particle counts.
    fn refresh(&mut self, generation: u64, id: &[u64], own: Option<&rustc_hash::FxHashSet<u64>>) {
        let Some(own) = own else {
            self.mask.clear();
            self.cuts.clear();
            return;
        };
        if self.generation == Some(generation) {
            return;
        }
        self.generation = Some(generation);
        self.mask.clear();
        self.mask.extend(id.iter().map(|i| own.contains(i)));
        self.cuts.clear();
        self.cuts.extend(
            (1..self.mask.len())
                .filter(|&i| self.mask[i] != self.mask[i - 1])
                .map(|i| i as u32),
        );
    }

    /// The passes' view.
    fn view(&self) -> passes::Counted<'_> {
        passes::Counted {
            mask: &self.mask,
            cuts: &self.cuts,
        }
    }
}

impl<D: Dim> Simulation<D> {
    /// Builds the simulation and evaluates the forces of the initial state.
    /// Mobile particles already outside the box or behind a wall are removed
    /// as escapes of step 0.
    pub fn new(params: SimParams<D>, particles: Particles<D>) -> Result<Self, SetupError> {
        Self::new_pinned(params, particles, None, false, None, 0.0)
    }

    /// [`Self::new`], with the list builds' cell sort breaking ties in a
    /// cell by particle id rather than by slot
    /// ([`crate::neighbor::CellGrid::spatial_order_with`]): a function of
    /// the positions and ids alone, which a run cut into subdomains
    /// ([`crate::domain`]) reproduces bit for bit. The physics is the same;
    /// the sums are ordered differently, so a chaotic run follows another
    /// realisation than [`Self::new`]'s after some thousands of steps.
    pub fn new_by_id(params: SimParams<D>, particles: Particles<D>) -> Result<Self, SetupError> {
        Self::new_pinned(params, particles, None, true, None, 0.0)
    }

    /// [`Self::new`] (or [`Self::new_by_id`]), with the materials
    /// condition of the pass choice given
    /// (`legacy`: see [`legacy_materials`]) rather than read off
    /// these particles: one subdomain of a decomposed system. The walls
    /// and bodies are placed, the escapes removed and the forces evaluated
    /// at `time` (s): 0 for a new system; for a subdomain of a resumed
    /// one, the time of its last list build, whose positions it is given
    /// ([`Self::continue_cut`]).
    pub(crate) fn new_pinned(
        params: SimParams<D>,
        particles: Particles<D>,
        legacy: Option<bool>,
        id_order: bool,
        counted: Option<rustc_hash::FxHashSet<u64>>,
        time: f64,
    ) -> Result<Self, SetupError> {
        Self::check_materials(&params, &particles)?;
        let (search, cell_size) = Self::make_search(&params, &particles, None)?;
        let mut sim = Self::assemble(params, particles, search, cell_size);
        sim.legacy_pin = legacy;
        sim.id_order = id_order;
        sim.counted = counted;
        sim.time = time;
        sim.move_walls(false);
        sim.move_bodies()
            .map_err(|e| SetupError::BadState(e.to_string()))?;
        sim.suggested_dt = sim.estimate_contact_time() / 50.0;
        sim.remove_escaped();
        sim.compute_forces();
        sim.measure_servos();
        Ok(sim)
    }

    fn assemble(
        params: SimParams<D>,
        particles: Particles<D>,
        search: Search<D>,
        cell_size: Option<f64>,
    ) -> Self {
        Self {
            particles,
            params,
            search,
            cell_size,
            list: PairList::new(),
            custom: Vec::new(),
            aux: Aux::default(),
            kernel: Kernel::Granular,
            general_pass: false,
            avx2_pass: true,
            hist: HistArrays::default(),
            hist_next: HistArrays::default(),
            wall_hist: HistArrays::default(),
            compiled: Vec::new(),
            shape: granular::SHAPE_ANY,
            uniform_law: false,
            work_next: [0.0; 3],
            work_generation: 0,
            started: false,
            step: 0,
            time: 0.0,
            elastic: 0.0,
            springs: [0.0; 2],
            dissipated: [0.0; 3],
            removed: 0.0,
            inserted: Vec::new(),
            inserted_energy: 0.0,
            contact_count: 0,
            wall_work: 0.0,
            wall_work_new: 0.0,
            wall_work_next: 0.0,
            wall_ref: Vec::new(),
            list_time: 0.0,
            wall_steps: Vec::new(),
            worst_step: Worst::default(),
            interval_overlap: 0.0,
            interval_rel: 0.0,
            escapes: Vec::new(),
            keep: Vec::new(),
            suggested_dt: f64::INFINITY,
            active: 0,
            vel_next: Vec::new(),
            omega_next: Vec::new(),
            tallies: Vec::new(),
            legacy_pin: None,
            id_order: false,
            counted: None,
            counted_slots: CountedSlots::default(),
        }
    }

    fn check_materials(params: &SimParams<D>, p: &Particles<D>) -> Result<(), SetupError> {
        let n = params.laws.materials();
        if let Some(i) = p.material.iter().position(|&m| m as usize >= n) {
            return Err(SetupError::BadMaterial {
                material: p.material[i],
                what: format!("particle id {}", p.id[i]),
                materials: n,
            });
        }
        if let Some(w) = params.walls.iter().position(|w| w.material as usize >= n) {
            return Err(SetupError::BadMaterial {
                material: params.walls[w].material,
                what: format!("wall {w}"),
                materials: n,
            });
        }
        Ok(())
    }

    /// The state, for a checkpoint.
    pub fn state(&self) -> SimState<D> {
        let mut contacts = self.stash_with(true);
        contacts.sort();
        SimState {
            particles: self.particles.clone(),
            pairs: self.list.pairs().to_vec(),
            images: self.list.images().to_vec(),
            list_ref_pos: self.list.ref_pos().to_vec(),
            list_builds: self.list.builds(),
            contacts,
            aux: self.aux.clone(),
            work_next: self.work_next,
            work_generation: self.work_generation,
            started: self.started,
            step: self.step,
            time: self.time,
            elastic: self.elastic,
            springs: self.springs,
            dissipated: self.dissipated,
            removed: self.removed,
            inserted: self.inserted.clone(),
            inserted_energy: self.inserted_energy,
            wall_work: self.wall_work,
            wall_work_next: self.wall_work_next,
            wall_ref: self.wall_ref.clone(),
            list_time: self.list_time,
            servo_walls: self.servo_walls(),
            contact_count: self.contact_count,
            worst_step: self.worst_step,
            interval_overlap: self.interval_overlap,
            interval_rel: self.interval_rel,
            escapes: self.escapes.clone(),
            suggested_dt: self.suggested_dt,
            cell_size: self.cell_size,
            cut: false,
        }
    }

    /// Why `s` cannot be continued with `params` (a length, index or slot
    /// out of place, a non-finite value, a material without a law, an
    /// invalid time step, box or skin), or `Ok`: what
    /// [`Simulation::from_state`] checks, without building anything.
    pub fn check_resumable(params: &SimParams<D>, s: &SimState<D>) -> Result<(), SetupError> {
        Self::check_state(params, s)?;
        Self::check_walls(params)?;
        Self::check_materials(params, &s.particles)?;
        if !(params.dt > 0.0 && params.dt.is_finite()) {
            return Err(SetupError::BadTimeStep(params.dt));
        }
        let (lo, hi) = (params.box_min, params.box_max);
        if !(lo.is_finite() && hi.is_finite() && (0..D::DIM).all(|k| lo.get(k) < hi.get(k))) {
            return Err(SetupError::BadBox);
        }
        if !(params.skin >= 0.0 && params.skin.is_finite()) {
            return Err(SetupError::BadSkin(params.skin));
        }
        Ok(())
    }

    /// The walls and outlets of `params` are simulable (a checkpoint's
    /// are input).
    fn check_walls(params: &SimParams<D>) -> Result<(), SetupError> {
        for (k, w) in params.walls.iter().enumerate() {
            w.check()
                .map_err(|why| SetupError::BadState(format!("wall {k}: {why}")))?;
            // a mesh's facets are consecutive and move as one
            if let Some(m) = w.mesh() {
                let prev = k.checked_sub(1).map(|j| &params.walls[j]);
                let same = prev.is_some_and(|p| p.mesh() == Some(m));
                let apart = params.walls[..k.saturating_sub(1)]
                    .iter()
                    .any(|v| v.mesh() == Some(m));
                let rigid = prev.is_none_or(|p| {
                    !same
                        || (p.point == w.point && p.motion == w.motion && p.velocity == w.velocity)
                });
                if (apart && !same) || !rigid {
                    return Err(SetupError::BadState(format!(
                        "wall {k}: a facet of mesh {m} apart from its other facets, or moving on its own"
                    )));
                }
            }
        }
        if params.walls.len() > crate::mesh::MAX_FACETS {
            return Err(SetupError::BadState(format!(
                "{} analytic walls: at most {} are allowed",
                params.walls.len(),
                crate::mesh::MAX_FACETS
            )));
        }
        for (k, i) in params.inserters.iter().enumerate() {
            i.check()
                .map_err(|why| SetupError::BadState(format!("inserter {k}: {why}")))?;
        }
        for (k, o) in params.outlets.iter().enumerate() {
            if !(o.min.is_finite() && o.max.is_finite()) {
                return Err(SetupError::BadState(format!(
                    "outlet {k} has a non-finite corner"
                )));
            }
        }
        Ok(())
    }

    /// Continues from a saved state with the same parameters; the forces
    /// are those stored with the particles, so the next [`Self::step`] is
    /// exactly the step the original run would have taken.
    pub fn from_state(mut params: SimParams<D>, mut s: SimState<D>) -> Result<Self, SetupError> {
        if s.cut {
            return Err(SetupError::BadState(
                "this state was written by a decomposed run (mpirun): resume it with `areia resume`, on any number of processes".into(),
            ));
        }
        s.particles.fill_missing();
        Self::check_state(&params, &s)?;
        Self::check_walls(&params)?;
        // the servo walls where the run left them
        Self::restore_servos(&mut params.walls, &s.servo_walls);
        Self::check_materials(&params, &s.particles)?;
        let (search, cell_size) = Self::make_search(&params, &s.particles, s.cell_size)?;
        // the wall candidates as the last build found them, so that a
        // mesh's candidates, and with them its contacts' hand-over of
        // springs, are the uninterrupted run's
        let built = Self::walls_at_build(&params.walls, &s.wall_ref, s.list_time);
        let mut list = PairList::new();
        list.restore(
            s.pairs,
            s.images,
            s.list_ref_pos,
            s.list_builds,
            &s.particles,
            crate::pairlist::Bounds {
                walls: &built,
                ..params.bounds()
            },
            params.skin,
        );
        let mut sim = Self::assemble(params, s.particles, search, cell_size);
        sim.list = list;
        sim.aux = s.aux;
        sim.work_next = s.work_next;
        sim.work_generation = s.work_generation;
        sim.started = s.started;
        sim.step = s.step;
        sim.time = s.time;
        sim.elastic = s.elastic;
        sim.springs = s.springs;
        sim.dissipated = s.dissipated;
        sim.removed = s.removed;
        sim.inserted = s.inserted;
        sim.inserted_energy = s.inserted_energy;
        sim.wall_work = s.wall_work;
        sim.wall_work_next = s.wall_work_next;
        sim.wall_ref = s.wall_ref;
        sim.list_time = s.list_time;
        sim.contact_count = s.contact_count;
        sim.worst_step = s.worst_step;
        sim.interval_overlap = s.interval_overlap;
        sim.interval_rel = s.interval_rel;
        sim.escapes = s.escapes;
        sim.suggested_dt = s.suggested_dt;
        sim.active = active_len(&sim.particles);
        sim.move_walls(false);
        sim.move_bodies()
            .map_err(|e| SetupError::BadState(e.to_string()))?;
        sim.kernel = sim.choose_kernel();
        sim.compile_laws();
        sim.unstash(&s.contacts);
        Ok(sim)
    }

    /// Refuses a state whose servo walls are not the parameters' (their
    /// count, normals and settings) or lie outside the box.
    pub(crate) fn check_servos(params: &SimParams<D>, s: &SimState<D>) -> Result<(), SetupError> {
        let bad = |m: String| Err(SetupError::BadState(m));
        let servos: Vec<_> = params.walls.iter().filter(|w| w.servo.is_some()).collect();
        if s.servo_walls.len() != servos.len() {
            return bad(format!(
                "the state holds {} servo walls, the parameters {}",
                s.servo_walls.len(),
                servos.len()
            ));
        }
        for (k, (w, p)) in s.servo_walls.iter().zip(servos).enumerate() {
            let inside = w.point.within(params.box_min, params.box_max);
            if let Err(why) = w.check() {
                return bad(format!("servo wall {k}: {why}"));
            }
            if w.servo.is_none() || w.normal != p.normal || !inside {
                return bad(format!(
                    "servo wall {k} is not the parameters' wall, or lies outside the box"
                ));
            }
        }
        Ok(())
    }

    /// Gives the servo walls of `walls` the states `now` (a saved state's:
    /// point, velocity and servo, in wall order).
    fn restore_servos(
        walls: &mut [crate::wall::Wall<D::Vector>],
        now: &[crate::wall::Wall<D::Vector>],
    ) {
        let servos = walls.iter_mut().filter(|w| w.servo.is_some());
        for (w, now) in servos.zip(now) {
            w.point = now.point;
            w.velocity = now.velocity;
            w.servo = now.servo;
        }
    }

    /// The servo walls as they are now, in wall order (what a state
    /// holds of them).
    pub(crate) fn servo_walls(&self) -> Vec<crate::wall::Wall<D::Vector>> {
        let walls = self.params.walls.iter();
        walls.filter(|w| w.servo.is_some()).copied().collect()
    }

    /// The walls `walls` where the last list build of a saved state
    /// found them: a turning wall as the time of the build (`list_time`)
    /// places it, a translating one at its point then (`wall_ref`), the
    /// others as they are.
    fn walls_at_build(
        walls: &[crate::wall::Wall<D::Vector>],
        wall_ref: &[D::Vector],
        list_time: f64,
    ) -> Vec<crate::wall::Wall<D::Vector>> {
        walls
            .iter()
            .enumerate()
            .map(|(k, w)| match (w.turn, wall_ref.get(k)) {
                (Some(_), _) => w.at_time(list_time),
                (None, Some(&p)) if w.translates() => crate::wall::Wall { point: p, ..*w },
                _ => *w,
            })
            .collect()
    }

    /// Refuses a state that cannot belong to these parameters: every
    /// length, index and slot checked (a checkpoint is input).
    fn check_state(params: &SimParams<D>, s: &SimState<D>) -> Result<(), SetupError> {
        let bad = |m: String| Err(SetupError::BadState(m));
        Self::check_servos(params, s)?;
        let p = &s.particles;
        let n = p.len();
        if let Some(why) = p.inconsistency() {
            return bad(why);
        }
        for (k, b) in params.bodies.iter().enumerate() {
            if let Err(why) = b.check() {
                return bad(format!("rigid body {k}: {why}"));
            }
        }
        let nb = params.bodies.len();
        if let Some(i) = (0..n).find(|&i| {
            p.body
                .get(i)
                .is_some_and(|&b| b != crate::rigid::NO_BODY && b as usize >= nb)
                || p.anchor.get(i).is_some_and(|a| !a.is_finite())
        }) {
            return bad(format!(
                "particle id {} moves with a rigid body the parameters lack ({nb} bodies), or has a non-finite anchor",
                p.id[i]
            ));
        }
        if s.list_ref_pos.len() != n {
            return bad(format!(
                "the pair list has {} reference positions for {n} particles",
                s.list_ref_pos.len()
            ));
        }
        if !(s.images.is_empty() || s.images.len() == s.pairs.len()) {
            return bad("pair images do not match the pairs".into());
        }
        if s.images.iter().any(|&c| c > 26) {
            return bad("a pair image code beyond 26".into());
        }
        let mut last = None;
        for &[i, j] in &s.pairs {
            if i >= j || j as usize >= n || last.is_some_and(|l| l >= [i, j]) {
                return bad(format!("pair [{i}, {j}] of {n} particles, or out of order"));
            }
            last = Some([i, j]);
        }
        let aux = &s.aux;
        for (name, len) in [
            ("x_prev", aux.x_prev.len()),
            ("v_prev", aux.v_prev.len()),
            ("w_prev", aux.w_prev.len()),
            ("disp", aux.disp.len()),
            ("dtheta", aux.dtheta.len()),
        ] {
            if len != 0 && len != n {
                return bad(format!("{name} has {len} entries for {n} particles"));
            }
        }
        if let Some(why) = s.contacts.inconsistency(&p.id, params.walls.len()) {
            return bad(why);
        }
        let finite = p.pos.iter().all(|x| x.is_finite())
            && p.vel.iter().all(|x| x.is_finite())
            && p.omega.iter().all(|x| x.is_finite())
            && p.radius.iter().all(|r| *r > 0.0 && r.is_finite())
            && p.mass
                .iter()
                .all(|m| *m > 0.0 && m.is_finite() || *m == 0.0);
        if !finite {
            return bad("a non-finite position, velocity, radius or mass".into());
        }
        if !(s.time.is_finite() && s.suggested_dt > 0.0) {
            return bad("time or suggested time step".into());
        }
        // the last list build happened before now (the turning walls'
        // rebuild test measures the turn since then)
        if !(s.list_time.is_finite() && s.list_time <= s.time) {
            return bad(format!(
                "list build time {} (the state's time is {})",
                s.list_time, s.time
            ));
        }
        if let Some(c) = s.cell_size
            && !(c > 0.0 && c.is_finite())
        {
            return bad(format!("cell size {c}"));
        }
        Ok(())
    }

    /// The contact search and its grid's cell side: `resolved` when
    /// continuing a state (the side chosen when the run started, whatever
    /// particles have left since), else the requested side or 2 R_max + skin.
    fn make_search(
        params: &SimParams<D>,
        particles: &Particles<D>,
        resolved: Option<f64>,
    ) -> Result<(Search<D>, Option<f64>), SetupError> {
        if !(params.dt > 0.0 && params.dt.is_finite()) {
            return Err(SetupError::BadTimeStep(params.dt));
        }
        let (lo, hi) = (params.box_min, params.box_max);
        if !(lo.is_finite() && hi.is_finite() && (0..D::DIM).all(|k| lo.get(k) < hi.get(k))) {
            return Err(SetupError::BadBox);
        }
        if !(params.skin >= 0.0 && params.skin.is_finite()) {
            return Err(SetupError::BadSkin(params.skin));
        }
        // particles inserted later must fit the grid too
        let two_r = 2.0 * largest_radius(params, particles) + params.skin;
        let search = match params.search {
            SearchKind::BruteForce => (Search::BruteForce, None),
            SearchKind::CellGrid { cell_size } => {
                let cell = resolved
                    .or(cell_size)
                    .unwrap_or(two_r.max(f64::MIN_POSITIVE));
                if cell < two_r {
                    return Err(SetupError::CellTooSmall { cell, two_r });
                }
                let cell = if cell > 0.0 {
                    cell
                } else {
                    // no particles: any cell size will do
                    (params.box_max - params.box_min).length()
                };
                let grid =
                    CellGrid::with_periodic(params.box_min, params.box_max, cell, params.periodic)?;
                (Search::CellGrid(Box::new(grid)), Some(cell))
            }
        };
        Ok(search)
    }

    /// Adds a user-defined body force. The forces and energies of the
    /// current state are evaluated again with it ([`Self::refresh`]), so the
    /// next step already feels it and the ledger counts its potential.
    pub fn add_body_force(&mut self, f: Box<dyn BodyForce<D>>) {
        self.custom.push(f);
        self.refresh();
    }

    /// Re-evaluates forces and energies of the current state (after the
    /// state or the body forces were changed through the API). The contact
    /// histories are not advanced.
    pub fn refresh(&mut self) {
        self.compute_forces();
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams<D> {
        &self.params
    }

    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Every escape so far, in order.
    pub fn escapes(&self) -> &[Escape<D::Vector>] {
        &self.escapes
    }

    /// The candidate pairs of the Verlet list (slots, `i < j`): every
    /// touching pair is among them, not every listed pair touches.
    pub fn pairs(&self) -> impl Iterator<Item = Pair> + '_ {
        self.list.pairs().iter().copied()
    }

    /// The contact history of every contact that has one, keyed by
    /// particle ids (as in a checkpoint).
    pub fn contact_history(&self) -> ContactStore<D::Vector> {
        let mut s = self.stash_with(true);
        s.sort();
        s
    }

    /// How many times the pair list has been built.
    pub fn list_builds(&self) -> u64 {
        self.list.builds()
    }

    /// True when the general contact model (friction, rotation, materials,
    /// periodic axes) is in use; false for the report's smooth grains.
    pub fn is_granular(&self) -> bool {
        self.kernel == Kernel::Granular
    }

    /// Suggested time step t_c / 50 (s), from [`Self::estimate_contact_time`].
    pub fn suggested_dt(&self) -> f64 {
        self.suggested_dt
    }

    /// Shortest contact duration expected (s): see [`estimate_contact_time`].
    pub fn estimate_contact_time(&self) -> f64 {
        estimate_contact_time(&self.params, &self.particles)
    }

    /// The diagnostics of the current state; the overlap maxima cover every
    /// step since the previous call (or the start), and are reset.
    pub fn sample(&mut self) -> Sample {
        let s = self.peek_sample();
        self.interval_overlap = self.worst_step.overlap;
        self.interval_rel = self.worst_step.rel;
        s
    }

    /// The force and torque each wall receives at the current state: the
    /// analytic walls in order, then the walls of frozen particles by their
    /// index ([`Particles::wall`]). Each contact force is evaluated from the
    /// state (the end-of-step velocities, the springs as the step left
    /// them); torques are about the plane's point or the frozen wall's
    /// centroid.
    pub fn wall_loads(&self) -> WallLoads<D::Vector> {
        self.with_contact_state(|st| granular::wall_loads(st, &self.particles.wall))
    }

    /// The sums [`Self::wall_loads`] is made of, over the contacts and
    /// frozen particles the ledger counts (a subdomain's own: its parts
    /// and the other subdomains' add up to the whole system's).
    pub(crate) fn wall_load_parts(&self) -> granular::WallParts {
        let id = &self.particles.id;
        self.with_contact_state(|st| {
            granular::wall_load_parts(st, &self.particles.wall, |i| self.counts(id[i]))
        })
    }

    /// The force and torque each moving rigid body of frozen particles
    /// receives at the current state (by body index, every body listed),
    /// as [`Self::wall_loads`] evaluates them; torques about the body's
    /// axis point now (`c₀ + s(t)`: the motor's torque of a turning body).
    pub fn body_loads(&self) -> Vec<(u32, WallLoad<D::Vector>)> {
        if self.params.bodies.is_empty() {
            return Vec::new();
        }
        self.finish_body_loads(&self.body_load_parts())
    }

    /// The exact sums [`Self::body_loads`] is made of, over this
    /// subdomain's own contacts and body particles (all undivided): the
    /// bodies' loads with torques about the origin.
    pub(crate) fn body_load_parts(&self) -> granular::WallParts {
        let id = &self.particles.id;
        self.with_contact_state(|st| {
            granular::wall_load_parts(st, &self.particles.body, |i| self.counts(id[i]))
        })
    }

    /// [`Self::body_loads`] from its parts (of every subdomain, merged):
    /// each body listed that has particles, its torque about its axis
    /// point `a` now, `T_a = T_0 − a × F`.
    pub(crate) fn finish_body_loads(
        &self,
        parts: &granular::WallParts,
    ) -> Vec<(u32, WallLoad<D::Vector>)> {
        let zero = WallLoad {
            force: D::Vector::ZERO,
            torque: D::Angular::ZERO,
            contacts: 0,
        };
        let bodies = parts.centroids::<D::Vector>();
        let out = bodies.into_iter().map(|(b, _)| {
            let mut l = parts.group(b).unwrap_or(zero);
            let axis = self.params.bodies[b as usize].axis_at(self.time);
            l.torque -= axis.cross(l.force);
            (b, l)
        });
        out.collect()
    }

    /// Every touching contact at the current state, evaluated as
    /// [`Self::wall_loads`] evaluates them: the analytic walls' first, then
    /// the particle pairs in list order. Slots, not ids: see
    /// [`Particles::id`].
    pub fn contacts(&self) -> Vec<ContactForce<D::Vector>> {
        self.with_contact_state(granular::contacts)
    }

    /// Calls `f` with the state contacts are evaluated from.
    fn with_contact_state<T>(
        &self,
        f: impl FnOnce(&granular::ContactState<'_, D::Vector>) -> T,
    ) -> T {
        let p = &self.particles;
        let compiled: Vec<granular::Compiled>;
        let laws = if self.compiled.len() == self.params.laws.laws().len() {
            &self.compiled[..]
        } else {
            compiled = self
                .params
                .laws
                .laws()
                .iter()
                .map(granular::Compiled::new)
                .collect();
            &compiled[..]
        };
        f(&granular::ContactState {
            pos: &p.pos,
            vel: &p.vel,
            omega: &p.omega,
            radius: &p.radius,
            mass: &p.mass,
            inv_mass: &p.inv_mass,
            material: &p.material,
            list: &self.list,
            hist: &self.hist,
            wall_hist: &self.wall_hist,
            laws,
            materials: self.params.laws.materials(),
            walls: &self.params.walls,
            shifts: self.params.periodicity().shifts(),
        })
    }

    /// The diagnostics of the current state without resetting the interval
    /// maxima.
    pub fn peek_sample(&self) -> Sample {
        Sample {
            step: self.step,
            time: self.time,
            energies: self.energies(),
            max_overlap: self.interval_overlap,
            max_overlap_rel: self.interval_rel,
            contacts: self.contact_count,
            particles: self.particles.mobile_count(),
            escaped: self.escapes.len(),
        }
    }

    /// Kinetic (translational and rotational) and potential energy of the
    /// mobile particle in slot `i`, with velocity `v` (J).
    fn particle_energy(&self, i: usize, v: D::Vector) -> (f64, f64, f64) {
        let p = &self.particles;
        let (g, e) = (self.params.fields.gravity, self.params.fields.electric);
        let kinetic = 0.5 * p.mass[i] * v.length_squared();
        let w = p.omega[i];
        let rotational = if p.inv_inertia[i] > 0.0 {
            0.5 * w.dot(w) / p.inv_inertia[i]
        } else {
            0.0
        };
        let x = p.pos[i] + p.unwrap[i];
        let mut potential = -(p.mass[i] * g.dot(x) + p.charge[i] * e.dot(x));
        if !self.custom.is_empty() {
            let input = self.body_input(i);
            potential += self.custom.iter().map(|f| f.potential(&input)).sum::<f64>();
        }
        (kinetic, rotational, potential)
    }

    /// True when the ledger counts particle `id` (every particle, but in
    /// a subdomain its own only).
    fn counts(&self, id: u64) -> bool {
        self.counted.as_ref().is_none_or(|c| c.contains(&id))
    }

    /// The energy ledger of the current state.
    pub fn energies(&self) -> Energies {
        let p = &self.particles;
        let (g, e) = (self.params.fields.gravity, self.params.fields.electric);
        let mut kinetic = 0.0;
        let mut potential = 0.0;
        let mut rotational = 0.0;
        let rot = self.kernel == Kernel::Granular || p.omega.iter().any(|w| *w != D::Angular::ZERO);
        for i in 0..p.len() {
            if p.frozen[i] || !self.counts(p.id[i]) {
                continue;
            }
            if rot || !self.custom.is_empty() {
                let (k, r, u) = self.particle_energy(i, p.vel[i]);
                kinetic += k;
                rotational += r;
                potential += u;
            } else {
                // the report's ledger, summed as it always was
                kinetic += 0.5 * p.mass[i] * p.vel[i].length_squared();
                let x = p.pos[i] + p.unwrap[i];
                potential -= p.mass[i] * g.dot(x) + p.charge[i] * e.dot(x);
            }
        }
        Energies {
            kinetic,
            potential,
            elastic: self.elastic,
            dissipated: self.dissipated[0],
            rotational,
            tangential: self.springs[0],
            rolling: self.springs[1],
            friction: self.dissipated[1],
            rolling_dissipated: self.dissipated[2],
            removed: self.removed,
            wall_work: self.wall_work,
            inserted: self.inserted_energy,
        }
    }

    fn body_input(&self, i: usize) -> BodyInput<D::Vector> {
        let p = &self.particles;
        BodyInput {
            id: p.id[i],
            pos: p.pos[i],
            vel: p.vel[i],
            mass: p.mass[i],
            charge: p.charge[i],
            time: self.time,
        }
    }

    /// Advances by one time step.
    pub fn step(&mut self) -> Result<StepReport, StepError> {
        let mut half = self.step_begin()?;
        let stale = half.stale;
        let escaped = self.step_escapes(&mut half, stale);
        let rebuild = stale || escaped > 0;
        let store = half.store.take();
        self.step_end(half, rebuild, store.as_ref(), escaped)
    }

    /// The first part of a step: the integrator's first half and the
    /// advance pass (particles moved, forces reset to the body forces), and
    /// whether the pair list is stale. A decomposed run
    /// ([`crate::domain`]) combines the staleness of every subdomain before
    /// [`Self::step_escapes`], so that all rebuild at the steps the whole
    /// system would.
    pub(crate) fn step_begin(&mut self) -> Result<HalfStep<D::Vector>, StepError> {
        let dt = self.params.dt;
        let integrator = self.params.integrator;
        // velocity Verlet moves the particles inside the advance pass, and
        // its displacement is v_half Δt, known there: it needs no array
        let vv = integrator == Integrator::VelocityVerlet;
        let rot = self.kernel == Kernel::Granular;
        let n = self.particles.len();
        // particles added or removed through the API since the last force
        // evaluation: the predicted work does not apply, the ledger skips it
        let fresh = self.work_generation != self.particles.generation();
        let work_old = self.work_next;
        let springs_old = self.springs;
        self.resize_aux(n, vv, rot);
        let p = &mut self.particles;
        let aux = &mut self.aux;
        if integrator == Integrator::CentralDifference && !self.started {
            // start-up: one velocity-Verlet step, remembering the state
            aux.x_prev.clone_from(&p.pos);
            aux.v_prev.clone_from(&p.vel);
            if rot {
                aux.w_prev.clone_from(&p.omega);
            }
        }
        let verlet = vv || (integrator == Integrator::CentralDifference && !self.started);
        self.started = true;
        let disp = &mut aux.disp;
        let mut finite = if vv {
            true
        } else if verlet {
            integrate::verlet_first_half(&mut p.pos, &mut p.vel, disp, &p.force, &p.inv_mass, dt)
        } else if integrator == Integrator::Euler {
            integrate::euler_step(&mut p.pos, &mut p.vel, disp, &p.force, &p.inv_mass, dt)
        } else {
            integrate::central_difference_step(
                &mut p.pos,
                &mut p.vel,
                &mut aux.x_prev,
                &mut aux.v_prev,
                disp,
                &p.force,
                &p.inv_mass,
                dt,
            )
        };
        // velocity Verlet's rotational half-kick of the particles the
        // advance pass visits happens there, in its ranges: one sweep of
        // the arrays less. Not with rigid bodies, whose particles' ω are set
        // after this point (`move_bodies`), nor where particles were added
        // since the list build (the advance pass then visits them all)
        let unchanged = !self
            .list
            .changed(&self.particles.pos, self.particles.generation());
        let fuse = vv && rot && unchanged && self.params.bodies.is_empty();
        // the advance pass's kick writes no rotation increment: velocity
        // Verlet keeps none (`resize_aux`)
        debug_assert!(!fuse || self.aux.dtheta.is_empty());
        if rot {
            let from = if fuse { self.active } else { 0 };
            finite &= self.rotate_first(integrator, verlet, from);
        }
        self.step += 1;
        self.time = self.step as f64 * dt;
        self.move_walls(true);
        if !self.params.bodies.is_empty() {
            self.move_bodies()?;
        }
        let wall_old = self.wall_work_next;
        let advanced = self.advance(vv, unchanged, fuse);
        finite &= !advanced.spin_nonfinite;
        // the advance pass flags a non-finite position as an escape
        if advanced.escaped && vv {
            finite &= self.particles.pos.iter().all(|x| x.is_finite());
        }
        if !finite {
            return Err(self.non_finite());
        }
        let generation = self.particles.generation();
        let stale = self.list.changed(&self.particles.pos, generation)
            || moved_too_far(advanced.max_sq, self.params.skin)
            || self.walls_moved_too_far(advanced.max_sq)
            || self.bodies_moved_too_far(advanced.max_sq);
        // outlets: one pass over the particles when there are any
        let discharging = !self.params.outlets.is_empty() && self.any_in_outlet();
        Ok(HalfStep {
            fresh,
            work_old,
            springs_old,
            wall_old,
            verlet,
            stale,
            flagged: advanced.escaped || discharging,
            store: None,
        })
    }

    /// The escapes of a step begun with [`Self::step_begin`]: when a
    /// particle was flagged or the list is `stale` (every particle is then
    /// tested), the histories are gathered by ids (`half.store`) before
    /// slots move, and the escaped particles are removed. Returns how many.
    pub(crate) fn step_escapes(&mut self, half: &mut HalfStep<D::Vector>, stale: bool) -> usize {
        // the advance pass tests only each particle's candidate walls: a
        // particle can cross another one only by moving farther than the
        // skin allows, which makes the list stale, and then all are tested
        if half.flagged || stale {
            // the histories by id, before slots move
            half.store = Some(self.stash());
            self.remove_escaped()
        } else {
            0
        }
    }

    /// The rest of a step: the list rebuilt when `rebuild` (with the
    /// histories of `store`, by ids), the scatter pass (forces, the
    /// integrator's closing half), the ledger, the overlap check, insertion
    /// and the servos' loads.
    pub(crate) fn step_end(
        &mut self,
        half: HalfStep<D::Vector>,
        rebuild: bool,
        store: Option<&ContactStore<D::Vector>>,
        escaped: usize,
    ) -> Result<StepReport, StepError> {
        let dt = self.params.dt;
        if rebuild {
            self.rebuild_list(store);
        }
        // velocity Verlet's closing half-kick happens inside the scatter pass
        let work_new = self.scatter(half.verlet.then_some(0.5 * dt), true);
        let (work_old, springs_old) = (half.work_old, half.springs_old);
        if !half.fresh {
            self.wall_work += 0.5 * (half.wall_old + self.wall_work_new);
            self.dissipated[0] -= 0.5 * (work_old[0] + work_new[0]);
            self.dissipated[1] -=
                0.5 * (work_old[1] + work_new[1]) + (self.springs[0] - springs_old[0]);
            self.dissipated[2] -=
                0.5 * (work_old[2] + work_new[2]) + (self.springs[1] - springs_old[1]);
        }
        let w = self.worst_step;
        self.interval_overlap = self.interval_overlap.max(w.overlap);
        self.interval_rel = self.interval_rel.max(w.rel);
        if w.rel > self.params.overlap_limit || !w.rel.is_finite() {
            let p = &self.particles;
            let other = match w.partner {
                Partner::Particle(j) => format!("particle id {}", p.id[j]),
                Partner::Wall(k) => format!("wall {k}"),
                Partner::None => "nothing".into(),
            };
            return Err(StepError::RunawayOverlap {
                step: self.step,
                time: self.time,
                id: p.id.get(w.slot).copied().unwrap_or(0),
                other,
                rel: w.rel,
                limit: self.params.overlap_limit,
                suggested_dt: self.advice_dt(),
            });
        }
        // a subdomain's insertion events are its rank's (collective)
        if !self.params.inserters.is_empty() && self.counted.is_none() {
            self.insert_due();
        }
        self.measure_servos();
        Ok(StepReport { escaped })
    }

    /// Each servo wall's load at the current state (the sum over its
    /// contacts of the force on the particle along the wall's inward
    /// normal), for the next step's velocity ([`crate::wall::Servo`]).
    /// A subdomain's are its rank's, which adds up every subdomain's
    /// ([`crate::domain::Rank`], collectively).
    fn measure_servos(&mut self) {
        if !self.has_servos() || self.counted.is_some() {
            return;
        }
        let loads: Vec<f64> = self.servo_load_sums().iter().map(|s| s.value()).collect();
        self.set_servo_loads(&loads);
    }

    /// True when a wall is a servo.
    pub(crate) fn has_servos(&self) -> bool {
        self.params.walls.iter().any(|w| w.servo.is_some())
    }

    /// Each servo wall's load (in wall order) over this subdomain's own
    /// contacts (all of them undivided), as exact sums
    /// ([`Self::measure_servos`]).
    pub(crate) fn servo_load_sums(&self) -> Vec<bitrep::SumF64> {
        let id = &self.particles.id;
        let servo = self.servo_indices();
        self.with_contact_state(|st| {
            granular::wall_normal_loads(st, |i| self.counts(id[i]), &servo)
        })
    }

    /// The indices of the servo walls in [`SimParams::walls`], in order.
    fn servo_indices(&self) -> Vec<usize> {
        let walls = self.params.walls.iter().enumerate();
        walls
            .filter(|(_, w)| w.servo.is_some())
            .map(|(k, _)| k)
            .collect()
    }

    /// Gives each servo wall its measured load (`loads`, per servo wall in
    /// wall order) and a pressure's target for the walls' current area.
    pub(crate) fn set_servo_loads(&mut self, loads: &[f64]) {
        let (lo, hi) = (self.params.box_min, self.params.box_max);
        for (k, &load) in self.servo_indices().into_iter().zip(loads) {
            let walls = &self.params.walls;
            // a pressure's target follows the walls' current area
            let target = walls[k].servo.and_then(|s| {
                let axis = crate::wall::normal_axis(walls[k].normal)?;
                Some(s.pressure? * crate::wall::servo_area(walls, axis, lo, hi))
            });
            if let Some(s) = &mut self.params.walls[k].servo {
                s.load = load;
                if let Some(t) = target {
                    s.target = t;
                }
            }
        }
    }

    /// The particles inserted so far by each inserter, in the order of
    /// [`SimParams::inserters`].
    pub fn inserted(&self) -> Vec<u64> {
        (0..self.params.inserters.len())
            .map(|k| self.inserted.get(k).copied().unwrap_or(0))
            .collect()
    }

    /// Runs the insertion events due at this step: each inserter places
    /// what brings it to its target, clear of every particle, wall and
    /// other new particle; the forces of the new state are then evaluated
    /// (the list is rebuilt for the new particles), so the next step is an
    /// ordinary one and the ledger's predicted work holds. (A subdomain's
    /// events are its [`crate::domain::Rank`]'s, which sees every
    /// subdomain's particles: the same pieces, collectively.)
    fn insert_due(&mut self) {
        let mut added = 0;
        for k in 0..self.params.inserters.len() {
            let need = self.insertion_need(k);
            if need == 0 {
                continue;
            }
            let near = self.near_inserter(k);
            let new = self.place_inserted(k, need, &near);
            added += self.add_inserted(k, new, |_| true);
        }
        if added > 0 {
            self.grow_aux();
            self.compute_forces();
        }
    }

    /// How many particles inserter `k` places at this step: none unless
    /// an event of it is due, else what brings it to its target.
    pub(crate) fn insertion_need(&mut self, k: usize) -> u64 {
        self.inserted.resize(self.params.inserters.len(), 0);
        let ins = &self.params.inserters[k];
        if self.step % ins.every != 0 {
            return 0;
        }
        ins.target(self.time).saturating_sub(self.inserted[k])
    }

    /// The particles `(x, r)` this simulation counts (in a subdomain, its
    /// own) that may reach into the region of inserter `k`, with their
    /// periodic images: a grain just across a periodic face is a neighbour
    /// too. A superset of those that can touch a new particle: what lies
    /// farther never refuses one, so subdomains that each give theirs
    /// together give what the undivided system places.
    pub(crate) fn near_inserter(&self, k: usize) -> Vec<(D::Vector, f64)> {
        let ins = &self.params.inserters[k];
        let p = &self.particles;
        let reach = ins.max_radius() + p.max_radius();
        let (mut lo, mut hi) = (ins.min, ins.max);
        for a in 0..D::DIM {
            lo.set(a, lo.get(a) - reach);
            hi.set(a, hi.get(a) + reach);
        }
        let lengths = self.params.periodicity().lengths;
        let mut shifts = vec![D::Vector::ZERO];
        for a in 0..D::DIM {
            let l = lengths.get(a);
            if l > 0.0 {
                let mut more = Vec::new();
                for s in &shifts {
                    for sign in [-1.0, 1.0] {
                        let mut t = *s;
                        t.set(a, sign * l);
                        more.push(t);
                    }
                }
                shifts.extend(more);
            }
        }
        (0..p.len())
            .filter(|&i| self.counts(p.id[i]))
            .flat_map(|i| shifts.iter().map(move |&t| (p.pos[i] + t, p.radius[i])))
            .filter(|&(x, _)| x.within(lo, hi))
            .collect()
    }

    /// The particles inserter `k` places at this step (up to `need`),
    /// clear of `near` ([`Self::near_inserter`]'s, of every subdomain),
    /// of the walls and of each other ([`crate::insert::Inserter::place`]).
    pub(crate) fn place_inserted(
        &self,
        k: usize,
        need: u64,
        near: &[(D::Vector, f64)],
    ) -> Vec<ParticleInit<D::Vector>> {
        let walls = &self.params.walls;
        let clear = |x: D::Vector, r: f64| walls.iter().all(|w| w.distance(x) >= r);
        self.params.inserters[k].place(k, self.step, need, near, &clear)
    }

    /// Adds the particles `new` of inserter `k` with the next ids, those
    /// at positions `keep` accepts into this simulation (every one, or a
    /// subdomain's own: the others' ids are taken all the same, and the
    /// ledger counts the energy of those kept). Returns how many it kept.
    pub(crate) fn add_inserted(
        &mut self,
        k: usize,
        new: Vec<ParticleInit<D::Vector>>,
        keep: impl Fn(D::Vector) -> bool,
    ) -> usize {
        let mut kept = 0;
        for init in new {
            self.inserted[k] += 1;
            if !keep(init.pos) {
                let next = self.particles.next_id() + 1;
                self.particles.reserve_ids(next);
                continue;
            }
            let id = self.particles.push(init);
            if let Some(own) = &mut self.counted {
                own.insert(id);
            }
            let i = self.particles.len() - 1;
            let (kin, rot, pot) = self.particle_energy(i, self.particles.vel[i]);
            self.inserted_energy += kin + rot + pot;
            kept += 1;
        }
        kept
    }

    /// Extends the integrator's per-particle arrays that are in use to
    /// particles appended since they were sized: zero for the work and
    /// displacement arrays; the central difference's previous step as a
    /// uniform motion (`x − v Δt`, `v`, `ω`).
    fn grow_aux(&mut self) {
        let p = &self.particles;
        let n = p.len();
        let dt = self.params.dt;
        let a = &mut self.aux;
        // only the arrays in use (non-empty) are extended
        fn grow<T>(v: &mut Vec<T>, n: usize, f: impl Fn(usize) -> T) {
            if !v.is_empty() {
                let k = v.len();
                v.extend((k..n).map(f));
            }
        }
        grow(&mut a.x_prev, n, |i| p.pos[i] - p.vel[i] * dt);
        grow(&mut a.v_prev, n, |i| p.vel[i]);
        grow(&mut a.w_prev, n, |i| p.omega[i]);
        grow(&mut a.disp, n, |_| D::Vector::ZERO);
        grow(&mut a.f_damp, n, |_| D::Vector::ZERO);
        grow(&mut a.f_tan, n, |_| D::Vector::ZERO);
        grow(&mut a.dtheta, n, |_| D::Angular::ZERO);
        grow(&mut a.t_tan, n, |_| D::Angular::ZERO);
    }

    /// The time step to advise after a failure: t_c / 50 when it is below
    /// the step that failed; otherwise (the contact time was resolved, and
    /// faster impacts or an unbounded force broke the run) a quarter of
    /// the failing step. Always smaller than the step that failed.
    fn advice_dt(&self) -> f64 {
        let dt = self.params.dt;
        if self.suggested_dt < dt && self.suggested_dt > 0.0 {
            self.suggested_dt
        } else {
            dt / 4.0
        }
    }

    /// The error for a non-finite state.
    fn non_finite(&self) -> StepError {
        let p = &self.particles;
        let i = (0..p.len())
            .find(|&i| !(p.pos[i].is_finite() && p.vel[i].is_finite() && p.omega[i].is_finite()))
            .unwrap_or(0);
        StepError::NonFinite {
            step: self.step,
            time: self.time,
            id: p.id.get(i).copied().unwrap_or(0),
            suggested_dt: self.advice_dt(),
        }
    }

    /// The per-particle arrays the step needs, at length `n`.
    fn resize_aux(&mut self, n: usize, vv: bool, rot: bool) {
        let a = &mut self.aux;
        a.f_damp.resize(n, D::Vector::ZERO);
        a.disp.resize(if vv { 0 } else { n }, D::Vector::ZERO);
        let g = if rot { n } else { 0 };
        a.f_tan.resize(g, D::Vector::ZERO);
        a.t_tan.resize(g, D::Angular::ZERO);
        a.dtheta
            .resize(if vv || !rot { 0 } else { n }, D::Angular::ZERO);
    }

    /// The rotational part of the integrator's first half (velocity
    /// Verlet: `ω += T/I Δt/2`; Euler: `θ += ω Δt, ω += T/I Δt`; central
    /// difference: `ω(t+Δt) = ω(t−Δt) + 2 T/I Δt`), and the torque reset.
    /// Of the particles from `from` on (the advance pass kicks those
    /// before, [`passes::Advance::spin`]). Returns whether every ω is
    /// finite.
    fn rotate_first(&mut self, integrator: Integrator, verlet: bool, from: usize) -> bool {
        let dt = self.params.dt;
        let p = &mut self.particles;
        let aux = &mut self.aux;
        let mut finite = true;
        for i in from..p.len() {
            let ii = p.inv_inertia[i];
            let w = p.omega[i];
            let t = p.torque[i];
            if verlet {
                let wh = passes::spin_half_kick(w, t, ii, dt);
                p.omega[i] = wh;
                if !aux.dtheta.is_empty() {
                    aux.dtheta[i] = wh * dt;
                }
            } else if integrator == Integrator::Euler {
                aux.dtheta[i] = w * dt;
                p.omega[i] = w + t * (dt * ii);
            } else {
                let wn = aux.w_prev[i] + t * (2.0 * dt * ii);
                aux.dtheta[i] = w * (2.0 * dt) - aux.dtheta[i];
                aux.w_prev[i] = w;
                p.omega[i] = wn;
            }
            p.torque[i] = D::Angular::ZERO;
            finite &= p.omega[i].is_finite();
        }
        finite
    }

    /// Runs `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), StepError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// How a mobile particle at `x` has escaped, if it has: its centre is
    /// outside the box (through a non-periodic face), or behind an analytic
    /// wall.
    #[inline]
    fn escape_route(&self, x: D::Vector) -> Option<EscapeRoute> {
        let (lo, hi) = (self.params.box_min, self.params.box_max);
        let out = |k: usize| !(x.get(k) >= lo.get(k) && x.get(k) <= hi.get(k));
        let finite = |k: usize| x.get(k).is_finite();
        if (0..D::DIM).any(|k| {
            if self.params.periodic[k] {
                !finite(k)
            } else {
                out(k)
            }
        }) {
            return Some(EscapeRoute::Box);
        }
        if let Some(k) = self.params.walls.iter().position(|w| w.distance(x) < 0.0) {
            return Some(EscapeRoute::Wall(k));
        }
        self.params
            .outlets
            .iter()
            .position(|o| o.contains(x))
            .map(EscapeRoute::Outlet)
    }

    /// True when a mobile particle's centre lies in an outlet (one pass
    /// over the particles, made only when there are outlets).
    fn any_in_outlet(&self) -> bool {
        let p = &self.particles;
        let outlets = &self.params.outlets;
        !outlets.is_empty()
            && (0..p.len()).any(|i| !p.frozen[i] && outlets.iter().any(|o| o.contains(p.pos[i])))
    }

    /// The particles discharged through each outlet so far: count and
    /// mass (kg), in the order of [`SimParams::outlets`].
    pub fn discharged(&self) -> Vec<(u64, f64)> {
        let mut out = vec![(0u64, 0.0f64); self.params.outlets.len()];
        for e in &self.escapes {
            if let EscapeRoute::Outlet(k) = e.through
                && let Some(o) = out.get_mut(k)
            {
                o.0 += 1;
                o.1 += e.mass;
            }
        }
        out
    }

    /// Removes mobile particles outside the box or behind an analytic wall;
    /// their energy goes to the ledger's `removed` term.
    fn remove_escaped(&mut self) -> usize {
        let p = &self.particles;
        self.keep.clear();
        let mut removed = 0;
        let vv = self.params.integrator == Integrator::VelocityVerlet && self.started;
        let mut energy = 0.0;
        for i in 0..p.len() {
            let route = if p.frozen[i] {
                None
            } else {
                self.escape_route(p.pos[i])
            };
            if let Some(through) = route {
                removed += 1;
                // the velocity the step would end with (velocity Verlet: the
                // half-step one kicked by the body force, set in the advance
                // pass; the escaped particle touches nothing)
                let v = if vv {
                    p.vel[i] + p.force[i] * (0.5 * self.params.dt * p.inv_mass[i])
                } else {
                    p.vel[i]
                };
                if self.counts(p.id[i]) {
                    let (k, r, u) = self.particle_energy(i, v);
                    energy += k + r + u;
                }
                self.escapes.push(Escape {
                    id: p.id[i],
                    step: self.step,
                    time: self.time,
                    pos: p.pos[i],
                    vel: p.vel[i],
                    through,
                    mass: p.mass[i],
                });
            }
            self.keep.push(route.is_none());
        }
        if removed > 0 {
            self.removed += energy;
            self.particles.retain(&self.keep);
            self.aux.visit(&mut Retain(&self.keep));
        }
        removed
    }

    /// Compiles the law table for the general pass: its shape, and whether
    /// one law serves every contact the particles and walls can have.
    fn compile_laws(&mut self) {
        let laws = self.params.laws.laws();
        self.compiled = laws.iter().map(granular::Compiled::new).collect();
        let shapes: Vec<u8> = self.compiled.iter().map(|c| c.shape).collect();
        self.shape = if shapes.iter().all(|&s| s == granular::SHAPE_LINEAR) {
            granular::SHAPE_LINEAR
        } else if shapes.iter().all(|&s| s == granular::SHAPE_HERTZ) {
            granular::SHAPE_HERTZ
        } else {
            granular::SHAPE_ANY
        };
        let first = laws.first();
        let n = self.params.laws.materials() as u16;
        // the laws of the material pairs that can meet (mobile with
        // anything, walls with mobile)
        let mut used = vec![false; (n as usize).max(1)];
        for (i, &m) in self.particles.material.iter().enumerate() {
            let _ = i;
            used[m as usize] = true;
        }
        for w in &self.params.walls {
            used[w.material as usize] = true;
        }
        let mut uniform = true;
        for a in 0..n {
            for b in 0..n {
                if used[a as usize] && used[b as usize] && Some(self.params.laws.get(a, b)) != first
                {
                    uniform = false;
                }
            }
        }
        self.uniform_law = uniform;
    }

    /// Which scatter pass the particles and laws take.
    fn choose_kernel(&self) -> Kernel {
        let prm = &self.params;
        let laws = &prm.laws;
        let legacy_materials = self
            .legacy_pin
            .unwrap_or_else(|| legacy_materials(prm, &self.particles));
        let moving = prm
            .walls
            .iter()
            .any(|w| w.is_moving() || w.mesh().is_some())
            || !prm.bodies.is_empty();
        if laws.is_frictionless() && legacy_materials && !moving && !prm.periodic.iter().any(|&x| x)
        {
            Kernel::Normal {
                particle: laws.get(0, 0).normal,
                wall: laws.get(0, 1).normal,
            }
        } else {
            Kernel::Granular
        }
    }

    /// Moves particles that left through a periodic face back in (their
    /// `unwrap` records the shift); a list build does this first.
    pub(crate) fn wrap(&mut self) {
        let per = self.params.periodicity();
        if !per.any() {
            return;
        }
        let lo = self.params.box_min;
        let p = &mut self.particles;
        for i in 0..p.len() {
            for k in 0..D::DIM {
                let l = per.lengths.get(k);
                if l > 0.0 {
                    let x = p.pos[i].get(k);
                    let shift = ((x - lo.get(k)) / l).floor();
                    if shift != 0.0 {
                        let s = shift * l;
                        p.pos[i].set(k, x - s);
                        let u = p.unwrap[i].get(k);
                        p.unwrap[i].set(k, u + s);
                        if let Some(xp) = self.aux.x_prev.get_mut(i) {
                            let v = xp.get(k);
                            xp.set(k, v - s);
                        }
                    }
                }
            }
        }
    }

    /// Reorders the particles by cell (with a skin: rebuilds are rare, and
    /// neighbours in space become neighbours in memory), then rebuilds the
    /// pair list, and hands the contact histories of `store` (by ids) to the
    /// new slots.
    /// Puts the moving walls where their motion has them at the current
    /// time, and records each wall's displacement over the step that led
    /// here and over the next one.
    ///
    /// `advance`: the step is being taken, and the servo walls move over
    /// it: by their velocity, then a new velocity from the load the last
    /// step measured ([`crate::wall::Servo`]). Otherwise (a new or a
    /// resumed simulation) they stay.
    fn move_walls(&mut self, advance: bool) {
        let (t, dt) = (self.time, self.params.dt);
        let (lo, hi) = (self.params.box_min, self.params.box_max);
        self.wall_steps.clear();
        for w in &mut self.params.walls {
            if let Some(servo) = w.servo {
                let was = w.point;
                if advance {
                    w.point = (w.point + w.velocity * dt).max(lo).min(hi);
                    w.velocity = w.normal * servo.speed();
                }
                // the next step's travel, as far as the box allows
                let next = (w.point + w.velocity * dt).max(lo).min(hi) - w.point;
                self.wall_steps.push((w.point - was, next));
                continue;
            }
            // a prescribed motion and a turn place the wall by the time;
            // the ledger takes the translation's steps (of the point, or of
            // a turning wall's axis) and a turn's surface velocity per
            // contact (a wall at rest is left alone: a mesh may hold
            // thousands)
            if w.motion.is_some() || w.turn.is_some() {
                *w = w.at_time(t);
            }
            self.wall_steps.push(match w.motion {
                Some(m) => {
                    let x = m.position(t);
                    (x - m.position(t - dt), m.position(t + dt) - x)
                }
                None => (D::Vector::ZERO, D::Vector::ZERO),
            });
        }
    }

    /// Places the particles of the moving rigid bodies by the time (their
    /// anchors, less the shifts through periodic faces) and sets their
    /// velocities and spins ([`crate::rigid::RigidMotion`]). A body
    /// particle carried out of the box through a face that is not periodic
    /// stops the run.
    fn move_bodies(&mut self) -> Result<(), StepError> {
        let bodies = &self.params.bodies;
        if bodies.is_empty() {
            return Ok(());
        }
        let t = self.time;
        let (lo, hi) = (self.params.box_min, self.params.box_max);
        let per = self.params.periodic;
        let p = &mut self.particles;
        for i in 0..p.len() {
            let b = p.body[i];
            if b == crate::rigid::NO_BODY {
                continue;
            }
            let m = &bodies[b as usize];
            let x = m.place(p.anchor[i], t);
            let pos = x - p.unwrap[i];
            let out =
                (0..D::DIM).any(|k| !(per[k] || (lo.get(k)..=hi.get(k)).contains(&pos.get(k))));
            if out {
                return Err(StepError::BodyLeftBox {
                    step: self.step,
                    time: t,
                    id: p.id[i],
                    body: b,
                    pos: pos.to_array3(),
                });
            }
            p.pos[i] = pos;
            p.vel[i] = m.velocity_at(x, t);
            p.omega[i] = m.angular();
        }
        Ok(())
    }

    /// True when a rigid body and a particle together moved far enough
    /// since the last list build to bring a contact the list does not
    /// hold (as [`Self::walls_moved_too_far`]).
    fn bodies_moved_too_far(&self, max_sq: f64) -> bool {
        let (t0, t) = (self.list_time, self.time);
        let shift = self
            .params
            .bodies
            .iter()
            .map(|b| b.travel(t0, t))
            .fold(0.0, f64::max);
        shift > 0.0 && max_sq.sqrt() + shift > 0.5 * self.params.skin
    }

    /// True when a wall and a particle together moved far enough since the
    /// last list build to bring a contact the list does not hold: the
    /// largest particle displacement (`max_sq` its square) plus the
    /// largest wall displacement along its normal beyond half the skin.
    fn walls_moved_too_far(&self, max_sq: f64) -> bool {
        let walls = &self.params.walls;
        if self.wall_ref.len() != walls.len() {
            return walls.iter().any(|w| w.translates() || w.turn.is_some());
        }
        // a turning wall's points move at most its axis' translation plus
        // its reach times the angle turned since the build
        let turned = |w: &crate::wall::Wall<D::Vector>| -> f64 {
            let Some(turn) = &w.turn else { return 0.0 };
            let t0 = self.list_time;
            let axis = match w.motion {
                Some(m) => (m.position(self.time) - m.position(t0)).length(),
                None => 0.0,
            };
            axis + (w.spin * (self.time - t0)).abs() * turn.reach
        };
        let shift = walls
            .iter()
            .zip(&self.wall_ref)
            .filter(|(w, _)| w.translates() || w.turn.is_some())
            .map(|(w, r)| {
                if w.turn.is_some() {
                    turned(w)
                } else {
                    w.shift_since(*r)
                }
            })
            .fold(0.0, f64::max);
        if shift == 0.0 {
            return false;
        }
        let skin = self.params.skin;
        max_sq.sqrt() + shift > 0.5 * skin
    }

    fn rebuild_list(&mut self, store: Option<&ContactStore<D::Vector>>) {
        let skin = self.params.skin;
        self.wrap();
        if let Search::CellGrid(grid) = &mut self.search
            && !self.params.bodies.is_empty()
        {
            // the bodies' frozen particles have moved
            grid.forget_frozen();
        }
        if let Search::CellGrid(grid) = &self.search
            && skin > 0.0
        {
            let order = grid.spatial_order_with(&self.particles, self.id_order);
            if order.iter().enumerate().any(|(i, &k)| k as usize != i) {
                self.particles.permute(&order);
                self.aux.visit(&mut Permute(&order));
            }
        }
        // a subdomain's pairs of two ghosts are left out (their owners
        // compute them); the mask of its own slots is the scatter pass's
        let g = self.particles.generation();
        let own = self.counted.as_ref();
        self.counted_slots.refresh(g, &self.particles.id, own);
        let keep = own.map(|_| &self.counted_slots.mask[..]);
        self.list.rebuild_keeping(
            &self.particles,
            &mut self.search,
            self.params.bounds(),
            skin,
            keep,
        );
        self.wall_ref = self.params.walls.iter().map(|w| w.point).collect();
        self.list_time = self.time;
        self.active = active_len(&self.particles);
        self.kernel = self.choose_kernel();
        self.compile_laws();
        match store {
            Some(s) => self.unstash(s),
            None => self.unstash(&ContactStore::new()),
        }
    }

    /// Replaces the particles between [`Self::step_escapes`] and
    /// [`Self::step_end`] (which must then rebuild the list): a subdomain
    /// after the particles crossed between subdomains. The integrator's
    /// per-particle arrays start empty: the caller sets what travels with
    /// the particles ([`Self::set_carried`]).
    pub(crate) fn replace_particles(&mut self, mut p: Particles<D>) {
        p.succeed(self.particles.generation());
        p.touch();
        self.particles = p;
        self.aux = Aux::default();
        let rot = self.kernel == Kernel::Granular;
        let vv = self.params.integrator == Integrator::VelocityVerlet;
        self.resize_aux(self.particles.len(), vv, rot);
    }

    /// The numbers per slot of [`Self::carried`]: none under velocity
    /// Verlet; the step's displacement and rotation under Euler (`DIM` +
    /// 3); and the previous step's position, velocity and ω as well under
    /// the central difference (`3 DIM` + 6). A rotation or ω takes 3
    /// numbers in 2D too.
    pub(crate) fn carried_words(&self) -> usize {
        match self.params.integrator {
            Integrator::VelocityVerlet => 0,
            Integrator::Euler => D::DIM + 3,
            Integrator::CentralDifference => 3 * D::DIM + 6,
        }
    }

    /// What the integrator holds per slot that a particle must take along
    /// when it moves to another subdomain, flat ([`Self::carried_words`]
    /// per slot), or `None` when it holds nothing: under Euler the
    /// displacement and rotation of the step, which the closing scatter
    /// pass's ledger reads after a list build in the middle of a step
    /// (after [`Self::step_begin`]); under the central difference these
    /// and the previous step's position, velocity and ω, which the next
    /// step starts from (its rotation also enters the next step's). The
    /// central difference before its first step (a velocity-Verlet step)
    /// holds nothing.
    pub(crate) fn carried(&self) -> Option<Vec<f64>> {
        if !self.carries() {
            return None;
        }
        let n = self.particles.len();
        let mut out = Vec::with_capacity(n * self.carried_words());
        for i in 0..n {
            self.push_carried(&self.aux, i, &mut out);
        }
        Some(out)
    }

    /// True when [`Self::carried`] is `Some`: the integrator holds
    /// something per slot (Euler; the central difference once started).
    pub(crate) fn carries(&self) -> bool {
        let cd = self.params.integrator == Integrator::CentralDifference;
        let started = self.aux.x_prev.len() == self.particles.len();
        self.carried_words() > 0 && (!cd || started)
    }

    /// Appends slot `i`'s [`Self::carried`] numbers in `a` (this
    /// simulation's arrays, or a state's) to `out`.
    pub(crate) fn push_carried(&self, a: &Aux<D>, i: usize, out: &mut Vec<f64>) {
        let ang = |v: &[D::Angular]| v.get(i).copied().unwrap_or(D::Angular::ZERO);
        let d = a.disp[i];
        out.extend((0..D::DIM).map(|k| d.get(k)));
        out.extend_from_slice(&ang(&a.dtheta).to_array3());
        if self.params.integrator == Integrator::CentralDifference {
            let (x, v) = (a.x_prev[i], a.v_prev[i]);
            out.extend((0..D::DIM).map(|k| x.get(k)));
            out.extend((0..D::DIM).map(|k| v.get(k)));
            out.extend_from_slice(&ang(&a.w_prev).to_array3());
        }
    }

    /// The integrator's arrays that [`Self::carried`] numbers `flat` (of
    /// any number of slots) give; the others empty.
    pub(crate) fn carried_aux(&self, flat: &[f64]) -> Aux<D> {
        let words = self.carried_words();
        let rot = self.kernel == Kernel::Granular;
        let cd = self.params.integrator == Integrator::CentralDifference;
        let mut a = Aux::default();
        if words == 0 {
            return a;
        }
        let vector = |m: &[f64]| {
            let mut d = D::Vector::ZERO;
            for (k, &x) in m.iter().enumerate() {
                d.set(k, x);
            }
            d
        };
        let angular = |m: &[f64]| D::Angular::from_array3([m[0], m[1], m[2]]);
        let slots = || flat.chunks_exact(words);
        let (dim, three) = (D::DIM, D::DIM + 3);
        a.disp = slots().map(|m| vector(&m[..dim])).collect();
        if rot {
            a.dtheta = slots().map(|m| angular(&m[dim..three])).collect();
        }
        if cd {
            let (x, v) = (three + dim, three + 2 * dim);
            a.x_prev = slots().map(|m| vector(&m[three..x])).collect();
            a.v_prev = slots().map(|m| vector(&m[x..v])).collect();
            if rot {
                a.w_prev = slots().map(|m| angular(&m[v..v + 3])).collect();
            }
        }
        a
    }

    /// Sets the current slots' [`Self::carried`] arrays from a cut
    /// state's (`aux`, in the order of its `n` particles; `index` maps an
    /// id to it), for a resumed subdomain; a state whose arrays do not fit
    /// (a checkpoint is input) is refused. Only the central difference
    /// keeps them between steps.
    pub(crate) fn resume_carried(
        &mut self,
        aux: &Aux<D>,
        index: &rustc_hash::FxHashMap<u64, usize>,
        n: usize,
    ) -> Result<(), SetupError> {
        if self.params.integrator != Integrator::CentralDifference || !self.started {
            return Ok(());
        }
        let rot = self.kernel == Kernel::Granular;
        let want = |rotation: bool| if rotation && !rot { 0 } else { n };
        let lens = [
            ("x_prev", aux.x_prev.len(), want(false)),
            ("v_prev", aux.v_prev.len(), want(false)),
            ("disp", aux.disp.len(), want(false)),
            ("w_prev", aux.w_prev.len(), want(true)),
            ("dtheta", aux.dtheta.len(), want(true)),
        ];
        for (name, len, want) in lens {
            if len != want {
                return Err(SetupError::BadState(format!(
                    "the central difference's {name} has {len} entries for {n} particles"
                )));
            }
        }
        let mut flat = Vec::with_capacity(self.particles.len() * self.carried_words());
        for i in 0..self.particles.len() {
            let k = index[&self.particles.id[i]];
            self.push_carried(aux, k, &mut flat);
        }
        self.set_carried(&flat);
        Ok(())
    }

    /// Sets what [`Self::carried`] gives, for the current slots, from
    /// `flat` (the previous holders' [`Self::carried`] in the current slot
    /// order).
    pub(crate) fn set_carried(&mut self, flat: &[f64]) {
        debug_assert_eq!(flat.len(), self.particles.len() * self.carried_words());
        let c = self.carried_aux(flat);
        let a = &mut self.aux;
        a.disp = c.disp;
        a.dtheta = c.dtheta;
        if self.params.integrator == Integrator::CentralDifference {
            a.x_prev = c.x_prev;
            a.v_prev = c.v_prev;
            a.w_prev = c.w_prev;
        }
    }

    /// The escapes logged so far, for a decomposed run to take those of
    /// its own particles.
    pub(crate) fn escapes_mut(&mut self) -> &mut Vec<Escape<D::Vector>> {
        &mut self.escapes
    }

    /// Every current contact history, keyed by particle ids (a
    /// checkpoint's).
    pub(crate) fn stash_all(&self) -> ContactStore<D::Vector> {
        self.stash_with(true)
    }

    /// A cut state's parts with this subdomain's counters (step, time,
    /// start, list builds, the last build's time and walls' points, the
    /// suggested time step, the cell side) and the gathered `particles`,
    /// their positions at the last build `ref_pos`, `contacts`, `ledger`
    /// and `escapes`.
    pub(crate) fn cut_parts(
        &self,
        particles: Particles<D>,
        ref_pos: Vec<D::Vector>,
        contacts: ContactStore<D::Vector>,
        ledger: CutLedger,
        escapes: Vec<Escape<D::Vector>>,
        carried: &[f64],
    ) -> CutParts<D> {
        CutParts {
            particles,
            ref_pos,
            contacts,
            ledger,
            escapes,
            aux: self.carried_aux(carried),
            inserted: self.inserted(),
            step: self.step,
            time: self.time,
            started: self.started,
            list_builds: self.list.builds(),
            list_time: self.list_time,
            wall_ref: self.wall_ref.clone(),
            servo_walls: self.servo_walls(),
            suggested_dt: self.suggested_dt,
            cell_size: self.cell_size,
        }
    }

    /// The integrator's per-particle arrays, by slot.
    pub(crate) fn aux(&self) -> &Aux<D> {
        &self.aux
    }

    /// The particles' positions at the last list build, by slot.
    pub(crate) fn list_ref_pos(&self) -> &[D::Vector] {
        self.list.ref_pos()
    }

    /// The parts of a cut state this subdomain holds: the ledger's
    /// accumulators and the interval's largest overlaps.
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

    /// Continues a subdomain built at the positions of the last list build
    /// from a cut state `s`: the list rebuilt there with the state's
    /// histories, then the counters, and (`ledger`, on one subdomain) the
    /// state's ledger; the caller sets the particles' current states.
    pub(crate) fn continue_cut(&mut self, s: &SimState<D>, ledger: bool) {
        // built at the time of the last list build (Self::new_pinned), the
        // walls are where that build found them: the list has the
        // uninterrupted run's wall candidates; then the walls are placed
        // by the current time
        debug_assert_eq!(self.time.to_bits(), s.list_time.to_bits());
        self.rebuild_list(Some(&s.contacts));
        self.list.set_builds(s.list_builds);
        self.started = s.started;
        self.step = s.step;
        self.time = s.time;
        self.list_time = s.list_time;
        self.wall_ref = s.wall_ref.clone();
        self.suggested_dt = s.suggested_dt;
        self.work_generation = self.particles.generation();
        let (l, zero) = (ledger, CutLedger::default());
        let c = if l { s.cut_ledger() } else { zero };
        self.elastic = c.elastic;
        self.springs = c.springs;
        self.dissipated = c.dissipated;
        self.removed = c.removed;
        self.wall_work = c.wall_work;
        self.wall_work_next = c.wall_work_next;
        self.work_next = c.work_next;
        self.contact_count = c.contact_count;
        [self.interval_overlap, self.interval_rel] = c.interval;
        self.inserted_energy = c.inserted_energy;
        // the counts are the whole system's, on every subdomain
        self.inserted.clone_from(&s.inserted);
        Self::restore_servos(&mut self.params.walls, &s.servo_walls);
        self.move_walls(false);
    }

    /// The current contact histories, keyed by particle ids, for a list
    /// build (open contacts forgotten, as LIGGGHTS does).
    pub(crate) fn stash(&self) -> ContactStore<D::Vector> {
        self.stash_with(false)
    }

    /// The current contact histories, keyed by particle ids. A list build
    /// (`all` false) keeps an open pair's history (a pair that no longer
    /// touches but keeps its springs, LIGGGHTS) only if the pair overlaps
    /// at the current positions, as LIGGGHTS's neighbour build does; a
    /// checkpoint (`all`) keeps every history, so that the run goes on
    /// with them exactly.
    fn stash_with(&self, all: bool) -> ContactStore<D::Vector> {
        let mut s = ContactStore::new();
        if self.hist.t.len() != self.list.len() {
            return s;
        }
        let id = &self.particles.id;
        if id.len() < self.list.ref_pos().len() {
            return s;
        }
        let check = !all
            && self
                .params
                .laws
                .laws()
                .iter()
                .any(|l| l.tangential.keep_open_history);
        let shifts = self.params.periodicity().shifts();
        let (images, pos, radius) = (
            self.list.images(),
            &self.particles.pos,
            &self.particles.radius,
        );
        for (k, &[i, j]) in self.list.pairs().iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            if check {
                let shift = images
                    .get(k)
                    .map_or(D::Vector::ZERO, |&c| shifts[c as usize]);
                let rsum = radius[i] + radius[j];
                if (pos[j] + shift - pos[i]).length_squared() >= rsum * rsum {
                    continue;
                }
            }
            s.push_pair(id[i], id[j], self.hist.get(k));
        }
        if self.wall_hist.t.len() == self.list.wall_indices().len() {
            let (wo, wi) = (self.list.wall_offsets(), self.list.wall_indices());
            for (i, w) in wo.windows(2).enumerate() {
                let (q0, q1) = (w[0] as usize, w[1] as usize);
                for (q, &wall) in (q0..q1).zip(&wi[q0..q1]) {
                    s.push_wall(id[i], wall as u32, self.wall_hist.get(q));
                }
            }
        }
        s
    }

    /// Sizes the history arrays for the current list and fills them from
    /// `store` (zero for contacts it does not hold).
    fn unstash(&mut self, store: &ContactStore<D::Vector>) {
        if self.kernel != Kernel::Granular {
            self.hist = HistArrays::default();
            self.wall_hist = HistArrays::default();
            return;
        }
        let laws = self.params.laws.laws();
        let rolling = laws.iter().any(|l| l.rolling.has_history());
        let twisting = D::DIM == 3 && laws.iter().any(|l| l.twisting.is_active());
        self.hist.reset(self.list.len(), rolling, twisting);
        self.wall_hist
            .reset(self.list.wall_indices().len(), rolling, twisting);
        if store.is_empty() {
            return;
        }
        let look = store.lookup();
        let id = &self.particles.id;
        for (k, &[i, j]) in self.list.pairs().iter().enumerate() {
            let h = look.pair(id[i as usize], id[j as usize]);
            if !h.is_zero() {
                self.hist.set(k, h);
            }
        }
        let (wo, wi) = (self.list.wall_offsets(), self.list.wall_indices());
        for (i, w) in wo.windows(2).enumerate() {
            let (q0, q1) = (w[0] as usize, w[1] as usize);
            for (q, &wall) in (q0..q1).zip(&wi[q0..q1]) {
                let h = look.wall(id[i], wall as u32);
                if !h.is_zero() {
                    self.wall_hist.set(q, h);
                }
            }
        }
    }

    /// The advance pass ([`passes`]) over every particle.
    fn advance(&mut self, vv: bool, unchanged: bool, spin: bool) -> passes::Advanced {
        // particles added since the list was built may lie beyond `active`
        let n = if unchanged {
            self.active
        } else {
            self.particles.len()
        };
        let (box_min, box_max) = self.params.escape_box();
        let Particles {
            pos,
            vel,
            force,
            omega,
            torque,
            mass,
            inv_mass,
            inv_inertia,
            charge,
            id,
            ..
        } = &mut self.particles;
        let a = passes::Advance::<D> {
            body: passes::Body {
                fields: self.params.fields,
                custom: &self.custom,
                mass,
                charge,
                id,
                time: self.time,
            },
            inv_mass,
            list: unchanged.then_some(&self.list),
            walls: &self.params.walls,
            box_min,
            box_max,
            dt: self.params.dt,
            vv,
            spin: spin.then_some(&inv_inertia[..]),
        };
        // the rotational arrays only where the pass kicks them
        let m = if spin { n } else { 0 };
        let (w, t) = (&mut omega[..m], &mut torque[..m]);
        if parallel(n) {
            let threads = RANGES_PER_THREAD * rayon::current_num_threads();
            let len = passes::range_len(n, threads);
            let xv = pos[..n].par_chunks_mut(len).zip(vel.par_chunks_mut(len));
            let bounds = range_bounds(n, len);
            let wt = cut_at(w, &bounds).into_par_iter();
            let tt = cut_at(t, &bounds).into_par_iter();
            xv.zip(force.par_chunks_mut(len))
                .zip(wt.zip(tt))
                .enumerate()
                .map(|(r, (((x, v), f), wt))| a.range_and_spin(r * len, (x, v, f), wt))
                .reduce(passes::Advanced::default, passes::Advanced::merge)
        } else {
            a.range_and_spin(0, (&mut pos[..n], vel, force), (w, t))
        }
    }

    /// Forces and energies of the current state without a step: brings the
    /// pair list up to date, sets every force to its body force, then runs
    /// the scatter pass (no kick, no ledger work, no history update).
    fn compute_forces(&mut self) {
        self.compute_forces_from(None);
    }

    /// [`Self::compute_forces`], the list rebuilt first with the
    /// histories of `store` when given: a subdomain after its particles
    /// were exchanged ([`Self::replace_particles`]).
    pub(crate) fn compute_forces_from(&mut self, store: Option<&ContactStore<D::Vector>>) {
        if let Some(s) = store {
            self.rebuild_list(Some(s));
        } else {
            let skin = self.params.skin;
            let p = &self.particles;
            let stale = if parallel(p.len()) {
                self.list.stale_par(&p.pos, p.generation(), skin)
            } else {
                self.list.stale(&p.pos, p.generation(), skin)
            };
            if stale {
                let store = self.stash();
                self.rebuild_list(Some(&store));
            } else if self.kernel != self.choose_kernel() {
                self.kernel = self.choose_kernel();
                self.compile_laws();
                self.unstash(&ContactStore::new());
            }
        }
        let n = self.particles.len();
        let vv = self.params.integrator == Integrator::VelocityVerlet;
        let rot = self.kernel == Kernel::Granular;
        self.resize_aux(n, vv, rot);
        let p = &mut self.particles;
        let body = passes::Body {
            fields: self.params.fields,
            custom: &self.custom,
            mass: &p.mass,
            charge: &p.charge,
            id: &p.id,
            time: self.time,
        };
        for i in 0..n {
            p.force[i] = if p.frozen[i] {
                D::Vector::ZERO
            } else {
                body.force(i, p.pos[i], p.vel[i])
            };
            p.torque[i] = D::Angular::ZERO;
        }
        self.scatter(None, false);
        if self.step == 0 {
            self.interval_overlap = self.worst_step.overlap;
            self.interval_rel = self.worst_step.rel;
        }
    }

    /// The scatter pass: pair and wall forces added to the body forces
    /// already in `force`, then, with `kick = Some(h)`, velocity Verlet's
    /// closing half-kick `v += F/m h` (and `ω += T/I h`). Sets the elastic
    /// and spring energies, the contact count and the step's worst overlap;
    /// returns the work of the new non-conservative forces along the step's
    /// displacements and keeps their work along the next step's (predicted
    /// from the state: `(v + F/m Δt/2) Δt` for velocity Verlet, `v Δt` for
    /// Euler, `x_prev + 2 v Δt − x` for the central difference, the same
    /// arithmetic as the step will do) for the next step's ledger.
    ///
    /// The dissipated energy is the work of the non-conservative forces
    /// along the step's displacements, by the trapezoidal rule:
    /// `ΔW = −½ Σ_i (F_d,i(t) + F_d,i(t+Δt))·Δx_i` (and `T·Δθ` for torques).
    /// With velocity Verlet this matches the discrete change of kinetic
    /// energy up to a bounded term (no drift), so the ledger closes to
    /// O(Δt²).
    fn scatter(&mut self, kick: Option<f64>, update: bool) -> [f64; 3] {
        match self.kernel {
            Kernel::Normal { particle, wall } => {
                let w = match (LinearKernel::new(&particle), LinearKernel::new(&wall)) {
                    (Some(p), Some(w)) => self.scatter_with(p, w, kick),
                    _ => self.scatter_with(particle, wall, kick),
                };
                [w, 0.0, 0.0]
            }
            Kernel::Granular => self.scatter_granular(kick, update),
        }
    }

    /// The frictionless scatter pass with the laws' kernels.
    fn scatter_with<L: LawKernel>(
        &mut self,
        particle_law: L,
        wall_law: L,
        kick: Option<f64>,
    ) -> f64 {
        // the list is up to date here, and so is `active`
        let n = self.active;
        let next = self.next_kind();
        self.tallies
            .resize(n.div_ceil(TALLY_BLOCK), Tally::default());
        let g = self.particles.generation();
        let (id, own) = (&self.particles.id, self.counted.as_ref());
        self.counted_slots.refresh(g, id, own);
        let Particles {
            pos,
            vel,
            force,
            radius,
            mass,
            inv_mass,
            ..
        } = &mut self.particles;
        let s = passes::Scatter {
            pos,
            radius,
            mass,
            inv_mass,
            list: &self.list,
            particle_law,
            wall_law,
            walls: &self.params.walls,
            kick,
            vv: self.params.integrator == Integrator::VelocityVerlet,
            dt: self.params.dt,
            disp: &self.aux.disp,
            next,
            x_prev: &self.aux.x_prev,
            avx2: self.avx2_pass,
            counted: self.counted_slots.view(),
        };
        let damped = [self.params.particle_law(), self.params.wall_law()]
            .iter()
            .any(|l| l.is_damped() || l.repulsive_only);
        let f_damp = &mut self.aux.f_damp;
        if parallel(n) {
            let threads = RANGES_PER_THREAD * rayon::current_num_threads();
            let len = passes::range_len(n, threads);
            // the frozen tail is not visited: it keeps its (zero) velocities
            self.vel_next.resize(vel.len(), D::Vector::ZERO);
            self.vel_next[n..].copy_from_slice(&vel[n..]);
            let read = &*vel;
            let ff = force[..n]
                .par_chunks_mut(len)
                .zip(f_damp[..n].par_chunks_mut(len));
            ff.zip(self.vel_next[..n].par_chunks_mut(len))
                .zip(self.tallies.par_chunks_mut(len / TALLY_BLOCK))
                .enumerate()
                .for_each(|(r, (((f, fd), out), t))| {
                    let lo = r * len;
                    let hi = lo + f.len();
                    let mut v = passes::Split { read, out, lo };
                    if damped {
                        s.range::<_, true>(lo, hi, f, fd, &mut v, t);
                    } else {
                        s.range::<_, false>(lo, hi, f, fd, &mut v, t);
                    }
                });
            std::mem::swap(vel, &mut self.vel_next);
        } else {
            let mut v = passes::InPlace(&mut vel[..]);
            let t = &mut self.tallies;
            if damped {
                s.range::<_, true>(0, n, force, f_damp, &mut v, t);
            } else {
                s.range::<_, false>(0, n, force, f_damp, &mut v, t);
            }
        }
        let t = self.merge_tallies();
        t.work_new
    }

    /// The next step's integrator, for its predicted displacement.
    fn next_kind(&self) -> passes::Next {
        match self.params.integrator {
            Integrator::Euler => passes::Next::Euler,
            Integrator::CentralDifference if self.started => passes::Next::Central,
            _ => passes::Next::Verlet,
        }
    }

    /// Adds the blocks' sums in order and keeps the step's totals (of a
    /// subdomain: those of its own particles, [`passes::Counted`]).
    fn merge_tallies(&mut self) -> Tally {
        let mut t = Tally::default();
        for b in &self.tallies {
            t.merge(b);
        }
        self.elastic = t.elastic;
        self.springs = [t.tangential, t.rolling];
        self.contact_count = t.contacts;
        self.worst_step = t.worst;
        self.work_next = [t.work_next, t.work_t_next, t.work_r_next];
        self.wall_work_new = t.wall_new;
        self.wall_work_next = t.wall_next;
        self.work_generation = self.particles.generation();
        t
    }

    /// The general scatter pass ([`granular`]).
    fn scatter_granular(&mut self, kick: Option<f64>, update: bool) -> [f64; 3] {
        // the particles of moving bodies (frozen, behind the mobile ones)
        // are visited too, for the forces on them and their work
        let n = if self.params.bodies.is_empty() {
            self.active
        } else {
            self.particles.len()
        };
        self.tallies
            .resize(n.div_ceil(TALLY_BLOCK), Tally::default());
        let g = self.particles.generation();
        let (id, own) = (&self.particles.id, self.counted.as_ref());
        self.counted_slots.refresh(g, id, own);
        let shifts = self.params.periodicity().shifts();
        let next = self.next_kind();
        let shape = self.shape;
        let Aux {
            x_prev,
            disp,
            dtheta,
            f_damp,
            f_tan,
            t_tan,
            ..
        } = &mut self.aux;
        let Particles {
            pos,
            vel,
            omega,
            force,
            torque,
            radius,
            mass,
            inv_mass,
            inv_inertia,
            material,
            body,
            anchor,
            ..
        } = &mut self.particles;
        let bodies = granular::Bodies {
            motions: &self.params.bodies,
            body,
            anchor,
            time: self.time,
        };
        let g = granular::Granular {
            pos,
            radius,
            mass,
            inv_mass,
            inv_inertia,
            material,
            list: &self.list,
            laws: &self.compiled,
            materials: self.params.laws.materials(),
            uniform: self.uniform_law,
            roots: self.compiled.iter().any(granular::Compiled::has_roots),
            walls: &self.params.walls,
            shifts,
            kick,
            vv: self.params.integrator == Integrator::VelocityVerlet,
            dt: self.params.dt,
            disp,
            dtheta,
            next,
            x_prev,
            update,
            roll: self
                .params
                .laws
                .laws()
                .iter()
                .any(|l| l.rolling.is_active() || (D::DIM == 3 && l.twisting.is_active())),
            keep_open: self
                .params
                .laws
                .laws()
                .iter()
                .any(|l| l.tangential.keep_open_history),
            general: self.general_pass,
            avx2: self.avx2_pass,
            wall_steps: &self.wall_steps,
            bodies: (!self.params.bodies.is_empty()).then_some(&bodies),
            counted: self.counted_slots.view(),
        };
        let (wo, list) = (self.list.wall_offsets(), &self.list);
        if parallel(n) {
            let cuts = general_ranges(n, list.span(), rayon::current_num_threads());
            self.vel_next.resize(vel.len(), D::Vector::ZERO);
            self.vel_next[n..].copy_from_slice(&vel[n..]);
            self.omega_next.resize(omega.len(), D::Angular::ZERO);
            self.omega_next[n..].copy_from_slice(&omega[n..]);
            self.hist_next.shape_like(&self.hist);
            // ranges of about equal work, each with its own pairs and
            // wall candidates, contiguous
            let bounds = balanced_bounds(list.offsets(), n, cuts);
            let blocks: Vec<(usize, usize)> = bounds
                .iter()
                .map(|&(lo, hi)| (lo / TALLY_BLOCK, hi.div_ceil(TALLY_BLOCK)))
                .collect();
            let mut hist_out = split_hist(&mut self.hist_next, list.offsets(), &bounds);
            let mut wall_out = split_hist(&mut self.wall_hist, wo, &bounds);
            let (rv, rw) = (&*vel, &*omega);
            let read = &self.hist;
            let chunks = bounds
                .par_iter()
                .zip(cut_at(&mut force[..n], &bounds))
                .zip(cut_at(&mut torque[..n], &bounds))
                .zip(cut_at(&mut f_damp[..n], &bounds))
                .zip(cut_at(&mut f_tan[..n], &bounds))
                .zip(cut_at(&mut t_tan[..n], &bounds))
                .zip(cut_at(&mut self.vel_next[..n], &bounds))
                .zip(cut_at(&mut self.omega_next[..n], &bounds))
                .zip(cut_at(&mut self.tallies, &blocks))
                .zip(hist_out.par_iter_mut())
                .zip(wall_out.par_iter_mut());
            chunks.for_each(
                |((((((((((&(lo, hi), f), t), fd), ft), tt), ov), ow), tl), ho), wh)| {
                    let acc = granular::Acc { f, t, fd, ft, tt };
                    let mut mot = granular::Split { rv, rw, ov, ow, lo };
                    let out = std::mem::replace(
                        ho,
                        granular::HistMut {
                            t: &mut [],
                            r: &mut [],
                            tw: &mut [],
                            k0: 0,
                        },
                    );
                    let mut h = granular::HistSplit { read, out };
                    g.range(shape, lo, hi, acc, &mut mot, &mut h, wh, tl);
                },
            );
            std::mem::swap(vel, &mut self.vel_next);
            std::mem::swap(omega, &mut self.omega_next);
            if update {
                std::mem::swap(&mut self.hist, &mut self.hist_next);
            }
        } else {
            let acc = granular::Acc {
                f: &mut force[..n],
                t: &mut torque[..n],
                fd: &mut f_damp[..n],
                ft: &mut f_tan[..n],
                tt: &mut t_tan[..n],
            };
            let nv = vel.len();
            let mut mot = granular::InPlace {
                v: &mut vel[..],
                w: &mut omega[..nv],
            };
            let HistArrays { t, r, tw } = &mut self.hist;
            let mut h = granular::HistInPlace(granular::HistMut { t, r, tw, k0: 0 });
            let HistArrays { t, r, tw } = &mut self.wall_hist;
            let mut wh = granular::HistMut { t, r, tw, k0: 0 };
            g.range(
                shape,
                0,
                n,
                acc,
                &mut mot,
                &mut h,
                &mut wh,
                &mut self.tallies,
            );
        }
        // the frozen tail: no force, no torque
        for i in n..self.particles.len() {
            self.particles.force[i] = D::Vector::ZERO;
            self.particles.torque[i] = D::Angular::ZERO;
        }
        let t = self.merge_tallies();
        [t.work_new, t.work_t_new, t.work_r_new]
    }
}

/// `a` cut into the contiguous ranges `bounds` (in order, from 0), as
/// many mutable slices; an empty `a` (an array kept only by some laws or
/// integrators) gives every range an empty slice.
fn cut_at<'a, T>(a: &'a mut [T], bounds: &[(usize, usize)]) -> Vec<&'a mut [T]> {
    if a.is_empty() {
        return bounds.iter().map(|_| &mut [][..]).collect();
    }
    let mut rest = a;
    let mut out = Vec::with_capacity(bounds.len());
    let mut at = 0;
    for &(lo, hi) in bounds {
        debug_assert_eq!(lo, at);
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(hi - lo);
        out.push(head);
        rest = tail;
        at = hi;
    }
    out
}

/// The ranges `0..n` in pieces of `len` (the last shorter), as
/// `chunks_mut(len)` cuts a slice of length `n`.
fn range_bounds(n: usize, len: usize) -> Vec<(usize, usize)> {
    (0..n.div_ceil(len.max(1)))
        .map(|r| (r * len, ((r + 1) * len).min(n)))
        .collect()
}

/// The general pass's `ranges` ranges of particles `0..n` (whole tally
/// blocks, the last ending at `n`) of about equal work, counted as the
/// pairs a range's particles hold (`offsets`, the list's) plus one per
/// particle (its integration and ledger cost about a pair's). Ranges of
/// equal length left a thread waiting on the other where the density
/// varies along the slots (the chute's grains at the bottom, its gas at
/// the top); where the work cannot be split that finely, fewer ranges.
/// The cuts never change the bits ([`passes`]).
fn balanced_bounds(offsets: &[u32], n: usize, ranges: usize) -> Vec<(usize, usize)> {
    let blocks = n.div_ceil(TALLY_BLOCK);
    let work = |b: usize| {
        let i = (b * TALLY_BLOCK).min(n);
        offsets[i] as u64 + i as u64
    };
    let total = work(blocks);
    let ranges = ranges.clamp(1, blocks.max(1));
    let mut bounds = Vec::with_capacity(ranges);
    let mut lo = 0usize;
    for r in 1..ranges {
        let target = total * r as u64 / ranges as u64;
        // the first block boundary past `lo` whose work reaches the target
        let first = lo / TALLY_BLOCK + 1;
        let (mut b, mut end) = (first, blocks);
        while b < end {
            let mid = (b + end) / 2;
            if work(mid) < target {
                b = mid + 1;
            } else {
                end = mid;
            }
        }
        // or the boundary before it, when nearer the target
        if b > first && target - work(b - 1) < work(b) - target {
            b -= 1;
        }
        if b >= blocks {
            break;
        }
        bounds.push((lo, b * TALLY_BLOCK));
        lo = b * TALLY_BLOCK;
    }
    bounds.push((lo, n));
    bounds
}

/// Mutable views of `h` cut at `offsets[lo]..offsets[hi]` for each range
/// `(lo, hi)` (contiguous, in order).
fn split_hist<'a, V: Vector>(
    h: &'a mut HistArrays<V>,
    offsets: &[u32],
    bounds: &[(usize, usize)],
) -> Vec<granular::HistMut<'a, V>> {
    let slots: Vec<(usize, usize)> = bounds
        .iter()
        .map(|&(lo, hi)| (offsets[lo] as usize, offsets[hi] as usize))
        .collect();
    let (t, r, tw) = (
        cut_at(&mut h.t, &slots),
        cut_at(&mut h.r, &slots),
        cut_at(&mut h.tw, &slots),
    );
    t.into_iter()
        .zip(r)
        .zip(tw)
        .zip(&slots)
        .map(|(((t, r), tw), &(k0, _))| granular::HistMut { t, r, tw, k0 })
        .collect()
}

/// One past the last mobile particle: beyond it all particles are frozen.
fn active_len<D: Dim>(p: &Particles<D>) -> usize {
    p.frozen.iter().rposition(|f| !f).map_or(0, |i| i + 1)
}

/// Below this many particles a pass runs on the calling thread: handing a
/// small pass to the thread pool costs more than it saves.
pub const PARALLEL_MIN: usize = 8192;

/// Whether a pass over `n` particles uses the thread pool (the result is
/// the same either way).
#[inline]
fn parallel(n: usize) -> bool {
    n >= PARALLEL_MIN && rayon::current_num_threads() > 1
}

/// The parallel passes cut the particles into this many ranges per thread,
/// so that a thread that wakes late finds work left to take.
const RANGES_PER_THREAD: usize = 8;

/// The ranges of the general pass for `n` particles whose pairs reach
/// `span` slots ahead, on `threads` threads: [`RANGES_PER_THREAD`] per
/// thread, fewer where a cut would make the next range recompute more than
/// an eighth of its own pairs (about `span` particles' worth of them lie
/// across each cut). A frictional contact costs some 600 instructions, so
/// the recomputation weighs more there than a late-waking thread; on S2's
/// chute (span 1599 of 32 000) eight ranges per thread recomputed 16 % of
/// the pass's instructions, one per thread 2 %. The cut never changes the
/// bits ([`passes`]).
fn general_ranges(n: usize, span: usize, threads: usize) -> usize {
    let threads = threads.max(1);
    let per = (n / (threads * 8 * span.max(1))).clamp(1, RANGES_PER_THREAD);
    per * threads
}

/// Shortest contact duration expected (s): the head-on collision
/// ([`NormalLaw::collision`]) of the lightest mobile pair and of the
/// lightest mobile particle with a wall, under every law of the table, at
/// a speed scale `max(max |v|, √(2 |g| H), 1e-3 m/s)` with H the box
/// diagonal, |v| of the mobile particles and of the moving bodies' fastest
/// points (`|u| + 2π f |a| + |ω| reach`). Infinite when there is no mobile
/// particle.
pub fn estimate_contact_time<D: Dim>(params: &SimParams<D>, p: &Particles<D>) -> f64 {
    let mut m_min = f64::INFINITY;
    let mut r_min = f64::INFINITY;
    let mut vmax: f64 = 0.0;
    for i in 0..p.len() {
        if !p.frozen[i] {
            m_min = m_min.min(p.mass[i]);
            r_min = r_min.min(p.radius[i]);
            vmax = vmax.max(p.vel[i].length());
        }
    }
    // the grains the inserters will pour in (a box filled by them may
    // start empty)
    for ins in &params.inserters {
        m_min = m_min.min(ins.mass(ins.radius[0]));
        r_min = r_min.min(ins.radius[0]);
        vmax = vmax.max(ins.velocity.length());
    }
    if !m_min.is_finite() {
        return f64::INFINITY;
    }
    // a moving body's fastest point
    for b in &params.bodies {
        let a = 2.0 * std::f64::consts::PI * b.frequency * b.amplitude.length();
        vmax = vmax.max(b.velocity.length() + a + (b.rate * b.reach).abs());
    }
    let h = (params.box_max - params.box_min).length();
    let v = vmax
        .max((2.0 * params.fields.gravity.length() * h).sqrt())
        .max(1e-3);
    let mut laws: Vec<NormalLaw> = Vec::new();
    for l in params.laws.laws() {
        if !laws.contains(&l.normal) {
            laws.push(l.normal);
        }
    }
    let mut tc = f64::INFINITY;
    for law in laws {
        let pp = law.collision(m_min / 2.0, r_min / 2.0, v);
        let pw = law.collision(m_min, r_min, v);
        for t in [pp.duration, pw.duration] {
            if t.is_finite() && t > 0.0 {
                tc = tc.min(t);
            }
        }
    }
    tc
}

/// The largest radius of `particles` and of those the inserters of
/// `params` will place (m): what the cell grid and a subdomain's ghost
/// layer are sized for.
pub(crate) fn largest_radius<D: Dim>(params: &SimParams<D>, particles: &Particles<D>) -> f64 {
    params
        .inserters
        .iter()
        .map(|i| i.max_radius())
        .fold(particles.max_radius(), f64::max)
}

/// The history of a contact that touches nothing.
#[allow(dead_code)]
fn no_history<V: Vector>() -> History<V> {
    History::default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::Fields;
    use crate::contact::Damping;
    use crate::math::D2;
    use crate::particles::ParticleInit;
    use crate::wall::Wall;
    use glam::DVec2;

    fn params(walls: Vec<Wall<DVec2>>) -> SimParams<D2> {
        let law = NormalLaw::linear(1e3, Damping::None);
        let mut p = SimParams::new(DVec2::ZERO, DVec2::splat(1.0), 1e-4, law.into());
        p.fields = Fields {
            gravity: DVec2::ZERO,
            electric: DVec2::ZERO,
        };
        p.walls = walls;
        p
    }

    /// Runs `text` for `steps` on the lean and on the general pass and
    /// returns both final states (positions, velocities, spins, the
    /// histories and the ledger) as bits.
    fn lean_and_general(text: &str, steps: u64) -> [Vec<u64>; 2] {
        passes_compared(text, steps, |sim, general| sim.set_general(general))
    }

    /// Runs `text` for `steps` twice, `set(sim, false)` and `set(sim,
    /// true)` applied before each, and returns both final states as bits
    /// ([`lean_and_general`]).
    fn passes_compared(
        text: &str,
        steps: u64,
        set: impl Fn(&mut dyn PassSwitches, bool),
    ) -> [Vec<u64>; 2] {
        fn bits<D: Dim>(sim: &Simulation<D>) -> Vec<u64> {
            let p = &sim.particles;
            let mut out = Vec::new();
            for i in 0..p.len() {
                out.extend(p.pos[i].to_array3().map(f64::to_bits));
                out.extend(p.vel[i].to_array3().map(f64::to_bits));
                out.extend(p.omega[i].to_array3().map(f64::to_bits));
            }
            for h in &sim.hist.t {
                out.extend(h.to_array3().map(f64::to_bits));
            }
            out.extend(sim.dissipated.map(f64::to_bits));
            out.extend(sim.springs.map(f64::to_bits));
            out.push(sim.elastic.to_bits());
            out.push(sim.contact_count as u64);
            out
        }
        fn go<D: Dim>(
            setup: &crate::scenario::Setup<D>,
            steps: u64,
            set: &dyn Fn(&mut dyn PassSwitches, bool),
            on: bool,
        ) -> Vec<u64> {
            let mut sim = setup.simulation().unwrap();
            set(&mut sim, on);
            sim.run(steps).unwrap();
            assert!(sim.contact_count > 0, "the test has contacts");
            bits(&sim)
        }
        use crate::scenario::AnyScenario;
        match crate::scenario::load_str(text, "lean.toml", std::path::Path::new(".")).unwrap() {
            AnyScenario::D2(s) => [go(&s, steps, &set, false), go(&s, steps, &set, true)],
            AnyScenario::D3(s) => [go(&s, steps, &set, false), go(&s, steps, &set, true)],
        }
    }

    /// The switches between copies of the passes that the tests flip.
    trait PassSwitches {
        fn set_general(&mut self, on: bool);
        fn set_avx2(&mut self, on: bool);
    }

    impl<D: Dim> PassSwitches for Simulation<D> {
        fn set_general(&mut self, on: bool) {
            self.general_pass = on;
        }
        fn set_avx2(&mut self, on: bool) {
            self.avx2_pass = on;
        }
    }

    #[test]
    fn the_lean_pass_is_the_general_pass_bit_for_bit() {
        // Hertz-Mindlin with LIGGGHTS conventions in a walled box; linear
        // with history, periodic x and y over a frozen base; two materials
        // (a law per pair); a 2D heap of discs
        let hertz = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.03, 0.03, 0.05]
[time]
dt = 2e-5
steps = 1
[search]
skin = 0.001
[contact.particle]
law = "hertz"
convention = "liggghts"
[[materials]]
name = "glass"
youngs_modulus = 5e6
poisson_ratio = 0.45
restitution = 0.3
friction = 0.5
density = 2500.0
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "random"
region_min = [0.002, 0.002, 0.002]
region_max = [0.028, 0.028, 0.048]
count = 200
radius_range = [0.0015, 0.0025]
velocity = [0.05, 0.0, -0.2]
seed = 1
"#;
        let chute = r#"
dimension = 3
[box]
min = [0.0, 0.0, -0.5]
max = [6.0, 5.0, 12.0]
periodic = ["x", "y"]
[time]
dt = 1e-4
steps = 1
[search]
skin = 0.1
[contact.particle]
law = "linear"
k_r = 2e5
gamma_n = 50.0
friction = 0.5
[body_forces]
gravity = [0.4383711467890773, 0.0, -0.898794046299167]
[[particles]]
source = "lattice"
lattice = "cubic"
origin = [0.0, 0.0, -0.5]
counts = [6, 5, 1]
radius = 0.5
mass = 0.5235987755982988
frozen = true
[[particles]]
source = "lattice"
lattice = "cubic"
origin = [0.0, 0.0, 0.5]
counts = [6, 5, 8]
radius = 0.5
mass = 0.5235987755982988
velocity_jitter = 0.5
seed = 26
"#;
        let materials = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.03, 0.03, 0.05]
[time]
dt = 2e-5
steps = 1
[contact.particle]
law = "hertz"
[[materials]]
name = "soft"
youngs_modulus = 5e6
poisson_ratio = 0.3
restitution = 0.5
friction = 0.3
density = 2500.0
[[materials]]
name = "hard"
youngs_modulus = 5e7
poisson_ratio = 0.2
restitution = 0.8
friction = 0.6
density = 4000.0
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "random"
region_min = [0.002, 0.002, 0.002]
region_max = [0.028, 0.028, 0.022]
count = 60
radius = 0.002
material = "soft"
seed = 2
[[particles]]
source = "random"
region_min = [0.002, 0.002, 0.022]
region_max = [0.028, 0.028, 0.048]
count = 60
radius = 0.002
material = "hard"
seed = 3
"#;
        let heap = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.2, 0.3]
[time]
dt = 1e-5
steps = 1
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.1
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "particles"
sides = ["y_min"]
spacing = 0.008
radius = 0.004
[[particles]]
source = "random"
region_min = [0.05, 0.02]
region_max = [0.15, 0.25]
count = 150
radius_range = [0.0035, 0.0045]
density = 2500.0
mass_model = "sphere"
velocity = [0.3, -0.5]
seed = 4
"#;
        for (name, text, steps) in [
            ("hertz", hertz, 3000),
            ("chute", chute, 3000),
            ("materials", materials, 3000),
            ("heap", heap, 3000),
        ] {
            let [lean, general] = lean_and_general(text, steps);
            assert!(
                lean == general,
                "{name}: the lean pass differs from the general one"
            );
            if crate::simd::avx2() {
                // the lean and the general pass on their baseline copies
                for general in [false, true] {
                    let [plain, wide] = passes_compared(text, steps, |sim, on| {
                        sim.set_general(general);
                        sim.set_avx2(on);
                    });
                    assert!(
                        plain == wide && wide == lean,
                        "{name} (general {general}): the AVX2 copy differs from the baseline"
                    );
                }
            }
        }
        if !crate::simd::avx2() {
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED ({}): no AVX2 on this CPU (or AREIA_NO_AVX2 set): the AVX2 copies \
                 of the passes were not compared with the baseline",
                module_path!()
            );
        }
    }

    #[test]
    fn the_general_pass_cuts_fewer_ranges_when_pairs_reach_far() {
        // S2's chute: 32 000 particles, pairs 1599 slots ahead: one range
        // per thread; a short reach keeps eight per thread
        assert_eq!(general_ranges(32_000, 1599, 2), 2);
        assert_eq!(general_ranges(256_000, 12_799, 2), 2);
        assert_eq!(general_ranges(1_000_000, 1000, 2), 16);
        assert_eq!(general_ranges(100_000, 1599, 2), 6);
        // no pairs, no threads: still at least one range per thread
        assert_eq!(general_ranges(10, 0, 0), 1);
    }

    #[test]
    fn the_general_pass_cuts_whole_blocks_of_about_equal_work() {
        // ten blocks (the last short), six pairs per particle in the first
        // half and one in the second: equal lengths would give the first
        // of two ranges 2.2 times the second's work
        let n = 10 * TALLY_BLOCK - 7;
        let mut offsets = vec![0u32; n + 1];
        for i in 0..n {
            offsets[i + 1] = offsets[i] + if i < n / 2 { 6 } else { 1 };
        }
        let work = |i: usize| offsets[i] as u64 + i as u64;
        let block_max = 7 * TALLY_BLOCK as u64;
        for ranges in 1..=12 {
            let b = balanced_bounds(&offsets, n, ranges);
            assert!(
                !b.is_empty() && b.len() <= ranges.min(10),
                "{ranges}: {b:?}"
            );
            assert_eq!(b[0].0, 0);
            assert_eq!(b.last().unwrap().1, n);
            for w in b.windows(2) {
                assert_eq!(w[0].1, w[1].0);
                assert_eq!(w[0].1 % TALLY_BLOCK, 0);
            }
            let mean = work(n) / b.len() as u64;
            for &(lo, hi) in &b {
                assert!(lo < hi);
                let d = (work(hi) - work(lo)).abs_diff(mean);
                assert!(d <= block_max, "{ranges}: {b:?} ({d} from the mean)");
            }
        }
        // two ranges: within one block's work of each other
        let b = balanced_bounds(&offsets, n, 2);
        assert_eq!(b.len(), 2);
        let (w0, w1) = (work(b[0].1) - work(b[0].0), work(n) - work(b[1].0));
        assert!(w0.abs_diff(w1) <= block_max, "{w0} {w1}");
        // fewer particles than a block: one range
        assert_eq!(balanced_bounds(&offsets[..101], 100, 4), vec![(0, 100)]);
    }

    #[test]
    fn creeping_out_of_the_box_is_caught_without_a_rebuild() {
        // skin 2 mm: the list stays fresh while a particle creeps 0.5 mm
        // out through the right face (the advance pass tests only the
        // particles near a face); a second one far inside stays
        let mut prm = params(vec![]);
        prm.skin = 0.002;
        let mut p = Particles::new();
        p.push(
            ParticleInit::new(DVec2::new(0.9998, 0.5), 0.01, 1.0).with_vel(DVec2::new(0.5, 0.0)),
        );
        p.push(ParticleInit::new(DVec2::new(0.5, 0.5), 0.01, 1.0).with_vel(DVec2::new(0.5, 0.0)));
        let mut sim = Simulation::new(prm, p).unwrap();
        let near: Vec<u64> = (sim.list.box_particles().iter())
            .map(|&i| sim.particles.id[i as usize])
            .collect();
        assert_eq!(near, [0]);
        let builds = sim.list_builds();
        sim.run(10).unwrap(); // 0.5 mm: crosses at step 5
        assert_eq!(
            sim.list_builds(),
            builds + 1,
            "rebuilt only after the removal"
        );
        assert_eq!(sim.escapes().len(), 1);
        assert_eq!(sim.escapes()[0].id, 0);
        assert_eq!(sim.escapes()[0].step, 5);
        assert_eq!(sim.escapes()[0].through, EscapeRoute::Box);
    }

    #[test]
    fn an_outlet_discharges_the_particles_entering_it() {
        // particles falling under gravity onto an outlet strip [0, 1] x
        // [0.1, 0.2]: one 0.05 m above it, one 0.1 m above it, and one
        // far above that stays
        let mut prm = params(vec![]);
        prm.skin = 0.01;
        prm.fields.gravity = DVec2::new(0.0, -10.0);
        prm.outlets = vec![crate::wall::Outlet {
            min: DVec2::new(0.0, 0.1),
            max: DVec2::new(1.0, 0.2),
        }];
        let mut p = Particles::new();
        p.push(ParticleInit::new(DVec2::new(0.3, 0.25), 0.01, 2.0));
        p.push(ParticleInit::new(DVec2::new(0.6, 0.3), 0.01, 3.0));
        p.push(ParticleInit::new(DVec2::new(0.8, 0.9), 0.01, 1.0));
        let mut sim = Simulation::new(prm, p).unwrap();
        let e0 = sim.energies().total();
        // free fall of 0.05 m: t = 0.1 s = 1000 steps; 0.1 m: 1414 steps
        sim.run(1000).unwrap();
        assert!(sim.escapes().is_empty(), "0.05 m takes 0.1 s");
        sim.run(10).unwrap();
        assert_eq!(sim.discharged(), vec![(1, 2.0)]);
        sim.run(420).unwrap();
        assert_eq!(sim.discharged(), vec![(2, 5.0)]);
        let e = &sim.escapes()[1];
        assert_eq!((e.id, e.through, e.mass), (1, EscapeRoute::Outlet(0), 3.0));
        assert!((e.step as i64 - 1415).abs() <= 1, "step {}", e.step);
        assert_eq!(sim.particles.len(), 1);
        // their energy went to `removed`: the ledger still closes
        let en = sim.energies();
        assert!(en.removed > 0.0);
        // measured: 2.0e-14 of the total
        assert!(
            (en.total() - e0).abs() < 2e-13 * e0.abs(),
            "{} vs {e0}",
            en.total()
        );
    }

    #[test]
    fn leaving_the_box_is_an_escape_not_a_crash() {
        let mut p = Particles::new();
        p.push(ParticleInit::new(DVec2::new(0.5, 0.5), 0.01, 1.0).with_vel(DVec2::new(100.0, 0.0)));
        p.push(ParticleInit::new(DVec2::new(0.2, 0.2), 0.01, 1.0));
        let mut sim = Simulation::new(params(vec![]), p).unwrap();
        sim.run(100).unwrap();
        assert_eq!(sim.escapes().len(), 1);
        assert_eq!(sim.escapes()[0].id, 0);
        assert_eq!(sim.escapes()[0].through, EscapeRoute::Box);
        assert_eq!(sim.particles.len(), 1);
        assert_eq!(sim.sample().escaped, 1);
    }

    #[test]
    fn electric_field_accelerates_charges() {
        let mut p = Particles::new();
        let mut q = ParticleInit::new(DVec2::new(0.5, 0.5), 0.01, 2.0);
        q.charge = 1e-3;
        p.push(q);
        let mut prm = params(vec![]);
        prm.fields.electric = DVec2::new(0.0, 100.0);
        let mut sim = Simulation::new(prm, p).unwrap();
        sim.run(1000).unwrap();
        // a = qE/m = 0.05 m/s^2, t = 0.1 s: v = 5e-3 m/s, y = 0.5 + a t^2/2
        let v = sim.particles.vel[0].y;
        assert!((v - 5e-3).abs() < 1e-12, "{v}");
        assert!((sim.particles.pos[0].y - (0.5 + 0.5 * 0.05 * 0.01)).abs() < 1e-12);
        let e = sim.energies();
        // potential -qE.x: ledger closes exactly for a uniform field under Verlet
        let e0 = -1e-3 * 100.0 * 0.5;
        assert!((e.kinetic + e.potential - e0).abs() < 1e-12);
    }

    #[test]
    fn custom_body_force_is_applied() {
        struct Spring;
        impl BodyForce<D2> for Spring {
            fn force(&self, p: &BodyInput<DVec2>) -> DVec2 {
                -(p.pos - DVec2::splat(0.5)) * 4.0
            }
            fn potential(&self, p: &BodyInput<DVec2>) -> f64 {
                2.0 * (p.pos - DVec2::splat(0.5)).length_squared()
            }
        }
        let mut p = Particles::new();
        p.push(ParticleInit::new(DVec2::new(0.6, 0.5), 0.01, 1.0));
        let mut sim = Simulation::new(params(vec![]), p).unwrap();
        sim.add_body_force(Box::new(Spring));
        sim.refresh();
        let e0 = sim.energies().total();
        // omega = 2: quarter period pi/4
        let n = (std::f64::consts::FRAC_PI_4 / 1e-4).round() as u64;
        sim.run(n).unwrap();
        assert!((sim.particles.pos[0].x - 0.5).abs() < 1e-4);
        let drift = (sim.energies().total() - e0).abs() / e0;
        // Verlet's energy error is bounded by ~ (omega dt)^2 / 4 = 1e-8 here
        assert!(drift < 2e-8, "relative energy error {drift}");
    }

    #[test]
    fn cell_smaller_than_diameter_is_refused() {
        let mut p = Particles::new();
        p.push(ParticleInit::new(DVec2::new(0.5, 0.5), 0.1, 1.0));
        let mut prm = params(vec![]);
        prm.search = SearchKind::CellGrid {
            cell_size: Some(0.15),
        };
        assert!(matches!(
            Simulation::new(prm, p),
            Err(SetupError::CellTooSmall { .. })
        ));
    }

    #[test]
    fn a_non_finite_spin_stops_the_step_that_makes_it() {
        // frictional discs, velocity Verlet: the advance pass gives the
        // half-kick of rotation. A NaN angular velocity stops the first
        // step, also when another particle escapes in the same step (the
        // escape's position test must not overwrite the spin's)
        for escape in [false, true] {
            let speed = if escape { 500.0 } else { 0.0 };
            let text = format!(
                r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [1.0, 1.0]
[time]
dt = 1e-4
steps = 1
[search]
skin = 0.02
[contact.particle]
law = "linear"
k_r = 1e3
friction = 0.5
[body_forces]
gravity = [0.0, 0.0]
[[particles]]
source = "lattice"
origin = [0.5, 0.5]
counts = [1, 1]
radius = 0.01
mass = 1.0
[[particles]]
source = "lattice"
origin = [0.985, 0.5]
counts = [1, 1]
radius = 0.01
mass = 1.0
velocity = [{speed}, 0.0]
"#
            );
            let scenario = crate::scenario::load_str(&text, "spin.toml", std::path::Path::new("."));
            let crate::scenario::AnyScenario::D2(setup) = scenario.unwrap() else {
                panic!("a 2D scenario")
            };
            let mut sim = setup.simulation().unwrap();
            assert_eq!(sim.kernel, Kernel::Granular);
            let a = sim.particles.pos.iter().position(|x| x.x < 0.6).unwrap();
            sim.particles.omega[a] = f64::NAN;
            let err = sim.step().unwrap_err();
            let id = sim.particles.id[a];
            assert!(
                matches!(err, StepError::NonFinite { step: 1, id: i, .. } if i == id),
                "escape {escape}: {err}"
            );
        }
    }

    #[test]
    fn nan_velocity_stops_with_a_diagnosis() {
        // far from the box faces, with and without a skin: the advance
        // pass does not test this particle against the box, its
        // displacement sum catches the non-finite position
        for (v, skin) in [(f64::NAN, 0.0), (f64::NAN, 0.002), (f64::INFINITY, 0.002)] {
            let mut p = Particles::new();
            p.push(ParticleInit::new(DVec2::new(0.5, 0.5), 0.01, 1.0).with_vel(DVec2::new(v, 0.0)));
            let mut prm = params(vec![]);
            prm.skin = skin;
            let mut sim = Simulation::new(prm, p).unwrap();
            assert!(sim.list.box_particles().is_empty());
            let err = sim.step().unwrap_err();
            assert!(
                matches!(err, StepError::NonFinite { id: 0, step: 1, .. }),
                "{v} {skin}: {err}"
            );
            assert!(err.to_string().contains("try dt <="));
        }
    }
}
