//! One data-fitting network per zone regressing (x, y) from the standardised descriptor (one
//! hidden layer, as in the method), trained on the zone's images and their augmented copies.
//! The hidden size is cross-validated inside the zone with folds of blocks along the path
//! (validated on original images only); positions are standardised per zone for training.

use ndarray::{Array2, ArrayView2, Axis};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{FineError, FineEstimate};
use crate::cold::Pose2;
use crate::net::{as_f32, train, Net, NetParams, Targets};
use crate::store::Store;

/// The fewest images a zone needs for a network.
pub const MIN_IMAGES: usize = 6;
const HIDDEN: [usize; 2] = [32, 128];
const FOLDS: usize = 3;

#[derive(Debug, Clone, PartialEq)]
pub struct ZoneRegressor {
    pub net: Net,
    /// Mean and scale of (x, y) in the zone.
    pub target: [f64; 4],
    pub report: ZoneRegressionReport,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoneRegressionReport {
    pub hidden: usize,
    /// Mean position error (m) of each hidden size, out of fold.
    pub cv_error_m: Vec<(usize, f64)>,
    pub rows: usize,
}

/// The rows of one zone: standardised descriptors, positions, blocks, and which are originals.
pub struct ZoneRows<'a> {
    pub name: &'a str,
    pub x: ArrayView2<'a, f64>,
    pub xy: Vec<[f64; 2]>,
    pub block: Vec<usize>,
    pub original: Vec<bool>,
    pub seed: u64,
}

fn epochs_for(rows: usize) -> usize {
    // About the same number of optimiser steps whatever the augmentation.
    (60_000 / rows.max(1)).clamp(30, 300)
}

fn fit_net(
    rows: &ZoneRows,
    train_rows: &[usize],
    hidden: usize,
    target: &[f64; 4],
) -> Result<Net, FineError> {
    let x = as_f32(rows.x.select(Axis(0), train_rows).view());
    let y = Array2::from_shape_fn((train_rows.len(), 2), |(i, j)| {
        ((rows.xy[train_rows[i]][j] - target[j]) / target[2 + j]) as f32
    });
    let held: Vec<bool> = train_rows.iter().map(|&r| rows.block[r] % 7 == 3).collect();
    let params = NetParams {
        max_epochs: epochs_for(train_rows.len()),
        ..NetParams::new(hidden, 1e-4)
    };
    train(
        x.view(),
        &Targets::Values(y.view()),
        &held,
        &params,
        rows.seed,
    )
    .map_err(|e| FineError::Fit {
        zone: rows.name.to_string(),
        why: e.to_string(),
    })
}

fn predict(net: &Net, target: &[f64; 4], x: &[f64]) -> [f64; 2] {
    let xf: Vec<f32> = x.iter().map(|v| *v as f32).collect();
    let o = net.forward(&xf);
    [
        f64::from(o[0]) * target[2] + target[0],
        f64::from(o[1]) * target[3] + target[1],
    ]
}

impl ZoneRegressor {
    pub fn fit(rows: &ZoneRows) -> Result<Self, FineError> {
        let originals = rows.original.iter().filter(|o| **o).count();
        if originals < MIN_IMAGES {
            return Err(FineError::ZoneTooSmall {
                zone: rows.name.to_string(),
                images: originals,
                needed: MIN_IMAGES,
            });
        }
        let n = rows.xy.len();
        let mean = |j: usize| rows.xy.iter().map(|p| p[j]).sum::<f64>() / n as f64;
        let (mx, my) = (mean(0), mean(1));
        let sd = |j: usize, m: f64| {
            (rows.xy.iter().map(|p| (p[j] - m).powi(2)).sum::<f64>() / n as f64)
                .sqrt()
                .max(0.1)
        };
        let target = [mx, my, sd(0, mx), sd(1, my)];
        let jobs: Vec<(usize, usize)> = HIDDEN
            .iter()
            .flat_map(|h| (0..FOLDS).map(move |f| (*h, f)))
            .collect();
        let errors: Vec<(usize, f64, usize)> = jobs
            .par_iter()
            .map(|&(h, f)| {
                let train_rows: Vec<usize> =
                    (0..n).filter(|&i| rows.block[i] % FOLDS != f).collect();
                let test_rows: Vec<usize> = (0..n)
                    .filter(|&i| rows.block[i] % FOLDS == f && rows.original[i])
                    .collect();
                if train_rows.is_empty() || test_rows.is_empty() {
                    return Ok((h, 0.0, 0));
                }
                let net = fit_net(rows, &train_rows, h, &target)?;
                let sum: f64 = test_rows
                    .iter()
                    .map(|&i| {
                        let p = predict(&net, &target, rows.x.row(i).as_slice().unwrap_or(&[]));
                        (p[0] - rows.xy[i][0]).hypot(p[1] - rows.xy[i][1])
                    })
                    .sum();
                Ok((h, sum, test_rows.len()))
            })
            .collect::<Result<_, FineError>>()?;
        let cv_error_m: Vec<(usize, f64)> = HIDDEN
            .iter()
            .map(|&h| {
                let (s, c) = errors
                    .iter()
                    .filter(|e| e.0 == h)
                    .fold((0.0, 0), |a, e| (a.0 + e.1, a.1 + e.2));
                (h, if c == 0 { f64::INFINITY } else { s / c as f64 })
            })
            .collect();
        let mut hidden = HIDDEN[0];
        let mut best = f64::INFINITY;
        for &(h, e) in &cv_error_m {
            if e < best {
                best = e;
                hidden = h;
            }
        }
        let all: Vec<usize> = (0..n).collect();
        let net = fit_net(rows, &all, hidden, &target)?;
        Ok(Self {
            net,
            target,
            report: ZoneRegressionReport {
                hidden,
                cv_error_m,
                rows: n,
            },
        })
    }

    /// The regressed position, snapped to nothing: `map_image` is the zone member nearest to it.
    pub fn locate(&self, x: &[f64], poses: &[Pose2], members: &[usize]) -> FineEstimate {
        let [px, py] = predict(&self.net, &self.target, x);
        let map_image = members
            .iter()
            .copied()
            .min_by(|a, b| {
                let da = (poses[*a].x - px).hypot(poses[*a].y - py);
                let db = (poses[*b].x - px).hypot(poses[*b].y - py);
                da.total_cmp(&db)
            })
            .unwrap_or(0);
        FineEstimate {
            x: px,
            y: py,
            map_image,
            distance: f64::NAN,
        }
    }

    pub fn save(&self, store: &mut Store, prefix: &str) {
        self.net.save(store, &format!("{prefix}.net"));
        store.put_f64(&format!("{prefix}.target"), &[4], &self.target);
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        length: usize,
        report: ZoneRegressionReport,
    ) -> Result<Self, FineError> {
        let net = Net::load(store, &format!("{prefix}.net"), length, 2)?;
        let (_, t) = store.f64(&format!("{prefix}.target"), &[Some(4)])?;
        Ok(Self {
            net,
            target: [t[0], t[1], t[2], t[3]],
            report,
        })
    }
}
