//! Units of work a scheduler can run, retry and merge: which inputs a shard takes, where each
//! input's output goes, and which failures are worth retrying.
//!
//! A batch command (`localize --out-dir`, `describe --out-dir`) takes its inputs from the command
//! line and a manifest in a fixed order; shard `I/N` takes every N-th of them from the I-th, so the
//! N shards cover every input once; each input's result is one file named after it, written
//! atomically, so a retried or repeated shard finds what is already done.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("shard {0:?}: expected I/N with 0 <= I < N (e.g. 0/4), as SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX give I")]
    Shard(String),
    #[error("{path}: {source}")]
    Manifest {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("inputs {first} and {second} would both write {output}; give inputs with different file names")]
    SameOutput {
        first: PathBuf,
        second: PathBuf,
        output: PathBuf,
    },
    #[error("no inputs: give them as arguments or in a `manifest`")]
    NoInputs,
}

/// One of N equal parts of a batch: inputs `index`, `index + count`, `index + 2 count`, ...
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The inputs of this shard, in their order.
    pub fn select<T: Clone>(&self, inputs: &[T]) -> Vec<T> {
        inputs
            .iter()
            .skip(self.index)
            .step_by(self.count)
            .cloned()
            .collect()
    }
}

impl std::str::FromStr for Shard {
    type Err = BatchError;
    fn from_str(s: &str) -> Result<Self, BatchError> {
        let bad = || BatchError::Shard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The inputs a manifest lists, one per line; blank lines and lines starting with `#` are
/// skipped, and relative paths are taken from the manifest's folder (a manifest travels with its
/// data).
pub fn read_manifest(path: &Path) -> Result<Vec<PathBuf>, BatchError> {
    let text = std::fs::read_to_string(path).map_err(|source| BatchError::Manifest {
        path: path.into(),
        source,
    })?;
    let base = path.parent().unwrap_or(Path::new(""));
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let p = PathBuf::from(l);
            if p.is_absolute() {
                p
            } else {
                base.join(p)
            }
        })
        .collect())
}

/// The command line's inputs, then the manifest's, then this shard's part of them.
pub fn inputs(
    given: &[PathBuf],
    manifest: Option<&Path>,
    shard: Shard,
) -> Result<Vec<PathBuf>, BatchError> {
    let mut all = given.to_vec();
    if let Some(m) = manifest {
        all.extend(read_manifest(m)?);
    }
    if all.is_empty() {
        return Err(BatchError::NoInputs);
    }
    Ok(shard.select(&all))
}

/// Where an input's result goes: `DIR/<input's file stem><suffix>` (e.g. `tour.mcap` ->
/// `DIR/tour.estimates.mcap`).
pub fn output_for(dir: &Path, input: &Path, suffix: &str) -> PathBuf {
    let stem = input
        .file_stem()
        .or_else(|| input.file_name())
        .map_or_else(|| "input".to_string(), |s| s.to_string_lossy().to_string());
    dir.join(format!("{stem}{suffix}"))
}

/// Each input with its output; two inputs that would write one file are refused.
pub fn plan(
    dir: &Path,
    inputs: &[PathBuf],
    suffix: &str,
) -> Result<Vec<(PathBuf, PathBuf)>, BatchError> {
    let mut out: Vec<(PathBuf, PathBuf)> = Vec::with_capacity(inputs.len());
    for input in inputs {
        let o = output_for(dir, input, suffix);
        if let Some((first, _)) = out.iter().find(|(_, x)| *x == o) {
            return Err(BatchError::SameOutput {
                first: first.clone(),
                second: input.clone(),
                output: o,
            });
        }
        out.push((input.clone(), o));
    }
    Ok(out)
}

/// What a scheduler should do with a failed unit of work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Failure {
    /// The input itself is wrong (damaged, another camera, not found): the same run fails again.
    BadInput,
    /// The machine failed (I/O, disk full, interrupted): another try may succeed.
    Retryable,
}

impl Failure {
    /// Exit status for each: sysexits' EX_DATAERR and EX_TEMPFAIL, which batch systems know.
    pub fn exit_code(self) -> u8 {
        match self {
            Failure::BadInput => 65,
            Failure::Retryable => 75,
        }
    }

    /// Classifies an error by its chain: an I/O error of the machine (not a missing file or bad
    /// data) is worth retrying; everything else says the input is bad.
    pub fn of(error: &(dyn std::error::Error + 'static)) -> Failure {
        let mut e: Option<&(dyn std::error::Error + 'static)> = Some(error);
        while let Some(cur) = e {
            if let Some(io) = cur.downcast_ref::<std::io::Error>() {
                use std::io::ErrorKind::*;
                return match io.kind() {
                    NotFound | PermissionDenied | InvalidData | InvalidInput | UnexpectedEof
                    | AlreadyExists | IsADirectory | NotADirectory => Failure::BadInput,
                    _ => Failure::Retryable,
                };
            }
            e = cur.source();
        }
        Failure::BadInput
    }
}

/// The record a failed input leaves beside the outputs, so that the merged report names it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FailedInput {
    pub input: String,
    pub failure: Failure,
    pub error: String,
}

/// The suffix of a [`FailedInput`] record beside an input's output.
pub const FAILED_SUFFIX: &str = ".failed.json";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_input_once_in_a_fixed_order() {
        let inputs: Vec<u32> = (0..11).collect();
        let mut seen: Vec<u32> = (0..3)
            .flat_map(|i| Shard { index: i, count: 3 }.select(&inputs))
            .collect();
        assert_eq!(
            Shard { index: 1, count: 3 }.select(&inputs),
            vec![1, 4, 7, 10]
        );
        seen.sort();
        assert_eq!(seen, inputs);
        assert_eq!(
            "2/5".parse::<Shard>().unwrap(),
            Shard { index: 2, count: 5 }
        );
        for bad in ["5/5", "1/0", "x/2", "3", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn two_inputs_of_one_name_are_refused_and_io_trouble_is_retryable() {
        let dir = Path::new("out");
        let e = plan(
            dir,
            &[PathBuf::from("a/tour.mcap"), PathBuf::from("b/tour.mcap")],
            ".estimates.mcap",
        )
        .unwrap_err();
        assert!(e.to_string().contains("out/tour.estimates.mcap"), "{e}");
        let full = std::io::Error::new(std::io::ErrorKind::StorageFull, "disk full");
        assert_eq!(Failure::of(&full), Failure::Retryable);
        let missing = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        assert_eq!(Failure::of(&missing), Failure::BadInput);
    }
}
