//! Conservation laws: momentum in a box-free, gravity-free gas of many
//! colliding particles (to round-off, with and without damping); the
//! undamped energy `total` stays bounded over the block drop; with damping
//! the ledger (kinetic + potential + elastic + dissipated) closes.

use std::path::Path;

use areia::prelude::*;
use areia::scenario::{AnyScenario, Setup, load_file, load_str};

fn gas<D: Dim>(damping: Damping) {
    // 400 polydisperse particles, random non-overlapping placement, random
    // velocities of ~1 m/s: hundreds of collisions in 2000 steps
    let text = format!(
        r#"
dimension = {d}
[box]
min = {lo}
max = {hi}
[time]
dt = 2e-5
steps = 1
[contact.particle]
law = "linear"
k_r = 1e4
[[particles]]
source = "random"
region_min = {rlo}
region_max = {rhi}
count = 400
radius_range = [0.004, 0.008]
density = 1000.0
mass_model = "sphere"
seed = 7
"#,
        d = D::DIM,
        lo = vec3(D::DIM, -1.0),
        hi = vec3(D::DIM, 1.0),
        rlo = vec3(D::DIM, 0.0),
        rhi = vec3(D::DIM, if D::DIM == 2 { 0.3 } else { 0.12 }),
    );
    let setup = match load_str(&text, "gas.toml", Path::new(".")).unwrap() {
        AnyScenario::D2(s) => any_setup::<D2, D>(s),
        AnyScenario::D3(s) => any_setup::<D3, D>(s),
    };
    let mut prm = setup.params.clone();
    let mut law = *prm.particle_law();
    law.damping = damping;
    prm.laws = areia::contact::LawTable::uniform(law.into());
    let mut parts = setup.particles.clone();
    let mut state = 0x9E3779B97F4A7C15u64;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for v in parts.vel.iter_mut() {
        for k in 0..D::DIM {
            v.set(k, 2.0 * rnd());
        }
    }
    let mut sim = Simulation::new(prm, parts).unwrap();
    let momentum = |s: &Simulation<D>| {
        let p = &s.particles;
        let mut m = D::Vector::ZERO;
        let mut scale = 0.0;
        for i in 0..p.len() {
            m += p.vel[i] * p.mass[i];
            scale += p.mass[i] * p.vel[i].length();
        }
        (m, scale)
    };
    let (p0, scale) = momentum(&sim);
    let mut collisions = 0;
    for _ in 0..2000 {
        sim.step().unwrap();
        collisions += sim.peek_sample().contacts;
    }
    let (p1, _) = momentum(&sim);
    let err = (p1 - p0).length() / scale;
    println!(
        "{} {damping:?}: {collisions} contact-steps, |dP|/sum m|v| = {err:.2e}",
        D::NAME
    );
    assert!(collisions > 1000, "the gas must collide ({collisions})");
    assert_eq!(sim.escapes().len(), 0);
    assert!(err < 1e-14, "momentum drift {err:e}");
}

fn vec3(d: usize, x: f64) -> String {
    if d == 2 {
        format!("[{x}, {x}]")
    } else {
        format!("[{x}, {x}, {x}]")
    }
}

/// Reinterprets a setup of dimension `A` as dimension `B` (they are equal).
fn any_setup<A: Dim, B: Dim>(s: Setup<A>) -> Setup<B> {
    assert_eq!(A::DIM, B::DIM);
    let b: Box<dyn std::any::Any> = Box::new(s);
    *b.downcast::<Setup<B>>().expect("same dimension")
}

#[test]
fn momentum_gas_2d() {
    gas::<D2>(Damping::None);
    gas::<D2>(Damping::Ratio(0.3));
}

#[test]
fn momentum_gas_3d() {
    gas::<D3>(Damping::None);
    gas::<D3>(Damping::Ratio(0.3));
}

fn scenario(name: &str) -> AnyScenario {
    load_file(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(name),
    )
    .unwrap()
}

/// Runs `setup` and returns (max |total − total₀|, peak kinetic, final dissipated,
/// drift: the mean of `total` over the last third of the run minus its mean
/// over the middle third, both after the impact: a secular trend shows
/// there, while the bounded shadow-energy offset of velocity Verlet, which
/// depends on how many contacts are active, does not).
fn ledger<D: Dim>(mut setup: Setup<D>, dt: Option<f64>) -> (f64, f64, f64, f64) {
    if let Some(dt) = dt {
        let t = setup.params.dt * setup.steps as f64;
        setup.params.dt = dt;
        setup.steps = (t / dt).round() as u64;
    }
    let mut sim = setup.simulation().unwrap();
    let e0 = sim.energies().total();
    let (mut dev, mut peak) = (0.0f64, 0.0f64);
    let mut totals = Vec::new();
    for _ in 0..setup.steps {
        sim.step().unwrap();
        let e = sim.energies();
        dev = dev.max((e.total() - e0).abs());
        peak = peak.max(e.kinetic);
        totals.push(e.total());
    }
    let third = totals.len() / 3;
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    let drift = mean(&totals[2 * third..]) - mean(&totals[third..2 * third]);
    (dev, peak, sim.energies().dissipated, drift)
}

/// Undamped velocity Verlet on the report's block drop (analytic walls,
/// 30 000 steps, every step checked): `total` stays within 5e-4 of the peak
/// kinetic energy and does not drift (explicit Euler, for comparison, gains
/// 128 % of it over the same run: docs/verification.md).
#[test]
fn undamped_block_drop_energy_bounded() {
    let AnyScenario::D2(s) = scenario("block_drop_analytic.toml") else {
        panic!()
    };
    let (dev, peak, dissipated, drift) = ledger(s, None);
    println!(
        "block drop: max |dE| / peak KE = {:.3e}, drift / peak KE = {:.3e}",
        dev / peak,
        drift / peak
    );
    assert_eq!(dissipated, 0.0);
    assert!(
        dev / peak < 5e-4,
        "energy excursion {:.3e} of peak KE",
        dev / peak
    );
    assert!(
        drift.abs() / peak < 1e-4,
        "energy drift {:.3e} of peak KE",
        drift / peak
    );
}

/// The same with frozen-particle walls (16 000 wall particles).
#[test]
fn undamped_block_drop_frozen_walls_energy_bounded() {
    let AnyScenario::D2(s) = scenario("block_drop.toml") else {
        panic!()
    };
    let (dev, peak, _, drift) = ledger(s, None);
    println!(
        "block drop, particle walls: max |dE| / peak KE = {:.3e}, drift {:.3e}",
        dev / peak,
        drift / peak
    );
    assert!(dev / peak < 5e-4);
    assert!(drift.abs() / peak < 1e-4);
}

/// Damped S1 (restitution 0.52 disc-disc, 0.39 disc-wall) at the
/// recommended time step t_c/50 = 5e-6 s: the ledger closes within 1e-3 of
/// the energy dissipated. (At the deck's dt = 1e-5 s = t_c/26 the error is
/// 1.7e-3, ∝ (Δt/t_c)².)
#[test]
fn damped_ledger_closes() {
    let AnyScenario::D2(s) = scenario("s1_block2d.toml") else {
        panic!()
    };
    let (dev, _, dissipated, _) = ledger(s, Some(5e-6));
    println!(
        "S1 at dt = 5e-6: max |dE| = {dev:.3e} J, dissipated {dissipated:.3e} J, ratio {:.3e}",
        dev / dissipated
    );
    assert!(dissipated > 0.05, "most of the impact energy is dissipated");
    assert!(
        dev / dissipated < 1e-3,
        "ledger error {:.3e}",
        dev / dissipated
    );
}

/// Damped 3D Hertz block drop (shipped scenario): ledger closes too.
#[test]
fn damped_ledger_closes_3d_hertz() {
    let AnyScenario::D3(s) = scenario("block_drop_3d.toml") else {
        panic!()
    };
    let (dev, _, dissipated, _) = ledger(s, None);
    println!(
        "3D Hertz: max |dE| = {dev:.3e} J, dissipated {dissipated:.3e} J, ratio {:.3e}",
        dev / dissipated
    );
    assert!(dev / dissipated < 1e-3);
}
