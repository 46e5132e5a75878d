//! Shared helpers: rendered COLD folders and the external checkers.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use omniloc::ingest::{ingest, IngestParams};
use omniloc::sim::{simulate, Condition, Lab, ProfileName, SimParams};

pub fn small_sim(frames: usize, condition: Condition, seed: u64, path_seed: u64) -> SimParams {
    SimParams {
        lab: Lab::Builtin,
        condition,
        profile: ProfileName::Cold,
        seed,
        path_seed,
        frames: Some(frames),
        width: 320,
        height: 240,
        jpeg_quality: 85,
        odometry_drift: 1.0,
        ring: None,
        force: true,
        camera: omniloc::cold::CameraModel::Omni,
        grey: false,
    }
}

/// Renders a small COLD folder into `dir/name`.
pub fn render(dir: &Path, name: &str, params: &SimParams) -> PathBuf {
    let out = dir.join(name);
    simulate(
        &params.clone().check().expect("checked params"),
        &out,
        &omniloc::progress::Silent,
    )
    .expect("simulate");
    out
}

/// Copies a folder and everything under it.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

/// The `omniloc simulate` command for the built-in lab, to `out`: one day's run (`seed`) along a tour
/// (`path_seed`) under `condition`, with `extra` flags.
pub fn simulate_cmd(
    out: &Path,
    condition: &str,
    seed: &str,
    path_seed: &str,
    frames: &str,
    extra: &[&str],
) {
    let mut args = vec![
        "simulate",
        "--lab",
        "builtin",
        "--condition",
        condition,
        "--seed",
        seed,
        "--path-seed",
        path_seed,
        "--frames",
        frames,
        "-o",
        s(out),
    ];
    args.extend_from_slice(extra);
    ok(&run_omniloc(args));
}

/// Renders and ingests; returns the log path.
pub fn rendered_log(dir: &Path, name: &str, params: &SimParams) -> PathBuf {
    let folder = render(dir, name, params);
    let log = dir.join(format!("{name}.mcap"));
    ingest(
        &[folder],
        &log,
        &IngestParams::default().check().unwrap(),
        &omniloc::progress::Silent,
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

/// `../shared/realcams/<set>` (real mirror images from public calibration sets), or `None` with a
/// message where it is absent.
pub fn shared_realcams(set: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realcams")
        .join(set);
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

/// Where a checker may live: the checkers' virtual environment (OMNILOC_TOOLS_VENV, as .ci/run sets
/// it up), then PATH.
fn candidates(name: &str) -> Vec<PathBuf> {
    let venv =
        std::env::var_os("OMNILOC_TOOLS_VENV").map(|v| PathBuf::from(v).join("bin").join(name));
    let path: Vec<PathBuf> = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).map(|d| d.join(name)).collect())
        .unwrap_or_default();
    venv.into_iter()
        .chain(path)
        .filter(|c| c.is_file())
        .collect()
}

/// What a checker probe found.
#[derive(Debug, PartialEq)]
pub enum Probe {
    Ready(PathBuf),
    /// Why no candidate can do the job, for the skip message.
    Absent(String),
}

/// The first interpreter among `interpreters` that imports every module in `modules`.
/// An interpreter that exists but lacks a module does not count: the check would fail, not skip.
pub fn probe_python(interpreters: &[PathBuf], modules: &[&str]) -> Probe {
    let import = format!("import {}", modules.join(", "));
    for python in interpreters {
        let ok = Command::new(python)
            .args(["-c", &import])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Probe::Ready(python.clone());
        }
    }
    Probe::Absent(format!(
        "no python that can `{import}` (tried {}; `pip install {}` or see .ci/run)",
        if interpreters.is_empty() {
            "none found".to_string()
        } else {
            interpreters
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        },
        modules.join(" ")
    ))
}

/// The first `rerun` CLI among `candidates` that reports `version`.
pub fn probe_rerun(candidates: &[PathBuf], version: &str) -> Probe {
    let mut seen = Vec::new();
    for rerun in candidates {
        match Command::new(rerun).arg("--version").output() {
            Ok(o) if o.status.success() => {
                let text = String::from_utf8_lossy(&o.stdout).to_string();
                if text.contains(version) {
                    return Probe::Ready(rerun.clone());
                }
                seen.push(format!("{}: {}", rerun.display(), text.trim()));
            }
            _ => seen.push(format!("{}: does not run", rerun.display())),
        }
    }
    Probe::Absent(format!(
        "no rerun CLI {version} ({}; `pip install rerun-sdk=={version}` or see .ci/run)",
        if seen.is_empty() {
            "none found".to_string()
        } else {
            seen.join("; ")
        }
    ))
}

/// The version of the rerun crate omniloc writes recordings with; its CLI must match.
pub const RERUN_VERSION: &str = "0.36.3";

fn require_or_skip(probe: Probe) -> Option<PathBuf> {
    match probe {
        Probe::Ready(p) => Some(p),
        Probe::Absent(why) => {
            if std::env::var("OMNILOC_REQUIRE_TOOLS").as_deref() == Ok("1") {
                panic!("required by OMNILOC_REQUIRE_TOOLS=1: {why}");
            }
            eprintln!("skipping external check: {why}");
            None
        }
    }
}

/// A python that imports `modules` (e.g. numpy, mcap), or None with a skip message.
/// With OMNILOC_REQUIRE_TOOLS=1 a missing checker fails the test instead of skipping it.
pub fn python_with(modules: &[&str]) -> Option<PathBuf> {
    let mut interpreters = candidates("python");
    interpreters.extend(candidates("python3"));
    require_or_skip(probe_python(&interpreters, modules))
}

/// The rerun CLI of the rerun crate's version, or None with a skip message.
pub fn rerun_cli() -> Option<PathBuf> {
    require_or_skip(probe_rerun(&candidates("rerun"), RERUN_VERSION))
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

/// A file of the embedded sample logs.
pub fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sample-logs")
        .join(name)
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The command's stdout, after asserting it succeeded.
pub fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Asserts the command failed cleanly with every one of `wants` in its error.
pub fn refused(o: &std::process::Output, wants: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted; stderr {err}");
    for w in wants {
        assert!(err.contains(w), "error lacks {w:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}
