//! Helpers shared by the integration tests.
#![allow(dead_code)]

use areia::prelude::*;

/// Parameters with no walls, no fields, the given laws and a cubic box of
/// side `l` centred on the origin.
pub fn params<D: Dim>(l: f64, dt: f64, law: NormalLaw) -> SimParams<D> {
    let mut p = SimParams::new(
        D::Vector::splat(-l / 2.0),
        D::Vector::splat(l / 2.0),
        dt,
        law.into(),
    );
    p.overlap_limit = 0.9;
    p
}

/// A vector along the first axis.
pub fn ex<D: Dim>(x: f64) -> D::Vector {
    let mut v = D::Vector::ZERO;
    v.set(0, x);
    v
}

/// Outcome of a measured head-on collision.
#[derive(Debug)]
pub struct Measured {
    /// contact duration (s), entry and exit interpolated linearly in the gap
    pub duration: f64,
    /// -v_out / v_in of the normal relative velocity
    pub restitution: f64,
    /// largest overlap seen (m)
    pub max_overlap: f64,
    /// largest |force| on particle 0 (N)
    pub max_force: f64,
}

/// Runs `sim` until the pair (gap measured by `gap`, > 0 when apart) has
/// touched and separated again; `vrel` gives the normal approach velocity.
pub fn measure<D: Dim>(
    sim: &mut Simulation<D>,
    gap: impl Fn(&Simulation<D>) -> f64,
    vrel: impl Fn(&Simulation<D>) -> f64,
    max_steps: u64,
) -> Measured {
    let v_in = vrel(sim);
    let dt = sim.params().dt;
    let mut prev_gap = gap(sim);
    assert!(prev_gap > 0.0, "starts apart");
    let (mut t_in, mut t_out) = (None, None);
    let mut max_overlap: f64 = 0.0;
    let mut max_force: f64 = 0.0;
    for _ in 0..max_steps {
        sim.step().expect("step");
        let g = gap(sim);
        let t = sim.time();
        max_overlap = max_overlap.max(-g);
        max_force = max_force.max(sim.particles.force[0].length());
        if t_in.is_none() && g < 0.0 {
            t_in = Some(t - dt * (-g) / (prev_gap - g));
        }
        if t_in.is_some() && g > 0.0 {
            t_out = Some(t - dt * g / (g - prev_gap));
            break;
        }
        prev_gap = g;
    }
    // after separation the pair is in free flight: the velocity is final
    sim.step().expect("step");
    Measured {
        duration: t_out.expect("separated") - t_in.expect("touched"),
        restitution: -vrel(sim) / v_in,
        max_overlap,
        max_force,
    }
}

/// Beverloo's law fitted to discharge rates: `W^(1/n)` is linear in the
/// opening `D`, `W^(1/n) = a (D − k d)` with `a = (C ρ_b √g)^(1/n)`, where
/// n is 3/2 for a 2D slot and 5/2 for a 3D orifice. From `(D, W)` points
/// (m, kg/s; kg/(s m) in 2D), the bulk density `rho_b` and the grain
/// diameter `d`: `(C, k, worst relative residual of W^(1/n))` by least
/// squares.
pub fn beverloo_fit(points: &[(f64, f64)], n: f64, rho_b: f64, d: f64) -> (f64, f64, f64) {
    let pts: Vec<(f64, f64)> = points.iter().map(|&(x, w)| (x, w.powf(1.0 / n))).collect();
    let m = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / m, sy / m);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let a = sxy / sxx;
    let b = my - a * mx;
    let c = a.powf(n) / (rho_b * 9.81f64.sqrt());
    let k = -b / (a * d);
    let resid = pts
        .iter()
        .map(|p| ((p.1 - (a * p.0 + b)) / p.1).abs())
        .fold(0.0, f64::max);
    (c, k, resid)
}

/// An ASCII STL of `tris` written as `name` in a folder of this test
/// process's own under the temporary directory; its path.
pub fn stl(name: &str, tris: &[[[f64; 3]; 3]]) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("areia-mesh-tests-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let mut s = String::from("solid t\n");
    for t in tris {
        s += "facet normal 0 0 0\nouter loop\n";
        for v in t {
            s += &format!("vertex {:e} {:e} {:e}\n", v[0], v[1], v[2]);
        }
        s += "endloop\nendfacet\n";
    }
    s += "endsolid t\n";
    let p = d.join(name);
    std::fs::write(&p, s).unwrap();
    p
}
