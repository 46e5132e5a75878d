//! Panorama filters.

use super::Panorama;

/// Local contrast normalisation: `(v - local mean) / (local std + eps)` over a box of
/// `(2 radius + 1)^2` pixels, wrapping around columns (the panorama is a full circle) and clamping
/// rows. This is the spirit of Oliva and Torralba's gist prefilter: what a descriptor sees no longer
/// depends on how strongly each part of the room is lit, only on its local structure.
pub fn local_contrast(p: &Panorama, radius: usize) -> Panorama {
    let (rows, cols) = (p.rows, p.columns);
    let mean = box_blur(&p.data, rows, cols, radius);
    let sq: Vec<f32> = p.data.iter().map(|v| v * v).collect();
    let mean_sq = box_blur(&sq, rows, cols, radius);
    let data = p
        .data
        .iter()
        .zip(mean.iter().zip(&mean_sq))
        .map(|(v, (m, m2))| {
            let var = (m2 - m * m).max(0.0);
            (v - m) / (var.sqrt() + 0.02)
        })
        .collect();
    Panorama::grey(rows, cols, data)
}

/// Box smoothing of `(2 radius + 1)^2` pixels (columns wrap, rows clamp).
pub fn box_mean(p: &Panorama, radius: usize) -> Panorama {
    Panorama::grey(
        p.rows,
        p.columns,
        box_blur(&p.data, p.rows, p.columns, radius),
    )
}

/// Separable box mean; columns wrap, rows clamp.
fn box_blur(v: &[f32], rows: usize, cols: usize, radius: usize) -> Vec<f32> {
    let r = radius as isize;
    let n = (2 * radius + 1) as f32;
    let mut horizontal = vec![0.0f32; v.len()];
    for y in 0..rows {
        let row = &v[y * cols..(y + 1) * cols];
        let mut acc: f32 = (-r..=r)
            .map(|k| row[k.rem_euclid(cols as isize) as usize])
            .sum();
        for x in 0..cols {
            horizontal[y * cols + x] = acc / n;
            let add = row[(x as isize + r + 1).rem_euclid(cols as isize) as usize];
            let sub = row[(x as isize - r).rem_euclid(cols as isize) as usize];
            acc += add - sub;
        }
    }
    // Vertical pass with running sums over the clamped window.
    let mut out = vec![0.0f32; v.len()];
    let mut acc = vec![0.0f32; cols];
    let mut count = 0usize;
    let (mut lo, mut hi) = (0usize, 0usize); // window rows [lo, hi)
    for y in 0..rows {
        let want_lo = y.saturating_sub(radius);
        let want_hi = (y + radius + 1).min(rows);
        while hi < want_hi {
            acc.iter_mut()
                .zip(&horizontal[hi * cols..(hi + 1) * cols])
                .for_each(|(a, h)| *a += h);
            hi += 1;
            count += 1;
        }
        while lo < want_lo {
            acc.iter_mut()
                .zip(&horizontal[lo * cols..(lo + 1) * cols])
                .for_each(|(a, h)| *a -= h);
            lo += 1;
            count -= 1;
        }
        let inv = 1.0 / count as f32;
        out[y * cols..(y + 1) * cols]
            .iter_mut()
            .zip(&acc)
            .for_each(|(o, a)| *o = a * inv);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_brightness_and_contrast() {
        let mut a = Panorama::new(16, 64);
        for (i, v) in a.data.iter_mut().enumerate() {
            *v = ((i * 7919) % 13) as f32 / 13.0;
        }
        let mut b = a.clone();
        b.data.iter_mut().for_each(|v| *v = 0.1 + 0.5 * *v);
        let (fa, fb) = (local_contrast(&a, 3), local_contrast(&b, 3));
        let diff = fa
            .data
            .iter()
            .zip(&fb.data)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        let peak = fa.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        // The small epsilon keeps flat regions from exploding, so invariance is close, not exact.
        assert!(diff < 0.15 * peak, "{diff} of {peak}");
    }
}
