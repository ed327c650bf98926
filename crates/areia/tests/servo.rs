//! Servo (stress-controlled) walls: the lid of a 2D uniaxial compression
//! (scenarios/compression_2d.toml) moves down until the discs push on it
//! with the target load and holds it; the packing's stress tensor, from
//! its contacts and velocities, then equals the stresses the walls
//! carry; the energy ledger closes against the lid's work. Servo walls
//! holding a pressure over their current area keep it while the cell
//! shrinks: an isotropic compression in 2D, a true triaxial one in 3D.

use areia::math::D2;
use areia::measure::slab_stress;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;

fn compression(duration: f64) -> Simulation<D2> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/compression_2d.toml"
    ))
    .unwrap()
    .replace("duration = 0.4", &format!("duration = {duration}"));
    let AnyScenario::D2(s) = load_str(&text, "compression_2d.toml", std::path::Path::new("."))
        .expect("the shipped scenario loads")
    else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

/// The lid (wall 3, the box's top side) holds 200 N/m over the 0.1 m
/// width, 20 N. It reaches the packing at about 0.17 s, moving at its
/// 0.3 m/s limit; from 0.25 s on its elastic load, sampled every 1000
/// steps, stays within 7.6e-5 of the target (measured; bound 1.5e-4), and
/// the total load on it (the dashpots included, walls.csv's force)
/// within 8.4e-5 (bound 2e-4); the ledger closes within 6.1e-5 of the
/// lid's work (bound 2e-4).
#[test]
fn a_servo_lid_holds_its_target_load() {
    let mut sim = compression(0.35);
    let e0 = sim.energies().total();
    let lid = 3;
    let target = sim.params().walls[lid].servo.unwrap().target;
    assert!((target - 20.0).abs() < 1e-12, "{target}");
    let steps = |t: f64| (t / sim.params().dt).round() as u64;
    let (s1, s2) = (steps(0.25), steps(0.35));
    sim.run(s1).unwrap();
    let (mut worst, mut worst_total) = (0.0f64, 0.0f64);
    let mut heights = Vec::new();
    while sim.step_count() < s2 {
        sim.run(1000).unwrap();
        let w = sim.params().walls[lid];
        let load = w.servo.unwrap().load;
        worst = worst.max((load - target).abs() / target);
        let total = sim.wall_loads().0[lid].force.y;
        worst_total = worst_total.max((total - target).abs() / target);
        heights.push(w.point.y);
    }
    eprintln!("elastic load within {worst:.2e}, total within {worst_total:.2e} of the target");
    assert!(worst < 1.5e-4, "{worst}");
    assert!(worst_total < 2e-4, "{worst_total}");
    // the lid came down and stays: its height over the hold varies by
    // less than a micrometre
    let (lo, hi) = heights
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &h| (a.min(h), b.max(h)));
    eprintln!("lid at {lo:.6} .. {hi:.6} m");
    assert!(lo < 0.07 && hi - lo < 1e-6, "{lo} {hi}");
    // the energy the lid put in is accounted for
    let e = sim.energies();
    let drift = (e.total() - e0).abs() / e.wall_work;
    eprintln!(
        "ledger drift {drift:.2e} of the lid's work {:.3e} J",
        e.wall_work
    );
    assert!(e.wall_work > 0.0 && drift < 2e-4, "{drift}");
}

/// The boundary's stress `−(1/A) Σ f ⊗ x_c` over the wall contacts
/// (force on the particle, foot `x_c`) of a 2D packing of area `area`.
fn boundary_stress(sim: &Simulation<D2>, area: f64) -> [[f64; 2]; 2] {
    let mut b = [[0.0; 2]; 2];
    for c in sim.contacts() {
        if let areia::sim::Touching::Wall(_) = c.b {
            let (f, x) = (c.force.to_array(), c.point.to_array());
            for (row, fa) in b.iter_mut().zip(f) {
                for (v, xb) in row.iter_mut().zip(x) {
                    *v -= fa * xb / area;
                }
            }
        }
    }
    b
}

/// In equilibrium the mean stress of the packing between the walls,
/// `(1/A) Σ f ⊗ l` over the contacts (the walls' included, branch to the
/// foot) plus the kinetic part, equals the walls' tractions: σ_yy the
/// lid's load over the width, σ_xx the side walls' over the lid's height
/// (the walls are smooth), and every component the boundary's
/// `−(1/A) Σ f ⊗ x_c` over the wall contacts (force on the particle,
/// foot `x_c`), the shear ones included (they are not zero: the lid's
/// and the floor's centres of pressure need not line up); without gravity
/// the floor carries what the lid does. Measured at 0.35 s: 5.0e-7 and
/// 4.5e-7 relative for σ_yy and σ_xx, the boundary tensor within 9.2e-6
/// of σ_yy, the floor within 6.2e-7 of the lid (bounds 3e-6, 3e-6, 3e-5,
/// 3e-6). K0 = σ_xx/σ_yy comes out 0.77. Each 2 cm slab wholly below
/// the lid (stress.csv's) has σ_yy within 7.9e-7 of the lid's pressure
/// (bound 3e-6).
#[test]
fn the_stress_tensor_equals_the_wall_stress() {
    let mut sim = compression(0.35);
    sim.run((0.35 / sim.params().dt).round() as u64).unwrap();
    let prm = sim.params();
    let (width, lid) = (prm.box_max.x - prm.box_min.x, prm.walls[3].point.y);
    let height = lid - prm.box_min.y;
    let area = width * height;
    let box_area = width * (prm.box_max.y - prm.box_min.y);
    let slab = slab_stress(&sim, 1, 1).unwrap().remove(0);
    // slab_stress divides by the box's area; the packing fills the lid's
    let s = slab.total().map(|row| row.map(|x| x * box_area / area));
    let (planes, _) = sim.wall_loads();
    let top = planes[3].force.y;
    let floor = -planes[2].force.y;
    let sides = 0.5 * (-planes[0].force.x + planes[1].force.x);
    let (syy, sxx) = (top / width, sides / height);
    let e_yy = (s[1][1] - syy).abs() / syy;
    let e_xx = (s[0][0] - sxx).abs() / sxx;
    let e_floor = (floor - top).abs() / top;
    let b = boundary_stress(&sim, area);
    let e_b = (0..2)
        .flat_map(|i| (0..2).map(move |j| (i, j)))
        .map(|(i, j)| (s[i][j] - b[i][j]).abs() / syy)
        .fold(0.0, f64::max);
    eprintln!(
        "sigma_yy {:.6} vs {syy:.6} ({e_yy:.1e}), sigma_xx {:.6} vs {sxx:.6} ({e_xx:.1e}), \
         sigma_xy {:.4} (boundary {:.4}), tensor vs boundary {e_b:.1e}, floor {e_floor:.1e}, \
         K0 = {:.3}",
        s[1][1],
        s[0][0],
        s[0][1],
        b[0][1],
        sxx / syy
    );
    // stress.csv's slabs (2 cm, as the scenario asks): each one wholly
    // below the lid carries the lid's pressure across every plane in it
    let slabs = slab_stress(&sim, 1, 6).unwrap();
    let under: Vec<_> = slabs.iter().filter(|s| s.hi < lid).collect();
    assert_eq!(under.len(), 3);
    let e_slab = under
        .iter()
        .map(|s| (s.total()[1][1] - syy).abs() / syy)
        .fold(0.0, f64::max);
    eprintln!("slabs under the lid: sigma_yy within {e_slab:.1e}");
    assert!(e_slab < 3e-6, "{e_slab}");
    assert!(e_yy < 3e-6, "{e_yy}");
    assert!(e_xx < 3e-6, "{e_xx}");
    assert!(e_b < 3e-5, "{e_b}");
    assert!(e_floor < 3e-6, "{e_floor}");
}

/// An isotropic compression: the box's right and top sides are servo
/// walls holding 200 N/m each, without gravity, so that the cell shrinks
/// in both directions. A pressure is held over the wall's current area,
/// the span between the walls across the other axis, which here shrinks
/// by a quarter: a target fixed over the box's width would be off by as
/// much. Measured from 0.2 s (sampled every 1000 steps to 0.3 s): each
/// servo wall's elastic load is the pressure times the other wall's
/// current span within 2.7e-5 (bound 6e-5); at 0.3 s σ_xx and σ_yy are
/// the pressure within 5.4e-7 and 2.1e-7, and σ_xy (7 % of it: the
/// walls' centres of pressure do not line up) the boundary's within
/// 3.5e-7 of the pressure (bounds 2e-6).
#[test]
fn servo_walls_hold_a_pressure_while_the_cell_shrinks() {
    let text = r#"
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
restitution = 0.3
friction = 0.3
[contact.wall]
law = "linear"
k_r = 1e5
restitution = 0.3
[[walls]]
kind = "box"
sides = ["x_min", "y_min"]
[[walls]]
kind = "box"
sides = ["x_max", "y_max"]
pressure = 200.0
max_speed = 0.3
gain = 2.0
[[particles]]
source = "random"
region_min = [0.0025, 0.0025]
region_max = [0.0975, 0.0975]
count = 350
radius_range = [0.0018, 0.0022]
density = 2500.0
mass_model = "sphere"
seed = 4
"#;
    let AnyScenario::D2(s) = load_str(text, "isotropic.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!("2D expected")
    };
    let mut sim = s.simulation().unwrap();
    let p = 200.0;
    let walls = |sim: &Simulation<D2>| {
        let w = &sim.params().walls;
        // x_min, y_min, then x_max, y_max
        (w[0].point.x, w[1].point.y, w[2], w[3])
    };
    let steps = |t: f64| (t / 1e-6f64).round() as u64;
    sim.run(steps(0.2)).unwrap();
    let mut worst: f64 = 0.0;
    while sim.step_count() < steps(0.3) {
        sim.run(1000).unwrap();
        let (x0, y0, right, top) = walls(&sim);
        let (width, height) = (right.point.x - x0, top.point.y - y0);
        for (w, span) in [(right, height), (top, width)] {
            let s = w.servo.unwrap();
            assert!((s.target - p * span).abs() <= 1e-12 * s.target, "target");
            worst = worst.max((s.load - p * span).abs() / (p * span));
        }
    }
    let (x0, y0, right, top) = walls(&sim);
    let (width, height) = (right.point.x - x0, top.point.y - y0);
    // the cell shrank by a quarter each way
    assert!(width < 0.08 && height < 0.08, "{width} {height}");
    let prm = sim.params();
    let box_area = (prm.box_max.x - prm.box_min.x) * (prm.box_max.y - prm.box_min.y);
    let slab = slab_stress(&sim, 1, 1).unwrap().remove(0);
    let st = slab
        .total()
        .map(|row| row.map(|x| x * box_area / (width * height)));
    // the smooth walls carry no shear, but their centres of pressure need
    // not line up: σ_xy is the boundary's −(1/A) Σ f_x y_c, not zero
    let b = boundary_stress(&sim, width * height);
    let (exx, eyy, exy) = (
        (st[0][0] - p).abs() / p,
        (st[1][1] - p).abs() / p,
        (st[0][1] - b[0][1]).abs() / p,
    );
    eprintln!(
        "cell {width:.5} x {height:.5} m; loads within {worst:.2e} of p times the span; \
         sigma_xx {:.4} sigma_yy {:.4} sigma_xy {:.3} (boundary {:.3}) ({exx:.1e} {eyy:.1e} {exy:.1e})",
        st[0][0], st[1][1], st[0][1], b[0][1]
    );
    assert!(worst < 6e-5, "{worst}");
    assert!(exx < 2e-6 && eyy < 2e-6 && exy < 2e-6, "{exx} {eyy} {exy}");
}

/// A true triaxial compression in 3D: three servo walls (the box's
/// x_max, y_max and z_max sides) hold 15, 12.5 and 10 kPa against the
/// three fixed sides, without gravity (μ = 0.5: at these ratios the
/// packing does not yield, at 3 : 2 : 1 with μ = 0.3 it flows without
/// end); each wall's area is the product of the two other spans, which
/// change as the other walls move: the cell shrinks from 40 mm to 26–27
/// mm, its cross-sections to 44 % of the box's. Measured from 0.25 s to
/// 0.3 s: each elastic load within 3.1e-4 of its pressure times its
/// current area (bound 6e-4); at 0.3 s the packing's stresses along the
/// axes are the three pressures within 1.2e-4 (bound 3e-4).
#[test]
fn a_true_triaxial_cell_holds_three_pressures() {
    let text = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
[time]
dt = 1e-6
duration = 0.3
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.3
friction = 0.5
[contact.wall]
law = "linear"
k_r = 1e5
restitution = 0.3
[[walls]]
kind = "box"
sides = ["x_min", "y_min", "z_min"]
[[walls]]
kind = "box"
sides = ["x_max"]
pressure = 15000.0
max_speed = 0.1
gain = 2.0
[[walls]]
kind = "box"
sides = ["y_max"]
pressure = 12500.0
max_speed = 0.1
gain = 2.0
[[walls]]
kind = "box"
sides = ["z_max"]
pressure = 10000.0
max_speed = 0.1
gain = 2.0
[[particles]]
source = "random"
region_min = [0.002, 0.002, 0.002]
region_max = [0.038, 0.038, 0.038]
count = 300
radius_range = [0.0018, 0.0022]
density = 2500.0
seed = 5
"#;
    let AnyScenario::D3(s) = load_str(text, "triaxial.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!("3D expected")
    };
    let mut sim = s.simulation().unwrap();
    let pressures = [15000.0, 12500.0, 10000.0];
    // walls: x_min, y_min, z_min, then x_max, y_max, z_max
    let spans = |sim: &Simulation<areia::math::D3>| -> [f64; 3] {
        let w = &sim.params().walls;
        [
            w[3].point.x - w[0].point.x,
            w[4].point.y - w[1].point.y,
            w[5].point.z - w[2].point.z,
        ]
    };
    let steps = |t: f64| (t / 1e-6f64).round() as u64;
    sim.run(steps(0.25)).unwrap();
    let mut worst: f64 = 0.0;
    while sim.step_count() < steps(0.3) {
        sim.run(1000).unwrap();
        let l = spans(&sim);
        for a in 0..3 {
            let area = l[(a + 1) % 3] * l[(a + 2) % 3];
            let s = sim.params().walls[3 + a].servo.unwrap();
            worst = worst.max((s.load - pressures[a] * area).abs() / (pressures[a] * area));
        }
    }
    let l = spans(&sim);
    // a target over the box's cross-section would be off by half
    assert!(l.iter().all(|&x| x < 0.03), "the cell shrank: {l:?}");
    let prm = sim.params();
    let box_vol: f64 = (0..3).map(|a| prm.box_max[a] - prm.box_min[a]).product();
    let slab = slab_stress(&sim, 2, 1).unwrap().remove(0);
    let st = slab
        .total()
        .map(|row| row.map(|x| x * box_vol / (l[0] * l[1] * l[2])));
    let e = (0..3)
        .map(|a| (st[a][a] - pressures[a]).abs() / pressures[a])
        .fold(0.0, f64::max);
    eprintln!(
        "cell {:.5} x {:.5} x {:.5} m; loads within {worst:.2e} of p times the area; \
         principal stresses {:.2} {:.2} {:.2} ({e:.1e})",
        l[0], l[1], l[2], st[0][0], st[1][1], st[2][2]
    );
    assert!(worst < 6e-4, "{worst}");
    assert!(e < 3e-4, "{e}");
}
