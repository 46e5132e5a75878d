//! The one shallow network both steps use: input -> one hidden ReLU layer -> outputs. The rough
//! step reads the outputs as class logits (softmax, cross-entropy), the fine step as (x, y)
//! (mean squared error), as in the method's data-fitting networks.
//!
//! Trained with candle (AdamW, early stopping on held-out rows); inference is a few lines of plain
//! Rust on the extracted weights, so a query costs microseconds and the map stores plain arrays.
//! Weights start from our own keyed RNG and minibatches are drawn from it, so the same seed gives
//! the same network.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use ndarray::{Array2, ArrayView2};
use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::store::{Store, StoreError};

#[derive(Debug, thiserror::Error)]
#[error("network training: {0}")]
pub struct NetError(String);

impl From<candle_core::Error> for NetError {
    fn from(e: candle_core::Error) -> Self {
        NetError(e.to_string())
    }
}

/// Training settings; `hidden` and `weight_decay` are what cross-validation picks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NetParams {
    pub hidden: usize,
    pub weight_decay: f64,
    pub learning_rate: f64,
    pub max_epochs: usize,
    /// Epochs without a better held-out loss before stopping.
    pub patience: usize,
    pub batch: usize,
}

impl NetParams {
    pub fn new(hidden: usize, weight_decay: f64) -> Self {
        Self {
            hidden,
            weight_decay,
            learning_rate: 3e-3,
            max_epochs: 300,
            patience: 25,
            batch: 512,
        }
    }
}

pub enum Targets<'a> {
    /// Class index per row, and the number of classes.
    Classes(&'a [usize], usize),
    /// One row of values per input row.
    Values(ArrayView2<'a, f32>),
}

/// A fitted network: `out = w2 relu(w1 x + b1) + b2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Net {
    pub inputs: usize,
    pub hidden: usize,
    pub outputs: usize,
    /// hidden x inputs, row-major.
    pub w1: Vec<f32>,
    pub b1: Vec<f32>,
    /// outputs x hidden.
    pub w2: Vec<f32>,
    pub b2: Vec<f32>,
    /// Epochs trained before the best held-out loss.
    pub epochs: usize,
    pub held_out_loss: f64,
}

impl Net {
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        let mut h = self.b1.clone();
        for (j, hj) in h.iter_mut().enumerate() {
            let row = &self.w1[j * self.inputs..(j + 1) * self.inputs];
            *hj += row.iter().zip(x).map(|(w, v)| w * v).sum::<f32>();
            *hj = hj.max(0.0);
        }
        let mut out = self.b2.clone();
        for (k, ok) in out.iter_mut().enumerate() {
            let row = &self.w2[k * self.hidden..(k + 1) * self.hidden];
            *ok += row.iter().zip(&h).map(|(w, v)| w * v).sum::<f32>();
        }
        out
    }

    pub fn save(&self, store: &mut Store, prefix: &str) {
        store.put_f32(
            &format!("{prefix}.w1"),
            &[self.hidden, self.inputs],
            &self.w1,
        );
        store.put_f32(&format!("{prefix}.b1"), &[self.hidden], &self.b1);
        store.put_f32(
            &format!("{prefix}.w2"),
            &[self.outputs, self.hidden],
            &self.w2,
        );
        store.put_f32(&format!("{prefix}.b2"), &[self.outputs], &self.b2);
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        inputs: usize,
        outputs: usize,
    ) -> Result<Self, StoreError> {
        let (shape, w1) = store.f32(&format!("{prefix}.w1"), &[None, Some(inputs)])?;
        let hidden = shape[0];
        let (_, b1) = store.f32(&format!("{prefix}.b1"), &[Some(hidden)])?;
        let (_, w2) = store.f32(&format!("{prefix}.w2"), &[Some(outputs), Some(hidden)])?;
        let (_, b2) = store.f32(&format!("{prefix}.b2"), &[Some(outputs)])?;
        Ok(Self {
            inputs,
            hidden,
            outputs,
            w1,
            b1,
            w2,
            b2,
            epochs: 0,
            held_out_loss: f64::NAN,
        })
    }
}

fn uniform_init(rng: &mut Rng, rows: usize, cols: usize) -> Vec<f32> {
    // Glorot uniform.
    let a = (6.0 / (rows + cols) as f64).sqrt();
    (0..rows * cols).map(|_| rng.range(-a, a) as f32).collect()
}

/// Trains on the rows where `held_out` is false, stopping when the loss on the others stops
/// improving (all rows train, for a fixed number of epochs, when none or all are held out).
pub fn train(
    x: ArrayView2<f32>,
    targets: &Targets,
    held_out: &[bool],
    params: &NetParams,
    seed: u64,
) -> Result<Net, NetError> {
    let dev = Device::Cpu;
    let (n, d) = x.dim();
    if n == 0 || held_out.len() != n {
        return Err(NetError(format!(
            "{n} rows, {} held-out flags",
            held_out.len()
        )));
    }
    let outputs = match targets {
        Targets::Classes(_, k) => *k,
        Targets::Values(v) => v.ncols(),
    };
    // A small zone can fall wholly into held-out blocks: then it trains on every row for the
    // fixed number of epochs, as when nothing is held out.
    let all_held = held_out.iter().all(|h| *h);
    let train_rows: Vec<usize> = (0..n).filter(|i| all_held || !held_out[*i]).collect();
    let valid_rows: Vec<usize> = (0..n).filter(|i| !all_held && held_out[*i]).collect();
    let rows_tensor = |rows: &[usize]| -> Result<(Tensor, Tensor), NetError> {
        let mut xs: Vec<f32> = Vec::with_capacity(rows.len() * d);
        for &r in rows {
            xs.extend(x.row(r).iter());
        }
        let xt = Tensor::from_vec(xs, (rows.len(), d), &dev)?;
        let yt = match targets {
            Targets::Classes(c, _) => Tensor::from_vec(
                rows.iter().map(|&r| c[r] as u32).collect::<Vec<_>>(),
                rows.len(),
                &dev,
            )?,
            Targets::Values(v) => {
                let mut ys: Vec<f32> = Vec::with_capacity(rows.len() * outputs);
                for &r in rows {
                    ys.extend(v.row(r).iter());
                }
                Tensor::from_vec(ys, (rows.len(), outputs), &dev)?
            }
        };
        Ok((xt, yt))
    };
    let loss_of = |logits: &Tensor, y: &Tensor| -> candle_core::Result<Tensor> {
        match targets {
            Targets::Classes(..) => candle_nn::loss::cross_entropy(logits, y),
            Targets::Values(_) => candle_nn::loss::mse(logits, y),
        }
    };
    let mut rng = Rng::keyed(&[seed, 0x4E7]);
    let h = params.hidden;
    let w1 = Var::from_tensor(&Tensor::from_vec(
        uniform_init(&mut rng, h, d),
        (h, d),
        &dev,
    )?)?;
    let b1 = Var::from_tensor(&Tensor::zeros(h, DType::F32, &dev)?)?;
    let w2 = Var::from_tensor(&Tensor::from_vec(
        uniform_init(&mut rng, outputs, h),
        (outputs, h),
        &dev,
    )?)?;
    let b2 = Var::from_tensor(&Tensor::zeros(outputs, DType::F32, &dev)?)?;
    let forward = |xt: &Tensor| -> candle_core::Result<Tensor> {
        xt.matmul(&w1.as_tensor().t()?)?
            .broadcast_add(b1.as_tensor())?
            .relu()?
            .matmul(&w2.as_tensor().t()?)?
            .broadcast_add(b2.as_tensor())
    };
    let mut opt = AdamW::new(
        vec![w1.clone(), b1.clone(), w2.clone(), b2.clone()],
        ParamsAdamW {
            lr: params.learning_rate,
            weight_decay: params.weight_decay,
            ..ParamsAdamW::default()
        },
    )?;
    let valid = if valid_rows.is_empty() {
        None
    } else {
        Some(rows_tensor(&valid_rows)?)
    };
    let full = if train_rows.len() <= params.batch {
        Some(rows_tensor(&train_rows)?)
    } else {
        None
    };
    let snapshot = || -> Result<[Vec<f32>; 4], NetError> {
        Ok([
            w1.as_tensor().flatten_all()?.to_vec1()?,
            b1.as_tensor().to_vec1()?,
            w2.as_tensor().flatten_all()?.to_vec1()?,
            b2.as_tensor().to_vec1()?,
        ])
    };
    let mut best = (f64::INFINITY, snapshot()?, 0usize);
    let mut order = train_rows.clone();
    for epoch in 1..=params.max_epochs {
        if let Some((xt, yt)) = &full {
            let loss = loss_of(&forward(xt)?, yt)?;
            opt.backward_step(&loss)?;
        } else {
            // Our RNG: the same seed, the same batches.
            rng.shuffle(&mut order);
            for chunk in order.chunks(params.batch) {
                let (xt, yt) = rows_tensor(chunk)?;
                let loss = loss_of(&forward(&xt)?, &yt)?;
                opt.backward_step(&loss)?;
            }
        }
        match &valid {
            Some((xv, yv)) => {
                let l = f64::from(loss_of(&forward(xv)?, yv)?.to_scalar::<f32>()?);
                if l < best.0 {
                    best = (l, snapshot()?, epoch);
                } else if epoch - best.2 >= params.patience {
                    break;
                }
            }
            None => best = (f64::NAN, snapshot()?, epoch),
        }
    }
    let (held_out_loss, [w1, b1, w2, b2], epochs) = best;
    Ok(Net {
        inputs: d,
        hidden: h,
        outputs,
        w1,
        b1,
        w2,
        b2,
        epochs,
        held_out_loss,
    })
}

/// Rows as f32 for the network from standardised f64 features.
pub fn as_f32(x: ArrayView2<f64>) -> Array2<f32> {
    x.mapv(|v| v as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_two_classes_and_a_line_deterministically() {
        let n = 200;
        let x = Array2::from_shape_fn((n, 2), |(i, j)| {
            let t = i as f32 / n as f32;
            if j == 0 {
                t
            } else {
                (i % 7) as f32 / 7.0
            }
        });
        let classes: Vec<usize> = (0..n).map(|i| usize::from(i >= n / 2)).collect();
        let held: Vec<bool> = (0..n).map(|i| i % 5 == 0).collect();
        let p = NetParams::new(16, 1e-4);
        let net = train(x.view(), &Targets::Classes(&classes, 2), &held, &p, 1).unwrap();
        let right = (0..n)
            .filter(|&i| {
                let o = net.forward(x.row(i).as_slice().unwrap());
                usize::from(o[1] > o[0]) == classes[i]
            })
            .count();
        assert!(right >= 190, "{right}/200");
        let again = train(x.view(), &Targets::Classes(&classes, 2), &held, &p, 1).unwrap();
        assert_eq!(net, again);
        let y = Array2::from_shape_fn((n, 1), |(i, _)| 3.0 * x[[i, 0]] - 1.0);
        let reg = train(
            x.view(),
            &Targets::Values(y.view()),
            &held,
            &NetParams {
                max_epochs: 600,
                ..p
            },
            2,
        )
        .unwrap();
        let err = (0..n)
            .map(|i| (reg.forward(x.row(i).as_slice().unwrap())[0] - y[[i, 0]]).abs())
            .sum::<f32>()
            / n as f32;
        assert!(err < 0.1, "mean abs error {err}");
        // Every row held out (a small zone in held-out blocks): it still trains, on all rows.
        let all_held = vec![true; n];
        let fixed = train(
            x.view(),
            &Targets::Classes(&classes, 2),
            &all_held,
            &NetParams {
                max_epochs: 50,
                ..p
            },
            1,
        )
        .unwrap();
        assert_eq!(fixed.epochs, 50);
    }
}
