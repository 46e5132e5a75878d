//! The visual compass (Horst and Moeller): panoramas reduced to small edge images, a query compared
//! with every map image at every column shift by the normalised sum of absolute differences
//! (e-NSAD); the best (image, shift) gives position and heading. The same edge images give every
//! other method its heading: a per-image column signature (row bands averaged), circularly
//! cross-correlated with the matched map image's.
//!
//! Turning the robot by `d` shifts the panorama by `-d W / 2 pi` columns
//! ([`crate::image::unwarp`]), so a query that matches map image `m` best when shifted by `s`
//! columns (`query[c] ~ map[c + s]`) looks along `heading(m) + 2 pi s / W`.

use crate::image::Panorama;

/// Edge image size: 32 x 128 (2.8 degrees per column), 4 KB per map image as bytes.
pub const ROWS: usize = 32;
pub const COLUMNS: usize = 128;
/// Row bands of the heading signature (BANDS x COLUMNS values).
pub const BANDS: usize = 4;
pub const EDGE_LEN: usize = ROWS * COLUMNS;
pub const SIGNATURE_LEN: usize = BANDS * COLUMNS;

/// The panorama box-averaged to ROWS x COLUMNS, then its gradient magnitude (columns wrap
/// around), scaled so the strongest edge is 255.
pub fn edge_image(p: &Panorama) -> Vec<u8> {
    let mut small = vec![0f32; EDGE_LEN];
    let mut count = vec![0f32; EDGE_LEN];
    // Which small column each panorama column falls in, worked out once, not per pixel.
    let small_column: Vec<usize> = (0..p.columns)
        .map(|c| c * COLUMNS / p.columns.max(1))
        .collect();
    for r in 0..p.rows {
        let sr = r * ROWS / p.rows.max(1);
        let (sums, counts) = (
            &mut small[sr * COLUMNS..(sr + 1) * COLUMNS],
            &mut count[sr * COLUMNS..(sr + 1) * COLUMNS],
        );
        for (&sc, v) in small_column.iter().zip(&p.data[r * p.columns..]) {
            sums[sc] += v;
            counts[sc] += 1.0;
        }
    }
    for (v, n) in small.iter_mut().zip(&count) {
        *v /= n.max(1.0);
    }
    let at = |r: usize, c: usize| small[r * COLUMNS + c % COLUMNS];
    let mut edges = vec![0f32; EDGE_LEN];
    for r in 0..ROWS {
        for c in 0..COLUMNS {
            let gx = at(r, c + 1) - at(r, c + COLUMNS - 1);
            let gy = at((r + 1).min(ROWS - 1), c) - at(r.saturating_sub(1), c);
            edges[r * COLUMNS + c] = (gx * gx + gy * gy).sqrt();
        }
    }
    let top = edges.iter().copied().fold(0f32, f32::max).max(1e-9);
    edges
        .iter()
        .map(|e| (e / top * 255.0).round() as u8)
        .collect()
}

/// Column signature of an edge image: row bands averaged, mean removed, unit length.
pub fn signature(edges: &[u8]) -> Vec<f32> {
    let per_band = ROWS / BANDS;
    let mut s = vec![0f32; SIGNATURE_LEN];
    for r in 0..ROWS {
        let b = (r / per_band).min(BANDS - 1);
        for c in 0..COLUMNS {
            s[b * COLUMNS + c] += f32::from(edges[r * COLUMNS + c]) / per_band as f32;
        }
    }
    for b in 0..BANDS {
        let band = &mut s[b * COLUMNS..(b + 1) * COLUMNS];
        let m = band.iter().sum::<f32>() / COLUMNS as f32;
        band.iter_mut().for_each(|v| *v -= m);
    }
    crate::descriptor::l2_normalise(&mut s);
    s
}

/// The column shift `s` (fractional, in (-COLUMNS/2, COLUMNS/2]) with `query[c] ~ map[c + s]`:
/// the peak of the circular cross-correlation, refined by a parabola through its neighbours.
pub fn heading_shift(query: &[f32], map: &[f32]) -> f64 {
    let corr: Vec<f32> = (0..COLUMNS)
        .map(|s| {
            (0..BANDS)
                .map(|b| {
                    let q = &query[b * COLUMNS..(b + 1) * COLUMNS];
                    let m = &map[b * COLUMNS..(b + 1) * COLUMNS];
                    (0..COLUMNS)
                        .map(|c| q[c] * m[(c + s) % COLUMNS])
                        .sum::<f32>()
                })
                .sum()
        })
        .collect();
    let best = (0..COLUMNS).fold(0, |b, s| if corr[s] > corr[b] { s } else { b });
    let (l, c, r) = (
        f64::from(corr[(best + COLUMNS - 1) % COLUMNS]),
        f64::from(corr[best]),
        f64::from(corr[(best + 1) % COLUMNS]),
    );
    let denom = l - 2.0 * c + r;
    let frac = if denom.abs() > 1e-12 {
        (0.5 * (l - r) / denom).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let s = best as f64 + frac;
    if s > COLUMNS as f64 / 2.0 {
        s - COLUMNS as f64
    } else {
        s
    }
}

/// Radians the robot is turned from the map image, given the column shift.
pub fn shift_to_radians(shift: f64) -> f64 {
    2.0 * std::f64::consts::PI * shift / COLUMNS as f64
}

/// e-NSAD of the query against a map edge image shifted by `shift` columns:
/// `sum |q[c] - m[c + shift]| / sum (q[c] + m[c + shift])` (0: identical, 1: disjoint edges).
pub fn nsad(query: &[u8], map: &[u8], shift: usize) -> f64 {
    let (mut diff, mut sum) = (0u32, 0u32);
    for r in 0..ROWS {
        let q = &query[r * COLUMNS..(r + 1) * COLUMNS];
        let m = &map[r * COLUMNS..(r + 1) * COLUMNS];
        for c in 0..COLUMNS {
            let (a, b) = (u32::from(q[c]), u32::from(m[(c + shift) % COLUMNS]));
            diff += a.abs_diff(b);
            sum += a + b;
        }
    }
    f64::from(diff) / f64::from(sum.max(1))
}

/// The map image and shift with the lowest e-NSAD: (image, shift in columns, e-NSAD).
pub fn best_match(query: &[u8], map_edges: &[u8]) -> Option<(usize, f64, f64)> {
    let mut best: Option<(usize, usize, f64)> = None;
    for (i, m) in map_edges.chunks_exact(EDGE_LEN).enumerate() {
        for s in 0..COLUMNS {
            let d = nsad(query, m, s);
            if best.is_none_or(|b| d < b.2) {
                best = Some((i, s, d));
            }
        }
    }
    best.map(|(i, s, d)| {
        let s = if s > COLUMNS / 2 {
            s as f64 - COLUMNS as f64
        } else {
            s as f64
        };
        (i, s, d)
    })
}

/// How the panorama's columns follow the robot's turns: the column shift between consecutive
/// frames (their heading signatures' circular correlation, this module) against the true
/// heading change, as a slope through the origin. 1 means the columns run with the calibration's
/// direction; -1 a mirrored image. The first column's absolute direction (where the robot's
/// forward appears) does not show in turning, so this checks the axis, not the offset.
#[derive(Debug, Clone, PartialEq)]
pub struct TurnCheck {
    pub pairs: usize,
    pub slope: f64,
    /// Share of the shifts' variance the slope explains.
    pub r2: f64,
}

/// Pairs of consecutive frames (JPEGs) with the true heading change between them (rad); pairs
/// turning less than 2 or more than 60 degrees say little and are left out. `None` with fewer than
/// 5 usable pairs.
pub fn check_turning(
    pairs: &[(Vec<u8>, Vec<u8>, f64)],
    calibration: &crate::cold::Calibration,
) -> Option<TurnCheck> {
    let unwarper =
        crate::image::Unwarper::new(calibration, crate::image::PanoramaSize::default()).ok()?;
    let signature = |j: &[u8]| -> Option<Vec<f32>> {
        let img = crate::image::decode_grey(j).ok()?;
        let pano = unwarper.unwarp_grey(&img).ok()?;
        Some(signature(&edge_image(&pano)))
    };
    let xy: Vec<(f64, f64)> = pairs
        .iter()
        .filter(|p| (2f64.to_radians()..60f64.to_radians()).contains(&p.2.abs()))
        .filter_map(|(a, b, turn)| {
            let (sa, sb) = (signature(a)?, signature(b)?);
            Some((*turn, shift_to_radians(heading_shift(&sb, &sa))))
        })
        .collect();
    if xy.len() < 5 {
        return None;
    }
    let sxx: f64 = xy.iter().map(|p| p.0 * p.0).sum();
    let sxy: f64 = xy.iter().map(|p| p.0 * p.1).sum();
    let syy: f64 = xy.iter().map(|p| p.1 * p.1).sum();
    let slope = sxy / sxx.max(1e-12);
    let residual: f64 = xy.iter().map(|p| (p.1 - slope * p.0).powi(2)).sum();
    Some(TurnCheck {
        pairs: xy.len(),
        slope,
        r2: 1.0 - residual / syy.max(1e-12),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(waves: f32) -> Panorama {
        let mut p = Panorama::new(64, 256);
        for r in 0..64 {
            for c in 0..256 {
                let x = c as f32 / 256.0 * std::f32::consts::TAU;
                p.data[r * 256 + c] = 0.5
                    + 0.3 * (waves * x).sin() * (r as f32 / 20.0).cos()
                    + if (40..60).contains(&c) { 0.2 } else { 0.0 };
            }
        }
        p
    }

    #[test]
    fn a_turned_robot_is_found_turned() {
        let p = scene(3.0);
        // Turning by d shifts the panorama by -d W / 2 pi columns: 16 of 256 columns is 22.5 degrees.
        let turned = p.shifted(-16);
        let (qe, me) = (edge_image(&turned), edge_image(&p));
        let d = shift_to_radians(heading_shift(&signature(&qe), &signature(&me))).to_degrees();
        assert!((d - 22.5).abs() < 1.5, "{d}");
        let (i, s, v) = best_match(&qe, &[edge_image(&scene(5.0)), me.clone()].concat()).unwrap();
        assert_eq!(i, 1);
        assert!((shift_to_radians(s).to_degrees() - 22.5).abs() < 3.0, "{s}");
        assert!(v < 0.05, "{v}");
        assert_eq!(nsad(&me, &me, 0), 0.0);
    }
}
