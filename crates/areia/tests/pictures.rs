//! Frames, video and plots: PNG frames decode with the expected size and
//! show each particle in its colour at its centre; PostScript renders with
//! Ghostscript; SVG parses with one circle per particle; the MP4 made through
//! ffmpeg has the right frame count (ffprobe); without ffmpeg the run falls
//! back to an animated GIF with a message; plots are written.
//! Ghostscript and ffmpeg are installed by `.ci/run`; where they are missing
//! those checks fail under CI and are skipped, loudly, elsewhere.

use std::path::{Path, PathBuf};
use std::process::Command;

use areia::prelude::*;
use areia::render::{FrameStyle, colormap, raster, scene};
use areia::run::run;
use areia::scenario::{AnyScenario, Setup, load_str};

const SCENARIO: &str = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.2, 0.1]
[time]
dt = 1e-5
steps = 1000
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
origin = [0.05, 0.01]
counts = [8, 3]
radius = 0.005
density = 2500.0
mass_model = "sphere"
type = 1
[output]
every = 100
frames = ["png", "svg", "ps"]
frames_every = 250
video = "mp4"
color_by = "type"
image_width = 640
"#;

fn setup(text: &str) -> Setup<D2> {
    let AnyScenario::D2(s) = load_str(text, "pictures.toml", Path::new(".")).unwrap() else {
        panic!()
    };
    s
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("areia-pictures-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn tool(name: &str, arg: &str) -> bool {
    let ok = Command::new(name)
        .arg(arg)
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!("{name} is missing: .ci/run must install it");
        }
        skipped(&format!("{name} not found"));
    }
    ok
}

#[test]
fn png_frame_shows_particles_where_they_are() {
    let s = setup(SCENARIO);
    let sim = s.simulation().unwrap();
    let style = FrameStyle {
        width: 640,
        color_by: areia::render::ColorBy::Speed,
        view: [0.0, 1.0, 0.0],
        range: None,
    };
    let prm = sim.params();
    let sc = scene(
        &sim.particles,
        prm.box_min,
        prm.box_max,
        &prm.walls,
        0.0,
        &style,
    );
    let png = raster(&sc).encode_png().unwrap();
    // decode with the png crate, independently of the encoder
    let dec = png::Decoder::new(std::io::Cursor::new(png));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (sc.width, sc.height));
    assert_eq!(info.width, 640);
    // the box is 2:1, so the plot area is too
    let [l, t, rr, b] = sc.area;
    assert!(((rr - l) / (b - t) - 2.0).abs() < 1e-9);
    let px = |x: f64, y: f64| {
        let k = (info.line_size * y as usize) + 4 * x as usize;
        [buf[k], buf[k + 1], buf[k + 2]]
    };
    // at rest every particle has speed 0: the colour map's lowest colour
    for d in &sc.discs {
        assert_eq!(px(d.x, d.y), colormap(0.0), "pixel at a particle centre");
    }
    // particle centres: x of the first disc from the world position
    let x0 = sim.particles.pos[0].x;
    let scale = (rr - l) / 0.2;
    assert!(
        (sc.discs.iter().map(|d| d.x).fold(f64::MAX, f64::min) - (l + x0 * scale)).abs() < 1e-9
    );
    // just above the top row (smallest image y) is background
    let d0 = sc
        .discs
        .iter()
        .min_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)))
        .unwrap();
    assert_eq!(
        px(d0.x, d0.y - 1.5 * d0.r),
        [255, 255, 255],
        "above the block: white"
    );
}

#[test]
fn run_writes_frames_video_and_plots() {
    let dir = tmp("run");
    let summary = run(setup(SCENARIO), Some(&dir), |_, _| {}).unwrap();
    let frames = dir.join("frames");
    for step in [0, 250, 500, 750, 1000] {
        for ext in ["png", "svg", "eps"] {
            assert!(
                frames.join(format!("frame_{step:08}.{ext}")).exists(),
                "{step} {ext}"
            );
        }
    }
    assert!(dir.join("plots.png").exists() && dir.join("plots.svg").exists());
    // SVG parses (Python's XML parser) with one circle per particle
    let svg = frames.join("frame_00001000.svg");
    let o = Command::new("python3")
        .args(["-c", "import sys, xml.etree.ElementTree as E; r = E.parse(sys.argv[1]).getroot(); print(len(r.findall('{http://www.w3.org/2000/svg}circle')))"])
        .arg(&svg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "24");
    // a type-coloured frame: particles of type 1 in the palette's second colour
    if tool("gs", "--version") {
        let out = dir.join("gs.png");
        let o = Command::new("gs")
            .args([
                "-q",
                "-dSAFER",
                "-dBATCH",
                "-dNOPAUSE",
                "-dEPSCrop",
                "-sDEVICE=png16m",
                "-r72",
            ])
            .arg(format!("-sOutputFile={}", out.display()))
            .arg(frames.join("frame_00000000.eps"))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "ghostscript: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!(info.width, 640);
        // somewhere in the rendering is the type-1 colour (255, 127, 14)
        let found = buf.chunks(3).any(|c| {
            (c[0] as i32 - 255).abs() < 3
                && (c[1] as i32 - 127).abs() < 3
                && (c[2] as i32 - 14).abs() < 3
        });
        assert!(found, "PostScript rendered without the particles' colour");
    }
    if tool("ffprobe", "-version") {
        let mp4 = dir.join("video.mp4");
        assert!(
            summary.notes.iter().any(|n| n.contains("video.mp4")),
            "{:?}",
            summary.notes
        );
        let o = Command::new("ffprobe")
            .args([
                "-v",
                "error",
                "-count_frames",
                "-select_streams",
                "v:0",
                "-show_entries",
                "stream=nb_read_frames,width,height",
                "-of",
                "csv=p=0",
            ])
            .arg(&mp4)
            .output()
            .unwrap();
        assert!(o.status.success());
        let fields: Vec<String> = String::from_utf8_lossy(&o.stdout)
            .trim()
            .split(',')
            .map(String::from)
            .collect();
        assert_eq!(
            fields,
            ["640", fields[1].as_str(), "5"],
            "width, height, frames"
        );
    }
}

/// The native animated GIF (also what a run falls back to without ffmpeg:
/// that path is tested end to end in `areia-cli/tests/cli.rs`), one frame
/// per frame step.
#[test]
fn gif_video() {
    let dir = tmp("gif");
    let text = SCENARIO.replace("video = \"mp4\"", "video = \"gif\"");
    let summary = run(setup(&text), Some(&dir), |_, _| {}).unwrap();
    let gif = dir.join("video.gif");
    assert!(summary.notes.iter().any(|n| n.contains("video.gif")));
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts.read_info(std::fs::File::open(&gif).unwrap()).unwrap();
    let mut n = 0;
    while d.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n, 5);
}

/// Colour by overlap: the two overlapping discs get the top of the colour
/// map, the free one the bottom; the bar spans 0 to their overlap.
#[test]
fn overlap_colouring() {
    let mut p = Particles::<D2>::new();
    p.push(ParticleInit::new(glam::DVec2::new(0.3, 0.5), 0.05, 1.0));
    p.push(ParticleInit::new(glam::DVec2::new(0.39, 0.5), 0.05, 1.0));
    p.push(ParticleInit::new(glam::DVec2::new(0.8, 0.5), 0.05, 1.0));
    let style = FrameStyle {
        width: 400,
        color_by: areia::render::ColorBy::Overlap,
        view: [0.0, 1.0, 0.0],
        range: None,
    };
    let sc = scene(
        &p,
        glam::DVec2::ZERO,
        glam::DVec2::splat(1.0),
        &[],
        0.0,
        &style,
    );
    let (label, lo, hi) = sc.bar.clone().unwrap();
    assert_eq!(label, "overlap (m)");
    assert!(lo.abs() < 1e-15 && (hi - 0.01).abs() < 1e-12, "{lo} {hi}");
    let top = colormap(1.0);
    let bottom = colormap(0.0);
    let mut by_x: Vec<_> = sc.discs.iter().map(|d| (d.x, d.rgb)).collect();
    by_x.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!([by_x[0].1, by_x[1].1, by_x[2].1], [top, top, bottom]);
}

/// Says that a check was skipped where the test summary shows it: written
/// to the process's stderr directly, which the test harness does not
/// capture (it captures `println!`/`eprintln!` of passing tests only).
fn skipped(why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED ({}): {why}", module_path!());
}

/// Every shipped scenario draws frames and a video, and a video without a
/// given frame rate lasts at least 5 s (at most 25 fps); speed colours span
/// 0 to the fall through the box (fixed for the whole run).
#[test]
fn every_shipped_scenario_makes_a_picture() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        // s1_block2d.toml is the timing deck of the LAMMPS comparison: no
        // pictures in the timed loop (block_drop.toml is the same drop with
        // them)
        if path.extension().is_none_or(|x| x != "toml") || path.ends_with("s1_block2d.toml") {
            continue;
        }
        let (files, steps) = match areia::scenario::load_file(&path).unwrap() {
            areia::scenario::AnyScenario::D2(s) => (s.files, s.steps),
            areia::scenario::AnyScenario::D3(s) => (s.files, s.steps),
        };
        let name = path.display();
        let every = files
            .frames_every
            .unwrap_or_else(|| panic!("{name}: no frames"));
        assert!(!files.frames.is_empty() || files.video.is_some(), "{name}");
        if files.video.is_some() {
            let frames = steps / every + 1;
            let seconds = frames as f64 / files.fps as f64;
            assert!(seconds >= 5.0 || files.fps == 1, "{name}: {seconds} s");
        }
        n += 1;
    }
    assert!(n >= 6);
    let s = match areia::scenario::load_file(&dir.join("block_drop.toml")).unwrap() {
        areia::scenario::AnyScenario::D2(s) => s,
        _ => panic!(),
    };
    // 31 frames at 6 fps; speed colours 0 to sqrt(2 g H), H = 0.33 m
    assert_eq!(s.files.fps, 6);
    let v = (2.0f64 * 9.81 * 0.33).sqrt();
    let [a, b] = s.files.style.range.unwrap();
    assert!(a == 0.0 && (b - v).abs() < 1e-12, "{b}");
}
