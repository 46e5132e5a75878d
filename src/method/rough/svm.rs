//! Support vector machines (linfa-svm, SMO): one binary machine per zone against the rest, the
//! zone with the largest margin wins; the margins are the scores. Cross-validated: the kernel
//! (RBF or linear), C, and the RBF width. linfa keeps the support vectors private, so the map
//! stores each machine's signed dual coefficients over the training rows and its offset, and the
//! decision `sum_i alpha_i k(x_i, x) - rho` is evaluated here (tested equal to linfa's).

use linfa::prelude::*;
use linfa_svm::Svm;
use ndarray::{Array1, Array2};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::{Candidate, Classifier, RoughData, RoughError, RoughLocalizer};
use crate::store::Store;

pub const CLASSIFIER: Classifier = Classifier {
    name: "svm",
    about: "Support vector machines, one per zone against the rest, RBF or linear kernel (linfa).",
    candidates,
    load: |s| Ok(Box::new(OneVsAllSvm::load(s.store, s.prefix, s.json, s.zones, s.length)?)),
};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kernel", rename_all = "lowercase")]
pub enum Kernel {
    /// `exp(-gamma |x - x'|^2)`
    Rbf {
        gamma: f64,
    },
    Linear,
}

pub struct OneVsAllSvm {
    kernel: Kernel,
    /// Rows that support some machine (standardised features), support x length.
    support: Array2<f64>,
    /// zones x support signed dual coefficients (0 for a zone the fit never saw).
    alpha: Array2<f64>,
    rho: Vec<f64>,
    /// Zones with a machine.
    present: Vec<bool>,
    /// For the linear kernel, the weight vectors (zones x length).
    weights: Option<Array2<f64>>,
}

pub fn candidates(d: &RoughData) -> Vec<Candidate> {
    let length = d.x.ncols().max(1) as f64;
    let mut out = Vec::new();
    for c in [0.01, 0.1, 1.0] {
        out.push((c, Kernel::Linear));
    }
    // On standardised features 1/length is scikit-learn's "scale" width.
    for c in [1.0, 10.0, 100.0] {
        for g in [0.3, 1.0, 3.0] {
            out.push((c, Kernel::Rbf { gamma: g / length }));
        }
    }
    out.into_iter()
        .map(|(c, kernel)| Candidate {
            hyper: json!({ "C": c, "kernel": kernel }),
            fit: Box::new(move |d: &RoughData| {
                Ok(Box::new(OneVsAllSvm::fit(d, c, kernel)?) as Box<dyn RoughLocalizer>)
            }),
        })
        .collect()
}

fn fit_binary(
    x: &Array2<f64>,
    targets: Array1<bool>,
    c: f64,
    kernel: Kernel,
) -> Result<Svm<f64, bool>, RoughError> {
    let ds = DatasetBase::new(x.clone(), targets);
    let params = Svm::<f64, bool>::params().pos_neg_weights(c, c);
    let params = match kernel {
        Kernel::Rbf { gamma } => params.gaussian_kernel(1.0 / gamma),
        Kernel::Linear => params.linear_kernel(),
    };
    params.fit(&ds).map_err(|e| RoughError::Fit {
        classifier: "svm",
        why: e.to_string(),
    })
}

/// linfa's own rule for which coefficients count.
fn counts(a: f64) -> bool {
    a.abs() > 100.0 * f64::EPSILON
}

impl OneVsAllSvm {
    pub fn fit(d: &RoughData, c: f64, kernel: Kernel) -> Result<Self, RoughError> {
        let n = d.len();
        let present: Vec<bool> = (0..d.zones).map(|z| d.zone.contains(&z)).collect();
        let machines: Vec<Option<(Vec<f64>, f64)>> = (0..d.zones)
            .into_par_iter()
            .map(|z| {
                if !present[z] || d.zone.iter().all(|&y| y == z) {
                    return Ok(None);
                }
                let t = Array1::from_iter(d.zone.iter().map(|&y| y == z));
                let m = fit_binary(&d.x, t, c, kernel)?;
                Ok(Some((m.alpha.clone(), m.rho)))
            })
            .collect::<Result<_, RoughError>>()?;
        let support_rows: Vec<usize> = (0..n)
            .filter(|&i| machines.iter().flatten().any(|(a, _)| counts(a[i])))
            .collect();
        let support = d.x.select(ndarray::Axis(0), &support_rows);
        let mut alpha = Array2::zeros((d.zones, support_rows.len()));
        let mut rho = vec![0.0; d.zones];
        let mut has = vec![false; d.zones];
        for (z, m) in machines.iter().enumerate() {
            if let Some((a, r)) = m {
                for (s, &i) in support_rows.iter().enumerate() {
                    if counts(a[i]) {
                        alpha[[z, s]] = a[i];
                    }
                }
                rho[z] = *r;
                has[z] = true;
            }
        }
        Ok(Self::assemble(kernel, support, alpha, rho, has))
    }

    fn assemble(
        kernel: Kernel,
        support: Array2<f64>,
        alpha: Array2<f64>,
        rho: Vec<f64>,
        present: Vec<bool>,
    ) -> Self {
        let weights = matches!(kernel, Kernel::Linear).then(|| alpha.dot(&support));
        Self {
            kernel,
            support,
            alpha,
            rho,
            present,
            weights,
        }
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        json: &Value,
        zones: usize,
        length: usize,
    ) -> Result<Self, RoughError> {
        let kernel: Kernel = serde_json::from_value(json["kernel"].clone())
            .map_err(|e| RoughError::Load(format!("svm: {e}")))?;
        let (shape, sv) = store.f64(&format!("{prefix}.support"), &[None, Some(length)])?;
        let s = shape[0];
        let (_, a) = store.f64(&format!("{prefix}.alpha"), &[Some(zones), Some(s)])?;
        let (_, rho) = store.f64(&format!("{prefix}.rho"), &[Some(zones)])?;
        let (_, present) = store.u32(&format!("{prefix}.present"), &[Some(zones)])?;
        let bad = |e: ndarray::ShapeError| RoughError::Load(e.to_string());
        Ok(Self::assemble(
            kernel,
            Array2::from_shape_vec((s, length), sv).map_err(bad)?,
            Array2::from_shape_vec((zones, s), a).map_err(bad)?,
            rho,
            present.iter().map(|p| *p != 0).collect(),
        ))
    }

    /// The margin of each zone's machine.
    pub fn decisions(&self, x: &[f64]) -> Vec<f64> {
        let k: Vec<f64> = match (&self.weights, self.kernel) {
            (Some(_), _) => Vec::new(),
            (None, Kernel::Rbf { gamma }) => self
                .support
                .outer_iter()
                .map(|s| {
                    (-gamma * s.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>()).exp()
                })
                .collect(),
            (None, Kernel::Linear) => Vec::new(),
        };
        (0..self.rho.len())
            .map(|z| {
                if !self.present[z] {
                    return f64::NEG_INFINITY;
                }
                let sum = match &self.weights {
                    Some(w) => w.row(z).iter().zip(x).map(|(a, b)| a * b).sum::<f64>(),
                    None => self
                        .alpha
                        .row(z)
                        .iter()
                        .zip(&k)
                        .map(|(a, b)| a * b)
                        .sum::<f64>(),
                };
                sum - self.rho[z]
            })
            .collect()
    }
}

impl RoughLocalizer for OneVsAllSvm {
    fn scores(&self, _raw: &[f32], x: &[f64]) -> Vec<f64> {
        self.decisions(x)
    }

    fn save(&self, store: &mut Store, prefix: &str) -> Value {
        let (s, l) = self.support.dim();
        store.put_f64(
            &format!("{prefix}.support"),
            &[s, l],
            &self.support.iter().copied().collect::<Vec<_>>(),
        );
        store.put_f64(
            &format!("{prefix}.alpha"),
            &[self.rho.len(), s],
            &self.alpha.iter().copied().collect::<Vec<_>>(),
        );
        store.put_f64(&format!("{prefix}.rho"), &[self.rho.len()], &self.rho);
        store.put_u32(
            &format!("{prefix}.present"),
            &[self.rho.len()],
            &self
                .present
                .iter()
                .map(|p| u32::from(*p))
                .collect::<Vec<_>>(),
        );
        json!({ "kernel": self.kernel })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decisions_equal_linfa_for_both_kernels() {
        let mut rng = crate::rng::Rng::new(9);
        let n = 60;
        let x = Array2::from_shape_fn((n, 4), |(i, j)| {
            (i % 3) as f64 * f64::from(j == i % 3) + 0.3 * rng.normal()
        });
        let zone: Vec<usize> = (0..n).map(|i| i % 3).collect();
        let d = RoughData::from_rows(x.clone(), zone.clone(), 3, 1);
        for kernel in [Kernel::Rbf { gamma: 0.5 }, Kernel::Linear] {
            let ours = OneVsAllSvm::fit(&d, 1.0, kernel).unwrap();
            for z in 0..3 {
                let m = fit_binary(
                    &x,
                    Array1::from_iter(zone.iter().map(|&y| y == z)),
                    1.0,
                    kernel,
                )
                .unwrap();
                for i in 0..n {
                    let row = x.row(i);
                    let theirs = m.weighted_sum(&row) - m.rho;
                    let mine = ours.decisions(row.as_slice().unwrap())[z];
                    assert!(
                        (theirs - mine).abs() < 1e-9,
                        "{kernel:?} zone {z} row {i}: {theirs} vs {mine}"
                    );
                }
            }
        }
    }
}
