//! Results do not depend on the thread count: the same run on a pool of
//! one thread and of two or three threads gives bitwise identical diagnostics and
//! final state. The system is large enough (N = 70 000, ~140 000 pairs) for
//! every force and integration pass to take its parallel path; it is run
//! with analytic walls and again with walls of frozen particles (which the
//! passes leave out: they are sorted behind the mobile ones).

use std::path::Path;

use areia::prelude::*;
use areia::scenario::{AnyScenario, load_str};

fn setup(frozen_walls: bool) -> areia::scenario::Setup<D2> {
    // S1 physics, a 350 x 200 block resting on the floor from the start (on
    // the frozen floor's discs, 2.5 mm in radius, with frozen walls)
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/s1_block2d.toml"),
    )
    .unwrap();
    let text = if frozen_walls {
        text.replace("kind = \"box\"", "kind = \"particles\"\ncount = 800")
            .replace("origin = [0.04, 0.01]", "origin = [0.25, 0.0075]")
    } else {
        text.replace("origin = [0.04, 0.01]", "origin = [0.25, 0.0]")
    };
    let text = text
        .replace("max = [0.33, 0.33]", "max = [4.0, 4.0]")
        .replace("counts = [25, 20]", "counts = [350, 200]")
        .replace("steps = 30000", "steps = 600")
        .replace(
            "mass_model = \"sphere\"",
            "mass_model = \"sphere\"\nvelocity = [0.05, -0.3]",
        );
    let AnyScenario::D2(s) = load_str(&text, "determinism", Path::new(".")).unwrap() else {
        panic!()
    };
    s
}

fn run_on(threads: usize, frozen_walls: bool) -> (Vec<Sample>, Particles<D2>, u64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let s = setup(frozen_walls);
        let mut sim = s.simulation().unwrap();
        let mut samples = vec![sim.sample()];
        for k in 1..=s.steps {
            sim.step().unwrap();
            if k % 20 == 0 {
                samples.push(sim.sample());
            }
        }
        (samples, sim.particles.clone(), sim.list_builds())
    })
}

#[test]
fn one_two_and_three_threads_are_bitwise_identical() {
    for frozen_walls in [false, true] {
        let s = setup(frozen_walls);
        let mobile = s.particles.mobile_count();
        assert!(
            mobile >= areia::sim::PARALLEL_MIN,
            "large enough for the parallel paths"
        );
        assert_eq!(s.particles.len() > mobile, frozen_walls);
        let (a, pa, ba) = run_on(1, frozen_walls);
        for threads in [2, 3] {
            let (b, pb, bb) = run_on(threads, frozen_walls);
            compare(&a, &pa, ba, &b, &pb, bb);
        }
    }
}

fn compare(a: &[Sample], pa: &Particles<D2>, ba: u64, b: &[Sample], pb: &Particles<D2>, bb: u64) {
    assert!(
        a.last().unwrap().contacts > 10_000,
        "the block is in contact"
    );
    assert!(ba > 1, "the pair list was rebuilt during the run");
    assert_eq!(ba, bb);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        // PartialEq on f64 fields: bitwise equal for these finite values
        assert_eq!(x, y, "diagnostics differ at step {}", x.step);
        assert_eq!(x.energies.total().to_bits(), y.energies.total().to_bits());
    }
    let bits = |v: &[glam::DVec2]| {
        v.iter()
            .flat_map(|x| [x.x.to_bits(), x.y.to_bits()])
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&pa.pos), bits(&pb.pos));
    assert_eq!(bits(&pa.vel), bits(&pb.vel));
    assert_eq!(bits(&pa.force), bits(&pb.force));
}

/// The general (frictional) pass: a periodic chute of 40 × 20 × 12 spheres
/// on a frozen base (friction, rolling and twisting resistance with
/// history, pairs through the periodic faces far apart in slot order), on
/// 1, 2 and 3 threads: bitwise the same states and contact histories.
/// Without `rolling` the pairs take the lean path (friction only).
fn chute_on(
    threads: usize,
    rolling: bool,
    belt: bool,
    keep_open: bool,
) -> (
    Vec<Sample>,
    Particles<D3>,
    areia::contact::ContactStore<glam::DVec3>,
) {
    use areia::contact::{ContactLaw, Damping, NormalLaw, RollingLaw, TangentialLaw, TwistingLaw};
    use glam::DVec3;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let (nx, ny, nz) = (40, 20, 12);
        let mut tangential = TangentialLaw::linear(2.0 / 7.0 * 2e5, 0.5);
        // LIGGGHTS's rule: a pair apart keeps its spring while listed
        tangential.keep_open_history = keep_open;
        let law = ContactLaw {
            normal: NormalLaw::linear(2e5, Damping::MassScaled(50.0)),
            tangential,
            rolling: if rolling {
                RollingLaw::Sds {
                    k: 2e4,
                    gamma: 1.0,
                    mu: 0.1,
                }
            } else {
                RollingLaw::None
            },
            twisting: if rolling {
                TwistingLaw::Marshall
            } else {
                TwistingLaw::None
            },
        };
        let mut prm = areia::sim::SimParams::<D3>::new(
            DVec3::new(0.0, 0.0, -0.5),
            DVec3::new(nx as f64, ny as f64, nz as f64 + 10.0),
            1e-4,
            law,
        );
        prm.periodic = [true, true, false];
        let th = 154.0_f64.to_radians();
        prm.fields.gravity = DVec3::new(th.sin(), 0.0, th.cos());
        prm.skin = 0.1;
        if belt {
            // the base slides along the slope and shakes: a rigid body
            prm.bodies = vec![areia::rigid::RigidMotion {
                centre: DVec3::ZERO,
                axis: DVec3::ZERO,
                rate: 0.0,
                velocity: DVec3::new(0.5, 0.0, 0.0),
                amplitude: DVec3::new(0.0, 0.0, 0.02),
                frequency: 5.0,
                reach: 0.0,
            }];
        }
        let m = std::f64::consts::PI / 6.0;
        let mut p = Particles::new();
        let mut id = 0u64;
        for j in 0..ny {
            for i in 0..nx {
                let mut q =
                    ParticleInit::new(DVec3::new(i as f64 + 0.5, j as f64 + 0.5, 0.0), 0.5, m)
                        .frozen();
                if belt {
                    q.body = 0;
                }
                p.push(q);
            }
        }
        for k in 1..=nz {
            for j in 0..ny {
                for i in 0..nx {
                    id += 1;
                    let f = id as f64;
                    let v = DVec3::new((12.9898 * f).sin(), (78.233 * f).sin(), (37.719 * f).sin())
                        * 0.3;
                    p.push(
                        ParticleInit::new(
                            DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64),
                            0.5,
                            m,
                        )
                        .with_vel(v),
                    );
                }
            }
        }
        let mut sim = Simulation::new(prm, p).unwrap();
        assert!(sim.is_granular());
        let mut samples = vec![sim.sample()];
        for k in 1..=400 {
            sim.step().unwrap();
            if k % 20 == 0 {
                samples.push(sim.sample());
            }
        }
        (samples, sim.particles.clone(), sim.contact_history())
    })
}

#[test]
fn frictional_periodic_runs_are_bitwise_identical_on_any_thread_count() {
    for rolling in [true, false] {
        chutes_agree(rolling, false, false);
    }
}

/// With LIGGGHTS's history rule (`convention = "liggghts"`: a pair that
/// separates keeps its spring until a list build finds it apart), on the
/// general and on the lean path: a range that double-buffers the histories
/// must carry the kept springs of its pairs apart into the new array.
#[test]
fn springs_kept_while_listed_are_bitwise_identical_on_any_thread_count() {
    for rolling in [true, false] {
        chutes_agree(rolling, false, true);
    }
}

/// The same chute on a base that slides and shakes as a rigid body (its
/// particles in the ranges of the pass, their pairs recomputed by the
/// range that holds them): bitwise the same on 1, 2 and 3 threads, and
/// the base does work.
#[test]
fn a_chute_on_a_moving_base_is_bitwise_identical_on_any_thread_count() {
    chutes_agree(false, true, false);
}

fn chutes_agree(rolling: bool, belt: bool, keep_open: bool) {
    let (a, pa, ha) = chute_on(1, rolling, belt, keep_open);
    if belt {
        assert!(a.last().unwrap().energies.wall_work != 0.0);
    }
    assert!(pa.mobile_count() >= areia::sim::PARALLEL_MIN);
    assert!(a.last().unwrap().energies.friction > 0.0);
    assert_eq!(a.last().unwrap().energies.rolling_dissipated > 0.0, rolling);
    assert!(
        ha.pairs.len() > 1000,
        "contacts with history: {}",
        ha.pairs.len()
    );
    for threads in [2, 3] {
        let (b, pb, hb) = chute_on(threads, rolling, belt, keep_open);
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(
                x, y,
                "{threads} threads: diagnostics differ at step {}",
                x.step
            );
        }
        let bits = |v: &[glam::DVec3]| {
            v.iter()
                .flat_map(|x| x.to_array().map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&pa.pos), bits(&pb.pos));
        assert_eq!(bits(&pa.vel), bits(&pb.vel));
        assert_eq!(bits(&pa.omega), bits(&pb.omega));
        assert_eq!(bits(&pa.torque), bits(&pb.torque));
        assert!(ha == hb, "{threads} threads: contact histories differ");
    }
}
