//! Particle storage as a structure of arrays, defined by one field table.
//!
//! Every per-particle quantity is one `Vec` of [`Particles`], declared once
//! in the `fields!` table below. Reordering ([`Particles::permute`]),
//! removal ([`Particles::retain`]), checkpoints (serde) and the
//! simulation's own per-particle arrays ([`FieldOp`]) all go through the
//! table, so a new field is a new line in it (and its initial value in
//! [`Particles::push`]).

use crate::math::{Angular, Dim, Vector};

/// The moment-of-inertia factor κ of a particle, `I = κ m R²`.
pub const SPHERE_INERTIA: f64 = 0.4;
/// κ of a disc (a cylinder about its axis), `I = ½ m R²`.
pub const DISC_INERTIA: f64 = 0.5;

/// No wall: the [`Particles::wall`] of a particle that is not part of a
/// wall of frozen particles.
pub const NO_WALL: u32 = u32::MAX;

/// One particle's initial data, used to add particles to [`Particles`].
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleInit<V: Vector> {
    /// Centre position (m).
    pub pos: V,
    /// Velocity (m/s).
    pub vel: V,
    /// Angular velocity (rad/s): about z in 2D.
    pub omega: V::Angular,
    /// Radius (m), > 0.
    pub radius: f64,
    /// Mass (kg), > 0. Ignored for the dynamics of frozen particles.
    pub mass: f64,
    /// Moment of inertia (kg m²); infinite for a particle that does not
    /// rotate. [`ParticleInit::new`] sets a solid sphere's `⅖ m R²` (as
    /// LAMMPS does in 2D too); `½ m R²` is a disc.
    pub inertia: f64,
    /// Electric charge (C), used by a uniform electric field (F = q E).
    pub charge: f64,
    /// Frozen particles take part in contacts but are never moved.
    pub frozen: bool,
    /// Type index (0-based), carried to the output.
    pub kind: u32,
    /// Material index (0-based) into the simulation's law table.
    pub material: u16,
    /// The wall of frozen particles this particle belongs to, or
    /// [`NO_WALL`].
    pub wall: u32,
    /// The rigid body (of frozen particles) this particle moves with, or
    /// [`crate::rigid::NO_BODY`].
    pub body: u32,
}

impl<V: Vector> ParticleInit<V> {
    /// A mobile, uncharged particle of type and material 0 at rest, with a
    /// solid sphere's moment of inertia.
    pub fn new(pos: V, radius: f64, mass: f64) -> Self {
        Self {
            pos,
            vel: V::ZERO,
            omega: V::Angular::ZERO,
            radius,
            mass,
            inertia: SPHERE_INERTIA * mass * radius * radius,
            charge: 0.0,
            frozen: false,
            kind: 0,
            material: 0,
            wall: NO_WALL,
            body: crate::rigid::NO_BODY,
        }
    }
    /// The same particle with velocity `vel`.
    pub fn with_vel(mut self, vel: V) -> Self {
        self.vel = vel;
        self
    }
    /// The same particle with angular velocity `omega`.
    pub fn with_omega(mut self, omega: V::Angular) -> Self {
        self.omega = omega;
        self
    }
    /// The same particle, frozen (immobile), of the wall material
    /// ([`crate::contact::WALL_MATERIAL`]): against it the wall law acts.
    pub fn frozen(mut self) -> Self {
        self.frozen = true;
        self.material = crate::contact::WALL_MATERIAL;
        self
    }
}

/// An operation applied to every per-particle array in turn (reorder,
/// remove, resize): `apply` is called once per field with its vector.
pub trait FieldOp {
    /// Applies the operation to one field.
    fn apply<T: Copy + Default>(&mut self, v: &mut Vec<T>);
}

/// [`FieldOp`]: slot `i` receives the element of slot `order[i]` (empty
/// vectors stay empty).
pub struct Permute<'a>(pub &'a [u32]);

impl FieldOp for Permute<'_> {
    fn apply<T: Copy + Default>(&mut self, v: &mut Vec<T>) {
        permute_vec(v, self.0);
    }
}

/// [`FieldOp`]: keeps the elements where the mask is true, in order (empty
/// vectors stay empty).
pub struct Retain<'a>(pub &'a [bool]);

impl FieldOp for Retain<'_> {
    fn apply<T: Copy + Default>(&mut self, v: &mut Vec<T>) {
        if !v.is_empty() {
            retain_vec(v, self.0);
        }
    }
}

macro_rules! fields {
    ($( $(#[$doc:meta])* $name:ident : $ty:ty ),* $(,)?) => {
        /// All particles of a simulation: one `Vec` per field, all of equal
        /// length.
        ///
        /// Index `i` is a particle's current slot; slots change when
        /// particles are removed or reordered, `id` never does.
        /// `inv_mass` and `inv_inertia` are 0 for frozen particles, so that
        /// a contact with a frozen particle has the reduced mass of the
        /// mobile one, exactly as a contact with an analytic wall, and no
        /// integrator needs a branch.
        #[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
        #[serde(bound = "")]
        pub struct Particles<D: Dim> {
            $( $(#[$doc])* pub $name: Vec<$ty>, )*
            next_id: u64,
            generation: u64,
            mobile: usize,
        }

        impl<D: Dim> Particles<D> {
            /// No particles.
            pub fn new() -> Self {
                Self {
                    $( $name: Vec::new(), )*
                    next_id: 0,
                    generation: 0,
                    mobile: 0,
                }
            }

            /// Applies `op` to every field.
            pub fn visit(&mut self, op: &mut impl FieldOp) {
                $( op.apply(&mut self.$name); )*
            }

            /// Appends the particle in slot `i` of `other`, every field
            /// copied (its id too: `other` must not share ids with `self`);
            /// the id counter stays beyond it. A domain decomposition
            /// ([`crate::domain`]) builds each subdomain's particles so.
            pub fn push_from(&mut self, other: &Self, i: usize) {
                $( self.$name.push(other.$name.get(i).copied().unwrap_or_default()); )*
                self.generation += 1;
                self.mobile += usize::from(!other.frozen[i]);
                self.next_id = self.next_id.max(other.id[i] + 1);
            }

            /// The lengths of the fields, in table order (all equal in a
            /// consistent set).
            pub fn field_lens(&self) -> Vec<(&'static str, usize)> {
                vec![$( (stringify!($name), self.$name.len()), )*]
            }
        }
    };
}

fields! {
    /// Centre positions (m).
    pos: D::Vector,
    /// Velocities (m/s).
    vel: D::Vector,
    /// Total force of the last force evaluation (N).
    force: D::Vector,
    /// Angular velocities (rad/s; about z in 2D).
    omega: D::Angular,
    /// Total torque of the last force evaluation (N m).
    torque: D::Angular,
    /// Radii (m).
    radius: f64,
    /// Masses (kg).
    mass: f64,
    /// Inverse masses (1/kg); 0 for frozen particles.
    inv_mass: f64,
    /// Inverse moments of inertia (1/(kg m²)); 0 for frozen particles and
    /// for particles that do not rotate.
    inv_inertia: f64,
    /// Charges (C).
    charge: f64,
    /// Frozen flags. Change them with [`Particles::set_frozen`], which keeps
    /// the mobile count, the inverse mass and the caches consistent.
    frozen: bool,
    /// Stable identifiers, 0-based in order of creation.
    id: u64,
    /// Type index (output).
    kind: u32,
    /// Material index into the law table.
    material: u16,
    /// The wall of frozen particles a particle belongs to ([`NO_WALL`]).
    wall: u32,
    /// How far each particle has been moved back into the box through
    /// periodic faces (m): `pos + unwrap` is its unwrapped position, which
    /// the potential energy uses.
    unwrap: D::Vector,
    /// Inertia of mobile particles kept for `set_frozen` (kg m²).
    inertia: f64,
    /// The rigid body a frozen particle moves with (an index into
    /// [`crate::sim::SimParams::bodies`]), or [`crate::rigid::NO_BODY`].
    #[serde(default)]
    body: u32,
    /// Where a body's particle was at t = 0 (m): the body's motion places
    /// it from there ([`crate::rigid::RigidMotion::place`]).
    #[serde(default)]
    anchor: D::Vector,
}

impl<D: Dim> Particles<D> {
    /// Changes whenever particles are added, removed or reordered (slots
    /// move), so that caches of slot indices know when to rebuild.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Raises the id counter to at least `next` (ids handed out elsewhere:
    /// another subdomain's).
    pub fn reserve_ids(&mut self, next: u64) {
        self.next_id = self.next_id.max(next);
    }

    /// Makes this set's generation newer than `previous`, the generation
    /// of a set it replaces, so that caches of the old slots know they are
    /// stale.
    pub fn succeed(&mut self, previous: u64) {
        self.generation = self.generation.max(previous + 1);
    }

    /// Marks the slots as changed (after a [`Particles::visit`] that moved
    /// them).
    pub fn touch(&mut self) {
        self.generation += 1;
        self.mobile = self.frozen.iter().filter(|f| !**f).count();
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

    /// The id the next particle added will get.
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Adds a particle and returns its id.
    pub fn push(&mut self, p: ParticleInit<D::Vector>) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        self.generation += 1;
        self.mobile += usize::from(!p.frozen);
        let frozen = p.frozen;
        self.pos.push(p.pos);
        self.vel.push(if frozen { D::Vector::ZERO } else { p.vel });
        self.force.push(D::Vector::ZERO);
        self.omega
            .push(if frozen { D::Angular::ZERO } else { p.omega });
        self.torque.push(D::Angular::ZERO);
        self.radius.push(p.radius);
        self.mass.push(p.mass);
        self.inv_mass.push(if frozen { 0.0 } else { 1.0 / p.mass });
        self.inv_inertia
            .push(if frozen { 0.0 } else { 1.0 / p.inertia });
        self.charge.push(p.charge);
        self.frozen.push(frozen);
        self.id.push(id);
        self.kind.push(p.kind);
        self.material.push(p.material);
        self.wall.push(p.wall);
        self.unwrap.push(D::Vector::ZERO);
        self.inertia.push(p.inertia);
        self.body.push(if frozen {
            p.body
        } else {
            crate::rigid::NO_BODY
        });
        self.anchor.push(p.pos);
        id
    }

    /// Freezes (immobile, `inv_mass = 0`, `v = 0`, `ω = 0`) or releases
    /// particle `i`.
    pub fn set_frozen(&mut self, i: usize, frozen: bool) {
        if self.frozen[i] != frozen {
            self.frozen[i] = frozen;
            self.inv_mass[i] = if frozen { 0.0 } else { 1.0 / self.mass[i] };
            self.inv_inertia[i] = if frozen { 0.0 } else { 1.0 / self.inertia[i] };
            if frozen {
                self.vel[i] = D::Vector::ZERO;
                self.omega[i] = D::Angular::ZERO;
                self.mobile -= 1;
            } else {
                self.mobile += 1;
                if let Some(b) = self.body.get_mut(i) {
                    *b = crate::rigid::NO_BODY;
                }
            }
            self.generation += 1;
        }
    }

    /// Largest radius (0 when empty).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Gives the fields a state written before they existed lacks their
    /// defaults (no body; the anchor at the position).
    pub fn fill_missing(&mut self) {
        let n = self.len();
        if self.body.is_empty() && n > 0 {
            self.body = vec![crate::rigid::NO_BODY; n];
        }
        if self.anchor.is_empty() && n > 0 {
            self.anchor.clone_from(&self.pos);
        }
    }

    /// Reorders the particles: slot `i` receives the particle of slot
    /// `order[i]`. `order` must be a permutation of `0..len`.
    pub fn permute(&mut self, order: &[u32]) {
        assert_eq!(order.len(), self.len());
        self.visit(&mut Permute(order));
        self.touch();
    }

    /// Keeps the particles for which `keep[i]` is true, preserving order.
    /// `keep.len()` must equal [`Self::len`].
    pub fn retain(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len());
        self.visit(&mut Retain(keep));
        self.touch();
    }

    /// Why the arrays do not form a consistent set of particles (unequal
    /// lengths, duplicate or out-of-range ids, a wrong mobile count), or
    /// `None`: for state read from a file.
    pub fn inconsistency(&self) -> Option<String> {
        let n = self.len();
        if let Some(i) = (0..n).find(|&i| {
            self.body
                .get(i)
                .is_some_and(|&b| b != crate::rigid::NO_BODY)
                && !self.frozen[i]
        }) {
            return Some(format!(
                "particle id {} moves with a body but is not frozen",
                self.id[i]
            ));
        }
        // a state written before `body` and `anchor` existed lacks them
        // (`fill_missing` gives them their defaults)
        let late = |name: &str, len: usize| len == 0 && (name == "body" || name == "anchor");
        if let Some((name, len)) = self
            .field_lens()
            .into_iter()
            .find(|&(name, l)| l != n && !late(name, l))
        {
            return Some(format!("{name} has {len} entries for {n} particles"));
        }
        let mut ids = self.id.clone();
        ids.sort_unstable();
        if ids.windows(2).any(|w| w[0] == w[1]) {
            return Some("two particles share an id".into());
        }
        if ids.last().is_some_and(|&m| m >= self.next_id) {
            return Some("an id beyond the id counter".into());
        }
        if self.mobile != self.frozen.iter().filter(|f| !**f).count() {
            return Some("the mobile count does not match the frozen flags".into());
        }
        None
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
            p.push(
                ParticleInit::new(DVec2::splat(i as f64), 1.0 + i as f64, 2.0).with_omega(i as f64),
            );
        }
        p.push(ParticleInit::new(DVec2::ZERO, 9.0, 1.0).frozen());
        p.retain(&[true, false, true, false, true, true]);
        assert_eq!(p.id, vec![0, 2, 4, 5]);
        assert_eq!(p.radius, vec![1.0, 3.0, 5.0, 9.0]);
        assert_eq!(p.omega, vec![0.0, 2.0, 4.0, 0.0]);
        assert_eq!(p.pos[1], DVec2::splat(2.0));
        assert_eq!(p.inv_mass, vec![0.5, 0.5, 0.5, 0.0]);
        // I = 2/5 m R², frozen: 0
        assert!((p.inv_inertia[1] * (0.4 * 2.0 * 9.0) - 1.0).abs() < 1e-15);
        assert_eq!(p.inv_inertia[3], 0.0);
        assert_eq!(p.mobile_count(), 3);
        assert!(p.inconsistency().is_none());
        let mut q = p.clone();
        q.permute(&[3, 0, 2, 1]);
        assert_eq!(q.id, vec![5, 0, 4, 2]);
        assert_eq!(q.radius, vec![9.0, 1.0, 5.0, 3.0]);
        assert_eq!(q.inv_mass, vec![0.0, 0.5, 0.5, 0.5]);
        assert_eq!(q.omega, vec![0.0, 0.0, 4.0, 2.0]);
        p.set_frozen(0, true);
        assert_eq!((p.mobile_count(), p.inv_mass[0]), (2, 0.0));
        p.set_frozen(0, false);
        assert_eq!((p.mobile_count(), p.inv_mass[0]), (3, 0.5));
        assert_eq!(p.inv_inertia[0], 1.0 / (0.4 * 2.0));
        // a field of another length is an inconsistency, named
        q.omega.pop();
        assert!(q.inconsistency().unwrap().contains("omega"));
    }
}
