//! Panorama filters.

use super::Panorama;

/// Local contrast normalisation: `(v - local mean) / (local std + eps)` over a box of
/// `(2 radius + 1)^2` pixels, wrapping around columns (the panorama is a full circle) and clamping
/// rows. This is the spirit of Oliva and Torralba's gist prefilter: what a descriptor sees no longer
/// depends on how strongly each part of the room is lit, only on its local structure.
pub fn local_contrast(p: &Panorama, radius: usize) -> Panorama {
    let mut out = vec![0.0f32; p.data.len()];
    local_contrast_into(&p.data, p.rows, p.columns, radius, &mut out);
    Panorama::grey(p.rows, p.columns, out)
}

/// [`local_contrast`] of `rows x cols` values into `out`, its intermediate images in this
/// thread's [`scratch`] buffers.
pub fn local_contrast_into(v: &[f32], rows: usize, cols: usize, radius: usize, out: &mut [f32]) {
    let n = v.len();
    let (mut horizontal, mut squares) = (scratch::take(n), scratch::take(n));
    let (mut mean, mut mean_sq) = (scratch::take(n), scratch::take(n));
    box_blur_into(v, rows, cols, radius, &mut horizontal, &mut mean);
    for (q, x) in squares.iter_mut().zip(v) {
        *q = x * x;
    }
    box_blur_into(&squares, rows, cols, radius, &mut horizontal, &mut mean_sq);
    for (o, (x, (m, m2))) in out.iter_mut().zip(v.iter().zip(mean.iter().zip(&mean_sq))) {
        let var = (m2 - m * m).max(0.0);
        *o = (x - m) / (var.sqrt() + 0.02);
    }
    [horizontal, squares, mean, mean_sq]
        .into_iter()
        .for_each(scratch::give);
}

/// Box smoothing of `(2 radius + 1)^2` pixels (columns wrap, rows clamp).
pub fn box_mean(p: &Panorama, radius: usize) -> Panorama {
    let mut out = vec![0.0f32; p.data.len()];
    box_mean_into(&p.data, p.rows, p.columns, radius, &mut out);
    Panorama::grey(p.rows, p.columns, out)
}

/// [`box_mean`] of `rows x cols` values into `out`.
pub fn box_mean_into(v: &[f32], rows: usize, cols: usize, radius: usize, out: &mut [f32]) {
    let mut horizontal = scratch::take(v.len());
    box_blur_into(v, rows, cols, radius, &mut horizontal, out);
    scratch::give(horizontal);
}

/// Work images kept per thread from one panorama to the next. A descriptor's intermediate images
/// (256 KB each at 128 x 512) are larger than what the allocator keeps for reuse, so allocated
/// afresh each one cost its pages faulted in and zeroed: measured, more than the arithmetic.
pub mod scratch {
    use std::cell::RefCell;

    /// Buffers kept per thread: a descriptor needs a handful at once.
    const KEPT: usize = 16;

    thread_local! {
        static FREE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
    }

    /// A buffer of `len` values, from this thread's kept buffers where it has one: what an
    /// earlier user left in it (each user writes every value before it reads one), zeros only
    /// where it grew.
    pub fn take(len: usize) -> Vec<f32> {
        let mut v = FREE.with(|f| f.borrow_mut().pop()).unwrap_or_default();
        v.resize(len, 0.0);
        v
    }

    /// Gives a buffer back for the next [`take`] on this thread.
    pub fn give(v: Vec<f32>) {
        FREE.with(|f| {
            let mut free = f.borrow_mut();
            if free.len() < KEPT {
                free.push(v);
            }
        });
    }
}

/// Separable box mean; columns wrap, rows clamp. `horizontal` is a work image as long as `v`.
fn box_blur_into(
    v: &[f32],
    rows: usize,
    cols: usize,
    radius: usize,
    horizontal: &mut [f32],
    out: &mut [f32],
) {
    let r = radius as isize;
    let n = (2 * radius + 1) as f32;
    // Each row wrapped once into `ring` (radius columns before it, radius + 1 after), so the
    // running sum reads in order with no index arithmetic per pixel: the sums are the same
    // additions in the same order as reading the row modulo its length.
    let wrap = |k: isize| k.rem_euclid(cols as isize) as usize;
    let mut ring = vec![0.0f32; cols + 2 * radius + 1];
    for y in 0..rows {
        let row = &v[y * cols..(y + 1) * cols];
        if radius < cols {
            ring[..radius].copy_from_slice(&row[cols - radius..]);
            ring[radius..radius + cols].copy_from_slice(row);
            ring[radius + cols..].copy_from_slice(&row[..radius + 1]);
        } else {
            for (k, slot) in ring.iter_mut().enumerate() {
                *slot = row[wrap(k as isize - r)];
            }
        }
        let mut acc: f32 = ring[..2 * radius + 1].iter().sum();
        let out = &mut horizontal[y * cols..(y + 1) * cols];
        let (adds, subs) = (&ring[2 * radius + 1..], &ring[..cols]);
        for ((o, add), sub) in out.iter_mut().zip(adds).zip(subs) {
            *o = acc / n;
            acc += add - sub;
        }
    }
    // Vertical pass with running sums over the clamped window.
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
