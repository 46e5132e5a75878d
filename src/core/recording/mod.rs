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
pub mod ingest;
pub mod messages;
pub mod plan;
pub mod ros_out;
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

impl Container {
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
                rosbag2_files(path, &meta)?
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
        mut each: impl FnMut(Message) -> Result<(), RecordingError>,
    ) -> Result<(), RecordingError> {
        let mut counters: BTreeMap<String, u64> = BTreeMap::new();
        let mut deliver = |topic: &str, log_time: u64, data: &[u8]| -> Result<(), RecordingError> {
            if !wanted.contains(&topic) {
                return Ok(());
            }
            let Some(t) = self.topic(topic) else {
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
        for file in &self.files {
            match self.container {
                Container::Cold => {}
                Container::Mcap | Container::Rosbag2Mcap => {
                    read_mcap(file, &mut |ch, t, d| deliver(&ch.topic, t, d))?
                }
                Container::Rosbag2Sqlite => read_sqlite(file, &self.topics, wanted, &mut deliver)?,
                Container::Ros1Bag => read_ros1(file, &mut |topic, t, d| deliver(topic, t, d))?,
            }
        }
        Ok(())
    }

    fn list_topics(&self) -> Result<Vec<Topic>, RecordingError> {
        let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
        for file in &self.files {
            match self.container {
                Container::Cold => {}
                Container::Mcap | Container::Rosbag2Mcap => {
                    for (topic, ty, enc) in mcap_channels(file)? {
                        note(&mut topics, &topic, &ty, enc, None);
                    }
                    read_mcap(file, &mut |ch, t, _| {
                        let ty = ch.schema.as_ref().map_or("", |s| s.name.as_str());
                        note(
                            &mut topics,
                            &ch.topic,
                            ty,
                            Encoding::from_mcap(&ch.message_encoding),
                            Some(t),
                        );
                        Ok(())
                    })?
                }
                Container::Rosbag2Sqlite => {
                    for t in sqlite_topics(file)? {
                        let e = topics.entry(t.name.clone()).or_insert_with(|| Topic {
                            count: 0,
                            ..t.clone()
                        });
                        if e.count == 0 {
                            e.first_ns = t.first_ns;
                            e.last_ns = t.last_ns;
                        } else if t.count > 0 {
                            e.first_ns = e.first_ns.min(t.first_ns);
                            e.last_ns = e.last_ns.max(t.last_ns);
                        }
                        e.count += t.count;
                    }
                }
                Container::Ros1Bag => {
                    let connections = ros1_connections(file)?;
                    for (topic, ty) in connections.values() {
                        note(&mut topics, topic, ty, Encoding::Ros1, None);
                    }
                    let types: BTreeMap<&str, &str> = connections
                        .values()
                        .map(|(n, ty)| (n.as_str(), ty.as_str()))
                        .collect();
                    read_ros1(file, &mut |topic, t, _| {
                        let ty = types.get(topic).copied().unwrap_or("");
                        note(&mut topics, topic, ty, Encoding::Ros1, Some(t));
                        Ok(())
                    })?
                }
            }
        }
        Ok(topics.into_values().collect())
    }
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

fn rosbag2_files(dir: &Path, meta: &Path) -> Result<(Container, Vec<PathBuf>), RecordingError> {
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

/// The channels an MCAP file declares in its summary (empty when it has none).
fn mcap_channels(path: &Path) -> Result<Vec<(String, String, Encoding)>, RecordingError> {
    let map = map_file(path)?;
    let summary = mcap::Summary::read(&map).ok().flatten();
    Ok(summary
        .map(|s| {
            s.channels
                .values()
                .map(|c| {
                    (
                        c.topic.clone(),
                        c.schema.as_ref().map_or(String::new(), |s| s.name.clone()),
                        Encoding::from_mcap(&c.message_encoding),
                    )
                })
                .collect()
        })
        .unwrap_or_default())
}

/// Called with each message of a file: its channel (MCAP) or topic, log time and bytes.
type McapVisit<'a> = dyn FnMut(&mcap::Channel, u64, &[u8]) -> Result<(), RecordingError> + 'a;
type TopicVisit<'a> = dyn FnMut(&str, u64, &[u8]) -> Result<(), RecordingError> + 'a;

fn read_mcap(path: &Path, each: &mut McapVisit) -> Result<(), RecordingError> {
    let map = map_file(path)?;
    let stream = mcap::MessageStream::new(&map).map_err(|e| RecordingError::Container {
        path: path.into(),
        why: format!("not a readable MCAP file: {e}"),
    })?;
    for (n, m) in stream.enumerate() {
        let m = m.map_err(|e| RecordingError::Container {
            path: path.into(),
            why: format!(
                "after message {n}: {e}{}",
                if matches!(
                    e,
                    mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc
                ) {
                    " (the file is truncated)"
                } else {
                    ""
                }
            ),
        })?;
        each(&m.channel, m.log_time, &m.data)?;
    }
    Ok(())
}

fn sqlite_error(path: &Path, e: rusqlite::Error) -> RecordingError {
    RecordingError::Container {
        path: path.into(),
        why: format!("rosbag2 SQLite storage: {e}"),
    }
}

fn open_sqlite(path: &Path) -> Result<rusqlite::Connection, RecordingError> {
    rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| sqlite_error(path, e))
}

fn sqlite_topics(path: &Path) -> Result<Vec<Topic>, RecordingError> {
    let db = open_sqlite(path)?;
    let mut stats: BTreeMap<i64, (u64, u64, u64)> = BTreeMap::new();
    let mut q = db
        .prepare("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id")
        .map_err(|e| sqlite_error(path, e))?;
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, i64>(2)?,
                r.get::<_, i64>(3)?,
            ))
        })
        .map_err(|e| sqlite_error(path, e))?;
    for row in rows {
        let (id, n, lo, hi) = row.map_err(|e| sqlite_error(path, e))?;
        stats.insert(id, (n.max(0) as u64, lo.max(0) as u64, hi.max(0) as u64));
    }
    let mut q = db
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(|e| sqlite_error(path, e))?;
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
            ))
        })
        .map_err(|e| sqlite_error(path, e))?;
    let mut out = Vec::new();
    for row in rows {
        let (id, name, ty, format) = row.map_err(|e| sqlite_error(path, e))?;
        let (count, first_ns, last_ns) = stats.get(&id).copied().unwrap_or((0, 0, 0));
        out.push(Topic {
            name,
            message_type: ty,
            encoding: Encoding::from_mcap(&format),
            count,
            first_ns,
            last_ns,
        });
    }
    Ok(out)
}

fn read_sqlite(
    path: &Path,
    topics: &[Topic],
    wanted: &[&str],
    each: &mut TopicVisit,
) -> Result<(), RecordingError> {
    let db = open_sqlite(path)?;
    let mut names: BTreeMap<i64, String> = BTreeMap::new();
    {
        let mut q = db
            .prepare("SELECT id, name FROM topics")
            .map_err(|e| sqlite_error(path, e))?;
        let rows = q
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?)))
            .map_err(|e| sqlite_error(path, e))?;
        for row in rows {
            let (id, name) = row.map_err(|e| sqlite_error(path, e))?;
            if wanted.contains(&name.as_str()) && topics.iter().any(|t| t.name == name) {
                names.insert(id, name);
            }
        }
    }
    let mut q = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(|e| sqlite_error(path, e))?;
    let mut rows = q.query([]).map_err(|e| sqlite_error(path, e))?;
    while let Some(row) = rows.next().map_err(|e| sqlite_error(path, e))? {
        let id: i64 = row.get(0).map_err(|e| sqlite_error(path, e))?;
        let Some(name) = names.get(&id) else { continue };
        let t: i64 = row.get(1).map_err(|e| sqlite_error(path, e))?;
        let data = row.get_ref(2).map_err(|e| sqlite_error(path, e))?;
        let bytes = data.as_blob().map_err(|e| sqlite_error(path, e.into()))?;
        each(name, t.max(0) as u64, bytes)?;
    }
    Ok(())
}

fn ros1_error(path: &Path, what: &str, e: impl std::fmt::Display) -> RecordingError {
    RecordingError::Container {
        path: path.into(),
        why: format!("ROS 1 bag: {what}: {e}"),
    }
}

fn open_ros1(path: &Path) -> Result<rosbag::RosBag, RecordingError> {
    check_ros1_index(path)?;
    rosbag::RosBag::new(path).map_err(|e| ros1_error(path, "cannot open", e))
}

/// The rosbag crate slices the file at the header's `index_pos` without checking it, and panics
/// on a truncated bag: read that field first (the bag header record: a u32 length, then
/// `len name=value` fields).
fn check_ros1_index(path: &Path) -> Result<(), RecordingError> {
    let map = map_file(path)?;
    let magic = b"#ROSBAG V2.0\n";
    let bad = |why: String| ros1_error(path, "bag header", why);
    let body = map
        .get(magic.len()..)
        .ok_or_else(|| bad("the file ends inside the version line".into()))?;
    let u32_at = |b: &[u8], at: usize| {
        b.get(at..at + 4)
            .map(|x| u32::from_le_bytes([x[0], x[1], x[2], x[3]]) as usize)
    };
    let header_len = u32_at(body, 0).ok_or_else(|| bad("the file ends inside it".into()))?;
    let header = body
        .get(4..4 + header_len)
        .ok_or_else(|| bad("the file ends inside it".into()))?;
    let mut at = 0;
    let mut index_pos = None;
    while at < header.len() {
        let n = u32_at(header, at).ok_or_else(|| bad("a field runs past the header".into()))?;
        let field = header
            .get(at + 4..at + 4 + n)
            .ok_or_else(|| bad("a field runs past the header".into()))?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            if v.len() == 8 {
                let mut b = [0u8; 8];
                b.copy_from_slice(v);
                index_pos = Some(u64::from_le_bytes(b));
            }
        }
        at += 4 + n;
    }
    let index_pos = index_pos.ok_or_else(|| bad("no index_pos field".into()))?;
    let len = map.len() as u64;
    if index_pos == 0 {
        return Err(bad(
            "its index position is 0: the bag was not closed (reindex it with `rosbag reindex`)"
                .into(),
        ));
    }
    if index_pos >= len {
        return Err(bad(format!(
            "its index starts at byte {index_pos} but the file has {len} bytes: the bag is truncated (`rosbag reindex` may recover it)"
        )));
    }
    Ok(())
}

/// Connection id -> (topic, type).
fn ros1_connections(path: &Path) -> Result<BTreeMap<u32, (String, String)>, RecordingError> {
    let bag = open_ros1(path)?;
    let mut out = BTreeMap::new();
    for record in bag.index_records() {
        if let rosbag::IndexRecord::Connection(c) = record.map_err(|e| {
            ros1_error(
                path,
                "index section (the bag may be truncated or still open)",
                e,
            )
        })? {
            out.insert(c.id, (c.topic.to_string(), c.tp.to_string()));
        }
    }
    Ok(out)
}

fn read_ros1(path: &Path, each: &mut TopicVisit) -> Result<(), RecordingError> {
    let bag = open_ros1(path)?;
    let mut topics: BTreeMap<u32, String> = BTreeMap::new();
    let mut chunk_number = 0usize;
    for record in bag.chunk_records() {
        let record = record.map_err(|e| ros1_error(path, &format!("chunk {chunk_number}"), e))?;
        let rosbag::ChunkRecord::Chunk(chunk) = record else {
            continue;
        };
        for m in chunk.messages() {
            match m.map_err(|e| ros1_error(path, &format!("chunk {chunk_number}"), e))? {
                rosbag::MessageRecord::Connection(c) => {
                    topics.insert(c.id, c.topic.to_string());
                }
                rosbag::MessageRecord::MessageData(d) => {
                    let topic = topics.get(&d.conn_id).ok_or_else(|| {
                        ros1_error(
                            path,
                            &format!("chunk {chunk_number}"),
                            format!(
                                "message on connection {} before its connection record",
                                d.conn_id
                            ),
                        )
                    })?;
                    each(topic, d.time, d.data)?;
                }
            }
        }
        chunk_number += 1;
    }
    Ok(())
}
