//! omniloc's logs: MCAP files with zstd-compressed, indexed chunks and well-known schemas.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/omni/image` | `foxglove.CompressedImage` (protobuf) | the omnidirectional JPEG, bytes untouched |
//! | `/ground_truth/pose` | `foxglove.PoseInFrame` (protobuf), frame `map` | laser ground truth from the image name |
//! | `/place/label` | `omniloc.PlaceLabel` (JSON Schema) | room label and the original file name |
//! | `/odometry/pose` | `foxglove.PoseInFrame` (protobuf), frame `odom` | wheel odometry from `odom.tdf` |
//! | `/omniloc/log_info` | `omniloc.LogInfo` (JSON Schema) | lab, condition, calibration; also metadata `omniloc.log_info` |
//! | `/omniloc/descriptor` | `omniloc.Descriptor` (JSON Schema) | one global descriptor per image (descriptor logs) |
//!
//! Log time is the image's timestamp. [`Log::open`] reads the summary only; [`Log::frames`] streams.

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use foxglove::schemas::{CompressedImage, Pose, PoseInFrame, Quaternion, Vector3};
use foxglove::{Decode, Encode};
use serde::{Deserialize, Serialize};

use crate::cold::{Calibration, ColdTime, OdometrySample, Pose2, SequenceFacts};
use crate::fsio::{AtomicOutput, OutputError};

pub const IMAGE_TOPIC: &str = "/omni/image";
pub const POSE_TOPIC: &str = "/ground_truth/pose";
pub const LABEL_TOPIC: &str = "/place/label";
pub const ODOMETRY_TOPIC: &str = "/odometry/pose";
pub const INFO_TOPIC: &str = "/omniloc/log_info";
pub const DESCRIPTOR_TOPIC: &str = "/omniloc/descriptor";
pub const ESTIMATE_TOPIC: &str = "/omniloc/estimate";
pub const ESTIMATE_POSE_TOPIC: &str = "/omniloc/estimate/pose";
/// Name of the MCAP metadata record of an estimates log (map, method, inputs).
pub const ESTIMATES_METADATA: &str = "omniloc.estimates";
/// Name of the MCAP metadata record holding [`LogInfo`].
pub const INFO_METADATA: &str = "omniloc.log_info";
/// Name of the MCAP metadata record holding the descriptor configuration of a descriptor log.
pub const DESCRIPTOR_METADATA: &str = "omniloc.descriptor";
/// Version of the topic/schema layout above; readers refuse logs of a newer one.
pub const FORMAT_VERSION: u32 = 1;

const PLACE_LABEL_SCHEMA: &[u8] = include_bytes!("../../schemas/omniloc.PlaceLabel.json");
const LOG_INFO_SCHEMA: &[u8] = include_bytes!("../../schemas/omniloc.LogInfo.json");
const DESCRIPTOR_SCHEMA: &[u8] = include_bytes!("../../schemas/omniloc.Descriptor.json");
const ESTIMATE_SCHEMA: &[u8] = include_bytes!("../../schemas/omniloc.Estimate.json");

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{path}: {why}")]
    Mcap { path: PathBuf, why: String },
    #[error("{path}: record {record} (topic {topic}, log time {log_time} ns): {why}")]
    Record {
        path: PathBuf,
        record: usize,
        topic: String,
        log_time: u64,
        why: String,
    },
    #[error("{path}: {why}")]
    Layout { path: PathBuf, why: String },
}

/// Per-log facts, written once per log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogInfo {
    pub format_version: u32,
    pub facts: SequenceFacts,
    pub calibration: Calibration,
    pub frames: usize,
    #[serde(default)]
    pub source_folders: Vec<String>,
    /// How the calibration was estimated from the images, when no file or flags gave it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_estimated: Option<String>,
    /// The estimated ring's one-sigma uncertainty, with `calibration_estimated`: what a map
    /// weighs when it asks whether this recording is its camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_uncertainty: Option<crate::cold::RingUncertainty>,
    /// Where a log ingested from a bag or MCAP recording came from (absent for COLD folders).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingSource>,
}

/// Where ground truth comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TruthSource {
    Topic { topic: String },
    Tf { parent: String, child: String },
    None,
}

/// Where a log made from a recording came from; in `omniloc.log_info`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingSource {
    pub recording: String,
    pub container: String,
    pub camera_topic: String,
    pub truth: TruthSource,
    /// The frame the poses are in (the map frame).
    pub pose_frame: String,
    pub odometry_topic: Option<String>,
    pub max_pose_gap_s: f64,
    pub rooms: Option<String>,
    pub images: usize,
    pub frames_with_truth: usize,
    pub frames_without_truth: usize,
    /// Frames with truth whose pose is in no room of the plan.
    pub frames_outside_rooms: usize,
    /// Images that were not JPEG (PNG or raw) and were encoded as JPEG at quality 95.
    pub images_reencoded: usize,
}

/// One omnidirectional image with its ground truth, as later stages see it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Position in the log, from 0.
    pub index: usize,
    pub time: ColdTime,
    pub image_name: String,
    pub jpeg: Vec<u8>,
    /// Ground truth; meaningless when `truth` is false.
    pub pose: Pose2,
    /// Room label; empty where the recording has no rooms (or the pose is in none).
    pub room: String,
    /// Whether `pose` is ground truth: false for images of a recording with no pose near their
    /// time, which localize without truth and stay out of maps.
    pub truth: bool,
}

/// One row of a descriptor log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DescriptorRecord {
    pub timestamp: JsonTime,
    pub image_name: String,
    pub room: String,
    pub pose: Pose2,
    pub values: Vec<f32>,
    /// As [`Frame::truth`]; absent (true) in logs of images that all have ground truth.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub truth: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct JsonTime {
    pub sec: u64,
    pub nsec: u32,
}

impl From<ColdTime> for JsonTime {
    fn from(t: ColdTime) -> Self {
        Self {
            sec: t.sec,
            nsec: t.usec * 1000,
        }
    }
}

impl JsonTime {
    pub fn nanos(&self) -> u64 {
        self.sec * 1_000_000_000 + u64::from(self.nsec)
    }
}

#[derive(Serialize, Deserialize)]
struct PlaceLabel {
    timestamp: JsonTime,
    image_name: String,
    room: String,
    /// False for an image of a recording that has no ground truth at its time (no pose message
    /// then); absent, and so true, in every other log.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    truth: bool,
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

fn foxglove_time(t: ColdTime) -> foxglove::schemas::Timestamp {
    // COLD times are Unix seconds of 2006; u32 seconds last until 2106.
    foxglove::schemas::Timestamp::new(t.sec.min(u64::from(u32::MAX)) as u32, t.usec * 1000)
}

fn pose_message(t: ColdTime, frame_id: &str, p: &Pose2) -> PoseInFrame {
    let half = p.heading / 2.0;
    PoseInFrame {
        timestamp: Some(foxglove_time(t)),
        frame_id: frame_id.to_string(),
        pose: Some(Pose {
            position: Some(Vector3 {
                x: p.x,
                y: p.y,
                z: 0.0,
            }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: half.sin(),
                w: half.cos(),
            }),
        }),
    }
}

fn pose_from_message(m: &PoseInFrame) -> Option<Pose2> {
    let pose = m.pose.as_ref()?;
    let pos = pose.position.as_ref()?;
    let q = pose.orientation.as_ref()?;
    // Planar robot: rotation about z only, heading = 2 atan2(qz, qw), wrapped to (-pi, pi].
    let mut heading = 2.0 * q.z.atan2(q.w);
    if heading > std::f64::consts::PI {
        heading -= 2.0 * std::f64::consts::PI;
    } else if heading <= -std::f64::consts::PI {
        heading += 2.0 * std::f64::consts::PI;
    }
    Some(Pose2 {
        x: pos.x,
        y: pos.y,
        heading,
    })
}

fn encode<T: Encode>(m: &T) -> Vec<u8> {
    let mut buf = Vec::with_capacity(m.encoded_len().unwrap_or(256));
    // Encoding into a growable Vec cannot run out of space.
    let _ = m.encode(&mut buf);
    buf
}

/// Writes an omniloc log; the file appears only when [`LogWriter::finish`] succeeds.
pub struct LogWriter {
    out: AtomicOutput,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    first_time: Option<u64>,
}

impl LogWriter {
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let out = AtomicOutput::create(path)?;
        let w = out.writer()?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("omniloc ", env!("CARGO_PKG_VERSION")))
            // About mcap's default (768 KiB): a damaged chunk skipped under `--skip-bad` costs ~20 frames
            // of a 640x480 tour, and chunks stay big enough for zstd and for the chunk index.
            .chunk_size(Some(1 << 20))
            // JPEG payloads do not compress; level 1 keeps the zstd chunks (other readers expect
            // them) at a fraction of level 3's cost, and descriptor JSON still shrinks ~3x.
            .compression_level(1)
            // zstd's own workers: the default counts physical cores, which is 1 on 2-vCPU machines.
            // With one worker or more, zstd's output does not depend on how many (logs stay
            // byte-identical across machines; tested).
            .compression_threads(std::thread::available_parallelism().map_or(1, |n| n.get() as u32))
            .create(w)
            .map_err(|e| LogError::Mcap {
                path: path.into(),
                why: e.to_string(),
            })?;
        Ok(Self {
            out,
            writer,
            channels: BTreeMap::new(),
            sequence: 0,
            first_time: None,
        })
    }

    /// A record that does not serialise (never expected: plain data).
    fn json_err(&self, e: serde_json::Error) -> LogError {
        LogError::Mcap {
            path: self.out.dest().to_path_buf(),
            why: format!("a record does not serialise: {e}"),
        }
    }

    fn mcap_err(&self, e: mcap::McapError) -> LogError {
        LogError::Mcap {
            path: self.out.dest().to_path_buf(),
            why: e.to_string(),
        }
    }

    fn channel(
        &mut self,
        topic: &'static str,
        schema: (&str, &str, &[u8]),
        encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, LogError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = self
            .writer
            .add_schema(schema.0, schema.1, schema.2)
            .map_err(|e| self.mcap_err(e))?;
        let id = self
            .writer
            .add_channel(schema_id, topic, encoding, metadata)
            .map_err(|e| self.mcap_err(e))?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    fn foxglove_channel<T: Encode>(&mut self, topic: &'static str) -> Result<u16, LogError> {
        let schema = T::get_schema().ok_or_else(|| LogError::Mcap {
            path: self.out.dest().to_path_buf(),
            why: format!("no schema for {topic}"),
        })?;
        self.channel(
            topic,
            (&schema.name, &schema.encoding, &schema.data),
            "protobuf",
            &BTreeMap::new(),
        )
    }

    fn put(&mut self, channel_id: u16, log_time: u64, data: &[u8]) -> Result<(), LogError> {
        self.sequence += 1;
        self.first_time.get_or_insert(log_time);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_err(e))
    }

    /// Writes one image with its pose and label, all at the image's time.
    pub fn write_frame(
        &mut self,
        time: ColdTime,
        image_name: &str,
        jpeg: &[u8],
        pose: &Pose2,
        room: &str,
    ) -> Result<(), LogError> {
        self.write_labelled_image(time, image_name, jpeg, Some((pose, room)))
    }

    /// Writes one image that has no ground truth: its label says so, and no pose is written.
    pub fn write_frame_without_truth(
        &mut self,
        time: ColdTime,
        image_name: &str,
        jpeg: &[u8],
    ) -> Result<(), LogError> {
        self.write_labelled_image(time, image_name, jpeg, None)
    }

    fn write_labelled_image(
        &mut self,
        time: ColdTime,
        image_name: &str,
        jpeg: &[u8],
        truth: Option<(&Pose2, &str)>,
    ) -> Result<(), LogError> {
        let label_ch = self.channel(
            LABEL_TOPIC,
            ("omniloc.PlaceLabel", "jsonschema", PLACE_LABEL_SCHEMA),
            "json",
            &BTreeMap::new(),
        )?;
        let pose_ch = match truth {
            Some(_) => Some(self.foxglove_channel::<PoseInFrame>(POSE_TOPIC)?),
            None => None,
        };
        let image_ch = self.foxglove_channel::<CompressedImage>(IMAGE_TOPIC)?;
        let t = time.nanos();
        let label = PlaceLabel {
            timestamp: time.into(),
            image_name: image_name.to_string(),
            room: truth.map_or(String::new(), |(_, room)| room.to_string()),
            truth: truth.is_some(),
        };
        let label = serde_json::to_vec(&label).map_err(|e| self.json_err(e))?;
        self.put(label_ch, t, &label)?;
        if let (Some(ch), Some((pose, _))) = (pose_ch, truth) {
            self.put(ch, t, &encode(&pose_message(time, "map", pose)))?;
        }
        let image = CompressedImage {
            timestamp: Some(foxglove_time(time)),
            frame_id: "omni_cam".into(),
            data: jpeg.to_vec().into(),
            format: "jpeg".into(),
        };
        self.put(image_ch, t, &encode(&image))
    }

    pub fn write_odometry(&mut self, sample: &OdometrySample) -> Result<(), LogError> {
        let ch = self.foxglove_channel::<PoseInFrame>(ODOMETRY_TOPIC)?;
        self.put(
            ch,
            sample.time.nanos(),
            &encode(&pose_message(sample.time, "odom", &sample.pose)),
        )
    }

    /// Writes one descriptor; the channel's metadata carries the descriptor configuration (JSON).
    pub fn write_descriptor(
        &mut self,
        record: &DescriptorRecord,
        config_json: &str,
    ) -> Result<(), LogError> {
        let meta = BTreeMap::from([("descriptor_config".to_string(), config_json.to_string())]);
        let ch = self.channel(
            DESCRIPTOR_TOPIC,
            ("omniloc.Descriptor", "jsonschema", DESCRIPTOR_SCHEMA),
            "json",
            &meta,
        )?;
        let data = serde_json::to_vec(record).map_err(|e| LogError::Mcap {
            path: self.out.dest().to_path_buf(),
            why: e.to_string(),
        })?;
        self.put(ch, record.timestamp.nanos(), &data)
    }

    /// Writes one estimate (JSON, `omniloc.Estimate`) with its pose as a `foxglove.PoseInFrame`
    /// and, when known, the ground truth beside it, all at the image's time.
    pub fn write_estimate(
        &mut self,
        time: JsonTime,
        estimate_json: &[u8],
        pose: &Pose2,
        truth: Option<&Pose2>,
    ) -> Result<(), LogError> {
        let ch = self.channel(
            ESTIMATE_TOPIC,
            ("omniloc.Estimate", "jsonschema", ESTIMATE_SCHEMA),
            "json",
            &BTreeMap::new(),
        )?;
        let t = time.nanos();
        let cold = ColdTime::from_nanos(t);
        self.put(ch, t, estimate_json)?;
        let pose_ch = self.foxglove_channel::<PoseInFrame>(ESTIMATE_POSE_TOPIC)?;
        self.put(pose_ch, t, &encode(&pose_message(cold, "map", pose)))?;
        if let Some(truth) = truth {
            let truth_ch = self.foxglove_channel::<PoseInFrame>(POSE_TOPIC)?;
            self.put(truth_ch, t, &encode(&pose_message(cold, "map", truth)))?;
        }
        Ok(())
    }

    /// Adds a metadata record (string map).
    pub fn write_metadata(
        &mut self,
        name: &str,
        fields: BTreeMap<String, String>,
    ) -> Result<(), LogError> {
        let m = mcap::records::Metadata {
            name: name.to_string(),
            metadata: fields,
        };
        self.writer.write_metadata(&m).map_err(|e| self.mcap_err(e))
    }

    /// Writes the per-log facts (message and metadata record), closes the file and renames it into place.
    pub fn finish(mut self, info: &LogInfo) -> Result<(), LogError> {
        let json = serde_json::to_string(info).map_err(|e| self.json_err(e))?;
        let ch = self.channel(
            INFO_TOPIC,
            ("omniloc.LogInfo", "jsonschema", LOG_INFO_SCHEMA),
            "json",
            &BTreeMap::new(),
        )?;
        let t = self.first_time.unwrap_or(0);
        self.put(ch, t, json.as_bytes())?;
        let metadata = info_metadata(info).map_err(|e| self.json_err(e))?;
        self.write_metadata(INFO_METADATA, metadata)?;
        self.writer.finish().map_err(|e| self.mcap_err(e))?;
        let LogWriter { out, writer, .. } = self;
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|source| LogError::Io {
            path: out.dest().to_path_buf(),
            source,
        })?;
        drop(inner);
        out.commit()?;
        Ok(())
    }
}

fn info_metadata(info: &LogInfo) -> Result<BTreeMap<String, String>, serde_json::Error> {
    fn j<T: Serialize>(v: &T) -> Result<String, serde_json::Error> {
        serde_json::to_string(v)
    }
    let mut m = BTreeMap::from([
        ("format_version".into(), info.format_version.to_string()),
        ("facts".into(), j(&info.facts)?),
        ("calibration".into(), j(&info.calibration)?),
        ("frames".into(), info.frames.to_string()),
        ("source_folders".into(), j(&info.source_folders)?),
    ]);
    if let Some(how) = &info.calibration_estimated {
        m.insert("calibration_estimated".into(), how.clone());
    }
    if let Some(u) = &info.calibration_uncertainty {
        m.insert("calibration_uncertainty".into(), j(u)?);
    }
    if let Some(source) = &info.recording {
        m.insert("recording".into(), j(source)?);
    }
    Ok(m)
}

fn info_from_metadata(m: &BTreeMap<String, String>) -> Result<LogInfo, String> {
    let get = |k: &str| {
        m.get(k)
            .ok_or_else(|| format!("metadata {INFO_METADATA} has no field {k:?}"))
    };
    let parse = |k: &str| -> Result<serde_json::Value, String> {
        serde_json::from_str(get(k)?).map_err(|e| format!("metadata field {k:?}: {e}"))
    };
    let value = serde_json::json!({
        "format_version": parse("format_version")?,
        "facts": parse("facts")?,
        "calibration": parse("calibration")?,
        "frames": parse("frames")?,
        "source_folders": m.get("source_folders").map(|_| parse("source_folders")).transpose()?.unwrap_or(serde_json::json!([])),
        "calibration_estimated": m.get("calibration_estimated"),
        "calibration_uncertainty": m.get("calibration_uncertainty").map(|_| parse("calibration_uncertainty")).transpose()?,
        "recording": m.get("recording").map(|_| parse("recording")).transpose()?,
    });
    serde_json::from_value(value).map_err(|e| format!("metadata {INFO_METADATA}: {e}"))
}

/// How a log is read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Read chunk by chunk through the summary's chunk index and pass over a chunk that fails
    /// its CRC or does not decompress (warned and counted, see [`Log::skipped_chunks`]) instead
    /// of refusing the log. The summary must be intact: it is what says where the chunks are.
    pub skip_bad: bool,
}

/// A damaged chunk passed over under [`ReadOptions::skip_bad`]; nothing of it was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedChunk {
    /// Position among the log's chunks, from 1.
    pub number: usize,
    /// Byte offset of the chunk record in the file.
    pub offset: u64,
    /// Log times of its first and last message (from the chunk index), in nanoseconds.
    pub start_time: u64,
    pub end_time: u64,
    /// Messages in it, where its message indexes could be read.
    pub messages: Option<usize>,
    pub why: String,
}

impl SkippedChunk {
    /// One warning line naming the file, the chunk and what was lost.
    pub fn warning(&self, path: &Path) -> String {
        let what = match self.messages {
            Some(n) => format!("{n} messages"),
            None => "its messages".to_string(),
        };
        format!(
            "{}: chunk {} at byte {} (log time {:.3} to {:.3} s): {}; skipped with {what} (`skip_bad`)",
            path.display(),
            self.number,
            self.offset,
            self.start_time as f64 * 1e-9,
            self.end_time as f64 * 1e-9,
            self.why
        )
    }
}

/// An omniloc log opened for reading. Opening reads the summary section only.
pub struct Log {
    path: PathBuf,
    info: Option<LogInfo>,
    topics: BTreeMap<String, String>,
    descriptor_config: Option<String>,
    message_count: u64,
    without_crcs: bool,
    /// The mapped file and its summary: for reading chunk by chunk, and for finding the chunk
    /// a streaming read failed in.
    indexed: Indexed,
    skip_bad: bool,
    skipped: Arc<Mutex<BTreeMap<u64, SkippedChunk>>>,
}

impl Log {
    pub fn open(path: &Path) -> Result<Self, LogError> {
        Self::open_with(path, ReadOptions::default())
    }

    pub fn open_with(path: &Path, options: ReadOptions) -> Result<Self, LogError> {
        let io = |source| LogError::Io {
            path: path.into(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        // The summary sits at the end of the file; mapping it reads only the pages touched.
        // SAFETY: the file is opened read-only and omniloc never writes a log in place (atomic renames).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        let bad = |why: String| LogError::Mcap {
            path: path.into(),
            why,
        };
        if map.len() < 8 || &map[..8] != mcap::MAGIC {
            return Err(bad("not an MCAP file (no MCAP magic at the start)".into()));
        }
        let summary = mcap::read::Summary::read(&map)
            .map_err(|e| bad(format!("truncated or corrupt MCAP file: {e}")))?
            .ok_or_else(|| {
                bad("MCAP file has no summary section (was it written to the end?)".into())
            })?;
        let mut topics = BTreeMap::new();
        let mut descriptor_config = None;
        for ch in summary.channels.values() {
            let schema = ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            if ch.topic == DESCRIPTOR_TOPIC {
                descriptor_config = ch.metadata.get("descriptor_config").cloned();
            }
            topics.insert(ch.topic.clone(), schema);
        }
        let mut info = None;
        for index in &summary.metadata_indexes {
            if index.name == INFO_METADATA {
                let m = mcap::read::metadata(&map, index)
                    .map_err(|e| bad(format!("metadata {INFO_METADATA}: {e}")))?;
                info = Some(info_from_metadata(&m.metadata).map_err(bad)?);
            }
        }
        if let Some(i) = &info {
            if i.format_version > FORMAT_VERSION {
                return Err(LogError::Layout {
                    path: path.into(),
                    why: format!(
                        "log format version {} is newer than this omniloc reads ({FORMAT_VERSION})",
                        i.format_version
                    ),
                });
            }
        }
        let message_count = summary.stats.as_ref().map(|s| s.message_count).unwrap_or(0);
        // The footer's summary CRC is 0 when the writer computed none: such a writer (other tools
        // can be told to skip them) leaves every chunk CRC 0 too, and the reader has nothing to
        // verify.
        let footer = mcap::read::footer(&map).map_err(|e| bad(format!("MCAP footer: {e}")))?;
        let without_crcs = footer.summary_crc == 0 && !summary.chunk_indexes.is_empty();
        // Chunk by chunk needs a chunk index to trust; without one the log is streamed, and
        // damage is refused as usual.
        let skip_bad = options.skip_bad && !summary.chunk_indexes.is_empty();
        if skip_bad {
            verify_summary_crc(&map, &footer).map_err(bad)?;
        }
        Ok(Self {
            path: path.into(),
            info,
            topics,
            descriptor_config,
            message_count,
            without_crcs,
            indexed: Indexed {
                map: Arc::new(map),
                summary: Arc::new(summary),
            },
            skip_bad,
            skipped: Arc::default(),
        })
    }

    /// The damaged chunks passed over so far by this log's readers (under
    /// [`ReadOptions::skip_bad`]), each once however many passes read the log, in file order.
    pub fn skipped_chunks(&self) -> Vec<SkippedChunk> {
        self.skipped
            .lock()
            .map(|m| m.values().cloned().collect())
            .unwrap_or_default()
    }

    /// The warnings to print after reading: no CRCs, and each skipped chunk.
    pub fn read_warnings(&self) -> Vec<String> {
        self.unverified_warning()
            .into_iter()
            .chain(self.skipped_chunks().iter().map(|c| c.warning(&self.path)))
            .collect()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of messages of all topics (from the statistics record).
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// Whether the log has a channel on `topic` (a log with no messages of a kind has none).
    pub fn has_topic(&self, topic: &str) -> bool {
        self.topics.contains_key(topic)
    }

    /// The per-log facts; an error if the log is not an omniloc image log.
    pub fn info(&self) -> Result<&LogInfo, LogError> {
        self.info.as_ref().ok_or_else(|| LogError::Layout {
            path: self.path.clone(),
            why: format!("no {INFO_METADATA} metadata record: not a log written by omniloc ingest"),
        })
    }

    /// A warning for a log written without CRCs (MCAP's CRC 0: "not computed"): it is read, but
    /// damage in it cannot be detected.
    pub fn unverified_warning(&self) -> Option<String> {
        self.without_crcs.then(|| {
            format!(
                "{}: written without CRCs (a CRC of 0 means not computed, as some MCAP writers are set up): read as is, damage in it cannot be detected",
                self.path.display()
            )
        })
    }

    fn expect_topic(&self, topic: &str, schema: &str) -> Result<(), LogError> {
        match self.topics.get(topic) {
            Some(s) if s == schema => Ok(()),
            Some(s) => Err(LogError::Layout {
                path: self.path.clone(),
                why: format!("topic {topic} has schema {s:?}, expected {schema:?}"),
            }),
            None => Err(LogError::Layout {
                path: self.path.clone(),
                why: format!(
                    "no topic {topic} (topics: {})",
                    self.topics.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            }),
        }
    }

    fn messages(&self) -> Result<RecordReader, LogError> {
        if self.skip_bad {
            return Ok(RecordReader {
                path: self.path.clone(),
                source: Source::Chunks(ChunkSource {
                    order: self.indexed.chunk_order(),
                    indexed: self.indexed.clone(),
                    next: 0,
                    ready: VecDeque::new(),
                    skipped: self.skipped.clone(),
                }),
                record: 0,
                gap: false,
            });
        }
        let file = File::open(&self.path).map_err(|source| LogError::Io {
            path: self.path.clone(),
            source,
        })?;
        let size = file.metadata().map_or(u64::MAX, |m| m.len());
        // Verify what the format can: every chunk's CRC as it is decompressed, the data section's
        // CRC at its end; no record may claim more bytes than the file has. (A CRC of 0 means "not
        // computed" in MCAP and is skipped by the reader.)
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(usize::try_from(size).unwrap_or(usize::MAX));
        Ok(RecordReader {
            path: self.path.clone(),
            source: Source::Stream(
                Box::new(mcap::io::MessageReader::new_with_options(
                    BufReader::with_capacity(1 << 20, file),
                    options,
                )),
                self.indexed.clone(),
            ),
            record: 0,
            gap: false,
        })
    }

    /// Streams the images with pose and label, in log order. Memory stays at one chunk.
    pub fn frames(&self) -> Result<Frames, LogError> {
        self.info()?;
        self.expect_topic(IMAGE_TOPIC, "foxglove.CompressedImage")?;
        self.expect_topic(POSE_TOPIC, "foxglove.PoseInFrame")?;
        self.expect_topic(LABEL_TOPIC, "omniloc.PlaceLabel")?;
        Ok(Frames {
            reader: self.messages()?,
            pending: None,
            index: 0,
        })
    }

    /// Streams the odometry samples.
    pub fn odometry(
        &self,
    ) -> Result<impl Iterator<Item = Result<OdometrySample, LogError>>, LogError> {
        let reader = self.messages()?;
        Ok(reader.filter_map(|r| match r {
            Err(e) => Some(Err(e)),
            Ok(m) if &*m.topic == ODOMETRY_TOPIC => Some(
                PoseInFrame::decode(&m.data[..])
                    .ok()
                    .and_then(|p| pose_from_message(&p))
                    .map(|pose| OdometrySample {
                        time: ColdTime::from_nanos(m.log_time),
                        pose,
                    })
                    .ok_or_else(|| m.error("not a foxglove.PoseInFrame with a pose")),
            ),
            Ok(_) => None,
        }))
    }

    /// The descriptor configuration (JSON) of a descriptor log.
    /// The fields of the MCAP metadata record `name` (e.g. [`ESTIMATES_METADATA`]), if the log has one.
    pub fn metadata(&self, name: &str) -> Result<Option<BTreeMap<String, String>>, LogError> {
        for index in &self.indexed.summary.metadata_indexes {
            if index.name == name {
                let m =
                    mcap::read::metadata(&self.indexed.map, index).map_err(|e| LogError::Mcap {
                        path: self.path.clone(),
                        why: format!("metadata {name}: {e}"),
                    })?;
                return Ok(Some(m.metadata));
            }
        }
        Ok(None)
    }

    pub fn descriptor_config(&self) -> Result<&str, LogError> {
        self.expect_topic(DESCRIPTOR_TOPIC, "omniloc.Descriptor")?;
        self.descriptor_config
            .as_deref()
            .ok_or_else(|| LogError::Layout {
                path: self.path.clone(),
                why: format!("channel {DESCRIPTOR_TOPIC} has no descriptor_config metadata"),
            })
    }

    /// Streams the JSON messages of an estimates log (`omniloc.Estimate`), as `T`.
    pub fn estimates<T: serde::de::DeserializeOwned>(
        &self,
    ) -> Result<impl Iterator<Item = Result<T, LogError>>, LogError> {
        self.expect_topic(ESTIMATE_TOPIC, "omniloc.Estimate")?;
        let reader = self.messages()?;
        Ok(reader.filter_map(|r| match r {
            Err(e) => Some(Err(e)),
            Ok(m) if &*m.topic == ESTIMATE_TOPIC => Some(
                serde_json::from_slice::<T>(&m.data)
                    .map_err(|e| m.error(&format!("not an omniloc.Estimate: {e}"))),
            ),
            Ok(_) => None,
        }))
    }

    /// Streams the descriptors of a descriptor log.
    pub fn descriptors(
        &self,
    ) -> Result<impl Iterator<Item = Result<DescriptorRecord, LogError>>, LogError> {
        self.descriptor_config()?;
        let reader = self.messages()?;
        Ok(reader.filter_map(|r| match r {
            Err(e) => Some(Err(e)),
            Ok(m) if &*m.topic == DESCRIPTOR_TOPIC => Some(
                serde_json::from_slice::<DescriptorRecord>(&m.data)
                    .map_err(|e| m.error(&format!("not an omniloc.Descriptor: {e}"))),
            ),
            Ok(_) => None,
        }))
    }
}

/// A message with what is needed to name it in an error.
struct RawRecord {
    path: Arc<PathBuf>,
    record: usize,
    topic: Arc<str>,
    log_time: u64,
    data: Vec<u8>,
}

impl RawRecord {
    fn error(&self, why: &str) -> LogError {
        LogError::Record {
            path: self.path.as_ref().clone(),
            record: self.record,
            topic: self.topic.to_string(),
            log_time: self.log_time,
            why: why.to_string(),
        }
    }
}

/// The footer's summary CRC covers the summary section and the footer up to the CRC itself;
/// 0 means not computed. Checked before trusting the chunk index for `skip_bad`.
fn verify_summary_crc(map: &[u8], footer: &mcap::records::Footer) -> Result<(), String> {
    if footer.summary_crc == 0 || footer.summary_start == 0 {
        return Ok(());
    }
    // mcap::read::footer has checked the file holds a footer record and the closing magic.
    let crc_end = map.len() - mcap::MAGIC.len() - 4;
    let start = usize::try_from(footer.summary_start)
        .ok()
        .filter(|&s| s <= crc_end)
        .ok_or_else(|| {
            format!(
                "footer: summary start {} is past the end of the file",
                footer.summary_start
            )
        })?;
    let (saved, computed) = (footer.summary_crc, crc32fast::hash(&map[start..crc_end]));
    if computed != saved {
        return Err(format!(
            "summary section at byte {start}: CRC mismatch (saved {saved:#010x}, computed {computed:#010x}); the chunk index is damaged, so `skip_bad` cannot find the good chunks"
        ));
    }
    Ok(())
}

/// The mapped file and its summary's chunk index.
#[derive(Clone)]
struct Indexed {
    map: Arc<memmap2::Mmap>,
    summary: Arc<mcap::read::Summary>,
}

type Message = (Arc<str>, u64, Vec<u8>);

impl Indexed {
    /// Chunk indexes in file order.
    fn chunk_order(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.summary.chunk_indexes.len()).collect();
        order.sort_by_key(|&i| self.summary.chunk_indexes[i].chunk_start_offset);
        order
    }

    /// A chunk's messages, verified whole (CRC, decompression, records) before any is returned.
    ///
    /// Read with mcap's streaming reader over the chunk's bytes rather than `Summary::stream_chunk`,
    /// whose chunk reader takes lengths from the chunk as they are: a damaged length in a small
    /// file made it allocate exabytes (found by fuzzing). Here every record, the chunk's and those
    /// inside it, is bounded by what the chunk can hold (no real compressor gets near 256:1).
    fn read_chunk(&self, index: &mcap::records::ChunkIndex) -> Result<Vec<Message>, String> {
        let in_file = index
            .chunk_start_offset
            .checked_add(index.chunk_length)
            .is_some_and(|end| end <= self.map.len() as u64 && index.chunk_length >= 9);
        if !in_file {
            return Err("the chunk index points outside the file".into());
        }
        let start = index.chunk_start_offset as usize;
        let mut bytes = &self.map[start..start + index.chunk_length as usize];
        if bytes[0] != mcap::records::op::CHUNK {
            return Err("the chunk index points at another record".into());
        }
        let limit = index
            .chunk_length
            .saturating_mul(256)
            .saturating_add(1 << 20);
        let mut reader = mcap::sans_io::LinearReader::new_with_options(
            mcap::sans_io::LinearReaderOptions::default()
                .with_skip_start_magic(true)
                .with_skip_end_magic(true)
                .with_validate_chunk_crcs(true)
                .with_record_length_limit(usize::try_from(limit).unwrap_or(usize::MAX)),
        );
        let mut messages = Vec::new();
        let mut topics: BTreeMap<u16, Arc<str>> = BTreeMap::new();
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| e.to_string())? {
                mcap::sans_io::LinearReadEvent::ReadRequest(n) => {
                    let n = n.min(bytes.len());
                    reader.insert(n).copy_from_slice(&bytes[..n]);
                    reader.notify_read(n);
                    bytes = &bytes[n..];
                }
                mcap::sans_io::LinearReadEvent::Record { data, opcode } => {
                    if opcode != mcap::records::op::MESSAGE {
                        continue;
                    }
                    // channel id u16, sequence u32, log time u64, publish time u64, then the data
                    if data.len() < 22 {
                        return Err("a message record shorter than its header".into());
                    }
                    let channel_id = u16::from_le_bytes([data[0], data[1]]);
                    let log_time = u64::from_le_bytes(data[6..14].try_into().unwrap_or([0; 8]));
                    let topic = match topics.get(&channel_id) {
                        Some(t) => t.clone(),
                        None => {
                            let channel = self.summary.channels.get(&channel_id).ok_or_else(|| {
                                format!("a message on channel {channel_id}, which the summary does not have")
                            })?;
                            let t: Arc<str> = Arc::from(channel.topic.as_str());
                            topics.insert(channel_id, t.clone());
                            t
                        }
                    };
                    messages.push((topic, log_time, data[22..].to_vec()));
                }
            }
        }
        if !bytes.is_empty() {
            return Err(format!("{} bytes after the chunk's records", bytes.len()));
        }
        Ok(messages)
    }

    fn message_count(&self, index: &mcap::records::ChunkIndex) -> Option<usize> {
        let in_file = index.message_index_offsets.values().all(|&o| {
            o.checked_add(15)
                .is_some_and(|end| end <= self.map.len() as u64)
        });
        if !in_file {
            return None;
        }
        let indexes = self.summary.read_message_indexes(&self.map, index).ok()?;
        Some(indexes.values().map(Vec::len).sum())
    }

    /// Where a streaming read failed: the first chunk that does not verify, as "chunk N at
    /// byte B", if the damage is in a chunk the index knows.
    fn locate_damage(&self) -> Option<String> {
        self.chunk_order()
            .into_iter()
            .enumerate()
            .find_map(|(n, i)| {
                let index = &self.summary.chunk_indexes[i];
                self.read_chunk(index)
                    .is_err()
                    .then(|| format!("chunk {} at byte {}", n + 1, index.chunk_start_offset))
            })
    }
}

enum Source {
    Stream(Box<mcap::io::MessageReader<BufReader<File>>>, Indexed),
    Chunks(ChunkSource),
}

/// Reads the chunks the summary indexes, in file order, passing over those that do not verify.
struct ChunkSource {
    indexed: Indexed,
    order: Vec<usize>,
    next: usize,
    ready: VecDeque<Message>,
    skipped: Arc<Mutex<BTreeMap<u64, SkippedChunk>>>,
}

impl ChunkSource {
    /// Reads the next chunk into `ready`; `Err` for a chunk that was skipped.
    fn read_next(&mut self) -> Option<Result<(), ()>> {
        let at = *self.order.get(self.next)?;
        self.next += 1;
        let index = &self.indexed.summary.chunk_indexes[at];
        match self.indexed.read_chunk(index) {
            Ok(messages) => {
                self.ready.extend(messages);
                Some(Ok(()))
            }
            Err(why) => {
                let messages = self.indexed.message_count(index);
                if let Ok(mut skipped) = self.skipped.lock() {
                    skipped
                        .entry(index.chunk_start_offset)
                        .or_insert(SkippedChunk {
                            number: self.next,
                            offset: index.chunk_start_offset,
                            start_time: index.message_start_time,
                            end_time: index.message_end_time,
                            messages,
                            why,
                        });
                }
                Some(Err(()))
            }
        }
    }
}

struct RecordReader {
    path: PathBuf,
    source: Source,
    record: usize,
    /// Set when a damaged chunk was passed over since the last call of `take_gap`.
    gap: bool,
}

impl RecordReader {
    fn take_gap(&mut self) -> bool {
        std::mem::take(&mut self.gap)
    }
}

impl Iterator for RecordReader {
    type Item = Result<RawRecord, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        let (topic, log_time, data) = match &mut self.source {
            Source::Stream(inner, indexed) => match inner.next()? {
                Ok(m) => (
                    Arc::from(m.channel.topic.as_str()),
                    m.log_time,
                    m.data.into_owned(),
                ),
                Err(e) => {
                    let place = indexed
                        .locate_damage()
                        .map_or(String::new(), |c| format!("{c}, "));
                    return Some(Err(LogError::Mcap {
                        path: self.path.clone(),
                        why: format!(
                            "{place}after record {}: {e} (truncated or corrupt log? `skip_bad` reads the good chunks)",
                            self.record
                        ),
                    }));
                }
            },
            Source::Chunks(chunks) => loop {
                if let Some(m) = chunks.ready.pop_front() {
                    break m;
                }
                if chunks.read_next()?.is_err() {
                    self.gap = true;
                }
            },
        };
        self.record += 1;
        Some(Ok(RawRecord {
            path: Arc::new(self.path.clone()),
            record: self.record,
            topic,
            log_time,
            data,
        }))
    }
}

#[derive(Default)]
struct PartialFrame {
    log_time: u64,
    record: usize,
    label: Option<PlaceLabel>,
    pose: Option<Pose2>,
    jpeg: Option<Vec<u8>>,
    /// Began right after a skipped chunk, which may have held its other messages.
    after_gap: bool,
}

/// Iterator over a log's frames; see [`Log::frames`].
pub struct Frames {
    reader: RecordReader,
    pending: Option<PartialFrame>,
    index: usize,
}

impl Frames {
    fn complete(&mut self) -> Option<Frame> {
        let p = self.pending.as_mut()?;
        let without_truth = p.label.as_ref().is_some_and(|l| !l.truth);
        if p.label.is_some() && (p.pose.is_some() || without_truth) && p.jpeg.is_some() {
            let p = self.pending.take()?;
            let label = p.label?;
            let frame = Frame {
                index: self.index,
                time: ColdTime::from_nanos(p.log_time),
                image_name: label.image_name,
                jpeg: p.jpeg?,
                pose: p.pose.unwrap_or_default(),
                room: label.room,
                truth: label.truth,
            };
            self.index += 1;
            Some(frame)
        } else {
            None
        }
    }

    fn incomplete_error(&self, p: &PartialFrame) -> LogError {
        let missing: Vec<&str> = [
            (p.label.is_none(), LABEL_TOPIC),
            (
                p.pose.is_none() && p.label.as_ref().is_none_or(|l| l.truth),
                POSE_TOPIC,
            ),
            (p.jpeg.is_none(), IMAGE_TOPIC),
        ]
        .into_iter()
        .filter_map(|(m, t)| m.then_some(t))
        .collect();
        LogError::Record {
            path: self.reader.path.clone(),
            record: p.record,
            topic: "frame".into(),
            log_time: p.log_time,
            why: format!("frame has no {} message at its time", missing.join(", ")),
        }
    }
}

impl Iterator for Frames {
    type Item = Result<Frame, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        let mut after_gap = false;
        loop {
            let Some(r) = self.reader.next() else {
                let p = self.pending.take()?;
                if p.after_gap || self.reader.take_gap() {
                    return None;
                }
                return Some(Err(self.incomplete_error(&p)));
            };
            let m = match r {
                Ok(m) => m,
                Err(e) => return Some(Err(e)),
            };
            if self.reader.take_gap() {
                // A frame cut by a skipped chunk is dropped on both sides of it, never passed
                // on without its image, pose or label.
                self.pending = None;
                after_gap = true;
            }
            let topic: &str = &m.topic;
            if topic != LABEL_TOPIC && topic != POSE_TOPIC && topic != IMAGE_TOPIC {
                continue;
            }
            if self
                .pending
                .as_ref()
                .is_some_and(|p| p.log_time != m.log_time)
            {
                let p = self.pending.take()?;
                if !p.after_gap {
                    return Some(Err(self.incomplete_error(&p)));
                }
            }
            let p = self.pending.get_or_insert_with(|| PartialFrame {
                log_time: m.log_time,
                record: m.record,
                after_gap: std::mem::take(&mut after_gap),
                ..Default::default()
            });
            match topic {
                LABEL_TOPIC => match serde_json::from_slice::<PlaceLabel>(&m.data) {
                    Ok(l) => p.label = Some(l),
                    Err(e) => {
                        return Some(Err(m.error(&format!("not an omniloc.PlaceLabel: {e}"))))
                    }
                },
                POSE_TOPIC => match PoseInFrame::decode(&m.data[..])
                    .ok()
                    .and_then(|x| pose_from_message(&x))
                {
                    Some(pose) => p.pose = Some(pose),
                    None => return Some(Err(m.error("not a foxglove.PoseInFrame with a pose"))),
                },
                _ => match CompressedImage::decode(&m.data[..]) {
                    Ok(img) if img.format == "jpeg" => p.jpeg = Some(img.data.to_vec()),
                    Ok(img) => {
                        return Some(Err(
                            m.error(&format!("image format {:?}, expected jpeg", img.format))
                        ))
                    }
                    Err(e) => {
                        return Some(Err(m.error(&format!("not a foxglove.CompressedImage: {e}"))))
                    }
                },
            }
            if let Some(f) = self.complete() {
                return Some(Ok(f));
            }
        }
    }
}
