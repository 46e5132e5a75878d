//! What the method's stages look like in rerun: a map, and a localization run frame by frame.

use std::path::Path;

use super::{Recorder, VizError};
use crate::cold::Pose2;
use crate::descriptor::{DescribeObserver, ObserverError};
use crate::image::Panorama;
use crate::localize::Estimate;
use crate::log::{DescriptorRecord, Frame};
use crate::map::Map;
use crate::track::Belief;

/// A rerun recording of the map: training positions by zone, the representatives, the
/// silhouette against the number of zones, and the classifier's out-of-fold confusion matrix.
pub fn record_map_overview(map: &Map, path: &Path) -> Result<(), VizError> {
    let rec = Recorder::create(path, "omniloc_map")?;
    let names = &map.zones().names;
    let labels: Vec<String> = map
        .zones()
        .assignment
        .iter()
        .map(|z| names[*z].clone())
        .collect();
    rec.log_places("map/images", map.poses(), &labels, 0.05, false)?;
    let centres: Vec<Pose2> = map
        .members()
        .iter()
        .map(|m| {
            let n = m.len().max(1) as f64;
            Pose2 {
                x: m.iter().map(|i| map.poses()[*i].x).sum::<f64>() / n,
                y: m.iter().map(|i| map.poses()[*i].y).sum::<f64>() / n,
                heading: 0.0,
            }
        })
        .collect();
    rec.log_places("map/representatives", &centres, names, 0.25, true)?;
    // All representatives in one picture: one band of rows per zone (top to bottom in zone
    // order), one column per descriptor value, brightness = value / largest value.
    let (k, len) = map.zones().representatives.dim();
    let band = 12;
    let top = map
        .zones()
        .representatives
        .iter()
        .copied()
        .fold(f32::MIN, f32::max)
        .max(1e-12);
    let picture: Vec<f32> = (0..k * band)
        .flat_map(|r| (0..len).map(move |c| (r / band, c)))
        .map(|(z, c)| map.zones().representatives[[z, c]] / top)
        .collect();
    rec.log_static_gray("map/representative_descriptors", len, k * band, &picture)?;
    for (k, s) in &map.document().silhouettes {
        rec.log_series_point("map/silhouette", "zones", *k as i64, *s)?;
    }
    let confusion = &map.document().rough.confusion;
    rec.log_confusion("map/confusion", confusion, 24)?;
    let mut table = format!(
        "**{} out-of-fold confusion** (rows: true zone, columns: predicted), cross-validated accuracy {:.1} %\n\n| |",
        map.document().rough.kind,
        map.document().rough.cv_accuracy * 100.0
    );
    for n in names {
        table += &format!(" {n} |");
    }
    table += "\n|---|";
    table += &"---|".repeat(names.len());
    for (t, row) in confusion.iter().enumerate() {
        table += &format!("\n| **{}** |", names[t]);
        for c in row {
            table += &format!(" {c} |");
        }
    }
    rec.log_markdown("map/confusion_table", &table)?;
    rec.log_markdown("map/summary", &format!("```\n{}\n```", map.summary(None)))?;
    rec.finish()
}

/// A localization run in rerun, static part: the map's positions coloured by zone.
pub fn record_map(rec: &Recorder, map: &Map) -> Result<(), VizError> {
    let labels: Vec<String> = map
        .zones()
        .assignment
        .iter()
        .map(|z| map.zones().names[*z].clone())
        .collect();
    rec.log_places("world/map", map.poses(), &labels, 0.04, false)
}

/// One frame of a log as ingested: the robot's pose (where the frame has ground truth) and the
/// omnidirectional JPEG.
pub fn record_frame(rec: &Recorder, f: &Frame) -> Result<(), VizError> {
    rec.set_frame(f.index);
    if f.truth {
        rec.log_pose("world/robot", &f.pose, &f.room)?;
    }
    rec.log_jpeg("camera/omni", &f.jpeg)
}

/// A floor plan's room outlines (rings of (x, y) in metres), each labelled and coloured by room.
pub fn record_plan(rec: &Recorder, outlines: &[(String, Vec<[f64; 2]>)]) -> Result<(), VizError> {
    rec.log_outlines("world/plan", outlines)
}

/// One estimate at `frame`: truth and estimate arrows, the error between them, error and
/// confidence plots, the zone as text, the query panorama.
pub fn record_estimate(
    rec: &Recorder,
    frame: usize,
    e: &Estimate,
    panorama: Option<&Panorama>,
) -> Result<(), VizError> {
    let pose = e.pose();
    rec.set_frame(frame);
    if let Some(t) = &e.truth {
        rec.log_pose("world/truth", t, e.room.as_deref().unwrap_or(""))?;
        rec.log_segment("world/error", t, &pose)?;
    }
    rec.log_pose("world/estimate", &pose, &e.zone)?;
    if let Some(err) = e.error_cm {
        rec.log_scalar("plots/error_cm/single_image", err)?;
    }
    rec.log_scalar("plots/confidence/single_image", e.confidence)?;
    rec.log_line(
        "estimate/zone",
        &format!(
            "zone {} (p = {:.2}{}), true room {}, error {} cm: {}",
            e.zone,
            e.confidence,
            if e.rejected { ", rejected" } else { "" },
            e.room.as_deref().unwrap_or("?"),
            e.error_cm.map_or("?".into(), |v| format!("{v:.0}")),
            e.image_name
        ),
    )?;
    if let Some(p) = panorama {
        rec.log_gray("camera/panorama", p.columns, p.rows, &p.data)?;
    }
    Ok(())
}

/// One tracked estimate at `frame`: the belief's particles, the tracked pose, its error and
/// confidence beside the single-image ones.
pub fn record_tracked(
    rec: &Recorder,
    frame: usize,
    e: &Estimate,
    belief: &Belief,
) -> Result<(), VizError> {
    let pose = e.pose();
    rec.set_frame(frame);
    rec.log_belief("world/belief", &belief.points)?;
    rec.log_pose("world/tracked", &pose, &e.zone)?;
    if let Some(t) = &e.truth {
        rec.log_segment("world/tracked_error", t, &pose)?;
    }
    if let Some(err) = e.error_cm {
        rec.log_scalar("plots/error_cm/tracked", err)?;
    }
    rec.log_scalar("plots/confidence/tracked", e.confidence)?;
    rec.log_line(
        "estimate/tracked",
        &format!(
            "tracked ({}): zone {} (belief within 1 m {:.2}), error {} cm",
            e.track.map_or("?", |t| t.name()),
            e.zone,
            e.confidence,
            e.error_cm.map_or("?".into(), |v| format!("{v:.0}")),
        ),
    )
}

/// A rerun recording of a describe run: each frame's panorama, descriptor and pose, then the
/// trajectory by room.
pub struct DescribeRecording {
    rec: Recorder,
    poses: Vec<Pose2>,
    rooms: Vec<String>,
}

impl DescribeRecording {
    pub fn create(path: &Path) -> Result<Self, VizError> {
        Ok(Self {
            rec: Recorder::create(path, "omniloc_describe")?,
            poses: Vec::new(),
            rooms: Vec::new(),
        })
    }
}

impl DescribeObserver for DescribeRecording {
    fn frame(
        &mut self,
        index: usize,
        pano: &Panorama,
        record: &DescriptorRecord,
    ) -> Result<(), ObserverError> {
        self.rec.set_frame(index);
        self.rec
            .log_gray("camera/panorama", pano.columns, pano.rows, &pano.data)?;
        self.rec.log_bars("descriptor", &record.values)?;
        self.rec
            .log_pose("world/robot", &record.pose, &record.room)?;
        self.poses.push(record.pose);
        self.rooms.push(record.room.clone());
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), ObserverError> {
        self.rec.log_trajectory(&self.poses, &self.rooms)?;
        self.rec.finish()?;
        Ok(())
    }
}

/// A recording written from a `localize_log` sink fails the localization like any sink.
impl From<VizError> for crate::localize::LocalizeError {
    fn from(e: VizError) -> Self {
        crate::localize::LocalizeError::Sink(Box::new(e))
    }
}
