//! Head-on collisions against closed forms: the linear spring-dashpot
//! (restitution and contact time, particle-particle and particle-wall,
//! several damping ratios including 0) and Hertz elastic impact (3D: peak
//! overlap, peak force, contact time). One generic body, run in 2D and 3D.

mod common;
use areia::contact::{effective_modulus, linear_closed_form};
use areia::prelude::*;
use common::*;

const ZETAS: [f64; 4] = [0.0, 0.05, 0.2, 0.5];

/// Two equal particles approaching at relative speed `v`, linear law with
/// damping ratio ζ; dt = t_c / 2000.
fn pair_linear<D: Dim>(zeta: f64) {
    let (r, m, k, v) = (0.005, 1.3e-3, 1e5, 0.5);
    let m_eff = m / 2.0;
    let law = NormalLaw::linear(k, Damping::Ratio(zeta));
    let (_, tc, e) = linear_closed_form(m_eff, k, law.k_v(k, m_eff)).unwrap();
    let mut p = Particles::<D>::new();
    p.push(ParticleInit::new(ex::<D>(-r - 1e-4), r, m).with_vel(ex::<D>(v / 2.0)));
    p.push(ParticleInit::new(ex::<D>(r + 1e-4), r, m).with_vel(ex::<D>(-v / 2.0)));
    let mut sim = Simulation::new(params::<D>(1.0, tc / 2000.0, law), p).unwrap();
    let got = measure(
        &mut sim,
        |s| s.particles.pos[1].get(0) - s.particles.pos[0].get(0) - 2.0 * r,
        |s| s.particles.vel[0].get(0) - s.particles.vel[1].get(0),
        100_000,
    );
    let (de, dt) = (got.restitution / e - 1.0, got.duration / tc - 1.0);
    assert!(
        de.abs() < 5e-3,
        "{} zeta={zeta}: e = {} vs {e} ({de:e})",
        D::NAME,
        got.restitution
    );
    assert!(
        dt.abs() < 5e-3,
        "{} zeta={zeta}: t_c = {} vs {tc} ({dt:e})",
        D::NAME,
        got.duration
    );
    println!(
        "{} pair zeta={zeta}: e rel err {de:.2e}, t_c rel err {dt:.2e}",
        D::NAME
    );
}

/// One particle against an analytic wall (m_eff = m), linear law.
fn wall_linear<D: Dim>(zeta: f64) {
    let (r, m, k, v) = (0.005, 1.3e-3, 1e5, 0.5);
    let law = NormalLaw::linear(k, Damping::Ratio(zeta));
    let (_, tc, e) = linear_closed_form(m, k, law.k_v(k, m)).unwrap();
    let mut prm = params::<D>(1.0, tc / 2000.0, law);
    let wall = Wall::new(ex::<D>(0.0), ex::<D>(-1.0)).unwrap(); // inside is x < 0
    prm.walls = vec![wall];
    let mut p = Particles::<D>::new();
    p.push(ParticleInit::new(ex::<D>(-r - 1e-4), r, m).with_vel(ex::<D>(v)));
    let mut sim = Simulation::new(prm, p).unwrap();
    let got = measure(
        &mut sim,
        |s| -s.particles.pos[0].get(0) - r,
        |s| s.particles.vel[0].get(0),
        100_000,
    );
    let (de, dt) = (got.restitution / e - 1.0, got.duration / tc - 1.0);
    assert!(
        de.abs() < 5e-3,
        "{} wall zeta={zeta}: e = {} vs {e} ({de:e})",
        D::NAME,
        got.restitution
    );
    assert!(
        dt.abs() < 5e-3,
        "{} wall zeta={zeta}: t_c = {} vs {tc} ({dt:e})",
        D::NAME,
        got.duration
    );
    println!(
        "{} wall zeta={zeta}: e rel err {de:.2e}, t_c rel err {dt:.2e}",
        D::NAME
    );
}

#[test]
fn linear_pair_2d() {
    ZETAS.iter().for_each(|&z| pair_linear::<D2>(z));
}

#[test]
fn linear_pair_3d() {
    ZETAS.iter().for_each(|&z| pair_linear::<D3>(z));
}

#[test]
fn linear_wall_2d() {
    ZETAS.iter().for_each(|&z| wall_linear::<D2>(z));
}

#[test]
fn linear_wall_3d() {
    ZETAS.iter().for_each(|&z| wall_linear::<D3>(z));
}

/// Restitution given in a scenario becomes the damping ratio that yields it.
#[test]
fn restitution_input_is_honoured() {
    let e_target = 0.7;
    let z = areia::contact::damping_ratio_from_restitution(e_target);
    let (m, k) = (1e-3, 1e4);
    let law = NormalLaw::linear(k, Damping::Ratio(z));
    let (_, _, e) = linear_closed_form(m / 2.0, k, law.k_v(k, m / 2.0)).unwrap();
    assert!((e - e_target).abs() < 1e-12);
}

/// Hertz closed forms (Johnson 1985 §11.1): with k = 4/3 E* √R*,
/// ξ_max = (15 m* v² / (16 E* √R*))^{2/5}, F_max = k ξ_max^{3/2},
/// t_c = 2 (ξ_max / v) ∫₀¹ du / √(1 − u^{5/2}) = 2.9432 ξ_max / v.
fn hertz_closed_form(m_eff: f64, r_eff: f64, e_star: f64, v: f64) -> (f64, f64, f64) {
    let k = 4.0 / 3.0 * e_star * r_eff.sqrt();
    let xi = (15.0 * m_eff * v * v / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
    // the integral with u = 1 - s^2, Simpson's rule on a smooth integrand
    let n = 20_000;
    let g = |s: f64| {
        if s == 0.0 {
            2.0 / (2.5f64).sqrt()
        } else {
            2.0 * s / (1.0 - (1.0 - s * s).powf(2.5)).sqrt()
        }
    };
    let h = 1.0 / n as f64;
    let mut sum = g(0.0) + g(1.0);
    for i in 1..n {
        sum += g(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    let integral = sum * h / 3.0;
    (xi, k * xi.powf(1.5), 2.0 * xi / v * integral)
}

fn check_hertz(got: &Measured, xi: f64, f: f64, tc: f64, what: &str) {
    let (dx, df, dt) = (
        got.max_overlap / xi - 1.0,
        got.max_force / f - 1.0,
        got.duration / tc - 1.0,
    );
    println!("{what}: overlap {dx:.2e}, force {df:.2e}, t_c {dt:.2e}");
    assert!(
        dx.abs() < 1e-2,
        "{what}: peak overlap {} vs {xi}",
        got.max_overlap
    );
    assert!(
        df.abs() < 1e-2,
        "{what}: peak force {} vs {f}",
        got.max_force
    );
    assert!(
        dt.abs() < 1e-2,
        "{what}: contact time {} vs {tc}",
        got.duration
    );
    assert!(
        (got.restitution - 1.0).abs() < 1e-3,
        "{what}: elastic, e = {}",
        got.restitution
    );
}

/// Sphere-sphere elastic impact with Chung & Ooi (2011) test 1-like data:
/// identical glass spheres, E = 4.8e10 Pa, ν = 0.2, ρ = 2800 kg/m³,
/// R = 0.01 m, each moving at 10 m/s towards the other.
#[test]
fn hertz_sphere_sphere_3d() {
    let (e, nu, rho, r, v): (f64, f64, f64, f64, f64) = (4.8e10, 0.2, 2800.0, 0.01, 10.0);
    let m = rho * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let e_star = effective_modulus(e, nu, e, nu);
    let (xi, f, tc) = hertz_closed_form(m / 2.0, r / 2.0, e_star, 2.0 * v);
    let law = NormalLaw::hertz(Stiffness::Hertz { e_star }, Damping::None);
    let mut p = Particles::<D3>::new();
    p.push(ParticleInit::new(ex::<D3>(-r - 1e-6), r, m).with_vel(ex::<D3>(v)));
    p.push(ParticleInit::new(ex::<D3>(r + 1e-6), r, m).with_vel(ex::<D3>(-v)));
    let mut sim = Simulation::new(params::<D3>(1.0, tc / 2000.0, law), p).unwrap();
    let got = measure(
        &mut sim,
        |s| s.particles.pos[1].x - s.particles.pos[0].x - 2.0 * r,
        |s| s.particles.vel[0].x - s.particles.vel[1].x,
        100_000,
    );
    check_hertz(&got, xi, f, tc, "sphere-sphere");
}

/// Sphere-wall elastic impact with Chung & Ooi (2011) test 2-like data:
/// aluminium alloy sphere, E = 7.0e10 Pa, ν = 0.33, ρ = 2699 kg/m³,
/// R = 0.1 m, 0.2 m/s onto a rigid plane.
#[test]
fn hertz_sphere_wall_3d() {
    let (e, nu, rho, r, v): (f64, f64, f64, f64, f64) = (7.0e10, 0.33, 2699.0, 0.1, 0.2);
    let m = rho * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let e_star = effective_modulus(e, nu, f64::INFINITY, 0.0);
    let (xi, f, tc) = hertz_closed_form(m, r, e_star, v);
    let law = NormalLaw::hertz(Stiffness::Hertz { e_star }, Damping::None);
    let mut prm = params::<D3>(1.0, tc / 2000.0, law);
    prm.walls = vec![Wall::new(ex::<D3>(0.0), ex::<D3>(-1.0)).unwrap()];
    let mut p = Particles::<D3>::new();
    p.push(ParticleInit::new(ex::<D3>(-r - 1e-6), r, m).with_vel(ex::<D3>(v)));
    let mut sim = Simulation::new(prm, p).unwrap();
    let got = measure(
        &mut sim,
        |s| -s.particles.pos[0].x - r,
        |s| s.particles.vel[0].x,
        100_000,
    );
    check_hertz(&got, xi, f, tc, "sphere-wall");
}

/// The numerical collision of `NormalLaw::collision` used by `areia check`
/// agrees with a full simulation for a damped Kuwabara-Kono contact (no
/// closed form there).
#[test]
fn kuwabara_kono_simulation_matches_law_collision() {
    let (r, m, v) = (0.005, 1.3e-3, 1.0);
    let law = NormalLaw::kuwabara_kono(Stiffness::Hertz { e_star: 1e8 }, Damping::Viscous(150.0));
    let c = law.collision(m / 2.0, r / 2.0, v);
    let mut p = Particles::<D3>::new();
    p.push(ParticleInit::new(ex::<D3>(-r - 1e-6), r, m).with_vel(ex::<D3>(v / 2.0)));
    p.push(ParticleInit::new(ex::<D3>(r + 1e-6), r, m).with_vel(ex::<D3>(-v / 2.0)));
    let mut sim = Simulation::new(params::<D3>(1.0, c.duration / 4000.0, law), p).unwrap();
    let got = measure(
        &mut sim,
        |s| s.particles.pos[1].x - s.particles.pos[0].x - 2.0 * r,
        |s| s.particles.vel[0].x - s.particles.vel[1].x,
        100_000,
    );
    assert!(
        c.restitution < 0.95 && c.restitution > 0.1,
        "damped: {}",
        c.restitution
    );
    assert!(
        (got.restitution - c.restitution).abs() < 2e-3,
        "{} vs {}",
        got.restitution,
        c.restitution
    );
    assert!((got.duration / c.duration - 1.0).abs() < 2e-3);
}
