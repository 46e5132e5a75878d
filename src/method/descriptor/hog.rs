//! HOG as the method uses it: the panorama cut into `cells` horizontal bands spanning all 360
//! degrees, one magnitude-weighted histogram of gradient orientation (`bins` bins) per band. Bands
//! span the whole azimuth, so the descriptor does not change when the robot turns.

use serde::{Deserialize, Serialize};

use super::{check_size, l2_normalise, Descriptor, DescriptorError};
use crate::image::filter::{box_mean_into, local_contrast_into, scratch};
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
        let (rows, cols) = (p.rows, p.columns);
        let mut contrast = scratch::take(p.data.len());
        let mut smooth = scratch::take(p.data.len());
        let mut image: &[f32] = &p.data;
        if self.params.prefilter_radius > 0 {
            local_contrast_into(
                image,
                rows,
                cols,
                self.params.prefilter_radius,
                &mut contrast,
            );
            image = &contrast;
        }
        if self.params.smoothing > 0 {
            box_mean_into(image, rows, cols, self.params.smoothing, &mut smooth);
            image = &smooth;
        }
        let (cells, bins) = (self.params.cells, self.params.bins);
        let mut out = vec![0.0f32; cells * bins];
        let bin_width = std::f32::consts::PI / bins as f32;
        // One row at a time: gradients, then each pixel's two bins and weights, then the votes.
        // The first two passes have no branches and no index arithmetic (the row's wrap-around
        // is two edge cases), so they vectorise; only the votes are serial.
        let mut gx = vec![0.0f32; cols];
        let mut gy = vec![0.0f32; cols];
        let mut bin = vec![0u32; cols];
        let mut weight = vec![[0.0f32; 2]; cols];
        let mut lanes = vec![0.0f32; LANES * bins];
        for r in 0..rows {
            let up = &image[r.saturating_sub(1) * cols..][..cols];
            let down = &image[(r + 1).min(rows - 1) * cols..][..cols];
            let row = &image[r * cols..(r + 1) * cols];
            // Central differences; columns wrap around (the panorama is a full circle).
            gx[0] = row[1 % cols] - row[cols - 1];
            for ((g, right), left) in gx[1..cols - 1].iter_mut().zip(&row[2..]).zip(row) {
                *g = right - left;
            }
            gx[cols - 1] = row[0] - row[cols.saturating_sub(2)];
            for ((g, d), u) in gy.iter_mut().zip(down).zip(up) {
                *g = d - u;
            }
            for (((b, w), &gx), &gy) in bin.iter_mut().zip(&mut weight).zip(&gx).zip(&gy) {
                // The length as hypot gives it to within a rounding, without libm's care for
                // overflow (gradients of [0, 1] values, or a few local deviations, are small).
                // A zero gradient votes zero.
                let mag = (gx * gx + gy * gy).sqrt();
                // Linear interpolation between the two nearest bin centres: pos is in
                // [-0.5, bins - 0.5), its floor -1 (the last bin, wrapping) up to bins - 1,
                // taken without floorf (a libm call where SSE4.1 is not assumed).
                let pos = unsigned_orientation(gx, gy) / bin_width - 0.5;
                let lo = (pos as i32) - i32::from(pos < 0.0);
                let frac = pos - lo as f32;
                *b = if lo < 0 { bins as u32 - 1 } else { lo as u32 };
                *w = [mag * (1.0 - frac), mag * frac];
            }
            // Votes go round-robin into LANES histograms, summed into the cell's at the row's
            // end: neighbouring pixels often share a bin, and one histogram made each vote wait
            // for the one before it. The sums then differ from one histogram's by rounding.
            for (column, (&lo, &[w_lo, w_hi])) in bin.iter().zip(&weight).enumerate() {
                let lane = &mut lanes[(column % LANES) * bins..][..bins];
                let lo = lo as usize;
                let hi = if lo + 1 == bins { 0 } else { lo + 1 };
                lane[lo] += w_lo;
                lane[hi] += w_hi;
            }
            let cell = r * cells / rows;
            let hist = &mut out[cell * bins..(cell + 1) * bins];
            for lane in lanes.chunks_exact_mut(bins) {
                for (h, v) in hist.iter_mut().zip(lane.iter_mut()) {
                    *h += *v;
                    *v = 0.0;
                }
            }
        }
        scratch::give(contrast);
        scratch::give(smooth);
        if self.params.normalise_cells {
            out.chunks_mut(bins).for_each(l2_normalise);
        }
        l2_normalise(&mut out);
        Ok(out)
    }
}

/// Gradient orientation folded into [0, pi), by a rational approximation of atan (max error about
/// 0.005 rad, far below a bin): libm's atan2 was most of HOG's time.
/// Histograms a row's votes are spread over (see `describe`).
const LANES: usize = 4;

#[inline(always)]
fn unsigned_orientation(gx: f32, gy: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    // Written as selects, not branches: gradient signs and which component is larger change
    // from pixel to pixel at random, and mispredicted branches were most of HOG's time.
    let (ax, ay) = (gx.abs(), gy.abs());
    let swapped = ax < ay;
    let (num, den) = if swapped {
        (ax, ay)
    } else {
        (ay, ax.max(f32::MIN_POSITIVE))
    };
    let t = num / den;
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
