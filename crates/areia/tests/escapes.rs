//! Escapes: a particle that tunnels through a wall, or leaves the box, is
//! removed and counted and the run goes on (SPEC §2-3).

mod common;
use areia::prelude::*;
use areia::sim::EscapeRoute;
use areia::wall::particle_wall;
use common::*;

/// A fast particle crosses an analytic wall within one step (Δt far too
/// large for it): removed as an escape through that wall; the slow one
/// bounces off the same wall normally.
fn tunnel_analytic<D: Dim>() {
    // slow particle: m = 1 kg, k = 1e4 N/m, t_c = 31 ms = 31 steps
    let law = NormalLaw::linear(1e4, Damping::None);
    let mut prm = params::<D>(1.0, 1e-3, law);
    let mut up = D::Vector::ZERO;
    up.set(1, 1.0);
    prm.walls = vec![Wall::new(up * -0.25, up).unwrap()];
    let mut p = Particles::<D>::new();
    p.push(ParticleInit::new(D::Vector::ZERO, 0.01, 1e-3).with_vel(up * -100.0)); // 0.1 m per step
    p.push(ParticleInit::new(ex::<D>(0.2), 0.05, 1.0).with_vel(up * -1.0));
    let mut sim = Simulation::new(prm, p).unwrap();
    sim.run(500).unwrap();
    assert_eq!(sim.escapes().len(), 1, "{:?}", sim.escapes());
    let e = sim.escapes()[0];
    assert_eq!(e.id, 0);
    assert_eq!(e.through, EscapeRoute::Wall(0));
    assert_eq!(e.step, 3, "its centre crossed y = -0.25 on step 3");
    assert_eq!(sim.particles.len(), 1);
    assert_eq!(sim.particles.id[0], 1);
    assert!(sim.particles.vel[0].get(1) > 0.99, "the slow one bounced");
    assert_eq!(sim.sample().escaped, 1);
}

#[test]
fn tunnel_analytic_2d() {
    tunnel_analytic::<D2>();
}

#[test]
fn tunnel_analytic_3d() {
    tunnel_analytic::<D3>();
}

/// Through a wall of frozen particles: the particle leaves the box.
fn tunnel_particle_wall<D: Dim>() {
    let law = NormalLaw::linear(1e3, Damping::None);
    let prm = params::<D>(1.0, 1e-3, law);
    let lo = D::Vector::splat(-0.5);
    let hi = D::Vector::splat(0.5);
    let mut p = Particles::<D>::new();
    let count = if D::DIM == 2 { 200 } else { 30 };
    for w in particle_wall::<D>(
        lo,
        hi,
        BoxSide {
            axis: 1,
            upper: false,
        },
        count,
        0.0025,
        0.0,
    ) {
        p.push(w);
    }
    let mut down = D::Vector::ZERO;
    down.set(1, -1.0);
    p.push(ParticleInit::new(D::Vector::ZERO, 0.01, 1e-3).with_vel(down * 300.0));
    let mut sim = Simulation::new(prm, p).unwrap();
    sim.run(10).unwrap();
    assert_eq!(sim.escapes().len(), 1);
    assert_eq!(sim.escapes()[0].through, EscapeRoute::Box);
    assert_eq!(sim.particles.mobile_count(), 0);
    sim.run(10).unwrap(); // frozen walls alone keep running
}

#[test]
fn tunnel_particle_wall_2d() {
    tunnel_particle_wall::<D2>();
}

#[test]
fn tunnel_particle_wall_3d() {
    tunnel_particle_wall::<D3>();
}

/// Central difference keeps its previous-state arrays aligned on removal.
#[test]
fn central_difference_survives_escapes() {
    let law = NormalLaw::linear(1e3, Damping::None);
    let mut prm = params::<D2>(1.0, 1e-3, law);
    prm.integrator = Integrator::CentralDifference;
    let mut p = Particles::<D2>::new();
    p.push(ParticleInit::new(glam::DVec2::ZERO, 0.01, 1e-3).with_vel(glam::DVec2::new(100.0, 0.0)));
    p.push(
        ParticleInit::new(glam::DVec2::new(0.0, 0.2), 0.01, 1e-3)
            .with_vel(glam::DVec2::new(0.0, 1.0)),
    );
    let mut sim = Simulation::new(prm, p).unwrap();
    sim.run(100).unwrap();
    assert_eq!(sim.escapes().len(), 1);
    // free flight at 1 m/s for 0.1 s
    assert!((sim.particles.pos[0].y - 0.3).abs() < 1e-12);
}
