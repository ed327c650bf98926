//! Two threads against one, measured so that a shared, noisy machine hits
//! both alike: two copies of the same simulation, one in a pool of one
//! thread and one in a pool of `--threads`, advance the same trajectory in
//! chunks of steps taken in turn (A B, then B A: the order rotates each
//! round), each chunk timed on its own. A burst of load from a neighbour then lands on both within a
//! fraction of a second instead of on whichever whole run it hit.
//!
//! ```text
//! cargo run --release -p areia --example thread_scaling -- SCENARIO.toml [--threads 2] [--chunk 20] [--ceiling]
//! ```
//! `--ceiling` adds, in the same rotation, two more copies on one thread
//! each run at the same time: what two independent streams of the same
//! work get from the machine, the most any two-thread run could reach
//! (`ceiling` = 2 × one-thread time / time of the pair).
//! Runs the scenario's `time.steps` steps (no output files). Prints each
//! copy's throughput (million mobile particle-steps per second), the ratio
//! of the totals and the median of the per-round ratios, and checks that
//! all copies end bitwise identical (the thread count changes no
//! result). `bench/compare_lammps.py --write-scenario` writes the S1 deck
//! at any N.

use std::path::PathBuf;
use std::time::Instant;

use areia::prelude::*;
use areia::scenario::{AnyScenario, Setup, load_file};

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| die(&format!("{name}: cannot parse {v:?}")))
        })
        .unwrap_or(default)
}

fn die(msg: &str) -> ! {
    eprintln!("thread_scaling: {msg}");
    std::process::exit(2)
}

fn run<D: Dim>(setup: Setup<D>, threads: usize, chunk: u64, ceiling: bool) {
    let pool = |t| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap_or_else(|e| die(&format!("thread pool: {e}")))
    };
    // copies: 0 on one thread, 1 on `threads`; with --ceiling, 2 and 3 on
    // one thread each, run at the same time on two OS threads
    let copies = if ceiling { 4 } else { 2 };
    let pools: Vec<_> = (0..copies)
        .map(|c| pool(if c == 1 { threads } else { 1 }))
        .collect();
    let steps = setup.steps;
    if steps == 0 {
        die("the scenario has time.steps = 0: nothing to time");
    }
    let mobile = setup.particles.frozen.iter().filter(|f| !**f).count() as f64;
    let mut sims: Vec<_> = (0..copies)
        .map(|_| setup.simulation().unwrap_or_else(|e| die(&e.to_string())))
        .collect();
    // timed parts: one thread, `threads` threads, the concurrent pair
    let parts = if ceiling { 3 } else { 2 };
    let mut total = [0.0f64; 3];
    let mut ratios = Vec::new();
    let mut done = 0;
    let mut round = 0;
    while done < steps {
        let k = chunk.min(steps - done);
        let mut t = [0.0f64; 3];
        // the order rotates: a trend in the machine's speed cancels
        for q in 0..parts {
            let part = (q + round) % parts;
            let start = Instant::now();
            match part {
                0 | 1 => pools[part]
                    .install(|| sims[part].run(k))
                    .unwrap_or_else(|e| die(&e.to_string())),
                _ => {
                    let (a, b) = sims.split_at_mut(3);
                    let (p2, p3) = (&pools[2], &pools[3]);
                    std::thread::scope(|s| {
                        let h = s.spawn(|| p2.install(|| a[2].run(k)));
                        let r = p3.install(|| b[0].run(k));
                        let q = h.join().unwrap_or_else(|_| die("worker thread panicked"));
                        r.and(q).unwrap_or_else(|e| die(&e.to_string()));
                    });
                }
            }
            t[part] = start.elapsed().as_secs_f64();
        }
        for (sum, x) in total.iter_mut().zip(t) {
            *sum += x;
        }
        ratios.push(t[0] / t[1]);
        done += k;
        round += 1;
    }
    let rate = |t: f64| mobile * steps as f64 / t / 1e6;
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    let same = sims.iter().all(|b| {
        let a = &sims[0];
        a.particles.pos == b.particles.pos
            && a.particles.vel == b.particles.vel
            && a.energies().total().to_bits() == b.energies().total().to_bits()
    });
    println!(
        "{} mobile particles, {steps} steps in chunks of {chunk}",
        mobile as u64
    );
    println!(
        "1 thread    {:8.2} M particle-steps/s ({:.3} s)",
        rate(total[0]),
        total[0]
    );
    println!(
        "{threads} threads   {:8.2} M particle-steps/s ({:.3} s)",
        rate(total[1]),
        total[1]
    );
    println!("ratio of totals       {:.3}", total[0] / total[1]);
    println!(
        "median chunk ratio    {median:.3} ({} chunks)",
        ratios.len()
    );
    if ceiling {
        // two copies' work in total[2]
        println!(
            "2 x 1 thread at once {:8.2} M particle-steps/s ({:.3} s): ceiling {:.3}",
            rate(total[2] / 2.0),
            total[2],
            2.0 * total[0] / total[2]
        );
    }
    println!("bitwise identical     {same}");
    if !same {
        die("the thread count changed the result");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first().filter(|a| !a.starts_with("--")) else {
        eprintln!("usage: thread_scaling SCENARIO.toml [--threads 2] [--chunk 20] [--ceiling]");
        std::process::exit(2);
    };
    let threads = arg(&args, "--threads", 2usize);
    let chunk = arg(&args, "--chunk", 20u64).max(1);
    if threads < 1 {
        die("--threads must be at least 1");
    }
    let ceiling = args.iter().any(|a| a == "--ceiling");
    match load_file(&PathBuf::from(path)) {
        Ok(AnyScenario::D2(s)) => run(s, threads, chunk, ceiling),
        Ok(AnyScenario::D3(s)) => run(s, threads, chunk, ceiling),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
