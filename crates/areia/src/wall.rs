//! Walls: analytic planes (lines in 2D) and walls of frozen particles
//! (SPEC §3). Both use the same contact laws as particle pairs.

use crate::contact::{PairGeometry, WALL_MATERIAL};
use crate::math::{Dim, Vector};
use crate::particles::ParticleInit;

/// A flat, one-sided wall: the half-space `(x − point)·normal ≥ 0` is the
/// inside. A line in 2D, a plane in 3D. It may translate with a
/// prescribed [`Motion`] (its normal stays fixed).
///
/// A particle whose centre has crossed to the outside (`(x − p)·n < 0`) has
/// tunnelled through the wall; the simulation removes it and counts it as
/// escaped.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane<V> {
    /// A point on the wall (m), at the current time for a moving wall.
    pub point: V,
    /// Unit normal pointing into the simulated region.
    pub normal: V,
    /// Material index into the simulation's law table (default
    /// [`WALL_MATERIAL`]).
    #[serde(default = "wall_material")]
    pub material: u16,
    /// The wall's velocity at the current time (m/s): the contact's
    /// relative velocity is the particle's at the contact point less this.
    #[serde(default)]
    pub velocity: V,
    /// Prescribed motion (`None`: the wall stays where it is).
    #[serde(default)]
    pub motion: Option<Motion<V>>,
}

fn wall_material() -> u16 {
    WALL_MATERIAL
}

/// The prescribed translation of a wall:
/// `x(t) = x₀ + u t + a sin(2π f t)`, velocity `u + 2π f a cos(2π f t)`
/// (a constant velocity, an oscillation, or both). The simulation sets
/// the wall's point and velocity from it at every step, so a resumed run
/// puts the wall exactly where the uninterrupted one does.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Motion<V> {
    /// Position of the wall's point at t = 0 (m).
    pub origin: V,
    /// Constant velocity `u` (m/s).
    pub velocity: V,
    /// Oscillation amplitude `a` (m, a vector: the direction of the
    /// oscillation).
    pub amplitude: V,
    /// Oscillation frequency `f` (Hz).
    pub frequency: f64,
}

impl<V: Vector> Motion<V> {
    /// The wall's point at time `t` (s).
    #[inline]
    pub fn position(&self, t: f64) -> V {
        let w = 2.0 * std::f64::consts::PI * self.frequency;
        self.origin + self.velocity * t + self.amplitude * (w * t).sin()
    }

    /// The wall's velocity at time `t` (s).
    #[inline]
    pub fn velocity_at(&self, t: f64) -> V {
        let w = 2.0 * std::f64::consts::PI * self.frequency;
        self.velocity + self.amplitude * (w * (w * t).cos())
    }
}

impl<V: Vector> Plane<V> {
    /// A wall through `point` with inward normal `normal` (normalised here).
    /// `None` if the normal is zero or not finite.
    pub fn new(point: V, normal: V) -> Option<Self> {
        let l = normal.length();
        if !(l > 0.0 && l.is_finite()) {
            return None;
        }
        Some(Self {
            point,
            normal: normal / l,
            material: WALL_MATERIAL,
            velocity: V::ZERO,
            motion: None,
        })
    }

    /// The wall moving with `motion` from its current point at t = 0.
    pub fn moving(mut self, velocity: V, amplitude: V, frequency: f64) -> Self {
        let m = Motion {
            origin: self.point,
            velocity,
            amplitude,
            frequency,
        };
        self.velocity = m.velocity_at(0.0);
        self.motion = Some(m);
        self
    }

    /// The wall where it starts (its motion's origin; itself when at rest).
    pub fn at_start(&self) -> Self {
        Self {
            point: self.motion.map_or(self.point, |m| m.origin),
            ..*self
        }
    }

    /// Signed distance of `x` from the wall, positive inside (m).
    #[inline]
    pub fn distance(&self, x: V) -> f64 {
        (x - self.point).dot(self.normal)
    }

    /// Contact geometry of a particle (centre `x`, radius `r`, velocity `v`,
    /// mass `m`) with the wall, or `None` if it does not touch. The normal
    /// points from the particle into the wall (`−normal`), `m_eff = m`,
    /// `r_eff = r`.
    #[inline]
    pub fn geometry(&self, x: V, r: f64, v: V, m: f64) -> Option<PairGeometry<V>> {
        let s = self.distance(x);
        if s >= r {
            return None;
        }
        Some(PairGeometry {
            overlap: r - s,
            normal: -self.normal,
            normal_velocity: -(v - self.velocity).dot(self.normal),
            m_eff: m,
            r_eff: r,
        })
    }
}

/// A face of an axis-aligned box: `axis` (0 = x, 1 = y, 2 = z) and whether it
/// is the upper (`max`) face.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct BoxSide {
    /// Axis index.
    pub axis: usize,
    /// Upper face if true, lower face otherwise.
    pub upper: bool,
}

impl BoxSide {
    /// All 2·DIM faces of a box in `D` dimensions.
    pub fn all<D: Dim>() -> Vec<BoxSide> {
        (0..D::DIM)
            .flat_map(|axis| [false, true].map(|upper| BoxSide { axis, upper }))
            .collect()
    }

    /// Parses `x_min`, `x_max`, `y_min`, `y_max`, `z_min`, `z_max`.
    pub fn parse(name: &str) -> Option<BoxSide> {
        let (a, u) = name.split_once('_')?;
        let axis = match a {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return None,
        };
        let upper = match u {
            "min" => false,
            "max" => true,
            _ => return None,
        };
        Some(BoxSide { axis, upper })
    }

    /// The analytic wall on this face of the box `[min, max]`, normal inwards.
    pub fn plane<V: Vector>(&self, min: V, max: V) -> Plane<V> {
        let mut n = V::ZERO;
        n.set(self.axis, if self.upper { -1.0 } else { 1.0 });
        Plane {
            point: if self.upper { max } else { min },
            normal: n,
            material: WALL_MATERIAL,
            velocity: V::ZERO,
            motion: None,
        }
    }
}

/// Frozen particles of radius `radius` covering one face of the box
/// `[min, max]`, centres on the face, `count` per box edge along each in-face
/// axis, evenly spaced from corner to corner (both corners included). In 2D a
/// face is a line of `count` particles; in 3D a `count × count` square grid.
pub fn particle_wall<D: Dim>(
    min: D::Vector,
    max: D::Vector,
    side: BoxSide,
    count: usize,
    radius: f64,
    mass: f64,
) -> Vec<ParticleInit<D::Vector>> {
    let count = count.max(2);
    let axes: Vec<usize> = (0..D::DIM).filter(|&k| k != side.axis).collect();
    let mut base = min;
    base.set(
        side.axis,
        if side.upper {
            max.get(side.axis)
        } else {
            min.get(side.axis)
        },
    );
    let coord =
        |k: usize, i: usize| min.get(k) + (max.get(k) - min.get(k)) * i as f64 / (count - 1) as f64;
    let mut out = Vec::new();
    match axes.as_slice() {
        [a] => {
            for i in 0..count {
                let mut x = base;
                x.set(*a, coord(*a, i));
                out.push(ParticleInit::new(x, radius, mass).frozen());
            }
        }
        [a, b] => {
            for i in 0..count {
                for j in 0..count {
                    let mut x = base;
                    x.set(*a, coord(*a, i));
                    x.set(*b, coord(*b, j));
                    out.push(ParticleInit::new(x, radius, mass).frozen());
                }
            }
        }
        _ => unreachable!("Dim is 2 or 3"),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{D2, D3};
    use glam::{DVec2, DVec3};

    #[test]
    fn plane_contact_geometry() {
        let w = Plane::new(DVec2::ZERO, DVec2::new(0.0, 2.0)).unwrap();
        let g = w
            .geometry(DVec2::new(3.0, 0.4), 0.5, DVec2::new(1.0, -2.0), 3.0)
            .unwrap();
        assert!((g.overlap - 0.1).abs() < 1e-15);
        assert_eq!(g.normal, DVec2::new(0.0, -1.0));
        assert_eq!(g.normal_velocity, 2.0);
        assert_eq!(g.m_eff, 3.0);
        assert!(
            w.geometry(DVec2::new(0.0, 0.6), 0.5, DVec2::ZERO, 1.0)
                .is_none()
        );
        assert!(Plane::new(DVec2::ZERO, DVec2::ZERO).is_none());
    }

    #[test]
    fn box_sides_point_inwards() {
        let (lo, hi) = (DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0));
        let centre = (lo + hi) / 2.0;
        for s in BoxSide::all::<D3>() {
            assert!(s.plane(lo, hi).distance(centre) > 0.0);
        }
        assert_eq!(BoxSide::all::<D2>().len(), 4);
        assert_eq!(
            BoxSide::parse("y_max"),
            Some(BoxSide {
                axis: 1,
                upper: true
            })
        );
        assert_eq!(BoxSide::parse("w_max"), None);
    }

    #[test]
    fn particle_walls_cover_faces() {
        let w = particle_wall::<D2>(
            DVec2::ZERO,
            DVec2::splat(1.0),
            BoxSide {
                axis: 1,
                upper: false,
            },
            11,
            0.05,
            1.0,
        );
        assert_eq!(w.len(), 11);
        assert!(w.iter().all(|p| p.frozen && p.pos.y == 0.0));
        assert!((w[5].pos.x - 0.5).abs() < 1e-15);
        let w3 = particle_wall::<D3>(
            DVec3::ZERO,
            DVec3::ONE,
            BoxSide {
                axis: 2,
                upper: true,
            },
            5,
            0.1,
            1.0,
        );
        assert_eq!(w3.len(), 25);
        assert!(w3.iter().all(|p| p.pos.z == 1.0));
    }
}
