//! HOG as the method uses it: the panorama cut into `cells` horizontal bands spanning all 360
//! degrees, one magnitude-weighted histogram of gradient orientation (`bins` bins) per band. Bands
//! span the whole azimuth, so the descriptor does not change when the robot turns.

use serde::{Deserialize, Serialize};

use super::{check_size, l2_normalise, Descriptor, DescriptorError};
use crate::image::filter::{box_mean, local_contrast};
use crate::image::{Panorama, PanoramaSize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HogParams {
    /// k1: horizontal cells (bands of rows).
    pub cells: usize,
    /// b: orientation bins over [0, 180) degrees (unsigned gradients: light/dark flips between
    /// day and night do not move a bin).
    pub bins: usize,
    /// Scale each cell's histogram to unit length before the whole vector: a band's shape of
    /// gradients then counts, not how bright it is lit (day vs night lamps).
    #[serde(default)]
    pub normalise_cells: bool,
    /// Local contrast normalisation of the panorama first (radius in pixels; 0 = off).
    #[serde(default)]
    pub prefilter_radius: usize,
    /// Box smoothing radius (pixels) before the gradients: the scale at which edges are measured.
    /// At night, sensor noise swamps one-pixel gradients; radius 2 takes night room hits from
    /// about 60 % to about 90 % (see the README).
    #[serde(default)]
    pub smoothing: usize,
}

impl Default for HogParams {
    fn default() -> Self {
        Self {
            cells: 32,
            bins: 8,
            normalise_cells: false,
            prefilter_radius: 6,
            smoothing: 2,
        }
    }
}

impl HogParams {
    pub fn check(self, panorama: PanoramaSize) -> Result<Hog, DescriptorError> {
        if self.cells == 0 || self.cells > panorama.rows {
            return Err(DescriptorError::Params(format!(
                "HOG cells k1={} must be 1..={} (panorama rows)",
                self.cells, panorama.rows
            )));
        }
        if !(2..=180).contains(&self.bins) {
            return Err(DescriptorError::Params(format!(
                "HOG bins b={} must be 2..=180",
                self.bins
            )));
        }
        Ok(Hog {
            params: self,
            panorama,
        })
    }
}

#[derive(Debug, Clone)]
pub struct Hog {
    params: HogParams,
    panorama: PanoramaSize,
}

impl Descriptor for Hog {
    fn len(&self) -> usize {
        self.params.cells * self.params.bins
    }

    fn describe(&self, p: &Panorama) -> Result<Vec<f32>, DescriptorError> {
        check_size(self.panorama, p)?;
        let mut filtered = None;
        if self.params.prefilter_radius > 0 {
            filtered = Some(local_contrast(p, self.params.prefilter_radius));
        }
        if self.params.smoothing > 0 {
            filtered = Some(box_mean(
                filtered.as_ref().unwrap_or(p),
                self.params.smoothing,
            ));
        }
        let p = filtered.as_ref().unwrap_or(p);
        let (rows, cols) = (p.rows, p.columns);
        let (cells, bins) = (self.params.cells, self.params.bins);
        let mut out = vec![0.0f32; cells * bins];
        let bin_width = std::f32::consts::PI / bins as f32;
        for r in 0..rows {
            let cell = r * cells / rows;
            let hist = &mut out[cell * bins..(cell + 1) * bins];
            let up = r.saturating_sub(1);
            let down = (r + 1).min(rows - 1);
            let row = &p.data[r * cols..(r + 1) * cols];
            for c in 0..cols {
                // Central differences; columns wrap around (the panorama is a full circle).
                let gx = row[(c + 1) % cols] - row[(c + cols - 1) % cols];
                let gy = p.data[down * cols + c] - p.data[up * cols + c];
                let mag = gx.hypot(gy);
                if mag <= 0.0 {
                    continue;
                }
                let angle = unsigned_orientation(gx, gy);
                // Linear interpolation between the two nearest bin centres.
                let pos = angle / bin_width - 0.5;
                let lo = pos.floor();
                let frac = pos - lo;
                let lo = (lo as isize).rem_euclid(bins as isize) as usize;
                hist[lo] += mag * (1.0 - frac);
                hist[(lo + 1) % bins] += mag * frac;
            }
        }
        if self.params.normalise_cells {
            out.chunks_mut(bins).for_each(l2_normalise);
        }
        l2_normalise(&mut out);
        Ok(out)
    }
}

/// Gradient orientation folded into [0, pi), by a rational approximation of atan (max error about
/// 0.005 rad, far below a bin): libm's atan2 was most of HOG's time.
#[inline]
fn unsigned_orientation(gx: f32, gy: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (gx.abs(), gy.abs());
    let (t, swapped) = if ax >= ay {
        (ay / ax.max(f32::MIN_POSITIVE), false)
    } else {
        (ax / ay, true)
    };
    // atan(t) for t in [0, 1].
    let a = t * (std::f32::consts::FRAC_PI_4 + 0.273 * (1.0 - t));
    let a = if swapped { FRAC_PI_2 - a } else { a };
    // Same sign of gx and gy: first/third quadrant (angle a); else second/fourth (pi - a).
    let folded = if (gx >= 0.0) == (gy >= 0.0) {
        a
    } else {
        PI - a
    };
    if folded >= PI {
        0.0
    } else {
        folded
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn orientation_matches_atan2() {
        for k in 0..3600 {
            let t = k as f32 * std::f32::consts::TAU / 3600.0;
            let (gx, gy) = (t.cos() * 3.0, t.sin() * 3.0);
            let exact = gy.atan2(gx).rem_euclid(std::f32::consts::PI);
            let d = (super::unsigned_orientation(gx, gy) - exact).abs();
            assert!(d < 0.006 || (std::f32::consts::PI - d) < 0.006, "{t}: {d}");
        }
    }

    use super::*;

    #[test]
    fn vertical_edges_fill_the_horizontal_gradient_bin() {
        let size = PanoramaSize {
            rows: 8,
            columns: 32,
        };
        let mut p = Panorama::new(8, 32);
        for r in 0..8 {
            for c in 16..32 {
                p.data[r * 32 + c] = 1.0;
            }
        }
        let hog = HogParams {
            cells: 2,
            bins: 4,
            normalise_cells: false,
            prefilter_radius: 0,
            smoothing: 0,
        }
        .check(size)
        .unwrap();
        let d = hog.describe(&p).unwrap();
        assert_eq!(d.len(), 8);
        // Bins centre on 22.5, 67.5, ...: a horizontal gradient (0 rad) splits between bins 0 and 3.
        assert!(
            d[0] > 0.4 && d[3] > 0.4 && d[1] < 1e-6 && d[2] < 1e-6,
            "{d:?}"
        );
        assert!((d.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn impossible_parameters_are_refused() {
        let size = PanoramaSize {
            rows: 8,
            columns: 32,
        };
        assert!(HogParams {
            cells: 9,
            bins: 8,
            normalise_cells: true,
            prefilter_radius: 0,
            smoothing: 0,
        }
        .check(size)
        .is_err());
        assert!(HogParams {
            cells: 2,
            bins: 1,
            normalise_cells: true,
            prefilter_radius: 0,
            smoothing: 0,
        }
        .check(size)
        .is_err());
    }
}
