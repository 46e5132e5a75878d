//! rosbag2 folders: `metadata.yaml` (read with `serde_yaml_ng`) names the storage, MCAP
//! ([`super::mcap_file`]) or SQLite ([`super::sqlite`]), and its files.

use std::path::{Path, PathBuf};

use super::{Container, RecordingError};

#[derive(serde::Deserialize)]
struct Rosbag2Metadata {
    rosbag2_bagfile_information: Rosbag2Info,
}

#[derive(serde::Deserialize)]
struct Rosbag2Info {
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_mode: String,
}

/// The storage and files a rosbag2 folder's `metadata.yaml` names, each checked to be there.
pub(super) fn rosbag2_files(
    dir: &Path,
    meta: &Path,
) -> Result<(Container, Vec<PathBuf>), RecordingError> {
    let text = std::fs::read_to_string(meta).map_err(|source| RecordingError::Io {
        path: meta.into(),
        source,
    })?;
    let m: Rosbag2Metadata =
        serde_yaml_ng::from_str(&text).map_err(|e| RecordingError::Container {
            path: meta.into(),
            why: format!("not rosbag2 metadata: {e}"),
        })?;
    let info = m.rosbag2_bagfile_information;
    if !info.compression_mode.is_empty() && info.compression_mode.to_lowercase() == "file" {
        return Err(RecordingError::Container {
            path: meta.into(),
            why: "whole-file compressed bag (compression_mode FILE); decompress it with `ros2 bag decompress` first".into(),
        });
    }
    let container = match info.storage_identifier.as_str() {
        "mcap" => Container::Rosbag2Mcap,
        "sqlite3" => Container::Rosbag2Sqlite,
        other => {
            return Err(RecordingError::Container {
                path: meta.into(),
                why: format!("storage {other:?}; omniloc reads rosbag2 storage mcap and sqlite3"),
            })
        }
    };
    let files: Vec<PathBuf> = info
        .relative_file_paths
        .iter()
        .map(|f| dir.join(f))
        .collect();
    if files.is_empty() {
        return Err(RecordingError::Container {
            path: meta.into(),
            why: "lists no storage files (relative_file_paths is empty)".into(),
        });
    }
    for f in &files {
        if !f.is_file() {
            return Err(RecordingError::Container {
                path: meta.into(),
                why: format!("lists {}, which is not there", f.display()),
            });
        }
    }
    Ok((container, files))
}
