use std::path::PathBuf;

use anyhow::{Context, Result};
use omniloc::batch::{FailedInput, FAILED_SUFFIX};
use omniloc::localize::Estimate;
use omniloc::report::{render, reports};
use omniloc::Log;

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
    let mut all: Vec<Estimate> = Vec::new();
    let mut failed: Vec<FailedInput> = Vec::new();
    let mut logs: Vec<PathBuf> = Vec::new();
    for p in &a.estimates {
        if p.is_dir() {
            let mut names: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("{}: cannot list the folder", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            names.sort();
            for n in names {
                let name = n
                    .file_name()
                    .map(|f| f.to_string_lossy().to_string())
                    .unwrap_or_default();
                if name.ends_with(crate::localize::ESTIMATES_SUFFIX) {
                    logs.push(n);
                } else if name.ends_with(FAILED_SUFFIX) {
                    let text = std::fs::read_to_string(&n)?;
                    failed.push(
                        serde_json::from_str(&text).with_context(|| {
                            format!("{}: not a failed-input record", n.display())
                        })?,
                    );
                }
            }
        } else {
            logs.push(p.clone());
        }
    }
    // The estimates in the order one run over the same inputs writes them: by input, as logged.
    for p in &logs {
        for e in Log::open(p)?.estimates::<Estimate>()? {
            all.push(e?);
        }
    }
    for f in &failed {
        eprintln!("failed: {} ({:?}): {}", f.input, f.failure, f.error);
    }
    if a.json {
        println!("{}", crate::localize::pooled_json(&all)?);
    } else {
        print!("{}", render(&reports(&all)));
    }
    Ok(())
}
