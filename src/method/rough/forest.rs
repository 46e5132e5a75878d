//! Random forest: bootstrap samples, fully grown CART trees (Gini), a random subset of the
//! features tried at every split, class shares of the leaves averaged over the trees (Breiman
//! 2001, as scikit-learn's `RandomForestClassifier`). Cross-validated: the number of trees and the
//! share of features per split.
//!
//! Written here rather than taken from linfa-ensemble: linfa's trees sum class frequencies over a
//! std `HashMap`, whose per-process random iteration order changes the rounding of the Gini sums and
//! the tie-breaks, so the same data and seed gave a different forest (and map) on every run.

use serde_json::{json, Value};

use super::{Candidate, Classifier, RoughData, RoughError, RoughLocalizer};
use crate::rng::Rng;
use crate::store::Store;

pub const CLASSIFIER: Classifier = Classifier {
    name: "rf",
    about: "Random forest (CART trees, features drawn per split).",
    candidates,
    load: |s| Ok(Box::new(Forest::load(s.store, s.prefix, s.zones, s.length)?)),
};

const LEAF: u32 = u32::MAX;

/// All trees in flat arrays; node `i` splits on `feature[i] <= threshold[i]` (left) or is a leaf
/// (`feature[i] == LEAF`) holding class shares `leaf[i * zones..]`.
pub struct Forest {
    zones: usize,
    roots: Vec<u32>,
    feature: Vec<u32>,
    threshold: Vec<f64>,
    left: Vec<u32>,
    right: Vec<u32>,
    leaf: Vec<f32>,
}

pub fn candidates(d: &RoughData) -> Vec<Candidate> {
    let features = d.x.ncols().max(1) as f64;
    // sqrt(d) features (the usual choice for classification) and a wider share.
    let shares = [(features.sqrt() / features).min(1.0), 0.3];
    let mut out = Vec::new();
    for trees in [50usize, 150] {
        for share in shares {
            out.push(Candidate {
                hyper: json!({ "trees": trees, "feature_share": share }),
                fit: Box::new(move |d: &RoughData| {
                    Ok(Box::new(Forest::fit(d, trees, share)) as Box<dyn RoughLocalizer>)
                }),
            });
        }
    }
    out
}

struct Grower<'a> {
    d: &'a RoughData,
    tried: usize,
    rng: Rng,
    forest: &'a mut Forest,
}

impl Grower<'_> {
    fn leaf(&mut self, rows: &[usize]) -> u32 {
        let k = self.forest.zones;
        let mut shares = vec![0f32; k];
        for &r in rows {
            shares[self.d.zone[r]] += 1.0;
        }
        let n = rows.len().max(1) as f32;
        shares.iter_mut().for_each(|s| *s /= n);
        self.push(LEAF, 0.0, &shares)
    }

    fn push(&mut self, feature: u32, threshold: f64, shares: &[f32]) -> u32 {
        let f = &mut *self.forest;
        f.feature.push(feature);
        f.threshold.push(threshold);
        f.left.push(0);
        f.right.push(0);
        f.leaf.extend_from_slice(shares);
        (f.feature.len() - 1) as u32
    }

    /// The best split of `rows` over a random subset of the features: (feature, threshold, gain).
    fn best_split(&mut self, rows: &[usize]) -> Option<(usize, f64)> {
        let k = self.forest.zones;
        let len = self.d.x.ncols();
        let n = rows.len() as f64;
        let mut total = vec![0f64; k];
        for &r in rows {
            total[self.d.zone[r]] += 1.0;
        }
        let gini = |c: &[f64], m: f64| 1.0 - c.iter().map(|v| (v / m) * (v / m)).sum::<f64>();
        let parent = gini(&total, n);
        let mut best: Option<(usize, f64, f64)> = None;
        // Partial Fisher-Yates: the first `tried` entries are the features to try.
        let mut features: Vec<usize> = (0..len).collect();
        let mut order: Vec<(f64, usize)> = Vec::with_capacity(rows.len());
        for i in 0..self.tried.min(len) {
            let j = i + (self.rng.next_u64() % (len - i) as u64) as usize;
            features.swap(i, j);
            let f = features[i];
            order.clear();
            order.extend(rows.iter().map(|&r| (self.d.x[[r, f]], self.d.zone[r])));
            order.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut left = vec![0f64; k];
            for s in 0..order.len() - 1 {
                left[order[s].1] += 1.0;
                if order[s + 1].0 - order[s].0 <= 1e-12 {
                    continue;
                }
                let nl = (s + 1) as f64;
                let nr = n - nl;
                let right: Vec<f64> = total.iter().zip(&left).map(|(t, l)| t - l).collect();
                let score = parent - (nl / n) * gini(&left, nl) - (nr / n) * gini(&right, nr);
                if best.is_none_or(|b| score > b.2 + 1e-12) {
                    best = Some((f, 0.5 * (order[s].0 + order[s + 1].0), score));
                }
            }
        }
        best.filter(|b| b.2 > 1e-12).map(|b| (b.0, b.1))
    }

    fn grow(&mut self, rows: Vec<usize>) -> u32 {
        let pure = rows.iter().all(|&r| self.d.zone[r] == self.d.zone[rows[0]]);
        if rows.len() < 2 || pure {
            return self.leaf(&rows);
        }
        let Some((feature, threshold)) = self.best_split(&rows) else {
            return self.leaf(&rows);
        };
        let (l, r): (Vec<usize>, Vec<usize>) = rows
            .iter()
            .partition(|&&i| self.d.x[[i, feature]] <= threshold);
        let zeros = vec![0f32; self.forest.zones];
        let node = self.push(feature as u32, threshold, &zeros);
        let left = self.grow(l);
        let right = self.grow(r);
        self.forest.left[node as usize] = left;
        self.forest.right[node as usize] = right;
        node
    }
}

impl Forest {
    pub fn fit(d: &RoughData, trees: usize, feature_share: f64) -> Self {
        let n = d.len();
        let tried = ((d.x.ncols() as f64 * feature_share).ceil() as usize).max(1);
        let mut forest = Forest {
            zones: d.zones,
            roots: Vec::with_capacity(trees),
            feature: Vec::new(),
            threshold: Vec::new(),
            left: Vec::new(),
            right: Vec::new(),
            leaf: Vec::new(),
        };
        for t in 0..trees {
            let mut rng = Rng::keyed(&[d.seed, 0xF0E, t as u64]);
            let sample: Vec<usize> = (0..n)
                .map(|_| (rng.next_u64() % n as u64) as usize)
                .collect();
            let mut g = Grower {
                d,
                tried,
                rng,
                forest: &mut forest,
            };
            let root = g.grow(sample);
            forest.roots.push(root);
        }
        forest
    }

    pub fn load(
        store: &Store,
        prefix: &str,
        zones: usize,
        length: usize,
    ) -> Result<Self, RoughError> {
        let (_, roots) = store.u32(&format!("{prefix}.roots"), &[None])?;
        let (shape, feature) = store.u32(&format!("{prefix}.feature"), &[None])?;
        let nodes = shape[0];
        let (_, threshold) = store.f64(&format!("{prefix}.threshold"), &[Some(nodes)])?;
        let (_, left) = store.u32(&format!("{prefix}.left"), &[Some(nodes)])?;
        let (_, right) = store.u32(&format!("{prefix}.right"), &[Some(nodes)])?;
        let (_, leaf) = store.f32(&format!("{prefix}.leaf"), &[Some(nodes), Some(zones)])?;
        let inside = |v: &[u32]| v.iter().all(|i| (*i as usize) < nodes);
        let features_ok = feature.iter().all(|f| *f == LEAF || (*f as usize) < length);
        if !inside(&roots) || !inside(&left) || !inside(&right) || !features_ok {
            return Err(RoughError::Load(
                "rf: a node points outside the forest".into(),
            ));
        }
        Ok(Self {
            zones,
            roots,
            feature,
            threshold,
            left,
            right,
            leaf,
        })
    }
}

impl RoughLocalizer for Forest {
    fn scores(&self, _raw: &[f32], x: &[f64]) -> Vec<f64> {
        let mut shares = vec![0f64; self.zones];
        for &root in &self.roots {
            let mut i = root as usize;
            // A tree is at most as deep as it has nodes; the bound guards a damaged map.
            for _ in 0..self.feature.len() {
                let f = self.feature[i];
                if f == LEAF {
                    break;
                }
                i = if x[f as usize] <= self.threshold[i] {
                    self.left[i]
                } else {
                    self.right[i]
                } as usize;
            }
            for (s, v) in shares
                .iter_mut()
                .zip(&self.leaf[i * self.zones..(i + 1) * self.zones])
            {
                *s += f64::from(*v);
            }
        }
        let total = self.roots.len().max(1) as f64;
        // Log class shares, floored so that an unvoted zone keeps a small probability.
        shares.iter().map(|v| ((v + 0.01) / total).ln()).collect()
    }

    fn save(&self, store: &mut Store, prefix: &str) -> Value {
        let nodes = self.feature.len();
        store.put_u32(&format!("{prefix}.roots"), &[self.roots.len()], &self.roots);
        store.put_u32(&format!("{prefix}.feature"), &[nodes], &self.feature);
        store.put_f64(&format!("{prefix}.threshold"), &[nodes], &self.threshold);
        store.put_u32(&format!("{prefix}.left"), &[nodes], &self.left);
        store.put_u32(&format!("{prefix}.right"), &[nodes], &self.right);
        store.put_f32(&format!("{prefix}.leaf"), &[nodes, self.zones], &self.leaf);
        json!({ "nodes": nodes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn separates_classes_and_repeats_itself() {
        let mut rng = Rng::new(2);
        let n = 90;
        let zone: Vec<usize> = (0..n).map(|i| i % 3).collect();
        let x = Array2::from_shape_fn(
            (n, 5),
            |(i, j)| if j == zone[i] { 2.0 } else { 0.0 } + rng.normal(),
        );
        let d = RoughData::from_rows(x.clone(), zone.clone(), 3, 3);
        let f = Forest::fit(&d, 30, 0.5);
        let right = (0..n)
            .filter(|&i| {
                super::super::argmax(&f.scores(&[], x.row(i).as_slice().unwrap())) == zone[i]
            })
            .count();
        assert!(right >= 85, "{right}/{n} on the training data");
        let g = Forest::fit(&d, 30, 0.5);
        assert_eq!(
            (f.feature, f.threshold, f.leaf),
            (g.feature, g.threshold, g.leaf)
        );
    }
}
