//! omniloc's rerun output: recordings of logs, maps and localization runs for the rerun viewer
//! ([`viz`]). The only crate of omniloc's that links rerun.

pub(crate) use omniloc_core::{cold, fsio, image, log};
pub(crate) use omniloc_method::{descriptor, localize, map, track};

pub mod viz;
