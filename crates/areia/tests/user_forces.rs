//! User-defined body forces through the library: they act from the first
//! step with no `refresh()` to remember, enter the ledger through their
//! potential, and a `Setup` carries them into `run::run`.

use std::path::Path;

use areia::body::BodyInput;
use areia::prelude::*;
use areia::scenario::{AnyScenario, load_str};

/// A uniform force field F = m a along x, with potential −m a x.
struct Push(f64);
impl BodyForce<D2> for Push {
    fn force(&self, p: &BodyInput<DVec2>) -> DVec2 {
        DVec2::new(p.mass * self.0, 0.0)
    }
    fn potential(&self, p: &BodyInput<DVec2>) -> f64 {
        -p.mass * self.0 * p.pos.x
    }
}

const ONE: &str = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [1.0, 1.0]
[time]
dt = 1e-3
steps = 100
[contact.particle]
law = "linear"
k_r = 1e5
[[particles]]
source = "list"
particles = [{ pos = [0.2, 0.5] }]
radius = 0.01
mass = 0.5
"#;

fn setup() -> areia::scenario::Setup<D2> {
    let AnyScenario::D2(s) = load_str(ONE, "one.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    s
}

/// A free particle under a uniform push: after n velocity-Verlet steps
/// v = a n Δt and x = x0 + a (n Δt)²/2 exactly (constant force), from the
/// first step on; the ledger's total stays at its start.
#[test]
fn a_user_force_acts_from_the_first_step() {
    let a = 2.0;
    let mut sim = setup().simulation().unwrap();
    sim.add_body_force(Box::new(Push(a)));
    let e0 = sim.energies().total();
    sim.step().unwrap();
    let v1 = sim.particles.vel[0].x;
    assert!((v1 - a * 1e-3).abs() < 1e-15, "v after one step {v1}");
    sim.run(99).unwrap();
    let t = 0.1;
    let (v, x) = (sim.particles.vel[0].x, sim.particles.pos[0].x);
    assert!((v - a * t).abs() < 1e-13, "{v}");
    assert!((x - (0.2 + a * t * t / 2.0)).abs() < 1e-13, "{x}");
    let drift = (sim.energies().total() - e0).abs();
    assert!(drift < 1e-13, "ledger drift {drift} J");
}

/// `Setup::add_body_force`: `run::run` builds the simulation with it and
/// writes the outputs of the pushed particle.
#[test]
fn a_setup_carries_user_forces_into_run() {
    let mut s = setup();
    s.add_body_force(Push(2.0));
    let out = std::env::temp_dir().join(format!("areia-user-force-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let summary = areia::run::run(s, Some(&out), |_, _| {}).unwrap();
    assert_eq!(summary.steps, 100);
    let rows = areia::output::read_diagnostics(&out.join("diagnostics.csv")).unwrap();
    let last = rows.last().unwrap();
    // ½ m v² at v = a t = 0.2 m/s
    let ke = 0.5 * 0.5 * 0.2f64.powi(2);
    assert!(
        (last.energies.kinetic - ke).abs() < 1e-13,
        "{}",
        last.energies.kinetic
    );
    std::fs::remove_dir_all(&out).unwrap();
}
