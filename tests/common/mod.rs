//! Shared helpers: rendered COLD folders and the external checkers.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use indicatif::ProgressBar;
use omniloc::ingest::{ingest, IngestParams};
use omniloc::sim::{simulate, Condition, Lab, SimParams};

pub fn small_sim(frames: usize, condition: Condition, seed: u64, path_seed: u64) -> SimParams {
    SimParams {
        lab: Lab::Builtin,
        condition,
        seed,
        path_seed,
        frames: Some(frames),
        width: 320,
        height: 240,
        jpeg_quality: 85,
        force: true,
    }
}

/// Renders a small COLD folder into `dir/name`.
pub fn render(dir: &Path, name: &str, params: &SimParams) -> PathBuf {
    let out = dir.join(name);
    simulate(params, &out, &ProgressBar::hidden()).expect("simulate");
    out
}

/// Renders and ingests; returns the log path.
pub fn rendered_log(dir: &Path, name: &str, params: &SimParams) -> PathBuf {
    let folder = render(dir, name, params);
    let log = dir.join(format!("{name}.mcap"));
    ingest(
        &[folder],
        &log,
        &IngestParams::default(),
        &ProgressBar::hidden(),
    )
    .expect("ingest");
    log
}

pub fn shared_cold() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/cold");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared/cold is absent");
        None
    }
}

/// A command from the checkers' virtual environment (OMNILOC_TOOLS_VENV, as .ci/run sets up) or
/// PATH. With OMNILOC_REQUIRE_TOOLS=1 a missing checker fails the test instead of skipping it.
pub fn tool(name: &str) -> Option<PathBuf> {
    let candidates = std::env::var_os("OMNILOC_TOOLS_VENV")
        .map(|v| vec![PathBuf::from(v).join("bin").join(name)])
        .unwrap_or_default()
        .into_iter()
        .chain(std::env::var_os("PATH").into_iter().flat_map(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join(name))
                .collect::<Vec<_>>()
        }));
    for c in candidates {
        if c.is_file() {
            return Some(c);
        }
    }
    if std::env::var("OMNILOC_REQUIRE_TOOLS").as_deref() == Ok("1") {
        panic!("{name} is required (OMNILOC_REQUIRE_TOOLS=1) but not found");
    }
    eprintln!("skipping external check: {name} not found (see .ci/run)");
    None
}

pub fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("run checker");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?} failed:\n{text}");
    text
}

pub fn omniloc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_omniloc"))
}

/// Runs the `omniloc` binary to completion.
pub fn run_omniloc<S: AsRef<std::ffi::OsStr>>(
    args: impl IntoIterator<Item = S>,
) -> std::process::Output {
    omniloc().args(args).output().expect("run omniloc")
}
