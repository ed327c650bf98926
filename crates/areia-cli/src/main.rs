//! `areia`: the command-line front end. All physics lives in the `areia`
//! library; this binary reads a scenario, picks 2D or 3D once, and runs.
//!
//! Exit codes: 0 success, 1 output error, 2 invalid scenario or usage,
//! 3 the simulation blew up (diagnosis printed, files kept).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use areia::contact::{Damping, NormalLaw, Stiffness};
use areia::math::{Dim, Vector};
use areia::run::{Summary, run};
use areia::scenario::{AnyScenario, Setup, load_file, load_str};
use clap::{Parser, Subcommand};

/// The report's block drop, embedded so that `areia` with no arguments runs.
const DEFAULT_SCENARIO: &str = include_str!("../../../scenarios/block_drop.toml");

#[derive(Parser)]
#[command(
    name = "areia",
    version,
    about = "Soft-sphere DEM simulation of granular matter (2D and 3D)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write diagnostics.csv, escapes.csv and summary.txt.
    Run {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "areia-out")]
        out: PathBuf,
        /// No progress lines.
        #[arg(long, short)]
        quiet: bool,
        /// Worker threads (default: all cores, or RAYON_NUM_THREADS).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Validate a scenario and print derived quantities and warnings.
    Check {
        /// The scenario file (TOML).
        scenario: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        None => {
            eprintln!(
                "areia: no arguments: running the embedded block-drop scenario into ./areia-out/"
            );
            match load_str(
                DEFAULT_SCENARIO,
                "<embedded block_drop.toml>",
                Path::new("."),
            ) {
                Ok(s) => run_any(s, Path::new("areia-out"), false),
                Err(e) => invalid(&e),
            }
        }
        Some(Command::Run {
            scenario,
            out,
            quiet,
            threads,
        }) => {
            if let Some(t) = threads {
                if t == 0 {
                    eprintln!("error: --threads must be at least 1");
                    return ExitCode::from(2);
                }
                if let Err(e) = rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build_global()
                {
                    eprintln!("error: cannot start {t} threads: {e}");
                    return ExitCode::from(1);
                }
            }
            match load_file(&scenario) {
                Ok(s) => run_any(s, &out, quiet),
                Err(e) => invalid(&e),
            }
        }
        Some(Command::Check { scenario }) => match load_file(&scenario) {
            Ok(AnyScenario::D2(s)) => check(&s),
            Ok(AnyScenario::D3(s)) => check(&s),
            Err(e) => invalid(&e),
        },
    }
}

fn invalid(e: &areia::scenario::ScenarioError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(2)
}

fn run_any(s: AnyScenario, out: &Path, quiet: bool) -> ExitCode {
    match s {
        AnyScenario::D2(s) => run_setup(s, out, quiet),
        AnyScenario::D3(s) => run_setup(s, out, quiet),
    }
}

fn run_setup<D: Dim>(s: Setup<D>, out: &Path, quiet: bool) -> ExitCode {
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    let tty = std::io::stderr().is_terminal();
    let mut next_report = 0u64;
    let res = run(s, Some(out), |sample, total| {
        if quiet || sample.step < next_report {
            return;
        }
        next_report = sample.step + (total / 20).max(1);
        let line = format!(
            "step {:>9}/{total}  t = {:.4e} s  total = {:.6e} J  max overlap = {:.3} %  escaped = {}",
            sample.step,
            sample.time,
            sample.energies.total(),
            100.0 * sample.max_overlap_rel,
            sample.escaped
        );
        if tty {
            eprint!("\r{line}");
        } else {
            eprintln!("{line}");
        }
    });
    if tty && !quiet {
        eprintln!();
    }
    let summary: Summary = match res {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let text = summary.lines().join("\n") + "\n";
    print!("{text}");
    if let Err(e) = std::fs::write(out.join("summary.txt"), &text) {
        eprintln!("error: cannot write summary: {e}");
        return ExitCode::from(1);
    }
    println!("output in {}", out.display());
    if let Some(e) = &summary.error {
        eprintln!("error: {e}");
        eprintln!(
            "the files written so far in {} are complete up to that step",
            out.display()
        );
        return ExitCode::from(3);
    }
    ExitCode::SUCCESS
}

fn describe(law: &NormalLaw) -> String {
    let k = match law.stiffness {
        Stiffness::Constant(k) => format!("k_r = {k:e}"),
        Stiffness::Hertz { e_star } => format!("k_r = 4/3 E* sqrt(R*), E* = {e_star:e} Pa"),
    };
    let d = match law.damping {
        Damping::None => "no damping".to_string(),
        Damping::Viscous(v) => format!("k_v = {v:e}"),
        Damping::MassScaled(g) => format!("k_v = m_eff gamma_n, gamma_n = {g:e} 1/s"),
        Damping::Ratio(z) => format!("k_v = 2 zeta sqrt(k_r m_eff), zeta = {z:.6}"),
    };
    format!(
        "f_n = -(k_v xi^{} xi_dot + k_r xi^{}), {k}, {d}{}",
        law.alpha,
        law.beta,
        if law.repulsive_only {
            ", repulsive only"
        } else {
            ", not clamped"
        }
    )
}

fn check<D: Dim>(s: &Setup<D>) -> ExitCode {
    let p = &s.particles;
    let mobile: Vec<usize> = (0..p.len()).filter(|&i| !p.frozen[i]).collect();
    let (mut mmin, mut mmax, mut rmin, mut rmax) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for &i in &mobile {
        mmin = mmin.min(p.mass[i]);
        mmax = mmax.max(p.mass[i]);
        rmin = rmin.min(p.radius[i]);
        rmax = rmax.max(p.radius[i]);
    }
    let prm = &s.params;
    println!("scenario is valid ({}D)", D::DIM);
    println!(
        "particles        {} mobile, {} frozen",
        mobile.len(),
        p.len() - mobile.len()
    );
    println!("radius           {rmin:e} .. {rmax:e} m");
    println!("mass             {mmin:e} .. {mmax:e} kg");
    println!("integrator       {}", prm.integrator.name());
    println!(
        "time step        {:e} s, {} steps ({:.6e} s), diagnostics every {} steps",
        prm.dt,
        s.steps,
        prm.dt * s.steps as f64,
        s.output_every
    );
    println!("analytic walls   {}", prm.walls.len());
    let h = (prm.box_max - prm.box_min).length();
    let vmax = mobile
        .iter()
        .map(|&i| p.vel[i].length())
        .fold(0.0, f64::max);
    let v = vmax
        .max((2.0 * prm.fields.gravity.length() * h).sqrt())
        .max(1e-3);
    println!("impact speed     {v:.4e} m/s (max(initial speed, sqrt(2 g H)), H = box diagonal)");
    let mut tc_min = f64::INFINITY;
    for (name, law, m_eff, r_eff) in [
        (
            "particle-particle",
            &prm.particle_law,
            mmin / 2.0,
            rmin / 2.0,
        ),
        ("particle-wall", &prm.wall_law, mmin, rmin),
    ] {
        let radius = rmin;
        let c = law.collision(m_eff, r_eff, v);
        tc_min = tc_min.min(c.duration);
        println!("{name} contact: {}", describe(law));
        println!(
            "    lightest pair (m_eff = {m_eff:e} kg): contact time {:.4e} s ({:.0} steps), restitution {:.4}, peak overlap {:.4e} m ({:.2} % of radius)",
            c.duration,
            c.duration / prm.dt,
            c.restitution,
            c.max_overlap,
            100.0 * c.max_overlap / radius
        );
    }
    println!("recommended dt   <= t_c/50 = {:.4e} s", tc_min / 50.0);
    if s.warnings.is_empty() {
        println!("warnings         none");
    }
    for w in &s.warnings {
        println!("warning: {w}");
    }
    ExitCode::SUCCESS
}
