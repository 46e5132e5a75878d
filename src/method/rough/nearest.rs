//! Nearest zone representative: the zone whose mean descriptor is closest. No hyperparameters;
//! the method's earlier hierarchical localizer and the baseline every classifier must beat.

use ndarray::Array2;
use serde_json::{json, Value};

use super::{Candidate, Classifier, RoughData, RoughError, RoughLocalizer};
use crate::store::Store;

pub const CLASSIFIER: Classifier = Classifier {
    name: "nearest",
    about: "Nearest zone representative (mean descriptor): the method's earlier hierarchy, the baseline.",
    candidates: |_| candidates(),
    load: |s| Ok(Box::new(NearestRepresentative::load(s.store, s.prefix, s.zones, s.length)?)),
};

pub struct NearestRepresentative {
    /// zones x length; a zone the fit never saw is NaN.
    pub representatives: Array2<f32>,
}

pub fn candidates() -> Vec<Candidate> {
    vec![Candidate {
        hyper: json!({}),
        fit: Box::new(|d: &RoughData| {
            Ok(Box::new(NearestRepresentative::fit(d)) as Box<dyn RoughLocalizer>)
        }),
    }]
}

impl NearestRepresentative {
    pub fn fit(d: &RoughData) -> Self {
        let mut sums = Array2::<f64>::zeros((d.zones, d.raw.ncols()));
        let mut counts = vec![0usize; d.zones];
        for (row, &z) in d.raw.outer_iter().zip(&d.zone) {
            sums.row_mut(z)
                .zip_mut_with(&row, |s, v| *s += f64::from(*v));
            counts[z] += 1;
        }
        let representatives = Array2::from_shape_fn(sums.dim(), |(z, j)| {
            if counts[z] == 0 {
                f32::NAN
            } else {
                (sums[[z, j]] / counts[z] as f64) as f32
            }
        });
        Self { representatives }
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        zones: usize,
        length: usize,
    ) -> Result<Self, RoughError> {
        let (_, v) = store.f32(
            &format!("{prefix}.representatives"),
            &[Some(zones), Some(length)],
        )?;
        Ok(Self {
            representatives: Array2::from_shape_vec((zones, length), v)
                .map_err(|e| RoughError::Load(e.to_string()))?,
        })
    }
}

impl RoughLocalizer for NearestRepresentative {
    fn scores(&self, raw: &[f32], _x: &[f64]) -> Vec<f64> {
        self.representatives
            .outer_iter()
            .map(|r| {
                let d: f32 = r.iter().zip(raw).map(|(a, b)| (a - b) * (a - b)).sum();
                if d.is_nan() {
                    f64::NEG_INFINITY
                } else {
                    -f64::from(d)
                }
            })
            .collect()
    }

    fn save(&self, store: &mut Store, prefix: &str) -> Value {
        let (z, l) = self.representatives.dim();
        store.put_f32(
            &format!("{prefix}.representatives"),
            &[z, l],
            &self.representatives.iter().copied().collect::<Vec<_>>(),
        );
        json!({})
    }
}
