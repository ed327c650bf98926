//! Scenario particle sources and derived parameters: lattices touch,
//! random fills are seeded and overlap-free, CSV files round-trip, mass
//! models give the documented masses, moduli the documented E*.

use std::path::Path;

use areia::contact::{Damping, Stiffness};
use areia::prelude::*;
use areia::scenario::{AnyScenario, Setup, load_str};

const HEAD2: &str = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [1.0, 1.0]
[time]
dt = 1e-5
steps = 10
[contact.particle]
law = "linear"
k_r = 1e5
"#;

fn d2(extra: &str) -> Setup<D2> {
    match load_str(
        &format!("{HEAD2}{extra}"),
        "test.toml",
        Path::new(env!("CARGO_MANIFEST_DIR")),
    ) {
        Ok(AnyScenario::D2(s)) => s,
        Ok(_) => panic!("2D"),
        Err(e) => panic!("{e}"),
    }
}

fn min_distance<D: Dim>(p: &Particles<D>) -> f64 {
    let mut m = f64::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            m = m.min((p.pos[j] - p.pos[i]).length());
        }
    }
    m
}

#[test]
fn hexagonal_lattice_touches_with_six_neighbours() {
    let s = d2(r#"
[[particles]]
source = "lattice"
lattice = "hexagonal"
origin = [0.1, 0.1]
counts = [10, 10]
radius = 0.01
mass = 1e-3
"#);
    let p = &s.particles;
    assert_eq!(p.len(), 100);
    assert!((min_distance(p) - 0.02).abs() < 1e-12);
    // an interior particle has six touching neighbours
    let c = 5 * 10 + 5;
    let touching = (0..p.len())
        .filter(|&j| j != c && ((p.pos[j] - p.pos[c]).length() - 0.02).abs() < 1e-12)
        .count();
    assert_eq!(touching, 6);
}

#[test]
fn mass_models() {
    let s = d2(r#"
[[particles]]
source = "list"
radius = 0.01
density = 100.0
mass_model = "disc"
particles = [{ pos = [0.5, 0.5] }]
[[particles]]
source = "list"
radius = 0.01
density = 2500.0
mass_model = "sphere"
particles = [{ pos = [0.2, 0.5], vel = [1.0, 2.0] }, { pos = [0.8, 0.5], radius = 0.02, mass = 3.0 }]
"#);
    let pi = std::f64::consts::PI;
    assert!((s.particles.mass[0] - 100.0 * pi * 1e-4).abs() < 1e-15);
    assert!((s.particles.mass[1] - 2500.0 * 4.0 / 3.0 * pi * 1e-6).abs() < 1e-15);
    assert_eq!(s.particles.mass[2], 3.0);
    assert_eq!(s.particles.radius[2], 0.02);
    assert_eq!(s.particles.vel[1], glam::DVec2::new(1.0, 2.0));
}

#[test]
fn random_fill_is_seeded_polydisperse_and_overlap_free() {
    let src = |seed: u64| {
        d2(&format!(
            r#"
[[particles]]
source = "random"
region_min = [0.0, 0.0]
region_max = [0.5, 0.5]
count = 300
radius_range = [0.005, 0.012]
mass = 1e-3
seed = {seed}
"#
        ))
    };
    let (a, b, c) = (src(1), src(1), src(2));
    assert_eq!(a.particles.pos, b.particles.pos, "same seed, same packing");
    assert_ne!(a.particles.pos, c.particles.pos);
    let p = &a.particles;
    assert_eq!(p.len(), 300);
    for i in 0..p.len() {
        assert!(p.radius[i] >= 0.005 && p.radius[i] <= 0.012);
        assert!(p.pos[i].x >= p.radius[i] && p.pos[i].x <= 0.5 - p.radius[i]);
        for j in i + 1..p.len() {
            assert!((p.pos[j] - p.pos[i]).length() >= p.radius[i] + p.radius[j]);
        }
    }
    let spread =
        p.radius.iter().cloned().fold(0.0, f64::max) - p.radius.iter().cloned().fold(1.0, f64::min);
    assert!(spread > 0.006, "polydisperse");
}

#[test]
fn csv_source_reads_columns_by_name() {
    let dir = std::env::temp_dir().join(format!("areia-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("p.csv"),
        "# a packing\nx,y,vx,vy,radius,mass\n0.1,0.2,1.5,-2,0.01,0.004\n0.5,0.5,0,0,0.02,0.5\n",
    )
    .unwrap();
    let text = format!("{HEAD2}\n[[particles]]\nsource = \"csv\"\nfile = \"p.csv\"\n");
    let AnyScenario::D2(s) = load_str(&text, "t.toml", &dir).unwrap() else {
        panic!()
    };
    let p = &s.particles;
    assert_eq!(p.len(), 2);
    assert_eq!(p.pos[0], glam::DVec2::new(0.1, 0.2));
    assert_eq!(p.vel[0], glam::DVec2::new(1.5, -2.0));
    assert_eq!((p.radius[1], p.mass[1]), (0.02, 0.5));
    // a bad number names the CSV line and column
    std::fs::write(
        dir.join("bad.csv"),
        "x,y,radius,mass\n0.1,0.2,0.01,1\n0.3,abc,0.01,1\n",
    )
    .unwrap();
    let text = format!("{HEAD2}\n[[particles]]\nsource = \"csv\"\nfile = \"bad.csv\"\n");
    let err = load_str(&text, "t.toml", &dir).err().expect("refused");
    assert!(err.message.contains("bad.csv:3: column `y`"), "{err}");
}

#[test]
fn cubic_lattice_3d_and_hertz_moduli() {
    let text = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
[time]
dt = 1e-6
steps = 10
[contact.particle]
law = "hertz"
youngs_modulus = 1e7
poisson_ratio = 0.25
k_v = 0.1
[[particles]]
source = "lattice"
lattice = "cubic"
origin = [0.01, 0.01, 0.01]
counts = [3, 4, 5]
radius = 0.005
density = 1000.0
"#;
    let AnyScenario::D3(s) = load_str(text, "t.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    assert_eq!(s.particles.len(), 60);
    assert!((min_distance(&s.particles) - 0.01).abs() < 1e-12);
    let nu2 = 1.0 - 0.25 * 0.25;
    assert_eq!(
        s.params.particle_law().stiffness,
        Stiffness::Hertz {
            e_star: 1e7 / (2.0 * nu2)
        }
    );
    assert_eq!(
        s.params.wall_law().stiffness,
        Stiffness::Hertz { e_star: 1e7 / nu2 }
    );
    assert_eq!(s.params.particle_law().damping, Damping::Viscous(0.1));
    assert_eq!(s.params.particle_law().beta, 1.5);
}

#[test]
fn particle_walls_and_warnings() {
    let text = HEAD2
        .replace(
            "steps = 10",
            "steps = 10\nintegrator = \"central-difference\"",
        )
        .replace("k_r = 1e5", "k_r = 1e5\ngamma_n = 10.0")
        + r#"
[[walls]]
kind = "particles"
count = 101
sides = ["y_min", "x_max"]
[[particles]]
source = "list"
radius = 0.01
mass = 1e-3
particles = [{ pos = [0.5, 0.5] }]
"#;
    let AnyScenario::D2(s) = load_str(&text, "t.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    assert_eq!(s.particles.len(), 1 + 2 * 101);
    assert_eq!(s.particles.mobile_count(), 1);
    let frozen_r: Vec<f64> = (0..s.particles.len())
        .filter(|&i| s.particles.frozen[i])
        .map(|i| s.particles.radius[i])
        .collect();
    assert!(
        frozen_r.iter().all(|&r| (r - 0.005).abs() < 1e-15),
        "radius = spacing / 2"
    );
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("central-difference integrator is unstable with damping")),
        "{:?}",
        s.warnings
    );
}

/// A list scenario too large for the TOML reader (about 64 bytes of memory
/// per byte of TOML) is refused before it is read, with the file's name and
/// the way out (a CSV source); a smaller one is read.
#[test]
fn a_huge_list_scenario_is_refused_before_it_is_read() {
    let dir = std::env::temp_dir().join(format!("areia-biglist-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let head = "dimension = 2\n[box]\nmin = [0.0, 0.0]\nmax = [1000.0, 200.0]\n[time]\ndt = 1e-5\nsteps = 10\n[contact.particle]\nlaw = \"linear\"\nk_r = 1e5\n[[particles]]\nsource = \"list\"\nradius = 0.4\ndensity = 2500.0\nmass_model = \"sphere\"\nparticles = [\n";
    let list = |n: usize| {
        let mut t = String::from(head);
        for k in 0..n {
            let (i, j) = (k % 1000, k / 1000);
            t.push_str(&format!(
                "  {{ pos = [{:.6}, {:.6}] }},\n",
                0.5 + i as f64,
                0.5 + j as f64
            ));
        }
        t.push_str("]\n");
        t
    };
    let big = dir.join("big.toml");
    std::fs::write(&big, list(160_000)).unwrap();
    assert!(std::fs::metadata(&big).unwrap().len() > areia::scenario::MAX_SCENARIO_BYTES);
    let t0 = std::time::Instant::now();
    let e = areia::scenario::load_file(&big).err().expect("refused");
    let msg = e.to_string();
    println!("{msg} ({:?})", t0.elapsed());
    assert!(msg.contains("big.toml") && msg.contains("CSV"), "{msg}");
    assert!(t0.elapsed().as_secs_f64() < 0.5, "refused before reading");
    let small = dir.join("small.toml");
    std::fs::write(&small, list(20_000)).unwrap();
    let AnyScenario::D2(s) = areia::scenario::load_file(&small).unwrap() else {
        panic!()
    };
    assert_eq!(s.particles.len(), 20_000);
    let _ = std::fs::remove_dir_all(&dir);
}
