//! Chung & Ooi (2011) tests 5–8, where closed forms exist: impacts of
//! spinning and sliding spheres on a plane (tests 5 and 6) and of two
//! spinning spheres, equal (test 7) and of different sizes and materials
//! (test 8), in their set-up (R = 0.1 m, aluminium alloy, nylon, copper and
//! magnesium alloy, μ = 0.4, Hertz–Mindlin with e = 0.98 and 0.5,
//! v_n = 0.2 m/s for the spins and 5 m/s for the sliding).
//!
//! - Gross sliding (the slip at the contact point large enough never to
//!   stop): Coulomb's impulse μ J_n, with J_n the measured normal impulse,
//!   gives every post-impact velocity and spin exactly (rigid-body theory;
//!   Chung & Ooi's figures follow it at large incidence).
//! - Sticking, for the linear spring with k_t = 2/7 k_n and no dashpot:
//!   for any pair of solid spheres the tangential oscillation then has the
//!   normal one's frequency (the tangential mass is 2/7 of the normal
//!   one's), so a contact that sticks throughout, which it does when the
//!   slip is at most (7/2) μ v_n, ends with the slip reversed exactly
//!   (Schäfer, Dippel & Wolf 1996).
//! - Spheres spinning like meshed gears (no slip) exchange no tangential
//!   force at all.

use areia::contact::{
    ContactLaw, Damping, Lever, Material, NormalLaw, RollingLaw, Stiffness, TangentialLaw,
    TangentialModel, TwistingLaw,
};
use areia::math::D3;
use areia::particles::{ParticleInit, Particles};
use areia::sim::{SimParams, Simulation};
use areia::wall::Wall;
use glam::DVec3;

const MU: f64 = 0.4;

/// Young's modulus, Poisson's ratio and density of Chung & Ooi's table.
const AL_ALLOY: (f64, f64, f64) = (7.0e10, 0.33, 2700.0);
const NYLON: (f64, f64, f64) = (2.5e9, 0.4, 1000.0);
const COPPER: (f64, f64, f64) = (1.2e11, 0.35, 8900.0);
const MG_ALLOY: (f64, f64, f64) = (4.5e10, 0.35, 1800.0);

fn material((e, nu, _): (f64, f64, f64)) -> Material {
    Material {
        youngs_modulus: e,
        poisson_ratio: nu,
        restitution: 0.5,
        friction: MU,
        rolling_friction: 0.0,
    }
}

/// Hertz–Mindlin between materials `a` and `b` with restitution `e`
/// (Tsuji damping, clamped to repulsive so that the normal impulse is
/// the integral of |F_n|) and μ = 0.4, torques on the radius.
fn hertz_mindlin(a: (f64, f64, f64), b: (f64, f64, f64), e: f64) -> ContactLaw {
    let (ma, mb) = (material(a), material(b));
    let c = areia::contact::restitution_coefficient(0.25, 1.5, e, true).unwrap();
    ContactLaw {
        normal: NormalLaw {
            stiffness: Stiffness::Hertz {
                e_star: ma.effective_modulus(&mb),
            },
            alpha: 0.25,
            beta: 1.5,
            damping: Damping::Sqrt(c),
            repulsive_only: true,
        },
        tangential: TangentialLaw {
            model: TangentialModel::Mindlin {
                g_star: ma.effective_shear_modulus(&mb),
            },
            lever: Lever::Radius,
            ..TangentialLaw::linear(0.0, MU)
        },
        rolling: RollingLaw::None,
        twisting: TwistingLaw::None,
    }
}

/// The linear spring k_n, undamped, with k_t = 2/7 k_n and μ = 0.4.
fn linear(k_n: f64) -> ContactLaw {
    ContactLaw {
        normal: NormalLaw::linear(k_n, Damping::None),
        tangential: TangentialLaw::linear(2.0 / 7.0 * k_n, MU),
        rolling: RollingLaw::None,
        twisting: TwistingLaw::None,
    }
}

/// A sphere: radius, density, centre, velocity, spin.
#[derive(Clone, Copy)]
struct Ball {
    r: f64,
    rho: f64,
    x: DVec3,
    v: DVec3,
    w: DVec3,
}

impl Ball {
    fn mass(&self) -> f64 {
        self.rho * 4.0 / 3.0 * std::f64::consts::PI * self.r.powi(3)
    }
    fn inertia(&self) -> f64 {
        0.4 * self.mass() * self.r * self.r
    }
}

/// Runs `balls` (and the plane y = 0, normal +y, when `floor`) with `law`
/// at time step `dt` until every contact has ended; returns the balls
/// after the impact and the steps the contact lasted.
fn impact(law: ContactLaw, balls: &[Ball], floor: bool, dt: f64) -> (Vec<Ball>, usize) {
    let mut prm = SimParams::<D3>::new(DVec3::splat(-2.0), DVec3::splat(2.0), dt, law);
    if floor {
        prm.walls = vec![Wall::new(DVec3::ZERO, DVec3::Y).unwrap()];
    }
    prm.skin = 1e-3;
    let mut p = Particles::new();
    for b in balls {
        p.push(
            ParticleInit::new(b.x, b.r, b.mass())
                .with_vel(b.v)
                .with_omega(b.w),
        );
    }
    let mut sim = Simulation::new(prm, p).unwrap();
    let (mut touched, mut steps) = (false, 0);
    for _ in 0..10_000_000 {
        sim.step().unwrap();
        let c = sim.peek_sample().contacts;
        if c > 0 {
            touched = true;
            steps += 1;
        } else if touched {
            break;
        }
    }
    assert!(
        touched && sim.peek_sample().contacts == 0,
        "the impact did not end"
    );
    let p = &sim.particles;
    let out = balls
        .iter()
        .enumerate()
        .map(|(i, b)| Ball {
            x: p.pos[i],
            v: p.vel[i],
            w: p.omega[i],
            ..*b
        })
        .collect();
    (out, steps)
}

/// A sphere of `mat` falling on the plane at `v_n` with tangential
/// velocity `v_t` (along x) and spin `w_z`, starting 1 µm above it.
fn on_plane(mat: (f64, f64, f64), v_n: f64, v_t: f64, w_z: f64) -> Ball {
    let r = 0.1;
    Ball {
        r,
        rho: mat.2,
        x: DVec3::new(0.0, r + 1e-6, 0.0),
        v: DVec3::new(v_t, -v_n, 0.0),
        w: DVec3::new(0.0, 0.0, w_z),
    }
}

/// The slip of the contact point of a ball on the plane y = 0 along x:
/// v_x + ω_z R (the surface point at −R ŷ moves at v + ω × (−R ŷ)).
fn plane_slip(b: &Ball) -> f64 {
    b.v.x + b.w.z * b.r
}

/// Tests 5 and 6: a sphere on a plane slides throughout when its initial
/// slip s₀ exceeds (7/2) μ J_n / m (rigid-body theory); then
/// Δv_t = −sgn(s₀) μ J_n / m and Δω_z = −sgn(s₀) μ J_n R / I, J_n the
/// measured normal impulse. Test 5: v_n = 5 m/s and tangential speeds
/// (aluminium alloy and nylon); test 6: v_n = 0.2 m/s and spins up to
/// 21 rad/s (Chung & Ooi go from 0.175 rad/s). Step about t_c/400.
///
/// - With e = 0.98 the tangential force sits on the Coulomb limit at every
///   step of a sliding contact: the closed form holds to round-off.
/// - With e = 0.5 it does not quite: the damped normal force rises at once
///   while the Mindlin spring, k_t = 8 G* √(R* ξ), builds up from zero, so
///   the contact starts below the limit; the tangential impulse falls
///   short of μ J_n by a part that shrinks as the slip grows (8.0e-3 at
///   1.9 times the threshold, 2.5e-3 at 5 times; the same in LAMMPS's
///   `hertz/material` with `mindlin`), and never exceeds it.
/// - Below the threshold the contact sticks before it ends: less
///   tangential impulse than μ J_n.
#[test]
fn a_sphere_sliding_or_spinning_on_a_plane_follows_coulomb_in_gross_sliding() {
    let mut exact: f64 = 0.0;
    for e in [0.98, 0.5] {
        for mat in [AL_ALLOY, NYLON] {
            let law = hertz_mindlin(mat, mat, e);
            // (v_n, v_t, w_z): test 5 (tangential speeds), test 6 (spins)
            let cases: Vec<(f64, f64, f64)> = [2.0, 4.0, 8.0, 20.0, 30.0, 40.0]
                .iter()
                .map(|&vt| (5.0, vt, 0.0))
                .chain(
                    [0.175, 1.0, 3.0, 8.0, 10.0, 15.0, 21.0]
                        .iter()
                        .map(|&w| (0.2, 0.0, w)),
                )
                .collect();
            let mut last: Option<(f64, f64)> = None;
            for (v_n, v_t, w_z) in cases {
                let b0 = on_plane(mat, v_n, v_t, w_z);
                // Hertz contact time at v_n (Johnson): 2.87 (m*² / (R* E*² v))^{1/5}
                let e_star = material(mat).effective_modulus(&material(mat));
                let tc = 2.87 * (b0.mass().powi(2) / (b0.r * e_star * e_star * v_n)).powf(0.2);
                let (after, steps) = impact(law, &[b0], true, tc / 400.0);
                let b = after[0];
                assert!((200..=800).contains(&steps), "{steps} steps in contact");
                let (m, i) = (b0.mass(), b0.inertia());
                let j_n = m * (b.v.y - b0.v.y);
                assert!(
                    (b.v.y / v_n - e).abs() < 1e-3,
                    "restitution {}",
                    b.v.y / v_n
                );
                let s0 = plane_slip(&b0);
                let (dv, dw) = (b.v.x - b0.v.x, b.w.z - b0.w.z);
                let coulomb = -s0.signum() * MU * j_n / m;
                // Coulomb's bound on the impulses, sliding or not
                assert!(
                    dv.abs() <= MU * j_n / m * (1.0 + 1e-12),
                    "{dv} beyond Coulomb"
                );
                // the torque is the tangential force's on the radius
                assert!((dw - dv * m * b0.r / i).abs() <= 1e-12 * dw.abs().max(1e-12));
                let threshold = 3.5 * MU * j_n / m;
                let slip = v_t.max(w_z * b0.r);
                let short = (dv - coulomb).abs() / coulomb.abs();
                if slip > 1.2 * threshold {
                    println!(
                        "e {e} E {:.1e}: v_n {v_n} v_t {v_t} w {w_z}: sliding (s0 = {:.2} of the threshold), dv {dv:.6e} (Coulomb {coulomb:.6e}), short by {short:.1e}",
                        mat.0,
                        slip / threshold
                    );
                    if e > 0.9 {
                        exact = exact.max(short);
                    } else {
                        // short of Coulomb, less so the more it slides
                        assert!(short < 1.2e-2, "short of Coulomb by {short:.1e}");
                        if let Some((s_last, short_last)) = last.filter(|(s, _)| slip > *s) {
                            assert!(short < short_last, "{short} after {short_last} at {s_last}");
                        }
                        last = Some((slip, short));
                    }
                } else if slip < 0.8 * threshold {
                    assert!(
                        short > 0.01,
                        "v_n {v_n} v_t {v_t} w {w_z}: {dv} vs {coulomb}"
                    );
                    println!(
                        "e {e} E {:.1e}: v_n {v_n} v_t {v_t} w {w_z}: sticks, slip {s0:.4} -> {:.4}",
                        mat.0,
                        plane_slip(&b)
                    );
                }
                if v_t == 40.0 {
                    last = None;
                }
            }
        }
    }
    // measured: 1.9e-14 (round-off)
    assert!(exact < 1e-12, "gross sliding off Coulomb by {exact:.1e}");
}

/// The slip between two spheres along y at their contact, for centres on
/// the x axis, sphere 0 on the left: (v₀ + ω₀ × R₀x̂) − (v₁ + ω₁ × (−R₁x̂)).
fn pair_slip(a: &Ball, b: &Ball) -> f64 {
    (a.v.y + a.w.z * a.r) - (b.v.y - b.w.z * b.r)
}

/// Two spheres approaching head-on along x at ±`v` (the pair closes at 2v,
/// 2 µm apart), spinning `wa` and `wb` about z.
fn pair(
    a: (f64, f64, f64),
    ra: f64,
    b: (f64, f64, f64),
    rb: f64,
    v: f64,
    wa: f64,
    wb: f64,
) -> [Ball; 2] {
    [
        Ball {
            r: ra,
            rho: a.2,
            x: DVec3::new(-ra - 1e-6, 0.0, 0.0),
            v: DVec3::new(v, 0.0, 0.0),
            w: DVec3::new(0.0, 0.0, wa),
        },
        Ball {
            r: rb,
            rho: b.2,
            x: DVec3::new(rb + 1e-6, 0.0, 0.0),
            v: DVec3::new(-v, 0.0, 0.0),
            w: DVec3::new(0.0, 0.0, wb),
        },
    ]
}

/// Tests 7 and 8 in gross sliding: two equal aluminium-alloy spheres, and
/// an aluminium-alloy sphere (R = 0.1 m) against a magnesium-alloy one
/// (R = 0.05 m), both spinning the same way (their surfaces slide past
/// each other at (ω₀R₀ + ω₁R₁)), closing at 0.4 m/s, e = 0.98. Sliding throughout,
/// the friction impulse μ J_n gives Δv_y = ∓ μ J_n / m and
/// Δω_z = −μ J_n R / I on each; the line of centres turns by about 1e-3
/// rad while they touch, which the rigid-body closed form leaves out, so
/// the agreement is to that order (measured below). Momentum and angular
/// momentum about the origin are conserved to round-off.
#[test]
fn two_spinning_spheres_follow_coulomb_in_gross_sliding() {
    let mut worst: f64 = 0.0;
    for (a, ra, b, rb) in [
        (AL_ALLOY, 0.1, AL_ALLOY, 0.1),
        (AL_ALLOY, 0.1, MG_ALLOY, 0.05),
    ] {
        let law = hertz_mindlin(a, b, 0.98);
        for w in [12.0, 16.0, 22.0, 30.0] {
            let b0 = pair(a, ra, b, rb, 0.2, w, w);
            let (m0, m1) = (b0[0].mass(), b0[1].mass());
            let (r_eff, m_eff) = (ra * rb / (ra + rb), m0 * m1 / (m0 + m1));
            let e_star = material(a).effective_modulus(&material(b));
            let tc = 2.87 * (m_eff * m_eff / (r_eff * e_star * e_star * 0.4)).powf(0.2);
            let (after, _) = impact(law, &b0, false, tc / 400.0);
            let j_n = m0 * (b0[0].v.x - after[0].v.x);
            let s0 = pair_slip(&b0[0], &b0[1]);
            let inv = 3.5 * (1.0 / m0 + 1.0 / m1);
            assert!(
                s0.abs() > 1.2 * MU * j_n * inv,
                "w {w}: not sliding throughout"
            );
            let sg = s0.signum();
            let want = [
                (-sg * MU * j_n / m0, -sg * MU * j_n * ra / b0[0].inertia()),
                (sg * MU * j_n / m1, -sg * MU * j_n * rb / b0[1].inertia()),
            ];
            for k in 0..2 {
                let dv = after[k].v.y - b0[k].v.y;
                let dw = after[k].w.z - b0[k].w.z;
                let (ev, ew) = (
                    (dv - want[k].0).abs() / want[k].0.abs(),
                    (dw - want[k].1).abs() / want[k].1.abs(),
                );
                worst = worst.max(ev).max(ew);
                println!(
                    "R {ra}/{rb} w {w}: sphere {k}: dv_y {dv:.6e} (Coulomb {:.6e}), dw_z {dw:.6e} ({:.6e}), rel. errors {ev:.1e} {ew:.1e}",
                    want[k].0, want[k].1
                );
            }
            // momentum and angular momentum about the origin
            let p = |bs: &[Ball]| bs.iter().map(|b| b.v * b.mass()).sum::<DVec3>();
            let l = |bs: &[Ball]| {
                bs.iter()
                    .map(|b| b.x.cross(b.v * b.mass()) + b.w * b.inertia())
                    .sum::<DVec3>()
            };
            let scale = m0 * 0.2 * ra;
            assert!((p(&after) - p(&b0)).length() < 1e-13 * m0, "momentum");
            // torques on the radius (LAMMPS): the pair's torques balance the
            // tangential force's couple only to the overlap's order
            let dl = (l(&after) - l(&b0)).length() / scale;
            assert!(dl < 1e-3, "angular momentum changed by {dl:.1e}");
        }
    }
    // measured: 3.7e-4 (the turn of the line of centres)
    assert!(worst < 1e-3, "gross sliding off Coulomb by {worst:.1e}");
}

/// Sticking, in closed form: with the undamped linear spring and
/// k_t = 2/7 k_n, a contact whose slip is at most (7/2) μ v_n sticks
/// throughout and reverses its slip exactly, for a sphere spinning on a
/// plane (test 6), two equal spheres spinning the same way (test 7) and
/// two different ones (test 8, copper R = 0.1 m and aluminium alloy
/// R = 0.05 m). The time step is t_c/1000. On the plane the reversal is
/// exact to the step's order; between two spheres the line of centres
/// turns while they touch, which the closed form leaves out.
#[test]
fn a_sticking_linear_contact_reverses_its_slip() {
    let k_n = 1e6;
    let mut worst: f64 = 0.0;
    for frac in [0.2, 0.5, 0.9] {
        // on the plane: slip ω R at v_n = 0.2 m/s
        let b0 = on_plane(AL_ALLOY, 0.2, 0.0, frac * 3.5 * MU * 0.2 / 0.1);
        let tc = std::f64::consts::PI / (k_n / b0.mass()).sqrt();
        let (after, _) = impact(linear(k_n), &[b0], true, tc / 1000.0);
        let (s0, s1) = (plane_slip(&b0), plane_slip(&after[0]));
        let err = (s1 + s0).abs() / s0.abs();
        println!("plane, slip {s0:.5} -> {s1:.5}: reversed within {err:.1e}");
        // measured: 2.0e-9 (the plane's normal does not turn)
        assert!(
            err < 1e-8,
            "on the plane the slip is reversed within {err:.1e}"
        );
        // pairs closing at 0.4 m/s
        for (a, ra, b, rb) in [
            (AL_ALLOY, 0.1, AL_ALLOY, 0.1),
            (COPPER, 0.1, AL_ALLOY, 0.05),
        ] {
            let s_max = 3.5 * MU * 0.4;
            // equal spins (surface speeds add): s0 = w (ra + rb)
            let w = frac * s_max / (ra + rb);
            let b0 = pair(a, ra, b, rb, 0.2, w, w);
            let m_eff = b0[0].mass() * b0[1].mass() / (b0[0].mass() + b0[1].mass());
            let tc = std::f64::consts::PI / (k_n / m_eff).sqrt();
            let (after, _) = impact(linear(k_n), &b0, false, tc / 1000.0);
            let (s0, s1) = (pair_slip(&b0[0], &b0[1]), pair_slip(&after[0], &after[1]));
            let err = (s1 + s0).abs() / s0.abs();
            println!("R {ra}/{rb}, slip {s0:.5} -> {s1:.5}: reversed within {err:.1e}");
            worst = worst.max(err);
        }
    }
    // measured: 2.1e-3 (the line of centres turns by about 1e-3 rad)
    assert!(worst < 4e-3, "the slip is not reversed: {worst:.1e}");
}

/// Two equal spheres spinning in opposite senses roll on each other like
/// meshed gears: no slip, no tangential force, and the spins come out as
/// they went in (Chung & Ooi's test 7 with opposite spins).
#[test]
fn spheres_spinning_like_gears_exchange_no_tangential_force() {
    let law = hertz_mindlin(AL_ALLOY, AL_ALLOY, 0.5);
    let b0 = pair(AL_ALLOY, 0.1, AL_ALLOY, 0.1, 0.2, 10.0, -10.0);
    assert_eq!(pair_slip(&b0[0], &b0[1]), 0.0);
    let (after, _) = impact(law, &b0, false, 1e-6);
    for (b, a) in b0.iter().zip(&after) {
        assert_eq!(a.w, b.w, "spin changed");
        assert_eq!((a.v.y, a.v.z), (0.0, 0.0), "tangential velocity appeared");
    }
}
