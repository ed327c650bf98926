//! Running a [`Setup`] to the end: the step loop with its outputs, timing
//! and summary. Used by the CLI and by the tests.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use crate::math::Dim;
use crate::output::{DiagnosticsWriter, write_escapes};
use crate::scenario::Setup;
use crate::sim::{Sample, Simulation, StepError};

/// What a run did.
#[derive(Clone, Debug)]
pub struct Summary {
    /// Steps taken.
    pub steps: u64,
    /// Wall-clock time of the step loop (s), excluding set-up.
    pub wall_time: f64,
    /// Mobile particles at the start.
    pub particles: usize,
    /// Frozen particles.
    pub frozen: usize,
    /// Mobile particle-steps per second of wall time.
    pub particle_steps_per_second: f64,
    /// `total` energy at the start and at the end (J).
    pub total_start: f64,
    /// `total` energy at the end (J).
    pub total_end: f64,
    /// Peak kinetic energy over the samples (J).
    pub peak_kinetic: f64,
    /// Largest overlap over every step (m).
    pub max_overlap: f64,
    /// Largest relative overlap over every step.
    pub max_overlap_rel: f64,
    /// Particles removed.
    pub escaped: usize,
    /// Verlet-list builds.
    pub list_builds: u64,
    /// The error that stopped the run early, if any.
    pub error: Option<StepError>,
    /// The last diagnostics row.
    pub last: Sample,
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
            format!("wall time          {:.3} s", self.wall_time),
            format!("particle-steps/s   {:.4e}", self.particle_steps_per_second),
            format!(
                "energy drift       {:.4e} J ({:.3e} of the peak kinetic energy {:.4e} J)",
                self.total_end - self.total_start,
                self.relative_drift(),
                self.peak_kinetic
            ),
            format!(
                "max overlap        {:.4e} m ({:.3} % of the smaller radius)",
                self.max_overlap,
                100.0 * self.max_overlap_rel
            ),
            format!("escaped            {}", self.escaped),
            format!("pair-list builds   {}", self.list_builds),
        ];
        if let Some(e) = &self.error {
            v.push(format!("STOPPED EARLY      {e}"));
        }
        v
    }
}

/// Errors of a run that are not the physics' fault.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulation could not be built.
    #[error(transparent)]
    Setup(#[from] crate::sim::SetupError),
    /// Output could not be written.
    #[error("output: {0}")]
    Io(#[from] std::io::Error),
}

/// Runs `setup` for its number of steps, writing `diagnostics.csv` (and
/// `escapes.csv`) into `out` when given. `progress(step, total)` is called
/// at every diagnostics row. A blow-up stops the run; the files written so
/// far stay complete and the error is in [`Summary::error`]. The setup's
/// particles move into the simulation (no copy is kept).
pub fn run<D: Dim>(
    setup: Setup<D>,
    out: Option<&Path>,
    mut progress: impl FnMut(&Sample, u64),
) -> Result<Summary, RunError> {
    let (steps, output_every) = (setup.steps, setup.output_every);
    let mut sim: Simulation<D> = setup.into_simulation()?;
    let mut diag = match out {
        Some(dir) => {
            std::fs::create_dir_all(dir)?;
            Some(DiagnosticsWriter::new(BufWriter::new(File::create(
                dir.join("diagnostics.csv"),
            )?))?)
        }
        None => None,
    };
    let first = sim.sample();
    if let Some(d) = diag.as_mut() {
        d.write(&first)?;
    }
    let particles = sim.particles.mobile_count();
    let frozen = sim.particles.len() - particles;
    let mut peak_kinetic = first.energies.kinetic;
    let mut max_overlap = first.max_overlap;
    let mut max_rel = first.max_overlap_rel;
    let mut mobile_steps: u64 = 0;
    let mut error = None;
    let t0 = Instant::now();
    let mut last = first;
    for k in 1..=steps {
        let n = sim.particles.mobile_count() as u64;
        let res = sim.step();
        mobile_steps += n;
        if res.is_err() || k % output_every == 0 || k == steps {
            let s = sim.sample();
            peak_kinetic = peak_kinetic.max(s.energies.kinetic);
            max_overlap = max_overlap.max(s.max_overlap);
            max_rel = max_rel.max(s.max_overlap_rel);
            if let Some(d) = diag.as_mut() {
                d.write(&s)?;
            }
            progress(&s, steps);
            last = s;
        }
        if let Err(e) = res {
            error = Some(e);
            break;
        }
    }
    let wall_time = t0.elapsed().as_secs_f64();
    if let Some(dir) = out {
        write_escapes(
            BufWriter::new(File::create(dir.join("escapes.csv"))?),
            sim.escapes(),
        )?;
    }
    Ok(Summary {
        steps: sim.step_count(),
        wall_time,
        particles,
        frozen,
        particle_steps_per_second: mobile_steps as f64 / wall_time.max(1e-9),
        total_start: first.energies.total(),
        total_end: last.energies.total(),
        peak_kinetic,
        max_overlap,
        max_overlap_rel: max_rel,
        escaped: sim.escapes().len(),
        list_builds: sim.list_builds(),
        error,
        last,
    })
}
