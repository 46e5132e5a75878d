//! The one way in: whatever a user gives `ingest`, into one omniloc log. COLD sequence folders
//! (several go into one log, ordered by time: [`crate::ingest`]), a folder of JPEGs with a pose
//! table ([`crate::posed`]), or one recording of any container [`crate::recording::Recording`]
//! reads ([`crate::recording::ingest`]). `omniloc ingest` comes through here: which reader runs
//! is decided here, once (the readers stay public for what wants one kind only).

use std::path::{Path, PathBuf};

use crate::cold::SequenceFolder;
use crate::ingest::{IngestParams, IngestReport};
use crate::params::{Checked, Contains, Validate};
use crate::posed::{ingest_posed, PosedParams};
use crate::progress::Progress;
use crate::recording::ingest::{ingest_recording, RecordingParams, RecordingReport};
use crate::recording::RecordingError;

/// How to read a source of any kind (unchecked; see [`SourceParams::check`]): a recording's
/// parameters, and what only folders of images take.
#[derive(Debug, Clone)]
pub struct SourceParams {
    /// The topics, camera, truth gap, floor plan, lab facts and skipping: for recordings; the
    /// camera, lab facts and skipping also for folders, the gap and plan for a pose table.
    pub recording: RecordingParams,
    /// COLD folders: images whose name is not in places.lst take the label of the entry nearest
    /// in time within this many seconds.
    pub match_tolerance_s: f64,
    /// Folders: decode every JPEG fully (finds corrupt image data, about 3 ms an image).
    pub decode_check: bool,
    /// A pose table (CSV or TUM) for one folder of JPEGs that is neither a COLD folder nor a
    /// recording.
    pub poses: Option<PathBuf>,
}

impl Default for SourceParams {
    fn default() -> Self {
        let folders = IngestParams::default();
        SourceParams {
            recording: RecordingParams::default(),
            match_tolerance_s: folders.match_tolerance_s,
            decode_check: folders.decode_check,
            poses: None,
        }
    }
}

impl SourceParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, RecordingError> {
        Checked::new(self)
    }
}

impl Validate for SourceParams {
    type Error = RecordingError;
    /// As a recording's parameters and as a folder's.
    fn validate(&self) -> Result<(), RecordingError> {
        self.recording.validate()?;
        Contains::<IngestParams>::part(self)
            .validate()
            .map_err(RecordingError::Ingest)
    }
}

impl Contains<RecordingParams> for SourceParams {
    fn part(&self) -> RecordingParams {
        self.recording.clone()
    }
}

impl Contains<IngestParams> for SourceParams {
    fn part(&self) -> IngestParams {
        let r = &self.recording;
        IngestParams {
            calibration: r.calibration,
            lab: r.lab.clone(),
            part: r.part.clone(),
            condition: r.condition.clone(),
            skip_bad: r.skip_bad,
            match_tolerance_s: self.match_tolerance_s,
            decode_check: self.decode_check,
        }
    }
}

/// What an ingest did.
#[derive(Debug)]
pub enum Ingested {
    /// COLD folders, or a folder of JPEGs with a pose table.
    Folders(Box<IngestReport>),
    Recording(Box<RecordingReport>),
}

/// Ingests `sources` into one log at `output`; nothing is left there on error. One recording
/// (a path that is not a COLD folder) is read by its container; a pose table (`poses`) makes
/// the one folder a folder of posed JPEGs; anything else is COLD folders.
pub fn ingest(
    sources: &[PathBuf],
    output: &Path,
    params: &Checked<SourceParams>,
    progress: &dyn Progress,
) -> Result<Ingested, RecordingError> {
    if let Some(poses) = &params.poses {
        let [folder] = sources else {
            return Err(RecordingError::Params(
                "`poses` takes one folder of images".into(),
            ));
        };
        let instead = format!("with `poses` the poses come from {}", poses.display());
        refuse_recording_params(&params.recording, false, &instead)?;
        let posed = PosedParams {
            poses: poses.clone(),
            max_pose_gap_s: params.recording.max_pose_gap_s,
            rooms: params.recording.rooms.clone(),
        };
        let report = ingest_posed(folder, &posed, output, &params.part(), progress)?;
        return Ok(Ingested::Folders(Box::new(report)));
    }
    if let [one] = sources {
        if SequenceFolder::open(one).is_err() {
            let report = ingest_recording(one, output, &params.part(), progress)?;
            return Ok(Ingested::Recording(Box::new(report)));
        }
    }
    refuse_recording_params(
        &params.recording,
        true,
        "COLD folders carry poses in their image names and rooms in places.lst",
    )?;
    let report = crate::ingest::ingest(sources, output, &params.part(), progress)?;
    Ok(Ingested::Folders(Box::new(report)))
}

/// Refuses what only a recording reads, saying where a folder's poses come from `instead`;
/// `rooms` too where the folder has its own.
fn refuse_recording_params(
    r: &RecordingParams,
    rooms_too: bool,
    instead: &str,
) -> Result<(), RecordingError> {
    for (given, name) in [
        (r.camera_topic.is_some(), "camera_topic"),
        (r.pose_topic.is_some(), "pose_topic"),
        (r.pose_tf.is_some(), "pose_tf"),
        (r.odom_topic.is_some(), "odom_topic"),
        (rooms_too && r.rooms.is_some(), "rooms"),
    ] {
        if given {
            return Err(RecordingError::Params(format!(
                "`{name}` is for recordings (bags, MCAP); {instead}"
            )));
        }
    }
    Ok(())
}
