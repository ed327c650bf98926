//! Insertion of particles during a run (pouring): LAMMPS's `fix pour`,
//! LIGGGHTS's `insert/rate/region`, MercuryDPM's insertion boundaries.
//!
//! An [`Inserter`] adds particles in a box region at a rate: at every
//! insertion event (each `every` steps) it places the particles that bring
//! its count to `rate · t` (never more than `count` in all) at random
//! positions in the region that overlap no particle, no analytic wall and
//! no other new particle. What it cannot place in its attempts waits for
//! the next event. The random numbers of an event are drawn from a
//! generator seeded by the inserter's seed, its index and the step, so a
//! resumed run inserts exactly the particles an uninterrupted one does;
//! the state keeps only the count inserted so far. The new particles'
//! kinetic and potential energy enters the ledger's `inserted` term.

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{Rng, SeedableRng};

use crate::math::Vector;
use crate::particles::ParticleInit;
use crate::sizes::SizeDistribution;

/// The most particles one insertion event places (the placement test is
/// quadratic in them); what is left waits for the next events.
pub const MAX_PER_EVENT: u64 = 10_000;

/// A region that inserts particles at a rate (see the module docs).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Inserter<V> {
    /// Lower corner of the region (m): every new particle lies wholly in
    /// `[min, max]`.
    pub min: V,
    /// Upper corner (m).
    pub max: V,
    /// Particles per second.
    pub rate: f64,
    /// The most particles it inserts in the run.
    pub count: u64,
    /// Steps between insertion events (≥ 1).
    pub every: u64,
    /// Radii are drawn uniformly from `[radius[0], radius[1]]` (m), or
    /// from `sizes` within these bounds.
    pub radius: [f64; 2],
    /// The size distribution (`None`: uniform on `radius`), whose
    /// [`SizeDistribution::bounds`] are `radius`.
    #[serde(default)]
    pub sizes: Option<SizeDistribution>,
    /// Mass `m = mass_coefficient · r^mass_power` (kg): a density times
    /// the volume (power 3) or area (power 2) of a sphere or disc.
    pub mass_coefficient: f64,
    /// See `mass_coefficient`.
    pub mass_power: i32,
    /// Moment of inertia `I = inertia_factor · m r²` (∞ for 0: no
    /// rotation).
    pub inertia_factor: f64,
    /// Initial velocity (m/s).
    pub velocity: V,
    /// Material index.
    pub material: u16,
    /// Type index (carried to the output).
    pub kind: u32,
    /// Seed of the event generators.
    pub seed: u64,
}

impl<V: Vector> Inserter<V> {
    /// How many particles the inserter should have placed by time `t`
    /// (s): `min(count, ⌊rate · t⌋)`.
    pub fn target(&self, t: f64) -> u64 {
        let n = (self.rate * t).floor();
        if n >= self.count as f64 {
            self.count
        } else {
            n.max(0.0) as u64
        }
    }

    /// Why the inserter cannot run, or `Ok` (a checkpoint's inserters are
    /// input; the scenario reader builds only valid ones).
    pub fn check(&self) -> Result<(), String> {
        let [r0, r1] = self.radius;
        let m = self.mass(r0);
        let ok = self.min.is_finite()
            && self.max.is_finite()
            && (0..V::DIM).all(|k| self.max.get(k) - self.min.get(k) >= 2.0 * r1)
            && self.rate > 0.0
            && self.rate.is_finite()
            && self.every >= 1
            && r0 > 0.0
            && r0 <= r1
            && r1.is_finite()
            && matches!(self.mass_power, 2 | 3)
            && m > 0.0
            && self.mass(r1).is_finite()
            && self.inertia_factor >= 0.0
            && self.inertia_factor.is_finite()
            && self.velocity.is_finite()
            && self.sizes.as_ref().is_none_or(|d| {
                let (lo, hi) = d.bounds();
                lo == r0 && hi == r1
            });
        if ok {
            Ok(())
        } else {
            Err(
                "an inserter with an invalid region, rate, interval, radius, mass or velocity"
                    .into(),
            )
        }
    }

    /// The mass of a grain of radius `r` (kg):
    /// `mass_coefficient · r^mass_power`.
    pub fn mass(&self, r: f64) -> f64 {
        self.mass_coefficient * r.powi(self.mass_power)
    }

    /// The largest radius it inserts (m).
    pub fn max_radius(&self) -> f64 {
        self.radius[1]
    }

    /// The generator of the event at `step` of inserter number `index`.
    fn rng(&self, index: usize, step: u64) -> Xoshiro256PlusPlus {
        // SplitMix64 of the three, so that nearby seeds and steps give
        // unrelated streams
        let mut z = self
            .seed
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .wrapping_add((index as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9))
            .wrapping_add(step.wrapping_mul(0x94d0_49bb_1331_11eb));
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        Xoshiro256PlusPlus::seed_from_u64(z ^ (z >> 31))
    }

    /// Up to `n` new particles for the event at `step` of inserter
    /// `index`, each clear of the particles `(x, r)` of `near` (those that
    /// may reach into the region), of the surfaces `clear` (a position and
    /// radius are acceptable when it returns true) and of each other, in
    /// at most `20 n + 100` attempts; at most [`MAX_PER_EVENT`]. Each
    /// particle's radius is drawn once and kept while positions are tried
    /// for it, so that crowding does not favour small grains.
    pub fn place(
        &self,
        index: usize,
        step: u64,
        n: u64,
        near: &[(V, f64)],
        clear: &dyn Fn(V, f64) -> bool,
    ) -> Vec<ParticleInit<V>> {
        let mut rng = self.rng(index, step);
        let mut uni = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        let mut out: Vec<ParticleInit<V>> = Vec::new();
        // at most MAX_PER_EVENT a time: the rest waits for the next event
        let n = n.min(MAX_PER_EVENT);
        let attempts = 20 * n + 100;
        let mut tries = 0;
        let mass = |r: f64| self.mass(r);
        let mut next = None;
        while (out.len() as u64) < n && tries < attempts {
            tries += 1;
            let r = match next {
                Some(r) => r,
                None => {
                    let r = match &self.sizes {
                        None => Some(self.radius[0] + (self.radius[1] - self.radius[0]) * uni()),
                        Some(d) => d.draw_one(&mut uni, &mass),
                    };
                    // a truncation that holds almost nothing of its
                    // distribution (the scenario reader refuses those)
                    let Some(r) = r else { break };
                    next = Some(r);
                    r
                }
            };
            let mut x = self.min;
            for k in 0..V::DIM {
                let (a, b) = (self.min.get(k) + r, self.max.get(k) - r);
                x.set(k, a + (b - a) * uni());
            }
            let free = |y: V, s: f64| (y - x).length_squared() >= (r + s) * (r + s);
            if near.iter().all(|&(y, s)| free(y, s))
                && out.iter().all(|p| free(p.pos, p.radius))
                && clear(x, r)
            {
                next = None;
                let m = mass(r);
                let mut p = ParticleInit::new(x, r, m).with_vel(self.velocity);
                p.inertia = if self.inertia_factor > 0.0 {
                    self.inertia_factor * m * r * r
                } else {
                    f64::INFINITY
                };
                p.material = self.material;
                p.kind = self.kind;
                out.push(p);
            }
        }
        out
    }
}
