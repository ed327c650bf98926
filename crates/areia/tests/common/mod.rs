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
