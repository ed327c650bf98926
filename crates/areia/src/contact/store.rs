//! Contact history keyed by particle identity (as LAMMPS keys shear history
//! by atom tag in `fix neigh/history`).
//!
//! Between list builds the simulation keeps each contact's history beside
//! its slot in the pair list, oriented by slot order. List slots are
//! renumbered at every rebuild, reorder and removal, and the order of the
//! two particles of a pair can flip; so before a rebuild the histories are
//! gathered here, keyed by the two particle ids and oriented as seen from
//! the particle with the smaller id, and after the rebuild they are handed
//! back to the new slots (negated where the new slot order is the reverse
//! of the id order). Checkpoints carry this store, so that a resumed run
//! continues every contact exactly (and a later process migration can move
//! contacts with their particles).

use rustc_hash::FxHashMap;

use crate::math::Vector;

/// The history of one contact: the tangential spring, the rolling spring
/// and the twist angle.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct History<V> {
    /// Tangential spring `s` (m), on particle 1 relative to particle 2.
    pub t: V,
    /// Rolling spring `s_r` (m); unchanged by swapping the particles.
    pub r: V,
    /// Twist angle θ (rad); unchanged by swapping the particles.
    pub tw: f64,
}

impl<V: Vector> History<V> {
    /// The same contact seen from the other particle.
    #[inline]
    pub fn flipped(self) -> Self {
        Self {
            t: -self.t,
            r: self.r,
            tw: self.tw,
        }
    }

    /// True when every part is zero (a contact with no history to keep).
    #[inline]
    pub fn is_zero(&self) -> bool {
        self.t == V::ZERO && self.r == V::ZERO && self.tw == 0.0
    }
}

/// The history of a particle–particle contact, seen from particle `a`
/// (`a < b`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairContact<V> {
    /// Smaller particle id.
    pub a: u64,
    /// Larger particle id.
    pub b: u64,
    /// History as seen from `a`.
    pub h: History<V>,
}

/// The history of a contact of particle `id` with analytic wall `wall`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WallContact<V> {
    /// Particle id.
    pub id: u64,
    /// Wall index.
    pub wall: u32,
    /// History as seen from the particle.
    pub h: History<V>,
}

/// Every contact's history, keyed by ids; see the module docs.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct ContactStore<V: Vector> {
    /// Particle–particle contacts, sorted by `(a, b)`.
    pub pairs: Vec<PairContact<V>>,
    /// Particle–wall contacts, sorted by `(id, wall)`.
    pub walls: Vec<WallContact<V>>,
}

impl<V: Vector> ContactStore<V> {
    /// No contacts.
    pub fn new() -> Self {
        Self {
            pairs: Vec::new(),
            walls: Vec::new(),
        }
    }

    /// True when no contact has a history.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty() && self.walls.is_empty()
    }

    /// Adds the history `h` of the contact of particles `id1` and `id2`, as
    /// seen from `id1` (zero histories are not kept).
    pub fn push_pair(&mut self, id1: u64, id2: u64, h: History<V>) {
        if h.is_zero() {
            return;
        }
        let (a, b, h) = if id1 < id2 {
            (id1, id2, h)
        } else {
            (id2, id1, h.flipped())
        };
        self.pairs.push(PairContact { a, b, h });
    }

    /// Adds the history of particle `id` against wall `wall`.
    pub fn push_wall(&mut self, id: u64, wall: u32, h: History<V>) {
        if !h.is_zero() {
            self.walls.push(WallContact { id, wall, h });
        }
    }

    /// Sorts by key (a canonical order, for checkpoints).
    pub fn sort(&mut self) {
        self.pairs.sort_unstable_by_key(|c| (c.a, c.b));
        self.walls.sort_unstable_by_key(|c| (c.id, c.wall));
    }

    /// An index for [`Lookup::pair`] and [`Lookup::wall`].
    pub fn lookup(&self) -> Lookup<'_, V> {
        let mut pairs = FxHashMap::default();
        pairs.reserve(self.pairs.len());
        for (k, c) in self.pairs.iter().enumerate() {
            pairs.insert((c.a, c.b), k as u32);
        }
        let mut walls = FxHashMap::default();
        walls.reserve(self.walls.len());
        for (k, c) in self.walls.iter().enumerate() {
            walls.insert((c.id, c.wall), k as u32);
        }
        Lookup {
            store: self,
            pairs,
            walls,
        }
    }

    /// Why the store cannot belong to particles with these ids (an unknown
    /// id, a pair not in id order, a non-finite value), for state read from
    /// a file; `None` when it can.
    pub fn inconsistency(&self, ids: &[u64], walls: usize) -> Option<String> {
        let known: rustc_hash::FxHashSet<u64> = ids.iter().copied().collect();
        let finite = |h: &History<V>| h.t.is_finite() && h.r.is_finite() && h.tw.is_finite();
        for c in &self.pairs {
            if c.a >= c.b || !known.contains(&c.a) || !known.contains(&c.b) || !finite(&c.h) {
                return Some(format!("contact history of particles {} and {}", c.a, c.b));
            }
        }
        for c in &self.walls {
            if c.wall as usize >= walls || !known.contains(&c.id) || !finite(&c.h) {
                return Some(format!(
                    "contact history of particle {} with wall {}",
                    c.id, c.wall
                ));
            }
        }
        None
    }
}

/// A hashed view of a [`ContactStore`].
pub struct Lookup<'a, V: Vector> {
    store: &'a ContactStore<V>,
    pairs: FxHashMap<(u64, u64), u32>,
    walls: FxHashMap<(u64, u32), u32>,
}

impl<V: Vector> Lookup<'_, V> {
    /// The history of the contact of `id1` and `id2` as seen from `id1`
    /// (zero if none is stored).
    #[inline]
    pub fn pair(&self, id1: u64, id2: u64) -> History<V> {
        let (key, flip) = if id1 < id2 {
            ((id1, id2), false)
        } else {
            ((id2, id1), true)
        };
        match self.pairs.get(&key) {
            Some(&k) => {
                let h = self.store.pairs[k as usize].h;
                if flip { h.flipped() } else { h }
            }
            None => History::default(),
        }
    }

    /// The history of particle `id` against wall `wall` (zero if none).
    #[inline]
    pub fn wall(&self, id: u64, wall: u32) -> History<V> {
        match self.walls.get(&(id, wall)) {
            Some(&k) => self.store.walls[k as usize].h,
            None => History::default(),
        }
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.store.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    #[test]
    fn keyed_by_ids_and_oriented_by_the_smaller() {
        let mut s = ContactStore::<DVec2>::new();
        let h = History {
            t: DVec2::new(1.0, 2.0),
            r: DVec2::new(3.0, 4.0),
            tw: 0.0,
        };
        s.push_pair(9, 4, h);
        s.push_pair(1, 2, History::default()); // nothing to keep
        s.push_wall(4, 2, h);
        assert_eq!(s.pairs.len(), 1);
        assert_eq!((s.pairs[0].a, s.pairs[0].b), (4, 9));
        let l = s.lookup();
        assert_eq!(l.pair(9, 4), h);
        assert_eq!(l.pair(4, 9), h.flipped());
        assert_eq!(l.pair(4, 5), History::default());
        assert_eq!(l.wall(4, 2), h);
        assert_eq!(l.wall(4, 1), History::default());
        assert!(s.inconsistency(&[4, 9], 3).is_none());
        assert!(s.inconsistency(&[4], 3).is_some());
        assert!(s.inconsistency(&[4, 9], 2).is_some());
    }
}
