//! The radii of a random source follow the requested distribution, however
//! dense the fill: the sizes are drawn first and then placed, so rejected
//! placements cannot favour small grains (they did: 2000 spheres at 8 %
//! packing gave 571/526/477/426 per quarter of the range). Kolmogorov–
//! Smirnov against the closed-form CDF for the continuous kinds, χ² for
//! the discrete one.

use std::path::Path;

use areia::scenario::{AnyScenario, load_str};

/// The radii of a 2D random fill of `n` grains in a `side`² region with the
/// given size lines.
fn radii(n: usize, side: f64, sizes: &str) -> Vec<f64> {
    let text = format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [{side}, {side}]
[time]
dt = 1e-6
steps = 1
[contact.particle]
law = "linear"
k_r = 1e5
[[particles]]
source = "random"
region_min = [0.0, 0.0]
region_max = [{side}, {side}]
count = {n}
density = 2500.0
mass_model = "sphere"
seed = 11
{sizes}
"#
    );
    let AnyScenario::D2(s) = load_str(&text, "sizes.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    s.particles.radius.clone()
}

/// Φ, the standard normal CDF (erf by Abramowitz & Stegun 7.1.26, error
/// below 1.5e-7: far under the KS bound).
fn phi(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.3275911 * x);
    let poly = t
        * (0.254829592
            + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
    let erf = 1.0 - poly * (-x * x).exp();
    0.5 * (1.0 + if z < 0.0 { -erf } else { erf })
}

/// The KS statistic sup |F_n − F|.
fn ks(mut r: Vec<f64>, cdf: impl Fn(f64) -> f64) -> f64 {
    r.sort_by(f64::total_cmp);
    let n = r.len() as f64;
    let mut d: f64 = 0.0;
    for (i, x) in r.iter().enumerate() {
        let f = cdf(*x);
        d = d
            .max((f - i as f64 / n).abs())
            .max(((i + 1) as f64 / n - f).abs());
    }
    d
}

const N: usize = 20_000;

/// KS bound at α = 0.001: 1.95/√n (0.0138 at n = 20 000).
fn ks_bound(n: usize) -> f64 {
    1.95 / (n as f64).sqrt()
}

#[test]
fn uniform_by_number_even_when_dense() {
    let (a, b) = (1e-3, 2e-3);
    // 35 % packing: where redrawing after each rejection skewed the sizes
    let r = radii(N, 0.647, "radius_range = [1e-3, 2e-3]");
    let d = ks(r.clone(), |x| (x - a) / (b - a));
    println!("uniform: KS D = {d:.4} (bound {:.4})", ks_bound(N));
    assert!(d < ks_bound(N), "{d}");
    // the quarters of the range hold a quarter each (±4 sigma)
    let mut q = [0usize; 4];
    for x in &r {
        q[(((x - a) / (b - a)) * 4.0).min(3.0) as usize] += 1;
    }
    let (e, sd) = (N as f64 / 4.0, (N as f64 * 0.25 * 0.75).sqrt());
    for c in q {
        assert!((c as f64 - e).abs() < 4.0 * sd, "{q:?}");
    }
}

#[test]
fn uniform_by_mass() {
    // spheres of one density: number pdf ∝ r⁻³
    let (a, b): (f64, f64) = (1e-3, 2e-3);
    let r = radii(
        N,
        1.0,
        "size_distribution = \"uniform-mass\"\nradius_range = [1e-3, 2e-3]",
    );
    let d = ks(r.clone(), |x| {
        (a.powi(-2) - x.powi(-2)) / (a.powi(-2) - b.powi(-2))
    });
    println!("uniform-mass: KS D = {d:.4}");
    assert!(d < ks_bound(N), "{d}");
    // the mass is spread evenly: each half of the range holds half of it
    let m = |x: f64| x.powi(3);
    let (lo, hi): (f64, f64) = r.iter().fold((0.0, 0.0), |(l, h), &x| {
        if x < 1.5e-3 {
            (l + m(x), h)
        } else {
            (l, h + m(x))
        }
    });
    println!("uniform-mass: mass in the lower half {:.4}", lo / (lo + hi));
    assert!((lo / (lo + hi) - 0.5).abs() < 0.02);
}

#[test]
fn normal_truncated_at_three_sigma() {
    let (mu, sd) = (1.5e-3, 2e-4);
    let r = radii(
        N,
        1.0,
        "size_distribution = \"normal\"\nradius_mean = 1.5e-3\nradius_std = 2e-4",
    );
    assert!(r.iter().all(|x| (x - mu).abs() <= 3.0 * sd));
    let (pa, pb) = (phi(-3.0), phi(3.0));
    let d = ks(r, |x| (phi((x - mu) / sd) - pa) / (pb - pa));
    println!("normal: KS D = {d:.4}");
    assert!(d < ks_bound(N), "{d}");
}

#[test]
fn lognormal_in_a_range() {
    let (med, s) = (1.5e-3f64, 0.25);
    let r = radii(
        N,
        1.0,
        "size_distribution = \"lognormal\"\nradius_median = 1.5e-3\nradius_sigma = 0.25\nradius_range = [1e-3, 2.5e-3]",
    );
    let z = |x: f64| (x / med).ln() / s;
    let (pa, pb) = (phi(z(1e-3)), phi(z(2.5e-3)));
    let d = ks(r, |x| (phi(z(x)) - pa) / (pb - pa));
    println!("lognormal: KS D = {d:.4}");
    assert!(d < ks_bound(N), "{d}");
}

/// χ² of the counts of each listed radius against the expected numbers
/// (2 degrees of freedom: 13.8 at α = 0.001).
fn chi2(r: &[f64], radii: &[f64], p: &[f64]) -> f64 {
    let n = r.len() as f64;
    radii
        .iter()
        .zip(p)
        .map(|(x, p)| {
            let c = r.iter().filter(|y| *y == x).count() as f64;
            (c - n * p).powi(2) / (n * p)
        })
        .sum()
}

#[test]
fn discrete_by_number_and_by_mass() {
    let radii_mm = [1e-3, 1.5e-3, 2e-3];
    let r = radii(
        N,
        1.0,
        "size_distribution = \"discrete\"\nradii = [1e-3, 1.5e-3, 2e-3]\nfractions = [5, 3, 2]",
    );
    assert!(r.iter().all(|x| radii_mm.contains(x)));
    let c = chi2(&r, &radii_mm, &[0.5, 0.3, 0.2]);
    println!("discrete by number: chi2 = {c:.2}");
    assert!(c < 13.8, "{c}");
    // by mass: number fractions ∝ f / r³
    let r = radii(
        N,
        1.0,
        "size_distribution = \"discrete\"\nradii = [1e-3, 1.5e-3, 2e-3]\nfractions = [0.2, 0.3, 0.5]\nfractions_by = \"mass\"",
    );
    let w: Vec<f64> = [0.2, 0.3, 0.5]
        .iter()
        .zip(radii_mm)
        .map(|(f, x)| f / x.powi(3))
        .collect();
    let t: f64 = w.iter().sum();
    let p: Vec<f64> = w.iter().map(|x| x / t).collect();
    let c = chi2(&r, &radii_mm, &p);
    println!("discrete by mass: chi2 = {c:.2}");
    assert!(c < 13.8, "{c}");
}
