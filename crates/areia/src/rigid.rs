//! Rigid bodies of frozen particles with a prescribed motion: a rough
//! wall that slides (a shear cell's plate), oscillates (a shaker's
//! floor), or turns (a drum or a paddle built of grains).
//!
//! A body's particles stay frozen (zero inverse mass and inertia: no
//! force moves them) and are placed by the time at every step, as the
//! moving walls are ([`crate::wall::Turn`]): each particle, at `x₀` at
//! t = 0 (its [`crate::particles::Particles::anchor`]), is at
//!
//! `x(t) = c₀ + s(t) + R(ω t) (x₀ − c₀)`,
//!
//! `s(t) = u t + a sin(2π f t)` the translation, `R(θ)` the rotation by
//! `θ` about the axis through `c₀` (about z in 2D), with velocity
//! `ṡ(t) + ω × (x − c₀ − s(t))` and angular velocity `ω` (LAMMPS's
//! `fix move` of a frozen group with `linear`, `wiggle` and `rotate`,
//! composed). Nothing accumulates step by step, so a resumed run places
//! the body exactly where the uninterrupted one does. The contact with a
//! body particle sees its velocity and spin, so friction and damping see
//! the relative velocity at the contact point; the work the body does on
//! the grains enters the energy ledger as a moving wall's
//! ([`crate::sim::Energies::wall_work`]).

use crate::math::Vector;

/// No body: the [`crate::particles::Particles::body`] of a particle that
/// does not move as a rigid body.
pub const NO_BODY: u32 = u32::MAX;

/// The prescribed motion of a rigid body of frozen particles (see the
/// module's formula).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigidMotion<V> {
    /// `c₀`: a point of the rotation axis at t = 0 (m).
    pub centre: V,
    /// The rotation axis (unit; zero in 2D, where it is z, or without
    /// rotation).
    pub axis: V,
    /// Angular velocity about the axis (rad/s, right-handed).
    pub rate: f64,
    /// Constant velocity `u` of the translation (m/s).
    pub velocity: V,
    /// Oscillation amplitude `a` (m, a vector).
    pub amplitude: V,
    /// Oscillation frequency `f` (Hz).
    pub frequency: f64,
    /// The largest distance of the body's particles from the axis (m):
    /// none moves farther than this per radian of the turn.
    pub reach: f64,
}

impl<V: Vector> RigidMotion<V> {
    /// The translation `s(t)` (m).
    #[inline]
    pub fn shift(&self, t: f64) -> V {
        let w = 2.0 * std::f64::consts::PI * self.frequency;
        self.velocity * t + self.amplitude * (w * t).sin()
    }

    /// The translation's velocity `ṡ(t)` (m/s).
    #[inline]
    pub fn shift_velocity(&self, t: f64) -> V {
        let w = 2.0 * std::f64::consts::PI * self.frequency;
        self.velocity + self.amplitude * (w * (w * t).cos())
    }

    /// The axis' point at time `t`, `c₀ + s(t)` (m).
    #[inline]
    pub fn axis_at(&self, t: f64) -> V {
        self.centre + self.shift(t)
    }

    /// The angular velocity (rad/s; about z in 2D).
    #[inline]
    pub fn angular(&self) -> V::Angular {
        V::spin_about(self.axis, self.rate)
    }

    /// Where the particle that was at `x0` at t = 0 is at time `t` (m).
    #[inline]
    pub fn place(&self, x0: V, t: f64) -> V {
        if self.rate == 0.0 {
            return x0 + self.shift(t);
        }
        let c = self.centre;
        c + self.shift(t) + crate::wall::rotate(x0 - c, self.axis, self.rate * t)
    }

    /// The velocity at time `t` of the body's point now at `x` (m/s).
    #[inline]
    pub fn velocity_at(&self, x: V, t: f64) -> V {
        let u = self.shift_velocity(t);
        if self.rate == 0.0 {
            return u;
        }
        u + V::ang_cross(self.angular(), x - self.axis_at(t))
    }

    /// How far any of the body's particles can have moved between the
    /// times `t0` and `t1` (m): the translation's displacement plus the
    /// reach times the angle turned.
    pub fn travel(&self, t0: f64, t1: f64) -> f64 {
        (self.shift(t1) - self.shift(t0)).length() + (self.rate * (t1 - t0)).abs() * self.reach
    }

    /// True when the body moves at all.
    pub fn is_moving(&self) -> bool {
        self.rate != 0.0 || self.velocity != V::ZERO || self.amplitude != V::ZERO
    }

    /// Why the motion cannot be used, or `Ok`: every number finite, the
    /// axis unit (3D, when turning), the reach not negative.
    pub fn check(&self) -> Result<(), String> {
        let finite = self.centre.is_finite()
            && self.axis.is_finite()
            && self.rate.is_finite()
            && self.velocity.is_finite()
            && self.amplitude.is_finite()
            && self.frequency.is_finite()
            && self.reach.is_finite();
        if !finite || self.reach < 0.0 || self.frequency < 0.0 {
            return Err(format!(
                "a rigid motion with a non-finite or negative number: {self:?}"
            ));
        }
        if V::DIM == 3 && self.rate != 0.0 && (self.axis.length() - 1.0).abs() > 1e-9 {
            return Err(format!(
                "a turning rigid body's axis must be a unit vector, not {:?}",
                self.axis.to_array3()
            ));
        }
        Ok(())
    }
}

/// The largest distance (m) of the points `xs` from the axis through `c`
/// along the unit `axis` (3D), or from `c` (2D).
pub fn reach<V: Vector>(xs: impl Iterator<Item = V>, c: V, axis: V) -> f64 {
    xs.map(|x| {
        let d = x - c;
        if V::DIM == 3 {
            (d - axis * d.dot(axis)).length()
        } else {
            d.length()
        }
    })
    .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, DVec3};

    #[test]
    fn a_turning_body_keeps_its_shape_and_moves_as_it_says() {
        let m = RigidMotion {
            centre: DVec3::new(1.0, 0.0, 0.0),
            axis: DVec3::Z,
            rate: 2.0,
            velocity: DVec3::new(0.0, 0.0, 0.5),
            amplitude: DVec3::new(0.1, 0.0, 0.0),
            frequency: 3.0,
            reach: 1.0,
        };
        let x0 = DVec3::new(2.0, 0.0, 0.0);
        let t = 0.3;
        let x = m.place(x0, t);
        // a quarter of ... 0.6 rad about z through c0 + s(t)
        let c = m.axis_at(t);
        let expect = c + DVec3::new((0.6f64).cos(), (0.6f64).sin(), 0.0);
        assert!((x - expect).length() < 1e-15, "{x} {expect}");
        // the velocity is the derivative of the placement
        let h = 1e-6;
        let fd = (m.place(x0, t + h) - m.place(x0, t - h)) / (2.0 * h);
        let v = m.velocity_at(x, t);
        assert!((fd - v).length() < 1e-8, "{fd} {v}");
        // the travel bounds every particle's displacement
        assert!((m.place(x0, t) - x0).length() <= m.travel(0.0, t));
        assert!(m.check().is_ok() && m.is_moving());
        let bad = RigidMotion {
            axis: DVec3::X * 2.0,
            ..m
        };
        assert!(bad.check().is_err());
    }

    #[test]
    fn a_sliding_body_moves_without_rounding() {
        let m = RigidMotion {
            centre: DVec2::ZERO,
            axis: DVec2::ZERO,
            rate: 0.0,
            velocity: DVec2::new(0.25, 0.0),
            amplitude: DVec2::ZERO,
            frequency: 0.0,
            reach: 0.0,
        };
        let x0 = DVec2::new(0.5, 0.125);
        assert_eq!(m.place(x0, 2.0), DVec2::new(1.0, 0.125));
        assert_eq!(m.velocity_at(x0, 2.0), DVec2::new(0.25, 0.0));
        assert_eq!(m.angular(), 0.0);
        // a 2D turn about the centre
        let t = RigidMotion {
            rate: 1.0,
            reach: 1.0,
            ..m
        };
        let x = t.place(DVec2::new(1.0, 0.0), std::f64::consts::FRAC_PI_2);
        let shift = t.shift(std::f64::consts::FRAC_PI_2);
        assert!((x - shift - DVec2::new(0.0, 1.0)).length() < 1e-15);
        assert!(
            (reach(
                [DVec2::new(3.0, 4.0), DVec2::ZERO].into_iter(),
                DVec2::ZERO,
                DVec2::ZERO
            ) - 5.0)
                .abs()
                < 1e-15
        );
    }
}
