//! Particle storage as a structure of arrays.

use crate::math::{Dim, Vector};

/// One particle's initial data, used to add particles to [`Particles`].
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleInit<V> {
    /// Centre position (m).
    pub pos: V,
    /// Velocity (m/s).
    pub vel: V,
    /// Radius (m), > 0.
    pub radius: f64,
    /// Mass (kg), > 0. Ignored for the dynamics of frozen particles.
    pub mass: f64,
    /// Electric charge (C), used by a uniform electric field (F = q E).
    pub charge: f64,
    /// Frozen particles take part in contacts but are never moved.
    pub frozen: bool,
    /// Type or material index (0-based), carried to the output.
    pub kind: u32,
}

impl<V: Vector> ParticleInit<V> {
    /// A mobile, uncharged particle of type 0 at rest.
    pub fn new(pos: V, radius: f64, mass: f64) -> Self {
        Self {
            pos,
            vel: V::ZERO,
            radius,
            mass,
            charge: 0.0,
            frozen: false,
            kind: 0,
        }
    }
    /// The same particle with velocity `vel`.
    pub fn with_vel(mut self, vel: V) -> Self {
        self.vel = vel;
        self
    }
    /// The same particle, frozen (immobile).
    pub fn frozen(mut self) -> Self {
        self.frozen = true;
        self
    }
}

/// All particles of a simulation: one `Vec` per field, all of equal length.
///
/// Index `i` is a particle's current slot; slots change when particles are
/// removed, `id` never does. `inv_mass` is 0 for frozen particles, so that a
/// contact with a frozen particle has the reduced mass of the mobile one,
/// exactly as a contact with an analytic wall.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Particles<D: Dim> {
    /// Centre positions (m).
    pub pos: Vec<D::Vector>,
    /// Velocities (m/s).
    pub vel: Vec<D::Vector>,
    /// Total force of the last force evaluation (N).
    pub force: Vec<D::Vector>,
    /// Radii (m).
    pub radius: Vec<f64>,
    /// Masses (kg).
    pub mass: Vec<f64>,
    /// Inverse masses (1/kg); 0 for frozen particles.
    pub inv_mass: Vec<f64>,
    /// Charges (C).
    pub charge: Vec<f64>,
    /// Frozen flags. Change them with [`Particles::set_frozen`], which keeps
    /// the mobile count, the inverse mass and the caches consistent.
    pub frozen: Vec<bool>,
    /// Stable identifiers, 0-based in order of creation.
    pub id: Vec<u64>,
    /// Type or material index.
    pub kind: Vec<u32>,
    next_id: u64,
    generation: u64,
    mobile: usize,
}

impl<D: Dim> Particles<D> {
    /// No particles.
    pub fn new() -> Self {
        Self {
            pos: Vec::new(),
            vel: Vec::new(),
            force: Vec::new(),
            radius: Vec::new(),
            mass: Vec::new(),
            inv_mass: Vec::new(),
            charge: Vec::new(),
            frozen: Vec::new(),
            id: Vec::new(),
            kind: Vec::new(),
            next_id: 0,
            generation: 0,
            mobile: 0,
        }
    }

    /// Changes whenever particles are added or removed (slots move), so that
    /// caches of slot indices know when to rebuild.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Number of particles (mobile and frozen).
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Number of mobile (not frozen) particles.
    pub fn mobile_count(&self) -> usize {
        self.mobile
    }

    /// Adds a particle and returns its id.
    pub fn push(&mut self, p: ParticleInit<D::Vector>) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        self.generation += 1;
        self.mobile += usize::from(!p.frozen);
        self.pos.push(p.pos);
        self.vel
            .push(if p.frozen { D::Vector::ZERO } else { p.vel });
        self.force.push(D::Vector::ZERO);
        self.radius.push(p.radius);
        self.mass.push(p.mass);
        self.inv_mass
            .push(if p.frozen { 0.0 } else { 1.0 / p.mass });
        self.charge.push(p.charge);
        self.frozen.push(p.frozen);
        self.id.push(id);
        self.kind.push(p.kind);
        id
    }

    /// Freezes (immobile, `inv_mass = 0`, `v = 0`) or releases particle `i`.
    pub fn set_frozen(&mut self, i: usize, frozen: bool) {
        if self.frozen[i] != frozen {
            self.frozen[i] = frozen;
            self.inv_mass[i] = if frozen { 0.0 } else { 1.0 / self.mass[i] };
            if frozen {
                self.vel[i] = D::Vector::ZERO;
                self.mobile -= 1;
            } else {
                self.mobile += 1;
            }
            self.generation += 1;
        }
    }

    /// Largest radius (0 when empty).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Reorders the particles: slot `i` receives the particle of slot
    /// `order[i]`. `order` must be a permutation of `0..len`.
    pub fn permute(&mut self, order: &[u32]) {
        assert_eq!(order.len(), self.len());
        self.generation += 1;
        permute_vec(&mut self.pos, order);
        permute_vec(&mut self.vel, order);
        permute_vec(&mut self.force, order);
        permute_vec(&mut self.radius, order);
        permute_vec(&mut self.mass, order);
        permute_vec(&mut self.inv_mass, order);
        permute_vec(&mut self.charge, order);
        permute_vec(&mut self.frozen, order);
        permute_vec(&mut self.id, order);
        permute_vec(&mut self.kind, order);
    }

    /// Keeps the particles for which `keep[i]` is true, preserving order.
    /// `keep.len()` must equal [`Self::len`].
    pub fn retain(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len());
        self.generation += 1;
        retain_vec(&mut self.pos, keep);
        retain_vec(&mut self.vel, keep);
        retain_vec(&mut self.force, keep);
        retain_vec(&mut self.radius, keep);
        retain_vec(&mut self.mass, keep);
        retain_vec(&mut self.inv_mass, keep);
        retain_vec(&mut self.charge, keep);
        retain_vec(&mut self.frozen, keep);
        retain_vec(&mut self.id, keep);
        retain_vec(&mut self.kind, keep);
        self.mobile = self.frozen.iter().filter(|f| !**f).count();
    }
}

/// Reorders `v` so that `v[i]` becomes the old `v[order[i]]` (an empty `v`
/// stays empty).
pub fn permute_vec<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
    if v.is_empty() {
        return;
    }
    let old = std::mem::take(v);
    v.extend(order.iter().map(|&k| old[k as usize]));
}

/// Keeps `v[i]` where `keep[i]`, in order.
pub fn retain_vec<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut k = keep.iter();
    v.retain(|_| *k.next().expect("mask as long as vector"));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::D2;
    use glam::DVec2;

    #[test]
    fn retain_keeps_fields_aligned() {
        let mut p = Particles::<D2>::new();
        for i in 0..5 {
            p.push(ParticleInit::new(
                DVec2::splat(i as f64),
                1.0 + i as f64,
                2.0,
            ));
        }
        p.push(ParticleInit::new(DVec2::ZERO, 9.0, 1.0).frozen());
        p.retain(&[true, false, true, false, true, true]);
        assert_eq!(p.id, vec![0, 2, 4, 5]);
        assert_eq!(p.radius, vec![1.0, 3.0, 5.0, 9.0]);
        assert_eq!(p.pos[1], DVec2::splat(2.0));
        assert_eq!(p.inv_mass, vec![0.5, 0.5, 0.5, 0.0]);
        assert_eq!(p.mobile_count(), 3);
        let mut q = p.clone();
        q.permute(&[3, 0, 2, 1]);
        assert_eq!(q.id, vec![5, 0, 4, 2]);
        assert_eq!(q.radius, vec![9.0, 1.0, 5.0, 3.0]);
        assert_eq!(q.inv_mass, vec![0.0, 0.5, 0.5, 0.5]);
        p.set_frozen(0, true);
        assert_eq!((p.mobile_count(), p.inv_mass[0]), (2, 0.0));
        p.set_frozen(0, false);
        assert_eq!((p.mobile_count(), p.inv_mass[0]), (3, 0.5));
    }
}
