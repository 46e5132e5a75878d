//! The training set of a map: descriptors and poses of the training logs, thinned along the path,
//! with augmented copies, and where each came from.
//!
//! Image logs are described here (each unwarped with its own calibration); descriptor logs from
//! `omniloc describe -o` are read as they are, so descriptors are not computed twice. All inputs
//! must share one descriptor configuration.

use std::path::PathBuf;

use ndarray::Array2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cold::{Calibration, Pose2, RingUncertainty, SameCamera};
use crate::descriptor::{DescribeError, Describer, DescriptorConfig};
use crate::image::augment::{augment, AugmentParams};
use crate::image::Panorama;
use crate::log::{Log, LogError, LogInfo};
use crate::odometry::{step_pairs, Motion, OdometryNoise, OdometryTrack};
use crate::params::{Checked, Validate};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error(transparent)]
    Describe(#[from] DescribeError),
    #[error("{path}: {why}")]
    Input { path: PathBuf, why: String },
    #[error("{0}")]
    Params(String),
    #[error(transparent)]
    Augment(#[from] crate::image::augment::AugmentError),
    /// The thinning distance (the command line's `--thin`).
    #[error("thin {0}: must be a distance in metres, 0 or more")]
    Thin(f64),
}

/// Blocks of consecutive training images across the whole set (cross-validation deals them to folds).
pub const BLOCKS: usize = 40;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingParams {
    /// Keep one image every this many metres along each log's path (0 keeps all).
    pub thin_metres: f64,
    pub augment: Option<AugmentParams>,
    pub seed: u64,
}

impl TrainingParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, TrainError> {
        Checked::new(self)
    }
}

impl Validate for TrainingParams {
    type Error = TrainError;
    fn validate(&self) -> Result<(), TrainError> {
        if !(self.thin_metres >= 0.0 && self.thin_metres.is_finite()) {
            return Err(TrainError::Thin(self.thin_metres));
        }
        if let Some(augment) = &self.augment {
            augment.validate()?;
        }
        Ok(())
    }
}

/// One input log, as the map records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Source {
    /// The file name as given.
    pub name: String,
    pub sha256: String,
    /// "images" or "descriptors".
    pub kind: String,
    pub frames: usize,
    pub kept: usize,
    pub lab: String,
    pub condition: String,
    pub calibration: Option<Calibration>,
    /// The one-sigma uncertainty of `calibration` where it was estimated from the images.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_uncertainty: Option<RingUncertainty>,
    /// Steps of odometry against ground truth this log gave the noise estimate.
    #[serde(default)]
    pub odometry_steps: usize,
    /// The day (UTC, YYYY-MM-DD) `map update` added this log; none for the logs the map was
    /// built from (a build stores no clock time, so the same inputs give the same bytes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added: Option<String>,
}

pub struct TrainingSet {
    pub config: DescriptorConfig,
    /// One row per kept training image.
    pub descriptors: Array2<f32>,
    pub poses: Vec<Pose2>,
    pub rooms: Vec<String>,
    pub names: Vec<String>,
    /// Index into `sources`.
    pub source: Vec<u32>,
    pub block: Vec<usize>,
    /// Compass edge images, n x [`crate::compass::EDGE_LEN`], when every input is an image log.
    pub edges: Option<Vec<u8>>,
    /// Augmented copies, and the row each was made from.
    pub augmented: Array2<f32>,
    pub augmented_of: Vec<usize>,
    pub sources: Vec<Source>,
    /// The training logs' odometry noise against their ground truth (none without odometry).
    pub odometry_noise: Option<OdometryNoise>,
    /// The (odometry motion, true motion) steps it was fitted on, and the source of each: kept
    /// in the map so `map update` refits the noise on exactly the steps of the sources it holds.
    pub odometry_steps: Vec<(Motion, Motion)>,
    pub odometry_source: Vec<u32>,
}

impl TrainingSet {
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
}

/// The descriptor configuration of a descriptor log, or None for an image log.
pub fn descriptor_log_config(log: &Log) -> Result<Option<DescriptorConfig>, TrainError> {
    match log.descriptor_config() {
        Ok(json) => serde_json::from_str(json)
            .map(Some)
            .map_err(|e| TrainError::Input {
                path: log.path().into(),
                why: format!("descriptor configuration does not parse: {e}"),
            }),
        Err(_) => Ok(None),
    }
}

struct Kept {
    values: Vec<f32>,
    pose: Pose2,
    room: String,
    name: String,
    panorama: Option<Panorama>,
    /// The compass edge image (image logs only).
    edges: Option<Vec<u8>>,
}

/// Reads (and where needed describes) every training log. `flags_config` describes image logs
/// unless a descriptor log is given, whose configuration then holds for all.
pub fn load_training(
    logs: &[PathBuf],
    flags_config: &DescriptorConfig,
    params: &Checked<TrainingParams>,
    bar: &crate::progress::ProgressFactory,
) -> Result<TrainingSet, TrainError> {
    load_training_hashed(logs, None, None, flags_config, params, bar)
}

/// A map's camera: its ring, and that ring's uncertainty where it was estimated from the images.
pub type Camera = (Calibration, Option<RingUncertainty>);

/// [`load_training`], given the logs' SHA-256 where the caller has already read them whole
/// (`map update`, which refuses a recording already in the map before describing it).
///
/// Image logs are unwarped with one camera's ring: `camera` (a map's, when one grows) or else the
/// first image log's. A log whose ring was estimated from its images and agrees with that one
/// within their uncertainty is the same camera, and is unwarped with that ring too.
pub(crate) fn load_training_hashed(
    logs: &[PathBuf],
    sha256: Option<&[String]>,
    camera: Option<Camera>,
    flags_config: &DescriptorConfig,
    params: &Checked<TrainingParams>,
    bar: &crate::progress::ProgressFactory,
) -> Result<TrainingSet, TrainError> {
    if logs.is_empty() {
        return Err(TrainError::Params("no training logs given".into()));
    }
    let opened: Vec<Log> = logs
        .iter()
        .map(|p| Log::open(p))
        .collect::<Result<_, _>>()?;
    let config = common_config(&opened, flags_config, params)?;
    let mut gathered = Gathered {
        camera,
        ..Gathered::default()
    };
    let mut sources = Vec::new();
    for (si, log) in opened.iter().enumerate() {
        let known = sha256.and_then(|h| h.get(si)).map(String::as_str);
        sources.push(gathered.read(log, si as u32, known, &config, params, bar)?);
    }
    let Gathered {
        kept,
        source_of,
        odometry_pairs,
        odometry_source,
        camera: _,
    } = gathered;
    let n = kept.len();
    let length = kept[0].values.len();
    let (augmented, augmented_of) = match &params.augment {
        Some(aug) => augment_all(&kept, &config, aug, params.seed, bar)?,
        None => (Array2::<f32>::zeros((0, length)), Vec::new()),
    };
    let descriptors = Array2::from_shape_vec(
        (n, length),
        kept.iter().flat_map(|k| k.values.iter().copied()).collect(),
    )
    .map_err(|e| TrainError::Params(e.to_string()))?;
    let edges = kept
        .iter()
        .map(|k| k.edges.clone())
        .collect::<Option<Vec<_>>>()
        .map(|e| e.concat());
    Ok(TrainingSet {
        config,
        edges,
        descriptors,
        poses: kept.iter().map(|k| k.pose).collect(),
        rooms: kept.iter().map(|k| k.room.clone()).collect(),
        names: kept.iter().map(|k| k.name.clone()).collect(),
        block: blocks_along(&source_of),
        source: source_of,
        augmented,
        augmented_of,
        sources,
        odometry_noise: OdometryNoise::fit(&odometry_pairs),
        odometry_steps: odometry_pairs,
        odometry_source,
    })
}

/// The one descriptor configuration of a training set: that of its descriptor logs (which must
/// agree), else `flags_config`; descriptor logs cannot be augmented.
fn common_config(
    opened: &[Log],
    flags_config: &DescriptorConfig,
    params: &TrainingParams,
) -> Result<DescriptorConfig, TrainError> {
    let mut config: Option<(DescriptorConfig, PathBuf)> = None;
    for log in opened {
        if let Some(c) = descriptor_log_config(log)? {
            match &config {
                Some((first, from)) if *first != c => {
                    return Err(TrainError::Input {
                        path: log.path().into(),
                        why: format!(
                            "made with another descriptor configuration than {} ({} vs {}): one map needs one descriptor",
                            from.display(),
                            serde_json::to_string(&c).unwrap_or_else(|e| e.to_string()),
                            serde_json::to_string(first).unwrap_or_else(|e| e.to_string())
                        ),
                    })
                }
                Some(_) => {}
                None => config = Some((c, log.path().into())),
            }
        }
    }
    let descriptor_logs = config.is_some();
    if descriptor_logs && params.augment.is_some() {
        if let Some(log) = opened.iter().find(|l| l.descriptor_config().is_ok()) {
            return Err(TrainError::Input {
                path: log.path().into(),
                why: "a descriptor log has no images to augment: give the image log instead, or no `augment`".into(),
            });
        }
    }
    Ok(config.map(|c| c.0).unwrap_or_else(|| flags_config.clone()))
}

/// What the training logs give, gathered log by log.
#[derive(Default)]
struct Gathered {
    kept: Vec<Kept>,
    /// The source of each kept image.
    source_of: Vec<u32>,
    odometry_pairs: Vec<(Motion, Motion)>,
    odometry_source: Vec<u32>,
    /// The camera image logs are unwarped with: the map's, or the first image log's.
    camera: Option<Camera>,
}

/// One log's frames with ground truth as they are read: thinned along its path, checked
/// against the images before them.
struct Thinning<'a> {
    gathered: &'a mut Gathered,
    path: &'a std::path::Path,
    source: u32,
    thin_metres: f64,
    keep_panoramas: bool,
    last: Option<Pose2>,
    frames: usize,
    truths: Vec<(u64, Pose2)>,
}

/// One frame with ground truth, from a descriptor log (no panorama) or an image log.
struct Offered {
    time_ns: u64,
    values: Vec<f32>,
    pose: Pose2,
    room: String,
    name: String,
    panorama: Option<Panorama>,
    index: usize,
}

impl Thinning<'_> {
    fn offer(&mut self, f: Offered) -> Result<(), TrainError> {
        self.frames += 1;
        self.truths.push((f.time_ns, f.pose));
        let (values, index, name) = (&f.values, f.index, &f.name);
        if let Some(first) = self
            .gathered
            .kept
            .first()
            .filter(|k| k.values.len() != values.len())
        {
            return Err(TrainError::Input {
                path: self.path.into(),
                why: format!(
                    "record {index} ({name}): {} values where earlier records have {}",
                    values.len(),
                    first.values.len()
                ),
            });
        }
        if let Some(bad) = values.iter().position(|v| !v.is_finite()) {
            return Err(TrainError::Input {
                path: self.path.into(),
                why: format!(
                    "record {index} ({name}): descriptor value {bad} is {}",
                    values[bad]
                ),
            });
        }
        if self
            .last
            .is_none_or(|l| l.distance(&f.pose) >= self.thin_metres)
        {
            self.last = Some(f.pose);
            let edges = f.panorama.as_ref().map(crate::compass::edge_image);
            let keep_panoramas = self.keep_panoramas;
            self.gathered.kept.push(Kept {
                values: f.values,
                pose: f.pose,
                room: f.room,
                name: f.name,
                panorama: f.panorama.filter(|_| keep_panoramas),
                edges,
            });
            self.gathered.source_of.push(self.source);
        }
        Ok(())
    }
}

impl Gathered {
    /// Reads one training log (describing it if it is an image log) into the set: its kept
    /// images, its odometry steps against truth, and the source the map records for it.
    fn read(
        &mut self,
        log: &Log,
        si: u32,
        sha256: Option<&str>,
        config: &DescriptorConfig,
        params: &TrainingParams,
        bar: &crate::progress::ProgressFactory,
    ) -> Result<Source, TrainError> {
        let path = log.path().to_path_buf();
        if !log.has_topic(crate::log::IMAGE_TOPIC) && !log.has_topic(crate::log::DESCRIPTOR_TOPIC) {
            return Err(TrainError::Input {
                path,
                why: "no images and no descriptors: an empty training log".into(),
            });
        }
        let mut info = log.info().ok().cloned();
        if let Some(info) = info
            .as_mut()
            .filter(|_| log.has_topic(crate::log::IMAGE_TOPIC))
        {
            match &self.camera {
                Some((ring, uncertainty)) => {
                    let agrees = ring.same_camera_as(
                        uncertainty.as_ref(),
                        &info.calibration,
                        info.calibration_uncertainty.as_ref(),
                    );
                    if let Ok(SameCamera::WithinUncertainty(_)) = agrees {
                        info.calibration = *ring;
                        info.calibration_uncertainty = *uncertainty;
                    }
                }
                None => self.camera = Some((info.calibration, info.calibration_uncertainty)),
            }
        }
        let before = self.kept.len();
        let mut thinning = Thinning {
            gathered: self,
            path: &path,
            source: si,
            thin_metres: params.thin_metres,
            keep_panoramas: params.augment.is_some(),
            last: None,
            frames: 0,
            truths: Vec::new(),
        };
        let kind = if log.descriptor_config().is_ok() {
            thinning.read_descriptors(log)?;
            "descriptors"
        } else {
            let info = info.as_ref().ok_or_else(|| TrainError::Input {
                path: path.clone(),
                why: "an image log without its log info".into(),
            })?;
            thinning.read_images(log, info, config, si, bar)?;
            "images"
        };
        let (frames, truths) = (thinning.frames, std::mem::take(&mut thinning.truths));
        let count = self.kept.len() - before;
        let odometry_steps = if log.has_topic(crate::log::ODOMETRY_TOPIC) {
            let samples: Vec<_> = log.odometry()?.collect::<Result<_, _>>()?;
            let pairs = OdometryTrack::new(samples)
                .map(|t| step_pairs(&t, &truths))
                .unwrap_or_default();
            let n = pairs.len();
            self.odometry_pairs.extend(pairs);
            self.odometry_source.extend(std::iter::repeat_n(si, n));
            n
        } else {
            0
        };
        if count == 0 {
            return Err(TrainError::Input {
                path: log.path().into(),
                why: "no images with ground truth: an empty training log, or a recording ingested without poses (`pose_topic`, `pose_tf`, `max_pose_gap`)".into(),
            });
        }
        Ok(Source {
            name: log.path().display().to_string(),
            sha256: match sha256 {
                Some(known) => known.to_string(),
                None => crate::fsio::sha256_file(log.path()).map_err(|e| TrainError::Input {
                    path: log.path().into(),
                    why: e.to_string(),
                })?,
            },
            kind: kind.to_string(),
            frames,
            kept: count,
            lab: info
                .as_ref()
                .map(|i| i.facts.lab.clone())
                .unwrap_or_default(),
            condition: info
                .as_ref()
                .map(|i| i.facts.condition.clone())
                .unwrap_or_default(),
            calibration: info
                .as_ref()
                .map(|i| i.calibration)
                .filter(|_| kind == "images"),
            calibration_uncertainty: info
                .and_then(|i| i.calibration_uncertainty)
                .filter(|_| kind == "images"),
            odometry_steps,
            added: None,
        })
    }
}

impl Thinning<'_> {
    fn read_descriptors(&mut self, log: &Log) -> Result<(), TrainError> {
        for (index, r) in log.descriptors()?.enumerate() {
            let r = r?;
            // Images without ground truth localize, but have no place in a map.
            if !r.truth {
                continue;
            }
            self.offer(Offered {
                time_ns: r.timestamp.nanos(),
                values: r.values,
                pose: r.pose,
                room: r.room,
                name: r.image_name,
                panorama: None,
                index,
            })?;
        }
        Ok(())
    }

    fn read_images(
        &mut self,
        log: &Log,
        info: &LogInfo,
        config: &DescriptorConfig,
        si: u32,
        bar: &crate::progress::ProgressFactory,
    ) -> Result<(), TrainError> {
        let describer = Describer::new(config, info, self.path)?;
        let progress = bar(&format!("describe {}", si + 1));
        progress.set_length(info.frames as u64);
        let mut err = None;
        describer.for_each(log, progress.as_ref(), |frame, pano, values| {
            if err.is_none() && frame.truth {
                let offered = Offered {
                    time_ns: frame.time.nanos(),
                    values,
                    pose: frame.pose,
                    room: frame.room,
                    name: frame.image_name,
                    panorama: Some(pano),
                    index: frame.index,
                };
                if let Err(e) = self.offer(offered) {
                    err = Some(e);
                }
            }
            Ok(())
        })?;
        progress.finish();
        err.map_or(Ok(()), Err)
    }
}

/// The augmented copies of every kept image, described, and the image each was made from.
fn augment_all(
    kept: &[Kept],
    config: &DescriptorConfig,
    aug: &AugmentParams,
    seed: u64,
    bar: &crate::progress::ProgressFactory,
) -> Result<(Array2<f32>, Vec<usize>), TrainError> {
    let length = kept[0].values.len();
    let descriptor = config.build().map_err(DescribeError::from)?;
    let jobs: Vec<(usize, usize)> = (0..kept.len())
        .flat_map(|i| (0..aug.copies).map(move |c| (i, c)))
        .collect();
    let progress = bar("augment");
    progress.set_length(jobs.len() as u64);
    let rows: Vec<Vec<f32>> = jobs
        .par_iter()
        .map(|&(i, c)| {
            let pano = kept[i]
                .panorama
                .as_ref()
                .expect("image logs keep panoramas when augmenting");
            let copy = augment(pano, aug, seed, i as u64, c as u64);
            let v = descriptor.describe(&copy).map_err(DescribeError::from);
            progress.inc(1);
            v
        })
        .collect::<Result<_, _>>()?;
    progress.finish();
    let augmented = Array2::from_shape_vec((rows.len(), length), rows.concat())
        .map_err(|e| TrainError::Params(e.to_string()))?;
    Ok((augmented, jobs.iter().map(|j| j.0).collect()))
}

/// The cross-validation block of each training image, given the source of each in order:
/// about [`BLOCKS`] blocks of consecutive images over the whole set, never spanning two logs.
pub fn blocks_along(source_of: &[u32]) -> Vec<usize> {
    let n = source_of.len();
    let block_size = n.div_ceil(BLOCKS).max(1);
    let mut block = Vec::with_capacity(n);
    let (mut next_block, mut in_block, mut prev_source) = (0usize, 0usize, u32::MAX);
    for &s in source_of {
        if s != prev_source || in_block == block_size {
            if prev_source != u32::MAX {
                next_block += 1;
            }
            in_block = 0;
            prev_source = s;
        }
        block.push(next_block);
        in_block += 1;
    }
    block
}
