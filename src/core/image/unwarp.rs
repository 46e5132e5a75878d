//! Omnidirectional image -> panorama.
//!
//! Column `c` of a `W`-column panorama looks at robot-relative azimuth `2 pi c / W` (counterclockwise
//! from the robot's forward direction), so rotating the robot by `d` radians shifts the panorama by
//! `-d W / 2 pi` columns. Row 0 is the outer radius of the mirror ring (highest elevation), the last
//! row the inner radius (the floor next to the robot).

use image::{GrayImage, RgbImage};
use serde::{Deserialize, Serialize};

use crate::cold::{Calibration, CameraModel};

use super::ImageError;

/// Panorama size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PanoramaSize {
    pub rows: usize,
    pub columns: usize,
}

impl Default for PanoramaSize {
    /// 128 x 512, the size the method was published with for 640 x 480 COLD images.
    fn default() -> Self {
        Self {
            rows: 128,
            columns: 512,
        }
    }
}

/// A grey panorama, values in [0, 1], row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Panorama {
    pub rows: usize,
    pub columns: usize,
    /// Grey (luma) in [0, 1], row-major: what HOG, gist and the compass read.
    pub data: Vec<f32>,
    /// Colour, planar R, G, B in [0, 1] (3 x rows x columns), kept only for descriptors trained
    /// on colour photographs (a CNN); `None` elsewhere.
    pub color: Option<Vec<f32>>,
}

impl Panorama {
    pub fn new(rows: usize, columns: usize) -> Self {
        Self {
            rows,
            columns,
            data: vec![0.0; rows * columns],
            color: None,
        }
    }
    /// A grey panorama from its pixels.
    pub fn grey(rows: usize, columns: usize, data: Vec<f32>) -> Self {
        Self {
            rows,
            columns,
            data,
            color: None,
        }
    }
    /// A photograph as is, grey and colour (for checking a network on the images it was trained on).
    pub fn from_rgb_image(image: &RgbImage) -> Self {
        let (columns, rows) = (image.width() as usize, image.height() as usize);
        let mut color = vec![0.0f32; 3 * rows * columns];
        let plane = rows * columns;
        for (i, p) in image.pixels().enumerate() {
            for c in 0..3 {
                color[c * plane + i] = f32::from(p[c]) / 255.0;
            }
        }
        Self {
            rows,
            columns,
            data: image
                .pixels()
                .map(|p| luma(p.0.map(|v| f32::from(v) / 255.0)))
                .collect(),
            color: Some(color),
        }
    }
    #[inline]
    pub fn at(&self, row: usize, column: usize) -> f32 {
        self.data[row * self.columns + column]
    }
    /// Channel `c` (0..3) of the colour at a pixel, or the grey value when no colour is kept.
    #[inline]
    pub fn channel_at(&self, c: usize, row: usize, column: usize) -> f32 {
        let i = row * self.columns + column;
        match &self.color {
            Some(color) => color[c * self.rows * self.columns + i],
            None => self.data[i],
        }
    }
    /// The colour planes as grey panoramas (for applying one pixel operation to each).
    pub fn color_planes(&self) -> Option<[Panorama; 3]> {
        let color = self.color.as_ref()?;
        let n = self.rows * self.columns;
        let plane =
            |c: usize| Panorama::grey(self.rows, self.columns, color[c * n..(c + 1) * n].to_vec());
        Some([plane(0), plane(1), plane(2)])
    }
    /// Puts colour planes (from [`Panorama::color_planes`]) back.
    pub fn set_color_planes(&mut self, planes: &[Panorama; 3]) {
        self.color = Some(planes.iter().flat_map(|p| p.data.iter().copied()).collect());
    }
    pub fn shifted(&self, columns: isize) -> Self {
        let w = self.columns as isize;
        let mut out = Self::new(self.rows, self.columns);
        for r in 0..self.rows {
            for c in 0..self.columns {
                let src = (c as isize - columns).rem_euclid(w) as usize;
                out.data[r * self.columns + c] = self.at(r, src);
            }
        }
        if let Some(planes) = self.color_planes() {
            out.set_color_planes(&planes.map(|p| p.shifted(columns)));
        }
        out
    }
}

/// The image position (x, y) that a panorama cell centre looks at.
pub fn panorama_to_image(
    calib: &Calibration,
    size: PanoramaSize,
    row: f64,
    column: f64,
) -> (f64, f64) {
    if calib.camera == CameraModel::Equirect {
        // The mirror camera's rows: outer (top) elevation first.
        let elev = calib.elevation_outer_deg
            - (calib.elevation_outer_deg - calib.elevation_inner_deg) * (row + 0.5)
                / size.rows as f64;
        let azimuth = 2.0 * std::f64::consts::PI * column / size.columns as f64;
        return equirect_pixel(calib, azimuth, elev);
    }
    let radius = calib.outer_radius
        - (calib.outer_radius - calib.inner_radius) * (row + 0.5) / size.rows as f64;
    let azimuth = 2.0 * std::f64::consts::PI * column / size.columns as f64;
    let angle = calib.first_column_angle - azimuth;
    (
        calib.center_x + radius * angle.cos(),
        calib.center_y + radius * angle.sin(),
    )
}

/// Robot-relative azimuth (rad, counterclockwise) and elevation (degrees) seen at image pixel (x, y),
/// or None outside the mirror ring.
pub fn image_to_direction(calib: &Calibration, x: f64, y: f64) -> Option<(f64, f64)> {
    if calib.camera == CameraModel::Equirect {
        let (w, h) = (f64::from(calib.width), f64::from(calib.height));
        let tau = 2.0 * std::f64::consts::PI;
        let azimuth = ((0.5 - x / w) * tau + calib.first_column_angle).rem_euclid(tau);
        return Some((azimuth, 90.0 - 180.0 * y / h));
    }
    let (dx, dy) = (x - calib.center_x, y - calib.center_y);
    let radius = dx.hypot(dy);
    if radius < calib.inner_radius || radius > calib.outer_radius {
        return None;
    }
    let azimuth = (calib.first_column_angle - dy.atan2(dx)).rem_euclid(2.0 * std::f64::consts::PI);
    let t = (radius - calib.inner_radius) / (calib.outer_radius - calib.inner_radius);
    Some((
        azimuth,
        calib.elevation_inner_deg + t * (calib.elevation_outer_deg - calib.elevation_inner_deg),
    ))
}

/// Where an equirectangular frame shows azimuth (rad, counterclockwise from the robot's forward)
/// and elevation (degrees): azimuth grows to the left of the forward column.
fn equirect_pixel(calib: &Calibration, azimuth: f64, elevation_deg: f64) -> (f64, f64) {
    let (w, h) = (f64::from(calib.width), f64::from(calib.height));
    let tau = 2.0 * std::f64::consts::PI;
    let x = (w * (0.5 - (azimuth - calib.first_column_angle) / tau)).rem_euclid(w);
    (x, (90.0 - elevation_deg) / 180.0 * h)
}

/// A precomputed unwarp: for each panorama cell, where it reads the image and its bilinear
/// weights.
///
/// Most cells read a 2 x 2 block of pixels, so they keep only the block's first pixel and the
/// two fixed-point fractions the four weights are made from (8 bytes a cell, where four indices
/// and four weights took 32: the table is read once per image). The
/// few cells at the image's edge (their block clamped, or an equirectangular frame's columns
/// wrapping) and those that look outside it keep their four taps apart, in `edge_cells`.
#[derive(Debug, Clone)]
pub struct Unwarper {
    size: PanoramaSize,
    width: u32,
    height: u32,
    /// Per cell, the block's top-left pixel (row-major index); 0 for an edge cell.
    block: Vec<u32>,
    /// Per cell, the sample's offset (x, y) inside its block, in [0, 1) as fixed point
    /// (units of 1 / [`FRACTION_ONE`] pixel).
    fraction: Vec<[u16; 2]>,
    /// Cells whose four taps are not one 2 x 2 block: (cell, taps, weights).
    edge_cells: Vec<(u32, [u32; 4], [f32; 4])>,
    /// Panorama cells that look outside the image (a mirror cut by the frame): their taps weigh
    /// nothing, so they are 0 in every panorama of the camera alike.
    outside: Vec<bool>,
}

/// A pixel in the fixed-point fractions of the table: a sample's position is kept to 1/2048
/// of a pixel (a shift of at most 0.0003 pixel, and in grey 0.06 of a level of 255 at the
/// steepest edge), and a grey sample, 255 x 2048 x 2048 at most, is an integer below 2^31.
const FRACTION_BITS: u32 = 11;
const FRACTION_ONE: u32 = 1 << FRACTION_BITS;

/// The fixed-point fraction of an offset in [0, 1].
fn fixed(offset: f64) -> u16 {
    (offset * f64::from(FRACTION_ONE))
        .round()
        .min(f64::from(FRACTION_ONE)) as u16
}

/// A grey sample of a 2 x 2 block (top-left, top-right, bottom-left, bottom-right) at a
/// fixed-point offset, in [0, 1]: integer arithmetic, one conversion to float.
#[inline(always)]
fn grey_sample(block: [u8; 4], [ax, ay]: [u16; 2]) -> f32 {
    let (ax, ay) = (u32::from(ax), u32::from(ay));
    let [a, b, c, d] = block.map(u32::from);
    let top = a * (FRACTION_ONE - ax) + b * ax;
    let bottom = c * (FRACTION_ONE - ax) + d * ax;
    let sum = top * (FRACTION_ONE - ay) + bottom * ay;
    sum as f32 * (1.0 / (255.0 * (FRACTION_ONE * FRACTION_ONE) as f32))
}

/// The four bilinear weights of a sample at a fixed-point offset inside its 2 x 2 block:
/// top-left, top-right, bottom-left, bottom-right.
#[inline(always)]
fn bilinear(at: [u16; 2]) -> [f32; 4] {
    let [ax, ay] = at.map(|a| f32::from(a) / FRACTION_ONE as f32);
    [
        (1.0 - ax) * (1.0 - ay),
        ax * (1.0 - ay),
        (1.0 - ax) * ay,
        ax * ay,
    ]
}

impl Unwarper {
    /// Fails if the calibration does not fit its own image or the panorama is empty.
    pub fn new(calib: &Calibration, size: PanoramaSize) -> Result<Self, ImageError> {
        calib.validate().map_err(|e| ImageError::Geometry(e.0))?;
        if size.rows < 4 || size.columns < 8 || size.rows > 4096 || size.columns > 16384 {
            return Err(ImageError::Geometry(format!(
                "panorama size {}x{} must be 4..4096 rows and 8..16384 columns",
                size.rows, size.columns
            )));
        }
        // An edge cell reads through block 0 (then overwritten): a 2 x 2 block must fit.
        if calib.width < 2 || calib.height < 2 {
            return Err(ImageError::Geometry(format!(
                "a {}x{} image is too small to unwarp",
                calib.width, calib.height
            )));
        }
        let (w, h) = (calib.width as i64, calib.height as i64);
        let cells = size.rows * size.columns;
        let mut block = Vec::with_capacity(cells);
        let mut fraction = Vec::with_capacity(cells);
        let mut edge_cells = Vec::new();
        let mut outside = Vec::with_capacity(cells);
        for r in 0..size.rows {
            for c in 0..size.columns {
                let (x, y) = panorama_to_image(calib, size, r as f64, c as f64);
                let off = calib.camera == CameraModel::Omni
                    && !((0.0..=w as f64).contains(&x) && (0.0..=h as f64).contains(&y));
                outside.push(off);
                // Pixel centres are at integer + 0.5.
                let (fx, fy) = (x - 0.5, y - 0.5);
                let (x0, y0) = (fx.floor(), fy.floor());
                let at = [fixed(fx - x0), fixed(fy - y0)];
                let clamp = |v: i64, hi: i64| v.clamp(0, hi - 1) as u32;
                // An equirectangular frame's columns wrap around; the mirror's edge does not.
                let wrap = calib.camera == CameraModel::Equirect;
                let column = |v: i64| {
                    if wrap {
                        v.rem_euclid(w) as u32
                    } else {
                        clamp(v, w)
                    }
                };
                let (x0, y0) = (x0 as i64, y0 as i64);
                let idx = |xx: i64, yy: i64| clamp(yy, h) * calib.width + column(xx);
                let taps = [
                    idx(x0, y0),
                    idx(x0 + 1, y0),
                    idx(x0, y0 + 1),
                    idx(x0 + 1, y0 + 1),
                ];
                let first = taps[0];
                if !off
                    && taps
                        == [
                            first,
                            first + 1,
                            first + calib.width,
                            first + calib.width + 1,
                        ]
                {
                    block.push(first);
                    fraction.push(at);
                } else {
                    let cell = (r * size.columns + c) as u32;
                    edge_cells.push((cell, taps, if off { [0.0; 4] } else { bilinear(at) }));
                    block.push(0);
                    fraction.push([0; 2]);
                }
            }
        }
        Ok(Self {
            size,
            width: calib.width,
            height: calib.height,
            block,
            fraction,
            edge_cells,
            outside,
        })
    }

    pub fn size(&self) -> PanoramaSize {
        self.size
    }

    /// Per panorama cell (row-major), whether it looks outside the image: the rows and columns
    /// of a mirror cut by the frame that have no pixels (0 in the panorama).
    pub fn outside(&self) -> &[bool] {
        &self.outside
    }

    /// How many panorama cells look outside the image.
    pub fn cells_outside(&self) -> usize {
        self.outside.iter().filter(|o| **o).count()
    }

    /// Unwarps a decoded colour image to grey (Rec. 601 luma), checking its size against the
    /// calibration.
    pub fn unwarp(&self, image: &RgbImage) -> Result<Panorama, ImageError> {
        self.unwarp_keeping(image, false)
    }

    /// Unwarps to grey and keeps the colour planes too (for a CNN trained on colour).
    pub fn unwarp_with_color(&self, image: &RgbImage) -> Result<Panorama, ImageError> {
        self.unwarp_keeping(image, true)
    }

    /// Unwarps a decoded grey image ([`super::decode_grey`]): the same table, one channel, so a
    /// third of the reads of a colour unwarp and no luma to compute; a block's cells are
    /// sampled in integers (`grey_sample`), the edge cells with their float weights.
    pub fn unwarp_grey(&self, image: &GrayImage) -> Result<Panorama, ImageError> {
        self.check_size(image.width(), image.height())?;
        let raw = image.as_raw();
        let w = self.width as usize;
        let sample = |taps: [usize; 4], weights: [f32; 4]| {
            let at = |t: usize| f32::from(raw[taps[t]]);
            (weights[0] * at(0) + weights[1] * at(1) + weights[2] * at(2) + weights[3] * at(3))
                / 255.0
        };
        let mut data: Vec<f32> = self
            .block
            .iter()
            .zip(&self.fraction)
            .map(|(&first, &at)| {
                // One bounds check for the block's two rows, not four.
                let rows = &raw[first as usize..][..w + 2];
                grey_sample([rows[0], rows[1], rows[w], rows[w + 1]], at)
            })
            .collect();
        for &(cell, taps, weights) in &self.edge_cells {
            data[cell as usize] = sample(taps.map(|t| t as usize), weights);
        }
        Ok(Panorama::grey(self.size.rows, self.size.columns, data))
    }

    fn check_size(&self, width: u32, height: u32) -> Result<(), ImageError> {
        if width != self.width || height != self.height {
            return Err(ImageError::Size {
                width,
                height,
                expected_width: self.width,
                expected_height: self.height,
            });
        }
        Ok(())
    }

    fn unwarp_keeping(&self, image: &RgbImage, keep_color: bool) -> Result<Panorama, ImageError> {
        self.check_size(image.width(), image.height())?;
        // One pass over the cells, sampling the three channels where the panorama looks; the
        // grey is the luma of the sampled colour (sampling is linear: the sampled luma up to
        // rounding, without converting the whole image first).
        let raw = image.as_raw();
        let w = self.width as usize;
        let n = self.block.len();
        let mut color = if keep_color {
            vec![0.0f32; 3 * n]
        } else {
            Vec::new()
        };
        let mut data = vec![0.0f32; n];
        let mut put = |k: usize, taps: [usize; 4], weights: [f32; 4]| {
            let mut rgb = [0.0f32; 3];
            for (c, v) in rgb.iter_mut().enumerate() {
                let at = |t: usize| f32::from(raw[3 * taps[t] + c]);
                *v = (weights[0] * at(0)
                    + weights[1] * at(1)
                    + weights[2] * at(2)
                    + weights[3] * at(3))
                    / 255.0;
            }
            if keep_color {
                for (c, v) in rgb.iter().enumerate() {
                    color[c * n + k] = *v;
                }
            }
            data[k] = luma(rgb);
        };
        for (k, (&first, &at)) in self.block.iter().zip(&self.fraction).enumerate() {
            let first = first as usize;
            put(
                k,
                [first, first + 1, first + w, first + w + 1],
                bilinear(at),
            );
        }
        for &(cell, taps, weights) in &self.edge_cells {
            put(cell as usize, taps.map(|t| t as usize), weights);
        }
        Ok(Panorama {
            rows: self.size.rows,
            columns: self.size.columns,
            data,
            color: keep_color.then_some(color),
        })
    }
}

/// Rec. 601 luma of an RGB value.
pub fn luma(rgb: [f32; 3]) -> f32 {
    0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panorama_and_image_directions_agree() {
        let calib = Calibration::centred(640, 480);
        let size = PanoramaSize {
            rows: 64,
            columns: 256,
        };
        for (r, c) in [(0.0, 0.0), (10.0, 64.0), (63.0, 200.0)] {
            let (x, y) = panorama_to_image(&calib, size, r, c);
            let (az, _) = image_to_direction(&calib, x, y).unwrap();
            let expect = 2.0 * std::f64::consts::PI * c / 256.0;
            let diff = (az - expect).rem_euclid(2.0 * std::f64::consts::PI);
            assert!(
                !(1e-9..=2.0 * std::f64::consts::PI - 1e-9).contains(&diff),
                "{az} vs {expect}"
            );
        }
    }

    #[test]
    fn colour_unwarp_keeps_the_grey_and_the_channels() {
        let calib = Calibration::centred(64, 48);
        let size = PanoramaSize {
            rows: 8,
            columns: 32,
        };
        let u = Unwarper::new(&calib, size).unwrap();
        let img = RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([(x * 4) as u8, (y * 5) as u8, ((x * y) % 256) as u8])
        });
        let grey = u.unwarp(&img).unwrap();
        let colour = u.unwarp_with_color(&img).unwrap();
        assert!(grey.color.is_none());
        for (a, b) in grey.data.iter().zip(&colour.data) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        // Channel by channel: each plane is the unwarp of that channel alone.
        for c in 0..3 {
            let only = RgbImage::from_fn(64, 48, |x, y| {
                let v = img.get_pixel(x, y)[c];
                image::Rgb([v, v, v])
            });
            let plane = u.unwarp(&only).unwrap();
            for r in 0..size.rows {
                for col in 0..size.columns {
                    let (a, b) = (plane.at(r, col), colour.channel_at(c, r, col));
                    assert!((a - b).abs() < 1e-5, "channel {c} at {r},{col}: {a} vs {b}");
                }
            }
            assert!(colour.channel_at(c, 3, 5) != colour.channel_at((c + 1) % 3, 3, 5));
        }
        // A turn shifts the colour with the grey.
        let turned = colour.shifted(3);
        assert_eq!(turned.channel_at(1, 2, 7), colour.channel_at(1, 2, 4));
    }

    #[test]
    fn refuses_image_of_another_size() {
        let u = Unwarper::new(
            &Calibration::centred(64, 48),
            PanoramaSize {
                rows: 8,
                columns: 32,
            },
        )
        .unwrap();
        assert!(matches!(
            u.unwarp(&RgbImage::new(65, 48)),
            Err(ImageError::Size {
                width: 65,
                height: 48,
                ..
            })
        ));
    }

    #[test]
    fn a_rim_cut_by_the_frame_leaves_cells_outside_and_they_are_zero() {
        // The VMR set's geometry: the rim past the top and bottom of a 1024 x 768 frame.
        let calib = Calibration {
            center_x: 517.4,
            center_y: 384.6,
            inner_radius: 79.8,
            outer_radius: 452.5,
            ..Calibration::centred(1024, 768)
        };
        let size = PanoramaSize {
            rows: 32,
            columns: 128,
        };
        let u = Unwarper::new(&calib, size).unwrap();
        let outside = u.cells_outside();
        // Only outer rows, around the top and bottom of the frame, see past it.
        assert!(
            outside > 0 && outside < size.rows * size.columns / 4,
            "{outside}"
        );
        assert!(u.outside()[(size.rows - 1) * size.columns..]
            .iter()
            .all(|o| !o));
        let white = RgbImage::from_pixel(1024, 768, image::Rgb([255, 255, 255]));
        let pano = u.unwarp(&white).unwrap();
        for (v, off) in pano.data.iter().zip(u.outside()) {
            assert_eq!(*v == 0.0, *off);
        }
        assert_eq!(
            Unwarper::new(&Calibration::centred(1024, 768), size)
                .unwrap()
                .cells_outside(),
            0
        );
    }
}
