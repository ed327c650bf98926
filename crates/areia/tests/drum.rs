//! Spinning walls: a ball rolling on a turntable (closed form: its centre
//! circles at 2/7 of the turntable's angular velocity), and a rotating
//! drum whose bed tilts to a dynamic angle of repose that rises with the
//! friction and the speed, with the energy ledger closing against the
//! drum's work; a radial bounce on a cylinder is a bounce on a plane.

use areia::math::{D2, D3};
use areia::measure::bed_angle;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;
use glam::{DVec2, DVec3};

fn sim2(text: &str) -> Simulation<D2> {
    let AnyScenario::D2(s) = load_str(text, "drum.toml", std::path::Path::new(".")).unwrap() else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

fn sim3(text: &str) -> Simulation<D3> {
    let AnyScenario::D3(s) = load_str(text, "drum.toml", std::path::Path::new(".")).unwrap() else {
        panic!("3D expected")
    };
    s.simulation().unwrap()
}

/// A solid sphere rolling without slipping on a turntable (a plane wall
/// spinning about its normal) at Ω
/// moves, in the lab frame, on a circle at angular velocity 2Ω/7
/// (I/(I + m a²) Ω with I = 2/5 m a²), whatever its start. Here it starts
/// at rest 0.1 m from the axis, slips for about 12 ms, then rolls: the
/// heading of its velocity turns at 2Ω/7 and its speed stays constant.
#[test]
fn a_ball_on_a_turntable_circles_at_two_sevenths_of_its_spin() {
    let omega = 2.0;
    let text = format!(
        r#"
dimension = 3
[box]
min = [-0.5, -0.5, -0.05]
max = [0.5, 0.5, 0.2]
[time]
dt = 2e-5
duration = 4.0
[search]
skin = 0.2
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.5
friction = 0.5
gamma_t = 2000.0
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
angular_velocity = {omega}
[[particles]]
source = "list"
particles = [{{ pos = [0.1, 0.0, 0.01] }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#
    );
    let mut sim = sim3(&text);
    let dt = sim.params().dt;
    let heading = |v: DVec3| v.y.atan2(v.x);
    // rolling by 0.5 s; then the heading over 3 s
    sim.run((0.5 / dt) as u64).unwrap();
    let (v0, t0) = (sim.particles.vel[0], sim.time());
    let mut turned = 0.0;
    let mut last = heading(v0);
    let mut speeds = vec![v0.truncate().length()];
    for _ in 0..30 {
        sim.run((0.1 / dt).round() as u64).unwrap();
        let h = heading(sim.particles.vel[0]);
        let mut d = h - last;
        d -= std::f64::consts::TAU * (d / std::f64::consts::TAU).round();
        turned += d;
        last = h;
        speeds.push(sim.particles.vel[0].truncate().length());
    }
    let rate = turned / (sim.time() - t0);
    let err = rate / (2.0 / 7.0 * omega) - 1.0;
    let (smin, smax) = speeds
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
    eprintln!("turntable: rate {rate} err {err:e}, speed {smin}..{smax}");
    // measured: 3.4e-8
    assert!(
        err.abs() < 3e-7,
        "orbit rate {rate} rad/s, 2Ω/7 = {}",
        2.0 / 7.0 * omega
    );
    // its speed is 2/7 of the turntable's under it at the start (the
    // slip to roll of a sphere on a belt), 1.1e-5 below at worst
    let v = 2.0 / 7.0 * omega * 0.1;
    assert!(
        (smin / v - 1.0).abs() < 5e-5 && (smax / v - 1.0).abs() < 5e-5,
        "speed {smin}..{smax} m/s, 2 Ω ρ0 / 7 = {v}"
    );
}

/// The shipped 2D drum with friction `mu`, spin `omega`, the random
/// source's `seed` and the text `edits`: the bed's
/// mean tilt over 1.5..3 s (degrees), the ledger's drift over the
/// drum's work, and the relative difference between the drum's work over
/// 1.5..3 s in the ledger and the motor's, ∫ −τ ω dt from the drum's
/// torque about its axis (`walls.csv`) sampled every 0.25 ms.
fn drum_angle(mu: f64, omega: f64, seed: u64, edits: &[(&str, &str)]) -> (f64, f64, f64) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/drum_2d.toml"
    ))
    .unwrap()
    .replace("friction = 0.5", &format!("friction = {mu}"))
    .replace(
        "angular_velocity = 3.0",
        &format!("angular_velocity = {omega}"),
    )
    .replace("seed = 3", &format!("seed = {seed}"))
    .replace("duration = 4.0", "duration = 3.0");
    let text = edits.iter().fold(text, |t, (a, b)| t.replace(a, b));
    let mut sim = sim2(&text);
    let dt = sim.params().dt;
    let e0 = sim.energies().total();
    sim.run((1.5 / dt) as u64).unwrap();
    let mut sum = 0.0;
    let n = 30;
    let w0 = sim.energies().wall_work;
    let mut power = 0.0;
    let chunk = (0.05 / dt).round() as u64;
    for _ in 0..n {
        for _ in 0..200 {
            sim.run(chunk / 200).unwrap();
            // the motor's power: minus the particles' torque on the drum
            // about its axis times its spin
            power -= sim.wall_loads().0[0].torque * omega / 200.0;
        }
        let a = bed_angle(
            &sim.particles,
            DVec2::ZERO,
            DVec2::ZERO,
            DVec2::new(0.0, -9.81),
        )
        .unwrap();
        sum += a.to_degrees();
    }
    let e = sim.energies();
    let by_torque = power * (chunk as f64 * dt);
    assert_eq!(sim.escapes().len(), 0);
    (
        sum / n as f64,
        (e.total() - e0) / e.wall_work,
        by_torque / (e.wall_work - w0) - 1.0,
    )
}

/// The shipped 2D drum (200 discs, μ = 0.5, μ_roll = 0.1, 3 rad/s,
/// Froude number 0.046: rolling) tilts its bed to a dynamic angle of
/// repose that rises with the friction, the rolling friction and the
/// speed, and does not depend on the packing's seed; the ledger closes
/// against the drum's work in every run. Measured (degrees): μ 0.2 /
/// 0.5 / 0.8: 22.4 / 27.6 / 30.2; another seed 27.2; μ_roll 0.3: 31.0;
/// 6 rad/s: 30.2; ledger residuals at most 1.4e-3 of the drum's work
/// (3.0e-4 at half the step: second order); the drum's torque accounts
/// for its work.
#[test]
fn a_drum_bed_tilts_more_with_friction_and_speed() {
    let runs = [
        drum_angle(0.2, 3.0, 3, &[]),
        drum_angle(0.5, 3.0, 3, &[]),
        drum_angle(0.8, 3.0, 3, &[]),
        drum_angle(0.5, 3.0, 4, &[]),
        drum_angle(
            0.5,
            3.0,
            3,
            &[("rolling_friction = 0.1", "rolling_friction = 0.3")],
        ),
        drum_angle(0.5, 6.0, 3, &[]),
    ];
    eprintln!("drum angles (deg) and ledger residuals: {runs:?}");
    let a: Vec<f64> = runs.iter().map(|r| r.0).collect();
    // a rolling bed of frictional discs: between 24 and 31 degrees
    assert!(
        (24.0..31.0).contains(&a[1]),
        "angle {:.2} deg at mu = 0.5",
        a[1]
    );
    assert!(
        a[0] + 3.0 < a[1],
        "mu 0.2 -> 0.5: {:.2} -> {:.2}",
        a[0],
        a[1]
    );
    assert!(
        a[1] + 1.5 < a[2],
        "mu 0.5 -> 0.8: {:.2} -> {:.2}",
        a[1],
        a[2]
    );
    assert!(
        (a[3] - a[1]).abs() < 1.5,
        "seeds: {:.2} and {:.2}",
        a[1],
        a[3]
    );
    assert!(
        a[1] + 1.5 < a[4],
        "mu_roll 0.1 -> 0.3: {:.2} -> {:.2}",
        a[1],
        a[4]
    );
    assert!(
        a[1] + 1.5 < a[5],
        "3 -> 6 rad/s: {:.2} -> {:.2}",
        a[1],
        a[5]
    );
    for (k, r) in runs.iter().enumerate() {
        assert!(
            r.1.abs() < 3e-3,
            "run {k}: ledger residual {:e} of the drum's work",
            r.1
        );
    }
}

/// A head-on (radial) impact on a cylinder meets the same normal all the
/// way, as on a flat wall: a disc bouncing off a pin (the outside of a
/// circle) and a sphere off the inside of a drum leave with the
/// velocity of the same bounce on a plane, bit for bit, with friction
/// on (the general pass) and off (the frictionless pass).
#[test]
fn a_radial_bounce_on_a_cylinder_is_a_bounce_on_a_plane() {
    fn bounce(dim: u8, wall: &str, friction: f64) -> f64 {
        let (pos, vel, bx) = if dim == 2 {
            ("[0.5, 0.0]", "[-1.0, 0.0]", ("[-1.0, -1.0]", "[1.0, 1.0]"))
        } else {
            (
                "[0.0, 0.0, -0.2]",
                "[0.0, 0.0, -1.0]",
                ("[-1.0, -1.0, -1.0]", "[1.0, 1.0, 1.0]"),
            )
        };
        let text = format!(
            r#"
dimension = {dim}
[box]
min = {}
max = {}
[time]
dt = 1e-5
duration = 0.8
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.6
friction = {friction}
[[walls]]
{wall}
[[particles]]
source = "list"
particles = [{{ pos = {pos}, vel = {vel} }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#,
            bx.0, bx.1
        );
        let s = load_str(&text, "b.toml", std::path::Path::new(".")).unwrap();
        match s {
            AnyScenario::D2(s) => {
                let mut sim = s.simulation().unwrap();
                sim.run(80_000).unwrap();
                assert_eq!(sim.escapes().len(), 0);
                sim.particles.vel[0].x
            }
            AnyScenario::D3(s) => {
                let mut sim = s.simulation().unwrap();
                sim.run(80_000).unwrap();
                assert_eq!(sim.escapes().len(), 0);
                sim.particles.vel[0].z
            }
        }
    }
    for mu in [0.0, 0.5] {
        let pin = bounce(
            2,
            "kind = \"cylinder\"\npoint = [0.0, 0.0]\nradius = 0.1\ninside = false",
            mu,
        );
        let flat = bounce(
            2,
            "kind = \"plane\"\npoint = [0.1, 0.0]\nnormal = [1.0, 0.0]",
            mu,
        );
        // measured: bit for bit (the radial normal is exactly the plane's)
        assert_eq!(pin, flat, "mu {mu}: pin and plane");
        assert!((flat - 0.6).abs() < 0.01, "mu {mu}: e = {flat}");
        let drum = bounce(
            3,
            "kind = \"cylinder\"\npoint = [0.0, 0.0, 0.0]\naxis = [1.0, 0.0, 0.0]\nradius = 0.6",
            mu,
        );
        let floor = bounce(
            3,
            "kind = \"plane\"\npoint = [0.0, 0.0, -0.6]\nnormal = [0.0, 0.0, 1.0]",
            mu,
        );
        assert_eq!(drum, floor, "mu {mu}: drum and floor");
    }
}

/// The shipped 2D drum at spin `omega` (rad/s) for 3.5 s: samples every
/// 5 ms over 1.5..3.5 s of the bed's tilt (degrees), the mobile
/// particles' kinetic energy relative to the drum's rigid rotation, and
/// the centre of mass' distance from the axis over the drum's radius.
fn drum_series(omega: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/drum_2d.toml"
    ))
    .unwrap()
    .replace(
        "angular_velocity = 3.0",
        &format!("angular_velocity = {omega}"),
    )
    .replace("duration = 4.0", "duration = 3.5");
    let mut sim = sim2(&text);
    let dt = sim.params().dt;
    sim.run((1.5 / dt) as u64).unwrap();
    let (mut angle, mut ke, mut com) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..400 {
        sim.run((0.005 / dt).round() as u64).unwrap();
        let p = &sim.particles;
        let (mut m, mut c, mut k) = (0.0, DVec2::ZERO, 0.0);
        for i in 0..p.len() {
            if p.frozen[i] {
                continue;
            }
            // the velocity relative to the drum's rigid rotation
            let x = p.pos[i];
            let u = p.vel[i] - DVec2::new(-omega * x.y, omega * x.x);
            m += p.mass[i];
            c += x * p.mass[i];
            k += 0.5 * p.mass[i] * u.length_squared();
        }
        com.push((c / m).length() / 0.05);
        ke.push(k);
        if let Some(a) = bed_angle(
            &sim.particles,
            DVec2::ZERO,
            DVec2::ZERO,
            DVec2::new(0.0, -9.81),
        ) {
            angle.push(a.to_degrees());
        }
    }
    (angle, ke, com)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// The flow regimes of the 2D drum (200 discs, a quarter full) against
/// the Froude number Fr = ω²R/g (Mellmann 2001): at Fr = 1e-3 the bed
/// slumps (it turns with the drum at rest relative to it, then
/// avalanches: its kinetic energy relative to the drum is intermittent,
/// its tilt swings); at 0.046 it rolls (a steady flowing layer); at 0.51
/// it cascades (steady, and steeper); at 4.6 it centrifuges (a ring on the
/// wall turning with the drum: the centre of mass on the axis). Measured:
/// KE p90/p10 6.9e6, 3.7, 1.3; tilt swing (p90 − p10) 19.8°, 8.6°; median
/// tilt 27.1° rolling, 34.2° cascading; centre of mass at 0.599, 0.591,
/// 0.573 and 0.086 R; KE relative to the drum when centrifuged 3.1e-4 of
/// the rolling bed's.
#[test]
fn drum_regimes_follow_the_froude_number() {
    let runs: Vec<_> = [0.44, 3.0, 10.0, 30.0]
        .iter()
        .map(|&omega| {
            let (a, k, c) = drum_series(omega);
            let fr = omega * omega * 0.05 / 9.81;
            let r = (
                median(&a),
                quantile(&a, 0.9) - quantile(&a, 0.1),
                quantile(&k, 0.9) / quantile(&k, 0.1),
                median(&k),
                median(&c),
            );
            println!(
                "omega {omega} rad/s, Fr {fr:.2e}: tilt median {:.2} deg, swing {:.2} deg; \
                 KE p90/p10 {:.3e}, median {:.3e} J; centre of mass {:.3} R",
                r.0, r.1, r.2, r.3, r.4
            );
            r
        })
        .collect();
    let (slump, roll, cascade, ring) = (runs[0], runs[1], runs[2], runs[3]);
    // slumping: intermittent, the tilt swings between avalanches
    assert!(slump.2 > 1e3 && slump.1 > 12.0, "slumping: {slump:?}");
    // rolling and cascading: a steady flow; cascading steeper
    assert!(roll.2 < 10.0 && cascade.2 < 10.0, "{roll:?} {cascade:?}");
    assert!(slump.1 > 1.5 * roll.1, "{slump:?} {roll:?}");
    assert!(cascade.0 > roll.0 + 4.0, "{roll:?} {cascade:?}");
    // centrifuging: a ring on the wall, at rest relative to the drum
    assert!(
        ring.4 < 0.15 && runs[..3].iter().all(|r| r.4 > 0.5),
        "{runs:?}"
    );
    assert!(ring.3 < 1e-3 * roll.3, "{ring:?} {roll:?}");
}

/// The shipped 3D drum (`scenarios/drum_3d.toml`: 600 frictional spheres
/// with rolling resistance, radius 5 cm, 32 mm long between flat ends,
/// 3 rad/s) with friction `mu`, the random source's `seed` and the
/// `(from, to)` text edits: the bed's mean tilt about the drum's axis
/// over 1.25..2.5 s (degrees) and the ledger's drift over the drum's work.
fn drum_3d_angle(mu: f64, seed: u64, edits: &[(&str, &str)]) -> (f64, f64) {
    let mut text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/drum_3d.toml"
    ))
    .unwrap()
    .replace("friction = 0.5", &format!("friction = {mu}"))
    .replace("seed = 3", &format!("seed = {seed}"))
    .replace("duration = 4.0", "duration = 2.5");
    for (from, to) in edits {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    let mut sim = sim3(&text);
    let dt = sim.params().dt;
    let e0 = sim.energies().total();
    sim.run((1.25 / dt) as u64).unwrap();
    let mut sum = 0.0;
    let n = 25;
    for _ in 0..n {
        sim.run((0.05 / dt).round() as u64).unwrap();
        let a = bed_angle(
            &sim.particles,
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.0, 0.0, -9.81),
        )
        .unwrap();
        sum += a.to_degrees();
    }
    let e = sim.energies();
    assert_eq!(sim.escapes().len(), 0);
    (sum / n as f64, (e.total() - e0) / e.wall_work)
}

/// The 3D drum tilts its bed to a dynamic angle of repose that rises with
/// the friction, the rolling friction and the Froude number, and a
/// repeat from another packing agrees. Measured (degrees): μ = 0.5:
/// 28.87, another seed 28.95, μ = 0.2: 18.72, μ_r = 0.3: 30.99, at
/// 9 rad/s (Froude 0.41) 31.58; ledger residuals at most
/// 2.1e-5 of the drum's work.
#[test]
fn a_3d_drum_bed_tilts_to_its_angle_of_repose() {
    let runs = [
        drum_3d_angle(0.5, 3, &[]),
        drum_3d_angle(0.5, 4, &[]),
        drum_3d_angle(0.2, 3, &[]),
        drum_3d_angle(
            0.5,
            3,
            &[("rolling_friction = 0.1", "rolling_friction = 0.3")],
        ),
        drum_3d_angle(
            0.5,
            3,
            &[("angular_velocity = 3.0", "angular_velocity = 9.0")],
        ),
    ];
    println!("3D drum angles (deg) and ledger residuals: {runs:?}");
    let a: Vec<f64> = runs.iter().map(|r| r.0).collect();
    assert!((24.0..34.0).contains(&a[0]), "{a:?}");
    assert!((a[1] - a[0]).abs() < 1.5, "repeats agree: {a:?}");
    assert!(a[2] + 5.0 < a[0], "mu 0.2 -> 0.5: {a:?}");
    assert!(a[3] > a[0] + 1.5, "mu_roll 0.1 -> 0.3: {a:?}");
    assert!(a[4] > a[0] + 1.5, "3 -> 9 rad/s: {a:?}");
    assert!(runs.iter().all(|r| r.1.abs() < 6e-5), "{runs:?}");
}
