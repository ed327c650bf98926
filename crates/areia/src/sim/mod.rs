//! The simulation: state, one time step, energy ledger and blow-up checks.
//!
//! One step, top to bottom: the advance pass (integrator first half, escape
//! and list tests, body forces) → finiteness check → removal of escaped
//! particles → pair-list rebuild if stale → the scatter pass (pair and wall
//! forces, integrator second half, ledger work) → overlap check. The two
//! passes are in the private `passes` module.

use crate::body::{BodyForce, BodyInput, Fields};
use crate::contact::{LawKernel, LinearKernel, NormalLaw};
use crate::integrate::{self, Integrator};
use crate::math::{Dim, Vector};
use crate::neighbor::{CellGrid, GridError, Pair, Search};
use crate::pairlist::{Bounds, PairList, moved_too_far};
use crate::particles::{Particles, permute_vec, retain_vec};
use crate::wall::Plane;
use passes::TALLY_BLOCK;
use rayon::prelude::*;

mod passes;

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
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct SimParams<D: Dim> {
    /// Lower corner of the box (m). Mobile particles whose centre leaves the
    /// box are removed and counted as escaped.
    pub box_min: D::Vector,
    /// Upper corner of the box (m).
    pub box_max: D::Vector,
    /// Time step Δt (s).
    pub dt: f64,
    /// Time integrator.
    pub integrator: Integrator,
    /// Law between two mobile particles.
    pub particle_law: NormalLaw,
    /// Law between a mobile particle and an analytic wall or a frozen particle.
    pub wall_law: NormalLaw,
    /// Uniform body-force fields.
    pub fields: Fields<D::Vector>,
    /// Analytic walls.
    pub walls: Vec<Plane<D::Vector>>,
    /// Contact search.
    pub search: SearchKind,
    /// Verlet skin (m): the pair list holds pairs closer than
    /// `R_i + R_j + skin` and is rebuilt when a particle has moved more than
    /// `skin / 2`. 0 rebuilds it at every step (the report's scheme).
    pub skin: f64,
    /// A step whose largest relative overlap ξ / min(R1, R2) exceeds this
    /// stops the run with [`StepError::RunawayOverlap`].
    pub overlap_limit: f64,
}

impl<D: Dim> SimParams<D> {
    /// The walls and the box, as the pair list keeps them.
    pub fn bounds(&self) -> Bounds<'_, D::Vector> {
        Bounds {
            walls: &self.walls,
            box_min: self.box_min,
            box_max: self.box_max,
        }
    }
}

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
    /// Why: `"box"` (left the box) or `"wall N"` (crossed analytic wall N).
    pub through: EscapeRoute,
}

/// How a particle escaped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EscapeRoute {
    /// Its centre left the box.
    Box,
    /// Its centre crossed analytic wall number `n` (0-based).
    Wall(usize),
}

/// The energy ledger (J), SPEC §1.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Energies {
    /// Σ ½ m v² over mobile particles.
    pub kinetic: f64,
    /// Σ (−m g·x − q E·x) + user potentials, over mobile particles.
    pub potential: f64,
    /// Σ k_r ξ^{β+1}/(β+1) over contacts.
    pub elastic: f64,
    /// Energy removed by the dashpots since the start.
    pub dissipated: f64,
}

impl Energies {
    /// kinetic + potential + elastic + dissipated: conserved by the exact
    /// dynamics.
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential + self.elastic + self.dissipated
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
}

/// Why a step failed. The state is left as it was after the failing step.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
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
}

/// What one step did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Number of particles removed in this step.
    pub escaped: usize,
}

/// The complete mutable state of a [`Simulation`], for checkpoints: with
/// the same parameters, [`Simulation::from_state`] continues bit for bit.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct SimState<D: Dim> {
    particles: Particles<D>,
    pairs: Vec<Pair>,
    list_ref_pos: Vec<D::Vector>,
    list_builds: u64,
    x_prev: Vec<D::Vector>,
    v_prev: Vec<D::Vector>,
    disp: Vec<D::Vector>,
    work_next: f64,
    work_generation: u64,
    started: bool,
    step: u64,
    time: f64,
    elastic: f64,
    dissipated: f64,
    contacts: usize,
    worst_step: Worst,
    interval_overlap: f64,
    interval_rel: f64,
    escapes: Vec<Escape<D::Vector>>,
    suggested_dt: f64,
    /// the cell side resolved when the run started (2 R_max + skin of the
    /// particles then): later escapes change R_max, the grid must not
    cell_size: Option<f64>,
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
}

#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Worst {
    overlap: f64,
    rel: f64,
    /// slot of a particle in the worst (relative) contact, and its partner
    slot: usize,
    partner: Partner,
}

#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
enum Partner {
    #[default]
    None,
    Particle(usize),
    Wall(usize),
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
    x_prev: Vec<D::Vector>,
    v_prev: Vec<D::Vector>,
    /// displacement of each particle over the last step (integrators
    /// other than velocity Verlet)
    disp: Vec<D::Vector>,
    /// scratch of the scatter pass: dashpot part of each particle's contact
    /// force, all zero between passes
    f_damp: Vec<D::Vector>,
    /// work of the current dashpot forces along the next step's
    /// displacement, predicted at the end of the scatter pass
    work_next: f64,
    /// particle generation at that prediction
    work_generation: u64,
    started: bool,
    step: u64,
    time: f64,
    elastic: f64,
    dissipated: f64,
    contacts: usize,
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
    /// scratch: per tally block sums of the scatter pass
    tallies: Vec<Tally>,
}

impl<D: Dim> Simulation<D> {
    /// Builds the simulation and evaluates the forces of the initial state.
    /// Mobile particles already outside the box or behind a wall are removed
    /// as escapes of step 0.
    pub fn new(params: SimParams<D>, particles: Particles<D>) -> Result<Self, SetupError> {
        let (search, cell_size) = Self::make_search(&params, &particles, None)?;
        let mut sim = Self {
            particles,
            params,
            search,
            cell_size,
            list: PairList::new(),
            custom: Vec::new(),
            x_prev: Vec::new(),
            v_prev: Vec::new(),
            disp: Vec::new(),
            f_damp: Vec::new(),
            work_next: 0.0,
            work_generation: 0,
            started: false,
            step: 0,
            time: 0.0,
            elastic: 0.0,
            dissipated: 0.0,
            contacts: 0,
            worst_step: Worst::default(),
            interval_overlap: 0.0,
            interval_rel: 0.0,
            escapes: Vec::new(),
            keep: Vec::new(),
            suggested_dt: f64::INFINITY,
            active: 0,
            vel_next: Vec::new(),
            tallies: Vec::new(),
        };
        sim.suggested_dt = sim.estimate_contact_time() / 50.0;
        sim.remove_escaped();
        sim.compute_forces();
        Ok(sim)
    }

    /// The state, for a checkpoint.
    pub fn state(&self) -> SimState<D> {
        SimState {
            particles: self.particles.clone(),
            pairs: self.list.pairs().to_vec(),
            list_ref_pos: self.list.ref_pos().to_vec(),
            list_builds: self.list.builds(),
            x_prev: self.x_prev.clone(),
            v_prev: self.v_prev.clone(),
            disp: self.disp.clone(),
            work_next: self.work_next,
            work_generation: self.work_generation,
            started: self.started,
            step: self.step,
            time: self.time,
            elastic: self.elastic,
            dissipated: self.dissipated,
            contacts: self.contacts,
            worst_step: self.worst_step,
            interval_overlap: self.interval_overlap,
            interval_rel: self.interval_rel,
            escapes: self.escapes.clone(),
            suggested_dt: self.suggested_dt,
            cell_size: self.cell_size,
        }
    }

    /// Continues from a saved state with the same parameters; the forces
    /// are those stored with the particles, so the next [`Self::step`] is
    /// exactly the step the original run would have taken.
    pub fn from_state(params: SimParams<D>, s: SimState<D>) -> Result<Self, SetupError> {
        let (search, cell_size) = Self::make_search(&params, &s.particles, s.cell_size)?;
        let mut list = PairList::new();
        list.restore(
            s.pairs,
            s.list_ref_pos,
            s.list_builds,
            &s.particles,
            params.bounds(),
            params.skin,
        );
        let mut sim = Self {
            particles: s.particles,
            params,
            search,
            cell_size,
            list,
            custom: Vec::new(),
            x_prev: s.x_prev,
            v_prev: s.v_prev,
            disp: s.disp,
            f_damp: Vec::new(),
            work_next: s.work_next,
            work_generation: s.work_generation,
            started: s.started,
            step: s.step,
            time: s.time,
            elastic: s.elastic,
            dissipated: s.dissipated,
            contacts: s.contacts,
            worst_step: s.worst_step,
            interval_overlap: s.interval_overlap,
            interval_rel: s.interval_rel,
            escapes: s.escapes,
            keep: Vec::new(),
            suggested_dt: s.suggested_dt,
            active: 0,
            vel_next: Vec::new(),
            tallies: Vec::new(),
        };
        sim.active = active_len(&sim.particles);
        Ok(sim)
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
        let two_r = 2.0 * particles.max_radius() + params.skin;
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
                let grid = CellGrid::new(params.box_min, params.box_max, cell)?;
                (Search::CellGrid(Box::new(grid)), Some(cell))
            }
        };
        Ok(search)
    }

    /// Adds a user-defined body force (acts from the next force evaluation).
    pub fn add_body_force(&mut self, f: Box<dyn BodyForce<D>>) {
        self.custom.push(f);
    }

    /// Re-evaluates forces and energies of the current state (after the
    /// state or the body forces were changed through the API).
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

    /// How many times the pair list has been built.
    pub fn list_builds(&self) -> u64 {
        self.list.builds()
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

    /// The diagnostics of the current state without resetting the interval
    /// maxima.
    pub fn peek_sample(&self) -> Sample {
        Sample {
            step: self.step,
            time: self.time,
            energies: self.energies(),
            max_overlap: self.interval_overlap,
            max_overlap_rel: self.interval_rel,
            contacts: self.contacts,
            particles: self.particles.mobile_count(),
            escaped: self.escapes.len(),
        }
    }

    /// The energy ledger of the current state.
    pub fn energies(&self) -> Energies {
        let p = &self.particles;
        let (g, e) = (self.params.fields.gravity, self.params.fields.electric);
        let mut kinetic = 0.0;
        let mut potential = 0.0;
        for i in 0..p.len() {
            if p.frozen[i] {
                continue;
            }
            kinetic += 0.5 * p.mass[i] * p.vel[i].length_squared();
            potential -= p.mass[i] * g.dot(p.pos[i]) + p.charge[i] * e.dot(p.pos[i]);
            if !self.custom.is_empty() {
                let input = self.body_input(i);
                potential += self.custom.iter().map(|f| f.potential(&input)).sum::<f64>();
            }
        }
        Energies {
            kinetic,
            potential,
            elastic: self.elastic,
            dissipated: self.dissipated,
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
        let dt = self.params.dt;
        let integrator = self.params.integrator;
        // velocity Verlet moves the particles inside the advance pass, and
        // its displacement is v_half Δt, known there: it needs no array
        let vv = integrator == Integrator::VelocityVerlet;
        let n = self.particles.len();
        // particles added or removed through the API since the last force
        // evaluation: the predicted work does not apply, the ledger skips it
        let fresh = self.work_generation != self.particles.generation();
        let work_old = self.work_next;
        self.f_damp.resize(n, D::Vector::ZERO);
        self.disp.resize(if vv { 0 } else { n }, D::Vector::ZERO);
        let p = &mut self.particles;
        let disp = &mut self.disp;
        if integrator == Integrator::CentralDifference && !self.started {
            // start-up: one velocity-Verlet step, remembering the state
            self.x_prev.clone_from(&p.pos);
            self.v_prev.clone_from(&p.vel);
        }
        let verlet = vv || (integrator == Integrator::CentralDifference && !self.started);
        self.started = true;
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
                &mut self.x_prev,
                &mut self.v_prev,
                disp,
                &p.force,
                &p.inv_mass,
                dt,
            )
        };
        self.step += 1;
        self.time = self.step as f64 * dt;
        let advanced = self.advance(vv);
        // the advance pass flags a non-finite position as an escape
        if advanced.escaped && vv {
            finite = self.particles.pos.iter().all(|x| x.is_finite());
        }
        if !finite {
            let p = &self.particles;
            let i = (0..p.len())
                .find(|&i| !(p.pos[i].is_finite() && p.vel[i].is_finite()))
                .unwrap_or(0);
            return Err(StepError::NonFinite {
                step: self.step,
                time: self.time,
                id: p.id.get(i).copied().unwrap_or(0),
                suggested_dt: self.suggested_dt,
            });
        }
        let generation = self.particles.generation();
        let mut stale = self.list.changed(&self.particles.pos, generation)
            || moved_too_far(advanced.max_sq, self.params.skin);
        // the advance pass tests only each particle's candidate walls: a
        // particle can cross another one only by moving farther than the
        // skin allows, which makes the list stale, and then all are tested
        let escaped = if advanced.escaped || stale {
            self.remove_escaped()
        } else {
            0
        };
        stale |= escaped > 0;
        if stale {
            self.rebuild_list();
        }
        // velocity Verlet's closing half-kick happens inside the scatter pass
        let work_new = self.scatter(verlet.then_some(0.5 * dt));
        if !fresh {
            self.dissipated -= 0.5 * (work_old + work_new);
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
                id: p.id[w.slot],
                other,
                rel: w.rel,
                limit: self.params.overlap_limit,
                suggested_dt: self.suggested_dt,
            });
        }
        Ok(StepReport { escaped })
    }

    /// Runs `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), StepError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// How a mobile particle at `x` has escaped, if it has: its centre is
    /// outside the box, or behind an analytic wall.
    #[inline]
    fn escape_route(&self, x: D::Vector) -> Option<EscapeRoute> {
        let (lo, hi) = (self.params.box_min, self.params.box_max);
        if (0..D::DIM).any(|k| !(x.get(k) >= lo.get(k) && x.get(k) <= hi.get(k))) {
            return Some(EscapeRoute::Box);
        }
        self.params
            .walls
            .iter()
            .position(|w| w.distance(x) < 0.0)
            .map(EscapeRoute::Wall)
    }

    /// Removes mobile particles outside the box or behind an analytic wall.
    fn remove_escaped(&mut self) -> usize {
        let p = &self.particles;
        self.keep.clear();
        let mut removed = 0;
        for i in 0..p.len() {
            let route = if p.frozen[i] {
                None
            } else {
                self.escape_route(p.pos[i])
            };
            if let Some(through) = route {
                removed += 1;
                self.escapes.push(Escape {
                    id: p.id[i],
                    step: self.step,
                    time: self.time,
                    pos: p.pos[i],
                    vel: p.vel[i],
                    through,
                });
            }
            self.keep.push(route.is_none());
        }
        if removed > 0 {
            self.particles.retain(&self.keep);
            retain_vec(&mut self.disp, &self.keep);
            retain_vec(&mut self.f_damp, &self.keep);
            if !self.x_prev.is_empty() {
                retain_vec(&mut self.x_prev, &self.keep);
                retain_vec(&mut self.v_prev, &self.keep);
            }
        }
        removed
    }

    /// Reorders the particles by cell (with a skin: rebuilds are rare, and
    /// neighbours in space become neighbours in memory), then rebuilds the
    /// pair list.
    fn rebuild_list(&mut self) {
        let skin = self.params.skin;
        if let Search::CellGrid(grid) = &self.search
            && skin > 0.0
        {
            let order = grid.spatial_order(&self.particles);
            if order.iter().enumerate().any(|(i, &k)| k as usize != i) {
                self.particles.permute(&order);
                permute_vec(&mut self.f_damp, &order);
                permute_vec(&mut self.disp, &order);
                permute_vec(&mut self.x_prev, &order);
                permute_vec(&mut self.v_prev, &order);
            }
        }
        self.list.rebuild(
            &self.particles,
            &mut self.search,
            self.params.bounds(),
            skin,
        );
        self.active = active_len(&self.particles);
    }

    /// The advance pass ([`passes`]) over every particle.
    fn advance(&mut self, vv: bool) -> passes::Advanced {
        let unchanged = !self
            .list
            .changed(&self.particles.pos, self.particles.generation());
        // particles added since the list was built may lie beyond `active`
        let n = if unchanged {
            self.active
        } else {
            self.particles.len()
        };
        let Particles {
            pos,
            vel,
            force,
            mass,
            inv_mass,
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
            box_min: self.params.box_min,
            box_max: self.params.box_max,
            dt: self.params.dt,
            vv,
        };
        if parallel(n) {
            let len = passes::range_len(n, RANGES_PER_THREAD * rayon::current_num_threads());
            let xv = pos[..n].par_chunks_mut(len).zip(vel.par_chunks_mut(len));
            xv.zip(force.par_chunks_mut(len))
                .enumerate()
                .map(|(r, ((x, v), f))| a.range(r * len, x, v, f))
                .reduce(passes::Advanced::default, passes::Advanced::merge)
        } else {
            a.range(0, &mut pos[..n], vel, force)
        }
    }

    /// Forces and energies of the current state without a step: brings the
    /// pair list up to date, sets every force to its body force, then runs
    /// the scatter pass (no kick, no ledger work).
    fn compute_forces(&mut self) {
        let skin = self.params.skin;
        let p = &self.particles;
        let stale = if parallel(p.len()) {
            self.list.stale_par(&p.pos, p.generation(), skin)
        } else {
            self.list.stale(&p.pos, p.generation(), skin)
        };
        if stale {
            self.rebuild_list();
        }
        let n = self.particles.len();
        self.f_damp.resize(n, D::Vector::ZERO);
        let vv = self.params.integrator == Integrator::VelocityVerlet;
        self.disp.resize(if vv { 0 } else { n }, D::Vector::ZERO);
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
        }
        self.scatter(None);
        if self.step == 0 {
            self.interval_overlap = self.worst_step.overlap;
            self.interval_rel = self.worst_step.rel;
        }
    }

    /// The scatter pass ([`passes`]): pair and wall forces added to the body
    /// forces already in `force`, then, with `kick = Some(h)`, velocity
    /// Verlet's closing half-kick `v += F/m h`. Sets the elastic energy, the
    /// contact count and the step's worst overlap; returns the work of the
    /// new dashpot forces along the step's displacements and keeps their
    /// work along the next step's displacements (predicted from the state:
    /// `(v + F/m Δt/2) Δt` for velocity Verlet, `v Δt` for Euler,
    /// `x_prev + 2 v Δt − x` for the central difference, the same
    /// arithmetic as the step will do) for the next step's ledger.
    ///
    /// The dissipated energy is the work of the dashpot forces along the
    /// step's displacements, by the trapezoidal rule:
    /// `ΔW = −½ Σ_i (F_d,i(t) + F_d,i(t+Δt))·Δx_i`. With velocity Verlet this
    /// matches the discrete change of kinetic energy up to a bounded term
    /// (no drift), so the ledger closes to O(Δt²).
    fn scatter(&mut self, kick: Option<f64>) -> f64 {
        let (pl, wl) = (self.params.particle_law, self.params.wall_law);
        match (LinearKernel::new(&pl), LinearKernel::new(&wl)) {
            (Some(p), Some(w)) => self.scatter_with(p, w, kick),
            _ => self.scatter_with(pl, wl, kick),
        }
    }

    /// [`Self::scatter`] with the laws' kernels.
    fn scatter_with<L: LawKernel>(
        &mut self,
        particle_law: L,
        wall_law: L,
        kick: Option<f64>,
    ) -> f64 {
        // the list is up to date here, and so is `active`
        let n = self.active;
        self.tallies
            .resize(n.div_ceil(TALLY_BLOCK), Tally::default());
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
            disp: &self.disp,
            next: match self.params.integrator {
                Integrator::Euler => passes::Next::Euler,
                Integrator::CentralDifference if self.started => passes::Next::Central,
                _ => passes::Next::Verlet,
            },
            x_prev: &self.x_prev,
        };
        let damped = [&self.params.particle_law, &self.params.wall_law]
            .iter()
            .any(|l| l.is_damped() || l.repulsive_only);
        if parallel(n) {
            let len = passes::range_len(n, RANGES_PER_THREAD * rayon::current_num_threads());
            // the frozen tail is not visited: it keeps its (zero) velocities
            self.vel_next.resize(vel.len(), D::Vector::ZERO);
            self.vel_next[n..].copy_from_slice(&vel[n..]);
            let read = &*vel;
            let ff = force[..n]
                .par_chunks_mut(len)
                .zip(self.f_damp[..n].par_chunks_mut(len));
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
            let (fd, t) = (&mut self.f_damp, &mut self.tallies);
            if damped {
                s.range::<_, true>(0, n, force, fd, &mut v, t);
            } else {
                s.range::<_, false>(0, n, force, fd, &mut v, t);
            }
        }
        let mut t = Tally::default();
        for b in &self.tallies {
            t.merge(b);
        }
        self.elastic = t.elastic;
        self.contacts = t.contacts;
        self.worst_step = t.worst;
        self.work_next = t.work_next;
        self.work_generation = self.particles.generation();
        t.work_new
    }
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

/// Sums over one tally block of the scatter pass.
#[derive(Clone, Copy, Debug, Default)]
struct Tally {
    elastic: f64,
    contacts: usize,
    worst: Worst,
    /// work of the dashpot forces along the step's displacement
    work_new: f64,
    /// work of the dashpot forces along the next step's displacement
    work_next: f64,
}

impl Tally {
    /// Adds `o`, a later block: ties in the worst overlap keep the earlier.
    fn merge(&mut self, o: &Tally) {
        self.elastic += o.elastic;
        self.contacts += o.contacts;
        self.work_new += o.work_new;
        self.work_next += o.work_next;
        self.worst.overlap = self.worst.overlap.max(o.worst.overlap);
        if o.worst.rel > self.worst.rel {
            self.worst.rel = o.worst.rel;
            self.worst.slot = o.worst.slot;
            self.worst.partner = o.worst.partner;
        }
    }
}
/// Shortest contact duration expected (s): the head-on collision
/// ([`NormalLaw::collision`]) of the lightest mobile pair and of the
/// lightest mobile particle with a wall, at a speed scale
/// `max(max |v|, √(2 |g| H), 1e-3 m/s)` with H the box diagonal.
/// Infinite when there is no mobile particle.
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
    if !m_min.is_finite() {
        return f64::INFINITY;
    }
    let h = (params.box_max - params.box_min).length();
    let v = vmax
        .max((2.0 * params.fields.gravity.length() * h).sqrt())
        .max(1e-3);
    let pp = params.particle_law.collision(m_min / 2.0, r_min / 2.0, v);
    let pw = params.wall_law.collision(m_min, r_min, v);
    [pp.duration, pw.duration]
        .into_iter()
        .filter(|t| t.is_finite() && *t > 0.0)
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::Damping;
    use crate::math::D2;
    use crate::particles::ParticleInit;
    use glam::DVec2;

    fn params(walls: Vec<Plane<DVec2>>) -> SimParams<D2> {
        SimParams {
            box_min: DVec2::ZERO,
            box_max: DVec2::splat(1.0),
            dt: 1e-4,
            integrator: Integrator::VelocityVerlet,
            particle_law: NormalLaw::linear(1e3, Damping::None),
            wall_law: NormalLaw::linear(1e3, Damping::None),
            fields: Fields {
                gravity: DVec2::ZERO,
                electric: DVec2::ZERO,
            },
            walls,
            search: SearchKind::CellGrid { cell_size: None },
            skin: 0.0,
            overlap_limit: 0.5,
        }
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
