//! Measured convergence order of the integrators on a DEM contact, and the
//! central difference's parasitic growth with damping. A particle rests on
//! an analytic floor under gravity, started at 1.5 × its static overlap so
//! that it oscillates without ever leaving the contact: the exact motion is a
//! (damped) harmonic oscillation about the static overlap ξ_eq = m g / k.

mod common;
use areia::prelude::*;
use common::*;

const K: f64 = 1e3;
const M: f64 = 1e-3;
const G: f64 = 9.81;
const R: f64 = 0.01;

fn floor_sim<D: Dim>(scheme: Integrator, zeta: f64, dt: f64) -> Simulation<D> {
    let law = NormalLaw::linear(K, Damping::Ratio(zeta));
    let mut prm = params::<D>(1.0, dt, law);
    prm.integrator = scheme;
    let mut up = D::Vector::ZERO;
    up.set(1, 1.0);
    prm.fields.gravity = up * -G;
    prm.walls = vec![Wall::new(D::Vector::ZERO, up).unwrap()];
    let xi_eq = M * G / K;
    let mut p = Particles::<D>::new();
    p.push(ParticleInit::new(up * (R - 1.5 * xi_eq), R, M));
    Simulation::new(prm, p).unwrap()
}

/// Exact overlap at time t: ξ = ξ_eq + A e^{−ζω t}(cos ω_d t + ζω/ω_d sin ω_d t).
fn exact_overlap(zeta: f64, t: f64) -> f64 {
    let xi_eq = M * G / K;
    let w = (K / M).sqrt();
    let wd = w * (1.0 - zeta * zeta).sqrt();
    xi_eq + 0.5 * xi_eq * (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin())
}

/// Exact overlap rate: ξ̇ = −A (ω²/ω_d) e^{−ζω t} sin ω_d t.
fn exact_rate(zeta: f64, t: f64) -> f64 {
    let xi_eq = M * G / K;
    let w = (K / M).sqrt();
    let wd = w * (1.0 - zeta * zeta).sqrt();
    -0.5 * xi_eq * w * w / wd * (-zeta * w * t).exp() * (wd * t).sin()
}

/// Phase-space error √(Δξ² + (Δξ̇/ω)²) at `t_end`: sees both amplitude and
/// phase errors whatever the phase at which it is taken.
fn error<D: Dim>(scheme: Integrator, zeta: f64, dt: f64, t_end: f64) -> f64 {
    let mut sim = floor_sim::<D>(scheme, zeta, dt);
    let n = (t_end / dt).round() as u64;
    sim.run(n).unwrap();
    let t = sim.time();
    let xi = R - sim.particles.pos[0].get(1);
    let rate = -sim.particles.vel[0].get(1);
    let w = (K / M).sqrt();
    ((xi - exact_overlap(zeta, t)).powi(2) + ((rate - exact_rate(zeta, t)) / w).powi(2)).sqrt()
}

/// Order from the errors after 5 periods with `n` and `2n` steps per period.
fn order<D: Dim>(scheme: Integrator, zeta: f64, n: f64) -> f64 {
    let period = 2.0 * std::f64::consts::PI / (K / M).sqrt();
    let t = 5.0 * period;
    let e1 = error::<D>(scheme, zeta, period / n, t);
    let e2 = error::<D>(scheme, zeta, period / (2.0 * n), t);
    (e1 / e2).log2()
}

fn orders<D: Dim>() {
    // Euler needs many steps per period to be in its asymptotic range
    // (its amplitude grows by (1 + ω²Δt²)^½ per step)
    let eu = order::<D>(Integrator::Euler, 0.0, 2000.0);
    let cd = order::<D>(Integrator::CentralDifference, 0.0, 200.0);
    let vv = order::<D>(Integrator::VelocityVerlet, 0.0, 200.0);
    let vvd = order::<D>(Integrator::VelocityVerlet, 0.1, 200.0);
    let eud = order::<D>(Integrator::Euler, 0.1, 2000.0);
    println!(
        "{}: euler {eu:.3}, central difference {cd:.3}, verlet {vv:.3}, verlet damped {vvd:.3}, euler damped {eud:.3}",
        D::NAME
    );
    assert!((eu - 1.0).abs() < 0.1, "euler order {eu}");
    assert!((cd - 2.0).abs() < 0.1, "central difference order {cd}");
    assert!((vv - 2.0).abs() < 0.1, "velocity verlet order {vv}");
    assert!((eud - 1.0).abs() < 0.1, "euler damped order {eud}");
    // the dashpot sees the half-step velocity (as in LAMMPS): first order
    assert!(
        (vvd - 1.0).abs() < 0.1,
        "velocity verlet damped order {vvd}"
    );
}

#[test]
fn convergence_orders_2d() {
    orders::<D2>();
}

#[test]
fn convergence_orders_3d() {
    orders::<D3>();
}

/// SPEC §4: with damping, the central difference's parasitic mode grows like
/// e^{γt} (γ = ζω) while the true motion decays. Here ζω = 100 1/s and
/// ω Δt = 0.01, the SPEC's numbers: the deviation from the exact solution
/// grows by ~e^{γ Δt_obs} between observations, velocity Verlet's does not.
fn parasitic<D: Dim>() {
    let zeta = 0.1;
    let w = (K / M).sqrt();
    let dt = 0.01 / w;
    let mut cd = floor_sim::<D>(Integrator::CentralDifference, zeta, dt);
    let mut vv = floor_sim::<D>(Integrator::VelocityVerlet, zeta, dt);
    let dev = |sim: &Simulation<D>| {
        (R - sim.particles.pos[0].get(1) - exact_overlap(zeta, sim.time())).abs()
    };
    let steps = (0.05 / dt).round() as u64; // 0.05 s = 5 / γ
    cd.run(steps).unwrap();
    vv.run(steps).unwrap();
    let (cd1, vv1) = (dev(&cd), dev(&vv));
    cd.run(steps).unwrap();
    vv.run(steps).unwrap();
    let (cd2, vv2) = (dev(&cd), dev(&vv));
    let growth = cd2 / cd1;
    println!(
        "{}: central difference deviation {cd1:.3e} -> {cd2:.3e} (x{growth:.1}, e^5 = 148); verlet {vv1:.3e} -> {vv2:.3e}",
        D::NAME
    );
    assert!(growth > 50.0, "parasitic growth {growth}");
    assert!(
        cd2 > 1e3 * vv2,
        "central difference is far off where verlet is not"
    );
    assert!(vv2 < 1e-3 * M * G / K);
}

#[test]
fn central_difference_unstable_with_damping_2d() {
    parasitic::<D2>();
}

#[test]
fn central_difference_unstable_with_damping_3d() {
    parasitic::<D3>();
}

/// Exact energy dissipated by the dashpot up to `t`: the drop of
/// ½ m ξ̇² + ½ k (ξ − ξ_eq)² (the gravity and spring potentials about the
/// static overlap, up to a constant).
fn exact_dissipated(zeta: f64, t: f64) -> f64 {
    let xi_eq = M * G / K;
    let e = |t: f64| {
        0.5 * M * exact_rate(zeta, t).powi(2) + 0.5 * K * (exact_overlap(zeta, t) - xi_eq).powi(2)
    };
    e(0.0) - e(t)
}

/// The ledger's dissipated energy (the trapezoidal dashpot work, whose
/// displacement is predicted at each force evaluation from the next step's
/// integrator) against the exact dissipation, for every integrator: its
/// error falls at least as fast as the scheme converges. (Velocity Verlet's
/// error with damping is first order only from ~1000 steps per period: at
/// 200 and 400 an O(Δt) and an O(Δt²) term nearly cancel, 1.27e-4 and
/// 1.30e-4.)
fn ledger_dissipation<D: Dim>() {
    let period = 2.0 * std::f64::consts::PI / (K / M).sqrt();
    let t = 2.0 * period;
    for (scheme, zeta, n, order) in [
        (Integrator::Euler, 0.05, 2000.0, 1.0),
        (Integrator::CentralDifference, 0.05, 200.0, 2.0),
        (Integrator::VelocityVerlet, 0.05, 1600.0, 1.0),
    ] {
        let err = |dt: f64| {
            let mut sim = floor_sim::<D>(scheme, zeta, dt);
            sim.run((t / dt).round() as u64).unwrap();
            let exact = exact_dissipated(zeta, sim.time());
            (sim.energies().dissipated - exact).abs() / exact
        };
        let (e1, e2) = (err(period / n), err(period / (2.0 * n)));
        let p = (e1 / e2).log2();
        println!(
            "{}: {} dissipated energy relative error {e1:.2e} -> {e2:.2e} (order {p:.2})",
            D::NAME,
            scheme.name()
        );
        assert!(p > order - 0.15, "{} ledger order {p}", scheme.name());
        assert!(e2 < 0.02, "{} ledger error {e2}", scheme.name());
    }
}

#[test]
fn ledger_dissipation_converges_2d() {
    ledger_dissipation::<D2>();
}

#[test]
fn ledger_dissipation_converges_3d() {
    ledger_dissipation::<D3>();
}
