//! Pictures of a run: frames (PNG, SVG, PostScript), video (MP4 through
//! ffmpeg, animated GIF without it) and plots of the diagnostics.
//!
//! A frame is first described as a [`Scene`] (discs in image coordinates,
//! wall segments, labels), then drawn by one of three back ends. In 2D the
//! discs are drawn to scale; in 3D the spheres are projected orthographically
//! along a view direction, sorted far to near and shaded. Text uses the
//! DejaVu Sans font embedded in the binary (no system fonts are needed).

use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::math::{Dim, Vector};
use crate::particles::Particles;
use crate::wall::Wall;

/// The field that colours the particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum ColorBy {
    /// |v| (m/s), continuous colour map.
    #[default]
    Speed,
    /// |F| (N), continuous colour map.
    Force,
    /// Type index, one colour per type.
    Type,
    /// Particle id, continuous colour map (shows mixing).
    Id,
    /// The particle's largest overlap with another particle or a wall (m).
    Overlap,
}

impl ColorBy {
    /// Parses `speed`, `force`, `type`, `id`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "speed" => ColorBy::Speed,
            "force" => ColorBy::Force,
            "type" => ColorBy::Type,
            "id" => ColorBy::Id,
            "overlap" => ColorBy::Overlap,
            _ => return None,
        })
    }

    fn label(self) -> &'static str {
        match self {
            ColorBy::Speed => "speed (m/s)",
            ColorBy::Force => "force (N)",
            ColorBy::Type => "type",
            ColorBy::Id => "id",
            ColorBy::Overlap => "overlap (m)",
        }
    }
}

/// How frames look.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameStyle {
    /// Image width in pixels (the height follows the box's aspect).
    pub width: u32,
    /// Colouring field.
    pub color_by: ColorBy,
    /// 3D: the direction the camera looks along (default +y: the x–z plane
    /// seen from the front).
    pub view: [f64; 3],
    /// The values the colour map spans, `[min, max]` in the field's unit,
    /// the same in every frame (values outside take the end colours);
    /// `None`: a run fixes it at its first frame with a spread of values
    /// (speed: from the scenario, see `output.color_range`), a redraw at the
    /// range of the whole run.
    #[serde(default)]
    pub range: Option<[f64; 2]>,
}

impl Default for FrameStyle {
    fn default() -> Self {
        Self {
            width: 800,
            color_by: ColorBy::Speed,
            view: [0.0, 1.0, 0.0],
            range: None,
        }
    }
}

/// Ticks for a colour bar over `[lo, hi]`: 4 to 7 round values (1, 2, 2.5
/// or 5 times a power of ten apart), each with its position in the bar
/// (0 at `lo`, 1 at `hi`) and its label in plain notation where the values
/// allow (scientific beyond 1e-3..1e5), without a "-0".
pub fn bar_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Vec::new();
    }
    let span = hi - lo;
    let mut best = None;
    for e in (span.log10().floor() as i32 - 2)..=(span.log10().ceil() as i32 + 1) {
        for m in [1.0, 2.0, 2.5, 5.0] {
            let step = m * 10f64.powi(e);
            let n = ((hi / step).floor() - (lo / step).ceil()) as i64 + 1;
            if (4..=7).contains(&n) {
                best = Some(step);
                break;
            }
        }
        if best.is_some() {
            break;
        }
    }
    let step = best.unwrap_or(span / 4.0);
    let first = (lo / step).ceil();
    let big = lo.abs().max(hi.abs());
    let plain = (1e-3..1e5).contains(&big);
    let decimals = (-(step.log10().floor()) as i32).max(0) as usize
        + usize::from(step / 10f64.powf(step.log10().floor()) == 2.5);
    let mut out = Vec::new();
    let mut k = 0.0;
    loop {
        let v = (first + k) * step;
        if v > hi + 1e-9 * span {
            break;
        }
        let v = if v.abs() < 1e-12 * span { 0.0 } else { v };
        let label = if plain {
            format!("{v:.decimals$}")
        } else {
            format!("{v:.2e}")
        };
        out.push(((v - lo) / span, label));
        k += 1.0;
        if out.len() > 10 {
            break;
        }
    }
    out
}

/// One disc of a scene, in image pixels (y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disc {
    /// Centre x (px).
    pub x: f64,
    /// Centre y (px).
    pub y: f64,
    /// Radius (px).
    pub r: f64,
    /// Fill colour.
    pub rgb: [u8; 3],
    /// Drawn with a spherical shading (3D).
    pub shaded: bool,
}

/// A frame ready to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Image width (px), even.
    pub width: u32,
    /// Image height (px), even.
    pub height: u32,
    /// Discs in drawing order (far to near).
    pub discs: Vec<Disc>,
    /// Segments (walls, box outline), px: the first `back` are drawn
    /// behind the discs (the far edges of a 3D box), the rest over them.
    pub lines: Vec<[[f64; 2]; 2]>,
    /// How many of `lines` lie behind the discs.
    pub back: usize,
    /// Thin marks over everything (2D scale bar, 3D axis triad), px.
    pub marks: Vec<[[f64; 2]; 2]>,
    /// Their labels: left end, baseline (px) and text.
    pub labels: Vec<(f64, f64, String)>,
    /// Time stamp text.
    pub stamp: String,
    /// Colour bar: label and value range (continuous fields).
    pub bar: Option<(String, f64, f64)>,
    /// The plot area: left, top, right, bottom (px).
    pub area: [f64; 4],
    /// The colouring field's values over the mobile particles, `[min, max]`,
    /// when they spread (`None`: no mobile particle, one value, or colours
    /// by type).
    pub data_range: Option<[f64; 2]>,
}

const VIRIDIS: [[f64; 3]; 5] = [
    [68.0, 1.0, 84.0],
    [59.0, 82.0, 139.0],
    [33.0, 145.0, 140.0],
    [94.0, 201.0, 98.0],
    [253.0, 231.0, 37.0],
];
const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];
const FROZEN: [u8; 3] = [150, 150, 150];

/// The viridis-like colour map at `t` ∈ [0, 1].
pub fn colormap(t: f64) -> [u8; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = t * (VIRIDIS.len() - 1) as f64;
    let k = (s.floor() as usize).min(VIRIDIS.len() - 2);
    let f = s - k as f64;
    let c = |i: usize| (VIRIDIS[k][i] * (1.0 - f) + VIRIDIS[k + 1][i] * f).round() as u8;
    [c(0), c(1), c(2)]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let l = dot3(a, a).sqrt();
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        [0.0, 1.0, 0.0]
    }
}

/// Clips the segment p + s (q − p), s ∈ [0, 1], to the rectangle.
fn clip(p: [f64; 2], q: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> Option<[[f64; 2]; 2]> {
    let (mut a, mut b) = (0.0f64, 1.0f64);
    let d = [q[0] - p[0], q[1] - p[1]];
    for k in 0..2 {
        if d[k] == 0.0 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (t1, t2) = ((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]);
        a = a.max(t1.min(t2));
        b = b.min(t1.max(t2));
    }
    (a <= b).then(|| {
        [
            [p[0] + a * d[0], p[1] + a * d[1]],
            [p[0] + b * d[0], p[1] + b * d[1]],
        ]
    })
}

/// Describes the particles of one instant as a [`Scene`].
pub fn scene<D: Dim>(
    p: &Particles<D>,
    box_min: D::Vector,
    box_max: D::Vector,
    walls: &[Wall<D::Vector>],
    time: f64,
    style: &FrameStyle,
) -> Scene {
    // projection basis: 2D identity; 3D camera looking along `view`
    let view = unit(style.view);
    let up0 = if view[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let right = unit(cross(view, up0));
    let up = cross(right, view);
    let project = |x: [f64; 3]| -> (f64, f64, f64) {
        if D::DIM == 2 {
            (x[0], x[1], 0.0)
        } else {
            (dot3(x, right), dot3(x, up), dot3(x, view))
        }
    };
    // bounds of the projected box
    let (lo, hi) = (box_min.to_array3(), box_max.to_array3());
    let (mut a0, mut a1, mut b0, mut b1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for c in 0..8 {
        let corner = [
            if c & 1 == 0 { lo[0] } else { hi[0] },
            if c & 2 == 0 { lo[1] } else { hi[1] },
            if c & 4 == 0 { lo[2] } else { hi[2] },
        ];
        let (a, b, _) = project(corner);
        a0 = a0.min(a);
        a1 = a1.max(a);
        b0 = b0.min(b);
        b1 = b1.max(b);
    }
    let bar_w = if style.color_by == ColorBy::Type {
        0.0
    } else {
        110.0
    };
    let margin = 20.0;
    let top = 40.0;
    let plot_w = (style.width as f64 - 2.0 * margin - bar_w).max(50.0);
    // a tall, thin box is drawn at most twice as tall as wide (so a frame
    // stays a sane size, and a GIF's u16 height holds it): the scale that
    // fits the width, or the one that fits that height
    let plot_h_max = 2.0 * style.width as f64 - top - margin;
    let scale = (plot_w / (a1 - a0).max(f64::MIN_POSITIVE))
        .min(plot_h_max / (b1 - b0).max(f64::MIN_POSITIVE));
    let plot_h = (b1 - b0) * scale;
    let width = (style.width + 1) & !1;
    let height = ((plot_h + top + margin).ceil() as u32 + 1) & !1;
    let to_px = |a: f64, b: f64| [margin + (a - a0) * scale, top + (b1 - b) * scale];
    // colour values
    let overlap = if style.color_by == ColorBy::Overlap {
        max_overlaps(p, box_min, box_max, walls)
    } else {
        Vec::new()
    };
    let value = |i: usize| match style.color_by {
        ColorBy::Speed => p.vel[i].length(),
        ColorBy::Force => p.force[i].length(),
        ColorBy::Type => p.kind[i] as f64,
        ColorBy::Id => p.id[i] as f64,
        ColorBy::Overlap => overlap[i],
    };
    let (mut vmin, mut vmax) = (f64::MAX, f64::MIN);
    for i in 0..p.len() {
        if !p.frozen[i] {
            let v = value(i);
            vmin = vmin.min(v);
            vmax = vmax.max(v);
        }
    }
    let data_range =
        (vmin < vmax && vmin.is_finite() && vmax.is_finite() && style.color_by != ColorBy::Type)
            .then_some([vmin, vmax]);
    if vmin > vmax {
        (vmin, vmax) = (0.0, 1.0);
    }
    if vmax - vmin < 1e-300 {
        vmax = vmin + 1.0;
    }
    if let Some([a, b]) = style.range {
        (vmin, vmax) = (a, b);
    }
    let mut order: Vec<(f64, usize)> = (0..p.len())
        .map(|i| (project(p.pos[i].to_array3()).2, i))
        .collect();
    // frozen first (under), then far to near
    order.sort_by(|x, y| p.frozen[y.1].cmp(&p.frozen[x.1]).then(y.0.total_cmp(&x.0)));
    let discs = order
        .iter()
        .map(|&(_, i)| {
            let (a, b, _) = project(p.pos[i].to_array3());
            let [x, y] = to_px(a, b);
            let rgb = if p.frozen[i] {
                FROZEN
            } else if style.color_by == ColorBy::Type {
                PALETTE[p.kind[i] as usize % PALETTE.len()]
            } else {
                colormap(((value(i) - vmin) / (vmax - vmin)).clamp(0.0, 1.0))
            };
            Disc {
                x,
                y,
                r: p.radius[i] * scale,
                rgb,
                shaded: D::DIM == 3,
            }
        })
        .collect();
    let mut lines = Vec::new();
    let mut back = 0;
    let (plo, phi) = (to_px(a0, b1), to_px(a1, b0));
    if D::DIM == 2 {
        let half = (box_max - box_min).length();
        let centre = (box_min + box_max) * 0.5;
        for w in walls {
            if let crate::wall::Shape::Cylinder { radius, .. } = w.shape {
                // a circle of 256 chords
                let c = w.point.to_array3();
                let at = |k: usize| {
                    let a = std::f64::consts::TAU * k as f64 / 256.0;
                    to_px(c[0] + radius * a.cos(), c[1] + radius * a.sin())
                };
                for k in 0..256 {
                    if let Some(s) = clip(at(k), at(k + 1), plo, phi) {
                        lines.push(s);
                    }
                }
                continue;
            }
            if let crate::wall::Shape::Facet { .. } = w.shape {
                let [a, b, _] = w.facet_vertices().map(|v| v.to_array3());
                if let Some(s) = clip(to_px(a[0], a[1]), to_px(b[0], b[1]), plo, phi) {
                    lines.push(s);
                }
                continue;
            }
            let c = (centre - w.normal * w.distance(centre)).to_array3();
            let n = w.normal.to_array3();
            let t = [-n[1], n[0]];
            let (p1, p2) = (
                to_px(c[0] - half * t[0], c[1] - half * t[1]),
                to_px(c[0] + half * t[0], c[1] + half * t[1]),
            );
            if let Some(s) = clip(p1, p2, plo, phi) {
                lines.push(s);
            }
        }
    } else {
        // the box's edges: those farther than the box's centre behind the
        // spheres, the others in front
        let (_, _, mid) = project([
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ]);
        let mut front = Vec::new();
        for c in 0..8usize {
            for bit in [1usize, 2, 4] {
                if c & bit == 0 {
                    let corner = |c: usize| {
                        [
                            if c & 1 == 0 { lo[0] } else { hi[0] },
                            if c & 2 == 0 { lo[1] } else { hi[1] },
                            if c & 4 == 0 { lo[2] } else { hi[2] },
                        ]
                    };
                    let (a, b, d0) = project(corner(c));
                    let (e, f, d1) = project(corner(c | bit));
                    let seg = [to_px(a, b), to_px(e, f)];
                    // depth grows away from the camera (far drawn first)
                    if 0.5 * (d0 + d1) > mid + 1e-12 * (hi[0] - lo[0]).abs() {
                        lines.push(seg);
                    } else {
                        front.push(seg);
                    }
                }
            }
        }
        // mesh walls: every triangle's edges, behind the spheres
        for w in walls {
            if let crate::wall::Shape::Facet { .. } = w.shape {
                let v = w.facet_vertices().map(|v| {
                    let (a, b, _) = project(v.to_array3());
                    to_px(a, b)
                });
                for k in 0..3 {
                    lines.push([v[k], v[(k + 1) % 3]]);
                }
            }
            // disc walls: their rims (128 chords each)
            if let crate::wall::Shape::Disc { inner, outer } = w.shape {
                let n = w.normal;
                let t1 = crate::wall::across(n);
                let t2 = D::Vector::ang_cross(D::Vector::ang_along(n, 1.0), t1);
                for r in [inner, outer].into_iter().filter(|&r| r > 0.0) {
                    let at = |k: usize| {
                        let a = std::f64::consts::TAU * k as f64 / 128.0;
                        let x = w.point + t1 * (r * a.cos()) + t2 * (r * a.sin());
                        let (a, b, _) = project(x.to_array3());
                        to_px(a, b)
                    };
                    for k in 0..128 {
                        lines.push([at(k), at(k + 1)]);
                    }
                }
            }
        }
        back = lines.len();
        lines.extend(front);
    }
    // a scale bar (2D) or an axis triad (3D) in the header, right of the
    // time stamp
    let (mut marks, mut labels) = (Vec::new(), Vec::new());
    let (hx, hy) = (width as f64 * 0.5, if D::DIM == 2 { 24.0 } else { 32.0 });
    if D::DIM == 2 {
        let (len, text) = scale_length((a1 - a0) / 5.0);
        let px = len * scale;
        marks.push([[hx, hy], [hx + px, hy]]);
        marks.push([[hx, hy - 5.0], [hx, hy + 5.0]]);
        marks.push([[hx + px, hy - 5.0], [hx + px, hy + 5.0]]);
        labels.push((hx + px + 8.0, hy + 5.0, text));
    } else {
        for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
            let mut u = [0.0; 3];
            u[k] = 1.0;
            let (a, b, _) = project(u);
            let (ex, ey) = (hx + 18.0 * a, hy - 18.0 * b);
            if a.abs() + b.abs() > 1e-6 {
                marks.push([[hx, hy], [ex, ey]]);
                labels.push((ex + 3.0, ey + 5.0, name.to_string()));
            }
        }
    }
    Scene {
        width,
        height,
        discs,
        lines,
        stamp: format!("t = {time:.5} s   N = {}", p.mobile_count()),
        bar: (style.color_by != ColorBy::Type)
            .then(|| (style.color_by.label().to_string(), vmin, vmax)),
        area: [plo[0], plo[1], phi[0], phi[1]],
        data_range,
        back,
        marks,
        labels,
    }
}

/// A round length near `target` (m), 1, 2 or 5 times a power of ten, and
/// its label in m, cm, mm or µm.
pub fn scale_length(target: f64) -> (f64, String) {
    if !(target > 0.0 && target.is_finite()) {
        return (0.0, String::new());
    }
    let e = target.log10().floor();
    let p = 10f64.powf(e);
    let m = [5.0, 2.0, 1.0]
        .into_iter()
        .find(|m| m * p <= target)
        .unwrap_or(1.0);
    let len = m * p;
    let text = if len >= 1.0 {
        format!("{} m", len)
    } else if len >= 1e-2 {
        format!("{} cm", (len * 1e2 * 1e6).round() / 1e6)
    } else if len >= 1e-3 {
        format!("{} mm", (len * 1e3 * 1e6).round() / 1e6)
    } else {
        format!("{} µm", (len * 1e6 * 1e6).round() / 1e6)
    };
    (len, text)
}

/// Each particle's largest overlap (m) with another particle or an analytic
/// wall, from the positions alone (cell-grid search).
fn max_overlaps<D: Dim>(
    p: &Particles<D>,
    box_min: D::Vector,
    box_max: D::Vector,
    walls: &[Wall<D::Vector>],
) -> Vec<f64> {
    let mut out = vec![0.0f64; p.len()];
    let cell = (2.0 * p.max_radius()).max(f64::MIN_POSITIVE);
    let grid = crate::neighbor::CellGrid::<D>::new(box_min, box_max, cell).or_else(|_| {
        crate::neighbor::CellGrid::<D>::new(box_min, box_max, (box_max - box_min).length())
    });
    let mut pairs = Vec::new();
    match grid {
        Ok(mut g) => g.pairs(p, 0.0, &mut pairs),
        Err(_) => crate::neighbor::brute_force(p, 0.0, &mut pairs),
    }
    for &[i, j] in &pairs {
        let (i, j) = (i as usize, j as usize);
        let ov = p.radius[i] + p.radius[j] - (p.pos[j] - p.pos[i]).length();
        out[i] = out[i].max(ov);
        out[j] = out[j].max(ov);
    }
    for (i, o) in out.iter_mut().enumerate() {
        if !p.frozen[i] {
            for w in walls {
                *o = o.max(p.radius[i] - w.distance(p.pos[i]));
            }
        }
    }
    out
}

fn font() -> FontRef<'static> {
    FontRef::try_from_slice(dejavu::sans::regular()).expect("embedded DejaVu Sans")
}

/// Draws `text` with its top-left corner at (x, y), `size` px high.
fn draw_text(pm: &mut Pixmap, x: f32, y: f32, size: f32, text: &str, rgb: [u8; 3]) {
    let f = font();
    let scale = PxScale::from(size);
    let sf = f.as_scaled(scale);
    let (w, h) = (pm.width() as i32, pm.height() as i32);
    let mut caret = x;
    let data = pm.data_mut();
    for ch in text.chars() {
        let id = f.glyph_id(ch);
        let g = id.with_scale_and_position(scale, point(caret, y + sf.ascent()));
        caret += sf.h_advance(id);
        if let Some(og) = f.outline_glyph(g) {
            let b = og.px_bounds();
            og.draw(|gx, gy, cov| {
                let (px, py) = (b.min.x as i32 + gx as i32, b.min.y as i32 + gy as i32);
                if px < 0 || py < 0 || px >= w || py >= h {
                    return;
                }
                let k = 4 * (py * w + px) as usize;
                for c in 0..3 {
                    let old = data[k + c] as f32;
                    data[k + c] = (old * (1.0 - cov) + rgb[c] as f32 * cov).round() as u8;
                }
            });
        }
    }
}

/// Rasterizes a scene (opaque RGBA pixels, white background).
pub fn raster(s: &Scene) -> Pixmap {
    let mut pm = Pixmap::new(s.width, s.height).expect("non-zero image");
    pm.fill(Color::WHITE);
    let mut paint = Paint {
        anti_alias: true,
        ..Paint::default()
    };
    let stroke = Stroke {
        width: 2.0,
        ..Stroke::default()
    };
    let segment = |pm: &mut Pixmap, paint: &Paint, l: &[[f64; 2]; 2], stroke: &Stroke| {
        let mut pb = PathBuilder::new();
        pb.move_to(l[0][0] as f32, l[0][1] as f32);
        pb.line_to(l[1][0] as f32, l[1][1] as f32);
        if let Some(path) = pb.finish() {
            pm.stroke_path(&path, paint, stroke, Transform::identity(), None);
        }
    };
    paint.set_color_rgba8(0, 0, 0, 255);
    for l in &s.lines[..s.back] {
        segment(&mut pm, &paint, l, &stroke);
    }
    for d in &s.discs {
        let Some(path) = PathBuilder::from_circle(d.x as f32, d.y as f32, d.r.max(0.4) as f32)
        else {
            continue;
        };
        let [r, g, b] = d.rgb;
        if d.shaded {
            let light = |c: u8| c.saturating_add(((255 - c) as f32 * 0.6) as u8);
            let dark = |c: u8| (c as f32 * 0.55) as u8;
            let stops = vec![
                tiny_skia::GradientStop::new(
                    0.0,
                    Color::from_rgba8(light(r), light(g), light(b), 255),
                ),
                tiny_skia::GradientStop::new(
                    1.0,
                    Color::from_rgba8(dark(r), dark(g), dark(b), 255),
                ),
            ];
            let (cx, cy, rr) = (d.x as f32, d.y as f32, d.r.max(0.4) as f32);
            paint.shader = tiny_skia::RadialGradient::new(
                tiny_skia::Point::from_xy(cx - 0.35 * rr, cy - 0.35 * rr),
                0.0,
                tiny_skia::Point::from_xy(cx, cy),
                rr * 1.1,
                stops,
                tiny_skia::SpreadMode::Pad,
                Transform::identity(),
            )
            .unwrap_or(tiny_skia::Shader::SolidColor(Color::from_rgba8(
                r, g, b, 255,
            )));
        } else {
            paint.set_color_rgba8(r, g, b, 255);
        }
        pm.fill_path(
            &path,
            &paint,
            FillRule::Winding,
            Transform::identity(),
            None,
        );
    }
    paint.set_color_rgba8(0, 0, 0, 255);
    paint.shader = tiny_skia::Shader::SolidColor(Color::BLACK);
    for l in &s.lines[s.back..] {
        segment(&mut pm, &paint, l, &stroke);
    }
    for l in &s.marks {
        segment(&mut pm, &paint, l, &stroke);
    }
    for (x, y, text) in &s.labels {
        draw_text(&mut pm, *x as f32, *y as f32 - 12.0, 13.0, text, [0, 0, 0]);
    }
    draw_text(&mut pm, 20.0, 10.0, 18.0, &s.stamp, [0, 0, 0]);
    if let Some((label, lo, hi)) = &s.bar {
        let (x0, y0, y1) = (
            s.width as f32 - 100.0,
            s.area[1] as f32 + 20.0,
            s.area[3] as f32 - 20.0,
        );
        let n = ((y1 - y0).max(1.0)) as i32;
        for k in 0..n {
            let [r, g, b] = colormap(1.0 - k as f64 / n.max(1) as f64);
            paint.set_color_rgba8(r, g, b, 255);
            if let Some(rect) = tiny_skia::Rect::from_xywh(x0, y0 + k as f32, 20.0, 1.0) {
                pm.fill_rect(rect, &paint, Transform::identity(), None);
            }
        }
        draw_text(&mut pm, x0 - 10.0, y0 - 20.0, 13.0, label, [0, 0, 0]);
        paint.set_color_rgba8(0, 0, 0, 255);
        for (t, text) in bar_ticks(*lo, *hi) {
            let y = y1 - t as f32 * (y1 - y0);
            if let Some(rect) = tiny_skia::Rect::from_xywh(x0 + 20.0, y - 0.5, 4.0, 1.0) {
                pm.fill_rect(rect, &paint, Transform::identity(), None);
            }
            draw_text(&mut pm, x0 + 27.0, y - 7.0, 12.0, &text, [0, 0, 0]);
        }
    }
    pm
}

/// The scene as SVG.
pub fn svg(s: &Scene) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">",
        w = s.width,
        h = s.height
    );
    let _ = writeln!(
        o,
        "<rect width=\"{}\" height=\"{}\" fill=\"white\"/>",
        s.width, s.height
    );
    let line = |o: &mut String, l: &[[f64; 2]; 2]| {
        let _ = writeln!(
            o,
            "<line x1=\"{:.3}\" y1=\"{:.3}\" x2=\"{:.3}\" y2=\"{:.3}\" stroke=\"black\" stroke-width=\"2\"/>",
            l[0][0], l[0][1], l[1][0], l[1][1]
        );
    };
    for l in &s.lines[..s.back] {
        line(&mut o, l);
    }
    for d in &s.discs {
        let [r, g, b] = d.rgb;
        let _ = writeln!(
            o,
            "<circle cx=\"{:.3}\" cy=\"{:.3}\" r=\"{:.3}\" fill=\"rgb({r},{g},{b})\"/>",
            d.x,
            d.y,
            d.r.max(0.4)
        );
    }
    for l in s.lines[s.back..].iter().chain(&s.marks) {
        line(&mut o, l);
    }
    for (x, y, text) in &s.labels {
        let _ = writeln!(
            o,
            "<text x=\"{x:.3}\" y=\"{y:.3}\" font-family=\"DejaVu Sans, sans-serif\" font-size=\"13\">{text}</text>"
        );
    }
    let _ = writeln!(
        o,
        "<text x=\"20\" y=\"26\" font-family=\"DejaVu Sans, sans-serif\" font-size=\"18\">{}</text>",
        s.stamp
    );
    if let Some((label, lo, hi)) = &s.bar {
        let (x0, y0, y1) = (s.width as f64 - 100.0, s.area[1] + 20.0, s.area[3] - 20.0);
        let _ = writeln!(
            o,
            "<defs><linearGradient id=\"bar\" x1=\"0\" y1=\"1\" x2=\"0\" y2=\"0\">"
        );
        for k in 0..=4 {
            let [r, g, b] = colormap(k as f64 / 4.0);
            let _ = writeln!(
                o,
                "<stop offset=\"{}\" stop-color=\"rgb({r},{g},{b})\"/>",
                k as f64 / 4.0
            );
        }
        let _ = writeln!(o, "</linearGradient></defs>");
        let _ = writeln!(
            o,
            "<rect x=\"{x0}\" y=\"{y0}\" width=\"20\" height=\"{}\" fill=\"url(#bar)\"/>",
            (y1 - y0).max(1.0)
        );
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"{}\" font-family=\"DejaVu Sans, sans-serif\" font-size=\"13\">{label}</text>",
            x0 - 10.0,
            y0 - 8.0
        );
        for (t, text) in bar_ticks(*lo, *hi) {
            let y = y1 - t * (y1 - y0);
            let _ = writeln!(
                o,
                "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"black\"/><text x=\"{}\" y=\"{}\" font-family=\"DejaVu Sans, sans-serif\" font-size=\"12\">{text}</text>",
                x0 + 20.0,
                x0 + 24.0,
                x0 + 27.0,
                y + 4.0
            );
        }
    }
    o.push_str("</svg>\n");
    o
}

/// The scene as Encapsulated PostScript (as the report made its frames).
pub fn postscript(s: &Scene) -> String {
    use std::fmt::Write as _;
    let h = s.height as f64;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "%!PS-Adobe-3.0 EPSF-3.0\n%%BoundingBox: 0 0 {} {}\n%%Creator: areia",
        s.width, s.height
    );
    let _ = writeln!(
        o,
        "/c {{ newpath 0 360 arc fill }} def\n1 1 1 setrgbcolor 0 0 {} {} rectfill",
        s.width, s.height
    );
    let line = |o: &mut String, l: &[[f64; 2]; 2]| {
        let _ = writeln!(
            o,
            "newpath {:.3} {:.3} moveto {:.3} {:.3} lineto stroke",
            l[0][0],
            h - l[0][1],
            l[1][0],
            h - l[1][1]
        );
    };
    let _ = writeln!(o, "0 0 0 setrgbcolor 2 setlinewidth");
    for l in &s.lines[..s.back] {
        line(&mut o, l);
    }
    for d in &s.discs {
        let [r, g, b] = d.rgb;
        let _ = writeln!(
            o,
            "{:.4} {:.4} {:.4} setrgbcolor {:.3} {:.3} {:.3} c",
            r as f64 / 255.0,
            g as f64 / 255.0,
            b as f64 / 255.0,
            d.x,
            h - d.y,
            d.r.max(0.4)
        );
    }
    let _ = writeln!(o, "0 0 0 setrgbcolor 2 setlinewidth");
    for l in s.lines[s.back..].iter().chain(&s.marks) {
        line(&mut o, l);
    }
    let _ = writeln!(o, "/Helvetica findfont 13 scalefont setfont");
    for (x, y, text) in &s.labels {
        // PostScript's standard fonts have no µ: micrometres as "um"
        let _ = writeln!(
            o,
            "{x:.3} {:.3} moveto ({}) show",
            h - y,
            text.replace('µ', "u")
        );
    }
    let _ = writeln!(
        o,
        "/Helvetica findfont 18 scalefont setfont 20 {} moveto ({}) show",
        h - 26.0,
        s.stamp
    );
    if let Some((label, lo, hi)) = &s.bar {
        let (x0, y0, y1) = (s.width as f64 - 100.0, s.area[1] + 20.0, s.area[3] - 20.0);
        let n = (y1 - y0).max(1.0) as i32;
        for k in 0..n {
            let [r, g, b] = colormap(1.0 - k as f64 / n as f64);
            let _ = writeln!(
                o,
                "{:.4} {:.4} {:.4} setrgbcolor {x0} {} 20 1 rectfill",
                r as f64 / 255.0,
                g as f64 / 255.0,
                b as f64 / 255.0,
                h - y0 - k as f64 - 1.0
            );
        }
        let _ = writeln!(
            o,
            "0 0 0 setrgbcolor /Helvetica findfont 12 scalefont setfont"
        );
        let _ = writeln!(o, "{} {} moveto ({label}) show", x0 - 10.0, h - y0 + 8.0);
        for (t, text) in bar_ticks(*lo, *hi) {
            let y = h - (y1 - t * (y1 - y0));
            let _ = writeln!(
                o,
                "{} {y} moveto 4 0 rlineto stroke {} {} moveto ({text}) show",
                x0 + 20.0,
                x0 + 27.0,
                y - 4.0
            );
        }
    }
    o.push_str("showpage\n%%EOF\n");
    o
}

/// A video being written: MP4 through an ffmpeg subprocess fed raw RGBA
/// frames on its stdin, or an animated GIF when ffmpeg is not available.
pub enum Video {
    /// ffmpeg encoding `path`.
    Ffmpeg {
        /// The encoder process.
        child: Child,
        /// Output file.
        path: PathBuf,
    },
    /// Native GIF encoder.
    Gif {
        /// The encoder.
        enc: Box<gif::Encoder<io::BufWriter<std::fs::File>>>,
        /// Output file.
        path: PathBuf,
        /// Frame delay (1/100 s).
        delay: u16,
    },
}

/// The ffmpeg program: `AREIA_FFMPEG` if set, else `ffmpeg` on the PATH.
pub fn ffmpeg_program() -> String {
    std::env::var("AREIA_FFMPEG").unwrap_or_else(|_| "ffmpeg".into())
}

/// True when [`ffmpeg_program`] runs.
pub fn ffmpeg_available() -> bool {
    Command::new(ffmpeg_program())
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

impl Video {
    /// Starts `base.mp4` (or, without ffmpeg or with `gif = true`,
    /// `base.gif`) of `width × height` frames at `fps`. Returns the video
    /// and, when it fell back to GIF, a message saying why.
    pub fn open(
        base: &Path,
        width: u32,
        height: u32,
        fps: u32,
        gif: bool,
    ) -> io::Result<(Video, Option<String>)> {
        if !gif && ffmpeg_available() {
            let path = base.with_extension("mp4");
            let mut cmd = Command::new(ffmpeg_program());
            // its own process group: a terminal's Ctrl-C goes to the whole
            // foreground group, and ffmpeg must not die with the run's
            // frames half written; the run stops at its next step and
            // closes ffmpeg's input, which finishes the video
            #[cfg(unix)]
            std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
            let child = cmd
                .args([
                    "-y",
                    "-loglevel",
                    "error",
                    "-f",
                    "rawvideo",
                    "-pix_fmt",
                    "rgba",
                    "-s",
                ])
                .arg(format!("{width}x{height}"))
                .args([
                    "-r",
                    &fps.to_string(),
                    "-i",
                    "-",
                    "-c:v",
                    "libx264",
                    "-pix_fmt",
                    "yuv420p",
                ])
                .arg(&path)
                .stdin(Stdio::piped())
                .stdout(Stdio::null())
                .spawn()?;
            return Ok((Video::Ffmpeg { child, path }, None));
        }
        let note = (!gif).then(|| {
            format!(
                "{} not found: writing an animated GIF instead of MP4 (install ffmpeg for MP4)",
                ffmpeg_program()
            )
        });
        let path = base.with_extension("gif");
        let mut enc = gif::Encoder::new(
            io::BufWriter::new(std::fs::File::create(&path)?),
            width as u16,
            height as u16,
            &[],
        )
        .map_err(io::Error::other)?;
        enc.set_repeat(gif::Repeat::Infinite)
            .map_err(io::Error::other)?;
        Ok((
            Video::Gif {
                enc: Box::new(enc),
                path,
                delay: (100 / fps.max(1)).max(2) as u16,
            },
            note,
        ))
    }

    /// Appends one frame (RGBA, the size given to [`Video::open`]).
    pub fn push(&mut self, pm: &Pixmap) -> io::Result<()> {
        match self {
            Video::Ffmpeg { child, .. } => {
                child.stdin.as_mut().expect("piped").write_all(pm.data())
            }
            Video::Gif { enc, delay, .. } => {
                let mut rgba = pm.data().to_vec();
                let mut f = gif::Frame::from_rgba_speed(
                    pm.width() as u16,
                    pm.height() as u16,
                    &mut rgba,
                    20,
                );
                f.delay = *delay;
                enc.write_frame(&f).map_err(io::Error::other)
            }
        }
    }

    /// Finishes the file and returns its path.
    pub fn finish(self) -> io::Result<PathBuf> {
        match self {
            Video::Ffmpeg { mut child, path } => {
                drop(child.stdin.take());
                let st = child.wait()?;
                if !st.success() {
                    return Err(io::Error::other(format!(
                        "ffmpeg failed ({st}) writing {}",
                        path.display()
                    )));
                }
                Ok(path)
            }
            Video::Gif { enc, path, .. } => {
                drop(enc);
                Ok(path)
            }
        }
    }
}

/// Plots of a run's diagnostics rows (`step,time,...` as in
/// `diagnostics.csv`): energy changes since the start, the maximum relative
/// overlap, contacts and escaped particles, against time. Writes `base.png`
/// and `base.svg`.
pub fn plots(rows: &[crate::sim::Sample], base: &Path) -> Result<(), String> {
    let _ = plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    );
    let png = base.with_extension("png");
    let svgp = base.with_extension("svg");
    draw_plots(
        plotters::prelude::BitMapBackend::new(&png, (900, 1000)),
        rows,
    )?;
    draw_plots(plotters::prelude::SVGBackend::new(&svgp, (900, 1000)), rows)
}

/// The series of `loads.png`: per wall (from `walls.csv`: `wall kind`
/// and the magnitude of its force, N) and per outlet (from
/// `outlets.csv`: its discharged mass, kg), each as `(label, times,
/// values)`; empty when the run wrote neither file.
type Series = Vec<(String, Vec<f64>, Vec<f64>)>;

fn read_series(
    path: &Path,
    value: impl Fn(&[&str]) -> Option<f64>,
    label: impl Fn(&[&str]) -> String,
) -> Series {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    let mut out: Series = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (Some(t), Some(v)) = (f.get(1).and_then(|x| x.parse::<f64>().ok()), value(&f)) else {
            continue;
        };
        let name = label(&f);
        match out.iter_mut().find(|s| s.0 == name) {
            Some(s) => {
                s.1.push(t);
                s.2.push(v);
            }
            None => out.push((name, vec![t], vec![v])),
        }
    }
    out
}

/// Plots of a run's wall loads and outlet discharge against time, from
/// its folder's `walls.csv` (the magnitude of each wall's force, the
/// eight largest at their peak) and `outlets.csv` (each outlet's
/// discharged mass, whose slope is the mass flow rate, quoted over the
/// second half of the run): `loads.png` and `loads.svg`. Nothing is
/// written when the run has neither walls nor outlets. Returns whether
/// the plots were written.
pub fn load_plots(dir: &Path) -> Result<bool, String> {
    let num = |f: &[&str], k: usize| f.get(k).and_then(|x| x.parse::<f64>().ok());
    let mut walls = read_series(
        &dir.join("walls.csv"),
        |f| {
            let (x, y, z) = (num(f, 4)?, num(f, 5)?, num(f, 6)?);
            Some((x * x + y * y + z * z).sqrt())
        },
        |f| {
            format!(
                "wall {} ({})",
                f.get(2).unwrap_or(&"?"),
                f.get(3).unwrap_or(&"?")
            )
        },
    );
    let outlets = read_series(
        &dir.join("outlets.csv"),
        |f| num(f, 4),
        |f| format!("outlet {}", f.get(2).unwrap_or(&"?")),
    );
    let stress = box_stress(&dir.join("stress.csv"));
    if walls.is_empty() && outlets.is_empty() && stress.is_empty() {
        return Ok(false);
    }
    let peak = |s: &(String, Vec<f64>, Vec<f64>)| {
        s.2.iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max)
    };
    walls.sort_by(|a, b| peak(b).total_cmp(&peak(a)));
    walls.truncate(8);
    let _ = plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    );
    let base = dir.join("loads");
    let height = 350
        * [&walls, &outlets, &stress]
            .iter()
            .filter(|s| !s.is_empty())
            .count() as u32;
    let height = height.max(700);
    draw_loads(
        plotters::prelude::BitMapBackend::new(&base.with_extension("png"), (900, height)),
        &walls,
        &outlets,
        &stress,
    )?;
    draw_loads(
        plotters::prelude::SVGBackend::new(&base.with_extension("svg"), (900, height)),
        &walls,
        &outlets,
        &stress,
    )?;
    Ok(true)
}

/// The packing's mean stress against time from `stress.csv`: per row, the
/// mean over its slabs (equal slabs across the box: the box's mean
/// stress) of the normal components σ_aa = c_aa + k_aa (Pa; N/m in 2D,
/// positive in compression), one series per axis (z left out in 2D,
/// where it is zero); empty without the file.
fn box_stress(path: &Path) -> Series {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    // the columns of c_xx, c_yy, c_zz and k_xx, k_yy, k_zz, by name
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name);
    let (Some(cx), Some(cy), Some(cz), Some(kx), Some(ky), Some(kz)) = (
        col("cxx"),
        col("cyy"),
        col("czz"),
        col("kxx"),
        col("kyy"),
        col("kzz"),
    ) else {
        return Vec::new();
    };
    let (c, k) = ([cx, cy, cz], [kx, ky, kz]);
    let mut rows: Vec<(u64, f64, [f64; 3], usize)> = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let num = |k: usize| f.get(k).and_then(|x| x.parse::<f64>().ok());
        let (Some(step), Some(t)) = (f.first().and_then(|x| x.parse::<u64>().ok()), num(1)) else {
            continue;
        };
        let Some(sigma) = (0..3)
            .map(|a| Some(num(c[a])? + num(k[a])?))
            .collect::<Option<Vec<f64>>>()
        else {
            continue;
        };
        if rows.last().is_none_or(|r| r.0 != step) {
            rows.push((step, t, [0.0; 3], 0));
        }
        let r = rows.last_mut().expect("pushed");
        (0..3).for_each(|a| r.2[a] += sigma[a]);
        r.3 += 1;
    }
    let names = ["σ_xx", "σ_yy", "σ_zz"];
    (0..3)
        .filter(|&a| rows.iter().any(|r| r.2[a] != 0.0))
        .map(|a| {
            (
                format!("{} (mean over the box)", names[a]),
                rows.iter().map(|r| r.1).collect(),
                rows.iter().map(|r| r.2[a] / r.3 as f64).collect(),
            )
        })
        .collect()
}

fn draw_loads<B: plotters::prelude::DrawingBackend>(
    backend: B,
    walls: &Series,
    outlets: &Series,
    stress: &Series,
) -> Result<(), String> {
    use plotters::prelude::*;
    let e = |x: DrawingAreaErrorKind<B::ErrorType>| x.to_string();
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let sets: Vec<_> = [
        (walls, "force on each wall (magnitude)", "N", false),
        (outlets, "mass discharged through each outlet", "kg", true),
        (
            stress,
            "stress of the packing (stress.csv)",
            "Pa (N/m in 2D)",
            false,
        ),
    ]
    .into_iter()
    .filter(|s| !s.0.is_empty())
    .collect();
    let panels = root.split_evenly((sets.len().max(1), 1));
    const COLOURS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    let span = |set: &Series| {
        let t = set
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .filter(|x| x.is_finite());
        let (a, b) = t.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        if a < b { a..b } else { 0.0..1.0 }
    };
    let top = |set: &Series| {
        let hi = set
            .iter()
            .flat_map(|s| s.2.iter().copied())
            .filter(|x| x.is_finite())
            .map(|x| x.min(PLOT_CLAMP))
            .fold(0.0, f64::max);
        if hi > 0.0 { 1.35 * hi } else { 1.0 }
    };
    for (k, (set, caption, unit, mass)) in sets.into_iter().enumerate() {
        let mut c = panel(&panels[k], caption, unit, span(set), 0.0..top(set), false)?;
        for (j, (name, t, v)) in set.iter().enumerate() {
            let col = COLOURS[j % COLOURS.len()];
            // an outlet's rate over the second half of its rows
            let label = if mass && t.len() > 2 {
                let h = t.len() / 2;
                let (t0, t1) = (t[h], t[t.len() - 1]);
                let rate = (v[v.len() - 1] - v[h]) / (t1 - t0);
                format!("{name}: {rate:.3e} kg/s after t = {t0:.3} s")
            } else {
                name.clone()
            };
            c.draw_series(LineSeries::new(finite_points(t, v), col.stroke_width(2)))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                });
        }
        {
            c.configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

type Chart<'a, B> = plotters::chart::ChartContext<
    'a,
    B,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// One plot panel against time, with its mesh and axis labels.
/// A plot tick's label: "0" for values within 1e-9 of the axis span of
/// zero (never "-0.0"), plain notation from 1e-3 to 1e5 without trailing
/// zeros, scientific beyond; whole numbers only on a count axis.
pub fn tick_label(v: f64, span: f64, integer: bool) -> String {
    if !v.is_finite() {
        return String::new();
    }
    if v.abs() <= 1e-9 * span.abs() || v == 0.0 {
        return "0".to_string();
    }
    if integer {
        return if (v - v.round()).abs() < 1e-9 * span.abs().max(1.0) {
            format!("{:.0}", v.round())
        } else {
            String::new()
        };
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let t = format!("{v:.6}");
        let t = t.trim_end_matches('0').trim_end_matches('.');
        t.to_string()
    } else {
        format!("{v:.2e}")
    }
}

fn panel<'a, B: plotters::prelude::DrawingBackend>(
    area: &'a plotters::drawing::DrawingArea<B, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    integer: bool,
) -> Result<Chart<'a, B>, String> {
    use plotters::prelude::*;
    let (xs, ys) = (x.end - x.start, y.end - y.start);
    let mut c = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(80)
        .build_cartesian_2d(x, y)
        .map_err(|e| e.to_string())?;
    let x_fmt = move |v: &f64| tick_label(*v, xs, false);
    let y_fmt = move |v: &f64| tick_label(*v, ys, integer);
    c.configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .label_style(("sans-serif", 14))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.04))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(c)
}

/// Values beyond this magnitude are drawn at it (J, %, counts).
const PLOT_CLAMP: f64 = 1e300;

/// The points of a line with both coordinates finite, clamped to
/// ±[`PLOT_CLAMP`].
fn finite_points(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    t.iter()
        .zip(v)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(&a, &b)| (a, b.clamp(-PLOT_CLAMP, PLOT_CLAMP)))
        .collect()
}

fn draw_plots<B: plotters::prelude::DrawingBackend>(
    backend: B,
    rows: &[crate::sim::Sample],
) -> Result<(), String> {
    use plotters::prelude::*;
    let e = |x: DrawingAreaErrorKind<B::ErrorType>| x.to_string();
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let panels = root.split_evenly((3, 1));
    let t: Vec<f64> = rows.iter().map(|r| r.time).collect();
    let (t0, t1) = (
        t.first().copied().filter(|x| x.is_finite()).unwrap_or(0.0),
        t.last().copied().filter(|x| x.is_finite()).unwrap_or(1.0),
    );
    let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
    let first = rows.first().map(|r| r.energies).unwrap_or_default();
    let series: Vec<(&str, RGBColor, Vec<f64>)> = vec![
        (
            "kinetic",
            RGBColor(31, 119, 180),
            rows.iter()
                .map(|r| r.energies.kinetic - first.kinetic)
                .collect(),
        ),
        (
            "potential",
            RGBColor(255, 127, 14),
            rows.iter()
                .map(|r| r.energies.potential - first.potential)
                .collect(),
        ),
        (
            "elastic",
            RGBColor(44, 160, 44),
            rows.iter()
                .map(|r| r.energies.elastic - first.elastic)
                .collect(),
        ),
        (
            "dissipated",
            RGBColor(214, 39, 40),
            rows.iter()
                .map(|r| r.energies.dissipated - first.dissipated)
                .collect(),
        ),
        (
            "total",
            RGBColor(0, 0, 0),
            rows.iter()
                .map(|r| r.energies.total() - first.total())
                .collect(),
        ),
    ];
    // non-finite values (a run that blew up) are left out of the ranges
    // and the lines, and the rest is clamped to ±1e300 so that the axes
    // and their ticks stay finite
    let range = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v
            .filter(|x| x.is_finite())
            .map(|x| x.clamp(-PLOT_CLAMP, PLOT_CLAMP))
            .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        if lo > hi {
            (0.0, 1.0)
        } else if hi - lo < 1e-300 {
            (lo - 1.0, hi + 1.0)
        } else {
            (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        }
    };
    let (lo, hi) = range(&mut series.iter().flat_map(|s| s.2.iter().copied()));
    // room above the lines for the legend, so that it covers no data
    let hi = hi + 0.45 * (hi - lo);
    let mut c = panel(
        &panels[0],
        "energy change since t = 0 (J)",
        "J",
        t0..t1,
        lo..hi,
        false,
    )?;
    for (name, col, v) in &series {
        let col = *col;
        c.draw_series(LineSeries::new(finite_points(&t, v), col.stroke_width(2)))
            .map_err(e)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    let ov: Vec<f64> = rows.iter().map(|r| 100.0 * r.max_overlap_rel).collect();
    let (lo, hi) = range(&mut ov.iter().copied());
    let mut c = panel(
        &panels[1],
        "maximum overlap (% of the smaller radius)",
        "%",
        t0..t1,
        lo.min(0.0)..hi,
        false,
    )?;
    c.draw_series(LineSeries::new(
        finite_points(&t, &ov),
        RGBColor(214, 39, 40).stroke_width(2),
    ))
    .map_err(e)?;
    let cs: Vec<f64> = rows.iter().map(|r| r.contacts as f64).collect();
    let es: Vec<f64> = rows.iter().map(|r| r.escaped as f64).collect();
    let (_, hi) = range(&mut cs.iter().chain(&es).copied());
    let mut c = panel(
        &panels[2],
        "contacts and escaped particles",
        "count",
        t0..t1,
        0.0..(1.35 * hi).max(1.0),
        true,
    )?;
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    c.draw_series(LineSeries::new(
        finite_points(&t, &cs),
        blue.stroke_width(2),
    ))
    .map_err(e)?
    .label("contacts")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2)));
    c.draw_series(LineSeries::new(finite_points(&t, &es), red.stroke_width(2)))
        .map_err(e)?
        .label("escaped")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// What `areia render` needs to redraw a run from its files, written by a
/// run as `render.toml` in its output folder.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderInfo {
    /// 2 or 3.
    pub dimension: u8,
    /// Time step (s): a snapshot's time is its step times this.
    pub dt: f64,
    /// Box lower corner (m).
    pub box_min: Vec<f64>,
    /// Box upper corner (m).
    pub box_max: Vec<f64>,
    /// Analytic walls: point (at t = 0) and normal.
    pub walls: Vec<[Vec<f64>; 2]>,
    /// Each wall's motion ([`crate::wall::Motion`]): velocity, amplitude
    /// and `[frequency]`, zeros for a wall at rest; empty in older files.
    #[serde(default)]
    pub wall_motion: Vec<[Vec<f64>; 3]>,
    /// Each wall's shape; empty in older files (all flat).
    #[serde(default)]
    pub wall_shape: Vec<crate::wall::Shape>,
    /// Each wall's servo flag: a servo wall's point over time is read
    /// from `walls.csv` (its motion follows the loads); empty in older
    /// files (none).
    #[serde(default)]
    pub wall_servo: Vec<bool>,
    /// Each wall's turn ([`crate::wall::Turn`]): the axis' point at t = 0,
    /// the axis and `[angular velocity]`; empty lists for a wall that does
    /// not turn; empty in older files (none).
    #[serde(default)]
    pub wall_turn: Vec<[Vec<f64>; 3]>,
    /// The run's frame style.
    pub style: FrameStyle,
    /// Video frame rate.
    pub fps: u32,
}

impl RenderInfo {
    /// The description of a run's geometry and style.
    pub fn of<D: Dim>(params: &crate::sim::SimParams<D>, style: &FrameStyle, fps: u32) -> Self {
        let v = |x: D::Vector| x.to_array3()[..D::DIM].to_vec();
        Self {
            dimension: D::DIM as u8,
            dt: params.dt,
            box_min: v(params.box_min),
            box_max: v(params.box_max),
            walls: params
                .walls
                .iter()
                .map(|w| {
                    let s = w.at_start();
                    [v(s.point), v(s.normal)]
                })
                .collect(),
            wall_motion: params
                .walls
                .iter()
                .map(|w| match w.motion {
                    Some(m) => [v(m.velocity), v(m.amplitude), vec![m.frequency]],
                    None => [v(D::Vector::ZERO), v(D::Vector::ZERO), vec![0.0]],
                })
                .collect(),
            wall_shape: params.walls.iter().map(|w| w.at_start().shape).collect(),
            wall_servo: params.walls.iter().map(|w| w.servo.is_some()).collect(),
            wall_turn: params
                .walls
                .iter()
                .map(|w| match w.turn {
                    Some(t) => [v(t.centre), v(t.axis), vec![w.spin]],
                    None => [Vec::new(), Vec::new(), Vec::new()],
                })
                .collect(),
            style: style.clone(),
            fps,
        }
    }
}

/// Each analytic wall's `(time, point)` rows of a run's `walls.csv` (its
/// `plane` and `cylinder` rows with the point columns `px, py, pz`), for
/// `count` walls.
/// A wall's points over time: `(time, point)` rows in time order.
type WallPath<V> = Vec<(f64, V)>;

fn servo_paths<D: Dim>(path: &Path, count: usize) -> Result<Vec<WallPath<D::Vector>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = vec![Vec::new(); count];
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 14 || f[3] == "particles" || f[3] == "body" {
            continue;
        }
        let bad = || {
            format!(
                "{}:{}: not a walls.csv row with a wall's point",
                path.display(),
                n + 1
            )
        };
        let num = |s: &str| s.parse::<f64>().map_err(|_| bad());
        let k: usize = f[2].parse().map_err(|_| bad())?;
        let x = [num(f[11])?, num(f[12])?, num(f[13])?];
        let p = D::Vector::from_slice(&x[..D::DIM]).ok_or_else(bad)?;
        if let Some(rows) = out.get_mut(k) {
            rows.push((num(f[1])?, p));
        }
    }
    Ok(out)
}

/// The point of the row nearest in time to `t` (rows in time order).
fn nearest_point<V: Vector>(rows: &[(f64, V)], t: f64) -> Option<V> {
    let k = rows.partition_point(|r| r.0 < t);
    let after = rows.get(k);
    let before = k.checked_sub(1).and_then(|j| rows.get(j));
    match (before, after) {
        (Some(b), Some(a)) => Some(if t - b.0 <= a.0 - t { b.1 } else { a.1 }),
        (Some(b), None) => Some(b.1),
        (None, Some(a)) => Some(a.1),
        (None, None) => None,
    }
}

/// Redraws a run from its output folder: every `state_<step>.csv` snapshot
/// becomes a frame in `frames/` (formats `png`, `svg`, `ps`) and, with
/// `video`, a frame of `video.mp4` / `video.gif`; `diagnostics.csv` gives
/// `plots.png` and `plots.svg`. Returns notes (files written, fallbacks).
pub fn render_dir(
    dir: &Path,
    formats: &[String],
    video: Option<bool>,
    style: Option<FrameStyle>,
) -> Result<Vec<String>, String> {
    let path = dir.join("render.toml");
    let file = path.display().to_string();
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("{file}: {e} (was it written by areia run?)"))?;
    let damaged = "areia run writes it for areia render; run the scenario again to rewrite it";
    let info: RenderInfo = toml::from_str(&text).map_err(|e| {
        let at = e.span().map_or(String::new(), |s| {
            let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
            format!("{line}:")
        });
        format!("{file}:{at} {} ({damaged})", e.message().trim())
    })?;
    match info.dimension {
        2 => render_dir_d::<crate::math::D2>(dir, &info, formats, video, style),
        3 => render_dir_d::<crate::math::D3>(dir, &info, formats, video, style),
        d => Err(format!("{file}: dimension {d} ({damaged})")),
    }
}

fn render_dir_d<D: Dim>(
    dir: &Path,
    info: &RenderInfo,
    formats: &[String],
    video: Option<bool>,
    style: Option<FrameStyle>,
) -> Result<Vec<String>, String> {
    let file = dir.join("render.toml").display().to_string();
    let vec =
        |v: &[f64]| D::Vector::from_slice(v).ok_or(format!("{file}: vector of the wrong length"));
    let (lo, hi) = (vec(&info.box_min)?, vec(&info.box_max)?);
    let walls: Vec<Wall<D::Vector>> = info
        .walls
        .iter()
        .enumerate()
        .map(|(k, [p, n])| {
            let mut w = Wall {
                point: vec(p)?,
                normal: vec(n)?,
                material: crate::contact::WALL_MATERIAL,
                velocity: D::Vector::ZERO,
                motion: None,
                shape: info.wall_shape.get(k).copied().unwrap_or_default(),
                spin: 0.0,
                servo: None,
                turn: None,
            };
            if let Some([u, a, f]) = info.wall_motion.get(k) {
                w.motion = Some(crate::wall::Motion {
                    origin: w.point,
                    velocity: vec(u)?,
                    amplitude: vec(a)?,
                    frequency: f.first().copied().unwrap_or(0.0),
                });
            }
            if let Some([c, axis, omega]) = info.wall_turn.get(k)
                && let Some(&omega) = omega.first()
            {
                w = w
                    .turning(vec(c)?, vec(axis)?, omega)
                    .ok_or(format!("{file}: a wall's turn"))?;
            }
            Ok(w)
        })
        .collect::<Result<_, String>>()?;
    // the servo walls' points over time, from walls.csv
    let servo_path = if info.wall_servo.iter().any(|&s| s) {
        servo_paths::<D>(&dir.join("walls.csv"), walls.len())?
    } else {
        Vec::new()
    };
    // the walls where their motion has them at time t
    let walls_at = |t: f64| -> Vec<Wall<D::Vector>> {
        walls
            .iter()
            .enumerate()
            .map(|(k, w)| {
                if info.wall_servo.get(k).copied().unwrap_or(false) {
                    Wall {
                        point: nearest_point(&servo_path[k], t).unwrap_or(w.point),
                        ..*w
                    }
                } else {
                    w.at_time(t)
                }
            })
            .collect()
    };
    let style = style.unwrap_or_else(|| info.style.clone());
    let mut snaps: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?.to_string();
            let step = name
                .strip_prefix("state_")?
                .strip_suffix(".csv")?
                .parse()
                .ok()?;
            Some((step, p))
        })
        .collect();
    snaps.sort();
    let mut notes = Vec::new();
    if snaps.is_empty() && (!formats.is_empty() || video.is_some()) {
        return Err(format!(
            "no state_<step>.csv snapshots in {}: its frames cannot be redrawn (the run's own frames, if it wrote any, are in frames/); run the scenario with output.formats = [\"csv\"] to redraw, or ask for plots only (--formats none --video none)",
            dir.display()
        ));
    }
    let frames = dir.join("frames");
    if !formats.is_empty() && !snaps.is_empty() {
        std::fs::create_dir_all(&frames).map_err(|e| e.to_string())?;
    }
    let mut vid: Option<Video> = None;
    let io = |e: io::Error| e.to_string();
    // colours fixed over the whole run: its range, unless one is given
    let mut style = style;
    if style.range.is_none() && style.color_by != ColorBy::Type {
        let mut range: Option<[f64; 2]> = None;
        for (step, path) in &snaps {
            let p: Particles<D> = crate::output::read_snapshot(path).map_err(io)?;
            if let Some([a, b]) = scene(
                &p,
                lo,
                hi,
                &walls_at(*step as f64 * info.dt),
                *step as f64 * info.dt,
                &style,
            )
            .data_range
            {
                range = Some(range.map_or([a, b], |[x, y]| [x.min(a), y.max(b)]));
            }
        }
        style.range = range;
    }
    for (step, path) in &snaps {
        let p: Particles<D> = crate::output::read_snapshot(path).map_err(io)?;
        let t = *step as f64 * info.dt;
        let sc = scene(&p, lo, hi, &walls_at(t), t, &style);
        if formats.iter().any(|f| f == "png") || video.is_some() {
            let pm = raster(&sc);
            if formats.iter().any(|f| f == "png") {
                pm.save_png(frames.join(format!("frame_{step:08}.png")))
                    .map_err(|e| e.to_string())?;
            }
            if let Some(gif) = video {
                if vid.is_none() {
                    let (v, note) =
                        Video::open(&dir.join("video"), sc.width, sc.height, info.fps, gif)
                            .map_err(io)?;
                    notes.extend(note);
                    vid = Some(v);
                }
                vid.as_mut().expect("opened").push(&pm).map_err(io)?;
            }
        }
        if formats.iter().any(|f| f == "svg") {
            std::fs::write(frames.join(format!("frame_{step:08}.svg")), svg(&sc)).map_err(io)?;
        }
        if formats.iter().any(|f| f == "ps") {
            std::fs::write(frames.join(format!("frame_{step:08}.eps")), postscript(&sc))
                .map_err(io)?;
        }
    }
    if !snaps.is_empty() && !formats.is_empty() {
        notes.push(format!("{} frames in {}", snaps.len(), frames.display()));
    }
    if let Some(v) = vid {
        notes.push(format!("video {}", v.finish().map_err(io)?.display()));
    }
    let rows = crate::output::read_diagnostics(&dir.join("diagnostics.csv"))
        .map_err(|e| format!("diagnostics.csv: {e}"))?;
    plots(&rows, &dir.join("plots"))?;
    load_plots(dir)?;
    notes.push(format!("plots {}", dir.join("plots.png").display()));
    Ok(notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tall, thin box (1e-3 m by 100 m) gives a frame at most twice as
    /// tall as wide, which rasters (it was 8e7 px tall) and fits a GIF's
    /// 16-bit height; a wide box keeps its aspect.
    #[test]
    fn tall_boxes_give_bounded_frames() {
        use crate::math::D2;
        let mut p = Particles::<D2>::new();
        p.push(crate::particles::ParticleInit::new(
            glam::DVec2::new(5e-4, 50.0),
            4e-4,
            1.0,
        ));
        let style = FrameStyle::default();
        let tall = scene(
            &p,
            glam::DVec2::ZERO,
            glam::DVec2::new(1e-3, 100.0),
            &[],
            0.0,
            &style,
        );
        assert!(tall.height <= 2 * style.width, "height {}", tall.height);
        let pm = raster(&tall);
        assert_eq!(pm.height(), tall.height);
        let wide = scene(
            &p,
            glam::DVec2::ZERO,
            glam::DVec2::new(2.0, 1.0),
            &[],
            0.0,
            &style,
        );
        assert_eq!(wide.width, style.width);
        assert!(wide.height < style.width, "height {}", wide.height);
    }

    /// Colour-bar ticks: 4 to 7 round values inside the range, plain
    /// notation where it reads, no "-0", scientific beyond.
    #[test]
    fn bar_ticks_are_round_and_plain() {
        let labels =
            |lo, hi| -> Vec<String> { bar_ticks(lo, hi).into_iter().map(|t| t.1).collect() };
        assert_eq!(
            labels(0.0, 2.99),
            ["0.0", "0.5", "1.0", "1.5", "2.0", "2.5"]
        );
        assert_eq!(labels(-1.0, 1.0), ["-1.0", "-0.5", "0.0", "0.5", "1.0"]);
        assert_eq!(
            labels(0.0, 1e-6),
            [
                "0.00e0", "2.00e-7", "4.00e-7", "6.00e-7", "8.00e-7", "1.00e-6"
            ]
        );
        assert_eq!(labels(0.0, 499.0), ["0", "100", "200", "300", "400"]);
        for (lo, hi) in [
            (0.0, 2.99),
            (-3.7, 12.1),
            (1e-3, 2.3e-3),
            (5.0, 5.4),
            (0.0, 7.3e4),
            (2e-9, 3e-7),
        ] {
            let t = bar_ticks(lo, hi);
            assert!((4..=7).contains(&t.len()), "{lo} {hi}: {t:?}");
            assert!(
                t.iter().all(|(f, l)| (0.0..=1.0 + 1e-9).contains(f)
                    && !l.starts_with("-0.0")
                    && l != "-0"),
                "{t:?}"
            );
        }
        assert!(bar_ticks(1.0, 1.0).is_empty() && bar_ticks(0.0, f64::NAN).is_empty());
    }

    /// A fixed colour range holds whatever the frame's values: the bar
    /// shows it, and a value beyond it takes the end colour.
    #[test]
    fn a_fixed_colour_range_holds_in_every_frame() {
        use crate::math::D2;
        let mut p = Particles::<D2>::new();
        for (k, v) in [0.5, 1.0, 9.0].into_iter().enumerate() {
            p.push(
                crate::particles::ParticleInit::new(
                    glam::DVec2::new(0.2 + 0.3 * k as f64, 0.5),
                    0.05,
                    1.0,
                )
                .with_vel(glam::DVec2::new(v, 0.0)),
            );
        }
        let style = FrameStyle {
            range: Some([0.0, 2.0]),
            ..FrameStyle::default()
        };
        let sc = scene(&p, glam::DVec2::ZERO, glam::DVec2::ONE, &[], 0.0, &style);
        assert_eq!(sc.bar.as_ref().map(|b| (b.1, b.2)), Some((0.0, 2.0)));
        assert_eq!(sc.data_range, Some([0.5, 9.0]));
        // 0.5 and 1.0 m/s at a quarter and half of the map, 9 m/s at its end
        let has = |t: f64| sc.discs.iter().any(|d| d.rgb == colormap(t));
        assert!(has(0.25) && has(0.5) && has(1.0));
    }

    /// Scale-bar lengths: round, about the target, with their unit.
    #[test]
    fn scale_lengths() {
        assert_eq!(scale_length(0.066), (0.05, "5 cm".to_string()));
        assert_eq!(scale_length(2.3), (2.0, "2 m".to_string()));
        assert_eq!(scale_length(0.0012), (0.001, "1 mm".to_string()));
        assert_eq!(scale_length(3e-5).1, "20 µm");
        assert_eq!(scale_length(0.0).1, "");
    }

    /// A 3D frame draws the box's far edges before the spheres and the
    /// near ones after (some of its 12 edges each), and carries an axis
    /// triad; a 2D frame a scale bar.
    #[test]
    fn box_edges_and_marks() {
        use crate::math::{D2, D3};
        let mut p = Particles::<D3>::new();
        p.push(crate::particles::ParticleInit::new(
            glam::DVec3::splat(0.5),
            0.1,
            1.0,
        ));
        let sc = scene(
            &p,
            glam::DVec3::ZERO,
            glam::DVec3::ONE,
            &[],
            0.0,
            &FrameStyle::default(),
        );
        assert_eq!(sc.lines.len(), 12);
        assert!(sc.back > 0 && sc.back < 12, "{}", sc.back);
        assert!(sc.labels.iter().any(|l| l.2 == "x") && sc.labels.iter().any(|l| l.2 == "z"));
        let mut q = Particles::<D2>::new();
        q.push(crate::particles::ParticleInit::new(
            glam::DVec2::splat(0.5),
            0.01,
            1.0,
        ));
        let sc = scene(
            &q,
            glam::DVec2::ZERO,
            glam::DVec2::splat(0.33),
            &[],
            0.0,
            &FrameStyle::default(),
        );
        assert_eq!(
            sc.labels.iter().map(|l| l.2.as_str()).collect::<Vec<_>>(),
            ["5 cm"]
        );
        assert_eq!(sc.back, 0);
    }

    /// Plot ticks: no "-0.0", whole numbers on count axes, plain notation.
    #[test]
    fn tick_labels() {
        assert_eq!(tick_label(-1e-17, 2.0, false), "0");
        assert_eq!(tick_label(-0.0, 2.0, false), "0");
        assert_eq!(tick_label(0.25, 1.0, false), "0.25");
        assert_eq!(tick_label(-1.5, 4.0, false), "-1.5");
        assert_eq!(tick_label(3e-7, 1e-6, false), "3.00e-7");
        assert_eq!(tick_label(200.0, 700.0, true), "200");
        assert_eq!(tick_label(2.5, 7.0, true), "");
        assert_eq!(tick_label(-1e-15, 4e-6, false), "0");
        assert_eq!(tick_label(1e-6, 4e-6, false), "1.00e-6");
    }

    /// Rows with infinite, NaN and huge values (a run that blew up) are
    /// plotted, not looped over: the ranges leave them out.
    #[test]
    fn load_plots_draw_what_the_run_wrote() {
        let dir = std::env::temp_dir().join(format!("areia-loads-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // neither file: nothing
        assert!(!load_plots(&dir).unwrap());
        std::fs::write(
            dir.join("outlets.csv"),
            "step,time,outlet,count,mass\n0,0e0,0,0,0e0\n10,1e-1,0,5,1e-3\n20,2e-1,0,9,2e-3\n30,3e-1,0,14,3e-3\n",
        )
        .unwrap();
        assert!(load_plots(&dir).unwrap());
        std::fs::write(
            dir.join("walls.csv"),
            "step,time,wall,kind,fx,fy,fz,tx,ty,tz,contacts,px,py,pz\n0,0e0,0,plane,0e0,1e0,0e0,0,0,0,1,0,0,0\n10,1e-1,0,plane,0e0,nan,0e0,0,0,0,1,0,0,0\n",
        )
        .unwrap();
        assert!(load_plots(&dir).unwrap());
        let png = std::fs::read(dir.join("loads.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(
            std::fs::read_to_string(dir.join("loads.svg"))
                .unwrap()
                .contains("kg/s")
        );
        // stress.csv alone: the box's mean stress, per axis (2D: no z)
        let _ = std::fs::remove_file(dir.join("walls.csv"));
        let _ = std::fs::remove_file(dir.join("outlets.csv"));
        let head = "step,time,slab,lo,hi,particles,solid_fraction,vx,vy,vz,cxx,cxy,cxz,cyx,cyy,cyz,czx,czy,czz,kxx,kyy,kzz,kxy,kxz,kyz";
        let row = |step: u64, slab: u32, cxx: f64, cyy: f64| {
            format!(
                "{step},{}e-3,{slab},0,1,3,0.5,0,0,0,{cxx},0,0,0,{cyy},0,0,0,0,1,1,0,0,0,0\n",
                step
            )
        };
        let text = format!(
            "{head}\n{}{}{}{}",
            row(0, 0, 1.0, 3.0),
            row(0, 1, 3.0, 5.0),
            row(10, 0, 2.0, 4.0),
            row(10, 1, 4.0, 6.0)
        );
        std::fs::write(dir.join("stress.csv"), text).unwrap();
        let s = box_stress(&dir.join("stress.csv"));
        assert_eq!(s.len(), 2, "no z series in 2D");
        assert_eq!(s[0].1, vec![0.0, 1e-2]);
        // (1 + 3)/2 + kxx 1, then (2 + 4)/2 + 1; yy: 4 + 1, 5 + 1
        assert_eq!(s[0].2, vec![3.0, 4.0]);
        assert_eq!(s[1].2, vec![5.0, 6.0]);
        assert!(load_plots(&dir).unwrap());
        assert!(
            std::fs::read_to_string(dir.join("loads.svg"))
                .unwrap()
                .contains("stress of the packing")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn plots_survive_non_finite_rows() {
        let dir = std::env::temp_dir().join(format!("areia-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rows = Vec::new();
        for (k, x) in [0.0, f64::INFINITY, f64::NAN, 1e308, -1e308, 1.0]
            .into_iter()
            .enumerate()
        {
            let mut s = crate::sim::Sample {
                step: k as u64,
                time: k as f64 * 1e-3,
                ..Default::default()
            };
            s.energies.kinetic = x;
            s.energies.potential = -x;
            s.max_overlap_rel = x;
            rows.push(s);
        }
        plots(&rows, &dir.join("plots")).unwrap();
        assert!(dir.join("plots.png").exists() && dir.join("plots.svg").exists());
        // all rows non-finite: empty axes
        for r in &mut rows {
            r.energies.kinetic = f64::NAN;
            r.time = f64::INFINITY;
        }
        plots(&rows, &dir.join("plots2")).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A damaged `render.toml` is refused naming the file with its folder
    /// and the line, and saying how to rewrite it.
    #[test]
    fn a_damaged_render_file_is_named_with_its_line() {
        let dir = std::env::temp_dir().join(format!("areia-render-toml-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("render.toml");
        for (text, line, says) in [
            ("dimension = 2\n\ngarbage\n", 3, "expected `=`"),
            ("dimension = 4\n", 1, "missing field"),
        ] {
            std::fs::write(&file, text).unwrap();
            let e = render_dir(&dir, &[], None, None).unwrap_err();
            let at = format!("{}:{line}: ", file.display());
            assert!(e.starts_with(&at), "{e}");
            assert!(
                e.contains(says) && e.contains("run the scenario again"),
                "{e}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
