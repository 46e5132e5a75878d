//! Gaussian naive Bayes (linfa). Cross-validated: the variance smoothing (a share of the largest
//! feature variance added to every variance), which matters for descriptors with near-constant bins.

use linfa::prelude::*;
use linfa_bayes::{GaussianNb, NaiveBayes as _};
use ndarray::{Array1, ArrayView2};
use serde_json::{json, Value};

use super::{Candidate, Classifier, RoughData, RoughError, RoughLocalizer, canonical_json};
use crate::store::Store;

pub const CLASSIFIER: Classifier = Classifier {
    name: "nb",
    about: "Gaussian naive Bayes (linfa).",
    candidates: |_| candidates(),
    load: |s| Ok(Box::new(NaiveBayes::load(s.json, s.zones)?)),
};

pub struct NaiveBayes {
    model: GaussianNb<f64, usize>,
    zones: usize,
}

const SMOOTHING: [f64; 5] = [1e-9, 1e-6, 1e-3, 1e-2, 1e-1];

pub fn candidates() -> Vec<Candidate> {
    SMOOTHING
        .iter()
        .map(|&s| Candidate {
            hyper: json!({ "var_smoothing": s }),
            fit: Box::new(move |d: &RoughData| {
                Ok(Box::new(NaiveBayes::fit(d, s)?) as Box<dyn RoughLocalizer>)
            }),
        })
        .collect()
}

impl NaiveBayes {
    pub fn fit(d: &RoughData, var_smoothing: f64) -> Result<Self, RoughError> {
        let ds = DatasetBase::new(d.x.clone(), Array1::from(d.zone.clone()));
        let model = GaussianNb::params()
            .var_smoothing(var_smoothing)
            .fit(&ds)
            .map_err(|e| RoughError::Fit {
                classifier: "nb",
                why: e.to_string(),
            })?;
        Ok(Self {
            model,
            zones: d.zones,
        })
    }

    pub fn load(json: &Value, zones: usize) -> Result<Self, RoughError> {
        let model = serde_json::from_value(json["model"].clone())
            .map_err(|e| RoughError::Load(format!("nb: {e}")))?;
        Ok(Self { model, zones })
    }

    pub fn scores_rows(&self, x: ArrayView2<f64>) -> Vec<Vec<f64>> {
        let (logp, classes) = self.model.predict_log_proba(x);
        (0..x.nrows())
            .map(|i| {
                let mut s = vec![f64::NEG_INFINITY; self.zones];
                for (c, z) in classes.iter().enumerate() {
                    if **z < self.zones {
                        s[**z] = logp[[i, c]];
                    }
                }
                s
            })
            .collect()
    }
}

impl RoughLocalizer for NaiveBayes {
    fn scores(&self, _raw: &[f32], x: &[f64]) -> Vec<f64> {
        let row = ndarray::Array2::from_shape_vec((1, x.len()), x.to_vec()).unwrap_or_default();
        self.scores_rows(row.view()).pop().unwrap_or_default()
    }

    fn save(&self, _store: &mut Store, _prefix: &str) -> Value {
        json!({ "model": canonical_json(&self.model) })
    }
}
