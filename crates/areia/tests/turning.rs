//! Turning mesh walls (rigid rotation about an axis, composed with a
//! translation): a mesh is where the rotation formula puts it after any
//! number of steps; a turntable of triangles carries a sphere as the
//! analytic plane spinning about its normal does; a polyline drum tilts
//! its bed as the analytic drum does, its torque accounting for its work;
//! a fast paddle sweeps through discs without missing a contact.

mod common;

use areia::math::{D2, D3};
use areia::measure::bed_angle;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;
use common::stl;
use glam::{DVec2, DVec3};
use std::path::Path;

fn sim3(text: &str) -> Simulation<D3> {
    let AnyScenario::D3(s) = load_str(text, "turn.toml", Path::new(".")).unwrap() else {
        panic!("3D expected")
    };
    s.simulation().unwrap()
}

fn sim2(text: &str) -> Simulation<D2> {
    let AnyScenario::D2(s) = load_str(text, "turn.toml", Path::new(".")).unwrap() else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

/// A tetrahedron turning at 7 rad/s about the axis (1, 2, 2)/3 through
/// (0.1, 0, 0) while that axis moves at (0.05, 0, 0.02) m/s: after 2000
/// and 20 001 steps every vertex is at `c₀ + u t + R(ω t)(x₀ − c₀)` with
/// `R` built here from the axis' orthonormal frame (the in-plane
/// coordinates turned by cos, sin), within 1e-15 m (measured 2.8e-17;
/// the rotation is taken from the start at every step, so nothing
/// accumulates). The facets' normals turn with them.
#[test]
fn a_turning_mesh_is_where_its_motion_puts_it() {
    let v0 = [
        [0.0, 0.0, 0.0],
        [0.2, 0.0, 0.0],
        [0.0, 0.15, 0.0],
        [0.05, 0.05, 0.1],
    ];
    let tris = [
        [v0[0], v0[2], v0[1]],
        [v0[0], v0[1], v0[3]],
        [v0[1], v0[2], v0[3]],
        [v0[2], v0[0], v0[3]],
    ];
    let file = stl("tetra.stl", &tris);
    let text = format!(
        r#"
dimension = 3
[box]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
[time]
dt = 1e-4
duration = 2.1
[contact.particle]
law = "linear"
k_r = 1e4
[[walls]]
kind = "mesh"
file = "{}"
angular_velocity = 7.0
axis = [1.0, 2.0, 2.0]
axis_point = [0.1, 0.0, 0.0]
velocity = [0.05, 0.0, 0.02]
[[particles]]
source = "list"
particles = [{{ pos = [0.8, 0.8, 0.8] }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#,
        file.display()
    );
    let mut sim = sim3(&text);
    let walls0: Vec<[DVec3; 3]> = sim
        .params()
        .walls
        .iter()
        .map(|w| w.facet_vertices())
        .collect();
    let normals0: Vec<DVec3> = sim.params().walls.iter().map(|w| w.normal).collect();
    let k = DVec3::new(1.0, 2.0, 2.0) / 3.0;
    let e1 = DVec3::new(2.0, -1.0, 0.0).normalize();
    let e2 = k.cross(e1);
    let turn = |x: DVec3, a: f64| {
        let (p, q, z) = (x.dot(e1), x.dot(e2), x.dot(k));
        e1 * (p * a.cos() - q * a.sin()) + e2 * (p * a.sin() + q * a.cos()) + k * z
    };
    let c0 = DVec3::new(0.1, 0.0, 0.0);
    let u = DVec3::new(0.05, 0.0, 0.02);
    let mut worst = 0.0f64;
    for steps in [2000, 18_001] {
        sim.run(steps).unwrap();
        let t = sim.time();
        for (w, (start, n0)) in sim.params().walls.iter().zip(walls0.iter().zip(&normals0)) {
            let now = w.facet_vertices();
            for (x, x0) in now.iter().zip(start) {
                let want = c0 + u * t + turn(*x0 - c0, 7.0 * t);
                worst = worst.max((*x - want).length());
            }
            worst = worst.max((w.normal - turn(*n0, 7.0 * t)).length());
        }
    }
    eprintln!("vertices and normals within {worst:.1e} of the formula");
    assert!(worst < 1e-15, "{worst}");
}

/// A square turntable of 8 triangles turning at 5 rad/s about z through
/// its centre, and the analytic plane spinning about its normal at the
/// same rate: a frictional sphere dropped off the axis lands, slips and
/// is carried round alike on both (as the facets turn under it, its
/// contact moves from facet to facet with its spring), over 0.6 s:
/// positions within 1e-14 m (measured 4.3e-16) and spins within 1e-11
/// rad/s (measured 4.7e-13); the ledger's residual, 2.0e-3 of the
/// table's work (the landing's discretisation at t_c/50; bound 4e-3), is
/// the plane's to 1e-10 of itself.
#[test]
fn a_turning_floor_of_triangles_carries_a_sphere_as_a_spinning_plane() {
    let h = 0.3;
    let tri = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        [[a[0], a[1], 0.0], [b[0], b[1], 0.0], [c[0], c[1], 0.0]]
    };
    // four quadrants, two triangles each, about the centre
    let mut tris = Vec::new();
    for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let (a, b, c, d) = ([0.0, 0.0], [sx * h, 0.0], [sx * h, sy * h], [0.0, sy * h]);
        tris.push(tri(a, b, c));
        tris.push(tri(a, c, d));
    }
    let file = stl("table.stl", &tris);
    let text = |wall: &str| {
        format!(
            r#"
dimension = 3
[box]
min = [-0.5, -0.5, -0.1]
max = [0.5, 0.5, 0.3]
[time]
dt = 2e-5
duration = 0.6
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.5
friction = 0.4
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
{wall}
[[particles]]
source = "list"
particles = [{{ pos = [0.07, 0.02, 0.02] }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#
        )
    };
    let table = format!(
        "kind = \"mesh\"\nfile = \"{}\"\nangular_velocity = 5.0\naxis = [0.0, 0.0, 1.0]\naxis_point = [0.0, 0.0, 0.0]",
        file.display()
    );
    let plane = "kind = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nangular_velocity = 5.0";
    let mut a = sim3(&text(&table));
    let mut b = sim3(&text(plane));
    let (e0a, e0b) = (a.energies().total(), b.energies().total());
    let (mut dx, mut dw) = (0.0f64, 0.0f64);
    for _ in 0..300 {
        a.run(100).unwrap();
        b.run(100).unwrap();
        dx = dx.max((a.particles.pos[0] - b.particles.pos[0]).length());
        dw = dw.max((a.particles.omega[0] - b.particles.omega[0]).length());
        assert!(a.contacts().len() <= 1);
    }
    let ledger = |s: &Simulation<D3>, e0: f64| {
        let e = s.energies();
        (e.total() - e0).abs() / e.wall_work
    };
    let (la, lb) = (ledger(&a, e0a), ledger(&b, e0b));
    let speed = a.particles.vel[0].length();
    eprintln!(
        "turntable of triangles vs spinning plane: {dx:.2e} m, {dw:.2e} rad/s; speed {speed:.3} m/s; ledger {la:.1e} / {lb:.1e} of the work"
    );
    assert!(speed > 0.05, "carried round: {speed}");
    assert!(dx < 1e-14, "{dx}");
    assert!(dw < 1e-11, "{dw}");
    assert!(a.energies().wall_work > 0.0 && la < 4e-3, "{la}");
    assert!((la - lb).abs() < 1e-10 * la, "{la} {lb}");
}

/// The shipped 2D drum (200 discs, μ = 0.5, μ_roll = 0.1, 3 rad/s) with
/// its circle replaced by a closed polyline of 128 segments turning at
/// the same rate about the drum's centre: the bed's mean tilt over
/// 1.5..3 s, averaged over two packings, is the analytic drum's within
/// 1.5° (measured: polyline 26.02° and 27.54°, circle 27.60° and 27.15°;
/// with 256 segments 26.07° and 26.57°); the ledger closes within 3e-3 of
/// the drum's work (measured 1.2e-3) and the motor's work, ∫ −τ ω dt from
/// the facets' torques about the centre, is the ledger's within 1e-2
/// (measured 4.5e-3).
#[test]
fn a_polyline_drum_tilts_its_bed_as_the_analytic_drum() {
    let n = 128;
    let pts: Vec<String> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            format!("[{:e}, {:e}]", 0.05 * a.cos(), 0.05 * a.sin())
        })
        .collect();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/drum_2d.toml"
    ))
    .unwrap()
    .replace("duration = 4.0", "duration = 3.0");
    let poly = text.replace(
        "kind = \"cylinder\"\npoint = [0.0, 0.0]\nradius = 0.05\nangular_velocity = 3.0",
        &format!(
            "kind = \"polyline\"\npoints = [{}]\nclosed = true\naxis_point = [0.0, 0.0]\nangular_velocity = 3.0",
            pts.join(", ")
        ),
    );
    assert_ne!(poly, text, "the drum's wall was replaced");
    let run = |text: &str| -> (f64, f64, f64) {
        let mut sim = sim2(text);
        let dt = sim.params().dt;
        let e0 = sim.energies().total();
        sim.run((1.5 / dt) as u64).unwrap();
        let w0 = sim.energies().wall_work;
        let chunk = (0.05 / dt).round() as u64;
        let (mut sum, mut power) = (0.0, 0.0);
        for _ in 0..30 {
            for _ in 0..200 {
                sim.run(chunk / 200).unwrap();
                let torque: f64 = sim.wall_loads().0.iter().map(|l| l.torque).sum();
                power -= torque * 3.0 / 200.0;
            }
            let g = DVec2::new(0.0, -9.81);
            sum += bed_angle(&sim.particles, DVec2::ZERO, DVec2::ZERO, g)
                .unwrap()
                .to_degrees();
        }
        assert_eq!(sim.escapes().len(), 0);
        let e = sim.energies();
        (
            sum / 30.0,
            (e.total() - e0) / e.wall_work,
            power * (chunk as f64 * dt) / (e.wall_work - w0) - 1.0,
        )
    };
    // two packings each (the bed's tilt varies by about 1° from seed to seed)
    let seeded = |t: &str, seed: u64| t.replace("seed = 3", &format!("seed = {seed}"));
    let (p3, p4) = (run(&poly), run(&seeded(&poly, 4)));
    let (c3, c4) = (run(&text), run(&seeded(&text, 4)));
    let a_poly = 0.5 * (p3.0 + p4.0);
    let a_circle = 0.5 * (c3.0 + c4.0);
    let l_poly = p3.1.abs().max(p4.1.abs());
    let m_poly = p3.2.abs().max(p4.2.abs());
    eprintln!(
        "bed angle: polyline {a_poly:.2} deg, circle {a_circle:.2} deg; polyline ledger {l_poly:.1e}, motor {m_poly:.1e}"
    );
    assert!((a_poly - a_circle).abs() < 1.5, "{a_poly} {a_circle}");
    assert!(l_poly < 3e-3, "{l_poly}");
    assert!(m_poly < 1e-2, "{m_poly}");
}

/// A paddle (a polyline segment 4 cm long from the centre of a 2D box)
/// turning at 20 rad/s, its tip at 0.8 m/s, into 250 discs at rest above
/// it, without gravity: the pair list is rebuilt when the paddle has turned
/// far enough to bring a new contact (its reach times the angle since the
/// last build, with the particles' displacement, beyond half the skin),
/// so no contact is missed: the paddle pushes the discs (its work is
/// positive) and the largest overlap stays below 5 % of a radius
/// (measured 2.2 %). With the turn left out of the rebuild test the
/// paddle sweeps through the discs unseen: no contact, no work.
#[test]
fn a_fast_paddle_misses_no_contact() {
    let text = r#"
dimension = 2
[box]
min = [-0.06, -0.06]
max = [0.06, 0.06]
[time]
dt = 5e-6
duration = 0.3
[search]
skin = 0.0008
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.5
friction = 0.3
[[walls]]
kind = "box"
[[walls]]
kind = "polyline"
points = [[0.0, 0.0], [0.04, 0.0]]
axis_point = [0.0, 0.0]
angular_velocity = 20.0
[[particles]]
source = "random"
region_min = [-0.058, 0.003]
region_max = [0.058, 0.058]
count = 250
radius_range = [0.0015, 0.002]
density = 2500.0
mass_model = "sphere"
seed = 5
"#;
    let mut sim = sim2(text);
    let mut worst = 0.0f64;
    for _ in 0..60 {
        sim.run(1000).unwrap();
        worst = worst.max(sim.sample().max_overlap_rel);
    }
    eprintln!("largest overlap {:.2} % of a radius", 100.0 * worst);
    assert!(sim.energies().wall_work > 0.0);
    assert!(worst < 0.05, "{worst}");
}
