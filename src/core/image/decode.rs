//! JPEG checks and decoding.

use image::{GrayImage, RgbImage};
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;

use super::ImageError;

/// What the JPEG headers say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JpegInfo {
    pub width: u32,
    pub height: u32,
    pub components: u8,
    pub precision: u8,
}

/// Walks the JPEG marker structure: SOI, segments, a frame header, scans, and EOI at the end.
///
/// Written by hand because no crate checks structure without decoding: a full decode costs ~3 ms per
/// 640x480 image, ten times the file read, and ingest should run near disk speed. Truncated files
/// (no EOI) and broken headers are caught here; `ingest --decode-check` decodes fully as well.
pub fn check_jpeg(bytes: &[u8]) -> Result<JpegInfo, ImageError> {
    jpeg_structure(bytes).map_err(ImageError::Jpeg)
}

fn jpeg_structure(bytes: &[u8]) -> Result<JpegInfo, String> {
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return Err("not a JPEG (no start-of-image marker)".into());
    }
    let mut i = 2;
    let mut info: Option<JpegInfo> = None;
    let mut scans = 0;
    while i < bytes.len() {
        if bytes[i] != 0xFF {
            return Err(format!(
                "expected a marker at byte {i}, found {:#04x}",
                bytes[i]
            ));
        }
        // Fill bytes (0xFF 0xFF ...) may precede a marker.
        while i < bytes.len() && bytes[i] == 0xFF {
            i += 1;
        }
        let Some(&marker) = bytes.get(i) else { break };
        i += 1;
        match marker {
            0xD9 => {
                let info = info.ok_or("no frame header (SOF) before end of image")?;
                if scans == 0 {
                    return Err("no image data (SOS) before end of image".into());
                }
                return Ok(info);
            }
            0xD0..=0xD7 | 0x01 => continue,
            _ => {}
        }
        let len = match bytes.get(i..i + 2) {
            Some(b) => usize::from(u16::from_be_bytes([b[0], b[1]])),
            None => return Err("truncated inside a segment header".into()),
        };
        if len < 2 || i + len > bytes.len() {
            return Err(format!(
                "segment {marker:#04x} at byte {i} runs past the end of the file (truncated)"
            ));
        }
        let seg = &bytes[i + 2..i + len];
        if matches!(marker, 0xC0..=0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF) {
            if seg.len() < 6 {
                return Err("frame header too short".into());
            }
            let (precision, height, width, components) = (
                seg[0],
                u16::from_be_bytes([seg[1], seg[2]]),
                u16::from_be_bytes([seg[3], seg[4]]),
                seg[5],
            );
            if width == 0 || height == 0 {
                return Err(format!("frame header says {width}x{height}"));
            }
            info = Some(JpegInfo {
                width: width.into(),
                height: height.into(),
                components,
                precision,
            });
        }
        i += len;
        if marker == 0xDA {
            scans += 1;
            // Entropy-coded data runs to the next marker that is not a stuffed 0xFF00 or a restart.
            loop {
                // memchr finds the next 0xFF at memory speed; entropy data is most of the file.
                match memchr::memchr(0xFF, &bytes[i..]) {
                    None => {
                        return Err(
                            "image data ends without an end-of-image marker (truncated)".into()
                        )
                    }
                    Some(k) => i += k,
                }
                match bytes.get(i + 1) {
                    None => {
                        return Err(
                            "image data ends without an end-of-image marker (truncated)".into()
                        )
                    }
                    Some(0x00) | Some(0xD0..=0xD7) => i += 2,
                    Some(0xFF) => i += 1,
                    Some(_) => break,
                }
            }
        }
    }
    Err("no end-of-image marker (truncated)".into())
}

/// Decodes a colour or grey JPEG to RGB (a grey image's one channel three times: HOG, gist and
/// the compass read the luma, which is then the grey itself, and a CNN trained on colour sees grey
/// as it would a grey photograph); 12-bit, CMYK or otherwise unusual images are refused with the
/// reason.
pub fn decode_rgb(bytes: &[u8]) -> Result<RgbImage, ImageError> {
    check_readable(bytes)?;
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
        .map_err(|e| ImageError::Unsupported(format!("JPEG decode failed: {e}")))?;
    match img {
        image::DynamicImage::ImageRgb8(rgb) => Ok(rgb),
        image::DynamicImage::ImageLuma8(grey) => {
            Ok(image::DynamicImage::ImageLuma8(grey).to_rgb8())
        }
        other => Err(ImageError::Unsupported(format!(
            "decoded as {:?}, expected 8-bit RGB or grey",
            other.color()
        ))),
    }
}

/// Decodes a JPEG to its grey alone: the luma plane (Y) of a colour JPEG, or a grey JPEG's one
/// channel. JFIF's Y is Rec. 601 luma, the grey HOG, gist and the compass read, so this is what
/// [`decode_rgb`] followed by the luma gives, to within its rounding (on the real Kaidan images
/// a fifth of a level on average, a few levels where a saturated colour clips in RGB), at less
/// cost: the chroma planes are entropy-decoded but neither transformed, upsampled nor converted
/// (measured in `bench --speed-only`). A three-component JPEG stored as RGB (no YCbCr) is decoded
/// in colour and its luma taken.
pub fn decode_grey(bytes: &[u8]) -> Result<GrayImage, ImageError> {
    let header = check_readable(bytes)?;
    let failed = |e: zune_jpeg::errors::DecodeErrors| {
        ImageError::Unsupported(format!("JPEG decode failed: {e}"))
    };
    // The options `image` decodes colour with, so that the grey and the colour decode accept
    // and refuse the same files.
    let options = DecoderOptions::default()
        .set_strict_mode(false)
        .set_max_width(usize::MAX)
        .set_max_height(usize::MAX)
        .jpeg_set_out_colorspace(ColorSpace::Luma);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(
        zune_core::bytestream::ZCursor::new(bytes),
        options,
    );
    decoder.decode_headers().map_err(failed)?;
    if !matches!(
        decoder.input_colorspace(),
        Some(ColorSpace::YCbCr | ColorSpace::Luma)
    ) {
        let rgb = decode_rgb(bytes)?;
        return Ok(GrayImage::from_fn(rgb.width(), rgb.height(), |x, y| {
            let p = rgb.get_pixel(x, y).0.map(f32::from);
            image::Luma([super::unwarp::luma(p).round().clamp(0.0, 255.0) as u8])
        }));
    }
    let pixels = decoder.decode().map_err(failed)?;
    GrayImage::from_raw(header.width, header.height, pixels).ok_or_else(|| {
        ImageError::Unsupported(format!(
            "JPEG decode gave fewer pixels than its {}x{} frame header",
            header.width, header.height
        ))
    })
}

/// The largest decoded colour frame, bytes: `image`'s own allocation limit, kept for both
/// decodes so that they refuse the same files (178 Mpx; an 11K 360 frame is 61 Mpx).
const LARGEST_FRAME_BYTES: u64 = 512 << 20;

/// The header checks both decodes make: a whole JPEG, 8-bit, grey or three components, and a
/// frame small enough to decode. The size is checked before a decoder allocates: a header can
/// claim 64,001 x 16,448 pixels in a file of 853 bytes (found by the `jpeg` fuzz target).
fn check_readable(bytes: &[u8]) -> Result<JpegInfo, ImageError> {
    let header = check_jpeg(bytes)?;
    let colour_bytes = u64::from(header.width) * u64::from(header.height) * 3;
    if colour_bytes > LARGEST_FRAME_BYTES {
        return Err(ImageError::Unsupported(format!(
            "the frame header says {}x{} pixels: larger than omniloc decodes ({} MiB of colour at most)",
            header.width,
            header.height,
            LARGEST_FRAME_BYTES >> 20
        )));
    }
    if header.precision != 8 {
        return Err(ImageError::Unsupported(format!(
            "{}-bit JPEG; omniloc reads 8-bit grey or colour images",
            header.precision
        )));
    }
    if header.components != 3 && header.components != 1 {
        return Err(ImageError::Unsupported(format!(
            "{} colour components (not RGB or grey); omniloc reads grey (1) or colour (3) images",
            header.components
        )));
    }
    Ok(header)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jpeg(w: u32, h: u32) -> Vec<u8> {
        let img = RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 7) as u8, (y * 5) as u8, 90]));
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80)
            .encode_image(&img)
            .unwrap();
        out
    }

    #[test]
    fn accepts_a_real_jpeg_and_reads_its_size() {
        let info = check_jpeg(&jpeg(40, 30)).unwrap();
        assert_eq!(
            (info.width, info.height, info.components, info.precision),
            (40, 30, 3, 8)
        );
    }

    #[test]
    fn finds_truncation_anywhere() {
        let full = jpeg(64, 48);
        for cut in [3, 20, full.len() / 2, full.len() - 2, full.len() - 1] {
            assert!(check_jpeg(&full[..cut]).is_err(), "cut at {cut} accepted");
        }
    }

    #[test]
    fn decodes_grey_images_as_their_grey_three_times() {
        let img = image::GrayImage::from_fn(16, 16, |x, _| image::Luma([x as u8 * 10]));
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new(&mut out)
            .encode_image(&img)
            .unwrap();
        assert_eq!(check_jpeg(&out).unwrap().components, 1);
        let rgb = decode_rgb(&out).unwrap();
        assert_eq!((rgb.width(), rgb.height()), (16, 16));
        for p in rgb.pixels() {
            assert!(p[0] == p[1] && p[1] == p[2]);
        }
        // The grey survives the JPEG round trip to within its quantisation.
        assert!((i32::from(rgb.get_pixel(12, 3)[0]) - 120).abs() <= 6);
    }
}
