//! The layout has no cycles: within every crate, the top-level modules (a file or a folder
//! under `src/`) and the modules inside each folder form a directed acyclic graph of `crate::`
//! and `super::` references (code only: comments and the trailing `#[cfg(test)]` module are
//! not read); and the hct crates depend on each other only as ARCHITECTURE.md allows.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The workspace's library crates with a `src/` tree: (folder, crate name).
const CRATES: &[(&str, &str)] = &[
    ("hct-geom", "hct-geom"),
    ("hct-core", "hct-core"),
    ("hct-plan", "hct-plan"),
    ("hct-gaze", "hct-gaze"),
    ("hct-sim", "hct-sim"),
    ("hct-control", "hct-control"),
    ("hct-cli", "hct-cli"),
    ("hct-onnx", "hct-onnx"),
    ("hct-ffi", "hct-ffi"),
    ("bench", "hct-bench"),
    ("examples/user", "hct-user"),
];

/// Which hct crates each may depend on (normal dependencies), as ARCHITECTURE.md states.
const ALLOWED: &[(&str, &[&str])] = &[
    ("hct-geom", &[]),
    ("hct-core", &["hct-geom"]),
    ("hct-plan", &["hct-geom"]),
    ("hct-gaze", &["hct-geom", "hct-core"]),
    ("hct-sim", &["hct-geom", "hct-core"]),
    ("hct-onnx", &["hct-core"]),
    ("hct-ffi", &["hct-geom", "hct-plan"]),
    ("hct-control", &["hct-geom", "hct-plan"]),
    (
        "hct-cli",
        &[
            "hct-geom",
            "hct-core",
            "hct-sim",
            "hct-gaze",
            "hct-plan",
            "hct-control",
        ],
    ),
    (
        "hct-bench",
        &[
            "hct-geom", "hct-core", "hct-plan", "hct-sim", "hct-gaze", "hct-ffi",
        ],
    ),
    // A user's crate: the public API of the pipeline, the simulator and the planners.
    ("hct-user", &["hct-core", "hct-sim", "hct-plan"]),
];

/// The code of a file: comments dropped, the trailing test module cut off.
fn code_of(text: &str) -> String {
    let body = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    let body = match body.find("#[cfg(test)]\npub(crate) mod tests") {
        Some(i) => &body[..i],
        None => body,
    };
    body.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The identifiers that follow each `prefix` in `code`.
fn names_after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().next_back();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let end = rest
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(rest.len());
        if end > 0 {
            out.push(&rest[..end]);
        }
    }
    out
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A cycle in `graph`, if there is one (depth-first search).
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_owned(), 1);
        stack.push(n.to_owned());
        for m in g.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap();
                    let mut c = stack[at..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(m, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_owned(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(n, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

/// The module graphs of one crate: the top level, and one per folder.
fn module_graphs(src: &Path) -> BTreeMap<String, BTreeMap<String, BTreeSet<String>>> {
    let mut files = Vec::new();
    rs_files(src, &mut files);
    let mut graphs: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for f in files {
        let rel: Vec<String> = f
            .strip_prefix(src)
            .unwrap()
            .iter()
            .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_owned())
            .collect();
        if rel.len() == 1 && (rel[0] == "lib" || rel[0] == "main") || rel[0] == "bin" {
            continue;
        }
        let top = rel[0].clone();
        let code = code_of(&fs::read_to_string(&f).unwrap());
        let g = graphs.entry(String::new()).or_default();
        g.entry(top.clone()).or_default();
        for m in names_after(&code, "crate::") {
            if m != top {
                g.entry(top.clone()).or_default().insert(m.to_owned());
            }
        }
        if rel.len() == 2 && rel[1] != "mod" {
            let sub = graphs.entry(top.clone()).or_default();
            sub.entry(rel[1].clone()).or_default();
            let mut targets: Vec<&str> = names_after(&code, "super::");
            let own = format!("crate::{top}::");
            targets.extend(names_after(&code, &own));
            for m in targets {
                if m != rel[1] && src.join(&top).join(format!("{m}.rs")).exists() {
                    sub.entry(rel[1].clone()).or_default().insert(m.to_owned());
                }
            }
        }
    }
    graphs
}

#[test]
fn no_module_cycles_in_any_crate() {
    let mut checked = 0;
    for (dir, name) in CRATES {
        let src = root().join(dir).join("src");
        for (level, graph) in module_graphs(&src) {
            checked += graph.len();
            if let Some(c) = find_cycle(&graph) {
                panic!(
                    "{name}: a cycle among the modules of {}: {}",
                    if level.is_empty() { "src/" } else { &level },
                    c.join(" -> ")
                );
            }
        }
    }
    assert!(
        checked > 40,
        "only {checked} modules read: is the tree where this test looks?"
    );
}

#[test]
fn cycle_finder_finds_a_planted_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (a, b) in [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")] {
        g.entry(a.into()).or_default().insert(b.into());
    }
    assert!(find_cycle(&g).is_some());
    g.get_mut("c").unwrap().remove("a");
    assert!(find_cycle(&g).is_none());
    let code = code_of("use crate::x::Y; // crate::z\nfn f() { super::w::g(); }\n#[cfg(test)]\nmod tests { use crate::q; }");
    assert_eq!(names_after(&code, "crate::"), ["x"]);
    assert_eq!(names_after(&code, "super::"), ["w"]);
}

#[test]
fn crates_depend_only_as_the_architecture_allows() {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    for (dir, name) in CRATES {
        let text = fs::read_to_string(root().join(dir).join("Cargo.toml")).unwrap();
        let manifest: toml::Table = text.parse().unwrap();
        let deps = manifest
            .get("dependencies")
            .and_then(|d| d.as_table())
            .cloned()
            .unwrap_or_default();
        for dep in deps.keys().filter(|d| d.starts_with("hct-")) {
            assert!(
                allowed[name].contains(&dep.as_str()),
                "{name} depends on {dep}, which ARCHITECTURE.md does not allow"
            );
        }
    }
}
