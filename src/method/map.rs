//! The two-layer map: the configuration, where it came from, the training images (descriptors and
//! poses), the zones and their representatives (high layer), the rough classifier and the per-zone
//! fine step (low layer). Built once by [`build_map`], kept as one `.omap` file.
//!
//! # The `.omap` file (format version 1)
//! A safetensors file ([`crate::store`]): Python reads it with `safetensors.numpy.load_file`.
//! Arrays: `images.descriptors` (n x length, f32), `images.poses` (n x 3: x, y, heading; f64),
//! `images.zone`, `images.source` and `images.block` (n, u32: zone, input log, cross-validation block), `zones.representatives` (zones x length, f32),
//! `standardiser.mean` / `.scale` (length, f64), `rough.*` (the classifier's arrays),
//! `fine.<zone>.*` (regression networks), `images.compass` (n x 32 x 128 u8 edge images for the
//! visual compass; `--no-panoramas` drops them), `images.signature` (n x 4 x 128 heading
//! signatures), `odometry.steps` / `.source` (the steps the odometry noise was fitted on, for
//! `map update`), `checksum.sha256`. The header's `__metadata__["omniloc"]`
//! is a JSON document ([`MapDocument`]): format version, configuration, sources with SHA-256,
//! omniloc's version, image names and rooms, zone names, silhouettes, chosen hyperparameters with
//! their cross-validation scores, the calibration temperature and the confusion matrix. A build
//! stores no clock time: the same inputs and seed give the same bytes (an update records the day
//! it added each recording, which `--date` fixes).

use std::path::{Path, PathBuf};

use ndarray::{Array2, ArrayView2, Axis};
use serde::{Deserialize, Serialize};

use crate::cold::Pose2;
use crate::compass;
use crate::descriptor::DescriptorConfig;
use crate::fine::regression::{ZoneRegressionReport, ZoneRegressor, ZoneRows};
use crate::fine::{FineError, FineEstimate, FineKind};
use crate::image::augment::AugmentParams;
use crate::odometry::{Motion, OdometryNoise};
use crate::params::{Checked, Validate};
use crate::rough::{
    fit_nearest_untuned, fit_rough, load_model, refit_rough, untunable, FittedRough, RoughData,
    RoughError, RoughKind, RoughReport, Standardiser,
};
use crate::search::{set_names, MapSearch, SearchKind, StoredGraphs, StoredIndex, StoredLists};
use crate::store::{SharedF32, Store, StoreError};
use crate::train::{load_training, Source, TrainError, TrainingParams, TrainingSet};
use crate::zones::{fit_zones, ZoneError, ZoneMethod, Zones};

/// The `.omap` layout this omniloc writes and reads.
pub const MAP_FORMAT_VERSION: u32 = 1;
const DOCUMENT_KEY: &str = "omniloc";
const KIND: &str = "omniloc.map";

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Zones(#[from] ZoneError),
    #[error(transparent)]
    Rough(#[from] RoughError),
    #[error(transparent)]
    Fine(#[from] FineError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{path}: {why}")]
    Format { path: PathBuf, why: String },
    /// A value that does not serialise to JSON (never expected: every field is plain data).
    #[error("{what} does not serialise: {source}")]
    Serialise {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
    /// `augment_classifier` without `augment` (the command line's `--augment-classifier`).
    #[error("augment_classifier needs augment: there are no augmented copies to train on")]
    ClassifierWithoutCopies,
}

/// Everything that decides what map comes out, besides the training logs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapParams {
    pub descriptor: DescriptorConfig,
    pub zones: ZoneMethod,
    pub rough: RoughKind,
    pub fine: FineKind,
    pub augment: Option<AugmentParams>,
    /// Also train the classifier on the augmented copies (always used by regression).
    pub augment_classifier: bool,
    pub thin_metres: f64,
    pub seed: u64,
    /// Keep each image's compass edge image (4 KB) for the visual-compass baseline.
    #[serde(default = "keep_by_default")]
    pub keep_panoramas: bool,
}

fn keep_by_default() -> bool {
    true
}

/// The measured best configuration (README, `bench --maps`): HOG of the default panorama, one
/// zone per room, shrinkage LDA, retrieval inside the zone, one training image per 0.3 m of path,
/// seed 1, compass panoramas kept.
impl Default for MapParams {
    fn default() -> Self {
        Self {
            descriptor: DescriptorConfig::new(
                crate::image::PanoramaSize::default(),
                crate::descriptor::DescriptorKind::Hog(crate::descriptor::hog::HogParams::default()),
            ),
            zones: ZoneMethod::Rooms,
            rough: RoughKind::Lda,
            fine: FineKind::Retrieval,
            augment: None,
            augment_classifier: false,
            thin_metres: 0.3,
            seed: 1,
            keep_panoramas: true,
        }
    }
}

impl MapParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, MapError> {
        Checked::new(self)
    }
}

impl Validate for MapParams {
    type Error = MapError;
    fn validate(&self) -> Result<(), MapError> {
        TrainingParams {
            thin_metres: self.thin_metres,
            augment: self.augment.clone(),
            seed: self.seed,
        }
        .check()?;
        if self.augment_classifier && self.augment.is_none() {
            return Err(MapError::ClassifierWithoutCopies);
        }
        Ok(())
    }
}

/// The map's JSON document: everything but the arrays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapDocument {
    pub kind: String,
    pub format_version: u32,
    pub omniloc_version: String,
    pub config: MapParams,
    pub sources: Vec<Source>,
    pub images: usize,
    pub length: usize,
    pub augmented_images: usize,
    pub image_names: Vec<String>,
    pub image_rooms: Vec<String>,
    pub zone_names: Vec<String>,
    pub zone_sizes: Vec<usize>,
    /// The most common room label in each zone, and its share of the zone.
    pub zone_rooms: Vec<(String, f64)>,
    pub silhouettes: Vec<(usize, f64)>,
    pub bandwidth: Option<f64>,
    pub rough: RoughReport,
    /// Why the configured rough classifier gave way to the nearest representative (zones of one
    /// image cannot tune it); absent where it did not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rough_fallback: Option<String>,
    pub fine_zones: Vec<ZoneRegressionReport>,
    /// The training logs' odometry noise, for tracking (`localize --track`); absent when they had
    /// no odometry.
    #[serde(default)]
    pub odometry_noise: Option<OdometryNoise>,
}

pub struct Map {
    pub document: MapDocument,
    pub descriptors: Descriptors,
    pub poses: Vec<Pose2>,
    pub source: Vec<u32>,
    /// Cross-validation block of each training image (consecutive images along the path).
    pub block: Vec<usize>,
    pub zones: Zones,
    pub standardiser: Standardiser,
    pub rough: FittedRough,
    /// Training images of each zone.
    pub members: Vec<Vec<usize>>,
    /// One per zone for regression, none for retrieval.
    pub regressors: Vec<ZoneRegressor>,
    /// Compass edge images (n x [`compass::EDGE_LEN`]), unless dropped or built from descriptor logs.
    pub edges: Option<Vec<u8>>,
    /// Heading signatures (n x [`compass::SIGNATURE_LEN`]), when built from image logs.
    pub signatures: Option<Vec<f32>>,
    /// The (odometry, true) motion steps the odometry noise was fitted on, and their sources.
    pub odometry_steps: Vec<(Motion, Motion)>,
    pub odometry_source: Vec<u32>,
    /// The zones' and the whole map's searchers, made at the first search ([`Map::search`]).
    pub search: std::sync::OnceLock<MapSearch>,
    /// A loaded map's stored index (its axes and lists), which the first search reads instead
    /// of building them; none for a map built in this process, or one without a large set.
    pub index: Option<StoredIndex>,
    /// A loaded map's stored graphs (saved under [`SearchKind::Graph`]), which the first search
    /// under that kind reads instead of building them.
    pub graphs: Option<StoredGraphs>,
    /// How [`Map::search`] searches large sets: the reader's choice; a map loaded with stored
    /// graphs is searched through them unless the reader chooses otherwise. A map saved under
    /// [`SearchKind::Graph`] keeps its large sets' graphs.
    pub search_kind: SearchKind,
}

/// The map images' descriptors (images x length, row after row): the map's own, or, in a
/// loaded map, read in place from its file (memory-mapped: loading reads the file once for its
/// checksum, through the page cache, but does not copy the descriptors into memory).
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptors {
    images: usize,
    length: usize,
    values: SharedF32,
}

impl Descriptors {
    /// `values` as `images` rows of `length`; `None` when their number is not the product.
    pub fn new(images: usize, length: usize, values: SharedF32) -> Option<Self> {
        (images.checked_mul(length) == Some(values.len())).then_some(Descriptors {
            images,
            length,
            values,
        })
    }

    pub fn view(&self) -> ArrayView2<'_, f32> {
        ArrayView2::from_shape((self.images, self.length), &self.values)
            .unwrap_or_else(|_| unreachable!("Descriptors::new checked the shape"))
    }

    /// Image `i`'s descriptor.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.values[i * self.length..(i + 1) * self.length]
    }

    /// Every value, row after row.
    pub fn as_slice(&self) -> &[f32] {
        &self.values
    }

    pub fn nrows(&self) -> usize {
        self.images
    }

    pub fn ncols(&self) -> usize {
        self.length
    }

    pub fn dim(&self) -> (usize, usize) {
        (self.images, self.length)
    }

    /// Read in place from a map file (not held in memory).
    pub fn is_mapped(&self) -> bool {
        self.values.is_mapped()
    }
}

impl From<Array2<f32>> for Descriptors {
    fn from(a: Array2<f32>) -> Self {
        let (images, length) = a.dim();
        let values = if a.is_standard_layout() {
            // Row after row from its offset: taken as it is, without a copy, when it is the
            // whole buffer.
            let (mut raw, offset) = a.into_raw_vec_and_offset();
            let start = offset.unwrap_or(0);
            raw.truncate(start + images * length);
            raw.drain(..start);
            raw
        } else {
            a.iter().copied().collect()
        };
        Descriptors {
            images,
            length,
            values: values.into(),
        }
    }
}

/// What `map update` keeps of a map when it refits on a changed training set (see
/// [`crate::update`]): everything here is taken as it is instead of fitted again.
pub(crate) struct Kept {
    pub zones: Zones,
    pub standardiser: Standardiser,
    /// The stored hyperparameters and their cross-validation report; `None` tunes again.
    pub rough: Option<RoughReport>,
    /// Per zone, the regression network to keep (the zone's images did not change).
    pub regressors: Vec<Option<ZoneRegressor>>,
}

fn majority_rooms(zones: &Zones, rooms: &[String]) -> Vec<(String, f64)> {
    (0..zones.len())
        .map(|z| {
            let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
            let mut total = 0;
            for (r, &a) in rooms.iter().zip(&zones.assignment) {
                if a == z {
                    *counts.entry(r).or_default() += 1;
                    total += 1;
                }
            }
            let best = counts
                .iter()
                .max_by_key(|(_, c)| **c)
                .map(|(r, c)| (r.to_string(), *c))
                .unwrap_or_default();
            (best.0, best.1 as f64 / total.max(1) as f64)
        })
        .collect()
}

/// Builds a map from training logs (image logs or descriptor logs).
pub fn build_map(
    logs: &[PathBuf],
    params: &Checked<MapParams>,
    bar: &crate::progress::ProgressFactory,
) -> Result<Map, MapError> {
    let training = load_training(
        logs,
        &params.descriptor,
        &TrainingParams {
            thin_metres: params.thin_metres,
            augment: params.augment.clone(),
            seed: params.seed,
        }
        .check()?,
        bar,
    )?;
    fit_map(training, params.clone(), bar)
}

/// The map of an already loaded training set.
pub fn fit_map(
    ts: TrainingSet,
    params: Checked<MapParams>,
    bar: &crate::progress::ProgressFactory,
) -> Result<Map, MapError> {
    fit_map_keeping(ts, params, None, bar)
}

/// [`fit_map`], taking what `kept` holds instead of fitting it.
pub(crate) fn fit_map_keeping(
    ts: TrainingSet,
    params: Checked<MapParams>,
    kept: Option<Kept>,
    bar: &crate::progress::ProgressFactory,
) -> Result<Map, MapError> {
    let mut params = params.into_inner();
    params.descriptor = ts.config.clone();
    let (zones, standardiser, kept_rough, mut kept_regressors) = match kept {
        Some(k) => (k.zones, k.standardiser, k.rough, k.regressors),
        None => (
            fit_zones(params.zones, ts.descriptors.view(), &ts.rooms, params.seed)?,
            Standardiser::fit(ts.descriptors.view()),
            None,
            Vec::new(),
        ),
    };
    let n = ts.len();
    let copies_rows: Vec<usize> = if params.augment_classifier {
        (0..ts.augmented_of.len()).collect()
    } else {
        vec![]
    };
    let mut raw = ts.descriptors.clone();
    let mut zone = zones.assignment.clone();
    let mut block = ts.block.clone();
    if !copies_rows.is_empty() {
        let extra = ts.augmented.select(Axis(0), &copies_rows);
        raw = ndarray::concatenate(Axis(0), &[raw.view(), extra.view()])
            .map_err(|e| TrainError::Params(e.to_string()))?;
        for &c in &copies_rows {
            zone.push(zones.assignment[ts.augmented_of[c]]);
            block.push(ts.block[ts.augmented_of[c]]);
        }
    }
    let validate: Vec<bool> = (0..raw.nrows()).map(|i| i < n).collect();
    let data = RoughData {
        x: standardiser.apply_rows(raw.view()),
        raw,
        zone,
        zones: zones.len(),
        block,
        seed: params.seed,
    };
    let progress = bar(&format!("fit {}", params.rough));
    progress.set_length(1);
    // A tuned classifier that these images cannot tune (zones of one image: a small real map)
    // gives way to the nearest representative, and the map says so.
    let (mut rough, rough_fallback) = match &kept_rough {
        Some(report) => (refit_rough(report, &data)?, None),
        None => match untunable(params.rough, &data, &validate, &zones.names) {
            Some(why) => (fit_nearest_untuned(&data)?, Some(why)),
            None => match fit_rough(params.rough, &data, &validate) {
                Ok(fitted) => (fitted, None),
                Err(RoughError::Fit { why, .. }) if params.rough != RoughKind::Nearest => (
                    fit_nearest_untuned(&data)?,
                    Some(format!("{} could not be fitted: {why}", params.rough)),
                ),
                Err(e) => return Err(e.into()),
            },
        },
    };
    let rough_fallback = rough_fallback
        .map(|why| format!("{why}; the rough step is the nearest representative instead"));
    progress.finish();
    drop(data);
    let members: Vec<Vec<usize>> = (0..zones.len())
        .map(|z| (0..n).filter(|&i| zones.assignment[i] == z).collect())
        .collect();
    let mut regressors = Vec::new();
    if params.fine == FineKind::Regression {
        let progress = bar("regress");
        progress.set_length(zones.len() as u64);
        for (z, m) in members.iter().enumerate() {
            if let Some(r) = kept_regressors.get_mut(z).and_then(Option::take) {
                regressors.push(r);
                progress.inc(1);
                continue;
            }
            let copies: Vec<usize> = (0..ts.augmented_of.len())
                .filter(|&c| zones.assignment[ts.augmented_of[c]] == z)
                .collect();
            let mut rows_raw = ts.descriptors.select(Axis(0), m);
            if !copies.is_empty() {
                rows_raw = ndarray::concatenate(
                    Axis(0),
                    &[
                        rows_raw.view(),
                        ts.augmented.select(Axis(0), &copies).view(),
                    ],
                )
                .map_err(|e| TrainError::Params(e.to_string()))?;
            }
            let x = standardiser.apply_rows(rows_raw.view());
            let of = |r: usize| {
                if r < m.len() {
                    m[r]
                } else {
                    ts.augmented_of[copies[r - m.len()]]
                }
            };
            let total = m.len() + copies.len();
            let rows = ZoneRows {
                name: &zones.names[z],
                x: x.view(),
                xy: (0..total)
                    .map(|r| [ts.poses[of(r)].x, ts.poses[of(r)].y])
                    .collect(),
                block: (0..total).map(|r| ts.block[of(r)]).collect(),
                original: (0..total).map(|r| r < m.len()).collect(),
                seed: params.seed ^ (z as u64) << 32,
            };
            regressors.push(ZoneRegressor::fit(&rows)?);
            progress.inc(1);
        }
        progress.finish();
    }
    let mut store = Store::new();
    rough.report.model = rough.model.save(&mut store, "rough");
    let document = MapDocument {
        kind: KIND.into(),
        format_version: MAP_FORMAT_VERSION,
        omniloc_version: env!("CARGO_PKG_VERSION").into(),
        config: params,
        sources: ts.sources.clone(),
        images: n,
        length: ts.descriptors.ncols(),
        augmented_images: ts.augmented_of.len(),
        image_names: ts.names.clone(),
        image_rooms: ts.rooms.clone(),
        zone_names: zones.names.clone(),
        zone_sizes: zones.sizes(),
        zone_rooms: majority_rooms(&zones, &ts.rooms),
        silhouettes: zones.silhouettes.clone(),
        bandwidth: zones.bandwidth,
        rough: rough.report.clone(),
        rough_fallback,
        fine_zones: regressors.iter().map(|r| r.report.clone()).collect(),
        odometry_noise: ts.odometry_noise.clone(),
    };
    let signatures = ts.edges.as_ref().map(|e| {
        e.chunks_exact(compass::EDGE_LEN)
            .flat_map(compass::signature)
            .collect()
    });
    let edges = ts.edges.filter(|_| document.config.keep_panoramas);
    Ok(Map {
        document,
        edges,
        signatures,
        descriptors: Descriptors::from(ts.descriptors),
        poses: ts.poses,
        source: ts.source,
        block: ts.block,
        zones,
        standardiser,
        rough,
        members,
        regressors,
        odometry_steps: ts.odometry_steps,
        odometry_source: ts.odometry_source,
        search: Default::default(),
        index: None,
        graphs: None,
        search_kind: SearchKind::default(),
    })
}

impl Map {
    /// The searchers of the zones and of the whole map: an index for sets of
    /// [`crate::search::APPROXIMATE_FROM`] images or more, exact below (everywhere exact under
    /// [`SearchKind::Exact`]; under [`SearchKind::Graph`], graphs for sets of
    /// [`crate::search::GRAPH_FROM`] or more, read from the file or built); made at the first
    /// call, from the file's stored index when the map has one (safe inside a parallel loop:
    /// other threads wait for the one build).
    pub fn search(&self) -> &MapSearch {
        self.search.get_or_init(|| {
            let search = match &self.index {
                Some(stored) => MapSearch::from_stored(
                    self.descriptors.view(),
                    &self.members,
                    self.search_kind,
                    stored,
                ),
                None => MapSearch::build(self.descriptors.view(), &self.members, self.search_kind),
            };
            let search = search.with_graphs(self.search_kind, self.graphs.as_ref());
            // Every large set's graph now, a set per thread (each still built on one, so the
            // graphs do not depend on the threads), rather than one after another at each
            // set's first search.
            if self.search_kind == SearchKind::Graph {
                use rayon::prelude::*;
                let sets: Vec<_> = search.sets().collect();
                sets.par_iter().for_each(|s| {
                    s.graph(self.descriptors.view());
                });
            }
            search
        })
    }

    /// Whether a zone or the whole map is large enough to be searched through an index.
    fn has_indexed_set(&self) -> bool {
        let largest = self.members.iter().map(Vec::len).max().unwrap_or(0);
        largest.max(self.poses.len()) >= crate::search::APPROXIMATE_FROM
    }

    /// The index the map's file keeps: its searchers' axes and lists, when a set is large
    /// enough to be searched through an index (built, under [`SearchKind::Exact`], as
    /// [`SearchKind::Indexed`] would, so the file does not depend on the reader's choice).
    fn index_to_store(&self) -> Option<StoredIndex> {
        if !self.has_indexed_set() {
            return None;
        }
        match self.search_kind {
            SearchKind::Indexed => self.search().stored(),
            SearchKind::Exact | SearchKind::Graph => {
                MapSearch::build(self.descriptors.view(), &self.members, SearchKind::Indexed)
                    .stored()
            }
        }
    }

    /// The map, searched as `kind` says from now on (searchers already built for another kind
    /// are dropped and built again at the next search).
    pub fn with_search_kind(mut self, kind: SearchKind) -> Self {
        if kind != self.search_kind {
            self.search_kind = kind;
            self.search = std::sync::OnceLock::new();
        }
        self
    }

    /// The zone's map image nearest `raw` (through the zone's index when it has one).
    pub fn retrieve_in_zone(&self, zone: usize, raw: &[f32]) -> Option<FineEstimate> {
        let searcher = self.search().zones.get(zone)?;
        let (i, d) = *searcher.nearest(self.descriptors.view(), raw, 1).first()?;
        Some(FineEstimate::matched(&self.poses, i, d))
    }

    /// The camera the map's image logs were taken with (the first image log's ring, which later
    /// logs of the same camera were unwarped with too), and that ring's uncertainty where it was
    /// estimated from the images; `None` for a map of descriptor logs.
    pub fn camera(&self) -> Option<crate::train::Camera> {
        self.document
            .sources
            .iter()
            .find_map(|s| s.calibration.map(|c| (c, s.calibration_uncertainty)))
    }

    /// The ring a log's images are to be unwarped with against this map: the map's own where the
    /// log's ring is the same camera (identical, or estimated and within the uncertainty: then
    /// the note says by how much they differ). The error says what differs, for another camera.
    pub fn ring_for(
        &self,
        info: &crate::log::LogInfo,
    ) -> Result<(crate::cold::Calibration, Option<String>), String> {
        let Some((ring, uncertainty)) = self.camera() else {
            return Ok((info.calibration, None));
        };
        match ring.same_camera_as(
            uncertainty.as_ref(),
            &info.calibration,
            info.calibration_uncertainty.as_ref(),
        )? {
            crate::cold::SameCamera::Identical => Ok((ring, None)),
            crate::cold::SameCamera::WithinUncertainty(note) => Ok((ring, Some(note))),
        }
    }

    pub fn fine_in_zone(&self, zone: usize, raw: &[f32], x: &[f64]) -> FineEstimate {
        match self.regressors.get(zone) {
            Some(r) => r.locate(x, &self.poses, &self.members[zone]),
            None => self.retrieve_in_zone(zone, raw).unwrap_or(FineEstimate {
                x: f64::NAN,
                y: f64::NAN,
                map_image: 0,
                distance: f64::NAN,
            }),
        }
    }

    fn to_store(&self) -> Store {
        let mut s = Store::new();
        let (n, len) = self.descriptors.dim();
        s.put_f32("images.descriptors", &[n, len], self.descriptors.as_slice());
        let poses: Vec<f64> = self
            .poses
            .iter()
            .flat_map(|p| [p.x, p.y, p.heading])
            .collect();
        s.put_f64("images.poses", &[n, 3], &poses);
        s.put_u32(
            "images.zone",
            &[n],
            &self
                .zones
                .assignment
                .iter()
                .map(|z| *z as u32)
                .collect::<Vec<_>>(),
        );
        s.put_u32("images.source", &[n], &self.source);
        s.put_u32(
            "images.block",
            &[n],
            &self.block.iter().map(|b| *b as u32).collect::<Vec<_>>(),
        );
        let k = self.zones.len();
        s.put_f32(
            "zones.representatives",
            &[k, len],
            &self
                .zones
                .representatives
                .iter()
                .copied()
                .collect::<Vec<_>>(),
        );
        s.put_f64("standardiser.mean", &[len], &self.standardiser.mean);
        s.put_f64("standardiser.scale", &[len], &self.standardiser.scale);
        let _ = self.rough.model.save(&mut s, "rough");
        for (z, r) in self.regressors.iter().enumerate() {
            r.save(&mut s, &format!("fine.{z}"));
        }
        if let Some(e) = &self.edges {
            s.put_u8("images.compass", &[n, compass::ROWS, compass::COLUMNS], e);
        }
        if let Some(sig) = &self.signatures {
            s.put_f32(
                "images.signature",
                &[n, compass::BANDS, compass::COLUMNS],
                sig,
            );
        }
        if let Some(index) = self.index_to_store() {
            let width = index.width();
            s.put_f32("search.mean", &[len], &index.mean);
            s.put_f32("search.axes", &[width, len], &index.axes);
            let sets = set_names(index.zones.len()).zip(index.zones.iter().chain([&index.global]));
            for (name, lists) in sets {
                let Some(lists) = lists else { continue };
                let count = lists.starts.len() - 1;
                s.put_f32(
                    &format!("{name}.centroids"),
                    &[count, width],
                    &lists.centroids,
                );
                s.put_u32(&format!("{name}.starts"), &[count + 1], &lists.starts);
                s.put_u32(&format!("{name}.order"), &[lists.order.len()], &lists.order);
            }
        }
        // Under the graph kind the file keeps the large sets' graphs (built now if they were
        // not, or read back from the file this map came from: the same bytes either way).
        if self.search_kind == SearchKind::Graph {
            if let Some(graphs) = self.search().graphs_to_store(self.descriptors.view()) {
                let sets =
                    set_names(graphs.zones.len()).zip(graphs.zones.iter().chain([&graphs.global]));
                for (name, bytes) in sets {
                    if let Some(bytes) = bytes {
                        s.put_u8(&format!("{name}.graph"), &[bytes.len()], bytes);
                    }
                }
            }
        }
        if !self.odometry_steps.is_empty() {
            let m = self.odometry_steps.len();
            let steps: Vec<f64> = self
                .odometry_steps
                .iter()
                .flat_map(|(o, t)| [o.forward, o.side, o.turn, t.forward, t.side, t.turn])
                .collect();
            s.put_f64("odometry.steps", &[m, 6], &steps);
            s.put_u32("odometry.source", &[m], &self.odometry_source);
        }
        s
    }

    fn document_json(&self) -> Result<String, MapError> {
        serde_json::to_string(&self.document).map_err(|source| MapError::Serialise {
            what: "the map document",
            source,
        })
    }

    /// The file's bytes (what [`Map::save`] writes).
    pub fn to_bytes(&self) -> Result<Vec<u8>, MapError> {
        Ok(self
            .to_store()
            .to_bytes(DOCUMENT_KEY, &self.document_json()?)?)
    }

    /// Writes the map atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), MapError> {
        self.to_store()
            .write(path, DOCUMENT_KEY, &self.document_json()?)?;
        Ok(())
    }

    /// Reads and verifies a map: its checksum, kind, format version and every stated size.
    pub fn load(path: &Path) -> Result<Self, MapError> {
        let bad = |why: String| MapError::Format {
            path: path.into(),
            why,
        };
        let (store, json) = Store::read(path, DOCUMENT_KEY, "an omniloc map")?;
        let head: serde_json::Value =
            serde_json::from_str(&json).map_err(|e| bad(format!("map document: {e}")))?;
        if head["kind"] != KIND {
            return Err(bad(format!("not an omniloc map (kind {})", head["kind"])));
        }
        let version = head["format_version"].as_u64().unwrap_or(0);
        if version != u64::from(MAP_FORMAT_VERSION) {
            return Err(bad(format!(
                "map format version {version}; this omniloc ({}) reads version {MAP_FORMAT_VERSION}: rebuild the map with `omniloc map build`",
                env!("CARGO_PKG_VERSION")
            )));
        }
        let document: MapDocument =
            serde_json::from_value(head).map_err(|e| bad(format!("map document: {e}")))?;
        let (n, len, k) = (document.images, document.length, document.zone_names.len());
        if document.image_names.len() != n
            || document.image_rooms.len() != n
            || document.zone_sizes.len() != k
            || k == 0
        {
            return Err(bad(
                "the document's stated sizes disagree with each other".into()
            ));
        }
        let (_, d) = store.f32_shared("images.descriptors", &[Some(n), Some(len)])?;
        let (_, p) = store.f64("images.poses", &[Some(n), Some(3)])?;
        let (_, zone) = store.u32("images.zone", &[Some(n)])?;
        let (_, source) = store.u32("images.source", &[Some(n)])?;
        let (_, block) = store.u32("images.block", &[Some(n)])?;
        let (_, reps) = store.f32("zones.representatives", &[Some(k), Some(len)])?;
        let (_, mean) = store.f64("standardiser.mean", &[Some(len)])?;
        let (_, scale) = store.f64("standardiser.scale", &[Some(len)])?;
        let assignment: Vec<usize> = zone.iter().map(|z| *z as usize).collect();
        if assignment.iter().any(|z| *z >= k) {
            return Err(bad("images.zone names a zone the map does not have".into()));
        }
        let shape = |e: ndarray::ShapeError| bad(e.to_string());
        let zones = Zones {
            method: document.config.zones,
            names: document.zone_names.clone(),
            assignment: assignment.clone(),
            representatives: Array2::from_shape_vec((k, len), reps).map_err(shape)?,
            silhouettes: document.silhouettes.clone(),
            bandwidth: document.bandwidth,
        };
        let model = load_model(
            document.rough.kind,
            &store,
            "rough",
            &document.rough.model,
            k,
            len,
        )?;
        let mut regressors = Vec::new();
        if document.config.fine == FineKind::Regression {
            if document.fine_zones.len() != k {
                return Err(bad(format!(
                    "{} regression networks for {k} zones",
                    document.fine_zones.len()
                )));
            }
            for (z, report) in document.fine_zones.iter().enumerate() {
                regressors.push(ZoneRegressor::load(
                    &store,
                    &format!("fine.{z}"),
                    len,
                    report.clone(),
                )?);
            }
        }
        let members: Vec<Vec<usize>> = (0..k)
            .map(|z| (0..n).filter(|&i| assignment[i] == z).collect())
            .collect();
        let edges = if store.contains("images.compass") {
            Some(
                store
                    .u8(
                        "images.compass",
                        &[Some(n), Some(compass::ROWS), Some(compass::COLUMNS)],
                    )?
                    .1,
            )
        } else {
            None
        };
        let signatures = if store.contains("images.signature") {
            Some(
                store
                    .f32(
                        "images.signature",
                        &[Some(n), Some(compass::BANDS), Some(compass::COLUMNS)],
                    )?
                    .1,
            )
        } else {
            None
        };
        let (odometry_steps, odometry_source) = if store.contains("odometry.steps") {
            let (shape_of, steps) = store.f64("odometry.steps", &[None, Some(6)])?;
            let m = shape_of[0];
            let (_, from) = store.u32("odometry.source", &[Some(m)])?;
            if from.iter().any(|s| *s as usize >= document.sources.len()) {
                return Err(bad(
                    "odometry.source names a source the map does not have".into()
                ));
            }
            let motion = |c: &[f64]| Motion {
                forward: c[0],
                side: c[1],
                turn: c[2],
            };
            (
                steps
                    .chunks_exact(6)
                    .map(|c| (motion(&c[..3]), motion(&c[3..])))
                    .collect(),
                from,
            )
        } else {
            (Vec::new(), Vec::new())
        };
        let index = if store.contains("search.axes") {
            let (_, mean) = store.f32("search.mean", &[Some(len)])?;
            let (_, axes) = store.f32("search.axes", &[None, Some(len)])?;
            let width = axes.len() / len.max(1);
            let lists = |name: String| -> Result<Option<StoredLists>, MapError> {
                if !store.contains(&format!("{name}.order")) {
                    return Ok(None);
                }
                Ok(Some(StoredLists {
                    centroids: store
                        .f32(&format!("{name}.centroids"), &[None, Some(width)])?
                        .1,
                    starts: store.u32(&format!("{name}.starts"), &[None])?.1,
                    order: store.u32(&format!("{name}.order"), &[None])?.1,
                }))
            };
            let mut zones = set_names(k).map(lists).collect::<Result<Vec<_>, _>>()?;
            let global = zones.pop().flatten();
            let index = StoredIndex {
                mean,
                axes,
                zones,
                global,
            };
            index.check(n, len, &members).map_err(bad)?;
            Some(index)
        } else {
            None
        };
        // Left in the file: read (and checked against the sets) at the first graph search.
        let graph = |set: String| -> Result<Option<crate::store::SharedBytes>, MapError> {
            let name = format!("{set}.graph");
            if !store.contains(&name) {
                return Ok(None);
            }
            Ok(Some(store.u8_shared(&name, &[None])?.1))
        };
        let mut zone_graphs = set_names(k).map(graph).collect::<Result<Vec<_>, _>>()?;
        let global_graph = zone_graphs.pop().flatten();
        let graphs = StoredGraphs::of(zone_graphs, global_graph);
        Ok(Map {
            search: Default::default(),
            index,
            search_kind: if graphs.is_some() {
                SearchKind::Graph
            } else {
                SearchKind::default()
            },
            graphs,
            odometry_steps,
            odometry_source,
            edges,
            signatures,
            descriptors: Descriptors::new(n, len, d)
                .ok_or_else(|| bad("images.descriptors: not n x length values".into()))?,
            poses: p
                .chunks_exact(3)
                .map(|c| Pose2 {
                    x: c[0],
                    y: c[1],
                    heading: c[2],
                })
                .collect(),
            source,
            block: block.iter().map(|b| *b as usize).collect(),
            zones,
            standardiser: Standardiser { mean, scale },
            rough: FittedRough {
                model,
                report: document.rough.clone(),
            },
            members,
            regressors,
            document,
        })
    }

    /// How the map's sets are searched, for [`Map::summary`].
    fn index_summary(&self) -> String {
        let from = crate::search::APPROXIMATE_FROM;
        let Some(index) = &self.index else {
            let lists = if !self.has_indexed_set() {
                format!("search: every set exact (under {from} images each)\n")
            } else {
                "search index: not in the file (built at the first search)\n".into()
            };
            return lists + &self.graph_summary();
        };
        let lists = |l: &StoredLists| l.starts.len() - 1;
        let mut s = format!(
            "search index: stored, on {} principal axes; the whole map: {}",
            index.width(),
            index
                .global
                .as_ref()
                .map_or("exact".to_string(), |l| format!("{} lists", lists(l)))
        );
        let zones: Vec<String> = index
            .zones
            .iter()
            .zip(&self.document.zone_names)
            .filter_map(|(l, name)| Some(format!("{name} {}", lists(l.as_ref()?))))
            .collect();
        if !zones.is_empty() {
            s += &format!("; zones (lists): {}", zones.join(", "));
        }
        s + &format!("; other sets exact (under {from} images)\n") + &self.graph_summary()
    }

    /// The graphs the file keeps (`map build --search graph`), if any.
    fn graph_summary(&self) -> String {
        let Some(graphs) = &self.graphs else {
            return String::new();
        };
        let mb = |b: &crate::store::SharedBytes| format!("{:.1} MB", b.len() as f64 / 1e6);
        let mut sets: Vec<String> = graphs
            .zones
            .iter()
            .zip(&self.document.zone_names)
            .filter_map(|(g, name)| Some(format!("{name} {}", mb(g.as_ref()?))))
            .collect();
        if let Some(g) = &graphs.global {
            sets.push(format!("the whole map {}", mb(g)));
        }
        format!(
            "search graphs: stored (localize searches through them unless --search says otherwise): {}\n",
            sets.join(", ")
        )
    }

    /// A readable summary (`omniloc map info`).
    pub fn summary(&self, file_bytes: Option<u64>) -> String {
        let d = &self.document;
        let mut s = String::new();
        let c = &d.config;
        s += &format!(
            "omniloc map, format version {} (omniloc {})\n",
            d.format_version, d.omniloc_version
        );
        if let Some(b) = file_bytes {
            s += &format!("size: {:.2} MB\n", b as f64 / 1e6);
        }
        s += &format!(
            "descriptor: {} {} ({} values, panorama {}x{})\n",
            c.descriptor.name(),
            serde_json::to_string(&c.descriptor.descriptor).unwrap_or_else(|e| e.to_string()),
            d.length,
            c.descriptor.panorama.rows,
            c.descriptor.panorama.columns
        );
        s +=
            &format!(
            "training: {} images (thinned to one every {} m), {} augmented copies ({}), seed {}\n",
            d.images,
            c.thin_metres,
            d.augmented_images,
            c.augment.as_ref().map_or("none".to_string(), |a| a.to_string()),
            c.seed
        );
        s += "sources (the day each was added):\n";
        for src in &d.sources {
            s += &format!(
                "  {} {} ({}, {} {}): {} of {} frames, sha256 {}\n",
                src.added.as_deref().unwrap_or("built     "),
                src.name,
                src.kind,
                src.lab,
                src.condition,
                src.kept,
                src.frames,
                src.sha256
            );
        }
        s += &match &d.odometry_noise {
            Some(n) => format!("odometry noise per step: {}\n", n.describe()),
            None => "odometry noise: none (the training logs had no odometry; tracking falls back to a wide model)\n".into(),
        };
        s += &format!("zones: {} by {}", d.zone_names.len(), c.zones);
        if let Some(b) = d.bandwidth {
            s += &format!(" (affinity bandwidth {b:.4})");
        }
        s += "\n";
        for (z, name) in d.zone_names.iter().enumerate() {
            s += &format!(
                "  {name:<8} {:>5} images, {:.0} % {}\n",
                d.zone_sizes[z],
                d.zone_rooms[z].1 * 100.0,
                d.zone_rooms[z].0
            );
        }
        s += &self.index_summary();
        if !d.silhouettes.is_empty() {
            s += "silhouette by number of zones:";
            for (k, v) in &d.silhouettes {
                s += &format!(" {k}:{v:.3}");
            }
            s += "\n";
        }
        let r = &d.rough;
        s += &format!(
            "rough: {} {} ({}, {} folds of blocks along the path; temperature {:.3})\n",
            r.kind,
            r.hyper,
            if r.cv.is_empty() {
                "not cross-validated".to_string()
            } else {
                format!("cross-validated accuracy {:.1} %", r.cv_accuracy * 100.0)
            },
            crate::rough::FOLDS,
            r.temperature
        );
        if let Some(why) = &d.rough_fallback {
            s += &format!("  configured {}, but {why}\n", d.config.rough);
        }
        for cv in &r.cv {
            s += &format!("  {:>6.1} %  {}\n", cv.accuracy * 100.0, cv.hyper);
        }
        s +=
            "calibration on out-of-fold training images (confidence >= p: share of images, right):";
        for rel in &r.reliability {
            s += &format!(
                " {:.2}: {:.0} % / {:.1} %;",
                rel.min_confidence,
                rel.coverage * 100.0,
                rel.accuracy * 100.0
            );
        }
        s += "\n";
        s += &format!("fine: {}\n", c.fine);
        for (z, f) in d.fine_zones.iter().enumerate() {
            s += &format!(
                "  {:<8} hidden {} on {} rows; cross-validated error {}\n",
                d.zone_names[z],
                f.hidden,
                f.rows,
                f.cv_error_m
                    .iter()
                    .map(|(h, e)| format!("{h}: {:.0} cm", e * 100.0))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        s
    }
}
