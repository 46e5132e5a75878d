//! Estimates back to ROS: a ROS 2 MCAP of `geometry_msgs/msg/PoseWithCovarianceStamped` on
//! `/omniloc/pose`, readable by `ros2 bag`, rosbags, mcap-ros2-support and rerun.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use super::messages::{pose_with_covariance_cdr, POSE_WITH_COVARIANCE_STAMPED_DEFINITION};
use crate::fsio::AtomicOutput;
use crate::log::LogError;

pub const ROS_POSE_TOPIC: &str = "/omniloc/pose";

/// A planar estimate with its uncertainty, as ROS wants it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RosPose {
    pub stamp_ns: u64,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    /// Covariance of x and y (m^2).
    pub cov_xy: [[f64; 2]; 2],
    /// Variance of the heading (rad^2).
    pub var_heading: f64,
}

/// Writes a ROS 2 MCAP of poses; the file appears only when [`Ros2PoseWriter::finish`] succeeds.
pub struct Ros2PoseWriter {
    out: AtomicOutput,
    writer: mcap::Writer<BufWriter<File>>,
    channel: u16,
    frame_id: String,
    sequence: u32,
}

impl Ros2PoseWriter {
    pub fn create(path: &Path, frame_id: &str) -> Result<Self, LogError> {
        let out = AtomicOutput::create(path)?;
        let mcap_err = |e: mcap::McapError| LogError::Mcap {
            path: path.into(),
            why: e.to_string(),
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("ros2")
            .library(concat!("omniloc ", env!("CARGO_PKG_VERSION")))
            .create(out.writer()?)
            .map_err(mcap_err)?;
        let schema = writer
            .add_schema(
                "geometry_msgs/msg/PoseWithCovarianceStamped",
                "ros2msg",
                POSE_WITH_COVARIANCE_STAMPED_DEFINITION.as_bytes(),
            )
            .map_err(mcap_err)?;
        let channel = writer
            .add_channel(schema, ROS_POSE_TOPIC, "cdr", &BTreeMap::new())
            .map_err(mcap_err)?;
        Ok(Self {
            out,
            writer,
            channel,
            frame_id: frame_id.to_string(),
            sequence: 0,
        })
    }

    pub fn write(&mut self, p: &RosPose) -> Result<(), LogError> {
        let data = pose_with_covariance_cdr(
            p.stamp_ns,
            &self.frame_id,
            p.x,
            p.y,
            p.heading,
            p.cov_xy,
            p.var_heading,
        );
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: self.channel,
            sequence: self.sequence,
            log_time: p.stamp_ns,
            publish_time: p.stamp_ns,
        };
        let dest = self.out.dest().to_path_buf();
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| LogError::Mcap {
                path: dest,
                why: e.to_string(),
            })
    }

    pub fn finish(mut self) -> Result<(), LogError> {
        let dest = self.out.dest().to_path_buf();
        self.writer.finish().map_err(|e| LogError::Mcap {
            path: dest.clone(),
            why: e.to_string(),
        })?;
        let Ros2PoseWriter { out, writer, .. } = self;
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|source| LogError::Io { path: dest, source })?;
        drop(inner);
        out.commit()?;
        Ok(())
    }
}

/// The uncertainty of a single-image estimate from its confidence: a sure answer is as good as
/// the map's spacing (0.3 m), an unsure one anywhere within a few metres.
pub fn covariance_from_confidence(confidence: f64) -> ([[f64; 2]; 2], f64) {
    let c = confidence.clamp(0.0, 1.0);
    let sigma = 0.3 + 3.0 * (1.0 - c);
    let sigma_heading = 0.1 + std::f64::consts::PI * (1.0 - c);
    (
        [[sigma * sigma, 0.0], [0.0, sigma * sigma]],
        sigma_heading * sigma_heading,
    )
}

/// The covariance of a particle cloud's positions (with a floor of 1 cm^2: a collapsed cloud is
/// not certainty).
pub fn covariance_of_points(points: &[[f32; 2]]) -> [[f64; 2]; 2] {
    let n = points.len().max(1) as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |s, p| {
        (s.0 + f64::from(p[0]) / n, s.1 + f64::from(p[1]) / n)
    });
    let mut c = [[0.0; 2]; 2];
    for p in points {
        let (dx, dy) = (f64::from(p[0]) - mx, f64::from(p[1]) - my);
        c[0][0] += dx * dx / n;
        c[0][1] += dx * dy / n;
        c[1][1] += dy * dy / n;
    }
    c[1][0] = c[0][1];
    c[0][0] = c[0][0].max(1e-4);
    c[1][1] = c[1][1].max(1e-4);
    c
}
