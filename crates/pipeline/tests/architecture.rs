//! The workspace's structure, checked: no module imports a module that imports it back (at
//! any level: siblings under one parent, across the whole workspace; paths in every form,
//! `crate::`, `self::` and `super::`), and no library crate
//! prints (only the binary, `crates/cli`, talks to the terminal).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a source file relative to its crate's `src` (`closed_form/tsai.rs` is
/// `[closed_form, tsai]`; `lib.rs`, `main.rs` are the root).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The code of a file without comments and without its `#[cfg(test)]` tail.
fn code(text: &str) -> String {
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Module paths named in `code` of the module `from`, in every form: `crate::a::b`,
/// `self::a`, `super::a` and `super::super::a` resolved against `from`, and the items of
/// `prefix::{a, b::c}` braces (identifiers only; a trailing item name is resolved away by the
/// caller).
fn module_paths(code: &str, from: &[String]) -> Vec<Vec<String>> {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let segments = |s: &str| -> Vec<String> {
        s.split("::")
            .map(str::trim)
            .filter(|x| !x.is_empty() && x.chars().all(ident))
            .map(str::to_string)
            .collect()
    };
    let mut out = Vec::new();
    for prefix in ["crate::", "self::", "super::"] {
        let mut rest = code;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().last();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| ident(c) || c == ':') {
                continue; // `lidarcal_crate::`, or the second `super::` of a chain
            }
            let mut base: Vec<String> = match prefix {
                "crate::" => Vec::new(),
                "self::" => from.to_vec(),
                _ => from[..from.len().saturating_sub(1)].to_vec(),
            };
            let mut tail = rest;
            while let Some(t) = tail.strip_prefix("super::") {
                base.pop();
                tail = t;
            }
            let end = tail
                .find(|c: char| !(ident(c) || c == ':'))
                .unwrap_or(tail.len());
            let path = [base.clone(), segments(&tail[..end])].concat();
            out.push(path.clone());
            // `use crate::a::{x::y, b}`: the braces hold more paths under `a`.
            if tail[end..].starts_with('{') {
                let close = tail[end..].find('}').map_or(tail.len(), |k| end + k);
                for item in tail[end + 1..close].split(',') {
                    out.push([path.clone(), segments(item)].concat());
                }
            }
        }
    }
    out
}

/// Finds a cycle in a directed graph, if any.
fn cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in edges.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap();
                    let mut c = stack[at..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(m, edges, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in edges.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(n, edges, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn no_module_imports_a_module_that_imports_it_back() {
    let crates = workspace().join("crates");
    let mut found = Vec::new();
    for krate in std::fs::read_dir(&crates).unwrap().flatten() {
        let src = krate.path().join("src");
        let mut files = Vec::new();
        sources(&src, &mut files);
        let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(&src, f)).collect();
        // Edges between siblings: `a::b` naming `a::c::x` is an edge b -> c under `a`.
        let mut graphs: BTreeMap<Vec<String>, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
        for f in &files {
            let from = module_of(&src, f);
            let text = std::fs::read_to_string(f).unwrap();
            for path in module_paths(&code(&text), &from) {
                // The longest prefix of `path` that is a module of the crate.
                let to: Vec<String> = (0..=path.len())
                    .rev()
                    .map(|n| path[..n].to_vec())
                    .find(|p| modules.contains(p))
                    .unwrap_or_default();
                let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
                if common == from.len() || common == to.len() {
                    continue; // a module and its own ancestors or descendants are one unit
                }
                graphs
                    .entry(from[..common].to_vec())
                    .or_default()
                    .entry(from[common].clone())
                    .or_default()
                    .insert(to[common].clone());
            }
        }
        for (parent, edges) in &graphs {
            if let Some(c) = cycle(edges) {
                found.push(format!(
                    "{} {}: {}",
                    krate.file_name().to_string_lossy(),
                    if parent.is_empty() {
                        "(crate root)".to_string()
                    } else {
                        parent.join("::")
                    },
                    c.join(" -> ")
                ));
            }
        }
    }
    assert!(found.is_empty(), "import cycles:\n{}", found.join("\n"));
}

#[test]
fn no_library_crate_prints() {
    let crates = workspace().join("crates");
    let mut found = Vec::new();
    for krate in std::fs::read_dir(&crates).unwrap().flatten() {
        // The binary prints by design; so does the tests' data helper (its skip line).
        if krate.file_name() == "cli" || krate.file_name() == "testdata" {
            continue;
        }
        let mut files = Vec::new();
        sources(&krate.path().join("src"), &mut files);
        for f in files {
            let text = code(&std::fs::read_to_string(&f).unwrap());
            for (n, line) in text.lines().enumerate() {
                if ["println!", "eprintln!", "print!(", "eprint!(", "dbg!("]
                    .iter()
                    .any(|m| line.contains(m))
                {
                    found.push(format!("{}:{}: {}", f.display(), n + 1, line.trim()));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "library code that prints:\n{}",
        found.join("\n")
    );
}

/// Every path form resolves to the module it names (a cycle through `super::` once went
/// unseen).
#[test]
fn paths_in_every_form_are_resolved() {
    let from: Vec<String> = ["calibrate", "clock_jump"].map(String::from).to_vec();
    let code = "use super::clock_joint;\nuse super::clock_rate::{window_scatter, RATE_Z};\n\
                let x = super::super::time::Anchor;\nuse self::inner::f;\nuse crate::error::E;";
    let found = module_paths(code, &from);
    let has = |p: &[&str]| {
        found
            .iter()
            .any(|f| f == &p.iter().map(|s| s.to_string()).collect::<Vec<_>>())
    };
    assert!(has(&["calibrate", "clock_joint"]), "{found:?}");
    assert!(
        has(&["calibrate", "clock_rate", "window_scatter"]),
        "{found:?}"
    );
    assert!(has(&["time", "Anchor"]), "{found:?}");
    assert!(has(&["calibrate", "clock_jump", "inner", "f"]), "{found:?}");
    assert!(has(&["error", "E"]), "{found:?}");
}

/// The line count of every function in `code` (comments and the test tail removed), with its
/// name and first line: from its `fn` line to the brace that closes its body.
fn function_lengths(code: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    for (start, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
        let t = t.strip_prefix("pub ").unwrap_or(t);
        let t = t.strip_prefix("const ").unwrap_or(t);
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let (mut depth, mut opened) = (0i64, false);
        for (k, l) in lines[start..].iter().enumerate() {
            // Braces inside string and char literals are not the body's.
            let mut in_str = false;
            let mut prev = ' ';
            for c in l.chars() {
                match c {
                    '"' if prev != '\\' => in_str = !in_str,
                    '{' if !in_str => {
                        depth += 1;
                        opened = true;
                    }
                    '}' if !in_str => depth -= 1,
                    _ => {}
                }
                prev = if prev == '\\' && c == '\\' { ' ' } else { c };
            }
            if opened && depth <= 0 {
                out.push((name.clone(), start + 1, k + 1));
                break;
            }
            if !opened && l.trim_end().ends_with(';') {
                break; // a declaration without a body
            }
        }
    }
    out
}

/// The pipeline's functions read as their algorithm: none is over 100 lines.
#[test]
fn no_pipeline_function_is_over_100_lines() {
    const LIMIT: usize = 100;
    let src = workspace().join("crates/pipeline/src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut long = Vec::new();
    for f in files {
        let text = code(&std::fs::read_to_string(&f).unwrap());
        for (name, line, n) in function_lengths(&text) {
            if n > LIMIT {
                long.push(format!("{}:{line}: {name} ({n} lines)", f.display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over {LIMIT} lines:\n{}",
        long.join("\n")
    );
    // The counter itself: a body's braces, not those of its strings.
    let sample = "fn a() {\n    let s = \"{\";\n    if x {\n    }\n}\nfn b();\n";
    assert_eq!(
        function_lengths(sample),
        vec![("a".to_string(), 1, 5)],
        "the line counter"
    );
}

/// ARCHITECTURE.md's floors are the crates' true dependencies: each crate depends only on
/// crates of lower floors, and every crate is on one.
#[test]
fn the_floors_of_architecture_md_are_true() {
    let text = std::fs::read_to_string(workspace().join("ARCHITECTURE.md")).unwrap();
    let section = text
        .split("## Floors")
        .nth(1)
        .expect("ARCHITECTURE.md has a `## Floors` section");
    let mut floor_of: BTreeMap<String, usize> = BTreeMap::new();
    for row in section.lines().take_while(|l| !l.starts_with("## ")) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let Some(floor) = cells.get(1).and_then(|c| c.parse::<usize>().ok()) else {
            continue;
        };
        // `name`, or `name` (why it sits there).
        for c in cells[2].split(',') {
            let c = c.split('(').next().unwrap_or("");
            floor_of.insert(c.trim().trim_matches('`').to_string(), floor);
        }
    }
    let mut wrong = Vec::new();
    for krate in std::fs::read_dir(workspace().join("crates"))
        .unwrap()
        .flatten()
    {
        let name = krate.file_name().to_string_lossy().to_string();
        let Some(&floor) = floor_of.get(&name) else {
            wrong.push(format!("{name} is on no floor"));
            continue;
        };
        let toml = std::fs::read_to_string(krate.path().join("Cargo.toml")).unwrap();
        let deps = toml
            .split("[dependencies]")
            .nth(1)
            .map(|s| s.split("\n[").next().unwrap_or(""))
            .unwrap_or("");
        for dep in deps
            .lines()
            .filter_map(|l| l.trim().strip_prefix("lidarcal-"))
        {
            let dep: String = dep
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            match floor_of.get(&dep) {
                Some(&f) if f < floor => {}
                Some(&f) => wrong.push(format!(
                    "{name} (floor {floor}) depends on {dep} (floor {f})"
                )),
                None => wrong.push(format!("{name} depends on {dep}, which is on no floor")),
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "ARCHITECTURE.md's floors:\n{}",
        wrong.join("\n")
    );
}
