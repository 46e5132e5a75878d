//! What goes to rerun: every entity path and timeline lives here, so recordings stay consistent.
//!
//! | entity | what |
//! |---|---|
//! | `world/trajectory` | ground-truth positions, coloured by room (static) |
//! | `world/plan` | a floor plan's room outlines, labelled by room (static; `omniloc rooms --rrd`) |
//! | `world/robot` | the current pose (on the `frame` timeline) |
//! | `camera/omni` | the omnidirectional JPEG |
//! | `camera/panorama` | the unwarped panorama |
//! | `descriptor` | the descriptor as a bar chart |
//! | `map/images` | a map's training positions, coloured and labelled by zone (static) |
//! | `map/representatives` | each zone's centre of mass, labelled; `map/representative_descriptors` the mean descriptors, one band per zone |
//! | `map/silhouette` | mean silhouette against the number of zones (timeline `zones`) |
//! | `world/map` | a map's training positions by zone, under a localization run (static) |
//! | `world/truth`, `world/estimate`, `world/error` | ground truth and estimate (arrows along the heading), the error between them |
//! | `world/belief`, `world/tracked`, `world/tracked_error` | a tracker's particles, its estimate and error (`localize --track`) |
//! | `plots/error_cm/{single_image,tracked}`, `plots/confidence/{single_image,tracked}` | error and confidence over the `frame` timeline |
//! | `estimate/zone` | the chosen zone, its probability and the true room, as text per frame |
//! | `map/confusion` | the rough classifier's out-of-fold confusion matrix (image and `map/confusion_table`) |
//!
//! A recording is written to a temporary file and renamed into place by [`Recorder::finish`].

pub mod record;

pub use record::{
    record_estimate, record_frame, record_map, record_map_overview, record_plan, record_tracked,
    DescribeRecording,
};

use std::path::{Path, PathBuf};

use crate::cold::Pose2;
use crate::fsio::AtomicOutput;
use rerun::external::re_sdk_types::blueprint::archetypes::EyeControls3D;

/// The timeline every per-image entity is logged on.
pub const FRAME_TIMELINE: &str = "frame";

#[derive(Debug, thiserror::Error)]
#[error("rerun recording {path}: {why}")]
pub struct VizError {
    pub path: PathBuf,
    pub why: String,
}

/// A stable colour per room label, so the same room looks the same in every recording.
pub fn room_color(room: &str) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 12] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
        [255, 187, 120],
        [152, 223, 138],
    ];
    // FNV-1a: tiny, stable across platforms and releases (std's hasher is not).
    let h = room.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    PALETTE[(h % PALETTE.len() as u64) as usize]
}

fn gray_image(width: usize, height: usize, values: &[f32]) -> rerun::Image {
    let bytes: Vec<u8> = values
        .iter()
        .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    rerun::Image::from_l8(bytes, [width as u32, height as u32])
}

pub struct Recorder {
    rec: rerun::RecordingStream,
    out: AtomicOutput,
}

/// A blueprint and the 3-D eye its map view opens with.
pub struct Layout {
    blueprint: rerun::blueprint::Blueprint,
    /// The map view's blueprint path and its eye.
    eye: Option<(rerun::EntityPath, EyeControls3D)>,
}

/// The layout a localization run opens with: the map with truth and estimates large on the left,
/// seen from straight above `places` (the map's positions), error and confidence plots under it;
/// the query panorama and the zone per frame on the right.
pub fn localize_blueprint(places: &[Pose2]) -> Layout {
    use rerun::blueprint::{
        ContainerLike, Horizontal, Spatial2DView, Spatial3DView, TextLogView, TimeSeriesView,
        Vertical,
    };
    let map_view: ContainerLike = Spatial3DView::new("map, truth and estimate")
        .with_origin("/world")
        .into();
    let eye = match (&map_view, top_down_eye(places)) {
        (ContainerLike::View(v), Some(eye)) => Some((v.blueprint_path(), eye)),
        _ => None,
    };
    let blueprint = rerun::blueprint::Blueprint::new(
        Horizontal::new([
            Vertical::new([
                map_view,
                Horizontal::new([
                    TimeSeriesView::new("error (cm)")
                        .with_origin("/plots/error_cm")
                        .into(),
                    TimeSeriesView::new("confidence")
                        .with_origin("/plots/confidence")
                        .into(),
                ])
                .into(),
            ])
            .with_row_shares([2.0, 1.0])
            .into(),
            Vertical::new([
                Spatial2DView::new("query panorama")
                    .with_origin("/camera/panorama")
                    .into(),
                TextLogView::new("zone per frame")
                    .with_origin("/estimate")
                    .into(),
            ])
            .into(),
        ])
        .with_column_shares([3.0, 2.0]),
    );
    Layout { blueprint, eye }
}

/// An eye straight above the middle of `places`, high enough to see them all, north up: the
/// plan reads as a floor plan instead of a perspective of a flat world.
fn top_down_eye(places: &[Pose2]) -> Option<EyeControls3D> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in places {
        lo = [lo[0].min(p.x), lo[1].min(p.y)];
        hi = [hi[0].max(p.x), hi[1].max(p.y)];
    }
    if !(lo[0].is_finite() && hi[0].is_finite()) {
        return None;
    }
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    // At this height the plan fills about three quarters of the view's width (seen in rerun's
    // web viewer at the localization layout's proportions).
    let height = 0.8 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1.0);
    Some(
        EyeControls3D::new()
            .with_position([centre[0] as f32, centre[1] as f32, height as f32])
            .with_look_target([centre[0] as f32, centre[1] as f32, 0.0])
            .with_eye_up([0.0, 1.0, 0.0]),
    )
}

/// Sends `layout` to `rec` as the blueprint to open with. rerun's Rust blueprint builder keeps a
/// view's properties (the 3-D eye among them) to itself, so the blueprint's messages are taken
/// from a stream in memory and the eye is added to the same blueprint store before they go out.
fn send_layout(
    rec: &rerun::RecordingStream,
    application: &'static str,
    layout: Layout,
) -> Result<(), String> {
    use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
    let (capture, taken) = rerun::RecordingStreamBuilder::new(application)
        .memory()
        .map_err(|e| e.to_string())?;
    layout
        .blueprint
        .send(
            &capture,
            rerun::blueprint::BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
        .map_err(|e| e.to_string())?;
    capture.flush_blocking().map_err(|e| e.to_string())?;
    let mut messages: Vec<LogMsg> = taken
        .take()
        .into_iter()
        .filter(|m| {
            !matches!(m, LogMsg::BlueprintActivationCommand(_))
                && m.store_id().kind() == rerun::StoreKind::Blueprint
        })
        .collect();
    let Some(blueprint_id) = messages.first().map(|m| m.store_id().clone()) else {
        return Err("the blueprint gave no messages".into());
    };
    if let Some((view, eye)) = layout.eye {
        let (extra, extra_taken) = rerun::RecordingStreamBuilder::new(application)
            .recording_id(blueprint_id.recording_id().clone())
            .blueprint()
            .memory()
            .map_err(|e| e.to_string())?;
        extra.set_time_sequence("blueprint", 0);
        extra
            .log(format!("{view}/EyeControls3D"), &eye)
            .map_err(|e| e.to_string())?;
        extra.flush_blocking().map_err(|e| e.to_string())?;
        messages.extend(
            extra_taken
                .take()
                .into_iter()
                .filter(|m| !matches!(m, LogMsg::SetStoreInfo(_))),
        );
    }
    rec.send_blueprint(
        messages,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

impl Recorder {
    pub fn create(path: &Path, application: &'static str) -> Result<Self, VizError> {
        Self::create_with(path, application, None)
    }

    /// A recording that opens with `layout`.
    pub fn create_with_layout(
        path: &Path,
        application: &'static str,
        layout: Layout,
    ) -> Result<Self, VizError> {
        Self::create_with(path, application, Some(layout))
    }

    fn create_with(
        path: &Path,
        application: &'static str,
        layout: Option<Layout>,
    ) -> Result<Self, VizError> {
        let err = |why: String| VizError {
            path: path.into(),
            why,
        };
        let out = AtomicOutput::create(path).map_err(|e| err(e.to_string()))?;
        let rec = rerun::RecordingStreamBuilder::new(application)
            .save(out.temp_path())
            .map_err(|e| err(e.to_string()))?;
        if let Some(layout) = layout {
            send_layout(&rec, application, layout).map_err(|why| err(format!("layout: {why}")))?;
        }
        Ok(Self { rec, out })
    }

    fn err(&self, e: impl std::fmt::Display) -> VizError {
        VizError {
            path: self.out.dest().to_path_buf(),
            why: e.to_string(),
        }
    }

    pub fn set_frame(&self, index: usize) {
        self.rec.set_time_sequence(FRAME_TIMELINE, index as i64);
    }

    /// The whole trajectory as static points coloured by room, with the room as label.
    pub fn log_trajectory(&self, poses: &[Pose2], rooms: &[String]) -> Result<(), VizError> {
        self.log_places("world/trajectory", poses, rooms, 0.04, false)
    }

    /// Static points at `poses`, coloured and labelled by `labels` (rooms or zones).
    pub fn log_places(
        &self,
        entity: &str,
        poses: &[Pose2],
        labels: &[String],
        radius: f32,
        show_labels: bool,
    ) -> Result<(), VizError> {
        let points: Vec<[f32; 3]> = poses
            .iter()
            .map(|p| [p.x as f32, p.y as f32, 0.0])
            .collect();
        let colors: Vec<rerun::Color> = labels
            .iter()
            .map(|r| {
                let [r, g, b] = room_color(r);
                rerun::Color::from_rgb(r, g, b)
            })
            .collect();
        self.rec
            .log_static(
                entity,
                &rerun::Points3D::new(points)
                    .with_colors(colors)
                    .with_radii([radius])
                    .with_labels(labels.to_vec())
                    .with_show_labels(show_labels),
            )
            .map_err(|e| self.err(e))
    }

    /// Static closed outlines (a floor plan's rooms), coloured and labelled by room.
    pub fn log_outlines(
        &self,
        entity: &str,
        outlines: &[(String, Vec<[f64; 2]>)],
    ) -> Result<(), VizError> {
        let strips: Vec<Vec<[f32; 3]>> = outlines
            .iter()
            .map(|(_, ring)| {
                let mut s: Vec<[f32; 3]> = ring
                    .iter()
                    .map(|p| [p[0] as f32, p[1] as f32, 0.0])
                    .collect();
                if let Some(&first) = s.first() {
                    s.push(first);
                }
                s
            })
            .collect();
        let colors: Vec<rerun::Color> = outlines
            .iter()
            .map(|(room, _)| {
                let [r, g, b] = room_color(room);
                rerun::Color::from_rgb(r, g, b)
            })
            .collect();
        let labels: Vec<String> = outlines.iter().map(|(r, _)| r.clone()).collect();
        self.rec
            .log_static(
                entity,
                &rerun::LineStrips3D::new(strips)
                    .with_colors(colors)
                    .with_radii([0.03f32])
                    .with_labels(labels)
                    .with_show_labels(true),
            )
            .map_err(|e| self.err(e))
    }

    /// One value of a plotted series at position `at` of `timeline` (e.g. silhouette per zone count).
    pub fn log_series_point(
        &self,
        entity: &str,
        timeline: &'static str,
        at: i64,
        value: f64,
    ) -> Result<(), VizError> {
        self.rec.set_time_sequence(timeline, at);
        self.rec
            .log(entity, &rerun::Scalars::single(value))
            .map_err(|e| self.err(e))
    }

    /// A line between two poses at the current time (an estimate's error).
    pub fn log_segment(&self, entity: &str, a: &Pose2, b: &Pose2) -> Result<(), VizError> {
        self.rec
            .log(
                entity,
                &rerun::LineStrips3D::new([[
                    [a.x as f32, a.y as f32, 0.02],
                    [b.x as f32, b.y as f32, 0.02],
                ]])
                .with_colors([rerun::Color::from_rgb(220, 40, 40)])
                .with_radii([0.02f32]),
            )
            .map_err(|e| self.err(e))
    }

    /// One value of a plotted series at the current frame.
    pub fn log_scalar(&self, entity: &str, value: f64) -> Result<(), VizError> {
        self.rec
            .log(entity, &rerun::Scalars::single(value))
            .map_err(|e| self.err(e))
    }

    /// A line of text at the current frame.
    pub fn log_line(&self, entity: &str, text: &str) -> Result<(), VizError> {
        self.rec
            .log(entity, &rerun::TextLog::new(text))
            .map_err(|e| self.err(e))
    }

    /// A Markdown text panel.
    pub fn log_markdown(&self, entity: &str, markdown: &str) -> Result<(), VizError> {
        self.rec
            .log_static(entity, &rerun::TextDocument::from_markdown(markdown))
            .map_err(|e| self.err(e))
    }

    /// A confusion matrix as an image: one cell per (true, predicted) pair, `cell` pixels wide,
    /// each row scaled to its total (white: none, dark blue: all of the row).
    pub fn log_confusion(
        &self,
        entity: &str,
        counts: &[Vec<u32>],
        cell: usize,
    ) -> Result<(), VizError> {
        let k = counts.len();
        let side = k * cell;
        let mut rgb = vec![255u8; side * side * 3];
        for (t, row) in counts.iter().enumerate() {
            let total = row.iter().sum::<u32>().max(1) as f32;
            for (p, c) in row.iter().enumerate() {
                let share = *c as f32 / total;
                let px = [
                    (255.0 - 225.0 * share) as u8,
                    (255.0 - 200.0 * share) as u8,
                    (255.0 - 105.0 * share) as u8,
                ];
                for y in t * cell..(t + 1) * cell {
                    for x in p * cell..(p + 1) * cell {
                        let i = (y * side + x) * 3;
                        rgb[i..i + 3].copy_from_slice(&px);
                    }
                }
            }
        }
        self.rec
            .log_static(
                entity,
                &rerun::Image::from_rgb24(rgb, [side as u32, side as u32]),
            )
            .map_err(|e| self.err(e))
    }

    /// Circles around one centre over a 2D image (pixel coordinates), static: a fitted ring.
    pub fn log_circles(
        &self,
        entity: &str,
        cx: f64,
        cy: f64,
        radii: &[f64],
    ) -> Result<(), VizError> {
        let strips: Vec<Vec<[f32; 2]>> = radii
            .iter()
            .map(|r| {
                (0..=180)
                    .map(|k| {
                        let a = k as f64 * 2.0 * std::f64::consts::PI / 180.0;
                        [(cx + r * a.cos()) as f32, (cy + r * a.sin()) as f32]
                    })
                    .collect()
            })
            .collect();
        self.rec
            .log_static(
                entity,
                &rerun::LineStrips2D::new(strips)
                    .with_colors([rerun::Color::from_rgb(230, 60, 40)])
                    .with_radii([1.0f32]),
            )
            .map_err(|e| self.err(e))?;
        self.rec
            .log_static(
                format!("{entity}/centre"),
                &rerun::Points2D::new([[cx as f32, cy as f32]])
                    .with_colors([rerun::Color::from_rgb(230, 60, 40)])
                    .with_radii([3.0f32]),
            )
            .map_err(|e| self.err(e))
    }

    /// A tracker's belief at the current frame: its particles as small points.
    pub fn log_belief(&self, entity: &str, points: &[[f32; 2]]) -> Result<(), VizError> {
        let pts: Vec<[f32; 3]> = points.iter().map(|p| [p[0], p[1], 0.01]).collect();
        self.rec
            .log(
                entity,
                &rerun::Points3D::new(pts)
                    .with_colors([rerun::Color::from_unmultiplied_rgba(140, 40, 220, 170)])
                    .with_radii([0.05f32]),
            )
            .map_err(|e| self.err(e))
    }

    /// The robot at its current pose: a point and an arrow along the heading.
    pub fn log_pose(&self, entity: &str, pose: &Pose2, room: &str) -> Result<(), VizError> {
        let [r, g, b] = room_color(room);
        let color = rerun::Color::from_rgb(r, g, b);
        let (s, c) = pose.heading.sin_cos();
        self.rec
            .log(
                entity,
                &rerun::Arrows3D::from_vectors([[0.5 * c as f32, 0.5 * s as f32, 0.0]])
                    .with_origins([[pose.x as f32, pose.y as f32, 0.0]])
                    .with_colors([color])
                    .with_labels([room.to_string()]),
            )
            .map_err(|e| self.err(e))
    }

    pub fn log_jpeg(&self, entity: &str, jpeg: &[u8]) -> Result<(), VizError> {
        self.rec
            .log(
                entity,
                &rerun::EncodedImage::from_file_contents(jpeg.to_vec())
                    .with_media_type(rerun::MediaType::JPEG),
            )
            .map_err(|e| self.err(e))
    }

    /// A grey image with values in [0, 1], at the current time.
    pub fn log_gray(
        &self,
        entity: &str,
        width: usize,
        height: usize,
        values: &[f32],
    ) -> Result<(), VizError> {
        self.rec
            .log(entity, &gray_image(width, height, values))
            .map_err(|e| self.err(e))
    }

    /// A grey image with values in [0, 1] that holds for the whole recording.
    pub fn log_static_gray(
        &self,
        entity: &str,
        width: usize,
        height: usize,
        values: &[f32],
    ) -> Result<(), VizError> {
        self.rec
            .log_static(entity, &gray_image(width, height, values))
            .map_err(|e| self.err(e))
    }

    pub fn log_bars(&self, entity: &str, values: &[f32]) -> Result<(), VizError> {
        self.rec
            .log(entity, &rerun::BarChart::new(values.to_vec()))
            .map_err(|e| self.err(e))
    }

    /// Flushes everything and renames the recording into place.
    pub fn finish(self) -> Result<(), VizError> {
        self.rec.flush_blocking().map_err(|e| self.err(e))?;
        let Recorder { rec, out } = self;
        drop(rec);
        out.commit().map_err(|e| VizError {
            path: e.path.clone(),
            why: e.source.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rerun::external::re_log_types::LogMsg;

    #[test]
    fn the_map_view_opens_from_above_in_the_blueprint_it_belongs_to() {
        let (rec, taken) = rerun::RecordingStreamBuilder::new("omniloc_test")
            .memory()
            .unwrap();
        let places = [
            Pose2 {
                x: -2.0,
                y: 1.0,
                heading: 0.0,
            },
            Pose2 {
                x: 10.0,
                y: 3.0,
                heading: 0.0,
            },
        ];
        send_layout(&rec, "omniloc_test", localize_blueprint(&places)).unwrap();
        rec.flush_blocking().unwrap();
        let messages = taken.take();
        let activated = messages
            .iter()
            .find_map(|m| match m {
                LogMsg::BlueprintActivationCommand(c) => Some(c.blueprint_id.clone()),
                _ => None,
            })
            .expect("the blueprint is activated");
        let eye = messages
            .iter()
            .filter_map(|m| match m {
                LogMsg::ArrowMsg(store, arrow) => Some((store, arrow)),
                _ => None,
            })
            .filter_map(|(store, arrow)| {
                let chunk = rerun::log::Chunk::from_arrow_msg(arrow).ok()?;
                chunk
                    .entity_path()
                    .to_string()
                    .ends_with("/EyeControls3D")
                    .then(|| (store.clone(), chunk.entity_path().to_string()))
            })
            .collect::<Vec<_>>();
        assert_eq!(eye.len(), 1, "one eye: {eye:?}");
        assert_eq!(eye[0].0, activated, "in the activated blueprint");
        assert!(
            eye[0].1.starts_with("/view/"),
            "under the map view: {}",
            eye[0].1
        );
        // Straight above the middle of the places.
        let eye = top_down_eye(&places).unwrap();
        assert!(eye.position.is_some() && eye.look_target.is_some());
        assert!(top_down_eye(&[]).is_none());
    }
}
