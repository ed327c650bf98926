//! Disc and annulus walls (3D): over their face they are the analytic
//! plane (a frictional sphere on a spinning disc follows the spinning
//! plane's path to round-off), at a rim they push along the normal from
//! the rim point (a frictionless bounce off the outer rim leaves as the
//! closed form of an impact on an edge says), and a sphere falls through
//! the hole of an annulus untouched.

use areia::math::D3;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;
use glam::DVec3;

fn sim3(text: &str) -> Simulation<D3> {
    let AnyScenario::D3(s) = load_str(text, "disc.toml", std::path::Path::new(".")).unwrap() else {
        panic!("3D expected")
    };
    s.simulation().unwrap()
}

fn one_sphere(wall: &str, law: &str, pos: [f64; 3], vel: [f64; 3], gravity: bool) -> String {
    let g = if gravity {
        "[0.0, 0.0, -9.81]"
    } else {
        "[0.0, 0.0, 0.0]"
    };
    format!(
        r#"
dimension = 3
[box]
min = [-0.5, -0.5, -0.3]
max = [0.5, 0.5, 0.3]
[time]
dt = 1e-6
duration = 1.0
[search]
skin = 0.002
[contact.particle]
{law}
[body_forces]
gravity = {g}
[[walls]]
{wall}
[[particles]]
source = "list"
particles = [{{ pos = {pos:?}, vel = {vel:?} }}]
radius = 0.01
density = 2500.0
"#
    )
}

/// A frictional sphere thrown onto a disc of radius 0.3 m spinning at
/// 2 rad/s, and onto the analytic plane spinning alike: it lands, slips,
/// bounces and rolls on the face, and both paths agree to round-off.
#[test]
fn a_sphere_on_a_spinning_disc_follows_the_spinning_plane() {
    let law = "law = \"linear\"\nk_r = 1e5\nrestitution = 0.5\nfriction = 0.5\ngamma_t = 2000.0";
    let (pos, vel) = ([0.1, 0.0, 0.02], [0.0, 0.3, -0.5]);
    let disc = "kind = \"disc\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nradius = 0.3\nangular_velocity = 2.0";
    let plane = "kind = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nangular_velocity = 2.0";
    let mut a = sim3(&one_sphere(disc, law, pos, vel, true));
    let mut b = sim3(&one_sphere(plane, law, pos, vel, true));
    let (mut dx, mut dw, mut on) = (0.0f64, 0.0f64, 0);
    for _ in 0..5000 {
        a.run(100).unwrap();
        b.run(100).unwrap();
        dx = dx.max((a.particles.pos[0] - b.particles.pos[0]).length());
        dw = dw.max((a.particles.omega[0] - b.particles.omega[0]).length());
        // resting on the face: within the static overlap of z = R
        on += usize::from((a.particles.pos[0].z - 0.01).abs() < 1e-5);
    }
    let r = a.particles.pos[0].truncate().length();
    let spin = a.particles.omega[0].length();
    println!(
        "disc vs plane: positions {dx:e} m, spins {dw:e} rad/s, on the face at {on} of 5000 rows, \
         {r} m from the axis, spinning at {spin} rad/s at the end"
    );
    assert!(on > 3000, "it rolls on the face");
    assert!(r < 0.25 && spin > 1.0, "on the face, rolling");
    assert!(dx < 1e-14 && dw < 1e-11, "{dx:e} {dw:e}");
}

/// A frictionless sphere (R = 1 cm) falling at 0.5 m/s onto the outer rim
/// of a disc, its centre 6 mm beyond it, touches the rim point: the
/// normal from there, n = (0.6, 0, 0.8) at first touch, and the bounce is
/// that of an edge, v' = v − (1 + e)(v·n)n, with e the law's restitution
/// (the normal turns a little during the contact, as the sphere slides
/// round the rim: the bound is that turn).
#[test]
fn a_bounce_on_the_rim_pushes_along_the_normal_from_the_rim_point() {
    let law = "law = \"linear\"\nk_r = 1e7\nrestitution = 0.5";
    let disc = "kind = \"disc\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nradius = 0.2";
    let mut s = sim3(&one_sphere(
        disc,
        law,
        [0.206, 0.0, 0.0085],
        [0.0, 0.0, -0.5],
        false,
    ));
    s.run(5_000).unwrap();
    let v = s.particles.vel[0];
    let (v0, n) = (DVec3::new(0.0, 0.0, -0.5), DVec3::new(0.6, 0.0, 0.8));
    let expect = v0 - n * (1.5 * v0.dot(n));
    let err = (v - expect).length() / v0.length();
    println!("rim bounce: {v} against {expect}: {err:e}");
    assert!(v.y == 0.0 && v.x > 0.0);
    assert!(err < 1e-2, "{err:e}");
}

/// A sphere (R = 1 cm) dropped 1.5 cm off the axis of an annulus with a
/// hole of radius 3 cm passes untouched onto the floor below; one dropped
/// over the face stays on it.
#[test]
fn a_sphere_falls_through_the_hole_of_an_annulus() {
    let law = "law = \"linear\"\nk_r = 1e5\nrestitution = 0.1\nfriction = 0.5";
    let annulus = "kind = \"disc\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nradius = 0.2\ninner_radius = 0.03";
    let floor = "\n[[walls]]\nkind = \"plane\"\npoint = [0.0, 0.0, -0.1]\nnormal = [0.0, 0.0, 1.0]";
    let through = sim3(&(one_sphere(annulus, law, [0.015, 0.0, 0.05], [0.0; 3], true) + floor));
    let over = sim3(&(one_sphere(annulus, law, [0.05, 0.0, 0.05], [0.0; 3], true) + floor));
    let mut out = Vec::new();
    for mut s in [through, over] {
        s.run(400_000).unwrap();
        out.push(s.particles.pos[0].z);
    }
    println!(
        "through the hole: z = {}; over the face: z = {}",
        out[0], out[1]
    );
    // resting on the floor (z = -0.1 + R) or on the annulus (z = R), to
    // within the static overlap m g / k
    assert!((out[0] - (-0.09)).abs() < 1e-4, "{}", out[0]);
    assert!((out[1] - 0.01).abs() < 1e-4, "{}", out[1]);
}
