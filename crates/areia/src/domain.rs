//! Domain decomposition: the box cut into a grid of subdomains, each
//! owning the particles whose centres lie in it and holding ghost copies
//! of the particles within reach of its faces, as LAMMPS's `comm` does.
//!
//! This is the decomposition's engine; it runs its subdomains in one
//! process ([`Decomposed`]), one [`Simulation`] each, with the exchanges
//! between them as copies in memory. A transport between processes (MPI)
//! carries the same [`Parcel`]s.
//!
//! **Why the results do not depend on the cut.** A particle's force is the
//! sum of its contacts' forces in the order the pair list meets them, and
//! the list follows the slot order, which a list build sets by cell and
//! then id ([`crate::neighbor::CellGrid::spatial_order`]): a function of
//! the positions and ids alone, on a grid that every subdomain shares
//! (the whole box, one cell size). A subdomain with its ghosts holds every
//! partner its own particles can have (the ghost layer is `2 R_max + skin`
//! thick), sorted as the whole system would sort them, so each owned
//! particle meets the same contacts in the same order and its force has
//! the same bits. Ghosts take their owners' state after every step
//! (position, velocity, ω, force, torque), so their next advance is their
//! owners'. The list is rebuilt at the steps the whole system would
//! rebuild it (any subdomain stale, or any escape), and only then do
//! particles change owners, carrying every field and their contact
//! histories (keyed by ids, [`ContactStore`]). A pair seen by two
//! subdomains is computed in both from the same inputs, so its history is
//! the same in both ([`Decomposed::history_conflicts`] counts any that
//! differ; the tests require none).
//!
//! Supported: velocity Verlet, the cell grid, every contact law, analytic
//! and frozen-particle walls (at rest or moving), escapes and outlets,
//! periodic axes (cut or not). Not yet: inserters, rigid bodies, servo
//! walls, the other integrators (their per-particle history would have to
//! travel too), and the ledger terms summed inside the force pass (elastic
//! and spring energies, dissipation), which count a pair seen by two
//! subdomains twice: [`Decomposed::energies`] gives the kinetic, rotational
//! and potential energy of the owned particles only.

use rustc_hash::{FxHashMap, FxHashSet};

use crate::contact::store::ContactStore;
use crate::integrate::Integrator;
use crate::math::{Angular, Dim, Vector};
use crate::particles::Particles;
use crate::sim::{Escape, SearchKind, SetupError, SimParams, Simulation, StepError, StepReport};

/// A grid of `counts[0] × counts[1] (× counts[2])` subdomains of equal
/// size over the box; subdomain `(k₀, k₁, k₂)` has rank
/// `k₀ + c₀ (k₁ + c₁ k₂)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid<V: Vector> {
    counts: [usize; 3],
    lo: V,
    hi: V,
    periodic: [bool; 3],
}

impl<V: Vector> Grid<V> {
    /// The grid of `counts` subdomains (one entry per axis of the
    /// dimension, the rest ignored) over the box `[lo, hi]`.
    pub fn new(lo: V, hi: V, counts: [usize; 3], periodic: [bool; 3]) -> Result<Self, SetupError> {
        let dim = V::DIM;
        let mut c = [1; 3];
        for a in 0..dim {
            if counts[a] == 0 {
                return Err(SetupError::Decomposition(format!(
                    "subdomain counts {:?}: every count must be at least 1",
                    &counts[..dim]
                )));
            }
            c[a] = counts[a];
        }
        Ok(Self {
            counts: c,
            lo,
            hi,
            periodic,
        })
    }

    /// The grid of `n` subdomains whose faces between subdomains (and
    /// across periodic faces) have the least total area, as LAMMPS's
    /// `processors *` chooses; among equal areas, more cuts along the
    /// earlier axes.
    pub fn choose(lo: V, hi: V, n: usize, periodic: [bool; 3]) -> Result<Self, SetupError> {
        if n == 0 {
            return Err(SetupError::Decomposition("no subdomains".into()));
        }
        let dim = V::DIM;
        let len: Vec<f64> = (0..dim).map(|a| hi.get(a) - lo.get(a)).collect();
        let mut best: Option<(f64, [usize; 3])> = None;
        for c0 in (1..=n).filter(|c| n % c == 0) {
            let rest = n / c0;
            for c1 in (1..=rest).filter(|c| rest % c == 0) {
                let c2 = rest / c1;
                if dim == 2 && c2 != 1 {
                    continue;
                }
                let c = [c0, c1, c2];
                let area: f64 = (0..dim)
                    .map(|a| {
                        let faces = if periodic[a] && c[a] > 1 {
                            c[a]
                        } else {
                            c[a] - 1
                        };
                        let face: f64 = (0..dim).filter(|&b| b != a).map(|b| len[b]).product();
                        faces as f64 * face
                    })
                    .sum();
                // among equal areas, the most cuts on the earliest axis
                let better = best.is_none_or(|(b, bc)| {
                    area < b * (1.0 - 1e-12) || (area <= b * (1.0 + 1e-12) && c > bc)
                });
                if better {
                    best = Some((area, c));
                }
            }
        }
        let (_, c) = best.expect("n has the factorisation n x 1 x 1");
        Self::new(lo, hi, c, periodic)
    }

    /// The subdomain counts per axis.
    pub fn counts(&self) -> &[usize] {
        &self.counts[..V::DIM]
    }

    /// Number of subdomains.
    pub fn len(&self) -> usize {
        self.counts.iter().product()
    }

    /// True when the grid has no subdomain (never: counts are at least 1).
    pub fn is_empty(&self) -> bool {
        false
    }

    fn coords(&self, rank: usize) -> [usize; 3] {
        let [c0, c1, _] = self.counts;
        [rank % c0, (rank / c0) % c1, rank / (c0 * c1)]
    }

    /// The bounds of subdomain `rank` along axis `a`: `lo + L k / c` to
    /// `lo + L (k + 1) / c`.
    fn bounds(&self, rank: usize, a: usize) -> (f64, f64) {
        let k = self.coords(rank)[a];
        let c = self.counts[a] as f64;
        let (lo, l) = (self.lo.get(a), self.hi.get(a) - self.lo.get(a));
        (lo + l * (k as f64 / c), lo + l * ((k + 1) as f64 / c))
    }

    /// The box of subdomain `rank` (m).
    pub fn subdomain(&self, rank: usize) -> (V, V) {
        let (mut lo, mut hi) = (self.lo, self.hi);
        for a in 0..V::DIM {
            let (l, h) = self.bounds(rank, a);
            lo.set(a, l);
            hi.set(a, h);
        }
        (lo, hi)
    }

    /// The subdomain that owns a particle centred at `x`: along a periodic
    /// axis `x` is first wrapped into the box; outside the box (or not a
    /// number) the nearest subdomain along each axis.
    pub fn owner(&self, x: V) -> usize {
        let mut rank = 0;
        let mut stride = 1;
        for a in 0..V::DIM {
            let (lo, l) = (self.lo.get(a), self.hi.get(a) - self.lo.get(a));
            let mut t = (x.get(a) - lo) / l;
            if self.periodic[a] {
                t = t.rem_euclid(1.0);
            }
            let c = self.counts[a];
            let k = (t * c as f64).floor();
            let k = if k >= 1.0 { (k as usize).min(c - 1) } else { 0 };
            rank += k * stride;
            stride *= c;
        }
        rank
    }

    /// True when `x` lies within `w` of subdomain `rank` (through the
    /// periodic faces too): a particle there is a ghost of that subdomain.
    pub fn reaches(&self, rank: usize, x: V, w: f64) -> bool {
        (0..V::DIM).all(|a| {
            let (lo, hi) = self.bounds(rank, a);
            let inside = |y: f64| y >= lo - w && y <= hi + w;
            let y = x.get(a);
            if self.periodic[a] {
                let l = self.hi.get(a) - self.lo.get(a);
                inside(y) || inside(y - l) || inside(y + l)
            } else {
                inside(y)
            }
        })
    }
}

/// What one subdomain sends another at a list build: particles (every
/// field), which of them the receiver owns (the others are its ghosts),
/// and the contact histories of the pairs and wall contacts they are part
/// of.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Parcel<D: Dim> {
    /// The particles.
    pub particles: Particles<D>,
    /// Per particle: the receiver owns it.
    pub owned: Vec<bool>,
    /// The histories of their contacts, by ids.
    pub store: ContactStore<D::Vector>,
}

impl<D: Dim> Default for Parcel<D> {
    fn default() -> Self {
        Self {
            particles: Particles::new(),
            owned: Vec::new(),
            store: ContactStore::new(),
        }
    }
}

/// One subdomain's particles as assembled from the parcels it received.
struct Assembled<D: Dim> {
    particles: Particles<D>,
    owned: FxHashSet<u64>,
    /// the histories (the first copy of each)
    store: ContactStore<D::Vector>,
    /// copies that differed from the first
    conflicts: u64,
}

/// The state a ghost takes from its owner after every step.
struct GhostState<D: Dim> {
    slot: usize,
    pos: D::Vector,
    vel: D::Vector,
    omega: D::Angular,
    force: D::Vector,
    torque: D::Angular,
    unwrap: D::Vector,
}

struct Subdomain<D: Dim> {
    sim: Simulation<D>,
    /// the ids this subdomain owns (the other particles are ghosts)
    owned: FxHashSet<u64>,
    /// per ghost: its slot here, its owner's rank and slot there
    ghosts: Vec<(usize, usize, usize)>,
}

/// A system cut into subdomains ([`Grid`]), stepped together in one
/// process, with the same particle states, bit for bit, as the undivided
/// [`Simulation`] (see the module docs for why, and for what it does not
/// support yet).
pub struct Decomposed<D: Dim> {
    grid: Grid<D::Vector>,
    /// the ghost layer's thickness, 2 R_max + skin (m)
    width: f64,
    parts: Vec<Subdomain<D>>,
    escapes: Vec<Escape<D::Vector>>,
    crossings: u64,
    conflicts: u64,
}

impl<D: Dim> Decomposed<D> {
    /// Cuts the system of `params` and `particles` into `counts`
    /// subdomains (per axis; `None`: [`Grid::choose`] for `n`).
    pub fn new(
        mut params: SimParams<D>,
        particles: Particles<D>,
        counts: Option<[usize; 3]>,
        n: usize,
    ) -> Result<Self, SetupError> {
        let unsupported = |what: &str| {
            Err(SetupError::Decomposition(format!(
                "a decomposed run does not support {what} yet"
            )))
        };
        if params.integrator != Integrator::VelocityVerlet {
            return unsupported("integrators other than velocity Verlet");
        }
        if !params.inserters.is_empty() {
            return unsupported("inserters");
        }
        if !params.bodies.is_empty() {
            return unsupported("rigid bodies");
        }
        if params.walls.iter().any(|w| w.servo.is_some()) {
            return unsupported("servo walls");
        }
        let cell = match params.search {
            SearchKind::CellGrid { cell_size } => {
                cell_size.unwrap_or(2.0 * particles.max_radius() + params.skin)
            }
            SearchKind::BruteForce => return unsupported("the brute-force search"),
        };
        if params.skin == 0.0 && particles.id.windows(2).any(|w| w[0] > w[1]) {
            // without a skin the list never reorders the slots: the whole
            // system keeps its given order, which the subdomains (sorted by
            // id) reproduce only when it is the id order
            return unsupported("a zero skin with particles out of id order");
        }
        // every subdomain on the whole system's grid
        params.search = SearchKind::CellGrid {
            cell_size: Some(cell),
        };
        let grid = match counts {
            Some(c) => Grid::new(params.box_min, params.box_max, c, params.periodic)?,
            None => Grid::choose(params.box_min, params.box_max, n, params.periodic)?,
        };
        let width = 2.0 * particles.max_radius() + params.skin;
        let legacy = crate::sim::legacy_materials(&params, &particles);
        // the whole system as one sender
        let all: FxHashSet<u64> = particles.id.iter().copied().collect();
        let mut parcels = Self::parcels(&grid, width, &particles, &all, &ContactStore::new()).0;
        let mut parts = Vec::with_capacity(grid.len());
        for (rank, parcel) in parcels.iter_mut().enumerate() {
            let a = Self::assemble(std::slice::from_mut(parcel), particles.next_id());
            let owned = a.owned;
            let sim = Simulation::new_pinned(params.clone(), a.particles, Some(legacy))
                .map_err(|e| SetupError::Decomposition(format!("subdomain {rank}: {e}")))?;
            parts.push(Subdomain {
                sim,
                owned,
                ghosts: Vec::new(),
            });
        }
        let mut d = Self {
            grid,
            width,
            parts,
            escapes: Vec::new(),
            crossings: 0,
            conflicts: 0,
        };
        d.collect_escapes();
        d.map_ghosts();
        d.refresh_ghosts();
        Ok(d)
    }

    /// The subdomain grid.
    pub fn grid(&self) -> &Grid<D::Vector> {
        &self.grid
    }

    /// Particles that changed owner at list builds so far.
    pub fn crossings(&self) -> u64 {
        self.crossings
    }

    /// Contact histories that two subdomains held with different values
    /// when a list build gathered them (none, if the decomposition is
    /// exact).
    pub fn history_conflicts(&self) -> u64 {
        self.conflicts
    }

    /// Per subdomain: the particles it owns and its ghosts.
    pub fn sizes(&self) -> Vec<(usize, usize)> {
        self.parts
            .iter()
            .map(|s| (s.owned.len(), s.ghosts.len()))
            .collect()
    }

    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.parts[0].sim.step_count()
    }

    /// The escapes so far, each step's in id order.
    pub fn escapes(&self) -> &[Escape<D::Vector>] {
        &self.escapes
    }

    /// Every owned particle of every subdomain, in id order.
    pub fn particles(&self) -> Particles<D> {
        let mut slots: Vec<(u64, usize, usize)> = Vec::new();
        for (r, s) in self.parts.iter().enumerate() {
            let p = &s.sim.particles;
            for i in 0..p.len() {
                if s.owned.contains(&p.id[i]) {
                    slots.push((p.id[i], r, i));
                }
            }
        }
        slots.sort_unstable();
        let mut out = Particles::new();
        for (_, r, i) in slots {
            out.push_from(&self.parts[r].sim.particles, i);
        }
        out
    }

    /// Kinetic, rotational and potential (gravity, electric field) energy
    /// of the mobile particles (J), each summed over the subdomains.
    pub fn energies(&self) -> (f64, f64, f64) {
        let p = self.particles();
        let params = self.parts[0].sim.params();
        let (g, e) = (params.fields.gravity, params.fields.electric);
        let (mut k, mut r, mut u) = (0.0, 0.0, 0.0);
        for i in (0..p.len()).filter(|&i| !p.frozen[i]) {
            k += 0.5 * p.mass[i] * p.vel[i].length_squared();
            let w = p.omega[i];
            if p.inv_inertia[i] > 0.0 {
                r += 0.5 * w.dot(w) / p.inv_inertia[i];
            }
            let x = p.pos[i] + p.unwrap[i];
            u -= p.mass[i] * g.dot(x) + p.charge[i] * e.dot(x);
        }
        (k, r, u)
    }

    /// Advances every subdomain by one step.
    pub fn step(&mut self) -> Result<StepReport, StepError> {
        let mut halves = Vec::with_capacity(self.parts.len());
        for s in &mut self.parts {
            halves.push(s.sim.step_begin()?);
        }
        // the whole system's list is stale when any subdomain's is
        let stale = halves.iter().any(|h| h.stale);
        let mut any_escape = false;
        for (s, h) in self.parts.iter_mut().zip(&mut halves) {
            any_escape |= s.sim.step_escapes(h, stale) > 0;
        }
        let escaped = self.collect_escapes();
        let rebuild = stale || any_escape;
        let mut stores = Vec::new();
        if rebuild {
            let gathered: Vec<ContactStore<D::Vector>> = self
                .parts
                .iter()
                .zip(&mut halves)
                .map(|(s, h)| h.store.take().unwrap_or_else(|| s.sim.stash_for_rebuild()))
                .collect();
            stores = self.exchange(gathered);
        }
        for (k, (s, h)) in self.parts.iter_mut().zip(halves).enumerate() {
            s.sim.step_end(h, rebuild, stores.get(k), 0)?;
        }
        if rebuild {
            self.map_ghosts();
        }
        self.refresh_ghosts();
        Ok(StepReport { escaped })
    }

    /// Runs `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), StepError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Moves the escapes the subdomains logged for particles they own into
    /// the run's log (in id order); those of ghosts are dropped (their
    /// owners log them). Returns how many were added.
    fn collect_escapes(&mut self) -> usize {
        let mut new = Vec::new();
        for s in &mut self.parts {
            for e in s.sim.escapes_mut().drain(..) {
                if s.owned.contains(&e.id) {
                    new.push(e);
                }
            }
        }
        new.sort_by_key(|e| e.id);
        for e in &new {
            for s in &mut self.parts {
                s.owned.remove(&e.id);
            }
        }
        let n = new.len();
        self.escapes.extend(new);
        n
    }

    /// The parcels one sender (its particles `p`, of which it owns
    /// `owned`, and its histories `store`) sends every subdomain: each
    /// owned particle to its new owner, and as a ghost to every other
    /// subdomain it reaches. Also returns how many changed owner, given the
    /// sender's rank.
    fn parcels(
        grid: &Grid<D::Vector>,
        width: f64,
        p: &Particles<D>,
        owned: &FxHashSet<u64>,
        store: &ContactStore<D::Vector>,
    ) -> (Vec<Parcel<D>>, Vec<usize>) {
        let n = grid.len();
        let mut out: Vec<Parcel<D>> = (0..n).map(|_| Parcel::default()).collect();
        let mut owners = Vec::new();
        for i in 0..p.len() {
            if !owned.contains(&p.id[i]) {
                continue;
            }
            let x = p.pos[i];
            let o = grid.owner(x);
            owners.push(o);
            for (d, parcel) in out.iter_mut().enumerate() {
                if d == o || grid.reaches(d, x, width) {
                    parcel.particles.push_from(p, i);
                    parcel.owned.push(d == o);
                }
            }
        }
        if !store.is_empty() {
            for parcel in &mut out {
                let ids: FxHashSet<u64> = parcel.particles.id.iter().copied().collect();
                let s = &mut parcel.store;
                s.pairs.extend(
                    store
                        .pairs
                        .iter()
                        .filter(|c| ids.contains(&c.a) || ids.contains(&c.b)),
                );
                s.walls
                    .extend(store.walls.iter().filter(|c| ids.contains(&c.id)));
            }
        }
        (out, owners)
    }

    /// One subdomain's particles from the parcels it received, in id order
    /// (the order of the whole system's slots when it has no skin), the
    /// ids it owns, and the histories (the first copy of each; the number
    /// of copies that differ from it is the third value).
    fn assemble(parcels: &mut [Parcel<D>], next_id: u64) -> Assembled<D> {
        let mut slots: Vec<(u64, usize, usize)> = Vec::new();
        for (k, parcel) in parcels.iter().enumerate() {
            let ids = &parcel.particles.id;
            slots.extend(ids.iter().enumerate().map(|(i, &id)| (id, k, i)));
        }
        slots.sort_unstable();
        let mut p = Particles::new();
        p.reserve_ids(next_id);
        let mut owned = FxHashSet::default();
        for &(id, k, i) in &slots {
            // a particle arrives once as owned or ghost (one sender owns it)
            p.push_from(&parcels[k].particles, i);
            if parcels[k].owned[i] {
                owned.insert(id);
            }
        }
        let mut store = ContactStore::new();
        let mut conflicts = 0;
        let mut seen_pairs = FxHashMap::default();
        let mut seen_walls = FxHashMap::default();
        for parcel in parcels.iter_mut() {
            for c in parcel.store.pairs.drain(..) {
                match seen_pairs.get(&(c.a, c.b)) {
                    None => {
                        seen_pairs.insert((c.a, c.b), c.h);
                        store.pairs.push(c);
                    }
                    Some(h) => conflicts += u64::from(*h != c.h),
                }
            }
            for c in parcel.store.walls.drain(..) {
                match seen_walls.get(&(c.id, c.wall)) {
                    None => {
                        seen_walls.insert((c.id, c.wall), c.h);
                        store.walls.push(c);
                    }
                    Some(h) => conflicts += u64::from(*h != c.h),
                }
            }
        }
        Assembled {
            particles: p,
            owned,
            store,
            conflicts,
        }
    }

    /// The exchange of a list build: every subdomain sends its owned
    /// particles (wrapped into the box) to their owners and as ghosts to
    /// the subdomains they reach, with their histories; each subdomain's
    /// particles are replaced by what it received. Returns each
    /// subdomain's histories for its list build.
    fn exchange(&mut self, stores: Vec<ContactStore<D::Vector>>) -> Vec<ContactStore<D::Vector>> {
        let n = self.parts.len();
        let mut inbox: Vec<Vec<Parcel<D>>> = (0..n).map(|_| Vec::new()).collect();
        for (r, (s, store)) in self.parts.iter_mut().zip(&stores).enumerate() {
            s.sim.wrap_positions();
            let (out, owners) =
                Self::parcels(&self.grid, self.width, &s.sim.particles, &s.owned, store);
            self.crossings += owners.iter().filter(|&&o| o != r).count() as u64;
            for (d, parcel) in out.into_iter().enumerate() {
                inbox[d].push(parcel);
            }
        }
        let mut out = Vec::with_capacity(n);
        for (s, mut parcels) in self.parts.iter_mut().zip(inbox) {
            let next_id = s.sim.particles.next_id();
            let a = Self::assemble(&mut parcels, next_id);
            self.conflicts += a.conflicts;
            s.sim.replace_particles(a.particles);
            s.owned = a.owned;
            out.push(a.store);
        }
        out
    }

    /// Finds each subdomain's ghosts and their owners' slots (after a list
    /// build moved the slots).
    fn map_ghosts(&mut self) {
        let mut home: FxHashMap<u64, (usize, usize)> = FxHashMap::default();
        for (r, s) in self.parts.iter().enumerate() {
            let id = &s.sim.particles.id;
            for (i, k) in id.iter().enumerate() {
                if s.owned.contains(k) {
                    home.insert(*k, (r, i));
                }
            }
        }
        for s in &mut self.parts {
            let id = &s.sim.particles.id;
            s.ghosts = (0..id.len())
                .filter(|&i| !s.owned.contains(&id[i]))
                .map(|i| {
                    let (r, j) = home[&id[i]];
                    (i, r, j)
                })
                .collect();
        }
    }

    /// Gives every ghost its owner's state.
    fn refresh_ghosts(&mut self) {
        let updates: Vec<Vec<GhostState<D>>> = self
            .parts
            .iter()
            .map(|s| {
                s.ghosts
                    .iter()
                    .map(|&(slot, r, j)| {
                        let q = &self.parts[r].sim.particles;
                        GhostState {
                            slot,
                            pos: q.pos[j],
                            vel: q.vel[j],
                            omega: q.omega[j],
                            force: q.force[j],
                            torque: q.torque[j],
                            unwrap: q.unwrap[j],
                        }
                    })
                    .collect()
            })
            .collect();
        for (s, u) in self.parts.iter_mut().zip(updates) {
            let p = &mut s.sim.particles;
            for g in u {
                let i = g.slot;
                p.pos[i] = g.pos;
                p.vel[i] = g.vel;
                p.omega[i] = g.omega;
                p.force[i] = g.force;
                p.torque[i] = g.torque;
                p.unwrap[i] = g.unwrap;
            }
        }
    }
}
