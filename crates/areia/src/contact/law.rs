//! A contact law (normal, tangential, rolling and twisting sub-models
//! together), the table of laws by material pair, and the mixing rules
//! that make a pair's law from two materials.
//!
//! Every particle and every analytic wall has a material index; the law of
//! a contact is `table.get(material₁, material₂)`. Two particles of the
//! same frozen wall never interact. The conventional table
//! ([`LawTable::two`]) has material 0 for the grains and material 1
//! ([`WALL_MATERIAL`]) for walls and frozen particles, so that "the wall
//! law" applies against both.

use super::normal::NormalLaw;
use super::rolling::{RollingLaw, TwistingLaw};
use super::tangential::TangentialLaw;

/// The material of walls and frozen particles in [`LawTable::two`].
pub const WALL_MATERIAL: u16 = 1;

/// All sub-models of one contact.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactLaw {
    /// Normal force.
    pub normal: NormalLaw,
    /// Tangential force (friction).
    pub tangential: TangentialLaw,
    /// Rolling resistance.
    pub rolling: RollingLaw,
    /// Twisting resistance (3D).
    pub twisting: TwistingLaw,
}

impl ContactLaw {
    /// The normal law alone (smooth grains).
    pub fn normal_only(normal: NormalLaw) -> Self {
        Self {
            normal,
            tangential: TangentialLaw::NONE,
            rolling: RollingLaw::None,
            twisting: TwistingLaw::None,
        }
    }

    /// True when the law has no tangential, rolling or twisting part.
    pub fn is_frictionless(&self) -> bool {
        !self.tangential.is_active() && !self.rolling.is_active() && !self.twisting.is_active()
    }
}

impl From<NormalLaw> for ContactLaw {
    fn from(n: NormalLaw) -> Self {
        Self::normal_only(n)
    }
}

/// The laws of every material pair: a symmetric `n × n` table.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LawTable {
    n: usize,
    laws: Vec<ContactLaw>,
}

impl LawTable {
    /// Two materials: 0 (grains) with `particle` between them, and 1
    /// ([`WALL_MATERIAL`]: walls and frozen particles) with `wall` against
    /// material 0 (and between two walls, where it is never used).
    pub fn two(particle: ContactLaw, wall: ContactLaw) -> Self {
        Self {
            n: 2,
            laws: vec![particle, wall, wall, wall],
        }
    }

    /// The same law for grains and walls ([`LawTable::two`]).
    pub fn uniform(law: ContactLaw) -> Self {
        Self::two(law, law)
    }

    /// `n` materials with `law(a, b)` for `a ≤ b` (mirrored).
    pub fn from_fn(n: usize, mut law: impl FnMut(usize, usize) -> ContactLaw) -> Self {
        let mut laws =
            vec![ContactLaw::normal_only(NormalLaw::linear(0.0, super::Damping::None)); n * n];
        for a in 0..n {
            for b in a..n {
                let l = law(a, b);
                laws[a * n + b] = l;
                laws[b * n + a] = l;
            }
        }
        Self { n, laws }
    }

    /// Number of materials.
    pub fn materials(&self) -> usize {
        self.n
    }

    /// The law between materials `a` and `b` (both below
    /// [`Self::materials`]).
    #[inline]
    pub fn get(&self, a: u16, b: u16) -> &ContactLaw {
        &self.laws[a as usize * self.n + b as usize]
    }

    /// Every law, row by row.
    pub fn laws(&self) -> &[ContactLaw] {
        &self.laws
    }

    /// True when no law has friction, rolling or twisting.
    pub fn is_frictionless(&self) -> bool {
        self.laws.iter().all(ContactLaw::is_frictionless)
    }
}

/// What a material contributes to the laws of its pairs (the mixing rules
/// of LAMMPS `pair granular` and LIGGGHTS).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Young's modulus E (Pa); infinite for a rigid wall.
    pub youngs_modulus: f64,
    /// Poisson ratio ν.
    pub poisson_ratio: f64,
    /// Coefficient of restitution e.
    pub restitution: f64,
    /// Sliding friction coefficient μ.
    pub friction: f64,
    /// Rolling friction coefficient μ_r.
    pub rolling_friction: f64,
}

impl Material {
    /// `E*` of a pair: `1/E* = (1−ν₁²)/E₁ + (1−ν₂²)/E₂` (Pa).
    pub fn effective_modulus(&self, o: &Material) -> f64 {
        super::effective_modulus(
            self.youngs_modulus,
            self.poisson_ratio,
            o.youngs_modulus,
            o.poisson_ratio,
        )
    }

    /// `G*` of a pair: `1/G* = 2(2−ν₁)(1+ν₁)/E₁ + 2(2−ν₂)(1+ν₂)/E₂` (Pa)
    /// (LIGGGHTS `Geff`; LAMMPS `mix_stiffnessG`).
    pub fn effective_shear_modulus(&self, o: &Material) -> f64 {
        let part = |m: &Material| {
            if m.youngs_modulus.is_infinite() {
                0.0
            } else {
                2.0 * (2.0 - m.poisson_ratio) * (1.0 + m.poisson_ratio) / m.youngs_modulus
            }
        };
        1.0 / (part(self) + part(o))
    }

    /// The pair's restitution, friction and rolling friction: the geometric
    /// mean of the two materials' values (LAMMPS `pair granular`'s default
    /// `mix_geom`).
    pub fn mixed(&self, o: &Material) -> (f64, f64, f64) {
        (
            (self.restitution * o.restitution).sqrt(),
            (self.friction * o.friction).sqrt(),
            (self.rolling_friction * o.rolling_friction).sqrt(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::Damping;

    #[test]
    fn table_is_symmetric_and_two_has_the_wall_law() {
        let p = ContactLaw::normal_only(NormalLaw::linear(1.0, Damping::None));
        let w = ContactLaw::normal_only(NormalLaw::linear(2.0, Damping::None));
        let t = LawTable::two(p, w);
        assert_eq!(t.get(0, 0), &p);
        assert_eq!(t.get(0, WALL_MATERIAL), &w);
        assert_eq!(t.get(WALL_MATERIAL, 0), &w);
        let t3 = LawTable::from_fn(3, |a, b| {
            ContactLaw::normal_only(NormalLaw::linear((10 * a + b) as f64, Damping::None))
        });
        assert_eq!(t3.get(2, 1), t3.get(1, 2));
        assert!(t3.is_frictionless());
    }

    #[test]
    fn mixing_rules() {
        let glass = Material {
            youngs_modulus: 5e6,
            poisson_ratio: 0.45,
            restitution: 0.3,
            friction: 0.5,
            rolling_friction: 0.0,
        };
        // two equal materials: E* = E / (2 (1 - nu^2)), G* = E / (4 (2 - nu)(1 + nu))
        let e = glass.effective_modulus(&glass);
        assert!((e - 5e6 / (2.0 * (1.0 - 0.45 * 0.45))).abs() < 1e-6);
        let g = glass.effective_shear_modulus(&glass);
        assert!((g - 5e6 / (4.0 * 1.55 * 1.45)).abs() < 1e-6);
        let steel = Material {
            friction: 0.2,
            ..glass
        };
        assert!((glass.mixed(&steel).1 - 0.1_f64.sqrt()).abs() < 1e-15);
    }
}
