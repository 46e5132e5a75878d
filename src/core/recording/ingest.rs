//! A recording (bag or MCAP) -> one omniloc log: the camera topic's images, ground truth and
//! odometry interpolated at each image's time, rooms from a floor plan.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::progress::Progress;

use super::messages::{decode, to_jpeg, Decoded, Kind, Role};
use super::plan::{FloorPlan, NEAR_ROOM_M};
use super::truth::{planar, PoseTrack, TfTree};
use super::{Container, Recording, RecordingError, Topic};
use crate::cold::{Calibration, ColdTime, OdometrySample, SequenceFacts};
use crate::image::check_jpeg;
use crate::image::ring::{estimate_jpegs, spread, RingEstimate, RING_FRAMES};
use crate::log::{LogInfo, LogWriter, RecordingSource, TruthSource, FORMAT_VERSION};
use crate::params::{Checked, Validate};

/// How to read a recording (unchecked; see [`RecordingParams::check`]).
#[derive(Debug, Clone)]
pub struct RecordingParams {
    /// The images; chosen automatically when exactly one topic holds images.
    pub camera_topic: Option<String>,
    /// Ground truth poses (PoseStamped, PoseWithCovarianceStamped, Odometry, Foxglove PoseInFrame
    /// or PosesInFrame); chosen automatically when exactly one pose topic is there.
    pub pose_topic: Option<String>,
    /// Ground truth from `/tf` and `/tf_static` instead: the pose of CHILD in PARENT.
    pub pose_tf: Option<(String, String)>,
    /// Wheel odometry (nav_msgs/Odometry); chosen automatically when exactly one is there.
    pub odom_topic: Option<String>,
    /// The mirror ring; estimated from the images when not given.
    pub calibration: Option<Calibration>,
    /// An image more than this far in time from a pose on either side has no ground truth.
    pub max_pose_gap_s: f64,
    /// Rooms from a floor plan (GeoJSON); without one, frames carry no room.
    pub rooms: Option<PathBuf>,
    pub lab: Option<String>,
    pub part: Option<String>,
    pub condition: Option<String>,
    /// Skip images that do not decode, with a warning each, instead of failing.
    pub skip_bad: bool,
}

/// Ground truth from a camera at 10-30 Hz and poses at 5-50 Hz: 0.25 s bridges one missed pose
/// message at 5 Hz, and at walking speed (0.5 m/s) an interpolation over it errs by centimetres.
pub const DEFAULT_MAX_POSE_GAP_S: f64 = 0.25;

impl Default for RecordingParams {
    fn default() -> Self {
        Self {
            camera_topic: None,
            pose_topic: None,
            pose_tf: None,
            odom_topic: None,
            calibration: None,
            max_pose_gap_s: DEFAULT_MAX_POSE_GAP_S,
            rooms: None,
            lab: None,
            part: None,
            condition: None,
            skip_bad: false,
        }
    }
}

impl RecordingParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, RecordingError> {
        Checked::new(self)
    }
}

impl Validate for RecordingParams {
    type Error = RecordingError;
    fn validate(&self) -> Result<(), RecordingError> {
        if !(self.max_pose_gap_s > 0.0 && self.max_pose_gap_s <= 60.0) {
            return Err(RecordingError::Params(format!(
                "`max_pose_gap` {} s: the largest pose gap must be in (0, 60] s",
                self.max_pose_gap_s
            )));
        }
        if self.pose_tf.is_some() && self.pose_topic.is_some() {
            return Err(RecordingError::Params(
                "`pose_topic` and `pose_tf`: ground truth comes from a pose topic or from TF, not both".into(),
            ));
        }
        if let Some((p, c)) = &self.pose_tf {
            if p.is_empty() || c.is_empty() || p == c {
                return Err(RecordingError::Params(format!(
                    "`pose_tf` {p:?}:{c:?}: a TF pose needs two different frame names"
                )));
            }
        }
        if let Some(c) = self.calibration.filter(|c| c.width != 0) {
            c.validate()
                .map_err(|why| RecordingError::Params(format!("`calibration`: {why}")))?;
        }
        Ok(())
    }
}

/// The topics an ingest takes, and why.
#[derive(Debug, Clone)]
pub struct Selection {
    pub camera: Topic,
    pub camera_kind: Kind,
    pub truth: TruthSource,
    pub pose: Option<(Topic, Kind)>,
    pub odometry: Option<Topic>,
    /// One line per choice, for people.
    pub reasons: Vec<String>,
}

/// What an ingest of a recording did.
#[derive(Debug, Clone)]
pub struct RecordingReport {
    pub source: RecordingSource,
    pub odometry: usize,
    pub estimated_ring: Option<RingEstimate>,
    pub image_bytes: u64,
    pub seconds: f64,
    pub reasons: Vec<String>,
    /// Images skipped under `skip_bad`: (message index, why).
    pub skipped: Vec<(u64, String)>,
}

/// What a topic serves as: its type's role, except that a pose topic named for odometry
/// (`/odom`, `/wheel_odom`, ...) is odometry: Foxglove recordings have no odometry type of their own.
fn role_of(t: &Topic, k: Kind) -> Role {
    match k.role() {
        Role::Pose if t.name.to_ascii_lowercase().contains("odom") => Role::Odometry,
        r => r,
    }
}

fn kinds(rec: &Recording, role: Role) -> Vec<(&Topic, Kind)> {
    rec.topics
        .iter()
        .filter_map(|t| Kind::of(&t.message_type).map(|k| (t, k)))
        .filter(|(t, k)| role_of(t, *k) == role)
        .collect()
}

fn names(c: &[(&Topic, Kind)]) -> String {
    c.iter()
        .map(|(t, _)| format!("{} ({}, {} messages)", t.name, t.message_type, t.count))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Picks the topics: the given ones (checked), else the only candidate of each role.
pub fn choose_topics(
    rec: &Recording,
    params: &RecordingParams,
) -> Result<Selection, RecordingError> {
    let refuse = |why: String| RecordingError::Topics {
        path: rec.path.clone(),
        why,
    };
    let pick = |role: Role,
                given: &Option<String>,
                flag: &str,
                what: &str,
                accept: &[Role]|
     -> Result<Option<(Topic, Kind, String)>, RecordingError> {
        if let Some(name) = given {
            let t = rec.topic(name).ok_or_else(|| {
                refuse(format!(
                    "has no topic {name}; its topics: {}",
                    rec.topics
                        .iter()
                        .map(|t| t.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
            let k = Kind::of(&t.message_type)
                .filter(|k| accept.contains(&k.role()))
                .ok_or_else(|| {
                    refuse(format!(
                        "topic {name} holds {}, which omniloc does not read as {what}",
                        t.message_type
                    ))
                })?;
            return Ok(Some((
                t.clone(),
                k,
                format!("{what}: {name} ({}), as given", t.message_type),
            )));
        }
        let c = kinds(rec, role);
        match c.len() {
            0 => Ok(None),
            1 => Ok(Some((
                c[0].0.clone(),
                c[0].1,
                format!(
                    "{what}: {} ({}), the only {what} topic",
                    c[0].0.name, c[0].0.message_type
                ),
            ))),
            _ => Err(refuse(format!(
                "{} topics could be the {what}: {}; choose one with {flag}",
                c.len(),
                names(&c)
            ))),
        }
    };
    let (camera, camera_kind, why_camera) = pick(
        Role::Camera,
        &params.camera_topic,
        "`camera_topic`",
        "camera",
        &[Role::Camera],
    )?
    .ok_or_else(|| {
        refuse(format!(
            "no image topic (sensor_msgs CompressedImage or Image, foxglove CompressedImage or RawImage); its topics: {}",
            rec.topics
                .iter()
                .map(|t| format!("{} ({})", t.name, t.message_type))
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    let mut reasons = vec![why_camera];
    let (truth, pose) = if let Some((parent, child)) = &params.pose_tf {
        let tf = kinds(rec, Role::Transforms);
        if tf.is_empty() {
            return Err(refuse(format!(
                "ground truth from TF {parent}:{child} was asked for, but there is no /tf topic (tf2_msgs TFMessage or foxglove FrameTransforms)"
            )));
        }
        reasons.push(format!(
            "ground truth: {child} in {parent}, composed through {}",
            tf.iter()
                .map(|(t, _)| t.name.as_str())
                .collect::<Vec<_>>()
                .join(" and ")
        ));
        (
            TruthSource::Tf {
                parent: parent.clone(),
                child: child.clone(),
            },
            None,
        )
    } else {
        match pick(
            Role::Pose,
            &params.pose_topic,
            "`pose_topic` (or `pose_tf` PARENT:CHILD)",
            "ground truth",
            &[Role::Pose, Role::Odometry],
        )? {
            Some((t, k, why)) => {
                reasons.push(why);
                (
                    TruthSource::Topic {
                        topic: t.name.clone(),
                    },
                    Some((t, k)),
                )
            }
            None => {
                reasons.push(
                    "ground truth: none (no pose topic; `pose_topic` or `pose_tf` give one): frames localize without truth and cannot build a map".into(),
                );
                (TruthSource::None, None)
            }
        }
    };
    let odometry = match pick(
        Role::Odometry,
        &params.odom_topic,
        "`odom_topic`",
        "odometry",
        &[Role::Odometry, Role::Pose],
    )? {
        Some((t, _, _)) if pose.as_ref().is_some_and(|(p, _)| p.name == t.name) => {
            // The only odometry topic is the ground truth itself (simulators publish truth as
            // Odometry): it is not wheel odometry.
            reasons.push(format!("odometry: none ({} is the ground truth)", t.name));
            None
        }
        Some((t, _, why)) => {
            reasons.push(why);
            Some(t)
        }
        None => {
            reasons.push("odometry: none (no nav_msgs/Odometry topic): tracking needs one".into());
            None
        }
    };
    Ok(Selection {
        camera,
        camera_kind,
        truth,
        pose,
        odometry,
        reasons,
    })
}

fn message_error(rec: &Recording, topic: &str, index: u64, why: String) -> RecordingError {
    RecordingError::Message {
        path: rec.path.clone(),
        topic: topic.to_string(),
        index,
        why,
    }
}

/// Ground truth, odometry and the TF tree, read in one pass.
struct Motion {
    truth: PoseTrack,
    tf: TfTree,
    odometry: PoseTrack,
    pose_frame: String,
}

fn read_motion(rec: &Recording, sel: &Selection) -> Result<Motion, RecordingError> {
    let mut wanted: Vec<&str> = Vec::new();
    if let Some((t, _)) = &sel.pose {
        wanted.push(&t.name);
    }
    if let Some(t) = &sel.odometry {
        wanted.push(&t.name);
    }
    let tf_topics: Vec<(String, Kind)> = kinds(rec, Role::Transforms)
        .into_iter()
        .map(|(t, k)| (t.name.clone(), k))
        .collect();
    if matches!(sel.truth, TruthSource::Tf { .. }) {
        wanted.extend(tf_topics.iter().map(|(n, _)| n.as_str()));
    }
    let mut m = Motion {
        truth: PoseTrack::default(),
        tf: TfTree::default(),
        odometry: PoseTrack::default(),
        pose_frame: String::new(),
    };
    let mut frames: BTreeSet<String> = BTreeSet::new();
    rec.read(&wanted, |msg| {
        let kind = Kind::of(&msg.topic.message_type)
            .ok_or_else(|| message_error(rec, &msg.topic.name, msg.index, "unknown type".into()))?;
        let decoded = decode(kind, &msg.topic.encoding, msg.data)
            .map_err(|why| message_error(rec, &msg.topic.name, msg.index, why.0))?;
        let is_truth = sel
            .pose
            .as_ref()
            .is_some_and(|(t, _)| t.name == msg.topic.name);
        let is_odom = sel
            .odometry
            .as_ref()
            .is_some_and(|t| t.name == msg.topic.name);
        match decoded {
            Decoded::Pose {
                stamp_ns,
                frame_id,
                pose,
            } => {
                let stamp = message_time(stamp_ns, msg.log_time);
                if is_truth {
                    frames.insert(frame_id);
                    m.truth.push(stamp, pose);
                }
                if is_odom {
                    m.odometry.push(stamp, pose);
                }
            }
            Decoded::Transforms(ts) => {
                let is_static = msg.topic.name.ends_with("tf_static");
                for t in &ts {
                    m.tf.add(t, is_static);
                }
            }
            Decoded::Image { .. } => {}
        }
        Ok(())
    })?;
    m.truth.finish();
    m.odometry.finish();
    m.tf.finish();
    if frames.len() > 1 {
        return Err(RecordingError::Topics {
            path: rec.path.clone(),
            why: format!(
                "the ground-truth poses come in {} frames ({}); omniloc needs them in one map frame",
                frames.len(),
                frames.into_iter().collect::<Vec<_>>().join(", ")
            ),
        });
    }
    m.pose_frame = match &sel.truth {
        TruthSource::Tf { parent, child } => {
            m.tf.check_connects(parent, child)
                .map_err(|why| RecordingError::Topics {
                    path: rec.path.clone(),
                    why: why.0,
                })?;
            parent.clone()
        }
        _ => frames.into_iter().next().unwrap_or_else(|| "map".into()),
    };
    Ok(m)
}

/// A message's time: its header stamp, or the log time where the stamp is zero (some drivers).
fn message_time(stamp_ns: u64, log_time: u64) -> u64 {
    if stamp_ns == 0 {
        log_time
    } else {
        stamp_ns
    }
}

fn estimate_from_images(rec: &Recording, sel: &Selection) -> Result<RingEstimate, RecordingError> {
    let picked: BTreeSet<u64> = spread(sel.camera.count as usize, RING_FRAMES)
        .into_iter()
        .map(|i| i as u64)
        .collect();
    let mut jpegs = Vec::with_capacity(picked.len());
    rec.read(&[&sel.camera.name], |msg| {
        if picked.contains(&msg.index) {
            if let Ok(Decoded::Image { image, .. }) =
                decode(sel.camera_kind, &msg.topic.encoding, msg.data)
            {
                if let Ok((j, _)) = to_jpeg(image) {
                    jpegs.push(j);
                }
            }
        }
        Ok(())
    })?;
    estimate_jpegs(jpegs).map_err(|why| RecordingError::Topics {
        path: rec.path.clone(),
        why: format!(
            "the mirror ring could not be estimated from {}: {why}; give it with `center` CX,CY `radii` INNER,OUTER (or `calibration`)",
            sel.camera.name
        ),
    })
}

/// Ingests one recording into a log at `output`. Nothing is left at `output` on error.
pub fn ingest_recording(
    path: &Path,
    output: &Path,
    params: &Checked<RecordingParams>,
    progress: &dyn Progress,
) -> Result<RecordingReport, RecordingError> {
    let start = Instant::now();
    let rec = Recording::open(path)?;
    if rec.container == Container::Cold {
        return Err(RecordingError::Params(format!(
            "{} is a COLD folder: ingest it as one (`omniloc::source::ingest` reads every kind)",
            path.display()
        )));
    }
    let sel = choose_topics(&rec, params)?;
    let motion = read_motion(&rec, &sel)?;
    let max_gap_ns = (params.max_pose_gap_s * 1e9) as u64;
    let plan = params.rooms.as_deref().map(FloorPlan::read).transpose()?;
    if let (Some(plan), TruthSource::Topic { .. }) = (&plan, &sel.truth) {
        // The trajectory the plan must cover: the truth at its own samples (from TF, the
        // composed poses are checked after the images).
        let trajectory = truth_samples(&motion.truth);
        if !trajectory.is_empty() {
            plan.check_covers(&trajectory)?;
        }
    }
    let mut report = RecordingReport::empty(path, &rec, &sel, &motion, params);
    let mut calibration = match params.calibration {
        Some(c) => c,
        None => {
            let ring = estimate_from_images(&rec, &sel)?;
            let c = ring.calibration(ring.width, ring.height);
            report.estimated_ring = Some(ring);
            c
        }
    };

    let odometry: Vec<OdometrySample> = truth_samples_timed(&motion.odometry)
        .into_iter()
        .map(|(t, pose)| OdometrySample {
            time: ColdTime::from_nanos(t),
            pose,
        })
        .collect();
    let mut odom = odometry.iter().peekable();
    progress.set_length(sel.camera.count);
    let mut writer = LogWriter::create(output)?;
    let mut last_time: Option<(u64, u64)> = None;
    let mut truth_poses = Vec::new();
    rec.read(&[&sel.camera.name], |msg| {
        progress.inc(1);
        let index = msg.index;
        let bad = |why: String| message_error(&rec, &msg.topic.name, index, why);
        let (t, jpeg, reencoded, info) = match camera_jpeg(sel.camera_kind, &msg) {
            Ok(v) => v,
            Err(why) if params.skip_bad => {
                progress.println(&format!(
                    "warning: skipping {}: topic {}, message {index}: {why}",
                    rec.path.display(),
                    msg.topic.name
                ));
                report.skipped.push((index, why));
                return Ok(());
            }
            Err(why) => return Err(bad(why)),
        };
        if calibration.width == 0 {
            calibration = calibration.with_image_size(info.width, info.height);
            calibration
                .validate()
                .map_err(|why| bad(format!("calibration for this image size: {why}")))?;
        }
        if (info.width, info.height) != (calibration.width, calibration.height) {
            return Err(bad(format!(
                "image is {}x{}, the calibration is for {}x{}",
                info.width, info.height, calibration.width, calibration.height
            )));
        }
        let time = ColdTime::from_nanos(t);
        if let Some((prev, prev_index)) = last_time {
            if time.nanos() <= prev {
                return Err(bad(format!(
                    "its time {} s is not after message {prev_index}'s ({} s); omniloc needs images in time order, one per microsecond",
                    time.seconds(),
                    ColdTime::from_nanos(prev).seconds()
                )));
            }
        }
        last_time = Some((time.nanos(), index));
        while let Some(s) = odom.next_if(|s| s.time <= time) {
            writer.write_odometry(s)?;
            report.odometry += 1;
        }
        let truth = match &sel.truth {
            TruthSource::Topic { .. } => motion.truth.at(t, max_gap_ns).ok(),
            TruthSource::Tf { parent, child } => motion.tf.lookup(parent, child, t, max_gap_ns).ok(),
            TruthSource::None => None,
        };
        let name = format!("{index:06}_t{}.{:06}", time.sec, time.usec);
        match truth {
            Some(p) => {
                let pose = planar(&p);
                let room = match &plan {
                    Some(plan) => plan.room_near(pose.x, pose.y, NEAR_ROOM_M).unwrap_or_else(|| {
                        report.source.frames_outside_rooms += 1;
                        ""
                    }),
                    None => "",
                };
                writer.write_frame(time, &name, &jpeg, &pose, room)?;
                truth_poses.push(pose);
                report.source.frames_with_truth += 1;
            }
            None => {
                writer.write_frame_without_truth(time, &name, &jpeg)?;
                report.source.frames_without_truth += 1;
            }
        }
        report.source.images += 1;
        report.source.images_reencoded += usize::from(reencoded);
        report.image_bytes += jpeg.len() as u64;
        Ok(())
    })?;
    for s in odom {
        writer.write_odometry(s)?;
        report.odometry += 1;
    }
    if report.source.images == 0 {
        return Err(RecordingError::Topics {
            path: rec.path.clone(),
            why: format!(
                "topic {} has no usable image; nothing written",
                sel.camera.name
            ),
        });
    }
    if let (Some(plan), TruthSource::Tf { .. }) = (&plan, &sel.truth) {
        plan.check_covers(&truth_poses)?;
    }
    writer.finish(&log_info(path, &rec, params, calibration, &report))?;
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

impl RecordingReport {
    /// The report before any image is read: the choices made, no counts yet.
    fn empty(
        path: &Path,
        rec: &Recording,
        sel: &Selection,
        motion: &Motion,
        params: &RecordingParams,
    ) -> Self {
        Self {
            source: RecordingSource {
                recording: path.display().to_string(),
                container: rec.container.describe().to_string(),
                camera_topic: sel.camera.name.clone(),
                truth: sel.truth.clone(),
                pose_frame: motion.pose_frame.clone(),
                odometry_topic: sel.odometry.as_ref().map(|t| t.name.clone()),
                max_pose_gap_s: params.max_pose_gap_s,
                rooms: params.rooms.as_ref().map(|p| p.display().to_string()),
                images: 0,
                frames_with_truth: 0,
                frames_without_truth: 0,
                frames_outside_rooms: 0,
                images_reencoded: 0,
            },
            odometry: 0,
            estimated_ring: None,
            image_bytes: 0,
            seconds: 0.0,
            reasons: sel.reasons.clone(),
            skipped: Vec::new(),
        }
    }
}

/// A camera message as the log stores it: (time in ns, JPEG bytes, whether it had to be
/// encoded, the JPEG's size). The error says what is wrong with the message.
fn camera_jpeg(
    kind: Kind,
    msg: &super::Message,
) -> Result<(u64, Vec<u8>, bool, crate::image::JpegInfo), String> {
    let (t, image) = match decode(kind, &msg.topic.encoding, msg.data).map_err(|why| why.0)? {
        Decoded::Image {
            stamp_ns, image, ..
        } => (message_time(stamp_ns, msg.log_time), image),
        _ => return Err("not an image".to_string()),
    };
    let (jpeg, reencoded) = to_jpeg(image)?;
    let info = check_jpeg(&jpeg).map_err(|e| e.to_string())?;
    Ok((t, jpeg, reencoded, info))
}

/// The finished log's header: the sequence's facts, the camera and where the frames came from.
fn log_info(
    path: &Path,
    rec: &Recording,
    params: &RecordingParams,
    calibration: Calibration,
    report: &RecordingReport,
) -> LogInfo {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    LogInfo {
        format_version: FORMAT_VERSION,
        facts: SequenceFacts {
            lab: params.lab.clone().unwrap_or_default(),
            part: params.part.clone().unwrap_or_default(),
            condition: params.condition.clone().unwrap_or_default(),
            sequence: stem,
            source: format!("recording ({})", rec.container.describe()),
        },
        calibration,
        frames: report.source.images,
        source_folders: vec![path.display().to_string()],
        calibration_estimated: report
            .estimated_ring
            .as_ref()
            .map(|r| format!("estimated from the images: {}", r.describe())),
        calibration_uncertainty: report
            .estimated_ring
            .as_ref()
            .map(RingEstimate::uncertainty),
        recording: Some(report.source.clone()),
    }
}

fn truth_samples_timed(track: &PoseTrack) -> Vec<(u64, crate::cold::Pose2)> {
    track
        .samples()
        .iter()
        .map(|(t, p)| (*t, planar(p)))
        .collect()
}

fn truth_samples(track: &PoseTrack) -> Vec<crate::cold::Pose2> {
    track.samples().iter().map(|(_, p)| planar(p)).collect()
}
