//! The rough step: descriptor -> zone. One interface ([`RoughLocalizer`]), one file per classifier.
//!
//! Every classifier is chosen the same way ([`fit_rough`]): its candidate hyperparameters are
//! scored by cross-validation with folds made of blocks of consecutive training images (frames
//! 0.2 s apart are near-copies, so random folds would leak), the best is refitted on all training
//! images, and a softmax temperature is fitted to the out-of-fold scores so that the reported zone
//! probabilities are calibrated. The out-of-fold predictions also give the confusion matrix.

/// Declares each classifier's module and lists it in [`CLASSIFIERS`]. A new classifier is a file
/// here that defines `pub const CLASSIFIER: Classifier` and implements [`RoughLocalizer`], and
/// its module's name added to this list (docs/architecture.md walks through one).
macro_rules! classifiers {
    ($($module:ident),+ $(,)?) => {
        $(pub mod $module;)+
        /// Every classifier, in the order the tables list them.
        pub const CLASSIFIERS: &[&Classifier] = &[$(&$module::CLASSIFIER),+];
    };
}

classifiers!(nearest, bayes, svm, forest, lda, mlp);

use std::fmt;
use std::str::FromStr;

use ndarray::{Array2, ArrayView2, Axis};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::store::{Store, StoreError};

#[derive(Debug, thiserror::Error)]
pub enum RoughError {
    #[error("{classifier}: {why}")]
    Fit {
        classifier: &'static str,
        why: String,
    },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("rough model: {0}")]
    Load(String),
}

/// What a classifier is to the rest of omniloc: its name (on the command line and in the map's
/// document), its candidate hyperparameters, and how a fitted one is read back from a map.
pub struct Classifier {
    pub name: &'static str,
    /// One line on what it is, for help and docs.
    pub about: &'static str,
    /// The hyperparameter settings cross-validation chooses among, simplest first (the first
    /// best is kept).
    pub candidates: fn(&RoughData) -> Vec<Candidate>,
    /// A fitted one, from what its [`RoughLocalizer::save`] wrote.
    pub load: fn(&Stored<'_>) -> Result<Box<dyn RoughLocalizer>, RoughError>,
}

/// What a classifier saved in a map, for [`Classifier::load`].
pub struct Stored<'a> {
    pub store: &'a Store,
    /// The arrays' names begin with it.
    pub prefix: &'a str,
    /// What `save` returned (kept in the map's document).
    pub json: &'a Value,
    pub zones: usize,
    /// The descriptor's length.
    pub length: usize,
}

/// Which classifier does the rough step: one of [`CLASSIFIERS`], by name in files and flags.
#[derive(Clone, Copy)]
pub struct RoughKind(&'static Classifier);

impl RoughKind {
    /// Nearest zone representative (mean descriptor): the method's earlier hierarchy, the baseline.
    pub const NEAREST: RoughKind = RoughKind(&nearest::CLASSIFIER);
    /// Gaussian naive Bayes (linfa).
    pub const NB: RoughKind = RoughKind(&bayes::CLASSIFIER);
    /// Support vector machines, one per zone against the rest, RBF or linear kernel (linfa).
    pub const SVM: RoughKind = RoughKind(&svm::CLASSIFIER);
    /// Random forest (CART trees, features drawn per split).
    pub const RF: RoughKind = RoughKind(&forest::CLASSIFIER);
    /// Linear discriminant analysis with a shrunk shared covariance.
    pub const LDA: RoughKind = RoughKind(&lda::CLASSIFIER);
    /// A shallow neural network: one hidden layer, softmax (candle).
    pub const MLP: RoughKind = RoughKind(&mlp::CLASSIFIER);

    /// Every classifier, in [`CLASSIFIERS`]' order.
    pub fn all() -> impl Iterator<Item = RoughKind> {
        CLASSIFIERS.iter().map(|c| RoughKind(c))
    }

    pub fn name(self) -> &'static str {
        self.0.name
    }

    pub fn classifier(self) -> &'static Classifier {
        self.0
    }
}

impl PartialEq for RoughKind {
    fn eq(&self, other: &Self) -> bool {
        self.0.name == other.0.name
    }
}

impl Eq for RoughKind {}

impl fmt::Debug for RoughKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Display for RoughKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RoughKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        RoughKind::all().find(|k| k.name() == s).ok_or_else(|| {
            let names: Vec<&str> = CLASSIFIERS.iter().map(|c| c.name).collect();
            format!("{s:?}: expected one of {}", names.join(", "))
        })
    }
}

impl Serialize for RoughKind {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for RoughKind {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// A fitted classifier. `raw` is the descriptor as computed, `x` the standardised one; each
/// classifier reads the one it was fitted on. Scores are log-probabilities up to a constant (or
/// margins), one per zone; -inf for a zone the classifier never saw.
pub trait RoughLocalizer: Send + Sync {
    fn scores(&self, raw: &[f32], x: &[f64]) -> Vec<f64>;
    /// Writes the fitted parameters under `prefix`; returns what does not fit in arrays (JSON).
    fn save(&self, store: &mut Store, prefix: &str) -> Value;
}

/// Training rows for the rough step.
pub struct RoughData {
    pub raw: Array2<f32>,
    /// Standardised features.
    pub x: Array2<f64>,
    pub zone: Vec<usize>,
    pub zones: usize,
    /// Block of consecutive training images each row belongs to (augmented copies share their
    /// source's block, so a copy never validates its own original).
    pub block: Vec<usize>,
    pub seed: u64,
}

impl RoughData {
    pub fn len(&self) -> usize {
        self.zone.len()
    }

    pub fn is_empty(&self) -> bool {
        self.zone.is_empty()
    }

    pub fn subset(&self, rows: &[usize]) -> RoughData {
        RoughData {
            raw: self.raw.select(Axis(0), rows),
            x: self.x.select(Axis(0), rows),
            zone: rows.iter().map(|&r| self.zone[r]).collect(),
            zones: self.zones,
            block: rows.iter().map(|&r| self.block[r]).collect(),
            seed: self.seed,
        }
    }

    /// Rows held out for a network's early stopping: every seventh block.
    pub fn early_stopping_rows(&self) -> Vec<bool> {
        self.block.iter().map(|b| b % 7 == 3).collect()
    }
}

#[cfg(test)]
impl RoughData {
    /// Unit-test data: the descriptors are the features, every row its own block.
    pub fn from_rows(x: Array2<f64>, zone: Vec<usize>, zones: usize, seed: u64) -> Self {
        let n = zone.len();
        Self {
            raw: x.mapv(|v| v as f32),
            x,
            zone,
            zones,
            block: (0..n).collect(),
            seed,
        }
    }
}

pub type FitFn =
    Box<dyn Fn(&RoughData) -> Result<Box<dyn RoughLocalizer>, RoughError> + Send + Sync>;

/// One setting of a classifier's hyperparameters.
pub struct Candidate {
    pub hyper: Value,
    pub fit: FitFn,
}

/// Cross-validation folds.
pub const FOLDS: usize = 5;

/// Cross-validation score of one candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvScore {
    pub hyper: Value,
    /// Share of out-of-fold training images put in their zone.
    pub accuracy: f64,
}

/// How a rough step was chosen and calibrated (what the map and `map info` show).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoughReport {
    pub kind: RoughKind,
    pub hyper: Value,
    pub cv: Vec<CvScore>,
    pub cv_accuracy: f64,
    /// Softmax temperature fitted to the out-of-fold scores.
    pub temperature: f64,
    /// Out-of-fold confusion counts, true zone (rows) x predicted zone.
    pub confusion: Vec<Vec<u32>>,
    /// How the calibrated probabilities hold on the out-of-fold training images: for each threshold
    /// p, the share of images whose top zone probability is >= p and how often that zone is right.
    #[serde(default)]
    pub reliability: Vec<Reliability>,
    /// Classifier parameters that are not arrays (linfa models, kernels).
    #[serde(default)]
    pub model: Value,
}

impl RoughReport {
    /// How the hyperparameters were chosen, for summaries: "cross-validated 88.0 %", or "not
    /// cross-validated" where the images make no two folds.
    pub fn tuning(&self) -> String {
        if self.cv.is_empty() {
            "not cross-validated".into()
        } else {
            format!("cross-validated {:.1} %", self.cv_accuracy * 100.0)
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reliability {
    pub min_confidence: f64,
    pub coverage: f64,
    pub accuracy: f64,
}

/// Coverage and accuracy of the calibrated top-zone probability on scored out-of-fold images.
fn reliability(scored: &[(usize, &Vec<f64>)], temperature: f64) -> Vec<Reliability> {
    let tops: Vec<(f64, bool)> = scored
        .iter()
        .map(|(z, s)| {
            let p = softmax(s, temperature);
            let best = argmax(&p);
            (p[best], best == *z)
        })
        .collect();
    [0.5, 0.7, 0.8, 0.9, 0.95]
        .into_iter()
        .map(|t| {
            let kept: Vec<bool> = tops
                .iter()
                .filter(|(p, _)| *p >= t)
                .map(|(_, ok)| *ok)
                .collect();
            Reliability {
                min_confidence: t,
                coverage: kept.len() as f64 / tops.len().max(1) as f64,
                accuracy: kept.iter().filter(|k| **k).count() as f64 / kept.len().max(1) as f64,
            }
        })
        .collect()
}

/// A fitted rough step: the model and its report.
pub struct FittedRough {
    pub model: Box<dyn RoughLocalizer>,
    pub report: RoughReport,
}

impl FittedRough {
    /// Calibrated zone probabilities.
    pub fn probabilities(&self, raw: &[f32], x: &[f64]) -> Vec<f64> {
        softmax(&self.model.scores(raw, x), self.report.temperature)
    }
}

pub fn softmax(scores: &[f64], temperature: f64) -> Vec<f64> {
    let m = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return vec![1.0 / scores.len().max(1) as f64; scores.len()];
    }
    let e: Vec<f64> = scores
        .iter()
        .map(|s| ((s - m) / temperature).exp())
        .collect();
    let sum: f64 = e.iter().sum();
    e.iter().map(|v| v / sum).collect()
}

pub fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x > v[best] {
            best = i;
        }
    }
    best
}

/// The fold of each block: blocks dealt round-robin, so each fold spans the whole path.
pub fn fold_of(block: usize) -> usize {
    block % FOLDS
}

fn candidates(kind: RoughKind, data: &RoughData) -> Vec<Candidate> {
    (kind.0.candidates)(data)
}

/// Chooses the hyperparameters by blocked cross-validation, refits on everything, calibrates.
/// `validate` marks the rows that may be held out and scored (originals, not augmented copies).
pub fn fit_rough(
    kind: RoughKind,
    data: &RoughData,
    validate: &[bool],
) -> Result<FittedRough, RoughError> {
    let cands = candidates(kind, data);
    let n = data.len();
    let folds: Vec<usize> = data.block.iter().map(|b| fold_of(*b)).collect();
    let used_folds: Vec<usize> = (0..FOLDS)
        .filter(|f| folds.iter().zip(validate).any(|(g, v)| g == f && *v))
        .collect();
    if used_folds.len() < 2 {
        return Err(RoughError::Fit {
            classifier: kind.name(),
            why: format!("{n} training images make fewer than two cross-validation folds"),
        });
    }
    // Every (candidate, fold) fit is independent: run them all in parallel.
    let jobs: Vec<(usize, usize)> = (0..cands.len())
        .flat_map(|c| used_folds.iter().map(move |f| (c, *f)))
        .collect();
    // Per job: the candidate, and each validated row's class probabilities.
    type FoldScores = (usize, Vec<(usize, Vec<f64>)>);
    let results: Vec<Result<FoldScores, RoughError>> = jobs
        .par_iter()
        .map(|&(c, f)| {
            let train_rows: Vec<usize> = (0..n).filter(|&i| folds[i] != f).collect();
            let test_rows: Vec<usize> = (0..n).filter(|&i| folds[i] == f && validate[i]).collect();
            let model = (cands[c].fit)(&data.subset(&train_rows))?;
            let scored = test_rows
                .iter()
                .map(|&i| {
                    let raw = data.raw.row(i);
                    let x = data.x.row(i);
                    (
                        i,
                        model.scores(
                            raw.as_slice().unwrap_or(&raw.to_vec()),
                            x.as_slice().unwrap_or(&x.to_vec()),
                        ),
                    )
                })
                .collect();
            Ok((c, scored))
        })
        .collect();
    let mut oof: Vec<Vec<Option<Vec<f64>>>> = vec![vec![None; n]; cands.len()];
    for r in results {
        let (c, scored) = r?;
        for (i, s) in scored {
            oof[c][i] = Some(s);
        }
    }
    let accuracy = |c: usize| {
        let (mut hit, mut total) = (0usize, 0usize);
        for (i, s) in oof[c].iter().enumerate() {
            if let Some(s) = s {
                total += 1;
                hit += usize::from(argmax(s) == data.zone[i]);
            }
        }
        hit as f64 / total.max(1) as f64
    };
    let cv: Vec<CvScore> = cands
        .iter()
        .enumerate()
        .map(|(c, cand)| CvScore {
            hyper: cand.hyper.clone(),
            accuracy: accuracy(c),
        })
        .collect();
    // The first best: candidates are listed simplest first.
    let mut chosen = 0;
    for (c, s) in cv.iter().enumerate() {
        if s.accuracy > cv[chosen].accuracy {
            chosen = c;
        }
    }
    let scored: Vec<(usize, &Vec<f64>)> = oof[chosen]
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.as_ref().map(|s| (data.zone[i], s)))
        .collect();
    let temperature = fit_temperature(&scored);
    let mut confusion = vec![vec![0u32; data.zones]; data.zones];
    for (z, s) in &scored {
        confusion[*z][argmax(s)] += 1;
    }
    let model = (cands[chosen].fit)(data)?;
    Ok(FittedRough {
        model,
        report: RoughReport {
            kind,
            hyper: cands[chosen].hyper.clone(),
            cv_accuracy: cv[chosen].accuracy,
            cv,
            temperature,
            confusion,
            reliability: reliability(&scored, temperature),
            model: Value::Null,
        },
    })
}

/// Why `kind` cannot be chosen by cross-validation on `data`: the zones that hold fewer than two
/// training images (a held-out image of such a zone has none of its own zone left to learn from),
/// or too few blocks for two folds. `None` where it can, and always for the nearest
/// representative, which has nothing to tune.
pub fn untunable(
    kind: RoughKind,
    data: &RoughData,
    validate: &[bool],
    zone_names: &[String],
) -> Option<String> {
    if kind == RoughKind::NEAREST {
        return None;
    }
    let mut originals = vec![0usize; data.zones];
    for (z, v) in data.zone.iter().zip(validate) {
        originals[*z] += usize::from(*v);
    }
    let thin: Vec<&str> = originals
        .iter()
        .enumerate()
        .filter(|(_, c)| **c < 2)
        .map(|(z, _)| zone_names.get(z).map_or("?", String::as_str))
        .collect();
    if !thin.is_empty() {
        return Some(format!(
            "{} of {} zones hold one image ({}), too few to cross-validate {}",
            thin.len(),
            data.zones,
            thin.join(", "),
            kind.name()
        ));
    }
    let folds = (0..FOLDS)
        .filter(|f| {
            data.block
                .iter()
                .zip(validate)
                .any(|(b, v)| fold_of(*b) == *f && *v)
        })
        .count();
    (folds < 2).then(|| {
        format!(
            "{} training images make fewer than two cross-validation folds for {}",
            data.len(),
            kind.name()
        )
    })
}

/// The nearest representative fitted as it is, not cross-validated: what the rough step falls
/// back to where a tuned classifier cannot be fitted (zones of one image, where a held-out image
/// has no image of its own zone left and every fold would score it wrong). Its probabilities keep
/// temperature 1.
pub fn fit_nearest_untuned(data: &RoughData) -> Result<FittedRough, RoughError> {
    let model = (nearest::candidates().remove(0).fit)(data)?;
    Ok(FittedRough {
        model,
        report: RoughReport {
            kind: RoughKind::NEAREST,
            hyper: Value::Object(Default::default()),
            cv: Vec::new(),
            cv_accuracy: 0.0,
            temperature: 1.0,
            confusion: vec![vec![0; data.zones]; data.zones],
            reliability: Vec::new(),
            model: Value::Null,
        },
    })
}

/// Refits the classifier a report describes, with its stored hyperparameters, on all of `data`
/// (no cross-validation). The report is kept as it is: its scores, temperature and confusion are
/// those of the tuning that chose the hyperparameters (`map update` without `--retune`).
pub fn refit_rough(report: &RoughReport, data: &RoughData) -> Result<FittedRough, RoughError> {
    let cands = candidates(report.kind, data);
    let Some(chosen) = cands.iter().find(|c| c.hyper == report.hyper) else {
        return Err(RoughError::Fit {
            classifier: report.kind.name(),
            why: format!(
                "the stored hyperparameters {} are not among this omniloc's candidates; tune again",
                report.hyper
            ),
        });
    };
    let model = (chosen.fit)(data)?;
    Ok(FittedRough {
        model,
        report: report.clone(),
    })
}

/// The temperature minimising the negative log-likelihood of the true zones (golden-section
/// search on log T over 1e-3..1e3).
fn fit_temperature(scored: &[(usize, &Vec<f64>)]) -> f64 {
    let nll = |log_t: f64| -> f64 {
        let t = log_t.exp();
        scored
            .iter()
            .map(|(z, s)| -softmax(s, t)[*z].max(1e-12).ln())
            .sum()
    };
    if scored.is_empty() {
        return 1.0;
    }
    let (mut a, mut b) = ((1e-3f64).ln(), (1e3f64).ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if nll(c) < nll(d) {
            b = d;
        } else {
            a = c;
        }
    }
    ((a + b) / 2.0).exp()
}

/// Rebuilds a fitted classifier from a map.
pub fn load_model(
    kind: RoughKind,
    store: &Store,
    prefix: &str,
    json: &Value,
    zones: usize,
    length: usize,
) -> Result<Box<dyn RoughLocalizer>, RoughError> {
    (kind.0.load)(&Stored {
        store,
        prefix,
        json,
        zones,
        length,
    })
}

/// Per-feature standardisation (zero mean, unit variance on the training images).
#[derive(Debug, Clone, PartialEq)]
pub struct Standardiser {
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
}

impl Standardiser {
    pub fn fit(x: ArrayView2<f32>) -> Self {
        let xf = x.mapv(f64::from);
        let mean = xf
            .mean_axis(Axis(0))
            .map(|m| m.to_vec())
            .unwrap_or_default();
        let scale = xf
            .std_axis(Axis(0), 0.0)
            .iter()
            .map(|s| if *s > 1e-12 { *s } else { 1.0 })
            .collect();
        Self { mean, scale }
    }

    pub fn apply(&self, v: &[f32]) -> Vec<f64> {
        v.iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((v, m), s)| (f64::from(*v) - m) / s)
            .collect()
    }

    pub fn apply_rows(&self, x: ArrayView2<f32>) -> Array2<f64> {
        Array2::from_shape_fn(x.dim(), |(i, j)| {
            (f64::from(x[[i, j]]) - self.mean[j]) / self.scale[j]
        })
    }
}

/// Serialises a linfa model to JSON with sorted keys (linfa keeps some parameters in hash maps,
/// whose order would otherwise change the map's bytes from run to run).
pub fn canonical_json<T: Serialize>(model: &T) -> Value {
    // serde_json's Value keeps object keys sorted (no preserve_order feature).
    serde_json::to_value(model).unwrap_or(Value::Null)
}

/// What a new classifier takes: a `Classifier` and its `RoughLocalizer` (here a toy that always
/// says the most common zone); listed in `classifiers!`, maps and flags would name it too.
#[cfg(test)]
mod a_new_classifier {
    use super::*;
    use serde_json::json;

    struct Majority {
        zone: usize,
        zones: usize,
    }

    impl RoughLocalizer for Majority {
        fn scores(&self, _raw: &[f32], _x: &[f64]) -> Vec<f64> {
            (0..self.zones)
                .map(|z| if z == self.zone { 0.0 } else { -1.0 })
                .collect()
        }
        fn save(&self, _store: &mut Store, _prefix: &str) -> Value {
            json!({ "zone": self.zone })
        }
    }

    const TOY: Classifier = Classifier {
        name: "majority",
        about: "The training set's most common zone, whatever the image.",
        candidates: |_| {
            vec![Candidate {
                hyper: json!({}),
                fit: Box::new(|d: &RoughData| {
                    let mut counts = vec![0usize; d.zones];
                    for z in &d.zone {
                        counts[*z] += 1;
                    }
                    let zone = argmax(&counts.iter().map(|c| *c as f64).collect::<Vec<_>>());
                    Ok(Box::new(Majority {
                        zone,
                        zones: d.zones,
                    }) as Box<dyn RoughLocalizer>)
                }),
            }]
        },
        load: |s| {
            let zone = s.json["zone"]
                .as_u64()
                .ok_or_else(|| RoughError::Load("majority: no zone".into()))?
                as usize;
            Ok(Box::new(Majority {
                zone,
                zones: s.zones,
            }))
        },
    };

    #[test]
    fn is_tuned_calibrated_saved_and_read_back_as_the_others_are() {
        let zone: Vec<usize> = (0..40).map(|i| usize::from(i % 4 == 0)).collect();
        let x = Array2::from_shape_fn((40, 3), |(i, j)| (i * 3 + j) as f64);
        let data = RoughData::from_rows(x, zone, 2, 1);
        let kind = RoughKind(&TOY);
        let fitted = fit_rough(kind, &data, &[true; 40]).expect("fit the toy");
        assert_eq!(fitted.report.kind, kind);
        assert_eq!(
            fitted.report.cv_accuracy, 0.75,
            "the majority zone, out of fold"
        );
        assert_eq!(fitted.report.confusion, vec![vec![30, 0], vec![10, 0]]);
        let mut store = Store::new();
        let json = fitted.model.save(&mut store, "rough");
        let stored = Stored {
            store: &store,
            prefix: "rough",
            json: &json,
            zones: 2,
            length: 3,
        };
        let back = (kind.classifier().load)(&stored).expect("read the toy back");
        assert_eq!(back.scores(&[0.0; 3], &[0.0; 3]), vec![0.0, -1.0]);
        // Not listed in `classifiers!`: no flag or map names it.
        assert!("majority".parse::<RoughKind>().is_err());
        assert!("lda".parse::<RoughKind>() == Ok(RoughKind::LDA));
    }
}
