//! Running until settled: a run stops once the kinetic energy has stayed
//! below `time.settle_kinetic` at every diagnostics row for
//! `time.settle_time`, and a run interrupted while settling and resumed
//! stops at the same step.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use areia::checkpoint::{AnyCheckpoint, load};
use areia::math::D2;
use areia::run::{checkpoint_path, run_resumed, run_with};
use areia::scenario::{AnyScenario, Setup, load_str};

/// A handful of damped discs dropped into a box: they bounce, then rest.
const DROP: &str = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.1]
[time]
dt = 1e-5
duration = 5.0
settle_kinetic = 1e-9
settle_time = 0.02
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.3
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "lattice"
origin = [0.03, 0.03]
counts = [3, 2]
spacing = 0.012
radius = 0.005
density = 2500.0
mass_model = "sphere"
[output]
every = 500
"#;

fn setup(text: &str) -> Setup<D2> {
    match load_str(text, "settle.toml", Path::new(".")).unwrap() {
        AnyScenario::D2(s) => s,
        _ => panic!("2D expected"),
    }
}

#[test]
fn a_run_stops_once_it_has_settled_and_a_resume_stops_there_too() {
    let dir = std::env::temp_dir().join(format!("areia-settle-{}", std::process::id()));
    let (a, b) = (dir.join("a"), dir.join("b"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let mut rows = Vec::new();
    let sa = run_with(setup(DROP), None, Some(&a), None, |s, _| rows.push(*s)).unwrap();
    let (t, level, hold) = sa.settled.expect("the drop settles");
    assert_eq!((level, hold), (1e-9, 0.02));
    // well before the 5 s asked, at a diagnostics row
    assert!(
        sa.steps < 500_000 && sa.steps % 500 == 0,
        "{} steps",
        sa.steps
    );
    assert!((t - sa.steps as f64 * 1e-5).abs() < 1e-12);
    // every row of the last `hold` seconds below the level, the one
    // before them above it
    let below = |s: &areia::sim::Sample| s.energies.kinetic + s.energies.rotational < level;
    let first = rows.iter().rposition(|s| !below(s)).unwrap() + 1;
    let since = rows[first].time;
    assert!(
        t - since >= hold && t - since < hold + 0.005 + 1e-12,
        "{since} .. {t}"
    );
    assert!(rows[first..].iter().all(below));
    let summary = sa.lines().join("\n");
    assert!(summary.contains("settled            at t ="), "{summary}");

    // interrupted while settling (a row after `since`), then resumed
    let n = ((since + 0.01) / 1e-5 / 500.0).round() as u64 * 500;
    assert!(n > rows[first].step && n < sa.steps);
    let stop = AtomicBool::new(false);
    let sb = run_with(setup(DROP), None, Some(&b), Some(&stop), |s, _| {
        if s.step == n {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert_eq!(sb.steps, n);
    assert!(sb.settled.is_none());
    let AnyCheckpoint::D2(c) = load(&checkpoint_path(&b)).unwrap() else {
        panic!()
    };
    let (setup_b, state, tally) = c.into_parts();
    assert_eq!(tally.settled_since, Some(since));
    let sb2 = run_resumed(setup_b, state, tally, Some(&b), None, |_, _| {}).unwrap();
    assert_eq!(sb2.steps, sa.steps);
    assert_eq!(sb2.settled, sa.settled);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn settle_time_without_a_level_is_refused() {
    let text = DROP.replace("settle_kinetic = 1e-9\n", "");
    let e = load_str(&text, "settle.toml", Path::new("."))
        .err()
        .expect("refused");
    assert_eq!(e.field, "time.settle_kinetic");
    assert!(
        e.to_string().contains("settle_time needs settle_kinetic"),
        "{e}"
    );
    let text = DROP.replace("settle_kinetic = 1e-9", "settle_kinetic = -1.0");
    let e = load_str(&text, "settle.toml", Path::new("."))
        .err()
        .expect("refused");
    assert_eq!(e.field, "time.settle_kinetic");
}
