//! The fine step, per zone: where in the zone is the robot. Retrieval (the pose of the zone's most
//! similar training image) or regression (a data-fitting network per zone mapping the descriptor
//! to (x, y), trained on the zone's images and their augmented copies, as in the method).

pub mod regression;
pub mod retrieval;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::rough::RoughError;
use crate::store::StoreError;

#[derive(Debug, thiserror::Error)]
pub enum FineError {
    #[error("zone {zone} has {images} training images; regression needs at least {needed} (`fine` retrieval, fewer zones or a longer training log)")]
    ZoneTooSmall {
        zone: String,
        images: usize,
        needed: usize,
    },
    #[error("zone {zone}: {why}")]
    Fit { zone: String, why: String },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Rough(#[from] RoughError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FineKind {
    Retrieval,
    Regression,
}

impl FineKind {
    pub fn name(self) -> &'static str {
        match self {
            FineKind::Retrieval => "retrieval",
            FineKind::Regression => "regression",
        }
    }
}

impl fmt::Display for FineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for FineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "retrieval" => Ok(FineKind::Retrieval),
            "regression" => Ok(FineKind::Regression),
            _ => Err(format!("{s:?}: expected retrieval or regression")),
        }
    }
}

/// Where the fine step puts the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FineEstimate {
    pub x: f64,
    pub y: f64,
    /// The training image matched (retrieval), or the one nearest the regressed position.
    pub map_image: usize,
    /// Descriptor distance to the matched image (retrieval), NaN for regression.
    pub distance: f64,
}

impl FineEstimate {
    /// Retrieval's answer: map image `image`, at squared descriptor distance `squared`.
    pub fn matched(poses: &[crate::cold::Pose2], image: usize, squared: f32) -> FineEstimate {
        FineEstimate {
            x: poses[image].x,
            y: poses[image].y,
            map_image: image,
            distance: f64::from(squared).sqrt(),
        }
    }
}
