//! The mirror ring from the images themselves, for sequences that come without a calibration.
//!
//! Method: over a few hundred frames of one sequence, the per-pixel mean and temporal standard
//! deviation of the luma. Inside the mirror ring the scene changes as the robot moves, so the
//! deviation is high; outside the mirror (the dark border) and over the camera mount in the middle
//! the image is static, so only sensor noise is left. (The mean alone would do for a bright disc on
//! a dark border, but a dark scene or a bright mount fools it; the deviation does not care about
//! brightness. Without motion the deviation is flat and the mean is used instead.) Along 360 rays
//! from the centre of the varying pixels, the longest run above Otsu's threshold is the ring; each
//! end is refined to the strongest radial step within a few pixels. A circle is fitted to the outer
//! ends (algebraic least squares, then refits without outliers beyond 3 MADs), its centre taken for
//! the rays of a second pass, and the inner radius is the median distance of the inner ends from
//! that centre. Rays whose outer end leaves the image (a ring wider than the sensor, as on many
//! cameras) give no outer point. Written here: no crate fits circles to edge points.

use image::RgbImage;

use super::ImageError;

/// Per-pixel sums of luma over frames.
#[derive(Debug, Clone)]
pub struct RingStats {
    pub width: u32,
    pub height: u32,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
    pub frames: usize,
}

/// What [`RingStats::estimate`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct RingEstimate {
    pub width: u32,
    pub height: u32,
    pub center_x: f64,
    pub center_y: f64,
    pub inner_radius: f64,
    pub outer_radius: f64,
    /// Root mean square distance (px) of the edge points kept from the fitted circles.
    pub outer_rms: f64,
    pub inner_rms: f64,
    /// Rays that gave an outer edge point kept in the fit, of 360.
    pub outer_rays: usize,
    pub inner_rays: usize,
    pub frames: usize,
    /// "deviation" or "mean": which image the ring was found in.
    pub feature: &'static str,
    /// Luma mean and standard deviation per pixel (row-major), for pictures.
    pub mean: Vec<f32>,
    pub deviation: Vec<f32>,
}

/// The most frames a ring estimate reads, evenly spread: on the twin's 2,000-frame sequences 100
/// and 200 give the same ring to 0.1 px (and 40 frames are within 0.5 px, tested), at half the
/// decoding.
pub const RING_FRAMES: usize = 100;

/// At most `max` of `count` indices, evenly spread.
pub fn spread(count: usize, max: usize) -> Vec<usize> {
    if count <= max {
        return (0..count).collect();
    }
    (0..max).map(|k| k * count / max).collect()
}

/// The ring of a sequence's JPEGs (at most [`RING_FRAMES`] of them, evenly spread, should be
/// given). Images that do not decode are skipped and counted in the error if too few are left.
pub fn estimate_jpegs(jpegs: Vec<Vec<u8>>) -> Result<RingEstimate, ImageError> {
    use rayon::prelude::*;
    type Partial = Result<(Option<RingStats>, usize), ImageError>;
    let add = |acc: Partial, j: &Vec<u8>| -> Partial {
        let (mut stats, mut bad) = acc?;
        match super::decode_rgb(j) {
            Ok(img) => {
                stats
                    .get_or_insert_with(|| RingStats::new(img.width(), img.height()))
                    .add(&img)?;
            }
            Err(_) => bad += 1,
        }
        Ok((stats, bad))
    };
    // Decoding is most of the cost: frames are decoded in parallel, each thread summing its own.
    let (stats, bad) = jpegs.par_iter().fold(|| Ok((None, 0)), add).reduce(
        || Ok((None, 0)),
        |a, b| {
            let ((sa, ba), (sb, bb)) = (a?, b?);
            let stats = match (sa, sb) {
                (Some(mut x), Some(y)) => {
                    x.merge(&y)?;
                    Some(x)
                }
                (x, y) => x.or(y),
            };
            Ok((stats, ba + bb))
        },
    )?;
    let stats = stats.ok_or_else(|| ImageError::Ring(format!("no image decodes ({bad} tried)")))?;
    if stats.frames < 2 {
        return Err(ImageError::Ring(format!(
            "{} image(s) decode: the ring needs several frames of a moving robot",
            stats.frames
        )));
    }
    stats.estimate()
}

impl RingEstimate {
    /// The calibration `ingest` reads, with this ring and the default first-column direction.
    pub fn calibration(&self, width: u32, height: u32) -> crate::cold::Calibration {
        crate::cold::Calibration {
            center_x: (self.center_x * 10.0).round() / 10.0,
            center_y: (self.center_y * 10.0).round() / 10.0,
            inner_radius: (self.inner_radius * 10.0).round() / 10.0,
            outer_radius: (self.outer_radius * 10.0).round() / 10.0,
            ..crate::cold::Calibration::centred(width, height)
        }
    }

    pub fn describe(&self) -> String {
        format!(
            "centre ({:.1}, {:.1}), radii {:.1} to {:.1} px (outer edge: {} of 360 rays, rms {:.2} px; inner edge: {} rays, rms {:.2} px; from the {} of {} images)",
            self.center_x,
            self.center_y,
            self.inner_radius,
            self.outer_radius,
            self.outer_rays,
            self.outer_rms,
            self.inner_rays,
            self.inner_rms,
            self.feature,
            self.frames
        )
    }
}

const RAYS: usize = 360;
const STEP: f64 = 0.5;

impl RingStats {
    pub fn new(width: u32, height: u32) -> RingStats {
        let n = width as usize * height as usize;
        RingStats {
            width,
            height,
            sum: vec![0.0; n],
            sum_sq: vec![0.0; n],
            frames: 0,
        }
    }

    /// Adds one frame; refuses another size than the first.
    pub fn add(&mut self, image: &RgbImage) -> Result<(), ImageError> {
        if (image.width(), image.height()) != (self.width, self.height) {
            return Err(ImageError::Ring(format!(
                "image is {}x{}, the others {}x{}",
                image.width(),
                image.height(),
                self.width,
                self.height
            )));
        }
        for (k, p) in image.pixels().enumerate() {
            let y = 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]);
            self.sum[k] += y;
            self.sum_sq[k] += y * y;
        }
        self.frames += 1;
        Ok(())
    }

    /// Adds another's sums (of images of the same size).
    pub fn merge(&mut self, other: &RingStats) -> Result<(), ImageError> {
        if (other.width, other.height) != (self.width, self.height) {
            return Err(ImageError::Ring(format!(
                "images of {}x{} and {}x{}",
                self.width, self.height, other.width, other.height
            )));
        }
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            *a += b;
        }
        for (a, b) in self.sum_sq.iter_mut().zip(&other.sum_sq) {
            *a += b;
        }
        self.frames += other.frames;
        Ok(())
    }

    /// Finds the ring; the error says why none was found.
    pub fn estimate(&self) -> Result<RingEstimate, ImageError> {
        if self.frames == 0 {
            return Err(ImageError::Ring("no images".into()));
        }
        let n = self.frames as f64;
        let mean: Vec<f32> = self.sum.iter().map(|s| (s / n) as f32).collect();
        let deviation: Vec<f32> = self
            .sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| ((q / n - (s / n).powi(2)).max(0.0)).sqrt() as f32)
            .collect();
        let (w, h) = (self.width as usize, self.height as usize);
        let mut last_why = String::new();
        for feature in ["deviation", "mean"] {
            let image = if feature == "mean" { &mean } else { &deviation };
            match find_ring(image, w, h) {
                Ok(found) => {
                    return Ok(RingEstimate {
                        width: self.width,
                        height: self.height,
                        center_x: found.0,
                        center_y: found.1,
                        inner_radius: found.2,
                        outer_radius: found.3,
                        outer_rms: found.4,
                        inner_rms: found.5,
                        outer_rays: found.6,
                        inner_rays: found.7,
                        frames: self.frames,
                        feature,
                        mean,
                        deviation,
                    })
                }
                Err(why) => last_why = format!("in the {feature} image: {why}"),
            }
        }
        Err(ImageError::Ring(format!(
            "no mirror ring found ({last_why})"
        )))
    }
}

fn quantile(v: &[f32], q: f64) -> f32 {
    let mut s: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return 0.0;
    }
    s.sort_by(f32::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// Otsu's threshold of `v` (256 bins between its extremes).
fn otsu(v: &[f32]) -> f32 {
    let (lo, hi) = v
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    if hi <= lo {
        return lo;
    }
    let mut hist = [0f64; 256];
    for &x in v {
        hist[(((x - lo) / (hi - lo)) * 255.0) as usize] += 1.0;
    }
    let total: f64 = hist.iter().sum();
    let sum_all: f64 = hist.iter().enumerate().map(|(i, c)| i as f64 * c).sum();
    let (mut w0, mut sum0, mut best, mut best_t) = (0.0, 0.0, -1.0, 0usize);
    for (t, c) in hist.iter().enumerate() {
        w0 += c;
        sum0 += t as f64 * c;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let between = w0 * w1 * (sum0 / w0 - (sum_all - sum0) / w1).powi(2);
        if between > best {
            best = between;
            best_t = t;
        }
    }
    lo + (best_t as f32 + 0.5) / 255.0 * (hi - lo)
}

fn bilinear(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> Option<f32> {
    let (x, y) = (x - 0.5, y - 0.5);
    if x < 0.0 || y < 0.0 || x > (w - 1) as f64 || y > (h - 1) as f64 {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let g = |xx: usize, yy: usize| img[yy * w + xx];
    let top = g(x0, y0) + (g(x1, y0) - g(x0, y0)) * fx;
    let bottom = g(x0, y1) + (g(x1, y1) - g(x0, y1)) * fx;
    Some(top + (bottom - top) * fy)
}

/// Algebraic (Kasa) circle fit: (cx, cy, r).
fn fit_circle(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if points.len() < 3 {
        return None;
    }
    // Centred coordinates keep the normal equations well conditioned.
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (mx / points.len() as f64, my / points.len() as f64);
    let mut a = [[0.0f64; 4]; 3];
    for &(x, y) in points {
        let (x, y) = (x - mx, y - my);
        let row = [x, y, 1.0];
        let rhs = -(x * x + y * y);
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += row[i] * row[j];
            }
            a[i][3] += row[i] * rhs;
        }
    }
    // Gaussian elimination with partial pivoting on the 3 x 4 system.
    for c in 0..3 {
        let p = (c..3).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        a.swap(c, p);
        if a[c][c].abs() < 1e-12 {
            return None;
        }
        let pivot = a[c];
        for (r, row) in a.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / pivot[c];
                for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                    *x -= f * p;
                }
            }
        }
    }
    let (d, e, f) = (a[0][3] / a[0][0], a[1][3] / a[1][1], a[2][3] / a[2][2]);
    let (cx, cy) = (-d / 2.0, -e / 2.0);
    let r2 = cx * cx + cy * cy - f;
    (r2 > 0.0).then(|| (cx + mx, cy + my, r2.sqrt()))
}

/// Fits, then refits without points further than 3 MADs (at least 0.5 px) from the circle.
/// A circle (centre x, centre y, radius) and the points it was fitted to.
type FittedCircle = ((f64, f64, f64), Vec<(f64, f64)>);

fn robust_circle(points: &[(f64, f64)]) -> Option<FittedCircle> {
    let mut kept = points.to_vec();
    let mut circle = fit_circle(&kept)?;
    for _ in 0..4 {
        let res: Vec<f64> = points
            .iter()
            .map(|p| ((p.0 - circle.0).hypot(p.1 - circle.1) - circle.2).abs())
            .collect();
        let mut sorted = res.clone();
        sorted.sort_by(f64::total_cmp);
        let mad = sorted[sorted.len() / 2];
        let limit = (3.0 * 1.4826 * mad).max(0.5);
        kept = points
            .iter()
            .zip(&res)
            .filter(|(_, r)| **r <= limit)
            .map(|(p, _)| *p)
            .collect();
        circle = fit_circle(&kept)?;
    }
    Some((circle, kept))
}

/// The strongest step of `profile` near index `at` (within `reach` samples), sub-sample by a
/// parabola through the step's neighbours; `falling` looks for a drop outwards.
fn refine_edge(profile: &[f32], at: usize, reach: usize, falling: bool) -> f64 {
    // Differences over one pixel each side (two samples): steadier than neighbours alone.
    let lo = at.saturating_sub(reach).max(2);
    let hi = (at + reach).min(profile.len().saturating_sub(3));
    let step = |i: usize| {
        let d = profile[i + 2] - profile[i - 2];
        if falling {
            -d
        } else {
            d
        }
    };
    let Some(best) = (lo..=hi).max_by(|&a, &b| step(a).total_cmp(&step(b))) else {
        return at as f64;
    };
    if best <= lo || best >= hi {
        return best as f64;
    }
    let (l, c, r) = (
        f64::from(step(best - 1)),
        f64::from(step(best)),
        f64::from(step(best + 1)),
    );
    let denom = l - 2.0 * c + r;
    let frac = if denom.abs() > 1e-12 {
        (0.5 * (l - r) / denom).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    best as f64 + frac
}

type Found = (f64, f64, f64, f64, f64, f64, usize, usize);

fn find_ring(image: &[f32], w: usize, h: usize) -> Result<Found, String> {
    let hi = quantile(image, 0.95);
    let lo = quantile(image, 0.05);
    // A uniform image (no motion, or a flat scene) has no ring to find.
    if hi - lo < 2.0 || hi < 2.0 * lo.max(0.5) {
        return Err(format!(
            "no contrast between ring and border (5th-95th percentile {lo:.1} to {hi:.1})"
        ));
    }
    let threshold = otsu(image);
    let (mut sx, mut sy, mut count) = (0.0, 0.0, 0.0);
    for y in 0..h {
        for x in 0..w {
            if image[y * w + x] > threshold {
                sx += x as f64 + 0.5;
                sy += y as f64 + 0.5;
                count += 1.0;
            }
        }
    }
    if count < 100.0 {
        return Err("almost no pixel stands out".into());
    }
    let (mut cx, mut cy) = (sx / count, sy / count);
    let max_r = (w as f64).hypot(h as f64);
    let samples = (max_r / STEP) as usize;
    let mut result = None;
    for _pass in 0..3 {
        let mut outer = Vec::new();
        let mut inner = Vec::new();
        for k in 0..RAYS {
            let a = k as f64 * 2.0 * std::f64::consts::PI / RAYS as f64;
            let (dx, dy) = (a.cos(), a.sin());
            let profile: Vec<Option<f32>> = (0..samples)
                .map(|i| {
                    bilinear(
                        image,
                        w,
                        h,
                        cx + dx * i as f64 * STEP,
                        cy + dy * i as f64 * STEP,
                    )
                })
                .collect();
            let inside: Vec<bool> = profile
                .iter()
                .map(|v| v.is_some_and(|v| v > threshold))
                .collect();
            // The longest run above the threshold along the ray.
            let (mut best, mut start) = ((0usize, 0usize), None);
            for (i, &is) in inside.iter().chain(std::iter::once(&false)).enumerate() {
                match (is, start) {
                    (true, None) => start = Some(i),
                    (false, Some(s)) => {
                        if i - s > best.1 - best.0 {
                            best = (s, i);
                        }
                        start = None;
                    }
                    _ => {}
                }
            }
            let (s, e) = best;
            if e - s < (4.0 / STEP) as usize {
                continue;
            }
            let filled: Vec<f32> = profile.iter().map(|v| v.unwrap_or(0.0)).collect();
            let reach = (4.0 / STEP) as usize;
            // The ring's outer end must lie inside the image: a ray leaving the image first says
            // nothing about where the mirror ends.
            if e < profile.len()
                && profile[e].is_some()
                && profile[(e + reach).min(profile.len() - 1)].is_some()
            {
                let r = refine_edge(&filled, e, reach, true) * STEP;
                outer.push((cx + dx * r, cy + dy * r));
            }
            if s > reach {
                // The inner part of the ring (the floor near the robot) varies less than the rest,
                // so the run may start late: the mount's edge is the strongest rise anywhere
                // between the centre and the run.
                let from = (2.0 / STEP) as usize;
                let mid = (s + from) / 2;
                let r = refine_edge(&filled, mid, mid - from + reach, false) * STEP;
                inner.push((dx, dy, r));
            }
        }
        if outer.len() < RAYS / 6 {
            return Err(format!(
                "only {} of {RAYS} rays end the ring inside the image",
                outer.len()
            ));
        }
        let ((ox, oy, or), kept) =
            robust_circle(&outer).ok_or("the outer edge points fit no circle")?;
        let outer_rms = (kept
            .iter()
            .map(|p| ((p.0 - ox).hypot(p.1 - oy) - or).powi(2))
            .sum::<f64>()
            / kept.len() as f64)
            .sqrt();
        // The inner edge as points in the image, measured from the fitted centre.
        let inner_points: Vec<(f64, f64)> = inner
            .iter()
            .map(|&(dx, dy, r)| (cx + dx * r, cy + dy * r))
            .collect();
        let mut dist: Vec<f64> = inner_points
            .iter()
            .map(|p| (p.0 - ox).hypot(p.1 - oy))
            .collect();
        dist.sort_by(f64::total_cmp);
        if dist.len() < RAYS / 4 {
            return Err(format!(
                "only {} of {RAYS} rays find the inner edge (the mount)",
                dist.len()
            ));
        }
        let ir = dist[dist.len() / 2];
        let mad = {
            let mut d: Vec<f64> = dist.iter().map(|d| (d - ir).abs()).collect();
            d.sort_by(f64::total_cmp);
            d[d.len() / 2]
        };
        let inner_kept: Vec<f64> = dist
            .iter()
            .copied()
            .filter(|d| (d - ir).abs() <= (3.0 * 1.4826 * mad).max(0.5))
            .collect();
        let ir = inner_kept.iter().sum::<f64>() / inner_kept.len() as f64;
        let inner_rms = (inner_kept.iter().map(|d| (d - ir).powi(2)).sum::<f64>()
            / inner_kept.len() as f64)
            .sqrt();
        if !(ir > 0.0 && ir < or) {
            return Err(format!(
                "an inner radius {ir:.1} not inside the outer {or:.1}"
            ));
        }
        result = Some((
            ox,
            oy,
            ir,
            or,
            outer_rms,
            inner_rms,
            kept.len(),
            inner_kept.len(),
        ));
        (cx, cy) = (ox, oy);
    }
    let found = result.ok_or("no ring")?;
    let min_side = w.min(h) as f64;
    if found.3 < 0.15 * min_side {
        return Err(format!(
            "the ring found (radius {:.1} px) is too small for a {w}x{h} image",
            found.3
        ));
    }
    if found.4 > 3.0 {
        return Err(format!(
            "the outer edge is no circle (rms {:.1} px from the best one)",
            found.4
        ));
    }
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_fit_recovers_a_circle_from_an_arc() {
        let pts: Vec<(f64, f64)> = (0..40)
            .map(|k| {
                let a = k as f64 * 0.05;
                (100.0 + 50.0 * a.cos(), 80.0 + 50.0 * a.sin())
            })
            .collect();
        let (cx, cy, r) = fit_circle(&pts).unwrap();
        assert!((cx - 100.0).abs() < 1e-6 && (cy - 80.0).abs() < 1e-6 && (r - 50.0).abs() < 1e-6);
    }

    #[test]
    fn flat_images_have_no_ring() {
        let mut stats = RingStats::new(64, 48);
        for v in [10u8, 200] {
            stats
                .add(&RgbImage::from_pixel(64, 48, image::Rgb([v, v, v])))
                .unwrap();
        }
        // Every pixel varies alike: no ring in the deviation, none in the flat mean.
        let why = stats.estimate().unwrap_err().to_string();
        assert!(why.contains("no mirror ring found"), "{why}");
        assert!(stats
            .add(&RgbImage::new(32, 32))
            .unwrap_err()
            .to_string()
            .contains("32x32"));
    }
}
