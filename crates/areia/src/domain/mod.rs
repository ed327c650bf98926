//! Domain decomposition: the box cut into a grid of subdomains, each
//! owning the particles whose centres lie in it and holding ghost copies
//! of the particles within reach of its faces, as LAMMPS's `comm` does.
//!
//! Each subdomain is one [`Rank`]: a [`Simulation`] of its particles and
//! ghosts, stepped in lockstep with the others through a [`Comm`]: MPI
//! processes (`MpiComm`, cargo feature `mpi`) or threads of one process
//! ([`ThreadComm`], [`run_in_threads`]: the tests).
//!
//! **Why the results do not depend on the cut.** A particle's force is the
//! sum of its contacts' forces in the order the pair list meets them, and
//! the list follows the slot order, which a list build sets by cell and
//! then id ([`crate::neighbor::CellGrid::spatial_order_with`]): a function
//! of the positions and ids alone, on a grid that every subdomain shares
//! (the whole box, one cell size). The undivided run it equals is
//! [`Simulation::new_by_id`]'s (whose sort breaks ties so); a plain
//! [`Simulation::new`] breaks them by slot and, after some thousands of
//! steps of a chaotic flow, follows another realisation. A subdomain with its ghosts holds every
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
//! the same in both ([`Rank::history_conflicts`] counts any that differ;
//! the tests require none).
//!
//! Supported: the three integrators (what Euler and the central
//! difference hold per particle travels with it,
//! `Simulation::carried`), the cell grid, every contact law, analytic
//! and frozen-particle walls (at rest or moving), escapes and outlets,
//! inserters, user body forces, periodic axes (cut or not), and the run
//! loop with its outputs ([`run_decomposed`]: `mpirun areia run`). Each
//! subdomain's ledger counts its own share ([`Rank::sample`]: every
//! contact in exactly one subdomain), so the summed rows have the
//! undivided run's counts and largest overlaps exactly and its energies
//! to round-off. Servo walls: their loads are exact sums over the
//! subdomains' own contacts, merged on every rank after each step
//! ([`Rank::step`]), so every rank moves them as the undivided run does.
//! Rigid bodies of frozen particles: every rank places the body
//! particles it holds by the time, as the undivided run does, and they
//! change owners at list builds like the grains; their loads are exact
//! sums too ([`Rank::wall_loads`]). Not yet: the brute-force search.
//! Checkpoints are
//! cut states ([`Rank::gather_state`], [`Rank::resume`]) that resume on
//! any number of ranks bit for bit, moving walls included (the
//! subdomains are built at the time of the last list build).
//!
//! **Load balance.** Since the results do not depend on the cut, the
//! planes between subdomains may go anywhere: they are placed at the
//! start so that each slab holds its share of the mobile particles, and
//! moved at a list build when a rank's share exceeds [`BALANCE_THRESHOLD`]
//! times the mean ([`Balance`], [`Grid::balance`]).

use rustc_hash::{FxHashMap, FxHashSet};

use crate::contact::store::ContactStore;
use crate::math::{Angular, Dim, Vector};
use crate::particles::Particles;
use crate::sim::{
    Escape, Sample, SearchKind, SetupError, SimParams, SimState, Simulation, StepError, StepReport,
    WallLoads,
};

mod run;
pub use run::run_decomposed;

#[cfg(feature = "mpi")]
mod mpi_comm;
#[cfg(feature = "mpi")]
pub use mpi_comm::MpiComm;

/// The collective operations the subdomains step with; every rank calls
/// each in the same order.
pub trait Comm {
    /// This subdomain's rank, `0..size`.
    fn rank(&self) -> usize;
    /// Number of subdomains.
    fn size(&self) -> usize;
    /// True on every rank when `x` is true on any.
    fn any(&self, x: bool) -> bool;
    /// Sends `out[d]` to rank `d` (every rank sends every rank a buffer,
    /// maybe empty) and returns what each rank sent this one, by rank.
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>>;
    /// [`Comm::exchange`] of numbers.
    fn exchange_f64(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>>;
    /// [`Comm::exchange_f64`] between neighbours: `out[d]` goes to rank `d`
    /// only when it is not empty, and `recv_len[s]` numbers (known to both
    /// sides) come from rank `s` only when it is not zero: point to point,
    /// with no exchange of lengths and no message to the other ranks (the
    /// ghosts' states every step). By default the full exchange.
    fn exchange_known_f64(&self, out: Vec<Vec<f64>>, recv_len: &[usize]) -> Vec<Vec<f64>> {
        let _ = recv_len;
        self.exchange_f64(out)
    }
    /// The element-wise sum of every rank's `x` (all of one length), on
    /// every rank. Only whole numbers below 2⁵³ are summed (counts), so
    /// the order of the additions does not matter.
    fn sum_f64(&self, x: Vec<f64>) -> Vec<f64>;
}

impl<T: Comm + ?Sized> Comm for &T {
    fn rank(&self) -> usize {
        (**self).rank()
    }
    fn size(&self) -> usize {
        (**self).size()
    }
    fn any(&self, x: bool) -> bool {
        (**self).any(x)
    }
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        (**self).exchange(out)
    }
    fn exchange_f64(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        (**self).exchange_f64(out)
    }
    fn exchange_known_f64(&self, out: Vec<Vec<f64>>, recv_len: &[usize]) -> Vec<Vec<f64>> {
        (**self).exchange_known_f64(out, recv_len)
    }
    fn sum_f64(&self, x: Vec<f64>) -> Vec<f64> {
        (**self).sum_f64(x)
    }
}

/// A [`Comm`] between threads of one process: `size` of them made
/// together by [`ThreadComm::group`], each moved to its thread.
pub struct ThreadComm {
    rank: usize,
    shared: std::sync::Arc<ThreadShared>,
}

struct ThreadShared {
    size: usize,
    barrier: std::sync::Barrier,
    /// `[from][to]` buffers of the current exchange
    bytes: std::sync::Mutex<Vec<Vec<Vec<u8>>>>,
    numbers: std::sync::Mutex<Vec<Vec<Vec<f64>>>>,
    flags: std::sync::Mutex<Vec<bool>>,
}

impl ThreadComm {
    /// `size` communicators, of ranks `0..size`.
    pub fn group(size: usize) -> Vec<ThreadComm> {
        let shared = std::sync::Arc::new(ThreadShared {
            size,
            barrier: std::sync::Barrier::new(size),
            bytes: std::sync::Mutex::new(vec![Vec::new(); size]),
            numbers: std::sync::Mutex::new(vec![Vec::new(); size]),
            flags: std::sync::Mutex::new(vec![false; size]),
        });
        (0..size)
            .map(|rank| ThreadComm {
                rank,
                shared: shared.clone(),
            })
            .collect()
    }

    fn swap<T: Clone>(
        &self,
        m: &std::sync::Mutex<Vec<Vec<Vec<T>>>>,
        out: Vec<Vec<T>>,
    ) -> Vec<Vec<T>> {
        let sh = &self.shared;
        m.lock().expect("no thread panicked")[self.rank] = out;
        sh.barrier.wait();
        let got = {
            let all = m.lock().expect("no thread panicked");
            all.iter().map(|row| row[self.rank].clone()).collect()
        };
        sh.barrier.wait();
        got
    }
}

impl Comm for ThreadComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.shared.size
    }
    fn any(&self, x: bool) -> bool {
        let sh = &self.shared;
        sh.flags.lock().expect("no thread panicked")[self.rank] = x;
        sh.barrier.wait();
        let y = sh
            .flags
            .lock()
            .expect("no thread panicked")
            .iter()
            .any(|&f| f);
        sh.barrier.wait();
        y
    }
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        self.swap(&self.shared.bytes, out)
    }
    fn exchange_f64(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        self.swap(&self.shared.numbers, out)
    }
    fn sum_f64(&self, x: Vec<f64>) -> Vec<f64> {
        let got = self.exchange_f64(vec![x; self.size()]);
        let mut sum = vec![0.0; got[0].len()];
        for v in &got {
            for (s, x) in sum.iter_mut().zip(v) {
                *s += x;
            }
        }
        sum
    }
}

/// A grid of `counts[0] × counts[1] (× counts[2])` subdomains of equal
/// size over the box; subdomain `(k₀, k₁, k₂)` has rank
/// `k₀ + c₀ (k₁ + c₁ k₂)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid<V: Vector> {
    counts: [usize; 3],
    lo: V,
    hi: V,
    periodic: [bool; 3],
    /// per axis of the dimension: the `counts[a] + 1` planes between
    /// subdomains, from `lo` to `hi`, non-decreasing (equal spacing until
    /// [`Grid::balance`] moves them)
    edges: [Vec<f64>; 3],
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
        let edges = std::array::from_fn(|a| {
            if a >= dim {
                return Vec::new();
            }
            let (l, h) = (lo.get(a), hi.get(a));
            (0..=c[a])
                .map(|k| {
                    if k == c[a] {
                        h
                    } else {
                        l + (h - l) * (k as f64 / c[a] as f64)
                    }
                })
                .collect()
        });
        Ok(Self {
            counts: c,
            lo,
            hi,
            periodic,
            edges,
        })
    }

    /// Bins per axis of the histograms [`Grid::balance`] takes.
    pub const BINS: usize = 2048;

    /// The histograms [`Grid::balance`] takes: per axis of the dimension,
    /// [`Grid::BINS`] equal bins over the box, counting the positions `x`
    /// (wrapped along periodic axes, clamped to the box along the others).
    pub fn histograms(&self, x: impl Iterator<Item = V>) -> Vec<f64> {
        let dim = V::DIM;
        let mut h = vec![0.0; dim * Self::BINS];
        for p in x {
            for a in 0..dim {
                let (lo, l) = (self.lo.get(a), self.hi.get(a) - self.lo.get(a));
                let mut t = (p.get(a) - lo) / l;
                if self.periodic[a] {
                    t = t.rem_euclid(1.0);
                }
                // clamped (a NaN lands in the first bin)
                let b = (t * Self::BINS as f64).floor();
                let b = if b >= 1.0 {
                    (b as usize).min(Self::BINS - 1)
                } else {
                    0
                };
                h[a * Self::BINS + b] += 1.0;
            }
        }
        h
    }

    /// Moves the planes between subdomains so that each slab along each
    /// axis holds the same share of the particles counted in `hist`
    /// ([`Grid::histograms`], summed over ranks): LAMMPS's `balance`
    /// `shift` style, each plane where the cumulative count reaches its
    /// share, interpolated within its bin. The grid's counts stay; the
    /// results of a decomposed run do not depend on where the planes are.
    pub fn balance(&mut self, hist: &[f64]) {
        let bins = Self::BINS;
        for a in 0..V::DIM {
            let c = self.counts[a];
            let h = &hist[a * bins..(a + 1) * bins];
            let total: f64 = h.iter().sum();
            if c == 1 || total == 0.0 {
                continue;
            }
            let (lo, hi) = (self.lo.get(a), self.hi.get(a));
            let w = (hi - lo) / bins as f64;
            let (mut bin, mut below) = (0, 0.0);
            for k in 1..c {
                let share = total * (k as f64 / c as f64);
                while bin < bins && below + h[bin] < share {
                    below += h[bin];
                    bin += 1;
                }
                let frac = if bin < bins && h[bin] > 0.0 {
                    (share - below) / h[bin]
                } else {
                    0.0
                };
                let prev = self.edges[a][k - 1];
                self.edges[a][k] = (lo + (bin as f64 + frac) * w).clamp(prev, hi);
            }
        }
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

    /// The bounds of subdomain `rank` along axis `a`: its slab `k`
    /// between planes `k` and `k + 1`.
    fn bounds(&self, rank: usize, a: usize) -> (f64, f64) {
        let k = self.coords(rank)[a];
        (self.edges[a][k], self.edges[a][k + 1])
    }

    /// The planes between subdomains along axis `a` (m): `counts[a] + 1`
    /// of them, from the box's `lo` to its `hi`.
    pub fn edges(&self, a: usize) -> &[f64] {
        &self.edges[a]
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
            let mut y = x.get(a);
            if self.periodic[a] {
                let (lo, l) = (self.lo.get(a), self.hi.get(a) - self.lo.get(a));
                y = lo + (y - lo).rem_euclid(l);
            }
            let c = self.counts[a];
            // the slab whose lower plane is the last at or below y (the
            // first slab for a NaN, the nearest outside the box)
            let k = self.edges[a][1..c].partition_point(|&e| e <= y);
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

/// The loads of every wall of a cut system ([`Rank::wall_loads`]), the
/// centroid of each wall of frozen particles (by wall index), and each
/// rigid body's load with its axis point now ([`Simulation::body_loads`]).
pub type GatheredLoads<V> = (WallLoads<V>, Vec<(u32, V)>, Vec<BodyLoad<V>>);

/// A rigid body's index, load (torque about its axis point) and axis
/// point now (m).
pub type BodyLoad<V> = (u32, crate::sim::WallLoad<V>, V);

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
    /// Per particle what its integrator holds (`Simulation::carried`):
    /// under Euler the step's displacement and rotation, which the step's
    /// ledger reads after the build, under the central difference also the
    /// previous step's position, velocity and ω; flat, `words` numbers
    /// each; empty under velocity Verlet.
    #[serde(default)]
    pub motion: Vec<f64>,
    /// The numbers per particle in `motion`.
    #[serde(default)]
    pub words: usize,
}

impl<D: Dim> Default for Parcel<D> {
    fn default() -> Self {
        Self {
            particles: Particles::new(),
            owned: Vec::new(),
            store: ContactStore::new(),
            motion: Vec::new(),
            words: 0,
        }
    }
}

/// One rank's share of a cut state ([`Rank::gather_state`]).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
struct Piece<D: Dim> {
    particles: Particles<D>,
    ref_pos: Vec<D::Vector>,
    store: ContactStore<D::Vector>,
    ledger: crate::sim::CutLedger,
    escapes: Vec<Escape<D::Vector>>,
    /// the particles' [`Simulation::carried`] numbers (empty without)
    carried: Vec<f64>,
}

/// One subdomain's particles as assembled from the parcels it received.
struct Assembled<D: Dim> {
    particles: Particles<D>,
    owned: FxHashSet<u64>,
    /// the histories (the first copy of each)
    store: ContactStore<D::Vector>,
    /// copies that differed from the first
    conflicts: u64,
    /// [`Parcel::motion`] in the assembled order (empty without it)
    motion: Vec<f64>,
}

/// One subdomain of a decomposed system: its [`Simulation`] (owned
/// particles and ghosts), stepped in lockstep with the other ranks of its
/// [`Comm`]; together they give the undivided system's particle states
/// ([`Simulation::new_by_id`]), bit for bit (see the module docs for why, and for what is not
/// supported yet).
pub struct Rank<D: Dim, C: Comm> {
    comm: C,
    grid: Grid<D::Vector>,
    /// the ghost layer's thickness, 2 R_max + skin (m)
    width: f64,
    /// its particles and ghosts; the ids this subdomain owns (the other
    /// particles are ghosts) are the simulation's counted ones, its ledger
    /// its own share of the whole system's
    sim: Simulation<D>,
    /// per rank: the ids of the owned particles it holds as ghosts, and of
    /// the ghosts it owns here, in id order
    send_ids: Vec<Vec<u64>>,
    recv_ids: Vec<Vec<u64>>,
    /// the same as slots (after the list build's reorder)
    send: Vec<Vec<usize>>,
    recv: Vec<Vec<usize>>,
    escapes: Vec<Escape<D::Vector>>,
    crossings: u64,
    conflicts: u64,
    traffic: Traffic,
    balance: Balance,
    /// the imbalance that triggered the last rebalance, until the next
    /// list build measures what it achieved
    balance_tried: Option<f64>,
    /// no rebalance until the imbalance exceeds this (after one that did
    /// not help)
    balance_floor: f64,
}

/// The load balance of a decomposed run ([`Rank::balance`]): at every
/// list build the ranks compare their counts of own mobile particles, and
/// when the largest exceeds `threshold` times the mean the planes between
/// subdomains move to equalise them ([`Grid::balance`]), as LAMMPS's `fix
/// balance` with the `shift` style does; the particles then move to their
/// new owners in the same exchange. At the start the planes are placed
/// for the particles given. A rebalance that left the imbalance where it
/// was (a grid cut along several axes balances its slabs, not always its
/// cells) is not repeated until the imbalance grows by 5 %.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Balance {
    /// Largest count over the mean that triggers a rebalance
    /// ([`BALANCE_THRESHOLD`] unless [`Rank::with_balance`] or
    /// [`Rank::set_balance_threshold`] say; infinite: never).
    pub threshold: f64,
    /// Rebalances so far (the one at the start not counted).
    pub rebalances: u64,
    /// The largest count over the mean at the last list build, before any
    /// rebalance it triggered (1 before the first build).
    pub imbalance: f64,
}

/// The default [`Balance::threshold`]: 1.1, the value LAMMPS's `fix
/// balance` documentation uses in its examples.
pub const BALANCE_THRESHOLD: f64 = 1.1;

/// What a rank's steps exchanged with the others ([`Rank::traffic`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Traffic {
    /// Bytes this rank sent to other ranks while stepping (parcels at list
    /// builds, ghost states every step).
    pub bytes: u64,
    /// Collective calls made while stepping (exchanges and flags).
    pub calls: u64,
    /// Seconds spent in those calls (waiting for the slowest rank
    /// included).
    pub seconds: f64,
    /// Steps taken.
    pub steps: u64,
}

/// Rank `r`'s share of a failure: the lowest failing rank's message.
fn agree<T, E: std::fmt::Display, C: Comm>(comm: &C, r: Result<T, E>) -> Result<T, String> {
    let failed = comm.any(r.is_err());
    if !failed {
        return r.map_err(|_| unreachable!("no rank failed"));
    }
    let text = match &r {
        Err(e) => format!("subdomain {}: {e}", comm.rank()),
        Ok(_) => String::new(),
    };
    let out = vec![text.into_bytes(); comm.size()];
    let got = comm.exchange(out);
    let first = got
        .into_iter()
        .find(|m| !m.is_empty())
        .map(|m| String::from_utf8_lossy(&m).into_owned())
        .unwrap_or_default();
    Err(first)
}

/// [`agree`] for a step's error: every rank gets the lowest failing
/// rank's error itself (the message an undivided run gives).
fn agree_step<T, C: Comm>(comm: &C, r: Result<T, StepError>) -> Result<T, StepError> {
    let failed = comm.any(r.is_err());
    if !failed {
        return r;
    }
    let mine = match &r {
        Err(e) => encode(e),
        Ok(_) => Vec::new(),
    };
    let got = comm.exchange(vec![mine; comm.size()]);
    let first = got.iter().find(|m| !m.is_empty()).expect("a rank failed");
    Err(decode(first))
}

fn encode<T: serde::Serialize>(x: &T) -> Vec<u8> {
    rmp_serde::to_vec(x).expect("serializable")
}

fn decode<T: serde::de::DeserializeOwned>(b: &[u8]) -> T {
    rmp_serde::from_slice(b).expect("written by encode")
}

impl<D: Dim, C: Comm> Rank<D, C> {
    /// This rank's subdomain of the system of `params` and `particles`
    /// (every rank is given the whole system and keeps its part), cut into
    /// `counts` subdomains per axis (`None`: [`Grid::choose`] for the
    /// communicator's size).
    ///
    /// The planes between subdomains are placed for the particles given
    /// and move with them ([`Balance`], threshold [`BALANCE_THRESHOLD`]):
    /// [`Rank::with_balance`] chooses.
    pub fn new(
        comm: C,
        params: SimParams<D>,
        particles: Particles<D>,
        counts: Option<[usize; 3]>,
    ) -> Result<Self, SetupError> {
        Self::with_balance(comm, params, particles, counts, Some(BALANCE_THRESHOLD))
    }

    /// [`Rank::new`] with the load balance `balance`: `Some(t)`, planes
    /// placed for the particles given and moved at a list build when the
    /// largest count of own mobile particles exceeds `t` times the mean;
    /// `None`, planes equally spaced that never move. Every rank must pass
    /// the same.
    pub fn with_balance(
        comm: C,
        params: SimParams<D>,
        particles: Particles<D>,
        counts: Option<[usize; 3]>,
        balance: Option<f64>,
    ) -> Result<Self, SetupError> {
        Self::build(comm, params, particles, counts, balance, 0.0)
    }

    /// [`Rank::with_balance`] with the walls and bodies placed, and the
    /// escapes removed, at `time` (s): 0 for a new system, the time of
    /// the last list build for a resumed one ([`Rank::resume`]).
    fn build(
        comm: C,
        mut params: SimParams<D>,
        particles: Particles<D>,
        counts: Option<[usize; 3]>,
        balance: Option<f64>,
        time: f64,
    ) -> Result<Self, SetupError> {
        let unsupported = |what: &str| {
            Err(SetupError::Decomposition(format!(
                "a decomposed run does not support {what} yet"
            )))
        };
        // the largest radius now or inserted later (as the undivided run's
        // grid takes it)
        let r_max = crate::sim::largest_radius(&params, &particles);
        let cell = match params.search {
            SearchKind::CellGrid { cell_size } => cell_size.unwrap_or(2.0 * r_max + params.skin),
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
            None => Grid::choose(params.box_min, params.box_max, comm.size(), params.periodic)?,
        };
        if grid.len() != comm.size() {
            return Err(SetupError::Decomposition(format!(
                "{} subdomains ({:?}) for {} processes",
                grid.len(),
                grid.counts(),
                comm.size()
            )));
        }
        let mut grid = grid;
        if balance.is_some() {
            // the planes placed for the particles given (every rank has all)
            let mobile = (0..particles.len()).filter(|&i| !particles.frozen[i]);
            grid.balance(&grid.histograms(mobile.map(|i| particles.pos[i])));
        }
        let width = 2.0 * r_max + params.skin;
        let legacy = crate::sim::legacy_materials(&params, &particles);
        // the whole system, as if one sender owned it: this rank's parcel
        let all: FxHashSet<u64> = particles.id.iter().copied().collect();
        let (mut parcels, _) =
            Self::parcels(&grid, width, &particles, &all, &ContactStore::new(), None);
        let mine = std::mem::take(&mut parcels[comm.rank()]);
        let a = Self::assemble(vec![mine], particles.next_id());
        let owned = Some(a.owned);
        let sim = Simulation::new_pinned(params, a.particles, Some(legacy), true, owned, time);
        let sim = agree(&comm, sim).map_err(SetupError::Decomposition)?;
        let n = comm.size();
        let mut rank = Self {
            comm,
            grid,
            width,
            sim,
            send_ids: vec![Vec::new(); n],
            recv_ids: vec![Vec::new(); n],
            send: vec![Vec::new(); n],
            recv: vec![Vec::new(); n],
            escapes: Vec::new(),
            crossings: 0,
            conflicts: 0,
            traffic: Traffic::default(),
            balance: Balance {
                threshold: balance.unwrap_or(f64::INFINITY),
                rebalances: 0,
                imbalance: 1.0,
            },
            balance_tried: None,
            balance_floor: 0.0,
        };
        rank.routes();
        rank.collect_escapes();
        rank.map_slots();
        rank.refresh_ghosts();
        rank.measure_servos();
        Ok(rank)
    }

    /// Adds a user-defined body force to this subdomain's simulation
    /// ([`Simulation::add_body_force`]: the current forces and energies
    /// evaluated again with it) and gives the ghosts their owners' new
    /// forces. Collective: every rank adds the same force, in the same
    /// order, as the undivided run would.
    pub fn add_body_force(&mut self, f: Box<dyn crate::body::BodyForce<D>>) {
        self.sim.add_body_force(f);
        self.refresh_ghosts();
    }

    /// The ids of the particles this subdomain owns.
    fn owned(&self) -> &FxHashSet<u64> {
        self.sim
            .counted
            .as_ref()
            .expect("a subdomain counts its own")
    }

    /// The subdomain grid.
    pub fn grid(&self) -> &Grid<D::Vector> {
        &self.grid
    }

    /// This rank's simulation (its owned particles and ghosts).
    pub fn simulation(&self) -> &Simulation<D> {
        &self.sim
    }

    /// The slots of this subdomain's own mobile particles.
    fn own_mobile(&self) -> impl Iterator<Item = usize> + '_ {
        let p = &self.sim.particles;
        let own = self.owned();
        (0..p.len()).filter(move |&i| !p.frozen[i] && own.contains(&p.id[i]))
    }

    /// This subdomain's own mobile particles.
    fn owned_mobile(&self) -> usize {
        self.own_mobile().count()
    }

    /// The load balance so far.
    pub fn balance(&self) -> Balance {
        self.balance
    }

    /// Sets the imbalance that triggers a rebalance at a list build
    /// ([`Balance::threshold`]; `f64::INFINITY`: keep the planes). Every
    /// rank must set the same.
    pub fn set_balance_threshold(&mut self, threshold: f64) {
        self.balance.threshold = threshold;
    }

    /// Particles that left this subdomain for another at list builds so
    /// far.
    pub fn crossings(&self) -> u64 {
        self.crossings
    }

    /// Contact histories that two subdomains sent this one with different
    /// values at list builds (none, if the decomposition is exact).
    pub fn history_conflicts(&self) -> u64 {
        self.conflicts
    }

    /// What this rank's steps exchanged so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }

    /// Every rank's [`Rank::traffic`], by rank, on rank 0; collective.
    pub fn gather_traffic(&self) -> Option<Vec<Traffic>> {
        let got = self.to_root(encode(&self.traffic))?;
        Some(got.iter().map(|b| decode(b)).collect())
    }

    /// The particles this subdomain owns and its ghosts.
    pub fn size(&self) -> (usize, usize) {
        (
            self.owned().len(),
            self.sim.particles.len() - self.owned().len(),
        )
    }

    /// The escapes of the particles this subdomain owned, each step's in
    /// id order.
    pub fn escapes(&self) -> &[Escape<D::Vector>] {
        &self.escapes
    }

    /// The particles this subdomain owns, in id order.
    pub fn owned_particles(&self) -> Particles<D> {
        let p = &self.sim.particles;
        let mut slots: Vec<(u64, usize)> = (0..p.len())
            .filter(|&i| self.owned().contains(&p.id[i]))
            .map(|i| (p.id[i], i))
            .collect();
        slots.sort_unstable();
        let mut out = Particles::new();
        for (_, i) in slots {
            out.push_from(p, i);
        }
        out
    }

    /// Every rank's owned particles, in id order, on rank 0 (`None` on the
    /// others); collective.
    pub fn gather_particles(&self) -> Option<Particles<D>> {
        let mine = encode(&self.owned_particles());
        let got = self.to_root(mine)?;
        let parts: Vec<Particles<D>> = got.iter().map(|b| decode(b)).collect();
        let mut slots: Vec<(u64, usize, usize)> = Vec::new();
        for (k, p) in parts.iter().enumerate() {
            slots.extend(p.id.iter().enumerate().map(|(i, &id)| (id, k, i)));
        }
        slots.sort_unstable();
        let mut out = Particles::new();
        for (_, k, i) in slots {
            out.push_from(&parts[k], i);
        }
        Some(out)
    }

    /// Every touching contact of the whole system ([`Simulation::contacts`])
    /// on rank 0, sorted by the ids of its particles `(a, b)` (an analytic
    /// wall `k` after the particles, by `k`), with slots into `particles`:
    /// rank 0's [`Rank::gather_particles`] (id order). Each rank sends the
    /// contacts whose first particle it owns, so each contact once;
    /// collective (`particles` is read on rank 0 only).
    pub fn gather_contacts(
        &self,
        particles: Option<&Particles<D>>,
    ) -> Option<Vec<crate::sim::ContactForce<D::Vector>>> {
        use crate::sim::Touching;
        let p = &self.sim.particles;
        let own = self.owned();
        // slots become ids here and slots of the gathered particles there
        let mine: Vec<_> = self
            .sim
            .contacts()
            .into_iter()
            .filter(|c| own.contains(&p.id[c.a]))
            .map(|mut c| {
                c.a = p.id[c.a] as usize;
                if let Touching::Particle(b) = c.b {
                    c.b = Touching::Particle(p.id[b] as usize);
                }
                c
            })
            .collect();
        let got = self.to_root(encode(&mine))?;
        let all = particles.expect("rank 0 has the gathered particles");
        let slot = |id: usize| {
            all.id
                .binary_search(&(id as u64))
                .expect("a contact's particle is gathered")
        };
        let key = |c: &crate::sim::ContactForce<D::Vector>| match c.b {
            Touching::Particle(b) => (c.a, 0, b),
            Touching::Wall(k) => (c.a, 1, k),
        };
        let mut contacts: Vec<crate::sim::ContactForce<D::Vector>> = got
            .iter()
            .flat_map(|b| decode::<Vec<crate::sim::ContactForce<D::Vector>>>(b))
            .collect();
        contacts.sort_by_key(key);
        for c in &mut contacts {
            c.a = slot(c.a);
            if let Touching::Particle(b) = c.b {
                c.b = Touching::Particle(slot(b));
            }
        }
        Some(contacts)
    }

    /// Every rank's escapes, by step and then id, on rank 0; collective.
    pub fn gather_escapes(&self) -> Option<Vec<Escape<D::Vector>>> {
        let got = self.to_root(encode(&self.escapes))?;
        let mut all: Vec<Escape<D::Vector>> = got
            .iter()
            .flat_map(|b| decode::<Vec<Escape<D::Vector>>>(b))
            .collect();
        all.sort_by_key(|e| (e.step, e.id));
        Some(all)
    }

    /// The sums over the ranks of the crossings and history conflicts, on
    /// rank 0; collective.
    pub fn gather_counts(&self) -> Option<(u64, u64)> {
        let got = self.to_root(encode(&(self.crossings, self.conflicts)))?;
        Some(
            got.iter()
                .map(|b| decode::<(u64, u64)>(b))
                .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1)),
        )
    }

    /// The whole system's diagnostics row, on rank 0 (`None` on the
    /// others); collective. Each rank's ledger holds its own particles'
    /// share (their energies and walls, and the pairs whose first particle
    /// in the list's order is theirs: every contact in one subdomain), so
    /// the counts and largest overlaps are the undivided run's exactly and
    /// the energies are its sums taken in another order (the same to
    /// round-off). Resets the interval's overlap maxima, as
    /// [`Simulation::sample`] does.
    pub fn sample(&mut self) -> Option<Sample> {
        let s = self.sim.sample();
        self.sum_rows(s)
    }

    /// [`Rank::sample`] without resetting the interval's maxima.
    pub fn peek_sample(&self) -> Option<Sample> {
        let s = self.sim.peek_sample();
        self.sum_rows(s)
    }

    /// The ranks' rows `s` (this one's) summed on rank 0.
    fn sum_rows(&self, mut s: Sample) -> Option<Sample> {
        s.particles = self.owned_mobile();
        s.escaped = self.escapes.len();
        let got = self.to_root(encode(&s))?;
        let mut all = got.iter().map(|b| decode::<Sample>(b));
        let mut sum = all.next().expect("rank 0's");
        for o in all {
            let (e, f) = (&mut sum.energies, o.energies);
            e.kinetic += f.kinetic;
            e.potential += f.potential;
            e.elastic += f.elastic;
            e.dissipated += f.dissipated;
            e.rotational += f.rotational;
            e.tangential += f.tangential;
            e.rolling += f.rolling;
            e.friction += f.friction;
            e.rolling_dissipated += f.rolling_dissipated;
            e.removed += f.removed;
            e.wall_work += f.wall_work;
            e.inserted += f.inserted;
            sum.max_overlap = sum.max_overlap.max(o.max_overlap);
            sum.max_overlap_rel = sum.max_overlap_rel.max(o.max_overlap_rel);
            sum.contacts += o.contacts;
            sum.particles += o.particles;
            sum.escaped += o.escaped;
        }
        Some(sum)
    }

    /// The load on every wall ([`Simulation::wall_loads`]) of the whole
    /// system, and the centroid of each wall of frozen particles, on rank
    /// 0; collective. The sums are exact, so the undivided run's bits.
    pub fn wall_loads(&self) -> Option<GatheredLoads<D::Vector>> {
        let bodies = !self.sim.params().bodies.is_empty();
        let mine = (
            self.sim.wall_load_parts(),
            bodies.then(|| self.sim.body_load_parts()),
        );
        let got = self.to_root(encode(&mine))?;
        type Parts = (crate::sim::WallParts, Option<crate::sim::WallParts>);
        let mut parts = got.iter().map(|b| decode::<Parts>(b));
        let (mut sum, mut body_sum) = parts.next().expect("rank 0's");
        for (p, b) in parts {
            sum.add(&p);
            if let (Some(s), Some(b)) = (body_sum.as_mut(), b) {
                s.add(&b);
            }
        }
        let centroids = sum.centroids::<D::Vector>();
        let time = self.sim.time();
        let body_loads = match body_sum {
            Some(b) => self.sim.finish_body_loads(&b),
            None => Vec::new(),
        };
        let body_loads = body_loads.into_iter().map(|(b, l)| {
            let axis = self.sim.params().bodies[b as usize].axis_at(time);
            (b, l, axis)
        });
        let body_loads = body_loads.collect();
        Some((crate::sim::finish_wall_loads(sum), centroids, body_loads))
    }

    /// The stress and solid fraction in slabs across the box
    /// ([`crate::measure::slab_stress`]) of the whole system on rank 0;
    /// collective. Each rank sums its own mobile particles' mass and
    /// momentum per slab and sends the sums to rank 0, which merges them
    /// and sends every rank the slabs' mean velocities (3 numbers per
    /// slab); each rank then sums its own particles' fluctuations and the
    /// contacts whose first particle (`a`) it owns, so each contact once,
    /// and rank 0 merges them. The sums are exact, so the undivided run's
    /// bits. `None` on the other ranks, and on every rank when `axis` or
    /// `bins` is not valid.
    pub fn slab_stress(&self, axis: usize, bins: usize) -> Option<Vec<crate::measure::SlabStress>> {
        use crate::measure::{SlabMass, SlabSums, Slabs};
        let slabs = Slabs::new(self.sim.params(), axis, bins)?;
        let mobile: Vec<usize> = self.own_mobile().collect();
        let p = &self.sim.particles;
        let own = self.owned();
        let mut mass = SlabMass::new(&slabs);
        for &i in &mobile {
            mass.add::<D>(&slabs, p, i);
        }
        // every rank needs the whole system's mean velocities: rank 0
        // merges the sums and sends them
        let merged = self.to_root(mass.to_bytes()).map(|got| {
            let mut all = SlabMass::new(&slabs);
            for b in &got {
                all.merge(&SlabMass::from_bytes(&slabs, b).expect("a rank's slab sums"));
            }
            all
        });
        let n = self.comm.size();
        let out = match &merged {
            Some(all) => {
                let v: Vec<f64> = all.velocities().into_iter().flatten().collect();
                vec![v; n]
            }
            None => vec![Vec::new(); n],
        };
        let got = self.comm.exchange_f64(out);
        let velocity: Vec<[f64; 3]> = got[0].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let mut sums = SlabSums::new(&slabs);
        for c in self.sim.contacts() {
            if own.contains(&p.id[c.a]) {
                sums.add_contact(&slabs, &c);
            }
        }
        for &i in &mobile {
            sums.add_fluctuation::<D>(&slabs, p, i, &velocity);
        }
        let got = self.to_root(sums.to_bytes())?;
        let mut total = SlabSums::new(&slabs);
        for b in &got {
            total.merge(&SlabSums::from_bytes(&slabs, b).expect("a rank's slab sums"));
        }
        Some(slabs.finish(&merged.expect("rank 0 merged the mass"), &total))
    }

    /// The whole system's mobile particles' count, mass and momentum
    /// ([`crate::measure::totals`]) on rank 0, summed exactly over each
    /// rank's own particles: the undivided run's bits; collective.
    pub fn totals(&self) -> Option<crate::measure::Totals> {
        let mut mine = crate::measure::TotalSums::default();
        for i in self.own_mobile() {
            mine.add(&self.sim.particles, i);
        }
        let got = self.to_root(encode(&mine))?;
        let mut sum = crate::measure::TotalSums::default();
        for b in &got {
            sum.merge(&decode(b));
        }
        Some(sum.value())
    }

    /// The particles discharged through each outlet so far, count and
    /// mass (kg), of the whole system on rank 0; collective.
    pub fn discharged(&self) -> Option<Vec<(u64, f64)>> {
        let n = self.sim.params().outlets.len();
        let mut mine = vec![(0u64, 0.0f64); n];
        for e in &self.escapes {
            if let crate::sim::EscapeRoute::Outlet(k) = e.through
                && let Some(o) = mine.get_mut(k)
            {
                o.0 += 1;
                o.1 += e.mass;
            }
        }
        let got = self.to_root(encode(&mine))?;
        let mut sum = vec![(0u64, 0.0f64); n];
        for b in &got {
            for (s, o) in sum.iter_mut().zip(decode::<Vec<(u64, f64)>>(b)) {
                s.0 += o.0;
                s.1 += o.1;
            }
        }
        Some(sum)
    }

    /// The whole system's state on rank 0, for a checkpoint that resumes
    /// on any number of ranks ([`Rank::resume`]); collective. The
    /// particles in id order with their positions at the last list build,
    /// every contact history, the escapes, and the ledger summed over the
    /// ranks.
    pub fn gather_state(&self) -> Option<SimState<D>> {
        let p = &self.sim.particles;
        let refs = self.sim.list_ref_pos();
        let owned = self.owned();
        let mut mine: Vec<(u64, usize)> = (0..p.len())
            .filter(|&i| owned.contains(&p.id[i]))
            .map(|i| (p.id[i], i))
            .collect();
        mine.sort_unstable();
        let mut part = Particles::new();
        let mut ref_pos = Vec::with_capacity(mine.len());
        // the central difference's previous step (the same on every rank)
        let carry = self.sim.carries();
        let mut carried = Vec::new();
        for &(_, i) in &mine {
            part.push_from(p, i);
            ref_pos.push(refs.get(i).copied().unwrap_or(p.pos[i]));
            if carry {
                self.sim.push_carried(self.sim.aux(), i, &mut carried);
            }
        }
        let piece = Piece {
            particles: part,
            ref_pos,
            store: self.sim.stash_all(),
            ledger: self.sim.cut_ledger(),
            escapes: self.escapes.clone(),
            carried,
        };
        let got = self.to_root(encode(&piece))?;
        let pieces: Vec<Piece<D>> = got.iter().map(|b| decode(b)).collect();
        let mut slots: Vec<(u64, usize, usize)> = Vec::new();
        for (k, pc) in pieces.iter().enumerate() {
            slots.extend(
                pc.particles
                    .id
                    .iter()
                    .enumerate()
                    .map(|(i, &id)| (id, k, i)),
            );
        }
        slots.sort_unstable();
        let mut particles = Particles::new();
        particles.reserve_ids(self.sim.particles.next_id());
        let mut ref_pos = Vec::with_capacity(slots.len());
        let words = self.sim.carried_words();
        let mut carried = Vec::new();
        for &(_, k, i) in &slots {
            particles.push_from(&pieces[k].particles, i);
            ref_pos.push(pieces[k].ref_pos[i]);
            if let Some(c) = pieces[k].carried.get(i * words..(i + 1) * words) {
                carried.extend_from_slice(c);
            }
        }
        // a history held by two subdomains (a pair across a cut) is the
        // same in both: the first copy
        let mut store = ContactStore::new();
        let mut pairs = FxHashSet::default();
        let mut walls = FxHashSet::default();
        let mut ledger = crate::sim::CutLedger::default();
        let mut escapes = Vec::new();
        for pc in &pieces {
            for c in &pc.store.pairs {
                if pairs.insert((c.a, c.b)) {
                    store.pairs.push(*c);
                }
            }
            for c in &pc.store.walls {
                if walls.insert((c.id, c.wall)) {
                    store.walls.push(*c);
                }
            }
            ledger.add(&pc.ledger);
            escapes.extend(pc.escapes.iter().cloned());
        }
        store.sort();
        escapes.sort_by_key(|e: &Escape<D::Vector>| (e.step, e.id));
        let parts = self
            .sim
            .cut_parts(particles, ref_pos, store, ledger, escapes, &carried);
        Some(SimState::cut(parts))
    }

    /// This rank's subdomain of a system resumed from a cut state `state`
    /// ([`Rank::gather_state`], written on any number of ranks): the
    /// subdomains and their lists are built where the last list build
    /// found the particles, with the walls where it found them (so they
    /// are the uninterrupted run's), then the particles take their current
    /// states and the walls their current places. A state with a particle
    /// outside the box or behind a wall at that build is refused.
    /// Collective.
    pub fn resume(
        comm: C,
        mut params: SimParams<D>,
        state: SimState<D>,
        counts: Option<[usize; 3]>,
    ) -> Result<Self, SetupError> {
        if !state.is_cut() {
            return Err(SetupError::Decomposition(
                "this state was written by a run on one process: resume it on one process".into(),
            ));
        }
        let n = state.particles.len();
        if state.list_ref_pos.len() != n {
            return Err(SetupError::BadState(format!(
                "a cut state with {n} particles and {} positions at the last list build",
                state.list_ref_pos.len()
            )));
        }
        if let (SearchKind::CellGrid { cell_size: None }, Some(c)) =
            (&params.search, state.cell_size)
        {
            params.search = SearchKind::CellGrid { cell_size: Some(c) };
        }
        // at the last list build: the particles where it found them, and
        // the moving walls there too (none of the particles behind them)
        let mut at_build = state.particles.clone();
        at_build.pos.clone_from(&state.list_ref_pos);
        Simulation::check_servos(&params, &state)?;
        for (w, &p) in params.walls.iter_mut().zip(&state.wall_ref) {
            if w.servo.is_some() {
                w.point = p;
            }
        }
        let balance = Some(BALANCE_THRESHOLD);
        let mut rank = Self::build(comm, params, at_build, counts, balance, state.list_time)?;
        // none was outside the box or behind a wall there (the run had
        // removed it at that step): a state that says otherwise is refused,
        // not thinned
        let lost = match rank.escapes.first() {
            Some(e) => {
                let place = match e.through {
                    crate::sim::EscapeRoute::Box => "outside the box".to_string(),
                    crate::sim::EscapeRoute::Wall(k) => format!("behind wall {k}"),
                    crate::sim::EscapeRoute::Outlet(k) => format!("in outlet {k}"),
                };
                Err(format!(
                    "particle id {} lies {place} where the state's last list build (t = {:e} s) placed it",
                    e.id, state.list_time
                ))
            }
            None => Ok(()),
        };
        agree(&rank.comm, lost).map_err(SetupError::BadState)?;
        let ledger = rank.comm.rank() == 0;
        rank.sim.continue_cut(&state, ledger);
        let now = &state.particles;
        let index: FxHashMap<u64, usize> =
            now.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let p = &mut rank.sim.particles;
        for i in 0..p.len() {
            let k = index[&p.id[i]];
            p.pos[i] = now.pos[k];
            p.vel[i] = now.vel[k];
            p.omega[i] = now.omega[k];
            p.force[i] = now.force[k];
            p.torque[i] = now.torque[k];
            p.unwrap[i] = now.unwrap[k];
        }
        rank.sim.resume_carried(&state.aux, &index, n)?;
        if ledger {
            rank.escapes = state.escapes.clone();
        }
        Ok(rank)
    }

    /// Sends `mine` to rank 0, which gets every rank's (by rank).
    fn to_root(&self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>> {
        let n = self.comm.size();
        let mut out = vec![Vec::new(); n];
        out[0] = mine;
        let got = self.comm.exchange(out);
        (self.comm.rank() == 0).then_some(got)
    }

    /// Advances the system by one step (collective: every rank calls it).
    /// A failure on any rank stops every rank, with the lowest failing
    /// rank's message.
    pub fn step(&mut self) -> Result<StepReport, StepError> {
        let half = self.sim.step_begin();
        let t = std::time::Instant::now();
        let mut half = agree_step(&self.comm, half)?;
        // the whole system's list is stale when any subdomain's is
        let stale = self.comm.any(half.stale);
        self.traffic.seconds += t.elapsed().as_secs_f64();
        let escaped_here = self.sim.step_escapes(&mut half, stale);
        let escaped = self.collect_escapes();
        let t = std::time::Instant::now();
        let rebuild = self.comm.any(stale || escaped_here > 0);
        let t_end = t.elapsed().as_secs_f64();
        self.traffic.seconds += t_end;
        self.traffic.calls += 3;
        self.traffic.steps += 1;
        let store = if rebuild {
            let store = half.store.take().unwrap_or_else(|| self.sim.stash());
            Some(self.exchange(store))
        } else {
            None
        };
        let end = self.sim.step_end(half, rebuild, store.as_ref(), 0);
        let t = std::time::Instant::now();
        agree_step(&self.comm, end)?;
        self.traffic.seconds += t.elapsed().as_secs_f64();
        self.traffic.calls += 1;
        if rebuild {
            self.map_slots();
        }
        self.refresh_ghosts();
        if !self.sim.params().inserters.is_empty() {
            self.insert_due();
        }
        self.measure_servos();
        Ok(StepReport { escaped })
    }

    /// Each servo wall's load at the end of the step, over every
    /// subdomain: each rank's exact sums over its own contacts, merged on
    /// every rank (the undivided run's bits, so every rank moves the
    /// walls alike). Collective; nothing without servo walls.
    fn measure_servos(&mut self) {
        if !self.sim.has_servos() {
            return;
        }
        let mine = encode(&self.sim.servo_load_sums());
        let n = self.comm.size();
        self.traffic.bytes += (mine.len() * (n - 1)) as u64;
        let t = std::time::Instant::now();
        let got = self.comm.exchange(vec![mine; n]);
        self.traffic.seconds += t.elapsed().as_secs_f64();
        self.traffic.calls += 1;
        let mut parts = got.iter().map(|b| decode::<Vec<bitrep::SumF64>>(b));
        let mut sum = parts.next().expect("rank 0's");
        for p in parts {
            for (a, b) in sum.iter_mut().zip(&p) {
                a.merge(b);
            }
        }
        let loads: Vec<f64> = sum.iter().map(|s| s.value()).collect();
        self.sim.set_servo_loads(&loads);
    }

    /// The insertion events due at this step, on the whole system: for
    /// each inserter due, every rank gives the others its own particles
    /// near the region ([`Simulation::near_inserter`]), so that each
    /// places the undivided run's new particles (the same draws, tested
    /// against the same neighbours) and keeps those in its subdomain;
    /// then a list build (an exchange) and the forces of the new state,
    /// as the undivided run evaluates them. Collective.
    fn insert_due(&mut self) {
        let (me, n) = (self.comm.rank(), self.comm.size());
        let words = D::DIM + 1;
        let mut added = false;
        for k in 0..self.sim.params().inserters.len() {
            // the same on every rank: the step, the time and the counts
            let need = self.sim.insertion_need(k);
            if need == 0 {
                continue;
            }
            let mut mine = Vec::new();
            for (x, r) in self.sim.near_inserter(k) {
                push_vec(&mut mine, x);
                mine.push(r);
            }
            self.traffic.bytes += 8 * (mine.len() * (n - 1)) as u64;
            let t = std::time::Instant::now();
            let got = self.comm.exchange_f64(vec![mine; n]);
            self.traffic.seconds += t.elapsed().as_secs_f64();
            self.traffic.calls += 1;
            let mut near = Vec::with_capacity(got.iter().map(|v| v.len() / words).sum());
            for v in &got {
                let mut j = 0;
                while j < v.len() {
                    let x = take_vec::<D::Vector>(v, &mut j);
                    near.push((x, v[j]));
                    j += 1;
                }
            }
            let new = self.sim.place_inserted(k, need, &near);
            added |= !new.is_empty();
            let grid = &self.grid;
            self.sim.add_inserted(k, new, |x| grid.owner(x) == me);
        }
        if added {
            // the new particles to their ghosts' holders, and the forces
            let store = self.sim.stash();
            let store = self.exchange(store);
            self.sim.compute_forces_from(Some(&store));
            self.map_slots();
            self.refresh_ghosts();
        }
    }

    /// Runs `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), StepError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Moves the escapes the simulation logged for particles this rank
    /// owns into its log (in id order); those of ghosts are dropped (their
    /// owners log them). Returns how many were added.
    fn collect_escapes(&mut self) -> usize {
        let mut owned = self.sim.counted.take().expect("a subdomain counts its own");
        let mut new: Vec<Escape<D::Vector>> = self
            .sim
            .escapes_mut()
            .drain(..)
            .filter(|e| owned.contains(&e.id))
            .collect();
        new.sort_by_key(|e| e.id);
        for e in &new {
            owned.remove(&e.id);
        }
        self.sim.counted = Some(owned);
        let n = new.len();
        self.escapes.extend(new);
        n
    }

    /// The parcels one sender (its particles `p`, of which it owns
    /// `owned`, and its histories `store`) sends every subdomain: each
    /// owned particle to its new owner, and as a ghost to every other
    /// subdomain it reaches. Also returns each owned particle's new owner.
    fn parcels(
        grid: &Grid<D::Vector>,
        width: f64,
        p: &Particles<D>,
        owned: &FxHashSet<u64>,
        store: &ContactStore<D::Vector>,
        motion: Option<(&[f64], usize)>,
    ) -> (Vec<Parcel<D>>, Vec<usize>) {
        let n = grid.len();
        let words = motion.map_or(0, |(_, w)| w);
        let mut out: Vec<Parcel<D>> = (0..n)
            .map(|_| Parcel {
                words,
                ..Parcel::default()
            })
            .collect();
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
                    if let Some((m, w)) = motion {
                        parcel.motion.extend_from_slice(&m[i * w..(i + 1) * w]);
                    }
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
    /// ids it owns, and the histories (the first copy of each, counting the
    /// copies that differ from it).
    fn assemble(mut parcels: Vec<Parcel<D>>, next_id: u64) -> Assembled<D> {
        let mut slots: Vec<(u64, usize, usize)> = Vec::new();
        for (k, parcel) in parcels.iter().enumerate() {
            let ids = &parcel.particles.id;
            slots.extend(ids.iter().enumerate().map(|(i, &id)| (id, k, i)));
        }
        slots.sort_unstable();
        let mut p = Particles::new();
        p.reserve_ids(next_id);
        let mut owned = FxHashSet::default();
        let mut motion = Vec::new();
        for &(id, k, i) in &slots {
            let words = parcels[k].words;
            // a particle arrives once, owned or as a ghost (one sender owns it)
            p.push_from(&parcels[k].particles, i);
            if parcels[k].owned[i] {
                owned.insert(id);
            }
            if let Some(m) = parcels[k].motion.get(i * words..(i + 1) * words) {
                motion.extend_from_slice(m);
            }
        }
        let mut store = ContactStore::new();
        let mut conflicts = 0;
        let mut seen_pairs = FxHashMap::default();
        let mut seen_walls = FxHashMap::default();
        for parcel in &mut parcels {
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
            motion,
        }
    }

    /// The exchange of a list build: this rank sends its owned particles
    /// (wrapped into the box) to their owners and as ghosts to the
    /// subdomains they reach, with their histories, and takes what the
    /// others sent it. Returns the histories for its list build.
    fn exchange(&mut self, store: ContactStore<D::Vector>) -> ContactStore<D::Vector> {
        let me = self.comm.rank();
        self.sim.wrap();
        self.rebalance();
        let motion = self.sim.carried();
        let words = self.sim.carried_words();
        let (mut out, owners) = Self::parcels(
            &self.grid,
            self.width,
            &self.sim.particles,
            self.owned(),
            &store,
            motion.as_deref().map(|m| (m, words)),
        );
        self.crossings += owners.iter().filter(|&&o| o != me).count() as u64;
        // what stays here (its own particles that stay and its ghosts)
        // is not serialised: only the others' parcels travel
        let mut kept = Some(std::mem::take(&mut out[me]));
        let bufs: Vec<Vec<u8>> = out
            .iter()
            .enumerate()
            .map(|(d, p)| if d == me { Vec::new() } else { encode(p) })
            .collect();
        self.traffic.bytes += bufs.iter().map(|b| b.len() as u64).sum::<u64>();
        let t = std::time::Instant::now();
        let got = self.comm.exchange(bufs);
        self.traffic.seconds += t.elapsed().as_secs_f64();
        self.traffic.calls += 1;
        let parcels: Vec<Parcel<D>> = got
            .iter()
            .enumerate()
            .map(|(d, b)| {
                if d == me {
                    kept.take().expect("one parcel for this rank")
                } else {
                    decode(b)
                }
            })
            .collect();
        let next_id = self.sim.particles.next_id();
        let a = Self::assemble(parcels, next_id);
        self.conflicts += a.conflicts;
        self.sim.replace_particles(a.particles);
        if motion.is_some() {
            self.sim.set_carried(&a.motion);
        }
        self.sim.counted = Some(a.owned);
        self.routes();
        a.store
    }

    /// Which of its own particles this rank sends, every step until the
    /// next list build, to each rank holding them as ghosts, and from which
    /// rank each of its ghosts comes: from the positions of this build,
    /// which every rank holding a particle has with the same bits, so that
    /// sender and receiver agree (both in id order). A ghost's state comes
    /// from its owner, whichever rank sent it at the build.
    fn routes(&mut self) {
        let (me, n) = (self.comm.rank(), self.comm.size());
        let p = &self.sim.particles;
        let own = self.owned();
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_unstable_by_key(|&i| p.id[i]);
        let mut send = vec![Vec::new(); n];
        let mut recv = vec![Vec::new(); n];
        for i in order {
            let (x, id) = (p.pos[i], p.id[i]);
            if own.contains(&id) {
                for (d, ids) in send.iter_mut().enumerate() {
                    if d != me && self.grid.reaches(d, x, self.width) {
                        ids.push(id);
                    }
                }
            } else {
                recv[self.grid.owner(x)].push(id);
            }
        }
        self.send_ids = send;
        self.recv_ids = recv;
    }

    /// Compares the ranks' counts of own mobile particles and, above the
    /// threshold, moves the planes between subdomains to equalise them
    /// (collective; [`Balance`]).
    fn rebalance(&mut self) {
        let (me, n) = (self.comm.rank(), self.comm.size());
        if n == 1 {
            return;
        }
        let t = std::time::Instant::now();
        let mine: Vec<usize> = self.own_mobile().collect();
        let p = &self.sim.particles;
        let mut counts = vec![0.0; n];
        counts[me] = mine.len() as f64;
        let counts = self.comm.sum_f64(counts);
        self.traffic.calls += 1;
        self.traffic.bytes += 8 * n as u64;
        let total: f64 = counts.iter().sum();
        let max = counts.iter().copied().fold(0.0, f64::max);
        self.balance.imbalance = if total > 0.0 {
            max * n as f64 / total
        } else {
            1.0
        };
        let imb = self.balance.imbalance;
        // a rebalance that did not help (the slabs along each axis share
        // the particles, the cells of a grid cut along several axes may
        // not): wait until the imbalance grows past what it left
        if let Some(before) = self.balance_tried.take()
            && imb >= 0.99 * before
        {
            self.balance_floor = 1.05 * imb;
        }
        if imb <= self.balance.threshold {
            self.balance_floor = 0.0;
        }
        if imb > self.balance.threshold.max(self.balance_floor) {
            let h = self.grid.histograms(mine.iter().map(|&i| p.pos[i]));
            self.traffic.bytes += 8 * h.len() as u64;
            let h = self.comm.sum_f64(h);
            self.traffic.calls += 1;
            self.grid.balance(&h);
            self.balance.rebalances += 1;
            self.balance_tried = Some(imb);
        }
        self.traffic.seconds += t.elapsed().as_secs_f64();
    }

    /// The slots of the particles sent and received every step (after a
    /// list build moved the slots).
    fn map_slots(&mut self) {
        let p = &self.sim.particles;
        let slot: FxHashMap<u64, usize> = p.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        // a particle that escaped since the ids were listed is gone (a
        // list build follows at once)
        let slots = |ids: &[u64]| ids.iter().filter_map(|id| slot.get(id).copied()).collect();
        self.send = self.send_ids.iter().map(|ids| slots(ids)).collect();
        self.recv = self.recv_ids.iter().map(|ids| slots(ids)).collect();
    }

    /// Sends the state of the particles other ranks hold as ghosts
    /// (position, velocity, ω, force, torque, periodic unwrap) and gives
    /// this rank's ghosts their owners' state.
    fn refresh_ghosts(&mut self) {
        let p = &self.sim.particles;
        let out: Vec<Vec<f64>> = self
            .send
            .iter()
            .map(|slots| {
                let mut v = Vec::with_capacity(slots.len() * GHOST_WORDS * 3);
                for &i in slots {
                    push_vec(&mut v, p.pos[i]);
                    push_vec(&mut v, p.vel[i]);
                    push_ang::<D>(&mut v, p.omega[i]);
                    push_vec(&mut v, p.force[i]);
                    push_ang::<D>(&mut v, p.torque[i]);
                    push_vec(&mut v, p.unwrap[i]);
                }
                v
            })
            .collect();
        let me = self.comm.rank();
        self.traffic.bytes += out
            .iter()
            .enumerate()
            .filter(|&(d, _)| d != me)
            .map(|(_, v)| 8 * v.len() as u64)
            .sum::<u64>();
        let words = 4 * D::DIM + 6;
        let lens: Vec<usize> = self.recv.iter().map(|s| s.len() * words).collect();
        let t = std::time::Instant::now();
        let got = self.comm.exchange_known_f64(out, &lens);
        self.traffic.seconds += t.elapsed().as_secs_f64();
        self.traffic.calls += 1;
        let p = &mut self.sim.particles;
        for (slots, v) in self.recv.iter().zip(got) {
            let mut k = 0;
            for &i in slots {
                p.pos[i] = take_vec(&v, &mut k);
                p.vel[i] = take_vec(&v, &mut k);
                p.omega[i] = take_ang::<D>(&v, &mut k);
                p.force[i] = take_vec(&v, &mut k);
                p.torque[i] = take_ang::<D>(&v, &mut k);
                p.unwrap[i] = take_vec(&v, &mut k);
            }
        }
    }
}

/// Six quantities per ghost, each of at most three numbers.
const GHOST_WORDS: usize = 6;

fn push_vec<V: Vector>(v: &mut Vec<f64>, x: V) {
    v.extend((0..V::DIM).map(|a| x.get(a)));
}

fn take_vec<V: Vector>(v: &[f64], k: &mut usize) -> V {
    let mut x = V::ZERO;
    for a in 0..V::DIM {
        x.set(a, v[*k + a]);
    }
    *k += V::DIM;
    x
}

fn push_ang<D: Dim>(v: &mut Vec<f64>, w: D::Angular) {
    v.extend_from_slice(&w.to_array3());
}

fn take_ang<D: Dim>(v: &[f64], k: &mut usize) -> D::Angular {
    let a = [v[*k], v[*k + 1], v[*k + 2]];
    *k += 3;
    D::Angular::from_array3(a)
}

/// What [`run_in_threads`] gathered at the end of a run.
pub struct Outcome<D: Dim> {
    /// Every particle, in id order.
    pub particles: Particles<D>,
    /// Every escape, by step and id.
    pub escapes: Vec<Escape<D::Vector>>,
    /// Particles that changed subdomain at list builds.
    pub crossings: u64,
    /// Contact histories two subdomains held with different values.
    pub conflicts: u64,
    /// Per rank: owned particles and ghosts at the end.
    pub sizes: Vec<(usize, usize)>,
    /// The whole system's diagnostics ([`Rank::sample`]) at the start and
    /// every `max(steps / 10, 1)` steps, and at the end.
    pub samples: Vec<Sample>,
    /// The mobile particles' count, mass and momentum ([`Rank::totals`])
    /// at the rows of `samples`.
    pub totals: Vec<crate::measure::Totals>,
    /// The load balance at the end (the same on every rank).
    pub balance: Balance,
    /// Per rank: owned mobile particles at the start (after the planes
    /// were placed for them).
    pub start_sizes: Vec<usize>,
}

/// Runs the system of `params` and `particles` for `steps` steps cut into
/// `counts` subdomains, one thread each (this process's thread pool shared
/// by them), under the load balance `balance` ([`Rank::with_balance`]),
/// and gathers the result.
pub fn run_in_threads<D: Dim>(
    params: &SimParams<D>,
    particles: &Particles<D>,
    counts: [usize; 3],
    steps: u64,
    balance: Option<f64>,
) -> Result<Outcome<D>, String> {
    let n: usize = counts[..D::DIM].iter().product();
    let results: Vec<Result<Option<Outcome<D>>, String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = ThreadComm::group(n)
            .into_iter()
            .map(|comm| {
                scope.spawn(move || {
                    let (params, particles) = (params.clone(), particles.clone());
                    let mut rank =
                        Rank::with_balance(comm, params, particles, Some(counts), balance)
                            .map_err(|e| e.to_string())?;
                    let start = rank.to_root(encode(&rank.owned_mobile()));
                    let every = (steps / 10).max(1);
                    let mut samples: Vec<Sample> = rank.sample().into_iter().collect();
                    let mut totals: Vec<_> = rank.totals().into_iter().collect();
                    for k in 1..=steps {
                        rank.step().map_err(|e| e.to_string())?;
                        if k % every == 0 || k == steps {
                            samples.extend(rank.sample());
                            totals.extend(rank.totals());
                        }
                    }
                    let sizes = rank.to_root(encode(&rank.size()));
                    let p = rank.gather_particles();
                    let e = rank.gather_escapes();
                    let c = rank.gather_counts();
                    Ok(match (p, e, c, sizes, start) {
                        (
                            Some(particles),
                            Some(escapes),
                            Some((crossings, conflicts)),
                            Some(s),
                            Some(start),
                        ) => Some(Outcome {
                            particles,
                            escapes,
                            crossings,
                            conflicts,
                            sizes: s.iter().map(|b| decode(b)).collect(),
                            samples,
                            totals,
                            balance: rank.balance(),
                            start_sizes: start.iter().map(|b| decode(b)).collect(),
                        }),
                        _ => None,
                    })
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a subdomain thread panicked"))
            .collect()
    });
    let mut root = None;
    for r in results {
        if let Some(o) = r? {
            root = Some(o);
        }
    }
    Ok(root.expect("rank 0 gathers"))
}
