//! The bad-scenario corpus: every file in `tests/scenarios/bad/` must be
//! refused with one clear message naming the file, the line and the field.
//! Each file states what it expects in its first three lines:
//! `# expect-line: N`, `# expect-field: NAME`, `# expect: SUBSTRING`, and
//! optionally `# expect-not: SUBSTRING` (a text the message must not hold).

use std::path::Path;

use areia::scenario::load_file;

#[test]
fn every_bad_scenario_gives_its_message() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/bad");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 20, "the corpus has {} files", files.len());
    let mut failures = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let get = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("# {key}: ")))
                .unwrap_or_else(|| panic!("{}: no `# {key}:` line", f.display()))
                .to_string()
        };
        let (line, field, msg) = (
            get("expect-line").parse::<usize>().unwrap(),
            get("expect-field"),
            get("expect"),
        );
        let not = text
            .lines()
            .find_map(|l| l.strip_prefix("# expect-not: "))
            .map(str::to_string);
        let err = match load_file(f) {
            Ok(_) => {
                failures.push(format!("{}: accepted", f.display()));
                continue;
            }
            Err(e) => e,
        };
        let shown = err.to_string();
        println!("{shown}");
        // a message echoes the file's text, bounded (long_bad_string.toml
        // holds a 100 kB value)
        let ok = shown.chars().count() <= 1000
            && err.line == line
            && err.field == field
            && err.message.contains(&msg)
            && not
                .as_ref()
                .is_none_or(|n| !err.message.contains(n.as_str()))
            && shown.starts_with(&format!("{}:{line}:", f.display()));
        if !ok {
            failures.push(format!("{}: expected line {line}, field `{field}`, message containing {msg:?} (and not {not:?}); got: {shown}", f.display()));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}
