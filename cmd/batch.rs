//! The flags every batch command shares (`--manifest`, `--shard`, `--out-dir`, `--skip-existing`)
//! and the loop that runs one input at a time, records failures and says what a scheduler should
//! do with them.

use std::path::{Path, PathBuf};

use anyhow::Result;
use omniloc::batch::{inputs, plan, FailedInput, Failure, Shard, FAILED_SUFFIX};
use omniloc::fsio::write_atomic;

#[derive(clap::Args, Debug, Clone)]
pub struct BatchArgs {
    /// Read the inputs (more of them) from FILE, one path per line (blank lines and # comments
    /// skipped; relative paths from the manifest's folder).
    #[arg(long, value_name = "FILE")]
    pub manifest: Option<PathBuf>,
    /// Take only shard I of N: every N-th input from the I-th (0-based), in the order given, so the
    /// N shards cover every input once. For a Slurm job array `--shard
    /// $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`, for a Kubernetes Indexed Job `--shard
    /// $JOB_COMPLETION_INDEX/N`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
    /// Write one output per input into DIR, named after it, instead of one -o file. An input that
    /// fails is named in DIR/<name>.failed.json and the others go on. Exit status: 0 all done; 65
    /// some input is bad (damaged, another camera, missing: a retry fails again); 75 a failure
    /// worth retrying (I/O, disk full).
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// --out-dir: pass over inputs whose output is there and verifies (opens, reads whole, made
    /// from this input with this map), so a repeated or retried shard does only what is left.
    #[arg(long, requires = "out_dir")]
    pub skip_existing: bool,
}

impl BatchArgs {
    /// The command line's inputs and the manifest's, this shard's part of them.
    pub fn inputs(&self, given: &[PathBuf]) -> Result<Vec<PathBuf>> {
        Ok(inputs(
            given,
            self.manifest.as_deref(),
            self.shard.unwrap_or(Shard::WHOLE),
        )?)
    }
}

/// Whether a batch output is complete: it opens, its metadata record `name` holds every
/// `(field, value)` of `expected` (this input, this map or configuration), and `reads_whole` (each
/// record read, chunk CRCs checked) holds.
pub fn output_verifies(
    out: &Path,
    name: &str,
    expected: &[(&str, &str)],
    reads_whole: impl FnOnce(&omniloc::Log) -> bool,
) -> bool {
    let Ok(log) = omniloc::Log::open(out) else {
        return false;
    };
    let Ok(Some(meta)) = log.metadata(name) else {
        return false;
    };
    expected
        .iter()
        .all(|(field, value)| meta.get(*field).map(String::as_str) == Some(*value))
        && reads_whole(&log)
}

/// The run failed for some inputs; the exit status tells a scheduler whether to retry.
#[derive(Debug, thiserror::Error)]
#[error("{failed} of {total} inputs failed ({}); see the {FAILED_SUFFIX} files", names.join(", "))]
pub struct BatchFailed {
    pub failed: usize,
    pub total: usize,
    pub names: Vec<String>,
    pub failure: Failure,
}

/// Runs `work(input, output)` for each input whose output is not `done` already (with
/// `skip_existing`), one after another. A failing input is reported, recorded beside the outputs
/// and passed over.
pub fn run_each(
    dir: &Path,
    inputs: &[PathBuf],
    suffix: &str,
    skip_existing: bool,
    done: impl Fn(&Path, &Path) -> bool,
    mut work: impl FnMut(&Path, &Path) -> Result<()>,
) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let planned = plan(dir, inputs, suffix)?;
    let (mut ran, mut skipped) = (0, 0);
    let mut failed: Vec<(String, Failure)> = Vec::new();
    for (input, out) in &planned {
        let record = omniloc::batch::output_for(dir, input, FAILED_SUFFIX);
        if skip_existing && done(input, out) {
            println!("{}: done already ({})", input.display(), out.display());
            skipped += 1;
            let _ = std::fs::remove_file(&record);
            continue;
        }
        match work(input, out) {
            Ok(()) => {
                ran += 1;
                let _ = std::fs::remove_file(&record);
            }
            Err(e) => {
                let failure = Failure::of(e.as_ref());
                eprintln!("error: {e:#}");
                let entry = FailedInput {
                    input: input.display().to_string(),
                    failure,
                    error: format!("{e:#}"),
                };
                write_atomic(&record, serde_json::to_string_pretty(&entry)?.as_bytes())?;
                failed.push((input.display().to_string(), failure));
            }
        }
    }
    println!(
        "{} inputs: {ran} done now, {skipped} done already, {} failed -> {}",
        planned.len(),
        failed.len(),
        dir.display()
    );
    if failed.is_empty() {
        return Ok(());
    }
    let failure = if failed.iter().any(|(_, f)| *f == Failure::Retryable) {
        Failure::Retryable
    } else {
        Failure::BadInput
    };
    Err(BatchFailed {
        failed: failed.len(),
        total: planned.len(),
        names: failed.into_iter().map(|(n, _)| n).collect(),
        failure,
    }
    .into())
}
