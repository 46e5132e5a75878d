//! omniloc's core: what every stage reads and writes. COLD folders ([`cold`]) and robot
//! recordings ([`recording`]) come in through [`ingest`] as MCAP logs ([`log`]); images are
//! decoded and unwarped ([`image`]); odometry ([`odometry`]), arrays on disk ([`store`]), the
//! random numbers ([`rng`]), checked parameters ([`params`]), files written atomically
//! ([`fsio`]), progress ([`progress`]) and the unit of work of batch commands ([`batch`]).
//!
//! Nothing here knows of descriptors, maps, the twin or rerun: those crates build on this one.

pub mod batch;
pub mod cold;
pub mod fsio;
pub mod image;
pub mod ingest;
pub mod log;
pub mod odometry;
pub mod params;
pub mod posed;
pub mod progress;
pub mod recording;
pub mod rng;
pub mod source;
pub mod store;

pub use cold::{Calibration, ColdTime, Pose2};
pub use log::{Frame, Log, LogInfo, ReadOptions};
