//! A system cut into subdomains gives the undivided system's particle
//! states bit for bit (`areia::domain`): the report's block drop (no skin,
//! a list build and an exchange at every step), the same with a skin and
//! walls of frozen particles, a spray escaping through the box, the
//! frictional periodic chute with rolling and twisting resistance, and the
//! Hertz bed under LIGGGHTS's history rule; on grids of 2 to 9 subdomains
//! cut along one, two and three axes. Every comparison checks that
//! particles did change owner during the run, and that no contact history
//! seen by two subdomains differed between them.

use std::path::Path;

use areia::domain::{BALANCE_THRESHOLD, run_in_threads};
use areia::prelude::*;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Energies;

fn scenario(name: &str, edits: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(name),
    )
    .unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name} has {from:?}");
        text = text.replace(from, to);
    }
    text
}

fn bits<V: Vector>(v: V) -> Vec<u64> {
    (0..V::DIM).map(|a| v.get(a).to_bits()).collect()
}

/// Runs the whole system and its decompositions (one thread per
/// subdomain), and compares every particle's position, velocity, ω and
/// force bit for bit at the end, and the escapes; each grid with planes
/// equally spaced that never move and with planes that follow the
/// particles ([`BALANCE_THRESHOLD`]). Returns per run (the fixed planes,
/// then the moving, for each grid) the crossings, the escapes and the
/// rebalances.
fn compare<D: Dim>(
    params: &SimParams<D>,
    particles: &Particles<D>,
    grids: &[[usize; 3]],
    steps: u64,
) -> Vec<(u64, usize, u64)>
where
    D::Angular: std::fmt::Debug,
{
    let mut whole = Simulation::new_by_id(params.clone(), particles.clone()).unwrap();
    // the diagnostics rows run_in_threads takes
    let every = (steps / 10).max(1);
    let mut rows = vec![whole.sample()];
    let mut totals = vec![areia::measure::totals(&whole.particles)];
    for k in 1..=steps {
        whole.step().unwrap();
        if k % every == 0 || k == steps {
            rows.push(whole.sample());
            totals.push(areia::measure::totals(&whole.particles));
        }
    }
    assert!(
        whole.list_builds() > 1,
        "the list was rebuilt during the run"
    );
    let mut w = whole.particles.clone();
    let mut order: Vec<u32> = (0..w.len() as u32).collect();
    order.sort_by_key(|&i| w.id[i as usize]);
    w.permute(&order);
    let mut escapes: Vec<(u64, u64)> = whole.escapes().iter().map(|e| (e.step, e.id)).collect();
    escapes.sort_unstable();
    let mut summary = Vec::new();
    // planes that never move, and planes that follow the particles
    for (&counts, balance) in grids
        .iter()
        .flat_map(|c| [(c, None), (c, Some(BALANCE_THRESHOLD))])
    {
        let d = run_in_threads(params, particles, counts, steps, balance).unwrap();
        let p = &d.particles;
        assert_eq!(p.id, w.id, "grid {counts:?}: the same particles");
        for i in 0..p.len() {
            let what = |f: &str| format!("grid {counts:?}, particle {}: {f}", p.id[i]);
            assert_eq!(bits(p.pos[i]), bits(w.pos[i]), "{}", what("position"));
            assert_eq!(bits(p.vel[i]), bits(w.vel[i]), "{}", what("velocity"));
            assert_eq!(p.omega[i], w.omega[i], "{}", what("angular velocity"));
            assert_eq!(bits(p.force[i]), bits(w.force[i]), "{}", what("force"));
        }
        let got: Vec<(u64, u64)> = d.escapes.iter().map(|e| (e.step, e.id)).collect();
        assert_eq!(got, escapes, "grid {counts:?}: the same escapes");
        // planes that never move: particles crossed them (when the planes
        // move the particles may follow them instead)
        assert!(
            balance.is_some() || d.crossings > 0,
            "grid {counts:?}: particles crossed between subdomains"
        );
        assert_eq!(d.conflicts, 0, "grid {counts:?}: no history differed");
        assert_eq!(d.samples.len(), rows.len());
        // nothing lost at any row: count, mass and momentum (exact sums)
        // over the subdomains are the undivided run's bits
        assert_eq!(d.totals, totals, "grid {counts:?}: count, mass, momentum");
        let mut worst: f64 = 0.0;
        for (a, b) in d.samples.iter().zip(&rows) {
            let at = format!("grid {counts:?}, step {}", b.step);
            assert_eq!(a.step, b.step);
            assert_eq!(a.time.to_bits(), b.time.to_bits(), "{at}: time");
            assert_eq!(a.contacts, b.contacts, "{at}: contacts");
            assert_eq!(a.particles, b.particles, "{at}: particles");
            assert_eq!(a.escaped, b.escaped, "{at}: escapes");
            let o = (a.max_overlap.to_bits(), a.max_overlap_rel.to_bits());
            let w = (b.max_overlap.to_bits(), b.max_overlap_rel.to_bits());
            assert_eq!(o, w, "{at}: largest overlaps");
            let (x, y) = (ledger(&a.energies), ledger(&b.energies));
            // every term against the row's largest
            let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (k, (u, v)) in x.iter().zip(&y).enumerate() {
                worst = worst.max((u - v).abs() / scale);
                assert!(
                    (u - v).abs() <= LEDGER_TOL * scale,
                    "{at}: ledger term {k}: {u:e} summed over subdomains, {v:e} undivided"
                );
            }
        }
        eprintln!(
            "grid {counts:?}, balance {balance:?}: ledger terms within {worst:.2e} of the row's largest; {} rebalance(s), own particles at the start {:?}",
            d.balance.rebalances, d.start_sizes
        );
        summary.push((d.crossings, escapes.len(), d.balance.rebalances));
    }
    summary
}

/// The ledger's terms, in [`Energies`]' order.
fn ledger(e: &Energies) -> [f64; 12] {
    [
        e.kinetic,
        e.potential,
        e.elastic,
        e.dissipated,
        e.rotational,
        e.tangential,
        e.rolling,
        e.friction,
        e.rolling_dissipated,
        e.removed,
        e.wall_work,
        e.inserted,
    ]
}

/// The subdomains' ledgers add up to the undivided run's within this
/// share of the row's largest term: the same sums taken in another order
/// (measured: at most 4.9e-15 over the cases here).
const LEDGER_TOL: f64 = 2e-14;

fn setup2(text: &str) -> areia::scenario::Setup<D2> {
    let AnyScenario::D2(s) = load_str(text, "domain", Path::new(".")).unwrap() else {
        panic!("2D")
    };
    s
}

fn setup3(text: &str) -> areia::scenario::Setup<D3> {
    let AnyScenario::D3(s) = load_str(text, "domain", Path::new(".")).unwrap() else {
        panic!("3D")
    };
    s
}

#[test]
fn the_block_drop_cut_into_subdomains_is_the_whole_bit_for_bit() {
    // S1 thrown at the floor: contacts from step ~600, an exchange at
    // every step (no skin)
    let text = scenario(
        "s1_block2d.toml",
        &[
            (
                "mass_model = \"sphere\"",
                "mass_model = \"sphere\"\nvelocity = [0.4, -0.8]",
            ),
            ("[body_forces]", "[search]\nskin = 0.0\n\n[body_forces]"),
        ],
    );
    let s = setup2(&text);
    assert_eq!(s.params.skin, 0.0);
    compare(
        &s.params,
        &s.particles,
        &[[2, 1, 1], [1, 2, 1], [2, 2, 1], [3, 3, 1]],
        1500,
    );
}

/// S1 thrown at a floor of frozen particles, with a skin.
const FROZEN_WALL_DROP: &[(&str, &str)] = &[
    ("kind = \"box\"", "kind = \"particles\"\ncount = 80"),
    ("origin = [0.04, 0.01]", "origin = [0.04, 0.02]"),
    (
        "mass_model = \"sphere\"",
        "mass_model = \"sphere\"\nvelocity = [0.4, -0.8]",
    ),
    ("[body_forces]", "[search]\nskin = 0.001\n\n[body_forces]"),
];

#[test]
fn a_skin_and_walls_of_frozen_particles() {
    let text = scenario("s1_block2d.toml", FROZEN_WALL_DROP);
    let s = setup2(&text);
    assert!(s.particles.len() > s.particles.mobile_count());
    compare(&s.params, &s.particles, &[[2, 2, 1], [4, 1, 1]], 2000);
}

/// The frozen-wall drop and the frictional chute (Δt = 5e-5) stepped by
/// `integrator` ("euler" or "central-difference"), on two grids each.
fn integrator_cut(integrator: &str, want: Integrator) {
    let line = format!("[time]\nintegrator = \"{integrator}\"");
    let mut edits = FROZEN_WALL_DROP.to_vec();
    edits.push(("[time]", &line));
    let s = setup2(&scenario("s1_block2d.toml", &edits));
    assert_eq!(s.params.integrator, want);
    compare(&s.params, &s.particles, &[[2, 2, 1], [3, 1, 1]], 2000);
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/domain_chute3d.toml"),
    )
    .unwrap()
    .replace("[time]", &line)
    .replace("dt = 1e-4", "dt = 5e-5");
    let s = setup3(&text);
    assert_eq!(s.params.integrator, want);
    compare(&s.params, &s.particles, &[[2, 1, 1], [2, 1, 2]], 3000);
}

#[test]
fn the_euler_integrator_cut_into_subdomains() {
    // explicit Euler's ledger reads each particle's displacement and
    // rotation of the step after the list build that moved it between
    // subdomains: they travel with it
    integrator_cut("euler", Integrator::Euler);
}

#[test]
fn the_central_difference_cut_into_subdomains() {
    // the report's two-step central difference: its previous positions,
    // velocities and ω (and rotation of the step) travel with the
    // particles, and the ghosts step themselves from their owners' state
    integrator_cut("central-difference", Integrator::CentralDifference);
}

/// A true triaxial cell (tests/servo.rs) closing fast: three servo walls
/// whose targets follow the other walls' places.
const TRIAXIAL: &str = r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
[time]
dt = 4e-6
steps = 4000
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.3
friction = 0.5
[contact.wall]
law = "linear"
k_r = 1e5
restitution = 0.3
[[walls]]
kind = "box"
sides = ["x_min", "y_min", "z_min"]
[[walls]]
kind = "box"
sides = ["x_max"]
pressure = 1500.0
max_speed = 0.5
gain = 2.0
[[walls]]
kind = "box"
sides = ["y_max"]
pressure = 1250.0
max_speed = 0.5
gain = 2.0
[[walls]]
kind = "box"
sides = ["z_max"]
pressure = 1000.0
max_speed = 0.5
gain = 2.0
[[particles]]
source = "random"
region_min = [0.002, 0.002, 0.002]
region_max = [0.038, 0.038, 0.038]
count = 300
radius_range = [0.0018, 0.0022]
density = 2500.0
seed = 5
velocity_jitter = 0.5
"#;

#[test]
fn servo_walls_cut_into_subdomains() {
    // the loads that move the servo walls are summed over the subdomains
    // exactly, so every subdomain moves them alike and as the undivided
    // run does: the 2D compression's lid, and the triaxial cell's three
    // walls
    let text = scenario(
        "compression_2d.toml",
        &[
            ("dt = 1e-6", "dt = 2e-6"),
            ("duration = 0.4", "steps = 6000"),
            ("seed = 3", "seed = 3\nvelocity_jitter = 0.5"),
            // a target the lid reaches within the run (below half of it
            // the lid moves at its speed limit whatever the load)
            ("pressure = 200.0", "pressure = 5.0"),
        ],
    );
    let s = setup2(&text);
    regulated(&s.params, &s.particles, 6000);
    compare(&s.params, &s.particles, &[[2, 2, 1], [3, 1, 1]], 6000);
    // gathered while the lid presses (its place, speed and load in the
    // state) and resumed on other counts
    resume_across(&s.params, &s.particles, 2, &[3, 1], (2500, 6000));
    let s = setup3(TRIAXIAL);
    regulated(&s.params, &s.particles, 4000);
    compare(
        &s.params,
        &s.particles,
        &[[2, 1, 1], [2, 2, 1], [1, 1, 3]],
        4000,
    );
}

/// Every servo wall of the undivided run is loaded above half its
/// target during the run, where its speed follows the load (below, it
/// moves at its limit whatever the load).
fn regulated<D: Dim>(params: &SimParams<D>, particles: &Particles<D>, steps: u64) {
    let mut whole = Simulation::new_by_id(params.clone(), particles.clone()).unwrap();
    let servos = |sim: &Simulation<D>| -> Vec<areia::wall::Servo> {
        let walls = sim.params().walls.iter();
        walls.filter_map(|w| w.servo).collect()
    };
    let mut most = vec![0.0f64; servos(&whole).len()];
    for _ in 0..steps {
        whole.step().unwrap();
        for (m, s) in most.iter_mut().zip(servos(&whole)) {
            *m = m.max(s.load / s.target);
        }
    }
    eprintln!("servo walls: largest load / target {most:.3?}");
    assert!(most.iter().all(|&m| m > 0.5), "{most:?}");
}

/// A rough belt of frozen discs sliding through the periodic faces of a
/// channel under a frictional bed (tests/rigid.rs).
fn belt() -> String {
    r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.06]
periodic = ["x"]
[time]
dt = 2e-6
steps = 5000
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.6
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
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
velocity = [2.0, 0.0]
[[particles]]
source = "random"
region_min = [0.0, 0.0055]
region_max = [0.1, 0.04]
count = 120
radius_range = [0.0018, 0.0024]
density = 2500.0
mass_model = "sphere"
seed = 3
velocity_jitter = 0.3
"#
    .to_string()
}

/// A cross of frozen discs turning in a box of grains, grains thrown at
/// it: .ci/run's, at a coarser step.
fn paddle() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/domain_paddle2d.toml"),
    )
    .unwrap()
    .replace("dt = 7e-7", "dt = 2e-6")
    .replace("steps = 9000", "steps = 5000")
}

/// The bodies of the undivided run do work on the grains (they touch).
fn bodies_work<D: Dim>(params: &SimParams<D>, particles: &Particles<D>, steps: u64) {
    let mut whole = Simulation::new_by_id(params.clone(), particles.clone()).unwrap();
    whole.run(steps).unwrap();
    let w = whole.sample().energies.wall_work;
    eprintln!("the bodies' work: {w:e} J");
    assert!(w.abs() > 0.0);
}

/// 3D (tests/rigid.rs): a rough plate of frozen spheres shaking under
/// frictional spheres thrown at it, and a bar of frozen spheres turning
/// about the tilted axis (1, 1, 1) among them.
fn plate_and_bar() -> String {
    let bar: Vec<String> = (-3i32..=3)
        .map(|k| {
            let s = 0.005 * k as f64 / 3f64.sqrt();
            format!("{{ pos = [{:e}, {:e}, {:e}] }}", 0.02 + s, 0.02 - s, 0.016)
        })
        .collect();
    format!(
        r#"
dimension = 3
[box]
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.05]
[time]
dt = 4e-6
steps = 3000
[search]
skin = 0.0005
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.6
friction = 0.5
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "x_max", "y_min", "y_max"]
[[particles]]
source = "lattice"
lattice = "cubic"
origin = [0.0, 0.0, 0.001]
counts = [8, 8, 1]
spacing = 0.005
radius = 0.0025
density = 2500.0
frozen = true
amplitude = [0.0, 0.0, 0.001]
frequency = 100.0
[[particles]]
source = "list"
particles = [{}]
radius = 0.002
density = 2500.0
frozen = true
angular_velocity = [30.0, 30.0, 30.0]
[[particles]]
source = "random"
region_min = [0.0, 0.0, 0.021]
region_max = [0.04, 0.04, 0.045]
count = 80
radius_range = [0.0018, 0.0024]
density = 2500.0
seed = 7
velocity = [0.0, 0.0, -1.0]
velocity_jitter = 0.5
"#,
        bar.join(", ")
    )
}

#[test]
fn rigid_bodies_cut_into_subdomains() {
    // the bodies' frozen particles are placed by the time on every rank
    // that holds them, cross the planes between subdomains and change
    // owners at list builds like the grains
    let s = setup2(&belt());
    assert!(!s.params.bodies.is_empty());
    bodies_work(&s.params, &s.particles, 5000);
    compare(&s.params, &s.particles, &[[2, 1, 1], [3, 2, 1]], 5000);
    let s = setup2(&paddle());
    bodies_work(&s.params, &s.particles, 5000);
    compare(&s.params, &s.particles, &[[2, 2, 1], [3, 1, 1]], 5000);
    resume_across(&s.params, &s.particles, 2, &[3, 1], (2100, 5000));
    let s = setup3(&plate_and_bar());
    bodies_work(&s.params, &s.particles, 3000);
    compare(&s.params, &s.particles, &[[2, 2, 1], [1, 1, 3]], 3000);
    resume_across(&s.params, &s.particles, 2, &[3, 1], (1300, 3000));
    // walls.csv's rows of the turning cross (its force and the motor's
    // torque, exact sums) and the state files are one process's bytes
    let text = paddle()
        .replace("steps = 5000", "steps = 2000")
        .replace("files_every = 3000", "files_every = 1000")
        .replace("\nevery = 300", "\nevery = 200");
    let root = std::env::temp_dir().join(format!("areia-domain-body-{}", std::process::id()));
    let one = run_cut(&text, 1, &root);
    let walls = std::fs::read_to_string(one.join("walls.csv")).unwrap();
    let rows: Vec<&str> = walls.lines().filter(|l| l.contains(",body,")).collect();
    assert_eq!(rows.len(), 11, "a body row per diagnostics row:\n{walls}");
    assert!(
        rows.iter()
            .any(|r| !r.contains(",0e0,0e0,0e0,0e0,0e0,0e0,0,")),
        "the cross is loaded"
    );
    for n in [2, 4] {
        let cut = run_cut(&text, n, &root);
        let names = ["walls.csv", "state_00001000.csv", "contacts_00002000.vtp"];
        for name in names {
            let (a, b) = (std::fs::read(one.join(name)), std::fs::read(cut.join(name)));
            assert!(a.unwrap() == b.unwrap(), "{n} subdomains: {name} differs");
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_spray_escaping_through_the_box() {
    // no walls: the block flies out through the right face and the floor
    let text = scenario(
        "s1_block2d.toml",
        &[
            ("[[walls]]\nkind = \"box\"\n", ""),
            (
                "mass_model = \"sphere\"",
                "mass_model = \"sphere\"\nvelocity = [6.0, -2.0]",
            ),
            ("[body_forces]", "[search]\nskin = 0.0005\n\n[body_forces]"),
        ],
    );
    let s = setup2(&text);
    let summary = compare(&s.params, &s.particles, &[[2, 2, 1], [3, 1, 1]], 2500);
    assert!(summary[0].1 > 100, "most of the block escaped: {summary:?}");
}

#[test]
fn the_frictional_periodic_chute_with_rolling_and_twisting() {
    // S2's physics on a 10 x 6 base, three layers thrown along the base
    // and agitated, so that spheres cross the cuts and the periodic faces,
    // with rolling and twisting resistance
    let text = scenario(
        "s2_chute3d.toml",
        &[
            ("max = [40.0, 20.0, 60.0]", "max = [10.0, 6.0, 5.5]"),
            ("counts = [40, 20, 1]", "counts = [10, 6, 1]"),
            ("counts = [40, 20, 40]", "counts = [10, 6, 3]"),
            (
                "velocity_jitter = 0.1",
                "velocity_jitter = 1.0\nvelocity = [4.0, 2.0, 1.0]",
            ),
            (
                "friction = 0.5",
                "friction = 0.5\nrolling = \"sds\"\nrolling_friction = 0.1\nk_roll = 2e4\n\
                 gamma_roll = 1.0\ntwisting = \"marshall\"",
            ),
        ],
    );
    let s = setup3(&text);
    compare(
        &s.params,
        &s.particles,
        &[[2, 1, 1], [3, 2, 1], [1, 3, 1], [2, 1, 2]],
        3000,
    );
}

#[test]
fn the_hertz_bed_under_liggghts_history_rule() {
    // S3's physics, 800 spheres poured from random positions
    let text = scenario(
        "s3_hertz_bed.toml",
        &[
            ("count = 10000", "count = 800"),
            ("max = [0.125, 0.125, 0.2]", "max = [0.05, 0.05, 0.2]"),
            (
                "region_max = [0.1228, 0.1228, 0.08193187351298638]",
                "region_max = [0.0478, 0.0478, 0.08]",
            ),
        ],
    );
    let s = setup3(&text);
    let runs = compare(&s.params, &s.particles, &[[1, 1, 4], [2, 2, 3]], 3000);
    // the pour settles into a bed: the planes that follow it moved
    for r in runs.iter().skip(1).step_by(2) {
        assert!(r.2 > 0, "the planes moved with the settling bed: {runs:?}");
    }
}

/// The frictional periodic chute (S2's physics on a 10 x 6 base) with a
/// pour from above: an inserter whose region spans the periodic box, so
/// that new grains are tested against neighbours across the periodic
/// faces and the cuts, every 100 steps, while the grains below cross them.
fn poured_chute() -> String {
    scenario(
        "s2_chute3d.toml",
        &[
            ("max = [40.0, 20.0, 60.0]", "max = [10.0, 6.0, 9.0]"),
            ("counts = [40, 20, 1]", "counts = [10, 6, 1]"),
            ("counts = [40, 20, 40]", "counts = [10, 6, 3]"),
            (
                "velocity_jitter = 0.1",
                "velocity_jitter = 1.0\nvelocity = [4.0, 2.0, 1.0]",
            ),
            (
                "[output]",
                "[[insert]]\nregion_min = [0.0, 0.0, 5.0]\nregion_max = [10.0, 6.0, 8.5]\n\
                 rate = 3000.0\ncount = 150\nradius_range = [0.4, 0.5]\ndensity = 1.9098593171027443\n\
                 mass_model = \"sphere\"\nvelocity = [2.0, 1.0, -3.0]\nseed = 7\ninterval = 0.01\n\n[output]",
            ),
        ],
    )
}

#[test]
fn grains_poured_into_a_cut_periodic_box() {
    let s = setup3(&poured_chute());
    assert_eq!(s.params.inserters.len(), 1);
    let steps = 2500;
    // the undivided run inserts them all, some of them later than their
    // first event (the region full)
    let mut whole = Simulation::new_by_id(s.params.clone(), s.particles.clone()).unwrap();
    whole.run(steps).unwrap();
    assert_eq!(whole.inserted(), vec![150]);
    compare(
        &s.params,
        &s.particles,
        &[[2, 1, 1], [1, 1, 3], [2, 1, 2], [3, 2, 1]],
        steps,
    );
}

/// Points from `next` (uniform in 0..1) piled towards the box's low
/// corner: x uniform, y and z with density growing towards 0.
fn piled(lo: glam::DVec3, hi: glam::DVec3, next: &mut impl FnMut() -> f64) -> glam::DVec3 {
    let u = glam::DVec3::new(next(), next().powi(2), next().powi(3));
    lo + (hi - lo) * u
}

#[test]
fn balanced_planes_share_a_pile_evenly_and_keep_one_owner_per_point() {
    use areia::domain::Grid;
    use glam::DVec3;
    let (lo, hi) = (DVec3::new(-1.0, 0.0, 2.0), DVec3::new(2.0, 0.7, 3.1));
    let mut state = 987654321u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let points: Vec<DVec3> = (0..40_000).map(|_| piled(lo, hi, &mut next)).collect();
    for counts in [[1, 1, 4], [1, 3, 1], [2, 2, 2], [4, 1, 3]] {
        let mut g = Grid::new(lo, hi, counts, [true, false, false]).unwrap();
        g.balance(&g.histograms(points.iter().copied()));
        // per axis, each slab holds its share: within a bin's worth (the
        // densest bin of 2048 holds about 1 % of these points along z)
        for a in 0..3 {
            let e = g.edges(a);
            assert_eq!(
                (e[0], e[counts[a]]),
                (lo[a], hi[a]),
                "axis {a}: the box's ends"
            );
            let share = points.len() as f64 / counts[a] as f64;
            for k in 0..counts[a] {
                let m = points
                    .iter()
                    .filter(|p| p[a] >= e[k] && p[a] < e[k + 1])
                    .count();
                assert!(
                    (m as f64 - share).abs() <= 0.002 * points.len() as f64,
                    "{counts:?}, axis {a}, slab {k} of {e:?}: {m} points, share {share}"
                );
            }
        }
        for (k, &x) in points.iter().enumerate().take(5000) {
            let r = g.owner(x);
            let (a, b) = g.subdomain(r);
            assert!(
                x.cmpge(a).all() && x.cmplt(b).all() || x.cmple(b).all(),
                "{x} in {a}..{b}"
            );
            assert!(g.reaches(r, x, 0.0));
            assert_eq!(
                g.owner(x + DVec3::new(3.0, 0.0, 0.0)),
                r,
                "point {k}: periodic image"
            );
        }
    }
    // no points: the planes stay equally spaced
    let mut g = Grid::new(lo, hi, [1, 1, 4], [false; 3]).unwrap();
    let before = g.clone();
    g.balance(&g.histograms(std::iter::empty()));
    assert_eq!(g, before);
}

#[test]
fn the_grid_is_chosen_by_least_cut_area() {
    use areia::domain::Grid;
    use glam::{DVec2, DVec3};
    let g = Grid::choose(DVec2::ZERO, DVec2::new(4.0, 1.0), 4, [false; 3]).unwrap();
    // a long box is cut across its length
    assert_eq!(g.counts(), &[4, 1]);
    let g = Grid::choose(DVec2::ZERO, DVec2::new(1.0, 1.0), 4, [false; 3]).unwrap();
    assert_eq!(g.counts(), &[2, 2]);
    let g = Grid::choose(DVec3::ZERO, DVec3::new(1.0, 1.0, 1.0), 8, [false; 3]).unwrap();
    assert_eq!(g.counts(), &[2, 2, 2]);
    // a periodic axis has one face more to cut
    let g = Grid::choose(
        DVec3::ZERO,
        DVec3::new(1.0, 1.0, 1.0),
        2,
        [true, false, false],
    )
    .unwrap();
    assert_eq!(g.counts(), &[1, 2, 1]);
    let g = Grid::choose(DVec3::ZERO, DVec3::new(1.0, 1.0, 1.0), 3, [false; 3]).unwrap();
    assert_eq!(g.counts(), &[3, 1, 1]);
    assert_eq!(g.len(), 3);
}

#[test]
fn every_point_has_one_owner_whose_box_holds_it() {
    use areia::domain::Grid;
    use glam::DVec3;
    let (lo, hi) = (DVec3::new(-1.0, 0.0, 2.0), DVec3::new(2.0, 0.7, 3.1));
    let g = Grid::new(lo, hi, [3, 2, 4], [true, false, false]).unwrap();
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..5000 {
        let x = lo + (hi - lo) * DVec3::new(next(), next(), next());
        let r = g.owner(x);
        let (a, b) = g.subdomain(r);
        assert!(x.cmpge(a).all() && x.cmple(b).all(), "{x} in {a}..{b}");
        assert!(g.reaches(r, x, 0.0));
        // a point across the periodic face wraps to the same owner
        assert_eq!(g.owner(x + DVec3::new(3.0, 0.0, 0.0)), r);
        // its neighbours within 0.1 reach at most the subdomains that are
        // within 0.1 of it
        let y = x + DVec3::new(0.05, -0.05, 0.08);
        if y.y >= lo.y && y.z <= hi.z {
            assert!(g.reaches(g.owner(y), x, 0.1));
        }
    }
    // outside the box: the nearest subdomain along each axis
    assert_eq!(
        g.owner(DVec3::new(0.0, -5.0, 99.0)),
        g.owner(DVec3::new(0.0, 0.0, 3.0999))
    );
    assert_eq!(g.owner(DVec3::splat(f64::NAN)), 0);
}

/// Runs `text` with `run_decomposed` on `n` subdomains (threads) into a
/// fresh folder under `root`, and returns the folder.
fn run_cut(text: &str, n: usize, root: &Path) -> std::path::PathBuf {
    use areia::domain::{ThreadComm, run_decomposed};
    let dir = root.join(format!("np{n}"));
    let _ = std::fs::remove_dir_all(&dir);
    let comms = ThreadComm::group(n);
    std::thread::scope(|scope| {
        let handles: Vec<_> = comms
            .into_iter()
            .map(|comm| {
                let dir = dir.clone();
                scope.spawn(move || {
                    let s = setup2(text);
                    run_decomposed(s, comm, None, None, Some(&dir), None, |_, _| {}).unwrap()
                })
            })
            .collect();
        let sums: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        let root_sum = sums[0].as_ref().expect("rank 0 summarises");
        assert!(root_sum.error.is_none());
        assert!(sums[1..].iter().all(|s| s.is_none()));
    });
    dir
}

#[test]
fn a_run_cut_into_subdomains_writes_the_files_of_one() {
    // the frozen-wall drop with a skin, state files at every 500 steps:
    // the particles' files, the contacts' files and the coarse-grained
    // fields (gathered in id order), stress.csv and walls.csv (exact sums)
    // are byte for byte the same on 1, 2 and 4 subdomains; the rows of
    // diagnostics.csv have the same counts and the same energies to
    // round-off
    let mut edits = FROZEN_WALL_DROP.to_vec();
    edits.extend([
        (
            "every = 100",
            "every = 100\nfiles_every = 500\n\
             formats = [\"csv\", \"vtk\", \"dump\", \"contacts\", \"fields\"]\n\
             fields_width = 0.02\nstress_axis = \"y\"\nstress_bins = 5",
        ),
        ("steps = ", "steps = 2000 #"),
    ]);
    let text = scenario("s1_block2d.toml", &edits);
    let root = std::env::temp_dir().join(format!("areia-domain-run-{}", std::process::id()));
    let one = run_cut(&text, 1, &root);
    for n in [2, 4] {
        let cut = run_cut(&text, n, &root);
        let (mut states, mut networks, mut grids) = (0, 0, 0);
        for e in std::fs::read_dir(&one).unwrap() {
            let name = e.unwrap().file_name().into_string().unwrap();
            let same = name.starts_with("state_")
                || name.starts_with("particles")
                || name.starts_with("contacts")
                || name.starts_with("fields")
                || name.starts_with("dump")
                || name == "escapes.csv"
                || name == "stress.csv"
                || name == "walls.csv"
                || name == "walls.vtp"
                || name == "render.toml";
            if same {
                let (a, b) = (
                    std::fs::read(one.join(&name)),
                    std::fs::read(cut.join(&name)),
                );
                assert!(a.unwrap() == b.unwrap(), "{n} subdomains: {name} differs");
                states += usize::from(name.starts_with("state_"));
                networks += usize::from(name.starts_with("contacts_"));
                grids += usize::from(name.starts_with("fields_"));
            }
        }
        assert_eq!(states, 5, "state files at steps 0, 500, ..., 2000");
        assert_eq!((networks, grids), (5, 5), "contacts' and fields' files");
        let walls = std::fs::read_to_string(one.join("walls.csv")).unwrap();
        assert!(walls.lines().count() > 20, "walls.csv rows");
        // the last network as the undivided run writes it, forces and all
        let whole = {
            let s = setup2(&text);
            let mut sim = Simulation::new_by_id(s.params, s.particles).unwrap();
            sim.run(2000).unwrap();
            areia::output::contacts_vtp(&sim.contacts(), &sim.particles)
        };
        let last = std::fs::read(cut.join("contacts_00002000.vtp")).unwrap();
        assert!(
            last == whole,
            "{n} subdomains: the undivided run's contacts"
        );
        assert!(last.len() > 20_000, "a network of some contacts");
        let stress = std::fs::read_to_string(one.join("stress.csv")).unwrap();
        // a header and 5 slabs at each of 21 rows, with contact stress
        assert_eq!(stress.lines().count(), 1 + 5 * 21, "stress.csv rows");
        assert!(
            stress.lines().skip(1).any(|l| {
                let c: Vec<&str> = l.split(',').collect();
                c[14].parse::<f64>().unwrap() > 0.0
            }),
            "a slab carries a compressive contact stress cyy"
        );
        let read = |d: &Path, f: &str| -> Vec<Vec<String>> {
            std::fs::read_to_string(d.join(f))
                .unwrap()
                .lines()
                .map(|l| l.split(',').map(String::from).collect())
                .collect()
        };
        for (file, exact) in [("diagnostics.csv", &[0usize, 1][..])] {
            let (a, b) = (read(&one, file), read(&cut, file));
            assert_eq!(a.len(), b.len(), "{file}: rows");
            assert!(a.len() > 20, "{file}: rows");
            assert_eq!(a[0], b[0], "{file}: header");
            let header = &a[0];
            let exact_col = |k: usize| {
                let col = &header[k];
                exact.contains(&k)
                    || col.contains("contacts")
                    || col == "particles"
                    || col == "escaped"
            };
            for (ra, rb) in a[1..].iter().zip(&b[1..]) {
                // every number against the row's largest (of one kind:
                // energies, or a wall's forces and torques)
                let scale = (0..ra.len())
                    .filter(|&k| !exact_col(k))
                    .filter_map(|k| rb[k].parse::<f64>().ok())
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                for (k, (x, y)) in ra.iter().zip(rb).enumerate() {
                    let col = &header[k];
                    let close = match (x.parse::<f64>(), y.parse::<f64>()) {
                        _ if exact_col(k) => x == y,
                        (Ok(u), Ok(v)) => (u - v).abs() <= LEDGER_TOL * scale,
                        _ => x == y,
                    };
                    assert!(
                        close,
                        "{n} subdomains, {file} step {}: {col} {x} vs {y}",
                        ra[0]
                    );
                }
            }
        }
    }
    if std::env::var_os("KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&root);
    }
}

/// Runs `f` on `n` ranks (threads) and returns rank 0's result.
fn on_ranks<T: Send>(n: usize, f: impl Fn(areia::domain::ThreadComm) -> Option<T> + Sync) -> T {
    let comms = areia::domain::ThreadComm::group(n);
    std::thread::scope(|scope| {
        let handles: Vec<_> = comms
            .into_iter()
            .map(|c| {
                let f = &f;
                scope.spawn(move || f(c))
            })
            .collect();
        let mut out = None;
        for h in handles {
            if let Some(t) = h.join().unwrap() {
                out = Some(t);
            }
        }
        out.expect("rank 0 answers")
    })
}

/// A state gathered from `from` subdomains at `at` steps, resumed on
/// each of `to` and run to `steps`, gives the uninterrupted undivided
/// run's particles bit for bit.
fn resume_across<D: Dim>(
    params: &SimParams<D>,
    particles: &Particles<D>,
    from: usize,
    to: &[usize],
    (at, steps): (u64, u64),
) where
    D::Angular: std::fmt::Debug,
{
    use areia::domain::Rank;
    let mut whole = Simulation::new_by_id(params.clone(), particles.clone()).unwrap();
    whole.run(steps).unwrap();
    let mut w = whole.particles.clone();
    let mut order: Vec<u32> = (0..w.len() as u32).collect();
    order.sort_by_key(|&i| w.id[i as usize]);
    w.permute(&order);
    let state = on_ranks(from, |c| {
        let mut r = Rank::new(c, params.clone(), particles.clone(), None).unwrap();
        r.run(at).unwrap();
        r.gather_state()
    });
    assert!(state.is_cut() && state.step() == at);
    for &n in to {
        let (p, escapes, sample) = on_ranks(n, |c| {
            let mut r = Rank::resume(c, params.clone(), state.clone(), None).unwrap();
            r.run(steps - at).unwrap();
            let s = r.sample();
            let (p, e) = (r.gather_particles(), r.gather_escapes());
            Some((p?, e?, s?))
        });
        assert_eq!(p.id, w.id, "resumed on {n}: the same particles");
        for i in 0..p.len() {
            let what = |f: &str| format!("from {from} to {n}, particle {}: {f}", p.id[i]);
            assert_eq!(bits(p.pos[i]), bits(w.pos[i]), "{}", what("position"));
            assert_eq!(bits(p.vel[i]), bits(w.vel[i]), "{}", what("velocity"));
            assert_eq!(p.omega[i], w.omega[i], "{}", what("angular velocity"));
            assert_eq!(bits(p.force[i]), bits(w.force[i]), "{}", what("force"));
        }
        let got: Vec<(u64, u64)> = escapes.iter().map(|e| (e.step, e.id)).collect();
        let mut want: Vec<(u64, u64)> = whole.escapes().iter().map(|e| (e.step, e.id)).collect();
        want.sort_unstable();
        assert_eq!(got, want, "resumed on {n}: the same escapes");
        let (x, y) = (
            ledger(&sample.energies),
            ledger(&whole.peek_sample().energies),
        );
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (k, (u, v)) in x.iter().zip(&y).enumerate() {
            assert!(
                (u - v).abs() <= LEDGER_TOL * scale,
                "resumed on {n}: ledger term {k}: {u:e} vs {v:e}"
            );
        }
        assert_eq!(sample.contacts, whole.peek_sample().contacts);
    }
}

#[test]
fn a_state_gathered_on_two_subdomains_resumes_on_three_and_on_one() {
    // the frictional periodic chute (histories across the cuts) and the
    // spray (escapes before and after the checkpoint)
    let chute = scenario(
        "s2_chute3d.toml",
        &[
            ("max = [40.0, 20.0, 60.0]", "max = [10.0, 6.0, 5.5]"),
            ("counts = [40, 20, 1]", "counts = [10, 6, 1]"),
            ("counts = [40, 20, 40]", "counts = [10, 6, 3]"),
            (
                "velocity_jitter = 0.1",
                "velocity_jitter = 1.0\nvelocity = [4.0, 2.0, 1.0]",
            ),
        ],
    );
    let s = setup3(&chute);
    resume_across(&s.params, &s.particles, 2, &[3, 1], (1300, 3000));
    // a pour stopped between two insertion events
    let s = setup3(&poured_chute());
    resume_across(&s.params, &s.particles, 2, &[3, 1], (450, 1500));
    let spray = scenario(
        "s1_block2d.toml",
        &[
            ("[[walls]]\nkind = \"box\"\n", ""),
            (
                "mass_model = \"sphere\"",
                "mass_model = \"sphere\"\nvelocity = [6.0, -2.0]",
            ),
            ("[body_forces]", "[search]\nskin = 0.0005\n\n[body_forces]"),
        ],
    );
    let s = setup2(&spray);
    resume_across(&s.params, &s.particles, 2, &[3, 1, 4], (1100, 2500));
    // under explicit Euler
    let s = setup2(&spray.replace("[time]", "[time]\nintegrator = \"euler\""));
    assert_eq!(s.params.integrator, Integrator::Euler);
    resume_across(&s.params, &s.particles, 2, &[3, 1], (1100, 2500));
    // under the central difference (its previous step in the state)
    let cd = "[time]\nintegrator = \"central-difference\"";
    let s = setup2(&spray.replace("[time]", cd));
    assert_eq!(s.params.integrator, Integrator::CentralDifference);
    resume_across(&s.params, &s.particles, 2, &[3, 1], (1100, 2500));
    // and the frictional chute, with rotation
    let s = setup3(&chute.replace("[time]", cd));
    resume_across(&s.params, &s.particles, 2, &[3, 1], (1300, 3000));
}

#[test]
fn a_state_with_moving_walls_resumes_on_other_counts() {
    // the shaker's floor (oscillating faster, so that it triggers list
    // builds) moved since the last build when the state is gathered, and
    // the drum's turning cylinder: their contacts' candidates at the last
    // build and their places now are the uninterrupted run's
    let shaker = scenario(
        "shaker_2d.toml",
        &[
            ("frequency = 15.0", "frequency = 60.0"),
            ("region_min = [0.0, 0.025]", "region_min = [0.0, 0.022]"),
            ("region_max = [0.1, 0.15]", "region_max = [0.1, 0.1]"),
            ("count = 250", "count = 150\nvelocity = [0.0, -1.5]"),
        ],
    );
    let s = setup2(&shaker);
    assert!(s.params.walls.iter().any(|w| w.is_moving()));
    resume_across(&s.params, &s.particles, 2, &[3, 1], (2900, 5000));
    // resumed with the floor raised (an edited scenario), grains lie
    // behind it at the last build: refused, not dropped
    let state = on_ranks(2, |c| {
        let mut r =
            areia::domain::Rank::new(c, s.params.clone(), s.particles.clone(), None).unwrap();
        r.run(2900).unwrap();
        r.gather_state()
    });
    let raised = shaker
        .replace("point = [0.0, 0.0]", "point = [0.0, 0.006]")
        .replace("pos = [0.05, 0.011]", "pos = [0.05, 0.09]")
        .replace("count = 150", "count = 4");
    let raised = setup2(&raised);
    for n in [1, 2] {
        let e = on_ranks(n, |c| {
            let r = areia::domain::Rank::resume(c, raised.params.clone(), state.clone(), None);
            let e = r.err().expect("refused").to_string();
            Some(e)
        });
        eprintln!("refused on {n}: {e}");
        assert!(
            e.contains("lies behind wall") && e.contains("last list build"),
            "{e}"
        );
    }
    let s = setup2(&scenario("drum_2d.toml", &[]));
    assert!(s.params.walls.iter().any(|w| w.is_moving()));
    resume_across(&s.params, &s.particles, 2, &[3, 1], (1300, 3000));
}

#[test]
fn what_a_decomposed_run_cannot_do_yet_is_refused_with_a_message() {
    use areia::domain::{ThreadComm, run_decomposed};
    let refusal = |text: &str| -> String {
        let s = setup2(text);
        let comm = ThreadComm::group(1).pop().unwrap();
        match run_decomposed(s, comm, None, None, None, None, |_, _| {}) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("ran"),
        }
    };
    // the O(N²) search (the report's comparison, one process only)
    let brute = scenario(
        "s1_block2d.toml",
        &[(
            "[body_forces]",
            "[search]\nmethod = \"brute-force\"\n\n[body_forces]",
        )],
    );
    let e = refusal(&brute);
    assert!(e.contains("brute-force search"), "{e}");
    let base = scenario("s1_block2d.toml", &[]);
    // a state a decomposed run wrote does not resume undivided
    let s = setup2(&base);
    let state = on_ranks(2, |c| {
        let mut r =
            areia::domain::Rank::new(c, s.params.clone(), s.particles.clone(), None).unwrap();
        r.run(10).unwrap();
        r.gather_state()
    });
    let e = Simulation::from_state(s.params.clone(), state)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("decomposed run") && e.contains("areia resume"),
        "{e}"
    );
}

/// A harmonic trap about the box's centre whose stiffness depends on the
/// particle's id, and a drag that depends on the time: a user force of
/// the library API, with its potential.
struct Trap;

impl BodyForce<D2> for Trap {
    fn force(&self, p: &BodyInput<DVec2>) -> DVec2 {
        let k = 40.0 * (1.0 + (p.id % 3) as f64 / 10.0);
        let d = p.pos - DVec2::new(0.165, 0.12);
        -d * (k * p.mass) - p.vel * (p.mass * 0.2 * p.time)
    }
    fn potential(&self, p: &BodyInput<DVec2>) -> f64 {
        let k = 40.0 * (1.0 + (p.id % 3) as f64 / 10.0);
        let d = p.pos - DVec2::new(0.165, 0.12);
        0.5 * k * p.mass * d.length_squared()
    }
}

#[test]
fn a_user_body_force_acts_in_every_subdomain() {
    // the frozen-wall drop pulled by the trap: the final state on 2 and 4
    // subdomains is the undivided run's (with the same force) byte for
    // byte, and the trap's potential enters the summed ledger
    use areia::domain::{ThreadComm, run_decomposed};
    let mut edits = FROZEN_WALL_DROP.to_vec();
    edits.extend([
        (
            "every = 100",
            "every = 100\nfiles_every = 1500\nformats = [\"csv\"]",
        ),
        ("steps = ", "steps = 1500 #"),
    ]);
    let text = scenario("s1_block2d.toml", &edits);
    let setup = || {
        let mut s = setup2(&text);
        s.add_body_force(Trap);
        s
    };
    let whole = {
        let s = setup();
        let mut sim = Simulation::new_by_id(s.params.clone(), s.particles.clone()).unwrap();
        sim.add_body_force(Box::new(Trap));
        let u0 = sim.energies().potential;
        sim.run(1500).unwrap();
        let mut p = sim.particles.clone();
        let mut order: Vec<u32> = (0..p.len() as u32).collect();
        order.sort_by_key(|&i| p.id[i as usize]);
        p.permute(&order);
        (areia::output::snapshot_csv(&p), u0, sim.energies())
    };
    let root = std::env::temp_dir().join(format!("areia-domain-trap-{}", std::process::id()));
    for n in [1, 2, 4] {
        let dir = root.join(format!("np{n}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::thread::scope(|scope| {
            let handles: Vec<_> = ThreadComm::group(n)
                .into_iter()
                .map(|comm| {
                    let dir = dir.clone();
                    let s = setup();
                    scope.spawn(move || {
                        run_decomposed(s, comm, None, None, Some(&dir), None, |_, _| {}).unwrap()
                    })
                })
                .collect();
            for h in handles {
                h.join().unwrap();
            }
        });
        let last = std::fs::read(dir.join("state_00001500.csv")).unwrap();
        assert!(last == whole.0, "{n} subdomains: the undivided run's state");
        // the potential column at the first and last rows
        let diag = std::fs::read_to_string(dir.join("diagnostics.csv")).unwrap();
        let potential = |line: &str| line.split(',').nth(3).unwrap().parse::<f64>().unwrap();
        let rows: Vec<&str> = diag.lines().skip(1).collect();
        let (first, end) = (potential(rows[0]), potential(rows[rows.len() - 1]));
        let scale = whole.1.abs().max(whole.2.potential.abs());
        assert!(
            (first - whole.1).abs() <= LEDGER_TOL * scale,
            "{first} vs {}",
            whole.1
        );
        assert!(
            (end - whole.2.potential).abs() <= LEDGER_TOL * scale,
            "{end} vs {}",
            whole.2.potential
        );
    }
    // the trap's energy is in the ledger: gravity alone would give a
    // different potential at the start
    let plain = Simulation::new_by_id(setup2(&text).params, setup2(&text).particles).unwrap();
    assert!((plain.energies().potential - whole.1).abs() > 1e-3 * whole.1.abs());
    let _ = std::fs::remove_dir_all(&root);
}
