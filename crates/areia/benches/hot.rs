//! criterion benchmarks of the hot pieces of a step, in 2D and 3D, at
//! several N: the cell-grid pair search (`grid_pairs`), the forces
//! (`forces`: `Simulation::refresh`, i.e. body forces and the scatter pass
//! with the pair list valid), the stand-alone velocity-Verlet update loops
//! (`verlet`: what the unfused integrators run; in a velocity-Verlet step
//! the updates are fused into the two passes) and a whole step (`step`:
//! advance pass + scatter pass, so advance ≈ step − forces). The scene is
//! the report's block: a touching square/cubic lattice of 1 cm grains
//! resting on the floor, S1 physics (linear spring-dashpot), skin 0.1 d.
//!
//! `cargo bench -p areia --bench hot` (add a filter, e.g. `-- forces/2d`).

use std::time::Duration;

use areia::integrate::{verlet_kick_drift, verlet_second_half};
use areia::neighbor::CellGrid;
use areia::prelude::*;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

const R: f64 = 0.005;
const SKIN: f64 = 0.001;

fn block<D: Dim>(n: usize) -> Simulation<D> {
    let side = (n as f64).powf(1.0 / D::DIM as f64).ceil() as usize;
    let l = (side + 4) as f64 * 2.0 * R;
    let mut p = Particles::<D>::new();
    for m in 0..n {
        // lattice coordinates of particle m, axis 0 fastest
        let mut x = D::Vector::ZERO;
        let mut rest = m;
        for k in 0..D::DIM {
            let c = (rest % side) as f64;
            rest /= side;
            x.set(
                k,
                if k == 1 {
                    R + 2.0 * R * c
                } else {
                    2.0 * R * (c + 2.5)
                },
            );
        }
        p.push(ParticleInit::new(x, R, 1.309e-3));
    }
    let law = NormalLaw::linear(1e5, Damping::MassScaled(5000.0));
    let mut up = D::Vector::ZERO;
    up.set(1, 1.0);
    let mut params = SimParams::new(D::Vector::ZERO, D::Vector::splat(l), 1e-5, law.into());
    params.fields.gravity = up * -9.81;
    params.walls = BoxSide::all::<D>()
        .iter()
        .map(|s| s.plane(D::Vector::ZERO, D::Vector::splat(l)))
        .collect();
    params.skin = SKIN;
    Simulation::new(params, p).unwrap()
}

fn bench_dim<D: Dim>(c: &mut Criterion, sizes: &[usize]) {
    let mut g = c.benchmark_group(format!("grid_pairs/{}", D::NAME));
    for &n in sizes {
        let sim = block::<D>(n);
        let prm = sim.params();
        let mut grid = CellGrid::<D>::new(prm.box_min, prm.box_max, 2.0 * R + SKIN).unwrap();
        let mut out = Vec::new();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| grid.pairs(&sim.particles, SKIN, &mut out))
        });
    }
    g.finish();
    let mut g = c.benchmark_group(format!("forces/{}", D::NAME));
    for &n in sizes {
        let mut sim = block::<D>(n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| sim.refresh())
        });
    }
    g.finish();
    let mut g = c.benchmark_group(format!("verlet/{}", D::NAME));
    for &n in sizes {
        let sim = block::<D>(n);
        let mut p = sim.particles.clone();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                verlet_kick_drift(&mut p.pos, &mut p.vel, &p.force, &p.inv_mass, 1e-12);
                verlet_second_half(&mut p.vel, &p.force, &p.inv_mass, 1e-12);
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group(format!("step/{}", D::NAME));
    for &n in sizes {
        let mut sim = block::<D>(n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| sim.step().unwrap())
        });
    }
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_dim::<D2>(c, &[1_000, 10_000, 100_000]);
    bench_dim::<D3>(c, &[1_000, 10_000, 100_000]);
}

criterion_group! {
    name = hot;
    config = Criterion::default().sample_size(10).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    targets = benches
}
criterion_main!(hot);
