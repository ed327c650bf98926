//! Walls: analytic planes (lines in 2D) and walls of frozen particles
//! (SPEC §3). Both use the same contact laws as particle pairs.

use crate::contact::{PairGeometry, WALL_MATERIAL};
use crate::math::{Dim, Vector};
use crate::particles::ParticleInit;

/// An analytic wall: a flat one (a line in 2D, a plane in 3D) or a
/// cylinder (a circle in 2D), one-sided, with a material, a prescribed
/// translation ([`Motion`]) and a spin about an axis its shape keeps
/// (a drum turning about its own axis, a plate about its normal).
///
/// The inside is where [`Wall::distance`] is positive: the half-space
/// `(x − point)·normal ≥ 0` of a flat wall, the inside or the outside of
/// a cylinder ([`Shape::Cylinder`]). A particle whose centre has crossed
/// to the outside has tunnelled through the wall; the simulation removes
/// it and counts it as escaped.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wall<V> {
    /// A point on a flat wall, or on a cylinder's axis (m), at the
    /// current time for a moving wall.
    pub point: V,
    /// Unit normal of a flat wall, pointing into the simulated region; a
    /// cylinder's unit axis in 3D (zero in 2D, where the axis is z).
    pub normal: V,
    /// Material index into the simulation's law table (default
    /// [`WALL_MATERIAL`]).
    #[serde(default = "wall_material")]
    pub material: u16,
    /// The wall's translational velocity at the current time (m/s): the
    /// contact's relative velocity is the particle's at the contact
    /// point less the wall's there ([`Wall::surface_velocity`]).
    #[serde(default)]
    pub velocity: V,
    /// Prescribed motion (`None`: the wall stays where it is).
    #[serde(default)]
    pub motion: Option<Motion<V>>,
    /// The wall's shape (default flat).
    #[serde(default)]
    pub shape: Shape,
    /// Angular velocity (rad/s, counter-clockwise seen from the tip of
    /// the axis, right-handed) about the wall's own axis through
    /// `point`: a flat wall's normal (3D only: a line cannot spin in its
    /// plane and stay itself), a cylinder's axis (z in 2D). The shape
    /// stays where it is; its surface moves at `ω × (c − point)`.
    #[serde(default)]
    pub spin: f64,
    /// Stress control (`None`: the wall moves as `motion` says, or stays):
    /// a flat wall that moves along its normal to hold a target load.
    #[serde(default)]
    pub servo: Option<Servo>,
    /// Rotation about an axis of its own choosing (`None`: none): a mesh
    /// turning as a rigid body (a drum, a mixer's blade). With it `spin`
    /// is the angular velocity about [`Turn::axis`], and the wall's
    /// point, normal and facet vertices are set from the time.
    #[serde(default)]
    pub turn: Option<Turn<V>>,
}

/// A wall turning as a rigid body about an axis at a constant angular
/// velocity `ω` (the wall's `spin`), composed with its prescribed
/// translation ([`Motion`]), which carries the axis along: at time `t`
/// every point `x₀` of the wall (as it was at t = 0) is at
///
/// `x(t) = c₀ + s(t) + R(ω t) (x₀ − c₀)`
///
/// with `c₀` a point of the axis at t = 0, `s(t)` the translation
/// (`Motion::position(t) − Motion::origin`; zero without a motion) and
/// `R(θ)` the rotation by `θ` about the axis (right-handed; about z in
/// 2D); its surface moves at `ṡ(t) + ω × (x − c₀ − s(t))`. The rotation is
/// applied to the wall as it was at t = 0 at every step (never step by
/// step), so the wall is where the formula puts it whatever the number of
/// steps, and a resumed run puts it there too (LIGGGHTS's `move/mesh
/// rotate`, LAMMPS's `fix wall/gran/region` with a rotating region).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Turn<V> {
    /// A point of the axis at t = 0 (m).
    pub centre: V,
    /// The axis (unit; zero in 2D, where it is z).
    pub axis: V,
    /// The wall's point at t = 0 (m).
    pub point: V,
    /// The wall's normal at t = 0.
    pub normal: V,
    /// The wall's shape at t = 0 (a facet's vertices relative to
    /// `point`).
    pub shape: Shape,
    /// The largest distance of the wall's vertices (its point, for a flat
    /// wall) from the axis (m): no point of a facet moves farther than
    /// this per radian of the turn.
    pub reach: f64,
    /// The axis' point `c₀ + s(t)` now (m).
    pub now: V,
}

/// An axis direction normalised (3D; `None` for a zero or non-finite
/// one), or zero in 2D, where every axis is z.
fn unit_axis<V: Vector>(axis: V) -> Option<V> {
    if V::DIM == 2 {
        return Some(V::ZERO);
    }
    let l = axis.length();
    (l > 0.0 && l.is_finite()).then(|| axis / l)
}

/// A unit vector across the unit vector `n` (x, or y when `n` is near x,
/// with its part along `n` taken out); in 2D with `n` zero, x.
#[inline]
pub fn across<V: Vector>(n: V) -> V {
    let mut e = V::ZERO;
    e.set(usize::from(n.get(0).abs() > 0.9), 1.0);
    let e = e - n * e.dot(n);
    e / e.length()
}

/// `v` rotated by `angle` (rad) about the unit `axis` through the origin
/// (Rodrigues' formula; in 2D about z, `axis` unused).
#[inline]
pub fn rotate<V: Vector>(v: V, axis: V, angle: f64) -> V {
    let (sin, cos) = angle.sin_cos();
    let k = V::spin_about(axis, 1.0);
    let along = V::ang_dot(k, v);
    let mut out = v * cos + V::ang_cross(k, v) * sin;
    if V::DIM == 3 {
        out += axis * (along * (1.0 - cos));
    }
    out
}

impl<V: Vector> Turn<V> {
    /// Places `wall` where the turn has it at time `t` (s) with the axis
    /// translated by `shift` (m): its point, normal and facet vertices.
    pub fn place(&self, wall: &mut Wall<V>, t: f64, shift: V) {
        let angle = wall.spin * t;
        let r = |v: V| rotate(v, self.axis, angle);
        let r3 = |a: [f64; 3]| -> [f64; 3] {
            let v = V::from_slice(&a[..V::DIM]).unwrap_or(V::ZERO);
            r(v).to_array3()
        };
        let now = self.centre + shift;
        wall.point = now + r(self.point - self.centre);
        wall.normal = r(self.normal);
        wall.shape = match self.shape {
            Shape::Facet { a, b, c, mesh } => Shape::Facet {
                a: r3(a),
                b: r3(b),
                c: r3(c),
                mesh,
            },
            other => other,
        };
        if let Some(turn) = wall.turn.as_mut() {
            turn.now = now;
        }
    }
}

/// A servo (stress-controlled) flat wall: it moves along its normal to
/// hold the compressive load `target` that the particles exert on it
/// (a piston, the loading plate of a uniaxial or oedometric
/// compression; LIGGGHTS's servo walls, YADE's stress controllers).
///
/// Control law (proportional, with a speed limit): at every step the
/// wall's velocity along its inward normal is
///
/// `u = u_max · clamp(g · (F* − F) / F*, −1, 1)`
///
/// with `F*` the target (N), `F` the load measured at the end of the
/// previous step (the sum over the wall's contacts of the elastic normal
/// force on the particle along the inward normal: positive when the
/// particles push the wall outwards), `g` the gain (dimensionless) and `u_max` the
/// speed limit (m/s). Below the target the wall advances into the
/// particles, above it it backs away. The wall then moves `u Δt` over
/// the step (a massless wall, explicit in the load). Against a packing of
/// stiffness `k` (N/m, the load's change per metre of travel) the load
/// relaxes to the target with the time constant `τ = F* / (g k u_max)`
/// once the error is below `1/g` (before that the wall moves at
/// `u_max`); the loop is stable while `τ` is many steps and quasi-static
/// while `u_max` is far below the grains' elastic wave speed. The wall
/// never leaves the box: its point is held inside `[box_min, box_max]`.
///
/// With a `pressure` p the target is p times the wall's current area,
/// recomputed at every step from where the walls are
/// ([`servo_area`]): the cross-section of the cell between the walls
/// that face each other across the other axes. Servo walls on several
/// sides then hold a pressure while the cell shrinks (an isotropic or
/// true triaxial compression, YADE's `TriaxialStressController`).
///
/// The load leaves out the normal dashpot's share, which vanishes at rest
/// (so the held load is the total load once the packing is still) but
/// answers the wall's own velocity within the step: fed back, it makes
/// the loop ring at the step's period once `g u_max c / F*` exceeds 1,
/// `c` the sum of the contacts' dashpot coefficients (N s/m). Controlling
/// the total load, a 2D compression at `u_max` = 0.3 m/s did exactly that.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Servo {
    /// Target compressive load `F*` (N; a force per metre of depth is
    /// still a force in 2D, where discs carry N).
    pub target: f64,
    /// Speed limit `u_max` (m/s).
    pub max_speed: f64,
    /// Gain `g` (dimensionless).
    pub gain: f64,
    /// The load `F` measured at the end of the last step (N).
    pub load: f64,
    /// A pressure `p` (Pa; N/m in 2D) instead of a fixed load: the
    /// target is then `p` times the wall's current area ([`servo_area`]),
    /// set after every step. `None`: the target is fixed.
    #[serde(default)]
    pub pressure: Option<f64>,
}

impl Servo {
    /// The wall's speed along its inward normal for the measured load
    /// (m/s): the control law above.
    #[inline]
    pub fn speed(&self) -> f64 {
        let e = (self.target - self.load) / self.target;
        self.max_speed * (self.gain * e).clamp(-1.0, 1.0)
    }

    /// Why the servo cannot run, or `Ok`: target, speed limit and gain
    /// positive and finite, the load finite.
    pub fn check(&self) -> Result<(), String> {
        let positive = |x: f64| x > 0.0 && x.is_finite();
        let valid = positive(self.target)
            && positive(self.gain)
            && self.max_speed >= 0.0
            && self.max_speed.is_finite()
            && self.load.is_finite()
            && self.pressure.is_none_or(positive);
        if !valid {
            return Err(format!(
                "a servo wall with target {} N, max_speed {} m/s, gain {}, load {} N{}",
                self.target,
                self.max_speed,
                self.gain,
                self.load,
                self.pressure
                    .map(|p| format!(", pressure {p} Pa"))
                    .unwrap_or_default()
            ));
        }
        Ok(())
    }
}

/// The axis a unit normal lies along (its component there is ±1), if any.
pub fn normal_axis<V: Vector>(n: V) -> Option<usize> {
    (0..V::DIM).find(|&a| n.get(a).abs() == 1.0)
}

/// The current area (m²; a length in 2D) of a servo wall whose normal
/// lies along `axis`: the product, over the other axes `a`, of the span
/// between the innermost flat walls facing each other across `a` — the
/// largest point coordinate of the walls with inward normal `+e_a` and
/// the smallest of those with `−e_a` — or the box's faces where there is
/// no such wall. For a cell of axis-aligned walls (a box, servo sides)
/// this is the cross-section the particles fill; for walls at the box's
/// faces it is the box's cross-section exactly.
pub fn servo_area<V: Vector>(walls: &[Wall<V>], axis: usize, box_min: V, box_max: V) -> f64 {
    (0..V::DIM)
        .filter(|&a| a != axis)
        .map(|a| {
            let (mut lo, mut hi) = (box_min.get(a), box_max.get(a));
            for w in walls.iter().filter(|w| w.shape == Shape::Flat) {
                let (n, x) = (w.normal.get(a), w.point.get(a));
                if n == 1.0 {
                    lo = lo.max(x);
                } else if n == -1.0 {
                    hi = hi.min(x);
                }
            }
            (hi - lo).max(0.0)
        })
        .product()
}

/// The shape of a [`Wall`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Shape {
    /// A line (2D) or plane (3D) through the wall's point, normal `normal`.
    #[default]
    Flat,
    /// A circle (2D) or infinite cylinder (3D) of radius `radius` (m)
    /// about the axis through the wall's point (along `normal` in 3D, z
    /// in 2D). `inside`: the particles are inside it (a drum), else
    /// outside (an obstacle, a pin). Its contacts use the particle's
    /// radius as effective radius, as against a flat wall (LAMMPS's
    /// `fix wall/gran` and LIGGGHTS's meshes do the same): the wall's
    /// curvature enters the geometry, not the law.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// The particles are inside the cylinder.
        inside: bool,
    },
    /// A flat disc or annulus (3D): the points of the wall's plane (through
    /// its point, normal `normal`) whose distance from the point lies
    /// between `inner` and `outer` (m; `inner` = 0 for a full disc). Two-
    /// sided, as a facet: a particle touches it from either side, with the
    /// normal from its nearest point (on the face, or on a rim) to the
    /// particle's centre, so the rims are contacts too; a silo's flat floor
    /// with a round orifice, a lid, a turntable of finite size. A particle
    /// cannot escape through it (its distance is never negative).
    Disc {
        /// Inner radius (m), ≥ 0.
        inner: f64,
        /// Outer radius (m), > inner.
        outer: f64,
    },
    /// A facet of a mesh wall: a triangle (3D) with vertices `a`, `b`,
    /// `c`, or a segment (2D) from `a` to `b` (`c` unused), given
    /// relative to the wall's point (the mesh's reference point, shared by
    /// all its facets, which a prescribed motion moves: the mesh moves
    /// rigidly). `normal` is the facet's unit normal. Two-sided: a
    /// particle touches it from either side, with the normal from the
    /// facet's nearest point to its centre, so edges and vertices are
    /// contacts too. The facets of one mesh (`mesh`, the same for all)
    /// are consecutive walls and share their contacts out: where a
    /// particle touches several, a contact whose nearest point lies on a
    /// facet with a nearer contact is dropped ([`facet_contacts`]), so a
    /// flat face made of many triangles pushes as one plane does.
    Facet {
        /// First vertex, relative to the wall's point (m; z unused in 2D).
        a: [f64; 3],
        /// Second vertex.
        b: [f64; 3],
        /// Third vertex (3D).
        c: [f64; 3],
        /// The mesh's index among the simulation's meshes.
        mesh: u32,
    },
}

/// Where on a facet its nearest point to a query lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    /// The facet's interior (the contact is with its plane).
    Face,
    /// An edge (2D: an end of the segment) or a vertex.
    Rim,
}

/// The nearest point to `p` of the segment `a b` (2D facets) or the
/// triangle `a b c` (3D), and where it lies (Ericson, *Real-Time Collision
/// Detection*, 2005, §5.1.5: Voronoi regions tested in turn).
#[inline]
pub fn closest_on_facet<V: Vector>(p: V, a: V, b: V, c: V) -> (V, Feature) {
    let ab = b - a;
    let ap = p - a;
    if V::DIM == 2 {
        let l2 = ab.dot(ab);
        let t = ap.dot(ab) / l2;
        return if t <= 0.0 {
            (a, Feature::Rim)
        } else if t >= 1.0 {
            (b, Feature::Rim)
        } else {
            (a + ab * t, Feature::Face)
        };
    }
    let ac = c - a;
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Rim);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Rim);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (a + ab * (d1 / (d1 - d3)), Feature::Rim);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Rim);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (a + ac * (d2 / (d2 - d6)), Feature::Rim);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, Feature::Rim);
    }
    let denom = 1.0 / (va + vb + vc);
    (a + ab * (vb * denom) + ac * (vc * denom), Feature::Face)
}

/// The most contacts one particle makes with one mesh that
/// [`facet_contacts`] sorts out; beyond it (facets far smaller than the
/// particle) the rest are taken as they come.
pub const MAX_FACET_HITS: usize = 32;

/// One contact of a particle with a facet: the candidate's position in
/// the slice given to [`facet_contacts`], the distance from the facet
/// (m) and the unit normal from the facet's nearest point to the centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FacetHit<V> {
    /// Position in the candidates.
    pub k: usize,
    /// Distance from the centre to the facet (m).
    pub s: f64,
    /// Unit normal, facet to centre.
    pub inward: V,
}

impl<V: Vector> FacetHit<V> {
    /// A placeholder to fill a buffer of hits with.
    pub const NONE: Self = Self {
        k: 0,
        s: 0.0,
        inward: V::ZERO,
    };
}

/// How many of the candidates `cands` (indices into `walls`), from the
/// first on, are facets of the first one's mesh: the run a particle's
/// contacts with that mesh are sorted out over ([`facet_contacts`]); 0
/// when the first is no facet or there is none. A mesh's facets are
/// consecutive walls, and a particle's candidates are in wall order.
#[inline]
pub fn mesh_run<V: Vector>(walls: &[Wall<V>], cands: &[u16]) -> usize {
    let Some(m) = cands.first().and_then(|&w| walls[w as usize].mesh()) else {
        return 0;
    };
    cands
        .iter()
        .take_while(|&&w| walls[w as usize].mesh() == Some(m))
        .count()
}

/// The contacts of a particle (centre `x`, radius `r`) with the facets
/// `cands` (indices into `walls`, all of one mesh), into `out`, nearest
/// first: each facet closer than `r` whose nearest point `p` is a nearest
/// point of the mesh as a whole, once. A facet's contact is left out when
/// `p` coincides (within `1e-9 r`) with a contact already taken (an edge
/// or vertex seen from each of its facets), or when `p` lies on its rim
/// (an edge or a vertex) and on another touching facet that comes nearer
/// to `x` (then `p` is no local minimum of the distance to the mesh: the
/// particle's centre is over that other facet, or nearer its edge). A
/// flat face made of many triangles then gives one contact wherever the
/// particle is, a convex edge or vertex one, a concave corner one per
/// face the centre is over. Returns the number of hits.
pub fn facet_contacts<V: Vector>(
    walls: &[Wall<V>],
    cands: &[u16],
    x: V,
    r: f64,
    out: &mut [FacetHit<V>; MAX_FACET_HITS],
) -> usize {
    // the touching facets with their nearest points
    let mut near = [(0usize, 0.0f64, V::ZERO, V::ZERO, Feature::Face); MAX_FACET_HITS];
    let mut n = 0;
    for (k, &w) in cands.iter().enumerate() {
        let (s, inward, point, feature) = walls[w as usize].facet_nearest_feature(x);
        if s < r && n < MAX_FACET_HITS {
            near[n] = (k, s, inward, point, feature);
            n += 1;
        }
    }
    let near = &mut near[..n];
    if n == 1 {
        let (k, s, inward, _, _) = near[0];
        out[0] = FacetHit { k, s, inward };
        return 1;
    }
    near.sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let eps2 = (1e-9 * r) * (1e-9 * r);
    let on = |w: u16, p: V| {
        let (q, _) = walls[w as usize].facet_point(p);
        (q - p).length_squared() <= eps2
    };
    let mut taken = [V::ZERO; MAX_FACET_HITS];
    let mut m = 0;
    for &(k, s, inward, point, feature) in near.iter() {
        if taken[..m]
            .iter()
            .any(|&q| (q - point).length_squared() <= eps2)
        {
            continue;
        }
        if feature == Feature::Rim
            && near
                .iter()
                .any(|&(k2, s2, ..)| k2 != k && s2 < s && on(cands[k2], point))
        {
            continue;
        }
        out[m] = FacetHit { k, s, inward };
        taken[m] = point;
        m += 1;
    }
    m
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

impl<V: Vector> Wall<V> {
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
            shape: Shape::Flat,
            spin: 0.0,
            servo: None,
            turn: None,
        })
    }

    /// A cylinder of radius `radius` about the axis through `point` along
    /// `axis` (normalised here; ignored in 2D, where it is a circle about
    /// `point`), holding the particles `inside` it or outside. `None` for
    /// a zero or non-finite axis (3D) or a radius that is not positive
    /// and finite.
    pub fn cylinder(point: V, axis: V, radius: f64, inside: bool) -> Option<Self> {
        if !(radius > 0.0 && radius.is_finite()) {
            return None;
        }
        let normal = unit_axis(axis)?;
        Some(Self {
            point,
            normal,
            material: WALL_MATERIAL,
            velocity: V::ZERO,
            motion: None,
            shape: Shape::Cylinder { radius, inside },
            spin: 0.0,
            servo: None,
            turn: None,
        })
    }

    /// A flat annulus (3D) about `point` in the plane of normal `normal`
    /// (normalised here), between the radii `inner` (0: a full disc) and
    /// `outer` ([`Shape::Disc`]). `None` in 2D (a segment is a polyline),
    /// for a zero or non-finite normal, or unless `0 ≤ inner < outer`,
    /// both finite.
    pub fn disc(point: V, normal: V, inner: f64, outer: f64) -> Option<Self> {
        if V::DIM != 3 || !(inner >= 0.0 && inner < outer && outer.is_finite()) {
            return None;
        }
        Some(Self {
            shape: Shape::Disc { inner, outer },
            ..Self::new(point, normal)?
        })
    }

    /// Why the wall cannot be simulated, or `Ok`: every number finite, a
    /// flat wall's normal and a 3D cylinder's axis of unit length, a
    /// cylinder's radius positive (what a crafted checkpoint must be
    /// checked for; the scenario reader builds only valid walls).
    pub fn check(&self) -> Result<(), String> {
        let unit = (self.normal.length() - 1.0).abs() < 1e-9;
        let finite = self.point.is_finite()
            && self.normal.is_finite()
            && self.velocity.is_finite()
            && self.spin.is_finite()
            && self.motion.is_none_or(|m| {
                m.origin.is_finite()
                    && m.velocity.is_finite()
                    && m.amplitude.is_finite()
                    && m.frequency.is_finite()
                    && m.frequency >= 0.0
            });
        if !finite {
            return Err("a wall with a non-finite point, normal, velocity, spin or motion".into());
        }
        if let Some(s) = &self.servo {
            s.check()?;
            if self.shape != Shape::Flat
                || self.motion.is_some()
                || self.spin != 0.0
                || self.turn.is_some()
            {
                return Err("a servo wall that is not a flat wall at rest otherwise".into());
            }
            if s.pressure.is_some() && normal_axis(self.normal).is_none() {
                return Err("a servo wall holding a pressure needs a normal along an axis".into());
            }
        }
        if let Some(t) = &self.turn {
            let axis_ok = V::DIM == 2 || (t.axis.length() - 1.0).abs() < 1e-9;
            let finite = t.centre.is_finite()
                && t.axis.is_finite()
                && t.point.is_finite()
                && t.normal.is_finite()
                && t.now.is_finite()
                && t.reach.is_finite()
                && t.reach >= 0.0;
            let shape_ok = match (self.shape, t.shape) {
                (Shape::Flat, Shape::Flat) => true,
                (Shape::Facet { mesh: m1, .. }, Shape::Facet { mesh: m2, a, b, c }) => {
                    m1 == m2 && a.iter().chain(&b).chain(&c).all(|x| x.is_finite())
                }
                _ => false,
            };
            if !(axis_ok && finite && shape_ok) {
                return Err("a turning wall with a bad axis, start or shape".into());
            }
        }
        match self.shape {
            Shape::Flat if !unit => Err("a flat wall whose normal is not a unit vector".into()),
            Shape::Cylinder { radius, .. } if !(radius > 0.0 && radius.is_finite()) => {
                Err(format!("a cylinder of radius {radius}"))
            }
            Shape::Cylinder { .. } if V::DIM == 3 && !unit => {
                Err("a cylinder whose axis is not a unit vector".into())
            }
            Shape::Disc { inner, outer } => {
                if V::DIM != 3 || !unit || !(inner >= 0.0 && inner < outer && outer.is_finite()) {
                    Err(format!(
                        "a disc wall (3D) with radii {inner} to {outer} or a normal that is not a unit vector"
                    ))
                } else {
                    Ok(())
                }
            }
            Shape::Facet { a, b, c, .. } => {
                let finite = a.iter().chain(&b).chain(&c).all(|x| x.is_finite());
                let [pa, pb, pc] = self.facet_vertices();
                let (e1, e2) = (pb - pa, pc - pa);
                // the normal must be the facet's: unit and across it
                let across = e1.dot(self.normal).abs() <= 1e-6 * e1.length()
                    && (V::DIM == 2 || e2.dot(self.normal).abs() <= 1e-6 * e2.length());
                if !finite || !unit || !across || e1.length() == 0.0 {
                    Err(
                        "a mesh facet with non-finite or degenerate vertices or a wrong normal"
                            .into(),
                    )
                } else if self.spin != 0.0 && self.turn.is_none() {
                    Err("a spinning mesh facet".into())
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    /// True for a wall with a prescribed translation, a servo or a spin:
    /// its surface moves and it can do work on the particles.
    #[inline]
    pub fn is_moving(&self) -> bool {
        self.translates() || self.spin != 0.0
    }

    /// True for a wall whose point moves: a prescribed motion or a servo.
    #[inline]
    pub fn translates(&self) -> bool {
        self.motion.is_some() || self.servo.is_some()
    }

    /// The wall turning at `omega` (rad/s) about the axis through `centre`
    /// along `axis` (normalised here; ignored in 2D, where it is z) from
    /// where it is now at t = 0 ([`Turn`]); `None` for a zero or
    /// non-finite axis in 3D or a non-finite rate. Call it after
    /// [`Self::moving`]: the motion then carries the axis.
    pub fn turning(mut self, centre: V, axis: V, omega: f64) -> Option<Self> {
        if !omega.is_finite() || !centre.is_finite() {
            return None;
        }
        let axis = unit_axis(axis)?;
        // the farthest vertex from the axis
        let off = |x: V| {
            let d = x - centre;
            let d = if V::DIM == 2 {
                d
            } else {
                d - axis * d.dot(axis)
            };
            d.length()
        };
        let reach = match self.shape {
            Shape::Facet { .. } => self
                .facet_vertices()
                .iter()
                .map(|&v| off(v))
                .fold(0.0, f64::max),
            _ => off(self.point),
        };
        self.spin = omega;
        self.turn = Some(Turn {
            centre,
            axis,
            point: self.point,
            normal: self.normal,
            shape: self.shape,
            reach,
            now: centre,
        });
        Some(self)
    }

    /// The wall held by a servo at the compressive load `target` (N),
    /// speed limit `max_speed` (m/s) and gain `gain` ([`Servo`]).
    pub fn servo(mut self, target: f64, max_speed: f64, gain: f64) -> Self {
        self.servo = Some(Servo {
            target,
            max_speed,
            gain,
            load: 0.0,
            pressure: None,
        });
        self
    }

    /// The wall held by a servo at the pressure `pressure` (Pa; N/m in
    /// 2D) over its current area ([`servo_area`]), with speed limit
    /// `max_speed` (m/s) and gain `gain`. Its normal must lie along an
    /// axis. The target starts as the pressure over the box's
    /// cross-section `box_area` (m²; m in 2D) and follows the walls from
    /// the first measurement on ([`crate::sim::Simulation::new`] makes it).
    pub fn servo_pressure(self, pressure: f64, box_area: f64, max_speed: f64, gain: f64) -> Self {
        let mut w = self.servo(pressure * box_area, max_speed, gain);
        if let Some(s) = &mut w.servo {
            s.pressure = Some(pressure);
        }
        w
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
        if let Some(t) = &self.turn {
            return Self {
                point: t.point,
                normal: t.normal,
                shape: t.shape,
                turn: Some(Turn {
                    now: t.centre,
                    ..*t
                }),
                ..*self
            };
        }
        Self {
            point: self.motion.map_or(self.point, |m| m.origin),
            ..*self
        }
    }

    /// The wall at time `t` (s) as its prescribed motion and turn place
    /// it (a servo wall or a wall at rest: as it is).
    pub fn at_time(&self, t: f64) -> Self {
        let mut w = *self;
        let shift = match self.motion {
            Some(m) => {
                w.velocity = m.velocity_at(t);
                m.position(t) - m.origin
            }
            None => V::ZERO,
        };
        match self.turn {
            Some(turn) => turn.place(&mut w, t, shift),
            None => {
                if let Some(m) = self.motion {
                    w.point = m.position(t);
                }
            }
        }
        w
    }

    /// Signed distance of `x` from the wall, positive inside (m); a
    /// facet's is its distance (two-sided: never negative).
    #[inline]
    pub fn distance(&self, x: V) -> f64 {
        match self.shape {
            Shape::Flat => (x - self.point).dot(self.normal),
            _ => self.surface_curved(x).0,
        }
    }

    /// A facet's vertices in space (the third unused in 2D); zeros for
    /// other shapes.
    #[inline]
    pub fn facet_vertices(&self) -> [V; 3] {
        let v = |p: [f64; 3]| V::from_slice(&p[..V::DIM]).unwrap_or(V::ZERO);
        match self.shape {
            Shape::Facet { a, b, c, .. } => {
                [self.point + v(a), self.point + v(b), self.point + v(c)]
            }
            _ => [V::ZERO; 3],
        }
    }

    /// The nearest point of a facet to `x` and where it lies.
    #[inline]
    pub fn facet_point(&self, x: V) -> (V, Feature) {
        let [a, b, c] = self.facet_vertices();
        closest_on_facet(x, a, b, c)
    }

    /// A facet's distance from `x` (m), the unit normal from its nearest
    /// point to `x` (the facet's normal, towards `x`, when that point is
    /// in its interior: the distance is then taken along it, as a plane's
    /// is), and that point.
    #[inline]
    pub fn facet_nearest(&self, x: V) -> (f64, V, V) {
        let (s, n, p, _) = self.facet_nearest_feature(x);
        (s, n, p)
    }

    /// [`Self::facet_nearest`], and where on the facet its point lies.
    #[inline]
    pub fn facet_nearest_feature(&self, x: V) -> (f64, V, V, Feature) {
        let (p, f) = self.facet_point(x);
        if f == Feature::Face {
            let h = (x - p).dot(self.normal);
            let n = if h < 0.0 { -self.normal } else { self.normal };
            return (h.abs(), n, p, f);
        }
        let d = x - p;
        let s = d.length();
        let n = if s > 0.0 { d * (1.0 / s) } else { self.normal };
        (s, n, p, f)
    }

    /// The mesh a facet belongs to (`None` for other walls).
    #[inline]
    pub fn mesh(&self) -> Option<u32> {
        match self.shape {
            Shape::Facet { mesh, .. } => Some(mesh),
            _ => None,
        }
    }

    /// The part of `x − point` across a cylinder's axis (all of it in 2D,
    /// where `normal` is zero).
    #[inline]
    fn radial(&self, x: V) -> V {
        let d = x - self.point;
        d - self.normal * d.dot(self.normal)
    }

    /// Signed distance of `x` from the wall (m, positive inside) and the
    /// wall's unit normal at the point of the wall nearest `x`, pointing
    /// into the simulated region. On a cylinder's axis, where every
    /// direction is nearest, the normal is an arbitrary unit vector across
    /// the axis.
    #[inline]
    pub fn surface(&self, x: V) -> (f64, V) {
        match self.shape {
            Shape::Flat => ((x - self.point).dot(self.normal), self.normal),
            _ => self.surface_curved(x),
        }
    }

    /// [`Self::surface`] of a curved wall, out of line: the flat walls'
    /// inlined path stays as short as it was.
    #[inline(never)]
    fn surface_curved(&self, x: V) -> (f64, V) {
        match self.shape {
            Shape::Flat => ((x - self.point).dot(self.normal), self.normal),
            Shape::Facet { .. } => {
                let (s, n, _) = self.facet_nearest(x);
                (s, n)
            }
            Shape::Disc { inner, outer } => {
                // the nearest point: the foot on the plane, its distance
                // from the centre clamped to [inner, outer]
                let d = x - self.point;
                let h = d.dot(self.normal);
                let r = d - self.normal * h;
                let rho = r.length();
                let q = if rho > outer {
                    r * (outer / rho)
                } else if rho < inner {
                    let e = if rho > 0.0 {
                        r / rho
                    } else {
                        // on the axis every rim point is nearest
                        across(self.normal)
                    };
                    e * inner
                } else {
                    r
                };
                let v = d - q;
                let s = v.length();
                if s > 0.0 {
                    (s, v / s)
                } else {
                    (0.0, self.normal)
                }
            }
            Shape::Cylinder { radius, inside } => {
                let d = self.radial(x);
                let rho = d.length();
                let out = if rho > 0.0 {
                    d / rho
                } else {
                    // any unit vector across the axis
                    across(self.normal)
                };
                if inside {
                    (radius - rho, -out)
                } else {
                    (rho - radius, out)
                }
            }
        }
    }

    /// The velocity of the wall's surface at the point `c` on it (m/s):
    /// its translation plus its spin, `u + ω × (c − point)` (a turning
    /// wall's about its [`Turn`] axis: `u + ω × (c − axis point)`).
    #[inline]
    pub fn surface_velocity(&self, c: V) -> V {
        if self.spin == 0.0 {
            return self.velocity;
        }
        self.spun(c)
    }

    /// [`Self::surface_velocity`] of a spinning wall, out of line.
    #[inline(never)]
    fn spun(&self, c: V) -> V {
        match &self.turn {
            Some(t) => self.velocity + V::ang_cross(V::spin_about(t.axis, self.spin), c - t.now),
            None => {
                self.velocity
                    + V::ang_cross(V::spin_about(self.spin_axis(), self.spin), c - self.point)
            }
        }
    }

    /// The spin's axis: `normal` in 3D (a flat wall's normal, a
    /// cylinder's axis); in 2D the spin is about z and this is unused.
    #[inline]
    fn spin_axis(&self) -> V {
        self.normal
    }

    /// How far the wall has moved since it was at `reference` (its point
    /// then), in the direction that changes distances (m): along the
    /// normal for a flat wall, the whole displacement for a cylinder.
    #[inline]
    pub fn shift_since(&self, reference: V) -> f64 {
        let d = self.point - reference;
        match self.shape {
            Shape::Flat => d.dot(self.normal).abs(),
            _ => d.length(),
        }
    }

    /// Contact geometry of a particle (centre `x`, radius `r`, velocity `v`,
    /// mass `m`) with the wall, or `None` if it does not touch. The normal
    /// points from the particle into the wall (minus the inward normal of
    /// [`Self::surface`]), the normal velocity is relative to the wall's
    /// surface velocity at the contact point, `m_eff = m`, `r_eff = r`.
    #[inline]
    pub fn geometry(&self, x: V, r: f64, v: V, m: f64) -> Option<PairGeometry<V>> {
        let (s, n) = self.surface(x);
        if s >= r {
            return None;
        }
        let u = self.surface_velocity(x - n * s);
        Some(PairGeometry {
            overlap: r - s,
            normal: -n,
            normal_velocity: -(v - u).dot(n),
            m_eff: m,
            r_eff: r,
        })
    }
}

/// An outlet: an axis-aligned box region `[min, max]` that removes every
/// mobile particle whose centre enters it (MercuryDPM's deletion
/// boundary, LAMMPS's `fix evaporate` at every step): the opening under
/// a hopper or a silo. Each removal is logged with the particle's mass
/// ([`crate::sim::Escape`], through `outlet k`), its energy goes to the
/// ledger's `removed` term, and the discharged count and mass give the
/// mass flow rate (`outlets.csv`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Outlet<V> {
    /// Lower corner (m).
    pub min: V,
    /// Upper corner (m).
    pub max: V,
}

impl<V: Vector> Outlet<V> {
    /// True when `x` lies in the region (bounds included).
    #[inline]
    pub fn contains(&self, x: V) -> bool {
        x.within(self.min, self.max)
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
    pub fn plane<V: Vector>(&self, min: V, max: V) -> Wall<V> {
        let mut n = V::ZERO;
        n.set(self.axis, if self.upper { -1.0 } else { 1.0 });
        Wall {
            point: if self.upper { max } else { min },
            normal: n,
            material: WALL_MATERIAL,
            velocity: V::ZERO,
            motion: None,
            shape: Shape::Flat,
            spin: 0.0,
            servo: None,
            turn: None,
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
        let w = Wall::new(DVec2::ZERO, DVec2::new(0.0, 2.0)).unwrap();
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
        assert!(Wall::new(DVec2::ZERO, DVec2::ZERO).is_none());
    }

    #[test]
    fn disc_contact_geometry() {
        // an annulus of radii 1 to 2 about (0, 0, 1), normal z
        let c = DVec3::new(0.0, 0.0, 1.0);
        let w = Wall::disc(c, DVec3::new(0.0, 0.0, 3.0), 1.0, 2.0).unwrap();
        assert!(w.check().is_ok());
        // over the face: the plane's distance and normal, from either side
        let (s, n) = w.surface(DVec3::new(1.5, 0.0, 1.25));
        assert!((s - 0.25).abs() < 1e-15 && (n - DVec3::Z).length() < 1e-15);
        let (s, n) = w.surface(DVec3::new(0.0, -1.5, 0.5));
        assert!((s - 0.5).abs() < 1e-15 && (n + DVec3::Z).length() < 1e-15);
        // beyond the outer rim: from the rim point (2, 0, 1)
        let (s, n) = w.surface(DVec3::new(2.3, 0.0, 1.4));
        assert!((s - 0.5).abs() < 1e-15, "{s}");
        assert!((n - DVec3::new(0.6, 0.0, 0.8)).length() < 1e-15);
        // in the hole: from the inner rim point (0, 1, 1)
        let (s, n) = w.surface(DVec3::new(0.0, 0.7, 1.4));
        assert!((s - 0.5).abs() < 1e-15);
        assert!((n - DVec3::new(0.0, -0.6, 0.8)).length() < 1e-15);
        // on the axis every inner rim point is nearest
        let (s, n) = w.surface(DVec3::new(0.0, 0.0, 1.0));
        assert!((s - 1.0).abs() < 1e-15 && (n.length() - 1.0).abs() < 1e-15);
        assert!(n.z.abs() < 1e-15);
        // a full disc: over its centre, the plane's
        let d = Wall::disc(c, DVec3::Z, 0.0, 2.0).unwrap();
        let (s, n) = d.surface(DVec3::new(0.0, 0.0, 1.5));
        assert!((s - 0.5).abs() < 1e-15 && n == DVec3::Z);
        // two-sided: nothing escapes through it
        assert!(w.distance(DVec3::new(1.5, 0.0, 0.0)) > 0.0);
        // refused: 2D, inverted or infinite radii, a zero normal
        assert!(Wall::disc(DVec2::ZERO, DVec2::Y, 0.0, 1.0).is_none());
        assert!(Wall::disc(c, DVec3::Z, 2.0, 1.0).is_none());
        assert!(Wall::disc(c, DVec3::Z, 0.0, f64::INFINITY).is_none());
        assert!(Wall::disc(c, DVec3::ZERO, 0.0, 1.0).is_none());
        let bad = Wall {
            shape: Shape::Disc {
                inner: -1.0,
                outer: 1.0,
            },
            ..w
        };
        assert!(bad.check().is_err());
    }

    #[test]
    fn cylinder_contact_geometry() {
        // a drum of radius 1 about (1, 2): a disc of radius 0.25 at
        // distance 0.8 from the axis, 45 degrees up, overlaps by 0.05
        let drum = Wall::cylinder(DVec2::new(1.0, 2.0), DVec2::ZERO, 1.0, true).unwrap();
        let d = DVec2::new(1.0, 1.0).normalize();
        let x = DVec2::new(1.0, 2.0) + d * 0.8;
        let (s, n) = drum.surface(x);
        assert!((s - 0.2).abs() < 1e-15 && (n + d).length() < 1e-15);
        let g = drum.geometry(x, 0.25, d * 3.0, 2.0).unwrap();
        assert!((g.overlap - 0.05).abs() < 1e-15);
        assert!((g.normal - d).length() < 1e-15);
        assert!((g.normal_velocity - 3.0).abs() < 1e-15);
        assert!(drum.geometry(x, 0.15, DVec2::ZERO, 1.0).is_none());
        // the outside of the same circle (a pin): the particle at 1.2
        // from the axis, normal outwards
        let pin = Wall::cylinder(DVec2::new(1.0, 2.0), DVec2::ZERO, 1.0, false).unwrap();
        let (s, n) = pin.surface(DVec2::new(1.0, 2.0) + d * 1.2);
        assert!((s - 0.2).abs() < 1e-15 && (n - d).length() < 1e-15);
        assert!(pin.distance(DVec2::new(1.0, 2.0)) < 0.0);
        // spinning at 2 rad/s: the surface moves at 2 m/s,
        // counter-clockwise, at the rim's point (2, 2)
        let spun = Wall { spin: 2.0, ..drum };
        assert!(spun.is_moving() && !drum.is_moving());
        let u = spun.surface_velocity(DVec2::new(2.0, 2.0));
        assert!((u - DVec2::new(0.0, 2.0)).length() < 1e-15);
        // the spin is tangential: the normal velocity is unchanged
        let g2 = spun.geometry(x, 0.25, d * 3.0, 2.0).unwrap();
        assert!((g2.normal_velocity - 3.0).abs() < 1e-15);
        // on the axis the normal is still a unit vector
        let (s, n) = drum.surface(DVec2::new(1.0, 2.0));
        assert!((s - 1.0).abs() < 1e-15 && (n.length() - 1.0).abs() < 1e-15);
        assert!(Wall::cylinder(DVec2::ZERO, DVec2::ZERO, 0.0, true).is_none());
        assert!(Wall::<DVec2>::cylinder(DVec2::ZERO, DVec2::ZERO, f64::NAN, true).is_none());
    }

    #[test]
    fn cylinder_in_3d_measures_across_its_axis() {
        // axis along (1, 1, 0) through the origin, radius 2
        let c = Wall::cylinder(DVec3::ZERO, DVec3::new(3.0, 3.0, 0.0), 2.0, true).unwrap();
        assert!((c.normal.length() - 1.0).abs() < 1e-15);
        // a point 5 along the axis and 1.5 across it (along z)
        let x = c.normal * 5.0 + DVec3::new(0.0, 0.0, 1.5);
        let (s, n) = c.surface(x);
        assert!((s - 0.5).abs() < 1e-14, "{s}");
        assert!((n - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-14);
        // spin about the axis: the rim point (0, 0, 2) moves at
        // w (axis x e_z) * 2
        let spun = Wall { spin: 1.5, ..c };
        let u = spun.surface_velocity(DVec3::new(0.0, 0.0, 2.0));
        assert!((u - c.normal.cross(DVec3::Z) * 3.0).length() < 1e-14);
        // a turntable: a plane spinning about its normal
        let t = Wall {
            spin: 2.0,
            ..Wall::new(DVec3::ZERO, DVec3::Z).unwrap()
        };
        let u = t.surface_velocity(DVec3::new(0.5, 0.0, 0.0));
        assert!((u - DVec3::new(0.0, 1.0, 0.0)).length() < 1e-15);
        // a cylinder's shift counts the whole displacement, a plane's
        // the normal part
        let moved = Wall {
            point: DVec3::new(0.3, 0.4, 0.0),
            ..c
        };
        assert!((moved.shift_since(DVec3::ZERO) - 0.5).abs() < 1e-15);
        let p = Wall::new(DVec3::new(0.3, 0.4, 0.0), DVec3::Y).unwrap();
        assert!((p.shift_since(DVec3::ZERO) - 0.4).abs() < 1e-15);
        assert!(Wall::cylinder(DVec3::ZERO, DVec3::ZERO, 1.0, true).is_none());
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
