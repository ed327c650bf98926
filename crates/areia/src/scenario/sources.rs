//! Particle sources (`[[particles]]`: list, CSV, lattice, random) and the
//! initial-overlap check.

use std::ops::Range;
use std::path::Path;

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{Rng, SeedableRng};

use super::raw::*;
use super::{Cx, R};
use crate::math::{Dim, Vector};
use crate::neighbor::CellGrid;
use crate::particles::{ParticleInit, Particles};
use crate::sim::SimParams;
use crate::sizes::{self, SizeDistribution};

/// A density and whether it is per area: `mass_model = "disc"` (kg/m², 2D
/// only) or `"sphere"` (kg/m³, the 3D default; required in 2D), as
/// `[[particles]]` and `[[insert]]` read them.
pub(super) fn density_model<D: Dim>(
    cx: &Cx,
    density: &S<f64>,
    mass_model: &Option<S<String>>,
    field: &str,
) -> R<(f64, bool)> {
    let rho = cx.positive(density, &format!("{field}.density"))?;
    let model = match mass_model {
        Some(m) => cx.choice(m, &format!("{field}.mass_model"), &["sphere", "disc"])?,
        None if D::DIM == 3 => "sphere",
        None => {
            return Err(cx.err(
                density.span(),
                &format!("{field}.mass_model"),
                "in 2D say whether density is per volume (mass_model = \"sphere\", kg/m^3) or per area (\"disc\", kg/m^2)",
            ));
        }
    };
    if model == "disc" && D::DIM == 3 {
        let m = mass_model.as_ref().expect("given");
        return Err(cx.err(
            m.span(),
            &format!("{field}.mass_model"),
            "\"disc\" is for 2D scenarios",
        ));
    }
    Ok((rho, model == "disc"))
}

/// The moment-of-inertia factor κ (I = κ m R²) of `inertia`: `"sphere"`
/// (the default), `"disc"` (2D only), or `None` for `"none"` (no rotation).
pub(super) fn inertia_factor<D: Dim>(
    cx: &Cx,
    inertia: &Option<S<String>>,
    field: &str,
) -> R<Option<f64>> {
    Ok(match inertia {
        None => Some(crate::particles::SPHERE_INERTIA),
        Some(i) => match cx.choice(i, &format!("{field}.inertia"), &["sphere", "disc", "none"])? {
            "sphere" => Some(crate::particles::SPHERE_INERTIA),
            "disc" if D::DIM == 2 => Some(crate::particles::DISC_INERTIA),
            "disc" => {
                return Err(cx.err(
                    i.span(),
                    &format!("{field}.inertia"),
                    "\"disc\" (I = m R^2 / 2) is for 2D discs",
                ));
            }
            _ => None,
        },
    })
}

/// Mass of a particle of radius `r` from a density.
fn mass_from_density<D: Dim>(cx: &Cx, s: &RawSource, field: &str, r: f64) -> R<Option<f64>> {
    let Some(d) = &s.density else { return Ok(None) };
    let (rho, disc) = density_model::<D>(cx, d, &s.mass_model, field)?;
    Ok(Some(if disc {
        rho * std::f64::consts::PI * r * r
    } else {
        rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
    }))
}

pub(super) fn source<D: Dim>(
    cx: &Cx,
    s: &S<RawSource>,
    field: &str,
    laws: &super::laws::Laws,
) -> R<Vec<ParticleInit<D::Vector>>> {
    let mut out = source_particles::<D>(cx, s, field, laws)?;
    let r = s.get_ref();
    if let Some(j) = &r.velocity_jitter {
        // each velocity component plus a uniform random part in [-a, a],
        // reproducible for a given seed (a stream apart from the random
        // placement's)
        let a = cx.non_negative(j, &format!("{field}.velocity_jitter"))?;
        let mut rng =
            Xoshiro256PlusPlus::seed_from_u64(r.seed.unwrap_or(0) ^ 0x9e37_79b9_7f4a_7c15);
        for p in out.iter_mut().filter(|p| !p.frozen) {
            for k in 0..D::DIM {
                let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                let v = p.vel.get(k) + a * (2.0 * u - 1.0);
                p.vel.set(k, v);
            }
        }
    }
    Ok(out)
}

fn source_particles<D: Dim>(
    cx: &Cx,
    s: &S<RawSource>,
    field: &str,
    laws: &super::laws::Laws,
) -> R<Vec<ParticleInit<D::Vector>>> {
    let r = s.get_ref();
    let f = |name: &str| format!("{field}.{name}");
    let material = laws.material(cx, &r.material, &f("material"), false)?;
    let material_density = laws.densities.get(material as usize).copied().flatten();
    let kappa = inertia_factor::<D>(cx, &r.inertia, field)?;
    let omega_of = |v: &S<Vec<f64>>, field: &str| -> R<D::Angular> {
        let a = v.get_ref();
        let want = if D::DIM == 2 { 1 } else { 3 };
        if a.len() != want || a.iter().any(|x| !x.is_finite()) {
            return Err(cx.err(
                v.span(),
                field,
                format!(
                    "needs {want} finite component(s) in a {}D scenario (rad/s{})",
                    D::DIM,
                    if D::DIM == 2 { ", about z" } else { "" }
                ),
            ));
        }
        let mut w = [0.0; 3];
        if D::DIM == 2 {
            w[2] = a[0];
        } else {
            w.copy_from_slice(a);
        }
        Ok(crate::math::Angular::from_array3(w))
    };
    let omega = match &r.angular_velocity {
        Some(v) => omega_of(v, &f("angular_velocity"))?,
        None => crate::math::Angular::ZERO,
    };
    let kind = cx.choice(
        &r.source,
        &f("source"),
        &["list", "csv", "lattice", "random"],
    )?;
    if let (Some(m), Some(_)) = (&r.mass, &r.density) {
        return Err(cx.err(m.span(), &f("mass"), "give mass or density, not both"));
    }
    if let Some(m) = &r.mass_model
        && r.density.is_none()
    {
        return Err(cx.err(m.span(), &f("mass_model"), "goes with density"));
    }
    let velocity: D::Vector = match &r.velocity {
        Some(v) => cx.vector(v, &f("velocity"))?,
        None => D::Vector::ZERO,
    };
    let kind_idx = match &r.kind {
        Some(k) if *k.get_ref() < 0 || *k.get_ref() > u32::MAX as i64 => {
            return Err(cx.err(k.span(), &f("type"), "must be an integer in 0..=4294967295"));
        }
        Some(k) => *k.get_ref() as u32,
        None => 0,
    };
    let frozen = r.frozen.unwrap_or(false);
    let charge = r.charge.unwrap_or(0.0);
    let fixed_radius = match &r.radius {
        Some(x) => Some(cx.positive(x, &f("radius"))?),
        None => None,
    };
    let fixed_mass = match &r.mass {
        Some(m) => Some(cx.positive(m, &f("mass"))?),
        None => None,
    };
    let make = |pos: D::Vector, radius: f64, mass: f64| ParticleInit {
        vel: velocity,
        omega,
        charge,
        frozen,
        kind: kind_idx,
        material,
        inertia: kappa.map_or(f64::INFINITY, |k| k * mass * radius * radius),
        ..ParticleInit::new(pos, radius, mass)
    };
    // mass for a radius, with a span to blame when neither mass nor density
    let mass_for = |radius: f64| -> R<f64> {
        if let Some(m) = fixed_mass {
            return Ok(m);
        }
        match mass_from_density::<D>(cx, r, field, radius)? {
            Some(m) => Ok(m),
            None => match material_density {
                // a material's density is per volume
                Some(rho) => Ok(rho * 4.0 / 3.0 * std::f64::consts::PI * radius * radius * radius),
                None => Err(cx.err(
                    s.span(),
                    &f("mass"),
                    "missing: give mass (kg) or density (here or on the material)",
                )),
            },
        }
    };
    let need_radius = |what: &str| -> R<f64> {
        fixed_radius.ok_or_else(|| {
            cx.err(
                s.span(),
                &f("radius"),
                format!("missing: a {what} source needs radius (m)"),
            )
        })
    };
    // fields that belong to another kind of source
    let span_of = |v: &Option<S<String>>| v.as_ref().map(|x| x.span());
    let misplaced: [(&str, &str, Option<Range<usize>>); 13] = [
        (
            "particles",
            "list",
            r.particles
                .as_ref()
                .map(|v| v.first().map_or(s.span(), |x| x.span())),
        ),
        ("file", "csv", span_of(&r.file)),
        ("lattice", "lattice", span_of(&r.lattice)),
        ("origin", "lattice", r.origin.as_ref().map(|x| x.span())),
        ("counts", "lattice", r.counts.as_ref().map(|x| x.span())),
        ("spacing", "lattice", r.spacing.as_ref().map(|x| x.span())),
        (
            "radius_range",
            "random",
            r.radius_range.as_ref().map(|x| x.span()),
        ),
        (
            "region_min",
            "random",
            r.region_min.as_ref().map(|x| x.span()),
        ),
        (
            "region_max",
            "random",
            r.region_max.as_ref().map(|x| x.span()),
        ),
        ("count", "random", r.count.as_ref().map(|x| x.span())),
        ("size_distribution", "random", span_of(&r.size_distribution)),
        (
            "max_attempts",
            "random",
            r.max_attempts.as_ref().map(|x| x.span()),
        ),
        (
            "seed",
            "random",
            r.seed
                .filter(|_| r.velocity_jitter.is_none())
                .map(|_| s.span()),
        ),
    ];
    for (name, owner, span) in misplaced {
        if let Some(span) = span
            && owner != kind
        {
            return Err(cx.err(
                span,
                &f(name),
                format!("not used by a \"{kind}\" source (it belongs to \"{owner}\")"),
            ));
        }
    }

    let mut out = Vec::new();
    match kind {
        "list" => {
            let Some(list) = &r.particles else {
                return Err(cx.err(
                    s.span(),
                    &f("particles"),
                    "a list source needs particles = [ { pos = [...] }, ... ]",
                ));
            };
            for (k, p) in list.iter().enumerate() {
                let pf = format!("{field}.particles[{k}]");
                let q = p.get_ref();
                let pos = cx.vector(&q.pos, &format!("{pf}.pos"))?;
                let radius = match &q.radius {
                    Some(x) => cx.positive(x, &format!("{pf}.radius"))?,
                    None => fixed_radius.ok_or_else(|| {
                        cx.err(
                            p.span(),
                            &format!("{pf}.radius"),
                            "missing (here or on the source)",
                        )
                    })?,
                };
                let mass = match &q.mass {
                    Some(m) => cx.positive(m, &format!("{pf}.mass"))?,
                    None => mass_for(radius)?,
                };
                let mut init = make(pos, radius, mass);
                if let Some(v) = &q.vel {
                    init.vel = cx.vector(v, &format!("{pf}.vel"))?;
                }
                if let Some(c) = q.charge {
                    init.charge = c;
                }
                if let Some(w) = &q.angular_velocity {
                    init.omega = omega_of(w, &format!("{pf}.angular_velocity"))?;
                }
                if let Some(t) = &q.kind {
                    if *t.get_ref() < 0 || *t.get_ref() > u32::MAX as i64 {
                        return Err(cx.err(
                            t.span(),
                            &format!("{pf}.type"),
                            "must be an integer in 0..=4294967295",
                        ));
                    }
                    init.kind = *t.get_ref() as u32;
                }
                out.push(init);
            }
        }
        "csv" => {
            let Some(file) = &r.file else {
                return Err(cx.err(
                    s.span(),
                    &f("file"),
                    "a csv source needs file = \"path.csv\"",
                ));
            };
            let path = cx.base.join(file.get_ref());
            out = read_csv::<D>(cx, file, &path, &f("file"), fixed_radius, &mass_for, &make)?;
        }
        "lattice" => {
            let radius = need_radius("lattice")?;
            let mass = mass_for(radius)?;
            let Some(counts) = &r.counts else {
                return Err(cx.err(
                    s.span(),
                    &f("counts"),
                    format!(
                        "missing: counts = [n_x, n_y{}]",
                        if D::DIM == 3 { ", n_z" } else { "" }
                    ),
                ));
            };
            let c = counts.get_ref();
            if c.len() != D::DIM || c.iter().any(|&n| n < 1) {
                return Err(cx.err(
                    counts.span(),
                    &f("counts"),
                    format!("needs {} counts, each >= 1", D::DIM),
                ));
            }
            // checked: a product that wraps must not pass the cap
            let total = c.iter().try_fold(1i64, |a, &n| a.checked_mul(n));
            if total.is_none_or(|t| t > MAX_PARTICLES as i64) {
                let shown = c.iter().map(|&n| n as f64).product::<f64>();
                return Err(cx.err(
                    counts.span(),
                    &f("counts"),
                    format!(
                        "{shown:.3e} particles is more than this build allows ({MAX_PARTICLES:.0e})"
                    ),
                ));
            }
            let Some(origin) = &r.origin else {
                return Err(cx.err(
                    s.span(),
                    &f("origin"),
                    "missing: the lower corner of the block (m)",
                ));
            };
            let origin: D::Vector = cx.vector(origin, &f("origin"))?;
            let spacing = match &r.spacing {
                Some(sp) => cx.positive(sp, &f("spacing"))?,
                None => 2.0 * radius,
            };
            let lat = match &r.lattice {
                None => "square",
                Some(l) => cx.choice(l, &f("lattice"), &["square", "hexagonal", "cubic"])?,
            };
            match (lat, D::DIM) {
                ("hexagonal", 3) => {
                    return Err(cx.err(
                        r.lattice.as_ref().unwrap().span(),
                        &f("lattice"),
                        "hexagonal is a 2D lattice; use cubic in 3D",
                    ));
                }
                ("cubic", 2) => {
                    return Err(cx.err(
                        r.lattice.as_ref().unwrap().span(),
                        &f("lattice"),
                        "cubic is a 3D lattice; use square or hexagonal in 2D",
                    ));
                }
                _ => {}
            }
            let (nx, ny, nz) = (
                c[0] as usize,
                c[1] as usize,
                if D::DIM == 3 { c[2] as usize } else { 1 },
            );
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let mut x = origin;
                        if lat == "hexagonal" {
                            let shift = if j % 2 == 1 { 0.5 * spacing } else { 0.0 };
                            x.set(0, origin.get(0) + radius + shift + spacing * i as f64);
                            x.set(
                                1,
                                origin.get(1) + radius + spacing * 3f64.sqrt() / 2.0 * j as f64,
                            );
                        } else {
                            x.set(0, origin.get(0) + radius + spacing * i as f64);
                            x.set(1, origin.get(1) + radius + spacing * j as f64);
                            if D::DIM == 3 {
                                x.set(2, origin.get(2) + radius + spacing * k as f64);
                            }
                        }
                        out.push(make(x, radius, mass));
                    }
                }
            }
        }
        _ => {
            // random
            let (Some(lo), Some(hi)) = (&r.region_min, &r.region_max) else {
                return Err(cx.err(
                    s.span(),
                    &f("region_min"),
                    "a random source needs region_min and region_max (m)",
                ));
            };
            let lo: D::Vector = cx.vector(lo, &f("region_min"))?;
            let hi_v: D::Vector = cx.vector(hi, &f("region_max"))?;
            let Some(count) = &r.count else {
                return Err(cx.err(s.span(), &f("count"), "missing: how many particles"));
            };
            let n = cx.count(count, &f("count"))?;
            if n > MAX_PARTICLES {
                return Err(cx.err(
                    count.span(),
                    &f("count"),
                    format!("{n} particles is more than this build allows ({MAX_PARTICLES:.0e})"),
                ));
            }
            let attempts = match &r.max_attempts {
                Some(a) => cx.count(a, &f("max_attempts"))?,
                None => 1000 * n + 10_000,
            };
            let dist =
                size_distribution(cx, &size_fields!(r), s.span(), fixed_radius, &f, &mass_for)?;
            let (rmin, rmax) = dist.bounds();
            // the masses the weighting needs (errors of the mass model first)
            mass_for(rmin)?;
            mass_for(rmax)?;
            for k in 0..D::DIM {
                if hi_v.get(k) - lo.get(k) < 2.0 * rmax {
                    return Err(cx.err(
                        hi.span(),
                        &f("region_max"),
                        "the region is thinner than a particle",
                    ));
                }
            }
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(r.seed.unwrap_or(0));
            let mut uni = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            // the sizes first, then their places: rejections cannot bias them
            let m_lo = mass_for(rmin)?;
            // one size: nothing to draw. Its placements draw one number per
            // attempt before the position, as every fill did before sizes
            // were drawn first, so that equal-size fills (S3's bed, whose
            // LIGGGHTS reference starts from it) stay as they were
            let single = rmin == rmax;
            let radii = if single {
                Some(vec![rmin; n])
            } else {
                dist.draw(n, &mut uni, &|x| mass_for(x).unwrap_or(m_lo))
            }
                .ok_or_else(|| {
                    cx.err(
                        r.size_distribution.as_ref().map_or(s.span(), |d| d.span()),
                        &f("radius_range"),
                        format!(
                            "the radius range [{rmin:e}, {rmax:e}] m holds almost none of the distribution ({} draws in a row outside it)",
                            sizes::MAX_REJECTIONS
                        ),
                    )
                })?;
            // random sequential placement jams near a packing fraction of
            // 0.547 (2D) and 0.38 (3D) (Feder 1980; Cooper 1988): refuse a
            // fill that cannot be placed now, not after minutes of attempts
            let region: f64 = (0..D::DIM).map(|k| hi_v.get(k) - lo.get(k)).product();
            let unit = if D::DIM == 2 {
                std::f64::consts::PI
            } else {
                4.0 / 3.0 * std::f64::consts::PI
            };
            let volume: f64 = radii.iter().map(|r| unit * r.powi(D::DIM as i32)).sum();
            let phi = volume / region;
            let (rmin, rmax) = radii
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
            // the bound holds for equal sizes (with 3 % for finite regions
            // and a narrow spread); small grains fill the gaps of a wide
            // size range, whose jamming fraction has no closed form: there
            // only more volume than the region is refused here, and the
            // attempts below end a hopeless fill early
            let jam = if D::DIM == 2 { 0.547 } else { 0.384 };
            let (bound, why) = if rmin >= 0.9 * rmax {
                (
                    jam * 1.03,
                    format!(
                        "random placement of equal sizes jams at {:.1} % in {}D",
                        100.0 * jam,
                        D::DIM
                    ),
                )
            } else {
                (1.0, "their volume exceeds the region's".to_string())
            };
            if phi > bound {
                return Err(cx.err(
                    count.span(),
                    &f("count"),
                    format!(
                        "too dense: {n} particles fill {:.1} % of the region; {why}; enlarge the region, lower count, or use a lattice source",
                        100.0 * phi,
                    ),
                ));
            }
            let grid = CellGrid::<D>::new(lo, hi_v, 2.0 * rmax)
                .map_err(|e| cx.err(s.span(), field, e.to_string()))?;
            let mut placed = Particles::<D>::new();
            let mut tries = 0usize;
            let mut misses = 0usize;
            // rejection sampling; overlap test against the placed set through a
            // per-cell bucket rebuilt lazily (cheap: the grid rebuild is O(n))
            let dims = grid.dims();
            let ncell = dims[0] * dims[1] * dims[2];
            let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); ncell];
            // the largest first (they need the most room); listed in the
            // order drawn
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| radii[b].total_cmp(&radii[a]));
            while placed.len() < n {
                tries += 1;
                if tries > attempts {
                    return Err(cx.err(
                        count.span(),
                        &f("count"),
                        format!("placed only {} of {n} non-overlapping particles in {attempts} attempts: the region is too dense; enlarge it or lower count", placed.len()),
                    ));
                }
                // after k failures in a row the acceptance rate is below
                // 20/k (else k misses in a row have probability e^-20 <
                // 3e-9) and it only falls as the region fills: placing the
                // m particles left needs more than m k / 20 attempts, so
                // stop as soon as that exceeds the budget left
                let left = (n - placed.len()) as f64;
                if left * misses as f64 / 20.0 > (attempts - tries) as f64 {
                    return Err(cx.err(
                        count.span(),
                        &f("count"),
                        format!("placed only {} of {n} non-overlapping particles, the last {misses} attempts all overlapped: the {} left cannot be placed in the {attempts} attempts allowed; the region is too dense; enlarge it or lower count", placed.len(), n - placed.len()),
                    ));
                }
                let radius = radii[order[placed.len()]];
                if single {
                    uni();
                }
                let mut x = lo;
                for k in 0..D::DIM {
                    x.set(
                        k,
                        lo.get(k) + radius + (hi_v.get(k) - lo.get(k) - 2.0 * radius) * uni(),
                    );
                }
                let c = grid.cell_coords(x);
                let mut ok = true;
                'outer: for dz in -1i64..=1 {
                    if D::DIM == 2 && dz != 0 {
                        continue;
                    }
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let q = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                            if (0..3).any(|a| q[a] < 0 || q[a] >= dims[a] as i64) {
                                continue;
                            }
                            let b = grid.flat([q[0] as usize, q[1] as usize, q[2] as usize]);
                            for &j in &buckets[b] {
                                let j = j as usize;
                                let rs = radius + placed.radius[j];
                                if (placed.pos[j] - x).length_squared() < rs * rs {
                                    ok = false;
                                    break 'outer;
                                }
                            }
                        }
                    }
                }
                misses = if ok { 0 } else { misses + 1 };
                if ok {
                    buckets[grid.flat(c)].push(placed.len() as u32);
                    placed.push(ParticleInit::new(x, radius, 1.0));
                }
            }
            let mut pos = vec![lo; n];
            for (k, &i) in order.iter().enumerate() {
                pos[i] = placed.pos[k];
            }
            for (i, x) in pos.into_iter().enumerate() {
                out.push(make(x, radii[i], mass_for(radii[i])?));
            }
        }
    }
    Ok(out)
}

/// The size fields of a random source or an inserter.
pub(super) struct SizeFields<'a> {
    pub size_distribution: &'a Option<S<String>>,
    pub radius: &'a Option<S<f64>>,
    pub radius_range: &'a Option<S<Vec<f64>>>,
    pub radius_mean: &'a Option<S<f64>>,
    pub radius_std: &'a Option<S<f64>>,
    pub radius_median: &'a Option<S<f64>>,
    pub radius_sigma: &'a Option<S<f64>>,
    pub radii: &'a Option<S<Vec<f64>>>,
    pub fractions: &'a Option<S<Vec<f64>>>,
    pub fractions_by: &'a Option<S<String>>,
}

impl SizeFields<'_> {
    /// True when a field only a size distribution uses is given.
    pub fn names_a_distribution(&self) -> bool {
        self.size_distribution.is_some()
            || self.radius_mean.is_some()
            || self.radius_std.is_some()
            || self.radius_median.is_some()
            || self.radius_sigma.is_some()
            || self.radii.is_some()
            || self.fractions.is_some()
            || self.fractions_by.is_some()
    }
}

macro_rules! size_fields {
    ($r:expr) => {
        $crate::scenario::sources::SizeFields {
            size_distribution: &$r.size_distribution,
            radius: &$r.radius,
            radius_range: &$r.radius_range,
            radius_mean: &$r.radius_mean,
            radius_std: &$r.radius_std,
            radius_median: &$r.radius_median,
            radius_sigma: &$r.radius_sigma,
            radii: &$r.radii,
            fractions: &$r.fractions,
            fractions_by: &$r.fractions_by,
        }
    };
}
pub(super) use size_fields;

/// The size distribution of a random source or an inserter (see
/// [`sizes`]).
pub(super) fn size_distribution(
    cx: &Cx,
    r: &SizeFields,
    whole: Range<usize>,
    fixed_radius: Option<f64>,
    f: &dyn Fn(&str) -> String,
    mass: &dyn Fn(f64) -> R<f64>,
) -> R<SizeDistribution> {
    let kind = match r.size_distribution {
        None => None,
        Some(k) => Some(cx.choice(
            k,
            &f("size_distribution"),
            &["uniform", "uniform-mass", "normal", "lognormal", "discrete"],
        )?),
    };
    let range = match r.radius_range {
        None => None,
        Some(rr) => {
            let v = rr.get_ref();
            if v.len() != 2 || !(v[0] > 0.0 && v[1] >= v[0] && v[1].is_finite()) {
                return Err(cx.err(
                    rr.span(),
                    &f("radius_range"),
                    "needs [r_min, r_max] with 0 < r_min <= r_max",
                ));
            }
            Some((v[0], v[1]))
        }
    };
    // the fields of each kind, and who may use them
    // (field, where it is written, the kinds that use it)
    type Use<'a> = (&'a str, Option<Range<usize>>, &'a [&'a str]);
    let used: [Use; 8] = [
        (
            "radius",
            fixed_radius.and(r.radius.as_ref().map(|x| x.span())),
            &[],
        ),
        (
            "radius_mean",
            r.radius_mean.as_ref().map(|x| x.span()),
            &["normal"],
        ),
        (
            "radius_std",
            r.radius_std.as_ref().map(|x| x.span()),
            &["normal"],
        ),
        (
            "radius_median",
            r.radius_median.as_ref().map(|x| x.span()),
            &["lognormal"],
        ),
        (
            "radius_sigma",
            r.radius_sigma.as_ref().map(|x| x.span()),
            &["lognormal"],
        ),
        ("radii", r.radii.as_ref().map(|x| x.span()), &["discrete"]),
        (
            "fractions",
            r.fractions.as_ref().map(|x| x.span()),
            &["discrete"],
        ),
        (
            "fractions_by",
            r.fractions_by.as_ref().map(|x| x.span()),
            &["discrete"],
        ),
    ];
    for (name, span, owners) in used {
        if let Some(span) = span {
            let ok = match kind {
                None => name == "radius" && range.is_none(),
                Some(k) => owners.contains(&k),
            };
            if !ok {
                return Err(cx.err(
                    span,
                    &f(name),
                    match kind {
                        None if owners.is_empty() => {
                            "give radius or radius_range, not both".to_string()
                        }
                        Some(k) if owners.is_empty() => {
                            format!("a single radius does not go with size_distribution = \"{k}\"")
                        }
                        None => format!("used only with size_distribution = \"{}\"", owners[0]),
                        Some(k) => format!("not used by size_distribution = \"{k}\""),
                    },
                ));
            }
        }
    }
    let need_range = |what: &str| {
        range.ok_or_else(|| {
            cx.err(
                r.size_distribution
                    .as_ref()
                    .map_or(whole.clone(), |d| d.span()),
                &f("radius_range"),
                format!(
                    "missing: size_distribution = \"{what}\" needs radius_range = [r_min, r_max]"
                ),
            )
        })
    };
    let positive = |v: &Option<S<f64>>, name: &str| -> R<f64> {
        match v {
            Some(x) => cx.positive(x, &f(name)),
            None => Err(cx.err(
                r.size_distribution
                    .as_ref()
                    .map_or(whole.clone(), |d| d.span()),
                &f(name),
                format!(
                    "missing: the {} distribution needs {name}",
                    kind.unwrap_or("")
                ),
            )),
        }
    };
    Ok(match kind {
        None => match (range, fixed_radius) {
            (Some((lo, hi)), None) => SizeDistribution::Uniform { lo, hi },
            (None, Some(x)) => SizeDistribution::Uniform { lo: x, hi: x },
            (Some(_), Some(_)) => unreachable!("refused above"),
            (None, None) => {
                return Err(cx.err(
                    whole,
                    &f("radius"),
                    "missing: give radius, radius_range or size_distribution",
                ));
            }
        },
        Some("uniform") => {
            let (lo, hi) = need_range("uniform")?;
            SizeDistribution::Uniform { lo, hi }
        }
        Some("uniform-mass") => {
            let (lo, hi) = need_range("uniform-mass")?;
            SizeDistribution::UniformMass { lo, hi }
        }
        Some("normal") => {
            let (mean, std) = (
                positive(r.radius_mean, "radius_mean")?,
                positive(r.radius_std, "radius_std")?,
            );
            let (lo, hi) = match range {
                Some(b) => b,
                None if mean - 3.0 * std > 0.0 => (mean - 3.0 * std, mean + 3.0 * std),
                None => {
                    return Err(cx.err(
                        r.radius_std.as_ref().map_or(whole, |x| x.span()),
                        &f("radius_std"),
                        format!("mean - 3 std = {:e} m is not a radius: give radius_range to truncate the distribution", mean - 3.0 * std),
                    ));
                }
            };
            SizeDistribution::Normal { mean, std, lo, hi }
        }
        Some("lognormal") => {
            let median = positive(r.radius_median, "radius_median")?;
            let sigma = positive(r.radius_sigma, "radius_sigma")?;
            let (lo, hi) =
                range.unwrap_or((median * (-3.0 * sigma).exp(), median * (3.0 * sigma).exp()));
            if !(lo > 0.0 && hi.is_finite()) {
                return Err(cx.err(
                    r.radius_sigma.as_ref().map_or(whole, |x| x.span()),
                    &f("radius_sigma"),
                    "the distribution's range median e^(+-3 sigma) is not representable: give radius_range",
                ));
            }
            SizeDistribution::LogNormal {
                median,
                sigma,
                lo,
                hi,
            }
        }
        _ => {
            // discrete
            let (Some(radii), Some(fractions)) = (r.radii, r.fractions) else {
                return Err(cx.err(
                    r.size_distribution.as_ref().map_or(whole, |d| d.span()),
                    &f("radii"),
                    "missing: size_distribution = \"discrete\" needs radii = [...] and fractions = [...]",
                ));
            };
            if range.is_some() {
                return Err(cx.err(
                    r.radius_range.as_ref().map_or(whole.clone(), |x| x.span()),
                    &f("radius_range"),
                    "not used by size_distribution = \"discrete\" (the radii are listed)",
                ));
            }
            let (rv, fv) = (radii.get_ref(), fractions.get_ref());
            if rv.is_empty() || rv.iter().any(|x| !(*x > 0.0 && x.is_finite())) {
                return Err(cx.err(
                    radii.span(),
                    &f("radii"),
                    "needs one or more positive, finite radii",
                ));
            }
            if fv.len() != rv.len()
                || fv.iter().any(|x| !(*x >= 0.0 && x.is_finite()))
                || fv.iter().sum::<f64>() <= 0.0
            {
                return Err(cx.err(
                    fractions.span(),
                    &f("fractions"),
                    format!(
                        "needs {} non-negative fractions (one per radius), not all 0",
                        rv.len()
                    ),
                ));
            }
            let by_mass = match r.fractions_by {
                None => false,
                Some(b) => cx.choice(b, &f("fractions_by"), &["number", "mass"])? == "mass",
            };
            let mut numbers = Vec::with_capacity(rv.len());
            for (r, w) in rv.iter().zip(fv) {
                numbers.push(if by_mass { w / mass(*r)? } else { *w });
            }
            SizeDistribution::discrete(rv, &numbers)
        }
    })
}

#[allow(clippy::type_complexity)]
/// Most particles one scenario may create (all sources together are
/// checked again after the walls are built).
pub(crate) const MAX_PARTICLES: usize = 50_000_000;

/// Longest line of a CSV source (bytes): a file without line breaks (a
/// binary file, `/dev/zero`) is refused instead of read whole.
const MAX_CSV_LINE: usize = 1 << 16;

/// A reader that fails once more than `limit` bytes pass without a newline.
struct LineBound<R> {
    inner: R,
    limit: usize,
    run: usize,
}

impl<R> LineBound<R> {
    fn new(inner: R, limit: usize) -> Self {
        LineBound {
            inner,
            limit,
            run: 0,
        }
    }
}

impl<R: std::io::Read> std::io::Read for LineBound<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            if b == b'\n' {
                self.run = 0;
            } else {
                self.run += 1;
                if self.run > self.limit {
                    return Err(std::io::Error::other(format!(
                        "a line longer than {} bytes: not a CSV table",
                        self.limit
                    )));
                }
            }
        }
        Ok(n)
    }
}

fn read_csv<D: Dim>(
    cx: &Cx,
    file: &S<String>,
    path: &Path,
    field: &str,
    fixed_radius: Option<f64>,
    mass_for: &dyn Fn(f64) -> R<f64>,
    make: &dyn Fn(D::Vector, f64, f64) -> ParticleInit<D::Vector>,
) -> R<Vec<ParticleInit<D::Vector>>> {
    let shown = path.display().to_string();
    let f = std::fs::File::open(path)
        .map_err(|e| cx.err(file.span(), field, format!("cannot read {shown}: {e}")))?;
    let mut rd = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(LineBound::new(f, MAX_CSV_LINE));
    let headers = rd
        .headers()
        .map_err(|e| cx.err(file.span(), field, format!("{shown}: {e}")))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let axes = ["x", "y", "z"];
    let vaxes = ["vx", "vy", "vz"];
    let mut pos_cols = Vec::new();
    for a in &axes[..D::DIM] {
        pos_cols.push(col(a).ok_or_else(|| {
            cx.err(file.span(), field, format!("{shown}:1: header needs column `{a}` (columns: x,y[,z],vx,vy[,vz],radius[,mass])"))
        })?);
    }
    let vel_cols: Vec<Option<usize>> = vaxes[..D::DIM].iter().map(|a| col(a)).collect();
    // angular velocity: wz in 2D, wx, wy, wz in 3D
    let waxes: &[&str] = if D::DIM == 2 {
        &["wz"]
    } else {
        &["wx", "wy", "wz"]
    };
    let w_cols: Vec<Option<usize>> = waxes.iter().map(|a| col(a)).collect();
    let r_col = col("radius");
    let m_col = col("mass");
    let t_col = col("type");
    let f_col = col("frozen");
    if r_col.is_none() && fixed_radius.is_none() {
        return Err(cx.err(
            file.span(),
            field,
            format!("{shown}:1: no `radius` column and no radius on the source"),
        ));
    }
    let mut out = Vec::new();
    for (k, rec) in rd.records().enumerate() {
        let line = rec
            .as_ref()
            .ok()
            .and_then(|r| r.position())
            .map_or(k + 2, |p| p.line() as usize);
        let rec = rec.map_err(|e| cx.err(file.span(), field, format!("{shown}:{line}: {e}")))?;
        if k >= MAX_PARTICLES {
            return Err(cx.err(
                file.span(),
                field,
                format!("{shown}: more than {MAX_PARTICLES:.0e} rows, more particles than this build allows"),
            ));
        }
        let num = |c: usize, name: &str| -> R<f64> {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    cx.err(
                        file.span(),
                        field,
                        format!("{shown}:{line}: column `{name}`: \"{s}\" is not a finite number"),
                    )
                })
        };
        let mut x = D::Vector::ZERO;
        for (a, &c) in pos_cols.iter().enumerate() {
            x.set(a, num(c, axes[a])?);
        }
        let radius = match r_col {
            Some(c) => num(c, "radius")?,
            None => fixed_radius.expect("checked"),
        };
        if radius <= 0.0 {
            return Err(cx.err(
                file.span(),
                field,
                format!("{shown}:{line}: column `radius`: must be positive, got {radius}"),
            ));
        }
        let frozen = match f_col {
            Some(c) => num(c, "frozen")? != 0.0,
            None => false,
        };
        let mass = match m_col {
            // frozen particles may carry mass 0 (generated wall particles)
            Some(c) if frozen => num(c, "mass")?.max(0.0),
            Some(c) => {
                let m = num(c, "mass")?;
                if m <= 0.0 {
                    return Err(cx.err(
                        file.span(),
                        field,
                        format!("{shown}:{line}: column `mass`: must be positive, got {m}"),
                    ));
                }
                m
            }
            None => mass_for(radius)?,
        };
        let mut p = make(x, radius, mass);
        if f_col.is_some() {
            p.frozen = frozen;
        }
        if let Some(c) = t_col {
            let t = num(c, "type")?;
            if !(0.0..=u32::MAX as f64).contains(&t) || t.fract() != 0.0 {
                return Err(cx.err(
                    file.span(),
                    field,
                    format!(
                        "{shown}:{line}: column `type`: must be an integer in 0..=4294967295, got {t}"
                    ),
                ));
            }
            p.kind = t as u32;
        }
        for (a, c) in vel_cols.iter().enumerate() {
            if let Some(c) = c {
                p.vel.set(a, num(*c, vaxes[a])?);
            }
        }
        if w_cols.iter().any(Option::is_some) {
            let mut w = [0.0; 3];
            for (a, c) in w_cols.iter().enumerate() {
                if let Some(c) = c {
                    w[if D::DIM == 2 { 2 } else { a }] = num(*c, waxes[a])?;
                }
            }
            p.omega = crate::math::Angular::from_array3(w);
        }
        out.push(p);
    }
    if out.is_empty() {
        return Err(cx.err(file.span(), field, format!("{shown}: no particle rows")));
    }
    Ok(out)
}

/// Refuses overlapping initial particles (relative overlap above 1e-9, so
/// exactly touching lattices pass) and particles overlapping an analytic wall.
pub(super) fn check_initial_overlaps<D: Dim>(
    cx: &Cx,
    raw: &Raw,
    params: &SimParams<D>,
    p: &Particles<D>,
    ranges: &dyn Fn(usize) -> (String, Range<usize>),
    tolerance: &dyn Fn(usize) -> f64,
) -> R<()> {
    let mut grid = CellGrid::<D>::new(
        params.box_min,
        params.box_max,
        (2.0 * p.max_radius()).max(1e-300),
    )
    .or_else(|_| {
        CellGrid::<D>::new(
            params.box_min,
            params.box_max,
            (params.box_max - params.box_min).length(),
        )
    })
    .map_err(|e| cx.err(raw.box_.span(), "box", e.to_string()))?;
    let mut pairs = Vec::new();
    grid.pairs(p, 0.0, &mut pairs);
    for &[a, b] in &pairs {
        let (i, j) = (a as usize, b as usize);
        let d = (p.pos[j] - p.pos[i]).length();
        let ov = p.radius[i] + p.radius[j] - d;
        if ov > tolerance(i).max(tolerance(j)) * p.radius[i].min(p.radius[j]) {
            let (field, span) = ranges(i);
            return Err(cx.err(
                span,
                &field,
                format!(
                    "initial particles overlap: id {} at {:?} and id {} at {:?} overlap by {ov:.3e} m",
                    p.id[i],
                    p.pos[i].to_array3(),
                    p.id[j],
                    p.pos[j].to_array3()
                ),
            ));
        }
    }
    for i in 0..p.len() {
        if p.frozen[i] {
            continue;
        }
        for (k, w) in params.walls.iter().enumerate() {
            let s = w.distance(p.pos[i]);
            if s < p.radius[i] * (1.0 - tolerance(i)) {
                let (field, span) = ranges(i);
                return Err(cx.err(
                    span,
                    &field,
                    format!("particle id {} at {:?} overlaps analytic wall {k} (distance {s:.3e} m < radius)", p.id[i], p.pos[i].to_array3()),
                ));
            }
        }
    }
    Ok(())
}

/// The rigid motion of a source's frozen particles (`velocity`,
/// `amplitude`, `frequency`, `angular_velocity`, `axis_point`:
/// [`crate::rigid::RigidMotion`]), or `None` when they do not move. The
/// axis goes through `axis_point` (default: the frozen particles'
/// centroid), along the angular velocity (3D; z in 2D).
pub(super) fn rigid_motion<D: Dim>(
    cx: &Cx,
    s: &S<RawSource>,
    field: &str,
    made: &[ParticleInit<D::Vector>],
) -> R<Option<crate::rigid::RigidMotion<D::Vector>>> {
    let r = s.get_ref();
    let f = |name: &str| format!("{field}.{name}");
    let frozen: Vec<D::Vector> = made.iter().filter(|p| p.frozen).map(|p| p.pos).collect();
    if frozen.is_empty() {
        for (v, name) in [
            (r.amplitude.as_ref().map(|v| v.span()), "amplitude"),
            (r.frequency.as_ref().map(|v| v.span()), "frequency"),
            (r.axis_point.as_ref().map(|v| v.span()), "axis_point"),
        ] {
            if let Some(span) = v {
                return Err(cx.err(
                    span,
                    &f(name),
                    "moves a rigid body of frozen particles: set `frozen = true` (mobile particles move by their forces)",
                ));
            }
        }
        return Ok(None);
    }
    let u = match &r.velocity {
        Some(v) => cx.vector::<D::Vector>(v, &f("velocity"))?,
        None => D::Vector::ZERO,
    };
    let a = match &r.amplitude {
        Some(v) => cx.vector::<D::Vector>(v, &f("amplitude"))?,
        None => D::Vector::ZERO,
    };
    let freq = match &r.frequency {
        Some(x) => cx.positive(x, &f("frequency"))?,
        None if r.amplitude.is_some() => {
            return Err(cx.err(
                r.amplitude.as_ref().map_or(s.span(), |a| a.span()),
                &f("frequency"),
                "an oscillating body (amplitude) needs a frequency in Hz",
            ));
        }
        None => 0.0,
    };
    if let (Some(x), None) = (&r.frequency, &r.amplitude) {
        return Err(cx.err(
            x.span(),
            &f("amplitude"),
            "an oscillating body (frequency) needs an amplitude [m, ...]",
        ));
    }
    if !(a * (2.0 * std::f64::consts::PI * freq)).is_finite() {
        return Err(cx.err(
            r.frequency.as_ref().map_or(s.span(), |x| x.span()),
            &f("frequency"),
            "amplitude times frequency overflows",
        ));
    }
    let w = match &r.angular_velocity {
        Some(v) => {
            let want = if D::DIM == 2 { 1 } else { 3 };
            let x = v.get_ref();
            if x.len() != want || x.iter().any(|c| !c.is_finite()) {
                return Err(cx.err(
                    v.span(),
                    &f("angular_velocity"),
                    format!(
                        "needs {want} finite component(s) in a {}D scenario (rad/s)",
                        D::DIM
                    ),
                ));
            }
            let mut w3 = [0.0; 3];
            if D::DIM == 2 {
                w3[2] = x[0];
            } else {
                w3.copy_from_slice(x);
            }
            w3
        }
        None => [0.0; 3],
    };
    let (rate, axis) = if D::DIM == 2 {
        (w[2], D::Vector::ZERO)
    } else {
        let l = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        if l > 0.0 {
            let mut axis = D::Vector::ZERO;
            for (k, c) in w.iter().enumerate() {
                axis.set(k, c / l);
            }
            (l, axis)
        } else {
            (0.0, D::Vector::ZERO)
        }
    };
    if !rate.is_finite() {
        return Err(cx.err(s.span(), &f("angular_velocity"), "its magnitude overflows"));
    }
    let centre = match &r.axis_point {
        Some(v) if rate == 0.0 => {
            return Err(cx.err(
                v.span(),
                &f("axis_point"),
                "a point of the rotation axis, for a body with an angular_velocity",
            ));
        }
        Some(v) => cx.vector::<D::Vector>(v, &f("axis_point"))?,
        None => {
            let sum = frozen.iter().fold(D::Vector::ZERO, |acc, &x| acc + x);
            sum * (1.0 / frozen.len() as f64)
        }
    };
    let m = crate::rigid::RigidMotion {
        centre,
        axis,
        rate,
        velocity: u,
        amplitude: a,
        frequency: freq,
        reach: crate::rigid::reach(frozen.iter().copied(), centre, axis),
    };
    if let Err(why) = m.check() {
        return Err(cx.err(s.span(), field, why));
    }
    Ok(m.is_moving().then_some(m))
}
