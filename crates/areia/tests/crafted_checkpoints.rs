//! A checkpoint is input: one crafted with a valid checksum but content
//! that cannot be continued (a missing position, a pair index out of
//! range, no particles, a zero interval, a step beyond the end, a NaN, a
//! wall that is no wall) is
//! refused by `from_bytes` with the file's name and what is wrong, never
//! accepted and never a panic.

use std::path::Path;

use areia::checkpoint::{AnyCheckpoint, Checkpoint, CheckpointError, HEADER, from_bytes};
use areia::math::D2;
use areia::scenario::{AnyScenario, load_str};
use serde_json::{Value, json};

const SCENARIO: &str = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.2, 0.2]
[time]
dt = 1e-5
steps = 400
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.6
friction = 0.4
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
[[particles]]
source = "lattice"
lattice = "hexagonal"
origin = [0.05, 0.005]
counts = [8, 4]
radius = 0.005
density = 2500.0
mass_model = "sphere"
"#;

/// The checkpoint after 200 steps (grains resting on the floor and on each
/// other: pairs and contact history), as JSON to edit.
fn good() -> Value {
    let AnyScenario::D2(setup) = load_str(SCENARIO, "c.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    let mut sim = setup.simulation().unwrap();
    for _ in 0..200 {
        sim.step().unwrap();
    }
    let c = Checkpoint::new(&setup, sim.state());
    serde_json::to_value(&c).unwrap()
}

/// The bytes of the edited checkpoint, with a valid header and checksum.
fn bytes(v: &Value) -> Vec<u8> {
    let c: Checkpoint<D2> = serde_json::from_value(v.clone()).expect("still decodes");
    c.to_bytes()
}

fn refused(v: &Value, expect: &str) {
    match from_bytes(&bytes(v), "crafted.ckp") {
        Err(e @ CheckpointError::Invalid { .. }) => {
            let shown = e.to_string();
            assert!(
                shown.starts_with("crafted.ckp: ") && shown.contains(expect),
                "expected {expect:?}: {shown}"
            );
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("accepted; expected {expect:?}"),
    }
}

#[test]
fn crafted_checkpoints_are_refused_with_the_reason() {
    let g = good();
    assert!(matches!(
        from_bytes(&bytes(&g), "ok.ckp"),
        Ok(AnyCheckpoint::D2(_))
    ));
    assert!(
        !g["state"]["pairs"].as_array().unwrap().is_empty(),
        "the state has pairs to corrupt"
    );
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut v = g.clone();
        f(&mut v);
        v
    };
    // a missing position
    refused(
        &edit(&|v| {
            v["state"]["particles"]["pos"].as_array_mut().unwrap().pop();
        }),
        "has 32 entries for 31 particles",
    );
    // a pair index out of range
    refused(
        &edit(&|v| v["state"]["pairs"][0] = json!([0, 1_000_000])),
        "pair [0, 1000000]",
    );
    // no particles at all (every array emptied, counts to match)
    refused(
        &edit(&|v| {
            let p = v["state"]["particles"].as_object_mut().unwrap();
            for (_, a) in p.iter_mut() {
                if let Some(a) = a.as_array_mut() {
                    a.clear();
                }
            }
            p.insert("mobile".into(), json!(0));
            let s = v["state"].as_object_mut().unwrap();
            s.insert("pairs".into(), json!([]));
            s.insert("images".into(), json!([]));
            s.insert("list_ref_pos".into(), json!([]));
            for k in ["x_prev", "v_prev", "w_prev", "disp", "dtheta"] {
                s["aux"][k] = json!([]);
            }
            s.insert("contacts".into(), g["state"]["contacts"].clone());
            let c = s["contacts"].as_object_mut().unwrap();
            for (_, a) in c.iter_mut() {
                if let Some(a) = a.as_array_mut() {
                    a.clear();
                }
            }
        }),
        "no particles",
    );
    // a list built after now (the turning walls' rebuild test measures
    // the turn since the build)
    refused(
        &edit(&|v| v["state"]["list_time"] = json!(1e9)),
        "list build time",
    );
    // intervals of zero steps
    refused(
        &edit(&|v| v["output_every"] = json!(0)),
        "diagnostics interval of 0",
    );
    refused(
        &edit(&|v| v["files"]["checkpoint_every"] = json!(0)),
        "checkpoint interval of 0",
    );
    // a step beyond the end, a run of no steps
    refused(
        &edit(&|v| v["state"]["step"] = json!(401)),
        "beyond the run's 400",
    );
    refused(&edit(&|v| v["steps"] = json!(0)), "0 steps");
    // a NaN velocity: JSON has none, so a marker value is replaced by NaN
    // in the MessagePack bytes, and the checksum recomputed
    let marked = edit(&|v| v["state"]["particles"]["vel"][3] = json!([0.0, 1234.5678]));
    let mut b = bytes(&marked);
    let mut pat = vec![0xcb];
    pat.extend_from_slice(&1234.5678f64.to_be_bytes());
    let at = b.windows(9).position(|w| w == pat).expect("the marker");
    b[at + 1..at + 9].copy_from_slice(&f64::NAN.to_be_bytes());
    let h = areia::checkpoint::fnv1a(&b[HEADER..]);
    b[HEADER - 8..HEADER].copy_from_slice(&h.to_le_bytes());
    match from_bytes(&b, "nan.ckp") {
        Err(e) => assert!(
            e.to_string().starts_with("nan.ckp: ") && e.to_string().contains("non-finite"),
            "{e}"
        ),
        Ok(_) => panic!("a NaN velocity accepted"),
    }
    // a time step of zero, a material without a law
    refused(&edit(&|v| v["params"]["dt"] = json!(0.0)), "time step");
    refused(
        &edit(&|v| v["state"]["particles"]["material"][0] = json!(7)),
        "material 7",
    );
    // frames 0 px wide, video at 0 fps
    refused(
        &edit(&|v| v["files"]["style"]["width"] = json!(0)),
        "px wide",
    );
    refused(
        &edit(&|v| v["files"]["fps"] = json!(0)),
        "frames per second",
    );
    // a wall whose normal is not a unit vector, a cylinder of negative
    // radius
    refused(
        &edit(&|v| v["params"]["walls"][0]["normal"] = json!([0.0, 3.0])),
        "wall 0: a flat wall whose normal is not a unit vector",
    );
    refused(
        &edit(&|v| {
            v["params"]["walls"][1]["shape"] = json!({"Cylinder": {"radius": -1.0, "inside": true}})
        }),
        "wall 1: a cylinder of radius -1",
    );
    // servo walls: one the state lacks, one the state puts outside the
    // box, one with a negative target
    let servo = json!({"target": 5.0, "max_speed": 0.1, "gain": 1.0, "load": 0.0});
    refused(
        &edit(&|v| v["params"]["walls"][3]["servo"] = servo.clone()),
        "the state holds 0 servo walls, the parameters 1",
    );
    let with_servo = |v: &mut Value, point: Value, target: f64| {
        v["params"]["walls"][3]["servo"] = servo.clone();
        let mut w = v["params"]["walls"][3].clone();
        w["point"] = point;
        w["servo"]["target"] = json!(target);
        v["state"]["servo_walls"] = json!([w]);
    };
    refused(
        &edit(&|v| with_servo(v, json!([0.1, 0.5]), 5.0)),
        "servo wall 0 is not the parameters' wall, or lies outside the box",
    );
    refused(
        &edit(&|v| with_servo(v, json!([0.1, 0.15]), -5.0)),
        "servo wall 0: a servo wall with target -5 N",
    );
    // a pressure that is not a positive number
    refused(
        &edit(&|v| {
            with_servo(v, json!([0.1, 0.15]), 5.0);
            v["state"]["servo_walls"][0]["servo"]["pressure"] = json!(-200.0);
        }),
        "servo wall 0: a servo wall with target 5 N, max_speed 0.1 m/s, gain 1, load 0 N, pressure -200 Pa",
    );
    // an inserter whose events come every 0 steps
    refused(
        &edit(&|v| {
            v["params"]["inserters"] = json!([{
                "min": [0.0, 0.1], "max": [0.2, 0.2], "rate": 100.0, "count": 5,
                "every": 0, "radius": [0.005, 0.005], "mass_coefficient": 1000.0,
                "mass_power": 3, "inertia_factor": 0.4, "velocity": [0.0, 0.0],
                "material": 0, "kind": 0, "seed": 1
            }])
        }),
        "inserter 0: an inserter with an invalid",
    );
}
