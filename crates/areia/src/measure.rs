//! Measurements on the state: the stress tensor and the solid fraction in
//! slabs across the box, the coordination number, and the tilt of a bed
//! in a rotating drum.
//!
//! The stress is the pressure-like tensor of granular mechanics (positive
//! in compression, the sign of LAMMPS's pressure tensor and of
//! MercuryCG's stress):
//!
//! `σ_ab = (1/V) [ Σ_c f_a l_b w_c + Σ_i m_i u_a u_b ]`
//!
//! with, for each touching contact `c`, `f` the force on particle `a`
//! and `l = x_a − x_b` the branch vector from the partner's centre (its
//! periodic image; for an analytic wall, `a`'s foot on the plane) to
//! `a`'s centre; `w_c` the fraction of the branch segment inside the slab
//! (Goldhirsch's / Hardy's line fraction, so that a slab's contact stress
//! is the mean over its thickness of the traction across the planes
//! through it: in static equilibrium the stress across a plane carries
//! the weight above it); `u = v − v̄` the velocity of the mobile particles
//! whose centres lie in the slab relative to the slab's mass-weighted mean
//! `v̄`. `V` is the slab's volume (its thickness times the box's
//! cross-section; an area in 2D). References: Babic 1997, Goldhirsch
//! 2010, Weinhart et al. 2012 (MercuryCG).

use crate::math::{Dim, Vector};
use crate::sim::Simulation;

/// The stress and solid fraction of one slab (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct SlabStress {
    /// Lower and upper bound of the slab along its axis (m).
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
    /// Contact part of the stress (Pa; N/m in 2D), row `a`, column `b`,
    /// padded with zeros to 3 × 3 in 2D.
    pub contact: [[f64; 3]; 3],
    /// Kinetic part (Pa; N/m in 2D).
    pub kinetic: [[f64; 3]; 3],
    /// Volume (area in 2D) of the mobile particles whose centres lie in
    /// the slab, divided by the slab's (m³/m³).
    pub solid_fraction: f64,
    /// Mobile particles whose centres lie in the slab.
    pub particles: usize,
    /// Their mass-weighted mean velocity (m/s), padded to 3.
    pub velocity: [f64; 3],
}

impl SlabStress {
    /// The total stress `contact + kinetic`.
    pub fn total(&self) -> [[f64; 3]; 3] {
        let mut s = self.contact;
        for (row, k) in s.iter_mut().zip(&self.kinetic) {
            for (x, y) in row.iter_mut().zip(k) {
                *x += y;
            }
        }
        s
    }
}

/// The box cut into `bins` equal slabs across `axis` (0 = x, 1 = y,
/// 2 = z), and each slab's stress and solid fraction at the current state.
/// A branch segment that leaves the box through a periodic face is wrapped
/// back. `None` when `axis` is not an axis of the space or `bins` is 0.
///
/// Every sum is exact and rounded once ([`SlabMass`], [`SlabSums`]), so the
/// result does not depend on the order of the particles and contacts: a
/// decomposed run's [`crate::domain::Rank::slab_stress`], which adds up
/// each subdomain's share, gives the same bits.
pub fn slab_stress<D: Dim>(
    sim: &Simulation<D>,
    axis: usize,
    bins: usize,
) -> Option<Vec<SlabStress>> {
    let slabs = Slabs::new(sim.params(), axis, bins)?;
    let p = &sim.particles;
    let mobile = || (0..p.len()).filter(|&i| p.inv_mass[i] != 0.0);
    let mut mass = SlabMass::new(&slabs);
    for i in mobile() {
        mass.add::<D>(&slabs, p, i);
    }
    let velocity = mass.velocities();
    let mut sums = SlabSums::new(&slabs);
    for c in sim.contacts() {
        sums.add_contact(&slabs, &c);
    }
    for i in mobile() {
        sums.add_fluctuation::<D>(&slabs, p, i, &velocity);
    }
    Some(slabs.finish(&mass, &sums))
}

/// The slabs of [`slab_stress`]: the box cut into `bins` equal slabs
/// across `axis`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slabs {
    axis: usize,
    bins: usize,
    /// Lower and upper bound of the box along the axis (m).
    lo: f64,
    hi: f64,
    /// Slab thickness (m).
    h: f64,
    /// A slab's volume (m³; m² in 2D): thickness × cross-section.
    volume: f64,
    periodic: bool,
}

impl Slabs {
    /// The slabs of the box of `prm`; `None` when `axis` is not an axis of
    /// the space or `bins` is 0.
    pub fn new<D: Dim>(prm: &crate::sim::SimParams<D>, axis: usize, bins: usize) -> Option<Self> {
        if axis >= D::DIM || bins == 0 {
            return None;
        }
        let (lo, hi) = (prm.box_min.get(axis), prm.box_max.get(axis));
        let h = (hi - lo) / bins as f64;
        let mut cross = 1.0;
        for d in 0..D::DIM {
            if d != axis {
                cross *= prm.box_max.get(d) - prm.box_min.get(d);
            }
        }
        Some(Self {
            axis,
            bins,
            lo,
            hi,
            h,
            volume: h * cross,
            periodic: prm.periodic[axis],
        })
    }

    /// Bounds of slab `k` along the axis (m).
    fn bounds(&self, k: usize) -> (f64, f64) {
        let lo = self.lo + k as f64 * self.h;
        let hi = if k + 1 == self.bins {
            self.hi
        } else {
            self.lo + (k + 1) as f64 * self.h
        };
        (lo, hi)
    }

    /// The slab holding a centre at `z` along the axis, if inside the box.
    fn bin(&self, z: f64) -> Option<usize> {
        if !(self.lo..=self.hi).contains(&z) {
            return None;
        }
        Some((((z - self.lo) / self.h) as usize).min(self.bins - 1))
    }

    /// Each slab's stress from the merged sums of every particle and
    /// contact: each sum rounded once, then divided by the slab's volume.
    pub fn finish(&self, mass: &SlabMass, sums: &SlabSums) -> Vec<SlabStress> {
        let velocity = mass.velocities();
        (0..self.bins)
            .map(|k| {
                let (lo, hi) = self.bounds(k);
                let per = |s: &[SumF64; 9]| -> [[f64; 3]; 3] {
                    std::array::from_fn(|a| {
                        std::array::from_fn(|b| s[3 * a + b].value() / self.volume)
                    })
                };
                SlabStress {
                    lo,
                    hi,
                    contact: per(&sums.slabs[k].contact),
                    kinetic: per(&sums.slabs[k].kinetic),
                    solid_fraction: mass.slabs[k].volume.value() / self.volume,
                    particles: mass.slabs[k].particles as usize,
                    velocity: velocity[k],
                }
            })
            .collect()
    }
}

// one exact sum (a superaccumulator): the same bits whatever the order
// of its terms and however they are split and merged
use bitrep::SumF64;

/// The first of [`slab_stress`]'s two passes, per slab: the mobile
/// particles whose centres lie in it, their mass, momentum and volume, as
/// exact sums. Mergeable across subdomains ([`SlabMass::merge`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlabMass {
    slabs: Vec<MassSums>,
}

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct MassSums {
    particles: u64,
    mass: SumF64,
    momentum: [SumF64; 3],
    volume: SumF64,
}

impl SlabMass {
    /// Empty sums for `slabs`.
    pub fn new(slabs: &Slabs) -> Self {
        Self {
            slabs: vec![MassSums::default(); slabs.bins],
        }
    }

    /// Adds the mobile particle in slot `i` of `p` to its slab (none when
    /// its centre lies outside the box).
    pub fn add<D: Dim>(&mut self, slabs: &Slabs, p: &crate::particles::Particles<D>, i: usize) {
        let Some(k) = slabs.bin(p.pos[i].get(slabs.axis)) else {
            return;
        };
        let s = &mut self.slabs[k];
        let m = p.mass[i];
        s.particles += 1;
        s.mass.add(m);
        for (sum, v) in s.momentum.iter_mut().zip(p.vel[i].to_array3()) {
            sum.add(m * v);
        }
        let r = p.radius[i];
        s.volume.add(if D::DIM == 2 {
            std::f64::consts::PI * r * r
        } else {
            4.0 / 3.0 * std::f64::consts::PI * r * r * r
        });
    }

    /// Each slab's mass-weighted mean velocity (m/s, padded to 3; zero in
    /// an empty slab), from the exact sums.
    pub fn velocities(&self) -> Vec<[f64; 3]> {
        self.slabs
            .iter()
            .map(|s| {
                let m = s.mass.value();
                if m > 0.0 {
                    s.momentum.each_ref().map(|p| p.value() / m)
                } else {
                    [0.0; 3]
                }
            })
            .collect()
    }

    /// Adds `other`'s sums (another subdomain's particles) to these.
    pub fn merge(&mut self, other: &Self) {
        for (s, o) in self.slabs.iter_mut().zip(&other.slabs) {
            s.particles += o.particles;
            s.mass.merge(&o.mass);
            for (a, b) in s.momentum.iter_mut().zip(&o.momentum) {
                a.merge(b);
            }
            s.volume.merge(&o.volume);
        }
    }

    /// The sums as bytes (MessagePack), for [`SlabMass::from_bytes`] on
    /// another rank.
    pub fn to_bytes(&self) -> Vec<u8> {
        rmp_serde::to_vec(self).expect("sums serialise")
    }

    /// The sums of [`SlabMass::to_bytes`] for `slabs`; `None` when `b` is
    /// not such bytes.
    pub fn from_bytes(slabs: &Slabs, b: &[u8]) -> Option<Self> {
        let out: Self = rmp_serde::from_slice(b).ok()?;
        (out.slabs.len() == slabs.bins).then_some(out)
    }
}

/// The second of [`slab_stress`]'s passes, per slab: the contact terms
/// `f_a l_b w` and the kinetic terms `m u_a u_b` (row-major, 3 × 3), as
/// exact sums. Mergeable across subdomains ([`SlabSums::merge`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlabSums {
    slabs: Vec<StressTerms>,
}

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct StressTerms {
    contact: [SumF64; 9],
    kinetic: [SumF64; 9],
}

impl SlabSums {
    /// Empty sums for `slabs`.
    pub fn new(slabs: &Slabs) -> Self {
        Self {
            slabs: vec![StressTerms::default(); slabs.bins],
        }
    }

    /// Adds contact `c`'s `f ⊗ l` to the slabs its branch segment crosses,
    /// by the fraction of the segment in each (see the module docs).
    pub fn add_contact<V: Vector>(&mut self, slabs: &Slabs, c: &crate::sim::ContactForce<V>) {
        let (lo, hi, h, bins) = (slabs.lo, slabs.hi, slabs.h, slabs.bins);
        let length = hi - lo;
        let f = c.force.to_array3();
        let l = (c.xa - c.xb).to_array3();
        let (za, zb) = (c.xa.get(slabs.axis), c.xb.get(slabs.axis));
        let (z0, z1) = (za.min(zb), za.max(zb));
        let span = z1 - z0;
        let shifts: &[f64] = if slabs.periodic {
            &[-length, 0.0, length]
        } else {
            &[0.0]
        };
        for &s in shifts {
            let (a, b) = (z0 + s, z1 + s);
            if b < lo || a > hi {
                continue;
            }
            let first = (((a - lo) / h).floor().max(0.0) as usize).min(bins - 1);
            let last = (((b - lo) / h).floor().max(0.0) as usize).min(bins - 1);
            for k in first..=last {
                let (slo, shi) = slabs.bounds(k);
                let w = if span > 0.0 {
                    (b.min(shi) - a.max(slo)).max(0.0) / span
                } else if k == first {
                    // a segment across the axis lies in one slab
                    1.0
                } else {
                    0.0
                };
                if w == 0.0 {
                    continue;
                }
                let sums = &mut self.slabs[k].contact;
                for (row, fa) in sums.chunks_exact_mut(3).zip(f) {
                    for (x, lb) in row.iter_mut().zip(l) {
                        x.add(fa * lb * w);
                    }
                }
            }
        }
    }

    /// Adds the mobile particle in slot `i`'s `m u ⊗ u`, `u` its velocity
    /// less its slab's mean `velocity` ([`SlabMass::velocities`]).
    pub fn add_fluctuation<D: Dim>(
        &mut self,
        slabs: &Slabs,
        p: &crate::particles::Particles<D>,
        i: usize,
        velocity: &[[f64; 3]],
    ) {
        let Some(k) = slabs.bin(p.pos[i].get(slabs.axis)) else {
            return;
        };
        let v = p.vel[i].to_array3();
        let u: [f64; 3] = std::array::from_fn(|d| v[d] - velocity[k][d]);
        let m = p.mass[i];
        let sums = &mut self.slabs[k].kinetic;
        for (row, ua) in sums.chunks_exact_mut(3).zip(u) {
            for (x, ub) in row.iter_mut().zip(u) {
                x.add(m * ua * ub);
            }
        }
    }

    /// Adds `other`'s sums (another subdomain's contacts and particles).
    pub fn merge(&mut self, other: &Self) {
        for (s, o) in self.slabs.iter_mut().zip(&other.slabs) {
            for (a, b) in s.contact.iter_mut().zip(&o.contact) {
                a.merge(b);
            }
            for (a, b) in s.kinetic.iter_mut().zip(&o.kinetic) {
                a.merge(b);
            }
        }
    }

    /// The sums as bytes (MessagePack), for [`SlabSums::from_bytes`] on
    /// another rank.
    pub fn to_bytes(&self) -> Vec<u8> {
        rmp_serde::to_vec(self).expect("sums serialise")
    }

    /// The sums of [`SlabSums::to_bytes`] for `slabs`; `None` when `b` is
    /// not such bytes.
    pub fn from_bytes(slabs: &Slabs, b: &[u8]) -> Option<Self> {
        let out: Self = rmp_serde::from_slice(b).ok()?;
        (out.slabs.len() == slabs.bins).then_some(out)
    }
}

/// The mobile particles' count, mass and momentum: what a decomposed run
/// must not lose ([`totals`], [`crate::domain::Rank::totals`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Totals {
    /// Mobile particles.
    pub count: u64,
    /// Their mass (kg).
    pub mass: f64,
    /// Their momentum `Σ m v` (kg m/s; kg m/s in 2D too), padded to 3.
    pub momentum: [f64; 3],
}

/// The exact sums behind [`Totals`], mergeable across subdomains.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TotalSums {
    count: u64,
    mass: SumF64,
    momentum: [SumF64; 3],
}

impl TotalSums {
    /// Adds the particle in slot `i` of `p`.
    pub fn add<D: Dim>(&mut self, p: &crate::particles::Particles<D>, i: usize) {
        let m = p.mass[i];
        self.count += 1;
        self.mass.add(m);
        for (s, v) in self.momentum.iter_mut().zip(p.vel[i].to_array3()) {
            s.add(m * v);
        }
    }

    /// Adds another subdomain's sums.
    pub fn merge(&mut self, o: &Self) {
        self.count += o.count;
        self.mass.merge(&o.mass);
        for (a, b) in self.momentum.iter_mut().zip(&o.momentum) {
            a.merge(b);
        }
    }

    /// The totals, each sum rounded once.
    pub fn value(&self) -> Totals {
        Totals {
            count: self.count,
            mass: self.mass.value(),
            momentum: self.momentum.each_ref().map(SumF64::value),
        }
    }
}

/// The totals of the mobile particles of `p`, as exact sums: the same bits
/// in any order and any split into subdomains.
pub fn totals<D: Dim>(p: &crate::particles::Particles<D>) -> Totals {
    let mut s = TotalSums::default();
    for i in (0..p.len()).filter(|&i| p.inv_mass[i] != 0.0) {
        s.add(p, i);
    }
    s.value()
}

/// The tilt of the bed in a rotating drum (rad): the angle, about the
/// drum's axis `axis` (unit; ignored in 2D, where it is z) and
/// right-handed, from the direction of `gravity` to the direction from
/// the axis (through `centre`) to the mobile particles' centre of mass,
/// both taken across the axis. Positive when the bed is carried the way
/// a positive spin turns the drum.
///
/// A bed with a flat free surface in a circular drum is a circular
/// segment, whose centre of mass lies on the radius perpendicular to its
/// chord: this angle is then the surface's angle to the horizontal, the
/// dynamic angle of repose, for any fill (the centre-of-mass method of
/// drum experiments; an S-shaped surface at high Froude numbers gives
/// its mean tilt). `None` without mobile particles or when the centre
/// of mass lies on the axis.
pub fn bed_angle<D: Dim>(
    p: &crate::particles::Particles<D>,
    centre: D::Vector,
    axis: D::Vector,
    gravity: D::Vector,
) -> Option<f64> {
    let (mut m, mut mx) = (0.0, D::Vector::ZERO);
    for i in 0..p.len() {
        if p.inv_mass[i] > 0.0 {
            m += p.mass[i];
            mx += p.pos[i] * p.mass[i];
        }
    }
    if m <= 0.0 {
        return None;
    }
    let across = |v: D::Vector| {
        if D::DIM == 2 {
            v
        } else {
            v - axis * v.dot(axis)
        }
    };
    let d = across(mx / m - centre);
    let g = across(gravity);
    if d.length() == 0.0 || g.length() == 0.0 {
        return None;
    }
    let z = crate::math::Angular::to_array3(g.cross(d));
    let a = if D::DIM == 2 {
        [0.0, 0.0, 1.0]
    } else {
        axis.to_array3()
    };
    let sin = z[0] * a[0] + z[1] * a[1] + z[2] * a[2];
    Some(sin.atan2(g.dot(d)))
}

/// The coordination of the mobile particles ([`coordination`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coordination {
    /// Mean number of touching contacts per mobile particle, contacts
    /// with walls and frozen particles included (a contact between two
    /// mobile particles counts for both).
    pub mean: f64,
    /// Fraction of the mobile particles that are rattlers: fewer than
    /// `DIM + 1` contacts (3 in 2D, 4 in 3D), too few to be held in place
    /// (the single-pass criterion of jamming studies, e.g. O'Hern et al.
    /// 2003; an iterated removal would find at least as many).
    pub rattlers: f64,
    /// Mean contacts per mobile particle over the non-rattlers only
    /// (their contacts with rattlers included).
    pub mean_without_rattlers: f64,
}

/// The coordination number of the current state: every touching contact
/// ([`Simulation::contacts`]) counted for its mobile particles. `None`
/// without mobile particles.
pub fn coordination<D: Dim>(sim: &Simulation<D>) -> Option<Coordination> {
    let p = &sim.particles;
    let mut z = vec![0u32; p.len()];
    for c in sim.contacts() {
        z[c.a] += 1;
        if let crate::sim::Touching::Particle(b) = c.b
            && p.inv_mass[b] > 0.0
        {
            z[b] += 1;
        }
    }
    let mobile: Vec<u32> = (0..p.len())
        .filter(|&i| p.inv_mass[i] > 0.0)
        .map(|i| z[i])
        .collect();
    if mobile.is_empty() {
        return None;
    }
    let n = mobile.len() as f64;
    let held: Vec<u32> = mobile
        .iter()
        .copied()
        .filter(|&k| k as usize > D::DIM)
        .collect();
    Some(Coordination {
        mean: mobile.iter().map(|&k| k as f64).sum::<f64>() / n,
        rattlers: (mobile.len() - held.len()) as f64 / n,
        mean_without_rattlers: if held.is_empty() {
            0.0
        } else {
            held.iter().map(|&k| k as f64).sum::<f64>() / held.len() as f64
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::{Damping, NormalLaw};
    use crate::math::D2;
    use crate::particles::{ParticleInit, Particles};
    use crate::sim::SimParams;
    use glam::DVec2;

    /// A disc with six neighbours around it, each touching it and its two
    /// neighbours (a hexagonal cell, spacing 1e-3 below the diameter):
    /// the centre has 6 contacts, each outer disc 3; a line of three is
    /// all rattlers; one wall contact counts.
    #[test]
    fn a_hexagonal_cell_has_the_coordination_of_its_lattice() {
        let law = NormalLaw::linear(1e3, Damping::None);
        let prm = SimParams::<D2>::new(DVec2::splat(-1.0), DVec2::splat(1.0), 1e-5, law.into());
        let (r, a) = (0.01, 0.02 * (1.0 - 1e-3));
        let mut p = Particles::new();
        p.push(ParticleInit::new(DVec2::ZERO, r, 1.0));
        for k in 0..6 {
            let t = std::f64::consts::PI / 3.0 * k as f64;
            p.push(ParticleInit::new(DVec2::new(t.cos(), t.sin()) * a, r, 1.0));
        }
        let sim = Simulation::new(prm.clone(), p).unwrap();
        let c = coordination(&sim).unwrap();
        assert!((c.mean - 24.0 / 7.0).abs() < 1e-15, "{c:?}");
        assert_eq!(c.rattlers, 0.0);
        assert!((c.mean_without_rattlers - 24.0 / 7.0).abs() < 1e-15);
        // a line of three: 1, 2, 1 contacts, all below 3
        let mut p = Particles::new();
        for k in 0..3 {
            p.push(ParticleInit::new(DVec2::new(a * k as f64, 0.0), r, 1.0));
        }
        let sim = Simulation::new(prm.clone(), p).unwrap();
        let c = coordination(&sim).unwrap();
        assert!(
            (c.mean - 4.0 / 3.0).abs() < 1e-15 && c.rattlers == 1.0,
            "{c:?}"
        );
        assert_eq!(c.mean_without_rattlers, 0.0);
        // a disc on a floor: one contact
        let mut prm = prm;
        prm.walls = vec![crate::wall::Wall::new(DVec2::new(0.0, -0.5), DVec2::Y).unwrap()];
        let mut p = Particles::new();
        p.push(ParticleInit::new(DVec2::new(0.0, -0.5 + r * 0.999), r, 1.0));
        let sim = Simulation::new(prm, p).unwrap();
        assert_eq!(coordination(&sim).unwrap().mean, 1.0);
    }
}

#[cfg(test)]
mod stress_tests {
    use super::*;
    use crate::contact::{Damping, NormalLaw};
    use crate::math::D2;
    use crate::particles::{ParticleInit, Particles};
    use crate::sim::SimParams;
    use glam::DVec2;

    /// A packed, agitated layer of discs in a box periodic along x, with
    /// overlaps of a few percent and velocities of mixed signs.
    fn packed() -> Simulation<D2> {
        let law = NormalLaw::linear(1e4, Damping::None);
        let mut prm = SimParams::<D2>::new(DVec2::ZERO, DVec2::new(0.4, 0.3), 1e-5, law.into());
        prm.periodic = [true, false, false];
        let mut p = Particles::new();
        let (r, a) = (0.01, 0.0195);
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for row in 0..12 {
            for col in 0..20 {
                let x = DVec2::new(
                    (col as f64 + 0.5 * (row % 2) as f64) * a + r,
                    row as f64 * a * 0.866 + r,
                );
                let v = DVec2::new(next(), next()) * 3.0;
                let m = 1.0 + 0.3 * next();
                p.push(ParticleInit::new(x, r * (1.0 + 0.05 * next()), m).with_vel(v));
            }
        }
        Simulation::new(prm, p).unwrap()
    }

    /// The slab stress is the same bits in any order of the grains and
    /// contacts and however they are split and merged (through bytes),
    /// and equals the plain f64 sums to round-off; on this data plain sums
    /// do depend on the order, so an order-dependent sum would fail here.
    #[test]
    fn slab_sums_are_exact_in_any_order_and_split() {
        let sim = packed();
        let (axis, bins) = (1, 7);
        let direct = slab_stress(&sim, axis, bins).unwrap();
        let slabs = Slabs::new(sim.params(), axis, bins).unwrap();
        let p = &sim.particles;
        let mut contacts = sim.contacts();
        assert!(contacts.len() > 300, "{} contacts", contacts.len());
        contacts.reverse();
        let grains: Vec<usize> = (0..p.len()).rev().collect();
        // two shards, odd and even, each through its bytes
        let shard = |k: usize| {
            let mut m = SlabMass::new(&slabs);
            for &i in grains.iter().skip(k).step_by(2) {
                m.add::<D2>(&slabs, p, i);
            }
            SlabMass::from_bytes(&slabs, &m.to_bytes()).unwrap()
        };
        let mut mass = shard(1);
        mass.merge(&shard(0));
        let velocity = mass.velocities();
        let shard = |k: usize| {
            let mut s = SlabSums::new(&slabs);
            for c in contacts.iter().skip(k).step_by(3) {
                s.add_contact(&slabs, c);
            }
            for &i in grains.iter().skip(k).step_by(3) {
                s.add_fluctuation::<D2>(&slabs, p, i, &velocity);
            }
            SlabSums::from_bytes(&slabs, &s.to_bytes()).unwrap()
        };
        let mut sums = shard(2);
        sums.merge(&shard(0));
        sums.merge(&shard(1));
        let split = slabs.finish(&mass, &sums);
        let bits = |s: &[SlabStress]| -> Vec<u64> {
            s.iter()
                .flat_map(|x| {
                    let mut v: Vec<f64> = x
                        .contact
                        .iter()
                        .chain(&x.kinetic)
                        .flatten()
                        .copied()
                        .collect();
                    v.extend(x.velocity);
                    v.push(x.solid_fraction);
                    v.into_iter().map(f64::to_bits)
                })
                .collect()
        };
        assert_eq!(bits(&direct), bits(&split));
        assert_eq!(
            direct.iter().map(|s| s.particles).sum::<usize>(),
            p.len(),
            "every grain in a slab"
        );
        // the plain sums of the contact terms, forward and reversed
        let plain = |cs: &mut dyn Iterator<Item = &crate::sim::ContactForce<DVec2>>| {
            let mut s = vec![[0.0f64; 9]; bins];
            for c in cs {
                let mut one = SlabSums::new(&slabs);
                one.add_contact(&slabs, c);
                for (k, t) in one.slabs.iter().enumerate() {
                    for (x, y) in s[k].iter_mut().zip(&t.contact) {
                        *x += y.value();
                    }
                }
            }
            s
        };
        let (fwd, rev) = (
            plain(&mut contacts.iter().rev()),
            plain(&mut contacts.iter()),
        );
        assert_ne!(fwd, rev, "plain sums depend on the order on this data");
        let mut worst = 0.0f64;
        for (k, s) in direct.iter().enumerate() {
            let scale = fwd[k].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (a, b) in s.contact.iter().flatten().zip(&fwd[k]) {
                let d = (a * slabs.volume - b).abs() / scale.max(f64::MIN_POSITIVE);
                worst = worst.max(d);
                // measured 5.8e-16
                assert!(d <= 2e-15, "slab {k}: {a} vs {b}");
            }
        }
        eprintln!("exact against plain sums: within {worst:.1e} of the slab's largest");
        // bytes that are not a rank's sums are refused, not misread
        let b = mass.to_bytes();
        assert!(SlabMass::from_bytes(&slabs, &b[..b.len() - 1]).is_none());
        assert!(SlabSums::from_bytes(&slabs, &b).is_none());
    }
}
