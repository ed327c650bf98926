//! ParaView, OVITO and CSV outputs, read back by independent readers: the
//! VTK library (Python `vtk`) and OVITO's Python module, run as
//! subprocesses (`AREIA_PYTHON`, default `python3`; `.ci/run` installs both
//! in a virtual environment). Where the readers are missing the reader tests
//! fail under CI (`CI` set) and are skipped, loudly, elsewhere.

use std::path::{Path, PathBuf};
use std::process::Command;

use areia::prelude::*;
use areia::run::run;
use areia::scenario::{AnyScenario, Setup, load_str};

const SCENARIO: &str = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.2, 0.2]
[time]
dt = 1e-5
steps = 2000
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
[[walls]]
kind = "plane"
point = [0.0, 0.15]
normal = [0.0, -1.0]
[[particles]]
source = "lattice"
origin = [0.05, 0.01]
counts = [8, 4]
radius = 0.005
density = 2500.0
mass_model = "sphere"
velocity = [0.3, 0.0]
type = 2
[output]
every = 100
formats = ["vtk", "dump", "csv"]
files_every = 500
"#;

fn setup2(text: &str) -> Setup<D2> {
    let AnyScenario::D2(s) = load_str(text, "outputs.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    s
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("areia-outputs-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The Python that has the readers, or None (and why).
fn python(module: &str) -> Option<String> {
    let py = std::env::var("AREIA_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    if std::env::var_os("CI").is_some() {
        panic!("{py} cannot import {module}: .ci/run must install it (pip install vtk ovito)");
    }
    skipped(&format!(
        "{py} cannot import {module}; set AREIA_PYTHON to a Python with vtk and ovito"
    ));
    None
}

fn reader(py: &str, script: &str, arg: &Path) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(script);
    let o = Command::new(py).arg(path).arg(arg).output().unwrap();
    assert!(
        o.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The last CSV snapshot as areia wrote it: the reference the readers are
/// compared with (its floats are exact).
fn snapshot(dir: &Path, step: u64) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join(format!("state_{step:08}.csv"))).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), areia::output::snapshot_header(2));
    lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

#[test]
fn paraview_files_read_by_vtk() {
    let dir = tmp("vtk");
    run(setup2(SCENARIO), Some(&dir), |_, _| {}).unwrap();
    let Some(py) = python("vtk") else { return };
    let v = reader(&py, "check_vtk.py", &dir);
    // the .pvd lists every output step with its time
    let files: Vec<String> = v["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        files,
        (0..=4)
            .map(|k| format!("particles_{:08}.vtp", 500 * k))
            .collect::<Vec<_>>()
    );
    let times: Vec<f64> = v["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    assert_eq!(
        times,
        (0..=4).map(|k| (500 * k) as f64 * 1e-5).collect::<Vec<_>>()
    );
    assert!(
        v["counts"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c.as_f64().unwrap() == 32.0)
    );
    assert_eq!(v["verts"].as_f64().unwrap(), 32.0);
    // every array of the last dataset equals areia's snapshot, exactly
    let snap = snapshot(&dir, 2000);
    let pts = v["points"].as_array().unwrap();
    let vel = v["velocity"].as_array().unwrap();
    for (i, row) in snap.iter().enumerate() {
        let p = pts[i].as_array().unwrap();
        assert_eq!(
            (
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap()
            ),
            (row[0], row[1], 0.0),
            "position {i}"
        );
        let u = vel[i].as_array().unwrap();
        assert_eq!(
            (u[0].as_f64().unwrap(), u[1].as_f64().unwrap()),
            (row[2], row[3]),
            "velocity {i}"
        );
        assert_eq!(v["radius"].as_array().unwrap()[i].as_f64().unwrap(), row[5]);
        assert_eq!(v["type"].as_array().unwrap()[i].as_f64().unwrap(), row[7]);
        assert_eq!(v["frozen"].as_array().unwrap()[i].as_f64().unwrap(), row[8]);
        assert_eq!(v["id"].as_array().unwrap()[i].as_f64().unwrap(), row[9]);
    }
    // 4 box sides and one plane: five segments
    assert_eq!(v["wall_cells"].as_f64().unwrap(), 5.0);
}

#[test]
fn dumps_read_by_ovito() {
    for gz in [false, true] {
        let dir = tmp(if gz { "dumpgz" } else { "dump" });
        let text = if gz {
            SCENARIO.replace("\"dump\"", "\"dump.gz\"")
        } else {
            SCENARIO.to_string()
        };
        run(setup2(&text), Some(&dir), |_, _| {}).unwrap();
        let Some(py) = python("ovito") else { return };
        let file = dir.join(if gz {
            "dump.lammpstrj.gz"
        } else {
            "dump.lammpstrj"
        });
        let v = reader(&py, "check_dump.py", &file);
        assert_eq!(v["frames"].as_f64().unwrap(), 5.0);
        assert_eq!(v["n"].as_f64().unwrap(), 32.0);
        let snap = snapshot(&dir, 2000);
        for (i, row) in snap.iter().enumerate() {
            assert_eq!(
                v["id"].as_array().unwrap()[i].as_f64().unwrap(),
                row[9] + 1.0,
                "LAMMPS ids start at 1"
            );
            // OVITO keeps radii in single precision
            let r = v["radius"].as_array().unwrap()[i].as_f64().unwrap();
            assert!((r / row[5] - 1.0).abs() < 1e-7, "radius {r}");
            // OVITO's text parser rounds some decimals one ulp off
            let ulps = |a: f64, b: f64| (a - b).abs() <= 2.0 * f64::EPSILON * b.abs();
            let u = v["velocity"].as_array().unwrap()[i].as_array().unwrap();
            let p = v["position"].as_array().unwrap()[i].as_array().unwrap();
            assert!(
                ulps(u[0].as_f64().unwrap(), row[2]) && ulps(u[1].as_f64().unwrap(), row[3]),
                "velocity {i}"
            );
            assert!(
                ulps(p[0].as_f64().unwrap(), row[0]) && ulps(p[1].as_f64().unwrap(), row[1]),
                "position {i}"
            );
        }
    }
}

/// The contact network (force chains) read by VTK: one line per touching
/// contact, as many as the diagnostics count, from the centre of `id_a`
/// (exactly the snapshot's position) to its partner; each force is its
/// normal part along that line plus a tangential part across it, and the
/// overlap is what the line's length leaves of the radii.
#[test]
fn force_chains_read_by_vtk() {
    let text = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.1]
[time]
dt = 2e-5
steps = 10000
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.3
friction = 0.5
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "lattice"
origin = [0.005, 0.005, 0.0001]
counts = [5, 5, 3]
radius = 0.005
density = 2500.0
velocity = [0.1, 0.05, 0.0]
[output]
every = 2500
formats = ["contacts", "csv"]
"#;
    let AnyScenario::D3(setup) = load_str(text, "chains.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    let dir = tmp("contacts");
    run(setup, Some(&dir), |_, _| {}).unwrap();
    let Some(py) = python("vtk") else { return };
    let v = reader(&py, "check_contacts.py", &dir);
    let files: Vec<&str> = (v["files"].as_array().unwrap().iter())
        .map(|f| f.as_str().unwrap())
        .collect();
    assert_eq!(
        files,
        (0..=4)
            .map(|k| format!("contacts_{:08}.vtp", 2500 * k))
            .collect::<Vec<_>>()
    );
    let diag = areia::output::read_diagnostics(&dir.join("diagnostics.csv")).unwrap();
    let last = diag.last().unwrap();
    assert_eq!(last.step, 10000);
    let n = v["lines"].as_u64().unwrap() as usize;
    assert!(n > 50, "a settled bed has contacts: {n}");
    assert_eq!(n, last.contacts);
    assert_eq!(v["cells"].as_u64().unwrap() as usize, n);
    // the snapshot of the same step, by id (x, y, z, vx, vy, vz, wx, wy, wz, radius, ...)
    let state = std::fs::read_to_string(dir.join("state_00010000.csv")).unwrap();
    let rows: Vec<Vec<f64>> = (state.lines().skip(1))
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let f3 = |name: &str, k: usize| -> glam::DVec3 {
        let a = v[name].as_array().unwrap()[k].as_array().unwrap();
        glam::DVec3::new(
            a[0].as_f64().unwrap(),
            a[1].as_f64().unwrap(),
            a[2].as_f64().unwrap(),
        )
    };
    let f1 = |name: &str, k: usize| v[name].as_array().unwrap()[k].as_f64().unwrap();
    let mut walls = 0;
    let mut prev = (-1, i64::MIN);
    for k in 0..n {
        let (ia, ib) = (f1("id_a", k) as i64, f1("id_b", k) as i64);
        assert!((ia, ib) > prev, "sorted by (id_a, id_b)");
        prev = (ia, ib);
        let end = |e: usize| {
            let p = v["ends"].as_array().unwrap()[k].as_array().unwrap()[e]
                .as_array()
                .unwrap();
            glam::DVec3::new(
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            )
        };
        let (xa, xb) = (end(0), end(1));
        let ra = &rows[ia as usize];
        assert_eq!(
            xa,
            glam::DVec3::new(ra[0], ra[1], ra[2]),
            "line {k} starts at particle {ia}"
        );
        let len = (xb - xa).length();
        let expected = if ib < 0 {
            walls += 1;
            ra[9] - len
        } else {
            let rb = &rows[ib as usize];
            assert_eq!(xb, glam::DVec3::new(rb[0], rb[1], rb[2]));
            ra[9] + rb[9] - len
        };
        let overlap = f1("overlap", k);
        assert!(overlap > 0.0);
        assert!(
            (overlap - expected).abs() <= 1e-15,
            "overlap {overlap} vs {expected}"
        );
        let nrm = (xb - xa) / len;
        let (force, t) = (f3("force", k), f3("tangential_force", k));
        assert!(t.dot(nrm).abs() <= 1e-9 * t.length().max(1e-300));
        let rebuilt = nrm * -f1("normal_force", k) + t;
        assert!(
            (force - rebuilt).length() <= 1e-12 * force.length(),
            "line {k}: {force} vs {rebuilt}"
        );
        let point = f3("point", k);
        assert!((point - xa).length() <= ra[9]);
    }
    assert!(walls >= 25, "the floor carries the bottom layer: {walls}");
}

/// A CSV snapshot seeds a new run: the particles come back exactly.
#[test]
fn csv_snapshot_round_trips_into_a_new_run() {
    let dir = tmp("csv");
    run(setup2(SCENARIO), Some(&dir), |_, _| {}).unwrap();
    let text = format!(
        "{}\n[[particles]]\nsource = \"csv\"\nfile = \"state_00002000.csv\"\noverlap_tolerance = 0.05\n",
        SCENARIO.split("[[particles]]").next().unwrap()
    );
    let AnyScenario::D2(s) = load_str(&text, "seeded.toml", &dir).unwrap() else {
        panic!()
    };
    let snap = snapshot(&dir, 2000);
    assert_eq!(s.particles.len(), snap.len());
    for (i, row) in snap.iter().enumerate() {
        assert_eq!(s.particles.pos[i], glam::DVec2::new(row[0], row[1]));
        assert_eq!(s.particles.vel[i], glam::DVec2::new(row[2], row[3]));
        assert_eq!(
            (s.particles.radius[i], s.particles.mass[i]),
            (row[5], row[6])
        );
        assert_eq!(s.particles.kind[i], 2);
    }
    // and it runs
    let mut sim = s.simulation().unwrap();
    sim.run(100).unwrap();
}

/// Says that a check was skipped where the test summary shows it: written
/// to the process's stderr directly, which the test harness does not
/// capture (it captures `println!`/`eprintln!` of passing tests only).
fn skipped(why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED ({}): {why}", module_path!());
}

/// The coarse-grained fields read by VTK as image data: the grid the
/// scenario asks for (cell centres across the box), and every array
/// exactly (bit for bit) the fields of the same state computed in
/// memory; one dataset per state-file output, listed in fields.pvd.
#[test]
fn coarse_grained_fields_read_by_vtk() {
    let text = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.05, 0.08]
[time]
dt = 2e-5
steps = 4000
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.3
friction = 0.5
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "lattice"
origin = [0.005, 0.005, 0.0001]
counts = [5, 4, 3]
radius = 0.005
density = 2500.0
velocity = [0.1, 0.05, 0.0]
[output]
every = 1000
formats = ["fields"]
fields_width = 0.02
fields_spacing = 0.004
"#;
    let load = || {
        let AnyScenario::D3(setup) = load_str(text, "fields.toml", Path::new(".")).unwrap() else {
            panic!()
        };
        setup
    };
    let dir = tmp("fields");
    run(load(), Some(&dir), |_, _| {}).unwrap();
    // the same state in memory
    let mut sim = load().simulation().unwrap();
    sim.run(4000).unwrap();
    let spec = areia::cg::CgSpec {
        kernel: areia::cg::Kernel::Lucy,
        width: 0.02,
        spacing: 0.004,
    };
    let f = areia::cg::fields(&sim, &spec).unwrap();
    assert_eq!(f.grid.dims, [15, 13, 20]);
    let Some(py) = python("vtk") else { return };
    let v = reader(&py, "check_fields.py", &dir);
    let files: Vec<&str> = (v["files"].as_array().unwrap().iter())
        .map(|f| f.as_str().unwrap())
        .collect();
    assert_eq!(
        files,
        (0..=4)
            .map(|k| format!("fields_{:08}.vti", 1000 * k))
            .collect::<Vec<_>>()
    );
    let nums = |name: &str| -> Vec<f64> {
        (v[name].as_array().unwrap().iter())
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    assert_eq!(nums("dims"), f.grid.dims.map(|n| n as f64).to_vec());
    assert_eq!(nums("origin"), f.grid.origin.to_vec());
    assert_eq!(nums("spacing"), f.grid.spacing.to_vec());
    let tensor = |t: &[[[f64; 3]; 3]]| -> Vec<f64> {
        t.iter().flat_map(|m| m.iter().flatten().copied()).collect()
    };
    let total: Vec<[[f64; 3]; 3]> = (0..f.grid.len()).map(|k| f.stress(k)).collect();
    assert_eq!(nums("density"), f.density);
    assert!(
        f.density.iter().any(|&r| r > 100.0),
        "the bed is in the grid"
    );
    assert_eq!(nums("solid_fraction"), f.solid_fraction);
    assert_eq!(nums("temperature"), f.temperature);
    assert_eq!(
        nums("velocity"),
        f.velocity.iter().flatten().copied().collect::<Vec<_>>()
    );
    assert_eq!(nums("stress"), tensor(&total));
    assert_eq!(nums("contact_stress"), tensor(&f.contact));
    assert_eq!(nums("kinetic_stress"), tensor(&f.kinetic));
}
