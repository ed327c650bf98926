//! The report's Figure 3: run time of the block drop with the cell grid and
//! with the brute-force search for N = 50, 100, ..., 500; a line and a
//! parabola fitted as in the report; the crossover; then the grid alone up to
//! 10⁵ (or `--max`) particles.
//!
//! ```text
//! cargo run --release -p areia --example figure3 -- [--steps 4000] [--max 100000] [--csv figure3.csv]
//! ```
//! The block is the report's (dense square lattice of 1 cm discs dropped 1 cm
//! in a closed box, undamped linear spring k_r = 1e4 N/m, Δt = 1e-5 s),
//! with analytic walls so that N counts every particle. The comparison uses
//! the report's scheme (`skin = 0`: the search runs at every step); the
//! extension to large N uses areia's default Verlet list (skin 0.1 d).

use std::path::Path;
use std::time::Instant;

use areia::prelude::*;
use areia::scenario::{AnyScenario, load_str};

fn block(n: usize, search: &str, skin: f64) -> areia::scenario::Setup<D2> {
    let nx = (n as f64).sqrt().ceil() as usize;
    let m = nx.div_ceil(8).max(1);
    let l = (nx + 2 * m) as f64 * 0.01;
    let ny = n.div_ceil(nx);
    let text = format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [{l}, {l}]
[time]
dt = 1e-5
steps = 1
[search]
method = "{search}"
skin = {skin:?}
[contact.particle]
law = "linear"
k_r = 1e4
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "lattice"
origin = [{ox}, 0.01]
counts = [{nx}, {ny}]
radius = 0.005
density = 2500.0
mass_model = "sphere"
"#,
        ox = m as f64 * 0.01
    );
    let AnyScenario::D2(mut s) = load_str(&text, "figure3 block", Path::new(".")).unwrap() else {
        unreachable!()
    };
    // keep exactly n particles: drop the surplus of the last row
    let keep: Vec<bool> = (0..s.particles.len()).map(|i| i < n).collect();
    s.particles.retain(&keep);
    s
}

/// Best-of-`reps` wall time of `steps` steps (s).
fn time(n: usize, search: &str, skin: f64, steps: u64, reps: usize) -> f64 {
    let setup = block(n, search, skin);
    (0..reps)
        .map(|_| {
            let mut sim = setup.simulation().unwrap();
            let t = Instant::now();
            sim.run(steps).unwrap();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Least squares fit of y = Σ c_k x^k, k = 0..=deg (normal equations,
/// Gauss-Jordan elimination with partial pivoting).
#[allow(clippy::needless_range_loop)] // matrix indices read best as indices
fn polyfit(x: &[f64], y: &[f64], deg: usize) -> Vec<f64> {
    let m = deg + 1;
    let mut a = vec![vec![0.0; m + 1]; m];
    for (xi, yi) in x.iter().zip(y) {
        for r in 0..m {
            for c in 0..m {
                a[r][c] += xi.powi((r + c) as i32);
            }
            a[r][m] += yi * xi.powi(r as i32);
        }
    }
    for col in 0..m {
        let piv = (col..m)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap();
        a.swap(col, piv);
        for r in 0..m {
            if r != col {
                let f = a[r][col] / a[col][col];
                for c in col..=m {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    (0..m).map(|r| a[r][m] / a[r][r]).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
            .unwrap_or(default.to_string())
    };
    let steps: u64 = arg("--steps", "4000").parse().unwrap();
    let max: usize = arg("--max", "100000").parse().unwrap();
    let csv_path = arg("--csv", "figure3.csv");
    let mut csv = String::from("n,search,steps,seconds,particle_steps_per_second\n");
    let ns: Vec<usize> = (1..=10).map(|k| 50 * k).collect();
    let (mut tg, mut tb) = (Vec::new(), Vec::new());
    println!("Figure 3: {steps} steps of the block drop (best of 3)");
    println!("{:>6} {:>12} {:>12}", "N", "grid (s)", "brute (s)");
    for &n in &ns {
        let g = time(n, "cell-grid", 0.0, steps, 3);
        let b = time(n, "brute-force", 0.0, steps, 3);
        println!("{n:>6} {g:>12.5} {b:>12.5}");
        csv += &format!(
            "{n},cell-grid,{steps},{g},{}\n",
            n as f64 * steps as f64 / g
        );
        csv += &format!(
            "{n},brute-force,{steps},{b},{}\n",
            n as f64 * steps as f64 / b
        );
        tg.push(g);
        tb.push(b);
    }
    let x: Vec<f64> = ns.iter().map(|&n| n as f64).collect();
    let lin = polyfit(&x, &tg, 1);
    let quad = polyfit(&x, &tb, 2);
    println!("C_grid(n)  = {:.6e} n + {:.6e}", lin[1], lin[0]);
    println!(
        "C_brute(n) = {:.6e} n^2 + {:.6e} n + {:.6e}",
        quad[2], quad[1], quad[0]
    );
    // crossover: quad(n) = lin(n)
    let (a, b, c) = (quad[2], quad[1] - lin[1], quad[0] - lin[0]);
    let disc = b * b - 4.0 * a * c;
    if a > 0.0 && disc >= 0.0 {
        let r = (-b + disc.sqrt()) / (2.0 * a);
        println!("crossover  n = {r:.1} (brute force is faster below)");
    } else {
        println!("crossover  none in the fit (grid faster everywhere)");
    }
    println!(
        "the report: C_hash = 0.115758 n + 1.466667, C_trivial = 0.000774 n^2 - 0.004864 n + 1.916666, crossover ~150"
    );
    println!();
    println!("grid with a Verlet list (skin 0.1 d, areia's default), 200 steps:");
    println!("{:>9} {:>12} {:>18}", "N", "seconds", "particle-steps/s");
    let mut big = Vec::new();
    let mut n = 1000;
    while n <= max {
        let t = time(n, "cell-grid", 0.001, 200, 1);
        let rate = n as f64 * 200.0 / t;
        println!("{n:>9} {t:>12.5} {rate:>18.4e}");
        csv += &format!("{n},cell-grid,200,{t},{rate}\n");
        big.push((n as f64, t));
        n *= 10;
    }
    if big.len() >= 2 {
        let lx: Vec<f64> = big.iter().map(|p| p.0.ln()).collect();
        let ly: Vec<f64> = big.iter().map(|p| p.1.ln()).collect();
        let fit = polyfit(&lx, &ly, 1);
        println!("fitted cost exponent (t ∝ N^k): k = {:.3}", fit[1]);
    }
    std::fs::write(&csv_path, csv).unwrap();
    println!("wrote {csv_path}");
}
