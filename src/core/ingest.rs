//! COLD sequence folders -> one omniloc log (MCAP).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::progress::Progress;

use crate::cold::{
    self, Calibration, ColdError, ImageName, OdometrySample, SequenceFacts, SequenceFolder,
};
use crate::image::check_jpeg;
use crate::image::ring::{spread, stats_of_jpegs, RingEstimate, RingStats, RING_FRAMES};
use crate::log::{Log, LogError, LogInfo, LogWriter, FORMAT_VERSION};
use crate::params::{Checked, Validate};

#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Cold(#[from] ColdError),
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("{path}: {why}")]
    BadImage { path: PathBuf, why: String },
    #[error("{path}: {why}")]
    Folder { path: PathBuf, why: String },
    #[error("{0}")]
    Params(String),
}

/// How to read the folders (unchecked; see [`IngestParams::check`]).
#[derive(Debug, Clone)]
pub struct IngestParams {
    /// Overrides any calibration file found beside the images. A width of 0 means "take the image
    /// size from the first image".
    pub calibration: Option<Calibration>,
    /// Overrides what `sequence.json` or the folder names say.
    pub lab: Option<String>,
    pub part: Option<String>,
    pub condition: Option<String>,
    /// Skip bad files with a warning instead of failing.
    pub skip_bad: bool,
    /// Images whose name is not in places.lst get the label of the entry nearest in time, if it is
    /// at most this far (cameras of one COLD sequence differ by a few milliseconds).
    pub match_tolerance_s: f64,
    /// Decode every JPEG fully (catches corrupt entropy data, costs ~3 ms per image).
    pub decode_check: bool,
}

impl Default for IngestParams {
    fn default() -> Self {
        Self {
            calibration: None,
            lab: None,
            part: None,
            condition: None,
            skip_bad: false,
            match_tolerance_s: 0.05,
            decode_check: false,
        }
    }
}

impl IngestParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, IngestError> {
        Checked::new(self)
    }

    /// The lab, part and condition given, in place of what the folders say.
    pub(crate) fn override_facts(&self, facts: &mut SequenceFacts) {
        for (given, field) in [
            (&self.lab, &mut facts.lab),
            (&self.part, &mut facts.part),
            (&self.condition, &mut facts.condition),
        ] {
            if let Some(v) = given {
                *field = v.clone();
            }
        }
    }
}

impl Validate for IngestParams {
    type Error = IngestError;
    fn validate(&self) -> Result<(), IngestError> {
        if !(self.match_tolerance_s >= 0.0 && self.match_tolerance_s < 10.0) {
            return Err(IngestError::Params(format!(
                "match tolerance {} s must be in [0, 10)",
                self.match_tolerance_s
            )));
        }
        if let Some(c) = self.calibration.filter(|c| c.width != 0) {
            c.validate()
                .map_err(|why| IngestError::Params(format!("calibration: {why}")))?;
        }
        Ok(())
    }
}

/// What an ingest did.
#[derive(Debug, Clone, Default)]
pub struct IngestReport {
    /// Set when no calibration was given or found: the ring estimated from the images.
    pub estimated_ring: Option<RingEstimate>,
    pub frames: usize,
    pub odometry: usize,
    pub image_bytes: u64,
    pub seconds: f64,
    /// Files skipped under `skip_bad`, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
}

impl IngestReport {
    pub fn megabytes_per_second(&self) -> f64 {
        self.image_bytes as f64 / 1e6 / self.seconds.max(1e-9)
    }
}

pub(crate) struct PlannedFrame {
    pub path: PathBuf,
    pub name: String,
    pub image: ImageName,
    pub room: String,
}

/// Of entries sorted by time (seconds), the one nearest `t`, if it is at most `tolerance` away.
pub(crate) fn nearest_in_time<T>(sorted: &[(f64, T)], t: f64, tolerance: f64) -> Option<&T> {
    let k = sorted.partition_point(|(s, _)| *s < t);
    [k.checked_sub(1), Some(k)]
        .into_iter()
        .flatten()
        .filter_map(|i| sorted.get(i))
        .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
        .filter(|(s, _)| (s - t).abs() <= tolerance)
        .map(|(_, v)| v)
}

/// Matches images to labels: by name first, else the nearest label in time within the tolerance.
fn plan_folder(
    folder: &SequenceFolder,
    params: &IngestParams,
    skipped: &mut Vec<(PathBuf, String)>,
) -> Result<Vec<PlannedFrame>, IngestError> {
    let places = cold::read_places(&folder.places)?;
    let by_name: HashMap<&str, &cold::Place> =
        places.iter().map(|p| (p.name.as_str(), p)).collect();
    let mut by_time: Vec<(f64, &cold::Place)> =
        places.iter().map(|p| (p.image.time.seconds(), p)).collect();
    by_time.sort_by(|a, b| a.0.total_cmp(&b.0));
    let files = folder.image_files()?;
    if files.is_empty() {
        return Err(IngestError::Folder {
            path: folder.image_dir.clone(),
            why: "no JPEG images (*.jpeg) in this folder".into(),
        });
    }
    let mut planned = Vec::with_capacity(files.len());
    let mut used = vec![false; places.len()];
    let index_of: HashMap<*const cold::Place, usize> = places
        .iter()
        .enumerate()
        .map(|(i, p)| (p as *const _, i))
        .collect();
    for path in files {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_string();
        let outcome = (|| {
            let image = ImageName::parse(&name).map_err(|why| {
                format!("image name does not parse as t<sec>.<usec>_x<m>_y<m>_a<rad>.jpeg: {why}")
            })?;
            let place = match by_name.get(name.as_str()) {
                Some(p) => *p,
                None => {
                    let t = image.time.seconds();
                    match nearest_in_time(&by_time, t, params.match_tolerance_s) {
                        Some(p) => *p,
                        None => {
                            return Err(format!(
                                "no room label: not in {} and no entry within {} s of its time",
                                folder.places.display(),
                                params.match_tolerance_s
                            ))
                        }
                    }
                }
            };
            Ok((image, place))
        })();
        match outcome {
            Ok((image, place)) => {
                used[index_of[&(place as *const _)]] = true;
                planned.push(PlannedFrame {
                    path,
                    name,
                    image,
                    room: place.room.clone(),
                });
            }
            Err(why) if params.skip_bad => skipped.push((path, why)),
            Err(why) => return Err(IngestError::BadImage { path, why }),
        }
    }
    let unused: Vec<&str> = places
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(p, _)| p.name.as_str())
        .collect();
    if !unused.is_empty() {
        let why = format!(
            "lists {} image(s) not in {} (first: {})",
            unused.len(),
            folder.image_dir.display(),
            unused[0]
        );
        if params.skip_bad {
            skipped.push((folder.places.clone(), why));
        } else {
            return Err(IngestError::Folder {
                path: folder.places.clone(),
                why,
            });
        }
    }
    Ok(planned)
}

fn read_facts(folder: &SequenceFolder) -> Result<SequenceFacts, IngestError> {
    match &folder.facts {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| ColdError::Io {
                path: path.clone(),
                source,
            })?;
            serde_json::from_str(&text).map_err(|e| IngestError::Folder {
                path: path.clone(),
                why: format!("not sequence facts: {e}"),
            })
        }
        None => Ok(SequenceFacts::guess(&folder.root)),
    }
}

/// Ingests the folders into one log at `output`. Nothing is left at `output` on error.
pub fn ingest(
    folders: &[PathBuf],
    output: &Path,
    params: &Checked<IngestParams>,
    progress: &dyn Progress,
) -> Result<IngestReport, IngestError> {
    let start = Instant::now();
    if folders.is_empty() {
        return Err(IngestError::Params("no sequence folder given".into()));
    }
    let mut report = IngestReport::default();
    let mut frames = Vec::new();
    let mut odometry: Vec<OdometrySample> = Vec::new();
    let mut calibration = params.calibration;
    let mut facts: Option<SequenceFacts> = None;
    for root in folders {
        let folder = SequenceFolder::open(root)?;
        frames.extend(plan_folder(&folder, params, &mut report.skipped)?);
        if let Some(odom) = &folder.odometry {
            odometry.extend(cold::read_odometry(odom)?);
        }
        if params.calibration.is_none() {
            let found = match &folder.calibration {
                Some(path) => Calibration::read(path)?,
                None => {
                    let ring = estimate_ring(root)?;
                    let c = ring.calibration(ring.width, ring.height);
                    if let Some(first) = &report.estimated_ring {
                        let apart =
                            (first.center_x - ring.center_x).hypot(first.center_y - ring.center_y);
                        if apart > 2.0 {
                            return Err(IngestError::Folder {
                                path: root.clone(),
                                why: format!("its mirror ring (estimated: {}) is {apart:.1} px from the first folder's; ingest such sequences into separate logs", ring.describe()),
                            });
                        }
                    } else {
                        report.estimated_ring = Some(ring);
                    }
                    match calibration {
                        Some(first) => first,
                        None => c,
                    }
                }
            };
            match calibration {
                Some(c) if c != found => {
                    return Err(IngestError::Folder { path: root.clone(), why: "its calibration differs from the first folder's; ingest such sequences into separate logs".into() })
                }
                _ => calibration = Some(found),
            }
        }
        if facts.is_none() {
            facts = Some(read_facts(&folder)?);
        }
    }
    let calibration = calibration.ok_or_else(|| IngestError::Params("no calibration".into()))?;
    let mut facts = facts.unwrap_or_default();
    params.override_facts(&mut facts);
    let sources = folders.iter().map(|p| p.display().to_string()).collect();
    write_log(
        Planned {
            frames,
            odometry,
            calibration,
            facts,
            sources,
        },
        output,
        params,
        report,
        progress,
    )
    .map(|mut report| {
        report.seconds = start.elapsed().as_secs_f64();
        report
    })
}

/// What an ingest writes: frames with their truth and room, odometry, the camera, the facts.
pub(crate) struct Planned {
    pub frames: Vec<PlannedFrame>,
    pub odometry: Vec<OdometrySample>,
    pub calibration: Calibration,
    pub facts: SequenceFacts,
    pub sources: Vec<String>,
}

/// Writes planned frames into one log at `output` (nothing is left there on error): each JPEG
/// checked against the calibration (the image size from the first where the calibration has
/// none), odometry interleaved by time.
pub(crate) fn write_log(
    planned: Planned,
    output: &Path,
    params: &IngestParams,
    mut report: IngestReport,
    progress: &dyn Progress,
) -> Result<IngestReport, IngestError> {
    let Planned {
        mut frames,
        mut odometry,
        mut calibration,
        facts,
        sources,
    } = planned;
    frames.sort_by(|a, b| a.image.time.cmp(&b.image.time).then(a.name.cmp(&b.name)));
    if let Some(w) = frames
        .windows(2)
        .find(|w| w[0].image.time == w[1].image.time)
    {
        return Err(IngestError::BadImage {
            path: w[1].path.clone(),
            why: format!("has the same timestamp as {}", w[0].name),
        });
    }
    odometry.sort_by_key(|s| s.time);

    progress.set_length(frames.len() as u64);
    let mut writer = LogWriter::create(output)?;
    let mut odom = odometry.iter().peekable();
    for f in &frames {
        progress.inc(1);
        let checked = std::fs::read(&f.path)
            .map_err(|e| e.to_string())
            .and_then(|bytes| {
                let info = check_jpeg(&bytes).map_err(|e| e.to_string())?;
                if calibration.width == 0 {
                    // Calibration from flags: the image size comes from the first image.
                    calibration = calibration.with_image_size(info.width, info.height);
                    calibration.validate().map_err(|e| e.0)?;
                }
                if (info.width, info.height) != (calibration.width, calibration.height) {
                    return Err(format!(
                        "image is {}x{}, the calibration is for {}x{}",
                        info.width, info.height, calibration.width, calibration.height
                    ));
                }
                if params.decode_check {
                    image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
                        .map_err(|e| format!("JPEG does not decode: {e}"))?;
                }
                Ok(bytes)
            });
        let bytes = match checked {
            Ok(b) => b,
            Err(why) if params.skip_bad => {
                progress.println(&format!("warning: skipping {}: {why}", f.path.display()));
                report.skipped.push((f.path.clone(), why));
                continue;
            }
            Err(why) => {
                return Err(IngestError::BadImage {
                    path: f.path.clone(),
                    why,
                })
            }
        };
        while let Some(s) = odom.next_if(|s| s.time <= f.image.time) {
            writer.write_odometry(s)?;
            report.odometry += 1;
        }
        writer.write_frame(f.image.time, &f.name, &bytes, &f.image.pose, &f.room)?;
        report.frames += 1;
        report.image_bytes += bytes.len() as u64;
    }
    for s in odom {
        writer.write_odometry(s)?;
        report.odometry += 1;
    }
    if report.frames == 0 {
        return Err(IngestError::Params(
            "no usable image in the given folders; nothing written".into(),
        ));
    }
    let info = LogInfo {
        format_version: FORMAT_VERSION,
        facts,
        calibration,
        frames: report.frames,
        source_folders: sources,
        calibration_estimated: report
            .estimated_ring
            .as_ref()
            .map(|r| format!("estimated from the images: {}", r.describe())),
        calibration_uncertainty: report
            .estimated_ring
            .as_ref()
            .map(RingEstimate::uncertainty),
        recording: None,
    };
    writer.finish(&info)?;
    Ok(report)
}

/// The mirror ring of one JPEG, a folder of them (a COLD sequence's `omni_cam/` or the folder
/// itself; no `places.lst` needed) or an image log, from at most [`RING_FRAMES`]
/// frames evenly spread. The error names the source and says which flags to give instead.
pub fn estimate_ring(source: &Path) -> Result<RingEstimate, IngestError> {
    ring_stats(source)?
        .estimate()
        .map_err(|e| ring_failed(source, e.to_string()))
}

fn ring_failed(source: &Path, why: String) -> IngestError {
    IngestError::Folder {
        path: source.into(),
        why,
    }
}

/// The luma sums [`estimate_ring`] reads (for pictures of the mean image also where no ring is
/// found).
pub fn ring_stats(source: &Path) -> Result<RingStats, IngestError> {
    let failed = |why: String| ring_failed(source, why);
    let jpegs: Vec<Vec<u8>> = if cold::is_jpeg_name(source) {
        vec![std::fs::read(source).map_err(|e| failed(e.to_string()))?]
    } else if source.is_dir() {
        let files =
            cold::jpeg_files(&cold::image_dir_of(source)).map_err(|e| failed(e.to_string()))?;
        if files.is_empty() {
            return Err(failed("no JPEG images here".into()));
        }
        spread(files.len(), RING_FRAMES)
            .into_iter()
            .filter_map(|i| std::fs::read(&files[i]).ok())
            .collect()
    } else {
        let log = Log::open(source)?;
        let frames = log.info()?.frames;
        let picked: std::collections::BTreeSet<usize> =
            spread(frames, RING_FRAMES).into_iter().collect();
        let mut jpegs = Vec::with_capacity(picked.len());
        for f in log.frames()? {
            let f = f?;
            if picked.contains(&f.index) {
                jpegs.push(f.jpeg);
            }
        }
        jpegs
    };
    stats_of_jpegs(&jpegs).map_err(|e| failed(e.to_string()))
}

/// Two consecutive frames' JPEGs and the true heading change between them (rad).
pub type TurningPair = (Vec<u8>, Vec<u8>, f64);

/// Up to 60 pairs of consecutive frames (at most 1 s apart: farther, the robot has also moved
/// too far for the images to compare) of a sequence folder or image log with their true heading
/// change (from the COLD names, or the log's poses), for [`crate::compass::check_turning`]; empty without
/// ground-truth headings.
pub fn turning_pairs(source: &Path) -> Result<Vec<TurningPair>, IngestError> {
    const PAIRS: usize = 60;
    let turn = |a: f64, b: f64| crate::cold::wrap_angle(b - a);
    let mut out = Vec::new();
    if cold::is_jpeg_name(source) {
        // One image: no pair to check the turning against.
    } else if source.is_dir() {
        let files = cold::jpeg_files(&cold::image_dir_of(source))?;
        let name = |p: &Path| {
            p.file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| ImageName::parse(n).ok())
        };
        for i in spread(files.len().saturating_sub(1), PAIRS) {
            let (a, b) = (&files[i], &files[i + 1]);
            let (Some(na), Some(nb)) = (name(a), name(b)) else {
                continue;
            };
            if (nb.time.seconds() - na.time.seconds()).abs() > 1.0 {
                continue;
            }
            if let (Ok(ja), Ok(jb)) = (std::fs::read(a), std::fs::read(b)) {
                out.push((ja, jb, turn(na.pose.heading, nb.pose.heading)));
            }
        }
    } else {
        let log = Log::open(source)?;
        let frames = log.info()?.frames;
        let picked: std::collections::BTreeSet<usize> = spread(frames.saturating_sub(1), PAIRS)
            .into_iter()
            .collect();
        let mut previous: Option<crate::Frame> = None;
        for f in log.frames()? {
            let f = f?;
            if let Some(p) = previous.take() {
                if (f.time.seconds() - p.time.seconds()).abs() <= 1.0 {
                    out.push((p.jpeg, f.jpeg.clone(), turn(p.pose.heading, f.pose.heading)));
                }
            }
            if picked.contains(&f.index) {
                previous = Some(f);
            }
        }
    }
    Ok(out)
}
