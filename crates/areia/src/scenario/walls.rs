//! Walls (`[[walls]]`): box sides, planes and cylinders (analytic), and
//! walls of frozen particles on the box sides.

use super::raw::*;
use super::{Cx, R};
use crate::math::{Dim, Vector};
use crate::particles::Particles;
use crate::wall::{BoxSide, Wall, particle_wall};

/// A wall's prescribed motion as read: velocity, amplitude, frequency.
type MotionSpec<V> = (V, V, f64);

/// The analytic walls; the particle walls are added to `particles`, the
/// notes on left-out facets to `warnings`.
#[allow(clippy::too_many_arguments)]
pub(super) fn walls<D: Dim>(
    cx: &Cx,
    raw: &Raw,
    (box_min, box_max): (D::Vector, D::Vector),
    laws: &super::laws::Laws,
    periodic: [bool; 3],
    duration: f64,
    particles: &mut Particles<D>,
    warnings: &mut Vec<String>,
) -> R<Vec<Wall<D::Vector>>> {
    let mut walls = Vec::new();
    let mut meshes = 0u32;
    for (k, w) in raw.walls.iter().enumerate() {
        let field = format!("walls[{k}]");
        let ww = w.get_ref();
        let material = laws.material(cx, &ww.material, &format!("{field}.material"), true)?;
        let on_periodic = |s: &BoxSide| -> R<()> {
            if periodic[s.axis] {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.sides"),
                    format!(
                        "a wall on a side of periodic axis {}: list the sides (sides = [...]) without it",
                        ["x", "y", "z"][s.axis]
                    ),
                ));
            }
            Ok(())
        };
        let sides = |cx: &Cx| -> R<Vec<BoxSide>> {
            match &ww.sides {
                None => Ok(BoxSide::all::<D>()),
                Some(s) => s
                    .get_ref()
                    .iter()
                    .map(|name| {
                        BoxSide::parse(name)
                            .filter(|b| b.axis < D::DIM)
                            .ok_or_else(|| {
                                cx.err(
                                    s.span(),
                                    &format!("{field}.sides"),
                                    format!(
                                        "unknown side \"{name}\" (x_min, x_max, y_min, y_max{})",
                                        if D::DIM == 3 { ", z_min, z_max" } else { "" }
                                    ),
                                )
                            })
                    })
                    .collect::<R<Vec<_>>>()
                    .and_then(|list| {
                        for (k, b) in list.iter().enumerate() {
                            if list[..k].contains(b) {
                                return Err(cx.err(
                                    s.span(),
                                    &format!("{field}.sides"),
                                    format!("side \"{}\" is listed twice", s.get_ref()[k]),
                                ));
                            }
                        }
                        Ok(list)
                    }),
            }
        };
        // a prescribed motion: x(t) = x0 + u t + a sin(2 pi f t)
        let motion = |cx: &Cx| -> R<Option<MotionSpec<D::Vector>>> {
            if ww.velocity.is_none() && ww.amplitude.is_none() && ww.frequency.is_none() {
                return Ok(None);
            }
            let u = match &ww.velocity {
                Some(v) => cx.vector(v, &format!("{field}.velocity"))?,
                None => D::Vector::ZERO,
            };
            let a = match &ww.amplitude {
                Some(v) => cx.vector(v, &format!("{field}.amplitude"))?,
                None => D::Vector::ZERO,
            };
            let f = match &ww.frequency {
                Some(f) => cx.positive(f, &format!("{field}.frequency"))?,
                None if ww.amplitude.is_some() => {
                    return Err(cx.err(
                        w.span(),
                        &format!("{field}.frequency"),
                        "an oscillating wall (amplitude) needs a frequency in Hz",
                    ));
                }
                None => 0.0,
            };
            if f > 0.0 && ww.amplitude.is_none() {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.amplitude"),
                    "an oscillating wall (frequency) needs an amplitude [m, ...]",
                ));
            }
            // the oscillation's velocity amplitude must be representable
            if !(a * (2.0 * std::f64::consts::PI * f)).is_finite() {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.frequency"),
                    "amplitude times frequency overflows",
                ));
            }
            Ok(Some((u, a, f)))
        };
        let kind = cx.choice(
            &ww.kind,
            &format!("{field}.kind"),
            &[
                "box",
                "plane",
                "cylinder",
                "disc",
                "particles",
                "mesh",
                "polyline",
            ],
        )?;
        let meshy = kind == "mesh" || kind == "polyline";
        for (v, name) in [
            (ww.file.is_some(), "file"),
            (ww.scale.is_some(), "scale"),
            (ww.offset.is_some(), "offset"),
        ] {
            if v && kind != "mesh" {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.{name}"),
                    "only mesh walls (kind = \"mesh\") are read from a file",
                ));
            }
        }
        for (v, name) in [
            (ww.points.is_some(), "points"),
            (ww.closed.is_some(), "closed"),
        ] {
            if v && kind != "polyline" {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.{name}"),
                    "only polyline walls (kind = \"polyline\", 2D) have points",
                ));
            }
        }
        if meshy {
            for (v, name) in [
                (ww.sides.is_some(), "sides"),
                (ww.point.is_some(), "point"),
                (ww.normal.is_some(), "normal"),
                (ww.radius.is_some(), "radius"),
                (ww.inside.is_some(), "inside"),
                (ww.count.is_some(), "count"),
                (ww.spacing.is_some(), "spacing"),
            ] {
                if v {
                    return Err(cx.err(
                        w.span(),
                        &format!("{field}.{name}"),
                        format!(
                            "not allowed here: a {kind} wall is given by its {}",
                            if kind == "mesh" { "file" } else { "points" },
                        ),
                    ));
                }
            }
            // a turning mesh: about `axis` (3D) through `axis_point`
            match &ww.angular_velocity {
                None => {
                    for (v, name) in [(&ww.axis, "axis"), (&ww.axis_point, "axis_point")] {
                        cx.absent(
                            v,
                            &format!("{field}.{name}"),
                            "only a turning mesh (with angular_velocity) has a rotation axis",
                        )?;
                    }
                }
                Some(w) if D::DIM == 3 && ww.axis.is_none() => {
                    return Err(cx.err(
                        w.span(),
                        &format!("{field}.axis"),
                        "a turning mesh needs axis = [x, y, z], the direction it turns about",
                    ));
                }
                Some(_) if D::DIM == 2 => {
                    cx.absent(
                        &ww.axis,
                        &format!("{field}.axis"),
                        "in 2D a polyline turns about z: give axis_point only",
                    )?;
                }
                Some(_) => {}
            }
        } else {
            cx.absent(
                &ww.axis_point,
                &format!("{field}.axis_point"),
                "only mesh and polyline walls turn about an axis point (a cylinder spins about its own axis)",
            )?;
        }
        if kind == "mesh" && D::DIM == 2 {
            return Err(cx.err(
                ww.kind.span(),
                &format!("{field}.kind"),
                "a mesh wall is 3D (triangles); in 2D use kind = \"polyline\" with points",
            ));
        }
        if kind == "disc" && D::DIM == 2 {
            return Err(cx.err(
                ww.kind.span(),
                &format!("{field}.kind"),
                "a disc wall is 3D; in 2D a finite wall is a polyline segment (kind = \"polyline\")",
            ));
        }
        if kind != "disc" {
            cx.absent(
                &ww.inner_radius,
                &format!("{field}.inner_radius"),
                "only disc walls (kind = \"disc\") have an inner radius",
            )?;
        }
        if kind == "polyline" && D::DIM == 3 {
            return Err(cx.err(
                ww.kind.span(),
                &format!("{field}.kind"),
                "a polyline wall is 2D; in 3D use kind = \"mesh\" with an STL or OBJ file",
            ));
        }
        if kind != "cylinder" && !meshy {
            cx.absent(
                &ww.axis,
                &format!("{field}.axis"),
                "only cylinder walls have an axis",
            )?;
            cx.absent(
                &ww.inside,
                &format!("{field}.inside"),
                "only cylinder walls have an inside",
            )?;
        }
        if kind == "box" || kind == "particles" || (kind == "plane" && D::DIM == 2) {
            cx.absent(
                &ww.angular_velocity,
                &format!("{field}.angular_velocity"),
                "only cylinders (and planes in 3D, about their normal) spin in place",
            )?;
        }
        // a spin about the wall's own axis (rad/s)
        let spin = match &ww.angular_velocity {
            Some(v) => {
                let x = *v.get_ref();
                if !x.is_finite() {
                    return Err(cx.err(
                        v.span(),
                        &format!("{field}.angular_velocity"),
                        format!("must be finite (rad/s), got {x}"),
                    ));
                }
                // the surface speed across the box must be a number
                let reach = (box_max - box_min).length();
                if !(x * reach * reach).is_finite() {
                    return Err(cx.err(
                        v.span(),
                        &format!("{field}.angular_velocity"),
                        format!("{x:e} rad/s moves the surface at a non-finite speed"),
                    ));
                }
                x
            }
            None => 0.0,
        };
        if kind == "particles" {
            for (v, name) in [
                (ww.velocity.is_some(), "velocity"),
                (ww.amplitude.is_some(), "amplitude"),
                (ww.frequency.is_some(), "frequency"),
            ] {
                if v {
                    return Err(cx.err(
                        w.span(),
                        &format!("{field}.{name}"),
                        "walls of frozen particles do not move (yet); use a box or plane wall",
                    ));
                }
            }
        }
        let motion = motion(cx)?;
        // a servo: force or pressure, max_speed, gain
        let servoed = ww.force.is_some() || ww.pressure.is_some();
        if !servoed {
            for (v, name) in [(&ww.max_speed, "max_speed"), (&ww.gain, "gain")] {
                cx.absent(
                    v,
                    &format!("{field}.{name}"),
                    "only servo walls (with `force` or `pressure`) have it",
                )?;
            }
        } else {
            if !(kind == "box" || kind == "plane") {
                let span = ww
                    .force
                    .as_ref()
                    .or(ww.pressure.as_ref())
                    .map_or(w.span(), |v| v.span());
                return Err(cx.err(
                    span,
                    &format!(
                        "{field}.{}",
                        if ww.force.is_some() {
                            "force"
                        } else {
                            "pressure"
                        }
                    ),
                    "only box and plane walls can be servo-controlled",
                ));
            }
            if motion.is_some() || spin != 0.0 {
                return Err(cx.err(
                    w.span(),
                    &field,
                    "a servo wall moves to hold its load: give no velocity, amplitude, frequency or angular_velocity",
                ));
            }
            if let (Some(_), Some(p)) = (&ww.force, &ww.pressure) {
                return Err(cx.err(
                    p.span(),
                    &format!("{field}.pressure"),
                    "give force or pressure, not both",
                ));
            }
            if ww.max_speed.is_none() {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.max_speed"),
                    "a servo wall needs `max_speed` (m/s), its speed limit",
                ));
            }
        }
        let servo = |p: Wall<D::Vector>| -> R<Wall<D::Vector>> {
            if !servoed {
                return Ok(p);
            }
            let max_speed = cx.positive(
                ww.max_speed.as_ref().expect("checked"),
                &format!("{field}.max_speed"),
            )?;
            let gain = match &ww.gain {
                Some(g) => cx.positive(g, &format!("{field}.gain"))?,
                None => 1.0,
            };
            let (target, pressure) = match (&ww.force, &ww.pressure) {
                (Some(f), _) => (cx.positive(f, &format!("{field}.force"))?, None),
                (None, Some(pr)) => {
                    let x = cx.positive(pr, &format!("{field}.pressure"))?;
                    // the target starts over the box's cross-section
                    // across an axis-aligned normal, then follows the
                    // walls' current area (wall::servo_area)
                    let Some(axis) = crate::wall::normal_axis(p.normal) else {
                        return Err(cx.err(
                            pr.span(),
                            &format!("{field}.pressure"),
                            "a pressure needs a wall normal along an axis (the area is the cell's cross-section across it); give `force` in N instead",
                        ));
                    };
                    let none: &[crate::wall::Wall<D::Vector>] = &[];
                    let area = crate::wall::servo_area(none, axis, box_min, box_max);
                    (x * area, Some((x, area)))
                }
                (None, None) => unreachable!("servoed"),
            };
            if !(target * max_speed).is_finite() {
                return Err(cx.err(
                    w.span(),
                    &field,
                    "the servo's target times its speed limit overflows",
                ));
            }
            Ok(match pressure {
                Some((x, area)) => p.servo_pressure(x, area, max_speed, gain),
                None => p.servo(target, max_speed, gain),
            })
        };
        // a moving wall's travel over the run must be a finite distance
        let moved = |p: Wall<D::Vector>| -> R<Wall<D::Vector>> {
            let Some((u, a, f)) = motion else {
                return Ok(p);
            };
            if !(p.point + u * duration).is_finite() {
                return Err(cx.err(
                    w.span(),
                    &format!("{field}.velocity"),
                    format!(
                        "the wall would travel a non-finite distance in the run's {duration:e} s"
                    ),
                ));
            }
            Ok(p.moving(u, a, f))
        };
        let spinning = |mut p: Wall<D::Vector>| -> Wall<D::Vector> {
            p.spin = spin;
            p
        };
        match kind {
            "mesh" | "polyline" => {
                let tris: Vec<crate::mesh::Triangle> = if kind == "mesh" {
                    let Some(file) = &ww.file else {
                        return Err(cx.err(
                            w.span(),
                            &format!("{field}.file"),
                            "a mesh wall needs file = \"path.stl\" (or .obj)",
                        ));
                    };
                    let scale = match &ww.scale {
                        Some(x) => cx.positive(x, &format!("{field}.scale"))?,
                        None => 1.0,
                    };
                    let offset: D::Vector = match &ww.offset {
                        Some(v) => cx.vector(v, &format!("{field}.offset"))?,
                        None => D::Vector::ZERO,
                    };
                    let off = offset.to_array3();
                    let path = cx.base.join(file.get_ref());
                    let tris = crate::mesh::read_triangles(&path)
                        .map_err(|e| cx.err(file.span(), &format!("{field}.file"), e))?;
                    let moved: Vec<_> = tris
                        .iter()
                        .map(|t| t.map(|v| std::array::from_fn(|k| v[k] * scale + off[k])))
                        .collect();
                    if moved
                        .iter()
                        .flatten()
                        .flatten()
                        .any(|x: &f64| !x.is_finite())
                    {
                        return Err(cx.err(
                            w.span(),
                            &format!("{field}.scale"),
                            "the scaled and offset vertices overflow",
                        ));
                    }
                    moved
                } else {
                    let Some(pts) = &ww.points else {
                        return Err(cx.err(
                            w.span(),
                            &format!("{field}.points"),
                            "a polyline wall needs points = [[x, y], ...] (two at least)",
                        ));
                    };
                    let list = pts.get_ref();
                    if list.len() < 2 {
                        return Err(cx.err(
                            pts.span(),
                            &format!("{field}.points"),
                            format!("needs two points at least, got {}", list.len()),
                        ));
                    }
                    let mut xy = Vec::with_capacity(list.len());
                    for (k, p) in list.iter().enumerate() {
                        match p.as_slice() {
                            [x, y] if x.is_finite() && y.is_finite() => xy.push([*x, *y, 0.0]),
                            _ => {
                                return Err(cx.err(
                                    pts.span(),
                                    &format!("{field}.points[{k}]"),
                                    format!("must be [x, y] with finite numbers, got {p:?}"),
                                ));
                            }
                        }
                    }
                    let closed = ww.closed.as_ref().is_some_and(|c| *c.get_ref());
                    let mut segs: Vec<_> = xy.windows(2).map(|p| [p[0], p[1], [0.0; 3]]).collect();
                    if closed && xy.len() > 2 {
                        segs.push([xy[xy.len() - 1], xy[0], [0.0; 3]]);
                    }
                    segs
                };
                let (mut facets, skipped) =
                    crate::mesh::facets::<D::Vector>(&tris, meshes, material);
                if facets.is_empty() {
                    return Err(cx.err(
                        w.span(),
                        &field,
                        format!(
                            "all {} facets are degenerate (no area or length)",
                            tris.len()
                        ),
                    ));
                }
                if skipped > 0 {
                    warnings.push(format!(
                        "{field}: {skipped} of {} facets have no area (or length) and are left out",
                        tris.len()
                    ));
                }
                if walls.len() + facets.len() > crate::mesh::MAX_FACETS {
                    return Err(cx.err(
                        w.span(),
                        &field,
                        format!(
                            "{} analytic walls and facets in all: at most {} are allowed",
                            walls.len() + facets.len(),
                            crate::mesh::MAX_FACETS
                        ),
                    ));
                }
                meshes += 1;
                // a turn about the axis through axis_point (default the
                // mesh's reference point, the mean of its vertices)
                let turn = if spin != 0.0 {
                    let centre: D::Vector = match &ww.axis_point {
                        Some(v) => cx.vector(v, &format!("{field}.axis_point"))?,
                        None => facets[0].point,
                    };
                    let axis: D::Vector = match &ww.axis {
                        Some(a) => {
                            let v: D::Vector = cx.vector(a, &format!("{field}.axis"))?;
                            let l = v.length();
                            if !(l > 0.0 && l.is_finite()) {
                                return Err(cx.err(
                                    a.span(),
                                    &format!("{field}.axis"),
                                    "needs a non-zero direction of finite length",
                                ));
                            }
                            v
                        }
                        None => D::Vector::ZERO,
                    };
                    Some((centre, axis))
                } else {
                    None
                };
                for f in facets.drain(..) {
                    let f = moved(f)?;
                    walls.push(match turn {
                        Some((centre, axis)) => f.turning(centre, axis, spin).ok_or_else(|| {
                            cx.err(w.span(), &field, "a turn with a non-finite axis or rate")
                        })?,
                        None => f,
                    });
                }
            }
            "box" => {
                cx.absent(
                    &ww.point,
                    &format!("{field}.point"),
                    "a box wall lies on the box sides",
                )?;
                cx.absent(
                    &ww.normal,
                    &format!("{field}.normal"),
                    "a box wall lies on the box sides",
                )?;
                cx.absent(
                    &ww.count,
                    &format!("{field}.count"),
                    "only particle walls have a count",
                )?;
                cx.absent(
                    &ww.spacing,
                    &format!("{field}.spacing"),
                    "only particle walls have a spacing",
                )?;
                cx.absent(
                    &ww.radius,
                    &format!("{field}.radius"),
                    "only particle walls have a radius",
                )?;
                for s in sides(cx)?
                    .into_iter()
                    .filter(|s| !(ww.sides.is_none() && periodic[s.axis]))
                {
                    on_periodic(&s)?;
                    let mut plane = s.plane(box_min, box_max);
                    plane.material = material;
                    walls.push(servo(moved(plane)?)?);
                }
            }
            "plane" => {
                cx.absent(
                    &ww.sides,
                    &format!("{field}.sides"),
                    "a plane is given by point and normal",
                )?;
                cx.absent(
                    &ww.count,
                    &format!("{field}.count"),
                    "only particle walls have a count",
                )?;
                cx.absent(
                    &ww.spacing,
                    &format!("{field}.spacing"),
                    "only particle walls have a spacing",
                )?;
                cx.absent(
                    &ww.radius,
                    &format!("{field}.radius"),
                    "only particle walls have a radius",
                )?;
                let (Some(p), Some(n)) = (&ww.point, &ww.normal) else {
                    return Err(cx.err(
                        w.span(),
                        &field,
                        "a plane wall needs `point` and `normal`",
                    ));
                };
                let point = cx.vector(p, &format!("{field}.point"))?;
                let normal = cx.vector(n, &format!("{field}.normal"))?;
                let mut plane = Wall::new(point, normal).ok_or_else(|| {
                    cx.err(
                        n.span(),
                        &format!("{field}.normal"),
                        "must be a non-zero vector",
                    )
                })?;
                plane.material = material;
                walls.push(servo(spinning(moved(plane)?))?);
            }
            "disc" => {
                for (v, name, why) in [
                    (
                        ww.sides.is_some(),
                        "sides",
                        "a disc is given by point, normal and radius",
                    ),
                    (
                        ww.count.is_some(),
                        "count",
                        "only particle walls have a count",
                    ),
                    (
                        ww.spacing.is_some(),
                        "spacing",
                        "only particle walls have a spacing",
                    ),
                ] {
                    if v {
                        return Err(cx.err(
                            w.span(),
                            &format!("{field}.{name}"),
                            format!("not allowed here: {why}"),
                        ));
                    }
                }
                let (Some(p), Some(n), Some(r)) = (&ww.point, &ww.normal, &ww.radius) else {
                    return Err(cx.err(
                        w.span(),
                        &field,
                        "a disc wall needs `point` (its centre), `normal` and `radius` (and `inner_radius` for an annulus)",
                    ));
                };
                let point = cx.vector(p, &format!("{field}.point"))?;
                let normal = cx.vector(n, &format!("{field}.normal"))?;
                let outer = cx.positive(r, &format!("{field}.radius"))?;
                let inner = match &ww.inner_radius {
                    Some(x) => {
                        let v = *x.get_ref();
                        if !(v >= 0.0 && v < outer) {
                            return Err(cx.err(
                                x.span(),
                                &format!("{field}.inner_radius"),
                                format!("must lie in [0, radius = {outer}) m, not {v}"),
                            ));
                        }
                        v
                    }
                    None => 0.0,
                };
                let mut disc = Wall::disc(point, normal, inner, outer).ok_or_else(|| {
                    cx.err(
                        n.span(),
                        &format!("{field}.normal"),
                        "must be a non-zero vector",
                    )
                })?;
                disc.material = material;
                walls.push(spinning(moved(disc)?));
            }
            "cylinder" => {
                for (v, name, why) in [
                    (
                        ww.sides.is_some(),
                        "sides",
                        "a cylinder is given by point, axis and radius",
                    ),
                    (
                        ww.normal.is_some(),
                        "normal",
                        "a cylinder is given by point, axis and radius",
                    ),
                    (
                        ww.count.is_some(),
                        "count",
                        "only particle walls have a count",
                    ),
                    (
                        ww.spacing.is_some(),
                        "spacing",
                        "only particle walls have a spacing",
                    ),
                ] {
                    if v {
                        return Err(cx.err(
                            w.span(),
                            &format!("{field}.{name}"),
                            format!("not allowed here: {why}"),
                        ));
                    }
                }
                let (Some(p), Some(r)) = (&ww.point, &ww.radius) else {
                    return Err(cx.err(
                        w.span(),
                        &field,
                        "a cylinder wall needs `point` (on its axis) and `radius`",
                    ));
                };
                let point = cx.vector(p, &format!("{field}.point"))?;
                let radius = cx.positive(r, &format!("{field}.radius"))?;
                let axis = match (&ww.axis, D::DIM) {
                    (Some(a), 3) => cx.vector(a, &format!("{field}.axis"))?,
                    (None, 3) => {
                        return Err(cx.err(
                            w.span(),
                            &format!("{field}.axis"),
                            "a cylinder in 3D needs its `axis` [x, y, z]",
                        ));
                    }
                    (Some(a), _) => {
                        return Err(cx.err(
                            a.span(),
                            &format!("{field}.axis"),
                            "not allowed here: in 2D a cylinder is a circle about `point`",
                        ));
                    }
                    (None, _) => D::Vector::ZERO,
                };
                let inside = ww.inside.as_ref().is_none_or(|b| *b.get_ref());
                let mut wall = Wall::cylinder(point, axis, radius, inside).ok_or_else(|| {
                    cx.err(
                        ww.axis.as_ref().map_or(w.span(), |a| a.span()),
                        &format!("{field}.axis"),
                        "must be a non-zero vector",
                    )
                })?;
                wall.material = material;
                walls.push(spinning(moved(wall)?));
            }
            _ => {
                cx.absent(
                    &ww.point,
                    &format!("{field}.point"),
                    "particle walls lie on the box sides",
                )?;
                cx.absent(
                    &ww.normal,
                    &format!("{field}.normal"),
                    "particle walls lie on the box sides",
                )?;
                let span = w.span();
                let extent = (0..D::DIM)
                    .map(|k| box_max.get(k) - box_min.get(k))
                    .fold(0.0, f64::max);
                let count = match (&ww.count, &ww.spacing) {
                    (Some(c), None) => cx.count(c, &format!("{field}.count"))?.max(2),
                    (None, Some(s)) => {
                        let per_side =
                            (extent / cx.positive(s, &format!("{field}.spacing"))?).round() + 1.0;
                        // in floating point: a tiny spacing must not wrap
                        if per_side > 5e7 {
                            return Err(cx.err(
                                s.span(),
                                &format!("{field}.spacing"),
                                format!("{per_side:.3e} particles per side; use a larger spacing"),
                            ));
                        }
                        per_side as usize
                    }
                    (Some(_), Some(s)) => {
                        return Err(cx.err(
                            s.span(),
                            &format!("{field}.spacing"),
                            "give count or spacing, not both",
                        ));
                    }
                    (None, None) => {
                        return Err(cx.err(
                            span,
                            &field,
                            "a particle wall needs `count` (per side) or `spacing` (m)",
                        ));
                    }
                };
                let spacing = extent / (count - 1) as f64;
                let radius = match &ww.radius {
                    Some(r) => cx.positive(r, &format!("{field}.radius"))?,
                    None => spacing / 2.0,
                };
                let total =
                    BoxSide::all::<D>().len() as f64 * (count as f64).powi(D::DIM as i32 - 1);
                if total > 5e7 {
                    return Err(cx.err(
                        span,
                        &field,
                        format!("would create {total:.0} wall particles; use fewer"),
                    ));
                }
                for s in sides(cx)?
                    .into_iter()
                    .filter(|s| !(ww.sides.is_none() && periodic[s.axis]))
                {
                    on_periodic(&s)?;
                    for mut p in particle_wall::<D>(box_min, box_max, s, count, radius, 0.0) {
                        p.material = material;
                        p.wall = k as u32;
                        particles.push(p);
                    }
                }
            }
        }
    }

    Ok(walls)
}

/// The outlets (`[[outlets]]`): box regions inside the box, min below max
/// on every axis.
pub(super) fn outlets<D: Dim>(
    cx: &Cx,
    raw: &Raw,
    (box_min, box_max): (D::Vector, D::Vector),
) -> R<Vec<crate::wall::Outlet<D::Vector>>> {
    let mut out = Vec::new();
    for (k, o) in raw.outlets.iter().enumerate() {
        let field = format!("outlets[{k}]");
        let oo = o.get_ref();
        let min: D::Vector = cx.vector(&oo.region_min, &format!("{field}.region_min"))?;
        let max: D::Vector = cx.vector(&oo.region_max, &format!("{field}.region_max"))?;
        for a in 0..D::DIM {
            if min.get(a) >= max.get(a) {
                return Err(cx.err(
                    oo.region_max.span(),
                    &format!("{field}.region_max"),
                    format!(
                        "must exceed region_min on every axis ({} is {} <= {})",
                        ["x", "y", "z"][a],
                        max.get(a),
                        min.get(a)
                    ),
                ));
            }
        }
        // an outlet wholly outside the box would never see a particle
        if (0..D::DIM).any(|a| max.get(a) < box_min.get(a) || min.get(a) > box_max.get(a)) {
            return Err(cx.err(
                o.span(),
                &field,
                "the region lies outside the box: no particle can reach it",
            ));
        }
        out.push(crate::wall::Outlet { min, max });
    }
    Ok(out)
}
