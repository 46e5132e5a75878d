//! The message types omniloc takes from a recording, decoded into one shape whatever wrote them.
//!
//! - ROS 2 (CDR): decoded with the `cdr` crate through serde, from the structs below, which mirror
//!   the `.msg` definitions field for field (CDR aligns each field to its size; the crate does that).
//! - ROS 1: read by hand ([`Ros1Reader`]). ROS 1's serialisation is packed little-endian with
//!   length-prefixed strings and arrays; the one serde crate for it (serde_rosmsg) has had no
//!   release since 2018 and expects TCPROS's length prefix, and the six messages read here are a
//!   few lines each.
//! - Foxglove schemas: protobuf through the `foxglove` crate's own types; JSON through serde, as
//!   the Foxglove JSON schemas define them (bytes as base64).

use base64::Engine;
use foxglove::Decode;
use serde::{Deserialize, Serialize};

use super::Encoding;

/// A rigid transform or pose: translation (m) and rotation quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose3 {
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

impl Pose3 {
    pub const IDENTITY: Pose3 = Pose3 {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };
}

/// An image as the recording holds it.
#[derive(Debug, Clone, PartialEq)]
pub enum ImageData {
    /// `format` as the message says it (`jpeg`, `png`, `bgr8; jpeg compressed bgr8`, ...).
    Compressed { format: String, data: Vec<u8> },
    Raw {
        width: u32,
        height: u32,
        encoding: String,
        step: u32,
        big_endian: bool,
        data: Vec<u8>,
    },
}

/// One transform of a TF tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    pub stamp_ns: u64,
    pub parent: String,
    pub child: String,
    pub pose: Pose3,
}

/// What one message says.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Image {
        stamp_ns: u64,
        frame_id: String,
        image: ImageData,
    },
    /// A pose in `frame_id` (PoseStamped, PoseWithCovarianceStamped, Odometry, PoseInFrame, the
    /// first of PosesInFrame).
    Pose {
        stamp_ns: u64,
        frame_id: String,
        pose: Pose3,
    },
    Transforms(Vec<Transform>),
}

/// The message types omniloc reads, by what they are for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    CompressedImage,
    RawImage,
    Odometry,
    PoseStamped,
    PoseWithCovarianceStamped,
    TfMessage,
    FoxgloveCompressedImage,
    FoxgloveRawImage,
    FoxglovePoseInFrame,
    FoxglovePosesInFrame,
    FoxgloveFrameTransforms,
}

/// What a topic can serve as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Camera,
    Pose,
    Odometry,
    Transforms,
}

impl Kind {
    /// The kind of a message type, as ROS 2 (`pkg/msg/Type`), ROS 1 (`pkg/Type`) or Foxglove
    /// (`foxglove.Type`) spell it.
    pub fn of(message_type: &str) -> Option<Kind> {
        let t = message_type.replace("/msg/", "/");
        Some(match t.as_str() {
            "sensor_msgs/CompressedImage" => Kind::CompressedImage,
            "sensor_msgs/Image" => Kind::RawImage,
            "nav_msgs/Odometry" => Kind::Odometry,
            "geometry_msgs/PoseStamped" => Kind::PoseStamped,
            "geometry_msgs/PoseWithCovarianceStamped" => Kind::PoseWithCovarianceStamped,
            "tf2_msgs/TFMessage" | "tf/tfMessage" => Kind::TfMessage,
            "foxglove.CompressedImage" => Kind::FoxgloveCompressedImage,
            "foxglove.RawImage" => Kind::FoxgloveRawImage,
            "foxglove.PoseInFrame" => Kind::FoxglovePoseInFrame,
            "foxglove.PosesInFrame" => Kind::FoxglovePosesInFrame,
            "foxglove.FrameTransforms" => Kind::FoxgloveFrameTransforms,
            _ => return None,
        })
    }

    pub fn role(self) -> Role {
        match self {
            Kind::CompressedImage
            | Kind::RawImage
            | Kind::FoxgloveCompressedImage
            | Kind::FoxgloveRawImage => Role::Camera,
            Kind::Odometry => Role::Odometry,
            Kind::PoseStamped
            | Kind::PoseWithCovarianceStamped
            | Kind::FoxglovePoseInFrame
            | Kind::FoxglovePosesInFrame => Role::Pose,
            Kind::TfMessage | Kind::FoxgloveFrameTransforms => Role::Transforms,
        }
    }

    fn is_foxglove(self) -> bool {
        matches!(
            self,
            Kind::FoxgloveCompressedImage
                | Kind::FoxgloveRawImage
                | Kind::FoxglovePoseInFrame
                | Kind::FoxglovePosesInFrame
                | Kind::FoxgloveFrameTransforms
        )
    }
}

/// A message that does not decode as its schema and encoding say, and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct MessageError(pub String);

/// Decodes one message of `kind`, serialised as `encoding`. The error says what is wrong.
pub fn decode(kind: Kind, encoding: &Encoding, data: &[u8]) -> Result<Decoded, MessageError> {
    decode_as(kind, encoding, data).map_err(MessageError)
}

fn decode_as(kind: Kind, encoding: &Encoding, data: &[u8]) -> Result<Decoded, String> {
    match (encoding, kind.is_foxglove()) {
        (Encoding::Cdr, false) => decode_cdr(kind, data),
        (Encoding::Ros1, false) => decode_ros1(kind, data),
        (Encoding::Protobuf, true) => decode_foxglove_protobuf(kind, data),
        (Encoding::Json, true) => decode_foxglove_json(kind, data),
        (e, _) => Err(format!(
            "{kind:?} in encoding {:?} is not read by omniloc",
            e.name()
        )),
    }
}

// ---- ROS 2 (CDR) ----------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Time2 {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time2 {
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    fn nanos(self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Header2 {
    pub stamp: Time2,
    pub frame_id: String,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// The rotation by `heading` radians about z (a planar robot's yaw).
    pub fn of_heading(heading: f64) -> Self {
        let half = heading / 2.0;
        Self {
            x: 0.0,
            y: 0.0,
            z: half.sin(),
            w: half.cos(),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PoseMsg {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl PoseMsg {
    fn pose3(&self) -> Pose3 {
        pose3(self.position, self.orientation)
    }
}

fn pose3(t: Vector3, q: Quaternion) -> Pose3 {
    Pose3 {
        translation: [t.x, t.y, t.z],
        rotation: [q.x, q.y, q.z, q.w],
    }
}

/// `float64[36]`, laid out as six rows of six (the same bytes: fixed arrays carry no length, and
/// serde's arrays stop at 32 elements).
pub type Covariance = [[f64; 6]; 6];

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: PoseMsg,
    pub covariance: Covariance,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped2 {
    pub header: Header2,
    pub pose: PoseWithCovariance,
}

#[derive(Deserialize)]
struct CompressedImage2 {
    header: Header2,
    format: String,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
}

#[derive(Deserialize)]
struct Image2 {
    header: Header2,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
}

#[derive(Deserialize)]
struct PoseStamped2 {
    header: Header2,
    pose: PoseMsg,
}

#[derive(Deserialize)]
struct Odometry2 {
    header: Header2,
    #[allow(dead_code)]
    child_frame_id: String,
    pose: PoseWithCovariance,
    // The twist follows; omniloc uses the pose only.
}

#[derive(Deserialize)]
struct TransformMsg {
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Deserialize)]
struct TransformStamped2 {
    header: Header2,
    child_frame_id: String,
    transform: TransformMsg,
}

#[derive(Deserialize)]
struct TfMessage2 {
    transforms: Vec<TransformStamped2>,
}

fn cdr<'de, T: Deserialize<'de>>(data: &[u8]) -> Result<T, String> {
    // Bounded by the message's own length: a sequence or string that claims more than the
    // message holds is refused before anything is allocated for it (patches/cdr/README.md).
    cdr::deserialize_from::<_, T, _>(data, cdr::size::Bounded(data.len() as u64))
        .map_err(|e| format!("does not decode as CDR: {e}"))
}

fn decode_cdr(kind: Kind, data: &[u8]) -> Result<Decoded, String> {
    Ok(match kind {
        Kind::CompressedImage => {
            let m: CompressedImage2 = cdr(data)?;
            Decoded::Image {
                stamp_ns: m.header.stamp.nanos(),
                frame_id: m.header.frame_id,
                image: ImageData::Compressed {
                    format: m.format,
                    data: m.data,
                },
            }
        }
        Kind::RawImage => {
            let m: Image2 = cdr(data)?;
            Decoded::Image {
                stamp_ns: m.header.stamp.nanos(),
                frame_id: m.header.frame_id,
                image: ImageData::Raw {
                    width: m.width,
                    height: m.height,
                    encoding: m.encoding,
                    step: m.step,
                    big_endian: m.is_bigendian != 0,
                    data: m.data,
                },
            }
        }
        Kind::PoseStamped => {
            let m: PoseStamped2 = cdr(data)?;
            Decoded::Pose {
                stamp_ns: m.header.stamp.nanos(),
                frame_id: m.header.frame_id,
                pose: m.pose.pose3(),
            }
        }
        Kind::PoseWithCovarianceStamped => {
            let m: PoseWithCovarianceStamped2 = cdr(data)?;
            Decoded::Pose {
                stamp_ns: m.header.stamp.nanos(),
                frame_id: m.header.frame_id,
                pose: m.pose.pose.pose3(),
            }
        }
        Kind::Odometry => {
            let m: Odometry2 = cdr(data)?;
            Decoded::Pose {
                stamp_ns: m.header.stamp.nanos(),
                frame_id: m.header.frame_id,
                pose: m.pose.pose.pose3(),
            }
        }
        Kind::TfMessage => {
            let m: TfMessage2 = cdr(data)?;
            Decoded::Transforms(
                m.transforms
                    .into_iter()
                    .map(|t| Transform {
                        stamp_ns: t.header.stamp.nanos(),
                        parent: t.header.frame_id,
                        child: t.child_frame_id,
                        pose: pose3(t.transform.translation, t.transform.rotation),
                    })
                    .collect(),
            )
        }
        _ => return Err(format!("{kind:?} is not a ROS message")),
    })
}

// ---- ROS 1 ----------------------------------------------------------------------------------

/// Reads ROS 1's serialisation: packed little-endian, strings and arrays with a u32 length.
pub struct Ros1Reader<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Ros1Reader<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, at: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| {
                format!(
                    "message ends at byte {} where {n} more were expected (truncated or another type)",
                    self.data.len()
                )
            })?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32, String> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn f64(&mut self) -> Result<f64, String> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n)
    }

    fn string(&mut self) -> Result<String, String> {
        let b = self.bytes()?;
        String::from_utf8(b.to_vec()).map_err(|_| "a string field is not UTF-8".to_string())
    }

    /// `std_msgs/Header`: seq, stamp, frame_id. Returns (stamp ns, frame_id).
    fn header(&mut self) -> Result<(u64, String), String> {
        let _seq = self.u32()?;
        let stamp = self.time()?;
        Ok((stamp, self.string()?))
    }

    fn time(&mut self) -> Result<u64, String> {
        let sec = self.u32()?;
        let nsec = self.u32()?;
        Ok(u64::from(sec) * 1_000_000_000 + u64::from(nsec))
    }

    fn vector3(&mut self) -> Result<Vector3, String> {
        Ok(Vector3 {
            x: self.f64()?,
            y: self.f64()?,
            z: self.f64()?,
        })
    }

    fn quaternion(&mut self) -> Result<Quaternion, String> {
        Ok(Quaternion {
            x: self.f64()?,
            y: self.f64()?,
            z: self.f64()?,
            w: self.f64()?,
        })
    }

    fn pose(&mut self) -> Result<Pose3, String> {
        let t = self.vector3()?;
        let q = self.quaternion()?;
        Ok(pose3(t, q))
    }

    fn skip_covariance(&mut self) -> Result<(), String> {
        self.take(36 * 8).map(|_| ())
    }
}

fn decode_ros1(kind: Kind, data: &[u8]) -> Result<Decoded, String> {
    let mut r = Ros1Reader::new(data);
    Ok(match kind {
        Kind::CompressedImage => {
            let (stamp_ns, frame_id) = r.header()?;
            let format = r.string()?;
            let data = r.bytes()?.to_vec();
            Decoded::Image {
                stamp_ns,
                frame_id,
                image: ImageData::Compressed { format, data },
            }
        }
        Kind::RawImage => {
            let (stamp_ns, frame_id) = r.header()?;
            let height = r.u32()?;
            let width = r.u32()?;
            let encoding = r.string()?;
            let big_endian = r.u8()? != 0;
            let step = r.u32()?;
            let data = r.bytes()?.to_vec();
            Decoded::Image {
                stamp_ns,
                frame_id,
                image: ImageData::Raw {
                    width,
                    height,
                    encoding,
                    step,
                    big_endian,
                    data,
                },
            }
        }
        Kind::PoseStamped | Kind::PoseWithCovarianceStamped => {
            let (stamp_ns, frame_id) = r.header()?;
            let pose = r.pose()?;
            if kind == Kind::PoseWithCovarianceStamped {
                r.skip_covariance()?;
            }
            Decoded::Pose {
                stamp_ns,
                frame_id,
                pose,
            }
        }
        Kind::Odometry => {
            let (stamp_ns, frame_id) = r.header()?;
            let _child = r.string()?;
            let pose = r.pose()?;
            r.skip_covariance()?;
            Decoded::Pose {
                stamp_ns,
                frame_id,
                pose,
            }
        }
        Kind::TfMessage => {
            let n = r.u32()? as usize;
            // Each transform takes at least 72 bytes: refuse a count the message cannot hold.
            if n > data.len() / 72 + 1 {
                return Err(format!("claims {n} transforms in {} bytes", data.len()));
            }
            let mut out = Vec::with_capacity(n);
            for _ in 0..n {
                let (stamp_ns, parent) = r.header()?;
                let child = r.string()?;
                let t = r.vector3()?;
                let q = r.quaternion()?;
                out.push(Transform {
                    stamp_ns,
                    parent,
                    child,
                    pose: pose3(t, q),
                });
            }
            Decoded::Transforms(out)
        }
        _ => return Err(format!("{kind:?} is not a ROS message")),
    })
}

// ---- Foxglove -------------------------------------------------------------------------------

fn fox_time(t: Option<&foxglove::messages::Timestamp>) -> u64 {
    t.map_or(0, |t| t.total_nanos())
}

fn fox_pose(p: Option<&foxglove::messages::Pose>) -> Pose3 {
    let Some(p) = p else { return Pose3::IDENTITY };
    let t = p.position.unwrap_or_default();
    let q = p.orientation.unwrap_or(foxglove::messages::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    });
    Pose3 {
        translation: [t.x, t.y, t.z],
        rotation: [q.x, q.y, q.z, q.w],
    }
}

fn decode_foxglove_protobuf(kind: Kind, data: &[u8]) -> Result<Decoded, String> {
    use foxglove::messages as fx;
    let bad = |e: prost::DecodeError| format!("does not decode as protobuf {kind:?}: {e}");
    Ok(match kind {
        Kind::FoxgloveCompressedImage => from_foxglove(Foxglove::CompressedImage(
            fx::CompressedImage::decode(data).map_err(bad)?,
        ))?,
        Kind::FoxgloveRawImage => {
            from_foxglove(Foxglove::RawImage(fx::RawImage::decode(data).map_err(bad)?))?
        }
        Kind::FoxglovePoseInFrame => from_foxglove(Foxglove::PoseInFrame(
            fx::PoseInFrame::decode(data).map_err(bad)?,
        ))?,
        Kind::FoxglovePosesInFrame => from_foxglove(Foxglove::PosesInFrame(
            fx::PosesInFrame::decode(data).map_err(bad)?,
        ))?,
        Kind::FoxgloveFrameTransforms => from_foxglove(Foxglove::FrameTransforms(
            fx::FrameTransforms::decode(data).map_err(bad)?,
        ))?,
        _ => return Err(format!("{kind:?} is not a Foxglove schema")),
    })
}

/// A Foxglove message, from protobuf or from JSON.
enum Foxglove {
    CompressedImage(foxglove::messages::CompressedImage),
    RawImage(foxglove::messages::RawImage),
    PoseInFrame(foxglove::messages::PoseInFrame),
    PosesInFrame(foxglove::messages::PosesInFrame),
    FrameTransforms(foxglove::messages::FrameTransforms),
}

fn from_foxglove(m: Foxglove) -> Result<Decoded, String> {
    use foxglove::messages as fx;
    let unit = fx::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
    Ok(match m {
        Foxglove::CompressedImage(m) => Decoded::Image {
            stamp_ns: fox_time(m.timestamp.as_ref()),
            frame_id: m.frame_id,
            image: ImageData::Compressed {
                format: m.format,
                data: m.data.to_vec(),
            },
        },
        Foxglove::RawImage(m) => Decoded::Image {
            stamp_ns: fox_time(m.timestamp.as_ref()),
            frame_id: m.frame_id,
            image: ImageData::Raw {
                width: m.width,
                height: m.height,
                encoding: m.encoding,
                step: m.step,
                big_endian: false,
                data: m.data.to_vec(),
            },
        },
        Foxglove::PoseInFrame(m) => Decoded::Pose {
            stamp_ns: fox_time(m.timestamp.as_ref()),
            frame_id: m.frame_id,
            pose: fox_pose(m.pose.as_ref()),
        },
        Foxglove::PosesInFrame(m) => {
            let first = m.poses.first().ok_or("PosesInFrame with no pose")?;
            Decoded::Pose {
                stamp_ns: fox_time(m.timestamp.as_ref()),
                frame_id: m.frame_id.clone(),
                pose: fox_pose(Some(first)),
            }
        }
        Foxglove::FrameTransforms(m) => Decoded::Transforms(
            m.transforms
                .into_iter()
                .map(|t| {
                    let v = t.translation.unwrap_or_default();
                    let q = t.rotation.unwrap_or(unit);
                    Transform {
                        stamp_ns: fox_time(t.timestamp.as_ref()),
                        parent: t.parent_frame_id,
                        child: t.child_frame_id,
                        pose: Pose3 {
                            translation: [v.x, v.y, v.z],
                            rotation: [q.x, q.y, q.z, q.w],
                        },
                    }
                })
                .collect(),
        ),
    })
}

#[derive(Deserialize, Default)]
struct JsonTimestamp {
    #[serde(default)]
    sec: u64,
    #[serde(default)]
    nsec: u64,
}

impl JsonTimestamp {
    fn foxglove(&self) -> foxglove::messages::Timestamp {
        let ns = self.sec * 1_000_000_000 + self.nsec;
        foxglove::messages::Timestamp::new(
            (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
            (ns % 1_000_000_000) as u32,
        )
    }
}

impl JsonVector {
    fn foxglove(&self) -> foxglove::messages::Vector3 {
        foxglove::messages::Vector3 {
            x: self.x,
            y: self.y,
            z: self.z,
        }
    }
}

impl JsonQuaternion {
    fn foxglove(&self) -> foxglove::messages::Quaternion {
        foxglove::messages::Quaternion {
            x: self.x,
            y: self.y,
            z: self.z,
            w: self.w,
        }
    }
}

#[derive(Deserialize, Default)]
struct JsonVector {
    #[serde(default)]
    x: f64,
    #[serde(default)]
    y: f64,
    #[serde(default)]
    z: f64,
}

#[derive(Deserialize)]
struct JsonQuaternion {
    #[serde(default)]
    x: f64,
    #[serde(default)]
    y: f64,
    #[serde(default)]
    z: f64,
    #[serde(default = "one")]
    w: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for JsonQuaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

#[derive(Deserialize, Default)]
struct JsonPose {
    #[serde(default)]
    position: JsonVector,
    #[serde(default)]
    orientation: JsonQuaternion,
}

impl JsonPose {
    fn foxglove(&self) -> foxglove::messages::Pose {
        foxglove::messages::Pose {
            position: Some(self.position.foxglove()),
            orientation: Some(self.orientation.foxglove()),
        }
    }
}

#[derive(Deserialize)]
struct JsonCompressedImage {
    #[serde(default)]
    timestamp: JsonTimestamp,
    #[serde(default)]
    frame_id: String,
    data: String,
    format: String,
}

#[derive(Deserialize)]
struct JsonRawImage {
    #[serde(default)]
    timestamp: JsonTimestamp,
    #[serde(default)]
    frame_id: String,
    width: u32,
    height: u32,
    encoding: String,
    step: u32,
    data: String,
}

#[derive(Deserialize)]
struct JsonPoseInFrame {
    #[serde(default)]
    timestamp: JsonTimestamp,
    #[serde(default)]
    frame_id: String,
    #[serde(default)]
    pose: JsonPose,
}

#[derive(Deserialize)]
struct JsonPosesInFrame {
    #[serde(default)]
    timestamp: JsonTimestamp,
    #[serde(default)]
    frame_id: String,
    poses: Vec<JsonPose>,
}

#[derive(Deserialize)]
struct JsonFrameTransform {
    #[serde(default)]
    timestamp: JsonTimestamp,
    parent_frame_id: String,
    child_frame_id: String,
    #[serde(default)]
    translation: JsonVector,
    #[serde(default)]
    rotation: JsonQuaternion,
}

#[derive(Deserialize)]
struct JsonFrameTransforms {
    transforms: Vec<JsonFrameTransform>,
}

fn json<'de, T: Deserialize<'de>>(kind: Kind, data: &'de [u8]) -> Result<T, String> {
    serde_json::from_slice(data).map_err(|e| format!("does not decode as JSON {kind:?}: {e}"))
}

fn base64_bytes(s: &str) -> Result<Vec<u8>, String> {
    base64::engine::general_purpose::STANDARD
        .decode(s)
        .map_err(|e| format!("image data is not base64: {e}"))
}

fn decode_foxglove_json(kind: Kind, data: &[u8]) -> Result<Decoded, String> {
    use foxglove::messages as fx;
    let message = match kind {
        Kind::FoxgloveCompressedImage => {
            let m: JsonCompressedImage = json(kind, data)?;
            Foxglove::CompressedImage(fx::CompressedImage {
                timestamp: Some(m.timestamp.foxglove()),
                frame_id: m.frame_id,
                data: base64_bytes(&m.data)?.into(),
                format: m.format,
            })
        }
        Kind::FoxgloveRawImage => {
            let m: JsonRawImage = json(kind, data)?;
            Foxglove::RawImage(fx::RawImage {
                timestamp: Some(m.timestamp.foxglove()),
                frame_id: m.frame_id,
                width: m.width,
                height: m.height,
                encoding: m.encoding,
                step: m.step,
                data: base64_bytes(&m.data)?.into(),
            })
        }
        Kind::FoxglovePoseInFrame => {
            let m: JsonPoseInFrame = json(kind, data)?;
            Foxglove::PoseInFrame(fx::PoseInFrame {
                timestamp: Some(m.timestamp.foxglove()),
                frame_id: m.frame_id,
                pose: Some(m.pose.foxglove()),
            })
        }
        Kind::FoxglovePosesInFrame => {
            let m: JsonPosesInFrame = json(kind, data)?;
            Foxglove::PosesInFrame(fx::PosesInFrame {
                timestamp: Some(m.timestamp.foxglove()),
                frame_id: m.frame_id,
                poses: m.poses.iter().map(JsonPose::foxglove).collect(),
            })
        }
        Kind::FoxgloveFrameTransforms => {
            let m: JsonFrameTransforms = json(kind, data)?;
            Foxglove::FrameTransforms(fx::FrameTransforms {
                transforms: m
                    .transforms
                    .into_iter()
                    .map(|t| fx::FrameTransform {
                        timestamp: Some(t.timestamp.foxglove()),
                        parent_frame_id: t.parent_frame_id,
                        child_frame_id: t.child_frame_id,
                        translation: Some(t.translation.foxglove()),
                        rotation: Some(t.rotation.foxglove()),
                    })
                    .collect(),
            })
        }
        _ => return Err(format!("{kind:?} is not a Foxglove schema")),
    };
    from_foxglove(message)
}

/// Turns an image message into the JPEG omniloc's logs hold: JPEG passes through untouched, PNG and
/// raw images (mono8, rgb8, bgr8, rgba8, bgra8, mono16) are encoded as JPEG at quality 95, so that
/// everything downstream keeps one decode path.
pub fn to_jpeg(image: ImageData) -> Result<(Vec<u8>, bool), String> {
    let rgb = match image {
        ImageData::Compressed { format, data } => {
            let f = format.to_ascii_lowercase();
            if f.contains("jpeg") || f.contains("jpg") {
                crate::image::check_jpeg(&data).map_err(|why| format!("JPEG image: {why}"))?;
                return Ok((data, false));
            }
            if f.contains("png") {
                let img = image::load_from_memory_with_format(&data, image::ImageFormat::Png)
                    .map_err(|e| format!("PNG image does not decode: {e}"))?;
                img.to_rgb8()
            } else {
                return Err(format!(
                    "compressed image format {format:?}; omniloc reads jpeg and png"
                ));
            }
        }
        ImageData::Raw {
            width,
            height,
            encoding,
            step,
            big_endian,
            data,
        } => raw_to_rgb(width, height, &encoding, step, big_endian, &data)?,
    };
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95)
        .encode_image(&rgb)
        .map_err(|e| format!("re-encoding as JPEG: {e}"))?;
    Ok((out, true))
}

fn raw_to_rgb(
    width: u32,
    height: u32,
    encoding: &str,
    step: u32,
    big_endian: bool,
    data: &[u8],
) -> Result<image::RgbImage, String> {
    let (channels, bytes_per) = match encoding {
        "mono8" | "8UC1" => (1, 1),
        "mono16" | "16UC1" => (1, 2),
        "rgb8" | "bgr8" | "8UC3" => (3, 1),
        "rgba8" | "bgra8" | "8UC4" => (4, 1),
        other => {
            return Err(format!(
                "raw image encoding {other:?}; omniloc reads mono8, mono16, rgb8, bgr8, rgba8 and bgra8"
            ))
        }
    };
    if width == 0 || height == 0 {
        return Err(format!("raw image of {width}x{height} pixels"));
    }
    let row = width as usize * channels * bytes_per;
    if (step as usize) < row {
        return Err(format!(
            "raw image step {step} is shorter than a row ({row} bytes)"
        ));
    }
    let need = step as usize * (height as usize - 1) + row;
    if data.len() < need {
        return Err(format!(
            "raw image of {width}x{height} {encoding} needs {need} bytes, the message holds {}",
            data.len()
        ));
    }
    let bgr = encoding.starts_with("bgr");
    Ok(image::RgbImage::from_fn(width, height, |x, y| {
        let at = y as usize * step as usize + x as usize * channels * bytes_per;
        let px = &data[at..at + channels * bytes_per];
        match (channels, bytes_per) {
            (1, 1) => image::Rgb([px[0]; 3]),
            (1, _) => {
                let v = if big_endian {
                    u16::from_be_bytes([px[0], px[1]])
                } else {
                    u16::from_le_bytes([px[0], px[1]])
                };
                image::Rgb([(v >> 8) as u8; 3])
            }
            _ if bgr => image::Rgb([px[2], px[1], px[0]]),
            _ => image::Rgb([px[0], px[1], px[2]]),
        }
    }))
}

// ---- Writing ROS 2 estimates ----------------------------------------------------------------

/// `geometry_msgs/msg/PoseWithCovarianceStamped` as ROS 2 concatenates its definition for MCAP's
/// `ros2msg` schema encoding.
pub const POSE_WITH_COVARIANCE_STAMPED_DEFINITION: &str = "\
std_msgs/Header header
geometry_msgs/PoseWithCovariance pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/PoseWithCovariance
geometry_msgs/Pose pose
float64[36] covariance
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

/// Serialises a planar pose with its covariance (x, y, yaw; the rest large) as ROS 2 CDR.
pub fn pose_with_covariance_cdr(
    stamp_ns: u64,
    frame_id: &str,
    x: f64,
    y: f64,
    heading: f64,
    cov_xy: [[f64; 2]; 2],
    var_heading: f64,
) -> Vec<u8> {
    let mut covariance: Covariance = [[0.0; 6]; 6];
    covariance[0][0] = cov_xy[0][0];
    covariance[0][1] = cov_xy[0][1];
    covariance[1][0] = cov_xy[1][0];
    covariance[1][1] = cov_xy[1][1];
    // z, roll and pitch are not estimated: a large variance says "unknown" (a variance of 0
    // would claim they are known exactly).
    covariance[2][2] = 1e6;
    covariance[3][3] = 1e6;
    covariance[4][4] = 1e6;
    covariance[5][5] = var_heading;
    let m = PoseWithCovarianceStamped2 {
        header: Header2 {
            stamp: Time2::from_nanos(stamp_ns),
            frame_id: frame_id.to_string(),
        },
        pose: PoseWithCovariance {
            pose: PoseMsg {
                position: Vector3 { x, y, z: 0.0 },
                orientation: Quaternion::of_heading(heading),
            },
            covariance,
        },
    };
    // Serialising plain numbers and a string into a Vec cannot fail.
    cdr::serialize::<_, _, cdr::CdrLe>(&m, cdr::Infinite).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros2_pose_with_covariance_round_trips_through_cdr() {
        let bytes = pose_with_covariance_cdr(
            1_500_000_123,
            "map",
            1.5,
            -2.0,
            0.5,
            [[0.04, 0.01], [0.01, 0.09]],
            0.02,
        );
        // CDR little-endian encapsulation header.
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        match decode(Kind::PoseWithCovarianceStamped, &Encoding::Cdr, &bytes).unwrap() {
            Decoded::Pose {
                stamp_ns,
                frame_id,
                pose,
            } => {
                assert_eq!(stamp_ns, 1_500_000_123);
                assert_eq!(frame_id, "map");
                assert_eq!(pose.translation, [1.5, -2.0, 0.0]);
                assert!((2.0 * pose.rotation[2].atan2(pose.rotation[3]) - 0.5).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_cut_ros1_message_says_where_it_ends() {
        let mut m = Vec::new();
        m.extend(7u32.to_le_bytes()); // seq
        m.extend(3u32.to_le_bytes());
        m.extend(4u32.to_le_bytes());
        m.extend(3u32.to_le_bytes());
        m.extend(b"map");
        m.extend(1.0f64.to_le_bytes());
        let why = decode(Kind::PoseStamped, &Encoding::Ros1, &m)
            .unwrap_err()
            .0;
        assert!(why.contains("truncated"), "{why}");
    }

    #[test]
    fn raw_bgr_images_come_out_as_rgb_jpeg() {
        let (w, h) = (16u32, 8u32);
        let data: Vec<u8> = (0..w * h).flat_map(|_| [10u8, 20, 200]).collect();
        let (jpeg, reencoded) = to_jpeg(ImageData::Raw {
            width: w,
            height: h,
            encoding: "bgr8".into(),
            step: w * 3,
            big_endian: false,
            data,
        })
        .unwrap();
        assert!(reencoded);
        let rgb = crate::image::decode_rgb(&jpeg).unwrap();
        let p = rgb.get_pixel(5, 5);
        assert!(p[0] > 180 && p[2] < 30, "{p:?}");
        assert!(to_jpeg(ImageData::Raw {
            width: w,
            height: h,
            encoding: "32FC1".into(),
            step: w * 4,
            big_endian: false,
            data: vec![0; (w * h * 4) as usize],
        })
        .unwrap_err()
        .contains("32FC1"));
    }
}
