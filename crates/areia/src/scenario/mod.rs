//! Scenario files (TOML): parsing, validation and construction of a
//! [`Simulation`]. Every field is documented in `docs/scenario.md`.
//!
//! The core never imports this module. Errors carry the file, line, column
//! and the dotted field name ([`ScenarioError`]); warnings (valid but
//! doubtful choices) are returned with the setup.

use std::ops::Range;
use std::path::{Path, PathBuf};

use crate::body::Fields;
use crate::integrate::Integrator;
use crate::math::{D2, D3, Dim, Vector};
use crate::particles::Particles;
use crate::sim::{SearchKind, SimParams, Simulation};

/// An invalid scenario: where and why.
///
/// Displays as `file:line:col: field `name`: message`, or `file: message`
/// for a file that cannot be read (`line` 0).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}", self.render())]
pub struct ScenarioError {
    /// The scenario file (as given).
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub col: usize,
    /// Dotted field name, e.g. `contact.particle.k_r`.
    pub field: String,
    /// What is wrong, and what would be right.
    pub message: String,
}

impl ScenarioError {
    fn render(&self) -> String {
        if self.line == 0 {
            format!("{}: {}", self.file, self.message)
        } else {
            format!(
                "{}:{}:{}: field `{}`: {}",
                self.file, self.line, self.col, self.field, self.message
            )
        }
    }
}

/// Most steps one run may take (a day at 10⁷ steps per second is 10¹²):
/// beyond, the step counter and `time = step · dt` lose their meaning.
pub const MAX_STEPS: u64 = 1_000_000_000_000;

/// Largest scenario file read (bytes): a larger one (or an endless one
/// such as `/dev/zero`) is refused before it fills the memory. Reading
/// TOML takes about [`TOML_BYTES_PER_BYTE`] times the file's size (every
/// value is kept with its position for the messages), so 4 MiB, about
/// 10⁵ particles listed inline, peaks near 260 MB; larger particle sets
/// belong in a CSV file (`source = "csv"`, read line by line).
pub const MAX_SCENARIO_BYTES: u64 = 4 << 20;

/// Memory the scenario reader takes per byte of TOML (measured: a 7.2 MB
/// list of 2·10⁵ particles peaked at 459 MB).
pub const TOML_BYTES_PER_BYTE: u64 = 64;

/// Reads a text input file of at most `limit` bytes: the system's reason
/// when it cannot be read, or the line and column of the first byte that
/// is not UTF-8.
pub(crate) fn read_text(path: &Path, limit: u64) -> Result<String, ScenarioError> {
    use std::io::Read;
    let name = path.display().to_string();
    let fail = |line: usize, col: usize, message: String| ScenarioError {
        file: name.clone(),
        line,
        col,
        field: "-".into(),
        message,
    };
    let f = std::fs::File::open(path).map_err(|e| fail(0, 0, format!("cannot read: {e}")))?;
    let mut bytes = Vec::new();
    f.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| fail(0, 0, format!("cannot read: {e}")))?;
    if bytes.len() as u64 > limit {
        return Err(fail(
            0,
            0,
            format!("larger than {limit} bytes: not read (is it the right file?)"),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let head = &e.as_bytes()[..at];
        let line = 1 + head.iter().filter(|&&b| b == b'\n').count();
        let start = head.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
        // the column in characters of the valid text before the byte
        let col = 1 + std::str::from_utf8(&head[start..]).map_or(0, |t| t.chars().count());
        fail(
            line,
            col,
            format!(
                "not UTF-8 text: byte 0x{:02x} at offset {at} (save the file as UTF-8)",
                e.as_bytes()[at]
            ),
        )
    })
}

mod insert;
mod laws;
mod output;
pub mod overrides;
mod raw;

mod sources;
mod walls;

use raw::*;
use sources::{check_initial_overlaps, source};

// ---------------------------------------------------------------- results

/// A validated scenario ready to run, in `D` dimensions.
pub struct Setup<D: Dim> {
    /// Simulation parameters.
    pub params: SimParams<D>,
    /// Initial particles (sources, then wall particles).
    pub particles: Particles<D>,
    /// Number of steps to run.
    pub steps: u64,
    /// Write a diagnostics row every this many steps.
    pub output_every: u64,
    /// Particle-state files and checkpoints.
    pub files: crate::output::FileOutputs,
    /// Valid but doubtful choices (printed by the CLI).
    pub warnings: Vec<String>,
    /// The memory the run is expected to need.
    pub memory: MemoryEstimate,
    /// Stop early once the kinetic energy (translation and rotation, J)
    /// has stayed below the first number at every diagnostics row for the
    /// second (s): `[time] settle_kinetic`, `settle_time`.
    pub settle: Option<(f64, f64)>,
    /// Stop once a measured quantity reaches a value: `[time] stop_when`
    /// ([`crate::run::StopWhen`]).
    pub stop_when: Option<crate::run::StopWhen>,
    /// User-defined body forces ([`Setup::add_body_force`]), given to every
    /// simulation the setup builds (checkpoints cannot hold them: a resumed
    /// run has only the scenario's fields).
    pub body_forces: Vec<std::sync::Arc<dyn crate::body::BodyForce<D>>>,
}

impl<D: Dim> Setup<D> {
    /// Builds the simulation (the setup keeps its copy of the particles).
    pub fn simulation(&self) -> Result<Simulation<D>, crate::sim::SetupError> {
        let mut sim = Simulation::new(self.params.clone(), self.particles.clone())?;
        for f in &self.body_forces {
            sim.add_body_force(Box::new(f.clone()));
        }
        Ok(sim)
    }

    /// The setup without its particles and body forces: what a checkpoint
    /// holds besides the state.
    pub fn shell(&self) -> Setup<D> {
        Setup {
            params: self.params.clone(),
            particles: crate::particles::Particles::new(),
            steps: self.steps,
            output_every: self.output_every,
            files: self.files.clone(),
            warnings: Vec::new(),
            memory: Default::default(),
            settle: self.settle,
            stop_when: self.stop_when.clone(),
            body_forces: Vec::new(),
        }
    }

    /// Builds the simulation, moving the particles into it (no copy).
    pub fn into_simulation(self) -> Result<Simulation<D>, crate::sim::SetupError> {
        let mut sim = Simulation::new(self.params, self.particles)?;
        for f in self.body_forces {
            sim.add_body_force(Box::new(f));
        }
        Ok(sim)
    }

    /// Adds a user-defined body force to the simulations this setup builds,
    /// so that [`crate::run::run`] writes every output of a custom model.
    pub fn add_body_force(&mut self, f: impl crate::body::BodyForce<D> + 'static) {
        self.body_forces.push(std::sync::Arc::new(f));
    }
}

const GIB: f64 = (1u64 << 30) as f64;

/// What a run is expected to hold in memory, in bytes, estimated before it
/// allocates (`areia check` prints it; a scenario over the machine's memory
/// is refused).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MemoryEstimate {
    /// Particle arrays and the simulation's own per-particle arrays
    /// (`BYTES_PER_PARTICLE` each).
    pub particles: f64,
    /// Listed pairs: their expected number ([`MemoryEstimate::pair_count`])
    /// times `BYTES_PER_PAIR`.
    pub pairs: f64,
    /// Expected number of listed pairs: each particle lists the others whose
    /// centres lie within the list cutoff 2 R_max + skin, at the particles'
    /// mean number density over the region they occupy.
    pub pair_count: f64,
    /// The cell grid's per-cell arrays.
    pub cells: f64,
}

impl MemoryEstimate {
    /// Bytes in all.
    pub fn total(&self) -> f64 {
        self.particles + self.pairs + self.cells
    }
}

/// Bytes per particle: the particle table and the simulation's own arrays
/// (236 B measured at 10⁶ discs, docs/performance.md), with room for 3D.
const BYTES_PER_PARTICLE: f64 = 320.0;
/// Bytes per listed pair: the pair (8), its image code (1), the sorted
/// list's and the contact store's share, rounded up.
const BYTES_PER_PAIR: f64 = 48.0;

fn estimate_memory<D: Dim>(p: &Particles<D>, cutoff: f64, search: &SearchKind) -> MemoryEstimate {
    let n = p.len() as f64;
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for x in &p.pos {
        for k in 0..D::DIM {
            lo[k] = lo[k].min(x.get(k));
            hi[k] = hi[k].max(x.get(k));
        }
    }
    // the occupied region, each side at least one cutoff
    let mut region = 1.0;
    for k in 0..D::DIM {
        region *= (hi[k] - lo[k]).max(cutoff);
    }
    let ball = if D::DIM == 2 {
        std::f64::consts::PI * cutoff * cutoff
    } else {
        4.0 / 3.0 * std::f64::consts::PI * cutoff.powi(3)
    };
    let per_particle = (n * ball / region).min((n - 1.0).max(0.0));
    let pair_count = n * per_particle / 2.0;
    let cells = match search {
        SearchKind::CellGrid { .. } => 16.0 * n,
        _ => 0.0,
    };
    MemoryEstimate {
        particles: n * BYTES_PER_PARTICLE,
        pairs: pair_count * BYTES_PER_PAIR,
        pair_count,
        cells,
    }
}

/// The memory this process may use, in bytes: the smallest of the machine's
/// memory (`/proc/meminfo`) and the cgroup's limit (v2 `memory.max`, v1
/// `memory.limit_in_bytes`); `None` where none can be read.
pub fn memory_limit() -> Option<u64> {
    let mut limit: Option<u64> = None;
    let mut take = |v: u64| limit = Some(limit.map_or(v, |l| l.min(v)));
    if let Ok(s) = std::fs::read_to_string("/proc/meminfo") {
        if let Some(kb) = s
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        {
            take(kb.saturating_mul(1024));
        }
    }
    for f in [
        "/sys/fs/cgroup/memory.max",
        "/sys/fs/cgroup/memory/memory.limit_in_bytes",
    ] {
        if let Some(v) = std::fs::read_to_string(f)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
        {
            take(v);
        }
    }
    limit
}

/// A scenario in whichever dimension it declares.
pub enum AnyScenario {
    /// `dimension = 2`.
    D2(Setup<D2>),
    /// `dimension = 3`.
    D3(Setup<D3>),
}

/// Reads and validates a scenario file. Relative paths inside it (CSV
/// particle files) are resolved against the file's folder.
pub fn load_file(path: &Path) -> Result<AnyScenario, ScenarioError> {
    load_file_with(path, &[]).map(|(s, _)| s)
}

/// Reads a scenario file, applies command-line overrides
/// ([`overrides::apply`]) and validates the result; returns it with the
/// text that was validated (what a run folder keeps as `scenario.toml`).
/// With overrides, messages name the file as `FILE (with --set)`: the
/// lines are the file's, a replaced value sits where it was written.
pub fn load_file_with(
    path: &Path,
    sets: &[overrides::Override],
) -> Result<(AnyScenario, String), ScenarioError> {
    let name = path.display().to_string();
    let too_big = |len: u64, why: String| ScenarioError {
        file: name.clone(),
        line: 0,
        col: 0,
        field: "-".into(),
        message: format!(
            "{:.1} MB of TOML: {why}; put large particle sets in a CSV file (source = \"csv\", file = \"...\"), which is read line by line",
            len as f64 / 1e6
        ),
    };
    if let Ok(m) = std::fs::metadata(path)
        && m.is_file()
    {
        let len = m.len();
        if len > MAX_SCENARIO_BYTES {
            return Err(too_big(
                len,
                format!(
                    "scenario files are read up to {} MiB (reading TOML takes about {TOML_BYTES_PER_BYTE} times its size)",
                    MAX_SCENARIO_BYTES >> 20
                ),
            ));
        }
        if let Some(limit) = memory_limit()
            && len.saturating_mul(TOML_BYTES_PER_BYTE) > limit
        {
            return Err(too_big(
                len,
                format!(
                    "reading it takes about {:.1} GB, more than the {:.1} GB this machine allows",
                    (len * TOML_BYTES_PER_BYTE) as f64 / 1e9,
                    limit as f64 / 1e9
                ),
            ));
        }
    }
    let text = read_text(path, MAX_SCENARIO_BYTES)?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    if sets.is_empty() {
        return Ok((load_str(&text, &name, &base)?, text));
    }
    let text = overrides::apply(&text, sets).map_err(|message| ScenarioError {
        file: name.clone(),
        line: 0,
        col: 0,
        field: "--set".into(),
        message,
    })?;
    Ok((
        load_str(&text, &format!("{name} (with --set)"), &base)?,
        text,
    ))
}

/// Validates scenario text; `name` is used in messages, `base` resolves
/// relative file paths.
pub fn load_str(text: &str, name: &str, base: &Path) -> Result<AnyScenario, ScenarioError> {
    let cx = Cx {
        file: name,
        text,
        base: base.to_path_buf(),
    };
    let raw: Raw = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;
    match *raw.dimension.get_ref() {
        2 => Ok(AnyScenario::D2(build::<D2>(&cx, &raw)?)),
        3 => Ok(AnyScenario::D3(build::<D3>(&cx, &raw)?)),
        d => Err(cx.err(
            raw.dimension.span(),
            "dimension",
            format!("must be 2 or 3, got {d}"),
        )),
    }
}

// ---------------------------------------------------------------- context

struct Cx<'a> {
    file: &'a str,
    text: &'a str,
    base: PathBuf,
}

type R<T> = Result<T, ScenarioError>;

/// Every key a scenario file may hold, in any table (`raw.rs`; a unit test
/// keeps the two in step): the names a misspelt or misplaced key is
/// compared with.
const KEYS: &[&str] = &[
    "alpha",
    "amplitude",
    "angular_velocity",
    "axis",
    "axis_point",
    "beta",
    "body_forces",
    "box",
    "cell_size",
    "charge",
    "checkpoint_every",
    "checkpoint_interval",
    "closed",
    "color_by",
    "color_range",
    "contact",
    "convention",
    "count",
    "counts",
    "damping_ratio",
    "density",
    "dimension",
    "dt",
    "duration",
    "electric_field",
    "every",
    "fields_kernel",
    "fields_spacing",
    "fields_width",
    "file",
    "files_every",
    "files_interval",
    "force",
    "formats",
    "fractions",
    "fractions_by",
    "frames",
    "frames_every",
    "frames_interval",
    "frequency",
    "friction",
    "frozen",
    "gain",
    "gamma_n",
    "gamma_roll",
    "gamma_t",
    "gamma_twist",
    "gravity",
    "history",
    "image_width",
    "inertia",
    "inner_radius",
    "insert",
    "inside",
    "integrator",
    "interval",
    "k_r",
    "k_roll",
    "k_t",
    "k_twist",
    "k_v",
    "kind",
    "lattice",
    "law",
    "lever",
    "mass",
    "mass_model",
    "mass_rate",
    "material",
    "materials",
    "max",
    "max_attempts",
    "max_speed",
    "method",
    "min",
    "name",
    "normal",
    "offset",
    "origin",
    "outlets",
    "output",
    "overlap_limit",
    "overlap_tolerance",
    "particle",
    "particles",
    "periodic",
    "point",
    "points",
    "poisson_ratio",
    "pos",
    "pressure",
    "radii",
    "radius",
    "radius_mean",
    "radius_median",
    "radius_range",
    "radius_sigma",
    "radius_std",
    "rate",
    "region_max",
    "region_min",
    "repulsive_only",
    "restitution",
    "restitution_speed",
    "rolling",
    "rolling_friction",
    "scale",
    "search",
    "seed",
    "settle_kinetic",
    "settle_time",
    "stop_when",
    "sides",
    "size_distribution",
    "skin",
    "slip",
    "source",
    "spacing",
    "steps",
    "stress_axis",
    "stress_bins",
    "tangential",
    "time",
    "twisting",
    "twisting_friction",
    "type",
    "vel",
    "velocity",
    "velocity_jitter",
    "video",
    "video_fps",
    "view",
    "wall",
    "walls",
    "youngs_modulus",
];

/// The known key nearest to `name` (at most two edits away, and not
/// `name` itself), from `candidates`.
fn nearest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, c)| *d <= 2 && *d < c.len().max(name.len()))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// The longest message or field name an error shows whole, in characters:
/// a message echoes what the file holds, which may be a megabyte string.
const MAX_SHOWN: usize = 800;

/// `s` whole when short, else its head and tail around a note of what was
/// left out.
fn bounded(s: String) -> String {
    let n = s.chars().count();
    if n <= MAX_SHOWN {
        return s;
    }
    let keep = MAX_SHOWN / 2;
    let head: String = s.chars().take(keep).collect();
    let tail: String = s.chars().skip(n - keep).collect();
    format!(
        "{head} [... {} characters left out ...] {tail}",
        n - 2 * keep
    )
}

impl Cx<'_> {
    fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
        (line, col)
    }

    fn err(&self, span: Range<usize>, field: &str, msg: impl Into<String>) -> ScenarioError {
        let (line, col) = self.line_col(span.start);
        ScenarioError {
            file: self.file.to_string(),
            line,
            col,
            field: bounded(field.to_string()),
            message: bounded(msg.into()),
        }
    }

    fn toml_error(&self, e: &toml::de::Error) -> ScenarioError {
        let span = e.span().unwrap_or(0..0);
        // the key at the error: the text before '=' on its line, or the
        // quoted name in serde's message
        let msg = e.message().trim().to_string();
        let serde_names_field = msg.starts_with("unknown field")
            || msg.starts_with("missing field")
            || msg.starts_with("duplicate field");
        let field = quoted(&msg)
            .filter(|_| serde_names_field)
            .unwrap_or_else(|| {
                let start = self.text[..span.start.min(self.text.len())]
                    .rfind('\n')
                    .map_or(0, |p| p + 1);
                let line = self.text[start..].lines().next().unwrap_or("");
                line.split('=')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .trim_matches(['[', ']'])
                    .to_string()
            });
        // a hint: the nearest of the names serde expected (an unknown
        // key), or the key's singular or plural (a value of the wrong
        // type: `count` for `counts`; a key that is right but holds the
        // wrong type, `dt = "small"`, gets none)
        let hint = if msg.starts_with("unknown field") {
            let expected = msg.split_once("expected").map_or("", |(_, e)| e);
            let names: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
            nearest(&field, names)
        } else if let Some(given) = msg.strip_prefix("invalid type: ") {
            other_number(&field, given)
        } else {
            None
        };
        let msg = match hint {
            Some(h) => format!("{msg}; did you mean `{h}`?"),
            None => match integral_float(&msg) {
                Some(n) => format!("{msg}; write it as an integer: {n}"),
                None => msg,
            },
        };
        // the field named from the file's root, as the other errors name
        // it: `particles[1].count`, `time.dt`
        let prefix = self.table_at(span.start, msg.starts_with("missing field"));
        let field = match (field.is_empty(), prefix.is_empty()) {
            (true, _) => "-".to_string(),
            (false, true) => field,
            (false, false) => format!("{prefix}.{field}"),
        };
        self.err(span, &field, msg)
    }

    /// The table that holds the key on the line at `offset`, named from
    /// the root with the index of each array of tables
    /// (`contact.particle`, `particles[2]`, empty at the root); for a
    /// table's own header line, the table that holds that table (an
    /// unknown table's name), or with `own` the table itself (a key it
    /// lacks).
    fn table_at(&self, offset: usize, own: bool) -> String {
        let text = &self.text[..offset.min(self.text.len())];
        let line_start = text.rfind('\n').map_or(0, |p| p + 1);
        let mut arrays: Vec<(String, usize)> = Vec::new();
        let mut current = String::new();
        let path = |name: &str, arrays: &[(String, usize)], upto: usize| {
            let parts: Vec<&str> = name
                .split('.')
                .map(|p| p.trim().trim_matches('"'))
                .collect();
            let mut out = String::new();
            for (k, part) in parts.iter().take(upto).enumerate() {
                if k > 0 {
                    out.push('.');
                }
                out.push_str(part);
                let key = parts[..=k].join(".");
                if let Some((_, n)) = arrays.iter().find(|(a, _)| *a == key) {
                    out.push_str(&format!("[{}]", n - 1));
                }
            }
            out
        };
        let header = |line: &str| -> Option<(bool, String)> {
            let l = line.trim_start();
            if let Some(rest) = l.strip_prefix("[[") {
                Some((true, rest.split("]]").next()?.trim().to_string()))
            } else if let Some(rest) = l.strip_prefix('[') {
                Some((false, rest.split(']').next()?.trim().to_string()))
            } else {
                None
            }
        };
        let here = self.text[line_start..].lines().next().unwrap_or("");
        let here_header = header(here);
        let upto = if own && here_header.is_some() {
            line_start + here.len()
        } else {
            line_start
        };
        for line in self.text[..upto].lines() {
            let Some((array, name)) = header(line) else {
                continue;
            };
            if array {
                let key = path(&name, &[], usize::MAX);
                match arrays.iter_mut().find(|(a, _)| *a == key) {
                    Some((_, n)) => *n += 1,
                    None => arrays.push((key, 1)),
                }
            }
            current = path(&name, &arrays, usize::MAX);
        }
        match here_header.filter(|_| !own) {
            Some((_, name)) => {
                let depth = name.split('.').count();
                path(&name, &arrays, depth - 1)
            }
            None => current,
        }
    }

    fn positive(&self, v: &S<f64>, field: &str) -> R<f64> {
        let x = *v.get_ref();
        if x > 0.0 && x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                field,
                format!("must be positive and finite, got {x}"),
            ))
        }
    }

    fn non_negative(&self, v: &S<f64>, field: &str) -> R<f64> {
        let x = *v.get_ref();
        if x >= 0.0 && x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(v.span(), field, format!("must be >= 0 and finite, got {x}")))
        }
    }

    fn vector<V: Vector>(&self, v: &S<Vec<f64>>, field: &str) -> R<V> {
        let s = v.get_ref();
        let out = V::from_slice(s).ok_or_else(|| {
            self.err(
                v.span(),
                field,
                format!(
                    "needs {} components in a {}D scenario, got {}",
                    V::DIM,
                    V::DIM,
                    s.len()
                ),
            )
        })?;
        if !out.is_finite() {
            return Err(self.err(v.span(), field, "components must be finite"));
        }
        Ok(out)
    }

    fn count(&self, v: &S<i64>, field: &str) -> R<usize> {
        let x = *v.get_ref();
        if x >= 1 {
            Ok(x as usize)
        } else {
            Err(self.err(v.span(), field, format!("must be at least 1, got {x}")))
        }
    }

    fn choice<'s>(&self, v: &'s S<String>, field: &str, allowed: &[&str]) -> R<&'s str> {
        let s = v.get_ref().as_str();
        if allowed.contains(&s) {
            Ok(s)
        } else {
            Err(self.err(
                v.span(),
                field,
                format!(
                    "unknown value \"{s}\", expected one of: {}",
                    allowed.join(", ")
                ),
            ))
        }
    }

    /// Error if the field is present (not meaningful for this kind).
    fn absent<T>(&self, v: &Option<S<T>>, field: &str, why: &str) -> R<()> {
        match v {
            Some(s) => Err(self.err(s.span(), field, format!("not allowed here: {why}"))),
            None => Ok(()),
        }
    }
}

/// The key that differs from `name` only in number, if the scenario has
/// one and it takes what was `given` (serde's "sequence", "integer `5`"):
/// a list under the singular (`count = [5, 4]` for `counts`), a number
/// under the plural. A key that is right but holds the wrong type
/// (`dt = "small"`, `radius = "big"`) gets none.
fn other_number(name: &str, given: &str) -> Option<&'static str> {
    let plural =
        |one: &str, many: &str| many == format!("{one}s") || (one, many) == ("radius", "radii");
    let list = given.starts_with("sequence");
    let number = given.starts_with("integer") || given.starts_with("floating point");
    KEYS.iter()
        .copied()
        .find(|&c| (list && plural(name, c)) || (number && plural(c, name)))
}

/// For serde's "invalid type: floating point `1000.0`, expected i64": the
/// integer the float stands for (`1e3` where a count is expected), so
/// that the message can say how to write it.
fn integral_float(msg: &str) -> Option<i64> {
    let rest = msg.strip_prefix("invalid type: floating point `")?;
    let (value, tail) = rest.split_once('`')?;
    if !(tail.contains("expected i64") || tail.contains("expected u64")) {
        return None;
    }
    let x: f64 = value.parse().ok()?;
    (x.fract() == 0.0 && x.abs() < 9.0e15).then_some(x as i64)
}

fn quoted(msg: &str) -> Option<String> {
    let a = msg.find('`')?;
    let b = msg[a + 1..].find('`')?;
    Some(msg[a + 1..a + 1 + b].to_string())
}

// ---------------------------------------------------------------- building

fn build<D: Dim>(cx: &Cx, raw: &Raw) -> R<Setup<D>> {
    let mut warnings = Vec::new();
    let box_min: D::Vector = cx.vector(&raw.box_.get_ref().min, "box.min")?;
    let box_max: D::Vector = cx.vector(&raw.box_.get_ref().max, "box.max")?;
    for k in 0..D::DIM {
        if box_max.get(k) <= box_min.get(k) {
            return Err(cx.err(
                raw.box_.get_ref().max.span(),
                "box.max",
                format!("must exceed box.min along every axis (axis {k})"),
            ));
        }
    }
    // the box's diagonal and volume must be numbers: the energies, the
    // cell grid and the fills all measure across it (a box of 1e300 m
    // made the body forces' work NaN and blamed gravity)
    let size = box_max - box_min;
    let volume: f64 = (0..D::DIM).map(|k| size.get(k)).product();
    if !(size.length().is_finite() && volume.is_finite()) {
        return Err(cx.err(
            raw.box_.get_ref().max.span(),
            "box.max",
            format!(
                "the box from box.min to box.max is too large for double precision (diagonal {:e} m, {} {volume:e}); give it sides well below 1e100 m",
                size.length(),
                if D::DIM == 2 { "area" } else { "volume" },
            ),
        ));
    }

    // time
    let t = raw.time.get_ref();
    let dt = cx.positive(&t.dt, "time.dt")?;
    let steps = match (&t.duration, &t.steps) {
        (Some(d), None) => {
            let dv = cx.positive(d, "time.duration")?;
            let n = (dv / dt).round();
            // in floating point first: a step count that saturates or
            // rounds to zero is refused, not run
            if n.is_nan() || n > MAX_STEPS as f64 {
                return Err(cx.err(
                    d.span(),
                    "time.duration",
                    format!(
                        "{dv:e} s at dt = {dt:e} s is {:.3e} steps, more than {MAX_STEPS:.0e}: a shorter duration or a larger dt",
                        dv / dt
                    ),
                ));
            }
            if n < 1.0 {
                return Err(cx.err(
                    d.span(),
                    "time.duration",
                    format!("{dv:e} s is shorter than one step of {dt:e} s"),
                ));
            }
            n as u64
        }
        (None, Some(s)) => {
            let n = cx.count(s, "time.steps")? as u64;
            if n > MAX_STEPS {
                return Err(cx.err(
                    s.span(),
                    "time.steps",
                    format!("{n} is more than {MAX_STEPS:.0e} steps"),
                ));
            }
            n
        }
        (Some(_), Some(s)) => {
            return Err(cx.err(
                s.span(),
                "time.steps",
                "give either time.duration or time.steps, not both",
            ));
        }
        (None, None) => {
            return Err(cx.err(
                raw.time.span(),
                "time",
                "needs time.duration (s) or time.steps",
            ));
        }
    };
    let integrator = match &t.integrator {
        None => Integrator::VelocityVerlet,
        Some(s) => match cx.choice(
            s,
            "time.integrator",
            &["velocity-verlet", "euler", "central-difference"],
        )? {
            "euler" => Integrator::Euler,
            "central-difference" => Integrator::CentralDifference,
            _ => Integrator::VelocityVerlet,
        },
    };

    // periodic axes
    let mut periodic = [false; 3];
    if let Some(p) = &raw.box_.get_ref().periodic {
        for name in p.get_ref() {
            let axis = match name.as_str() {
                "x" => 0,
                "y" => 1,
                "z" if D::DIM == 3 => 2,
                _ => {
                    return Err(cx.err(
                        p.span(),
                        "box.periodic",
                        format!(
                            "unknown axis \"{name}\", expected any of: x, y{}",
                            if D::DIM == 3 { ", z" } else { "" }
                        ),
                    ));
                }
            };
            if periodic[axis] {
                return Err(cx.err(
                    p.span(),
                    "box.periodic",
                    format!("axis \"{name}\" is listed twice"),
                ));
            }
            periodic[axis] = true;
        }
    }

    // body forces
    let mut fields = Fields {
        gravity: D::Vector::ZERO,
        electric: D::Vector::ZERO,
    };
    if let Some(b) = &raw.body_forces {
        if let Some(g) = &b.gravity {
            fields.gravity = cx.vector(g, "body_forces.gravity")?;
        }
        if let Some(e) = &b.electric_field {
            fields.electric = cx.vector(e, "body_forces.electric_field")?;
        }
    }

    // contact laws; a speed-dependent restitution is matched at the speed
    // a fall across the box gives (at least 0.1 m/s)
    let v_ref = (2.0 * fields.gravity.length() * (box_max - box_min).length())
        .sqrt()
        .max(0.1);
    let laws = laws::laws(cx, raw, v_ref)?;
    warnings.extend(laws.warnings.iter().cloned());
    if integrator == Integrator::CentralDifference
        && laws
            .table
            .laws()
            .iter()
            .any(|l| l.normal.is_damped() || l.tangential.is_active())
    {
        warnings.push(
            "the central-difference integrator is unstable with damping (its parasitic mode grows \
             like e^(gamma t)); use velocity-verlet"
                .into(),
        );
    }

    // particles
    // a box filled by its inserters may start empty
    if raw.particles.is_empty() && raw.insert.is_empty() {
        return Err(cx.err(
            0..0,
            "particles",
            "no particle source: add a [[particles]] table (or an [[insert]] table that pours them in)",
        ));
    }
    let mut particles = Particles::<D>::new();
    let mut source_ends = Vec::new();
    let mut bodies = Vec::new();
    for (k, src) in raw.particles.iter().enumerate() {
        let field = format!("particles[{k}]");
        let made = source::<D>(cx, src, &field, &laws)?;
        if made.is_empty() {
            return Err(cx.err(
                src.span(),
                &field,
                "this source gives no particles (an empty list or file); give it particles or remove it",
            ));
        }
        let mut made = made;
        if let Some(m) = sources::rigid_motion::<D>(cx, src, &field, &made)? {
            let b = bodies.len() as u32;
            for p in made.iter_mut().filter(|p| p.frozen) {
                p.body = b;
            }
            bodies.push(m);
        }
        for mut p in made {
            if laws.names.is_empty() {
                // without materials: grains 0, frozen particles the walls' 1
                p.material = u16::from(p.frozen);
            }
            particles.push(p);
        }
        source_ends.push(particles.len());
    }
    let n_source = particles.len();
    let source_of = |i: usize| source_ends.partition_point(|&e| e <= i);
    // every source particle inside the box
    for i in 0..n_source {
        let x = particles.pos[i];
        if (0..D::DIM).any(|k| x.get(k) < box_min.get(k) || x.get(k) > box_max.get(k)) {
            let k = source_of(i);
            return Err(cx.err(
                raw.particles[k].span(),
                &format!("particles[{k}]"),
                format!("particle at {:?} lies outside the box", x.to_array3()),
            ));
        }
    }

    // derived quantities, not only the fields as written: a density of
    // 1e308 gives an infinite mass, a speed of 1e200 an infinite energy
    for i in 0..n_source {
        let k = source_of(i);
        let bad = |what: String| {
            Err(cx.err(
                raw.particles[k].span(),
                &format!("particles[{k}]"),
                format!("particle {i} of the scenario: {what}"),
            ))
        };
        let m = particles.mass[i];
        if !(m > 0.0 && m.is_finite()) {
            return bad(format!(
                "its mass comes out as {m:e} kg (radius {:e} m): not a positive finite number; check density, mass and radius",
                particles.radius[i]
            ));
        }
        let inertia = particles.inertia[i];
        if !(inertia >= 0.0 && inertia.is_finite()) {
            return bad(format!(
                "its moment of inertia comes out as {inertia:e} kg m^2"
            ));
        }
        let v2 = particles.vel[i].length_squared();
        let w2: f64 = crate::math::Angular::to_array3(particles.omega[i])
            .iter()
            .map(|w| w * w)
            .sum();
        let e = 0.5 * m * v2 + 0.5 * inertia * w2;
        if !e.is_finite() {
            return bad(
                "its kinetic energy is not finite (velocity or angular velocity too large)"
                    .to_string(),
            );
        }
        if !particles.charge[i].is_finite() {
            return bad(format!("charge {} is not finite", particles.charge[i]));
        }
        // the work of the body forces across the box, and the speed it
        // gives, must be numbers: gravity of 1e308 overflows both
        let diag = (box_max - box_min).length();
        let work = m * fields.gravity.length() * diag
            + particles.charge[i].abs() * fields.electric.length() * diag;
        if !(work.is_finite() && (2.0 * work / m + v2).is_finite()) {
            let span = raw
                .body_forces
                .as_ref()
                .and_then(|b| b.gravity.as_ref().map(|g| g.span()))
                .unwrap_or_else(|| raw.particles[k].span());
            let field = if raw
                .body_forces
                .as_ref()
                .is_some_and(|b| b.gravity.is_some())
            {
                "body_forces.gravity"
            } else {
                "body_forces"
            };
            return Err(cx.err(
                span,
                field,
                format!(
                    "the body forces do {work:e} J of work on particle {i} across the box: not a finite energy; check gravity and electric_field"
                ),
            ));
        }
    }

    // walls
    let duration = dt * steps as f64;
    let walls = walls::walls::<D>(
        cx,
        raw,
        (box_min, box_max),
        &laws,
        periodic,
        duration,
        &mut particles,
        &mut warnings,
    )?;
    if particles.len() > sources::MAX_PARTICLES {
        return Err(cx.err(
            raw.walls.first().map_or(0..0, |w| w.span()),
            "walls",
            format!(
                "{} particles with the walls' is more than this build allows ({:.0e})",
                particles.len(),
                sources::MAX_PARTICLES as f64
            ),
        ));
    }

    // search
    let max_r = particles.max_radius();
    let mut skin = 0.2 * max_r;
    let search = match &raw.search {
        None => SearchKind::CellGrid { cell_size: None },
        Some(s) => {
            let s = s.get_ref();
            let method = match &s.method {
                None => "cell-grid",
                Some(m) => cx.choice(m, "search.method", &["cell-grid", "brute-force"])?,
            };
            if let Some(k) = &s.skin {
                skin = cx.non_negative(k, "search.skin")?;
            }
            let cell_size = match &s.cell_size {
                None => None,
                Some(c) => {
                    let v = cx.positive(c, "search.cell_size")?;
                    if method == "brute-force" {
                        return Err(cx.err(
                            c.span(),
                            "search.cell_size",
                            "only the cell grid has a cell size",
                        ));
                    }
                    if v < 2.0 * max_r + skin {
                        return Err(cx.err(
                            c.span(),
                            "search.cell_size",
                            format!(
                                "{v:e} m is smaller than 2 R_max + skin = {:e} m: contacts would be missed",
                                2.0 * max_r + skin
                            ),
                        ));
                    }
                    Some(v)
                }
            };
            if method == "brute-force" {
                SearchKind::BruteForce
            } else {
                SearchKind::CellGrid { cell_size }
            }
        }
    };
    if let SearchKind::CellGrid { cell_size } = search {
        let cell = cell_size.unwrap_or(2.0 * max_r + skin);
        let mut ncell = 1.0;
        for k in 0..D::DIM {
            ncell *= ((box_max.get(k) - box_min.get(k)) / cell).floor().max(1.0);
        }
        if ncell > (1u64 << 28) as f64 {
            return Err(cx.err(
                raw.box_.span(),
                "box",
                format!("the cell grid would need {ncell:.3e} cells (at most {} fit); shrink the box or set a larger search.cell_size", 1u64 << 28),
            ));
        }
    }

    // memory, before anything allocates pairs: a skin or a cell that lists
    // every pair would abort the process rather than fail
    let memory_estimate = estimate_memory::<D>(&particles, 2.0 * max_r + skin, &search);
    if let Some(limit) = memory_limit() {
        if memory_estimate.total() > limit as f64 {
            let e = &memory_estimate;
            let (span, field, change) = if e.pairs > e.particles {
                match &raw.search {
                    Some(s) if s.get_ref().skin.is_some() => (
                        s.get_ref().skin.as_ref().unwrap().span(),
                        "search.skin",
                        "lower search.skin",
                    ),
                    _ => (0..0, "particles", "lower the number of particles"),
                }
            } else {
                (0..0, "particles", "lower the number of particles")
            };
            return Err(cx.err(
                span,
                field,
                format!(
                    "the run would need about {:.1} GiB ({:.1} GiB for {} particles, {:.1} GiB for about {:.3e} listed pairs), more than the {:.1} GiB of this machine; {change}",
                    e.total() / GIB,
                    e.particles / GIB,
                    particles.len(),
                    e.pairs / GIB,
                    e.pair_count,
                    limit as f64 / GIB,
                ),
            ));
        }
    }

    // output
    let (output_every, overlap_limit, files) = output::output(cx, raw, dt, steps)?;

    // speed colours span 0 to the fastest a grain should get: its initial
    // speed or the free fall through the box along gravity
    let mut files = files;
    if files.style.range.is_none() && files.style.color_by == crate::render::ColorBy::Speed {
        let g = fields.gravity;
        let gl = g.length();
        let mut h = 0.0;
        if gl > 0.0 {
            for k in 0..D::DIM {
                h += (g.get(k) / gl).abs() * (box_max.get(k) - box_min.get(k));
            }
        }
        let v0 = (0..particles.len())
            .filter(|&i| !particles.frozen[i])
            .map(|i| particles.vel[i].length())
            .fold(0.0, f64::max);
        let v = v0.max((2.0 * gl * h).sqrt());
        if v > 0.0 && v.is_finite() {
            files.style.range = Some([0.0, v]);
        }
    }

    let inserters =
        insert::inserters::<D>(cx, raw, (box_min, box_max), &laws, particles.len(), dt)?;
    // the inserted particles need memory too: each with its share of a
    // dense packing's pairs (about ten within the cutoff)
    let poured: u64 = inserters.iter().map(|i| i.count).sum();
    if let Some(limit) = memory_limit()
        && poured > 0
    {
        let more = poured as f64 * (BYTES_PER_PARTICLE + 10.0 * BYTES_PER_PAIR);
        if memory_estimate.total() + more > limit as f64 {
            let k = inserters
                .iter()
                .enumerate()
                .max_by_key(|(_, i)| i.count)
                .map_or(0, |(k, _)| k);
            return Err(cx.err(
                {
                    let r = raw.insert[k].get_ref();
                    r.count.as_ref().map_or_else(
                        || r.mass.as_ref().map_or(raw.insert[k].span(), |m| m.span()),
                        |c| c.span(),
                    )
                },
                &format!("insert[{k}].count"),
                format!(
                    "pouring {poured} particles would need about {:.1} GiB, more than the {:.1} GiB of this machine; lower count",
                    (memory_estimate.total() + more) / GIB,
                    limit as f64 / GIB
                ),
            ));
        }
    }
    let mut params = SimParams::new(box_min, box_max, dt, laws.table.laws()[0]);
    params.laws = laws.table;
    params.periodic = periodic;
    params.integrator = integrator;
    params.fields = fields;
    params.walls = walls;
    params.bodies = bodies;
    params.outlets = walls::outlets::<D>(cx, raw, (box_min, box_max))?;
    params.inserters = inserters;
    params.search = search;
    params.skin = skin;
    params.overlap_limit = overlap_limit;

    let mut tolerances = Vec::new();
    for (k, src) in raw.particles.iter().enumerate() {
        tolerances.push(match &src.get_ref().overlap_tolerance {
            Some(t) => cx.non_negative(t, &format!("particles[{k}].overlap_tolerance"))?,
            None => 1e-9,
        });
    }
    let tolerance = |i: usize| {
        if i < n_source {
            tolerances[source_of(i)]
        } else {
            1e-9
        }
    };
    check_initial_overlaps(
        cx,
        raw,
        &params,
        &particles,
        &|i| {
            if i < n_source {
                let k = source_of(i);
                (format!("particles[{k}]"), raw.particles[k].span())
            } else {
                (
                    "walls".to_string(),
                    raw.walls.first().map_or(0..0, |w| w.span()),
                )
            }
        },
        &tolerance,
    )?;

    // time step against the contact time
    let tc = crate::sim::estimate_contact_time(&params, &particles);
    if !tc.is_finite() && particles.frozen.iter().any(|f| !f) {
        // every law overdamped, or one whose numbers overflow: the
        // undamped contact of the lightest particle must have a duration
        let (mut m_min, mut r_min) = (f64::INFINITY, f64::INFINITY);
        for i in 0..particles.len() {
            if !particles.frozen[i] {
                m_min = m_min.min(particles.mass[i]);
                r_min = r_min.min(particles.radius[i]);
            }
        }
        for law in params.laws.laws() {
            let undamped = crate::contact::NormalLaw {
                damping: crate::contact::Damping::None,
                ..law.normal
            };
            let c = undamped.collision(m_min / 2.0, r_min / 2.0, 1.0);
            if !(c.duration.is_finite() && c.duration > 0.0) {
                return Err(cx.err(
                    raw.contact.span(),
                    "contact",
                    format!(
                        "the contact law gives no finite contact time for the lightest particles (m = {m_min:e} kg, R = {r_min:e} m): its constants overflow or vanish in double precision ({:?})",
                        law.normal.stiffness
                    ),
                ));
            }
        }
    }
    if tc.is_finite() {
        if dt > tc / 3.0 {
            return Err(cx.err(
                t.dt.span(),
                "time.dt",
                format!(
                    "{dt:e} s is far above the contact time t_c = {tc:.3e} s (fewer than 3 steps per \
                     contact); use dt <= t_c/50 = {:.3e} s",
                    tc / 50.0
                ),
            ));
        }
        // the restitution the laws were given, delivered at this step?
        let (mut m_min, mut r_min, mut vmax) = (f64::INFINITY, f64::INFINITY, 0.0_f64);
        for i in 0..particles.len() {
            if !particles.frozen[i] {
                m_min = m_min.min(particles.mass[i]);
                r_min = r_min.min(particles.radius[i]);
                vmax = vmax.max(particles.vel[i].length());
            }
        }
        let v = vmax
            .max((2.0 * params.fields.gravity.length() * (box_max - box_min).length()).sqrt())
            .max(1e-3);
        let mut worst: Option<(f64, f64)> = None;
        let mut seen: Vec<crate::contact::NormalLaw> = Vec::new();
        for law in params.laws.laws() {
            if seen.contains(&law.normal) || !law.normal.is_damped() {
                continue;
            }
            seen.push(law.normal);
            for (m, r) in [(m_min / 2.0, r_min / 2.0), (m_min, r_min)] {
                if let Some(rec) = law.normal.recommended_dt(m, r, v, 0.01)
                    && dt > rec.dt
                    && worst.is_none_or(|(d, _)| rec.dt < d)
                {
                    worst = Some((rec.dt, rec.restitution));
                }
            }
        }
        if let Some((d, e)) = worst {
            warnings.push(format!(
                "time.dt = {dt:e} s misses the restitution {e:.3} by more than 1 % at some contact-onset phase (velocity Verlet, dashpot at the half-step velocity); dt <= {d:.3e} s delivers it"
            ));
        }
        if dt > tc / 50.0 {
            warnings.push(format!(
                "time.dt = {dt:e} s resolves the shortest contact (t_c = {tc:.3e} s) in only {:.0} steps; \
                 t_c/50 = {:.3e} s is recommended",
                tc / dt,
                tc / 50.0
            ));
        }
    }

    // settling: stop once the kinetic energy stays below a level
    let tt = raw.time.get_ref();
    let settle = match (&tt.settle_kinetic, &tt.settle_time) {
        (Some(k), t) => Some((
            cx.positive(k, "time.settle_kinetic")?,
            match t {
                Some(t) => cx.non_negative(t, "time.settle_time")?,
                None => 0.0,
            },
        )),
        (None, Some(t)) => {
            return Err(cx.err(
                t.span(),
                "time.settle_kinetic",
                "settle_time needs settle_kinetic (J): the level the kinetic energy must stay below",
            ));
        }
        (None, None) => None,
    };
    let stop_when = match &tt.stop_when {
        Some(w) => Some(stop_when(cx, w)?),
        None => None,
    };

    Ok(Setup {
        params,
        particles,
        steps,
        output_every,
        files,
        warnings,
        memory: memory_estimate,
        settle,
        stop_when,
        body_forces: Vec::new(),
    })
}

/// `[time] stop_when = "<quantity> >= <value>"` (or `<=`): the quantity a
/// `diagnostics.csv` column or one of [`crate::run::STOP_EXTRA`].
fn stop_when(cx: &Cx, w: &S<String>) -> R<crate::run::StopWhen> {
    let field = "time.stop_when";
    let text = w.get_ref().trim();
    let (name, op, rest) = match (text.find(">="), text.find("<=")) {
        (Some(k), None) => (&text[..k], true, &text[k + 2..]),
        (None, Some(k)) => (&text[..k], false, &text[k + 2..]),
        _ => {
            return Err(cx.err(
                w.span(),
                field,
                "write \"<quantity> >= <value>\" or \"<quantity> <= <value>\", e.g. \"discharged_mass >= 0.5\"",
            ));
        }
    };
    let name = name.trim();
    let known: Vec<&str> = crate::output::DIAGNOSTICS_HEADER
        .split(',')
        .chain(crate::run::STOP_EXTRA)
        .collect();
    if !known.contains(&name) {
        let near = known
            .iter()
            .map(|k| (strsim::jaro_winkler(k, name), *k))
            .fold((0.0, ""), |a, b| if b.0 > a.0 { b } else { a });
        let hint = if near.0 > 0.8 {
            format!(" (did you mean `{}`?)", near.1)
        } else {
            String::new()
        };
        return Err(cx.err(
            w.span(),
            field,
            format!(
                "unknown quantity `{name}`{hint}: one of {}",
                known.join(", ")
            ),
        ));
    }
    let value: f64 = match rest.trim().parse() {
        Ok(v) if f64::is_finite(v) => v,
        _ => {
            return Err(cx.err(
                w.span(),
                field,
                format!("`{}` is not a finite number", rest.trim()),
            ));
        }
    };
    Ok(crate::run::StopWhen {
        quantity: name.to_string(),
        above: op,
        value,
    })
}

#[cfg(test)]
mod key_tests {
    use super::KEYS;

    /// KEYS holds exactly the keys of `raw.rs` (its `pub name:` fields and
    /// their serde renames).
    #[test]
    fn keys_match_the_raw_tables() {
        let raw = include_str!("raw.rs");
        let mut found: Vec<String> = Vec::new();
        let mut rename: Option<String> = None;
        for line in raw.lines().map(str::trim) {
            if let Some(r) = line.strip_prefix("#[serde(rename = \"") {
                rename = r.split('"').next().map(String::from);
            } else if let Some(f) = line.strip_prefix("pub ") {
                if let Some((name, _)) = f.split_once(':') {
                    found.push(rename.take().unwrap_or_else(|| name.to_string()));
                }
            }
        }
        found.sort();
        found.dedup();
        let mut keys: Vec<String> = KEYS.iter().map(|k| k.to_string()).collect();
        keys.sort();
        assert_eq!(keys, found);
    }
}
