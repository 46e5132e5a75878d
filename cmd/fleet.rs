//! `omniloc fleet`: batch localization and the experiment grid on Ray. The driver is the Python
//! package's `omniloc.fleet` (Ray's API is Python's); this command runs it with this binary as
//! the unit of work its tasks run, so `omniloc fleet localize ...` and
//! `omniloc.fleet.localize(...)` are one thing.

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};

#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  omniloc fleet localize map.omap tours/*.mcap --out-dir estimates/\n  omniloc fleet localize map.omap --manifest week.txt --out-dir estimates/ --address ray://head:10001\n  omniloc fleet eval --train train.mcap --test night.mcap -o results/ --rough lda,svm\n\nlocalize: one Ray task per recording (--shards N: N tasks), each `omniloc localize MAP INPUT --out-dir DIR --skip-existing`; the map shipped once per node; exit 75 and lost workers or nodes retried (--max-retries), exit 65 not: the input is listed as failed. Prints the merged report; --json writes it whole. eval: one task per descriptor (its descriptors of every image), then one per configuration, then the tables. Other flags go to `omniloc localize` / `omniloc eval`.\n\nNeeds the Python package with Ray (pip install './python[fleet]'), and this binary on every node."
)]
pub struct Args {
    /// The Python that has the omniloc package and Ray (default: $OMNILOC_PYTHON, else python3).
    #[arg(long)]
    python: Option<PathBuf>,
    /// localize MAP LOGS... --out-dir DIR [--shards N] [--address ADDR] [--workers N] ..., or
    /// eval --train ... --test ... -o DIR [--address ADDR] ...
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, required = true)]
    args: Vec<OsString>,
}

pub fn run(a: Args) -> Result<()> {
    let python = a
        .python
        .or_else(|| std::env::var_os("OMNILOC_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("python3"));
    let me = std::env::current_exe().context("finding this omniloc binary")?;
    let status = Command::new(&python)
        .args(["-m", "omniloc.fleet"])
        .args(&a.args)
        .env("OMNILOC_BIN", &me)
        .status()
        .with_context(|| format!("running {}", python.display()))?;
    match status.code() {
        Some(0) => Ok(()),
        // The driver's own verdict for a scheduler above it: some inputs bad (65), or retry (75).
        Some(code @ (65 | 75)) => std::process::exit(code),
        Some(1) if !has_fleet(&python) => bail!(
            "{} has no omniloc package with Ray: pip install './python[fleet]' (or give --python)",
            python.display()
        ),
        Some(code) => bail!("omniloc.fleet ended with exit status {code}"),
        None => bail!("omniloc.fleet was killed"),
    }
}

fn has_fleet(python: &PathBuf) -> bool {
    Command::new(python)
        .args(["-c", "import omniloc.fleet, ray"])
        .output()
        .is_ok_and(|o| o.status.success())
}
