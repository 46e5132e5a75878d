//! The documentation names what is there: every file or folder docs/architecture.md names exists.

use std::path::{Path, PathBuf};

/// Folders at the repository's top: a name in backticks starting with one is a path.
const TOP: [&str; 10] = [
    "src/",
    "cmd/",
    "tests/",
    "scripts/",
    "fuzz/",
    "docs/",
    "python/",
    "schemas/",
    "sample-logs/",
    ".ci/",
];

fn backticked(line: &str) -> Vec<&str> {
    line.split('`').skip(1).step_by(2).collect()
}

fn looks_like_a_path(token: &str) -> bool {
    !token.is_empty()
        && token
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-/".contains(c))
}

/// The paths a Markdown text names that are not in `root`. A path is a backticked name under one
/// of the top folders, or, in a table row whose first cell names a file or folder, a backticked
/// file name (`x.rs`, `x.py`, `x.sh`) or folder (`x/`) relative to it: to the folder itself, or to
/// the file's folder.
fn missing_paths(markdown: &str, root: &Path) -> Vec<String> {
    let mut missing = Vec::new();
    for line in markdown.lines() {
        let row_base: Option<PathBuf> = line
            .strip_prefix('|')
            .and_then(|row| row.split('|').next())
            .and_then(|cell| backticked(cell).first().copied())
            .filter(|first| TOP.iter().any(|t| first.starts_with(t)))
            .map(|first| {
                if first.ends_with('/') {
                    PathBuf::from(first)
                } else {
                    Path::new(first)
                        .parent()
                        .unwrap_or(Path::new(""))
                        .to_path_buf()
                }
            });
        for token in backticked(line) {
            if !looks_like_a_path(token) {
                continue;
            }
            let path = if TOP.iter().any(|t| token.starts_with(t)) {
                PathBuf::from(token)
            } else if let Some(base) = &row_base {
                let named = token.ends_with('/')
                    || [".rs", ".py", ".sh"].iter().any(|e| token.ends_with(e));
                if !named {
                    continue;
                }
                base.join(token)
            } else {
                continue;
            };
            if !root.join(&path).exists() {
                missing.push(path.display().to_string());
            }
        }
    }
    missing
}

#[test]
fn architecture_names_only_files_that_exist() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("docs/architecture.md")).unwrap();
    let missing = missing_paths(&text, root);
    assert!(
        missing.is_empty(),
        "docs/architecture.md names files that do not exist: {missing:?}"
    );
    // It reads the module table: far more than a handful of paths are checked.
    let checked = text
        .lines()
        .flat_map(backticked)
        .filter(|t| TOP.iter().any(|top| t.starts_with(top)))
        .count();
    assert!(checked > 30, "{checked} paths");
}

#[test]
fn the_path_check_finds_a_file_that_is_not_there() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = "| `src/core/image/` | `decode.rs`, `nowhere.rs` |\n\
                | `src/method/localize.rs` | `search/graph.rs`, `search/lost.rs` |\n\
                See `src/map.rs` and `cmd/main.rs`.\n";
    assert_eq!(
        missing_paths(text, root),
        [
            "src/core/image/nowhere.rs",
            "src/method/search/lost.rs",
            "src/map.rs"
        ]
    );
}
