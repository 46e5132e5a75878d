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
    Panorama {
        rows,
        columns: cols,
        data,
    }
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
    let mut out = vec![0.0f32; v.len()];
    for x in 0..cols {
        for y in 0..rows {
            let lo = y.saturating_sub(radius);
            let hi = (y + radius).min(rows - 1);
            let mut acc = 0.0;
            for yy in lo..=hi {
                acc += horizontal[yy * cols + x];
            }
            out[y * cols + x] = acc / (hi - lo + 1) as f32;
        }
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
