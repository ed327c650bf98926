//! Time averages of a run's binned and coarse-grained outputs over a
//! window of time, after the run (`areia average DIR --from T0 --to T1`):
//! the steady profile of a chute, the mean field of a silo. This is
//! MercuryCG's time averaging (its `tmin`/`tmax`) and what LAMMPS users get
//! from `fix ave/chunk` over a window, done on the files the run wrote, so
//! that it needs no state in the run (a resumed run's files are the
//! uninterrupted run's, so are their averages) and can be redone for
//! another window without running again.
//!
//! - `stress.csv` (every diagnostics row, per slab) gives
//!   `stress_mean.csv`: per slab, the mean of every column over the rows in
//!   the window and its standard error from batch means (the rows are
//!   split into at most [`BATCHES`] runs of consecutive rows; the error is
//!   the standard deviation of the batch means over √B, which allows for
//!   rows correlated over less than a batch).
//! - `fields_<step>.vti` (at the state-file steps, listed in `fields.pvd`)
//!   gives `fields_mean.vti`: the point-by-point mean of every field over
//!   the files in the window. The mean kinetic stress is the mean of the
//!   instantaneous ones (fluctuations about the local velocity of each
//!   file), as MercuryCG averages it.

use std::path::Path;

use crate::cg::{Fields, Grid};

/// At most this many batches for the standard errors of `stress_mean.csv`.
pub const BATCHES: usize = 10;

/// Columns of `stress_mean.csv` before the averaged quantities: the slab,
/// its bounds (m), the rows averaged and the window's first and last row
/// times (s). Each quantity of `stress.csv` after `hi` follows as `q` (the
/// mean) and `q_err` (its standard error).
pub const MEAN_LEAD: &str = "slab,lo,hi,samples,t_first,t_last";

/// What [`average_dir`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Averaged {
    /// Rows of `stress.csv` averaged per slab (0 without the file).
    pub stress_rows: usize,
    /// `fields_<step>.vti` files averaged (0 without them).
    pub field_files: usize,
    /// One line per file written, for the terminal.
    pub notes: Vec<String>,
}

/// Averages the outputs in `dir` over the rows and files whose time lies
/// in `[from, to]` (s; either end open): writes `stress_mean.csv` from
/// `stress.csv` and `fields_mean.vti` from the `fields_<step>.vti` files
/// that `fields.pvd` lists. An error names the file (and line) at fault,
/// or says that the folder holds nothing to average.
pub fn average_dir(dir: &Path, from: Option<f64>, to: Option<f64>) -> Result<Averaged, String> {
    let (lo, hi) = (
        from.unwrap_or(f64::NEG_INFINITY),
        to.unwrap_or(f64::INFINITY),
    );
    if lo.is_nan() || hi.is_nan() {
        return Err("the window's ends must be numbers (s), not NaN".into());
    }
    if lo > hi {
        return Err(format!(
            "the window [{lo}, {hi}] is empty: --from must not exceed --to"
        ));
    }
    if !dir.is_dir() {
        let what = if dir.exists() {
            "not a folder"
        } else {
            "no such folder"
        };
        return Err(format!(
            "{}: {what} (give the run's output folder)",
            dir.display()
        ));
    }
    let stress = dir.join("stress.csv");
    let pvd = dir.join("fields.pvd");
    if !stress.exists() && !pvd.exists() {
        return Err(format!(
            "{}: nothing to average: the run wrote neither stress.csv (give [output] stress_axis or stress_bins) nor fields (formats = [\"fields\"])",
            dir.display()
        ));
    }
    let mut done = Averaged {
        stress_rows: 0,
        field_files: 0,
        notes: Vec::new(),
    };
    if stress.exists() {
        let open = || std::fs::File::open(&stress).map(std::io::BufReader::new);
        let (out, rows) = stress_mean_from(open, lo, hi).map_err(|e| {
            // a line number follows the path as `path:line: ...`
            let sep = if e.starts_with(|c: char| c.is_ascii_digit()) {
                ":"
            } else {
                ": "
            };
            format!("{}{sep}{e}", stress.display())
        })?;
        let path = dir.join("stress_mean.csv");
        crate::output::write_atomic(&path, out.as_bytes())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        done.stress_rows = rows;
        done.notes
            .push(format!("{}: {rows} rows per slab", path.display()));
    }
    if pvd.exists() {
        let text = std::fs::read_to_string(&pvd).map_err(|e| format!("{}: {e}", pvd.display()))?;
        let files: Vec<(f64, String)> = pvd_entries(&text)
            .map_err(|e| format!("{}:{e}", pvd.display()))?
            .into_iter()
            .filter(|(t, _)| *t >= lo && *t <= hi)
            .collect();
        if files.is_empty() {
            let why = format!(
                "{}: no fields file with a time in [{lo:e}, {hi:e}] s, fields_mean.vti not written",
                pvd.display()
            );
            if done.stress_rows == 0 {
                return Err(why);
            }
            done.notes.push(why);
        } else {
            let mut sum: Option<Fields> = None;
            for (_, name) in &files {
                let path = dir.join(name);
                let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                let f = read_fields_vti(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
                match &mut sum {
                    None => sum = Some(f),
                    Some(s) if s.grid != f.grid => {
                        return Err(format!(
                            "{}: its grid differs from {}'s; the fields of one run share one grid",
                            path.display(),
                            files[0].1
                        ));
                    }
                    Some(s) => add_fields(s, &f),
                }
            }
            let mut mean = sum.expect("at least one file");
            scale_fields(&mut mean, 1.0 / files.len() as f64);
            let path = dir.join("fields_mean.vti");
            crate::output::write_atomic(&path, &crate::output::fields_vti(&mean))
                .map_err(|e| format!("{}: {e}", path.display()))?;
            done.field_files = files.len();
            done.notes.push(format!(
                "{}: mean of {} files, t = {:e} .. {:e} s",
                path.display(),
                files.len(),
                files[0].0,
                files[files.len() - 1].0
            ));
        }
    }
    Ok(done)
}

/// `stress_mean.csv` from the text of `stress.csv` ([`stress_mean_from`]).
pub fn stress_mean(text: &str, t_lo: f64, t_hi: f64) -> Result<(String, usize), String> {
    stress_mean_from(|| Ok(text.as_bytes()), t_lo, t_hi)
}

/// The quantity names of a `stress.csv` header, the steps in the window,
/// their first and last times, and the span of all the file's times.
type Found = (Vec<String>, usize, (f64, f64), (f64, f64));

/// A visitor of the rows in the window: (step index in the window, slab,
/// lo, hi, the values after `hi`).
type RowFn<'a> = dyn FnMut(usize, usize, f64, f64, &[f64]) + 'a;

/// Per slab of `stress_mean_from`: bounds, rows, sums, and per batch the
/// rows and sums.
struct Acc {
    lo: f64,
    hi: f64,
    rows: usize,
    sum: Vec<f64>,
    batch_rows: Vec<usize>,
    batch_sum: Vec<f64>,
}

/// `stress_mean.csv` from `stress.csv`, read twice from `open` (once to
/// count the steps in the window, once to add them up), so that memory
/// does not grow with the run's length: per slab, the mean and
/// batch-means standard error of each column after `hi` over the rows
/// with `t_lo <= time <= t_hi`, and how many steps that was. Errors start
/// with the line number.
pub fn stress_mean_from<R: std::io::BufRead>(
    open: impl Fn() -> std::io::Result<R>,
    t_lo: f64,
    t_hi: f64,
) -> Result<(String, usize), String> {
    // one pass over the file: calls `row(step index in the window, slab,
    // lo, hi, values)` for every row in the window
    let pass = |row: &mut RowFn| -> Result<Found, String> {
        let lead = ["step", "time", "slab", "lo", "hi"];
        let mut lines = open().map_err(|e| format!("1: {e}"))?.lines();
        let header: Vec<String> = match lines.next() {
            Some(Ok(h)) => h.split(',').map(str::to_string).collect(),
            Some(Err(e)) => return Err(format!("1: {e}")),
            None => return Err("1: empty file, expected the stress.csv header".into()),
        };
        if header.len() <= lead.len() || header[..lead.len()] != lead {
            return Err(format!(
                "1: header: expected a stress.csv header starting {}, got `{}`",
                lead.join(","),
                header.join(",")
            ));
        }
        let (mut steps, mut last_step) = (0usize, None::<u64>);
        let mut window = (f64::NAN, f64::NAN);
        let mut seen = (f64::INFINITY, f64::NEG_INFINITY);
        let mut values = Vec::with_capacity(header.len());
        for (n, line) in lines.enumerate() {
            let n = n + 2;
            let line = line.map_err(|e| format!("{n}: {e}"))?;
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != header.len() {
                return Err(format!(
                    "{n}: {} fields, the header has {}",
                    cells.len(),
                    header.len()
                ));
            }
            let num = |k: usize| -> Result<f64, String> {
                cells[k].parse::<f64>().map_err(|_| {
                    format!("{n}: field `{}`: not a number: `{}`", header[k], cells[k])
                })
            };
            let step: u64 = cells[0]
                .parse()
                .map_err(|_| format!("{n}: field `step`: not a step number: `{}`", cells[0]))?;
            let slab: usize = cells[2]
                .parse()
                .map_err(|_| format!("{n}: field `slab`: not a slab index: `{}`", cells[2]))?;
            let t = num(1)?;
            seen = (seen.0.min(t), seen.1.max(t));
            if !(t >= t_lo && t <= t_hi) {
                continue;
            }
            if slab >= 10_000 {
                return Err(format!(
                    "{n}: field `slab`: {slab}, beyond the 10000 slabs a run writes"
                ));
            }
            values.clear();
            for k in lead.len()..cells.len() {
                values.push(num(k)?);
            }
            if last_step != Some(step) {
                last_step = Some(step);
                steps += 1;
                if steps == 1 {
                    window.0 = t;
                }
                window.1 = t;
            }
            row(steps - 1, slab, num(3)?, num(4)?, &values);
        }
        Ok((header[lead.len()..].to_vec(), steps, window, seen))
    };
    let (names, steps, (first, last), seen) = pass(&mut |_, _, _, _, _| {})?;
    if steps == 0 {
        let span = if seen.0 <= seen.1 {
            format!("the rows run from t = {:e} to {:e} s", seen.0, seen.1)
        } else {
            "the file has no rows".to_string()
        };
        return Err(format!(
            "no row with a time in [{t_lo:e}, {t_hi:e}] s; {span}"
        ));
    }
    let q = names.len();
    let b = BATCHES.min(steps);
    // batch i holds the steps from floor(i steps / b) on
    let batch_of = |k: usize| (0..b).rev().find(|&i| i * steps / b <= k).unwrap_or(0);
    let mut acc: Vec<Option<Acc>> = Vec::new();
    pass(&mut |k, slab, lo, hi, values| {
        if slab >= acc.len() {
            acc.resize_with(slab + 1, || None);
        }
        let a = acc[slab].get_or_insert_with(|| Acc {
            lo,
            hi,
            rows: 0,
            sum: vec![0.0; q],
            batch_rows: vec![0; b],
            batch_sum: vec![0.0; q * b],
        });
        let i = batch_of(k);
        a.rows += 1;
        a.batch_rows[i] += 1;
        for (j, v) in values.iter().enumerate() {
            a.sum[j] += v;
            a.batch_sum[i * q + j] += v;
        }
    })?;
    let mut out = String::from(MEAN_LEAD);
    for n in &names {
        out.push_str(&format!(",{n},{n}_err"));
    }
    out.push('\n');
    for (k, a) in acc.iter().enumerate() {
        let Some(a) = a else { continue };
        out.push_str(&format!(
            "{k},{:e},{:e},{},{first:e},{last:e}",
            a.lo, a.hi, a.rows
        ));
        let full: Vec<usize> = (0..b).filter(|&i| a.batch_rows[i] > 0).collect();
        for j in 0..q {
            let mean = a.sum[j] / a.rows as f64;
            let err = if full.len() < 2 {
                f64::NAN
            } else {
                let bm: Vec<f64> = full
                    .iter()
                    .map(|&i| a.batch_sum[i * q + j] / a.batch_rows[i] as f64)
                    .collect();
                let nb = bm.len() as f64;
                let bmean = bm.iter().sum::<f64>() / nb;
                (bm.iter().map(|v| (v - bmean).powi(2)).sum::<f64>() / (nb * (nb - 1.0))).sqrt()
            };
            out.push_str(&format!(",{mean:e},{err:e}"));
        }
        out.push('\n');
    }
    Ok((out, steps))
}

/// The `(time, file)` entries of a `.pvd` collection written by
/// [`crate::output::pvd_bytes`]. Errors start with the line number.
fn pvd_entries(text: &str) -> Result<Vec<(f64, String)>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if !line.trim_start().starts_with("<DataSet") {
            continue;
        }
        let attr = |key: &str| -> Option<&str> {
            let start = line.find(&format!(" {key}=\""))? + key.len() + 3;
            let len = line[start..].find('"')?;
            Some(&line[start..start + len])
        };
        let t = attr("timestep")
            .and_then(|t| t.parse::<f64>().ok())
            .ok_or_else(|| format!("{}: a DataSet without a numeric timestep", n + 1))?;
        let file = attr("file").ok_or_else(|| format!("{}: a DataSet without a file", n + 1))?;
        if file.is_empty() || file.contains('/') || file.contains('\\') || file.starts_with('.') {
            return Err(format!(
                "{}: file `{file}` is not a file of the run's folder",
                n + 1
            ));
        }
        out.push((t, file.to_string()));
    }
    Ok(out)
}

/// Reads back a `.vti` written by [`crate::output::fields_vti`].
pub fn read_fields_vti(bytes: &[u8]) -> Result<Fields, String> {
    const MARK: &[u8] = b"<AppendedData encoding=\"raw\">";
    let at = bytes
        .windows(MARK.len())
        .position(|w| w == MARK)
        .ok_or("not a fields file written by areia (no raw appended data)")?;
    let head = std::str::from_utf8(&bytes[..at]).map_err(|_| "the XML header is not UTF-8")?;
    let under = bytes[at + MARK.len()..]
        .iter()
        .position(|&b| b == b'_')
        .ok_or("no `_` before the appended data")?;
    let data = &bytes[at + MARK.len() + under + 1..];
    let attr = |tag: &str, key: &str| -> Result<&str, String> {
        let t = head
            .find(&format!("<{tag} "))
            .ok_or(format!("no <{tag}> element"))?;
        let rest = &head[t..];
        let start = rest
            .find(&format!(" {key}=\""))
            .ok_or(format!("<{tag}> without {key}"))?
            + key.len()
            + 3;
        let len = rest[start..]
            .find('"')
            .ok_or(format!("<{tag}>: unterminated {key}"))?;
        Ok(&rest[start..start + len])
    };
    let nums = |s: &str, what: &str| -> Result<Vec<f64>, String> {
        s.split_whitespace()
            .map(|v| {
                v.parse::<f64>()
                    .map_err(|_| format!("{what}: not a number: `{v}`"))
            })
            .collect()
    };
    let extent = nums(attr("ImageData", "WholeExtent")?, "WholeExtent")?;
    let origin = nums(attr("ImageData", "Origin")?, "Origin")?;
    let spacing = nums(attr("ImageData", "Spacing")?, "Spacing")?;
    if extent.len() != 6 || origin.len() != 3 || spacing.len() != 3 {
        return Err("WholeExtent, Origin or Spacing of the wrong length".into());
    }
    let dims: [usize; 3] = std::array::from_fn(|a| {
        let n = extent[2 * a + 1] - extent[2 * a] + 1.0;
        if (1.0..=1e7).contains(&n) {
            n as usize
        } else {
            0
        }
    });
    if dims.contains(&0) || dims.iter().map(|&d| d as f64).product::<f64>() > 1e8 {
        return Err("WholeExtent does not give a grid of at most 1e8 points".into());
    }
    let grid = Grid {
        origin: [origin[0], origin[1], origin[2]],
        spacing: [spacing[0], spacing[1], spacing[2]],
        dims,
    };
    let n = grid.len();
    let array = |name: &str, comps: usize| -> Result<Vec<f64>, String> {
        let key = format!("Name=\"{name}\"");
        let line = head
            .lines()
            .find(|l| l.contains("<DataArray") && l.contains(&key))
            .ok_or(format!("no `{name}` array"))?;
        let offset = line
            .split("offset=\"")
            .nth(1)
            .and_then(|r| r.split('"').next())
            .and_then(|o| o.parse::<usize>().ok())
            .ok_or(format!("`{name}`: no offset"))?;
        let len_at = data
            .get(offset..offset + 8)
            .ok_or(format!("`{name}`: truncated"))?;
        let len = u64::from_le_bytes(len_at.try_into().expect("8 bytes")) as usize;
        if len != n * comps * 8 {
            return Err(format!(
                "`{name}`: {len} bytes, the grid needs {}",
                n * comps * 8
            ));
        }
        let raw = data
            .get(offset + 8..offset + 8 + len)
            .ok_or(format!("`{name}`: truncated"))?;
        Ok(raw
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect())
    };
    let tensors = |v: Vec<f64>| -> Vec<[[f64; 3]; 3]> {
        v.chunks_exact(9)
            .map(|c| std::array::from_fn(|a| std::array::from_fn(|b| c[3 * a + b])))
            .collect()
    };
    let velocity = array("velocity", 3)?
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    Ok(Fields {
        density: array("density", 1)?,
        solid_fraction: array("solid_fraction", 1)?,
        velocity,
        temperature: array("temperature", 1)?,
        contact: tensors(array("contact_stress", 9)?),
        kinetic: tensors(array("kinetic_stress", 9)?),
        grid,
    })
}

fn add_fields(s: &mut Fields, f: &Fields) {
    let add = |a: &mut Vec<f64>, b: &Vec<f64>| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
    add(&mut s.density, &f.density);
    add(&mut s.solid_fraction, &f.solid_fraction);
    add(&mut s.temperature, &f.temperature);
    for (x, y) in s.velocity.iter_mut().zip(&f.velocity) {
        (0..3).for_each(|a| x[a] += y[a]);
    }
    for (xs, ys) in [(&mut s.contact, &f.contact), (&mut s.kinetic, &f.kinetic)] {
        for (x, y) in xs.iter_mut().zip(ys) {
            (0..3).for_each(|a| (0..3).for_each(|b| x[a][b] += y[a][b]));
        }
    }
}

fn scale_fields(s: &mut Fields, k: f64) {
    s.density.iter_mut().for_each(|x| *x *= k);
    s.solid_fraction.iter_mut().for_each(|x| *x *= k);
    s.temperature.iter_mut().for_each(|x| *x *= k);
    s.velocity.iter_mut().flatten().for_each(|x| *x *= k);
    s.contact
        .iter_mut()
        .flatten()
        .flatten()
        .for_each(|x| *x *= k);
    s.kinetic
        .iter_mut()
        .flatten()
        .flatten()
        .for_each(|x| *x *= k);
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "step,time,slab,lo,hi,particles,solid_fraction";

    #[test]
    fn the_mean_and_its_batch_error_are_those_of_the_rows_in_the_window() {
        // slab 0 holds 1, 2, ..., 20 at t = 1 .. 20; slab 1 holds 10 each time
        let mut text = format!("{HEAD}\n");
        for i in 1..=20 {
            text.push_str(&format!(
                "{i},{i}e0,0,0e0,1e0,{i},0.5\n{i},{i}e0,1,1e0,2e0,10,0.25\n"
            ));
        }
        let (out, rows) = stress_mean(&text, 5.0, 14.0).unwrap();
        assert_eq!(rows, 10);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(
            lines[0],
            "slab,lo,hi,samples,t_first,t_last,particles,particles_err,solid_fraction,solid_fraction_err"
        );
        let cells: Vec<f64> = lines[1].split(',').map(|c| c.parse().unwrap()).collect();
        // rows 5..=14: mean 9.5; 10 batches of one row: SE = std/sqrt(10)
        assert_eq!(&cells[..6], &[0.0, 0.0, 1.0, 10.0, 5.0, 14.0]);
        assert_eq!(cells[6], 9.5);
        let se = (((1..=10).map(|k| (k as f64 - 5.5).powi(2)).sum::<f64>()) / 90.0).sqrt();
        assert!((cells[7] - se).abs() < 1e-15, "{} {se}", cells[7]);
        assert_eq!((cells[8], cells[9]), (0.5, 0.0));
        let cells: Vec<f64> = lines[2].split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!((cells[6], cells[7], cells[8]), (10.0, 0.0, 0.25));
    }

    #[test]
    fn bad_stress_files_name_the_line_and_field() {
        let err = |t: &str| stress_mean(t, 0.0, 1.0).unwrap_err();
        assert!(err("").starts_with("1: "));
        assert!(err("a,b\n1,2\n").contains("header"));
        let e = err(&format!("{HEAD}\n1,0.5,0,0,1,3,x\n"));
        assert!(e.starts_with("2: field `solid_fraction`"), "{e}");
        let e = err(&format!("{HEAD}\n1,0.5,0,0,1,3\n"));
        assert!(e.starts_with("2: 6 fields"), "{e}");
        let e = err(&format!("{HEAD}\n1,5.0,0,0,1,3,0.1\n"));
        assert!(e.contains("no row with a time in"), "{e}");
        let e = err(&format!("{HEAD}\n1,0.5,99999999999,0,1,3,0.1\n"));
        assert!(e.starts_with("2: field `slab`"), "{e}");
    }

    #[test]
    fn fields_read_back_as_written() {
        let grid = Grid {
            origin: [0.5, -1.0, 0.0],
            spacing: [1.0, 0.5, 1.0],
            dims: [3, 2, 1],
        };
        let n = grid.len();
        let v = |k: usize| {
            (0..n)
                .map(|i| (i * 7 + k) as f64 * 0.125)
                .collect::<Vec<f64>>()
        };
        let t = |k: usize| -> Vec<[[f64; 3]; 3]> {
            (0..n)
                .map(|i| {
                    std::array::from_fn(|a| std::array::from_fn(|b| (i + 3 * a + b + k) as f64))
                })
                .collect()
        };
        let f = Fields {
            density: v(0),
            solid_fraction: v(1),
            velocity: (0..n).map(|i| [i as f64, -(i as f64), 0.5]).collect(),
            temperature: v(2),
            contact: t(0),
            kinetic: t(5),
            grid,
        };
        let back = read_fields_vti(&crate::output::fields_vti(&f)).unwrap();
        assert_eq!(back, f);
        let mut sum = back.clone();
        add_fields(&mut sum, &f);
        scale_fields(&mut sum, 0.5);
        assert_eq!(sum, f);
        assert!(read_fields_vti(b"<VTKFile/>").is_err());
        // hostile headers: a huge grid, a truncated file, a wrong length
        let bytes = crate::output::fields_vti(&f);
        let with_extent = |e: &str| {
            let from = b"WholeExtent=\"0 2 0 1 0 0\"";
            let at = bytes.windows(from.len()).position(|w| w == from).unwrap();
            let mut b = bytes[..at].to_vec();
            b.extend_from_slice(format!("WholeExtent=\"{e}\"").as_bytes());
            b.extend_from_slice(&bytes[at + from.len()..]);
            b
        };
        let huge = with_extent("0 99999 0 99999 0 99999");
        assert!(read_fields_vti(&huge).unwrap_err().contains("at most 1e8"));
        assert!(
            read_fields_vti(&bytes[..bytes.len() - 100])
                .unwrap_err()
                .contains("truncated")
        );
        let long = with_extent("0 3 0 1 0 0");
        assert!(
            read_fields_vti(&long)
                .unwrap_err()
                .contains("bytes, the grid needs")
        );
    }
}
