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
use std::sync::atomic::{AtomicBool, Ordering};

mod folder;

use areia::checkpoint::{AnyCheckpoint, Checkpoint};
use areia::domain::Comm;
use areia::run::{RunTally, Summary, run_resumed, run_with};
use areia::scenario::{AnyScenario, Setup, load_file_with, load_str};
use areia::sim::SimState;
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
    /// Run a scenario: diagnostics.csv, escapes.csv, summary.txt, manifest.toml,
    /// and the state files and checkpoints the scenario asks for.
    Run {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "areia-out")]
        out: PathBuf,
        /// Replace the results already in the output folder.
        #[arg(long)]
        force: bool,
        /// No progress lines.
        #[arg(long, short)]
        quiet: bool,
        /// Worker threads (default: every core of the machine, or
        /// RAYON_NUM_THREADS; under mpirun the cores divided by the
        /// processes on this machine; the summary says how many ran).
        /// Results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
        /// Override a scenario field, PATH=VALUE (repeatable), e.g.
        /// `time.dt=5e-6`, `particles[0].count=200`. The run's
        /// scenario.toml holds the result, its manifest the command line.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        sets: Vec<areia::scenario::overrides::Override>,
    },
    /// Continue a run from a checkpoint (written at the scenario's
    /// checkpoint interval and on Ctrl-C / SIGTERM).
    Resume {
        /// The checkpoint file, or the run's folder (its checkpoint.ckp).
        checkpoint: PathBuf,
        /// Output folder (default: the checkpoint's folder). Another folder
        /// receives a copy of the run's files up to the checkpoint, then the
        /// rest of the run.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the run already in the --out folder.
        #[arg(long)]
        force: bool,
        /// No progress lines.
        #[arg(long, short)]
        quiet: bool,
        /// Worker threads (default: every core of the machine, or
        /// RAYON_NUM_THREADS; under mpirun the cores divided by the
        /// processes on this machine).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Redraw a finished (or running) run from its output folder: frames from
    /// its CSV snapshots, a video, and the plots of its diagnostics.
    Render {
        /// The run's output folder.
        dir: PathBuf,
        /// Frame formats, comma separated: png, svg, ps.
        #[arg(long, default_value = "png", value_delimiter = ',')]
        formats: Vec<String>,
        /// Video: mp4 (GIF if ffmpeg is missing), gif, or none.
        #[arg(long, default_value = "mp4")]
        video: String,
        /// Colour by: speed, force, type, id, overlap (default: the run's).
        #[arg(long)]
        color_by: Option<String>,
        /// Image width in pixels (default: the run's).
        #[arg(long)]
        width: Option<u32>,
    },
    /// Time-average a run's binned outputs over a window: stress.csv gives
    /// stress_mean.csv (per slab: the mean of every column and its
    /// batch-means standard error), the fields_<step>.vti files give
    /// fields_mean.vti.
    Average {
        /// The run's output folder.
        dir: PathBuf,
        /// Start of the window (s; default: the first row).
        #[arg(long)]
        from: Option<f64>,
        /// End of the window (s; default: the last row).
        #[arg(long)]
        to: Option<f64>,
    },
    /// Validate a scenario and print derived quantities and warnings.
    Check {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Override a scenario field, PATH=VALUE (repeatable), as for run.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        sets: Vec<areia::scenario::overrides::Override>,
    },
}

/// Set by Ctrl-C / SIGTERM: the run writes a checkpoint and stops.
static STOP: AtomicBool = AtomicBool::new(false);

/// True while a run can honour [`STOP`] (it checks it after every step and
/// then writes its checkpoint, summary, plots and video). Outside a run
/// (reading and checking a scenario, packing a random fill, rendering) a
/// signal ends the process at once with 130, as does a second signal
/// during a run.
static IN_RUN: AtomicBool = AtomicBool::new(false);

/// The signal handler (its own thread, from the `ctrlc` crate).
fn on_signal() {
    if IN_RUN.load(Ordering::SeqCst) && !STOP.swap(true, Ordering::SeqCst) {
        return;
    }
    eprintln!("\nareia: interrupted");
    std::process::exit(130);
}

fn main() -> ExitCode {
    // a closed pipe (`areia check f.toml | head -3`) ends the process
    // quietly, as it does every Unix tool, instead of a panic in println!
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any
    // thread is started; no handler is involved
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    // without a handler (none can be installed) Ctrl-C just ends the process
    let _ = ctrlc::set_handler(on_signal);
    // under `mpirun -np N` this process is one of N subdomains (N = 1
    // too: every N gives the same particles); MPI is finalised when
    // `world` drops, as main returns
    #[cfg(feature = "mpi")]
    let world = areia::domain::MpiComm::init();
    #[cfg(feature = "mpi")]
    let world: Option<&dyn Comm> = world
        .as_ref()
        .filter(|w| w.size() > 1 || under_launcher())
        .map(|w| w as &dyn Comm);
    #[cfg(not(feature = "mpi"))]
    let world: Option<&dyn Comm> = None;
    if let Some(w) = world {
        let run = matches!(
            cli.command,
            None | Some(Command::Run { .. }) | Some(Command::Resume { .. })
        );
        if !run {
            if w.rank() == 0 {
                eprintln!(
                    "error: under mpirun with {} processes only `areia run` and `areia resume` are decomposed; run this command on one process",
                    w.size()
                );
            }
            return ExitCode::from(2);
        }
    }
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
                Ok(s) => start(
                    s,
                    DEFAULT_SCENARIO,
                    Path::new("areia-out"),
                    true,
                    false,
                    world,
                ),
                Err(e) => invalid(&e),
            }
        }
        Some(Command::Run {
            scenario,
            out,
            force,
            quiet,
            threads,
            sets,
        }) => {
            if let Err(code) = set_threads(threads) {
                return code;
            }
            match load_file_with(&scenario, &sets) {
                Ok((s, text)) => start(s, &text, &out, force, quiet, world),
                Err(e) => invalid(&e),
            }
        }
        Some(Command::Resume {
            checkpoint,
            out,
            force,
            quiet,
            threads,
        }) => {
            if let Err(code) = set_threads(threads) {
                return code;
            }
            // a run's folder stands for its checkpoint
            let checkpoint = if checkpoint.is_dir() {
                let c = areia::run::checkpoint_path(&checkpoint);
                if !c.is_file() {
                    eprintln!(
                        "error: {}: the folder holds no checkpoint.ckp (a run writes one every [output] checkpoint_every steps or checkpoint_interval seconds, and when Ctrl-C or SIGTERM stops it)",
                        checkpoint.display()
                    );
                    return ExitCode::from(2);
                }
                c
            } else {
                checkpoint
            };
            let from = checkpoint
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_default();
            let out = out.unwrap_or_else(|| from.clone());
            // of several processes, rank 0 prepares the folder
            let root = world.is_none_or(|w| w.rank() == 0);
            let ready = if root {
                resume_folder(&checkpoint, &from, &out, force)
            } else {
                Ok(())
            };
            if let Some(w) = world
                && w.any(ready.is_err())
            {
                return ready.err().unwrap_or(ExitCode::from(2));
            }
            if let Err(code) = ready {
                return code;
            }
            match areia::checkpoint::load(&checkpoint) {
                Ok(AnyCheckpoint::D2(c)) => resume(*c, &out, quiet, world),
                Ok(AnyCheckpoint::D3(c)) => resume(*c, &out, quiet, world),
                Err(e) => {
                    if root {
                        eprintln!("error: {e}");
                    }
                    ExitCode::from(2)
                }
            }
        }
        Some(Command::Render {
            dir,
            formats,
            video,
            color_by,
            width,
        }) => render_cmd(&dir, formats, &video, color_by, width),
        Some(Command::Average { dir, from, to }) => {
            match areia::average::average_dir(&dir, from, to) {
                Ok(done) => {
                    for n in done.notes {
                        println!("{n}");
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Some(Command::Check { scenario, sets }) => match load_file_with(&scenario, &sets) {
            Ok((AnyScenario::D2(s), _)) => check(&s),
            Ok((AnyScenario::D3(s), _)) => check(&s),
            Err(e) => invalid(&e),
        },
    }
}

fn render_cmd(
    dir: &Path,
    formats: Vec<String>,
    video: &str,
    color_by: Option<String>,
    width: Option<u32>,
) -> ExitCode {
    let formats: Vec<String> = formats
        .into_iter()
        .filter(|f| !f.is_empty() && f != "none")
        .collect();
    if let Some(f) = formats
        .iter()
        .find(|f| !["png", "svg", "ps"].contains(&f.as_str()))
    {
        eprintln!("error: --formats: unknown frame format \"{f}\", expected any of: png, svg, ps");
        return ExitCode::from(2);
    }
    let video = match video {
        "mp4" => Some(false),
        "gif" => Some(true),
        "none" => None,
        v => {
            eprintln!("error: --video: unknown value \"{v}\", expected mp4, gif or none");
            return ExitCode::from(2);
        }
    };
    let style = if color_by.is_some() || width.is_some() {
        let info = std::fs::read_to_string(dir.join("render.toml"))
            .ok()
            .and_then(|t| toml::from_str::<areia::render::RenderInfo>(&t).ok());
        let mut st = info.map(|i| i.style).unwrap_or_default();
        if let Some(c) = color_by {
            match areia::render::ColorBy::parse(&c) {
                Some(c) => st.color_by = c,
                None => {
                    eprintln!(
                        "error: --color-by: unknown field \"{c}\", expected speed, force, type, id or overlap"
                    );
                    return ExitCode::from(2);
                }
            }
        }
        if let Some(w) = width {
            if !(100..=8000).contains(&w) {
                eprintln!("error: --width must lie in 100..=8000");
                return ExitCode::from(2);
            }
            st.width = w;
        }
        Some(st)
    } else {
        None
    };
    match areia::render::render_dir(dir, &formats, video, style) {
        Ok(notes) => {
            for n in notes {
                println!("{n}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// `--threads` above this many per core is refused (more threads than
/// cores only slow a run down, and thousands exhaust the process's limits).
const MAX_THREADS_PER_CORE: usize = 8;

fn set_threads(threads: Option<usize>) -> Result<(), ExitCode> {
    #[cfg(feature = "mpi")]
    let threads = threads.or_else(threads_per_process);
    if let Some(t) = threads {
        if t == 0 {
            eprintln!("error: --threads must be at least 1");
            return Err(ExitCode::from(2));
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        if t > MAX_THREADS_PER_CORE * cores {
            eprintln!(
                "error: --threads {t} is more than {MAX_THREADS_PER_CORE} per core ({cores} cores here); results do not depend on the thread count, so use at most {cores}"
            );
            return Err(ExitCode::from(2));
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
        {
            eprintln!("error: cannot start {t} threads: {e}");
            return Err(ExitCode::from(1));
        }
    }
    Ok(())
}

fn invalid(e: &areia::scenario::ScenarioError) -> ExitCode {
    // of several processes, rank 0 says it
    #[cfg(feature = "mpi")]
    let quiet = ["OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"]
        .iter()
        .filter_map(|v| std::env::var(v).ok())
        .any(|r| r != "0");
    #[cfg(not(feature = "mpi"))]
    let quiet = false;
    if !quiet {
        eprintln!("error: {e}");
    }
    ExitCode::from(2)
}

/// The default thread count of a process that an MPI launcher started
/// (unless `RAYON_NUM_THREADS` says): the cores this process may run on
/// divided by the processes the launcher started on this node, at least
/// one, so that `mpirun -np N` on N cores runs one thread per core rather
/// than N on each (Open MPI, MPICH and PMIx give the local count).
#[cfg(feature = "mpi")]
fn threads_per_process() -> Option<usize> {
    if !under_launcher() || std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return None;
    }
    let local = [
        "OMPI_COMM_WORLD_LOCAL_SIZE",
        "MPI_LOCALNRANKS",
        "PMIX_LOCAL_SIZE",
    ]
    .iter()
    .find_map(|v| std::env::var(v).ok()?.parse::<usize>().ok())?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    Some((cores / local.max(1)).max(1))
}

/// True when an MPI launcher (`mpirun`, `mpiexec`, `srun`) started this
/// process: Open MPI, MPICH and PMIx set these.
#[cfg(feature = "mpi")]
fn under_launcher() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"]
        .iter()
        .any(|v| std::env::var_os(v).is_some())
}

fn start(
    s: AnyScenario,
    text: &str,
    out: &Path,
    force: bool,
    quiet: bool,
    world: Option<&dyn Comm>,
) -> ExitCode {
    let prepare = || {
        if folder::holds_run(out) && !force {
            eprintln!(
                "error: {} already holds a run; use --force to replace it or --out for another folder",
                out.display()
            );
            return Err(ExitCode::from(2));
        }
        // a folder holds one run: the previous run's files go first
        if let Err(e) = folder::clear(out)
            .and_then(|_| std::fs::create_dir_all(out))
            .and_then(|_| std::fs::write(out.join("scenario.toml"), text))
        {
            eprintln!("error: cannot write to {}: {e}", out.display());
            return Err(ExitCode::from(1));
        }
        Ok(())
    };
    // of several processes, rank 0 prepares the folder and every rank
    // learns whether it could
    let root = world.is_none_or(|w| w.rank() == 0);
    let ready = if root { prepare() } else { Ok(()) };
    if let Some(w) = world
        && w.any(ready.is_err())
    {
        return ready.err().unwrap_or(ExitCode::from(2));
    }
    if let Err(code) = ready {
        return code;
    }
    match (s, world) {
        (AnyScenario::D2(s), w) => go(s, None, out, quiet, w),
        (AnyScenario::D3(s), w) => go(s, None, out, quiet, w),
    }
}

/// Prepares the folder a resume writes to: the checkpoint's own folder as
/// it is, or another one, which must hold no run (unless `force`), and
/// receives a copy of the run's files first.
fn resume_folder(checkpoint: &Path, from: &Path, out: &Path, force: bool) -> Result<(), ExitCode> {
    let same = match (from.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => from == out,
    };
    if same {
        return Ok(());
    }
    if !checkpoint.is_file() {
        // load reports it, with the file's name
        return Ok(());
    }
    if folder::holds_run(out) && !force {
        eprintln!(
            "error: {} already holds a run; use --force to replace it, or another --out",
            out.display()
        );
        return Err(ExitCode::from(2));
    }
    folder::clear(out)
        .and_then(|_| folder::copy_run(from, out))
        .map_err(|e| {
            eprintln!(
                "error: cannot copy the run from {} to {}: {e}",
                from.display(),
                out.display()
            );
            ExitCode::from(1)
        })
}

fn resume<D: Dim>(c: Checkpoint<D>, out: &Path, quiet: bool, world: Option<&dyn Comm>) -> ExitCode {
    let (setup, state, tally) = c.into_parts();
    let root = world.is_none_or(|w| w.rank() == 0);
    if world.is_some() && !state.is_cut() {
        if root {
            eprintln!(
                "error: this checkpoint was written by a run on one process: resume it without mpirun"
            );
        }
        return ExitCode::from(2);
    }
    if root {
        eprintln!(
            "areia: resuming at step {} of {}",
            state.step(),
            setup.steps
        );
    }
    go(setup, Some((state, tally)), out, quiet, world)
}

/// The parts, most important first, that fit in `width` columns, joined
/// by two spaces (the first always, cut to the width; a later part that
/// does not fit is left out, a shorter one after it may still fit).
fn fit(parts: &[String], width: usize) -> String {
    let mut line = String::new();
    for (k, p) in parts.iter().enumerate() {
        if k == 0 {
            // the first part always shows, cut to the width if need be
            line = p.chars().take(width).collect();
            continue;
        }
        let extra = if line.is_empty() { 0 } else { 2 };
        if line.chars().count() + extra + p.chars().count() > width {
            continue;
        }
        if !line.is_empty() {
            line += "  ";
        }
        line += p;
    }
    line
}

/// Columns of the terminal on stderr (`TIOCGWINSZ`), else `$COLUMNS`, else 80.
fn terminal_width() -> usize {
    #[cfg(unix)]
    {
        // SAFETY: TIOCGWINSZ fills the winsize struct it is given, and
        // nothing else; a failure leaves it zeroed
        let mut ws: libc::winsize = unsafe { std::mem::zeroed() };
        if unsafe { libc::ioctl(libc::STDERR_FILENO, libc::TIOCGWINSZ, &mut ws) } == 0
            && ws.ws_col > 0
        {
            return ws.ws_col as usize;
        }
    }
    std::env::var("COLUMNS")
        .ok()
        .and_then(|c| c.parse().ok())
        .filter(|&c: &usize| c > 0)
        .unwrap_or(80)
}

fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// Runs `s` (from `from` if resumed) into `out`; `world`: one of several
/// processes, each a subdomain, rank 0 the one that writes and reports.
fn go<D: Dim>(
    s: Setup<D>,
    from: Option<(SimState<D>, RunTally)>,
    out: &Path,
    quiet: bool,
    world: Option<&dyn Comm>,
) -> ExitCode {
    let root = world.is_none_or(|w| w.rank() == 0);
    let quiet = quiet || !root;
    for w in s.warnings.iter().filter(|_| root) {
        eprintln!("warning: {w}");
    }
    let started = unix_now();
    let resumed_at = from.as_ref().map(|f| f.0.step());
    let tty = std::io::stderr().is_terminal();
    let mut next_report = 0u64;
    let clock = std::time::Instant::now();
    let first_step = resumed_at.unwrap_or(0);
    let progress = |sample: &areia::sim::Sample, total: u64| {
        // a terminal gets a line rewritten in place several times a second
        // of progress; a log gets twenty lines over the run
        let every = if tty {
            (total / 200).max(1)
        } else {
            (total / 20).max(1)
        };
        if quiet || sample.step < next_report {
            return;
        }
        next_report = sample.step + every;
        let secs = clock.elapsed().as_secs_f64().max(1e-9);
        let done = sample.step.saturating_sub(first_step) as f64;
        let rate = done / secs;
        let eta = if rate > 0.0 {
            (total - sample.step) as f64 / rate
        } else {
            f64::NAN
        };
        let frac = sample.step as f64 / total.max(1) as f64;
        let filled = (20.0 * frac).round() as usize;
        let bar = format!(
            "[{}{}]",
            "#".repeat(filled.min(20)),
            ".".repeat(20 - filled.min(20))
        );
        // most important first: a terminal line keeps what fits its width
        let parts = [
            format!(
                "{bar} {:>5.1} %",
                100.0 * sample.step as f64 / total.max(1) as f64
            ),
            format!("ETA {eta:.0} s"),
            format!("step {}/{total}", sample.step),
            format!("t = {:.4e} s", sample.time),
            format!("max overlap {:.3} %", 100.0 * sample.max_overlap_rel),
            format!("escaped {}", sample.escaped),
            format!("{:.3e} particle-steps/s", rate * sample.particles as f64),
            format!("{rate:.3e} steps/s"),
            format!("total E {:.6e} J", sample.energies.total()),
        ];
        if tty {
            let width = terminal_width().saturating_sub(1).max(20);
            // padded: clears what a longer previous line left
            eprint!("\r{:<width$}", fit(&parts, width));
        } else {
            eprintln!("{}", parts.join("  "));
        }
    };
    let manifest = |status: &str, summary: &str| {
        use toml::Value;
        let mut t = toml::Table::new();
        let mut put = |k: &str, v: Value| {
            t.insert(k.to_string(), v);
        };
        put("status", Value::from(status));
        put("areia_version", Value::from(env!("CARGO_PKG_VERSION")));
        put(
            "command",
            Value::from(std::env::args().collect::<Vec<_>>().join(" ")),
        );
        put("scenario", Value::from("scenario.toml"));
        put("started_unix", Value::from(started as i64));
        if status != "running" {
            put("ended_unix", Value::from(unix_now() as i64));
        }
        if let Some(s) = resumed_at {
            put("resumed_at_step", Value::from(s as i64));
        }
        put(
            "files",
            Value::Array(folder::listing(out).into_iter().map(Value::from).collect()),
        );
        if !summary.is_empty() {
            put("summary", Value::from(summary));
        }
        format!(
            "# written by areia when the run starts (status running) and again when it ends\n{}",
            toml::to_string(&t).unwrap_or_default()
        )
    };
    // a folder whose run was killed says so: no summary, status "running"
    let written = if root {
        let _ = std::fs::remove_file(out.join("summary.txt"));
        std::fs::create_dir_all(out)
            .and_then(|_| std::fs::write(out.join("manifest.toml"), manifest("running", "")))
    } else {
        Ok(())
    };
    let failed = written.is_err();
    if let Err(e) = written {
        eprintln!("error: cannot write to {}: {e}", out.display());
    }
    if world.map_or(failed, |w| w.any(failed)) {
        return ExitCode::from(1);
    }
    IN_RUN.store(true, Ordering::SeqCst);
    // a checkpoint of a decomposed run resumes decomposed: on this
    // process alone, one subdomain
    let local;
    let res = match (from, world) {
        (None, None) => run_with(s, None, Some(out), Some(&STOP), progress).map(Some),
        (None, Some(w)) => {
            areia::domain::run_decomposed(s, w, None, None, Some(out), Some(&STOP), progress)
        }
        (Some((state, tally)), w) if state.is_cut() => {
            let w: &dyn Comm = match w {
                Some(w) => w,
                None => {
                    local = areia::domain::ThreadComm::group(1).pop().expect("one");
                    &local
                }
            };
            let from = Some((state, tally));
            areia::domain::run_decomposed(s, w, None, from, Some(out), Some(&STOP), progress)
        }
        (Some((state, tally)), _) => {
            run_resumed(s, state, tally, Some(out), Some(&STOP), progress).map(Some)
        }
    };
    if tty && !quiet {
        eprintln!();
    }
    let summary: Summary = match res {
        Ok(Some(s)) => s,
        // another rank than 0: rank 0 reports
        Ok(None) => return ExitCode::SUCCESS,
        Err(e) => {
            if root {
                eprintln!("error: {e}");
            }
            return ExitCode::from(1);
        }
    };
    let text = summary.lines().join("\n") + "\n";
    print!("{text}");
    let status = if summary.error.is_some() {
        "stopped"
    } else if summary.interrupted.is_some() {
        "interrupted"
    } else {
        "complete"
    };
    if let Err(e) = std::fs::write(out.join("summary.txt"), &text)
        .and_then(|_| std::fs::write(out.join("manifest.toml"), manifest(status, &text)))
    {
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
    if let Some(c) = &summary.interrupted {
        eprintln!(
            "interrupted at step {}: checkpoint {}; continue with: areia resume {}",
            summary.steps,
            c.display(),
            c.display()
        );
        return ExitCode::from(130);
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
        Damping::Sqrt(c) => format!("k_v = c sqrt(k_r m_eff), c = {c:.6}"),
        Damping::Restitution { gamma, v_ref } => format!(
            "k_v = Gamma k_r xi0^(beta-alpha) / v_ref, Gamma = {gamma:.6}, v_ref = {v_ref:e} m/s"
        ),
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

fn describe_tangential(l: &areia::contact::ContactLaw) -> String {
    use areia::contact::{
        Lever, RollingLaw, SlipRule, TangentialDamping, TangentialModel, TwistingLaw,
    };
    let t = &l.tangential;
    let k = match t.model {
        TangentialModel::None => "none".to_string(),
        TangentialModel::Linear { k_t } => format!("k_t = {k_t:e} N/m"),
        TangentialModel::Mindlin { g_star } => {
            format!("Mindlin k_t = 8 G* sqrt(R* xi), G* = {g_star:e} Pa")
        }
    };
    let d = match t.damping {
        TangentialDamping::None => "no tangential damping".to_string(),
        TangentialDamping::MassScaled(g) => format!("gamma_t = {g:e} 1/s"),
        TangentialDamping::Sqrt(c) => format!("c_t = {c:.4} sqrt(k_t m_eff)"),
    };
    let mut out = format!(
        "mu = {}, {k}, {d}, lever {}, slip rule {}",
        t.friction,
        if t.lever == Lever::Radius {
            "R"
        } else {
            "R - xi/2"
        },
        if t.slip == SlipRule::Lammps {
            "LAMMPS"
        } else {
            "LIGGGHTS"
        }
    );
    match l.rolling {
        RollingLaw::None => {}
        RollingLaw::Sds { k, gamma, mu } => {
            out += &format!("; rolling sds k = {k:e}, gamma = {gamma:e}, mu_r = {mu}")
        }
        RollingLaw::ConstantTorque { mu } => {
            out += &format!("; rolling constant torque mu_r = {mu}")
        }
    }
    match l.twisting {
        TwistingLaw::None => {}
        TwistingLaw::Marshall => out += "; twisting Marshall",
        TwistingLaw::Sds { k, gamma, mu } => {
            out += &format!("; twisting sds k = {k:e}, gamma = {gamma:e}, mu = {mu:e} m")
        }
    }
    out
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
    // the grains the inserters pour in count as mobile ones
    for ins in &prm.inserters {
        mmin = mmin.min(ins.mass(ins.radius[0]));
        mmax = mmax.max(ins.mass(ins.radius[1]));
        rmin = rmin.min(ins.radius[0]);
        rmax = rmax.max(ins.radius[1]);
    }
    println!("scenario is valid ({}D)", D::DIM);
    println!(
        "particles        {} mobile, {} frozen",
        mobile.len(),
        p.len() - mobile.len()
    );
    let poured = if prm.inserters.is_empty() {
        ""
    } else {
        " (with the inserted grains)"
    };
    println!("radius           {rmin:e} .. {rmax:e} m{poured}");
    println!("mass             {mmin:e} .. {mmax:e} kg{poured}");
    println!("integrator       {}", prm.integrator.name());
    println!(
        "time step        {:e} s, {} steps ({:.6e} s), diagnostics every {} steps",
        prm.dt,
        s.steps,
        prm.dt * s.steps as f64,
        s.output_every
    );
    let kinds = |shape: areia::wall::Shape| match shape {
        areia::wall::Shape::Flat => "flat",
        areia::wall::Shape::Cylinder { inside: true, .. } => "cylinder (inside)",
        areia::wall::Shape::Cylinder { inside: false, .. } => "cylinder (outside)",
        areia::wall::Shape::Facet { .. } => "mesh facet",
        areia::wall::Shape::Disc { inner, .. } if inner > 0.0 => "annulus",
        areia::wall::Shape::Disc { .. } => "disc",
    };
    println!("analytic walls   {}", prm.walls.len());
    for (k, w) in prm.walls.iter().enumerate() {
        if let Some(m) = w.mesh() {
            // one line per mesh, at its first facet
            if k == 0 || prm.walls[k - 1].mesh() != Some(m) {
                let n = prm.walls[k..]
                    .iter()
                    .take_while(|v| v.mesh() == Some(m))
                    .count();
                println!(
                    "    walls {k}..{}: mesh {m}, {n} {}{}",
                    k + n - 1,
                    if D::DIM == 2 { "segments" } else { "triangles" },
                    if w.motion.is_some() {
                        ", translating"
                    } else {
                        ""
                    }
                );
            }
            continue;
        }
        if w.is_moving() || w.shape != areia::wall::Shape::Flat {
            println!(
                "    wall {k}: {}{}{}",
                kinds(w.shape),
                if w.motion.is_some() {
                    ", translating"
                } else {
                    ""
                },
                if w.spin != 0.0 {
                    format!(", spinning at {:e} rad/s", w.spin)
                } else if let Some(sv) = w.servo {
                    format!(
                        ", servo: holds {:e} N, at most {:e} m/s, gain {}",
                        sv.target, sv.max_speed, sv.gain
                    )
                } else {
                    String::new()
                }
            );
        }
    }
    if !prm.outlets.is_empty() {
        println!("outlets          {}", prm.outlets.len());
    }
    for (k, b) in prm.bodies.iter().enumerate() {
        let n = s.particles.body.iter().filter(|&&x| x == k as u32).count();
        println!(
            "body {k}           {n} frozen particles moving as a rigid body: velocity {:?} m/s, oscillation {:?} m at {} Hz, {} rad/s about {:?} through {:?}",
            b.velocity.to_array3(),
            b.amplitude.to_array3(),
            b.frequency,
            b.rate,
            b.axis.to_array3(),
            b.centre.to_array3()
        );
    }
    for (k, i) in prm.inserters.iter().enumerate() {
        println!(
            "insert[{k}]        {} grains at {:e} per s, radius {:e} .. {:e} m, mass {:e} .. {:e} kg, every {} steps",
            i.count,
            i.rate,
            i.radius[0],
            i.radius[1],
            i.mass(i.radius[0]),
            i.mass(i.radius[1]),
            i.every
        );
    }
    let h = (prm.box_max - prm.box_min).length();
    let vmax = mobile
        .iter()
        .map(|&i| p.vel[i].length())
        .chain(prm.inserters.iter().map(|ins| ins.velocity.length()))
        .fold(0.0, f64::max);
    let v = vmax
        .max((2.0 * prm.fields.gravity.length() * h).sqrt())
        .max(1e-3);
    println!("impact speed     {v:.4e} m/s (max(initial speed, sqrt(2 g H)), H = box diagonal)");
    let mut tc_min = f64::INFINITY;
    let mut dt_rec = f64::INFINITY;
    let laws = &prm.laws;
    let n = laws.materials() as u16;
    let mut seen: Vec<(areia::contact::ContactLaw, bool)> = Vec::new();
    let mut overlap_warnings: Vec<String> = Vec::new();
    for a in 0..n {
        for b in a..n {
            let law = laws.get(a, b);
            // the legacy table: material 1 is the walls'
            let wallish = n == 2 && b == 1;
            if seen.contains(&(*law, wallish)) || (n == 2 && a == 1) {
                continue;
            }
            seen.push((*law, wallish));
            let (name, m_eff, r_eff) = if wallish {
                ("particle-wall".to_string(), mmin, rmin)
            } else if n == 2 {
                ("particle-particle".to_string(), mmin / 2.0, rmin / 2.0)
            } else {
                (format!("materials {a}-{b}"), mmin / 2.0, rmin / 2.0)
            };
            let c = law.normal.collision(m_eff, r_eff, v);
            println!("{name} contact: {}", describe(&law.normal));
            if law.tangential.is_active() {
                println!("    friction: {}", describe_tangential(law));
            }
            if !c.duration.is_finite() {
                println!(
                    "    lightest pair (m_eff = {m_eff:e} kg): OVERDAMPED, the contact does not rebound (peak overlap {:.4e} m); time step from the undamped law",
                    c.max_overlap
                );
                let undamped = areia::contact::NormalLaw {
                    damping: areia::contact::Damping::None,
                    ..law.normal
                };
                tc_min = tc_min.min(undamped.collision(m_eff, r_eff, v).duration);
                continue;
            }
            tc_min = tc_min.min(c.duration);
            if c.max_overlap / rmin > areia::run::OVERLAP_GUARD {
                overlap_warnings.push(format!(
                    "{name}: the predicted peak overlap, {:.2} % of the radius at {v:.3e} m/s, exceeds the usual DEM guard of {:.0} %; raise the stiffness (k_r, or the Young's modulus) for grains this hard",
                    100.0 * c.max_overlap / rmin,
                    100.0 * areia::run::OVERLAP_GUARD
                ));
            }
            println!(
                "    lightest pair (m_eff = {m_eff:e} kg): contact time {:.4e} s ({:.0} steps), restitution {:.4}, peak overlap {:.4e} m ({:.2} % of radius)",
                c.duration,
                c.duration / prm.dt,
                c.restitution,
                c.max_overlap,
                100.0 * c.max_overlap / rmin
            );
            match law.normal.recommended_dt(m_eff, r_eff, v, 0.01) {
                Some(r) => {
                    dt_rec = dt_rec.min(r.dt);
                    println!(
                        "    restitution within 1 % at every contact-onset phase for dt <= {:.4e} s (t_c/{:.0})",
                        r.dt, r.steps_per_contact
                    );
                }
                None => {
                    println!("    no time step down to t_c/20000 gives the restitution within 1 %")
                }
            }
        }
    }
    if tc_min.is_finite() {
        println!(
            "recommended dt   <= {:.4e} s (t_c/50 = {:.4e} s{})",
            dt_rec.min(tc_min / 50.0),
            tc_min / 50.0,
            if dt_rec < tc_min / 50.0 {
                ", smaller for the restitution"
            } else {
                ""
            }
        );
    } else {
        println!("recommended dt   none: no contact time could be estimated (no mobile particle?)");
    }
    let m = &s.memory;
    println!(
        "memory           about {:.3} GiB ({} particles, about {:.3e} listed pairs)",
        m.total() / (1u64 << 30) as f64,
        p.len(),
        m.pair_count
    );
    if s.warnings.is_empty() && overlap_warnings.is_empty() {
        println!("warnings         none");
    }
    for w in s.warnings.iter().chain(&overlap_warnings) {
        println!("warning: {w}");
    }
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    use super::fit;

    /// The progress line fits the terminal: on 80 columns it no longer
    /// wraps into a stack of partial lines (it was 170 characters).
    #[test]
    fn progress_fits_the_width() {
        let parts: Vec<String> = [
            "[##########..........]  50.0 %",
            "ETA 12 s",
            "step 1000/2000",
            "t = 1.0000e-2 s",
            "max overlap 1.230 %",
            "escaped 0",
            "2.281e7 particle-steps/s",
            "7.128e5 steps/s",
            "total E -1.365000e-5 J",
        ]
        .map(String::from)
        .to_vec();
        for w in [20, 40, 79, 120, 200] {
            let line = fit(&parts, w);
            assert!(line.chars().count() <= w, "{w}: {line}");
            assert!(line.starts_with('['), "{line}");
        }
        assert_eq!(fit(&parts, 500), parts.join("  "));
        assert!(fit(&parts, 79).contains("ETA 12 s"));
    }
}
