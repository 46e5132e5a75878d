//! The checker probes: a checker counts only when it can do the job, so a machine with a bare
//! python or another rerun skips the external checks instead of failing them.

use std::path::PathBuf;
use std::process::Command;

use crate::common::{probe_python, probe_rerun, Probe, RERUN_VERSION};

#[test]
fn a_python_without_the_module_is_absent() {
    let dir = tempfile::tempdir().unwrap();
    // A virtual environment without site packages imports only the standard library.
    let made = Command::new("python3")
        .args(["-m", "venv", "--without-pip"])
        .arg(dir.path().join("bare"))
        .status()
        .is_ok_and(|s| s.success());
    if !made {
        eprintln!("skipping: python3 -m venv is not available here");
        return;
    }
    let bare = dir.path().join("bare/bin/python");
    match probe_python(std::slice::from_ref(&bare), &["numpy"]) {
        Probe::Absent(why) => assert!(
            why.contains("numpy") && why.contains("pip install"),
            "{why}"
        ),
        Probe::Ready(p) => panic!("{} has no numpy but was taken as ready", p.display()),
    }
    // The same interpreter is ready for what it has.
    assert_eq!(
        probe_python(std::slice::from_ref(&bare), &["json"]),
        Probe::Ready(bare)
    );
}

#[test]
fn no_interpreter_and_a_missing_file_are_absent() {
    assert!(matches!(probe_python(&[], &["numpy"]), Probe::Absent(_)));
    let missing = PathBuf::from("/nonexistent/python");
    assert!(matches!(
        probe_python(&[missing], &["json"]),
        Probe::Absent(_)
    ));
}

#[test]
fn a_rerun_of_another_version_is_absent() {
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("rerun");
    std::fs::write(&fake, "#!/bin/sh\necho 'rerun-cli 0.1.0'\n").unwrap();
    Command::new("chmod").arg("+x").arg(&fake).status().unwrap();
    match probe_rerun(std::slice::from_ref(&fake), RERUN_VERSION) {
        Probe::Absent(why) => assert!(
            why.contains("0.1.0") && why.contains(RERUN_VERSION),
            "{why}"
        ),
        Probe::Ready(_) => panic!("a rerun 0.1.0 was taken for {RERUN_VERSION}"),
    }
    std::fs::write(
        &fake,
        format!("#!/bin/sh\necho 'rerun-cli {RERUN_VERSION} [rustc]'\n"),
    )
    .unwrap();
    assert_eq!(
        probe_rerun(std::slice::from_ref(&fake), RERUN_VERSION),
        Probe::Ready(fake)
    );
}
