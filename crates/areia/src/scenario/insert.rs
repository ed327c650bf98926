//! Inserters (`[[insert]]`): regions that add particles at a rate
//! ([`crate::insert::Inserter`]).

use super::raw::*;
use super::{Cx, R};
use crate::insert::Inserter;
use crate::math::{Dim, Vector};

/// The inserters of the scenario; `initial` particles exist at t = 0 and
/// `dt` is the time step.
pub(super) fn inserters<D: Dim>(
    cx: &Cx,
    raw: &Raw,
    (box_min, box_max): (D::Vector, D::Vector),
    laws: &super::laws::Laws,
    initial: usize,
    dt: f64,
) -> R<Vec<Inserter<D::Vector>>> {
    let mut out = Vec::new();
    let mut total = initial as u64;
    for (k, s) in raw.insert.iter().enumerate() {
        let field = format!("insert[{k}]");
        let f = |name: &str| format!("{field}.{name}");
        let r = s.get_ref();
        let min: D::Vector = cx.vector(&r.region_min, &f("region_min"))?;
        let max: D::Vector = cx.vector(&r.region_max, &f("region_max"))?;
        let (rho, disc) =
            super::sources::density_model::<D>(cx, &r.density, &r.mass_model, &field)?;
        let (mass_coefficient, mass_power) = if disc {
            (rho * std::f64::consts::PI, 2)
        } else {
            (rho * 4.0 / 3.0 * std::f64::consts::PI, 3)
        };
        let mass_of = |x: f64| mass_coefficient * x.powi(mass_power);
        let fields = super::sources::size_fields!(r);
        let (radius, sizes) = if fields.names_a_distribution() {
            // a size distribution, as a random source takes it
            let fixed = match &r.radius {
                Some(a) => Some(cx.positive(a, &f("radius"))?),
                None => None,
            };
            let d = super::sources::size_distribution(cx, &fields, s.span(), fixed, &f, &|x| {
                Ok(mass_of(x))
            })?;
            let (lo, hi) = d.bounds();
            // a truncation that holds almost none of its distribution
            let mut state = 1u64;
            let mut uni = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
            };
            if d.draw_one(&mut uni, &mass_of).is_none() {
                return Err(cx.err(
                    r.size_distribution.as_ref().map_or(s.span(), |d| d.span()),
                    &f("radius_range"),
                    format!(
                        "the radius range [{lo:e}, {hi:e}] m holds almost none of the distribution ({} draws in a row outside it)",
                        crate::sizes::MAX_REJECTIONS
                    ),
                ));
            }
            ([lo, hi], Some(d))
        } else {
            (
                match (&r.radius, &r.radius_range) {
                    (Some(a), None) => {
                        let a = cx.positive(a, &f("radius"))?;
                        [a, a]
                    }
                    (None, Some(v)) => {
                        let x = v.get_ref();
                        if x.len() != 2 || !(x[0] > 0.0 && x[0] <= x[1] && x[1].is_finite()) {
                            return Err(cx.err(
                                v.span(),
                                &f("radius_range"),
                                "must be [min, max] with 0 < min <= max, finite (m)",
                            ));
                        }
                        [x[0], x[1]]
                    }
                    (Some(_), Some(v)) => {
                        return Err(cx.err(
                            v.span(),
                            &f("radius_range"),
                            "give radius or radius_range, not both",
                        ));
                    }
                    (None, None) => {
                        return Err(cx.err(
                            s.span(),
                            &f("radius"),
                            "missing: radius (m) or radius_range = [min, max]",
                        ));
                    }
                },
                None,
            )
        };
        for a in 0..D::DIM {
            let axis = ["x", "y", "z"][a];
            if min.get(a) < box_min.get(a) || max.get(a) > box_max.get(a) {
                return Err(cx.err(
                    s.span(),
                    &field,
                    format!("the region must lie inside the box (along {axis})"),
                ));
            }
            if max.get(a) - min.get(a) < 2.0 * radius[1] {
                return Err(cx.err(
                    r.region_max.span(),
                    &f("region_max"),
                    format!("the region is thinner than a particle along {axis}"),
                ));
            }
        }
        let m_max = mass_of(radius[1]);
        if !(m_max.is_finite() && mass_of(radius[0]) > 0.0) {
            return Err(cx.err(
                r.density.span(),
                &f("density"),
                "the particles' mass comes out zero or not finite",
            ));
        }
        // the mean mass of the radius distribution: for uniform radii
        // c (r1^(p+1) - r0^(p+1)) / ((p + 1)(r1 - r0)), or c r^p;
        // otherwise the distribution's mean of m(r)
        let [r0, r1] = radius;
        let p1 = f64::from(mass_power + 1);
        let mean_mass = match &sizes {
            Some(d) => d.mean_of(&mass_of, &mass_of),
            None if r1 > r0 => mass_coefficient * (r1.powf(p1) - r0.powf(p1)) / (p1 * (r1 - r0)),
            None => mass_of(r0),
        };
        // particles per second, or kilograms per second over the mean mass
        let rate = match (&r.rate, &r.mass_rate) {
            (Some(x), None) => cx.positive(x, &f("rate"))?,
            (None, Some(x)) => {
                let w = cx.positive(x, &f("mass_rate"))?;
                let n = w / mean_mass;
                if !(n.is_finite() && n > 0.0) {
                    return Err(cx.err(
                        x.span(),
                        &f("mass_rate"),
                        format!("{n:e} particles per second"),
                    ));
                }
                n
            }
            (Some(_), Some(x)) => {
                return Err(cx.err(
                    x.span(),
                    &f("mass_rate"),
                    "give rate or mass_rate, not both",
                ));
            }
            (None, None) => {
                return Err(cx.err(
                    s.span(),
                    &f("rate"),
                    "missing: rate (particles/s) or mass_rate (kg/s)",
                ));
            }
        };
        let (count, count_span) = match (&r.count, &r.mass) {
            (Some(c), None) => (cx.count(c, &f("count"))? as u64, c.span()),
            (None, Some(m)) => {
                let total = cx.positive(m, &f("mass"))?;
                let n = (total / mean_mass).round();
                if !(n >= 1.0 && n <= super::sources::MAX_PARTICLES as f64) {
                    return Err(cx.err(
                        m.span(),
                        &f("mass"),
                        format!(
                            "{total:e} kg is {n:e} particles of the mean mass {mean_mass:e} kg: at least 1, at most {:.0e}",
                            super::sources::MAX_PARTICLES as f64
                        ),
                    ));
                }
                (n as u64, m.span())
            }
            (Some(_), Some(m)) => {
                return Err(cx.err(m.span(), &f("mass"), "give count or mass, not both"));
            }
            (None, None) => {
                return Err(cx.err(
                    s.span(),
                    &f("count"),
                    "missing: count (particles) or mass (kg)",
                ));
            }
        };
        total = total.saturating_add(count);
        if total > super::sources::MAX_PARTICLES as u64 {
            return Err(cx.err(
                count_span,
                &f("count"),
                format!(
                    "{total} particles in all is more than this build allows ({:.0e})",
                    super::sources::MAX_PARTICLES as f64
                ),
            ));
        }
        let inertia_factor =
            super::sources::inertia_factor::<D>(cx, &r.inertia, &field)?.unwrap_or(0.0);
        let velocity = match &r.velocity {
            Some(v) => cx.vector(v, &f("velocity"))?,
            None => D::Vector::ZERO,
        };
        if !(velocity.length_squared() * m_max).is_finite() {
            return Err(cx.err(
                r.velocity.as_ref().map_or(s.span(), |v| v.span()),
                &f("velocity"),
                "the particles' kinetic energy is not finite",
            ));
        }
        let kind = match &r.kind {
            Some(t) if (0..=u32::MAX as i64).contains(t.get_ref()) => *t.get_ref() as u32,
            Some(t) => {
                return Err(cx.err(t.span(), &f("type"), format!("must be 0..={}", u32::MAX)));
            }
            None => 0,
        };
        let interval = match &r.interval {
            Some(i) => cx.positive(i, &f("interval"))?,
            None => 0.01,
        };
        let every = (interval / dt).round().clamp(1.0, 1e12) as u64;
        out.push(Inserter {
            min,
            max,
            rate,
            count,
            every,
            radius,
            sizes,
            mass_coefficient,
            mass_power,
            inertia_factor,
            velocity,
            material: laws.material(cx, &r.material, &f("material"), false)?,
            kind,
            seed: r.seed.unwrap_or(0),
        });
    }
    Ok(out)
}
