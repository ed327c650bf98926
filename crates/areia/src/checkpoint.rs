//! Checkpoints: the complete state of a run, so that a resumed run is
//! bit-identical to an uninterrupted one.
//!
//! File layout: the magic `AREIACKP`, the format version (u32 LE), the
//! dimension (u8), the payload length (u64 LE), an FNV-1a 64 hash of the
//! payload (u64 LE), then the payload: MessagePack (rmp-serde, named
//! fields) of a [`Checkpoint`]. Files are written atomically
//! ([`crate::output::write_atomic`]). Loading checks every header field, so
//! a truncated, corrupted or foreign file, or one of another format
//! version, is refused with a clear error.

use std::path::Path;

use crate::math::{D2, D3, Dim};
use crate::output::FileOutputs;
use crate::scenario::Setup;
use crate::sim::{SimParams, SimState};

/// The checkpoint format this build reads and writes.
pub const FORMAT_VERSION: u32 = 3;
const MAGIC: &[u8; 8] = b"AREIACKP";
/// Bytes before the payload: magic, version, dimension, length, hash (the
/// hash is the last 8 of them).
pub const HEADER: usize = 8 + 4 + 1 + 8 + 8;

/// Everything needed to continue a run.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Checkpoint<D: Dim> {
    /// areia version that wrote it.
    pub areia_version: String,
    /// Simulation parameters.
    pub params: SimParams<D>,
    /// Total steps of the run.
    pub steps: u64,
    /// Diagnostics interval (steps).
    pub output_every: u64,
    /// State files and checkpoint interval.
    pub files: FileOutputs,
    /// The run's settling criterion ([`Setup::settle`]).
    #[serde(default)]
    pub settle: Option<(f64, f64)>,
    /// The run's stopping criterion ([`Setup::stop_when`]).
    #[serde(default)]
    pub stop_when: Option<crate::run::StopWhen>,
    /// The run's totals so far.
    pub tally: crate::run::RunTally,
    /// The simulation's state.
    pub state: SimState<D>,
}

/// A checkpoint in whichever dimension it holds.
pub enum AnyCheckpoint {
    /// 2D.
    D2(Box<Checkpoint<D2>>),
    /// 3D.
    D3(Box<Checkpoint<D3>>),
}

/// Why a checkpoint cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// I/O.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a checkpoint, truncated, corrupt, or another version.
    #[error("{path}: {why}")]
    Invalid {
        /// File.
        path: String,
        /// What is wrong.
        why: String,
    },
}

/// The payload's checksum as the header holds it: FNV-1a, 64 bits.
pub fn fnv1a(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in data {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl<D: Dim> Checkpoint<D> {
    /// The checkpoint of `setup`'s run after the simulation reached `state`.
    pub fn new(setup: &Setup<D>, state: SimState<D>) -> Self {
        Self {
            areia_version: env!("CARGO_PKG_VERSION").to_string(),
            params: setup.params.clone(),
            steps: setup.steps,
            output_every: setup.output_every,
            files: setup.files.clone(),
            settle: setup.settle,
            stop_when: setup.stop_when.clone(),
            tally: crate::run::RunTally::default(),
            state,
        }
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload = rmp_serde::to_vec_named(self).expect("a checkpoint serializes");
        let mut out = Vec::with_capacity(HEADER + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.push(D::DIM as u8);
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&fnv1a(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        out
    }

    /// Writes it atomically to `path`.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        crate::output::write_atomic(path, &self.to_bytes())
    }
}

/// Reads a checkpoint file, checking magic, version, length and hash.
pub fn load(path: &Path) -> Result<AnyCheckpoint, CheckpointError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: name.clone(),
        source,
    })?;
    from_bytes(&bytes, &name)
}

/// Parses checkpoint bytes (`name` is used in messages).
pub fn from_bytes(bytes: &[u8], name: &str) -> Result<AnyCheckpoint, CheckpointError> {
    let bad = |why: String| CheckpointError::Invalid {
        path: name.to_string(),
        why,
    };
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return Err(bad("not an areia checkpoint (no AREIACKP header)".into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(bad(format!(
            "checkpoint format version {version}; this areia ({}) reads version {FORMAT_VERSION}",
            env!("CARGO_PKG_VERSION")
        )));
    }
    let dim = bytes[12];
    let len = u64::from_le_bytes(bytes[13..21].try_into().expect("8 bytes")) as usize;
    let hash = u64::from_le_bytes(bytes[21..29].try_into().expect("8 bytes"));
    let payload = &bytes[HEADER..];
    if payload.len() != len {
        return Err(bad(format!(
            "truncated or padded: the header announces {len} bytes of state, the file holds {}",
            payload.len()
        )));
    }
    if fnv1a(payload) != hash {
        return Err(bad("corrupt: the state does not match its checksum".into()));
    }
    let decode = |e: rmp_serde::decode::Error| bad(format!("cannot decode the state: {e}"));
    match dim {
        2 => {
            let c: Checkpoint<D2> = rmp_serde::from_slice(payload).map_err(decode)?;
            c.validate()
                .map_err(|w| bad(format!("cannot be continued: {w}")))?;
            Ok(AnyCheckpoint::D2(Box::new(c)))
        }
        3 => {
            let c: Checkpoint<D3> = rmp_serde::from_slice(payload).map_err(decode)?;
            c.validate()
                .map_err(|w| bad(format!("cannot be continued: {w}")))?;
            Ok(AnyCheckpoint::D3(Box::new(c)))
        }
        d => Err(bad(format!("dimension {d} in the header"))),
    }
}

impl<D: Dim> Checkpoint<D> {
    /// Why this checkpoint cannot be continued, or `Ok`: a checkpoint is
    /// input (its checksum guards against accidents, not against a file
    /// crafted with a valid one), so every count, interval and step is
    /// checked as the scenario reader checks them, and the state against
    /// the parameters ([`crate::sim::Simulation::check_resumable`]).
    pub fn validate(&self) -> Result<(), String> {
        let max = crate::scenario::MAX_STEPS;
        if !(1..=max).contains(&self.steps) {
            return Err(format!("{} steps (1..={max})", self.steps));
        }
        if self.state.step() > self.steps {
            return Err(format!(
                "the state is at step {}, beyond the run's {} steps",
                self.state.step(),
                self.steps
            ));
        }
        if self.output_every == 0 {
            return Err("a diagnostics interval of 0 steps".into());
        }
        let f = &self.files;
        for (name, v) in [
            ("state-file", f.every),
            ("frame", f.frames_every),
            ("checkpoint", f.checkpoint_every),
        ] {
            if v == Some(0) {
                return Err(format!("a {name} interval of 0 steps"));
            }
        }
        if !(1..=1000).contains(&f.fps) {
            return Err(format!("video at {} frames per second", f.fps));
        }
        if !(100..=8000).contains(&f.style.width) {
            return Err(format!("frames {} px wide", f.style.width));
        }
        let view = f.style.view;
        let len = view.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(len.is_normal() && len.is_finite()) {
            return Err(format!("view direction {view:?}"));
        }
        if self.state.particles().is_empty() {
            return Err("no particles".into());
        }
        crate::sim::Simulation::check_resumable(&self.params, &self.state)
            .map_err(|e| e.to_string())
    }
}

impl<D: Dim> Checkpoint<D> {
    /// The setup (without particles: they are in the state) and the state,
    /// to continue the run with [`crate::run::run_resumed`].
    pub fn into_parts(self) -> (Setup<D>, SimState<D>, crate::run::RunTally) {
        let setup = Setup {
            params: self.params,
            particles: crate::particles::Particles::new(),
            steps: self.steps,
            output_every: self.output_every,
            files: self.files,
            warnings: Vec::new(),
            memory: Default::default(),
            settle: self.settle,
            stop_when: self.stop_when,
            body_forces: Vec::new(),
        };
        (setup, self.state, self.tally)
    }
}
