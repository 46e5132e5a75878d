//! Linear discriminant analysis with a shrunk shared covariance, written here on faer (linfa has
//! none). `Sigma = (1 - lambda) S + lambda (tr S / d) I`, the form scikit-learn's `shrinkage`
//! takes, with `lambda` cross-validated. Descriptors can be long (4096 CNN values) and the
//! training set short (~500 images): there `Sigma^-1` is never formed: with the centred rows `X`,
//! Woodbury's identity turns the d x d solve into the n x n eigendecomposition of `X X^T`, shared
//! by every class. With more images than values (HOG's 256 over a map of thousands) the d x d
//! Cholesky solve is the cheaper one, and is taken.

use faer::{Mat, Side};
use ndarray::Array2;
use serde_json::{json, Value};

use super::{Candidate, Classifier, RoughData, RoughError, RoughLocalizer};
use crate::store::Store;

pub const CLASSIFIER: Classifier = Classifier {
    name: "lda",
    about: "Linear discriminant analysis with a shrunk shared covariance.",
    candidates: |_| candidates(),
    load: |s| Ok(Box::new(Lda::load(s.store, s.prefix, s.zones, s.length)?)),
};

pub struct Lda {
    /// zones x length
    coef: Array2<f64>,
    intercept: Vec<f64>,
}

const SHRINKAGE: [f64; 6] = [0.01, 0.03, 0.1, 0.3, 0.6, 0.9];

pub fn candidates() -> Vec<Candidate> {
    SHRINKAGE
        .iter()
        .map(|&s| Candidate {
            hyper: json!({ "shrinkage": s }),
            fit: Box::new(move |d: &RoughData| {
                Ok(Box::new(Lda::fit(d, s)?) as Box<dyn RoughLocalizer>)
            }),
        })
        .collect()
}

impl Lda {
    pub fn fit(d: &RoughData, shrinkage: f64) -> Result<Self, RoughError> {
        let (n, len) = d.x.dim();
        let k = d.zones;
        let mut means = Array2::<f64>::zeros((k, len));
        let mut counts = vec![0usize; k];
        for (row, &z) in d.x.outer_iter().zip(&d.zone) {
            means.row_mut(z).zip_mut_with(&row, |m, v| *m += v);
            counts[z] += 1;
        }
        for (z, &count) in counts.iter().enumerate() {
            if count > 0 {
                means.row_mut(z).mapv_inplace(|m| m / count as f64);
            }
        }
        let mut xc = d.x.clone();
        for (mut row, &z) in xc.outer_iter_mut().zip(&d.zone) {
            row.zip_mut_with(&means.row(z), |v, m| *v -= m);
        }
        let trace = xc.iter().map(|v| v * v).sum::<f64>() / n as f64;
        let a = (1.0 - shrinkage) / n as f64;
        let b = shrinkage * trace / len as f64;
        if b <= 0.0 || !b.is_finite() {
            return Err(RoughError::Fit {
                classifier: "lda",
                why: "the descriptors do not vary within any zone (each zone holds one image, or copies of one)".into(),
            });
        }
        let coef = if len < n {
            direct_coefficients(&xc, &means, a, b)?
        } else {
            woodbury_coefficients(&xc, &means, a, b)?
        };
        let intercept = (0..k)
            .map(|z| {
                if counts[z] == 0 {
                    f64::NEG_INFINITY
                } else {
                    -0.5 * means.row(z).dot(&coef.row(z)) + (counts[z] as f64 / n as f64).ln()
                }
            })
            .collect();
        Ok(Self { coef, intercept })
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        zones: usize,
        length: usize,
    ) -> Result<Self, RoughError> {
        let (_, c) = store.f64(&format!("{prefix}.coef"), &[Some(zones), Some(length)])?;
        let (_, intercept) = store.f64(&format!("{prefix}.intercept"), &[Some(zones)])?;
        Ok(Self {
            coef: Array2::from_shape_vec((zones, length), c)
                .map_err(|e| RoughError::Load(e.to_string()))?,
            intercept,
        })
    }
}

/// `Sigma^-1 M^T` (as zones x length) through the n x n eigendecomposition of `X X^T`.
fn woodbury_coefficients(
    xc: &Array2<f64>,
    means: &Array2<f64>,
    a: f64,
    b: f64,
) -> Result<Array2<f64>, RoughError> {
    let n = xc.nrows();
    let g = xc.dot(&xc.t());
    let eig = Mat::<f64>::from_fn(n, n, |i, j| g[[i, j]])
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| RoughError::Fit {
            classifier: "lda",
            why: format!("eigendecomposition: {e:?}"),
        })?;
    let u = eig.U();
    let s = eig.S();
    let v = Array2::from_shape_fn((n, n), |(i, j)| u[(i, j)]);
    let c = b / a;
    // Sigma^-1 M^T = (M^T - X^T V diag(1/(c + l)) V^T X M^T) / b
    let xm = xc.dot(&means.t()); // n x k
    let mut vt_xm = v.t().dot(&xm);
    for (i, mut row) in vt_xm.outer_iter_mut().enumerate() {
        let l = s[i].max(0.0);
        row.mapv_inplace(|x| x / (c + l));
    }
    let correction = xc.t().dot(&v.dot(&vt_xm)); // len x k
    let coef_t = (&means.t() - &correction) / b;
    Ok(coef_t.t().to_owned())
}

/// `Sigma^-1 M^T` (as zones x length) by the Cholesky factor of `Sigma = a X^T X + b I`.
fn direct_coefficients(
    xc: &Array2<f64>,
    means: &Array2<f64>,
    a: f64,
    b: f64,
) -> Result<Array2<f64>, RoughError> {
    use faer::linalg::solvers::Solve;
    let len = xc.ncols();
    let k = means.nrows();
    let scatter = xc.t().dot(xc);
    let sigma = Mat::<f64>::from_fn(len, len, |i, j| {
        a * scatter[[i, j]] + if i == j { b } else { 0.0 }
    });
    let rhs = Mat::<f64>::from_fn(len, k, |i, z| means[[z, i]]);
    let solution = sigma
        .llt(Side::Lower)
        .map_err(|e| RoughError::Fit {
            classifier: "lda",
            why: format!("Cholesky factorisation: {e:?}"),
        })?
        .solve(&rhs);
    Ok(Array2::from_shape_fn((k, len), |(z, i)| solution[(i, z)]))
}

impl RoughLocalizer for Lda {
    fn scores(&self, _raw: &[f32], x: &[f64]) -> Vec<f64> {
        self.coef
            .outer_iter()
            .zip(&self.intercept)
            .map(|(w, b)| w.iter().zip(x).map(|(a, v)| a * v).sum::<f64>() + b)
            .collect()
    }

    fn save(&self, store: &mut Store, prefix: &str) -> Value {
        let (k, l) = self.coef.dim();
        store.put_f64(
            &format!("{prefix}.coef"),
            &[k, l],
            &self.coef.iter().copied().collect::<Vec<_>>(),
        );
        store.put_f64(&format!("{prefix}.intercept"), &[k], &self.intercept);
        json!({})
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    /// Both solves give the same coefficients, with fewer and with more values than images.
    #[test]
    fn woodbury_equals_direct() {
        let mut rng = crate::rng::Rng::new(9);
        for (n, len) in [(30, 8), (12, 20)] {
            let xc = Array2::from_shape_fn((n, len), |_| rng.normal());
            let means = Array2::from_shape_fn((3, len), |_| rng.normal());
            let (a, b) = (0.7 / n as f64, 0.3);
            let w = woodbury_coefficients(&xc, &means, a, b).unwrap();
            let d = direct_coefficients(&xc, &means, a, b).unwrap();
            for (x, y) in w.iter().zip(&d) {
                assert!(
                    (x - y).abs() < 1e-8 * (1.0 + x.abs()),
                    "{n}x{len}: {x} vs {y}"
                );
            }
        }
    }

    /// The Woodbury path gives the same discriminant as solving with the d x d covariance.
    #[test]
    fn equals_the_direct_solution() {
        let mut rng = crate::rng::Rng::new(4);
        let (n, len) = (40, 6);
        let zone: Vec<usize> = (0..n).map(|i| i % 2).collect();
        let x = Array2::from_shape_fn(
            (n, len),
            |(i, j)| if j == 0 { zone[i] as f64 } else { 0.0 } + rng.normal(),
        );
        let d = RoughData::from_rows(x.clone(), zone.clone(), 2, 0);
        let lda = Lda::fit(&d, 0.3).unwrap();
        // Direct: Sigma = 0.7 S + 0.3 tr(S)/d I, coef = Sigma^-1 mu.
        let mut mu = Array2::<f64>::zeros((2, len));
        for (r, &z) in x.outer_iter().zip(&zone) {
            mu.row_mut(z).zip_mut_with(&r, |m, v| *m += v / 20.0);
        }
        let mut xc = x.clone();
        for (mut r, &z) in xc.outer_iter_mut().zip(&zone) {
            r.zip_mut_with(&mu.row(z), |v, m| *v -= m);
        }
        let s = xc.t().dot(&xc) / n as f64;
        let tr = (0..len).map(|i| s[[i, i]]).sum::<f64>() / len as f64;
        let sigma = Mat::<f64>::from_fn(len, len, |i, j| {
            0.7 * s[[i, j]] + if i == j { 0.3 * tr } else { 0.0 }
        });
        let rhs = Mat::<f64>::from_fn(len, 1, |i, _| mu[[1, i]]);
        let sol = sigma.llt(Side::Lower).unwrap().solve(&rhs);
        for i in 0..len {
            assert!(
                (sol[(i, 0)] - lda.coef[[1, i]]).abs() < 1e-9,
                "{i}: {} vs {}",
                sol[(i, 0)],
                lda.coef[[1, i]]
            );
        }
    }
}
