//! Runs a scenario cut into one subdomain per MPI process and checks on
//! rank 0 that the gathered particles (positions, velocities, ω, forces)
//! and escapes are those of the undivided run, bit for bit.
//!
//! ```text
//! cargo build --release -p areia --features mpi --example mpi_check
//! mpirun -np 3 target/release/examples/mpi_check SCENARIO STEPS [--grid 3,1,1] [--set PATH=VALUE ...]
//! ```
//! `--grid` gives the subdomain counts per axis (their product the number
//! of processes); without it the grid of least cut area is chosen.
//! Exits with 1 when they differ.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use areia::domain::{Comm, MpiComm, Rank};
use areia::prelude::*;
use areia::scenario::{AnyScenario, Setup, load_file_with, overrides::Override};

fn main() -> ExitCode {
    let comm = MpiComm::init().expect("MPI initialises once");
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (path, steps) = match (
        args.first(),
        args.get(1).and_then(|s| s.parse::<u64>().ok()),
    ) {
        (Some(p), Some(n)) => (p.clone(), n),
        _ => {
            eprintln!("usage: mpi_check SCENARIO STEPS [--grid A,B[,C]] [--set PATH=VALUE ...]");
            return ExitCode::from(2);
        }
    };
    let mut sets = Vec::new();
    let mut grid = None;
    let mut rest = args[2..].iter();
    while let Some(a) = rest.next() {
        if a == "--grid" {
            let counts: Option<Vec<usize>> = rest
                .next()
                .map(|g| g.split(',').map(|c| c.trim().parse().ok()).collect())
                .unwrap_or(None);
            match counts.as_deref() {
                Some([a, b]) => grid = Some([*a, *b, 1]),
                Some([a, b, c]) => grid = Some([*a, *b, *c]),
                _ => {
                    eprintln!("--grid needs two or three counts, e.g. --grid 2,1,1");
                    return ExitCode::from(2);
                }
            }
            continue;
        }
        let s = if a == "--set" { rest.next() } else { Some(a) };
        match s.map(|s| s.parse::<Override>()) {
            Some(Ok(o)) => sets.push(o),
            Some(Err(e)) => {
                eprintln!("{e}");
                return ExitCode::from(2);
            }
            None => return ExitCode::from(2),
        }
    }
    match load_file_with(Path::new(&path), &sets) {
        Ok((AnyScenario::D2(s), _)) => check(comm, s, steps, grid),
        Ok((AnyScenario::D3(s), _)) => check(comm, s, steps, grid),
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(2)
        }
    }
}

fn bits<V: Vector>(v: &[V]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| (0..V::DIM).map(|a| x.get(a).to_bits()))
        .collect()
}

fn check<D: Dim>(comm: MpiComm, s: Setup<D>, steps: u64, grid: Option<[usize; 3]>) -> ExitCode
where
    D::Angular: PartialEq,
{
    let root = comm.rank() == 0;
    let np = comm.size();
    let mut rank = match Rank::new(comm, s.params.clone(), s.particles.clone(), grid) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let grid = rank.grid().counts().to_vec();
    let t = Instant::now();
    if let Err(e) = rank.run(steps) {
        eprintln!("{e}");
        return ExitCode::FAILURE;
    }
    let took = t.elapsed().as_secs_f64();
    let (p, escapes, counts, traffic) = (
        rank.gather_particles(),
        rank.gather_escapes(),
        rank.gather_counts(),
        rank.gather_traffic(),
    );
    let (Some(p), Some(escapes), Some((crossings, conflicts)), Some(traffic)) =
        (p, escapes, counts, traffic)
    else {
        return ExitCode::SUCCESS;
    };
    debug_assert!(root);
    let mut whole = Simulation::new_by_id(s.params, s.particles).expect("the whole system builds");
    let t = Instant::now();
    whole.run(steps).expect("the whole system runs");
    let took_whole = t.elapsed().as_secs_f64();
    let mut w = whole.particles.clone();
    let mut order: Vec<u32> = (0..w.len() as u32).collect();
    order.sort_by_key(|&i| w.id[i as usize]);
    w.permute(&order);
    let mut we: Vec<(u64, u64)> = whole.escapes().iter().map(|e| (e.step, e.id)).collect();
    we.sort_unstable();
    let de: Vec<(u64, u64)> = escapes.iter().map(|e| (e.step, e.id)).collect();
    let same = p.id == w.id
        && bits(&p.pos) == bits(&w.pos)
        && bits(&p.vel) == bits(&w.vel)
        && bits(&p.force) == bits(&w.force)
        && p.omega == w.omega
        && de == we
        && conflicts == 0;
    println!(
        "{np} process(es), grid {grid:?}: {} particles after {steps} steps, {} escapes, \
         {crossings} crossings, {conflicts} history conflicts: {} \
         (decomposed {took:.2} s, one process {took_whole:.2} s)",
        p.len(),
        de.len(),
        if same {
            "identical to one process, bit for bit"
        } else {
            "DIFFERENT from one process"
        }
    );
    let per = traffic
        .iter()
        .map(|t| format!("{:.0}", t.bytes as f64 / t.steps.max(1) as f64))
        .collect::<Vec<_>>()
        .join(", ");
    let secs = traffic
        .iter()
        .map(|t| format!("{:.3}", t.seconds))
        .collect::<Vec<_>>()
        .join(", ");
    println!("  bytes sent per step by rank: {per}; seconds in collectives by rank: {secs}");
    if same {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
