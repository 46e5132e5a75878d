//! Nearest map images of a descriptor, at a cost that does not grow with the map.
//!
//! A set of map images (a zone, or the whole map) below [`APPROXIMATE_FROM`] images is searched
//! exactly, every image compared, as before. A larger set gets an inverted-file index (IVF, as in
//! FAISS's `IndexIVFFlat`): a coarse k-means of the set into about sqrt(n) lists; a query is
//! compared with the lists' centroids, then with every image of the nearest lists (about [`CANDIDATES`] images).
//! The index is built when a map is first searched (not stored: the map's bytes do not depend
//! on it), deterministically: centroids start at evenly spaced images and move by a fixed number
//! of Lloyd iterations, with no random numbers, so the same map gives the same answers.
//!
//! Why not a graph index: hnsw_rs (the pure-Rust HNSW) draws each node's level from an
//! OS-seeded generator, so two builds of one map give two graphs and, now and then, two
//! answers; omniloc promises the same estimates for the same inputs. IVF is deterministic, its
//! recall is set by one number (the probes), and its lists are contiguous scans (the index keeps
//! a copy of its images' descriptors in list order: memory for speed).

use ndarray::ArrayView2;
use rayon::prelude::*;

/// Sets of at least this many images are searched through an index.
pub const APPROXIMATE_FROM: usize = 4096;
/// Images a query is compared with through an index, about: the lists probed are as many as
/// hold this many images (at least [`MIN_PROBES`], at most a quarter of the lists). A fixed
/// number of lists would scan sqrt(n) times it: too few images of a zone's small lists (recall
/// 0.93 at 500,000 tiled images with 12) or too many of the whole map's large ones.
pub const CANDIDATES: usize = 8192;
pub const MIN_PROBES: usize = 12;
const LLOYD_ITERATIONS: usize = 8;
/// Images the centroids are fitted on, per list (FAISS's rule of thumb is 30 to 256).
const TRAINING_PER_LIST: usize = 64;

/// Squared Euclidean distance of two descriptors, the one every search of omniloc uses; summed
/// in eight lanes so the compiler can use SIMD (a single running sum of floats must be added in
/// order, which keeps it scalar and about eight times slower).
pub fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| (x - y) * (x - y))
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            let d = x[l] - y[l];
            lanes[l] += d * d;
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// An inverted file over some of a map's images.
#[derive(Debug, Clone)]
struct InvertedFile {
    length: usize,
    /// lists x length
    centroids: Vec<f32>,
    /// The lists' map image indices (each ascending) and descriptors, list after list (a copy, so
    /// a probe reads one contiguous run of memory instead of rows scattered over the map), and
    /// where each list starts in them.
    ids: Vec<u32>,
    vectors: Vec<f32>,
    starts: Vec<usize>,
    /// Lists probed per query: as many as hold about [`CANDIDATES`] images.
    probes: usize,
}

impl InvertedFile {
    fn build(descriptors: ArrayView2<f32>, rows: &[usize]) -> InvertedFile {
        let length = descriptors.ncols();
        let n = rows.len();
        let lists = ((n as f64).sqrt().round() as usize).clamp(2, 4096);
        let row = |i: usize| descriptors.row(i).to_vec();
        // Fitted on evenly spaced images (the whole set when it is small enough).
        let training_n = (lists * TRAINING_PER_LIST).min(n);
        let training: Vec<Vec<f32>> = (0..training_n)
            .map(|t| row(rows[t * n / training_n]))
            .collect();
        let mut centroids: Vec<f32> = (0..lists)
            .flat_map(|c| training[c * training_n / lists].clone())
            .collect();
        let nearest = |centroids: &[f32], v: &[f32]| -> usize {
            let mut best = (0usize, f32::INFINITY);
            for (c, centroid) in centroids.chunks_exact(length).enumerate() {
                let d = squared_distance(centroid, v);
                if d < best.1 {
                    best = (c, d);
                }
            }
            best.0
        };
        for _ in 0..LLOYD_ITERATIONS {
            let assigned: Vec<usize> = training
                .par_iter()
                .map(|v| nearest(&centroids, v))
                .collect();
            let mut sums = vec![0f64; lists * length];
            let mut counts = vec![0usize; lists];
            for (v, &c) in training.iter().zip(&assigned) {
                counts[c] += 1;
                for (s, x) in sums[c * length..(c + 1) * length].iter_mut().zip(v) {
                    *s += f64::from(*x);
                }
            }
            for c in 0..lists {
                // An emptied list keeps its centroid (it may catch images of the full set).
                if counts[c] > 0 {
                    for j in 0..length {
                        centroids[c * length + j] =
                            (sums[c * length + j] / counts[c] as f64) as f32;
                    }
                }
            }
        }
        let assigned: Vec<usize> = rows
            .par_iter()
            .map(|&i| match descriptors.row(i).as_slice() {
                Some(r) => nearest(&centroids, r),
                None => nearest(&centroids, &row(i)),
            })
            .collect();
        let mut members = vec![Vec::new(); lists];
        for (&i, &c) in rows.iter().zip(&assigned) {
            members[c].push(i as u32);
        }
        let mut vectors = Vec::with_capacity(n * length);
        let mut starts = Vec::with_capacity(lists + 1);
        for list in &members {
            starts.push(vectors.len() / length.max(1));
            for &i in list {
                vectors.extend(descriptors.row(i as usize).iter().copied());
            }
        }
        starts.push(vectors.len() / length.max(1));
        let per_list = n.div_ceil(lists).max(1);
        InvertedFile {
            length,
            centroids,
            ids: members.concat(),
            vectors,
            starts,
            probes: CANDIDATES
                .div_ceil(per_list)
                .clamp(MIN_PROBES, (lists / 4).max(MIN_PROBES))
                .min(lists),
        }
    }

    /// The images of the lists nearest `query`, with their descriptors.
    fn candidates(&self, query: &[f32]) -> impl Iterator<Item = (u32, &[f32])> + '_ {
        let mut order: Vec<(f32, usize)> = self
            .centroids
            .chunks_exact(self.length)
            .enumerate()
            .map(|(c, centroid)| (squared_distance(centroid, query), c))
            .collect();
        let probes = self.probes;
        order.select_nth_unstable_by(probes - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        order.truncate(probes);
        order.sort_by_key(|o| o.1);
        order.into_iter().flat_map(move |(_, c)| {
            let (from, to) = (self.starts[c], self.starts[c + 1]);
            let run = &self.vectors[from * self.length..to * self.length];
            self.ids[from..to]
                .iter()
                .copied()
                .zip(run.chunks_exact(self.length))
        })
    }
}

/// The nearest images of one set of map images (a zone, or the whole map).
#[derive(Debug, Clone)]
pub struct Searcher {
    rows: Vec<u32>,
    index: Option<InvertedFile>,
}

impl Searcher {
    pub fn build(descriptors: ArrayView2<f32>, rows: &[usize]) -> Searcher {
        Searcher {
            rows: rows.iter().map(|&r| r as u32).collect(),
            index: (rows.len() >= APPROXIMATE_FROM).then(|| InvertedFile::build(descriptors, rows)),
        }
    }

    /// Searched through an index (not every image compared).
    pub fn is_approximate(&self) -> bool {
        self.index.is_some()
    }

    /// The `k` nearest images to `query`, as (map image, squared distance), nearest first (ties:
    /// the lower index first).
    pub fn nearest(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
    ) -> Vec<(usize, f32)> {
        let mut best: Vec<(f32, u32)> = Vec::with_capacity(k + 1);
        let mut consider = |i: u32, row: &[f32]| {
            let d = squared_distance(row, query);
            let worse = best.len() == k && best.last().is_some_and(|w| (d, i) >= *w);
            if !worse {
                let at = best.partition_point(|b| (b.0, b.1) < (d, i));
                best.insert(at, (d, i));
                best.truncate(k);
            }
        };
        match &self.index {
            Some(ivf) => ivf.candidates(query).for_each(|(i, row)| consider(i, row)),
            None => {
                for &i in &self.rows {
                    consider(i, descriptors.row(i as usize).as_slice().unwrap_or(&[]));
                }
            }
        }
        best.into_iter().map(|(d, i)| (i as usize, d)).collect()
    }
}

/// The searchers of a map: one per zone and one over every image.
#[derive(Debug, Clone)]
pub struct MapSearch {
    pub zones: Vec<Searcher>,
    pub global: Searcher,
}

impl MapSearch {
    pub fn build(descriptors: ArrayView2<f32>, members: &[Vec<usize>]) -> MapSearch {
        let all: Vec<usize> = (0..descriptors.nrows()).collect();
        MapSearch {
            zones: members
                .iter()
                .map(|m| Searcher::build(descriptors, m))
                .collect(),
            global: Searcher::build(descriptors, &all),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn exact_below_the_threshold_and_close_above() {
        let mut rng = crate::rng::Rng::new(3);
        // Points along a path (as a robot's images are), with noise.
        let n = APPROXIMATE_FROM + 500;
        let d = Array2::from_shape_fn((n, 16), |(i, j)| {
            ((i as f32) * 0.01 + j as f32).sin() + 0.05 * rng.normal() as f32
        });
        let all: Vec<usize> = (0..n).collect();
        let few: Vec<usize> = (0..1000).collect();
        let exact = Searcher::build(d.view(), &few);
        assert!(!exact.is_approximate());
        let ivf = Searcher::build(d.view(), &all);
        assert!(ivf.is_approximate());
        let mut hits = 0;
        for q in (0..n).step_by(97) {
            let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.01).collect();
            let scan = (0..n)
                .map(|i| (squared_distance(d.row(i).as_slice().unwrap(), &query), i))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .unwrap()
                .1;
            hits += usize::from(ivf.nearest(d.view(), &query, 1)[0].0 == scan);
            let top = exact.nearest(d.view(), &query, 3);
            assert!(top.windows(2).all(|w| w[0].1 <= w[1].1), "{top:?}");
        }
        let total = n.div_ceil(97);
        assert!(
            hits as f64 >= 0.95 * total as f64,
            "recall@1 {hits}/{total}"
        );
        // Built twice, the same lists.
        let again = Searcher::build(d.view(), &all);
        let (a, b) = (again.index.unwrap(), ivf.index.unwrap());
        assert_eq!((a.ids, a.starts), (b.ids, b.starts));
    }
}
