//! Global-appearance descriptors: one vector per panorama.
//!
//! Each descriptor follows linfa's shape: unchecked params (`HogParams`, `GistParams`, `CnnParams`)
//! become a ready descriptor through `check()`; the params are plain, serialisable data that go
//! into descriptor logs and maps ([`DescriptorConfig`]). Every descriptor's output is L2-normalised,
//! so nearest neighbours by Euclidean distance rank like cosine similarity.

pub mod cnn;
pub mod gist;
pub mod hog;
pub mod pipeline;

use serde::{Deserialize, Serialize};

pub use cnn::{Cnn, CnnParams};
pub use gist::{Gist, GistParams};
pub use hog::{Hog, HogParams};
pub use pipeline::{
    describe_log, describe_records, Decoded, DescribeError, DescribeObserver, DescribeOutputs,
    DescribeReport, Describer, FrameError, ObserverError,
};

use crate::image::{Panorama, PanoramaSize};

#[derive(Debug, thiserror::Error)]
pub enum DescriptorError {
    #[error("descriptor parameters: {0}")]
    Params(String),
    #[error("model {path}: {why}")]
    Model { path: String, why: String },
    #[error("panorama {got_rows}x{got_columns} does not match the descriptor's {rows}x{columns}")]
    Size {
        rows: usize,
        columns: usize,
        got_rows: usize,
        got_columns: usize,
    },
}

/// A ready descriptor.
pub trait Descriptor: Send + Sync {
    /// Length of the vectors `describe` returns.
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn describe(&self, panorama: &Panorama) -> Result<Vec<f32>, DescriptorError>;
}

/// Which descriptor, with its parameters: what a map or descriptor log records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum DescriptorKind {
    Hog(HogParams),
    Gist(GistParams),
    Cnn(CnnParams),
}

/// Everything needed to recompute a descriptor from an omnidirectional image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DescriptorConfig {
    pub panorama: PanoramaSize,
    pub descriptor: DescriptorKind,
    /// Always "l2": every descriptor is scaled to unit Euclidean length.
    pub normalisation: String,
}

impl DescriptorConfig {
    pub fn new(panorama: PanoramaSize, descriptor: DescriptorKind) -> Self {
        Self {
            panorama,
            descriptor,
            normalisation: "l2".into(),
        }
    }

    pub fn name(&self) -> &'static str {
        match self.descriptor {
            DescriptorKind::Hog(_) => "hog",
            DescriptorKind::Gist(_) => "gist",
            DescriptorKind::Cnn(_) => "cnn",
        }
    }

    /// Whether the descriptor reads the panorama's colour (a CNN with three channels: trained on
    /// colour photographs); the others read grey.
    pub fn reads_color(&self) -> bool {
        matches!(&self.descriptor, DescriptorKind::Cnn(p) if p.channels == 3)
    }

    /// Validates the parameters and builds the descriptor (a CNN loads its model here).
    pub fn build(&self) -> Result<Box<dyn Descriptor>, DescriptorError> {
        if self.normalisation != "l2" {
            return Err(DescriptorError::Params(format!(
                "normalisation {:?}: only \"l2\" is supported",
                self.normalisation
            )));
        }
        Ok(match &self.descriptor {
            DescriptorKind::Hog(p) => Box::new(p.clone().check(self.panorama)?),
            DescriptorKind::Gist(p) => Box::new(p.clone().check(self.panorama)?),
            DescriptorKind::Cnn(p) => Box::new(p.clone().check(self.panorama)?),
        })
    }
}

/// Scales `v` to unit length (a zero vector stays zero: a black image has no appearance).
pub fn l2_normalise(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 1e-12 {
        v.iter_mut().for_each(|x| *x /= n);
    }
}

fn check_size(expected: PanoramaSize, p: &Panorama) -> Result<(), DescriptorError> {
    if p.rows != expected.rows
        || p.columns != expected.columns
        || p.data.len() != p.rows * p.columns
    {
        return Err(DescriptorError::Size {
            rows: expected.rows,
            columns: expected.columns,
            got_rows: p.rows,
            got_columns: p.columns,
        });
    }
    Ok(())
}
