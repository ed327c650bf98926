//! A steady chute flow (Silbert et al. 2001): the shipped
//! `scenarios/chute_3d.toml`, 1000 frictional spheres flowing 10 d deep
//! down a rough base tilted by θ = 24°, periodic in x and y. In a steady,
//! uniform flow the weight of the grains above any plane parallel to the
//! base is carried by the traction across it, so that at every depth
//! σ_xz / σ_zz = tan θ (stress positive in compression, contact plus
//! kinetic parts). This is measured the way a user does it: the run writes
//! `stress.csv` (1 d slabs every 0.2 time units), `areia average` gives
//! the window's mean profile, and the ratio is taken over the bulk slabs.

use std::path::Path;

use areia::average::average_dir;
use areia::run::run_with;
use areia::scenario::{AnyScenario, load_str};

const CHUTE: &str = include_str!("../../../scenarios/chute_3d.toml");

/// The window's mean profile from `stress_mean.csv`: per slab (centre,
/// solid fraction, σ_xz, σ_zz) with σ = contact + kinetic.
fn profile(dir: &Path, from: f64, to: f64) -> Vec<(f64, f64, f64, f64)> {
    average_dir(dir, Some(from), Some(to)).unwrap();
    let text = std::fs::read_to_string(dir.join("stress_mean.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (lo, hi, phi) = (col("lo"), col("hi"), col("solid_fraction"));
    let (cxz, kxz, czz, kzz) = (col("cxz"), col("kxz"), col("czz"), col("kzz"));
    lines
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (
                (c[lo] + c[hi]) / 2.0,
                c[phi],
                c[cxz] + c[kxz],
                c[czz] + c[kzz],
            )
        })
        .collect()
}

/// Σ σ_xz / Σ σ_zz over the slabs whose centres lie in `bulk`, with the
/// sign that makes it tan θ (the grains above a plane push it downhill,
/// along +x: the traction on the material below is −σ·n with n = +z).
fn ratio(p: &[(f64, f64, f64, f64)], bulk: (f64, f64)) -> f64 {
    let (mut xz, mut zz) = (0.0, 0.0);
    for &(z, _, sxz, szz) in p {
        if z > bulk.0 && z < bulk.1 {
            xz += sxz;
            zz += szz;
        }
    }
    -xz / zz
}

/// The mean downhill velocity of the mobile grains at the row nearest `t`,
/// from `stress.csv` (each slab's mean velocity weighted by its grains; all
/// grains weigh the same).
fn mean_vx(rows: &[(f64, usize, f64)], t: f64) -> f64 {
    let near = rows
        .iter()
        .map(|r| r.0)
        .min_by(|a, b| (a - t).abs().total_cmp(&(b - t).abs()))
        .unwrap();
    let (mut p, mut n) = (0.0, 0);
    for &(time, count, vx) in rows.iter().filter(|r| r.0 == near) {
        debug_assert_eq!(time, near);
        p += count as f64 * vx;
        n += count;
    }
    p / n as f64
}

/// Over t = 20 .. 200 (after the lattice has melted and the flow has
/// settled to its speed) the bulk ratio is tan θ within three standard
/// errors, the error from ten batches of the window. The flow breathes:
/// its mean speed drifts up and down over tens of time units, and a plane
/// then carries the weight above it less the material's acceleration, so
/// the ratio is also given with the layer's mean acceleration over each
/// batch put back, R + ā/(g cos θ), which removes most of the scatter.
/// Measured: R = tan θ (1 − 5.6e-4), standard error 5.7e-3; with the
/// acceleration tan θ (1 − 2.1e-3), standard error 2.5e-3. The kinetic
/// energy of the two halves of the window agrees within 1.4 %; each bulk
/// slab's σ_zz is the weight above it within 1.3 % (solid fractions by
/// centres).
#[test]
fn a_steady_chute_carries_tan_theta_of_its_normal_stress_as_shear() {
    let dir = std::env::temp_dir().join(format!("areia-chute-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let AnyScenario::D3(setup) = load_str(CHUTE, "chute_3d.toml", Path::new(".")).unwrap() else {
        panic!("3D expected")
    };
    let mut kinetic = Vec::new();
    let summary = run_with(setup, None, Some(&dir), None, |s, _| {
        kinetic.push((s.time, s.energies.kinetic))
    })
    .unwrap();
    assert_eq!(summary.escaped, 0);
    let theta = 24f64.to_radians();
    let (t0, t1) = (20.0, 200.0);

    // steady: the two halves of the window carry the same kinetic energy
    let mean_ke = |a: f64, b: f64| {
        let k: Vec<f64> = kinetic
            .iter()
            .filter(|(t, _)| *t >= a && *t <= b)
            .map(|r| r.1)
            .collect();
        k.iter().sum::<f64>() / k.len() as f64
    };
    let (k1, k2) = (mean_ke(t0, 110.0), mean_ke(110.0, t1));
    let drift = (k2 - k1).abs() / k1;
    println!("kinetic energy {k1:.2} then {k2:.2} (drift {drift:.2e})");
    assert!(drift < 0.05, "not steady: {k1} then {k2}");

    // the bulk: 1.5 d above the base's top (z = 1.8) to 2 d below the
    // surface, the last slab more than 40 % solid
    let whole = profile(&dir, t0, t1);
    let surface = whole
        .iter()
        .filter(|s| s.1 > 0.4)
        .map(|s| s.0 + 0.5)
        .fold(0.0, f64::max);
    assert!((10.5..12.5).contains(&surface), "surface at {surface}");
    let bulk = (1.8 + 1.5, surface - 2.0);
    // a plane of the bulk carries the weight of the layer above it
    let weight = |z: f64| {
        whole
            .iter()
            .filter(|s| s.0 > z)
            .map(|s| s.1 * theta.cos())
            .sum::<f64>()
    };
    let mut worst_w: f64 = 0.0;
    for s in whole.iter().filter(|s| s.0 > bulk.0 && s.0 < bulk.1) {
        // density 1: σ_zz(z) ≈ g cos θ ∫_z φ dz', the slabs 1 thick
        let w = weight(s.0) + 0.5 * s.1 * theta.cos();
        worst_w = worst_w.max((s.3 - w).abs() / w);
    }
    println!("sigma_zz = the weight above within {worst_w:.2e}");
    assert!(
        worst_w < 0.025,
        "sigma_zz off the weight above by {worst_w:.2e}"
    );

    let rows: Vec<(f64, usize, f64)> = std::fs::read_to_string(dir.join("stress.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (
                c[1].parse().unwrap(),
                c[5].parse().unwrap(),
                c[7].parse().unwrap(),
            )
        })
        .collect();
    let accel = |a: f64, b: f64| (mean_vx(&rows, b) - mean_vx(&rows, a)) / (b - a);
    let g_cos = theta.cos();
    let r = ratio(&whole, bulk);
    let r_acc = r + accel(t0, t1) / g_cos;
    let batches = 10;
    let h = (t1 - t0) / batches as f64;
    let (mut plain, mut corrected) = (Vec::new(), Vec::new());
    for b in 0..batches {
        let (a, z) = (t0 + b as f64 * h, t0 + (b + 1) as f64 * h - 1e-9);
        let rb = ratio(&profile(&dir, a, z), bulk);
        plain.push(rb);
        corrected.push(rb + accel(a, z) / g_cos);
    }
    let se = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() * (x.len() - 1)) as f64).sqrt()
    };
    let tan = theta.tan();
    let (dev, err) = (r / tan - 1.0, se(&plain) / tan);
    let (dev_a, err_a) = (r_acc / tan - 1.0, se(&corrected) / tan);
    println!(
        "bulk z {:.1}..{:.1}: sigma_xz/sigma_zz = {r:.5} (tan theta {tan:.5}, off {dev:+.2e}, standard error {err:.2e}); with the acceleration {r_acc:.5} (off {dev_a:+.2e}, standard error {err_a:.2e})",
        bulk.0, bulk.1
    );
    assert!(
        err < 0.0085 && err_a < 0.004,
        "too noisy: {err:.1e} {err_a:.1e}"
    );
    assert!(dev.abs() < 3.0 * err, "ratio off tan theta by {dev:+.2e}");
    assert!(
        dev_a.abs() < 3.0 * err_a,
        "ratio off tan theta by {dev_a:+.2e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
