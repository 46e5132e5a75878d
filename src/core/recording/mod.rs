//! Recordings made by other tools, read as topics of timestamped messages: a rosbag2 folder (its
//! `metadata.yaml`, with `mcap` or `sqlite3` storage), one `.mcap` file (ROS 2, ROS 1 or Foxglove
//! schemas), a ROS 1 `.bag`, or a COLD folder. [`Recording::open`] lists the topics;
//! [`Recording::read`] streams the messages of chosen topics in file order; [`messages`] decodes
//! the message types omniloc takes; [`ingest`] turns a recording into an omniloc log.
//!
//! Containers are read with the crates their formats are written with elsewhere: `mcap` (the
//! format's own Rust crate), `rusqlite` with SQLite compiled in (rosbag2's `.db3` is a plain SQLite
//! database of `topics` and `messages`), `rosbag` (ROS 1 bags, chunked, with bz2 and lz4), and
//! `serde_yaml_ng` for rosbag2's `metadata.yaml`.

pub mod bag_writer;
mod cold_folder;
pub mod ingest;
mod mcap_file;
pub mod messages;
pub mod plan;
mod ros1;
pub mod ros_out;
mod rosbag2;
mod sqlite;
pub mod truth;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::log::LogError;

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The container itself is unreadable (not a bag, truncated, an unknown storage).
    #[error("{path}: {why}")]
    Container { path: PathBuf, why: String },
    /// One message does not decode or does not fit.
    #[error("{path}: topic {topic}, message {index}: {why}")]
    Message {
        path: PathBuf,
        topic: String,
        index: u64,
        why: String,
    },
    /// Which topics to take: none fits, or several do.
    #[error("{path}: {why}")]
    Topics { path: PathBuf, why: String },
    /// The floor plan.
    #[error("{path}: {why}")]
    Plan { path: PathBuf, why: String },
    #[error("{0}")]
    Params(String),
    #[error(transparent)]
    Log(#[from] LogError),
    #[error(transparent)]
    Ingest(#[from] crate::ingest::IngestError),
    #[error(transparent)]
    Cold(#[from] crate::cold::ColdError),
}

/// What holds a recording's messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Container {
    /// A COLD sequence folder: JPEGs named with the laser pose, `places.lst`, `odom.tdf`.
    Cold,
    /// A rosbag2 folder with MCAP storage (ROS 2 Iron and later).
    Rosbag2Mcap,
    /// A rosbag2 folder with SQLite storage (`.db3`, ROS 2 before Iron).
    Rosbag2Sqlite,
    /// One MCAP file (from `ros2 bag`, the Foxglove SDK or any other writer).
    Mcap,
    /// A ROS 1 `.bag`.
    Ros1Bag,
}

/// One kind of container, in its own file here: how its files' topics are listed and their
/// messages read. A new container is a file with its `Format`, a variant of [`Container`], its
/// line in [`Container::format`] and its recognition in [`Recording::open`].
trait Format: Sync {
    /// Declares the topics of one of its files ([`note`] without a time) and counts each message
    /// (with its log time).
    fn list(&self, file: &Path, topics: &mut BTreeMap<String, Topic>)
        -> Result<(), RecordingError>;
    /// Each message of one of its files, in file order: its topic, log time and bytes (`known`:
    /// the recording's topics; `wanted`: the ones asked for, which a format may read alone).
    fn read(
        &self,
        file: &Path,
        known: &[Topic],
        wanted: &[&str],
        each: &mut TopicVisit,
    ) -> Result<(), RecordingError>;
}

/// Called with each message of a file: its topic, log time and bytes.
type TopicVisit<'a> = dyn FnMut(&str, u64, &[u8]) -> Result<(), RecordingError> + 'a;

impl Container {
    fn format(self) -> &'static dyn Format {
        match self {
            Container::Cold => &cold_folder::ColdFolder,
            Container::Mcap | Container::Rosbag2Mcap => &mcap_file::McapFile,
            Container::Rosbag2Sqlite => &sqlite::Sqlite,
            Container::Ros1Bag => &ros1::Ros1,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Container::Cold => "COLD sequence folder",
            Container::Rosbag2Mcap => "rosbag2 folder, MCAP storage",
            Container::Rosbag2Sqlite => "rosbag2 folder, SQLite storage",
            Container::Mcap => "MCAP file",
            Container::Ros1Bag => "ROS 1 bag",
        }
    }
}

/// How a topic's messages are serialised.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// ROS 2's CDR.
    Cdr,
    /// ROS 1's serialisation.
    Ros1,
    Protobuf,
    Json,
    Other(String),
}

impl Encoding {
    fn from_mcap(message_encoding: &str) -> Self {
        match message_encoding {
            "cdr" => Encoding::Cdr,
            "ros1" => Encoding::Ros1,
            "protobuf" => Encoding::Protobuf,
            "json" => Encoding::Json,
            other => Encoding::Other(other.to_string()),
        }
    }

    pub fn name(&self) -> &str {
        match self {
            Encoding::Cdr => "cdr",
            Encoding::Ros1 => "ros1",
            Encoding::Protobuf => "protobuf",
            Encoding::Json => "json",
            Encoding::Other(s) => s,
        }
    }
}

/// One topic of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Topic {
    pub name: String,
    /// As the recording spells it: `sensor_msgs/msg/CompressedImage` (ROS 2),
    /// `sensor_msgs/CompressedImage` (ROS 1), `foxglove.CompressedImage` (Foxglove).
    pub message_type: String,
    pub encoding: Encoding,
    pub count: u64,
    /// Log time of the first and last message, ns since the Unix epoch (0 when the topic is empty).
    pub first_ns: u64,
    pub last_ns: u64,
}

impl Topic {
    /// Messages per second over the topic's span (0 with fewer than two messages).
    pub fn rate_hz(&self) -> f64 {
        let span = self.last_ns.saturating_sub(self.first_ns) as f64 / 1e9;
        if self.count < 2 || span <= 0.0 {
            0.0
        } else {
            (self.count - 1) as f64 / span
        }
    }

    pub fn span_s(&self) -> f64 {
        self.last_ns.saturating_sub(self.first_ns) as f64 / 1e9
    }
}

/// One message, borrowed from the reader for the length of a callback.
pub struct Message<'a> {
    pub topic: &'a Topic,
    /// Position among its topic's messages, from 0, in file order.
    pub index: u64,
    /// When the recorder received it (ns since the Unix epoch).
    pub log_time: u64,
    pub data: &'a [u8],
}

/// An opened recording: where it is, what holds it, and its topics.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub container: Container,
    /// The files holding the messages (one for a bag or MCAP; a rosbag2 folder may be split).
    pub files: Vec<PathBuf>,
    pub topics: Vec<Topic>,
}

impl Recording {
    /// Opens a recording of any supported kind and lists its topics (one pass over the messages
    /// for counts and time spans; COLD folders have no topics).
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let container_err = |why: String| RecordingError::Container {
            path: path.to_path_buf(),
            why,
        };
        let (container, files) = if path.is_dir() {
            let meta = path.join("metadata.yaml");
            if meta.is_file() {
                rosbag2::rosbag2_files(path, &meta)?
            } else if crate::cold::SequenceFolder::open(path).is_ok() {
                (Container::Cold, Vec::new())
            } else {
                return Err(container_err(
                    "neither a rosbag2 folder (no metadata.yaml) nor a COLD sequence folder (no localization/places.lst)".into(),
                ));
            }
        } else if path.is_file() {
            let head = read_head(path)?;
            if head.starts_with(b"\x89MCAP0\r\n") {
                (Container::Mcap, vec![path.to_path_buf()])
            } else if head.starts_with(b"#ROSBAG V2.0\n") {
                (Container::Ros1Bag, vec![path.to_path_buf()])
            } else if head.starts_with(b"SQLite format 3\0") {
                return Err(container_err(
                    "a rosbag2 SQLite file on its own; give its folder (with metadata.yaml)".into(),
                ));
            } else {
                return Err(container_err(
                    "not an MCAP file, a ROS 1 bag (#ROSBAG V2.0) or a rosbag2 folder".into(),
                ));
            }
        } else {
            return Err(RecordingError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
            });
        };
        let mut rec = Recording {
            path: path.to_path_buf(),
            container,
            files,
            topics: Vec::new(),
        };
        rec.topics = rec.list_topics()?;
        Ok(rec)
    }

    pub fn topic(&self, name: &str) -> Option<&Topic> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// Calls `each` for every message of the `wanted` topics, in file order. Stops at the first
    /// error, from the file or from `each`.
    pub fn read(
        &self,
        wanted: &[&str],
        each: impl FnMut(Message) -> Result<(), RecordingError>,
    ) -> Result<(), RecordingError> {
        messages_in(
            self.container.format(),
            &self.files,
            &self.topics,
            wanted,
            each,
        )
    }

    fn list_topics(&self) -> Result<Vec<Topic>, RecordingError> {
        topics_in(self.container.format(), &self.files)
    }
}

/// The topics of a recording's `files`, with their counts and spans.
fn topics_in(format: &dyn Format, files: &[PathBuf]) -> Result<Vec<Topic>, RecordingError> {
    let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
    for file in files {
        format.list(file, &mut topics)?;
    }
    Ok(topics.into_values().collect())
}

/// Each message of the `wanted` topics of a recording's `files`, numbered per topic.
fn messages_in(
    format: &dyn Format,
    files: &[PathBuf],
    topics: &[Topic],
    wanted: &[&str],
    mut each: impl FnMut(Message) -> Result<(), RecordingError>,
) -> Result<(), RecordingError> {
    let mut counters: BTreeMap<String, u64> = BTreeMap::new();
    let mut deliver = |topic: &str, log_time: u64, data: &[u8]| -> Result<(), RecordingError> {
        if !wanted.contains(&topic) {
            return Ok(());
        }
        let Some(t) = topics.iter().find(|t| t.name == topic) else {
            return Ok(());
        };
        let n = counters.entry(topic.to_string()).or_insert(0);
        let index = *n;
        *n += 1;
        each(Message {
            topic: t,
            index,
            log_time,
            data,
        })
    };
    for file in files {
        format.read(file, topics, wanted, &mut deliver)?;
    }
    Ok(())
}

/// Counts one message (`t`: its log time) of a topic, or only declares the topic (`None`).
fn note(topics: &mut BTreeMap<String, Topic>, name: &str, ty: &str, enc: Encoding, t: Option<u64>) {
    let e = topics.entry(name.to_string()).or_insert_with(|| Topic {
        name: name.to_string(),
        message_type: ty.to_string(),
        encoding: enc,
        count: 0,
        first_ns: 0,
        last_ns: 0,
    });
    if let Some(t) = t {
        if e.count == 0 {
            e.first_ns = t;
            e.last_ns = t;
        }
        e.count += 1;
        e.first_ns = e.first_ns.min(t);
        e.last_ns = e.last_ns.max(t);
    }
}

fn read_head(path: &Path) -> Result<Vec<u8>, RecordingError> {
    use std::io::Read;
    let mut head = vec![0u8; 16];
    let mut f = std::fs::File::open(path).map_err(|source| RecordingError::Io {
        path: path.into(),
        source,
    })?;
    let n = f.read(&mut head).map_err(|source| RecordingError::Io {
        path: path.into(),
        source,
    })?;
    head.truncate(n);
    Ok(head)
}

/// The file, memory-mapped (MCAP files and ROS 1 bags are read in place).
fn map_file(path: &Path) -> Result<memmap2::Mmap, RecordingError> {
    let f = std::fs::File::open(path).map_err(|source| RecordingError::Io {
        path: path.into(),
        source,
    })?;
    // SAFETY: the recording is only read, and a file changed under the map gives wrong bytes
    // (caught by the format checks), not undefined behaviour in this process's own memory.
    unsafe { memmap2::Mmap::map(&f) }.map_err(|source| RecordingError::Io {
        path: path.into(),
        source,
    })
}

/// What a new container takes: a `Format` (here a toy, lines of `topic time text`); the rest of
/// the recording machinery lists and reads it as it does the others.
#[cfg(test)]
mod a_new_container {
    use super::*;

    struct Lines;

    impl Lines {
        fn each(file: &Path, f: &mut dyn FnMut(&str, u64, &[u8])) {
            let text = std::fs::read_to_string(file).expect("read the toy file");
            for line in text.lines() {
                let mut parts = line.splitn(3, ' ');
                let (Some(topic), Some(t), Some(data)) = (parts.next(), parts.next(), parts.next())
                else {
                    continue;
                };
                f(topic, t.parse().expect("a time"), data.as_bytes());
            }
        }
    }

    impl Format for Lines {
        fn list(
            &self,
            file: &Path,
            topics: &mut BTreeMap<String, Topic>,
        ) -> Result<(), RecordingError> {
            Lines::each(file, &mut |topic, t, _| {
                note(topics, topic, "text", Encoding::Json, Some(t))
            });
            Ok(())
        }
        fn read(
            &self,
            file: &Path,
            _: &[Topic],
            _: &[&str],
            each: &mut TopicVisit,
        ) -> Result<(), RecordingError> {
            let mut result = Ok(());
            Lines::each(file, &mut |topic, t, d| {
                if result.is_ok() {
                    result = each(topic, t, d);
                }
            });
            result
        }
    }

    #[test]
    fn is_listed_and_read_as_the_others_are() {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let (a, b) = (dir.path().join("a.txt"), dir.path().join("b.txt"));
        std::fs::write(&a, "/camera 10 one\n/odom 11 two\n/camera 30 three\n").expect("write");
        std::fs::write(&b, "/camera 50 four\n").expect("write");
        let files = vec![a, b];
        let topics = topics_in(&Lines, &files).expect("list the toy's topics");
        let camera = topics
            .iter()
            .find(|t| t.name == "/camera")
            .expect("a camera topic");
        assert_eq!((camera.count, camera.first_ns, camera.last_ns), (3, 10, 50));
        let mut read = Vec::new();
        messages_in(&Lines, &files, &topics, &["/camera"], |m| {
            read.push((
                m.index,
                m.log_time,
                String::from_utf8_lossy(m.data).to_string(),
            ));
            Ok(())
        })
        .expect("read the toy's messages");
        let expected = [(0, 10, "one"), (1, 30, "three"), (2, 50, "four")]
            .map(|(i, t, d)| (i, t, d.to_string()));
        assert_eq!(read, expected);
    }
}
