//! The simulation: state, one time step, energy ledger and blow-up checks.
//!
//! One step, top to bottom: integrator first half → finiteness check →
//! removal of escaped particles → contact search → forces (body forces, pair
//! contacts, wall contacts) → integrator second half → overlap check.

use crate::body::{BodyForce, BodyInput, Fields};
use crate::contact::{NormalLaw, pair_geometry};
use crate::integrate::{self, Integrator};
use crate::math::{Dim, Vector};
use crate::neighbor::{CellGrid, GridError, Pair, Search};
use crate::particles::{Particles, retain_vec};
use crate::wall::Plane;

/// Which contact search to use.
#[derive(Clone, Copy, Debug, PartialEq)]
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
#[derive(Clone, Debug)]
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
    /// A step whose largest relative overlap ξ / min(R1, R2) exceeds this
    /// stops the run with [`StepError::RunawayOverlap`].
    pub overlap_limit: f64,
}

/// A mobile particle that left the box or tunnelled through a wall.
#[derive(Clone, Copy, Debug, PartialEq)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EscapeRoute {
    /// Its centre left the box.
    Box,
    /// Its centre crossed analytic wall number `n` (0-based).
    Wall(usize),
}

/// The energy ledger (J), SPEC §1.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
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
#[derive(Clone, Copy, Debug, Default, PartialEq)]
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
        "grid cell size {cell} m is smaller than 2 R_max = {two_r} m: contacts would be missed"
    )]
    CellTooSmall {
        /// Requested cell side (m).
        cell: f64,
        /// Largest particle diameter (m).
        two_r: f64,
    },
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

#[derive(Clone, Copy, Debug, Default)]
struct Worst {
    overlap: f64,
    rel: f64,
    /// slot of a particle in the worst (relative) contact, and its partner
    slot: usize,
    partner: Partner,
}

#[derive(Clone, Copy, Debug, Default)]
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
    pairs: Vec<Pair>,
    custom: Vec<Box<dyn BodyForce<D>>>,
    x_prev: Vec<D::Vector>,
    v_prev: Vec<D::Vector>,
    /// displacement of each particle over the last step
    disp: Vec<D::Vector>,
    /// non-elastic (dashpot) part of each particle's contact force
    f_damp: Vec<D::Vector>,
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
}

impl<D: Dim> Simulation<D> {
    /// Builds the simulation and evaluates the forces of the initial state.
    /// Mobile particles already outside the box or behind a wall are removed
    /// as escapes of step 0.
    pub fn new(params: SimParams<D>, particles: Particles<D>) -> Result<Self, SetupError> {
        if !(params.dt > 0.0 && params.dt.is_finite()) {
            return Err(SetupError::BadTimeStep(params.dt));
        }
        let two_r = 2.0 * particles.max_radius();
        let search = match params.search {
            SearchKind::BruteForce => Search::BruteForce,
            SearchKind::CellGrid { cell_size } => {
                let cell = cell_size.unwrap_or(two_r.max(f64::MIN_POSITIVE));
                if cell < two_r {
                    return Err(SetupError::CellTooSmall { cell, two_r });
                }
                let cell = if cell > 0.0 {
                    cell
                } else {
                    // no particles: any cell size will do
                    (params.box_max - params.box_min).length()
                };
                Search::CellGrid(Box::new(CellGrid::new(
                    params.box_min,
                    params.box_max,
                    cell,
                )?))
            }
        };
        let mut sim = Self {
            particles,
            params,
            search,
            pairs: Vec::new(),
            custom: Vec::new(),
            x_prev: Vec::new(),
            v_prev: Vec::new(),
            disp: Vec::new(),
            f_damp: Vec::new(),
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
        };
        sim.suggested_dt = sim.estimate_contact_time() / 50.0;
        sim.remove_escaped();
        sim.compute_forces();
        Ok(sim)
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

    /// The touching pairs of the last force evaluation (slots, `i < j`).
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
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
        let p = &mut self.particles;
        self.disp.resize(p.len(), D::Vector::ZERO);
        let disp = &mut self.disp;
        let integrator = self.params.integrator;
        if integrator == Integrator::CentralDifference && !self.started {
            // start-up: one velocity-Verlet step, remembering the state
            self.x_prev.clone_from(&p.pos);
            self.v_prev.clone_from(&p.vel);
        }
        let verlet = integrator == Integrator::VelocityVerlet
            || (integrator == Integrator::CentralDifference && !self.started);
        self.started = true;
        let finite = if verlet {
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
        let escaped = self.remove_escaped();
        self.compute_forces();
        let p = &mut self.particles;
        if verlet {
            integrate::verlet_second_half(&mut p.vel, &p.force, &p.inv_mass, dt);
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

    /// Removes mobile particles outside the box or behind an analytic wall.
    fn remove_escaped(&mut self) -> usize {
        let p = &self.particles;
        let (lo, hi) = (self.params.box_min, self.params.box_max);
        self.keep.clear();
        let mut removed = 0;
        for i in 0..p.len() {
            let mut route = None;
            if !p.frozen[i] {
                let x = p.pos[i];
                if (0..D::DIM).any(|k| !(x.get(k) >= lo.get(k) && x.get(k) <= hi.get(k))) {
                    route = Some(EscapeRoute::Box);
                } else if let Some(w) = self.params.walls.iter().position(|w| w.distance(x) < 0.0) {
                    route = Some(EscapeRoute::Wall(w));
                }
            }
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

    /// Contact search, then body, pair and wall forces; updates the elastic
    /// energy, the dissipated energy and the per-step overlap maxima.
    ///
    /// The dissipated energy is the work of the dashpot forces along the
    /// step's displacements, by the trapezoidal rule:
    /// `ΔW = −½ Σ_i (F_d,i(t) + F_d,i(t+Δt))·Δx_i`. With velocity Verlet this
    /// matches the discrete change of kinetic energy up to a bounded term
    /// (no drift), so the ledger closes to O(Δt²).
    fn compute_forces(&mut self) {
        self.search.pairs(&self.particles, &mut self.pairs);
        let p = &mut self.particles;
        let n = p.len();
        let first = self.step == 0 || self.disp.len() != n;
        self.f_damp.resize(n, D::Vector::ZERO);
        self.disp.resize(n, D::Vector::ZERO);
        let mut work_old = 0.0;
        if !first {
            for i in 0..n {
                work_old += self.f_damp[i].dot(self.disp[i]);
            }
        }
        self.f_damp.iter_mut().for_each(|f| *f = D::Vector::ZERO);
        let f_damp = &mut self.f_damp;
        let fields = self.params.fields;
        for i in 0..p.len() {
            p.force[i] = if p.frozen[i] {
                D::Vector::ZERO
            } else {
                fields.gravity * p.mass[i] + fields.electric * p.charge[i]
            };
        }
        if !self.custom.is_empty() {
            for i in 0..p.len() {
                if p.frozen[i] {
                    continue;
                }
                let input = BodyInput {
                    id: p.id[i],
                    pos: p.pos[i],
                    vel: p.vel[i],
                    mass: p.mass[i],
                    charge: p.charge[i],
                    time: self.time,
                };
                for f in &self.custom {
                    p.force[i] += f.force(&input);
                }
            }
        }
        let mut elastic = 0.0;
        let mut worst = Worst::default();
        let mut contacts = 0;
        let (pl, wl) = (&self.params.particle_law, &self.params.wall_law);
        for &[a, b] in &self.pairs {
            let (i, j) = (a as usize, b as usize);
            let Some(g) = pair_geometry(
                p.pos[i],
                p.pos[j],
                p.radius[i],
                p.radius[j],
                p.vel[i],
                p.vel[j],
                p.inv_mass[i],
                p.inv_mass[j],
            ) else {
                continue;
            };
            let law = if p.frozen[i] || p.frozen[j] { wl } else { pl };
            let f = law.eval_geometry(&g);
            let fv = g.normal * f.f_n;
            p.force[i] += fv;
            p.force[j] -= fv;
            let fd = g.normal * f.f_damp;
            f_damp[i] += fd;
            f_damp[j] -= fd;
            elastic += f.elastic_energy;
            contacts += 1;
            worst.overlap = worst.overlap.max(g.overlap);
            // against a frozen (wall) particle the overlap is measured
            // relative to the mobile particle, as against an analytic wall
            let r_ref = if p.frozen[i] {
                p.radius[j]
            } else if p.frozen[j] {
                p.radius[i]
            } else {
                p.radius[i].min(p.radius[j])
            };
            let rel = g.overlap / r_ref;
            if rel > worst.rel {
                worst.rel = rel;
                (worst.slot, worst.partner) = if p.frozen[i] {
                    (j, Partner::Particle(i))
                } else {
                    (i, Partner::Particle(j))
                };
            }
        }
        for (k, w) in self.params.walls.iter().enumerate() {
            #[allow(clippy::needless_range_loop)] // several arrays by slot
            for i in 0..p.len() {
                if p.frozen[i] {
                    continue;
                }
                let Some(g) = w.geometry(p.pos[i], p.radius[i], p.vel[i], p.mass[i]) else {
                    continue;
                };
                let f = wl.eval_geometry(&g);
                p.force[i] += g.normal * f.f_n;
                f_damp[i] += g.normal * f.f_damp;
                elastic += f.elastic_energy;
                contacts += 1;
                worst.overlap = worst.overlap.max(g.overlap);
                let rel = g.overlap / p.radius[i];
                if rel > worst.rel {
                    worst.rel = rel;
                    worst.slot = i;
                    worst.partner = Partner::Wall(k);
                }
            }
        }
        if !first {
            let mut work_new = 0.0;
            for i in 0..n {
                work_new += self.f_damp[i].dot(self.disp[i]);
            }
            self.dissipated -= 0.5 * (work_old + work_new);
        }
        self.elastic = elastic;
        self.contacts = contacts;
        self.worst_step = worst;
        if self.step == 0 {
            self.interval_overlap = worst.overlap;
            self.interval_rel = worst.rel;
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
            overlap_limit: 0.5,
        }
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
        let mut p = Particles::new();
        p.push(
            ParticleInit::new(DVec2::new(0.5, 0.5), 0.01, 1.0).with_vel(DVec2::new(f64::NAN, 0.0)),
        );
        let mut sim = Simulation::new(params(vec![]), p).unwrap();
        let err = sim.step().unwrap_err();
        assert!(
            matches!(err, StepError::NonFinite { id: 0, step: 1, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("try dt <="));
    }
}
