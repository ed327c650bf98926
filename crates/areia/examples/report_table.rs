//! The report's findings on its block drop (SPEC §6): energy conservation
//! and maximum overlap against the time step and the integrator, for the
//! frozen-particle walls and the analytic walls. Prints a Markdown table.
//!
//! ```text
//! cargo run --release -p areia --example report_table
//! ```

use std::path::Path;

use areia::integrate::Integrator;
use areia::run::run;
use areia::scenario::{AnyScenario, load_file};

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    println!(
        "| walls | integrator | dt (s) | steps | energy drift / peak KE | max excursion / peak KE | max overlap (% of r) | outcome |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let cases: &[(Integrator, f64)] = &[
        (Integrator::VelocityVerlet, 1e-4),
        (Integrator::VelocityVerlet, 1e-5),
        (Integrator::VelocityVerlet, 1e-6),
        (Integrator::CentralDifference, 1e-4),
        (Integrator::CentralDifference, 1e-5),
        (Integrator::Euler, 1e-5),
        (Integrator::Euler, 1e-6),
    ];
    for (file, walls) in [
        ("block_drop.toml", "4000 frozen particles per side"),
        ("block_drop_analytic.toml", "analytic lines"),
    ] {
        let AnyScenario::D2(base) = load_file(&root.join(file)).unwrap() else {
            unreachable!()
        };
        for &(integ, dt) in cases {
            let AnyScenario::D2(mut s) = load_file(&root.join(file)).unwrap() else {
                unreachable!()
            };
            let duration = base.params.dt * base.steps as f64;
            s.params.dt = dt;
            s.params.integrator = integ;
            s.params.overlap_limit = 1.0;
            s.steps = (duration / dt).round() as u64;
            s.output_every = (s.steps / 3000).max(1);
            let mut max_dev: f64 = 0.0;
            let mut e0 = None;
            let summary = run(s, None, |sample, _| {
                let e = sample.energies.total();
                let e0 = *e0.get_or_insert(e);
                max_dev = max_dev.max((e - e0).abs());
            })
            .unwrap();
            let outcome = match &summary.error {
                None => "completed".to_string(),
                Some(e) => format!(
                    "stopped at step {}: {}",
                    summary.steps,
                    e.to_string().split(':').next().unwrap_or("")
                ),
            };
            println!(
                "| {walls} | {} | {dt:e} | {} | {:.2e} | {:.2e} | {:.2} | {outcome} |",
                integ.name(),
                summary.steps,
                summary.relative_drift(),
                max_dev / summary.peak_kinetic,
                100.0 * summary.max_overlap_rel
            );
        }
    }
}
