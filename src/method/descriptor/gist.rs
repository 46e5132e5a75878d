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
                let filters: Vec<Vec<f32>> = (0..self.orientations)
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
                let filters = filters.iter().map(|f| Support::new(f, padded)).collect();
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
    filters: Vec<Support>,
}

/// Below this a filter's gain is taken as zero: a Gabor filter is a Gaussian in frequency, and
/// at 1e-10 of its peak what it lets through is far below a float's rounding of the response
/// (2^-24 of it), while most of the spectrum lies outside.
const NEGLIGIBLE_GAIN: f32 = 1e-10;

/// A filter where it is not negligible: per spectrum column, the one circular run of rows
/// that holds every gain above [`NEGLIGIBLE_GAIN`] (the Gaussian is unimodal along a column),
/// its gains stored one run after another.
struct Support {
    /// Per column: (first row, rows, where its gains start in `gains`); no rows where the
    /// filter is negligible throughout.
    runs: Vec<(usize, usize, usize)>,
    gains: Vec<f32>,
}

impl Support {
    /// From a dense filter, column-major (`x * padded + y`).
    fn new(dense: &[f32], padded: usize) -> Self {
        let mut runs = Vec::new();
        let mut gains = Vec::new();
        for column in dense.chunks_exact(padded) {
            let above: Vec<usize> = (0..padded)
                .filter(|&y| column[y] >= NEGLIGIBLE_GAIN)
                .collect();
            let Some(&last) = above.last() else {
                runs.push((0, 0, gains.len()));
                continue;
            };
            // The run is the circle less its longest gap between rows above the threshold.
            let (mut start, mut gap) = (above[0], above[0] + padded - last);
            for w in above.windows(2) {
                if w[1] - w[0] > gap {
                    (start, gap) = (w[1], w[1] - w[0]);
                }
            }
            let len = padded + 1 - gap;
            runs.push((start, len, gains.len()));
            gains.extend((0..len).map(|j| column[(start + j) % padded]));
        }
        Self { runs, gains }
    }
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

/// The complex images of one describe, kept per thread from one panorama to the next: at
/// 256 x 512 each is 1 MB, and allocated afresh each one cost its pages faulted in and zeroed.
#[derive(Default)]
struct Buffers {
    /// The mirror-padded image, row-major, transformed along its rows.
    rows: Vec<Complex32>,
    /// Its spectrum, column-major (x * padded + y), so that every later pass reads in order.
    spectrum: Vec<Complex32>,
    /// A batch of one filter's response columns, transformed back along them.
    work: Vec<Complex32>,
    /// The response's unpadded rows, row-major, transformed back along the rows.
    response: Vec<Complex32>,
    scratch: Vec<Complex32>,
}

thread_local! {
    static BUFFERS: std::cell::RefCell<Buffers> = std::cell::RefCell::new(Buffers::default());
}

/// Sum of the magnitudes of `values`, in lanes that vectorise (the order of the additions, and
/// so the last bit of the sum, differs from one running sum's).
fn magnitude_sum(values: &[Complex32]) -> f32 {
    const LANES: usize = 8;
    let mut lanes = [0.0f32; LANES];
    let mut chunks = values.chunks_exact(LANES);
    for chunk in chunks.by_ref() {
        for (l, z) in lanes.iter_mut().zip(chunk) {
            *l += (z.re * z.re + z.im * z.im).sqrt();
        }
    }
    let rest: f32 = chunks
        .remainder()
        .iter()
        .map(|z| (z.re * z.re + z.im * z.im).sqrt())
        .sum();
    lanes.iter().sum::<f32>() + rest
}

impl Descriptor for Gist {
    fn len(&self) -> usize {
        self.params.orientations * self.params.scales * self.params.blocks
    }

    fn describe(&self, p: &Panorama) -> Result<Vec<f32>, DescriptorError> {
        check_size(self.panorama, p)?;
        let mut buffers = BUFFERS.with(|b| std::mem::take(&mut *b.borrow_mut()));
        let out = self.describe_with(p, &mut buffers);
        BUFFERS.with(|b| *b.borrow_mut() = buffers);
        Ok(out)
    }
}

impl Gist {
    fn describe_with(&self, p: &Panorama, b: &mut Buffers) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.len());
        let mut image = if self.params.prefilter_radius > 0 {
            local_contrast(p, self.params.prefilter_radius).data
        } else {
            p.data.clone()
        };
        let (mut rows, mut columns) = (p.rows, p.columns);
        for (s, level) in self.levels.iter().enumerate() {
            if s > 0 {
                image = halve(&image, rows, columns);
                rows /= 2;
                columns /= 2;
            }
            debug_assert_eq!((rows, columns), (level.rows, level.columns));
            // Zero-mean, so the DC term (overall brightness) does not leak into the filters.
            let mean = image.iter().sum::<f32>() / image.len() as f32;
            // Forward: rows (mirror-padded below), then columns.
            let padded = level.padded;
            let scratch_len = [
                &level.row_fwd,
                &level.col_fwd,
                &level.row_inv,
                &level.col_inv,
            ]
            .iter()
            .map(|f| f.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
            b.scratch.resize(scratch_len, Complex32::default());
            b.rows.clear();
            b.rows
                .extend(image.iter().map(|v| Complex32::new(v - mean, 0.0)));
            level
                .row_fwd
                .process_with_scratch(&mut b.rows, &mut b.scratch);
            // The mirror padding's rows are the image's rows in reverse, so their transforms
            // are the ones just made, copied.
            for y in rows..padded {
                let from = (2 * rows - 1 - y) * columns;
                b.rows.extend_from_within(from..from + columns);
            }
            b.spectrum.resize(padded * columns, Complex32::default());
            // Transposes by the crate rustfft transposes with: tiled, so that neither side
            // takes a cache line per element (the strides are powers of two).
            transpose::transpose(&b.rows, &mut b.spectrum, columns, padded);
            level
                .col_fwd
                .process_with_scratch(&mut b.spectrum, &mut b.scratch);
            let scale = 1.0 / (padded * columns) as f32;
            let blocks = self.params.blocks;
            b.response.resize(rows * columns, Complex32::default());
            b.work
                .resize(COLUMN_BATCH * (padded + WORK_PADDING), Complex32::default());
            for k in 0..level.filters.len() {
                inverse_columns(level, k, b);
                // Then along the rows, a few at a time so that each is summed while in cache.
                let mut sums = vec![0.0f32; blocks];
                for (band, chunk) in b.response.chunks_mut(ROW_BATCH * columns).enumerate() {
                    level.row_inv.process_with_scratch(chunk, &mut b.scratch);
                    for (i, row) in chunk.chunks_exact(columns).enumerate() {
                        let y = band * ROW_BATCH + i;
                        sums[y * blocks / rows] += magnitude_sum(row) * scale;
                    }
                }
                for (b, sum) in sums.iter().enumerate() {
                    let count = ((b + 1) * rows).div_ceil(blocks) - (b * rows).div_ceil(blocks);
                    out.push(sum / (count.max(1) * columns) as f32);
                }
            }
        }
        l2_normalise(&mut out);
        out
    }
}

/// Filter `k`'s response transformed back along its columns, into `b.response` row-major
/// without the padding rows. A few columns at a time: multiplied by the filter where it is not
/// negligible, transformed and put in place while they are in cache (the whole response, 1 MB
/// at 256 x 512, made each pass a trip to memory).
fn inverse_columns(level: &Level, k: usize, b: &mut Buffers) {
    let (rows, columns, padded) = (level.rows, level.columns, level.padded);
    let filter = &level.filters[k];
    // Columns apart by a little more than a power of two: at exactly 2 KB apart, the reads
    // across them below all fell in the same few cache sets.
    let stride = padded + WORK_PADDING;
    for x0 in (0..columns).step_by(COLUMN_BATCH) {
        let x1 = (x0 + COLUMN_BATCH).min(columns);
        for (i, x) in (x0..x1).enumerate() {
            let column = &mut b.work[i * stride..i * stride + padded];
            column.fill(Complex32::default());
            let (start, len, at) = filter.runs[x];
            if len == 0 {
                continue;
            }
            let spectrum = &b.spectrum[x * padded..(x + 1) * padded];
            let gains = &filter.gains[at..at + len];
            // The run, wrapping past the last row to the first.
            let first = len.min(padded - start);
            for (y, g) in (start..start + first).zip(&gains[..first]) {
                column[y] = spectrum[y] * g;
            }
            for (y, g) in gains[first..].iter().enumerate() {
                column[y] = spectrum[y] * g;
            }
            level.col_inv.process_with_scratch(column, &mut b.scratch);
        }
        for (y, row) in b.response.chunks_exact_mut(columns).take(rows).enumerate() {
            for (i, r) in row[x0..x1].iter_mut().enumerate() {
                *r = b.work[i * stride + y];
            }
        }
    }
}

/// Extra elements between the columns of the batch in [`inverse_columns`].
const WORK_PADDING: usize = 8;
/// Columns of a response transformed back and put in place together ([`inverse_columns`]).
const COLUMN_BATCH: usize = 16;
/// Rows of a response transformed back and summed together.
const ROW_BATCH: usize = 8;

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
