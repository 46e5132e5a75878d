//! `omniloc bench ...` runs `omniloc-bench ...`: the benchmarks are their own binary (bench/),
//! built beside this one, so the product carries none of them.

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result};

/// Everything after `bench`, passed on as it is (`--help` too).
#[derive(clap::Args)]
#[command(disable_help_flag = true)]
pub struct Args {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, num_args = 0..)]
    pub args: Vec<OsString>,
}

/// The benchmarks' binary: beside this one (as cargo builds them), else on PATH.
fn bench_binary() -> PathBuf {
    omniloc_cli::beside_this_binary("omniloc-bench")
        .unwrap_or_else(|| PathBuf::from("omniloc-bench"))
}

/// Runs `omniloc-bench args`, and exits as it exits (its errors are its own to print).
pub fn bench(args: &[OsString]) -> Result<()> {
    let program = bench_binary();
    let status = Command::new(&program).args(args).status().with_context(|| {
        format!(
            "running {}: the benchmarks are their own binary, omniloc-bench, found neither beside this omniloc nor on PATH (build it: cargo build --release -p omniloc-bench)",
            program.display()
        )
    })?;
    if status.success() {
        return Ok(());
    }
    #[cfg(unix)]
    if let Some(signal) = std::os::unix::process::ExitStatusExt::signal(&status) {
        std::process::exit(128 + signal);
    }
    std::process::exit(status.code().unwrap_or(1));
}
