//! Outputs appear whole or not at all: everything is written to a temporary file beside the
//! destination and renamed into place once complete.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct OutputError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// A file being written; dropped without [`AtomicOutput::commit`], it leaves nothing behind.
pub struct AtomicOutput {
    temp: tempfile::NamedTempFile,
    dest: PathBuf,
}

impl AtomicOutput {
    pub fn create(dest: &Path) -> Result<Self, OutputError> {
        let err = |source| OutputError {
            path: dest.to_path_buf(),
            source,
        };
        let dir = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&dir).map_err(err)?;
        let name = dest.file_name().and_then(|n| n.to_str()).unwrap_or("out");
        let temp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            .tempfile_in(&dir)
            .map_err(err)?;
        // tempfile creates 0600 files; an output is an ordinary file, readable like any other.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            temp.as_file()
                .set_permissions(std::fs::Permissions::from_mode(0o644))
                .map_err(err)?;
        }
        Ok(Self {
            temp,
            dest: dest.to_path_buf(),
        })
    }

    pub fn temp_path(&self) -> &Path {
        self.temp.path()
    }

    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// A buffered writer onto the temporary file (a second handle, so seeking works).
    pub fn writer(&self) -> Result<BufWriter<File>, OutputError> {
        let file = self
            .temp
            .as_file()
            .try_clone()
            .map_err(|source| OutputError {
                path: self.dest.clone(),
                source,
            })?;
        Ok(BufWriter::with_capacity(1 << 20, file))
    }

    pub fn commit(self) -> Result<(), OutputError> {
        let dest = self.dest.clone();
        self.temp
            .as_file()
            .sync_all()
            .map_err(|source| OutputError {
                path: dest.clone(),
                source,
            })?;
        self.temp.persist(&dest).map_err(|e| OutputError {
            path: dest,
            source: e.error,
        })?;
        Ok(())
    }
}

/// Writes bytes to `dest` atomically.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    use std::io::Write;
    let out = AtomicOutput::create(dest)?;
    let mut w = out.writer()?;
    w.write_all(bytes)
        .and_then(|_| w.flush())
        .map_err(|source| OutputError {
            path: dest.to_path_buf(),
            source,
        })?;
    drop(w);
    out.commit()
}

/// The SHA-256 of a file's bytes, in hex: what maps record of their sources and estimates of
/// their map.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}
