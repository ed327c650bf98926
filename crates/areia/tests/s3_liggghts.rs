//! S3, Hertz–Mindlin spheres (`shared/peers/liggghts/s3_hertz_bed.in`:
//! E = 5 MPa, ν = 0.45, e = 0.3, μ = 0.5, six planar walls) poured from
//! areia's own random fill of 2000 spheres (`tests/data/s3_bed_2000.toml`,
//! `convention = "liggghts"`). LIGGGHTS read that fill (`read_data`,
//! `tests/data/s3_liggghts_trace.in`) and ran the deck's models; its
//! kinetic and rotational energy trace is `tests/data/s3_liggghts_2000.txt`.
//! areia follows it to round-off through the impact on the floor and
//! until chaos separates the two, and a one-ulp perturbation of areia's
//! own initial positions separates at the same rate.

use std::path::Path;

use areia::math::D3;
use areia::scenario::{AnyScenario, load_file};
use areia::sim::Simulation;

fn bed(perturb: bool) -> Simulation<D3> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/s3_bed_2000.toml");
    let AnyScenario::D3(s) = load_file(&path).unwrap() else {
        panic!("3D")
    };
    let mut sim = s.into_simulation().unwrap();
    if perturb {
        for x in &mut sim.particles.pos {
            x.x = f64::from_bits(x.x.to_bits() + 1);
        }
        sim.refresh();
    }
    sim
}

fn liggghts() -> Vec<(u64, f64, f64)> {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/s3_liggghts_2000.txt"),
    )
    .unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<&str> = l.split_whitespace().collect();
            (
                v[0].parse().unwrap(),
                v[2].parse().unwrap(),
                v[3].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn s3_follows_liggghts_until_chaos_separates_them() {
    let reference = liggghts();
    assert_eq!(reference.len(), 41);
    let (mut a, mut b) = (bed(false), bed(true));
    assert!(a.is_granular());
    let rel = |x: f64, y: f64| {
        if y != 0.0 {
            (x - y).abs() / y.abs()
        } else {
            x.abs()
        }
    };
    let mut rows = Vec::new();
    for &(step, ke, rot) in &reference {
        if step > 0 {
            a.run(100).unwrap();
            b.run(100).unwrap();
        }
        let (ea, eb) = (a.energies(), b.energies());
        let (d_ke, d_rot) = (rel(ea.kinetic, ke), rel(ea.rotational, rot));
        let d_ulp = rel(eb.rotational, ea.rotational);
        println!(
            "step {step:5}: KE rel {d_ke:.1e}, rotational rel {d_rot:.1e}; one-ulp run (rotational) {d_ulp:.1e}"
        );
        // the fall and the first impacts on the floor (contacts from step
        // ~1100): measured at most 2.6e-16 (KE) and 5.0e-15 (rotational)
        // up to step 1500, 1.8e-15 and 2.4e-14 up to 1900 (round-off: a
        // change in the order of a contact's operations moves these
        // within a factor of a few)
        if step <= 1500 {
            assert!(
                d_ke < 2e-15 && d_rot < 5e-14,
                "step {step}: {d_ke:e} {d_rot:e}"
            );
        }
        if step <= 1900 {
            assert!(
                d_ke < 2e-14 && d_rot < 5e-13,
                "step {step}: {d_ke:e} {d_rot:e}"
            );
        }
        rows.push((step, d_rot, d_ulp));
    }
    // chaos: from step 1900 the difference to LIGGGHTS grows by orders of
    // magnitude, as a one-ulp change of areia's own state does
    let at = |s: u64| *rows.iter().find(|r| r.0 == s).unwrap();
    let (l, u) = (at(3000), at(3000));
    assert!(
        l.1 > 1e-9 && u.2 > 1e-9,
        "both separated by step 3000: {} {}",
        l.1,
        u.2
    );
    let grow_l = at(3000).1 / at(1900).1.max(1e-16);
    let grow_u = at(3000).2 / at(1900).2.max(1e-16);
    println!("growth 1900 -> 3000: against LIGGGHTS {grow_l:.1e}, one-ulp run {grow_u:.1e}");
    assert!((grow_l / grow_u).log10().abs() < 2.0, "same rate");
    assert_eq!(a.escapes().len(), 0);
}
