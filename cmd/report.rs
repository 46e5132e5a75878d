use std::path::PathBuf;

use anyhow::Result;
use omniloc::report::{gather, pooled_json, render, reports};

#[derive(clap::Args)]
pub struct Args {
    /// Estimates logs written by `omniloc localize -o`, or folders of `localize --out-dir` (every
    /// *.estimates.mcap in them, by name; inputs that failed, *.failed.json, are listed).
    #[arg(required = true)]
    estimates: Vec<PathBuf>,
    /// Print the report as JSON (pooled over all estimates of one method, with one per input log).
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
    let gathered = gather(&a.estimates)?;
    for f in &gathered.failed {
        eprintln!("failed: {} ({:?}): {}", f.input, f.failure, f.error);
    }
    if a.json {
        println!("{}", pooled_json(&gathered.estimates)?);
    } else {
        print!("{}", render(&reports(&gathered.estimates)));
    }
    Ok(())
}
