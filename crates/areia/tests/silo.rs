//! Beverloo: a flat-bottomed 2D silo (the shipped `silo_2d.toml`)
//! discharges through a slot at a steady rate that does not depend on
//! the fill height, W = C ρ_b √g (D − k d)^{3/2}; C and k are fitted
//! from four openings. The outlet removes what falls through, and the
//! energy ledger closes with the discharged energy counted.

mod common;

use areia::math::D2;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::{EscapeRoute, Simulation};

/// Mean grain diameter (m).
const D_GRAIN: f64 = 0.004;

/// The shipped silo with `left` floor discs on each side of the slot
/// (41 in the shipped one: D = 0.2 m − 4 mm × left).
fn silo(left: i64) -> Simulation<D2> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/silo_2d.toml"
    ))
    .unwrap()
    .replace("counts = [41, 1]", &format!("counts = [{left}, 1]"))
    .replace(
        "origin = [0.119, 0.0]",
        &format!(
            "origin = [{}, 0.0]",
            0.2 - 0.001 - 0.002 * (left - 1) as f64
        ),
    );
    let AnyScenario::D2(s) = load_str(&text, "silo.toml", std::path::Path::new(".")).unwrap()
    else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

/// Runs the silo with `n` floor discs per side: the opening D (m), the
/// discharge rates (kg/s) over 0.3..0.65 s and 0.65..1.0 s, the bed's
/// bulk density (kg/m², 2D) and the ledger's residual over the energy
/// dissipated (the discharged energy counted as removed).
fn discharge(n: i64) -> (f64, [f64; 2], f64, f64) {
    let mut sim = silo(n);
    let dt = sim.params().dt;
    let opening = 0.2 - 2.0 * 0.002 * n as f64;
    let e0 = sim.energies().total();
    let mass_at = |sim: &Simulation<D2>| sim.discharged()[0].1;
    let mut marks = Vec::new();
    let mut rho_b = 0.0;
    for t in [0.3, 0.65, 1.0] {
        sim.run(((t - sim.time()) / dt).round() as u64).unwrap();
        marks.push((sim.time(), mass_at(&sim)));
        if t == 0.3 {
            // the bulk density of the bed away from the walls and the
            // slot: mass with centres in [0.02, 0.18] x [0.03, 0.09]
            let p = &sim.particles;
            let m: f64 = (0..p.len())
                .filter(|&i| p.inv_mass[i] > 0.0)
                .filter(|&i| {
                    let x = p.pos[i];
                    (0.02..0.18).contains(&x.x) && (0.03..0.09).contains(&x.y)
                })
                .map(|i| p.mass[i])
                .sum();
            rho_b = m / (0.16 * 0.06);
        }
    }
    let rate = |a: usize, b: usize| (marks[b].1 - marks[a].1) / (marks[b].0 - marks[a].0);
    // every removal went through the outlet
    assert!(
        sim.escapes()
            .iter()
            .all(|e| e.through == EscapeRoute::Outlet(0))
    );
    let e = sim.energies();
    (
        opening,
        [rate(0, 1), rate(1, 2)],
        rho_b,
        (e.total() - e0) / e.all_dissipated(),
    )
}

#[test]
fn a_silo_discharges_as_beverloo_says() {
    let runs: Vec<_> = [45, 43, 41, 39].into_iter().map(discharge).collect();
    for r in &runs {
        eprintln!(
            "D {:.3} rates {:?} rho_b {:.3} ledger {:e}",
            r.0, r.1, r.2, r.3
        );
    }
    // W^(2/3) is linear in D: slope (C rho_b sqrt g)^(2/3), intercept
    // -slope k d
    let points: Vec<(f64, f64)> = runs
        .iter()
        .map(|r| (r.0, 0.5 * (r.1[0] + r.1[1])))
        .collect();
    let rho_b = runs.iter().map(|r| r.2).sum::<f64>() / runs.len() as f64;
    let (c, k, resid) = common::beverloo_fit(&points, 1.5, rho_b, D_GRAIN);
    eprintln!(
        "Beverloo 2D: C = {c:.3}, k = {k:.3}, rho_b = {rho_b:.3} kg/m^2, worst fit residual {resid:e}"
    );
    // measured: C = 1.20, k = 2.17 (d = 4 mm), the fit within 3.7 % of
    // W^(2/3) at every opening. k lies in Beverloo's band (1..3); C is
    // the 2D slot's (bulk areal density, discs), not the 3D orifice's
    // 0.55..0.65, and is guarded at its measured value
    assert!((1.0..3.0).contains(&k), "k = {k}");
    assert!((1.0..1.4).contains(&c), "C = {c}");
    assert!(resid < 0.08, "the 3/2 law misses an opening by {resid}");
    // the rate does not depend on the fill height (openings of 7 d and
    // more; at 5 d the flow is intermittent): 2.3..3.0 % apart
    for r in &runs[1..] {
        let [w1, w2] = r.1;
        assert!(
            (w1 / w2 - 1.0).abs() < 0.05,
            "D = {}: {w1} then {w2} kg/s",
            r.0
        );
    }
    // the ledger closes with the discharged particles' energy removed:
    // at most 2.0e-3 of the energy dissipated (5e-3 allowed)
    for r in &runs {
        assert!(r.3.abs() < 5e-3, "D = {}: ledger residual {:e}", r.0, r.3);
    }
}
