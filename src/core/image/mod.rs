//! Images: one decode path for the JPEGs in the logs, and the omni -> panorama unwarp.

pub mod augment;
pub mod decode;
pub mod filter;
pub mod ring;
pub mod unwarp;

pub use decode::{check_jpeg, decode_rgb, JpegInfo};
pub use unwarp::{Panorama, PanoramaSize, Unwarper};

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{what}: {why}")]
    Bad { what: String, why: String },
}
