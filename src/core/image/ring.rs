//! The mirror ring from the images themselves, for cameras that come without a calibration.
//!
//! Method, on the per-pixel mean luma of one image or many (a fixed camera or a moving robot: the
//! mirror's rim and the camera's reflection stay where they are, the scene averages out):
//! 1. The centre, by voting along gradients. Every edge pixel votes along its gradient line; the
//!    rim and the reflection are concentric circles, so their votes meet at one point, while a
//!    mirror's straight edges (the world's verticals) run radially and vote nowhere in common. The
//!    vote runs on an image of at most 512 columns; the fits below refine it at full size.
//! 2. The radii, from 360 radial profiles around that centre. On each ray the steps of the luma
//!    (local extremes of its derivative over 1 px) are found; the outer edge is the radius where
//!    most rays, of those that reach it inside the image, step down (the mirror to its dark rim
//!    or housing: where the ring is cut by the frame, fewer rays see it, and they are enough). The
//!    inner edge is where most rays step up: the camera's own dark reflection at the centre.
//! 3. A circle is fitted to the outer steps (algebraic least squares, then refits without
//!    outliers beyond 3 MADs: the housing, the robot's body, people in the mirror), its centre
//!    taken for the next pass, twice. The inner radius is the robust mean distance of the inner
//!    steps from that centre.
//! 4. Quality: the rms of the kept points, the rays used, and one-sigma uncertainties of the centre
//!    and the radii from the fit's residuals and its Jacobian (an arc cut by the frame leaves the
//!    centre less sure across the cut, and says so).
//!
//! Written here: no crate fits circles to edge points or finds a catadioptric ring.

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
    /// Rays that gave an edge point kept in the fit, of 360.
    pub outer_rays: usize,
    pub inner_rays: usize,
    /// Rays of 360 along which the outer edge lies inside the image: fewer than 360 where the
    /// frame cuts the mirror.
    pub rays_in_view: usize,
    /// One-sigma uncertainty (px) of the centre (the larger of its two axes) and of the radii.
    pub center_sigma: f64,
    pub outer_sigma: f64,
    pub inner_sigma: f64,
    pub frames: usize,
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

/// The luma sums of JPEGs (at most [`RING_FRAMES`] of them, evenly spread, should be given; one
/// is enough). Images that do not decode are skipped and counted in the error if none is left.
pub fn stats_of_jpegs(jpegs: &[Vec<u8>]) -> Result<RingStats, ImageError> {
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
    stats.ok_or_else(|| ImageError::Ring(format!("no image decodes ({bad} tried)")))
}

/// The ring of JPEGs: [`stats_of_jpegs`], then [`RingStats::estimate`].
pub fn estimate_jpegs(jpegs: Vec<Vec<u8>>) -> Result<RingEstimate, ImageError> {
    stats_of_jpegs(&jpegs)?.estimate()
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

    /// The one-sigma uncertainties, as logs and maps keep them.
    pub fn uncertainty(&self) -> crate::cold::RingUncertainty {
        crate::cold::RingUncertainty {
            center: self.center_sigma,
            inner: self.inner_sigma,
            outer: self.outer_sigma,
        }
    }

    pub fn describe(&self) -> String {
        let cut = if self.rays_in_view < RAYS {
            format!(
                ", cut by the frame: {} of {RAYS} rays reach the rim",
                self.rays_in_view
            )
        } else {
            String::new()
        };
        format!(
            "centre ({:.1}, {:.1}) +- {:.2}, radii {:.1} +- {:.2} to {:.1} +- {:.2} px (outer edge: {} rays, rms {:.2} px{cut}; inner edge: {} rays, rms {:.2} px; from the mean of {} image(s))",
            self.center_x,
            self.center_y,
            self.center_sigma,
            self.inner_radius,
            self.inner_sigma,
            self.outer_radius,
            self.outer_sigma,
            self.outer_rays,
            self.outer_rms,
            self.inner_rays,
            self.inner_rms,
            self.frames
        )
    }
}

const RAYS: usize = 360;
/// Radial sampling step (px).
const STEP: f64 = 0.5;
/// Samples either side of a profile's derivative: 1 px each way.
const HALF_SPAN: usize = 2;
/// Rays that must agree on an edge before it is called one (a twelfth of the circle).
const MIN_AGREEING_RAYS: usize = 30;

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

    /// The per-pixel mean luma (0-255), row-major.
    pub fn mean(&self) -> Vec<f32> {
        let n = self.frames.max(1) as f64;
        self.sum.iter().map(|s| (s / n) as f32).collect()
    }

    /// The per-pixel temporal standard deviation of the luma, row-major.
    pub fn deviation(&self) -> Vec<f32> {
        let n = self.frames.max(1) as f64;
        self.sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| ((q / n - (s / n).powi(2)).max(0.0)).sqrt() as f32)
            .collect()
    }

    /// Finds the ring; the error says why none was found and what to give instead.
    pub fn estimate(&self) -> Result<RingEstimate, ImageError> {
        if self.frames == 0 {
            return Err(ImageError::Ring("no images".into()));
        }
        let mean = self.mean();
        let (w, h) = (self.width as usize, self.height as usize);
        let found = find_ring(&mean, w, h).map_err(|why| {
            ImageError::Ring(format!("no mirror ring found in the mean image: {why}"))
        })?;
        Ok(RingEstimate {
            width: self.width,
            height: self.height,
            center_x: found.center.0,
            center_y: found.center.1,
            inner_radius: found.inner_radius,
            outer_radius: found.outer_radius,
            outer_rms: found.outer_rms,
            inner_rms: found.inner_rms,
            outer_rays: found.outer_rays,
            inner_rays: found.inner_rays,
            rays_in_view: found.rays_in_view,
            center_sigma: found.center_sigma,
            outer_sigma: found.outer_sigma,
            inner_sigma: found.inner_sigma,
            frames: self.frames,
            deviation: self.deviation(),
            mean,
        })
    }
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
    let [d, e, f] = solve3(a)?;
    let (cx, cy) = (-d / 2.0, -e / 2.0);
    let r2 = cx * cx + cy * cy - f;
    (r2 > 0.0).then(|| (cx + mx, cy + my, r2.sqrt()))
}

/// Gaussian elimination with partial pivoting on a 3 x 4 augmented system.
fn solve3(mut a: [[f64; 4]; 3]) -> Option<[f64; 3]> {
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
    Some([a[0][3] / a[0][0], a[1][3] / a[1][1], a[2][3] / a[2][2]])
}

/// A circle (centre x, centre y, radius) and the points it was fitted to.
type FittedCircle = ((f64, f64, f64), Vec<(f64, f64)>);

/// Fits, then refits without points further than 3 MADs (at least 0.5 px) from the circle.
fn robust_circle(points: &[(f64, f64)]) -> Option<FittedCircle> {
    let mut kept = points.to_vec();
    let mut circle = fit_circle(&kept)?;
    for _ in 0..4 {
        let res: Vec<f64> = points
            .iter()
            .map(|p| ((p.0 - circle.0).hypot(p.1 - circle.1) - circle.2).abs())
            .collect();
        let mad = median(&res);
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

/// One-sigma uncertainties (centre: the larger axis; radius) of a circle fitted to `points`, from
/// the geometric residuals and the Jacobian of (centre x, centre y, radius): sigma^2 (J'J)^-1.
fn circle_sigmas(circle: (f64, f64, f64), points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len();
    if n <= 3 {
        return (f64::INFINITY, f64::INFINITY);
    }
    let mut jtj = [[0.0f64; 3]; 3];
    let mut ss = 0.0;
    for &(x, y) in points {
        let d = (x - circle.0).hypot(y - circle.1).max(1e-9);
        let j = [-(x - circle.0) / d, -(y - circle.1) / d, -1.0];
        for a in 0..3 {
            for b in 0..3 {
                jtj[a][b] += j[a] * j[b];
            }
        }
        ss += (d - circle.2).powi(2);
    }
    let sigma2 = ss / (n - 3) as f64;
    let column = |k: usize| {
        let mut a = [[0.0f64; 4]; 3];
        for r in 0..3 {
            a[r][..3].copy_from_slice(&jtj[r]);
            a[r][3] = if r == k { 1.0 } else { 0.0 };
        }
        solve3(a).map_or(f64::INFINITY, |x| x[k])
    };
    let (vx, vy, vr) = (column(0), column(1), column(2));
    ((sigma2 * vx.max(vy)).sqrt(), (sigma2 * vr).sqrt())
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get(s.len() / 2).copied().unwrap_or(0.0)
}

/// A 3 x 3 binomial blur ([1 2 1] each way), edges clamped: steadier derivatives along the rays.
fn blur(img: &[f32], w: usize, h: usize) -> Vec<f32> {
    let pass = |src: &[f32], dx: usize, dy: usize| {
        let mut out = vec![0.0f32; src.len()];
        for y in 0..h {
            for x in 0..w {
                let (xl, xr) = (x.saturating_sub(dx), (x + dx).min(w - 1));
                let (yu, yd) = (y.saturating_sub(dy), (y + dy).min(h - 1));
                out[y * w + x] =
                    0.25 * (src[yu * w + xl] + 2.0 * src[y * w + x] + src[yd * w + xr]);
            }
        }
        out
    };
    pass(&pass(img, 1, 0), 0, 1)
}

/// The common centre of the image's circular edges, by voting along gradient lines on a copy of
/// at most 512 columns. `None` when the image has no edges.
fn vote_centre(img: &[f32], w: usize, h: usize) -> Option<(f64, f64)> {
    let f = w.max(h).div_ceil(512).max(1);
    let (sw, sh) = (w / f, h / f);
    if sw < 16 || sh < 16 {
        return None;
    }
    let mut small = vec![0.0f32; sw * sh];
    for y in 0..sh * f {
        for x in 0..sw * f {
            small[(y / f) * sw + x / f] += img[y * w + x];
        }
    }
    let small = blur(&small, sw, sh);
    let mut grads = Vec::with_capacity(sw * sh);
    for y in 1..sh - 1 {
        for x in 1..sw - 1 {
            let p = |xx: usize, yy: usize| small[yy * sw + xx];
            let gx = p(x + 1, y - 1) + 2.0 * p(x + 1, y) + p(x + 1, y + 1)
                - p(x - 1, y - 1)
                - 2.0 * p(x - 1, y)
                - p(x - 1, y + 1);
            let gy = p(x - 1, y + 1) + 2.0 * p(x, y + 1) + p(x + 1, y + 1)
                - p(x - 1, y - 1)
                - 2.0 * p(x, y - 1)
                - p(x + 1, y - 1);
            grads.push((x, y, gx, gy, gx.hypot(gy)));
        }
    }
    let mut mags: Vec<f32> = grads.iter().map(|g| g.4).collect();
    mags.sort_by(f32::total_cmp);
    // The strongest tenth of the edges, and none that is only noise.
    let threshold = mags[mags.len() * 9 / 10]
        .max(1e-3 * mags[mags.len() - 1])
        .max(1e-6);
    let (r_min, r_max) = (0.05 * sw.min(sh) as f32, 0.6 * sw.max(sh) as f32);
    let mut votes = vec![0.0f32; sw * sh];
    for &(x, y, gx, gy, m) in &grads {
        if m < threshold {
            continue;
        }
        let (ux, uy) = (gx / m, gy / m);
        for sign in [-1.0f32, 1.0] {
            let mut t = r_min;
            while t < r_max {
                let vx = x as f32 + 0.5 + sign * t * ux;
                let vy = y as f32 + 0.5 + sign * t * uy;
                if vx < 0.0 || vy < 0.0 || vx >= sw as f32 || vy >= sh as f32 {
                    break;
                }
                votes[vy as usize * sw + vx as usize] += 1.0;
                t += 1.0;
            }
        }
    }
    let votes = blur(&blur(&votes, sw, sh), sw, sh);
    let (best, _) = votes.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    Some((
        ((best % sw) as f64 + 0.5) * f as f64,
        ((best / sw) as f64 + 0.5) * f as f64,
    ))
}

/// One ray's luma steps: (radius in px, derivative over 1 px; negative where the luma falls
/// outwards). Samples past the image end the ray; `reach` is how far it stayed inside (px).
struct Ray {
    dx: f64,
    dy: f64,
    steps: Vec<(f64, f32)>,
    reach: f64,
}

fn trace_rays(img: &[f32], w: usize, h: usize, centre: (f64, f64)) -> Vec<Ray> {
    let max_r = (w as f64).hypot(h as f64);
    let samples = (max_r / STEP) as usize;
    (0..RAYS)
        .map(|k| {
            let a = k as f64 * 2.0 * std::f64::consts::PI / RAYS as f64;
            let (dx, dy) = (a.cos(), a.sin());
            let profile: Vec<f32> = (0..samples)
                .map_while(|i| {
                    let r = i as f64 * STEP;
                    bilinear(img, w, h, centre.0 + dx * r, centre.1 + dy * r)
                })
                .collect();
            let reach = profile.len() as f64 * STEP;
            let d: Vec<f32> = (HALF_SPAN..profile.len().saturating_sub(HALF_SPAN))
                .map(|i| profile[i + HALF_SPAN] - profile[i - HALF_SPAN])
                .collect();
            let strongest = d.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            // A step counts where it is a local extreme of the derivative and at least a fifth of
            // the ray's strongest (and more than noise: 3 grey levels over 2 px).
            let floor = (0.2 * strongest).max(3.0);
            let mut steps = Vec::new();
            for i in 2..d.len().saturating_sub(2) {
                let v = d[i].abs();
                if v >= floor && (i - 2..=i + 2).all(|j| d[j].abs() <= v) {
                    // Sub-sample by a parabola through the neighbours.
                    let (l, c, r) = (d[i - 1].abs(), v, d[i + 1].abs());
                    let denom = l - 2.0 * c + r;
                    let frac = if denom.abs() > 1e-9 {
                        (0.5 * (l - r) / denom).clamp(-0.5, 0.5)
                    } else {
                        0.0
                    };
                    let radius = (i + HALF_SPAN) as f64 * STEP + f64::from(frac) * STEP;
                    steps.push((radius, d[i]));
                }
            }
            Ray {
                dx,
                dy,
                steps,
                reach,
            }
        })
        .collect()
}

/// The radius (1 px bins, between `lo` and `hi`) where the most rays that reach it have a step of
/// the given sign within 2 px, as a share of those rays (rays counted at least `floor`, so that a
/// few rays in a corner do not win), that share and the rays. Of several near-best radii, the
/// outermost or the innermost: the rim lies outside every edge of the scene it reflects, the
/// camera's reflection inside them.
fn agreed_radius(
    rays: &[Ray],
    falling: bool,
    (lo, hi): (f64, f64),
    floor: usize,
    outermost: bool,
) -> Option<(f64, f64, usize)> {
    let bins = hi.ceil() as usize + 3;
    let mut count = vec![0usize; bins];
    let mut valid = vec![0usize; bins];
    for ray in rays {
        let mut hit = vec![false; bins];
        for &(r, d) in &ray.steps {
            if (d < 0.0) == falling && d != 0.0 {
                let b = r.round() as i64;
                for bb in (b - 2).max(0)..=(b + 2) {
                    if let Some(x) = hit.get_mut(bb as usize) {
                        *x = true;
                    }
                }
            }
        }
        for b in 0..bins {
            if (b as f64 + 3.0) <= ray.reach {
                valid[b] += 1;
                count[b] += usize::from(hit[b]);
            }
        }
    }
    let score = |b: usize| count[b] as f64 / valid[b].max(floor) as f64;
    let range = (lo.floor().max(1.0) as usize)..(hi.ceil() as usize).min(bins);
    let best = range.clone().map(score).fold(0.0, f64::max);
    if best <= 0.0 {
        return None;
    }
    let near_best = range.filter(|&b| score(b) >= 0.9 * best);
    let b = if outermost {
        near_best.max()?
    } else {
        near_best.min()?
    };
    // The bin's neighbours may score the same: take the middle of its run.
    let (mut first, mut last) = (b, b);
    while first > 0 && score(first - 1) >= score(b) {
        first -= 1;
    }
    while last + 1 < bins && score(last + 1) >= score(b) {
        last += 1;
    }
    Some(((first + last) as f64 / 2.0, score(b), count[b]))
}

/// On each ray, the step of the given sign nearest in strength-weighted terms to `radius` (within
/// `window` px): its point in the image, and its distance from the centre.
fn steps_near(
    rays: &[Ray],
    centre: (f64, f64),
    falling: bool,
    radius: f64,
    window: f64,
) -> Vec<(f64, f64, f64)> {
    rays.iter()
        .filter_map(|ray| {
            ray.steps
                .iter()
                .filter(|(r, d)| (d < &0.0) == falling && (r - radius).abs() <= window)
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .map(|&(r, _)| (centre.0 + ray.dx * r, centre.1 + ray.dy * r, r))
        })
        .collect()
}

struct Found {
    center: (f64, f64),
    inner_radius: f64,
    outer_radius: f64,
    outer_rms: f64,
    inner_rms: f64,
    outer_rays: usize,
    inner_rays: usize,
    rays_in_view: usize,
    center_sigma: f64,
    outer_sigma: f64,
    inner_sigma: f64,
}

/// Says what to do when the images show no ring.
const NO_RIM: &str = "the mirror may fill the frame, with no rim in view: give the ring with --center CX,CY --radii INNER,OUTER (`omniloc calibrate --rrd` writes the mean image to read it from)";

fn find_ring(mean: &[f32], w: usize, h: usize) -> Result<Found, String> {
    let (lo, hi) = mean
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    if hi - lo < 8.0 {
        return Err(format!("it is flat (luma {lo:.0} to {hi:.0}); {NO_RIM}"));
    }
    let img = blur(mean, w, h);
    let mut centre = vote_centre(&img, w, h).ok_or_else(|| format!("no edges; {NO_RIM}"))?;
    let min_side = w.min(h) as f64;
    let max_r = 0.6 * w.max(h) as f64 + 0.5 * min_side;
    let mut radius = None;
    let mut outer = None;
    for pass in 0..3 {
        let rays = trace_rays(&img, w, h, centre);
        let guess = match radius {
            Some(r) => r,
            None => {
                let (r, share, count) =
                    agreed_radius(&rays, true, (0.15 * min_side, max_r), 120, true).ok_or_else(
                        || {
                            format!(
                                "no edge falls outwards around ({:.0}, {:.0}); {NO_RIM}",
                                centre.0, centre.1
                            )
                        },
                    )?;
                if count < MIN_AGREEING_RAYS || share < 0.25 {
                    return Err(format!(
                        "no circular rim: the best edge (radius {r:.0} px around ({:.0}, {:.0})) is seen on {count} rays ({:.0} % of those that reach it); {NO_RIM}",
                        centre.0,
                        centre.1,
                        100.0 * share
                    ));
                }
                r
            }
        };
        let window = if pass == 0 { 6.0 } else { 3.0 };
        let points: Vec<(f64, f64)> = steps_near(&rays, centre, true, guess, window)
            .into_iter()
            .map(|(x, y, _)| (x, y))
            .collect();
        if points.len() < MIN_AGREEING_RAYS {
            return Err(format!(
                "only {} of {RAYS} rays find the outer edge near radius {guess:.0} px; {NO_RIM}",
                points.len()
            ));
        }
        let (circle, kept) = robust_circle(&points).ok_or("the outer edge points fit no circle")?;
        let in_view = rays.iter().filter(|r| r.reach >= circle.2 + 3.0).count();
        outer = Some((circle, kept, in_view));
        centre = (circle.0, circle.1);
        radius = Some(circle.2);
    }
    let (circle, kept, rays_in_view) = outer.ok_or("no ring")?;
    let (ox, oy, or) = circle;
    let outer_rms = (kept
        .iter()
        .map(|p| ((p.0 - ox).hypot(p.1 - oy) - or).powi(2))
        .sum::<f64>()
        / kept.len() as f64)
        .sqrt();
    if outer_rms > 3.0 {
        return Err(format!(
            "the outer edge is no circle (rms {outer_rms:.1} px from the best one); {NO_RIM}"
        ));
    }
    if or < 0.15 * min_side {
        return Err(format!(
            "the ring found (radius {or:.1} px) is too small for a {w}x{h} image; {NO_RIM}"
        ));
    }
    let (center_sigma, outer_sigma) = circle_sigmas(circle, &kept);

    // The inner edge: where the camera's own reflection, dark, ends and the scene begins, so the
    // luma rises outwards (inside the reflection a lens may shine: VMR's bright centre falls off
    // at a quarter of the reflection's radius). A bright mount falls instead: that sign only where
    // too few rays rise.
    let rays = trace_rays(&img, w, h, (ox, oy));
    let (lo_r, hi_r) = (0.04 * or, 0.75 * or);
    let edge = |falling: bool| {
        agreed_radius(&rays, falling, (lo_r, hi_r), 1, false)
            .map(|(r, _, count)| (falling, r, count))
            .filter(|&(_, _, count)| count >= RAYS / 4)
    };
    let Some((falling, guess, _)) = edge(false).or_else(|| edge(true)) else {
        return Err(format!(
            "the inner edge (the camera's reflection or the mount) is seen on fewer than {} of {RAYS} rays",
            RAYS / 4
        ));
    };
    // A reflection a little off the rim's centre (a camera not quite on the mirror's axis) is
    // seen at radii that vary around the ring: the window grows with the radius.
    let dist: Vec<f64> = steps_near(&rays, (ox, oy), falling, guess, (0.04 * guess).max(5.0))
        .into_iter()
        .map(|(_, _, r)| r)
        .collect();
    let ir0 = median(&dist);
    let mad = median(&dist.iter().map(|d| (d - ir0).abs()).collect::<Vec<_>>());
    let inner_kept: Vec<f64> = dist
        .iter()
        .copied()
        .filter(|d| (d - ir0).abs() <= (3.0 * 1.4826 * mad).max(0.5))
        .collect();
    let ir = inner_kept.iter().sum::<f64>() / inner_kept.len() as f64;
    let inner_rms =
        (inner_kept.iter().map(|d| (d - ir).powi(2)).sum::<f64>() / inner_kept.len() as f64).sqrt();
    if !(ir > 0.0 && ir < or) {
        return Err(format!(
            "an inner radius {ir:.1} not inside the outer {or:.1}"
        ));
    }
    Ok(Found {
        center: (ox, oy),
        inner_radius: ir,
        outer_radius: or,
        outer_rms,
        inner_rms,
        outer_rays: kept.len(),
        inner_rays: inner_kept.len(),
        rays_in_view,
        center_sigma,
        outer_sigma,
        inner_sigma: inner_rms / (inner_kept.len() as f64).sqrt(),
    })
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
        // A flat mean: no ring, and the message says what to give instead.
        let why = stats.estimate().unwrap_err().to_string();
        assert!(
            why.contains("no mirror ring found") && why.contains("--center"),
            "{why}"
        );
        assert!(stats
            .add(&RgbImage::new(32, 32))
            .unwrap_err()
            .to_string()
            .contains("32x32"));
    }

    /// One rendered mirror image: the camera's dark reflection inside `inner`, a textured scene
    /// out to `outer`, a dark housing with a brighter band beyond it, sensor noise; 2 x 2
    /// supersampled so that the edges are anti-aliased as a lens makes them.
    fn mirror_image(
        w: u32,
        h: u32,
        cx: f64,
        cy: f64,
        inner: f64,
        outer: f64,
        seed: u64,
    ) -> RgbImage {
        let mut state = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut noise = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 6.0
        };
        let shade = |x: f64, y: f64| {
            let (dx, dy) = (x - cx, y - cy);
            let (r, a) = (dx.hypot(dy), dy.atan2(dx));
            if r < inner {
                18.0
            } else if r <= outer {
                // The world's verticals run radially; a lamp and a floor make rings of their own.
                let walls = if (a * 9.0 + seed as f64).sin() > 0.3 {
                    70.0
                } else {
                    0.0
                };
                let floor = if r < inner + 0.3 * (outer - inner) {
                    -40.0
                } else {
                    0.0
                };
                140.0 + walls + floor + 25.0 * (r / 13.0).sin()
            } else if r < outer + 0.08 * outer {
                10.0
            } else {
                90.0
            }
        };
        RgbImage::from_fn(w, h, |x, y| {
            let mut v = 0.0;
            for (ox, oy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                v += shade(f64::from(x) + ox, f64::from(y) + oy) / 4.0;
            }
            let g = (v + noise()).clamp(0.0, 255.0) as u8;
            image::Rgb([g, g, g])
        })
    }

    #[test]
    fn rings_are_found_in_one_image_of_any_size_off_centre_or_cut_by_the_frame() {
        // (width, height, centre x, centre y, inner, outer)
        let cameras = [
            (320, 240, 160.0, 120.0, 29.0, 115.0),
            (640, 480, 326.0, 247.0, 53.0, 223.0),
            (640, 480, 300.5, 260.0, 60.0, 200.0),
            // Cut by the top and bottom of the frame, as the VMR set's mirror is.
            (1024, 768, 517.4, 384.6, 80.0, 452.0),
            // Cut on one side only, far off-centre.
            (800, 600, 330.0, 330.0, 50.0, 300.0),
            (2048, 1536, 1010.0, 770.0, 160.0, 700.0),
        ];
        for (k, (w, h, cx, cy, inner, outer)) in cameras.into_iter().enumerate() {
            let mut stats = RingStats::new(w, h);
            stats
                .add(&mirror_image(w, h, cx, cy, inner, outer, k as u64))
                .unwrap();
            let found = stats.estimate().unwrap_or_else(|e| panic!("{w}x{h}: {e}"));
            let what = format!("{w}x{h} ({cx}, {cy}) {inner}-{outer}: {}", found.describe());
            assert!(
                (found.center_x - cx).abs() <= 1.0 && (found.center_y - cy).abs() <= 1.0,
                "{what}"
            );
            assert!((found.outer_radius - outer).abs() <= 1.0, "{what}");
            assert!((found.inner_radius - inner).abs() <= 1.5, "{what}");
            assert!(found.outer_rms < 0.5 && found.center_sigma < 0.2, "{what}");
            let cut = (cy - outer < 0.0) || (cy + outer > f64::from(h));
            assert_eq!(found.rays_in_view < RAYS, cut, "{what}");
        }
    }

    #[test]
    fn a_mirror_that_fills_the_frame_says_so_in_one_line() {
        // The rim outside the image on every side: no edge falls outwards around the centre.
        let mut stats = RingStats::new(320, 240);
        stats
            .add(&mirror_image(320, 240, 160.0, 120.0, 30.0, 260.0, 3))
            .unwrap();
        let why = stats.estimate().unwrap_err().to_string();
        assert!(
            why.contains("no rim in view") && why.contains("--center") && !why.contains('\n'),
            "{why}"
        );
    }
}
