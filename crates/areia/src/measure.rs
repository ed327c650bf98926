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
pub fn slab_stress<D: Dim>(
    sim: &Simulation<D>,
    axis: usize,
    bins: usize,
) -> Option<Vec<SlabStress>> {
    if axis >= D::DIM || bins == 0 {
        return None;
    }
    let prm = sim.params();
    let (lo, hi) = (prm.box_min.get(axis), prm.box_max.get(axis));
    let length = hi - lo;
    let h = length / bins as f64;
    let mut cross = 1.0;
    for d in 0..D::DIM {
        if d != axis {
            cross *= prm.box_max.get(d) - prm.box_min.get(d);
        }
    }
    let volume = h * cross;
    let periodic = prm.periodic[axis];
    let mut out: Vec<SlabStress> = (0..bins)
        .map(|k| SlabStress {
            lo: lo + k as f64 * h,
            hi: if k + 1 == bins {
                hi
            } else {
                lo + (k + 1) as f64 * h
            },
            contact: [[0.0; 3]; 3],
            kinetic: [[0.0; 3]; 3],
            solid_fraction: 0.0,
            particles: 0,
            velocity: [0.0; 3],
        })
        .collect();
    // contacts: f ⊗ l by the fraction of the segment in each slab
    for c in sim.contacts() {
        let f = c.force.to_array3();
        let l = (c.xa - c.xb).to_array3();
        let (za, zb) = (c.xa.get(axis), c.xb.get(axis));
        let (z0, z1) = (za.min(zb), za.max(zb));
        let span = z1 - z0;
        let shifts: &[f64] = if periodic {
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
            for (k, slab) in out.iter_mut().enumerate().take(last + 1).skip(first) {
                let w = if span > 0.0 {
                    (b.min(slab.hi) - a.max(slab.lo)).max(0.0) / span
                } else if k == first {
                    // a segment across the axis lies in one slab
                    1.0
                } else {
                    0.0
                };
                if w == 0.0 {
                    continue;
                }
                for (row, fa) in slab.contact.iter_mut().zip(f) {
                    for (x, lb) in row.iter_mut().zip(l) {
                        *x += fa * lb * w / volume;
                    }
                }
            }
        }
    }
    // particles: solid fraction, mean velocity, velocity fluctuations
    let p = &sim.particles;
    let bin_of = |i: usize| -> Option<usize> {
        let z = p.pos[i].get(axis);
        if !(lo..=hi).contains(&z) {
            return None;
        }
        Some((((z - lo) / h) as usize).min(bins - 1))
    };
    let mut mass = vec![0.0; bins];
    let mut momentum = vec![[0.0; 3]; bins];
    let unit_volume = |r: f64| {
        if D::DIM == 2 {
            std::f64::consts::PI * r * r
        } else {
            4.0 / 3.0 * std::f64::consts::PI * r * r * r
        }
    };
    for i in 0..p.len() {
        if p.inv_mass[i] == 0.0 {
            continue;
        }
        let Some(k) = bin_of(i) else { continue };
        mass[k] += p.mass[i];
        for (m, v) in momentum[k].iter_mut().zip(p.vel[i].to_array3()) {
            *m += p.mass[i] * v;
        }
        out[k].solid_fraction += unit_volume(p.radius[i]) / volume;
        out[k].particles += 1;
    }
    for (k, slab) in out.iter_mut().enumerate() {
        if mass[k] > 0.0 {
            slab.velocity = momentum[k].map(|m| m / mass[k]);
        }
    }
    for i in 0..p.len() {
        if p.inv_mass[i] == 0.0 {
            continue;
        }
        let Some(k) = bin_of(i) else { continue };
        let v = p.vel[i].to_array3();
        let u: [f64; 3] = std::array::from_fn(|d| v[d] - out[k].velocity[d]);
        let m = p.mass[i];
        for (row, ua) in out[k].kinetic.iter_mut().zip(u) {
            for (x, ub) in row.iter_mut().zip(u) {
                *x += m * ua * ub / volume;
            }
        }
    }
    Some(out)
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
