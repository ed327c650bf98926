//! Frictional, rotating grains against closed forms: slip to roll on a
//! plane (sphere and disc), rolling down an incline, oblique impacts in
//! gross sliding, angular momentum of a frictional gas, no energy gained
//! in grazing impacts, and rolling resistance stopping a rolling sphere.

use areia::contact::{
    ContactLaw, Damping, LawTable, Lever, NormalLaw, RollingLaw, TangentialDamping, TangentialLaw,
    TwistingLaw,
};
use areia::math::{Angular, D2, D3, Dim, Vector};
use areia::particles::{DISC_INERTIA, ParticleInit, Particles, SPHERE_INERTIA};
use areia::sim::{SimParams, Simulation, Touching};
use areia::wall::Wall;

const R: f64 = 0.01;
const RHO: f64 = 2500.0;
const KN: f64 = 1e5;
const G: f64 = 9.81;

fn mass() -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * R * R * R
}

/// A frictional law: linear normal spring with restitution 0.5, linear
/// tangential spring k_t = 2/7 k_n with a tangential dashpot, friction μ.
fn law(mu: f64) -> ContactLaw {
    let z = areia::contact::damping_ratio_from_restitution(0.5);
    ContactLaw {
        normal: NormalLaw::linear(KN, Damping::Ratio(z)),
        tangential: TangentialLaw {
            damping: TangentialDamping::MassScaled(2000.0),
            ..TangentialLaw::linear(2.0 / 7.0 * KN, mu)
        },
        rolling: RollingLaw::None,
        twisting: TwistingLaw::None,
    }
}

/// One particle resting on a floor (the plane through the origin, normal
/// along axis 1), at its static overlap m g / k_n, moving at `v0` along
/// axis 0, in a large box; gravity `g` (a vector).
fn on_floor<D: Dim>(law: ContactLaw, kappa: f64, v0: f64, g: D::Vector, dt: f64) -> Simulation<D> {
    let mut lo = D::Vector::splat(-1.0);
    lo.set(1, -0.5);
    let hi = D::Vector::splat(1.0);
    let mut prm = SimParams::<D>::new(lo, hi, dt, law);
    prm.laws = LawTable::uniform(law);
    prm.fields.gravity = g;
    let mut up = D::Vector::ZERO;
    up.set(1, 1.0);
    prm.walls = vec![Wall::new(D::Vector::ZERO, up).unwrap()];
    prm.skin = 0.002;
    let m = mass();
    let fn0 = -g.get(1) * m;
    let mut x = D::Vector::ZERO;
    x.set(1, R - fn0 / KN);
    let mut v = D::Vector::ZERO;
    v.set(0, v0);
    let mut p = Particles::new();
    let mut init = ParticleInit::new(x, R, m).with_vel(v);
    init.inertia = kappa * m * R * R;
    p.push(init);
    Simulation::new(prm, p).unwrap()
}

/// The angular velocity about the axis of rolling along 0 on a floor with
/// normal along 1 (z in 2D, −z in 3D: ω × (−R e_1) = +v e_0 needs ω = −v/R e_2).
fn roll_rate<D: Dim>(w: D::Angular) -> f64 {
    let a = w.to_array3();
    -a[2]
}

/// Slip to roll: the contact slides (a = −μ g, and the angular
/// acceleration μ g / (κ R)) until v − ωR = 0 at t* = κ v0 / ((1+κ) μ g),
/// then rolls at v_f = v0 / (1+κ). Returns the relative errors of v and ωR
/// at t*/2 (sliding), of v_f, and of ωR/v at 2 t* (rolling).
fn slip_to_roll<D: Dim>(kappa: f64) -> [f64; 4] {
    let (mu, v0, dt) = (0.3, 1.0, 1e-5);
    let mut g = D::Vector::ZERO;
    g.set(1, -G);
    let mut sim = on_floor::<D>(law(mu), kappa, v0, g, dt);
    assert!(sim.is_granular());
    let t_star = kappa * v0 / ((1.0 + kappa) * mu * G);
    let half = (0.5 * t_star / dt).round() as u64;
    sim.run(half).unwrap();
    let t = half as f64 * dt;
    let v = sim.particles.vel[0].get(0);
    let wr = roll_rate::<D>(sim.particles.omega[0]) * R;
    let dv_half = v / (v0 - mu * G * t) - 1.0;
    let dw_half = wr / (mu * G * t / kappa) - 1.0;
    sim.run(3 * half).unwrap();
    let v_end = sim.particles.vel[0].get(0);
    let w_end = roll_rate::<D>(sim.particles.omega[0]) * R;
    [
        dv_half,
        dw_half,
        v_end * (1.0 + kappa) / v0 - 1.0,
        w_end / v_end - 1.0,
    ]
}

#[test]
fn slip_to_roll_sphere_and_disc() {
    for (name, kappa, dim3) in [
        ("sphere 3D", SPHERE_INERTIA, true),
        ("sphere 2D", SPHERE_INERTIA, false),
        ("disc 2D", DISC_INERTIA, false),
    ] {
        let e = if dim3 {
            slip_to_roll::<D3>(kappa)
        } else {
            slip_to_roll::<D2>(kappa)
        };
        println!(
            "{name}: sliding v {:.2e}, omega R {:.2e}; rolling v_f {:.2e}, omega R / v {:.2e}",
            e[0], e[1], e[2], e[3]
        );
        // measured: 7e-13, 2e-13 (sliding), 1.1e-12 (v_f), 2e-16 (rolling)
        assert!(
            e[0].abs() < 5e-12 && e[1].abs() < 5e-12,
            "{name}: sliding {e:?}"
        );
        assert!(e[2].abs() < 5e-12, "{name}: v_f off by {}", e[2]);
        assert!(e[3].abs() < 1e-14, "{name}: not rolling: {}", e[3]);
    }
}

/// Down an incline of angle θ: rolls with a = g sinθ / (1+κ) while
/// tanθ < (1+κ)/κ μ, slides with a = g (sinθ − μ cosθ) beyond. Returns the
/// measured / expected acceleration − 1 and whether the contact slipped at
/// the end.
fn incline<D: Dim>(theta_deg: f64, mu: f64) -> (f64, f64) {
    let th = theta_deg.to_radians();
    let dt = 1e-5;
    let mut g = D::Vector::ZERO;
    g.set(0, G * th.sin());
    g.set(1, -G * th.cos());
    let mut sim = on_floor::<D>(law(mu), SPHERE_INERTIA, 0.0, g, dt);
    // the tangential spring loads from zero: let its transient decay
    sim.run(2000).unwrap();
    let (t1, v1) = (sim.time(), sim.particles.vel[0].get(0));
    sim.run(4000).unwrap();
    let (t2, v2) = (sim.time(), sim.particles.vel[0].get(0));
    let a = (v2 - v1) / (t2 - t1);
    let k = SPHERE_INERTIA;
    let rolls = th.tan() < (1.0 + k) / k * mu;
    let expect = if rolls {
        G * th.sin() / (1.0 + k)
    } else {
        G * (th.sin() - mu * th.cos())
    };
    let slip = v2 - roll_rate::<D>(sim.particles.omega[0]) * R;
    (a / expect - 1.0, slip)
}

#[test]
fn incline_rolls_below_and_slides_above_the_threshold() {
    // (7/2) mu = 1.05 for mu = 0.3: 46.4 degrees
    for (theta, rolls) in [(20.0, true), (40.0, true), (50.0, false), (60.0, false)] {
        let (e3, s3) = incline::<D3>(theta, 0.3);
        let (e2, s2) = incline::<D2>(theta, 0.3);
        println!("theta {theta}: a error 3D {e3:.2e} 2D {e2:.2e}, slip {s3:.2e} {s2:.2e}");
        // measured: 9e-14 rolling, 2e-13 sliding
        assert!(
            e3.abs() < 1e-12 && e2.abs() < 1e-12,
            "theta {theta}: {e3} {e2}"
        );
        assert_eq!(s3.abs() > 1e-3, !rolls, "theta {theta}: slip {s3}");
        assert_eq!(s2.abs() > 1e-3, !rolls, "theta {theta}: slip {s2}");
    }
}

/// Chung & Ooi (2011) test 4: an Al₂O₃ sphere (R = 2.5 mm, E = 380 GPa,
/// ν = 0.23, ρ = 4000 kg/m³) hits a flat wall of the same material at
/// 3.9 m/s and angle ψ from the normal; Hertz–Mindlin with μ = 0.092 and
/// e = 0.98. Returns (tan ψ, measured normal restitution, tangential
/// restitution v_t'/v_t, ω'R / v_n).
fn oblique_impact(psi_deg: f64, lever: Lever) -> (f64, f64, f64, f64) {
    let (r, e, nu, rho, v, mu) = (2.5e-3, 3.8e11, 0.23, 4000.0, 3.9, 0.092);
    let mat = areia::contact::Material {
        youngs_modulus: e,
        poisson_ratio: nu,
        restitution: 0.98,
        friction: mu,
        rolling_friction: 0.0,
    };
    let e_star = mat.effective_modulus(&mat);
    let g_star = mat.effective_shear_modulus(&mat);
    // clamped to repulsive, so that the normal impulse is the integral of
    // |F_n| (an attractive tail would still carry friction)
    let c = areia::contact::restitution_coefficient(0.25, 1.5, 0.98, true).unwrap();
    let law = ContactLaw {
        normal: NormalLaw {
            stiffness: areia::contact::Stiffness::Hertz { e_star },
            alpha: 0.25,
            beta: 1.5,
            damping: Damping::Sqrt(c),
            repulsive_only: true,
        },
        tangential: TangentialLaw {
            model: areia::contact::TangentialModel::Mindlin { g_star },
            lever,
            ..TangentialLaw::linear(0.0, mu)
        },
        rolling: RollingLaw::None,
        twisting: TwistingLaw::None,
    };
    let psi = psi_deg.to_radians();
    let m = rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let mut prm = SimParams::<D3>::new(
        glam::DVec3::splat(-0.01),
        glam::DVec3::splat(0.01),
        2e-8,
        law,
    );
    prm.walls = vec![Wall::new(glam::DVec3::ZERO, glam::DVec3::Y).unwrap()];
    prm.skin = 1e-4;
    let mut p = Particles::new();
    let (vt, vn) = (v * psi.sin(), v * psi.cos());
    p.push(
        ParticleInit::new(glam::DVec3::new(0.0, r + 1e-7, 0.0), r, m)
            .with_vel(glam::DVec3::new(vt, -vn, 0.0)),
    );
    let mut sim = Simulation::new(prm, p).unwrap();
    // the contact lasts about 8 µs: 400 steps; stop well after it
    for _ in 0..2000 {
        sim.step().unwrap();
    }
    assert_eq!(sim.sample().contacts, 0, "bounced off");
    let vel = sim.particles.vel[0];
    let w = sim.particles.omega[0];
    // rolling along +x on a floor of normal +y: omega along -z
    (psi.tan(), vel.y / vn, vel.x / vt, -w.z * r / vn)
}

#[test]
fn oblique_impacts_in_gross_sliding_follow_coulomb() {
    let (mu, kappa) = (0.092, SPHERE_INERTIA);
    for psi in [35.0, 45.0, 60.0, 75.0, 85.0] {
        let (tan, en, et, wr) = oblique_impact(psi, Lever::Radius);
        // sliding throughout: tan psi > (1+k)/k mu (1+e) (= 0.638, 32.5 deg)
        assert!(tan > (1.0 + kappa) / kappa * mu * (1.0 + en));
        let et_expect = 1.0 - mu * (1.0 + en) / tan;
        let wr_expect = mu * (1.0 + en) / kappa;
        println!(
            "psi {psi}: e_n {en:.6}, e_t {et:.6} (Coulomb {et_expect:.6}, diff {:.1e}), wR/v_n {wr:.6} ({wr_expect:.6}, diff {:.1e})",
            et - et_expect,
            wr - wr_expect
        );
        // measured 0.979994 .. 0.979997 at dt = t_c/400
        assert!((en - 0.98).abs() < 2e-5, "normal restitution {en}");
        assert!(
            (et - et_expect).abs() < 1e-13,
            "psi {psi}: e_t {et} vs {et_expect}"
        );
        assert!(
            (wr - wr_expect).abs() < 1e-13,
            "psi {psi}: wR {wr} vs {wr_expect}"
        );
    }
    // below the threshold the contact sticks before it ends: less spin
    // than the sliding formula gives
    for psi in [5.0, 15.0, 25.0] {
        let (_, en, _, wr) = oblique_impact(psi, Lever::Radius);
        assert!(wr < mu * (1.0 + en) / kappa, "psi {psi}: wR {wr}");
    }
}

/// A cluster of frictional, spinning, rolling-resisting grains colliding in
/// free space: total angular momentum Σ (x × m v + I ω) about the origin.
fn gas<D: Dim>(lever: Lever, steps: u64) -> (f64, f64, usize) {
    use rand_xoshiro::rand_core::{Rng, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
    let mut u = |a: f64, b: f64| a + (b - a) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let mut law = law(0.5);
    law.tangential.lever = lever;
    law.rolling = RollingLaw::Sds {
        k: 2e3,
        gamma: 0.5,
        mu: 0.1,
    };
    law.twisting = TwistingLaw::Marshall;
    let mut prm = SimParams::<D>::new(D::Vector::splat(-1.0), D::Vector::splat(1.0), 2e-6, law);
    prm.skin = 0.002;
    let mut p = Particles::<D>::new();
    let n_side = if D::DIM == 2 { 15 } else { 6 };
    for a in 0..n_side {
        for b in 0..n_side {
            for c in 0..(if D::DIM == 2 { 1 } else { n_side }) {
                let mut x = D::Vector::ZERO;
                x.set(0, (a as f64 - 7.0) * 0.021 + u(-0.002, 0.002));
                x.set(1, (b as f64 - 7.0) * 0.021 + u(-0.002, 0.002));
                if D::DIM == 3 {
                    x.set(2, (c as f64 - 3.0) * 0.021);
                }
                let mut v = D::Vector::ZERO;
                for d in 0..D::DIM {
                    v.set(d, u(-1.0, 1.0) - 0.5 * x.get(d) * 20.0);
                }
                let r = u(0.008, 0.0104);
                // a spin of up to 100 rad/s
                let w =
                    D::Angular::from_array3([u(-100.0, 100.0), u(-100.0, 100.0), u(-100.0, 100.0)]);
                p.push(
                    ParticleInit::new(x, r, RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
                        .with_vel(v)
                        .with_omega(w),
                );
            }
        }
    }
    let mut sim = Simulation::new(prm, p).unwrap();
    let l = |sim: &Simulation<D>| {
        let p = &sim.particles;
        let mut total = [0.0; 3];
        let mut scale = 0.0;
        for i in 0..p.len() {
            let lin = p.pos[i].cross(p.vel[i] * p.mass[i]).to_array3();
            let spin = (p.omega[i] * (1.0 / p.inv_inertia[i])).to_array3();
            for d in 0..3 {
                total[d] += lin[d] + spin[d];
                scale += lin[d].abs() + spin[d].abs();
            }
        }
        (total, scale)
    };
    let (l0, scale) = l(&sim);
    let mut contacts = 0;
    for _ in 0..steps {
        sim.step().unwrap();
        contacts = contacts.max(sim.peek_sample().contacts);
    }
    let (l1, _) = l(&sim);
    let dl = (0..3).map(|d| (l1[d] - l0[d]).abs()).fold(0.0, f64::max);
    assert_eq!(sim.escapes().len(), 0);
    (dl / scale, sim.energies().friction, contacts)
}

#[test]
fn angular_momentum_of_a_frictional_gas() {
    // with the contact point as lever (R − ξ/2 each, adding up to the
    // distance) the torques and x × F cancel pair by pair: conserved to
    // round-off; LAMMPS's lever R leaves (R₁ + R₂ − d) N × F_t = ξ N × F_t
    for (name, lever, dim3) in [
        ("2D contact point", Lever::ContactPoint, false),
        ("3D contact point", Lever::ContactPoint, true),
        ("2D radius", Lever::Radius, false),
        ("3D radius", Lever::Radius, true),
    ] {
        let (dl, friction, contacts) = if dim3 {
            gas::<D3>(lever, 3000)
        } else {
            gas::<D2>(lever, 3000)
        };
        println!(
            "{name}: |dL| / scale = {dl:.2e}, friction dissipated {friction:.3e} J, up to {contacts} contacts"
        );
        assert!(
            contacts > 20 && friction > 0.0,
            "{name}: frictional contacts happen"
        );
        if lever == Lever::ContactPoint {
            // measured 1.4e-15 .. 3.7e-15
            assert!(dl < 2e-14, "{name}: {dl}");
        } else {
            assert!(dl > 1e-9, "{name}: the lever R breaks the balance ({dl})");
        }
    }
}

/// Energy is never gained at a wall: an undamped normal spring (e = 1)
/// and an undamped tangential spring with Coulomb friction, impacts from
/// the normal to grazing, with and without backspin (LAMMPS's
/// `fix wall/gran hooke/history` gained up to 34 % at μ = 0.5 and 76°,
/// PR #5007).
#[test]
fn no_energy_gained_in_grazing_wall_impacts() {
    // the frictionless impacts (mu = 0) give the integrator's own error of
    // the discrete contact: a gain of up to 5.5e-7 at dt = t_c/1000; with
    // friction the largest is 1.6e-6 (lever R) and none with the contact
    // point as lever
    let mut worst: f64 = -1.0;
    let mut worst_ledger: f64 = 0.0;
    for mu in [0.0, 0.1, 0.5, 1.0] {
        for psi in [10.0, 45.0, 60.0, 70.0, 76.0, 80.0, 85.0, 88.0, 89.5] {
            for spin in [0.0, -50.0, 50.0] {
                for lever in [Lever::Radius, Lever::ContactPoint] {
                    let law = ContactLaw {
                        normal: NormalLaw::linear(KN, Damping::None),
                        tangential: TangentialLaw {
                            lever,
                            ..TangentialLaw::linear(2.0 / 7.0 * KN, mu)
                        },
                        rolling: RollingLaw::None,
                        twisting: TwistingLaw::None,
                    };
                    let psi_r: f64 = f64::to_radians(psi);
                    let mut prm = SimParams::<D3>::new(
                        glam::DVec3::splat(-1.0),
                        glam::DVec3::splat(1.0),
                        1e-6,
                        law,
                    );
                    prm.walls = vec![Wall::new(glam::DVec3::ZERO, glam::DVec3::Y).unwrap()];
                    prm.skin = 0.002;
                    let m = mass();
                    let v = glam::DVec3::new(psi_r.sin(), -psi_r.cos(), 0.0);
                    let mut p = Particles::new();
                    p.push(
                        ParticleInit::new(glam::DVec3::new(0.0, R + 1e-5, 0.0), R, m)
                            .with_vel(v)
                            .with_omega(glam::DVec3::new(0.0, 0.0, spin)),
                    );
                    let mut sim = Simulation::new(prm, p).unwrap();
                    let e0 = sim.energies();
                    let k0 = e0.kinetic + e0.rotational;
                    let mut n = 0;
                    while n < 200_000 {
                        sim.step().unwrap();
                        n += 1;
                        if sim.particles.pos[0].y > R + 2e-5 && sim.particles.vel[0].y > 0.0 {
                            break;
                        }
                    }
                    let e1 = sim.energies();
                    let k1 = e1.kinetic + e1.rotational;
                    let gain = (k1 - k0) / k0;
                    worst = worst.max(gain);
                    assert!(
                        gain < 5e-6,
                        "mu {mu} psi {psi} spin {spin} {lever:?}: kinetic energy gained {gain:e}"
                    );
                    // the ledger accounts for the loss
                    let total = (e1.total() - e0.total()) / k0;
                    worst_ledger = worst_ledger.max(total.abs());
                }
            }
        }
    }
    println!(
        "largest relative gain of kinetic energy: {worst:.2e}; ledger error {worst_ledger:.2e}"
    );
    // measured 5.5e-7
    assert!(worst_ledger < 2e-6, "ledger {worst_ledger:e}");
}

/// Rolling resistance stops a sphere rolling on a plane after
/// d = (1+κ) v0² / (2 μ_r g), at t = (1+κ) v0 / (μ_r g) (the rolling torque
/// μ_r R F_n dissipates μ_r m g v).
fn rolling_stop<D: Dim>(rolling: RollingLaw, mu_r: f64) -> (f64, f64) {
    let (v0, dt, kappa) = (0.2, 1e-5, SPHERE_INERTIA);
    let mut law = law(0.5);
    law.rolling = rolling;
    let mut g = D::Vector::ZERO;
    g.set(1, -G);
    let mut sim = on_floor::<D>(law, kappa, v0, g, dt);
    // start rolling: ω = v0 / R about the rolling axis (−z)
    sim.particles.omega[0] = D::Angular::from_array3([0.0, 0.0, -v0 / R]);
    sim.refresh();
    let x0 = sim.particles.pos[0].get(0);
    let t_stop = (1.0 + kappa) * v0 / (mu_r * G);
    sim.run((1.5 * t_stop / dt) as u64).unwrap();
    let d = sim.particles.pos[0].get(0) - x0;
    let d_expect = (1.0 + kappa) * v0 * v0 / (2.0 * mu_r * G);
    (d / d_expect - 1.0, sim.particles.vel[0].get(0).abs())
}

#[test]
fn rolling_resistance_stops_a_rolling_sphere() {
    let mu_r = 0.05;
    for (name, law) in [
        (
            "sds",
            RollingLaw::Sds {
                k: 1e4,
                gamma: 1.0,
                mu: mu_r,
            },
        ),
        ("constant torque", RollingLaw::ConstantTorque { mu: mu_r }),
    ] {
        let (e3, v3) = rolling_stop::<D3>(law, mu_r);
        let (e2, v2) = rolling_stop::<D2>(law, mu_r);
        println!("{name}: distance error 3D {e3:.2e}, 2D {e2:.2e}; final speed {v3:.1e} {v2:.1e}");
        // measured 7e-6 (sds), 9e-6 (constant torque)
        assert!(e3.abs() < 3e-5 && e2.abs() < 3e-5, "{name}: {e3} {e2}");
        assert!(v3 < 1e-3 && v2 < 1e-3, "{name}: stopped");
    }
}

/// A damped, frictional, rolling-resisting pile poured into a box of
/// analytic walls settles; the ledger (kinetic, rotational, potential,
/// elastic, spring energies, and what the dashpots, friction and rolling
/// resistance dissipated) closes.
fn pile<D: Dim>(steps: u64, rolling: bool) -> (f64, [f64; 3], f64) {
    use rand_xoshiro::rand_core::{Rng, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
    let mut u = |a: f64, b: f64| a + (b - a) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let mut law = law(0.4);
    if rolling {
        law.rolling = RollingLaw::Sds {
            k: 3e3,
            gamma: 0.2,
            mu: 0.1,
        };
        law.twisting = TwistingLaw::Marshall;
    }
    let l = 0.2;
    // dt = t_c/50 for the lightest pair (t_c = 4.2e-4 s)
    let mut prm = SimParams::<D>::new(D::Vector::ZERO, D::Vector::splat(l), 8e-6, law);
    prm.skin = 0.002;
    let mut g = D::Vector::ZERO;
    g.set(1, -G);
    prm.fields.gravity = g;
    prm.walls = areia::wall::BoxSide::all::<D>()
        .iter()
        .map(|s| s.plane(D::Vector::ZERO, D::Vector::splat(l)))
        .collect();
    let mut p = Particles::<D>::new();
    let (nx, nz) = if D::DIM == 2 { (8, 1) } else { (4, 4) };
    for a in 0..nx {
        for b in 0..10 {
            for c in 0..nz {
                let mut x = D::Vector::ZERO;
                x.set(0, 0.03 + a as f64 * 0.02 + u(-0.004, 0.004));
                x.set(1, 0.03 + b as f64 * 0.0165);
                if D::DIM == 3 {
                    x.set(2, 0.05 + c as f64 * 0.02 + u(-0.004, 0.004));
                }
                let mut v = D::Vector::ZERO;
                v.set(0, u(-0.3, 0.3));
                let r = u(0.006, 0.008);
                p.push(
                    ParticleInit::new(x, r, RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
                        .with_vel(v),
                );
            }
        }
    }
    let mut sim = Simulation::new(prm, p).unwrap();
    let e0 = sim.energies().total();
    let mut peak: f64 = 0.0;
    for _ in 0..steps {
        sim.step().unwrap();
        peak = peak.max(sim.energies().kinetic);
    }
    let e = sim.energies();
    assert_eq!(sim.escapes().len(), 0);
    let residual = (e.total() - e0) / e.all_dissipated();
    (
        residual,
        [e.dissipated, e.friction, e.rolling_dissipated],
        e.kinetic / peak,
    )
}

#[test]
fn ledger_closes_for_a_damped_frictional_pile() {
    for (name, rolling, dim3) in [
        ("2D friction", false, false),
        ("2D friction + rolling", true, false),
        ("3D friction", false, true),
        ("3D friction + rolling + twisting", true, true),
    ] {
        let (res, d, settled) = if dim3 {
            pile::<D3>(60_000, rolling)
        } else {
            pile::<D2>(60_000, rolling)
        };
        println!(
            "{name}: residual {res:.2e} of the dissipated energy; dashpot {:.3e} J, friction {:.3e} J, rolling {:.3e} J; KE / peak {settled:.1e}",
            d[0], d[1], d[2]
        );
        assert!(d[1] > 0.0, "friction dissipates");
        assert!(!rolling || d[2] > 0.0, "rolling resistance dissipates");
        assert!(settled < 1e-2, "{name}: settled ({settled})");
        assert!(res.abs() < 1e-3, "{name}: residual {res}");
    }
}

/// Walls bear the weight of a settled frictional pile: the loads of the
/// analytic walls and of a floor of frozen particles (`wall_loads`) add up
/// to m g, and the horizontal loads (side walls and the floor's friction)
/// cancel.
#[test]
fn walls_bear_the_weight_of_a_settled_pile() {
    use rand_xoshiro::rand_core::{Rng, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(2);
    let mut u = |a: f64, b: f64| a + (b - a) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let mut law = law(0.4);
    law.rolling = RollingLaw::Sds {
        k: 3e3,
        gamma: 0.2,
        mu: 0.1,
    };
    let l = 0.12;
    let mut prm = SimParams::<D2>::new(glam::DVec2::ZERO, glam::DVec2::splat(l), 8e-6, law);
    prm.skin = 0.002;
    prm.fields.gravity = glam::DVec2::new(0.0, -G);
    prm.walls = areia::wall::BoxSide::all::<D2>()
        .iter()
        .filter(|s| s.axis != 1 || s.upper)
        .map(|s| s.plane(glam::DVec2::ZERO, glam::DVec2::splat(l)))
        .collect();
    let mut p = Particles::<D2>::new();
    // the floor: touching frozen discs of wall 7
    for k in 0..16 {
        let mut f = ParticleInit::new(
            glam::DVec2::new(0.004 + 0.008 * k as f64, 0.004),
            0.004,
            1.0,
        )
        .frozen();
        f.wall = 7;
        p.push(f);
    }
    let mut weight = 0.0;
    for a in 0..6 {
        for b in 0..6 {
            let r = u(0.005, 0.007);
            let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
            weight += m * G;
            p.push(ParticleInit::new(
                glam::DVec2::new(
                    0.012 + 0.018 * a as f64 + u(-0.002, 0.002),
                    0.02 + 0.016 * b as f64,
                ),
                r,
                m,
            ));
        }
    }
    let mut sim = Simulation::new(prm, p).unwrap();
    // before the pile lands every wall is listed, unloaded (a row for each
    // wall in walls.csv from the first step)
    let (planes0, groups0) = sim.wall_loads();
    assert_eq!(planes0.len(), 3);
    assert_eq!(groups0.len(), 1);
    assert_eq!((groups0[0].0, groups0[0].1.contacts), (7, 0));
    assert_eq!(groups0[0].1.force, glam::DVec2::ZERO);
    assert!(planes0.iter().all(|l| l.contacts == 0));
    sim.run(120_000).unwrap();
    assert!(
        sim.energies().kinetic < 1e-12,
        "settled: {}",
        sim.energies().kinetic
    );
    let (planes, groups) = sim.wall_loads();
    assert_eq!(groups.len(), 1);
    assert_eq!(groups[0].0, 7);
    let fy: f64 = planes.iter().map(|l| l.force.y).sum::<f64>() + groups[0].1.force.y;
    let fx: Vec<f64> = planes.iter().map(|l| l.force.x).collect();
    println!(
        "weight {weight:.6e} N, walls bear {:.6e} N (rel {:.1e}); side walls {fx:?}",
        -fy,
        -fy / weight - 1.0
    );
    assert!(groups[0].1.contacts > 5);
    // measured 1.8e-14
    assert!((-fy / weight - 1.0).abs() < 1e-12, "{fy} vs {weight}");
    let sum_x: f64 = fx.iter().sum::<f64>() + groups[0].1.force.x;
    assert!(
        sum_x.abs() < 1e-12 * weight,
        "horizontal loads cancel: {sum_x}"
    );
    // the contact network (force chains): one record per touching contact,
    // each particle in equilibrium under its contacts and its weight
    let contacts = sim.contacts();
    assert_eq!(contacts.len(), sim.sample().contacts);
    let p = &sim.particles;
    let mut net = vec![glam::DVec2::ZERO; p.len()];
    let mut on_walls = glam::DVec2::ZERO;
    for c in &contacts {
        assert!(c.overlap > 0.0 && c.f_n < 0.0, "{c:?}");
        assert!((c.normal.length() - 1.0).abs() < 1e-15);
        assert!(c.tangential.dot(c.normal).abs() <= 1e-12 * c.tangential.length());
        assert!((c.force - (c.normal * c.f_n + c.tangential)).length() <= 1e-15 * c.force.length());
        net[c.a] += c.force;
        match c.b {
            Touching::Particle(b) if p.inv_mass[b] > 0.0 => net[b] -= c.force,
            _ => on_walls -= c.force,
        }
    }
    let mut worst: f64 = 0.0;
    for (i, f) in net.iter().enumerate() {
        if p.inv_mass[i] > 0.0 {
            let w = p.mass[i] * G;
            worst = worst.max((*f + glam::DVec2::new(0.0, -w)).length() / w);
        }
    }
    println!(
        "{} contacts; worst particle imbalance {worst:.1e} of its weight; walls bear {:.6e} N",
        contacts.len(),
        -on_walls.y
    );
    // measured 3.2e-13
    assert!(worst < 1e-12, "particles in equilibrium: {worst}");
    assert!((-on_walls.y / weight - 1.0).abs() < 1e-12);
}

/// The stress in slabs of a frictional layer at rest on a rough base under
/// gravity tilted by θ (periodic along the slope). Exactly, at any state:
/// each slab's contact stress is the mean over its thickness of the force
/// the contacts across a plane exert on everything above it (the sum of
/// the contact forces on the particles whose centres are above the plane).
/// At rest that force is the weight above the plane, so σ_xy/σ_yy is
/// −tan θ in every slab (pushed down the slope, +x), up to the particles
/// momentarily off their contacts and the layer's slow ringing (measured
/// 0.6 %).
#[test]
fn slab_stress_carries_the_weight_of_a_tilted_layer() {
    let text = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.16, 0.2]
periodic = ["x"]
[time]
dt = 1e-5
steps = 150000
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.1
friction = 0.5
rolling = "sds"
rolling_friction = 0.2
k_roll = 2e3
gamma_roll = 0.05
[body_forces]
gravity = [2.0394968687894017, -9.5956433089834]
[[walls]]
kind = "particles"
sides = ["y_min"]
spacing = 0.008
radius = 0.004
[[particles]]
source = "random"
region_min = [0.0, 0.012]
region_max = [0.16, 0.19]
count = 200
radius_range = [0.0035, 0.0045]
density = 2500.0
mass_model = "sphere"
seed = 3
"#;
    let areia::scenario::AnyScenario::D2(setup) =
        areia::scenario::load_str(text, "layer.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!()
    };
    let mut sim = setup.simulation().unwrap();
    sim.run(150_000).unwrap();
    let tan = 12.0_f64.to_radians().tan();
    let p = &sim.particles;
    let ke = sim.energies().kinetic;
    assert!(ke < 1e-9, "at rest: KE {ke}");
    // the contact force on each particle
    let mut net = vec![glam::DVec2::ZERO; p.len()];
    for c in sim.contacts() {
        net[c.a] += c.force;
        if let Touching::Particle(b) = c.b {
            net[b] -= c.force;
        }
    }
    let (bins, width) = (24, 0.16);
    let slabs = areia::measure::slab_stress(&sim, 1, bins).unwrap();
    let top = p.pos.iter().map(|x| x.y).fold(0.0, f64::max);
    let (mut exact, mut worst): (f64, f64) = (0.0, 0.0);
    let mut inside = 0;
    for s in &slabs {
        if s.lo < 0.008 {
            continue; // the base's centres lie in the first slab
        }
        // ∫ over the slab of the force on what lies above each plane
        let mut t = glam::DVec2::ZERO;
        for (f, x) in net.iter().zip(&p.pos) {
            t += *f * (x.y.min(s.hi) - s.lo).max(0.0);
        }
        let v = (s.hi - s.lo) * width;
        let c = s.contact;
        let scale = t.length() / v;
        exact = exact
            .max((c[0][1] - t.x / v).abs() / scale.max(1e-300))
            .max((c[1][1] - t.y / v).abs() / scale.max(1e-300));
        println!(
            "y {:.3}..{:.3}: sxy/syy {:+.6} syy {:.3e} Pa m, solid fraction {:.2}",
            s.lo,
            s.hi,
            c[0][1] / c[1][1],
            c[1][1],
            s.solid_fraction
        );
        if s.hi <= top - 0.01 {
            inside += 1;
            worst = worst.max((c[0][1] / c[1][1] + tan).abs() / tan);
        }
    }
    println!(
        "slab stress vs the forces across its planes: {exact:.1e}; |sxy/syy + tan| / tan {worst:.1e} over {inside} slabs"
    );
    assert!(inside >= 4);
    // measured 9e-16 (round-off)
    assert!(exact < 1e-14, "{exact}");
    // measured 6.0e-3
    assert!(worst < 1e-2, "{worst}");
}

/// A belt: the floor (an analytic wall) moves in its own plane at `u`
/// under a particle at rest. In the belt's frame the particle slides back
/// at −u and rolls after t* = κ u / ((1+κ) μ g); in the lab it ends at
/// v_f = κ u / (1+κ) (2u/7 for a sphere, u/3 for a disc) with its contact
/// point moving with the belt. Returns the relative errors of v at t*/2
/// (v = μ g t), of v_f, and of the contact point's velocity (v − ωR) / u
/// at 2 t*, and the ledger's residual over the belt's work.
fn belt<D: Dim>(kappa: f64) -> [f64; 4] {
    let (mu, u, dt) = (0.3, 1.0, 1e-5);
    let mut g = D::Vector::ZERO;
    g.set(1, -G);
    let mut lo = D::Vector::splat(-1.0);
    lo.set(1, -0.5);
    let mut prm = SimParams::<D>::new(lo, D::Vector::splat(1.0), dt, law(mu));
    prm.fields.gravity = g;
    let (mut up, mut along) = (D::Vector::ZERO, D::Vector::ZERO);
    up.set(1, 1.0);
    along.set(0, u);
    prm.walls = vec![
        Wall::new(D::Vector::ZERO, up)
            .unwrap()
            .moving(along, D::Vector::ZERO, 0.0),
    ];
    prm.skin = 0.002;
    let m = mass();
    let mut x = D::Vector::ZERO;
    x.set(1, R - G * m / KN);
    let mut p = Particles::new();
    let mut init = ParticleInit::new(x, R, m);
    init.inertia = kappa * m * R * R;
    p.push(init);
    let mut sim = Simulation::new(prm, p).unwrap();
    let e0 = sim.energies().total();
    let t_star = kappa * u / ((1.0 + kappa) * mu * G);
    let half = (0.5 * t_star / dt).round() as u64;
    sim.run(half).unwrap();
    let v = sim.particles.vel[0].get(0);
    let dv_half = v / (mu * G * half as f64 * dt) - 1.0;
    sim.run(3 * half).unwrap();
    let v_end = sim.particles.vel[0].get(0);
    let wr = roll_rate::<D>(sim.particles.omega[0]) * R;
    let e = sim.energies();
    assert!(e.wall_work > 0.0, "the belt drives the particle");
    [
        dv_half,
        v_end * (1.0 + kappa) / (kappa * u) - 1.0,
        (v_end - wr) / u - 1.0,
        (e.total() - e0) / e.wall_work,
    ]
}

#[test]
fn a_belt_drives_a_particle_to_rolling() {
    for (name, kappa, dim3) in [
        ("sphere 3D", SPHERE_INERTIA, true),
        ("disc 2D", DISC_INERTIA, false),
    ] {
        let e = if dim3 {
            belt::<D3>(kappa)
        } else {
            belt::<D2>(kappa)
        };
        println!(
            "{name}: sliding v {:.2e}; v_f {:.2e}; contact point - belt {:.2e}; ledger residual {:.2e} of the belt's work",
            e[0], e[1], e[2], e[3]
        );
        // measured 9e-14, 1.8e-13, 0 and 1.3e-9
        assert!(e[0].abs() < 1e-12, "{name}: sliding {e:?}");
        assert!(e[1].abs() < 1e-12, "{name}: v_f {e:?}");
        assert!(e[2].abs() < 1e-14, "{name}: not rolling on the belt {e:?}");
        assert!(e[3].abs() < 5e-9, "{name}: ledger {e:?}");
    }
}

/// A shaker: a frictional bed on a floor that oscillates vertically (1 mm,
/// twice the half skin, at 15 Hz: the list is rebuilt as the floor
/// moves), under a lid coming down at 5 cm/s. The walls' work enters the
/// ledger, which still closes (measured 1.1e-4 of the energy moved); no
/// particle falls through the moving floor; the floor carries the bed.
#[test]
fn moving_walls_keep_the_ledger_closed() {
    let text = r#"
dimension = 2
[box]
min = [0.0, -0.01]
max = [0.1, 0.2]
[time]
dt = 5e-6
steps = 60000
[search]
skin = 0.001
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.3
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "x_max"]
[[walls]]
kind = "plane"
point = [0.0, 0.0]
normal = [0.0, 1.0]
amplitude = [0.0, 0.001]
frequency = 15.0
[[walls]]
kind = "plane"
point = [0.0, 0.12]
normal = [0.0, -1.0]
velocity = [0.0, -0.05]
[[particles]]
source = "random"
region_min = [0.0, 0.002]
region_max = [0.1, 0.11]
count = 100
radius_range = [0.0035, 0.0045]
density = 2500.0
mass_model = "sphere"
seed = 8
"#;
    let areia::scenario::AnyScenario::D2(setup) =
        areia::scenario::load_str(text, "piston.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!()
    };
    let mut sim = setup.simulation().unwrap();
    let e0 = sim.energies().total();
    let builds = sim.list_builds();
    sim.run(60_000).unwrap();
    let e = sim.energies();
    let (planes, _) = sim.wall_loads();
    let floor = -planes[2].force.y;
    let scale = e.wall_work.abs() + e.all_dissipated();
    let residual = (e.total() - e0) / scale;
    println!(
        "wall work {:.4e} J, dissipated {:.4e} J, residual {residual:.2e}; floor load {floor:.3e} N; {} list builds; escaped {}",
        e.wall_work,
        e.all_dissipated(),
        sim.list_builds() - builds,
        sim.escapes().len()
    );
    assert_eq!(sim.escapes().len(), 0);
    assert!(e.wall_work > 0.0 && e.all_dissipated() > 0.0);
    assert!(floor > 0.0, "the floor carries the bed: {floor}");
    assert!(sim.list_builds() - builds > 10);
    assert!(residual.abs() < 5e-4, "{residual}");
}

/// Janssen: in a 2D slot between rough walls of frozen particles (width
/// W = 5 cm, about 12 grains), a frictional column whose floor is lowered
/// slowly (2 mm/s, so that the walls' friction is mobilised, as in the
/// Vanel–Clément experiments) carries its weight near the top as a liquid
/// would (σ_yy ≈ γ z at a depth of W) and deep down saturates (σ_yy stops growing, far
/// below γ z): the walls carry the rest. The saturated stress gives the
/// Janssen coefficient K = γ W / (2 μ_w σ_∞), which lies in the usual
/// range. (The measured profile bends more sharply than Janssen's
/// exponential; its form is not asserted.)
#[test]
fn a_slot_saturates_as_janssen_says() {
    let text = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.05, 0.8]
[time]
dt = 4e-6
steps = 150000
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.2
friction = 0.5
rolling = "sds"
rolling_friction = 0.1
k_roll = 1e2
gamma_roll = 0.0005
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "particles"
sides = ["x_min", "x_max"]
spacing = 0.003
radius = 0.0015
[[walls]]
kind = "box"
sides = ["y_min"]
velocity = [0.0, -0.002]

[[particles]]
source = "random"
region_min = [0.0035, 0.0035]
region_max = [0.0465, 0.68]
count = 900
radius_range = [0.0018, 0.0022]
density = 2500.0
mass_model = "sphere"
seed = 11
"#;
    let areia::scenario::AnyScenario::D2(setup) =
        areia::scenario::load_str(text, "janssen.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!()
    };
    let mut sim = setup.simulation().unwrap();
    sim.run(150_000).unwrap();
    assert_eq!(sim.escapes().len(), 0);
    let p = &sim.particles;
    let (w, mu) = (0.05, 0.5);
    let floor = sim.params().walls[0].point.y;
    let mobile: Vec<usize> = (0..p.len()).filter(|&i| p.inv_mass[i] > 0.0).collect();
    let top = mobile
        .iter()
        .map(|&i| p.pos[i].y + p.radius[i])
        .fold(0.0, f64::max);
    let weight: f64 = mobile.iter().map(|&i| p.mass[i] * G).sum();
    // weight per unit area (2D: N/m^2), over the column
    let gamma = weight / (w * (top - floor));
    let slabs = areia::measure::slab_stress(&sim, 1, 80).unwrap();
    let at = |depth: f64| -> f64 {
        // mean sigma_yy of the slabs within 5 mm of this depth
        let y = top - depth;
        let near: Vec<f64> = (slabs.iter())
            .filter(|s| (0.5 * (s.lo + s.hi) - y).abs() <= 0.005)
            .map(|s| s.contact[1][1])
            .collect();
        near.iter().sum::<f64>() / near.len() as f64
    };
    let (shallow, mid, deep) = (at(w), at(2.5 * w), at(4.5 * w));
    let k = gamma * w / (2.0 * mu * deep);
    println!(
        "gamma {gamma:.2} N/m^2, column {:.3} m; sigma_yy at W {shallow:.3} (hydrostatic {:.3}), at 2.5 W {mid:.3} ({:.3}), at 4.5 W {deep:.3} ({:.3}); K {k:.3}",
        top - floor,
        gamma * w,
        gamma * 2.5 * w,
        gamma * 4.5 * w
    );
    assert!(top - floor > 5.5 * w, "a tall column");
    // near the top, a liquid's pressure (measured 8 % below)
    assert!((shallow / (gamma * w) - 1.0).abs() < 0.2, "{shallow}");
    // deep down, saturated (measured deep / mid 0.83), well below it
    // (0.42 of gamma z; Janssen with K = 0.5 gives 0.38)
    assert!(deep < 1.2 * mid, "saturates: {mid} -> {deep}");
    assert!(deep < 0.5 * gamma * 4.5 * w, "{deep}");
    // measured 0.53
    assert!((0.3..0.8).contains(&k), "Janssen K {k}");
}

/// Janssen in 3D: a frictional column poured into a vertical cylinder
/// (an analytic wall of radius 15 mm, W = 30 mm, about six grains
/// across; 1300 grains, 7.6 W tall) and settled on a floor at rest, until
/// the floor and the wall carry its weight within 1e-3. With the grains'
/// friction on the wall (μ_w = 0.5) the vertical stress σ_zz, from the
/// slabs' contacts, is a liquid's near the top (measured 1.001 of γ z at
/// a depth of W; bound ±20 %) and saturates deep down: 0.754 of γ z at
/// 4.5 W (bound 0.8), growing from 4 W to 6 W by a factor of 0.963 where a
/// liquid's would grow by 1.5 (bound 1.2). Janssen's
/// σ = σ_∞ (1 − e^{−z/λ}) fits the profile down to 6.5 W within 4.7 % of
/// σ_∞ (RMS; bound 8 %), and its λ = W / (4 μ_w K) gives μ_w K = 0.094:
/// in a poured bed the wall's friction is only partly mobilised (the 2D
/// slot's test lowers its floor to mobilise it). The wall carries 48 % of
/// the weight (bound > 40 %). With a smooth wall (μ_w = 0) the same column
/// is hydrostatic: σ_zz at 4.5 W is 0.990 of γ z (bound ±5 %), the floor
/// carrying all the weight.
#[test]
fn a_cylinder_saturates_as_janssen_says() {
    /// The settled column with the wall's friction `mu_w`: σ_zz against
    /// depth (every 5 mm from the top, N/m²), γ (N/m³), the floor's share
    /// of the weight.
    fn column(mu_w: f64) -> (Vec<(f64, f64)>, f64, f64) {
        let damped = if mu_w > 0.0 { "gamma_t = 2000.0" } else { "" };
        let text = format!(
            r#"
dimension = 3
[box]
min = [-0.016, -0.016, -0.01]
max = [0.016, 0.016, 0.3]
[time]
dt = 8e-6
steps = 120000
[search]
skin = 0.0006
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.2
friction = 0.5
gamma_t = 2000.0
rolling = "sds"
rolling_friction = 0.1
k_roll = 1e2
gamma_roll = 0.0005
[contact.wall]
law = "linear"
k_r = 1e4
restitution = 0.2
friction = {mu_w}
{damped}
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "cylinder"
point = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
radius = 0.015
[[walls]]
kind = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[insert]]
region_min = [-0.0095, -0.0095, 0.2]
region_max = [0.0095, 0.0095, 0.29]
rate = 3000.0
count = 1300
radius_range = [0.0022, 0.0028]
density = 2500.0
velocity = [0.0, 0.0, -0.5]
seed = 4
interval = 0.004
[[particles]]
source = "list"
particles = [{{ pos = [0.0, 0.0, 0.0026] }}]
radius = 0.0025
density = 2500.0
"#
        );
        let areia::scenario::AnyScenario::D3(setup) =
            areia::scenario::load_str(&text, "janssen3d.toml", std::path::Path::new(".")).unwrap()
        else {
            panic!()
        };
        let mut sim = setup.simulation().unwrap();
        // poured by 0.45 s, at rest by 0.96 s or, with the smooth wall,
        // whose column rings longer, a little later: at rest means the
        // floor and the wall carry the weight within 1e-3
        sim.run(120_000).unwrap();
        assert_eq!(sim.inserted(), vec![1300]);
        let weight: f64 = sim.particles.mass.iter().map(|m| m * G).sum();
        let unbalanced =
            |s: &Simulation<D3>| s.particles.force.iter().map(|f| f.z).sum::<f64>().abs();
        let mut extra = 0;
        for _ in 0..20 {
            if unbalanced(&sim) < 1e-3 * weight {
                break;
            }
            sim.run(10_000).unwrap();
            extra += 10_000;
        }
        println!("mu_w {mu_w}: at rest after {extra} steps more");
        assert!(
            unbalanced(&sim) < 1e-3 * weight,
            "at rest: {}",
            unbalanced(&sim) / weight
        );
        assert_eq!(sim.escapes().len(), 0);
        let p = &sim.particles;
        let top = (0..p.len())
            .map(|i| p.pos[i].z + p.radius[i])
            .fold(0.0, f64::max);
        let area = std::f64::consts::PI * 0.015 * 0.015;
        let gamma = weight / (area * top);
        // slab_stress divides by the box's cross-section; the bed fills
        // the cylinder's
        let box_area = 0.032 * 0.032;
        let slabs = areia::measure::slab_stress(&sim, 2, 62).unwrap();
        let at = |depth: f64| -> f64 {
            let z = top - depth;
            let near: Vec<f64> = (slabs.iter())
                .filter(|s| (0.5 * (s.lo + s.hi) - z).abs() <= 0.005)
                .map(|s| s.contact[2][2] * box_area / area)
                .collect();
            near.iter().sum::<f64>() / near.len() as f64
        };
        let profile = (1..=39)
            .map(|k| 0.005 * k as f64)
            .map(|d| (d, at(d)))
            .collect();
        let (planes, _) = sim.wall_loads();
        let floor = -planes[1].force.z / weight;
        (profile, gamma, floor)
    }
    let w = 0.03;
    let sigma = |prof: &[(f64, f64)], depth: f64| {
        prof.iter()
            .min_by(|a, b| (a.0 - depth).abs().total_cmp(&(b.0 - depth).abs()))
            .unwrap()
            .1
    };
    let (rough, gamma, floor) = column(0.5);
    let (shallow, deep) = (sigma(&rough, w), sigma(&rough, 4.5 * w));
    let growth = sigma(&rough, 6.0 * w) / sigma(&rough, 4.0 * w);
    // Janssen's exponential, least squares: σ_∞ linear for each λ
    let fit: Vec<&(f64, f64)> = rough.iter().filter(|p| p.0 <= 6.5 * w).collect();
    let (mut best, mut lambda, mut s_inf) = (f64::INFINITY, 0.0, 0.0);
    for k in 1..=4000 {
        let l = 0.0001 * k as f64;
        let f: Vec<f64> = fit.iter().map(|p| 1.0 - (-p.0 / l).exp()).collect();
        let s = fit.iter().zip(&f).map(|(p, f)| p.1 * f).sum::<f64>()
            / f.iter().map(|f| f * f).sum::<f64>();
        let r = fit
            .iter()
            .zip(&f)
            .map(|(p, f)| (p.1 - s * f).powi(2))
            .sum::<f64>();
        if r < best {
            (best, lambda, s_inf) = (r, l, s);
        }
    }
    let rms = (best / fit.len() as f64).sqrt() / s_inf;
    let mu_k = w / (4.0 * lambda);
    println!(
        "rough wall: gamma {gamma:.0} N/m^3; sigma_zz at W {shallow:.0} ({:.3} of gamma z), at 4.5 W {deep:.0} ({:.3}); 4 W -> 6 W x{growth:.3}; Janssen fit sigma_inf {s_inf:.0}, lambda {lambda:.4} m, mu_w K {mu_k:.3}, rms {rms:.1e}; floor carries {floor:.3}",
        shallow / (gamma * w),
        deep / (gamma * 4.5 * w)
    );
    assert!((shallow / (gamma * w) - 1.0).abs() < 0.2, "{shallow}");
    assert!(deep < 0.8 * gamma * 4.5 * w, "{deep}");
    assert!(growth < 1.2, "saturates: {growth}");
    assert!(rms < 0.08, "Janssen's form: {rms}");
    assert!(floor < 0.6, "the wall carries a share: floor {floor}");
    // the control: a smooth wall carries nothing, the column is a liquid's
    let (smooth, gamma, floor) = column(0.0);
    let deep = sigma(&smooth, 4.5 * w) / (gamma * 4.5 * w);
    println!("smooth wall: sigma_zz at 4.5 W {deep:.3} of gamma z; floor carries {floor:.4}");
    assert!((deep - 1.0).abs() < 0.05, "{deep}");
    assert!((floor - 1.0).abs() < 2e-3, "{floor}");
}
