//! The `areia` binary end to end: exit codes, files, messages.

use std::path::{Path, PathBuf};
use std::process::Command;

fn areia() -> Command {
    Command::new(env!("CARGO_BIN_EXE_areia"))
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("areia-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const SMALL: &str = r#"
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
[[particles]]
source = "lattice"
lattice = "hexagonal"
origin = [0.05, 0.01]
counts = [8, 4]
radius = 0.005
density = 2500.0
mass_model = "sphere"
[output]
every = 100
"#;

#[test]
fn run_writes_diagnostics_escapes_and_summary() {
    let d = tmp("run");
    let sc = d.join("small.toml");
    std::fs::write(&sc, SMALL).unwrap();
    let out = d.join("out");
    let o = areia()
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("particle-steps/s"), "{stdout}");
    assert!(stdout.contains("energy drift"));
    let diag = std::fs::read_to_string(out.join("diagnostics.csv")).unwrap();
    let mut lines = diag.lines();
    assert_eq!(lines.next().unwrap(), areia::output::DIAGNOSTICS_HEADER);
    assert!(
        areia::output::DIAGNOSTICS_HEADER.starts_with(
            "step,time,kinetic,potential,elastic,dissipated,total,max_overlap,max_overlap_rel,contacts,particles,escaped,"
        ),
        "the report's columns keep their places"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 21, "rows at steps 0, 100, ..., 2000");
    for r in &rows {
        assert_eq!(r.len(), 18);
        let total = r[2] + r[3] + r[4] + r[5];
        assert!(
            (r[6] - total).abs() <= 1e-12 * r[6].abs(),
            "total = sum of the four terms"
        );
        assert_eq!(r[10], 32.0);
    }
    assert!(
        std::fs::read_to_string(out.join("escapes.csv"))
            .unwrap()
            .starts_with("id,step,time")
    );
    assert!(
        std::fs::read_to_string(out.join("summary.txt"))
            .unwrap()
            .contains("steps              2000")
    );
}

#[test]
fn check_prints_derived_quantities() {
    let o = areia()
        .args([
            "check",
            repo().join("scenarios/s1_block2d.toml").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    // the peers' README: disc-disc e = 0.523, t_c = 2.60e-4 s; disc-wall e = 0.392, 3.75e-4 s
    assert!(s.contains("contact time 2.5952e-4 s"), "{s}");
    assert!(s.contains("restitution 0.5227"), "{s}");
    assert!(s.contains("contact time 3.7511e-4 s"), "{s}");
    assert!(s.contains("restitution 0.3915"), "{s}");
    assert!(s.contains("recommended dt"));
    assert!(
        s.contains("warning: time.dt = 1e-5 s resolves the shortest contact"),
        "{s}"
    );
    for f in [
        "block_drop.toml",
        "block_drop_analytic.toml",
        "block_drop_3d.toml",
    ] {
        let o = areia()
            .args(["check", repo().join("scenarios").join(f).to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn bad_scenario_exits_2_with_file_line_field() {
    let f = repo().join("crates/areia/tests/scenarios/bad/negative_kr.toml");
    let o = areia()
        .args(["check", f.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("negative_kr.toml:16:7: field `contact.particle.k_r`: must be positive"),
        "{e}"
    );
    let o = areia()
        .args([
            "run",
            f.to_str().unwrap(),
            "--out",
            tmp("bad").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = areia()
        .args(["run", "/no/such/file.toml"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read the scenario"));
}

#[test]
fn blow_up_exits_3_and_keeps_output() {
    // a soft spring hit at 3 m/s: the overlap runs past half a radius
    let text = SMALL
        .replace("k_r = 1e5\nrestitution = 0.5", "k_r = 50.0")
        .replace("gravity = [0.0, -9.81]", "gravity = [0.0, -200.0]");
    let d = tmp("blowup");
    let sc = d.join("soft.toml");
    std::fs::write(&sc, text).unwrap();
    let out = d.join("out");
    let o = areia()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("runaway overlap at step"), "{e}");
    assert!(e.contains("try dt <="), "{e}");
    let diag = std::fs::read_to_string(out.join("diagnostics.csv")).unwrap();
    let last = diag.lines().last().unwrap();
    let rel: f64 = last.split(',').nth(8).unwrap().parse().unwrap();
    assert!(rel > 0.5, "the last row is the failing step: {last}");
    assert!(
        std::fs::read_to_string(out.join("summary.txt"))
            .unwrap()
            .contains("STOPPED EARLY")
    );
}

#[test]
fn no_arguments_runs_the_embedded_block_drop() {
    let d = tmp("default");
    let o = areia().current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("500 mobile, 16000 frozen"), "{s}");
    assert!(s.contains("steps              30000"), "{s}");
    let diag = std::fs::read_to_string(d.join("areia-out/diagnostics.csv")).unwrap();
    assert_eq!(diag.lines().count(), 302);
}

#[test]
fn existing_results_need_force() {
    let d = tmp("force");
    let sc = d.join("small.toml");
    std::fs::write(&sc, SMALL).unwrap();
    let out = d.join("out");
    let run = |force: bool| {
        let mut c = areia();
        c.args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ]);
        if force {
            c.arg("--force");
        }
        c.output().unwrap()
    };
    assert!(run(false).status.success());
    let o = run(false);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already holds results"));
    assert!(run(true).status.success());
    let manifest = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    assert!(manifest.contains("areia_version = \"0.1.0\""), "{manifest}");
    assert_eq!(
        std::fs::read_to_string(out.join("scenario.toml")).unwrap(),
        SMALL
    );
}

/// Ctrl-C (SIGINT) writes a checkpoint and exits 130; `areia resume`
/// finishes the run, and the diagnostics equal an uninterrupted run's.
#[test]
fn interrupt_and_resume_match_an_uninterrupted_run() {
    let d = tmp("sigint");
    let text = SMALL
        .replace("steps = 2000", "steps = 1000000")
        .replace("every = 100", "every = 5000");
    let sc = d.join("long.toml");
    std::fs::write(&sc, &text).unwrap();
    let (full, cut) = (d.join("full"), d.join("cut"));
    let o = areia()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            full.to_str().unwrap(),
            "-q",
            "--threads",
            "1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    let child = areia()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            cut.to_str().unwrap(),
            "-q",
            "--threads",
            "1",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // wait until it has written a few rows, then interrupt
    let diag = cut.join("diagnostics.csv");
    for _ in 0..400 {
        if std::fs::read_to_string(&diag).is_ok_and(|s| s.lines().count() > 5) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("areia resume"), "{err}");
    let ckp = cut.join("checkpoint.ckp");
    assert!(ckp.exists());
    let o = areia()
        .args(["resume", ckp.to_str().unwrap(), "-q", "--threads", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("steps              1000000"));
    assert_eq!(
        std::fs::read(full.join("diagnostics.csv")).unwrap(),
        std::fs::read(&diag).unwrap()
    );
    // a damaged checkpoint is refused with exit code 2
    let bad = d.join("bad.ckp");
    std::fs::write(&bad, &std::fs::read(&ckp).unwrap()[..100]).unwrap();
    let o = areia()
        .args(["resume", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("truncated"));
}

/// Without ffmpeg the video falls back to an animated GIF, with a message;
/// `areia render` redraws frames and a video from the saved snapshots.
#[test]
fn video_falls_back_to_gif_and_render_redraws() {
    let d = tmp("video");
    let text = SMALL.replace(
        "[output]\nevery = 100",
        "[output]\nevery = 100\nformats = [\"csv\"]\nfiles_every = 500\nframes = [\"png\"]\nframes_every = 500\nvideo = \"mp4\"",
    );
    let sc = d.join("v.toml");
    std::fs::write(&sc, &text).unwrap();
    let out = d.join("out");
    let o = areia()
        .env("AREIA_FFMPEG", "/nonexistent/ffmpeg")
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("/nonexistent/ffmpeg not found: writing an animated GIF instead of MP4"),
        "{s}"
    );
    assert!(out.join("video.gif").exists() && !out.join("video.mp4").exists());
    assert!(out.join("frames/frame_00002000.png").exists());
    std::fs::remove_dir_all(out.join("frames")).unwrap();
    let o = areia()
        .env("AREIA_FFMPEG", "/nonexistent/ffmpeg")
        .args([
            "render",
            out.to_str().unwrap(),
            "--formats",
            "png,svg",
            "--video",
            "gif",
            "--color-by",
            "id",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("5 frames in"));
    for step in [0, 500, 1000, 1500, 2000] {
        assert!(out.join(format!("frames/frame_{step:08}.png")).exists());
        assert!(out.join(format!("frames/frame_{step:08}.svg")).exists());
    }
    assert!(out.join("plots.png").exists());
}
