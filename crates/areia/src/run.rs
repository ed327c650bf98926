//! Running a [`Setup`] to the end: the step loop with its outputs
//! (diagnostics, state files, checkpoints), timing, interruption and
//! resumption, and the summary. Used by the CLI and by the tests.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::checkpoint::Checkpoint;
use crate::math::Dim;
use crate::output::{
    DIAGNOSTICS_HEADER, DiagnosticsWriter, DumpWriter, Frame, at, contacts_vtp, particles_vtp,
    pvd_bytes, read_diagnostics, snapshot_csv, walls_vtp, write_atomic, write_escapes,
};
use crate::render::{self, Video};
use crate::scenario::Setup;
use crate::sim::{Sample, SimState, Simulation, StepError};

/// Totals over a whole run and the output cursors, carried across a resume.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunTally {
    /// Length of the LAMMPS dump's text (bytes, uncompressed) when the
    /// checkpoint was written: a resumed run cuts the dump there and
    /// appends ([`crate::output::DumpWriter::resume`]).
    pub dump_bytes: u64,
    /// `total` energy of the first sample (J).
    pub total_start: f64,
    /// Peak kinetic energy over the samples (J).
    pub peak_kinetic: f64,
    /// Largest overlap (m).
    pub max_overlap: f64,
    /// Largest relative overlap.
    pub max_overlap_rel: f64,
    /// Time (s) since which the kinetic energy has stayed below the
    /// settling level at every diagnostics row, if it has.
    #[serde(default)]
    pub settled_since: Option<f64>,
}

/// The largest overlap, relative to the smaller radius, a DEM run should
/// reach (1 %, the usual guard for stiffness: beyond it the grains behave
/// as softer ones); `areia check` warns when the predicted peak exceeds it,
/// and the summary when the run's did.
pub const OVERLAP_GUARD: f64 = 0.01;

/// A stopping criterion on a measured quantity (`[time] stop_when`): the
/// run stops at the first diagnostics row where `quantity` is at least
/// (`above`) or at most `value`. The quantity is a `diagnostics.csv`
/// column, or the outlets' `discharged_mass` (kg) or `discharged_count`.
/// The test reads the row alone, so a resumed run stops at the same step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StopWhen {
    /// The quantity's name.
    pub quantity: String,
    /// `>=` (true) or `<=` (false).
    pub above: bool,
    /// The threshold, in the quantity's unit.
    pub value: f64,
}

/// The names [`StopWhen`] accepts besides the `diagnostics.csv` columns.
pub const STOP_EXTRA: [&str; 2] = ["discharged_mass", "discharged_count"];

impl StopWhen {
    /// The quantity in row `s` of simulation `sim`, if the criterion is
    /// met there.
    pub fn met<D: Dim>(&self, s: &Sample, sim: &Simulation<D>) -> Option<f64> {
        let x = match self.quantity.as_str() {
            "discharged_mass" => sim.discharged().iter().map(|d| d.1).sum(),
            "discharged_count" => sim.discharged().iter().map(|d| d.0 as f64).sum(),
            name => crate::output::sample_column(s, name)?,
        };
        let hit = if self.above {
            x >= self.value
        } else {
            x <= self.value
        };
        hit.then_some(x)
    }
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct Summary {
    /// Last step reached.
    pub steps: u64,
    /// Steps taken by this invocation (fewer than `steps` after a resume).
    pub steps_taken: u64,
    /// Wall-clock time of the step loop (s), excluding set-up.
    pub wall_time: f64,
    /// Mobile particles at the start.
    pub particles: usize,
    /// Frozen particles.
    pub frozen: usize,
    /// Mobile particle-steps per second of wall time.
    pub particle_steps_per_second: f64,
    /// `total` energy at the start (J).
    pub total_start: f64,
    /// `total` energy at the end (J).
    pub total_end: f64,
    /// Peak kinetic energy over the samples (J).
    pub peak_kinetic: f64,
    /// The work of the moving walls at the end (J): energy put in.
    pub wall_work: f64,
    /// Largest overlap over every step (m).
    pub max_overlap: f64,
    /// Largest relative overlap over every step.
    pub max_overlap_rel: f64,
    /// Particles removed (escaped or discharged).
    pub escaped: usize,
    /// Of those, the particles discharged through the outlets: count and
    /// mass (kg); `None` without outlets.
    pub discharged: Option<(u64, f64)>,
    /// Particles inserted during the run (`None` without inserters).
    pub inserted: Option<u64>,
    /// Mobile particles at the end.
    pub mobile_end: usize,
    /// The run stopped early because it settled: the time (s), the
    /// kinetic-energy level (J) and the time it stayed below it (s).
    pub settled: Option<(f64, f64, f64)>,
    /// The run stopped early because its `stop_when` criterion was met:
    /// the time (s) and the quantity's value there.
    pub stopped: Option<(f64, f64)>,
    /// The coordination at the end ([`crate::measure::coordination`]);
    /// `None` without mobile particles.
    pub coordination: Option<crate::measure::Coordination>,
    /// Verlet-list builds.
    pub list_builds: u64,
    /// The error that stopped the run early, if any.
    pub error: Option<StepError>,
    /// Stopped by a signal; the checkpoint to resume from.
    pub interrupted: Option<PathBuf>,
    /// The last diagnostics row.
    pub last: Sample,
    /// The run's stopping criterion, if any.
    pub stop_when: Option<StopWhen>,
    /// Notes on the outputs (video file, fallbacks, plot errors).
    pub notes: Vec<String>,
}

impl Summary {
    /// Energy drift `total_end − total_start` divided by the peak kinetic
    /// energy (the scale of the energy that moves around in the run).
    pub fn relative_drift(&self) -> f64 {
        (self.total_end - self.total_start) / self.peak_kinetic.max(f64::MIN_POSITIVE)
    }

    /// Human-readable summary lines.
    pub fn lines(&self) -> Vec<String> {
        let mut v = vec![
            format!("steps              {}", self.steps),
            format!(
                "particles          {} mobile, {} frozen",
                self.particles, self.frozen
            ),
            format!("threads            {}", rayon::current_num_threads()),
            format!("wall time          {:.3} s", self.wall_time),
            format!("particle-steps/s   {:.4e}", self.particle_steps_per_second),
            if self.wall_work != 0.0 {
                // moving walls put energy in: the drift against what they put in
                format!(
                    "energy drift       {:.4e} J ({:.3e} of the {:.4e} J the moving walls put in)",
                    self.total_end - self.total_start,
                    (self.total_end - self.total_start) / self.wall_work.abs(),
                    self.wall_work
                )
            } else {
                format!(
                    "energy drift       {:.4e} J ({:.3e} of the peak kinetic energy {:.4e} J)",
                    self.total_end - self.total_start,
                    self.relative_drift(),
                    self.peak_kinetic
                )
            },
            format!(
                "max overlap        {:.4e} m ({:.3} % of the smaller radius)",
                self.max_overlap,
                100.0 * self.max_overlap_rel
            ),
            match self.discharged {
                Some((n, m)) => format!(
                    "escaped            {} ({n} of them, {m:.4e} kg, discharged through the outlets)",
                    self.escaped
                ),
                None => format!("escaped            {}", self.escaped),
            },
            format!("pair-list builds   {}", self.list_builds),
        ];
        if let (Some((t, x)), Some(w)) = (self.stopped, &self.stop_when) {
            v.insert(
                1,
                format!(
                    "stopped            at t = {t:.6e} s: {} = {x:e} reached {} {:e}; the run stopped there",
                    w.quantity,
                    if w.above { ">=" } else { "<=" },
                    w.value
                ),
            );
        }
        if let Some((t, level, hold)) = self.settled {
            v.insert(
                1,
                format!(
                    "settled            at t = {t:.6e} s: the kinetic energy stayed below {level:e} J for {hold:e} s; the run stopped there"
                ),
            );
        }
        if let Some(c) = self.coordination {
            v.insert(
                v.len() - 1,
                format!(
                    "coordination       {:.3} contacts per mobile particle at the end ({:.1} % rattlers, {:.3} without them)",
                    c.mean,
                    100.0 * c.rattlers,
                    c.mean_without_rattlers
                ),
            );
        }
        if let Some(n) = self.inserted {
            v.insert(
                v.len() - 2,
                format!(
                    "inserted           {n} ({} mobile particles at the end)",
                    self.mobile_end
                ),
            );
        }
        if self.max_overlap_rel > OVERLAP_GUARD {
            v.push(format!(
                "warning            the largest overlap, {:.2} % of the smaller radius, exceeds the usual DEM guard of {:.0} %: contact forces and packing are those of softer grains; raise the stiffness (k_r, or the Young's modulus) or lower the impact speed",
                100.0 * self.max_overlap_rel,
                100.0 * OVERLAP_GUARD
            ));
        }
        if let Some(e) = &self.error {
            v.push(format!("STOPPED EARLY      {e}"));
        }
        for n in &self.notes {
            v.push(format!("note               {n}"));
        }
        if let Some(c) = &self.interrupted {
            v.push(format!(
                "INTERRUPTED        at step {}; resume with: areia resume {}",
                self.steps,
                c.display()
            ));
        }
        v
    }
}

/// The PNG frames `frames/frame_<step>.png` of every frame step from 0 to
/// `upto`, in order, if all are there at the frame size; `None` otherwise.
fn earlier_frames(
    frames: &Path,
    every: u64,
    upto: u64,
    width: u32,
    height: u32,
) -> Option<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut s = 0;
    while s <= upto {
        let f = frames.join(format!("frame_{s:08}.png"));
        let size = std::fs::File::open(&f)
            .ok()
            .and_then(|r| {
                png::Decoder::new(std::io::BufReader::new(r))
                    .read_info()
                    .ok()
            })
            .map(|r| (r.info().width, r.info().height));
        if size != Some((width, height)) {
            return None;
        }
        out.push(f);
        s += every;
    }
    Some(out)
}

/// Errors of a run that are not the physics' fault.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulation could not be built.
    #[error(transparent)]
    Setup(#[from] crate::sim::SetupError),
    /// Output could not be written (the message names the file; a full
    /// disk says so, with what to do).
    #[error("output: {}", io_message(.0))]
    Io(#[from] std::io::Error),
}

/// An I/O error's message, with advice when the disk is full.
fn io_message(e: &std::io::Error) -> String {
    let full = e.kind() == std::io::ErrorKind::StorageFull
        || e.kind() == std::io::ErrorKind::QuotaExceeded
        || matches!(e.raw_os_error(), Some(28) | Some(122));
    if full {
        format!(
            "{e}: the disk holding the output folder is full; free space or give another --out (what was written before is complete up to its last row; resume from the last checkpoint)"
        )
    } else {
        e.to_string()
    }
}

/// Runs `setup` from its start. See [`run_with`].
pub fn run<D: Dim>(
    setup: Setup<D>,
    out: Option<&Path>,
    progress: impl FnMut(&Sample, u64) + Send,
) -> Result<Summary, RunError> {
    run_with(setup, None, out, None, progress)
}

/// Resumes `setup` from a checkpointed `state` and `tally`. See [`run_with`].
pub fn run_resumed<D: Dim>(
    setup: Setup<D>,
    state: SimState<D>,
    tally: RunTally,
    out: Option<&Path>,
    stop: Option<&AtomicBool>,
    progress: impl FnMut(&Sample, u64) + Send,
) -> Result<Summary, RunError> {
    run_with(setup, Some((state, tally)), out, stop, progress)
}

/// The checkpoint file of an output folder.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.join("checkpoint.ckp")
}

/// Runs `setup` for its number of steps (from `resume` if given), writing
/// into `out`: `diagnostics.csv`, `escapes.csv`, the state files the setup
/// asks for, and `checkpoint.ckp` at its interval and when `stop` is set.
/// `progress(sample, total)` is called at every diagnostics row. A blow-up
/// stops the run; the files written so far stay complete and the error is
/// in [`Summary::error`]. The setup's particles move into the simulation.
///
/// A resumed run rewrites `diagnostics.csv` up to the checkpoint's step and
/// appends to it, so that the file is byte for byte the one an
/// uninterrupted run writes.
pub fn run_with<D: Dim>(
    setup: Setup<D>,
    resume: Option<(SimState<D>, RunTally)>,
    out: Option<&Path>,
    stop: Option<&AtomicBool>,
    progress: impl FnMut(&Sample, u64) + Send,
) -> Result<Summary, RunError> {
    if rayon::current_num_threads() > 1 && rayon::current_thread_index().is_none() {
        // run the loop on a worker of the pool: a parallel pass then starts
        // on this thread at once instead of waking a worker and sleeping;
        // the other workers wait for the passes awake (`keep_warm`)
        let done = AtomicBool::new(false);
        return rayon::scope(|s| {
            let me = rayon::current_thread_index();
            let done = &done;
            s.spawn_broadcast(move |_, ctx| {
                if Some(ctx.index()) != me {
                    keep_warm(done);
                }
            });
            let _finish = Finish(done);
            run_loop(setup, resume, out, stop, progress)
        });
    }
    run_loop(setup, resume, out, stop, progress)
}

/// Sets its flag when dropped, also when the run loop unwinds: the
/// workers kept awake then return, and the scope can end.
struct Finish<'a>(&'a AtomicBool);

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// A worker's wait between the parallel passes of a run, until `done`:
/// it takes the passes' work as soon as there is some (`rayon::yield_now`)
/// instead of going to sleep and being woken at every pass, which costs
/// tens of microseconds on a virtual machine (the vCPU halts). In between
/// it yields its core to any other runnable thread (`sched_yield`, as
/// rayon's own workers do before they sleep), so that runs sharing the
/// cores with other processes lose little to the waiting. After
/// [`WARM_SPIN`] without work (output, rendering, a long serial phase) it
/// checks only every [`WARM_NAP`].
fn keep_warm(done: &AtomicBool) {
    let mut idle_since: Option<std::time::Instant> = None;
    while !done.load(Ordering::Acquire) {
        if let Some(rayon::Yield::Executed) = rayon::yield_now() {
            idle_since = None;
            continue;
        }
        let since = *idle_since.get_or_insert_with(std::time::Instant::now);
        if since.elapsed() < WARM_SPIN {
            std::thread::yield_now();
        } else {
            std::thread::sleep(WARM_NAP);
        }
    }
}

/// How long a worker waits awake for the next pass ([`keep_warm`]).
const WARM_SPIN: std::time::Duration = std::time::Duration::from_millis(2);

/// A worker's pause between checks after [`WARM_SPIN`] without work.
const WARM_NAP: std::time::Duration = std::time::Duration::from_micros(200);

/// [`run_with`] on the calling thread.
fn run_loop<D: Dim>(
    setup: Setup<D>,
    resume: Option<(SimState<D>, RunTally)>,
    out: Option<&Path>,
    stop: Option<&AtomicBool>,
    mut progress: impl FnMut(&Sample, u64),
) -> Result<Summary, RunError> {
    let (steps, output_every) = (setup.steps, setup.output_every);
    let setup_settle = setup.settle;
    let stop_when = setup.stop_when.clone();
    let files = setup.files.clone();
    let resumed = resume.is_some();
    // what a checkpoint holds besides the state
    let shell = setup.shell();
    let (mut sim, mut tally) = match resume {
        None => (setup.into_simulation()?, None),
        Some((state, tally)) => (Simulation::from_state(setup.params, state)?, Some(tally)),
    };
    let start_step = sim.step_count();
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)?;
        // the walls as the run starts (the same file for a resumed run)
        let info = render::RenderInfo::of(&shell.params, &files.style, files.fps);
        let text = toml::to_string(&info).map_err(std::io::Error::other)?;
        write_atomic(&dir.join("render.toml"), text.as_bytes())?;
    }
    let mut diag = match out {
        Some(dir) => {
            let path = dir.join("diagnostics.csv");
            write_atomic(
                &dir.join("diagnostics_units.csv"),
                crate::output::diagnostics_units().as_bytes(),
            )?;
            if resumed {
                keep_rows_up_to(&path, start_step, DIAGNOSTICS_HEADER)?;
                Some(DiagnosticsWriter::append(BufWriter::new(
                    File::options().append(true).open(&path)?,
                )))
            } else {
                Some(DiagnosticsWriter::new(BufWriter::new(File::create(
                    &path,
                )?))?)
            }
        }
        None => None,
    };
    // the load on every wall at each diagnostics row
    let has_walls = !sim.params().walls.is_empty()
        || !sim.params().bodies.is_empty()
        || sim
            .particles
            .wall
            .iter()
            .any(|&w| w != crate::particles::NO_WALL);
    // the discharge of every outlet at each diagnostics row
    let mut outlets_csv = match out {
        Some(dir) if !sim.params().outlets.is_empty() => {
            let path = dir.join("outlets.csv");
            if resumed {
                keep_rows_up_to(&path, start_step, OUTLETS_HEADER)?;
                Some(BufWriter::new(File::options().append(true).open(&path)?))
            } else {
                let mut f = BufWriter::new(File::create(&path)?);
                writeln!(f, "{OUTLETS_HEADER}")?;
                Some(f)
            }
        }
        _ => None,
    };
    let mut walls_csv = match out {
        Some(dir) if has_walls => {
            let path = dir.join("walls.csv");
            if resumed {
                keep_rows_up_to(&path, start_step, WALLS_HEADER)?;
                Some(BufWriter::new(File::options().append(true).open(&path)?))
            } else {
                let mut f = BufWriter::new(File::create(&path)?);
                writeln!(f, "{WALLS_HEADER}")?;
                Some(f)
            }
        }
        _ => None,
    };
    let mut stress_csv = match (out, files.stress) {
        (Some(dir), Some(_)) => {
            let path = dir.join("stress.csv");
            if resumed {
                keep_rows_up_to(&path, start_step, STRESS_HEADER)?;
                Some(BufWriter::new(File::options().append(true).open(&path)?))
            } else {
                let mut f = BufWriter::new(File::create(&path)?);
                writeln!(f, "{STRESS_HEADER}")?;
                Some(f)
            }
        }
        _ => None,
    };
    let mut pvd: Vec<(f64, String)> = Vec::new();
    let mut contacts_pvd: Vec<(f64, String)> = Vec::new();
    let mut fields_pvd: Vec<(f64, String)> = Vec::new();
    let mut dump = None;
    if let (Some(dir), Some(every)) = (out, files.every) {
        if files.vtk {
            write_atomic(
                &dir.join("walls.vtp"),
                &walls_vtp(
                    // moving walls where they start
                    &sim.params()
                        .walls
                        .iter()
                        .map(|w| w.at_start())
                        .collect::<Vec<_>>(),
                    sim.params().box_min,
                    sim.params().box_max,
                ),
            )?;
            let dt = sim.params().dt;
            // a resumed run starts with the datasets its first part wrote
            pvd = (0..=start_step)
                .filter(|s| resumed && s % every == 0)
                .map(|s| (s as f64 * dt, format!("particles_{s:08}.vtp")))
                .collect();
        }
        if files.contacts {
            let dt = sim.params().dt;
            contacts_pvd = (0..=start_step)
                .filter(|s| resumed && s % every == 0)
                .map(|s| (s as f64 * dt, format!("contacts_{s:08}.vtp")))
                .collect();
        }
        if files.fields.is_some() {
            let dt = sim.params().dt;
            fields_pvd = (0..=start_step)
                .filter(|s| resumed && s % every == 0)
                .map(|s| (s as f64 * dt, format!("fields_{s:08}.vti")))
                .collect();
        }
        if let Some(gz) = files.dump {
            let path = dir.join(if gz {
                "dump.lammpstrj.gz"
            } else {
                "dump.lammpstrj"
            });
            dump = Some(match &tally {
                Some(t) => DumpWriter::resume(&path, gz, t.dump_bytes)?,
                None => DumpWriter::create(&path, gz)?,
            });
        }
    }
    let write_files = |sim: &Simulation<D>,
                       pvd: &mut Vec<(f64, String)>,
                       contacts_pvd: &mut Vec<(f64, String)>,
                       fields_pvd: &mut Vec<(f64, String)>,
                       dump: &mut Option<DumpWriter>|
     -> std::io::Result<()> {
        let (Some(dir), Some(every)) = (out, files.every) else {
            return Ok(());
        };
        let s = sim.step_count();
        if s % every != 0 {
            return Ok(());
        }
        let frame = Frame {
            step: s,
            time: sim.time(),
            particles: &sim.particles,
            box_min: sim.params().box_min,
            box_max: sim.params().box_max,
        };
        if files.vtk {
            let name = format!("particles_{s:08}.vtp");
            write_atomic(&dir.join(&name), &particles_vtp(&frame))?;
            pvd.push((sim.time(), name));
            write_atomic(&dir.join("particles.pvd"), &pvd_bytes(pvd))?;
        }
        if files.contacts {
            let name = format!("contacts_{s:08}.vtp");
            let bytes = contacts_vtp(&sim.contacts(), &sim.particles);
            write_atomic(&dir.join(&name), &bytes)?;
            contacts_pvd.push((sim.time(), name));
            write_atomic(&dir.join("contacts.pvd"), &pvd_bytes(contacts_pvd))?;
        }
        if let Some(spec) = &files.fields
            && let Some(f) = crate::cg::fields(sim, spec)
        {
            let name = format!("fields_{s:08}.vti");
            write_atomic(&dir.join(&name), &crate::output::fields_vti(&f))?;
            fields_pvd.push((sim.time(), name));
            write_atomic(&dir.join("fields.pvd"), &pvd_bytes(fields_pvd))?;
        }
        if let Some(d) = dump.as_mut() {
            d.write(&frame).map_err(at(Path::new("dump.lammpstrj")))?;
        }
        if files.csv {
            write_atomic(
                &dir.join(format!("state_{s:08}.csv")),
                &snapshot_csv(&sim.particles),
            )?;
        }
        Ok(())
    };
    let mut pictures = Pictures::new(out, &files, resumed, start_step);
    if !resumed {
        pictures.draw(&sim.particles, sim.params(), sim.time(), sim.step_count())?;
        let first = sim.sample();
        if let Some(d) = diag.as_mut() {
            d.write(&first).map_err(at(Path::new("diagnostics.csv")))?;
        }
        if let Some(w) = walls_csv.as_mut() {
            write_wall_rows(w, &sim).map_err(at(Path::new("walls.csv")))?;
        }
        if let Some(w) = outlets_csv.as_mut() {
            write_outlet_rows(w, &sim).map_err(at(Path::new("outlets.csv")))?;
        }
        if let (Some(w), Some((axis, bins))) = (stress_csv.as_mut(), files.stress) {
            write_stress_rows(w, &sim, axis, bins).map_err(at(Path::new("stress.csv")))?;
        }
        write_files(
            &sim,
            &mut pvd,
            &mut contacts_pvd,
            &mut fields_pvd,
            &mut dump,
        )?;
        tally = Some(RunTally {
            dump_bytes: 0,
            total_start: first.energies.total(),
            peak_kinetic: first.energies.kinetic,
            max_overlap: first.max_overlap,
            max_overlap_rel: first.max_overlap_rel,
            settled_since: None,
        });
    }
    let mut tally = tally.expect("set above");
    let particles = sim.particles.mobile_count();
    let frozen = sim.particles.len() - particles;
    let mut mobile_steps: u64 = 0;
    let mut error = None;
    let mut interrupted = None;
    let mut settled = None;
    let mut stopped = None;
    let t0 = Instant::now();
    let mut last = sim.peek_sample();
    for k in start_step + 1..=steps {
        let n = sim.particles.mobile_count() as u64;
        let res = sim.step();
        mobile_steps += n;
        if res.is_err() || k % output_every == 0 || k == steps {
            let s = sim.sample();
            tally.peak_kinetic = tally.peak_kinetic.max(s.energies.kinetic);
            tally.max_overlap = tally.max_overlap.max(s.max_overlap);
            tally.max_overlap_rel = tally.max_overlap_rel.max(s.max_overlap_rel);
            if let Some(d) = diag.as_mut() {
                d.write(&s).map_err(at(Path::new("diagnostics.csv")))?;
            }
            if let Some(w) = walls_csv.as_mut() {
                write_wall_rows(w, &sim).map_err(at(Path::new("walls.csv")))?;
            }
            if let Some(w) = outlets_csv.as_mut() {
                write_outlet_rows(w, &sim).map_err(at(Path::new("outlets.csv")))?;
            }
            if let (Some(w), Some((axis, bins))) = (stress_csv.as_mut(), files.stress) {
                write_stress_rows(w, &sim, axis, bins).map_err(at(Path::new("stress.csv")))?;
            }
            progress(&s, steps);
            // settling: the kinetic energy below the level at every row
            // for the time asked
            if let (Some((level, hold)), true) = (setup_settle, res.is_ok()) {
                if s.energies.kinetic + s.energies.rotational < level {
                    let since = *tally.settled_since.get_or_insert(s.time);
                    if s.time - since >= hold {
                        settled = Some((s.time, level, hold));
                    }
                } else {
                    tally.settled_since = None;
                }
            }
            if let (Some(w), true) = (&stop_when, res.is_ok())
                && let Some(x) = w.met(&s, &sim)
            {
                stopped = Some((s.time, x));
            }
            last = s;
        }
        if let Err(e) = res {
            error = Some(e);
            break;
        }
        write_files(
            &sim,
            &mut pvd,
            &mut contacts_pvd,
            &mut fields_pvd,
            &mut dump,
        )?;
        pictures.draw(&sim.particles, sim.params(), sim.time(), sim.step_count())?;
        let signalled = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let due = files.checkpoint_every.is_some_and(|c| k % c == 0);
        if let Some(dir) = out
            && (signalled || due)
        {
            let mut c = Checkpoint::new(&shell, sim.state());
            c.files.style.range = pictures.color_range;
            c.tally = tally;
            c.tally.dump_bytes = dump.as_ref().map_or(0, DumpWriter::len);
            c.save(&checkpoint_path(dir))?;
        }
        if signalled {
            interrupted = out.map(checkpoint_path);
            break;
        }
        if settled.is_some() || stopped.is_some() {
            break;
        }
    }
    let wall_time = t0.elapsed().as_secs_f64();
    if let Some(d) = dump {
        d.finish()?;
    }
    let mut notes = pictures.finish()?;
    if let Some(dir) = out {
        write_escapes(
            BufWriter::new(File::create(dir.join("escapes.csv"))?),
            sim.escapes(),
        )?;
        drop(diag);
        if let Ok(rows) = read_diagnostics(&dir.join("diagnostics.csv"))
            && rows.len() > 1
            && let Err(e) = render::plots(&rows, &dir.join("plots"))
        {
            notes.push(format!("plots failed: {e}"));
        }
        if let Err(e) = render::load_plots(dir) {
            notes.push(format!("loads.png failed: {e}"));
        }
    }
    let end = sim.peek_sample();
    Ok(Summary {
        steps: sim.step_count(),
        steps_taken: sim.step_count() - start_step,
        wall_time,
        particles,
        frozen,
        particle_steps_per_second: mobile_steps as f64 / wall_time.max(1e-9),
        total_start: tally.total_start,
        total_end: end.energies.total(),
        peak_kinetic: tally.peak_kinetic,
        wall_work: end.energies.wall_work,
        max_overlap: tally.max_overlap,
        max_overlap_rel: tally.max_overlap_rel,
        escaped: sim.escapes().len(),
        inserted: (!sim.params().inserters.is_empty()).then(|| sim.inserted().iter().sum()),
        mobile_end: sim.particles.mobile_count(),
        coordination: crate::measure::coordination(&sim),
        discharged: (!sim.params().outlets.is_empty()).then(|| {
            sim.discharged()
                .iter()
                .fold((0, 0.0), |(n, m), &(a, b)| (n + a, m + b))
        }),
        list_builds: sim.list_builds(),
        settled,
        stopped,
        error,
        interrupted,
        last,
        stop_when,
        notes,
    })
}

/// The frames and the video of a run, drawn at their interval.
pub(crate) struct Pictures<'a> {
    out: Option<&'a Path>,
    files: &'a crate::output::FileOutputs,
    resumed: bool,
    start_step: u64,
    /// the colour range, fixed by the first frame with a spread of values
    pub color_range: Option<[f64; 2]>,
    video: Option<Video>,
    notes: Vec<String>,
}

impl<'a> Pictures<'a> {
    /// The pictures of a run writing into `out` (from `start_step` if
    /// `resumed`).
    pub fn new(
        out: Option<&'a Path>,
        files: &'a crate::output::FileOutputs,
        resumed: bool,
        start_step: u64,
    ) -> Self {
        Self {
            out,
            files,
            resumed,
            start_step,
            color_range: files.style.range,
            video: None,
            notes: Vec::new(),
        }
    }

    /// Draws the frame of step `s` (at `time`) of `particles` if one is
    /// due.
    pub fn draw<D: Dim>(
        &mut self,
        particles: &crate::particles::Particles<D>,
        prm: &crate::sim::SimParams<D>,
        time: f64,
        s: u64,
    ) -> std::io::Result<()> {
        let (Some(dir), Some(every)) = (self.out, self.files.frames_every) else {
            return Ok(());
        };
        if s % every != 0 {
            return Ok(());
        }
        let mut style = self.files.style.clone();
        style.range = self.color_range;
        let scene = render::scene(
            particles,
            prm.box_min,
            prm.box_max,
            &prm.walls,
            time,
            &style,
        );
        // the colours of the first frame with a spread of values hold for
        // the rest of the run (and its checkpoints)
        if self.color_range.is_none() {
            self.color_range = scene.data_range;
        }
        let frames = dir.join("frames");
        if !self.files.frames.is_empty() {
            std::fs::create_dir_all(&frames)?;
        }
        let want_png = self.files.frames.iter().any(|f| f == "png");
        if want_png || self.files.video.is_some() {
            let pm = render::raster(&scene);
            if want_png {
                let bytes = pm.encode_png().map_err(std::io::Error::other)?;
                write_atomic(&frames.join(format!("frame_{s:08}.png")), &bytes)?;
            }
            if let Some(gif) = self.files.video {
                if self.video.is_none() {
                    // a resumed run's video starts again from the PNG frames
                    // of the steps before the resume, when they are all there
                    let earlier = if self.resumed {
                        earlier_frames(&frames, every, self.start_step, scene.width, scene.height)
                    } else {
                        Some(Vec::new())
                    };
                    let name = if earlier.is_some() {
                        "video".to_string()
                    } else {
                        self.notes.push(format!(
                            "the video holds the frames from step {} on: the run's earlier frames are not all in frames/ as PNG",
                            self.start_step
                        ));
                        format!("video.from-{:08}", self.start_step)
                    };
                    let (mut v, note) = Video::open(
                        &dir.join(name),
                        scene.width,
                        scene.height,
                        self.files.fps,
                        gif,
                    )?;
                    self.notes.extend(note);
                    for f in earlier.unwrap_or_default() {
                        let pm = tiny_skia::Pixmap::load_png(&f).map_err(std::io::Error::other)?;
                        v.push(&pm)?;
                    }
                    self.video = Some(v);
                }
                if let Some(v) = self.video.as_mut() {
                    v.push(&pm)?;
                }
            }
        }
        if self.files.frames.iter().any(|f| f == "svg") {
            write_atomic(
                &frames.join(format!("frame_{s:08}.svg")),
                render::svg(&scene).as_bytes(),
            )?;
        }
        if self.files.frames.iter().any(|f| f == "ps") {
            write_atomic(
                &frames.join(format!("frame_{s:08}.eps")),
                render::postscript(&scene).as_bytes(),
            )?;
        }
        Ok(())
    }

    /// Closes the video; the notes on the pictures.
    pub fn finish(mut self) -> std::io::Result<Vec<String>> {
        if let Some(v) = self.video.take() {
            self.notes.push(format!("video {}", v.finish()?.display()));
        }
        Ok(self.notes)
    }
}

/// Keeps the header and the complete rows of `diagnostics.csv` with
/// `step <= last` (a run killed while writing may leave a partial last
/// line: it is dropped, not read as a short step number).
pub(crate) fn keep_rows_up_to(path: &Path, last: u64, header: &str) -> std::io::Result<()> {
    let mut kept = String::new();
    if let Ok(text) = std::fs::read(path) {
        let text = String::from_utf8_lossy(&text);
        // the segments before a newline are the complete lines
        let mut lines: Vec<&str> = text.split('\n').collect();
        lines.pop();
        let fields = header.split(',').count();
        for (k, line) in lines.into_iter().enumerate() {
            let keep = if k == 0 {
                line == header
            } else {
                line.split(',').count() == fields
                    && line
                        .split(',')
                        .next()
                        .and_then(|s| s.parse::<u64>().ok())
                        .is_some_and(|s| s <= last)
            };
            if keep {
                kept.push_str(line);
                kept.push('\n');
            }
        }
    }
    if !kept.starts_with(header) {
        kept = format!("{header}\n{kept}");
    }
    let mut f = File::create(path)?;
    f.write_all(kept.as_bytes())?;
    f.flush()
}

/// Columns of `stress.csv`: one row per slab per diagnostics row
/// ([`crate::measure::slab_stress`]); `lo`, `hi` the slab's bounds along
/// its axis (m), the mobile particles whose centres lie in it, their solid
/// fraction and mean velocity (m/s), the contact stress `cab` (row `a`
/// = force component, column `b` = branch component; Pa, N/m in 2D,
/// positive in compression) and the kinetic stress `kab`; z columns are 0
/// in 2D.
pub const STRESS_HEADER: &str = "step,time,slab,lo,hi,particles,solid_fraction,vx,vy,vz,cxx,cxy,cxz,cyx,cyy,cyz,czx,czy,czz,kxx,kyy,kzz,kxy,kxz,kyz";

fn write_stress_rows<D: Dim>(
    w: &mut impl Write,
    sim: &Simulation<D>,
    axis: usize,
    bins: usize,
) -> std::io::Result<()> {
    let Some(slabs) = crate::measure::slab_stress(sim, axis, bins) else {
        return Ok(());
    };
    stress_rows(w, (sim.step_count(), sim.time()), &slabs)
}

/// Writes the rows of `stress.csv` ([`STRESS_HEADER`]) of `slabs` at
/// `(step, time)` and flushes them.
pub(crate) fn stress_rows(
    w: &mut impl Write,
    (step, time): (u64, f64),
    slabs: &[crate::measure::SlabStress],
) -> std::io::Result<()> {
    for (k, s) in slabs.iter().enumerate() {
        let c = s.contact;
        let q = s.kinetic;
        let v = s.velocity;
        writeln!(
            w,
            "{},{:e},{k},{:e},{:e},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            step,
            time,
            s.lo,
            s.hi,
            s.particles,
            s.solid_fraction,
            v[0],
            v[1],
            v[2],
            c[0][0],
            c[0][1],
            c[0][2],
            c[1][0],
            c[1][1],
            c[1][2],
            c[2][0],
            c[2][1],
            c[2][2],
            q[0][0],
            q[1][1],
            q[2][2],
            q[0][1],
            q[0][2],
            q[1][2],
        )?;
    }
    w.flush()
}

/// Columns of `walls.csv`: one row per wall per diagnostics row; `kind` is
/// `plane` or `cylinder` (analytic wall `wall`, in scenario order), `mesh`
/// (all the facets of a mesh wall, numbered by its first facet; torque
/// about the mesh's centroid) or `particles` (the wall of frozen
/// particles of `[[walls]]` entry `wall`) or `body` (moving rigid body
/// `wall` of frozen particles, numbered in order of their `[[particles]]`
/// tables). Force on the wall (N); torque (N m) about the wall's point (a
/// cylinder's: on its axis, so that a drum's torque about its axis is
/// the motor's), the frozen wall's centroid or the body's axis point, z
/// only in 2D; contacts touching it; the wall's point (m: a flat wall's
/// point, a cylinder's on its axis, where a moving or servo wall is now),
/// the frozen wall's centroid or the body's axis point now (`c₀ + s(t)`,
/// not wrapped through periodic faces). A servo lid's `py` against `time` is a compression's strain.
pub const WALLS_HEADER: &str = "step,time,wall,kind,fx,fy,fz,tx,ty,tz,contacts,px,py,pz";

/// Columns of `outlets.csv`, one row per outlet at every diagnostics row:
/// the particles discharged through outlet `outlet` (in scenario order)
/// since the start, their number and mass (kg). The mass flow rate is the
/// slope of `mass` against `time`.
pub const OUTLETS_HEADER: &str = "step,time,outlet,count,mass";

fn write_outlet_rows<D: Dim>(w: &mut impl Write, sim: &Simulation<D>) -> std::io::Result<()> {
    for (k, (n, m)) in sim.discharged().into_iter().enumerate() {
        writeln!(w, "{},{:e},{k},{n},{m:e}", sim.step_count(), sim.time())?;
    }
    Ok(())
}

fn write_wall_rows<D: Dim>(w: &mut impl Write, sim: &Simulation<D>) -> std::io::Result<()> {
    use crate::math::Vector;
    let loads = sim.wall_loads();
    let p = &sim.particles;
    // each frozen wall's centroid
    let centroid = |g: u32| {
        let (mut sum, mut n) = (D::Vector::ZERO, 0.0);
        for (i, &k) in p.wall.iter().enumerate() {
            if k == g {
                sum += p.pos[i];
                n += 1.0;
            }
        }
        sum * (1.0 / n)
    };
    let centroids: Vec<(u32, D::Vector)> =
        loads.1.iter().map(|(g, _)| (*g, centroid(*g))).collect();
    let bodies: Vec<_> = sim
        .body_loads()
        .into_iter()
        .map(|(b, l)| (b, l, sim.params().bodies[b as usize].axis_at(sim.time())))
        .collect();
    let at = (sim.step_count(), sim.time());
    wall_rows(w, at, &sim.params().walls, &loads, &centroids, &bodies)
}

/// Writes one diagnostics row of `walls.csv` at `(step, time)`: the
/// analytic walls' `loads` (a mesh's facets in one row), the walls of
/// frozen particles with their `centroids`, and the rigid `bodies` with
/// their loads and axis points.
pub(crate) fn wall_rows<V: crate::math::Vector>(
    w: &mut impl Write,
    (step, time): (u64, f64),
    walls: &[crate::wall::Wall<V>],
    (planes, groups): &crate::sim::WallLoads<V>,
    centroids: &[(u32, V)],
    bodies: &[(u32, crate::sim::WallLoad<V>, V)],
) -> std::io::Result<()> {
    use crate::math::Angular;
    let centroid = |g: u32| centroids.iter().find(|c| c.0 == g).map_or(V::ZERO, |c| c.1);
    // a mesh's facets in one row, at its first facet's number
    type Row<'a, V> = (u32, &'a str, crate::sim::WallLoad<V>, V);
    let mut meshes: Vec<Row<'_, V>> = Vec::new();
    for (k, l) in planes.iter().enumerate() {
        let kind = match walls[k].shape {
            crate::wall::Shape::Flat => "plane",
            crate::wall::Shape::Cylinder { .. } => "cylinder",
            crate::wall::Shape::Disc { .. } => "disc",
            crate::wall::Shape::Facet { .. } => "mesh",
        };
        let m = walls[k].mesh();
        if m.is_some() && k > 0 && walls[k - 1].mesh() == m {
            let row = meshes.last_mut().expect("the mesh's first facet");
            row.2.force += l.force;
            row.2.torque += l.torque;
            row.2.contacts += l.contacts;
            continue;
        }
        meshes.push((k as u32, kind, *l, walls[k].point));
    }
    let rows = meshes
        .iter()
        .map(|(k, kind, l, x)| (*k, *kind, l, *x))
        .chain(
            groups
                .iter()
                .map(|(g, l)| (*g, "particles", l, centroid(*g))),
        )
        .chain(bodies.iter().map(|(b, l, x)| (*b, "body", l, *x)));
    for (k, kind, l, x) in rows {
        let f = l.force.to_array3();
        let t = l.torque.to_array3();
        let x = x.to_array3();
        writeln!(
            w,
            "{step},{time:e},{k},{kind},{:e},{:e},{:e},{:e},{:e},{:e},{},{:e},{:e},{:e}",
            f[0], f[1], f[2], t[0], t[1], t[2], l.contacts, x[0], x[1], x[2]
        )?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A write to a full disk (`/dev/full` answers every write with
    /// ENOSPC) is refused with the file's name and what to do.
    #[test]
    fn a_full_disk_names_the_file_and_says_what_to_do() {
        let Ok(f) = File::options().write(true).open("/dev/full") else {
            use std::io::Write as _;
            let _ = writeln!(std::io::stderr(), "SKIPPED (run): no /dev/full here");
            return;
        };
        let e = DiagnosticsWriter::new(BufWriter::new(f))
            .and_then(|mut w| w.write(&Sample::default()))
            .map_err(at(Path::new("OUT/diagnostics.csv")))
            .unwrap_err();
        let msg = RunError::from(e).to_string();
        assert!(msg.starts_with("output: OUT/diagnostics.csv: "), "{msg}");
        assert!(
            msg.contains("disk holding the output folder is full"),
            "{msg}"
        );
        assert!(msg.contains("--out"), "{msg}");
        // and an atomic write leaves no temporary behind
        let dir = std::env::temp_dir().join(format!("areia-full-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ok = write_atomic(&dir.join("x.csv"), b"1\n");
        assert!(ok.is_ok());
        let bad = write_atomic(&dir.join("missing/x.csv"), b"1\n").unwrap_err();
        assert!(bad.to_string().contains("missing/x.csv"), "{bad}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
