//! A [`Setup`] run to its end on a decomposed system ([`Rank`]): the run
//! loop of [`crate::run::run_with`] with its outputs written by rank 0
//! from what the ranks gather (`mpirun -np N areia run`).
//!
//! Rank 0 writes `diagnostics.csv` (the sums of [`Rank::sample`]),
//! `walls.csv` ([`Rank::wall_loads`]), `outlets.csv`, `escapes.csv`, the
//! state files (`particles_*.vtp` and `particles.pvd`, `state_*.csv`, the
//! LAMMPS dump) of the gathered particles in id order, the frames and the
//! video, and the plots, with the names and columns of an undivided run.
//! Every decision to stop (a failed step, a failed write, settling, a stop
//! criterion, a signal) is taken by all ranks together, so no rank waits
//! in a collective that the others left.
//!
//! Checkpoints hold the whole system's state gathered on rank 0
//! ([`Rank::gather_state`]); a run resumes from one on any number of
//! ranks ([`Rank::resume`]) and goes on as the uninterrupted run would,
//! bit for bit.
//!
//! `stress.csv` from the subdomains' exact slab sums
//! ([`Rank::slab_stress`]), the undivided run's bits; the contacts' VTK
//! files and the coarse-grained fields from the gathered particles and
//! contacts ([`Rank::gather_contacts`]), in id order.
//!
//! User-defined body forces ([`Setup::add_body_force`]) act in every
//! subdomain ([`Rank::add_body_force`]).
//!
//! Not yet: what [`Rank::with_balance`] refuses (the brute-force
//! search); a scenario asking for it is refused with a message.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::{Comm, Rank};
use crate::math::Dim;
use crate::output::{
    DiagnosticsWriter, DumpWriter, Frame, at, contacts_vtp, particles_vtp, pvd_bytes,
    read_diagnostics, snapshot_csv, walls_vtp, write_atomic, write_escapes,
};
use crate::render;
use crate::run::{
    OUTLETS_HEADER, Pictures, RunError, RunTally, Summary, WALLS_HEADER, keep_rows_up_to, wall_rows,
};
use crate::scenario::Setup;
use crate::sim::{Sample, SimState};

/// Runs `setup` for its number of steps (from `resume`, a cut state and
/// its tally, if given) cut into subdomains (`counts` per axis, or
/// [`super::Grid::choose`]'s for the communicator's size), one per rank
/// of `comm`, writing into `out` as [`crate::run::run_with`] does,
/// checkpoints included. Collective: every rank calls it with the same
/// setup. Returns the summary on rank 0 and `None` on the others.
pub fn run_decomposed<D: Dim, C: Comm>(
    setup: Setup<D>,
    comm: C,
    counts: Option<[usize; 3]>,
    resume: Option<(SimState<D>, RunTally)>,
    out: Option<&Path>,
    stop: Option<&AtomicBool>,
    mut progress: impl FnMut(&Sample, u64),
) -> Result<Option<Summary>, RunError> {
    let files = setup.files.clone();
    let (steps, output_every) = (setup.steps, setup.output_every);
    let (settle, stop_when) = (setup.settle, setup.stop_when.clone());
    let params = setup.params.clone();
    // what a checkpoint holds besides the state
    let shell = setup.shell();
    let resumed = resume.is_some();
    let body_forces = setup.body_forces;
    let (mut rank, tally) = match resume {
        None => (
            Rank::new(comm, setup.params, setup.particles, counts)?,
            None,
        ),
        Some((state, tally)) => (
            Rank::resume(comm, setup.params, state, counts)?,
            Some(tally),
        ),
    };
    for f in body_forces {
        rank.add_body_force(Box::new(f));
    }
    let start_step = rank.sim.step_count();
    let root = rank.comm.rank() == 0;
    // rank 0 writes; the others only take part in the gathers
    let out = out.filter(|_| root);
    // a failed write on rank 0 stops every rank
    let failed = |rank: &Rank<D, C>, r: std::io::Result<()>| -> Result<(), RunError> {
        let bad = rank.comm.any(r.is_err());
        match r {
            Err(e) => Err(RunError::Io(e)),
            Ok(()) if bad => Err(RunError::Io(std::io::Error::other(
                "rank 0 could not write the output",
            ))),
            Ok(()) => Ok(()),
        }
    };
    let mut files_out = FilesOut::<D>::new(out, &files, &params);
    let r = files_out.start(start_step, tally.as_ref());
    failed(&rank, r)?;
    let has_walls = !params.walls.is_empty()
        || !params.bodies.is_empty()
        || rank
            .sim
            .particles
            .wall
            .iter()
            .any(|&w| w != crate::particles::NO_WALL);
    let has_walls = rank.comm.any(has_walls);
    let mut pictures = Pictures::new(out, &files, resumed, start_step);
    let mut peak_kinetic = 0.0f64;
    let (mut max_overlap, mut max_overlap_rel) = (0.0f64, 0.0f64);
    let mut settled_since: Option<f64> = None;
    // one diagnostics row (and its walls and outlets rows) on rank 0
    let row = |rank: &mut Rank<D, C>, files_out: &mut FilesOut<D>| {
        let s = rank.sample();
        let walls = if has_walls { rank.wall_loads() } else { None };
        let outlets = if params.outlets.is_empty() {
            None
        } else {
            rank.discharged()
        };
        let stress = files
            .stress
            .and_then(|(axis, bins)| rank.slab_stress(axis, bins));
        let r = match &s {
            Some(s) => files_out.row(s, walls.as_ref(), outlets.as_deref(), stress.as_deref()),
            None => Ok(()),
        };
        (s, outlets, r)
    };
    let mut total_start = None;
    let mut last = Sample::default();
    match &tally {
        None => {
            let (first, _, r) = row(&mut rank, &mut files_out);
            failed(&rank, r)?;
            let r = files_out.state(&rank, &mut pictures);
            failed(&rank, r)?;
            if let Some(s) = first {
                peak_kinetic = s.energies.kinetic;
                max_overlap = s.max_overlap;
                max_overlap_rel = s.max_overlap_rel;
                total_start = Some(s.energies.total());
                last = s;
            }
        }
        Some(t) => {
            peak_kinetic = t.peak_kinetic;
            max_overlap = t.max_overlap;
            max_overlap_rel = t.max_overlap_rel;
            settled_since = t.settled_since;
            total_start = Some(t.total_start);
            // the row of the checkpoint's step, as the ranks hold it now
            // (read, not reset: the next row covers the interval since)
            if let Some(s) = rank.peek_sample() {
                last = s;
            }
        }
    }
    let mobile_start = last.particles;
    let all = {
        let (own, _) = rank.size();
        let got = rank.to_root(super::encode(&own));
        got.map(|g| g.iter().map(|b| super::decode::<usize>(b)).sum::<usize>())
    };
    let (mut error, mut settled, mut stopped, mut interrupted) = (None, None, None, None);
    let mut mobile_steps: u64 = 0;
    let t0 = Instant::now();
    for k in start_step + 1..=steps {
        mobile_steps += last.particles as u64;
        let res = rank.step();
        let mut finish = false;
        if res.is_err() || k % output_every == 0 || k == steps {
            let (s, outlets, r) = row(&mut rank, &mut files_out);
            failed(&rank, r)?;
            if let Some(s) = s {
                peak_kinetic = peak_kinetic.max(s.energies.kinetic);
                max_overlap = max_overlap.max(s.max_overlap);
                max_overlap_rel = max_overlap_rel.max(s.max_overlap_rel);
                progress(&s, steps);
                if let (Some((level, hold)), true) = (settle, res.is_ok()) {
                    if s.energies.kinetic + s.energies.rotational < level {
                        let since = *settled_since.get_or_insert(s.time);
                        if s.time - since >= hold {
                            settled = Some((s.time, level, hold));
                        }
                    } else {
                        settled_since = None;
                    }
                }
                if let (Some(w), true) = (&stop_when, res.is_ok())
                    && let Some(x) = met(w, &s, outlets.as_deref())
                {
                    stopped = Some((s.time, x));
                }
                last = s;
            }
            finish = rank.comm.any(settled.is_some() || stopped.is_some());
        }
        if let Err(e) = res {
            error = Some(e);
            break;
        }
        let r = files_out.state(&rank, &mut pictures);
        failed(&rank, r)?;
        let signalled = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let signalled = rank.comm.any(signalled);
        let due = files.checkpoint_every.is_some_and(|c| k % c == 0);
        if signalled || due {
            let state = rank.gather_state();
            let r = match (state, out) {
                (Some(state), Some(dir)) => {
                    let mut c = crate::checkpoint::Checkpoint::new(&shell, state);
                    c.files.style.range = pictures.color_range;
                    c.tally = RunTally {
                        dump_bytes: files_out.dump.as_ref().map_or(0, DumpWriter::len),
                        total_start: total_start.unwrap_or_default(),
                        peak_kinetic,
                        max_overlap,
                        max_overlap_rel,
                        settled_since,
                    };
                    c.save(&crate::run::checkpoint_path(dir))
                }
                _ => Ok(()),
            };
            failed(&rank, r)?;
        }
        if signalled {
            interrupted = out.map(crate::run::checkpoint_path);
            break;
        }
        if finish {
            break;
        }
    }
    let wall_time = t0.elapsed().as_secs_f64();
    let escapes = rank.gather_escapes();
    let discharged = if params.outlets.is_empty() {
        None
    } else {
        rank.discharged()
    };
    let end = rank.sample();
    let traffic = rank.gather_traffic();
    let r = files_out.finish(escapes.as_deref());
    let r = r.and_then(|()| pictures.finish());
    let mut notes = match r {
        Ok(n) => n,
        Err(e) => return Err(RunError::Io(e)),
    };
    let (Some(end), Some(escapes), Some(all)) = (end, escapes, all) else {
        return Ok(None);
    };
    if let Some(dir) = out {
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
    if let Some(t) = traffic.filter(|t| t.len() > 1) {
        let steps = t[0].steps.max(1) as f64;
        let bytes = t.iter().map(|x| x.bytes as f64).sum::<f64>() / (t.len() as f64 * steps);
        let secs = t.iter().map(|x| x.seconds).fold(0.0, f64::max);
        notes.push(format!(
            "communication: {bytes:.0} bytes sent per step per process (mean), {secs:.3} s of {wall_time:.3} s in collectives (the slowest rank)"
        ));
    }
    let grid = rank.grid().counts().to_vec();
    notes.push(format!(
        "{} subdomains {:?}: the undivided run's particles bit for bit (Simulation::new_by_id)",
        rank.comm.size(),
        grid
    ));
    if rank.comm.size() > 1 {
        let b = rank.balance();
        notes.push(format!(
            "load balance: {} rebalance(s) of the planes between subdomains (threshold {}); largest share of the particles / mean at the last list build {:.3}",
            b.rebalances, b.threshold, b.imbalance
        ));
    }
    Ok(Some(Summary {
        steps: end.step,
        steps_taken: end.step - start_step,
        wall_time,
        particles: mobile_start,
        frozen: all - mobile_start,
        particle_steps_per_second: mobile_steps as f64 / wall_time.max(1e-9),
        total_start: total_start.unwrap_or_default(),
        total_end: end.energies.total(),
        peak_kinetic,
        wall_work: end.energies.wall_work,
        max_overlap,
        max_overlap_rel,
        escaped: escapes.len(),
        inserted: (!params.inserters.is_empty()).then(|| rank.sim.inserted().iter().sum()),
        mobile_end: end.particles,
        coordination: None,
        discharged: discharged.map(|d| d.iter().fold((0, 0.0), |(n, m), &(a, b)| (n + a, m + b))),
        list_builds: rank.sim.list_builds(),
        settled,
        stopped,
        error,
        interrupted,
        last,
        stop_when,
        notes,
    }))
}

/// The quantity of a stop criterion in row `s` (the discharge from the
/// gathered outlets), if the criterion is met there.
fn met(w: &crate::run::StopWhen, s: &Sample, outlets: Option<&[(u64, f64)]>) -> Option<f64> {
    let d = outlets.unwrap_or_default();
    let x = match w.quantity.as_str() {
        "discharged_mass" => d.iter().map(|o| o.1).sum(),
        "discharged_count" => d.iter().map(|o| o.0 as f64).sum(),
        name => crate::output::sample_column(s, name)?,
    };
    let hit = if w.above { x >= w.value } else { x <= w.value };
    hit.then_some(x)
}

/// The files rank 0 writes (nothing on the other ranks: `out` is `None`).
struct FilesOut<'a, D: Dim> {
    out: Option<&'a Path>,
    files: &'a crate::output::FileOutputs,
    params: &'a crate::sim::SimParams<D>,
    diag: Option<DiagnosticsWriter<BufWriter<File>>>,
    walls_csv: Option<BufWriter<File>>,
    outlets_csv: Option<BufWriter<File>>,
    stress_csv: Option<BufWriter<File>>,
    pvd: Vec<(f64, String)>,
    contacts_pvd: Vec<(f64, String)>,
    fields_pvd: Vec<(f64, String)>,
    dump: Option<DumpWriter>,
}

impl<'a, D: Dim> FilesOut<'a, D> {
    fn new(
        out: Option<&'a Path>,
        files: &'a crate::output::FileOutputs,
        params: &'a crate::sim::SimParams<D>,
    ) -> Self {
        Self {
            out,
            files,
            params,
            diag: None,
            walls_csv: None,
            outlets_csv: None,
            stress_csv: None,
            pvd: Vec::new(),
            contacts_pvd: Vec::new(),
            fields_pvd: Vec::new(),
            dump: None,
        }
    }

    /// Creates the files of the run, or (resumed at `start` with `tally`)
    /// keeps their rows up to the checkpoint's step and appends to them.
    fn start(&mut self, start: u64, tally: Option<&RunTally>) -> std::io::Result<()> {
        let Some(dir) = self.out else {
            return Ok(());
        };
        std::fs::create_dir_all(dir)?;
        let info = render::RenderInfo::of(self.params, &self.files.style, self.files.fps);
        let text = toml::to_string(&info).map_err(std::io::Error::other)?;
        write_atomic(&dir.join("render.toml"), text.as_bytes())?;
        write_atomic(
            &dir.join("diagnostics_units.csv"),
            crate::output::diagnostics_units().as_bytes(),
        )?;
        let open = |name: &str, header: &str| -> std::io::Result<BufWriter<File>> {
            let path = dir.join(name);
            if tally.is_some() {
                keep_rows_up_to(&path, start, header)?;
                Ok(BufWriter::new(File::options().append(true).open(&path)?))
            } else {
                let mut f = BufWriter::new(File::create(&path)?);
                writeln!(f, "{header}")?;
                Ok(f)
            }
        };
        let diag = dir.join("diagnostics.csv");
        self.diag = Some(if tally.is_some() {
            keep_rows_up_to(&diag, start, crate::output::DIAGNOSTICS_HEADER)?;
            DiagnosticsWriter::append(BufWriter::new(File::options().append(true).open(&diag)?))
        } else {
            DiagnosticsWriter::new(BufWriter::new(File::create(&diag)?))?
        });
        if !self.params.outlets.is_empty() {
            self.outlets_csv = Some(open("outlets.csv", OUTLETS_HEADER)?);
        }
        if self.files.stress.is_some() {
            self.stress_csv = Some(open("stress.csv", crate::run::STRESS_HEADER)?);
        }
        if tally.is_some() && dir.join("walls.csv").exists() {
            self.walls_csv = Some(open("walls.csv", WALLS_HEADER)?);
        }
        if let Some(every) = self.files.every {
            if self.files.vtk {
                let walls: Vec<_> = self.params.walls.iter().map(|w| w.at_start()).collect();
                let bytes = walls_vtp(&walls, self.params.box_min, self.params.box_max);
                write_atomic(&dir.join("walls.vtp"), &bytes)?;
            }
            // a resumed run starts with the datasets its first part wrote
            let dt = self.params.dt;
            let written = |name: &str, ext: &str| -> Vec<(f64, String)> {
                (0..=start)
                    .filter(|s| tally.is_some() && s % every == 0)
                    .map(|s| (s as f64 * dt, format!("{name}_{s:08}.{ext}")))
                    .collect()
            };
            if self.files.vtk {
                self.pvd = written("particles", "vtp");
            }
            if self.files.contacts {
                self.contacts_pvd = written("contacts", "vtp");
            }
            if self.files.fields.is_some() {
                self.fields_pvd = written("fields", "vti");
            }
            if let Some(gz) = self.files.dump {
                let name = if gz {
                    "dump.lammpstrj.gz"
                } else {
                    "dump.lammpstrj"
                };
                self.dump = Some(match tally {
                    Some(t) => DumpWriter::resume(&dir.join(name), gz, t.dump_bytes)?,
                    None => DumpWriter::create(&dir.join(name), gz)?,
                });
            }
        }
        Ok(())
    }

    /// Writes a diagnostics row and its walls', outlets' and slabs' rows.
    fn row(
        &mut self,
        s: &Sample,
        walls: Option<&super::GatheredLoads<D::Vector>>,
        outlets: Option<&[(u64, f64)]>,
        stress: Option<&[crate::measure::SlabStress]>,
    ) -> std::io::Result<()> {
        let Some(dir) = self.out else {
            return Ok(());
        };
        if let Some(d) = self.diag.as_mut() {
            d.write(s).map_err(at(Path::new("diagnostics.csv")))?;
        }
        if let Some((loads, centroids, bodies)) = walls {
            if self.walls_csv.is_none() {
                let mut f = BufWriter::new(File::create(dir.join("walls.csv"))?);
                writeln!(f, "{WALLS_HEADER}")?;
                self.walls_csv = Some(f);
            }
            let w = self.walls_csv.as_mut().expect("created above");
            wall_rows(
                w,
                (s.step, s.time),
                &self.params.walls,
                loads,
                centroids,
                bodies,
            )
            .map_err(at(Path::new("walls.csv")))?;
        }
        if let (Some(w), Some(o)) = (self.outlets_csv.as_mut(), outlets) {
            for (k, (n, m)) in o.iter().enumerate() {
                writeln!(w, "{},{:e},{k},{n},{m:e}", s.step, s.time)
                    .map_err(at(Path::new("outlets.csv")))?;
            }
        }
        if let (Some(w), Some(slabs)) = (self.stress_csv.as_mut(), stress) {
            crate::run::stress_rows(w, (s.step, s.time), slabs)
                .map_err(at(Path::new("stress.csv")))?;
        }
        Ok(())
    }

    /// The state files and the frame of the current step, when due, from
    /// the gathered particles (collective when due).
    fn state<C: Comm>(
        &mut self,
        rank: &Rank<D, C>,
        pictures: &mut Pictures<'_>,
    ) -> std::io::Result<()> {
        let s = rank.sim.step_count();
        let time = rank.sim.time();
        let files_due = self.files.every.is_some_and(|e| s % e == 0) && self.files.any_format();
        let frame_due = self.files.frames_every.is_some_and(|e| s % e == 0);
        if !files_due && !frame_due {
            return Ok(());
        }
        let p = rank.gather_particles();
        let contacts = (files_due && (self.files.contacts || self.files.fields.is_some()))
            .then(|| rank.gather_contacts(p.as_ref()))
            .flatten();
        let Some(p) = p else {
            return Ok(());
        };
        let Some(dir) = self.out else {
            return Ok(());
        };
        if frame_due {
            pictures.draw(&p, self.params, time, s)?;
        }
        if !files_due {
            return Ok(());
        }
        let frame = Frame {
            step: s,
            time,
            particles: &p,
            box_min: self.params.box_min,
            box_max: self.params.box_max,
        };
        if self.files.vtk {
            let name = format!("particles_{s:08}.vtp");
            write_atomic(&dir.join(&name), &particles_vtp(&frame))?;
            self.pvd.push((time, name));
            write_atomic(&dir.join("particles.pvd"), &pvd_bytes(&self.pvd))?;
        }
        let contacts = contacts.unwrap_or_default();
        if self.files.contacts {
            let name = format!("contacts_{s:08}.vtp");
            write_atomic(&dir.join(&name), &contacts_vtp(&contacts, &p))?;
            self.contacts_pvd.push((time, name));
            write_atomic(&dir.join("contacts.pvd"), &pvd_bytes(&self.contacts_pvd))?;
        }
        if let Some(spec) = &self.files.fields
            && let Some(f) = crate::cg::fields_of(self.params, &p, &contacts, spec)
        {
            let name = format!("fields_{s:08}.vti");
            write_atomic(&dir.join(&name), &crate::output::fields_vti(&f))?;
            self.fields_pvd.push((time, name));
            write_atomic(&dir.join("fields.pvd"), &pvd_bytes(&self.fields_pvd))?;
        }
        if let Some(d) = self.dump.as_mut() {
            d.write(&frame).map_err(at(Path::new("dump.lammpstrj")))?;
        }
        if self.files.csv {
            let name = format!("state_{s:08}.csv");
            write_atomic(&dir.join(name), &snapshot_csv(&p))?;
        }
        Ok(())
    }

    /// Closes the files and writes `escapes.csv`.
    fn finish(&mut self, escapes: Option<&[crate::sim::Escape<D::Vector>]>) -> std::io::Result<()> {
        let (Some(dir), Some(e)) = (self.out, escapes) else {
            return Ok(());
        };
        if let Some(d) = self.dump.take() {
            d.finish()?;
        }
        for w in [
            self.walls_csv.as_mut(),
            self.outlets_csv.as_mut(),
            self.stress_csv.as_mut(),
        ]
        .into_iter()
        .flatten()
        {
            w.flush()?;
        }
        self.diag = None;
        write_escapes(BufWriter::new(File::create(dir.join("escapes.csv"))?), e)
    }
}
