//! The map's principal axes: what every set's lower bounds are taken on (see [`super`]).

use ndarray::ArrayView2;

use super::*;

/// A map's mean and principal axes.
#[derive(Debug, Clone)]
pub(super) struct Projection {
    pub(super) length: usize,
    pub(super) mean: Vec<f32>,
    /// axes x length, orthonormal rows (at most [`PROJECTED_LENGTH`])
    pub(super) axes: Vec<f32>,
}

impl Projection {
    /// Fitted on evenly spaced images of `rows`: through the length x length covariance, or,
    /// with fewer images than values (a long CNN layer), through the images' m x m Gram matrix,
    /// whose eigenvectors carried back give the same axes at the smaller cost.
    pub(super) fn fit(descriptors: &ArrayView2<f32>, rows: &[usize]) -> Projection {
        let length = descriptors.ncols();
        let m = rows.len().min(AXES_SAMPLE);
        let sample: Vec<usize> = (0..m).map(|t| rows[t * rows.len() / m]).collect();
        let mut mean = vec![0f64; length];
        for &i in &sample {
            for (s, x) in mean.iter_mut().zip(descriptors.row(i)) {
                *s += f64::from(*x);
            }
        }
        mean.iter_mut().for_each(|s| *s /= m.max(1) as f64);
        let centred = ndarray::Array2::from_shape_fn((m, length), |(r, j)| {
            f64::from(descriptors[[sample[r], j]]) - mean[j]
        });
        let through_gram = m < length;
        let product = if through_gram {
            centred.dot(&centred.t())
        } else {
            centred.t().dot(&centred)
        };
        let size = product.nrows();
        let eigen = faer::Mat::<f64>::from_fn(size, size, |i, j| product[[i, j]])
            .self_adjoint_eigen(faer::Side::Lower);
        // Eigenvalues ascend: the principal axes are the last columns. Axes of (numerically)
        // no variance are left out: carried back from the Gram matrix they would not be unit
        // vectors. Any orthonormal rows keep the bounds true, so without a decomposition the
        // first coordinates serve.
        let mut axes = Vec::new();
        match eigen {
            Ok(e) => {
                let (u, s) = (e.U(), e.S());
                let top = if size > 0 { s[size - 1].max(0.0) } else { 0.0 };
                for a in 0..PROJECTED_LENGTH.min(size) {
                    let col = size - 1 - a;
                    let value = s[col];
                    if !(value > 1e-9 * top && value > 0.0) {
                        break;
                    }
                    if through_gram {
                        let norm = value.sqrt();
                        axes.extend((0..length).map(|j| {
                            ((0..m).map(|r| centred[[r, j]] * u[(r, col)]).sum::<f64>() / norm)
                                as f32
                        }));
                    } else {
                        axes.extend((0..length).map(|j| u[(j, col)] as f32));
                    }
                }
            }
            Err(_) => {
                for a in 0..PROJECTED_LENGTH.min(length) {
                    axes.extend((0..length).map(|j| f32::from(u8::from(j == a))));
                }
            }
        }
        Projection {
            length,
            mean: mean.iter().map(|&v| v as f32).collect(),
            axes,
        }
    }

    /// `rows` on the axes (rows x projected length) and their distances from the subspace.
    pub(super) fn project(
        &self,
        descriptors: &ArrayView2<f32>,
        rows: &[usize],
    ) -> (Vec<f32>, Vec<f32>) {
        let width = self.projected_length();
        // One piece per thread, each written into its own buffers.
        let pieces: Vec<(Vec<f32>, Vec<f32>)> = in_pieces(rows.len(), |r| {
            let mut projected = vec![0f32; r.len() * width];
            let mut off_axes = Vec::with_capacity(r.len());
            let first = r.start;
            for t in r {
                let out = &mut projected[(t - first) * width..(t - first + 1) * width];
                off_axes.push(self.apply(&row_of(descriptors, rows[t]), out).0);
            }
            vec![(projected, off_axes)]
        });
        let mut projected = Vec::with_capacity(rows.len() * width);
        let mut off_axes = Vec::with_capacity(rows.len());
        for (p, o) in pieces {
            projected.extend_from_slice(&p);
            off_axes.extend_from_slice(&o);
        }
        (projected, off_axes)
    }

    pub(super) fn projected_length(&self) -> usize {
        self.axes.len() / self.length.max(1)
    }

    /// `v` on the axes (into `out`), its distance from their subspace, and its squared
    /// distance from the mean.
    pub(super) fn apply(&self, v: &[f32], out: &mut [f32]) -> (f32, f32) {
        let centred: Vec<f32> = v.iter().zip(&self.mean).map(|(x, m)| x - m).collect();
        let whole: f64 = centred.iter().map(|c| f64::from(*c) * f64::from(*c)).sum();
        let mut on_axes = 0f64;
        for (o, axis) in out.iter_mut().zip(self.axes.chunks_exact(self.length)) {
            *o = dot(axis, &centred);
            on_axes += f64::from(*o) * f64::from(*o);
        }
        ((whole - on_axes).max(0.0).sqrt() as f32, whole as f32)
    }
}
