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
        assert_eq!(r.len(), 20);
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
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("error: /no/such/file.toml: cannot read: No such file or directory"),
        "{err}"
    );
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
    // the advice is always a step smaller than the one that failed (1e-5 s)
    let advised: f64 = e
        .split("try dt <= ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.trim_end_matches([',', ';', ')']).parse().ok())
        .unwrap_or_else(|| panic!("{e}"));
    assert!(advised > 0.0 && advised < 1e-5, "{advised}: {e}");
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
    assert!(String::from_utf8_lossy(&o.stderr).contains("already holds a run"));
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
    // the run's folder stands for its checkpoint; a folder without one is
    // refused, naming it
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = areia()
        .args(["resume", empty.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("empty: the folder holds no checkpoint.ckp"),
        "{err}"
    );
    let o = areia()
        .args(["resume", cut.to_str().unwrap(), "-q", "--threads", "1"])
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

/// Ctrl-C in a terminal reaches the whole foreground process group, ffmpeg
/// included: the run still exits 130 with its checkpoint, summary, plots
/// and the MP4 of the frames so far. The signal goes to the group, as a
/// terminal sends it.
#[test]
fn ctrl_c_to_the_process_group_keeps_the_mp4() {
    use std::os::unix::process::CommandExt;
    let ffmpeg = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ffmpeg {
        assert!(
            std::env::var_os("CI").is_none(),
            "ffmpeg is missing: .ci/run must install it"
        );
        skipped("ffmpeg not found");
        return;
    }
    let d = tmp("sigint-group");
    let text = SMALL
        .replace("steps = 2000", "steps = 1000000")
        .replace("every = 100", "every = 1000")
        + "frames = [\"png\"]\nframes_every = 2000\nvideo = \"mp4\"\nimage_width = 200\n";
    let sc = d.join("long.toml");
    std::fs::write(&sc, &text).unwrap();
    let out = d.join("out");
    let child = areia()
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["-q", "--threads", "1"])
        .process_group(0)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let frames = out.join("frames");
    for _ in 0..1000 {
        if std::fs::read_dir(&frames).is_ok_and(|r| r.count() >= 4) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // kill -INT -PGID: the whole group, ffmpeg included
    let kill = Command::new("kill")
        .args(["-INT", "--", &format!("-{}", child.id())])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("areia resume"), "{err}");
    for f in ["summary.txt", "plots.png", "checkpoint.ckp", "video.mp4"] {
        assert!(out.join(f).exists(), "{f} missing; {err}");
    }
    let mp4 = std::fs::metadata(out.join("video.mp4")).unwrap().len();
    assert!(mp4 > 1000, "video.mp4 has {mp4} bytes");
}

/// `ffprobe`'s count of the video frames in `f`.
fn video_frames(f: &Path) -> usize {
    let o = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames", "-of", "csv=p=0"])
        .arg(f)
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

/// A resumed run's video holds the whole run, not only the frames after
/// the resume: it starts again from the PNG frames of the earlier steps.
#[test]
fn a_resumed_video_holds_the_whole_run() {
    let ffmpeg = Command::new("ffprobe")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ffmpeg {
        assert!(
            std::env::var_os("CI").is_none(),
            "ffprobe is missing: .ci/run must install it"
        );
        skipped("ffprobe not found");
        return;
    }
    let d = tmp("resume-video");
    // checkpoints at 1000 and 2000 of 2500 steps; a frame every 200 steps
    let text = SMALL.replace("steps = 2000", "steps = 2500")
        + "frames = [\"png\"]\nframes_every = 200\nvideo = \"mp4\"\nimage_width = 200\ncheckpoint_every = 1000\n";
    let sc = d.join("v.toml");
    std::fs::write(&sc, &text).unwrap();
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
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(video_frames(&out.join("video.mp4")), 13);
    // resume from the checkpoint at step 2000, as after a kill there
    let o = areia()
        .args(["resume", out.join("checkpoint.ckp").to_str().unwrap(), "-q"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resuming at step 2000"), "{err}");
    assert_eq!(video_frames(&out.join("video.mp4")), 13, "{err}");
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        !names.iter().any(|n| n.starts_with("video.from")),
        "{names:?}"
    );
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A folder holds one run: `--force` removes what the previous run wrote
/// (state files, checkpoint, video, frames) and nothing else; a resume into
/// another folder refuses one that holds a run, and makes a complete copy
/// of the run in a new one; a run killed early leaves its folder visibly
/// incomplete (manifest "running", no summary).
#[test]
fn a_folder_holds_one_run() {
    let d = tmp("one-run");
    let rich = SMALL.replace("steps = 2000", "steps = 2500")
        + "formats = [\"vtk\", \"csv\", \"dump\"]\ncheckpoint_every = 1000\nframes = [\"png\"]\nframes_every = 500\nvideo = \"gif\"\nimage_width = 200\n";
    let (a_toml, b_toml) = (d.join("a.toml"), d.join("b.toml"));
    std::fs::write(&a_toml, &rich).unwrap();
    std::fs::write(&b_toml, SMALL).unwrap();
    let out = d.join("out");
    let run = |sc: &Path, out: &Path, extra: &[&str]| {
        areia()
            .args([
                "run",
                sc.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "-q",
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&a_toml, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a_diag = std::fs::read_to_string(out.join("diagnostics.csv")).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::write(out.join("frames/sketch.png"), "mine").unwrap();
    // without --force: refused, nothing touched
    let o = run(&b_toml, &out, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(out.join("checkpoint.ckp").exists());
    let o = run(&b_toml, &out, &["--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let names = names_in(&out);
    for n in &names {
        assert!(
            !(n.starts_with("particles")
                || n.starts_with("state_")
                || n.starts_with("dump")
                || n.starts_with("video")
                || n == "checkpoint.ckp"),
            "the previous run's {n} is still there: {names:?}"
        );
    }
    assert!(names.contains(&"notes.txt".to_string()), "{names:?}");
    assert_eq!(names_in(&out.join("frames")), ["sketch.png"]);
    let m: toml::Table = std::fs::read_to_string(out.join("manifest.toml"))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(m["status"].as_str(), Some("complete"));
    assert!(m.get("resumed_at_step").is_none());
    let listed: Vec<&str> = m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let mut present: Vec<&str> = names
        .iter()
        .map(String::as_str)
        .filter(|n| *n != "notes.txt" && *n != "frames")
        .collect();
    present.sort();
    assert_eq!(listed, present);

    // resume run A from its checkpoint (step 2000) into other folders
    let a = d.join("a");
    let o = run(&a_toml, &a, &[]);
    assert!(o.status.success());
    let resume = |out: &Path, extra: &[&str]| {
        areia()
            .args(["resume", a.join("checkpoint.ckp").to_str().unwrap()])
            .args(["--out", out.to_str().unwrap(), "-q"])
            .args(extra)
            .output()
            .unwrap()
    };
    // `out` holds run B: refused without --force
    let o = resume(&out, &[]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("scenario.toml")).unwrap(),
        SMALL
    );
    // a new folder: a complete run, identical to the uninterrupted one
    let new = d.join("new");
    let o = resume(&new, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(new.join("diagnostics.csv")).unwrap(),
        a_diag
    );
    assert_eq!(
        std::fs::read_to_string(new.join("scenario.toml")).unwrap(),
        rich
    );
    assert_eq!(
        std::fs::read(new.join("dump.lammpstrj")).unwrap(),
        std::fs::read(a.join("dump.lammpstrj")).unwrap()
    );

    // a --force rerun killed at once: no old summary, manifest "running"
    let long = SMALL.replace("steps = 2000", "steps = 100000000");
    std::fs::write(&b_toml, &long).unwrap();
    let mut child = areia()
        .args([
            "run",
            b_toml.to_str().unwrap(),
            "--out",
            a.to_str().unwrap(),
        ])
        .args(["-q", "--force"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let manifest = a.join("manifest.toml");
    for _ in 0..2000 {
        let status = std::fs::read_to_string(&manifest)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .and_then(|m| m.get("status").and_then(|s| s.as_str().map(String::from)));
        if status.as_deref() == Some("running") {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let m: toml::Table = std::fs::read_to_string(&manifest).unwrap().parse().unwrap();
    assert_eq!(m["status"].as_str(), Some("running"));
    assert!(!a.join("summary.txt").exists());
    assert!(!a.join("checkpoint.ckp").exists());
}

/// `areia render` on a run without CSV snapshots (the default run's
/// folder) cannot redraw its frames: it says why and exits 2, not 0; plots
/// alone it redraws.
#[test]
fn render_without_snapshots_says_why() {
    let d = tmp("render-none");
    let sc = d.join("s.toml");
    std::fs::write(&sc, SMALL).unwrap();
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
    assert!(o.status.success());
    let o = areia()
        .args(["render", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no state_<step>.csv snapshots"), "{err}");
    let o = areia()
        .args(["render", out.to_str().unwrap(), "--formats", "none"])
        .args(["--video", "none"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `areia average DIR --from T0 --to T1` writes stress_mean.csv (the
/// mean of each stress.csv column per slab over the window, checked here
/// against the rows themselves) and fields_mean.vti (the mean of the
/// fields files in the window, checked point by point); a run without
/// either output, an empty window and a window past the run are refused
/// with exit 2 and what to do, and a forced rerun removes the means.
#[test]
fn average_writes_the_window_means() {
    let d = tmp("average");
    let sc = d.join("s.toml");
    let text = SMALL.replace(
        "[output]\nevery = 100",
        "[output]\nevery = 100\nstress_bins = 4\nformats = [\"fields\"]\nfields_width = 0.02\nfiles_every = 500",
    );
    std::fs::write(&sc, &text).unwrap();
    let out = d.join("out");
    let run = |toml: &Path| {
        areia()
            .args([
                "run",
                toml.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "-q",
                "--force",
            ])
            .output()
            .unwrap()
    };
    assert!(run(&sc).status.success());
    let o = areia()
        .args([
            "average",
            out.to_str().unwrap(),
            "--from",
            "0.0045",
            "--to",
            "0.0155",
        ])
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(msg.contains("stress_mean.csv: 11 rows per slab"), "{msg}");
    assert!(msg.contains("fields_mean.vti: mean of 3 files"), "{msg}");
    // the mean of slab 2's solid fraction over steps 500..=1500
    let rows = std::fs::read_to_string(out.join("stress.csv")).unwrap();
    let xs: Vec<f64> = rows
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[2] == "2" && (500..=1500).contains(&c[0].parse::<u64>().unwrap()))
        .map(|c| c[6].parse().unwrap())
        .collect();
    assert_eq!(xs.len(), 11);
    let mean = xs.iter().sum::<f64>() / 11.0;
    let means = std::fs::read_to_string(out.join("stress_mean.csv")).unwrap();
    let head: Vec<&str> = means.lines().next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "solid_fraction").unwrap();
    let slab2: Vec<&str> = means.lines().nth(3).unwrap().split(',').collect();
    assert_eq!(slab2[0], "2");
    let got: f64 = slab2[col].parse().unwrap();
    assert!(
        (got - mean).abs() <= 1e-15 * mean.abs().max(1.0),
        "{got} {mean}"
    );
    // the fields' mean is the mean of the three files, point by point
    let read = |name: &str| {
        areia::average::read_fields_vti(&std::fs::read(out.join(name)).unwrap()).unwrap()
    };
    let fs: Vec<_> = [500, 1000, 1500]
        .iter()
        .map(|s| read(&format!("fields_{s:08}.vti")))
        .collect();
    let m = read("fields_mean.vti");
    assert_eq!(m.grid, fs[0].grid);
    for k in 0..m.grid.len() {
        let want = (fs[0].density[k] + fs[1].density[k] + fs[2].density[k]) / 3.0;
        assert!((m.density[k] - want).abs() <= 1e-12 * want.abs().max(1.0));
        let want = (fs[0].contact[k][1][1] + fs[1].contact[k][1][1] + fs[2].contact[k][1][1]) / 3.0;
        assert!((m.contact[k][1][1] - want).abs() <= 1e-12 * want.abs().max(1.0));
    }
    // refused: past the run, an empty window, a run with neither output
    let refused = |args: &[&str], want: &str| {
        let o = areia()
            .arg("average")
            .arg(&out)
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(want), "{err}");
    };
    refused(&["--from", "5"], "no row with a time in");
    refused(
        &["--from", "0.01", "--to", "0.005"],
        "--from must not exceed --to",
    );
    let plain = d.join("plain.toml");
    std::fs::write(&plain, SMALL).unwrap();
    assert!(run(&plain).status.success());
    assert!(!out.join("stress_mean.csv").exists() && !out.join("fields_mean.vti").exists());
    refused(&[], "nothing to average");
    // a file or a missing path instead of the run's folder
    let o = areia().arg("average").arg(&sc).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a folder"));
    let o = areia()
        .arg("average")
        .arg(d.join("nowhere"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no such folder"));
}

/// Says that a check was skipped where the test summary shows it: written
/// to the process's stderr directly, which the test harness does not
/// capture (it captures `println!`/`eprintln!` of passing tests only).
fn skipped(why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED ({}): {why}", module_path!());
}

/// `--set PATH=VALUE` overrides scenario fields (repeatable): the run
/// follows them, its scenario.toml holds them at their lines, the manifest
/// records the command line; a bad override is refused with exit 2.
#[test]
fn set_overrides_scenario_fields() {
    let d = tmp("set");
    let sc = d.join("s.toml");
    std::fs::write(&sc, SMALL).unwrap();
    let out = d.join("out");
    let o = areia()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ])
        .args(["--set", "time.steps=500", "--set", "output.every=50"])
        .args(["--set", "particles[0].counts=[4, 2]"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("steps              500"), "{stdout}");
    assert!(stdout.contains("8 mobile"), "{stdout}");
    let kept = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert_eq!(
        kept,
        SMALL
            .replace("steps = 2000", "steps = 500")
            .replace("every = 100", "every = 50")
            .replace("counts = [8, 4]", "counts = [4, 2]")
    );
    let rows = std::fs::read_to_string(out.join("diagnostics.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 11);
    let m = std::fs::read_to_string(out.join("manifest.toml")).unwrap();
    assert!(m.contains("--set time.steps=500"), "{m}");
    let o = areia()
        .args(["check", sc.to_str().unwrap(), "--set", "time.dt=-1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("(with --set):7:6: field `time.dt`"), "{err}");
}

/// Overlaps above the usual 1 % guard are warned about: predicted by
/// `check` (the block drop's soft grains: 15.5 % and 21.9 % of the radius),
/// and reached by a run (the summary); a stiff enough law is not.
#[test]
fn overlaps_above_one_percent_are_warned() {
    let o = areia()
        .args([
            "check",
            repo().join("scenarios/block_drop.toml").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("particle-wall: the predicted peak overlap, 21.90 % of the radius")
            && s.contains("particle-particle: the predicted peak overlap, 15.48 %"),
        "{s}"
    );
    let d = tmp("overlap-guard");
    let sc = d.join("s.toml");
    std::fs::write(&sc, SMALL).unwrap();
    let run = |extra: &[&str]| {
        let o = areia()
            .args([
                "run",
                sc.to_str().unwrap(),
                "--out",
                d.join("out").to_str().unwrap(),
            ])
            .args(["-q", "--force"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // 0.2 s, k_r = 1e5: 1.23 % reached after the fall
    let soft = run(&["--set", "time.steps=20000"]);
    assert!(
        soft.contains(
            "the largest overlap, 1.23 % of the smaller radius, exceeds the usual DEM guard of 1 %"
        ),
        "{soft}"
    );
    // k_r = 1e7 (dt 1e-6): 0.122 %
    let stiff = run(&[
        "--set",
        "time.steps=200000",
        "--set",
        "contact.particle.k_r=1e7",
        "--set",
        "time.dt=1e-6",
    ]);
    assert!(!stiff.contains("exceeds the usual DEM guard"), "{stiff}");
}

/// Killed (SIGKILL) at several moments, a run's folder is always either
/// visibly incomplete (manifest "running", no summary) or complete; a
/// checkpoint left behind always resumes, and the resumed run equals the
/// uninterrupted one.
#[test]
fn killed_at_any_moment_the_folder_stays_consistent() {
    let d = tmp("kill-moments");
    // about 3 s of run here (2.6 µs a step), a checkpoint every 0.26 s
    let text = SMALL
        .replace("steps = 2000", "steps = 1200000")
        .replace("every = 100", "every = 1000")
        + "checkpoint_every = 100000\nformats = [\"csv\"]\nfiles_every = 200000\n";
    let sc = d.join("k.toml");
    std::fs::write(&sc, &text).unwrap();
    let reference = d.join("ref");
    let o = areia()
        .args([
            "run",
            sc.to_str().unwrap(),
            "--out",
            reference.to_str().unwrap(),
            "-q",
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    let want = std::fs::read_to_string(reference.join("diagnostics.csv")).unwrap();
    let status = |dir: &Path| -> Option<String> {
        std::fs::read_to_string(dir.join("manifest.toml"))
            .ok()?
            .parse::<toml::Table>()
            .ok()?
            .get("status")?
            .as_str()
            .map(String::from)
    };
    let mut resumed = 0;
    for (k, ms) in [5u64, 150, 400, 800, 1500, 2500].into_iter().enumerate() {
        let out = d.join(format!("run{k}"));
        let mut child = areia()
            .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .args(["-q", "--threads", "1"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(ms));
        let _ = child.kill();
        child.wait().unwrap();
        match status(&out).as_deref() {
            Some("complete") => {
                assert!(out.join("summary.txt").exists());
                assert_eq!(
                    std::fs::read_to_string(out.join("diagnostics.csv")).unwrap(),
                    want
                );
                continue;
            }
            Some("running") | None => {
                assert!(
                    !out.join("summary.txt").exists(),
                    "killed at {ms} ms: a summary"
                );
            }
            Some(s) => panic!("killed at {ms} ms: status {s}"),
        }
        let ckp = out.join("checkpoint.ckp");
        if !ckp.exists() {
            continue;
        }
        let o = areia()
            .args(["resume", ckp.to_str().unwrap(), "-q"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "killed at {ms} ms: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(status(&out).as_deref(), Some("complete"));
        assert_eq!(
            std::fs::read_to_string(out.join("diagnostics.csv")).unwrap(),
            want,
            "killed at {ms} ms"
        );
        resumed += 1;
    }
    println!("{resumed} of 6 killed runs resumed from their checkpoint");
    // kills after the first checkpoint leave one to resume from
    assert!(resumed >= 1, "no kill left a checkpoint");
}
