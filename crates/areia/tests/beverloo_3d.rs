//! Beverloo in 3D: a flat-bottomed silo whose floor is a mesh wall (a
//! square plate of triangles with a circular orifice of diameter D, its
//! rim made of edges) discharges at a steady rate
//! W = C ρ_b √g (D − k d)^{5/2}; C and k are fitted from four orifices.

mod common;

use areia::math::D3;
use areia::measure::slab_stress;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::{EscapeRoute, Simulation};

/// Mean grain diameter (m).
const D_GRAIN: f64 = 0.006;
/// Half the silo's width (m).
const HALF: f64 = 0.05;

/// The plate at z = 0 with a circular hole of radius `a` (64 chords), as
/// triangles: each chord joined to the square [-HALF, HALF]²'s boundary
/// along the rays through its ends (64 chords put a ray through each
/// corner, so the plate covers the whole square).
fn plate(a: f64) -> Vec<[[f64; 3]; 3]> {
    const K: usize = 64;
    let ring = |k: usize| {
        let t = std::f64::consts::TAU * k as f64 / K as f64;
        let (c, s) = (t.cos(), t.sin());
        // where the ray meets the square
        let l = HALF / c.abs().max(s.abs());
        ([a * c, a * s, 0.0], [l * c, l * s, 0.0])
    };
    let mut out = Vec::new();
    for k in 0..K {
        let (i0, o0) = ring(k);
        let (i1, o1) = ring(k + 1);
        out.push([i0, o0, o1]);
        out.push([i0, o1, i1]);
    }
    out
}

fn stl(path: &std::path::Path, tris: &[[[f64; 3]; 3]]) {
    let mut s = String::from("solid plate\n");
    for t in tris {
        s += "facet normal 0 0 1\nouter loop\n";
        for v in t {
            s += &format!("vertex {:e} {:e} {:e}\n", v[0], v[1], v[2]);
        }
        s += "endloop\nendfacet\n";
    }
    s += "endsolid plate\n";
    std::fs::write(path, s).unwrap();
}

fn silo(orifice: f64) -> Simulation<D3> {
    let dir = std::env::temp_dir().join(format!("areia-beverloo3d-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("plate_{orifice}.stl"));
    stl(&path, &plate(0.5 * orifice));
    let text = format!(
        r#"
dimension = 3
[box]
min = [-{HALF}, -{HALF}, -0.04]
max = [{HALF}, {HALF}, 0.4]
[time]
dt = 2e-5
duration = 0.9
[search]
skin = 0.0012
[contact.particle]
law = "linear"
k_r = 1e3
restitution = 0.5
friction = 0.5
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "x_max", "y_min", "y_max"]
[[walls]]
kind = "mesh"
file = "{}"
[[outlets]]
region_min = [-{HALF}, -{HALF}, -0.04]
region_max = [{HALF}, {HALF}, -0.02]
[[particles]]
source = "random"
region_min = [-0.047, -0.047, 0.004]
region_max = [0.047, 0.047, 0.39]
count = 4000
radius_range = [0.0027, 0.0033]
density = 2500.0
mass_model = "sphere"
seed = 5
"#,
        path.display()
    );
    let AnyScenario::D3(s) = load_str(&text, "silo3d.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!("3D expected")
    };
    s.simulation().unwrap()
}

/// The discharge rates (kg/s) over 0.5..0.7 s and 0.7..0.9 s (the bed
/// formed, its top still far above the orifice) and the bed's bulk
/// density (kg/m³) at 0.5 s, 1 to 4 cm above the floor.
fn discharge(orifice: f64) -> (f64, f64, f64) {
    let mut sim = silo(orifice);
    let dt = sim.params().dt;
    let mut marks = Vec::new();
    let mut rho_b = 0.0;
    for t in [0.5, 0.7, 0.9] {
        sim.run(((t - sim.time()) / dt).round() as u64).unwrap();
        marks.push((sim.time(), sim.discharged()[0].1));
        if t == 0.5 {
            // slabs of 1 cm: the bed between 1 and 4 cm above the floor
            let slabs = slab_stress(&sim, 2, 44).unwrap();
            let phi: Vec<f64> = slabs
                .iter()
                .filter(|s| s.lo >= 0.0099 && s.hi <= 0.0401)
                .map(|s| s.solid_fraction)
                .collect();
            rho_b = 2500.0 * phi.iter().sum::<f64>() / phi.len() as f64;
        }
    }
    assert!(
        sim.escapes()
            .iter()
            .all(|e| e.through == EscapeRoute::Outlet(0))
    );
    let rate = |a: usize, b: usize| (marks[b].1 - marks[a].1) / (marks[b].0 - marks[a].0);
    (rate(0, 1), rate(1, 2), rho_b)
}

#[test]
fn a_3d_silo_with_a_mesh_floor_discharges_as_beverloo_says() {
    let sizes = [0.024, 0.030, 0.036, 0.042];
    let runs: Vec<_> = sizes.iter().map(|&d| discharge(d)).collect();
    for (d, r) in sizes.iter().zip(&runs) {
        eprintln!(
            "D {d:.3}: {:.4} then {:.4} kg/s, rho_b {:.0} kg/m3",
            r.0, r.1, r.2
        );
    }
    let points: Vec<(f64, f64)> = sizes
        .iter()
        .zip(&runs)
        .map(|(&d, r)| (d, 0.5 * (r.0 + r.1)))
        .collect();
    let rho_b = runs.iter().map(|r| r.2).sum::<f64>() / runs.len() as f64;
    let (c, k, resid) = common::beverloo_fit(&points, 2.5, rho_b, D_GRAIN);
    eprintln!(
        "Beverloo 3D: C = {c:.3}, k = {k:.3}, rho_b = {rho_b:.0} kg/m3, fit within {resid:.2e}"
    );
    // measured: C = 0.533, k = 1.43 (d = 6 mm), the 5/2 law within 0.72 %
    // of W^(2/5) at every orifice; k lies in Beverloo's band (1..3), C
    // just below the 0.55..0.65 of the literature (rho_b here is the
    // static bed's, 1427 kg/m³, phi = 0.57). Guarded at the measured
    // values, within the scatter another seed gives (10 %)
    assert!((0.48..0.59).contains(&c), "C = {c}");
    assert!((1.0..2.0).contains(&k), "k = {k}");
    assert!(resid < 0.02, "the 5/2 law misses an orifice by {resid}");
    // the rate does not depend on the fill height: the two windows
    // (0.5..0.7 s, 0.7..0.9 s, the bed's top falling) within 8.2 %
    for (d, r) in sizes.iter().zip(&runs) {
        assert!(
            (r.0 / r.1 - 1.0).abs() < 0.12,
            "D = {d}: {} then {} kg/s",
            r.0,
            r.1
        );
    }
}
