//! Fitting a map to a training set: zones, standardiser, the rough classifier, the fine step
//! of each zone, and the document that says what was chosen.

use std::path::PathBuf;

use ndarray::{Array2, Axis};

use super::searchers::Searchers;
use super::{
    Descriptors, Kept, Map, MapDocument, MapError, MapParams, Model, KIND, MAP_FORMAT_VERSION,
};
use crate::compass;
use crate::fine::regression::{ZoneRegressor, ZoneRows};
use crate::fine::FineKind;
use crate::params::Checked;
use crate::rough::{
    fit_nearest_untuned, fit_rough, refit_rough, untunable, FittedRough, RoughData, RoughError,
    RoughKind, RoughReport, Standardiser,
};
use crate::store::Store;
use crate::train::{load_training, TrainError, TrainingSet};
use crate::zones::{fit_zones, Zones};

/// Builds a map from training logs (image logs or descriptor logs).
pub fn build_map(
    logs: &[PathBuf],
    params: &Checked<MapParams>,
    bar: &crate::progress::ProgressFactory,
) -> Result<Map, MapError> {
    let training = load_training(logs, &params.descriptor, &params.part(), bar)?;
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
    let (zones, standardiser, kept_rough, kept_regressors, kept_signatures) = match kept {
        Some(k) => (
            k.zones,
            k.standardiser,
            k.rough,
            k.regressors,
            Some(k.signatures),
        ),
        None => (
            fit_zones(params.zones, ts.descriptors.view(), &ts.rooms, params.seed)?,
            Standardiser::fit(ts.descriptors.view()),
            None,
            Vec::new(),
            None,
        ),
    };
    let progress = bar(&format!("fit {}", params.rough));
    progress.set_length(1);
    let (mut rough, rough_fallback) =
        fit_rough_step(&params, &ts, &zones, &standardiser, kept_rough.as_ref())?;
    progress.finish();
    let members = Model::members_of(&zones);
    let regressors = if params.fine == FineKind::Regression {
        fit_regressors(
            &params,
            &ts,
            &zones,
            &members,
            &standardiser,
            kept_regressors,
            bar,
        )?
    } else {
        Vec::new()
    };
    let mut store = Store::new();
    rough.report.model = rough.model.save(&mut store, "rough");
    let document = MapDocument {
        kind: KIND.into(),
        format_version: MAP_FORMAT_VERSION,
        omniloc_version: env!("CARGO_PKG_VERSION").into(),
        sources: ts.sources.clone(),
        images: ts.len(),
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
        config: params,
    };
    let signatures = kept_signatures.unwrap_or_else(|| {
        ts.edges.as_ref().map(|e| {
            e.chunks_exact(compass::EDGE_LEN)
                .flat_map(compass::signature)
                .collect()
        })
    });
    let edges = ts.edges.filter(|_| document.config.keep_panoramas);
    let model = Model {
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
    };
    Ok(Map {
        model,
        searchers: Searchers::new(None, None, None),
    })
}

/// The rough classifier, tuned (or refitted with the kept hyperparameters), and why it gave way
/// to the nearest representative where it did: a tuned classifier that these images cannot
/// tune (zones of one image: a small real map) gives way, and the map says so.
fn fit_rough_step(
    params: &MapParams,
    ts: &TrainingSet,
    zones: &Zones,
    standardiser: &Standardiser,
    kept: Option<&RoughReport>,
) -> Result<(FittedRough, Option<String>), MapError> {
    let (data, validate) = classifier_rows(params, ts, zones, standardiser)?;
    let (rough, why) = match kept {
        Some(report) => (refit_rough(report, &data)?, None),
        None => match untunable(params.rough, &data, &validate, &zones.names) {
            Some(why) => (fit_nearest_untuned(&data)?, Some(why)),
            None => match fit_rough(params.rough, &data, &validate) {
                Ok(fitted) => (fitted, None),
                Err(RoughError::Fit { why, .. }) if params.rough != RoughKind::NEAREST => (
                    fit_nearest_untuned(&data)?,
                    Some(format!("{} could not be fitted: {why}", params.rough)),
                ),
                Err(e) => return Err(e.into()),
            },
        },
    };
    let why = why.map(|why| format!("{why}; the rough step is the nearest representative instead"));
    Ok((rough, why))
}

/// The classifier's rows (the training images, and their augmented copies under
/// `augment_classifier`), and which of them are validated on (the originals).
fn classifier_rows(
    params: &MapParams,
    ts: &TrainingSet,
    zones: &Zones,
    standardiser: &Standardiser,
) -> Result<(RoughData, Vec<bool>), MapError> {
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
    Ok((data, validate))
}

/// One regression network per zone, on the zone's images and their augmented copies; a kept
/// network where `kept` has one for the zone.
fn fit_regressors(
    params: &MapParams,
    ts: &TrainingSet,
    zones: &Zones,
    members: &[Vec<usize>],
    standardiser: &Standardiser,
    mut kept: Vec<Option<ZoneRegressor>>,
    bar: &crate::progress::ProgressFactory,
) -> Result<Vec<ZoneRegressor>, MapError> {
    let progress = bar("regress");
    progress.set_length(zones.len() as u64);
    let mut regressors = Vec::new();
    for (z, m) in members.iter().enumerate() {
        match kept.get_mut(z).and_then(Option::take) {
            Some(r) => regressors.push(r),
            None => regressors.push(fit_zone_regressor(params, ts, zones, z, m, standardiser)?),
        }
        progress.inc(1);
    }
    progress.finish();
    Ok(regressors)
}

fn fit_zone_regressor(
    params: &MapParams,
    ts: &TrainingSet,
    zones: &Zones,
    z: usize,
    m: &[usize],
    standardiser: &Standardiser,
) -> Result<ZoneRegressor, MapError> {
    let copies: Vec<usize> = (0..ts.augmented_of.len())
        .filter(|&c| zones.assignment[ts.augmented_of[c]] == z)
        .collect();
    let mut rows_raw: Array2<f32> = ts.descriptors.select(Axis(0), m);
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
    Ok(ZoneRegressor::fit(&rows)?)
}

/// The most common room label in each zone, and its share of the zone.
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
