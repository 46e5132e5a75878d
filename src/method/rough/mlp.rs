//! A shallow neural network for the rough step: one hidden ReLU layer and a softmax over zones,
//! trained with early stopping on held-out blocks ([`crate::net`]). Cross-validated: the hidden
//! size and the weight decay.

use serde_json::{json, Value};

use super::{Candidate, Classifier, RoughData, RoughError, RoughLocalizer};
use crate::net::{as_f32, train, Net, NetParams, Targets};
use crate::store::Store;

pub const CLASSIFIER: Classifier = Classifier {
    name: "mlp",
    about: "A shallow neural network: one hidden layer, softmax (candle).",
    candidates: |_| candidates(),
    load: |s| Ok(Box::new(Mlp::load(s.store, s.prefix, s.zones, s.length)?)),
};

pub struct Mlp {
    net: Net,
}

pub fn candidates() -> Vec<Candidate> {
    let mut out = Vec::new();
    for hidden in [32usize, 128] {
        for weight_decay in [1e-4, 1e-2] {
            out.push(Candidate {
                hyper: json!({ "hidden": hidden, "weight_decay": weight_decay }),
                fit: Box::new(move |d: &RoughData| {
                    Ok(Box::new(Mlp::fit(d, NetParams::new(hidden, weight_decay))?)
                        as Box<dyn RoughLocalizer>)
                }),
            });
        }
    }
    out
}

impl Mlp {
    pub fn fit(d: &RoughData, params: NetParams) -> Result<Self, RoughError> {
        let x = as_f32(d.x.view());
        let net = train(
            x.view(),
            &Targets::Classes(&d.zone, d.zones),
            &d.early_stopping_rows(),
            &params,
            d.seed,
        )
        .map_err(|e| RoughError::Fit {
            classifier: "mlp",
            why: e.to_string(),
        })?;
        Ok(Self { net })
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        zones: usize,
        length: usize,
    ) -> Result<Self, RoughError> {
        Ok(Self {
            net: Net::load(store, prefix, length, zones)?,
        })
    }
}

impl RoughLocalizer for Mlp {
    fn scores(&self, _raw: &[f32], x: &[f64]) -> Vec<f64> {
        let xf: Vec<f32> = x.iter().map(|v| *v as f32).collect();
        self.net.forward(&xf).into_iter().map(f64::from).collect()
    }

    fn save(&self, store: &mut Store, prefix: &str) -> Value {
        self.net.save(store, prefix);
        json!({ "epochs": self.net.epochs })
    }
}
