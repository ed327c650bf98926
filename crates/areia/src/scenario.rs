//! Scenario files (TOML): parsing, validation and construction of a
//! [`Simulation`]. Every field is documented in `docs/scenario.md`.
//!
//! The core never imports this module. Errors carry the file, line, column
//! and the dotted field name ([`ScenarioError`]); warnings (valid but
//! doubtful choices) are returned with the setup.

use std::ops::Range;
use std::path::{Path, PathBuf};

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{Rng, SeedableRng};
use serde::Deserialize;
use toml::Spanned;

use crate::body::Fields;
use crate::contact::{Damping, NormalLaw, Stiffness, damping_ratio_from_restitution};
use crate::integrate::Integrator;
use crate::math::{D2, D3, Dim, Vector};
use crate::neighbor::CellGrid;
use crate::particles::{ParticleInit, Particles};
use crate::sim::{SearchKind, SimParams, Simulation};
use crate::wall::{BoxSide, Plane, particle_wall};

/// An invalid scenario: where and why.
///
/// Displays as `file:line:col: field `name`: message`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{col}: field `{field}`: {message}")]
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

// ---------------------------------------------------------------- raw serde

type S<T> = Spanned<T>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    dimension: S<i64>,
    #[serde(rename = "box")]
    box_: S<RawBox>,
    time: S<RawTime>,
    search: Option<S<RawSearch>>,
    contact: S<RawContact>,
    body_forces: Option<RawBody>,
    #[serde(default)]
    walls: Vec<S<RawWall>>,
    #[serde(default)]
    particles: Vec<S<RawSource>>,
    output: Option<RawOutput>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    min: S<Vec<f64>>,
    max: S<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTime {
    dt: S<f64>,
    duration: Option<S<f64>>,
    steps: Option<S<i64>>,
    integrator: Option<S<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSearch {
    method: Option<S<String>>,
    cell_size: Option<S<f64>>,
    skin: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawContact {
    particle: S<RawLaw>,
    wall: Option<S<RawLaw>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLaw {
    law: S<String>,
    k_r: Option<S<f64>>,
    youngs_modulus: Option<S<f64>>,
    poisson_ratio: Option<S<f64>>,
    alpha: Option<S<f64>>,
    beta: Option<S<f64>>,
    k_v: Option<S<f64>>,
    gamma_n: Option<S<f64>>,
    restitution: Option<S<f64>>,
    damping_ratio: Option<S<f64>>,
    repulsive_only: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBody {
    gravity: Option<S<Vec<f64>>>,
    electric_field: Option<S<Vec<f64>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWall {
    kind: S<String>,
    sides: Option<S<Vec<String>>>,
    point: Option<S<Vec<f64>>>,
    normal: Option<S<Vec<f64>>>,
    count: Option<S<i64>>,
    spacing: Option<S<f64>>,
    radius: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSource {
    source: S<String>,
    // common
    radius: Option<S<f64>>,
    radius_range: Option<S<Vec<f64>>>,
    mass: Option<S<f64>>,
    density: Option<S<f64>>,
    mass_model: Option<S<String>>,
    velocity: Option<S<Vec<f64>>>,
    charge: Option<f64>,
    #[serde(rename = "type")]
    kind: Option<S<i64>>,
    frozen: Option<bool>,
    // list
    particles: Option<Vec<S<RawListParticle>>>,
    // csv
    file: Option<S<String>>,
    // lattice
    lattice: Option<S<String>>,
    origin: Option<S<Vec<f64>>>,
    counts: Option<S<Vec<i64>>>,
    spacing: Option<S<f64>>,
    // random
    region_min: Option<S<Vec<f64>>>,
    region_max: Option<S<Vec<f64>>>,
    count: Option<S<i64>>,
    seed: Option<u64>,
    max_attempts: Option<S<i64>>,
    overlap_tolerance: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawListParticle {
    pos: S<Vec<f64>>,
    vel: Option<S<Vec<f64>>>,
    radius: Option<S<f64>>,
    mass: Option<S<f64>>,
    charge: Option<f64>,
    #[serde(rename = "type")]
    kind: Option<S<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    interval: Option<S<f64>>,
    every: Option<S<i64>>,
    overlap_limit: Option<S<f64>>,
    formats: Option<S<Vec<String>>>,
    files_interval: Option<S<f64>>,
    files_every: Option<S<i64>>,
    checkpoint_interval: Option<S<f64>>,
    checkpoint_every: Option<S<i64>>,
    frames: Option<S<Vec<String>>>,
    frames_interval: Option<S<f64>>,
    frames_every: Option<S<i64>>,
    video: Option<S<String>>,
    video_fps: Option<S<i64>>,
    color_by: Option<S<String>>,
    image_width: Option<S<i64>>,
    view: Option<S<Vec<f64>>>,
}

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
}

impl<D: Dim> Setup<D> {
    /// Builds the simulation (the setup keeps its copy of the particles).
    pub fn simulation(&self) -> Result<Simulation<D>, crate::sim::SetupError> {
        Simulation::new(self.params.clone(), self.particles.clone())
    }

    /// Builds the simulation, moving the particles into it (no copy).
    pub fn into_simulation(self) -> Result<Simulation<D>, crate::sim::SetupError> {
        Simulation::new(self.params, self.particles)
    }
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
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: name.clone(),
        line: 0,
        col: 0,
        field: "-".into(),
        message: format!("cannot read the scenario: {e}"),
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    load_str(&text, &name, &base)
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
            field: field.to_string(),
            message: msg.into(),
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
        self.err(span, if field.is_empty() { "-" } else { &field }, msg)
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

    // time
    let t = raw.time.get_ref();
    let dt = cx.positive(&t.dt, "time.dt")?;
    let steps = match (&t.duration, &t.steps) {
        (Some(d), None) => {
            let d = cx.positive(d, "time.duration")?;
            (d / dt).round() as u64
        }
        (None, Some(s)) => cx.count(s, "time.steps")? as u64,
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

    // contact laws
    let c = raw.contact.get_ref();
    let particle_law = law(cx, &c.particle, "contact.particle", false)?;
    let wall_law = match &c.wall {
        Some(w) => law(cx, w, "contact.wall", true)?,
        None => law(cx, &c.particle, "contact.particle", true)?,
    };
    if integrator == Integrator::CentralDifference
        && (particle_law.is_damped() || wall_law.is_damped())
    {
        warnings.push(
            "the central-difference integrator is unstable with damping (its parasitic mode grows \
             like e^(gamma t)); use velocity-verlet"
                .into(),
        );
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

    // particles
    if raw.particles.is_empty() {
        return Err(cx.err(
            0..0,
            "particles",
            "no particle source: add a [[particles]] table",
        ));
    }
    let mut particles = Particles::<D>::new();
    let mut source_ends = Vec::new();
    for (k, src) in raw.particles.iter().enumerate() {
        let field = format!("particles[{k}]");
        for p in source::<D>(cx, src, &field)? {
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

    // walls
    let mut walls = Vec::new();
    for (k, w) in raw.walls.iter().enumerate() {
        let field = format!("walls[{k}]");
        let ww = w.get_ref();
        let sides = |cx: &Cx| -> R<Vec<BoxSide>> {
            match &ww.sides {
                None => Ok(BoxSide::all::<D>()),
                Some(s) => s
                    .get_ref()
                    .iter()
                    .map(|name| {
                        BoxSide::parse(name)
                            .filter(|b| b.axis < D::DIM)
                            .ok_or_else(|| {
                                cx.err(
                                    s.span(),
                                    &format!("{field}.sides"),
                                    format!(
                                        "unknown side \"{name}\" (x_min, x_max, y_min, y_max{})",
                                        if D::DIM == 3 { ", z_min, z_max" } else { "" }
                                    ),
                                )
                            })
                    })
                    .collect(),
            }
        };
        match cx.choice(
            &ww.kind,
            &format!("{field}.kind"),
            &["box", "plane", "particles"],
        )? {
            "box" => {
                cx.absent(
                    &ww.point,
                    &format!("{field}.point"),
                    "a box wall lies on the box sides",
                )?;
                cx.absent(
                    &ww.normal,
                    &format!("{field}.normal"),
                    "a box wall lies on the box sides",
                )?;
                cx.absent(
                    &ww.count,
                    &format!("{field}.count"),
                    "only particle walls have a count",
                )?;
                cx.absent(
                    &ww.spacing,
                    &format!("{field}.spacing"),
                    "only particle walls have a spacing",
                )?;
                cx.absent(
                    &ww.radius,
                    &format!("{field}.radius"),
                    "only particle walls have a radius",
                )?;
                for s in sides(cx)? {
                    walls.push(s.plane(box_min, box_max));
                }
            }
            "plane" => {
                cx.absent(
                    &ww.sides,
                    &format!("{field}.sides"),
                    "a plane is given by point and normal",
                )?;
                cx.absent(
                    &ww.count,
                    &format!("{field}.count"),
                    "only particle walls have a count",
                )?;
                cx.absent(
                    &ww.spacing,
                    &format!("{field}.spacing"),
                    "only particle walls have a spacing",
                )?;
                cx.absent(
                    &ww.radius,
                    &format!("{field}.radius"),
                    "only particle walls have a radius",
                )?;
                let (Some(p), Some(n)) = (&ww.point, &ww.normal) else {
                    return Err(cx.err(
                        w.span(),
                        &field,
                        "a plane wall needs `point` and `normal`",
                    ));
                };
                let point = cx.vector(p, &format!("{field}.point"))?;
                let normal = cx.vector(n, &format!("{field}.normal"))?;
                walls.push(Plane::new(point, normal).ok_or_else(|| {
                    cx.err(
                        n.span(),
                        &format!("{field}.normal"),
                        "must be a non-zero vector",
                    )
                })?);
            }
            _ => {
                cx.absent(
                    &ww.point,
                    &format!("{field}.point"),
                    "particle walls lie on the box sides",
                )?;
                cx.absent(
                    &ww.normal,
                    &format!("{field}.normal"),
                    "particle walls lie on the box sides",
                )?;
                let span = w.span();
                let extent = (0..D::DIM)
                    .map(|k| box_max.get(k) - box_min.get(k))
                    .fold(0.0, f64::max);
                let count = match (&ww.count, &ww.spacing) {
                    (Some(c), None) => cx.count(c, &format!("{field}.count"))?.max(2),
                    (None, Some(s)) => {
                        (extent / cx.positive(s, &format!("{field}.spacing"))?).round() as usize + 1
                    }
                    (Some(_), Some(s)) => {
                        return Err(cx.err(
                            s.span(),
                            &format!("{field}.spacing"),
                            "give count or spacing, not both",
                        ));
                    }
                    (None, None) => {
                        return Err(cx.err(
                            span,
                            &field,
                            "a particle wall needs `count` (per side) or `spacing` (m)",
                        ));
                    }
                };
                let spacing = extent / (count - 1) as f64;
                let radius = match &ww.radius {
                    Some(r) => cx.positive(r, &format!("{field}.radius"))?,
                    None => spacing / 2.0,
                };
                let total =
                    BoxSide::all::<D>().len() as f64 * (count as f64).powi(D::DIM as i32 - 1);
                if total > 5e7 {
                    return Err(cx.err(
                        span,
                        &field,
                        format!("would create {total:.0} wall particles; use fewer"),
                    ));
                }
                for s in sides(cx)? {
                    for p in particle_wall::<D>(box_min, box_max, s, count, radius, 0.0) {
                        particles.push(p);
                    }
                }
            }
        }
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
                                "{v} m is smaller than 2 R_max + skin = {} m: contacts would be missed",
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
                format!("the cell grid would need {ncell:.0} cells; shrink the box or set a larger search.cell_size"),
            ));
        }
    }

    // output
    let mut output_every = (steps / 100).max(1);
    let mut overlap_limit = 0.5;
    let mut files = crate::output::FileOutputs {
        fps: 25,
        ..Default::default()
    };
    if let Some(o) = &raw.output {
        match (&o.interval, &o.every) {
            (Some(i), None) => {
                output_every = ((cx.positive(i, "output.interval")? / dt).round() as u64).max(1)
            }
            (None, Some(e)) => output_every = cx.count(e, "output.every")? as u64,
            (Some(_), Some(e)) => {
                return Err(cx.err(
                    e.span(),
                    "output.every",
                    "give output.interval or output.every, not both",
                ));
            }
            (None, None) => {}
        }
        if let Some(l) = &o.overlap_limit {
            overlap_limit = cx.positive(l, "output.overlap_limit")?;
        }
        if let Some(f) = &o.formats {
            for name in f.get_ref() {
                match name.as_str() {
                    "vtk" => files.vtk = true,
                    "dump" => files.dump = Some(false),
                    "dump.gz" => files.dump = Some(true),
                    "csv" => files.csv = true,
                    other => {
                        return Err(cx.err(
                            f.span(),
                            "output.formats",
                            format!("unknown format \"{other}\", expected any of: vtk, dump, dump.gz, csv"),
                        ));
                    }
                }
            }
        }
        let every = |i: &Option<S<f64>>, e: &Option<S<i64>>, name: &str| -> R<Option<u64>> {
            match (i, e) {
                (Some(i), None) => Ok(Some(
                    ((cx.positive(i, &format!("output.{name}_interval"))? / dt).round() as u64)
                        .max(1),
                )),
                (None, Some(e)) => Ok(Some(cx.count(e, &format!("output.{name}_every"))? as u64)),
                (Some(_), Some(e)) => Err(cx.err(
                    e.span(),
                    &format!("output.{name}_every"),
                    format!("give output.{name}_interval or output.{name}_every, not both"),
                )),
                (None, None) => Ok(None),
            }
        };
        files.every = every(&o.files_interval, &o.files_every, "files")?;
        if let Some(f) = &o.frames {
            for name in f.get_ref() {
                if !["png", "svg", "ps"].contains(&name.as_str()) {
                    return Err(cx.err(
                        f.span(),
                        "output.frames",
                        format!("unknown frame format \"{name}\", expected any of: png, svg, ps"),
                    ));
                }
                files.frames.push(name.clone());
            }
        }
        if let Some(v) = &o.video {
            files.video = match cx.choice(v, "output.video", &["mp4", "gif", "none"])? {
                "mp4" => Some(false),
                "gif" => Some(true),
                _ => None,
            };
        }
        files.frames_every = every(&o.frames_interval, &o.frames_every, "frames")?;
        if files.any_picture() && files.frames_every.is_none() {
            files.frames_every = Some(output_every);
        }
        if let Some(r) = &o.video_fps {
            files.fps = cx.count(r, "output.video_fps")? as u32;
        }
        if let Some(c) = &o.color_by {
            let name = cx.choice(
                c,
                "output.color_by",
                &["speed", "force", "type", "id", "overlap"],
            )?;
            files.style.color_by = crate::render::ColorBy::parse(name).expect("listed");
        }
        if let Some(w) = &o.image_width {
            let v = cx.count(w, "output.image_width")?;
            if !(100..=8000).contains(&v) {
                return Err(cx.err(
                    w.span(),
                    "output.image_width",
                    format!("must lie in 100..=8000 px, got {v}"),
                ));
            }
            files.style.width = v as u32;
        }
        if let Some(v) = &o.view {
            let d = v.get_ref();
            if d.len() != 3 || d.iter().all(|x| *x == 0.0) || d.iter().any(|x| !x.is_finite()) {
                return Err(cx.err(
                    v.span(),
                    "output.view",
                    "needs a non-zero direction [x, y, z]",
                ));
            }
            files.style.view = [d[0], d[1], d[2]];
        }
        files.checkpoint_every = every(&o.checkpoint_interval, &o.checkpoint_every, "checkpoint")?;
        if files.any_format() && files.every.is_none() {
            files.every = Some(output_every);
        }
    }

    let mut params = SimParams::new(
        box_min,
        box_max,
        dt,
        crate::contact::ContactLaw::normal_only(particle_law),
    );
    params.laws = crate::contact::LawTable::two(particle_law.into(), wall_law.into());
    params.integrator = integrator;
    params.fields = fields;
    params.walls = walls;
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
        if dt > tc / 50.0 {
            warnings.push(format!(
                "time.dt = {dt:e} s resolves the shortest contact (t_c = {tc:.3e} s) in only {:.0} steps; \
                 t_c/50 = {:.3e} s is recommended",
                tc / dt,
                tc / 50.0
            ));
        }
    }

    Ok(Setup {
        params,
        particles,
        steps,
        output_every,
        files,
        warnings,
    })
}

fn law(cx: &Cx, l: &S<RawLaw>, field: &str, wall: bool) -> R<NormalLaw> {
    let r = l.get_ref();
    let f = |name: &str| format!("{field}.{name}");
    let kind = cx.choice(
        &r.law,
        &f("law"),
        &["linear", "hertz", "kuwabara-kono", "custom"],
    )?;
    let (alpha, beta) = match kind {
        "linear" => (0.0, 1.0),
        "hertz" => (0.0, 1.5),
        "kuwabara-kono" => (0.5, 1.5),
        _ => {
            let (Some(a), Some(b)) = (&r.alpha, &r.beta) else {
                return Err(cx.err(l.span(), field, "law = \"custom\" needs `alpha` and `beta`"));
            };
            (
                cx.non_negative(a, &f("alpha"))?,
                cx.positive(b, &f("beta"))?,
            )
        }
    };
    if kind != "custom" {
        cx.absent(
            &r.alpha,
            &f("alpha"),
            "alpha is fixed by the preset; use law = \"custom\"",
        )?;
        cx.absent(
            &r.beta,
            &f("beta"),
            "beta is fixed by the preset; use law = \"custom\"",
        )?;
    }
    let stiffness = match (&r.k_r, &r.youngs_modulus) {
        (Some(k), None) => {
            cx.absent(
                &r.poisson_ratio,
                &f("poisson_ratio"),
                "goes with youngs_modulus",
            )?;
            Stiffness::Constant(cx.positive(k, &f("k_r"))?)
        }
        (None, Some(e)) => {
            if beta != 1.5 {
                return Err(cx.err(
                    e.span(),
                    &f("youngs_modulus"),
                    "a modulus sets Hertz stiffness: needs beta = 3/2 (hertz, kuwabara-kono)",
                ));
            }
            let e_mod = cx.positive(e, &f("youngs_modulus"))?;
            let nu = match &r.poisson_ratio {
                Some(n) => {
                    let v = *n.get_ref();
                    if !(-1.0 < v && v < 0.5) {
                        return Err(cx.err(
                            n.span(),
                            &f("poisson_ratio"),
                            format!("must lie in (-1, 0.5), got {v}"),
                        ));
                    }
                    v
                }
                None => {
                    return Err(cx.err(
                        e.span(),
                        &f("poisson_ratio"),
                        "youngs_modulus needs poisson_ratio",
                    ));
                }
            };
            // two equal materials: E* = E / (2(1 - nu^2)); against a rigid wall: E / (1 - nu^2)
            let e_star = if wall {
                e_mod / (1.0 - nu * nu)
            } else {
                e_mod / (2.0 * (1.0 - nu * nu))
            };
            Stiffness::Hertz { e_star }
        }
        (Some(_), Some(e)) => {
            return Err(cx.err(
                e.span(),
                &f("youngs_modulus"),
                "give k_r or youngs_modulus, not both",
            ));
        }
        (None, None) => {
            return Err(cx.err(
                l.span(),
                &f("k_r"),
                "missing: give k_r (or youngs_modulus and poisson_ratio)",
            ));
        }
    };
    let given: Vec<(&str, &S<f64>)> = [
        ("k_v", &r.k_v),
        ("gamma_n", &r.gamma_n),
        ("restitution", &r.restitution),
        ("damping_ratio", &r.damping_ratio),
    ]
    .into_iter()
    .filter_map(|(n, v)| v.as_ref().map(|v| (n, v)))
    .collect();
    let damping = match given.as_slice() {
        [] => Damping::None,
        [(name, v)] => {
            let fld = f(name);
            match *name {
                "k_v" => Damping::Viscous(cx.non_negative(v, &fld)?),
                "gamma_n" => Damping::MassScaled(cx.non_negative(v, &fld)?),
                "restitution" | "damping_ratio" => {
                    if !(alpha == 0.0 && beta == 1.0) {
                        return Err(cx.err(v.span(), &fld, "the closed-form conversion exists for the linear law only; give k_v or gamma_n"));
                    }
                    let x = *v.get_ref();
                    if *name == "restitution" {
                        if !(x > 0.0 && x <= 1.0) {
                            return Err(cx.err(
                                v.span(),
                                &fld,
                                format!("must lie in (0, 1], got {x}"),
                            ));
                        }
                        Damping::Ratio(damping_ratio_from_restitution(x))
                    } else {
                        if !(0.0..1.0).contains(&x) {
                            return Err(cx.err(
                                v.span(),
                                &fld,
                                format!("must lie in [0, 1) (under-damped), got {x}"),
                            ));
                        }
                        Damping::Ratio(x)
                    }
                }
                _ => unreachable!(),
            }
        }
        [_, (name, v), ..] => {
            return Err(cx.err(
                v.span(),
                &f(name),
                "give one of k_v, gamma_n, restitution, damping_ratio",
            ));
        }
    };
    Ok(NormalLaw {
        stiffness,
        alpha,
        beta,
        damping,
        repulsive_only: r.repulsive_only.unwrap_or(false),
    })
}

/// Mass of a particle of radius `r` from a density.
fn mass_from_density<D: Dim>(cx: &Cx, s: &RawSource, field: &str, r: f64) -> R<Option<f64>> {
    let Some(d) = &s.density else { return Ok(None) };
    let rho = cx.positive(d, &format!("{field}.density"))?;
    let model = match &s.mass_model {
        Some(m) => cx.choice(m, &format!("{field}.mass_model"), &["sphere", "disc"])?,
        None if D::DIM == 3 => "sphere",
        None => {
            return Err(cx.err(
                d.span(),
                &format!("{field}.mass_model"),
                "in 2D say whether density is per volume (mass_model = \"sphere\", kg/m^3) or per area (\"disc\", kg/m^2)",
            ));
        }
    };
    if model == "disc" && D::DIM == 3 {
        let m = s.mass_model.as_ref().expect("given");
        return Err(cx.err(
            m.span(),
            &format!("{field}.mass_model"),
            "\"disc\" is for 2D scenarios",
        ));
    }
    Ok(Some(if model == "disc" {
        rho * std::f64::consts::PI * r * r
    } else {
        rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
    }))
}

fn source<D: Dim>(cx: &Cx, s: &S<RawSource>, field: &str) -> R<Vec<ParticleInit<D::Vector>>> {
    let r = s.get_ref();
    let f = |name: &str| format!("{field}.{name}");
    let kind = cx.choice(
        &r.source,
        &f("source"),
        &["list", "csv", "lattice", "random"],
    )?;
    if let (Some(m), Some(_)) = (&r.mass, &r.density) {
        return Err(cx.err(m.span(), &f("mass"), "give mass or density, not both"));
    }
    if let Some(m) = &r.mass_model
        && r.density.is_none()
    {
        return Err(cx.err(m.span(), &f("mass_model"), "goes with density"));
    }
    let velocity: D::Vector = match &r.velocity {
        Some(v) => cx.vector(v, &f("velocity"))?,
        None => D::Vector::ZERO,
    };
    let kind_idx = match &r.kind {
        Some(k) if *k.get_ref() < 0 || *k.get_ref() > u32::MAX as i64 => {
            return Err(cx.err(k.span(), &f("type"), "must be a non-negative integer"));
        }
        Some(k) => *k.get_ref() as u32,
        None => 0,
    };
    let frozen = r.frozen.unwrap_or(false);
    let charge = r.charge.unwrap_or(0.0);
    let fixed_radius = match &r.radius {
        Some(x) => Some(cx.positive(x, &f("radius"))?),
        None => None,
    };
    let fixed_mass = match &r.mass {
        Some(m) => Some(cx.positive(m, &f("mass"))?),
        None => None,
    };
    let make = |pos: D::Vector, radius: f64, mass: f64| ParticleInit {
        vel: velocity,
        charge,
        frozen,
        kind: kind_idx,
        ..ParticleInit::new(pos, radius, mass)
    };
    // mass for a radius, with a span to blame when neither mass nor density
    let mass_for = |radius: f64| -> R<f64> {
        if let Some(m) = fixed_mass {
            return Ok(m);
        }
        match mass_from_density::<D>(cx, r, field, radius)? {
            Some(m) => Ok(m),
            None => Err(cx.err(s.span(), &f("mass"), "missing: give mass (kg) or density")),
        }
    };
    let need_radius = |what: &str| -> R<f64> {
        fixed_radius.ok_or_else(|| {
            cx.err(
                s.span(),
                &f("radius"),
                format!("missing: a {what} source needs radius (m)"),
            )
        })
    };
    // fields that belong to another kind of source
    let span_of = |v: &Option<S<String>>| v.as_ref().map(|x| x.span());
    let misplaced: [(&str, &str, Option<Range<usize>>); 12] = [
        (
            "particles",
            "list",
            r.particles
                .as_ref()
                .map(|v| v.first().map_or(s.span(), |x| x.span())),
        ),
        ("file", "csv", span_of(&r.file)),
        ("lattice", "lattice", span_of(&r.lattice)),
        ("origin", "lattice", r.origin.as_ref().map(|x| x.span())),
        ("counts", "lattice", r.counts.as_ref().map(|x| x.span())),
        ("spacing", "lattice", r.spacing.as_ref().map(|x| x.span())),
        (
            "radius_range",
            "random",
            r.radius_range.as_ref().map(|x| x.span()),
        ),
        (
            "region_min",
            "random",
            r.region_min.as_ref().map(|x| x.span()),
        ),
        (
            "region_max",
            "random",
            r.region_max.as_ref().map(|x| x.span()),
        ),
        ("count", "random", r.count.as_ref().map(|x| x.span())),
        (
            "max_attempts",
            "random",
            r.max_attempts.as_ref().map(|x| x.span()),
        ),
        ("seed", "random", r.seed.map(|_| s.span())),
    ];
    for (name, owner, span) in misplaced {
        if let Some(span) = span
            && owner != kind
        {
            return Err(cx.err(
                span,
                &f(name),
                format!("not used by a \"{kind}\" source (it belongs to \"{owner}\")"),
            ));
        }
    }

    let mut out = Vec::new();
    match kind {
        "list" => {
            let Some(list) = &r.particles else {
                return Err(cx.err(
                    s.span(),
                    &f("particles"),
                    "a list source needs particles = [ { pos = [...] }, ... ]",
                ));
            };
            for (k, p) in list.iter().enumerate() {
                let pf = format!("{field}.particles[{k}]");
                let q = p.get_ref();
                let pos = cx.vector(&q.pos, &format!("{pf}.pos"))?;
                let radius = match &q.radius {
                    Some(x) => cx.positive(x, &format!("{pf}.radius"))?,
                    None => fixed_radius.ok_or_else(|| {
                        cx.err(
                            p.span(),
                            &format!("{pf}.radius"),
                            "missing (here or on the source)",
                        )
                    })?,
                };
                let mass = match &q.mass {
                    Some(m) => cx.positive(m, &format!("{pf}.mass"))?,
                    None => mass_for(radius)?,
                };
                let mut init = make(pos, radius, mass);
                if let Some(v) = &q.vel {
                    init.vel = cx.vector(v, &format!("{pf}.vel"))?;
                }
                if let Some(c) = q.charge {
                    init.charge = c;
                }
                if let Some(t) = &q.kind {
                    if *t.get_ref() < 0 {
                        return Err(cx.err(
                            t.span(),
                            &format!("{pf}.type"),
                            "must be a non-negative integer",
                        ));
                    }
                    init.kind = *t.get_ref() as u32;
                }
                out.push(init);
            }
        }
        "csv" => {
            let Some(file) = &r.file else {
                return Err(cx.err(
                    s.span(),
                    &f("file"),
                    "a csv source needs file = \"path.csv\"",
                ));
            };
            let path = cx.base.join(file.get_ref());
            out = read_csv::<D>(cx, file, &path, &f("file"), fixed_radius, &mass_for, &make)?;
        }
        "lattice" => {
            let radius = need_radius("lattice")?;
            let mass = mass_for(radius)?;
            let Some(counts) = &r.counts else {
                return Err(cx.err(
                    s.span(),
                    &f("counts"),
                    format!(
                        "missing: counts = [n_x, n_y{}]",
                        if D::DIM == 3 { ", n_z" } else { "" }
                    ),
                ));
            };
            let c = counts.get_ref();
            if c.len() != D::DIM || c.iter().any(|&n| n < 1) {
                return Err(cx.err(
                    counts.span(),
                    &f("counts"),
                    format!("needs {} counts, each >= 1", D::DIM),
                ));
            }
            let total: i64 = c.iter().product();
            if total > 50_000_000 {
                return Err(cx.err(
                    counts.span(),
                    &f("counts"),
                    format!("{total} particles is more than this build allows (5e7)"),
                ));
            }
            let Some(origin) = &r.origin else {
                return Err(cx.err(
                    s.span(),
                    &f("origin"),
                    "missing: the lower corner of the block (m)",
                ));
            };
            let origin: D::Vector = cx.vector(origin, &f("origin"))?;
            let spacing = match &r.spacing {
                Some(sp) => cx.positive(sp, &f("spacing"))?,
                None => 2.0 * radius,
            };
            let lat = match &r.lattice {
                None => "square",
                Some(l) => cx.choice(l, &f("lattice"), &["square", "hexagonal", "cubic"])?,
            };
            match (lat, D::DIM) {
                ("hexagonal", 3) => {
                    return Err(cx.err(
                        r.lattice.as_ref().unwrap().span(),
                        &f("lattice"),
                        "hexagonal is a 2D lattice; use cubic in 3D",
                    ));
                }
                ("cubic", 2) => {
                    return Err(cx.err(
                        r.lattice.as_ref().unwrap().span(),
                        &f("lattice"),
                        "cubic is a 3D lattice; use square or hexagonal in 2D",
                    ));
                }
                _ => {}
            }
            let (nx, ny, nz) = (
                c[0] as usize,
                c[1] as usize,
                if D::DIM == 3 { c[2] as usize } else { 1 },
            );
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let mut x = origin;
                        if lat == "hexagonal" {
                            let shift = if j % 2 == 1 { 0.5 * spacing } else { 0.0 };
                            x.set(0, origin.get(0) + radius + shift + spacing * i as f64);
                            x.set(
                                1,
                                origin.get(1) + radius + spacing * 3f64.sqrt() / 2.0 * j as f64,
                            );
                        } else {
                            x.set(0, origin.get(0) + radius + spacing * i as f64);
                            x.set(1, origin.get(1) + radius + spacing * j as f64);
                            if D::DIM == 3 {
                                x.set(2, origin.get(2) + radius + spacing * k as f64);
                            }
                        }
                        out.push(make(x, radius, mass));
                    }
                }
            }
        }
        _ => {
            // random
            let (Some(lo), Some(hi)) = (&r.region_min, &r.region_max) else {
                return Err(cx.err(
                    s.span(),
                    &f("region_min"),
                    "a random source needs region_min and region_max (m)",
                ));
            };
            let lo: D::Vector = cx.vector(lo, &f("region_min"))?;
            let hi_v: D::Vector = cx.vector(hi, &f("region_max"))?;
            let Some(count) = &r.count else {
                return Err(cx.err(s.span(), &f("count"), "missing: how many particles"));
            };
            let n = cx.count(count, &f("count"))?;
            let (rmin, rmax) = match (&r.radius_range, fixed_radius) {
                (Some(rr), None) => {
                    let v = rr.get_ref();
                    if v.len() != 2 || !(v[0] > 0.0 && v[1] >= v[0] && v[1].is_finite()) {
                        return Err(cx.err(
                            rr.span(),
                            &f("radius_range"),
                            "needs [r_min, r_max] with 0 < r_min <= r_max",
                        ));
                    }
                    (v[0], v[1])
                }
                (None, Some(x)) => (x, x),
                (Some(rr), Some(_)) => {
                    return Err(cx.err(
                        rr.span(),
                        &f("radius_range"),
                        "give radius or radius_range, not both",
                    ));
                }
                (None, None) => {
                    return Err(cx.err(
                        s.span(),
                        &f("radius"),
                        "missing: give radius or radius_range",
                    ));
                }
            };
            for k in 0..D::DIM {
                if hi_v.get(k) - lo.get(k) < 2.0 * rmax {
                    return Err(cx.err(
                        hi.span(),
                        &f("region_max"),
                        "the region is thinner than a particle",
                    ));
                }
            }
            let attempts = match &r.max_attempts {
                Some(a) => cx.count(a, &f("max_attempts"))?,
                None => 1000 * n + 10_000,
            };
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(r.seed.unwrap_or(0));
            let mut uni = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            let grid = CellGrid::<D>::new(lo, hi_v, 2.0 * rmax)
                .map_err(|e| cx.err(s.span(), field, e.to_string()))?;
            let mut placed = Particles::<D>::new();
            let mut tries = 0usize;
            // rejection sampling; overlap test against the placed set through a
            // per-cell bucket rebuilt lazily (cheap: the grid rebuild is O(n))
            let dims = grid.dims();
            let ncell = dims[0] * dims[1] * dims[2];
            let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); ncell];
            while placed.len() < n {
                tries += 1;
                if tries > attempts {
                    return Err(cx.err(
                        count.span(),
                        &f("count"),
                        format!("placed only {} of {n} non-overlapping particles in {attempts} attempts: the region is too dense; enlarge it or lower count", placed.len()),
                    ));
                }
                let radius = rmin + (rmax - rmin) * uni();
                let mut x = lo;
                for k in 0..D::DIM {
                    x.set(
                        k,
                        lo.get(k) + radius + (hi_v.get(k) - lo.get(k) - 2.0 * radius) * uni(),
                    );
                }
                let c = grid.cell_coords(x);
                let mut ok = true;
                'outer: for dz in -1i64..=1 {
                    if D::DIM == 2 && dz != 0 {
                        continue;
                    }
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let q = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                            if (0..3).any(|a| q[a] < 0 || q[a] >= dims[a] as i64) {
                                continue;
                            }
                            let b = grid.flat([q[0] as usize, q[1] as usize, q[2] as usize]);
                            for &j in &buckets[b] {
                                let j = j as usize;
                                let rs = radius + placed.radius[j];
                                if (placed.pos[j] - x).length_squared() < rs * rs {
                                    ok = false;
                                    break 'outer;
                                }
                            }
                        }
                    }
                }
                if ok {
                    buckets[grid.flat(c)].push(placed.len() as u32);
                    placed.push(ParticleInit::new(x, radius, 1.0));
                }
            }
            for i in 0..placed.len() {
                out.push(make(
                    placed.pos[i],
                    placed.radius[i],
                    mass_for(placed.radius[i])?,
                ));
            }
        }
    }
    Ok(out)
}

#[allow(clippy::type_complexity)]
fn read_csv<D: Dim>(
    cx: &Cx,
    file: &S<String>,
    path: &Path,
    field: &str,
    fixed_radius: Option<f64>,
    mass_for: &dyn Fn(f64) -> R<f64>,
    make: &dyn Fn(D::Vector, f64, f64) -> ParticleInit<D::Vector>,
) -> R<Vec<ParticleInit<D::Vector>>> {
    let shown = path.display().to_string();
    let mut rd = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .map_err(|e| cx.err(file.span(), field, format!("cannot read {shown}: {e}")))?;
    let headers = rd
        .headers()
        .map_err(|e| cx.err(file.span(), field, format!("{shown}: {e}")))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let axes = ["x", "y", "z"];
    let vaxes = ["vx", "vy", "vz"];
    let mut pos_cols = Vec::new();
    for a in &axes[..D::DIM] {
        pos_cols.push(col(a).ok_or_else(|| {
            cx.err(file.span(), field, format!("{shown}:1: header needs column `{a}` (columns: x,y[,z],vx,vy[,vz],radius[,mass])"))
        })?);
    }
    let vel_cols: Vec<Option<usize>> = vaxes[..D::DIM].iter().map(|a| col(a)).collect();
    let r_col = col("radius");
    let m_col = col("mass");
    let t_col = col("type");
    let f_col = col("frozen");
    if r_col.is_none() && fixed_radius.is_none() {
        return Err(cx.err(
            file.span(),
            field,
            format!("{shown}:1: no `radius` column and no radius on the source"),
        ));
    }
    let mut out = Vec::new();
    for (k, rec) in rd.records().enumerate() {
        let line = rec
            .as_ref()
            .ok()
            .and_then(|r| r.position())
            .map_or(k + 2, |p| p.line() as usize);
        let rec = rec.map_err(|e| cx.err(file.span(), field, format!("{shown}:{line}: {e}")))?;
        let num = |c: usize, name: &str| -> R<f64> {
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    cx.err(
                        file.span(),
                        field,
                        format!("{shown}:{line}: column `{name}`: \"{s}\" is not a finite number"),
                    )
                })
        };
        let mut x = D::Vector::ZERO;
        for (a, &c) in pos_cols.iter().enumerate() {
            x.set(a, num(c, axes[a])?);
        }
        let radius = match r_col {
            Some(c) => num(c, "radius")?,
            None => fixed_radius.expect("checked"),
        };
        if radius <= 0.0 {
            return Err(cx.err(
                file.span(),
                field,
                format!("{shown}:{line}: column `radius`: must be positive, got {radius}"),
            ));
        }
        let frozen = match f_col {
            Some(c) => num(c, "frozen")? != 0.0,
            None => false,
        };
        let mass = match m_col {
            // frozen particles may carry mass 0 (generated wall particles)
            Some(c) if frozen => num(c, "mass")?.max(0.0),
            Some(c) => {
                let m = num(c, "mass")?;
                if m <= 0.0 {
                    return Err(cx.err(
                        file.span(),
                        field,
                        format!("{shown}:{line}: column `mass`: must be positive, got {m}"),
                    ));
                }
                m
            }
            None => mass_for(radius)?,
        };
        let mut p = make(x, radius, mass);
        if f_col.is_some() {
            p.frozen = frozen;
        }
        if let Some(c) = t_col {
            let t = num(c, "type")?;
            if t < 0.0 || t.fract() != 0.0 {
                return Err(cx.err(
                    file.span(),
                    field,
                    format!(
                        "{shown}:{line}: column `type`: must be a non-negative integer, got {t}"
                    ),
                ));
            }
            p.kind = t as u32;
        }
        for (a, c) in vel_cols.iter().enumerate() {
            if let Some(c) = c {
                p.vel.set(a, num(*c, vaxes[a])?);
            }
        }
        out.push(p);
    }
    if out.is_empty() {
        return Err(cx.err(file.span(), field, format!("{shown}: no particle rows")));
    }
    Ok(out)
}

/// Refuses overlapping initial particles (relative overlap above 1e-9, so
/// exactly touching lattices pass) and particles overlapping an analytic wall.
fn check_initial_overlaps<D: Dim>(
    cx: &Cx,
    raw: &Raw,
    params: &SimParams<D>,
    p: &Particles<D>,
    ranges: &dyn Fn(usize) -> (String, Range<usize>),
    tolerance: &dyn Fn(usize) -> f64,
) -> R<()> {
    let mut grid = CellGrid::<D>::new(
        params.box_min,
        params.box_max,
        (2.0 * p.max_radius()).max(1e-300),
    )
    .or_else(|_| {
        CellGrid::<D>::new(
            params.box_min,
            params.box_max,
            (params.box_max - params.box_min).length(),
        )
    })
    .map_err(|e| cx.err(raw.box_.span(), "box", e.to_string()))?;
    let mut pairs = Vec::new();
    grid.pairs(p, 0.0, &mut pairs);
    for &[a, b] in &pairs {
        let (i, j) = (a as usize, b as usize);
        let d = (p.pos[j] - p.pos[i]).length();
        let ov = p.radius[i] + p.radius[j] - d;
        if ov > tolerance(i).max(tolerance(j)) * p.radius[i].min(p.radius[j]) {
            let (field, span) = ranges(i);
            return Err(cx.err(
                span,
                &field,
                format!(
                    "initial particles overlap: id {} at {:?} and id {} at {:?} overlap by {ov:.3e} m",
                    p.id[i],
                    p.pos[i].to_array3(),
                    p.id[j],
                    p.pos[j].to_array3()
                ),
            ));
        }
    }
    for i in 0..p.len() {
        if p.frozen[i] {
            continue;
        }
        for (k, w) in params.walls.iter().enumerate() {
            let s = w.distance(p.pos[i]);
            if s < p.radius[i] * (1.0 - tolerance(i)) {
                let (field, span) = ranges(i);
                return Err(cx.err(
                    span,
                    &field,
                    format!("particle id {} at {:?} overlaps analytic wall {k} (distance {s:.3e} m < radius)", p.id[i], p.pos[i].to_array3()),
                ));
            }
        }
    }
    Ok(())
}
