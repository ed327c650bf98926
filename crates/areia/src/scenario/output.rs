//! The `[output]` table: diagnostics interval, overlap limit, state files,
//! checkpoints, frames and video.

use super::raw::*;
use super::{Cx, R};

/// The diagnostics interval (steps), the overlap limit and the file
/// outputs.
pub(super) fn output(
    cx: &Cx,
    raw: &Raw,
    dt: f64,
    steps: u64,
) -> R<(u64, f64, crate::output::FileOutputs)> {
    let mut output_every = (steps / 100).max(1);
    let mut overlap_limit = 0.5;
    let mut files = crate::output::FileOutputs {
        fps: 25,
        ..Default::default()
    };
    if let Some(o) = &raw.output {
        match (&o.interval, &o.every) {
            (Some(i), None) => {
                output_every = ((cx.positive(i, "output.interval")? / dt).round() as u64).max(1)
            }
            (None, Some(e)) => output_every = cx.count(e, "output.every")? as u64,
            (Some(_), Some(e)) => {
                return Err(cx.err(
                    e.span(),
                    "output.every",
                    "give output.interval or output.every, not both",
                ));
            }
            (None, None) => {}
        }
        if let Some(l) = &o.overlap_limit {
            overlap_limit = cx.positive(l, "output.overlap_limit")?;
        }
        let mut fields_wanted = None;
        if let Some(f) = &o.formats {
            for name in f.get_ref() {
                match name.as_str() {
                    "vtk" => files.vtk = true,
                    "dump" => files.dump = Some(false),
                    "dump.gz" => files.dump = Some(true),
                    "csv" => files.csv = true,
                    "contacts" => files.contacts = true,
                    "fields" => fields_wanted = Some(f.span()),
                    other => {
                        return Err(cx.err(
                            f.span(),
                            "output.formats",
                            format!("unknown format \"{other}\", expected any of: vtk, dump, dump.gz, csv, contacts, fields"),
                        ));
                    }
                }
            }
        }
        let every = |i: &Option<S<f64>>, e: &Option<S<i64>>, name: &str| -> R<Option<u64>> {
            match (i, e) {
                (Some(i), None) => Ok(Some(
                    ((cx.positive(i, &format!("output.{name}_interval"))? / dt).round() as u64)
                        .max(1),
                )),
                (None, Some(e)) => Ok(Some(cx.count(e, &format!("output.{name}_every"))? as u64)),
                (Some(_), Some(e)) => Err(cx.err(
                    e.span(),
                    &format!("output.{name}_every"),
                    format!("give output.{name}_interval or output.{name}_every, not both"),
                )),
                (None, None) => Ok(None),
            }
        };
        files.every = every(&o.files_interval, &o.files_every, "files")?;
        if let Some(f) = &o.frames {
            for name in f.get_ref() {
                if !["png", "svg", "ps"].contains(&name.as_str()) {
                    return Err(cx.err(
                        f.span(),
                        "output.frames",
                        format!("unknown frame format \"{name}\", expected any of: png, svg, ps"),
                    ));
                }
                files.frames.push(name.clone());
            }
        }
        if let Some(v) = &o.video {
            files.video = match cx.choice(v, "output.video", &["mp4", "gif", "none"])? {
                "mp4" => Some(false),
                "gif" => Some(true),
                _ => None,
            };
        }
        files.frames_every = every(&o.frames_interval, &o.frames_every, "frames")?;
        if files.any_picture() && files.frames_every.is_none() {
            files.frames_every = Some(output_every);
        }
        // without a frame rate, a video lasts at least 5 s (at most 25 fps)
        if let (Some(every), Some(_)) = (files.frames_every, files.video) {
            let frames = steps / every.max(1) + 1;
            files.fps = (frames / 5).clamp(1, 25) as u32;
        }
        if let Some(r) = &o.video_fps {
            let v = cx.count(r, "output.video_fps")?;
            if v > 1000 {
                return Err(cx.err(
                    r.span(),
                    "output.video_fps",
                    format!("must lie in 1..=1000 frames per second, got {v}"),
                ));
            }
            files.fps = v as u32;
        }
        if let Some(c) = &o.color_by {
            let name = cx.choice(
                c,
                "output.color_by",
                &["speed", "force", "type", "id", "overlap"],
            )?;
            files.style.color_by = crate::render::ColorBy::parse(name).expect("listed");
        }
        if let Some(c) = &o.color_range {
            let v = c.get_ref();
            if v.len() != 2 || !(v[0].is_finite() && v[1].is_finite() && v[0] < v[1]) {
                return Err(cx.err(
                    c.span(),
                    "output.color_range",
                    "needs [min, max] with finite min < max (in the unit of color_by)",
                ));
            }
            if files.style.color_by == crate::render::ColorBy::Type {
                return Err(cx.err(
                    c.span(),
                    "output.color_range",
                    "not used with color_by = \"type\" (a colour per type)",
                ));
            }
            files.style.range = Some([v[0], v[1]]);
        }
        if let Some(w) = &o.image_width {
            let v = cx.count(w, "output.image_width")?;
            if !(100..=8000).contains(&v) {
                return Err(cx.err(
                    w.span(),
                    "output.image_width",
                    format!("must lie in 100..=8000 px, got {v}"),
                ));
            }
            files.style.width = v as u32;
        }
        if let Some(v) = &o.view {
            let d = v.get_ref();
            // the direction is normalised: its length must be representable
            let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
            if d.len() != 3 || !(len.is_normal() && len.is_finite()) {
                return Err(cx.err(
                    v.span(),
                    "output.view",
                    "needs a non-zero direction [x, y, z] of finite length",
                ));
            }
            files.style.view = [d[0], d[1], d[2]];
        }
        files.checkpoint_every = every(&o.checkpoint_interval, &o.checkpoint_every, "checkpoint")?;
        files.stress = match (&o.stress_axis, &o.stress_bins) {
            (None, None) => None,
            (axis, bins) => {
                let dim = *raw.dimension.get_ref() as usize;
                let axis = match axis {
                    None => dim - 1,
                    Some(a) => match (a.get_ref().as_str(), dim) {
                        ("x", _) => 0,
                        ("y", _) => 1,
                        ("z", 3) => 2,
                        (other, _) => {
                            let names = if dim == 3 { "x, y or z" } else { "x or y" };
                            return Err(cx.err(
                                a.span(),
                                "output.stress_axis",
                                format!("unknown axis \"{other}\", expected {names}"),
                            ));
                        }
                    },
                };
                let bins = match bins {
                    None => 20,
                    Some(b) => {
                        let n = *b.get_ref();
                        if !(1..=10_000).contains(&n) {
                            return Err(cx.err(
                                b.span(),
                                "output.stress_bins",
                                format!("must be a whole number from 1 to 10000, got {n}"),
                            ));
                        }
                        n as usize
                    }
                };
                Some((axis, bins))
            }
        };
        files.fields = cg_spec(cx, raw, o, fields_wanted)?;
        if files.any_format() && files.every.is_none() {
            files.every = Some(output_every);
        }
    }

    Ok((output_every, overlap_limit, files))
}

/// The most grid points of the coarse-grained fields (each takes about
/// 300 bytes while the fields are computed).
const MAX_FIELD_POINTS: f64 = 2e6;

/// `fields_kernel`, `fields_width`, `fields_spacing`: the coarse-graining
/// of `formats = ["fields"]` ([`crate::cg`]); `wanted` is the span of the
/// formats list when it names `fields`.
fn cg_spec(
    cx: &Cx,
    raw: &Raw,
    o: &RawOutput,
    wanted: Option<std::ops::Range<usize>>,
) -> R<Option<crate::cg::CgSpec>> {
    use crate::cg::Kernel;
    let Some(formats_span) = wanted else {
        // the keys without the format would be ignored silently
        let key = [
            (
                "output.fields_kernel",
                o.fields_kernel.as_ref().map(|v| v.span()),
            ),
            (
                "output.fields_width",
                o.fields_width.as_ref().map(|v| v.span()),
            ),
            (
                "output.fields_spacing",
                o.fields_spacing.as_ref().map(|v| v.span()),
            ),
        ]
        .into_iter()
        .find_map(|(k, s)| s.map(|s| (k, s)));
        return match key {
            Some((k, span)) => Err(cx.err(
                span,
                k,
                "coarse-grained fields are written only with \"fields\" in output.formats",
            )),
            None => Ok(None),
        };
    };
    let kernel = match &o.fields_kernel {
        None => Kernel::Lucy,
        Some(k) => match k.get_ref().as_str() {
            "lucy" => Kernel::Lucy,
            "gaussian" => Kernel::Gaussian,
            other => {
                return Err(cx.err(
                    k.span(),
                    "output.fields_kernel",
                    format!("unknown kernel \"{other}\", expected lucy or gaussian"),
                ));
            }
        },
    };
    let Some(w) = &o.fields_width else {
        return Err(cx.err(
            formats_span,
            "output.fields_width",
            "\"fields\" needs output.fields_width (m): the Lucy kernel's cutoff or the Gaussian's standard deviation, typically one to two particle diameters",
        ));
    };
    let width = cx.positive(w, "output.fields_width")?;
    let cutoff = kernel.cutoff(width);
    let spacing = match &o.fields_spacing {
        None => cutoff / 6.0,
        Some(s) => cx.positive(s, "output.fields_spacing")?,
    };
    let dim = *raw.dimension.get_ref() as usize;
    let b = raw.box_.get_ref();
    let (lo, hi) = (b.min.get_ref(), b.max.get_ref());
    let mut points = 1.0f64;
    for d in 0..dim.min(lo.len()).min(hi.len()) {
        points *= ((hi[d] - lo[d]) / spacing).ceil().max(1.0);
    }
    // a kernel as wide as a periodic box would meet its own images
    if let Some(per) = &b.periodic {
        for name in per.get_ref() {
            let d = match name.as_str() {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                _ => continue,
            };
            if d < dim.min(lo.len()).min(hi.len()) && 2.0 * cutoff >= hi[d] - lo[d] {
                return Err(cx.err(
                    w.span(),
                    "output.fields_width",
                    format!(
                        "the kernel's cutoff ({cutoff:e} m) must be less than half the box along the periodic axis {name} ({:e} m)",
                        0.5 * (hi[d] - lo[d])
                    ),
                ));
            }
        }
    }
    if points.is_nan() || points > MAX_FIELD_POINTS {
        let (span, field) = match &o.fields_spacing {
            Some(s) => (s.span(), "output.fields_spacing"),
            None => (w.span(), "output.fields_width"),
        };
        return Err(cx.err(
            span,
            field,
            format!(
                "the fields' grid would have {points:.3e} points, more than {MAX_FIELD_POINTS:.0e}; give a larger output.fields_spacing (now {spacing:e} m)"
            ),
        ));
    }
    Ok(Some(crate::cg::CgSpec {
        kernel,
        width,
        spacing,
    }))
}
