//! Maps that grow: recordings added to a built map, or taken out of it, without a rebuild.
//!
//! The map keeps its training set (descriptors, poses, rooms, sources, odometry steps), so an
//! update only describes the new recordings. Kept as they are: the descriptor configuration, the
//! thinning, the seed, the spectral zones' count and names, the rough step's
//! hyperparameters with the report of the cross-validation that chose them, and the regression
//! network of every zone whose images did not change. Fitted again: the room zones (a new room is
//! a new zone), the zone representatives, the rough classifier (one fit, the stored
//! hyperparameters), the networks of changed zones, and the odometry noise on the steps of the
//! sources the map then holds, and the standardiser, except under regression, whose kept networks
//! read features standardised the map's way. `retune` runs the cross-validation again instead
//! (and retrains every network).
//!
//! Taking out what was added gives back the map it was added to, byte for byte (without
//! `retune`): the kept rows keep their order, the blocks and fits are functions of them.

use std::path::{Path, PathBuf};

use ndarray::{Array2, Axis};

use crate::fine::FineKind;
use crate::map::{fit_map_keeping, Kept, Map, MapError};
use crate::params::{Checked, Validate};
use crate::rough::{argmax, Standardiser};
use crate::train::{blocks_along, load_training_hashed, TrainError, TrainingSet};
use crate::zones::{fit_zones, room_zones, ZoneMethod, Zones};

#[derive(Debug, thiserror::Error)]
pub enum UpdateError {
    #[error(transparent)]
    Map(#[from] MapError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error("{path}: {why}")]
    Refused { path: PathBuf, why: String },
    #[error("nothing to change: give recordings to add or sources to remove")]
    NothingToChange,
    /// The day given as the added sources' date.
    #[error("date {0:?}: expected YYYY-MM-DD")]
    Date(String),
    #[error("no source {which:?} in the map; it holds {held}")]
    NoSuchSource { which: String, held: String },
    #[error("{which:?} names {count} of the map's sources ({named}); give the whole name or a longer SHA-256 prefix")]
    AmbiguousSource {
        which: String,
        count: usize,
        named: String,
    },
    #[error("source {0:?} is named twice")]
    NamedTwice(String),
    #[error("that takes out every source: nothing would be left of the map")]
    NothingLeft,
    #[error("the map was built with augmented copies, which it does not store: build it again with the new recordings")]
    Augmented,
    /// The added rows do not have the map's descriptor length (refused earlier; kept for safety).
    #[error("the added descriptors do not join the map's: {0}")]
    Shape(String),
}

/// What to change in a map.
#[derive(Debug, Clone, Default)]
pub struct UpdateParams {
    /// Recordings to add (image logs or descriptor logs of the map's descriptor).
    pub add: Vec<PathBuf>,
    /// Sources to take out: a name as the map lists it, its file name, or a SHA-256 prefix of 8+
    /// hex digits.
    pub remove: Vec<String>,
    /// Run the rough step's cross-validation again (and refit the standardiser).
    pub retune: bool,
    /// Add logs of another camera than the map's (each is unwarped with its own calibration).
    pub allow_other_camera: bool,
    /// The day recorded as the added sources' date (YYYY-MM-DD).
    pub date: String,
}

impl UpdateParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, UpdateError> {
        Checked::new(self)
    }
}

impl Validate for UpdateParams {
    type Error = UpdateError;
    fn validate(&self) -> Result<(), UpdateError> {
        if self.add.is_empty() && self.remove.is_empty() {
            return Err(UpdateError::NothingToChange);
        }
        let d = self.date.as_bytes();
        let digits = |r: std::ops::Range<usize>| d[r].iter().all(u8::is_ascii_digit);
        if d.len() != 10
            || d[4] != b'-'
            || d[7] != b'-'
            || !digits(0..4)
            || !digits(5..7)
            || !digits(8..10)
        {
            return Err(UpdateError::Date(self.date.clone()));
        }
        Ok(())
    }
}

/// What an update did, for its summary line.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateSummary {
    pub added_sources: usize,
    pub removed_sources: usize,
    pub added_images: usize,
    pub removed_images: usize,
    /// Zones whose images changed (their networks retrained under regression).
    pub changed_zones: Vec<String>,
    pub zones_before: usize,
    pub zones_after: usize,
    pub retuned: bool,
}

/// The index of the source `which` names, if exactly one.
fn find_source(map: &Map, which: &str) -> Result<usize, UpdateError> {
    let sources = &map.document().sources;
    let file_name = |s: &str| {
        Path::new(s)
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
    };
    let hex = which.len() >= 8 && which.chars().all(|c| c.is_ascii_hexdigit());
    let hits: Vec<usize> = (0..sources.len())
        .filter(|&i| {
            let s = &sources[i];
            s.name == which
                || file_name(&s.name).as_deref() == Some(which)
                || (hex && s.sha256.starts_with(&which.to_ascii_lowercase()))
        })
        .collect();
    match hits.as_slice() {
        [one] => Ok(*one),
        [] => Err(UpdateError::NoSuchSource {
            which: which.to_string(),
            held: sources
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        }),
        _ => Err(UpdateError::AmbiguousSource {
            which: which.to_string(),
            count: hits.len(),
            named: hits
                .iter()
                .map(|&i| sources[i].name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}

/// Refusals that need only the map and the files: a recording already in the map (or given
/// twice), and, for image logs, another camera. Gives the added recordings' SHA-256.
fn refuse_inputs(
    map: &Map,
    kept_sources: &[usize],
    params: &UpdateParams,
) -> Result<Vec<String>, UpdateError> {
    let mut seen: Vec<(String, PathBuf)> = Vec::new();
    for path in &params.add {
        let sha = crate::fsio::sha256_file(path).map_err(|e| UpdateError::Refused {
            path: path.clone(),
            why: e.to_string(),
        })?;
        if let Some(&i) = kept_sources
            .iter()
            .find(|&&i| map.document().sources[i].sha256 == sha)
        {
            return Err(UpdateError::Refused {
                path: path.clone(),
                why: format!(
                    "already in the map, as source {}",
                    map.document().sources[i].name
                ),
            });
        }
        if let Some((_, first)) = seen.iter().find(|(s, _)| *s == sha) {
            return Err(UpdateError::Refused {
                path: path.clone(),
                why: format!("the same recording as {}, given twice", first.display()),
            });
        }
        seen.push((sha, path.clone()));
        let log = crate::log::Log::open(path).map_err(TrainError::from)?;
        if log.has_topic(crate::log::IMAGE_TOPIC) && !params.allow_other_camera {
            if let Some(why) = log.info().ok().and_then(|info| map.ring_for(info).err()) {
                return Err(UpdateError::Refused {
                    path: path.clone(),
                    why,
                });
            }
        }
    }
    Ok(seen.into_iter().map(|(sha, _)| sha).collect())
}

/// The map's own training set, without the sources not in `kept_sources` (renumbered in order).
fn training_of(map: &Map, kept_sources: &[usize]) -> TrainingSet {
    let renumber = |s: u32| {
        kept_sources
            .iter()
            .position(|&k| k == s as usize)
            .map(|p| p as u32)
    };
    let rows: Vec<usize> = (0..map.poses().len())
        .filter(|&i| renumber(map.image_sources()[i]).is_some())
        .collect();
    let steps: Vec<usize> = (0..map.odometry_steps().len())
        .filter(|&i| renumber(map.odometry_sources()[i]).is_some())
        .collect();
    let d = map.document();
    let edge = crate::compass::EDGE_LEN;
    TrainingSet {
        config: d.config.descriptor.clone(),
        descriptors: map.descriptors().view().select(Axis(0), &rows),
        poses: rows.iter().map(|&i| map.poses()[i]).collect(),
        rooms: rows.iter().map(|&i| d.image_rooms[i].clone()).collect(),
        names: rows.iter().map(|&i| d.image_names[i].clone()).collect(),
        source: rows
            .iter()
            .filter_map(|&i| renumber(map.image_sources()[i]))
            .collect(),
        block: Vec::new(),
        edges: map.edges().map(|e| {
            rows.iter()
                .flat_map(|&i| e[i * edge..(i + 1) * edge].iter().copied())
                .collect()
        }),
        augmented: Array2::zeros((0, map.descriptors().ncols())),
        augmented_of: Vec::new(),
        sources: kept_sources.iter().map(|&i| d.sources[i].clone()).collect(),
        odometry_noise: None,
        odometry_steps: steps.iter().map(|&i| map.odometry_steps()[i]).collect(),
        odometry_source: steps
            .iter()
            .filter_map(|&i| renumber(map.odometry_sources()[i]))
            .collect(),
    }
}

/// The signatures of the kept rows, for maps that hold them.
fn kept_signatures(map: &Map, ts_rows: &[usize]) -> Option<Vec<f32>> {
    let len = crate::compass::SIGNATURE_LEN;
    map.signatures().map(|s| {
        ts_rows
            .iter()
            .flat_map(|&i| s[i * len..(i + 1) * len].iter().copied())
            .collect()
    })
}

/// `old` with the new set appended (sources, rows and steps renumbered after the old ones).
fn append(mut old: TrainingSet, new: TrainingSet) -> Result<TrainingSet, UpdateError> {
    let offset = old.sources.len() as u32;
    old.descriptors =
        ndarray::concatenate(Axis(0), &[old.descriptors.view(), new.descriptors.view()])
            .map_err(|e| UpdateError::Shape(e.to_string()))?;
    old.poses.extend(new.poses);
    old.rooms.extend(new.rooms);
    old.names.extend(new.names);
    old.source.extend(new.source.iter().map(|s| s + offset));
    old.edges = match (old.edges, new.edges) {
        (Some(mut a), Some(b)) => {
            a.extend(b);
            Some(a)
        }
        _ => None,
    };
    old.sources.extend(new.sources);
    old.odometry_steps.extend(new.odometry_steps);
    old.odometry_source
        .extend(new.odometry_source.iter().map(|s| s + offset));
    Ok(old)
}

/// Adds and removes recordings (see the module's documentation): a new map, `map` unchanged.
pub fn update_map(
    map: &Map,
    params: &Checked<UpdateParams>,
    bar: &crate::progress::ProgressFactory,
) -> Result<(Map, UpdateSummary), UpdateError> {
    let config = map.document().config.clone();
    let old_search_kind = map.search_kind();
    if config.augment.is_some() {
        return Err(UpdateError::Augmented);
    }
    // The map's configuration, checked once here (a file's values were never checked in this
    // process); the training set's values are its part.
    let config = config.check()?;
    let mut removed = Vec::new();
    for which in &params.remove {
        let i = find_source(map, which)?;
        if removed.contains(&i) {
            return Err(UpdateError::NamedTwice(which.clone()));
        }
        removed.push(i);
    }
    let kept_sources: Vec<usize> = (0..map.document().sources.len())
        .filter(|i| !removed.contains(i))
        .collect();
    if kept_sources.is_empty() && params.add.is_empty() {
        return Err(UpdateError::NothingLeft);
    }
    let added_sha256 = refuse_inputs(map, &kept_sources, params)?;

    let old_rows: Vec<usize> = (0..map.poses().len())
        .filter(|&i| kept_sources.contains(&(map.image_sources()[i] as usize)))
        .collect();
    let mut ts = training_of(map, &kept_sources);
    let mut signatures = kept_signatures(map, &old_rows);
    let mut added_images = 0;
    if !params.add.is_empty() {
        let mut new = load_training_hashed(
            &params.add,
            Some(&added_sha256),
            map.camera(),
            &config.descriptor,
            &config.part(),
            bar,
        )?;
        if new.config != config.descriptor {
            let from = new
                .sources
                .first()
                .map(|s| PathBuf::from(&s.name))
                .unwrap_or_default();
            return Err(UpdateError::Refused {
                path: from,
                why: format!(
                    "descriptors made with another configuration than the map's ({} vs {})",
                    serde_json::to_string(&new.config).unwrap_or_else(|e| e.to_string()),
                    serde_json::to_string(&config.descriptor).unwrap_or_else(|e| e.to_string())
                ),
            });
        }
        for s in &mut new.sources {
            s.added = Some(params.date.clone());
        }
        added_images = new.len();
        signatures = match (signatures, &new.edges) {
            (Some(mut a), Some(e)) => {
                a.extend(
                    e.chunks_exact(crate::compass::EDGE_LEN)
                        .flat_map(crate::compass::signature),
                );
                Some(a)
            }
            _ => None,
        };
        ts = append(ts, new)?;
    }
    ts.block = blocks_along(&ts.source);
    ts.odometry_noise = crate::odometry::OdometryNoise::fit(&ts.odometry_steps);

    // The kept regression networks read features standardised the map's way; with none kept
    // (retrieval, or every network retrained) the standardiser follows the new set, as a build's.
    let standardiser = if params.retune || config.fine != FineKind::Regression {
        Standardiser::fit(ts.descriptors.view())
    } else {
        map.standardiser().clone()
    };
    let zones = updated_zones(map, &ts, &old_rows, &standardiser, params.retune)?;
    // A zone changed when an image came or went: compare its members' names, by zone name.
    let members_named = |names: &[String], assignment: &[usize], zone: usize| -> Vec<String> {
        (0..assignment.len())
            .filter(|&i| assignment[i] == zone)
            .map(|i| names[i].clone())
            .collect()
    };
    let changed_zones: Vec<String> = zones
        .names
        .iter()
        .enumerate()
        .filter(|(z, name)| match map.zones().index(name) {
            Some(old) => {
                members_named(&map.document().image_names, &map.zones().assignment, old)
                    != members_named(&ts.names, &zones.assignment, *z)
            }
            None => true,
        })
        .map(|(_, n)| n.clone())
        .collect();
    let (old_document, old_zones, regressors, rough) =
        (map.document(), map.zones(), map.regressors(), map.rough());
    let kept_regressors: Vec<_> = zones
        .names
        .iter()
        .map(|name| {
            let unchanged = !params.retune && !changed_zones.contains(name);
            old_zones
                .index(name)
                .filter(|_| unchanged && config.fine == FineKind::Regression)
                .and_then(|z| regressors.get(z).cloned())
        })
        .collect();
    let rough_report = (!params.retune).then(|| {
        let mut report = rough.report.clone();
        report.confusion = remap_confusion(&report.confusion, &old_zones.names, &zones.names);
        report
    });
    let summary = UpdateSummary {
        added_sources: params.add.len(),
        removed_sources: removed.len(),
        added_images,
        removed_images: old_document.images - old_rows.len(),
        changed_zones,
        zones_before: old_zones.len(),
        zones_after: zones.len(),
        retuned: params.retune,
    };
    let map = fit_map_keeping(
        ts,
        config.clone(),
        Some(Kept {
            zones,
            standardiser,
            rough: rough_report,
            regressors: kept_regressors,
            signatures,
        }),
        bar,
    )?;
    // Searched (and saved) as the map it came from: a map that kept its graphs keeps them.
    Ok((map.with_search_kind(old_search_kind), summary))
}

/// The zones of the updated set (`old_rows`: the map's rows kept, the first rows of `ts`). Rooms: one per room, as a build makes them (a new room is a new
/// zone, a room no image is left in goes). Spectral: the map's zones, new images put in the zone
/// the map's classifier gives them. The silhouettes and bandwidth stay those of the build (the
/// room silhouette is measured again under `retune`).
fn updated_zones(
    map: &Map,
    ts: &TrainingSet,
    old_rows: &[usize],
    standardiser: &Standardiser,
    retune: bool,
) -> Result<Zones, UpdateError> {
    let method = map.zones().method;
    let zones = match method {
        ZoneMethod::Rooms => {
            if retune {
                let seed = map.document().config.seed;
                return Ok(
                    fit_zones(ZoneMethod::Rooms, ts.descriptors.view(), &ts.rooms, seed)
                        .map_err(MapError::from)?,
                );
            }
            let (names, assignment) = room_zones(&ts.rooms).map_err(MapError::from)?;
            Zones::from_assignment(
                method,
                names,
                assignment,
                ts.descriptors.view(),
                map.zones().silhouettes.clone(),
                map.zones().bandwidth,
            )
        }
        ZoneMethod::Spectral { .. } => {
            let mut assignment: Vec<usize> = old_rows
                .iter()
                .map(|&i| map.zones().assignment[i])
                .collect();
            for i in old_rows.len()..ts.len() {
                let raw = ts.descriptors.row(i).to_vec();
                let x = standardiser.apply(&raw);
                assignment.push(argmax(&map.rough().model.scores(&raw, &x)));
            }
            Zones::from_assignment(
                method,
                map.zones().names.clone(),
                assignment,
                ts.descriptors.view(),
                map.zones().silhouettes.clone(),
                map.zones().bandwidth,
            )
        }
    };
    zones.map_err(|e| UpdateError::Map(e.into()))
}

/// A confusion matrix over `from` zones, laid out over `to` zones by name (a new zone has no
/// counts; a zone that went takes its counts with it).
fn remap_confusion(confusion: &[Vec<u32>], from: &[String], to: &[String]) -> Vec<Vec<u32>> {
    let at = |name: &String| from.iter().position(|f| f == name);
    to.iter()
        .map(|r| {
            to.iter()
                .map(|c| match (at(r), at(c)) {
                    (Some(i), Some(j)) => confusion
                        .get(i)
                        .and_then(|row| row.get(j))
                        .copied()
                        .unwrap_or(0),
                    _ => 0,
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confusion_follows_the_zones_by_name() {
        let from = ["a".to_string(), "c".to_string()];
        let to = ["a".to_string(), "b".to_string(), "c".to_string()];
        let m = remap_confusion(&[vec![5, 1], vec![2, 7]], &from, &to);
        assert_eq!(m, vec![vec![5, 0, 1], vec![0, 0, 0], vec![2, 0, 7]]);
        assert_eq!(
            remap_confusion(&m, &to, &from),
            vec![vec![5, 1], vec![2, 7]]
        );
    }

    #[test]
    fn a_date_is_checked() {
        let p = UpdateParams {
            remove: vec!["x".into()],
            date: "2026-12-17".into(),
            ..Default::default()
        };
        assert!(p.clone().check().is_ok());
        assert!(UpdateParams {
            date: "17.12.2026".into(),
            ..p.clone()
        }
        .check()
        .is_err());
        assert!(UpdateParams {
            remove: vec![],
            ..p
        }
        .check()
        .is_err());
    }
}
