//! omniloc: where is the robot, from one omnidirectional image.
//!
//! Data flows one way: a COLD folder is ingested ([`ingest`]) into a log ([`log`]); frames are decoded
//! and unwarped ([`image`]) and described ([`descriptor`]); later stages build maps from the
//! descriptors ([`train`], [`zones`], [`rough`], [`fine`], [`map`]) and localize against them. [`sim`] renders COLD-layout sequences of a synthetic twin of
//! the labs; [`viz`] writes rerun recordings of any stage.

// The library is four crates, each depending only on those before it (the compiler keeps the
// order): core, then the twin and the method, then rerun output. This crate puts their modules
// back under one name, so `omniloc::log`, `omniloc::map`, ... read as one library.
pub use omniloc_core::{
    batch, cold, fsio, image, ingest, log, odometry, params, posed, progress, recording, rng,
    source, store,
};
pub use omniloc_method::{
    compass, descriptor, fine, grid, localize, map, metrics, net, plot, query, report, rough,
    search, track, train, update, zones,
};
pub use omniloc_rerun::viz;
pub use omniloc_twin::sim;

pub use cold::{Calibration, ColdTime, Pose2};
pub use log::{Frame, Log, LogInfo, ReadOptions};
pub use map::{build_map, Map, MapParams};
pub use params::Checked;

/// Every error omniloc's library returns, by stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Cold(#[from] cold::ColdError),
    #[error(transparent)]
    Log(#[from] log::LogError),
    #[error(transparent)]
    Ingest(#[from] ingest::IngestError),
    #[error(transparent)]
    Image(#[from] image::ImageError),
    #[error(transparent)]
    Descriptor(#[from] descriptor::DescriptorError),
    #[error(transparent)]
    Describe(#[from] descriptor::DescribeError),
    #[error(transparent)]
    Sim(#[from] sim::SimError),
    #[error(transparent)]
    Viz(#[from] viz::VizError),
    #[error(transparent)]
    Output(#[from] fsio::OutputError),
    #[error(transparent)]
    Map(#[from] map::MapError),
    #[error(transparent)]
    Update(#[from] update::UpdateError),
    #[error(transparent)]
    Localize(#[from] localize::LocalizeError),
    #[error(transparent)]
    Recording(#[from] recording::RecordingError),
    #[error(transparent)]
    Batch(#[from] batch::BatchError),
    #[error(transparent)]
    Report(#[from] report::ReportError),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
