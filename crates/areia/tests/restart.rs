//! Checkpoint and restart: 2n steps in one go and n + resume + n give
//! byte-identical final state (checkpoint files) and diagnostics; damaged
//! or foreign checkpoints are refused with a clear error.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use areia::checkpoint::{AnyCheckpoint, CheckpointError, from_bytes, load};
use areia::prelude::*;
use areia::run::{checkpoint_path, run_resumed, run_with};
use areia::scenario::{AnyScenario, Setup, load_str};

const N: u64 = 1500;

fn scenario(integrator: &str) -> String {
    format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.2, 0.2]
[time]
dt = 1e-5
steps = {steps}
integrator = "{integrator}"
[contact.particle]
law = "linear"
k_r = 1e5
{damping}
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "particles"
count = 400
sides = ["y_min"]
[[walls]]
kind = "box"
sides = ["x_min", "x_max"]
[[particles]]
source = "random"
region_min = [0.0, 0.01]
region_max = [0.2, 0.1]
count = 150
radius_range = [0.003, 0.006]
density = 2500.0
mass_model = "sphere"
velocity = [0.5, -0.2]
seed = 3
[output]
every = 50
checkpoint_every = {N}
"#,
        steps = 2 * N,
        // the central difference is unstable with damping
        damping = if integrator == "central-difference" {
            ""
        } else {
            "restitution = 0.6"
        },
    )
}

fn setup(text: &str) -> Setup<D2> {
    let AnyScenario::D2(s) = load_str(text, "restart.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    s
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("areia-restart-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn resume_is_bit_identical(integrator: &str) {
    let text = scenario(integrator);
    let (a, b) = (
        tmp(&format!("a-{integrator}")),
        tmp(&format!("b-{integrator}")),
    );
    // uninterrupted
    let sa = run_with(setup(&text), None, Some(&a), None, |_, _| {}).unwrap();
    assert_eq!(sa.steps, 2 * N);
    // interrupted at step N (as by Ctrl-C), then resumed from the checkpoint
    let stop = AtomicBool::new(false);
    let sb = run_with(setup(&text), None, Some(&b), Some(&stop), |s, _| {
        if s.step == N {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert_eq!(sb.steps, N);
    assert_eq!(
        sb.interrupted.as_deref(),
        Some(checkpoint_path(&b).as_path())
    );
    let AnyCheckpoint::D2(c) = load(&checkpoint_path(&b)).unwrap() else {
        panic!()
    };
    assert_eq!(c.state.step(), N);
    let (setup_b, state, tally) = c.into_parts();
    let sb2 = run_resumed(setup_b, state, tally, Some(&b), None, |_, _| {}).unwrap();
    assert_eq!(sb2.steps, 2 * N);
    assert_eq!(sb2.steps_taken, N);
    // the final checkpoints (state at 2N, run totals) are byte-identical
    let ca = std::fs::read(checkpoint_path(&a)).unwrap();
    let cb = std::fs::read(checkpoint_path(&b)).unwrap();
    assert!(ca.len() > 10_000);
    assert!(ca == cb, "final states differ ({integrator})");
    let da = std::fs::read(a.join("diagnostics.csv")).unwrap();
    let db = std::fs::read(b.join("diagnostics.csv")).unwrap();
    assert_eq!(
        da.iter().filter(|&&c| c == b'\n').count() as u64,
        1 + 2 * N / 50 + 1
    );
    assert!(da == db, "diagnostics differ ({integrator})");
    assert_eq!(
        std::fs::read(a.join("escapes.csv")).unwrap(),
        std::fs::read(b.join("escapes.csv")).unwrap()
    );
    assert_eq!(sa.total_end.to_bits(), sb2.total_end.to_bits());
    assert_eq!(sa.total_start.to_bits(), sb2.total_start.to_bits());
    assert_eq!(sa.max_overlap.to_bits(), sb2.max_overlap.to_bits());
}

#[test]
fn resume_is_bit_identical_verlet() {
    resume_is_bit_identical("velocity-verlet");
}

#[test]
fn resume_is_bit_identical_central_difference() {
    resume_is_bit_identical("central-difference");
}

#[test]
fn damaged_checkpoints_are_refused() {
    let dir = tmp("damaged");
    run_with(
        setup(&scenario("velocity-verlet")),
        None,
        Some(&dir),
        None,
        |_, _| {},
    )
    .unwrap();
    let good = std::fs::read(checkpoint_path(&dir)).unwrap();
    assert!(from_bytes(&good, "ok.ckp").is_ok());
    let why = |bytes: &[u8]| match from_bytes(bytes, "x.ckp") {
        Err(CheckpointError::Invalid { why, .. }) => why,
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("accepted"),
    };
    assert!(why(&good[..good.len() - 100]).contains("truncated"));
    assert!(why(&good[..20]).contains("not an areia checkpoint"));
    let mut v = good.clone();
    v[8] = 9;
    assert!(
        why(&v).contains("checkpoint format version 9; this areia"),
        "{}",
        why(&v)
    );
    let mut c = good.clone();
    let k = c.len() - 50;
    c[k] ^= 0x40;
    assert!(why(&c).contains("corrupt"));
    assert!(why(b"hello").contains("not an areia checkpoint"));
    assert!(matches!(
        load(&dir.join("missing.ckp")),
        Err(CheckpointError::Io { .. })
    ));
}
