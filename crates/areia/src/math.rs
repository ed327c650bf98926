//! The dimension trait: one source for 2D and 3D.
//!
//! All physics is generic over [`Dim`]; the two implementations [`D2`] and
//! [`D3`] are the only places where the dimension is spelled out. Vectors are
//! `glam` double-precision vectors ([`glam::DVec2`], [`glam::DVec3`]).

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// An angular quantity: angular velocity ω (rad/s), torque T (N m) or a
/// rotation angle. A scalar (`f64`, about the out-of-plane z axis) in 2D, a
/// vector ([`glam::DVec3`]) in 3D.
pub trait Angular:
    Copy
    + Debug
    + Default
    + PartialEq
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<f64, Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + serde::Serialize
    + serde::de::DeserializeOwned
{
    /// Zero.
    const ZERO: Self;
    /// `a · b` (the product of the scalars in 2D).
    fn dot(self, other: Self) -> f64;
    /// True when finite.
    fn is_finite(self) -> bool;
    /// As a 3-vector (2D: `[0, 0, ω]`), for output.
    fn to_array3(self) -> [f64; 3];
    /// From a 3-vector (2D: its z component).
    fn from_array3(a: [f64; 3]) -> Self;
}

impl Angular for f64 {
    const ZERO: Self = 0.0;
    #[inline]
    fn dot(self, other: Self) -> f64 {
        self * other
    }
    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    fn to_array3(self) -> [f64; 3] {
        [0.0, 0.0, self]
    }
    fn from_array3(a: [f64; 3]) -> Self {
        a[2]
    }
}

impl Angular for glam::DVec3 {
    const ZERO: Self = glam::DVec3::ZERO;
    #[inline]
    fn dot(self, other: Self) -> f64 {
        glam::DVec3::dot(self, other)
    }
    #[inline]
    fn is_finite(self) -> bool {
        glam::DVec3::is_finite(self)
    }
    fn to_array3(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    fn from_array3(a: [f64; 3]) -> Self {
        glam::DVec3::from_array(a)
    }
}

/// Arithmetic every vector type used by the simulator provides.
///
/// Implemented for [`glam::DVec2`] and [`glam::DVec3`]; the methods are thin
/// wrappers around glam's so that generic code can call them. The rotation
/// helpers ([`Vector::cross`], [`Vector::ang_cross`]) give one source for
/// discs in the plane (ω a scalar about z) and spheres in space.
///
/// ```
/// use areia::math::Vector;
/// use glam::{DVec2, DVec3};
/// // torque of a force F at lever r: r × F (2D: the z component)
/// assert_eq!(DVec2::X.cross(DVec2::Y), 1.0);
/// assert_eq!(DVec3::X.cross(DVec3::Y), DVec3::Z);
/// // velocity of a point at r on a body spinning at ω: ω × r
/// assert_eq!(DVec2::ang_cross(2.0, DVec2::X), DVec2::new(0.0, 2.0));
/// ```
pub trait Vector:
    Copy
    + Debug
    + Default
    + PartialEq
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign<f64>
    + serde::Serialize
    + serde::de::DeserializeOwned
{
    /// Number of components.
    const DIM: usize;
    /// The zero vector.
    const ZERO: Self;
    /// Scalar product `a · b`.
    fn dot(self, other: Self) -> f64;
    /// Squared Euclidean length `|a|²`.
    #[inline]
    fn length_squared(self) -> f64 {
        self.dot(self)
    }
    /// Euclidean length `|a|`.
    #[inline]
    fn length(self) -> f64 {
        self.length_squared().sqrt()
    }
    /// Component `i` (0 = x, 1 = y, 2 = z). Panics if `i >= DIM`.
    fn get(self, i: usize) -> f64;
    /// Sets component `i`. Panics if `i >= DIM`.
    fn set(&mut self, i: usize, value: f64);
    /// Builds a vector from exactly `DIM` components; `None` for any other length.
    fn from_slice(s: &[f64]) -> Option<Self>;
    /// Every component set to `value`.
    fn splat(value: f64) -> Self;
    /// Component-wise minimum.
    fn min(self, other: Self) -> Self;
    /// Component-wise maximum.
    fn max(self, other: Self) -> Self;
    /// True when every component is finite.
    fn is_finite(self) -> bool;
    /// True when `lo ≤ self ≤ hi` component by component (false for NaN).
    fn within(self, lo: Self, hi: Self) -> bool;
    /// The components padded with zeros to three (for output).
    fn to_array3(self) -> [f64; 3];
    /// The angular type of this space: `f64` in 2D, [`glam::DVec3`] in 3D.
    type Angular: Angular;
    /// `self × other`: the torque of force `other` at lever `self` (2D: its
    /// z component `x₁y₂ − y₁x₂`).
    fn cross(self, other: Self) -> Self::Angular;
    /// `w × r`: the velocity of the point at `r` on a body rotating at `w`
    /// (2D: `w (−r_y, r_x)`).
    fn ang_cross(w: Self::Angular, r: Self) -> Self;
    /// `w · n`: the component of an angular quantity along the direction
    /// `n` (twisting about a contact normal); 0 in 2D, where rotations are
    /// about z and `n` lies in the plane.
    fn ang_dot(w: Self::Angular, n: Self) -> f64;
    /// `s n` as an angular quantity (a twisting torque about the normal
    /// `n`); 0 in 2D.
    fn ang_along(n: Self, s: f64) -> Self::Angular;
    /// An angular velocity of `s` (rad/s) about the axis `n` (unit): `s n`
    /// in 3D; in 2D, where every rotation is about z, `s` (`n` unused).
    fn spin_about(n: Self, s: f64) -> Self::Angular;
}

impl Vector for glam::DVec2 {
    const DIM: usize = 2;
    const ZERO: Self = glam::DVec2::ZERO;
    #[inline]
    fn dot(self, other: Self) -> f64 {
        glam::DVec2::dot(self, other)
    }
    #[inline]
    fn get(self, i: usize) -> f64 {
        self[i]
    }
    #[inline]
    fn set(&mut self, i: usize, value: f64) {
        self[i] = value;
    }
    fn from_slice(s: &[f64]) -> Option<Self> {
        match s {
            [x, y] => Some(glam::DVec2::new(*x, *y)),
            _ => None,
        }
    }
    #[inline]
    fn splat(value: f64) -> Self {
        glam::DVec2::splat(value)
    }
    #[inline]
    fn min(self, other: Self) -> Self {
        glam::DVec2::min(self, other)
    }
    #[inline]
    fn max(self, other: Self) -> Self {
        glam::DVec2::max(self, other)
    }
    #[inline]
    fn is_finite(self) -> bool {
        glam::DVec2::is_finite(self)
    }
    #[inline]
    fn within(self, lo: Self, hi: Self) -> bool {
        (self.cmpge(lo) & self.cmple(hi)).all()
    }
    fn to_array3(self) -> [f64; 3] {
        [self.x, self.y, 0.0]
    }
    type Angular = f64;
    #[inline]
    fn cross(self, o: Self) -> f64 {
        self.x * o.y - self.y * o.x
    }
    #[inline]
    fn ang_cross(w: f64, r: Self) -> Self {
        glam::DVec2::new(-w * r.y, w * r.x)
    }
    #[inline]
    fn ang_dot(_w: f64, _n: Self) -> f64 {
        0.0
    }
    #[inline]
    fn ang_along(_n: Self, _s: f64) -> f64 {
        0.0
    }
    #[inline]
    fn spin_about(_n: Self, s: f64) -> f64 {
        s
    }
}

impl Vector for glam::DVec3 {
    const DIM: usize = 3;
    const ZERO: Self = glam::DVec3::ZERO;
    #[inline]
    fn dot(self, other: Self) -> f64 {
        glam::DVec3::dot(self, other)
    }
    #[inline]
    fn get(self, i: usize) -> f64 {
        self[i]
    }
    #[inline]
    fn set(&mut self, i: usize, value: f64) {
        self[i] = value;
    }
    fn from_slice(s: &[f64]) -> Option<Self> {
        match s {
            [x, y, z] => Some(glam::DVec3::new(*x, *y, *z)),
            _ => None,
        }
    }
    #[inline]
    fn splat(value: f64) -> Self {
        glam::DVec3::splat(value)
    }
    #[inline]
    fn min(self, other: Self) -> Self {
        glam::DVec3::min(self, other)
    }
    #[inline]
    fn max(self, other: Self) -> Self {
        glam::DVec3::max(self, other)
    }
    #[inline]
    fn is_finite(self) -> bool {
        glam::DVec3::is_finite(self)
    }
    #[inline]
    fn within(self, lo: Self, hi: Self) -> bool {
        (self.cmpge(lo) & self.cmple(hi)).all()
    }
    fn to_array3(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    type Angular = glam::DVec3;
    #[inline]
    fn cross(self, o: Self) -> glam::DVec3 {
        glam::DVec3::cross(self, o)
    }
    #[inline]
    fn ang_cross(w: glam::DVec3, r: Self) -> Self {
        glam::DVec3::cross(w, r)
    }
    #[inline]
    fn ang_dot(w: glam::DVec3, n: Self) -> f64 {
        w.dot(n)
    }
    #[inline]
    fn ang_along(n: Self, s: f64) -> glam::DVec3 {
        n * s
    }
    #[inline]
    fn spin_about(n: Self, s: f64) -> glam::DVec3 {
        n * s
    }
}

/// A spatial dimension: picks the vector type and the dimension-specific
/// geometry (cell stencils, sphere/disc measures).
///
/// ```
/// use areia::math::{Dim, D2, D3};
/// assert_eq!(D2::DIM, 2);
/// assert_eq!(D3::NEIGHBOR_CELLS, 26);
/// ```
pub trait Dim: Copy + Clone + Debug + Send + Sync + 'static {
    /// Number of spatial dimensions (2 or 3).
    const DIM: usize;
    /// Short name used in messages and output ("2d" / "3d").
    const NAME: &'static str;
    /// Number of cells adjacent to a cell of a regular grid (8 in 2D, 26 in 3D).
    const NEIGHBOR_CELLS: usize;
    /// The position/velocity/force vector type.
    type Vector: Vector<Angular = Self::Angular>;
    /// The angular type (ω, torque): `f64` in 2D, [`glam::DVec3`] in 3D.
    type Angular: Angular;

    /// Offsets of the "half stencil" of a cell grid: half of the adjacent
    /// cells, chosen so that every unordered pair of adjacent cells appears
    /// exactly once (4 offsets in 2D, 13 in 3D).
    fn half_stencil() -> &'static [[i32; 3]];
}

/// Two dimensions: discs in the plane, vectors [`glam::DVec2`].
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct D2;

/// Three dimensions: spheres in space, vectors [`glam::DVec3`].
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct D3;

const HALF_2D: [[i32; 3]; 4] = [[1, 0, 0], [-1, 1, 0], [0, 1, 0], [1, 1, 0]];
const HALF_3D: [[i32; 3]; 13] = [
    [1, 0, 0],
    [-1, 1, 0],
    [0, 1, 0],
    [1, 1, 0],
    [-1, -1, 1],
    [0, -1, 1],
    [1, -1, 1],
    [-1, 0, 1],
    [0, 0, 1],
    [1, 0, 1],
    [-1, 1, 1],
    [0, 1, 1],
    [1, 1, 1],
];

impl Dim for D2 {
    const DIM: usize = 2;
    const NAME: &'static str = "2d";
    const NEIGHBOR_CELLS: usize = 8;
    type Vector = glam::DVec2;
    type Angular = f64;
    fn half_stencil() -> &'static [[i32; 3]] {
        &HALF_2D
    }
}

impl Dim for D3 {
    const DIM: usize = 3;
    const NAME: &'static str = "3d";
    const NEIGHBOR_CELLS: usize = 26;
    type Vector = glam::DVec3;
    type Angular = glam::DVec3;
    fn half_stencil() -> &'static [[i32; 3]] {
        &HALF_3D
    }
}

/// `x^e` with fast paths for the exponents the contact laws use
/// (0, 1/4, 1/2, 1, 3/2, 2); `powf` otherwise. `x` must be ≥ 0.
///
/// ```
/// assert_eq!(areia::math::pow(4.0, 1.5), 8.0);
/// assert_eq!(areia::math::pow(3.0, 0.0), 1.0);
/// ```
#[inline]
pub fn pow(x: f64, e: f64) -> f64 {
    if e == 1.0 {
        x
    } else if e == 0.0 {
        1.0
    } else if e == 1.5 {
        x * x.sqrt()
    } else if e == 0.5 {
        x.sqrt()
    } else if e == 0.25 {
        x.sqrt().sqrt()
    } else if e == 2.0 {
        x * x
    } else {
        x.powf(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn stencil_covers_all_neighbours<D: Dim>() {
        let half = D::half_stencil();
        let mut seen = HashSet::new();
        for o in half {
            assert!(seen.insert(*o), "duplicate offset");
            assert!(
                !seen.contains(&[-o[0], -o[1], -o[2]]),
                "offset and its opposite"
            );
        }
        assert_eq!(2 * half.len(), D::NEIGHBOR_CELLS);
        // every non-zero neighbour offset is in the half stencil or its negation
        let r = if D::DIM == 2 { 0..=0 } else { -1..=1 };
        for k in r {
            for j in -1..=1 {
                for i in -1..=1 {
                    if (i, j, k) == (0, 0, 0) {
                        continue;
                    }
                    assert!(seen.contains(&[i, j, k]) || seen.contains(&[-i, -j, -k]));
                }
            }
        }
    }

    #[test]
    fn half_stencil_2d() {
        stencil_covers_all_neighbours::<D2>();
    }

    #[test]
    fn half_stencil_3d() {
        stencil_covers_all_neighbours::<D3>();
    }

    #[test]
    fn pow_fast_paths_match_powf() {
        for e in [0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 0.7] {
            for x in [0.0, 1e-6, 0.3, 2.0] {
                let a = pow(x, e);
                let b: f64 = x.powf(e);
                assert!((a - b).abs() <= 1e-15 * b.abs().max(1.0), "{x}^{e}");
            }
        }
    }
}
