//! S2, the Silbert chute (`shared/peers/lammps/s2_chute3d.in`, after LAMMPS
//! `bench/in.chute`): frictional spheres (Hooke normal spring and dashpot,
//! tangential spring k_t = 2/7 k_n with history, Coulomb μ = 0.5) on a
//! frozen rough base, periodic in x and y, gravity tilted by 26°. From the
//! deck's own initial state (the same lattice, ids and velocities
//! v = 0.1 (sin 12.9898 id, sin 78.233 id, sin 37.719 id)), areia's
//! translational and rotational kinetic energy follow LAMMPS's trace
//! (stored in `tests/data`, 20 × 10 × 20 spheres, 2000 steps) to round-off
//! until chaos separates them; a one-ulp perturbation of every velocity
//! of areia's own initial state separates as fast.

use std::path::Path;

use areia::contact::{ContactLaw, Damping, NormalLaw, RollingLaw, TangentialLaw, TwistingLaw};
use areia::math::D3;
use areia::particles::{ParticleInit, Particles};
use areia::sim::{SimParams, Simulation};
use glam::DVec3;

const NX: usize = 20;
const NY: usize = 10;
const NZ: usize = 20;

fn chute(perturb: bool) -> Simulation<D3> {
    let law = ContactLaw {
        normal: NormalLaw::linear(2e5, Damping::MassScaled(50.0)),
        tangential: TangentialLaw::linear(2.0 / 7.0 * 2e5, 0.5),
        rolling: RollingLaw::None,
        twisting: TwistingLaw::None,
    };
    let mut prm = SimParams::<D3>::new(
        DVec3::new(0.0, 0.0, -0.5),
        DVec3::new(NX as f64, NY as f64, NZ as f64 + 20.0),
        1e-4,
        law,
    );
    prm.periodic = [true, true, false];
    // LAMMPS fix gravity 1.0 chute 26.0: theta = 180 - 26 degrees from +z
    let th = 154.0_f64.to_radians();
    prm.fields.gravity = DVec3::new(th.sin(), 0.0, th.cos());
    prm.skin = 0.1;
    let m = std::f64::consts::PI / 6.0;
    let mut p = Particles::new();
    let mut id = 0u64;
    for j in 0..NY {
        for i in 0..NX {
            id += 1;
            p.push(
                ParticleInit::new(DVec3::new(i as f64 + 0.5, j as f64 + 0.5, 0.0), 0.5, m).frozen(),
            );
        }
    }
    for k in 1..=NZ {
        for j in 0..NY {
            for i in 0..NX {
                id += 1;
                let f = id as f64;
                let mut v = DVec3::new(
                    0.1 * (12.9898 * f).sin(),
                    0.1 * (78.233 * f).sin(),
                    0.1 * (37.719 * f).sin(),
                );
                if perturb {
                    // one ulp in every velocity: round-off everywhere, as
                    // the two codes' different operation orders give
                    v.x = f64::from_bits(v.x.to_bits() + 1);
                }
                p.push(
                    ParticleInit::new(DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64), 0.5, m)
                        .with_vel(v),
                );
            }
        }
    }
    Simulation::new(prm, p).unwrap()
}

fn lammps() -> Vec<(u64, f64, f64)> {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/s2_lammps_20x10x20.txt"),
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
fn s2_follows_lammps_until_chaos_separates_them() {
    let reference = lammps();
    assert_eq!(reference.len(), 21);
    let (mut a, mut b) = (chute(false), chute(true));
    assert!(a.is_granular());
    let mut worst_lammps: Vec<(u64, f64, f64)> = Vec::new();
    for &(step, ke, rot) in &reference {
        if step > 0 {
            a.run(100).unwrap();
            b.run(100).unwrap();
        }
        let (ea, eb) = (a.energies(), b.energies());
        let d_ke = (ea.kinetic - ke).abs() / ke;
        let d_rot = if rot > 0.0 {
            (ea.rotational - rot).abs() / rot
        } else {
            ea.rotational
        };
        let d_ulp = (ea.kinetic - eb.kinetic).abs() / ke;
        println!(
            "step {step:5}: KE {:.15e} (LAMMPS {ke:.15e}, rel {d_ke:.1e}), rot {:.12e} (rel {d_rot:.1e}); one-ulp runs differ by {d_ulp:.1e}",
            ea.kinetic, ea.rotational
        );
        worst_lammps.push((step, d_ke, d_ulp));
        // up to step 1000 the two codes agree to ~11 digits (measured: KE
        // within 3.4e-11, rotational within 2.0e-10)
        if step <= 1000 {
            assert!(
                d_ke < 1e-10 && d_rot < 1e-9,
                "step {step}: KE {d_ke:e}, rot {d_rot:e}"
            );
        }
    }
    // chaos: both differences grow at the same exponential rate from step
    // 100 to 2000 (measured: LAMMPS 2.7e-13 -> 3.1e-7, a factor 1.2e6; the
    // one-ulp runs 4.1e-16 -> 1.7e-10, 4.2e5); the two codes differ by
    // round-off at every operation, the perturbed runs only at the start
    let at = |s: u64| *worst_lammps.iter().find(|r| r.0 == s).unwrap();
    let (a100, a2000) = (at(100), at(2000));
    let g_lammps = a2000.1 / a100.1;
    let g_ulp = a2000.2 / a100.2;
    println!("growth 100 -> 2000 steps: against LAMMPS {g_lammps:.2e}, one-ulp runs {g_ulp:.2e}");
    assert!(
        g_lammps > 1e4 && g_ulp > 1e4,
        "chaotic growth: {g_lammps:e} {g_ulp:e}"
    );
    assert!(
        (g_lammps / g_ulp).log10().abs() < 1.5,
        "same rate: {g_lammps:e} vs {g_ulp:e}"
    );
    assert_eq!(a.escapes().len(), 0);
}
