//! What goes to rerun: every entity path and timeline lives here, so recordings stay consistent.
//!
//! | entity | what |
//! |---|---|
//! | `world/trajectory` | ground-truth positions, coloured by room (static) |
//! | `world/robot` | the current pose (on the `frame` timeline) |
//! | `camera/omni` | the omnidirectional JPEG |
//! | `camera/panorama` | the unwarped panorama |
//! | `descriptor` | the descriptor as a bar chart |
//!
//! A recording is written to a temporary file and renamed into place by [`Recorder::finish`].

use std::path::{Path, PathBuf};

use crate::cold::Pose2;
use crate::fsio::AtomicOutput;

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

pub struct Recorder {
    rec: rerun::RecordingStream,
    out: AtomicOutput,
}

impl Recorder {
    pub fn create(path: &Path, application: &'static str) -> Result<Self, VizError> {
        let err = |why: String| VizError {
            path: path.into(),
            why,
        };
        let out = AtomicOutput::create(path).map_err(|e| err(e.to_string()))?;
        let rec = rerun::RecordingStreamBuilder::new(application)
            .save(out.temp_path())
            .map_err(|e| err(e.to_string()))?;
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
        let points: Vec<[f32; 3]> = poses
            .iter()
            .map(|p| [p.x as f32, p.y as f32, 0.0])
            .collect();
        let colors: Vec<rerun::Color> = rooms
            .iter()
            .map(|r| {
                let [r, g, b] = room_color(r);
                rerun::Color::from_rgb(r, g, b)
            })
            .collect();
        let labels: Vec<String> = rooms.to_vec();
        self.rec
            .log_static(
                "world/trajectory",
                &rerun::Points3D::new(points)
                    .with_colors(colors)
                    .with_radii([0.04f32])
                    .with_labels(labels)
                    .with_show_labels(false),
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

    /// A grey image with values in [0, 1].
    pub fn log_gray(
        &self,
        entity: &str,
        width: usize,
        height: usize,
        values: &[f32],
    ) -> Result<(), VizError> {
        let bytes: Vec<u8> = values
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        self.rec
            .log(
                entity,
                &rerun::Image::from_l8(bytes, [width as u32, height as u32]),
            )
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
