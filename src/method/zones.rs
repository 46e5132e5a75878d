//! The high layer of the map: zones and their representatives.
//!
//! Zones come from the logged room labels, or from spectral clustering of the descriptors
//! (Ng, Jordan and Weiss 2001): a Gaussian affinity `exp(-d^2 / (2 sigma^2))` between descriptors,
//! with `sigma` the median distance between distinct training descriptors (the bandwidth rule, so
//! the affinity needs no tuning per descriptor), the normalised affinity `D^-1/2 W D^-1/2` (the
//! complement of the normalised Laplacian), its `k` leading eigenvectors (faer), rows scaled to
//! unit length, then k-means (linfa) with seeded restarts. `spectral:auto` tries every `k` in
//! 2..=15 and keeps the best mean silhouette of the descriptors (linfa). Written by hand here:
//! the affinity, the embedding and the glue; linfa has no spectral clustering.
//!
//! A test image's true zone is its room for room zones, and the zone of the map image nearest to
//! it in position for clustered zones ([`Zones::true_zone`]).

use std::fmt;
use std::str::FromStr;

use faer::{Mat, Side};
use linfa::prelude::*;
use linfa_clustering::KMeans;
use ndarray::{Array1, Array2, ArrayView2, Axis};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::cold::Pose2;

#[derive(Debug, thiserror::Error)]
pub enum ZoneError {
    #[error("zones {0}")]
    Params(String),
    #[error("spectral clustering: {0}")]
    Spectral(String),
    #[error("zone {zone} is empty: no training image belongs to it")]
    Empty { zone: String },
}

/// How the training images are grouped into zones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ZoneMethod {
    /// One zone per logged room label.
    Rooms,
    /// Spectral clustering into `clusters` zones; `None` picks 2..=15 by silhouette.
    Spectral { clusters: Option<usize> },
}

impl fmt::Display for ZoneMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ZoneMethod::Rooms => write!(f, "rooms"),
            ZoneMethod::Spectral { clusters: None } => write!(f, "spectral:auto"),
            ZoneMethod::Spectral { clusters: Some(k) } => write!(f, "spectral:{k}"),
        }
    }
}

impl FromStr for ZoneMethod {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rooms" => Ok(ZoneMethod::Rooms),
            "spectral:auto" => Ok(ZoneMethod::Spectral { clusters: None }),
            _ => {
                let k = s
                    .strip_prefix("spectral:")
                    .and_then(|k| k.parse::<usize>().ok())
                    .ok_or_else(|| format!("{s:?}: expected rooms, spectral:N or spectral:auto"))?;
                if k < 2 {
                    return Err(format!("{s:?}: spectral clustering needs at least 2 zones"));
                }
                Ok(ZoneMethod::Spectral { clusters: Some(k) })
            }
        }
    }
}

/// The numbers of clusters `spectral:auto` tries.
pub const AUTO_RANGE: std::ops::RangeInclusive<usize> = 2..=15;

/// The zones of a map.
#[derive(Debug, Clone, PartialEq)]
pub struct Zones {
    pub method: ZoneMethod,
    /// Zone names: room labels, or Z1..ZN in order of first appearance along the training path.
    pub names: Vec<String>,
    /// Zone of each training image.
    pub assignment: Vec<usize>,
    /// Mean descriptor per zone (zones x length): the high layer.
    pub representatives: Array2<f32>,
    /// (number of clusters, mean silhouette of the descriptors) for every number tried.
    pub silhouettes: Vec<(usize, f64)>,
    /// The spectral bandwidth (sigma) used, when clustered.
    pub bandwidth: Option<f64>,
}

impl Zones {
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The zone a test image truly belongs to: its room (room zones), or the zone of the map image
    /// nearest in position (clustered zones). None when its room is not a zone of the map.
    pub fn true_zone(&self, room: &str, pose: &Pose2, map_poses: &[Pose2]) -> Option<usize> {
        match self.method {
            ZoneMethod::Rooms => self.index(room),
            ZoneMethod::Spectral { .. } => map_poses
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.distance(pose).total_cmp(&b.1.distance(pose)))
                .map(|(i, _)| self.assignment[i]),
        }
    }

    /// Sizes of every zone.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![0; self.len()];
        for &z in &self.assignment {
            s[z] += 1;
        }
        s
    }
}

/// Groups the training images (`descriptors`, one row each, with their `rooms`) into zones.
pub fn fit_zones(
    method: ZoneMethod,
    descriptors: ArrayView2<f32>,
    rooms: &[String],
    seed: u64,
) -> Result<Zones, ZoneError> {
    let n = descriptors.nrows();
    let (names, assignment, silhouettes, bandwidth) = match method {
        ZoneMethod::Rooms => {
            let (names, assignment) = room_zones(rooms)?;
            let s = if names.len() >= 2 {
                vec![(names.len(), silhouette(descriptors, &assignment))]
            } else {
                vec![]
            };
            (names, assignment, s, None)
        }
        ZoneMethod::Spectral { clusters } => {
            let ks: Vec<usize> = match clusters {
                Some(k) => vec![k],
                None => AUTO_RANGE.filter(|k| *k < n).collect(),
            };
            let kmax = *ks.iter().max().unwrap_or(&2);
            if kmax >= n || ks.is_empty() {
                return Err(ZoneError::Params(format!(
                    "spectral:{}: more zones than the {n} training images allow (at most {})",
                    clusters.map_or("auto".to_string(), |k| k.to_string()),
                    n.saturating_sub(1)
                )));
            }
            let (embedding, sigma) = spectral_embedding(descriptors, kmax)?;
            let mut best: Option<(f64, Vec<usize>)> = None;
            let mut silhouettes = Vec::new();
            for &k in &ks {
                let labels = cluster_embedding(&embedding, k, seed)?;
                let s = silhouette(descriptors, &labels);
                silhouettes.push((k, s));
                if best.as_ref().is_none_or(|b| s > b.0) {
                    best = Some((s, labels));
                }
            }
            let labels = best.map(|b| b.1).unwrap_or_default();
            let (names, assignment) = name_by_first_appearance(&labels);
            (names, assignment, silhouettes, Some(sigma))
        }
    };
    Zones::from_assignment(
        method,
        names,
        assignment,
        descriptors,
        silhouettes,
        bandwidth,
    )
}

impl Zones {
    /// Zones of given names and membership, their representatives the mean descriptor of each
    /// (what `map update` uses to keep a map's zones while images come and go).
    pub fn from_assignment(
        method: ZoneMethod,
        names: Vec<String>,
        assignment: Vec<usize>,
        descriptors: ArrayView2<f32>,
        silhouettes: Vec<(usize, f64)>,
        bandwidth: Option<f64>,
    ) -> Result<Zones, ZoneError> {
        let k = names.len();
        let mut sums = Array2::<f64>::zeros((k, descriptors.ncols()));
        let mut counts = vec![0usize; k];
        for (row, &z) in descriptors.outer_iter().zip(&assignment) {
            sums.row_mut(z)
                .zip_mut_with(&row, |s, v| *s += f64::from(*v));
            counts[z] += 1;
        }
        if let Some(z) = counts.iter().position(|c| *c == 0) {
            return Err(ZoneError::Empty {
                zone: names[z].clone(),
            });
        }
        let representatives = Array2::from_shape_fn(sums.dim(), |(z, j)| {
            (sums[[z, j]] / counts[z] as f64) as f32
        });
        Ok(Zones {
            method,
            names,
            assignment,
            representatives,
            silhouettes,
            bandwidth,
        })
    }
}

/// One zone per room label, in name order, and the zone of each image.
pub fn room_zones(rooms: &[String]) -> Result<(Vec<String>, Vec<usize>), ZoneError> {
    let unlabelled = rooms.iter().filter(|r| r.is_empty()).count();
    if unlabelled > 0 {
        return Err(ZoneError::Params(format!(
            "by rooms: {unlabelled} of {} training images have no room (a recording ingested without a floor plan, or poses outside it); zone by spectral clustering instead",
            rooms.len()
        )));
    }
    let mut names: Vec<String> = rooms.to_vec();
    names.sort();
    names.dedup();
    let assignment = rooms
        .iter()
        .map(|r| names.binary_search(r).unwrap_or(0))
        .collect::<Vec<_>>();
    Ok((names, assignment))
}

fn name_by_first_appearance(labels: &[usize]) -> (Vec<String>, Vec<usize>) {
    let mut order: Vec<usize> = Vec::new();
    for &l in labels {
        if !order.contains(&l) {
            order.push(l);
        }
    }
    let assignment = labels
        .iter()
        .map(|l| order.iter().position(|o| o == l).unwrap_or(0))
        .collect();
    let names = (1..=order.len()).map(|i| format!("Z{i}")).collect();
    (names, assignment)
}

/// Squared Euclidean distances between all rows.
fn pairwise_sq(x: ArrayView2<f32>) -> Array2<f64> {
    let xf = x.mapv(f64::from);
    let g = xf.dot(&xf.t());
    let n = x.nrows();
    Array2::from_shape_fn((n, n), |(i, j)| {
        (g[[i, i]] + g[[j, j]] - 2.0 * g[[i, j]]).max(0.0)
    })
}

/// The Gaussian affinity with the median-distance bandwidth; returns it and sigma.
pub fn affinity(x: ArrayView2<f32>) -> (Array2<f64>, f64) {
    let d2 = pairwise_sq(x);
    let n = x.nrows();
    let mut dists: Vec<f64> = Vec::with_capacity(n * (n - 1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            dists.push(d2[[i, j]].sqrt());
        }
    }
    dists.sort_by(f64::total_cmp);
    let sigma = dists.get(dists.len() / 2).copied().unwrap_or(1.0).max(1e-9);
    let w = Array2::from_shape_fn((n, n), |(i, j)| {
        if i == j {
            0.0
        } else {
            (-d2[[i, j]] / (2.0 * sigma * sigma)).exp()
        }
    });
    (w, sigma)
}

/// The `k` leading eigenvectors of the normalised affinity, rows scaled to unit length.
fn spectral_embedding(x: ArrayView2<f32>, k: usize) -> Result<(Array2<f64>, f64), ZoneError> {
    let (w, sigma) = affinity(x);
    let n = w.nrows();
    let d: Vec<f64> = w
        .sum_axis(Axis(1))
        .iter()
        .map(|s| 1.0 / s.max(1e-300).sqrt())
        .collect();
    let m = Mat::<f64>::from_fn(n, n, |i, j| d[i] * w[[i, j]] * d[j]);
    let eig = m
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ZoneError::Spectral(format!("eigendecomposition failed: {e:?}")))?;
    let u = eig.U();
    // Eigenvalues ascend: the leading ones are the last columns. Each column's sign is fixed
    // (largest entry positive) so the embedding does not depend on the solver's sign choice.
    let mut emb = Array2::<f64>::zeros((n, k));
    for c in 0..k {
        let col = n - 1 - c;
        let (mut big, mut sign) = (0.0f64, 1.0);
        for i in 0..n {
            let v = u[(i, col)];
            if v.abs() > big {
                big = v.abs();
                sign = v.signum();
            }
        }
        for i in 0..n {
            emb[[i, c]] = sign * u[(i, col)];
        }
    }
    Ok((emb, sigma))
}

fn cluster_embedding(emb: &Array2<f64>, k: usize, seed: u64) -> Result<Vec<usize>, ZoneError> {
    let mut rows = emb.slice(ndarray::s![.., ..k]).to_owned();
    for mut r in rows.outer_iter_mut() {
        let norm = r.dot(&r).sqrt().max(1e-300);
        r.mapv_inplace(|v| v / norm);
    }
    let data = DatasetBase::from(rows.clone());
    let model = KMeans::params_with_rng(k, StdRng::seed_from_u64(seed))
        .n_runs(10)
        .max_n_iterations(300)
        .tolerance(1e-8)
        .fit(&data)
        .map_err(|e| ZoneError::Spectral(format!("k-means: {e}")))?;
    let labels: Array1<usize> = model.predict(&rows);
    Ok(labels.to_vec())
}

/// Mean silhouette of the descriptors under `labels` (Euclidean), by linfa.
pub fn silhouette(x: ArrayView2<f32>, labels: &[usize]) -> f64 {
    let ds = DatasetBase::new(x.mapv(f64::from), Array1::from(labels.to_vec()));
    ds.silhouette_score().unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three well-separated blobs on the unit sphere.
    fn blobs() -> (Array2<f32>, Vec<usize>) {
        let mut rng = crate::rng::Rng::new(3);
        let n = 60;
        let x = Array2::from_shape_fn((n, 3), |(i, j)| {
            let c = i / 20;
            (if j == c { 1.0 } else { 0.0 } + 0.05 * rng.normal()) as f32
        });
        (x, (0..n).map(|i| i / 20).collect())
    }

    #[test]
    fn spectral_finds_three_blobs_and_auto_picks_three() {
        let (x, truth) = blobs();
        let z = fit_zones(
            ZoneMethod::Spectral { clusters: None },
            x.view(),
            &vec!["r".into(); 60],
            1,
        )
        .unwrap();
        assert_eq!(z.len(), 3, "silhouettes {:?}", z.silhouettes);
        assert_eq!(z.silhouettes.len(), 14);
        // Same partition as the truth (names follow first appearance, so they match exactly).
        assert_eq!(z.assignment, truth);
        assert_eq!(z.names, vec!["Z1", "Z2", "Z3"]);
        assert!((z.representatives[[0, 0]] - 1.0).abs() < 0.05);
    }

    #[test]
    fn rooms_and_refusals() {
        let (x, truth) = blobs();
        let rooms: Vec<String> = truth
            .iter()
            .map(|t| ["PA", "CR", "KT"][*t].to_string())
            .collect();
        let z = fit_zones(ZoneMethod::Rooms, x.view(), &rooms, 0).unwrap();
        assert_eq!(z.names, vec!["CR", "KT", "PA"]);
        assert_eq!(z.sizes(), vec![20, 20, 20]);
        assert!(z.silhouettes[0].1 > 0.8);
        let e = fit_zones(
            ZoneMethod::Spectral { clusters: Some(60) },
            x.view(),
            &rooms,
            0,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("more zones than the 60 training images"),
            "{e}"
        );
        assert!("spectral:1".parse::<ZoneMethod>().is_err());
        assert_eq!(
            "spectral:9".parse::<ZoneMethod>(),
            Ok(ZoneMethod::Spectral { clusters: Some(9) })
        );
    }
}
