//! Writers for run output: the diagnostics CSV, the escape log, ParaView
//! (`.vtp`, `.pvd`), OVITO (LAMMPS dump) and CSV state snapshots.
//!
//! Every row is flushed when written, so a run that stops (blow-up, Ctrl-C,
//! crash) leaves complete, readable files behind.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use crate::math::{Dim, Vector};
use crate::particles::Particles;
use crate::sim::{Escape, EscapeRoute, Sample};

/// Column names of `diagnostics.csv`, in order (SI units).
pub const DIAGNOSTICS_HEADER: &str = "step,time,kinetic,potential,elastic,dissipated,total,max_overlap,max_overlap_rel,contacts,particles,escaped,rotational,tangential,rolling,friction,rolling_dissipated,removed,wall_work,inserted";

/// The value of the `diagnostics.csv` column `name` in row `s` (`None`
/// for a name that is not a column).
pub fn sample_column(s: &Sample, name: &str) -> Option<f64> {
    let e = &s.energies;
    Some(match name {
        "step" => s.step as f64,
        "time" => s.time,
        "kinetic" => e.kinetic,
        "potential" => e.potential,
        "elastic" => e.elastic,
        "dissipated" => e.dissipated,
        "total" => e.total(),
        "max_overlap" => s.max_overlap,
        "max_overlap_rel" => s.max_overlap_rel,
        "contacts" => s.contacts as f64,
        "particles" => s.particles as f64,
        "escaped" => s.escaped as f64,
        "rotational" => e.rotational,
        "tangential" => e.tangential,
        "rolling" => e.rolling,
        "friction" => e.friction,
        "rolling_dissipated" => e.rolling_dissipated,
        "removed" => e.removed,
        "wall_work" => e.wall_work,
        "inserted" => e.inserted,
        _ => return None,
    })
}

/// Writes [`Sample`]s as CSV rows. Floats use Rust's shortest round-trip
/// representation in exponent form (`6.3774e-2`), so the file holds the
/// exact f64 values.
pub struct DiagnosticsWriter<W: Write> {
    w: W,
}

impl<W: Write> DiagnosticsWriter<W> {
    /// Writes the header line.
    pub fn new(mut w: W) -> io::Result<Self> {
        writeln!(w, "{DIAGNOSTICS_HEADER}")?;
        w.flush()?;
        Ok(Self { w })
    }

    /// Appends rows to a file that already has its header.
    pub fn append(w: W) -> Self {
        Self { w }
    }

    /// Writes and flushes one row.
    pub fn write(&mut self, s: &Sample) -> io::Result<()> {
        let e = &s.energies;
        writeln!(
            self.w,
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            s.step,
            s.time,
            e.kinetic,
            e.potential,
            e.elastic,
            e.dissipated,
            e.total(),
            s.max_overlap,
            s.max_overlap_rel,
            s.contacts,
            s.particles,
            s.escaped,
            e.rotational,
            e.tangential,
            e.rolling,
            e.friction,
            e.rolling_dissipated,
            e.removed,
            e.wall_work,
            e.inserted,
        )?;
        self.w.flush()
    }
}

/// The units and meaning of each `diagnostics.csv` column, in header
/// order, as `diagnostics_units.csv` holds them (`column,unit,meaning`), so
/// that the agreed header stays a plain CSV header.
pub const DIAGNOSTICS_UNITS: [(&str, &str, &str); 20] = [
    ("step", "1", "step number"),
    ("time", "s", "simulated time"),
    (
        "kinetic",
        "J",
        "translational kinetic energy of the mobile particles",
    ),
    (
        "potential",
        "J",
        "potential energy in the body-force fields",
    ),
    ("elastic", "J", "energy stored in the normal springs"),
    (
        "dissipated",
        "J",
        "removed by the normal dashpots since the start",
    ),
    ("total", "J", "sum of every energy term, conserved"),
    ("max_overlap", "m", "largest overlap since the previous row"),
    (
        "max_overlap_rel",
        "1",
        "largest overlap over the smaller radius since the previous row",
    ),
    (
        "contacts",
        "1",
        "contacts with overlap > 0 (pairs and walls)",
    ),
    ("particles", "1", "mobile particles"),
    ("escaped", "1", "particles removed so far"),
    ("rotational", "J", "rotational kinetic energy"),
    ("tangential", "J", "energy stored in the tangential springs"),
    (
        "rolling",
        "J",
        "energy stored in the rolling and twisting springs",
    ),
    (
        "friction",
        "J",
        "removed by sliding and the tangential dashpots since the start",
    ),
    (
        "rolling_dissipated",
        "J",
        "removed by rolling and twisting resistance since the start",
    ),
    (
        "removed",
        "J",
        "kinetic and potential energy carried out by escaped particles",
    ),
    (
        "wall_work",
        "J",
        "work done on the particles by moving walls since the start (total subtracts it)",
    ),
    (
        "inserted",
        "J",
        "kinetic and potential energy brought in by inserted particles since the start (total subtracts it)",
    ),
];

/// `diagnostics_units.csv`'s text.
pub fn diagnostics_units() -> String {
    let mut s = String::from("column,unit,meaning\n");
    for (c, u, m) in DIAGNOSTICS_UNITS {
        s += &format!("{c},{u},\"{m}\"\n");
    }
    s
}

/// Column names of `escapes.csv`.
pub const ESCAPES_HEADER: &str = "id,step,time,x,y,z,vx,vy,vz,through";

/// Writes the escape log (`through` is `box`, `wall N` or `outlet N`).
pub fn write_escapes<W: Write, V: Vector>(mut w: W, escapes: &[Escape<V>]) -> io::Result<()> {
    writeln!(w, "{ESCAPES_HEADER}")?;
    for e in escapes {
        let [x, y, z] = e.pos.to_array3();
        let [vx, vy, vz] = e.vel.to_array3();
        let through = match e.through {
            EscapeRoute::Box => "box".to_string(),
            EscapeRoute::Wall(k) => format!("wall {k}"),
            EscapeRoute::Outlet(k) => format!("outlet {k}"),
        };
        writeln!(
            w,
            "{},{},{:e},{x:e},{y:e},{z:e},{vx:e},{vy:e},{vz:e},{through}",
            e.id, e.step, e.time
        )?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Energies;

    #[test]
    fn every_column_has_a_value_by_name() {
        let s = Sample::default();
        for name in DIAGNOSTICS_HEADER.split(',') {
            assert!(sample_column(&s, name).is_some(), "{name}");
        }
        assert!(sample_column(&s, "kinetik").is_none());
    }

    #[test]
    fn rows_round_trip_exactly() {
        let s = Sample {
            step: 7,
            time: 0.1 + 0.2,
            energies: Energies {
                kinetic: 1.0 / 3.0,
                potential: -2.5e-7,
                elastic: 0.0,
                dissipated: 1e-300,
                ..Default::default()
            },
            max_overlap: 3e-5,
            max_overlap_rel: 0.006,
            contacts: 4,
            particles: 10,
            escaped: 1,
        };
        let mut buf = Vec::new();
        DiagnosticsWriter::new(&mut buf).unwrap().write(&s).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), DIAGNOSTICS_HEADER);
        // the companion file lists the header's columns, in order
        let names: Vec<&str> = DIAGNOSTICS_UNITS.iter().map(|c| c.0).collect();
        assert_eq!(names.join(","), DIAGNOSTICS_HEADER);
        let row: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(row.len(), 20);
        assert_eq!(row[1].parse::<f64>().unwrap(), 0.1 + 0.2);
        assert_eq!(row[2].parse::<f64>().unwrap(), 1.0 / 3.0);
        assert_eq!(row[6].parse::<f64>().unwrap(), s.energies.total());
        // and the reader gives the sample back, every column
        let mut full = s;
        full.energies = Energies {
            rotational: 0.25,
            tangential: 1e-9,
            rolling: 2e-9,
            friction: 0.125,
            rolling_dissipated: 3e-3,
            removed: 7.0,
            wall_work: -0.5,
            inserted: 0.25,
            ..s.energies
        };
        let path = std::env::temp_dir().join(format!("areia-diag-{}.csv", std::process::id()));
        let mut w = DiagnosticsWriter::new(std::fs::File::create(&path).unwrap()).unwrap();
        w.write(&full).unwrap();
        drop(w);
        let back = read_diagnostics(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(back, vec![full]);
    }
}

// ------------------------------------------------------------ state files

/// Which particle-state files a run writes, and how often.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FileOutputs {
    /// Steps between state files (`None`: no state files).
    pub every: Option<u64>,
    /// ParaView: `particles_<step>.vtp` per output and `particles.pvd`.
    pub vtk: bool,
    /// OVITO: one LAMMPS text dump `dump.lammpstrj` (`Some(false)`) or
    /// `dump.lammpstrj.gz` (`Some(true)`) with every output frame.
    pub dump: Option<bool>,
    /// `state_<step>.csv` snapshots that a scenario can read back.
    pub csv: bool,
    /// ParaView's force chains: `contacts_<step>.vtp` per output and
    /// `contacts.pvd` ([`contacts_vtp`]).
    #[serde(default)]
    pub contacts: bool,
    /// `stress.csv`: the stress in `bins` slabs across `axis` at every
    /// diagnostics row ([`crate::measure::slab_stress`]).
    #[serde(default)]
    pub stress: Option<(usize, usize)>,
    /// Coarse-grained fields: `fields_<step>.vti` per output and
    /// `fields.pvd` ([`crate::cg::fields`], [`fields_vti`]).
    #[serde(default)]
    pub fields: Option<crate::cg::CgSpec>,
    /// Steps between checkpoints (`None`: only on interruption).
    pub checkpoint_every: Option<u64>,
    /// Steps between frames (`None`: no frames and no video).
    pub frames_every: Option<u64>,
    /// Frame formats: any of `png`, `svg`, `ps`.
    pub frames: Vec<String>,
    /// Video: `None`, MP4 (`Some(false)`, GIF if ffmpeg is missing) or GIF
    /// (`Some(true)`).
    pub video: Option<bool>,
    /// Video frame rate (frames per second).
    pub fps: u32,
    /// How frames look.
    pub style: crate::render::FrameStyle,
}

impl FileOutputs {
    /// True if any state-file format is on.
    pub fn any_format(&self) -> bool {
        self.vtk || self.dump.is_some() || self.csv || self.contacts || self.fields.is_some()
    }

    /// True if frames or a video are wanted.
    pub fn any_picture(&self) -> bool {
        !self.frames.is_empty() || self.video.is_some()
    }
}

/// Reads `diagnostics.csv` rows back (for plots).
pub fn read_diagnostics(path: &Path) -> io::Result<Vec<Sample>> {
    let text = std::fs::read_to_string(path)?;
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        if ![12, 18, 19, 20].contains(&v.len()) {
            continue;
        }
        let f = |k: usize| v[k].parse::<f64>().unwrap_or(f64::NAN);
        let u = |k: usize| v[k].parse::<u64>().unwrap_or(0);
        out.push(Sample {
            step: u(0),
            time: f(1),
            energies: crate::sim::Energies {
                kinetic: f(2),
                potential: f(3),
                elastic: f(4),
                dissipated: f(5),
                ..if v.len() >= 18 {
                    crate::sim::Energies {
                        rotational: f(12),
                        tangential: f(13),
                        rolling: f(14),
                        friction: f(15),
                        rolling_dissipated: f(16),
                        removed: f(17),
                        wall_work: if v.len() >= 19 { f(18) } else { 0.0 },
                        inserted: if v.len() >= 20 { f(19) } else { 0.0 },
                        ..Default::default()
                    }
                } else {
                    Default::default()
                }
            },
            max_overlap: f(7),
            max_overlap_rel: f(8),
            contacts: u(9) as usize,
            particles: u(10) as usize,
            escaped: u(11) as usize,
        });
    }
    Ok(out)
}

/// Reads a CSV state snapshot (`state_<step>.csv`) back into particles.
pub fn read_snapshot<D: Dim>(path: &Path) -> io::Result<Particles<D>> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .ok_or_else(|| io::Error::other(format!("{}: no column `{n}`", path.display())))
    };
    let axes = ["x", "y", "z"];
    let vaxes = ["vx", "vy", "vz"];
    let pc: Vec<usize> = axes[..D::DIM]
        .iter()
        .map(|a| col(a))
        .collect::<io::Result<_>>()?;
    let vc: Vec<usize> = vaxes[..D::DIM]
        .iter()
        .map(|a| col(a))
        .collect::<io::Result<_>>()?;
    let (rc, mc, tc, fc) = (col("radius")?, col("mass")?, col("type")?, col("frozen")?);
    let mut p = Particles::new();
    for (k, line) in lines.enumerate() {
        let v: Vec<&str> = line.split(',').collect();
        let num = |c: usize| {
            v.get(c).and_then(|s| s.parse::<f64>().ok()).ok_or_else(|| {
                io::Error::other(format!("{}:{}: bad number", path.display(), k + 2))
            })
        };
        let mut x = D::Vector::ZERO;
        let mut u = D::Vector::ZERO;
        for a in 0..D::DIM {
            x.set(a, num(pc[a])?);
            u.set(a, num(vc[a])?);
        }
        let mut q = crate::particles::ParticleInit::new(x, num(rc)?, num(mc)?).with_vel(u);
        let waxes: &[&str] = if D::DIM == 2 {
            &["wz"]
        } else {
            &["wx", "wy", "wz"]
        };
        let mut w = [0.0; 3];
        for (a, name) in waxes.iter().enumerate() {
            if let Some(c) = header.iter().position(|h| h == name) {
                w[if D::DIM == 2 { 2 } else { a }] = num(c)?;
            }
        }
        q.omega = crate::math::Angular::from_array3(w);
        q.kind = num(tc)? as u32;
        q.frozen = num(fc)? != 0.0;
        p.push(q);
    }
    Ok(p)
}

/// Writes `bytes` to `path` atomically: to `path.tmp`, synced, then renamed,
/// so a crash leaves either the old file or the new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension(match path.extension() {
        Some(e) => format!("{}.tmp", e.to_string_lossy()),
        None => "tmp".to_string(),
    });
    let write = || -> io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    if let Err(e) = write() {
        // a full disk must not leave a half-written temporary behind
        let _ = std::fs::remove_file(&tmp);
        return Err(at(path)(e));
    }
    std::fs::rename(&tmp, path).map_err(at(path))
}

/// Adds `path` to an I/O error's message (its kind is kept), so that a
/// failed write names the file it was writing.
pub fn at(path: &Path) -> impl FnOnce(io::Error) -> io::Error + '_ {
    move |e| io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// One snapshot of the particles for the writers.
pub struct Frame<'a, D: Dim> {
    /// Step number.
    pub step: u64,
    /// Time (s).
    pub time: f64,
    /// The particles.
    pub particles: &'a Particles<D>,
    /// Box corners (m).
    pub box_min: D::Vector,
    /// Box corners (m).
    pub box_max: D::Vector,
}

fn put_block(buf: &mut Vec<u8>, data: &[u8]) {
    buf.extend_from_slice(&(data.len() as u64).to_le_bytes());
    buf.extend_from_slice(data);
}

/// A VTK XML PolyData file (`.vtp`) of points with point data, binary
/// appended raw (little endian, UInt64 headers), as ParaView reads it.
/// `arrays`: (name, VTK type, components, little-endian bytes).
fn vtp_bytes(
    points: &[[f64; 3]],
    verts: bool,
    lines: &[[i64; 2]],
    polys: &[Vec<i64>],
    arrays: &[(&str, &str, usize, Vec<u8>)],
) -> Vec<u8> {
    vtp_cells(points, verts, lines, polys, arrays, &[])
}

/// [`vtp_bytes`] with cell data too (one entry per vertex, line and
/// polygon, in that order).
fn vtp_cells(
    points: &[[f64; 3]],
    verts: bool,
    lines: &[[i64; 2]],
    polys: &[Vec<i64>],
    arrays: &[(&str, &str, usize, Vec<u8>)],
    cell_arrays: &[(&str, &str, usize, Vec<u8>)],
) -> Vec<u8> {
    let n = points.len();
    let mut blocks: Vec<Vec<u8>> = Vec::new();
    let mut xml = String::new();
    let mut offset = 0usize;
    let mut add = |blocks: &mut Vec<Vec<u8>>, data: Vec<u8>| -> usize {
        let o = offset;
        offset += 8 + data.len();
        blocks.push(data);
        o
    };
    let f64s =
        |v: &mut dyn Iterator<Item = f64>| v.flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let i64s =
        |v: &mut dyn Iterator<Item = i64>| v.flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n <PolyData>\n");
    let nverts = if verts { n } else { 0 };
    xml.push_str(&format!(
        "  <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{nverts}\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">\n",
        lines.len(),
        polys.len()
    ));
    xml.push_str("   <PointData>\n");
    for (name, ty, comps, data) in arrays {
        let o = add(&mut blocks, data.clone());
        xml.push_str(&format!("    <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{o}\"/>\n"));
    }
    xml.push_str("   </PointData>\n");
    if !cell_arrays.is_empty() {
        xml.push_str("   <CellData>\n");
        for (name, ty, comps, data) in cell_arrays {
            let o = add(&mut blocks, data.clone());
            xml.push_str(&format!("    <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{o}\"/>\n"));
        }
        xml.push_str("   </CellData>\n");
    }
    xml.push_str("   <Points>\n");
    let o = add(
        &mut blocks,
        f64s(&mut points.iter().flat_map(|p| p.iter().copied())),
    );
    xml.push_str(&format!("    <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{o}\"/>\n   </Points>\n"));
    let mut cells = |tag: &str,
                     conn: Vec<i64>,
                     offs: Vec<i64>,
                     blocks: &mut Vec<Vec<u8>>,
                     xml: &mut String| {
        let oc = add(blocks, i64s(&mut conn.into_iter()));
        let oo = add(blocks, i64s(&mut offs.into_iter()));
        xml.push_str(&format!(
            "   <{tag}>\n    <DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"{oc}\"/>\n    <DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"{oo}\"/>\n   </{tag}>\n"
        ));
    };
    if verts {
        cells(
            "Verts",
            (0..n as i64).collect(),
            (1..=n as i64).collect(),
            &mut blocks,
            &mut xml,
        );
    }
    if !lines.is_empty() {
        cells(
            "Lines",
            lines.iter().flat_map(|l| *l).collect(),
            (1..=lines.len() as i64).map(|k| 2 * k).collect(),
            &mut blocks,
            &mut xml,
        );
    }
    if !polys.is_empty() {
        let mut offs = Vec::new();
        let mut acc = 0;
        for p in polys {
            acc += p.len() as i64;
            offs.push(acc);
        }
        cells(
            "Polys",
            polys.iter().flatten().copied().collect(),
            offs,
            &mut blocks,
            &mut xml,
        );
    }
    xml.push_str("  </Piece>\n </PolyData>\n <AppendedData encoding=\"raw\">\n  _");
    let mut out = xml.into_bytes();
    for b in &blocks {
        put_block(&mut out, b);
    }
    out.extend_from_slice(b"\n </AppendedData>\n</VTKFile>\n");
    out
}

/// The slots of the particles in id order: every file lists particles
/// by id, whatever order the simulation keeps them in.
pub fn id_order<D: Dim>(p: &Particles<D>) -> Vec<usize> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_unstable_by_key(|&i| p.id[i]);
    order
}

/// The particles of a frame as VTK PolyData, in id order: points,
/// `radius`, `mass`, `velocity`, `angular_velocity` (rad/s; along z in
/// 2D), `force`, `torque`, `id`, `type`, `frozen`.
pub fn particles_vtp<D: Dim>(f: &Frame<'_, D>) -> Vec<u8> {
    use crate::math::Angular;
    let p = f.particles;
    let order = id_order(p);
    let pts: Vec<[f64; 3]> = order.iter().map(|&i| p.pos[i].to_array3()).collect();
    let vec3 = |v: &dyn Fn(usize) -> [f64; 3]| {
        order
            .iter()
            .flat_map(|&i| v(i))
            .flat_map(f64::to_le_bytes)
            .collect::<Vec<u8>>()
    };
    let scalar = |v: &[f64]| {
        order
            .iter()
            .flat_map(|&i| v[i].to_le_bytes())
            .collect::<Vec<u8>>()
    };
    let arrays = vec![
        ("radius", "Float64", 1, scalar(&p.radius)),
        ("mass", "Float64", 1, scalar(&p.mass)),
        ("velocity", "Float64", 3, vec3(&|i| p.vel[i].to_array3())),
        (
            "angular_velocity",
            "Float64",
            3,
            vec3(&|i| p.omega[i].to_array3()),
        ),
        ("force", "Float64", 3, vec3(&|i| p.force[i].to_array3())),
        ("torque", "Float64", 3, vec3(&|i| p.torque[i].to_array3())),
        (
            "id",
            "Int64",
            1,
            order
                .iter()
                .flat_map(|&i| (p.id[i] as i64).to_le_bytes())
                .collect(),
        ),
        (
            "type",
            "Int32",
            1,
            order
                .iter()
                .flat_map(|&i| (p.kind[i] as i32).to_le_bytes())
                .collect(),
        ),
        (
            "frozen",
            "UInt8",
            1,
            order.iter().map(|&i| u8::from(p.frozen[i])).collect(),
        ),
    ];
    vtp_bytes(&pts, true, &[], &[], &arrays)
}

/// The contact network as VTK PolyData (ParaView's force chains): one line
/// per touching contact from the centre of particle `a` to the centre of
/// `b` (its periodic image as `a` sees it) or to `a`'s foot on an analytic
/// wall, sorted by the ids `(a, b)`. Cell data: `force` (on `a`, N),
/// `normal_force` (N, `−f_n`: positive when the contact pushes the two
/// apart), `tangential_force` (on `a`, N), `overlap` (m), `point` (the
/// contact point, m), `id_a`, `id_b` (particle ids; an analytic wall `k`
/// is `−1 − k`).
pub fn contacts_vtp<D: Dim>(
    contacts: &[crate::sim::ContactForce<D::Vector>],
    p: &Particles<D>,
) -> Vec<u8> {
    use crate::sim::Touching;
    let id_b = |c: &crate::sim::ContactForce<D::Vector>| match c.b {
        Touching::Particle(b) => p.id[b] as i64,
        Touching::Wall(k) => -1 - k as i64,
    };
    let mut order: Vec<usize> = (0..contacts.len()).collect();
    order.sort_by_key(|&k| (p.id[contacts[k].a] as i64, id_b(&contacts[k])));
    let pts: Vec<[f64; 3]> = order
        .iter()
        .flat_map(|&k| [contacts[k].xa.to_array3(), contacts[k].xb.to_array3()])
        .collect();
    let lines: Vec<[i64; 2]> = (0..order.len() as i64)
        .map(|k| [2 * k, 2 * k + 1])
        .collect();
    let f64s = |v: &dyn Fn(&crate::sim::ContactForce<D::Vector>) -> Vec<f64>| {
        order
            .iter()
            .flat_map(|&k| v(&contacts[k]))
            .flat_map(f64::to_le_bytes)
            .collect::<Vec<u8>>()
    };
    let i64s = |v: &dyn Fn(&crate::sim::ContactForce<D::Vector>) -> i64| {
        order
            .iter()
            .flat_map(|&k| v(&contacts[k]).to_le_bytes())
            .collect::<Vec<u8>>()
    };
    let cells = vec![
        (
            "force",
            "Float64",
            3,
            f64s(&|c| c.force.to_array3().to_vec()),
        ),
        ("normal_force", "Float64", 1, f64s(&|c| vec![-c.f_n])),
        (
            "tangential_force",
            "Float64",
            3,
            f64s(&|c| c.tangential.to_array3().to_vec()),
        ),
        ("overlap", "Float64", 1, f64s(&|c| vec![c.overlap])),
        (
            "point",
            "Float64",
            3,
            f64s(&|c| c.point.to_array3().to_vec()),
        ),
        ("id_a", "Int64", 1, i64s(&|c| p.id[c.a] as i64)),
        ("id_b", "Int64", 1, i64s(&id_b)),
    ];
    vtp_cells(&pts, false, &lines, &[], &[], &cells)
}

/// Coarse-grained fields ([`crate::cg::fields`]) as VTK XML image data
/// (`.vti`, binary appended raw), which ParaView slices and contours.
/// Point data: `density` (kg/m³; kg/m² in 2D), `solid_fraction`,
/// `velocity` (m/s), `temperature` (m²/s²), and the 3 × 3 tensors
/// `stress`, `contact_stress` and `kinetic_stress` (Pa; N/m in 2D,
/// positive in compression, row-major).
pub fn fields_vti(f: &crate::cg::Fields) -> Vec<u8> {
    let g = &f.grid;
    let f64s = |v: &mut dyn Iterator<Item = f64>| v.flat_map(f64::to_le_bytes).collect::<Vec<u8>>();
    let tensor =
        |t: &[[[f64; 3]; 3]]| f64s(&mut t.iter().flat_map(|m| m.iter().flatten().copied()));
    let total: Vec<[[f64; 3]; 3]> = (0..g.len()).map(|k| f.stress(k)).collect();
    let arrays: Vec<(&str, usize, Vec<u8>)> = vec![
        ("density", 1, f64s(&mut f.density.iter().copied())),
        (
            "solid_fraction",
            1,
            f64s(&mut f.solid_fraction.iter().copied()),
        ),
        (
            "velocity",
            3,
            f64s(&mut f.velocity.iter().flatten().copied()),
        ),
        ("temperature", 1, f64s(&mut f.temperature.iter().copied())),
        ("stress", 9, tensor(&total)),
        ("contact_stress", 9, tensor(&f.contact)),
        ("kinetic_stress", 9, tensor(&f.kinetic)),
    ];
    let extent = format!(
        "0 {} 0 {} 0 {}",
        g.dims[0] - 1,
        g.dims[1] - 1,
        g.dims[2] - 1
    );
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    xml.push_str(&format!(
        " <ImageData WholeExtent=\"{extent}\" Origin=\"{:e} {:e} {:e}\" Spacing=\"{:e} {:e} {:e}\">\n  <Piece Extent=\"{extent}\">\n   <PointData Scalars=\"density\">\n",
        g.origin[0], g.origin[1], g.origin[2], g.spacing[0], g.spacing[1], g.spacing[2]
    ));
    let mut offset = 0usize;
    for (name, comps, data) in &arrays {
        xml.push_str(&format!("    <DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{offset}\"/>\n"));
        offset += 8 + data.len();
    }
    xml.push_str(
        "   </PointData>\n  </Piece>\n </ImageData>\n <AppendedData encoding=\"raw\">\n  _",
    );
    let mut out = xml.into_bytes();
    for (_, _, data) in &arrays {
        put_block(&mut out, data);
    }
    out.extend_from_slice(b"\n </AppendedData>\n</VTKFile>\n");
    out
}

/// The analytic walls as VTK PolyData: each wall is drawn as a patch (3D,
/// a square) or a segment (2D) centred on the point of the wall nearest the
/// box centre, as wide as the box diagonal. Point data `wall` numbers them.
pub fn walls_vtp<V: Vector>(walls: &[crate::wall::Wall<V>], box_min: V, box_max: V) -> Vec<u8> {
    let centre = (box_min + box_max) * 0.5;
    let half = (box_max - box_min).length() * 0.5;
    let mut pts = Vec::new();
    let mut lines = Vec::new();
    let mut polys = Vec::new();
    let mut tag = Vec::new();
    for (k, w) in walls.iter().enumerate() {
        let n = w.normal.to_array3();
        let c = match w.shape {
            crate::wall::Shape::Flat => (centre - w.normal * w.distance(centre)).to_array3(),
            // an annulus about its own point
            crate::wall::Shape::Disc { .. } => w.point.to_array3(),
            // the axis' point nearest the box centre
            crate::wall::Shape::Cylinder { .. } => {
                (w.point + w.normal * (centre - w.point).dot(w.normal)).to_array3()
            }
            // a facet as it is: a segment (2D) or a triangle (3D)
            crate::wall::Shape::Facet { .. } => {
                let base = pts.len() as i64;
                let [a, b, c] = w.facet_vertices();
                if V::DIM == 2 {
                    pts.extend([a.to_array3(), b.to_array3()]);
                    lines.push([base, base + 1]);
                    tag.extend([k as i32; 2]);
                } else {
                    pts.extend([a.to_array3(), b.to_array3(), c.to_array3()]);
                    polys.push(vec![base, base + 1, base + 2]);
                    tag.extend([k as i32; 3]);
                }
                continue;
            }
        };
        // a unit vector not parallel to n, then two tangents
        let a = if n[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let cross = |u: [f64; 3], v: [f64; 3]| {
            [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ]
        };
        let norm = |u: [f64; 3]| {
            let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            [u[0] / l, u[1] / l, u[2] / l]
        };
        let at = |s: f64, t: f64, t1: [f64; 3], t2: [f64; 3]| {
            [
                c[0] + s * t1[0] + t * t2[0],
                c[1] + s * t1[1] + t * t2[1],
                c[2] + s * t1[2] + t * t2[2],
            ]
        };
        let base = pts.len() as i64;
        if let crate::wall::Shape::Disc { inner, outer } = w.shape {
            // an annulus of 128 quads (a disc: 128 triangles to its centre)
            const K: i64 = 128;
            let t1 = norm(cross(n, a));
            let t2 = cross(n, t1);
            let ring = |r: f64| {
                (0..K).map(move |k| {
                    let phi = std::f64::consts::TAU * k as f64 / K as f64;
                    at(r * phi.cos(), r * phi.sin(), t1, t2)
                })
            };
            pts.extend(ring(outer));
            if inner > 0.0 {
                pts.extend(ring(inner));
                polys.extend((0..K).map(|k| {
                    let k1 = (k + 1) % K;
                    vec![base + k, base + k1, base + K + k1, base + K + k]
                }));
                tag.extend([k as i32; 2 * K as usize]);
            } else {
                pts.push(c);
                polys.extend((0..K).map(|k| vec![base + k, base + (k + 1) % K, base + K]));
                tag.extend([k as i32; K as usize + 1]);
            }
            continue;
        }
        if let crate::wall::Shape::Cylinder { radius, .. } = w.shape {
            // a circle of 128 chords (2D), a tube of 128 quads as long as
            // the box diagonal (3D)
            const K: i64 = 128;
            let (t1, t2) = if V::DIM == 2 {
                ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
            } else {
                let t1 = norm(cross(n, a));
                (t1, cross(n, t1))
            };
            let ring = |h: f64| {
                (0..K).map(move |k| {
                    let phi = std::f64::consts::TAU * k as f64 / K as f64;
                    let (s, t) = (radius * phi.cos(), radius * phi.sin());
                    [
                        c[0] + s * t1[0] + t * t2[0] + h * n[0],
                        c[1] + s * t1[1] + t * t2[1] + h * n[1],
                        c[2] + s * t1[2] + t * t2[2] + h * n[2],
                    ]
                })
            };
            if V::DIM == 2 {
                pts.extend(ring(0.0));
                lines.extend((0..K).map(|k| [base + k, base + (k + 1) % K]));
                tag.extend([k as i32; K as usize]);
            } else {
                pts.extend(ring(-half));
                pts.extend(ring(half));
                polys.extend((0..K).map(|k| {
                    let k1 = (k + 1) % K;
                    vec![base + k, base + k1, base + K + k1, base + K + k]
                }));
                tag.extend([k as i32; 2 * K as usize]);
            }
            continue;
        }
        if V::DIM == 2 {
            let t1 = [-n[1], n[0], 0.0];
            pts.push(at(-half, 0.0, t1, t1));
            pts.push(at(half, 0.0, t1, t1));
            lines.push([base, base + 1]);
            tag.extend([k as i32; 2]);
        } else {
            let t1 = norm(cross(n, a));
            let t2 = cross(n, t1);
            for (s, t) in [(-half, -half), (half, -half), (half, half), (-half, half)] {
                pts.push(at(s, t, t1, t2));
            }
            polys.push((base..base + 4).collect());
            tag.extend([k as i32; 4]);
        }
    }
    let arrays = vec![(
        "wall",
        "Int32",
        1,
        tag.iter().flat_map(|k| k.to_le_bytes()).collect(),
    )];
    vtp_bytes(&pts, false, &lines, &polys, &arrays)
}

/// A ParaView collection (`.pvd`) of `(time, file)` datasets.
pub fn pvd_bytes(entries: &[(f64, String)]) -> Vec<u8> {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n <Collection>\n",
    );
    for (t, f) in entries {
        s.push_str(&format!(
            "  <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>\n"
        ));
    }
    s.push_str(" </Collection>\n</VTKFile>\n");
    s.into_bytes()
}

/// Writes LAMMPS text dump frames (`ITEM: TIME`, then `ITEM: ATOMS id type
/// x y z radius mass vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz`, in
/// id order, ids and types from 1), which OVITO reads; optionally gzipped.
/// 2D runs get z = 0 and a thin periodic z extent of one largest diameter.
///
/// A gzipped dump is one gzip stream (OVITO reads only the first member of
/// a multi-member file). After each frame the stream is closed with an
/// empty final block and the trailer, so that the file is complete at
/// every frame; the next frame overwrites those 13 bytes and continues the
/// stream. A resumed run keeps the text up to the checkpoint's length
/// ([`Self::len`]) and compresses it again frame by frame, as the first
/// run did, so that the file is byte for byte the one an uninterrupted run
/// writes.
pub struct DumpWriter {
    file: BufWriter<File>,
    gz: Option<GzState>,
    /// text written so far (uncompressed bytes)
    len: u64,
}

/// The open deflate stream of a gzipped dump.
struct GzState {
    comp: flate2::Compress,
    crc: flate2::Crc,
    /// where the closing empty block and trailer start
    tail_at: u64,
}

/// The gzip header of a dump (no name, time 0: reproducible bytes).
const GZ_HEADER: [u8; 10] = [0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff];

impl DumpWriter {
    /// Creates `path` (gzipped if `gzip`).
    pub fn create(path: &Path, gzip: bool) -> io::Result<Self> {
        let mut file = BufWriter::new(File::create(path)?);
        let gz = if gzip {
            file.write_all(&GZ_HEADER)?;
            Some(GzState {
                comp: flate2::Compress::new(flate2::Compression::fast(), false),
                crc: flate2::Crc::new(),
                tail_at: GZ_HEADER.len() as u64,
            })
        } else {
            None
        };
        Ok(Self { file, gz, len: 0 })
    }

    /// Continues the dump at `path` of a run resumed from a checkpoint that
    /// recorded `len` bytes of dump text: what lies beyond (frames written
    /// after the checkpoint) is cut off, and new frames are appended.
    pub fn resume(path: &Path, gzip: bool, len: u64) -> io::Result<Self> {
        let short = |have: u64| {
            io::Error::other(format!(
                "{}: {have} bytes of dump, fewer than the {len} the checkpoint recorded",
                path.display()
            ))
        };
        if !gzip {
            let f = File::options().read(true).write(true).open(path)?;
            let have = f.metadata()?.len();
            if have < len {
                return Err(short(have));
            }
            f.set_len(len)?;
            let mut file = BufWriter::new(f);
            use std::io::Seek as _;
            file.seek(io::SeekFrom::Start(len))?;
            return Ok(Self {
                file,
                gz: None,
                len,
            });
        }
        // the text up to the checkpoint (a run killed while writing leaves
        // a stream without its end: read what decodes)
        let mut text = Vec::new();
        {
            use std::io::Read as _;
            let mut d =
                flate2::read::GzDecoder::new(io::BufReader::new(File::open(path)?)).take(len);
            let mut buf = [0u8; 1 << 16];
            loop {
                match d.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => text.extend_from_slice(&buf[..n]),
                    Err(_) => break,
                }
            }
        }
        if (text.len() as u64) < len {
            return Err(short(text.len() as u64));
        }
        let mut w = Self::create(path, true)?;
        // the frames as the first run wrote them, each starting a line
        // with "ITEM: TIME"
        let mut start = 0;
        let marker = b"ITEM: TIME\n";
        let mut k = marker.len();
        while start < text.len() {
            let next = loop {
                if k >= text.len() {
                    break text.len();
                }
                if text[k - 1] == b'\n' && text[k..].starts_with(marker) {
                    break k;
                }
                k += 1;
            };
            w.append(&text[start..next])?;
            start = next;
            k = next + marker.len();
        }
        Ok(w)
    }

    /// Bytes of dump text written so far (the end of the last complete
    /// frame).
    pub fn len(&self) -> u64 {
        self.len
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends the text of one frame and flushes it.
    fn append(&mut self, text: &[u8]) -> io::Result<()> {
        match &mut self.gz {
            None => self.file.write_all(text)?,
            Some(g) => {
                use std::io::Seek as _;
                self.file.seek(io::SeekFrom::Start(g.tail_at))?;
                let mut out = Vec::with_capacity(text.len() / 3 + 64);
                let mut input = text;
                loop {
                    out.reserve(input.len() / 2 + 4096);
                    let before = g.comp.total_in();
                    g.comp
                        .compress_vec(input, &mut out, flate2::FlushCompress::Sync)
                        .map_err(io::Error::other)?;
                    input = &input[(g.comp.total_in() - before) as usize..];
                    if input.is_empty() && out.len() < out.capacity() {
                        break;
                    }
                }
                g.crc.update(text);
                self.file.write_all(&out)?;
                g.tail_at += out.len() as u64;
                // an empty final stored block, then the trailer
                self.file.write_all(&[0x01, 0x00, 0x00, 0xff, 0xff])?;
                self.file.write_all(&g.crc.sum().to_le_bytes())?;
                self.file.write_all(&g.crc.amount().to_le_bytes())?;
            }
        }
        self.file.flush()?;
        self.len += text.len() as u64;
        Ok(())
    }

    /// Appends one frame and flushes it.
    pub fn write<D: Dim>(&mut self, f: &Frame<'_, D>) -> io::Result<()> {
        let p = f.particles;
        let mut s = String::with_capacity(100 * p.len() + 200);
        use std::fmt::Write as _;
        let (lo, hi) = (f.box_min.to_array3(), f.box_max.to_array3());
        let zr = if D::DIM == 2 {
            p.max_radius().max(f64::MIN_POSITIVE)
        } else {
            0.0
        };
        let _ = writeln!(
            s,
            "ITEM: TIME\n{:e}\nITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{}",
            f.time,
            f.step,
            p.len()
        );
        let _ = writeln!(
            s,
            "ITEM: BOX BOUNDS ff ff {}",
            if D::DIM == 2 { "pp" } else { "ff" }
        );
        let _ = writeln!(s, "{:e} {:e}\n{:e} {:e}", lo[0], hi[0], lo[1], hi[1]);
        if D::DIM == 2 {
            let _ = writeln!(s, "{:e} {:e}", -zr, zr);
        } else {
            let _ = writeln!(s, "{:e} {:e}", lo[2], hi[2]);
        }
        let _ = writeln!(
            s,
            "ITEM: ATOMS id type x y z radius mass vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz"
        );
        for i in id_order(p) {
            let [x, y, z] = p.pos[i].to_array3();
            let [vx, vy, vz] = p.vel[i].to_array3();
            let [wx, wy, wz] = crate::math::Angular::to_array3(p.omega[i]);
            let [fx, fy, fz] = p.force[i].to_array3();
            let [tx, ty, tz] = crate::math::Angular::to_array3(p.torque[i]);
            // LAMMPS ids and types start at 1
            let _ = writeln!(
                s,
                "{} {} {x:e} {y:e} {z:e} {:e} {:e} {vx:e} {vy:e} {vz:e} {wx:e} {wy:e} {wz:e} {fx:e} {fy:e} {fz:e} {tx:e} {ty:e} {tz:e}",
                p.id[i] + 1,
                p.kind[i] + 1,
                p.radius[i],
                p.mass[i]
            );
        }
        self.append(s.as_bytes())
    }

    /// Flushes the file.
    pub fn finish(mut self) -> io::Result<()> {
        self.file.flush()
    }
}

/// Column header of a CSV state snapshot in `D` dimensions.
pub fn snapshot_header(dim: usize) -> &'static str {
    if dim == 2 {
        "x,y,vx,vy,wz,radius,mass,type,frozen,id"
    } else {
        "x,y,z,vx,vy,vz,wx,wy,wz,radius,mass,type,frozen,id"
    }
}

/// A CSV snapshot of the particles in id order (exact floats; angular
/// velocity about z in 2D), readable as a scenario's `source = "csv"`
/// particle source.
pub fn snapshot_csv<D: Dim>(p: &Particles<D>) -> Vec<u8> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(150 * p.len() + 80);
    let _ = writeln!(s, "{}", snapshot_header(D::DIM));
    for i in id_order(p) {
        let x = p.pos[i].to_array3();
        let v = p.vel[i].to_array3();
        for c in x.iter().take(D::DIM).chain(v.iter().take(D::DIM)) {
            let _ = write!(s, "{c:e},");
        }
        let w = crate::math::Angular::to_array3(p.omega[i]);
        for c in if D::DIM == 2 { &w[2..] } else { &w[..] } {
            let _ = write!(s, "{c:e},");
        }
        let _ = writeln!(
            s,
            "{:e},{:e},{},{},{}",
            p.radius[i],
            p.mass[i],
            p.kind[i],
            u8::from(p.frozen[i]),
            p.id[i]
        );
    }
    s.into_bytes()
}
