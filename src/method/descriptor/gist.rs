//! gist as the method uses it: `scales` (m2) resolutions of the panorama, a bank of `orientations`
//! (m1) Gabor filters applied to each by FFT, and the response magnitude averaged over `blocks` (k2)
//! horizontal blocks spanning all 360 degrees (length m1*m2*k2). Filters are built once per size.

use std::sync::Arc;

use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};

use super::{check_size, l2_normalise, Descriptor, DescriptorError};
use crate::image::filter::local_contrast;
use crate::image::{Panorama, PanoramaSize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GistParams {
    /// m1: Gabor orientations, evenly spaced over 180 degrees (a filter's magnitude response is the
    /// same for theta and theta + 180, so these cover the circle).
    pub orientations: usize,
    /// m2: resolutions, each half the previous one.
    pub scales: usize,
    /// k2: horizontal blocks (bands of rows) the magnitude is averaged over.
    pub blocks: usize,
    /// Centre frequency of the filters, cycles per pixel at every resolution.
    pub frequency: f32,
    /// Local contrast normalisation before filtering (radius in pixels; 0 = off), as gist's
    /// prefilter does: the energy then reflects structure, not illumination.
    #[serde(default)]
    pub prefilter_radius: usize,
}

impl Default for GistParams {
    fn default() -> Self {
        Self {
            orientations: 8,
            scales: 2,
            blocks: 16,
            frequency: 0.18,
            prefilter_radius: 6,
        }
    }
}

impl GistParams {
    pub fn check(self, panorama: PanoramaSize) -> Result<Gist, DescriptorError> {
        let bad = |why: String| Err(DescriptorError::Params(why));
        if !(1..=32).contains(&self.orientations) {
            return bad(format!(
                "gist orientations m1={} must be 1..=32",
                self.orientations
            ));
        }
        if !(1..=6).contains(&self.scales) {
            return bad(format!("gist scales m2={} must be 1..=6", self.scales));
        }
        let smallest = (
            panorama.rows >> (self.scales - 1),
            panorama.columns >> (self.scales - 1),
        );
        if smallest.0 < 4 || smallest.1 < 8 {
            return bad(format!(
                "gist: {} scales shrink the {}x{} panorama below 4x8",
                self.scales, panorama.rows, panorama.columns
            ));
        }
        if self.blocks == 0 || self.blocks > smallest.0 {
            return bad(format!(
                "gist blocks k2={} must be 1..={} (rows at the coarsest scale)",
                self.blocks, smallest.0
            ));
        }
        if !(self.frequency > 0.02 && self.frequency < 0.5) {
            return bad(format!(
                "gist frequency {} must be in (0.02, 0.5) cycles/pixel",
                self.frequency
            ));
        }
        let mut planner = FftPlanner::<f32>::new();
        let levels = (0..self.scales)
            .map(|s| {
                let rows = panorama.rows >> s;
                let columns = panorama.columns >> s;
                // Rows are mirrored to twice their number so the FFT's wrap-around joins like edges.
                let padded = rows * 2;
                let filters = (0..self.orientations)
                    .map(|k| {
                        gabor(
                            padded,
                            columns,
                            std::f32::consts::PI * k as f32 / self.orientations as f32,
                            self.frequency,
                            self.orientations,
                        )
                    })
                    .collect();
                Level {
                    rows,
                    columns,
                    padded,
                    row_fwd: planner.plan_fft_forward(columns),
                    row_inv: planner.plan_fft_inverse(columns),
                    col_fwd: planner.plan_fft_forward(padded),
                    col_inv: planner.plan_fft_inverse(padded),
                    filters,
                }
            })
            .collect();
        Ok(Gist {
            params: self,
            panorama,
            levels,
        })
    }
}

/// A one-sided Gabor filter in the frequency domain: a Gaussian around `f0` along `theta`; its
/// inverse transform is complex and the magnitude is the local energy of that orientation.
fn gabor(rows: usize, columns: usize, theta: f32, f0: f32, orientations: usize) -> Vec<f32> {
    // Angular width shrinks with the number of orientations so neighbouring filters overlap
    // at about half height and no more.
    let sr = 0.55 * f0;
    let sa = 0.6
        * f0
        * (std::f32::consts::PI / (2.0 * orientations as f32))
            .tan()
            .min(1.0);
    let (s, c) = theta.sin_cos();
    let mut g = vec![0.0; rows * columns];
    for y in 0..rows {
        let fy = if y <= rows / 2 {
            y as f32
        } else {
            y as f32 - rows as f32
        } / rows as f32;
        for x in 0..columns {
            let fx = if x <= columns / 2 {
                x as f32
            } else {
                x as f32 - columns as f32
            } / columns as f32;
            let u = fx * c + fy * s;
            let v = -fx * s + fy * c;
            g[x * rows + y] = (-(u - f0).powi(2) / (2.0 * sr * sr) - v * v / (2.0 * sa * sa)).exp();
        }
    }
    g
}

struct Level {
    rows: usize,
    columns: usize,
    padded: usize,
    row_fwd: Arc<dyn Fft<f32>>,
    row_inv: Arc<dyn Fft<f32>>,
    col_fwd: Arc<dyn Fft<f32>>,
    col_inv: Arc<dyn Fft<f32>>,
    filters: Vec<Vec<f32>>,
}

pub struct Gist {
    params: GistParams,
    panorama: PanoramaSize,
    levels: Vec<Level>,
}

impl std::fmt::Debug for Gist {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gist")
            .field("params", &self.params)
            .field("panorama", &self.panorama)
            .finish()
    }
}

fn halve(p: &[f32], rows: usize, columns: usize) -> Vec<f32> {
    let (r2, c2) = (rows / 2, columns / 2);
    let mut out = vec![0.0; r2 * c2];
    for y in 0..r2 {
        for x in 0..c2 {
            let a = p[2 * y * columns + 2 * x]
                + p[2 * y * columns + 2 * x + 1]
                + p[(2 * y + 1) * columns + 2 * x]
                + p[(2 * y + 1) * columns + 2 * x + 1];
            out[y * c2 + x] = a / 4.0;
        }
    }
    out
}

impl Descriptor for Gist {
    fn len(&self) -> usize {
        self.params.orientations * self.params.scales * self.params.blocks
    }

    fn describe(&self, p: &Panorama) -> Result<Vec<f32>, DescriptorError> {
        check_size(self.panorama, p)?;
        let mut out = Vec::with_capacity(self.len());
        let mut image = if self.params.prefilter_radius > 0 {
            local_contrast(p, self.params.prefilter_radius).data
        } else {
            p.data.clone()
        };
        let (mut rows, mut columns) = (p.rows, p.columns);
        let mut spectrum = Vec::new();
        let mut work = Vec::new();
        let mut row = Vec::new();
        let mut rows_buf = Vec::new();
        let mut scratch = Vec::new();
        for (s, level) in self.levels.iter().enumerate() {
            if s > 0 {
                image = halve(&image, rows, columns);
                rows /= 2;
                columns /= 2;
            }
            debug_assert_eq!((rows, columns), (level.rows, level.columns));
            // Zero-mean, so the DC term (overall brightness) does not leak into the filters.
            let mean = image.iter().sum::<f32>() / image.len() as f32;
            // Forward: rows (mirror-padded below), then columns; the spectrum is kept column-major
            // (x * padded + y) so every later pass reads memory in order.
            let padded = level.padded;
            let fwd_scratch = level
                .row_fwd
                .get_inplace_scratch_len()
                .max(level.col_fwd.get_inplace_scratch_len());
            let inv_scratch = level
                .row_inv
                .get_inplace_scratch_len()
                .max(level.col_inv.get_inplace_scratch_len());
            scratch.resize(fwd_scratch.max(inv_scratch), Complex32::default());
            rows_buf.clear();
            rows_buf.resize(padded * columns, Complex32::default());
            for y in 0..padded {
                let src = if y < rows { y } else { 2 * rows - 1 - y };
                for x in 0..columns {
                    rows_buf[y * columns + x] =
                        Complex32::new(image[src * columns + x] - mean, 0.0);
                }
            }
            level
                .row_fwd
                .process_with_scratch(&mut rows_buf, &mut scratch[..fwd_scratch]);
            spectrum.clear();
            spectrum.resize(padded * columns, Complex32::default());
            for y in 0..padded {
                for x in 0..columns {
                    spectrum[x * padded + y] = rows_buf[y * columns + x];
                }
            }
            level
                .col_fwd
                .process_with_scratch(&mut spectrum, &mut scratch[..fwd_scratch]);
            let scale = 1.0 / (padded * columns) as f32;
            let blocks = self.params.blocks;
            row.resize(columns, Complex32::default());
            for filter in &level.filters {
                // Inverse: columns, then only the rows that are not mirror padding.
                work.clear();
                work.extend(spectrum.iter().zip(filter).map(|(a, g)| a * g));
                level
                    .col_inv
                    .process_with_scratch(&mut work, &mut scratch[..inv_scratch]);
                let mut sums = vec![0.0f32; blocks];
                for y in 0..rows {
                    for (x, r) in row.iter_mut().enumerate() {
                        *r = work[x * padded + y];
                    }
                    level
                        .row_inv
                        .process_with_scratch(&mut row, &mut scratch[..inv_scratch]);
                    let b = y * blocks / rows;
                    sums[b] += row
                        .iter()
                        .map(|z| (z.re * z.re + z.im * z.im).sqrt())
                        .sum::<f32>()
                        * scale;
                }
                for (b, sum) in sums.iter().enumerate() {
                    let count = ((b + 1) * rows).div_ceil(blocks) - (b * rows).div_ceil(blocks);
                    out.push(sum / (count.max(1) * columns) as f32);
                }
            }
        }
        l2_normalise(&mut out);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stripes_answer_the_matching_orientation() {
        let size = PanoramaSize {
            rows: 32,
            columns: 64,
        };
        // Vertical stripes: intensity varies along x only, period 1/0.1875 = 5.33 px.
        let mut p = Panorama::new(32, 64);
        for r in 0..32 {
            for c in 0..64 {
                p.data[r * 64 + c] =
                    0.5 + 0.5 * (2.0 * std::f32::consts::PI * 12.0 * c as f32 / 64.0).sin();
            }
        }
        let g = GistParams {
            orientations: 4,
            scales: 1,
            blocks: 2,
            frequency: 0.1875,
            prefilter_radius: 0,
        }
        .check(size)
        .unwrap();
        let d = g.describe(&p).unwrap();
        assert_eq!(d.len(), 8);
        // Orientation 0 looks along x: it must hold nearly all the energy.
        let zero = d[0] + d[1];
        let others: f32 = d[2..].iter().sum();
        assert!(zero > 5.0 * others, "{d:?}");
    }
}
