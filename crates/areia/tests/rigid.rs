//! Rigid bodies of frozen particles with a prescribed motion: a rough belt
//! that drags a bed along a periodic channel, a paddle turning in a bed,
//! a rough plate shaking a 3D bed and a 3D body turning about a tilted
//! axis. The bodies are where their motion puts them (to round-off), move
//! at its velocity, and their work closes the energy ledger (to second
//! order in Δt) and equals the motor's ∫ −τ ω dt from `body_loads`.

use areia::math::{Angular, D2, D3, Dim, Vector};
use areia::rigid::NO_BODY;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;
use glam::{DVec2, DVec3};

fn sim2(text: &str) -> Simulation<D2> {
    let AnyScenario::D2(s) = load_str(text, "rigid.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

fn sim3(text: &str) -> Simulation<D3> {
    let AnyScenario::D3(s) = load_str(text, "rigid.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!("3D expected")
    };
    s.simulation().unwrap()
}

/// The largest distance of a body particle (unwrapped) from where its
/// body's motion puts it now, and of its velocity and spin from the
/// motion's (m, m/s, rad/s).
fn kinematics<D: Dim>(sim: &Simulation<D>) -> (f64, f64, f64) {
    let p = &sim.particles;
    let t = sim.time();
    let (mut dx, mut dv, mut dw) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..p.len() {
        if p.body[i] == NO_BODY {
            continue;
        }
        let m = &sim.params().bodies[p.body[i] as usize];
        let x = m.place(p.anchor[i], t);
        dx = dx.max((p.pos[i] + p.unwrap[i] - x).length());
        dv = dv.max((p.vel[i] - m.velocity_at(x, t)).length());
        let w = p.omega[i] - m.angular();
        dw = dw.max(w.dot(w).sqrt());
    }
    (dx, dv, dw)
}

/// The ledger's residual `|ΔE_total|` relative to the energy dissipated.
fn residual<D: Dim>(sim: &Simulation<D>, e0: f64) -> f64 {
    let e = sim.energies();
    (e.total() - e0).abs() / e.all_dissipated()
}

fn belt(dt: f64, law: &str) -> String {
    format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.06]
periodic = ["x"]
[time]
dt = {dt:e}
duration = 0.2
[search]
skin = 0.0005
[contact.particle]
{law}
[body_forces]
gravity = [0.0, -9.81]
[[particles]]
source = "lattice"
lattice = "square"
origin = [0.0, 0.0]
counts = [20, 1]
spacing = 0.005
radius = 0.0025
density = 2500.0
mass_model = "sphere"
frozen = true
velocity = [0.2, 0.0]
[[particles]]
source = "random"
region_min = [0.0, 0.0055]
region_max = [0.1, 0.04]
count = 120
radius_range = [0.0018, 0.0024]
density = 2500.0
mass_model = "sphere"
seed = 3
"#
    )
}

const FRICTIONAL: &str = "law = \"linear\"\nk_r = 1e5\nrestitution = 0.6\nfriction = 0.5";

/// A rough belt (a row of frozen discs sliding at 0.2 m/s along a periodic
/// channel, through its periodic faces) drags a frictional bed with it:
/// nothing holds the bed back, so it ends moving with the belt. The
/// belt's discs are where `x₀ + u t` puts them, at its velocity; the
/// ledger, with the belt's work, closes to second order in Δt.
#[test]
fn a_rough_belt_drags_a_bed_along_and_the_ledger_closes() {
    let mut out = Vec::new();
    for dt in [2e-6, 1e-6] {
        let mut sim = sim2(&belt(dt, FRICTIONAL));
        let e0 = sim.energies().total();
        let steps = (0.2 / dt).round() as u64;
        sim.run(steps).unwrap();
        let (dx, dv, dw) = kinematics(&sim);
        let p = &sim.particles;
        let mobile: Vec<usize> = (0..p.len()).filter(|&i| !p.frozen[i]).collect();
        let m: f64 = mobile.iter().map(|&i| p.mass[i]).sum();
        let vx = mobile.iter().map(|&i| p.mass[i] * p.vel[i].x).sum::<f64>() / m;
        let e = sim.energies();
        let r = residual(&sim, e0);
        println!(
            "dt {dt:e}: placement {dx:e} m, velocity {dv:e}, spin {dw:e}; bed vx {vx} m/s; \
             belt work {:e} J, dissipated {:e} J, residual {r:e}",
            e.wall_work,
            e.all_dissipated()
        );
        assert!(dx < 1e-15 && dv == 0.0 && dw == 0.0, "{dx} {dv} {dw}");
        assert!(e.wall_work > 0.0);
        out.push((r, vx));
    }
    let (r1, vx) = out[0];
    let r2 = out[1].0;
    assert!(
        (vx - 0.2).abs() < 5e-4 * 0.2,
        "the bed moves with the belt: {vx}"
    );
    assert!(r1 < 3e-3 && r2 < 8e-4, "{r1:e} {r2:e}");
    assert!(r1 / r2 > 3.0, "second order: {r1:e} -> {r2:e}");
}

/// A frictionless law with a moving body takes the general pass (which
/// counts the body's work; the bumps of the belt push the bed along by
/// their normal forces): the ledger closes.
#[test]
fn a_frictionless_belt_takes_the_general_pass_and_the_ledger_closes() {
    let law = "law = \"linear\"\nk_r = 1e5\nrestitution = 0.6";
    let mut sim = sim2(&belt(2e-6, law));
    assert!(sim.is_granular());
    let e0 = sim.energies().total();
    sim.run(100_000).unwrap();
    let p = &sim.particles;
    let vx: f64 = (0..p.len())
        .filter(|&i| !p.frozen[i])
        .map(|i| p.vel[i].x.abs())
        .fold(0.0, f64::max);
    let r = residual(&sim, e0);
    println!("smooth belt: largest |vx| {vx:e} m/s, residual {r:e}");
    assert!(r < 4e-3, "{r:e}");
}

fn paddle(omega: f64) -> String {
    let mut pts = Vec::new();
    for k in -6i32..=6 {
        pts.push(format!("{{ pos = [{:e}, 0.05] }}", 0.05 + 0.005 * k as f64));
        if k != 0 {
            pts.push(format!("{{ pos = [0.05, {:e}] }}", 0.05 + 0.005 * k as f64));
        }
    }
    let mut grains = String::new();
    for (k, (lo, hi, n)) in [
        ([0.0, 0.0], [0.1, 0.017], 60),
        ([0.0, 0.017], [0.0165, 0.095], 35),
        ([0.0835, 0.017], [0.1, 0.095], 35),
    ]
    .iter()
    .enumerate()
    {
        grains += &format!(
            "[[particles]]\nsource = \"random\"\nregion_min = {lo:?}\nregion_max = {hi:?}\n\
             count = {n}\nradius_range = [0.0018, 0.0024]\ndensity = 2500.0\n\
             mass_model = \"sphere\"\nseed = {}\n",
            3 + k
        );
    }
    format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.1]
[time]
dt = 1e-6
duration = 0.3
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.6
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "list"
particles = [{}]
radius = 0.0025
density = 2500.0
mass_model = "sphere"
frozen = true
angular_velocity = [{omega:e}]
axis_point = [0.05, 0.05]
{grains}
"#,
        pts.join(", ")
    )
}

/// A cross of 25 frozen discs turning at 6 rad/s about the box centre
/// stirs 130 frictional discs: every disc of the cross is where the turn
/// puts it (to round-off) with the turn's velocity and spin, the work the
/// ledger counts equals the motor's ∫ −τ ω dt from the torque about the
/// axis (sampled every 20 steps), and the ledger closes.
#[test]
fn a_turning_paddle_stirs_a_bed_and_its_motor_does_the_work() {
    let omega = 6.0;
    let mut sim = sim2(&paddle(omega));
    let e0 = sim.energies().total();
    let torque = |s: &Simulation<D2>| s.body_loads()[0].1.torque;
    let (mut motor, mut tau) = (0.0, torque(&sim));
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    let mut overlap = 0.0f64;
    for _ in 0..15_000 {
        sim.run(20).unwrap();
        overlap = overlap.max(sim.sample().max_overlap_rel);
        let t = torque(&sim);
        motor -= 0.5 * (tau + t) * omega * 20.0 * 1e-6;
        tau = t;
        let k = kinematics(&sim);
        worst = (worst.0.max(k.0), worst.1.max(k.1), worst.2.max(k.2));
    }
    // the cross keeps its shape: each disc's distance from the axis
    let p = &sim.particles;
    let c = DVec2::new(0.05, 0.05);
    let shape = (0..p.len())
        .filter(|&i| p.body[i] != NO_BODY)
        .map(|i| ((p.pos[i] - c).length() - (p.anchor[i] - c).length()).abs())
        .fold(0.0, f64::max);
    let e = sim.energies();
    let r = residual(&sim, e0);
    let by_torque = motor / e.wall_work - 1.0;
    println!(
        "paddle: placement {:e} m, velocity {:e} m/s, spin {:e}, shape {shape:e} m; work {:e} J, \
         motor - 1 = {by_torque:e}, dissipated {:e} J, residual {r:e}, largest overlap {overlap:e}",
        worst.0,
        worst.1,
        worst.2,
        e.wall_work,
        e.all_dissipated()
    );
    assert!(
        worst.0 < 1e-16 && worst.1 < 1e-16 && worst.2 == 0.0,
        "{worst:?}"
    );
    assert!(shape < 1e-16, "{shape:e}");
    assert!(e.wall_work > 1e-4, "the paddle works on the bed");
    assert!(by_torque.abs() < 1.5e-3, "{by_torque:e}");
    assert!(r < 6e-4, "{r:e}");
    // the rebuild test bounds the turn's travel: no contact is missed
    assert!(overlap < 0.02, "{overlap:e}");
}

/// 3D: a rough plate of 8 × 8 frozen spheres oscillating 1 mm at 25 Hz
/// (2.5 g) under 60 frictional spheres, and a bar of frozen spheres
/// turning about the tilted axis (1, 1, 1) above them: both bodies are
/// where their motion puts them, and the ledger closes to second order.
#[test]
fn a_shaken_plate_and_a_tilted_turn_in_3d_close_the_ledger() {
    let text = |dt: f64| {
        let bar: Vec<String> = (-3i32..=3)
            .map(|k| {
                let s = 0.005 * k as f64 / 3f64.sqrt();
                format!("{{ pos = [{:e}, {:e}, {:e}] }}", 0.02 + s, 0.02 - s, 0.03)
            })
            .collect();
        format!(
            r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.05]
[time]
dt = {dt:e}
duration = 0.1
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.6
friction = 0.5
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "x_max", "y_min", "y_max"]
[[particles]]
source = "lattice"
lattice = "cubic"
origin = [0.0, 0.0, 0.001]
counts = [8, 8, 1]
spacing = 0.005
radius = 0.0025
density = 2500.0
frozen = true
amplitude = [0.0, 0.0, 0.001]
frequency = 25.0
[[particles]]
source = "list"
particles = [{}]
radius = 0.002
density = 2500.0
frozen = true
angular_velocity = [10.0, 10.0, 10.0]
[[particles]]
source = "random"
region_min = [0.0, 0.0, 0.009]
region_max = [0.04, 0.04, 0.024]
count = 60
radius_range = [0.0018, 0.0024]
density = 2500.0
seed = 7
"#,
            bar.join(", ")
        )
    };
    let mut out = Vec::new();
    for dt in [4e-6, 2e-6] {
        let mut sim = sim3(&text(dt));
        let e0 = sim.energies().total();
        let mut worst = (0.0f64, 0.0f64, 0.0f64);
        let steps = (0.1 / dt).round() as u64;
        for _ in 0..100 {
            sim.run(steps / 100).unwrap();
            let k = kinematics(&sim);
            worst = (worst.0.max(k.0), worst.1.max(k.1), worst.2.max(k.2));
        }
        let e = sim.energies();
        let r = residual(&sim, e0);
        let b = &sim.params().bodies;
        println!(
            "3D dt {dt:e}: placement {:e} m, velocity {:e} m/s, spin {:e}; plate work {:e} J, \
             dissipated {:e} J, residual {r:e}; axis {:?}",
            worst.0,
            worst.1,
            worst.2,
            e.wall_work,
            e.all_dissipated(),
            b[1].axis
        );
        assert!(
            worst.0 < 1e-16 && worst.1 < 1e-15 && worst.2 == 0.0,
            "{worst:?}"
        );
        assert!((b[1].axis - DVec3::ONE / 3f64.sqrt()).length() < 1e-15);
        assert!(e.wall_work.abs() > 0.0);
        out.push(r);
    }
    assert!(out[0] < 6e-3 && out[1] < 1.5e-3, "{out:?}");
    assert!(out[0] / out[1] > 3.0, "second order: {out:?}");
}

/// A body carried out of the box through a face that is not periodic
/// stops the run with the particle, the body and what to do.
#[test]
fn a_body_carried_out_of_the_box_stops_the_run() {
    let text = belt(2e-6, FRICTIONAL).replace("periodic = [\"x\"]\n", "");
    let mut sim = sim2(&text);
    // the last disc of the belt is 2.5 mm from x_max: out after 12.5 ms
    let err = sim.run(20_000).unwrap_err().to_string();
    println!("{err}");
    assert!(
        err.contains("rigid body 0") && err.contains("left the box") && err.contains("periodic"),
        "{err}"
    );
    assert!((sim.time() - 0.0125).abs() < 4e-6, "{}", sim.time());
}

/// A body of one frozen disc pushed at 1 m/s across many cells into a
/// disc at rest: the grid must look for it where it is now (the frozen
/// particles' cell lists are rebuilt for moving bodies; the cell sort
/// does not reorder one mobile and one frozen disc, so nothing else
/// would). The struck disc leaves at (1 + e) u, as off a wall moving at u.
#[test]
fn a_pushed_body_is_found_in_the_cells_it_moves_into() {
    let text = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [1.0, 0.1]
[time]
dt = 1e-6
duration = 0.2
[search]
skin = 0.001
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.6
[[particles]]
source = "list"
particles = [{ pos = [0.02, 0.05] }]
radius = 0.005
density = 2500.0
mass_model = "sphere"
frozen = true
velocity = [1.0, 0.0]
[[particles]]
source = "list"
particles = [{ pos = [0.1, 0.05] }]
radius = 0.005
density = 2500.0
mass_model = "sphere"
"#;
    let mut sim = sim2(text);
    sim.run(150_000).unwrap();
    let p = &sim.particles;
    let i = (0..p.len()).find(|&i| !p.frozen[i]).unwrap();
    let e = p.vel[i].x - 1.0;
    println!("struck disc: vx = {} m/s, e = {e}", p.vel[i].x);
    assert!((e - 0.6).abs() < 6e-3, "{e}");
    assert!(p.vel[i].y == 0.0);
}
