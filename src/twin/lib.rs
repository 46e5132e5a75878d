//! omniloc's twin: COLD-layout sequences rendered from a synthetic twin of the labs ([`sim`]),
//! over the core's formats. It needs neither descriptors nor maps nor rerun.

pub(crate) use omniloc_core::{cold, image, log, odometry, params, progress, rng};

pub mod sim;
