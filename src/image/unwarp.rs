//! Omnidirectional image -> panorama.
//!
//! Column `c` of a `W`-column panorama looks at robot-relative azimuth `2 pi c / W` (counterclockwise
//! from the robot's forward direction), so rotating the robot by `d` radians shifts the panorama by
//! `-d W / 2 pi` columns. Row 0 is the outer radius of the mirror ring (highest elevation), the last
//! row the inner radius (the floor next to the robot).

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::cold::Calibration;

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
    pub data: Vec<f32>,
}

impl Panorama {
    pub fn new(rows: usize, columns: usize) -> Self {
        Self {
            rows,
            columns,
            data: vec![0.0; rows * columns],
        }
    }
    #[inline]
    pub fn at(&self, row: usize, column: usize) -> f32 {
        self.data[row * self.columns + column]
    }
    /// The same view with the robot turned by `columns` columns (positive: content moves right).
    pub fn shifted(&self, columns: isize) -> Self {
        let w = self.columns as isize;
        let mut out = Self::new(self.rows, self.columns);
        for r in 0..self.rows {
            for c in 0..self.columns {
                let src = (c as isize - columns).rem_euclid(w) as usize;
                out.data[r * self.columns + c] = self.at(r, src);
            }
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

/// A precomputed unwarp: for each panorama cell, four source pixels and bilinear weights.
#[derive(Debug, Clone)]
pub struct Unwarper {
    size: PanoramaSize,
    width: u32,
    height: u32,
    taps: Vec<([u32; 4], [f32; 4])>,
}

impl Unwarper {
    /// Fails if the calibration does not fit its own image or the panorama is empty.
    pub fn new(calib: &Calibration, size: PanoramaSize) -> Result<Self, String> {
        calib.validate()?;
        if size.rows < 4 || size.columns < 8 || size.rows > 4096 || size.columns > 16384 {
            return Err(format!(
                "panorama size {}x{} must be 4..4096 rows and 8..16384 columns",
                size.rows, size.columns
            ));
        }
        let (w, h) = (calib.width as i64, calib.height as i64);
        let mut taps = Vec::with_capacity(size.rows * size.columns);
        for r in 0..size.rows {
            for c in 0..size.columns {
                let (x, y) = panorama_to_image(calib, size, r as f64, c as f64);
                // Pixel centres are at integer + 0.5.
                let (fx, fy) = (x - 0.5, y - 0.5);
                let (x0, y0) = (fx.floor(), fy.floor());
                let (ax, ay) = ((fx - x0) as f32, (fy - y0) as f32);
                let clamp = |v: i64, hi: i64| v.clamp(0, hi - 1) as u32;
                let (x0, y0) = (x0 as i64, y0 as i64);
                let idx = |xx: i64, yy: i64| clamp(yy, h) * calib.width + clamp(xx, w);
                taps.push((
                    [
                        idx(x0, y0),
                        idx(x0 + 1, y0),
                        idx(x0, y0 + 1),
                        idx(x0 + 1, y0 + 1),
                    ],
                    [
                        (1.0 - ax) * (1.0 - ay),
                        ax * (1.0 - ay),
                        (1.0 - ax) * ay,
                        ax * ay,
                    ],
                ));
            }
        }
        Ok(Self {
            size,
            width: calib.width,
            height: calib.height,
            taps,
        })
    }

    pub fn size(&self) -> PanoramaSize {
        self.size
    }

    /// Unwarps a decoded colour image (grey = Rec. 601 luma), checking its size against the calibration.
    pub fn unwarp(&self, image: &RgbImage) -> Result<Panorama, String> {
        if image.width() != self.width || image.height() != self.height {
            return Err(format!(
                "image is {}x{}, the calibration is for {}x{}",
                image.width(),
                image.height(),
                self.width,
                self.height
            ));
        }
        let grey: Vec<f32> = image
            .pixels()
            .map(|p| {
                (0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]))
                    / 255.0
            })
            .collect();
        let data = self
            .taps
            .iter()
            .map(|(i, w)| {
                w[0] * grey[i[0] as usize]
                    + w[1] * grey[i[1] as usize]
                    + w[2] * grey[i[2] as usize]
                    + w[3] * grey[i[3] as usize]
            })
            .collect();
        Ok(Panorama {
            rows: self.size.rows,
            columns: self.size.columns,
            data,
        })
    }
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
                diff < 1e-9 || diff > 2.0 * std::f64::consts::PI - 1e-9,
                "{az} vs {expect}"
            );
        }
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
        assert!(u
            .unwarp(&RgbImage::new(65, 48))
            .unwrap_err()
            .contains("65x48"));
    }
}
