//! The house's layers, checked from the source: the crates depend on each other one way only
//! (core <- twin, core <- method <- rerun <- the binary), the heavy dependencies stay in the
//! crates that use them, and inside each crate (and the binary's `cmd/`) the modules' `crate::`
//! references form no circle. The compiler already refuses a circle between crates; this test
//! keeps the arrows inside a crate from coming back and the crate order from changing unseen.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The workspace's crates, bottom first, with the omniloc crates each may depend on.
const CRATES: &[(&str, &str, &[&str])] = &[
    ("omniloc-core", "src/core", &[]),
    ("omniloc-twin", "src/twin", &["omniloc-core"]),
    ("omniloc-method", "src/method", &["omniloc-core"]),
    (
        "omniloc-rerun",
        "src/rerun",
        &["omniloc-core", "omniloc-method"],
    ),
    (
        "omniloc-python",
        "python",
        &["omniloc-core", "omniloc-method"],
    ),
];

/// Dependencies that must not be needed to build a crate that does not use them.
const HEAVY: &[(&str, &[&str])] = &[
    ("rerun", &["omniloc-rerun"]),
    ("tract-onnx", &["omniloc-method"]),
    ("candle-core", &["omniloc-method"]),
    ("candle-nn", &["omniloc-method"]),
    ("pyo3", &["omniloc-python"]),
];

/// The names in a manifest's `[dependencies]` table.
fn dependencies(manifest: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(manifest).expect("read a workspace manifest");
    let mut names = BTreeSet::new();
    let mut in_deps = false;
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if in_deps && !line.starts_with('#') {
            if let Some((name, _)) = line.split_once('=') {
                names.insert(name.trim().to_string());
            }
        }
    }
    names
}

#[test]
fn crates_depend_downward_only() {
    for (name, dir, allowed) in CRATES {
        let deps = dependencies(&Path::new(ROOT).join(dir).join("Cargo.toml"));
        let ours: BTreeSet<&str> = deps
            .iter()
            .map(String::as_str)
            .filter(|d| d.starts_with("omniloc"))
            .collect();
        let allowed: BTreeSet<&str> = allowed.iter().copied().collect();
        assert_eq!(
            ours, allowed,
            "{name} ({dir}/Cargo.toml) depends on other omniloc crates than its layer allows"
        );
        for (heavy, users) in HEAVY {
            if deps.contains(*heavy) {
                assert!(
                    users.contains(name),
                    "{name} depends on {heavy}, which only {users:?} may link"
                );
            }
        }
    }
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("read a source folder") {
            let path = entry.expect("a folder entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The top-level module a file belongs to: `a.rs` and `a/...` are module `a`.
fn module_of(root: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(root).expect("a file under its crate");
    let first = rel
        .components()
        .next()
        .expect("a path")
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// The first path segments after each `crate::` (and inside `crate::{...}`) in `text`, code only.
fn crate_references(text: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(at) = rest.find("crate::") {
            rest = &rest[at + "crate::".len()..];
            if let Some(inner) = rest.strip_prefix('{') {
                let group = inner.split('}').next().unwrap_or("");
                for item in group.split(',') {
                    let head: String = item
                        .trim()
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    if !head.is_empty() {
                        found.insert(head);
                    }
                }
            } else {
                let head: String = rest
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !head.is_empty() {
                    found.insert(head);
                }
            }
        }
    }
    found
}

/// The module graph of the sources under `root`: an edge a -> b where a file of module a names
/// `crate::b`, b being one of the crate's own modules (not a name the crate root re-exports
/// from a crate below).
fn module_graph(root: &Path, crate_root_files: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let files = sources(root);
    let modules: BTreeSet<String> = files
        .iter()
        .map(|f| module_of(root, f))
        .filter(|m| !crate_root_files.contains(&m.as_str()))
        .collect();
    let mut graph: BTreeMap<String, BTreeSet<String>> = modules
        .iter()
        .map(|m| (m.clone(), BTreeSet::new()))
        .collect();
    for file in &files {
        let from = module_of(root, file);
        if crate_root_files.contains(&from.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(file).expect("read a source file");
        for to in crate_references(&text) {
            if to != from && modules.contains(&to) {
                graph.get_mut(&from).expect("a module").insert(to);
            }
        }
    }
    graph
}

/// A circle in `graph`, as the modules along it, if there is one.
fn find_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        marks: &mut BTreeMap<String, Mark>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        marks.insert(node.to_string(), Mark::Open);
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            match marks.get(next).copied().unwrap_or(Mark::New) {
                Mark::Open => {
                    let start = path
                        .iter()
                        .position(|p| p == next)
                        .expect("an open node is on the path");
                    let mut circle = path[start..].to_vec();
                    circle.push(next.clone());
                    return Some(circle);
                }
                Mark::New => {
                    if let Some(c) = visit(next, graph, marks, path) {
                        return Some(c);
                    }
                }
                Mark::Done => {}
            }
        }
        path.pop();
        marks.insert(node.to_string(), Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    for node in graph.keys() {
        if marks.get(node).copied().unwrap_or(Mark::New) == Mark::New {
            if let Some(c) = visit(node, graph, &mut marks, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn the_circle_finder_finds_a_circle() {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    graph.insert("localize".into(), ["track".to_string()].into());
    graph.insert(
        "track".into(),
        ["query".to_string(), "localize".to_string()].into(),
    );
    graph.insert("query".into(), BTreeSet::new());
    let circle = find_circle(&graph).expect("localize <-> track is a circle");
    assert_eq!(circle, ["localize", "track", "localize"]);
    graph.get_mut("track").expect("track").remove("localize");
    assert_eq!(find_circle(&graph), None);
    assert_eq!(
        crate_references(
            "use crate::{log, image::Ring};\nlet x = crate::map::Map::load(p); // crate::track"
        ),
        ["image", "log", "map"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    );
}

#[test]
fn no_module_circle_inside_a_crate() {
    for (name, dir) in [
        ("omniloc-core", "src/core"),
        ("omniloc-twin", "src/twin"),
        ("omniloc-method", "src/method"),
        ("omniloc-rerun", "src/rerun"),
        ("the omniloc binary", "cmd"),
    ] {
        let graph = module_graph(&Path::new(ROOT).join(dir), &["lib", "main"]);
        // The twin (sim) and the rerun layer (viz) hold one module each.
        assert!(!graph.is_empty(), "{name}: no modules found under {dir}");
        if let Some(circle) = find_circle(&graph) {
            panic!(
                "{name}: the modules under {dir} form a circle: {}",
                circle.join(" -> ")
            );
        }
    }
}

#[test]
fn the_binary_uses_the_library_only_through_its_facade() {
    // cmd/ is wiring: it names `omniloc::...` (the facade), never a workspace crate directly, so
    // the crate cut can change without touching the binary.
    for file in sources(&Path::new(ROOT).join("cmd")) {
        let text = std::fs::read_to_string(&file).expect("read a source file");
        for crate_name in [
            "omniloc_core",
            "omniloc_twin",
            "omniloc_method",
            "omniloc_rerun",
        ] {
            let path = format!("{crate_name}::");
            assert!(
                !text.contains(&path),
                "{} names {crate_name}; use the omniloc facade",
                file.display()
            );
        }
    }
}

/// The fields of `struct NAME { ... }` in `text` that are public (`pub` or `pub(...)`), or None
/// where the struct is not there.
fn public_fields(text: &str, name: &str) -> Option<Vec<String>> {
    let start = text.find(&format!("pub struct {name} {{"))?;
    let body = &text[start..];
    let end = body.find("\n}")?;
    Some(
        body[..end]
            .lines()
            .skip(1)
            .map(str::trim)
            .filter(|l| l.starts_with("pub ") || l.starts_with("pub("))
            .map(str::to_string)
            .collect(),
    )
}

#[test]
fn the_map_is_read_through_its_methods() {
    let text = std::fs::read_to_string(Path::new(ROOT).join("src/method/map/mod.rs"))
        .expect("read the map module");
    let fields = public_fields(&text, "Map").expect("the map module defines `pub struct Map`");
    assert!(fields.is_empty(), "public fields on Map: {fields:?}");
    // The check itself sees a public field.
    let open = "pub struct Map {\n    pub model: Model,\n    searchers: Searchers,\n}\n";
    assert_eq!(
        public_fields(open, "Map"),
        Some(vec!["pub model: Model,".into()])
    );
}

/// Whether Rust source `text` names crate `lib`: a path through it (`lib::`, not `other::lib::`),
/// or the crate as a string (`#[serde(with = "serde_bytes")]`).
fn names_crate(text: &str, lib: &str) -> bool {
    let path = format!("{lib}::");
    let as_path = text.match_indices(&path).any(|(at, _)| {
        let before = text[..at].chars().next_back();
        !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':')
    });
    as_path || text.contains(&format!("\"{lib}\""))
}

/// Each `[dependencies]` entry of each crate is named by that crate's sources: a dependency
/// nothing names only costs build time (the root package once listed 23).
#[test]
fn every_crate_names_each_dependency_it_declares() {
    let root = Path::new(ROOT);
    let mut crates: Vec<(&str, Vec<PathBuf>)> = vec![(
        ".",
        [sources(&root.join("cmd")), vec![root.join("src/lib.rs")]].concat(),
    )];
    for dir in [
        "src/core",
        "src/twin",
        "src/method",
        "src/rerun",
        "src/cli",
        "bench",
        "python",
    ] {
        crates.push((dir, sources(&root.join(dir))));
    }
    // A package's name where its library's differs from it with dashes made underscores.
    let lib_name = |dep: &str| match dep {
        "md-5" => "md5".to_string(),
        other => other.replace('-', "_"),
    };
    for (dir, files) in crates {
        assert!(!files.is_empty(), "{dir}: no sources found");
        let text: String = files
            .iter()
            .map(|f| std::fs::read_to_string(f).expect("read a source file"))
            .collect();
        for dep in dependencies(&root.join(dir).join("Cargo.toml")) {
            assert!(
                names_crate(&text, &lib_name(&dep)),
                "{dir}/Cargo.toml declares {dep}, which none of its sources names"
            );
        }
    }
    assert!(names_crate("use rayon::prelude::*;", "rayon"));
    assert!(!names_crate("omniloc::image::decode(x)", "image"));
}

/// The functions of Rust source `text` longer than `most` lines (signature to closing brace,
/// rustfmt's layout: the body ends at the first line that is the signature's indent and `}`).
fn long_functions(text: &str, most: usize) -> Vec<(String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let body = line.trim_start();
        let indent = line.len() - body.len();
        let signature = ["fn ", "pub fn ", "pub(crate) fn ", "pub(super) fn "]
            .iter()
            .find_map(|p| body.strip_prefix(p));
        let Some(rest) = signature else { continue };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let close = format!("{}}}", " ".repeat(indent));
        let end = lines[i..].iter().position(|l| {
            l.trim_end() == close || l.trim_end().ends_with(';') && l.contains(&name)
        });
        if let Some(end) = end {
            if end + 1 > most {
                out.push((name, end + 1));
            }
        }
    }
    out
}

/// The binaries' functions stay short enough to read whole: arguments in, library calls, output.
#[test]
fn no_function_in_the_binaries_runs_over_100_lines() {
    let root = Path::new(ROOT);
    let mut long = Vec::new();
    for file in [sources(&root.join("cmd")), sources(&root.join("bench"))].concat() {
        let text = std::fs::read_to_string(&file).expect("read a source file");
        for (name, lines) in long_functions(&text, 100) {
            long.push(format!("{} {name}: {lines} lines", file.display()));
        }
    }
    assert!(long.is_empty(), "functions over 100 lines: {long:#?}");
    let body = "    let x = 1;\n".repeat(100);
    let text = format!("fn short() {{\n}}\n\npub fn long() {{\n{body}}}\n");
    assert_eq!(long_functions(&text, 100), vec![("long".to_string(), 102)]);
}
