//! omniloc's method: global descriptors ([`descriptor`]) and the visual compass ([`compass`]);
//! the two-layer map ([`zones`], [`rough`], [`fine`] with [`net`], trained by [`train`] into a
//! [`map`]); single-image localization ([`localize`]) and tracking ([`track`]) of a [`query`];
//! reports ([`report`]), the scores ([`metrics`]) and `omniloc eval`'s experiment grid ([`grid`],
//! its plots in [`plot`]). Built on the core's formats; rerun output is a layer above.

pub(crate) use omniloc_core::Frame;
pub(crate) use omniloc_core::{
    batch, cold, fsio, image, log, odometry, params, progress, rng, store,
};

pub mod compass;
pub mod descriptor;
pub mod fine;
pub mod grid;
pub mod localize;
pub mod map;
pub mod metrics;
pub mod net;
pub mod plot;
pub mod query;
pub mod report;
pub mod rough;
pub mod search;
pub mod track;
pub mod train;
pub mod update;
pub mod zones;
pub use map::{build_map, Map, MapParams};
