//! Running until settled: a run stops once the kinetic energy has stayed
//! below `time.settle_kinetic` at every diagnostics row for
//! `time.settle_time`, and a run interrupted while settling and resumed
//! stops at the same step; `time.stop_when` stops a run once a measured
//! quantity reaches a value, and a resume stops there too.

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

/// A run with `stop_when` stops at the first diagnostics row where the
/// quantity crosses its value (the drop's dissipated energy reaching
/// half of what it dissipates in all, or the contact count ≥ 4), the
/// summary says so, and a run interrupted before it and resumed stops at
/// the same step.
#[test]
fn a_run_stops_when_a_quantity_reaches_a_value_and_a_resume_stops_there_too() {
    let dir = std::env::temp_dir().join(format!("areia-stop-{}", std::process::id()));
    let (a, b) = (dir.join("a"), dir.join("b"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let text = DROP
        .replace("settle_kinetic = 1e-9\nsettle_time = 0.02\n", "")
        .replace("duration = 5.0", "duration = 1.0");
    // the whole run's rows, and its dissipation
    let mut rows = Vec::new();
    run_with(setup(&text), None, None, None, |s, _| rows.push(*s)).unwrap();
    let all = |s: &areia::sim::Sample| s.energies.all_dissipated();
    let half = 0.5 * all(rows.last().unwrap());
    let first = rows
        .iter()
        .position(|s| s.energies.dissipated >= half)
        .unwrap();
    let when = format!("stop_when = \"dissipated >= {half:e}\"\n");
    let stopping = text.replace("[contact.particle]", &format!("{when}[contact.particle]"));
    let sa = run_with(setup(&stopping), None, Some(&a), None, |_, _| {}).unwrap();
    let (t, x) = sa.stopped.expect("stopped");
    assert_eq!(sa.steps, rows[first].step);
    assert_eq!(t, rows[first].time);
    assert!(x >= half && x == rows[first].energies.dissipated);
    let summary = sa.lines().join("\n");
    assert!(summary.contains("stopped            at t ="), "{summary}");
    assert!(summary.contains("dissipated"), "{summary}");
    // interrupted at an earlier row, then resumed
    let n = rows[first / 2].step;
    let stop = AtomicBool::new(false);
    let sb = run_with(setup(&stopping), None, Some(&b), Some(&stop), |s, _| {
        if s.step == n {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert_eq!(sb.steps, n);
    assert!(sb.stopped.is_none());
    let AnyCheckpoint::D2(c) = load(&checkpoint_path(&b)).unwrap() else {
        panic!()
    };
    let (setup_b, state, tally) = c.into_parts();
    let sb2 = run_resumed(setup_b, state, tally, Some(&b), None, |_, _| {}).unwrap();
    assert_eq!((sb2.steps, sb2.stopped), (sa.steps, sa.stopped));
    // a count: the first row with four contacts
    let counted = text.replace(
        "[contact.particle]",
        "stop_when = \"contacts >= 4\"\n[contact.particle]",
    );
    let sc = run_with(setup(&counted), None, None, None, |_, _| {}).unwrap();
    let k = rows.iter().position(|s| s.contacts >= 4).unwrap();
    assert_eq!(sc.steps, rows[k].step);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Hostile `stop_when`: no operator, an unknown or misspelt quantity, a
/// value that is not a finite number.
#[test]
fn a_bad_stop_criterion_is_refused_with_what_to_write() {
    for (when, says) in [
        ("kinetic 1e-3", "write \"<quantity> >= <value>\""),
        ("kinetik <= 1e-3", "did you mean `kinetic`"),
        ("pressure >= 1", "unknown quantity `pressure`"),
        ("kinetic <= fast", "is not a finite number"),
        ("kinetic <= inf", "is not a finite number"),
    ] {
        let text = DROP.replace(
            "settle_kinetic = 1e-9",
            &format!("stop_when = \"{when}\"\nsettle_kinetic = 1e-9"),
        );
        let e = load_str(&text, "settle.toml", Path::new("."))
            .err()
            .expect("refused");
        assert_eq!(e.field, "time.stop_when");
        assert_eq!(e.line, 9, "{e}");
        assert!(e.to_string().contains(says), "{when}: {e}");
    }
}

/// `discharged_count` and `discharged_mass` count the outlets' grains:
/// the drop falls into an outlet row by row, and the run stops at the
/// first diagnostics row after the first row of three has gone.
#[test]
fn a_run_stops_when_the_outlets_have_discharged_enough() {
    let text = DROP
        .replace(
            "settle_kinetic = 1e-9\nsettle_time = 0.02\n",
            "stop_when = \"discharged_count >= 3\"\n",
        )
        .replace(
            "[output]",
            "[[outlets]]\nregion_min = [0.0, 0.0]\nregion_max = [0.1, 0.02]\n[output]",
        );
    let s = run_with(setup(&text), None, None, None, |_, _| {}).unwrap();
    let (t, x) = s.stopped.expect("stopped");
    println!(
        "stopped at t = {t} s with {x} discharged, {} left",
        s.mobile_end
    );
    assert_eq!((x, s.mobile_end), (3.0, 3));
    let m = s.discharged.unwrap().1;
    let mass = text.replace(
        "discharged_count >= 3",
        &format!("discharged_mass >= {:e}", m),
    );
    let s2 = run_with(setup(&mass), None, None, None, |_, _| {}).unwrap();
    assert_eq!(s2.stopped, Some((t, m)));
}
