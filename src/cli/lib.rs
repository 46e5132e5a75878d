//! What omniloc's two binaries share (`omniloc`, the product, and `omniloc-bench`, its
//! benchmarks): progress bars, errors written with the command line's flags, the descriptor
//! flags, and [`main`]'s process set-up and exit status.

pub mod descriptor;
pub mod flags;
pub mod progress;

use std::path::PathBuf;
use std::process::ExitCode;

use omniloc_core::batch::Failure;

/// Runs a command-line tool's work: sets up the process, then `run`; prints an error as one
/// line with the command line's flags and exits with what a scheduler should do with it
/// ([`Failure::exit_code`]): `failure_of` names the failure of errors that know it better than
/// their causes do (a batch's), else the causes say.
pub fn main(
    run: impl FnOnce() -> anyhow::Result<()>,
    failure_of: impl Fn(&anyhow::Error) -> Option<Failure>,
) -> ExitCode {
    set_up_process();
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", flags::with_flags(&flags::error_chain(&e)));
            // What a scheduler should do: 65 the input is bad (do not retry), 75 retry.
            let failure = failure_of(&e).unwrap_or_else(|| Failure::of(e.as_ref()));
            ExitCode::from(failure.exit_code())
        }
    }
}

/// The program `name` beside the running one (as cargo builds and installs omniloc's two
/// binaries), where it is there.
pub fn beside_this_binary(name: &str) -> Option<PathBuf> {
    let file = format!("{name}{}", std::env::consts::EXE_SUFFIX);
    std::env::current_exe()
        .ok()
        .map(|me| me.with_file_name(file))
        .filter(|beside| beside.is_file())
}

fn set_up_process() {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`| head`) would panic; a command-line
    // tool should end quietly instead, as the shell's own tools do.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Every image's decoded frame and panorama are a few hundred KB: above glibc's threshold for
    // serving an allocation from its own mapping, so each was mapped, faulted in page by page,
    // zeroed and unmapped again per image (measured: a tenth of describing). Kept in the heap
    // instead, freed memory is reused.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: allocator settings changed before any thread starts or allocates in parallel.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
}
