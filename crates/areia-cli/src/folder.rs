//! The output folder holds one run: what areia writes there, found by name
//! (and by the `files` list of the folder's `manifest.toml`), is removed
//! before another run starts in it, and nothing else is touched. The
//! manifest is written first with `status = "running"` and last with the
//! run's end (`complete`, `interrupted`, `stopped`), so that a folder whose
//! run was killed is visibly incomplete.

use std::path::{Path, PathBuf};

/// Whether `name` (a file directly in the run folder) is one areia writes.
pub fn is_areia_file(name: &str) -> bool {
    const FIXED: &[&str] = &[
        "diagnostics.csv",
        "diagnostics_units.csv",
        "escapes.csv",
        "walls.csv",
        "outlets.csv",
        "stress.csv",
        "stress_mean.csv",
        "fields_mean.vti",
        "walls.vtp",
        "summary.txt",
        "manifest.toml",
        "scenario.toml",
        "checkpoint.ckp",
        "particles.pvd",
        "contacts.pvd",
        "fields.pvd",
        "dump.lammpstrj",
        "dump.lammpstrj.gz",
        "video.mp4",
        "video.gif",
        "plots.png",
        "plots.svg",
        "loads.png",
        "loads.svg",
        "render.toml",
    ];
    let numbered = |prefix: &str, suffixes: &[&str]| {
        name.strip_prefix(prefix).is_some_and(|rest| {
            suffixes.iter().any(|s| {
                rest.strip_suffix(s)
                    .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            })
        })
    };
    FIXED.contains(&name)
        // an atomic write's temporary
        || name.strip_suffix(".tmp").is_some_and(is_areia_file)
        || numbered("particles_", &[".vtp"])
        || numbered("contacts_", &[".vtp"])
        || numbered("fields_", &[".vti"])
        || numbered("state_", &[".csv"])
        || numbered("video.from-", &[".mp4", ".gif"])
}

/// Whether `name` (a file in `frames/`) is one of areia's frames.
fn is_frame(name: &str) -> bool {
    if let Some(base) = name.strip_suffix(".tmp") {
        return is_frame(base);
    }
    name.strip_prefix("frame_").is_some_and(|rest| {
        [".png", ".svg", ".eps"].iter().any(|s| {
            rest.strip_suffix(s)
                .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        })
    })
}

/// areia's files in `dir` (and its `frames/`), with those the manifest lists.
pub fn areia_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if e.file_type().is_ok_and(|t| t.is_file()) && is_areia_file(&name) {
                out.push(e.path());
            }
        }
    }
    if let Ok(rd) = std::fs::read_dir(dir.join("frames")) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if e.file_type().is_ok_and(|t| t.is_file()) && is_frame(&name) {
                out.push(e.path());
            }
        }
    }
    // names the manifest lists (a later version's files), inside the folder
    if let Some(listed) = std::fs::read_to_string(dir.join("manifest.toml"))
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("files").and_then(|f| f.as_array()).cloned())
    {
        for f in listed.iter().filter_map(|v| v.as_str()) {
            let rel = Path::new(f);
            let inside = rel
                .components()
                .all(|c| matches!(c, std::path::Component::Normal(_)));
            let p = dir.join(rel);
            if inside && p.is_file() && !out.contains(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Whether `dir` holds (part of) a run.
pub fn holds_run(dir: &Path) -> bool {
    [
        "diagnostics.csv",
        "manifest.toml",
        "checkpoint.ckp",
        "summary.txt",
    ]
    .iter()
    .any(|f| dir.join(f).exists())
}

/// Removes areia's files from `dir` (and `frames/` if that leaves it
/// empty); the user's own files stay.
pub fn clear(dir: &Path) -> std::io::Result<usize> {
    let files = areia_files(dir);
    for f in &files {
        std::fs::remove_file(f)?;
    }
    let frames = dir.join("frames");
    if std::fs::read_dir(&frames).is_ok_and(|mut r| r.next().is_none()) {
        std::fs::remove_dir(&frames)?;
    }
    Ok(files.len())
}

/// Copies areia's files of the run in `from` into `to` (which must hold no
/// run), the manifest and summary excepted: a resume into another folder
/// continues a copy of the run there.
pub fn copy_run(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for f in areia_files(from) {
        let rel = f.strip_prefix(from).expect("listed inside");
        let name = rel.to_string_lossy();
        if name == "manifest.toml" || name == "summary.txt" || name == "checkpoint.ckp" {
            continue;
        }
        if let Some(parent) = rel.parent() {
            std::fs::create_dir_all(to.join(parent))?;
        }
        std::fs::copy(&f, to.join(rel))?;
    }
    Ok(())
}

/// The folder's files areia wrote, relative to it, for the manifest.
pub fn listing(dir: &Path) -> Vec<String> {
    areia_files(dir)
        .iter()
        .filter_map(|f| f.strip_prefix(dir).ok())
        .map(|r| r.to_string_lossy().into_owned())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        for n in [
            "diagnostics.csv",
            "particles_00000100.vtp",
            "contacts_00000100.vtp",
            "contacts.pvd",
            "fields_00000100.vti",
            "fields.pvd",
            "state_00000000.csv",
            "video.from-00002000.mp4",
            "checkpoint.ckp",
            "checkpoint.ckp.tmp",
        ] {
            assert!(is_areia_file(n), "{n}");
        }
        for n in [
            "notes.txt",
            "particles_.vtp",
            "contacts_x.vtp",
            "fields_00000100.vtp",
            "state_x.csv",
            "my.csv",
            "frames",
        ] {
            assert!(!is_areia_file(n), "{n}");
        }
        assert!(is_frame("frame_00000200.png") && !is_frame("frame_a.png"));
    }
}
