//! Writes the twin's recordings as robot bags, so that the whole path can be tried without a
//! robot: a rosbag2 folder (MCAP storage, `metadata.yaml`) or a ROS 1 `.bag`.
//!
//! No crate writes ROS 1 bags (the `rosbag` crate reads them), so [`Ros1Bag`] writes format 2.0 by
//! hand: uncompressed chunks with their index records, then the connections and chunk infos the
//! header points at. ROS 1 message definitions and their MD5 sums are generated from the field
//! lists below, the way `genmsg` does (checked against rosbags in the tests).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use md5::Digest;
use serde::Serialize;

use super::messages::{Header2, PoseMsg, PoseWithCovariance, Quaternion, Time2, Vector3};
use crate::cold::Pose2;
use crate::fsio::AtomicOutput;
use crate::log::LogError;

/// Message types the twin's bags hold: (name without `/msg/`, fields as in the `.msg` file).
/// `Header` is ROS 1's (with `seq`) or ROS 2's, per format.
const TYPES: &[(&str, &str)] = &[
    ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data"),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
    ),
    ("geometry_msgs/PoseStamped", "std_msgs/Header header\ngeometry_msgs/Pose pose"),
    ("tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms"),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform",
    ),
    ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation"),
    ("geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose pose\nfloat64[36] covariance"),
    ("geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist twist\nfloat64[36] covariance"),
    ("geometry_msgs/Twist", "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular"),
    ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Quaternion", "float64 x\nfloat64 y\nfloat64 z\nfloat64 w"),
];

const ROS1_HEADER: &str = "uint32 seq\ntime stamp\nstring frame_id";
const ROS2_HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id";
const ROS2_TIME: &str = "int32 sec\nuint32 nanosec";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagFormat {
    /// A rosbag2 folder with MCAP storage.
    Ros2,
    /// A ROS 1 `.bag`.
    Ros1,
}

fn fields(ty: &str, format: BagFormat) -> &'static str {
    match (ty, format) {
        ("std_msgs/Header", BagFormat::Ros1) => ROS1_HEADER,
        ("std_msgs/Header", BagFormat::Ros2) => ROS2_HEADER,
        ("builtin_interfaces/Time", _) => ROS2_TIME,
        _ => TYPES.iter().find(|(n, _)| *n == ty).map_or("", |(_, f)| *f),
    }
}

/// The complex types a field list uses, in order of first use.
fn field_types(text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(|t| t.split('[').next().unwrap_or(t).to_string())
        .filter(|t| t.contains('/'))
        .collect()
}

/// The concatenated definition (main fields, then each dependency once after a line of `=`).
pub fn definition(ty: &str, format: BagFormat) -> String {
    let mut out = String::from(fields(ty, format));
    out.push('\n');
    let mut seen: Vec<String> = Vec::new();
    let mut stack: Vec<String> = field_types(fields(ty, format)).into_iter().rev().collect();
    while let Some(t) = stack.pop() {
        if seen.contains(&t) {
            continue;
        }
        let f = fields(&t, format);
        out.push_str(&"=".repeat(80));
        out.push_str(&format!("\nMSG: {t}\n{f}\n"));
        seen.push(t.clone());
        stack.extend(field_types(f).into_iter().rev());
    }
    out
}

/// ROS 1's MD5 of a type: over its fields, each complex type replaced by its own MD5.
pub fn ros1_md5(ty: &str) -> String {
    let text: Vec<String> = fields(ty, BagFormat::Ros1)
        .lines()
        .map(|l| {
            let mut parts = l.split_whitespace();
            let (t, name) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
            let base = t.split('[').next().unwrap_or(t);
            if base.contains('/') {
                format!("{} {name}", ros1_md5(base))
            } else {
                format!("{t} {name}")
            }
        })
        .collect();
    let digest = md5::Md5::digest(text.join("\n").as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

// ---- What the twin's bags hold ---------------------------------------------------------------

/// One message to write, in ROS terms.
pub enum BagMessage<'a> {
    CompressedImage {
        frame_id: &'a str,
        jpeg: &'a [u8],
    },
    Odometry {
        frame_id: &'a str,
        child: &'a str,
        pose: Pose2,
    },
    PoseStamped {
        frame_id: &'a str,
        pose: Pose2,
    },
    Transform {
        parent: &'a str,
        child: &'a str,
        pose: Pose2,
    },
}

impl BagMessage<'_> {
    pub fn message_type(&self) -> &'static str {
        match self {
            BagMessage::CompressedImage { .. } => "sensor_msgs/CompressedImage",
            BagMessage::Odometry { .. } => "nav_msgs/Odometry",
            BagMessage::PoseStamped { .. } => "geometry_msgs/PoseStamped",
            BagMessage::Transform { .. } => "tf2_msgs/TFMessage",
        }
    }
}

fn pose_msg(p: &Pose2) -> PoseMsg {
    PoseMsg {
        position: Vector3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        },
        orientation: Quaternion::of_heading(p.heading),
    }
}

#[derive(Serialize)]
struct CompressedImageOut<'a, H> {
    header: H,
    format: &'a str,
    #[serde(with = "serde_bytes")]
    data: &'a [u8],
}

#[derive(Serialize)]
struct TwistWithCovariance {
    twist: (Vector3, Vector3),
    covariance: super::messages::Covariance,
}

#[derive(Serialize)]
struct OdometryOut<'a, H> {
    header: H,
    child_frame_id: &'a str,
    pose: PoseWithCovariance,
    twist: TwistWithCovariance,
}

#[derive(Serialize)]
struct PoseStampedOut<H> {
    header: H,
    pose: PoseMsg,
}

#[derive(Serialize)]
struct TransformStampedOut<'a, H> {
    header: H,
    child_frame_id: &'a str,
    transform: (Vector3, Quaternion),
}

#[derive(Serialize)]
struct TfOut<'a, H> {
    transforms: Vec<TransformStampedOut<'a, H>>,
}

fn cdr_bytes<T: Serialize>(m: &T) -> Vec<u8> {
    // Plain numbers, strings and byte arrays into a Vec: this cannot fail.
    cdr::serialize::<_, _, cdr::CdrLe>(m, cdr::Infinite).unwrap_or_default()
}

/// The message as ROS 2 CDR.
fn ros2_bytes(m: &BagMessage, stamp_ns: u64) -> Vec<u8> {
    let header = |frame_id: &str| Header2 {
        stamp: Time2::from_nanos(stamp_ns),
        frame_id: frame_id.to_string(),
    };
    let zero = Vector3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    match m {
        BagMessage::CompressedImage { frame_id, jpeg } => cdr_bytes(&CompressedImageOut {
            header: header(frame_id),
            format: "jpeg",
            data: jpeg,
        }),
        BagMessage::Odometry {
            frame_id,
            child,
            pose,
        } => cdr_bytes(&OdometryOut {
            header: header(frame_id),
            child_frame_id: child,
            pose: PoseWithCovariance {
                pose: pose_msg(pose),
                covariance: [[0.0; 6]; 6],
            },
            twist: TwistWithCovariance {
                twist: (zero, zero),
                covariance: [[0.0; 6]; 6],
            },
        }),
        BagMessage::PoseStamped { frame_id, pose } => cdr_bytes(&PoseStampedOut {
            header: header(frame_id),
            pose: pose_msg(pose),
        }),
        BagMessage::Transform {
            parent,
            child,
            pose,
        } => cdr_bytes(&TfOut {
            transforms: vec![TransformStampedOut {
                header: header(parent),
                child_frame_id: child,
                transform: (
                    Vector3 {
                        x: pose.x,
                        y: pose.y,
                        z: 0.0,
                    },
                    Quaternion::of_heading(pose.heading),
                ),
            }],
        }),
    }
}

/// The message in ROS 1's serialisation: packed little-endian, strings and arrays with a u32
/// length (written by hand: no maintained crate writes it, and these four are a few lines each).
fn ros1_bytes(m: &BagMessage, stamp_ns: u64, seq: u32) -> Vec<u8> {
    let mut o = Vec::new();
    let string = |o: &mut Vec<u8>, s: &[u8]| {
        o.extend((s.len() as u32).to_le_bytes());
        o.extend(s);
    };
    let header = |o: &mut Vec<u8>, frame_id: &str| {
        o.extend(seq.to_le_bytes());
        o.extend(ros_time(stamp_ns));
        string(o, frame_id.as_bytes());
    };
    let f64s = |o: &mut Vec<u8>, v: &[f64]| {
        for x in v {
            o.extend(x.to_le_bytes());
        }
    };
    let pose = |o: &mut Vec<u8>, p: &Pose2| {
        let q = Quaternion::of_heading(p.heading);
        f64s(o, &[p.x, p.y, 0.0, q.x, q.y, q.z, q.w]);
    };
    match m {
        BagMessage::CompressedImage { frame_id, jpeg } => {
            header(&mut o, frame_id);
            string(&mut o, b"jpeg");
            string(&mut o, jpeg);
        }
        BagMessage::Odometry {
            frame_id,
            child,
            pose: p,
        } => {
            header(&mut o, frame_id);
            string(&mut o, child.as_bytes());
            pose(&mut o, p);
            f64s(&mut o, &[0.0; 36]);
            f64s(&mut o, &[0.0; 6]);
            f64s(&mut o, &[0.0; 36]);
        }
        BagMessage::PoseStamped { frame_id, pose: p } => {
            header(&mut o, frame_id);
            pose(&mut o, p);
        }
        BagMessage::Transform {
            parent,
            child,
            pose: p,
        } => {
            o.extend(1u32.to_le_bytes());
            header(&mut o, parent);
            string(&mut o, child.as_bytes());
            pose(&mut o, p);
        }
    }
    o
}

// ---- The two containers ----------------------------------------------------------------------

/// A bag being written; it appears at its path only when [`BagWriter::finish`] succeeds.
pub enum BagWriter {
    Ros2(Box<Rosbag2>),
    Ros1(Box<Ros1Bag>),
}

impl BagWriter {
    pub fn create(path: &Path, format: BagFormat) -> Result<Self, LogError> {
        Ok(match format {
            BagFormat::Ros2 => BagWriter::Ros2(Box::new(Rosbag2::create(path)?)),
            BagFormat::Ros1 => BagWriter::Ros1(Box::new(Ros1Bag::create(path)?)),
        })
    }

    pub fn write(&mut self, topic: &str, stamp_ns: u64, m: &BagMessage) -> Result<(), LogError> {
        match self {
            BagWriter::Ros2(w) => w.write(topic, stamp_ns, m),
            BagWriter::Ros1(w) => w.write(topic, stamp_ns, m),
        }
    }

    pub fn finish(self) -> Result<(), LogError> {
        match self {
            BagWriter::Ros2(w) => w.finish(),
            BagWriter::Ros1(w) => w.finish(),
        }
    }
}

/// A rosbag2 folder: `<name>_0.mcap` and the `metadata.yaml` ros2 bag and rosbags read.
pub struct Rosbag2 {
    folder: tempfile::TempDir,
    dest: PathBuf,
    file_name: String,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, (u16, &'static str, u64)>,
    sequence: u32,
    first: u64,
    last: u64,
}

impl Rosbag2 {
    fn create(path: &Path) -> Result<Self, LogError> {
        let parent = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let io = |source| LogError::Io {
            path: path.into(),
            source,
        };
        std::fs::create_dir_all(parent).map_err(io)?;
        let folder = tempfile::Builder::new()
            .prefix(".rosbag2.")
            .suffix(".partial")
            .tempdir_in(parent)
            .map_err(io)?;
        let stem = path
            .file_name()
            .map_or("bag".into(), |n| n.to_string_lossy().to_string());
        let file_name = format!("{stem}_0.mcap");
        let file = File::create(folder.path().join(&file_name)).map_err(io)?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("ros2")
            .library(concat!("omniloc ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| LogError::Mcap {
                path: path.into(),
                why: e.to_string(),
            })?;
        Ok(Self {
            folder,
            dest: path.into(),
            file_name,
            writer,
            channels: BTreeMap::new(),
            sequence: 0,
            first: u64::MAX,
            last: 0,
        })
    }

    fn err(&self, e: mcap::McapError) -> LogError {
        LogError::Mcap {
            path: self.dest.clone(),
            why: e.to_string(),
        }
    }

    fn write(&mut self, topic: &str, stamp_ns: u64, m: &BagMessage) -> Result<(), LogError> {
        let ty = m.message_type();
        let id = match self.channels.get_mut(topic) {
            Some((id, _, n)) => {
                *n += 1;
                *id
            }
            None => {
                let ros2_name = ty.replacen('/', "/msg/", 1);
                let schema = self
                    .writer
                    .add_schema(
                        &ros2_name,
                        "ros2msg",
                        definition(ty, BagFormat::Ros2).as_bytes(),
                    )
                    .map_err(|e| self.err(e))?;
                let id = self
                    .writer
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(|e| self.err(e))?;
                self.channels.insert(topic.to_string(), (id, ty, 1));
                id
            }
        };
        let data = ros2_bytes(m, stamp_ns);
        self.sequence += 1;
        self.first = self.first.min(stamp_ns);
        self.last = self.last.max(stamp_ns);
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: self.sequence,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| self.err(e))
    }

    fn finish(mut self) -> Result<(), LogError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        let io = |source| LogError::Io {
            path: self.dest.clone(),
            source,
        };
        let first = if self.first == u64::MAX {
            0
        } else {
            self.first
        };
        let total: u64 = self.channels.values().map(|c| c.2).sum();
        let mut yaml = format!(
            "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {first}\n  message_count: {total}\n  topics_with_message_count:\n",
            self.last.saturating_sub(first)
        );
        for (topic, (_, ty, n)) in &self.channels {
            yaml += &format!(
                "    - topic_metadata:\n        name: {topic}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles: ''\n        type_description_hash: ''\n      message_count: {n}\n",
                ty.replacen('/', "/msg/", 1)
            );
        }
        yaml += &format!(
            "  compression_format: ''\n  compression_mode: ''\n  relative_file_paths:\n    - {}\n  files:\n    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {first}\n      duration:\n        nanoseconds: {}\n      message_count: {total}\n  custom_data: ~\n  ros_distro: ''\n",
            self.file_name,
            self.file_name,
            self.last.saturating_sub(first)
        );
        std::fs::write(self.folder.path().join("metadata.yaml"), yaml).map_err(io)?;
        let Rosbag2 {
            folder,
            dest,
            writer,
            ..
        } = self;
        let mut inner = writer.into_inner();
        inner.flush().map_err(|source| LogError::Io {
            path: dest.clone(),
            source,
        })?;
        drop(inner);
        if dest.exists() {
            std::fs::remove_dir_all(&dest).map_err(|source| LogError::Io {
                path: dest.clone(),
                source,
            })?;
        }
        let kept = folder.keep();
        std::fs::rename(&kept, &dest).map_err(|source| LogError::Io { path: dest, source })
    }
}

/// A ROS 1 bag (format 2.0), uncompressed chunks of about 1 MiB.
pub struct Ros1Bag {
    out: AtomicOutput,
    file: BufWriter<File>,
    connections: Vec<(String, &'static str)>,
    chunk: Vec<u8>,
    /// Per connection in the current chunk: (time, offset) of each message.
    chunk_index: BTreeMap<u32, Vec<(u64, u32)>>,
    chunk_times: (u64, u64),
    chunk_infos: Vec<ChunkInfo>,
    sequence: u32,
}

/// A written chunk: its file position, first and last message time, per-connection counts.
type ChunkInfo = (u64, u64, u64, Vec<(u32, u32)>);

const CHUNK_BYTES: usize = 1 << 20;
const BAG_HEADER_BYTES: usize = 4096;

fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut f = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    f.extend(name.as_bytes());
    f.push(b'=');
    f.extend(value);
    f
}

fn record(header: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
    let h: Vec<u8> = header.concat();
    let mut r = (h.len() as u32).to_le_bytes().to_vec();
    r.extend(h);
    r.extend((data.len() as u32).to_le_bytes());
    r.extend(data);
    r
}

fn ros_time(ns: u64) -> [u8; 8] {
    let mut t = [0u8; 8];
    t[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    t[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    t
}

impl Ros1Bag {
    fn create(path: &Path) -> Result<Self, LogError> {
        let out = AtomicOutput::create(path)?;
        let mut file = out.writer()?;
        let io = |source| LogError::Io {
            path: path.into(),
            source,
        };
        file.write_all(b"#ROSBAG V2.0\n").map_err(io)?;
        // The header is written again at the end, when the index position is known.
        file.write_all(&[b' '; BAG_HEADER_BYTES]).map_err(io)?;
        Ok(Self {
            out,
            file,
            connections: Vec::new(),
            chunk: Vec::new(),
            chunk_index: BTreeMap::new(),
            chunk_times: (u64::MAX, 0),
            chunk_infos: Vec::new(),
            sequence: 0,
        })
    }

    fn io(&self, source: std::io::Error) -> LogError {
        LogError::Io {
            path: self.out.dest().to_path_buf(),
            source,
        }
    }

    fn connection_record(&self, conn: u32) -> Vec<u8> {
        let (topic, ty) = &self.connections[conn as usize];
        let data = [
            field("topic", topic.as_bytes()),
            field("type", ty.as_bytes()),
            field("md5sum", ros1_md5(ty).as_bytes()),
            field(
                "message_definition",
                definition(ty, BagFormat::Ros1).as_bytes(),
            ),
        ]
        .concat();
        record(
            &[
                field("op", &[0x07]),
                field("conn", &conn.to_le_bytes()),
                field("topic", topic.as_bytes()),
            ],
            &data,
        )
    }

    fn write(&mut self, topic: &str, stamp_ns: u64, m: &BagMessage) -> Result<(), LogError> {
        let ty = m.message_type();
        let conn = match self.connections.iter().position(|(t, _)| t == topic) {
            Some(c) => c as u32,
            None => {
                self.connections.push((topic.to_string(), ty));
                (self.connections.len() - 1) as u32
            }
        };
        if !self.chunk_index.contains_key(&conn) {
            let r = self.connection_record(conn);
            self.chunk.extend(r);
        }
        self.sequence += 1;
        let data = ros1_bytes(m, stamp_ns, self.sequence);
        let offset = self.chunk.len() as u32;
        self.chunk.extend(record(
            &[
                field("op", &[0x02]),
                field("conn", &conn.to_le_bytes()),
                field("time", &ros_time(stamp_ns)),
            ],
            &data,
        ));
        self.chunk_index
            .entry(conn)
            .or_default()
            .push((stamp_ns, offset));
        self.chunk_times = (
            self.chunk_times.0.min(stamp_ns),
            self.chunk_times.1.max(stamp_ns),
        );
        if self.chunk.len() >= CHUNK_BYTES {
            self.flush_chunk()?;
        }
        Ok(())
    }

    fn position(&mut self) -> Result<u64, LogError> {
        self.file.stream_position().map_err(|e| self.io(e))
    }

    fn flush_chunk(&mut self) -> Result<(), LogError> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let pos = self.position()?;
        let chunk = std::mem::take(&mut self.chunk);
        let r = record(
            &[
                field("op", &[0x05]),
                field("compression", b"none"),
                field("size", &(chunk.len() as u32).to_le_bytes()),
            ],
            &chunk,
        );
        self.file.write_all(&r).map_err(|e| self.io(e))?;
        let mut counts = Vec::new();
        for (conn, entries) in std::mem::take(&mut self.chunk_index) {
            let mut data = Vec::with_capacity(entries.len() * 12);
            for (t, off) in &entries {
                data.extend(ros_time(*t));
                data.extend(off.to_le_bytes());
            }
            let r = record(
                &[
                    field("op", &[0x04]),
                    field("ver", &1u32.to_le_bytes()),
                    field("conn", &conn.to_le_bytes()),
                    field("count", &(entries.len() as u32).to_le_bytes()),
                ],
                &data,
            );
            self.file.write_all(&r).map_err(|e| self.io(e))?;
            counts.push((conn, entries.len() as u32));
        }
        let (start, end) = self.chunk_times;
        self.chunk_infos.push((pos, start, end, counts));
        self.chunk_times = (u64::MAX, 0);
        Ok(())
    }

    fn finish(mut self) -> Result<(), LogError> {
        self.flush_chunk()?;
        let index_pos = self.position()?;
        for conn in 0..self.connections.len() as u32 {
            let r = self.connection_record(conn);
            self.file.write_all(&r).map_err(|e| self.io(e))?;
        }
        let chunk_count = self.chunk_infos.len();
        for (pos, start, end, counts) in std::mem::take(&mut self.chunk_infos) {
            let data: Vec<u8> = counts
                .iter()
                .flat_map(|(c, n)| c.to_le_bytes().into_iter().chain(n.to_le_bytes()))
                .collect();
            let r = record(
                &[
                    field("op", &[0x06]),
                    field("ver", &1u32.to_le_bytes()),
                    field("chunk_pos", &pos.to_le_bytes()),
                    field("start_time", &ros_time(start)),
                    field("end_time", &ros_time(end)),
                    field("count", &(counts.len() as u32).to_le_bytes()),
                ],
                &data,
            );
            self.file.write_all(&r).map_err(|e| self.io(e))?;
        }
        let header_fields = [
            field("op", &[0x03]),
            field("index_pos", &index_pos.to_le_bytes()),
            field("conn_count", &(self.connections.len() as u32).to_le_bytes()),
            field("chunk_count", &(chunk_count as u32).to_le_bytes()),
        ];
        let header_len: usize = header_fields.iter().map(Vec::len).sum();
        // Padded with spaces to 4096 bytes, lengths included, as the format asks.
        let pad = BAG_HEADER_BYTES - 8 - header_len;
        let header = record(&header_fields, &vec![b' '; pad]);
        self.file
            .seek(SeekFrom::Start(13))
            .map_err(|e| self.io(e))?;
        self.file.write_all(&header).map_err(|e| self.io(e))?;
        self.file.flush().map_err(|e| self.io(e))?;
        let Ros1Bag { out, file, .. } = self;
        drop(file);
        out.commit()?;
        Ok(())
    }
}

/// What [`cold_folder_to_bag`] wrote.
#[derive(Debug, Clone, Copy, Default)]
pub struct BagReport {
    pub images: usize,
    pub odometry: usize,
    pub bytes: u64,
}

/// Topics of the twin's bags.
pub const BAG_CAMERA_TOPIC: &str = "/camera/image/compressed";
pub const BAG_ODOMETRY_TOPIC: &str = "/odom";
pub const BAG_TRUTH_TOPIC: &str = "/ground_truth/pose";

/// Writes a COLD-layout folder (as `simulate` renders it) as a bag: the JPEGs on
/// `/camera/image/compressed`, odometry on `/odom`, ground truth on `/ground_truth/pose` and as
/// `/tf` (map -> base_link), the camera's mount on `/tf_static` (base_link -> omni_cam).
pub fn cold_folder_to_bag(
    folder: &Path,
    output: &Path,
    format: BagFormat,
) -> Result<BagReport, crate::recording::RecordingError> {
    use crate::cold::{self, ImageName, SequenceFolder};
    let seq = SequenceFolder::open(folder)?;
    let mut images: Vec<(ImageName, PathBuf)> = Vec::new();
    for path in seq.image_files()? {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let parsed =
            ImageName::parse(name).map_err(|why| crate::recording::RecordingError::Container {
                path: path.clone(),
                why: format!("image name does not parse: {why}"),
            })?;
        images.push((parsed, path));
    }
    images.sort_by_key(|(n, _)| n.time);
    let odometry = match &seq.odometry {
        Some(p) => cold::read_odometry(p)?,
        None => Vec::new(),
    };
    let mut w = BagWriter::create(output, format)?;
    let mut report = BagReport::default();
    if let Some((first, _)) = images.first() {
        w.write(
            "/tf_static",
            first.time.nanos(),
            &BagMessage::Transform {
                parent: "base_link",
                child: "omni_cam",
                pose: Pose2::default(),
            },
        )?;
    }
    let odometry_message = |s: &cold::OdometrySample| BagMessage::Odometry {
        frame_id: "odom",
        child: "base_link",
        pose: s.pose,
    };
    let mut odom = odometry.iter().peekable();
    for (name, path) in &images {
        let t = name.time.nanos();
        while let Some(s) = odom.next_if(|s| s.time.nanos() <= t) {
            w.write(BAG_ODOMETRY_TOPIC, s.time.nanos(), &odometry_message(s))?;
            report.odometry += 1;
        }
        let jpeg = std::fs::read(path).map_err(|source| crate::recording::RecordingError::Io {
            path: path.clone(),
            source,
        })?;
        w.write(
            BAG_CAMERA_TOPIC,
            t,
            &BagMessage::CompressedImage {
                frame_id: "omni_cam",
                jpeg: &jpeg,
            },
        )?;
        w.write(
            BAG_TRUTH_TOPIC,
            t,
            &BagMessage::PoseStamped {
                frame_id: "map",
                pose: name.pose,
            },
        )?;
        w.write(
            "/tf",
            t,
            &BagMessage::Transform {
                parent: "map",
                child: "base_link",
                pose: name.pose,
            },
        )?;
        report.images += 1;
        report.bytes += jpeg.len() as u64;
    }
    for s in odom {
        w.write(BAG_ODOMETRY_TOPIC, s.time.nanos(), &odometry_message(s))?;
        report.odometry += 1;
    }
    w.finish()?;
    Ok(report)
}
