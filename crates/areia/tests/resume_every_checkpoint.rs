//! A resumed run is byte-identical to the uninterrupted one, from **every**
//! checkpoint of a run with escapes (the largest particle among them, so
//! that R_max changes), analytic walls, damping and several pair-list
//! rebuilds between checkpoints; on one thread and, at a size that takes
//! the parallel paths, on two; in 2D and 3D. Each interrupted run is
//! stopped abruptly after its checkpoint, with more rows, dump frames and
//! state files written beyond it (as a SIGKILL leaves a folder), then
//! resumed; every file of its folder is compared with the uninterrupted
//! run's, byte for byte.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use areia::checkpoint::{AnyCheckpoint, Checkpoint, load};
use areia::math::{D2, D3, Dim};
use areia::run::{checkpoint_path, run_resumed, run_with};
use areia::scenario::{AnyScenario, Setup, load_str};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("areia-every-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Every file under `dir`, by relative path.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_path_buf();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

struct Case {
    name: &'static str,
    text: String,
    threads: usize,
    steps: u64,
    checkpoint_every: u64,
    /// steps beyond the checkpoint run before the "kill" (a diagnostics row)
    beyond: u64,
    /// friction and rolling resistance dissipate (contact history matters)
    frictional: bool,
    /// particles escape (R_max changes); a closed box has none
    escapes: bool,
}

/// Picks the dimension out of a loaded scenario or checkpoint.
trait Pick: Dim {
    fn setup(a: AnyScenario) -> Setup<Self>;
    fn checkpoint(a: AnyCheckpoint) -> Checkpoint<Self>;
}

impl Pick for D2 {
    fn setup(a: AnyScenario) -> Setup<Self> {
        let AnyScenario::D2(s) = a else { panic!("2D") };
        s
    }
    fn checkpoint(a: AnyCheckpoint) -> Checkpoint<Self> {
        let AnyCheckpoint::D2(c) = a else {
            panic!("2D")
        };
        *c
    }
}

impl Pick for D3 {
    fn setup(a: AnyScenario) -> Setup<Self> {
        let AnyScenario::D3(s) = a else { panic!("3D") };
        s
    }
    fn checkpoint(a: AnyCheckpoint) -> Checkpoint<Self> {
        let AnyCheckpoint::D3(c) = a else {
            panic!("3D")
        };
        *c
    }
}

fn check<D: Pick>(case: &Case) {
    let setup = || D::setup(load_str(&case.text, "every.toml", Path::new(".")).unwrap());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(case.threads)
        .build()
        .unwrap();
    pool.install(|| {
        let reference = tmp(&format!("{}-ref", case.name));
        let s = run_with(setup(), None, Some(&reference), None, |_, _| {}).unwrap();
        assert!(s.error.is_none(), "{:?}", s.error);
        assert_eq!(s.steps, case.steps);
        assert_eq!(
            s.escaped > 0,
            case.escapes,
            "{}: particles escape",
            case.name
        );
        if case.frictional {
            let e = s.last.energies;
            assert!(
                e.friction > 0.0 && e.rolling_dissipated > 0.0 && e.rotational > 0.0,
                "{}: frictional, rolling contacts ({e:?})",
                case.name
            );
        }
        let checkpoints = case.steps / case.checkpoint_every - 1;
        assert!(
            s.list_builds > 2 * (checkpoints + 1),
            "{}: several rebuilds between checkpoints ({} builds)",
            case.name,
            s.list_builds
        );
        let want = files(&reference);
        assert!(want.len() > 8, "{}: {:?}", case.name, want.keys());
        for k in 1..=checkpoints {
            let c = k * case.checkpoint_every;
            let dir = tmp(&format!("{}-{c}", case.name));
            // killed after the checkpoint at step c, with output beyond it
            let kill = c + case.beyond;
            let killed = catch_unwind(AssertUnwindSafe(|| {
                run_with(setup(), None, Some(&dir), None, |row, _| {
                    if row.step == kill {
                        panic!("killed at step {kill} (on purpose)");
                    }
                })
            }));
            assert!(killed.is_err());
            let ckp = D::checkpoint(load(&checkpoint_path(&dir)).unwrap());
            assert_eq!(ckp.state.step(), c);
            let (setup_r, state, tally) = ckp.into_parts();
            let r = run_resumed(setup_r, state, tally, Some(&dir), None, |_, _| {}).unwrap();
            assert_eq!(r.steps, case.steps);
            let got = files(&dir);
            assert_eq!(
                got.keys().collect::<Vec<_>>(),
                want.keys().collect::<Vec<_>>(),
                "{}: resumed at {c}: the same files",
                case.name
            );
            for (name, bytes) in &want {
                assert!(
                    got[name] == *bytes,
                    "{}: resumed at step {c}: {} differs",
                    case.name,
                    name.display()
                );
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
        let _ = std::fs::remove_dir_all(&reference);
    });
}

/// The run of issue 14, smaller: a damped hexagonal block and a random
/// polydisperse rain in a box open at x_max, and one large fast particle
/// that leaves through it early (R_max drops).
fn scenario_2d(
    counts: [u32; 2],
    [width, height]: [f64; 2],
    steps: u64,
    every: u64,
    ckp: u64,
) -> String {
    format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [{width}, {height}]
[time]
dt = 5e-6
steps = {steps}
[contact.particle]
law = "linear"
k_r = 2e4
gamma_n = 50.0
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "y_min", "y_max"]
[[particles]]
source = "lattice"
lattice = "hexagonal"
origin = [0.02, 0.03]
counts = [{nx}, {ny}]
radius = 0.005
density = 2500.0
mass_model = "sphere"
velocity = [0.4, 0.0]
[[particles]]
source = "random"
region_min = [0.02, {ry0}]
region_max = [{rx}, {ry1}]
count = 60
radius_range = [0.003, 0.006]
seed = 7
density = 2500.0
mass_model = "sphere"
velocity = [2.0, 0.0]
[[particles]]
source = "list"
particles = [{{ pos = [{bx}, {by}], vel = [3.0, 0.0] }}]
radius = 0.009
density = 2500.0
mass_model = "sphere"
[output]
every = {every}
formats = ["csv", "dump.gz", "vtk", "contacts", "fields"]
fields_width = 0.02
fields_spacing = 0.01
stress_bins = 5
files_every = {files}
checkpoint_every = {ckp}
"#,
        nx = counts[0],
        ny = counts[1],
        rx = width - 0.02,
        ry0 = height - 0.1,
        ry1 = height - 0.02,
        by = height - 0.15,
        bx = width - 0.025,
        files = 2 * every,
    )
}

fn scenario_3d() -> String {
    r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.12, 0.06, 0.1]
[time]
dt = 5e-6
steps = 6000
[contact.particle]
law = "hertz"
youngs_modulus = 5e6
poisson_ratio = 0.3
gamma_n = 30.0
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "y_min", "y_max", "z_min"]
[[particles]]
source = "random"
region_min = [0.005, 0.005, 0.005]
region_max = [0.09, 0.055, 0.09]
count = 300
radius_range = [0.002, 0.004]
seed = 11
density = 2500.0
velocity = [0.5, 0.0, 0.0]
[[particles]]
source = "list"
particles = [{ pos = [0.1, 0.03, 0.05], vel = [2.0, 0.0, 0.0] }]
radius = 0.006
density = 2500.0
[output]
every = 250
formats = ["csv", "dump", "vtk"]
files_every = 500
checkpoint_every = 1000
"#
    .to_string()
}

/// A frictional variant: periodic along x, walls at y and z_min (the floor
/// a shaking belt: it oscillates along z and slides along x), friction,
/// rolling and twisting resistance with history, Hertz–Mindlin from
/// materials, particles escaping through the top.
fn scenario_3d_frictional() -> String {
    r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.08, 0.06, 0.1]
periodic = ["x"]
[time]
dt = 5e-6
steps = 6000
[contact.particle]
law = "hertz"
rolling = "sds"
k_roll = 500.0
gamma_roll = 0.01
twisting = "marshall"
[[materials]]
name = "glass"
youngs_modulus = 5e6
poisson_ratio = 0.45
restitution = 0.5
friction = 0.5
rolling_friction = 0.1
density = 2500.0
[body_forces]
gravity = [1.0, 0.0, -9.81]
[[walls]]
kind = "box"
sides = ["y_min", "y_max"]
[[walls]]
kind = "box"
sides = ["z_min"]
amplitude = [0.0, 0.0, 0.001]
frequency = 40.0
velocity = [0.05, 0.0, 0.0]
[[particles]]
source = "random"
region_min = [0.0, 0.005, 0.005]
region_max = [0.08, 0.055, 0.08]
count = 300
radius_range = [0.002, 0.004]
seed = 5
velocity = [0.3, 0.1, -0.2]
angular_velocity = [10.0, -5.0, 3.0]
[[particles]]
source = "list"
particles = [{ pos = [0.04, 0.03, 0.09], vel = [0.0, 0.0, 3.0] }, { pos = [0.02, 0.03, 0.092], vel = [0.5, 0.0, 2.0] }]
radius = 0.005
[output]
every = 250
formats = ["csv", "dump.gz", "vtk", "contacts"]
stress_axis = "z"
stress_bins = 8
files_every = 500
checkpoint_every = 1000
"#
    .to_string()
}

/// A servo lid (2D): frictional discs on a hexagonal lattice, no gravity,
/// under a lid that comes down at its speed limit and then holds 100 N/m:
/// the lid's position, velocity and measured load are state the
/// checkpoint must carry (they follow the loads, not a formula).
fn scenario_2d_servo() -> String {
    r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.0625]
[time]
dt = 2e-6
steps = 8000
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.3
friction = 0.4
rolling = "sds"
rolling_friction = 0.1
k_roll = 10.0
gamma_roll = 0.0001
[[walls]]
kind = "box"
sides = ["x_min", "x_max", "y_min"]
[[walls]]
kind = "box"
sides = ["y_max"]
pressure = 100.0
max_speed = 0.5
gain = 2.0
[[particles]]
source = "lattice"
lattice = "hexagonal"
origin = [0.004, 0.004]
counts = [11, 8]
spacing = 0.008
radius = 0.004
density = 2500.0
mass_model = "sphere"
velocity_jitter = 0.05
seed = 2
[output]
every = 250
formats = ["csv", "dump", "contacts", "fields"]
fields_kernel = "gaussian"
fields_width = 0.006
stress_bins = 4
files_every = 500
checkpoint_every = 1000
"#
    .to_string()
}

/// A turning polyline drum (2D): 48 segments about the origin turning at
/// 10 rad/s, frictional discs with rolling resistance falling inside it:
/// the drum's place follows the time, the rebuild test its turn since
/// the last build (state the checkpoint must carry).
fn scenario_2d_turning() -> String {
    let pts: Vec<String> = (0..48)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 48.0;
            format!("[{:e}, {:e}]", 0.04 * a.cos(), 0.04 * a.sin())
        })
        .collect();
    format!(
        r#"
dimension = 2
[box]
min = [-0.045, -0.045]
max = [0.045, 0.045]
[time]
dt = 5e-6
steps = 6000
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.5
friction = 0.5
rolling = "sds"
rolling_friction = 0.1
k_roll = 10.0
gamma_roll = 0.0001
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "polyline"
points = [{}]
closed = true
axis_point = [0.0, 0.0]
angular_velocity = 10.0
[[particles]]
source = "random"
region_min = [-0.025, -0.035]
region_max = [0.025, 0.02]
count = 80
radius_range = [0.0015, 0.002]
density = 2500.0
mass_model = "sphere"
velocity = [0.0, -0.3]
seed = 9
[output]
every = 250
formats = ["csv", "contacts"]
files_every = 500
checkpoint_every = 1000
"#,
        pts.join(", ")
    )
}

/// Rigid bodies of frozen particles (2D, periodic in x): a rough floor of
/// frozen discs sliding and oscillating through the periodic faces, and a
/// turning paddle of frozen discs, frictional discs between them: the
/// bodies are placed by the time from their anchors less their shifts
/// through the periodic faces (state the checkpoint carries).
fn scenario_2d_bodies() -> String {
    let paddle: Vec<String> = (-4..=4)
        .map(|k| format!("{{ pos = [{:e}, 0.02] }}", 0.05 + 0.004 * k as f64))
        .collect();
    format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.06]
periodic = ["x"]
[time]
dt = 5e-6
steps = 6000
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 2e4
restitution = 0.5
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
sides = ["y_max"]
[[particles]]
source = "lattice"
lattice = "square"
origin = [0.0, 0.0]
counts = [20, 1]
spacing = 0.005
radius = 0.0025
density = 2500.0
mass_model = "sphere"
frozen = true
velocity = [0.5, 0.0]
amplitude = [0.0, 0.0005]
frequency = 30.0
[[particles]]
source = "list"
particles = [{}]
radius = 0.002
density = 2500.0
mass_model = "sphere"
frozen = true
angular_velocity = [40.0]
[[particles]]
source = "random"
region_min = [0.0, 0.0065]
region_max = [0.1, 0.0135]
count = 20
velocity = [0.0, -0.2]
radius_range = [0.0015, 0.002]
density = 2500.0
mass_model = "sphere"
seed = 4
[output]
every = 250
formats = ["csv", "contacts"]
files_every = 500
checkpoint_every = 1000
"#,
        paddle.join(", ")
    )
}

#[test]
fn every_checkpoint_2d_rigid_bodies() {
    check::<D2>(&Case {
        name: "2d-bodies",
        text: scenario_2d_bodies(),
        threads: 1,
        steps: 6000,
        checkpoint_every: 1000,
        beyond: 500,
        frictional: false,
        escapes: false,
    });
}

#[test]
fn every_checkpoint_2d_turning_drum() {
    check::<D2>(&Case {
        name: "2d-turning",
        text: scenario_2d_turning(),
        threads: 1,
        steps: 6000,
        checkpoint_every: 1000,
        beyond: 500,
        frictional: true,
        escapes: false,
    });
}

#[test]
fn every_checkpoint_2d_servo() {
    // the lid reaches the discs and loads them within the run
    let text = scenario_2d_servo();
    let mut sim = D2::setup(load_str(&text, "servo.toml", Path::new(".")).unwrap())
        .into_simulation()
        .unwrap();
    sim.run(8000).unwrap();
    let load = sim.params().walls[3].servo.unwrap().load;
    assert!(load > 1.0, "the lid carries {load} N at the end");
    check::<D2>(&Case {
        name: "2d-servo",
        text,
        threads: 1,
        steps: 8000,
        checkpoint_every: 1000,
        beyond: 500,
        frictional: true,
        escapes: false,
    });
}

#[test]
fn every_checkpoint_3d_frictional() {
    check::<D3>(&Case {
        name: "3d-friction",
        text: scenario_3d_frictional(),
        threads: 1,
        steps: 6000,
        checkpoint_every: 1000,
        beyond: 500,
        frictional: true,
        escapes: true,
    });
}

#[test]
fn every_checkpoint_2d_one_thread() {
    check::<D2>(&Case {
        name: "2d-1t",
        text: scenario_2d([20, 12], [0.3, 0.3], 24000, 500, 2000),
        threads: 1,
        steps: 24000,
        checkpoint_every: 2000,
        beyond: 1000,
        frictional: false,
        escapes: true,
    });
}

#[test]
fn every_checkpoint_2d_two_threads_parallel_paths() {
    let text = scenario_2d([100, 85], [1.2, 1.0], 3000, 250, 500);
    let s = D2::setup(load_str(&text, "every.toml", Path::new(".")).unwrap());
    assert!(s.particles.mobile_count() >= areia::sim::PARALLEL_MIN);
    check::<D2>(&Case {
        name: "2d-2t",
        text,
        threads: 2,
        steps: 3000,
        checkpoint_every: 500,
        beyond: 250,
        frictional: false,
        escapes: true,
    });
}

#[test]
fn every_checkpoint_3d_one_thread() {
    check::<D3>(&Case {
        name: "3d-1t",
        text: scenario_3d(),
        threads: 1,
        steps: 6000,
        checkpoint_every: 1000,
        beyond: 500,
        frictional: false,
        escapes: true,
    });
}
