//! Images: one decode path for the JPEGs in the logs, and the omni -> panorama unwarp.

pub mod augment;
pub mod decode;
pub mod filter;
pub mod ring;
pub mod unwarp;

pub use decode::{check_jpeg, decode_grey, decode_rgb, JpegInfo};
pub use unwarp::{Panorama, PanoramaSize, Unwarper};

/// What is wrong with an image's bytes, with an image against its calibration, or with a
/// calibration; callers add which file, frame or record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The bytes are not one whole JPEG: what is missing or wrong, and where.
    #[error("{0}")]
    Jpeg(String),
    /// A JPEG omniloc does not read (its precision or colour components), or one whose data the
    /// decoder refuses.
    #[error("{0}")]
    Unsupported(String),
    /// An image of another size than its calibration's.
    #[error(
        "image is {width}x{height}, the calibration is for {expected_width}x{expected_height}"
    )]
    Size {
        width: u32,
        height: u32,
        expected_width: u32,
        expected_height: u32,
    },
    /// A calibration (ring outside its image, ...) or panorama size that cannot be used.
    #[error("{0}")]
    Geometry(String),
    /// No mirror ring could be estimated from the images, and why.
    #[error("{0}")]
    Ring(String),
}
