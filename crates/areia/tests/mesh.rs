//! Mesh walls (STL/OBJ triangles in 3D, polylines in 2D): a sphere that
//! hits a flat face made of triangles bounces as on the analytic plane,
//! wherever it lands (a face's interior, a shared edge, a shared vertex:
//! one contact, never two); an edge and a vertex push along the normal
//! from the nearest point, as a thin pin and a point do; a bed settles in
//! a box of triangles as in the analytic box; a moving mesh's work closes
//! the ledger.

use areia::math::{D2, D3};
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;
use glam::DVec2;
use std::path::Path;

mod common;
use common::stl;

/// The square [-h, h]² on the plane z = z0 + sx x + sy y cut into n × n
/// cells of two triangles each (diagonals alternating), as triangles.
fn tilted(h: f64, [z0, sx, sy]: [f64; 3], n: usize) -> Vec<[[f64; 3]; 3]> {
    let x = |i: usize| -h + 2.0 * h * i as f64 / n as f64;
    let z = |i: usize, j: usize| z0 + sx * x(i) + sy * x(j);
    let mut out = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (a, b, c, d) = (
                [x(i), x(j), z(i, j)],
                [x(i + 1), x(j), z(i + 1, j)],
                [x(i + 1), x(j + 1), z(i + 1, j + 1)],
                [x(i), x(j + 1), z(i, j + 1)],
            );
            if (i + j) % 2 == 0 {
                out.push([a, b, c]);
                out.push([a, c, d]);
            } else {
                out.push([a, b, d]);
                out.push([b, c, d]);
            }
        }
    }
    out
}

/// [`tilted`] level at height z.
fn floor(h: f64, z: f64, n: usize) -> Vec<[[f64; 3]; 3]> {
    tilted(h, [z, 0.0, 0.0], n)
}

fn sim3(text: &str) -> Simulation<D3> {
    let AnyScenario::D3(s) = load_str(text, "mesh.toml", Path::new(".")).unwrap() else {
        panic!("3D expected")
    };
    s.simulation().unwrap()
}

fn sim2(text: &str) -> Simulation<D2> {
    let AnyScenario::D2(s) = load_str(text, "mesh.toml", Path::new(".")).unwrap() else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

/// A sphere dropped from rest, with gravity, onto `wall`; friction `mu`.
fn drop3(wall: &str, at: [f64; 3], mu: f64) -> Simulation<D3> {
    sim3(&format!(
        r#"
dimension = 3
[box]
min = [-0.5, -0.5, -0.5]
max = [0.5, 0.5, 0.5]
[time]
dt = 1e-5
duration = 0.3
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.6
friction = {mu}
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
{wall}
[[particles]]
source = "list"
particles = [{{ pos = [{}, {}, {}], vel = [0.3, -0.2, 0.0] }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#,
        at[0], at[1], at[2]
    ))
}

/// Flat faces of triangles bounce a sphere as the plane does: landing in
/// a face's interior, on a diagonal (an edge of two triangles), on a
/// vertex of six, on an edge between cells (every contact of the run is
/// one contact), with and without friction. On a level floor and on a
/// tilted one (z = 2⁻⁷ + x/8 + y/4, its vertices exact in the STL's f32)
/// the trajectories agree with the plane's to round-off over 0.3 s, three
/// bounces and (tilted) 0.2 s of sliding: 2.5e-16 m level, 9.3e-14 m
/// tilted (the facets' and the plane's normals differ in the last bit,
/// and the slide accumulates it; bounds 1e-15 and 3e-13 m).
#[test]
fn a_flat_face_of_triangles_bounces_as_the_plane() {
    for (name, tilt) in [
        ("level", [0.0, 0.0, 0.0]),
        ("tilted", [0.0078125, 0.125, 0.25]),
    ] {
        let worst = bounces(name, tilt);
        eprintln!("{name} mesh floor vs plane: positions within {worst:.2e} m");
        let bound = if name == "level" { 1e-15 } else { 3e-13 };
        assert!(worst < bound, "{worst}");
    }
}

fn bounces(name: &str, [z0, sx, sy]: [f64; 3]) -> f64 {
    let fine = stl(&format!("floor8{name}.stl"), &tilted(0.5, [z0, sx, sy], 8));
    let plane = format!(
        "kind = \"plane\"\npoint = [0.0, 0.0, {z0}]\nnormal = [{}, {}, 1.0]",
        -sx, -sy
    );
    let plane = plane.as_str();
    let mesh = format!("kind = \"mesh\"\nfile = \"{}\"", fine.display());
    // cells of 0.125 m: a cell's interior, its diagonal, a vertex shared
    // by eight triangles, an edge between cells
    let spots = [
        [0.023, 0.081],
        [0.0625, 0.0625],
        [0.125, 0.125],
        [0.125, 0.041],
    ];
    let mut worst = 0.0f64;
    for mu in [0.0, 0.5] {
        for at in spots {
            // the sphere drifts at (0.3, -0.2) m/s: the landing spot is
            // where it is at the first impact, 0.09 s in
            let (x, y) = (at[0] - 0.3 * 0.0905, at[1] + 0.2 * 0.0905);
            let land = [x, y, z0 + sx * at[0] + sy * at[1] + 0.05];
            let (mut a, mut b) = (drop3(plane, land, mu), drop3(&mesh, land, mu));
            let mut touching = 0;
            for _ in 0..300 {
                a.run(100).unwrap();
                b.run(100).unwrap();
                let (xa, xb) = (a.particles.pos[0], b.particles.pos[0]);
                worst = worst.max((xa - xb).length());
                let c = b.contacts();
                assert!(c.len() <= 1, "{} contacts at {at:?}", c.len());
                touching += c.len();
                assert_eq!(a.contacts().len(), c.len());
            }
            assert!(touching > 0, "it lands at {at:?}");
        }
    }
    worst
}

/// A sphere resting on a vertex shared by six triangles, and on the
/// middle of a diagonal, carries its weight once: the mesh's load is m g
/// (a double count would give 2 m g or 6 m g).
#[test]
fn a_sphere_on_a_shared_vertex_weighs_once() {
    let fine = stl("floor8b.stl", &floor(0.4, 0.0, 8));
    let mesh = format!("kind = \"mesh\"\nfile = \"{}\"", fine.display());
    for at in [[0.1, 0.1], [0.05, 0.05]] {
        let mut s = sim3(&format!(
            r#"
dimension = 3
[box]
min = [-0.5, -0.5, -0.5]
max = [0.5, 0.5, 0.5]
[time]
dt = 1e-5
duration = 1.0
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.3
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
{mesh}
[[particles]]
source = "list"
particles = [{{ pos = [{}, {}, 0.0101] }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#,
            at[0], at[1]
        ));
        s.run(50_000).unwrap();
        let m = s.particles.mass[0];
        let (planes, _) = s.wall_loads();
        let fz: f64 = planes.iter().map(|l| l.force.z).sum();
        let n: usize = planes.iter().map(|l| l.contacts).sum();
        let err = (fz + m * 9.81).abs() / (m * 9.81);
        eprintln!("at {at:?}: load {fz:e} N, {n} contact(s), weight error {err:.1e}");
        assert_eq!(n, 1);
        assert!(err < 1e-9, "{err}");
        assert!((s.particles.pos[0].truncate() - DVec2::from(at)).length() < 1e-12);
    }
}

/// An edge and a vertex push along the normal from their nearest point:
/// a sphere thrown at the top edge of a triangle prism bounces as on a
/// pin (a cylinder wall of radius 1e-10 m along the edge), and one thrown
/// at a lone vertex as on a frozen particle of radius 1e-10 m there
/// (linear law, frictionless: the same forces but for the 1e-10 m).
#[test]
fn edges_and_vertices_push_from_their_nearest_point() {
    let base = |wall: &str, extra: &str, pos: &str, vel: &str| {
        format!(
            r#"
dimension = 3
[box]
min = [-0.5, -0.5, -0.5]
max = [0.5, 0.5, 0.5]
[time]
dt = 1e-5
duration = 0.1
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.6
{wall}
{extra}
[[particles]]
source = "list"
particles = [{{ pos = {pos}, vel = {vel} }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#
        )
    };
    // a sharp ridge along y at x = 0, z = 0 (a thin wedge: two faces
    // falling steeply), hit off its crest: the centre stays over the edge
    // (in its Voronoi region) through the contact
    let ridge = stl(
        "ridge.stl",
        &[
            [[0.0, -0.3, 0.0], [0.0, 0.3, 0.0], [-0.01, 0.3, -0.1]],
            [[0.0, -0.3, 0.0], [-0.01, 0.3, -0.1], [-0.01, -0.3, -0.1]],
            [[0.0, -0.3, 0.0], [0.01, 0.3, -0.1], [0.0, 0.3, 0.0]],
            [[0.0, -0.3, 0.0], [0.01, -0.3, -0.1], [0.01, 0.3, -0.1]],
        ],
    );
    let (pos, vel) = ("[0.004, 0.0, 0.03]", "[0.0, 0.0, -1.0]");
    let mut a = sim3(&base(
        &format!("[[walls]]\nkind = \"mesh\"\nfile = \"{}\"", ridge.display()),
        "",
        pos,
        vel,
    ));
    let mut b = sim3(&base(
        "[[walls]]\nkind = \"cylinder\"\npoint = [0.0, 0.0, 0.0]\naxis = [0.0, 1.0, 0.0]\nradius = 1e-10\ninside = false",
        "",
        pos,
        vel,
    ));
    a.run(10_000).unwrap();
    b.run(10_000).unwrap();
    let (va, vb) = (a.particles.vel[0], b.particles.vel[0]);
    // it went off sideways, up and to +x
    assert!(va.x > 0.1 && va.z > 0.0, "{va}");
    let edge = (a.particles.pos[0] - b.particles.pos[0]).length();
    // a lone triangle's vertex, the sphere thrown at it off-centre
    let lone = stl(
        "lone.stl",
        &[[[0.0, 0.0, 0.0], [0.3, -0.1, -0.2], [0.3, 0.1, -0.2]]],
    );
    let (pos, vel) = ("[-0.02, 0.003, 0.001]", "[1.0, 0.0, 0.0]");
    let mut c = sim3(&base(
        &format!("[[walls]]\nkind = \"mesh\"\nfile = \"{}\"", lone.display()),
        "",
        pos,
        vel,
    ));
    let mut d = sim3(&base(
        "",
        "[[particles]]\nsource = \"list\"\nparticles = [{ pos = [0.0, 0.0, 0.0] }]\nradius = 1e-10\nmass = 1.0\nfrozen = true",
        pos,
        vel,
    ));
    c.run(10_000).unwrap();
    d.run(10_000).unwrap();
    let vertex = (c.particles.pos[0] - d.particles.pos[0]).length();
    assert!(c.particles.vel[0].x < 0.0, "{}", c.particles.vel[0]);
    eprintln!("edge vs pin {edge:.2e} m, vertex vs point {vertex:.2e} m");
    assert!(edge < 2e-9 && vertex < 2e-9, "{edge} {vertex}");
    assert!((va - vb).length() < 1e-6);
}

/// The six faces of the box `[lo, hi]`, two triangles each.
fn box_mesh(lo: [f64; 3], hi: [f64; 3]) -> Vec<[[f64; 3]; 3]> {
    let c = |i: usize| {
        [
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        ]
    };
    // each face by its four corners, in order around it
    let faces = [
        [0, 1, 3, 2],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 3, 7, 5],
    ];
    faces
        .iter()
        .flat_map(|f| [[c(f[0]), c(f[1]), c(f[2])], [c(f[0]), c(f[2]), c(f[3])]])
        .collect()
}

/// A bed of 150 frictional spheres rained into a box of 12 triangles
/// settles as in the analytic box: the same trajectories over the first
/// 0.05 s (falling and the first impacts: bit for bit, measured; bound
/// 1e-12 m), then, as the pile's chaos takes the round-off up, the same
/// settled bed at 1 s: the walls carry the weight in both (measured
/// 1.3e-5 and 3.1e-8 of it; bound 1e-4), the mean heights agree within
/// 1.2 % (bound 3 %), no sphere leaves.
#[test]
fn a_bed_settles_in_a_box_of_triangles_as_in_the_analytic_box() {
    let (lo, hi) = ([-0.03, -0.03, 0.0], [0.03, 0.03, 0.12]);
    let path = stl("box.stl", &box_mesh(lo, hi));
    let text = |walls: &str| {
        format!(
            r#"
dimension = 3
[box]
min = [-0.04, -0.04, -0.01]
max = [0.04, 0.04, 0.13]
[time]
dt = 2e-5
duration = 1.0
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.3
friction = 0.4
[body_forces]
gravity = [0.0, 0.0, -9.81]
{walls}
[[particles]]
source = "random"
region_min = [-0.026, -0.026, 0.004]
region_max = [0.026, 0.026, 0.116]
count = 150
radius_range = [0.003, 0.004]
seed = 4
density = 2500.0
mass_model = "sphere"
"#
        )
    };
    let mut mesh = sim3(&text(&format!(
        "[[walls]]\nkind = \"mesh\"\nfile = \"{}\"",
        path.display()
    )));
    // the analytic box: planes on the mesh box's faces
    let planes: String = (0..3)
        .flat_map(|a| {
            [(lo[a], 1.0), (hi[a], -1.0)].map(|(x, s)| {
                let mut p = [0.0; 3];
                let mut n = [0.0; 3];
                p[a] = x;
                n[a] = s;
                format!("[[walls]]\nkind = \"plane\"\npoint = {p:?}\nnormal = {n:?}\n")
            })
        })
        .collect();
    let mut flat = sim3(&text(&planes));
    let mut first = 0.0f64;
    for _ in 0..25 {
        mesh.run(100).unwrap();
        flat.run(100).unwrap();
        for (a, b) in mesh.particles.pos.iter().zip(&flat.particles.pos) {
            first = first.max((*a - *b).length());
        }
    }
    mesh.run(47_500).unwrap();
    flat.run(47_500).unwrap();
    let weight: f64 = mesh.particles.mass.iter().sum::<f64>() * 9.81;
    // every wall's vertical load (the side walls carry some by friction)
    let floor = |s: &Simulation<D3>| -> f64 {
        let (l, _) = s.wall_loads();
        -l.iter().map(|l| l.force.z).sum::<f64>()
    };
    let mean_z = |s: &Simulation<D3>| {
        s.particles.pos.iter().map(|x| x.z).sum::<f64>() / s.particles.len() as f64
    };
    let (fm, ff) = (floor(&mesh), floor(&flat));
    let (zm, zf) = (mean_z(&mesh), mean_z(&flat));
    eprintln!(
        "first 0.05 s within {first:.2e} m; floor {:.2e} / {:.2e} of the weight; mean height {zm:.5} vs {zf:.5} m ({:.2e})",
        (fm - weight).abs() / weight,
        (ff - weight).abs() / weight,
        (zm - zf).abs() / zf
    );
    assert_eq!(mesh.particles.len(), 150);
    assert_eq!(flat.particles.len(), 150);
    assert!(first < 1e-12, "{first}");
    assert!((fm - weight).abs() < 1e-4 * weight, "{fm} {weight}");
    assert!((ff - weight).abs() < 1e-4 * weight, "{ff} {weight}");
    assert!((zm - zf).abs() < 0.03 * zf, "{zm} {zf}");
}

/// 2D: a disc bouncing on a polyline floor of many segments bounces as on
/// the analytic line (landing inside a segment and on a joint), a disc
/// thrown at a segment's free end bounces as on a pin there (radius
/// 1e-10 m), and a polyline moving as a belt drags a disc as the moving
/// plane does, with the ledger closing against its work. Measured:
/// 1.0e-17 m from the line (bound 1e-15), 7.5e-10 m from the pin (bound
/// 2e-9).
#[test]
fn polylines_in_2d() {
    let text = |wall: &str, pos: &str, vel: &str, mu: f64| {
        format!(
            r#"
dimension = 2
[box]
min = [-0.5, -0.5]
max = [0.5, 0.5]
[time]
dt = 1e-5
duration = 0.3
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.6
friction = {mu}
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
{wall}
[[particles]]
source = "list"
particles = [{{ pos = {pos}, vel = {vel} }}]
radius = 0.01
density = 2500.0
mass_model = "sphere"
"#
        )
    };
    let points: Vec<String> = (0..=16)
        .map(|k| format!("[{}, 0.0]", -0.4 + 0.05 * k as f64))
        .collect();
    let poly = format!("kind = \"polyline\"\npoints = [{}]", points.join(", "));
    let line = "kind = \"plane\"\npoint = [0.0, 0.0]\nnormal = [0.0, 1.0]";
    let mut worst = 0.0f64;
    for (pos, mu) in [
        ("[0.013, 0.05]", 0.5),
        ("[0.05, 0.05]", 0.0),
        ("[0.05, 0.05]", 0.5),
    ] {
        let mut a = sim2(&text(&poly, pos, "[0.0, 0.0]", mu));
        let mut b = sim2(&text(line, pos, "[0.0, 0.0]", mu));
        for _ in 0..300 {
            a.run(100).unwrap();
            b.run(100).unwrap();
            worst = worst.max((a.particles.pos[0] - b.particles.pos[0]).length());
            assert!(a.contacts().len() <= 1);
        }
    }
    eprintln!("polyline floor vs line: {worst:.2e} m");
    assert!(worst < 1e-15, "{worst}");
    // a free end: the segment (0, 0)-(0.3, 0), a disc thrown at its end
    let seg = "kind = \"polyline\"\npoints = [[0.0, 0.0], [0.3, 0.0]]";
    let pin = "kind = \"cylinder\"\npoint = [0.0, 0.0]\nradius = 1e-10\ninside = false";
    let (pos, vel) = ("[-0.03, 0.004]", "[1.0, 0.0]");
    let text0 =
        |w: &str| text(w, pos, vel, 0.0).replace("gravity = [0.0, -9.81]", "gravity = [0.0, 0.0]");
    let mut a = sim2(&text0(seg));
    let mut b = sim2(&text0(pin));
    a.run(10_000).unwrap();
    b.run(10_000).unwrap();
    let end = (a.particles.pos[0] - b.particles.pos[0]).length();
    eprintln!("segment end vs pin: {end:.2e} m");
    assert!(a.particles.vel[0].x < 0.0 && a.particles.vel[0].y > 0.0);
    assert!(end < 2e-9, "{end}");
    // a belt: the polyline and the line moving at 0.2 m/s along x drag
    // a disc alike (it slips, then rolls), the ledger closing against
    // the belt's work (measured 1.9e-6 of it; bound 1e-5)
    let belt = |w: &str| format!("{w}\nvelocity = [0.2, 0.0]");
    let mut a = sim2(&text(&belt(&poly), "[0.0, 0.0101]", "[0.0, 0.0]", 0.5));
    let mut b = sim2(&text(&belt(line), "[0.0, 0.0101]", "[0.0, 0.0]", 0.5));
    let e0 = a.energies().total();
    a.run(30_000).unwrap();
    b.run(30_000).unwrap();
    let (va, vb) = (a.particles.vel[0], b.particles.vel[0]);
    let e = a.energies();
    let ledger = (e.total() - e0).abs() / e.wall_work;
    eprintln!(
        "belt: {} vs {} m/s, ledger {ledger:.1e} of the belt's work",
        va.x, vb.x
    );
    assert!((va - vb).length() < 1e-12, "{va} {vb}");
    assert!(va.x > 0.05, "{va}");
    assert!(e.wall_work > 0.0 && ledger < 1e-5, "{ledger}");
}
