//! The benchmarks' binary as users run it. Also makes `cargo test` build it, so that the suite's
//! tests of `omniloc bench ...` (tests/map.rs) find it beside `omniloc`.

use std::path::Path;
use std::process::Command;

fn bench() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_omniloc-bench"));
    // The sample logs are the defaults' relative paths.
    cmd.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    cmd
}

#[test]
fn speed_only_times_each_stage_against_the_decode() {
    let out = bench()
        .args(["--speed-only", "--images", "4"])
        .output()
        .expect("run omniloc-bench");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for row in ["decode to pose: default map", "decode to pose: gist map"] {
        assert!(text.contains(row), "no {row:?} row:\n{text}");
    }
}

#[test]
fn a_wrong_flag_is_a_usage_error_and_a_missing_log_bad_input() {
    let out = bench()
        .arg("--no-such-flag")
        .output()
        .expect("run omniloc-bench");
    assert_eq!(out.status.code(), Some(2));
    let out = bench()
        .args(["--quality-only", "--train", "no-such.mcap"])
        .output()
        .expect("run omniloc-bench");
    assert_eq!(out.status.code(), Some(65));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such.mcap"), "{err}");
}
