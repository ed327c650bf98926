//! Command-line overrides of scenario fields (`areia run f.toml --set
//! time.dt=5e-6 --set particles[0].count=200`): each replaces the value's
//! text in the file where the key is written, so every other line keeps its
//! number in error messages; a key the file does not hold is added under
//! its table's header (or as a new table at the end).

use toml::de::{DeTable, DeValue};

/// One `PATH=VALUE` override: `PATH` is dotted keys with `[k]` indices for
/// arrays of tables (`particles[0].count`), `VALUE` any TOML value
/// (`5e-6`, `"hertz"`, `[0.0, -9.81]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// The keys and indices of the path.
    pub path: Vec<Segment>,
    /// The value as TOML text.
    pub value: String,
}

/// A step of an override's path.
#[derive(Clone, Debug, PartialEq)]
pub enum Segment {
    /// A key.
    Key(String),
    /// An index into an array (of tables).
    Index(usize),
}

impl std::str::FromStr for Override {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (path, value) = s
            .split_once('=')
            .ok_or_else(|| format!("--set {s}: needs PATH=VALUE, e.g. time.dt=5e-6"))?;
        let (path, value) = (path.trim(), value.trim());
        let mut segs = Vec::new();
        for part in path.split('.') {
            let (key, mut rest) = part.split_once('[').map_or((part, ""), |(k, r)| (k, r));
            if key.is_empty()
                || !key
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
            {
                return Err(format!("--set {s}: `{part}` is not a key"));
            }
            segs.push(Segment::Key(key.to_string()));
            while !rest.is_empty() {
                let (idx, after) = rest
                    .split_once(']')
                    .ok_or_else(|| format!("--set {s}: unclosed [ in `{part}`"))?;
                let k: usize = idx
                    .parse()
                    .map_err(|_| format!("--set {s}: `[{idx}]` is not an index"))?;
                segs.push(Segment::Index(k));
                rest = after.strip_prefix('[').unwrap_or(after);
                if !after.is_empty() && !after.starts_with('[') {
                    return Err(format!("--set {s}: unexpected `{after}` in `{part}`"));
                }
            }
        }
        if DeValue::parse(value).is_err() {
            return Err(format!(
                "--set {s}: `{value}` is not a TOML value (strings need quotes: key=\"text\")"
            ));
        }
        Ok(Override {
            path: segs,
            value: value.to_string(),
        })
    }
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (k, s) in self.path.iter().enumerate() {
            match s {
                Segment::Key(key) if k == 0 => write!(f, "{key}")?,
                Segment::Key(key) => write!(f, ".{key}")?,
                Segment::Index(i) => write!(f, "[{i}]")?,
            }
        }
        write!(f, "={}", self.value)
    }
}

/// Where an override's key lives in the text.
enum Found {
    /// The value's byte range.
    Value(std::ops::Range<usize>),
    /// The key is absent from the plain table named by these keys (which
    /// may be absent too).
    Missing(Vec<String>),
}

fn find(root: &DeTable, path: &[Segment]) -> Result<Found, String> {
    let mut table = root;
    let mut names: Vec<String> = Vec::new();
    let mut k = 0;
    while k < path.len() {
        let Segment::Key(key) = &path[k] else {
            return Err("an index must follow a key".into());
        };
        let last = k + 1 == path.len();
        let Some(v) = table.get(key.as_str()) else {
            if path[k + 1..].iter().any(|s| matches!(s, Segment::Index(_))) {
                return Err(format!("`{key}` is not in the file"));
            }
            let mut t = names;
            t.extend(path[k..path.len() - 1].iter().map(|s| match s {
                Segment::Key(k) => k.clone(),
                Segment::Index(_) => unreachable!(),
            }));
            return Ok(Found::Missing(t));
        };
        if last {
            return Ok(Found::Value(v.span()));
        }
        let mut v = v.get_ref();
        // indices into an array
        while let Some(Segment::Index(i)) = path.get(k + 1) {
            let DeValue::Array(a) = v else {
                return Err(format!("`{key}` is not an array"));
            };
            let item = a
                .get(*i)
                .ok_or_else(|| format!("`{key}` has {} entries, not {}", a.len(), i + 1))?;
            if k + 2 == path.len() {
                return Ok(Found::Value(item.span()));
            }
            v = item.get_ref();
            k += 1;
            names.clear(); // inside an array: no header to add keys under
            names.push(String::from("\0"));
        }
        let DeValue::Table(t) = v else {
            return Err(format!("`{key}` is not a table"));
        };
        table = t;
        names.push(key.clone());
        k += 1;
    }
    Err("empty path".into())
}

/// `text` with the overrides applied, in order.
pub fn apply(text: &str, overrides: &[Override]) -> Result<String, String> {
    let mut text = text.to_string();
    for o in overrides {
        let root = DeTable::parse(&text)
            .map_err(|e| format!("--set {o}: the scenario does not parse: {}", e.message()))?;
        let found = find(root.get_ref(), &o.path).map_err(|e| format!("--set {o}: {e}"))?;
        let Segment::Key(key) = o.path.last().expect("non-empty") else {
            unreachable!("find returned a value for an index")
        };
        text = match found {
            Found::Value(span) => {
                format!("{}{}{}", &text[..span.start], o.value, &text[span.end..])
            }
            Found::Missing(table) if table.first().is_some_and(|t| t == "\0") => {
                return Err(format!(
                    "--set {o}: `{key}` is not in that entry of the file; add it there"
                ));
            }
            Found::Missing(table) if table.is_empty() => {
                // a top-level key: before the first table header
                let at = text
                    .lines()
                    .scan(0, |pos, l| {
                        let start = *pos;
                        *pos += l.len() + 1;
                        Some((start, l))
                    })
                    .find(|(_, l)| l.trim_start().starts_with('['))
                    .map_or(text.len(), |(s, _)| s);
                format!("{}{key} = {}\n{}", &text[..at], o.value, &text[at..])
            }
            Found::Missing(table) => {
                let header = format!("[{}]", table.join("."));
                let mut pos = 0;
                let mut at = None;
                for l in text.split_inclusive('\n') {
                    pos += l.len();
                    let t = l.trim();
                    let t = t.split('#').next().unwrap_or("").trim();
                    if t == header {
                        at = Some(pos);
                        break;
                    }
                }
                match at {
                    Some(at) => {
                        let nl = if text[..at].ends_with('\n') { "" } else { "\n" };
                        format!("{}{nl}{key} = {}\n{}", &text[..at], o.value, &text[at..])
                    }
                    None => {
                        let nl = if text.ends_with('\n') || text.is_empty() {
                            ""
                        } else {
                            "\n"
                        };
                        format!("{text}{nl}{header}\n{key} = {}\n", o.value)
                    }
                }
            }
        };
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(text: &str, sets: &[&str]) -> Result<String, String> {
        let o: Vec<Override> = sets.iter().map(|s| s.parse()).collect::<Result<_, _>>()?;
        apply(text, &o)
    }

    const T: &str = "dimension = 2\n[time]\ndt = 1e-5 # s\nsteps = 10\n[[particles]]\ncount = 5\n[[particles]]\ncount = 7\n";

    #[test]
    fn replaces_in_place_and_keeps_lines() {
        let out = set(T, &["time.dt=5e-6", "particles[1].count=9"]).unwrap();
        assert_eq!(
            out,
            "dimension = 2\n[time]\ndt = 5e-6 # s\nsteps = 10\n[[particles]]\ncount = 5\n[[particles]]\ncount = 9\n"
        );
    }

    #[test]
    fn adds_missing_keys_and_tables() {
        let out = set(
            T,
            &["time.integrator=\"euler\"", "search.skin=0.001", "seed=3"],
        )
        .unwrap();
        assert!(out.contains("[time]\nintegrator = \"euler\"\ndt"), "{out}");
        assert!(out.ends_with("[search]\nskin = 0.001\n"), "{out}");
        assert!(out.starts_with("dimension = 2\nseed = 3\n[time]"), "{out}");
    }

    #[test]
    fn refuses_what_it_cannot_place() {
        assert!(set(T, &["time.dt"]).unwrap_err().contains("PATH=VALUE"));
        assert!(
            set(T, &["time.dt=fast"])
                .unwrap_err()
                .contains("not a TOML value")
        );
        assert!(
            set(T, &["particles[2].count=1"])
                .unwrap_err()
                .contains("has 2 entries")
        );
        assert!(
            set(T, &["particles[0].seed=1"])
                .unwrap_err()
                .contains("add it there")
        );
        assert!(
            set(T, &["time.dt.x=1"])
                .unwrap_err()
                .contains("not a table")
        );
        assert!(set(T, &["ti me=1"]).unwrap_err().contains("not a key"));
    }
}
