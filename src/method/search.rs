//! Nearest map images of a descriptor, at a cost that does not grow with the map.
//!
//! Every set of map images a query is searched in (a zone, or the whole map) keeps its images'
//! descriptors projected on the map's 32 principal axes, and each image's distance from that
//! subspace (a quarter of the descriptors' memory at 256 values, where the index used to keep a
//! whole copy). Both give a lower bound of an image's true distance from a query (the projection
//! cannot lengthen a difference, and the parts off the subspace differ by at least the
//! difference of their lengths), which costs an eighth of the true distance at 256 values. A
//! search bounds every candidate, takes the true distance of the few with the lowest bounds,
//! and then only of those whose bound could still beat the k-th best: the answer is the exact
//! nearest of the candidates, the same as comparing every one of them in full, at a fraction of
//! the full distances. Queries that come together (`localize` takes a log's frames 64 at a time)
//! take their bounds through one matrix product of the set's projected images with theirs
//! ([`Searcher::nearest_batch`], for sets searched exactly): the same answers, 2-3x faster from
//! 5,000 images on.
//!
//! Below [`APPROXIMATE_FROM`] images every image of the set is a candidate (exact search).
//! A larger set gets an inverted file (IVF, as in FAISS's `IndexIVFFlat`) in the projected
//! space: a coarse k-means of the set into about sqrt(n) lists; a query's candidates are the
//! images of the lists whose centroids are nearest (about [`CANDIDATES`] images).
//!
//! The costly part of the searchers, the principal axes and the large sets' lists, is built when
//! a map is written and kept in its file ([`StoredIndex`]); the rest is derived at a loaded
//! map's first search (a map without it has its searchers built there). Either way
//! deterministically: the principal axes come from a fixed sample, the centroids start at evenly
//! spaced images and move by a fixed number of Lloyd iterations, with no random numbers, and the
//! work split over threads is joined in order (the same map bytes on one thread or several).
//! Plain threads, not rayon's: a first search inside a rayon loop must not steal another query's
//! work while it builds (that query would wait on the same build).
//!
//! Why the inverted file and not a graph by default: a map grows by recording the same rooms
//! again, and among near twins of one place a graph (HNSW) finds the exact nearest for only
//! 10-43 % of the queries at any breadth measured, where the inverted file finds it for all
//! (docs/measurements.md). Among other places a graph is the faster: [`SearchKind::Graph`]
//! (usearch's, chosen over hnsw_rs by measurement: half its query time, a third of its build).

use ndarray::ArrayView2;

mod graph;
use crate::store::SharedBytes;
use graph::Graph;
pub use graph::{expansion_search, EXPANSION_SEARCH};

/// Sets of at least this many images are searched through an index.
pub const APPROXIMATE_FROM: usize = 2048;
/// Under [`SearchKind::Graph`], sets of at least this many images are searched through a graph
/// (a zone of 2,004 permuted tiled images took 0.19 ms a query exactly, one of 3,674 0.05 ms
/// through its graph; at 600 images the exact search is the faster).
pub const GRAPH_FROM: usize = 1024;
/// Images a query is compared with through an index, about: the lists probed are as many as
/// hold this many images (at least [`MIN_PROBES`], at most a quarter of the lists). A fixed
/// number of lists would scan sqrt(n) times it: too few images of a zone's small lists (recall
/// 0.93 at 500,000 tiled images with 12) or too many of the whole map's large ones.
pub const CANDIDATES: usize = 8192;
/// Lists a query probes at least: from about 260,000 images of a set on, where sqrt(n) lists
/// hold more than [`CANDIDATES`] / 16 images each. With 12, the whole map of 584,100 images
/// (a 5,841-image map of real renders, tiled) had recall@1 0.985; with 16, 0.995.
pub const MIN_PROBES: usize = 16;
/// Sets searched exactly from this many images on are searched in batches through a matrix
/// product when queries come together ([`Searcher::nearest_batch`]). Measured (`bench --scale`,
/// 60 queries together, one thread): a set of 600 images 0.013 ms a query against 0.017 alone,
/// 5,100 0.039 against 0.092, 50,100 0.27 against 0.87; zones of tens of images the same.
pub const BATCH_FROM: usize = 256;
/// Images of a set in one matrix product with a group of queries: 512 KB of projected images.
const BATCH_BLOCK: usize = 4096;
/// What a distance taken through a matrix product (|x|^2 + |q|^2 - 2 x.q) may be off by,
/// relative to |x|^2 + |q|^2, for vectors of `length` values: the worst rounding in f32 of the
/// two squared lengths and the product (each under `length` units in the last place of the sums
/// they add), 4 n u with margin; the batch lowers its bounds by it.
fn product_slack(length: usize) -> f32 {
    4.0 * length as f32 * (f32::EPSILON / 2.0)
}
/// Principal axes a set's descriptors are projected on for the lower bounds.
pub const PROJECTED_LENGTH: usize = 32;
/// Images the principal axes are fitted on, evenly spaced over the set.
const AXES_SAMPLE: usize = 4096;
const LLOYD_ITERATIONS: usize = 8;
/// Images the centroids are fitted on, per list (FAISS's rule of thumb is 30 to 256).
const TRAINING_PER_LIST: usize = 64;
/// Candidates whose true distance is taken before any is skipped, at least.
const FIRST_ROUND: usize = 16;

/// How a map's large sets are searched. Small sets (under [`APPROXIMATE_FROM`] images) are
/// searched exactly either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SearchKind {
    /// Through an inverted file: the nearest of about [`CANDIDATES`] images, a near-constant
    /// cost per query (recall@1 1.00 against the exact search on the maps measured).
    #[default]
    Indexed,
    /// Every image of the set a candidate: the exact nearest, at a cost that grows with the set
    /// (the bounds still spare most full distances).
    Exact,
    /// Through a graph (HNSW, usearch's): a cost that barely grows with the set, and the exact
    /// nearest where the map's places differ (recall@1 1.00 on 50,100 tiled images of other
    /// places), but not among near twins of one place (a map of the same rooms recorded again
    /// and again: 0.10-0.42 there). Each large set's graph is built at its first search, on
    /// one thread (5 s at 50,100 images), and holds a copy of the set's descriptors.
    Graph,
}

impl SearchKind {
    /// The smallest set searched through an index.
    fn index_from(self) -> usize {
        match self {
            SearchKind::Indexed => APPROXIMATE_FROM,
            SearchKind::Exact | SearchKind::Graph => usize::MAX,
        }
    }
}

impl std::fmt::Display for SearchKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SearchKind::Indexed => "indexed",
            SearchKind::Exact => "exact",
            SearchKind::Graph => "graph",
        })
    }
}

impl std::str::FromStr for SearchKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "indexed" => Ok(SearchKind::Indexed),
            "exact" => Ok(SearchKind::Exact),
            "graph" => Ok(SearchKind::Graph),
            _ => Err(format!("search {s:?}: expected indexed, exact or graph")),
        }
    }
}

/// Squared Euclidean distance of two descriptors, the one every search of omniloc uses.
pub fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    sum_in_lanes(a, b, |x, y| (x - y) * (x - y))
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    sum_in_lanes(a, b, |x, y| x * y)
}

/// The sum of `term` over the pairs of `a` and `b`, in eight lanes so the compiler can use SIMD
/// (a single running sum of floats must be added in order, which keeps it scalar and about
/// eight times slower).
#[inline(always)]
fn sum_in_lanes(a: &[f32], b: &[f32], term: impl Fn(f32, f32) -> f32) -> f32 {
    let mut lanes = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| term(*x, *y))
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            lanes[l] += term(x[l], y[l]);
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// `f` over `0..n` in contiguous pieces on plain threads, the pieces' results in order (so the
/// result does not depend on the number of threads).
fn in_pieces<T: Send>(n: usize, f: impl Fn(std::ops::Range<usize>) -> Vec<T> + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .clamp(1, 8)
        .min(n.div_ceil(1024).max(1));
    if threads == 1 {
        return f(0..n);
    }
    let f = &f;
    std::thread::scope(|s| {
        let pieces: Vec<_> = (0..threads)
            .map(|t| s.spawn(move || f(t * n / threads..(t + 1) * n / threads)))
            .collect();
        pieces
            .into_iter()
            .flat_map(|p| p.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    })
}

/// The `width`-long rows of `values` at `picks`, in that order, into a vector sized first.
fn gathered(values: &[f32], width: usize, picks: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(picks.len() * width);
    for &i in picks {
        out.extend_from_slice(&values[i * width..(i + 1) * width]);
    }
    out
}

/// The rounding a query's lower bounds may carry, for a query of squared length `query_whole`
/// about the projection's mean: a candidate is skipped only when its bound exceeds the k-th
/// best by more than that ([`ruled_out`]).
fn bound_rounding(query_whole: f32) -> f32 {
    1e-5 * query_whole + f32::MIN_POSITIVE
}

/// No image whose lower bound is `bound` can be among the k nearest in `best` (the k nearest
/// so far, ascending): `best` is full and its k-th beats the bound by more than the rounding.
fn ruled_out(best: &[(f32, u32)], k: usize, bound: f32, rounding: f32) -> bool {
    best.len() == k
        && best
            .last()
            .is_some_and(|w| bound > w.0 * (1.0 + 1e-4) + rounding)
}

/// `(d, i)` into `best` (the k nearest so far, ascending, ties to the lower image) if it belongs.
fn offer(best: &mut Vec<(f32, u32)>, k: usize, d: f32, i: u32) {
    if best.len() == k && best.last().is_some_and(|w| (d, i) >= *w) {
        return;
    }
    let at = best.partition_point(|b| *b < (d, i));
    best.insert(at, (d, i));
    best.truncate(k);
}

fn row_of<'a>(descriptors: &ArrayView2<'a, f32>, i: usize) -> std::borrow::Cow<'a, [f32]> {
    let row = descriptors.index_axis_move(ndarray::Axis(0), i);
    match row.to_slice() {
        Some(r) => std::borrow::Cow::Borrowed(r),
        None => std::borrow::Cow::Owned(row.to_vec()),
    }
}

/// A map's mean and principal axes.
#[derive(Debug, Clone)]
struct Projection {
    length: usize,
    mean: Vec<f32>,
    /// axes x length, orthonormal rows (at most [`PROJECTED_LENGTH`])
    axes: Vec<f32>,
}

impl Projection {
    /// Fitted on evenly spaced images of `rows`: through the length x length covariance, or,
    /// with fewer images than values (a long CNN layer), through the images' m x m Gram matrix,
    /// whose eigenvectors carried back give the same axes at the smaller cost.
    fn fit(descriptors: &ArrayView2<f32>, rows: &[usize]) -> Projection {
        let length = descriptors.ncols();
        let m = rows.len().min(AXES_SAMPLE);
        let sample: Vec<usize> = (0..m).map(|t| rows[t * rows.len() / m]).collect();
        let mut mean = vec![0f64; length];
        for &i in &sample {
            for (s, x) in mean.iter_mut().zip(descriptors.row(i)) {
                *s += f64::from(*x);
            }
        }
        mean.iter_mut().for_each(|s| *s /= m.max(1) as f64);
        let centred = ndarray::Array2::from_shape_fn((m, length), |(r, j)| {
            f64::from(descriptors[[sample[r], j]]) - mean[j]
        });
        let through_gram = m < length;
        let product = if through_gram {
            centred.dot(&centred.t())
        } else {
            centred.t().dot(&centred)
        };
        let size = product.nrows();
        let eigen = faer::Mat::<f64>::from_fn(size, size, |i, j| product[[i, j]])
            .self_adjoint_eigen(faer::Side::Lower);
        // Eigenvalues ascend: the principal axes are the last columns. Axes of (numerically)
        // no variance are left out: carried back from the Gram matrix they would not be unit
        // vectors. Any orthonormal rows keep the bounds true, so without a decomposition the
        // first coordinates serve.
        let mut axes = Vec::new();
        match eigen {
            Ok(e) => {
                let (u, s) = (e.U(), e.S());
                let top = if size > 0 { s[size - 1].max(0.0) } else { 0.0 };
                for a in 0..PROJECTED_LENGTH.min(size) {
                    let col = size - 1 - a;
                    let value = s[col];
                    if !(value > 1e-9 * top && value > 0.0) {
                        break;
                    }
                    if through_gram {
                        let norm = value.sqrt();
                        axes.extend((0..length).map(|j| {
                            ((0..m).map(|r| centred[[r, j]] * u[(r, col)]).sum::<f64>() / norm)
                                as f32
                        }));
                    } else {
                        axes.extend((0..length).map(|j| u[(j, col)] as f32));
                    }
                }
            }
            Err(_) => {
                for a in 0..PROJECTED_LENGTH.min(length) {
                    axes.extend((0..length).map(|j| f32::from(u8::from(j == a))));
                }
            }
        }
        Projection {
            length,
            mean: mean.iter().map(|&v| v as f32).collect(),
            axes,
        }
    }

    /// `rows` on the axes (rows x projected length) and their distances from the subspace.
    fn project(&self, descriptors: &ArrayView2<f32>, rows: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let width = self.projected_length();
        // One piece per thread, each written into its own buffers.
        let pieces: Vec<(Vec<f32>, Vec<f32>)> = in_pieces(rows.len(), |r| {
            let mut projected = vec![0f32; r.len() * width];
            let mut off_axes = Vec::with_capacity(r.len());
            let first = r.start;
            for t in r {
                let out = &mut projected[(t - first) * width..(t - first + 1) * width];
                off_axes.push(self.apply(&row_of(descriptors, rows[t]), out).0);
            }
            vec![(projected, off_axes)]
        });
        let mut projected = Vec::with_capacity(rows.len() * width);
        let mut off_axes = Vec::with_capacity(rows.len());
        for (p, o) in pieces {
            projected.extend_from_slice(&p);
            off_axes.extend_from_slice(&o);
        }
        (projected, off_axes)
    }

    fn projected_length(&self) -> usize {
        self.axes.len() / self.length.max(1)
    }

    /// `v` on the axes (into `out`), its distance from their subspace, and its squared
    /// distance from the mean.
    fn apply(&self, v: &[f32], out: &mut [f32]) -> (f32, f32) {
        let centred: Vec<f32> = v.iter().zip(&self.mean).map(|(x, m)| x - m).collect();
        let whole: f64 = centred.iter().map(|c| f64::from(*c) * f64::from(*c)).sum();
        let mut on_axes = 0f64;
        for (o, axis) in out.iter_mut().zip(self.axes.chunks_exact(self.length)) {
            *o = dot(axis, &centred);
            on_axes += f64::from(*o) * f64::from(*o);
        }
        ((whole - on_axes).max(0.0).sqrt() as f32, whole as f32)
    }
}

/// The coarse lists of an inverted file, in the projected space.
#[derive(Debug, Clone)]
struct Lists {
    /// lists x projected length
    centroids: Vec<f32>,
    /// Where each list starts in the searcher's order, and where the last ends.
    starts: Vec<usize>,
    /// Lists probed per query: as many as hold about [`CANDIDATES`] images.
    probes: usize,
    /// Each image's distance from its list's centroid (in search order), and per list the
    /// smallest and largest of them: with the query's distance from the centroid they bound
    /// an image's projected distance from below (the triangle inequality) for the cost of a
    /// subtraction, where its own bound costs a distance in the projected space.
    to_centroid: Vec<f32>,
    radii: Vec<(f32, f32)>,
}

/// A list a query probes: its images' range in the searcher's order, the query's distance from
/// its centroid, and the list's radii.
struct Probe {
    list: usize,
    range: std::ops::Range<usize>,
    from_centroid: f32,
    radii: (f32, f32),
}

fn nearest_centroid(centroids: &[f32], width: usize, v: &[f32]) -> usize {
    let mut best = (0usize, f32::INFINITY);
    for (c, centroid) in centroids.chunks_exact(width).enumerate() {
        let d = squared_distance(centroid, v);
        if d < best.1 {
            best = (c, d);
        }
    }
    best.0
}

impl Lists {
    /// Lists of `projected` (n x width), and the order that puts each list's images together
    /// (ascending within a list).
    fn build(projected: &[f32], width: usize) -> (Lists, Vec<usize>) {
        let n = projected.len() / width;
        let lists = ((n as f64).sqrt().round() as usize).clamp(2, 4096);
        let at = |i: usize| &projected[i * width..(i + 1) * width];
        // Fitted on evenly spaced images (the whole set when it is small enough).
        let training_n = (lists * TRAINING_PER_LIST).min(n);
        let training: Vec<usize> = (0..training_n).map(|t| t * n / training_n).collect();
        let mut centroids: Vec<f32> = (0..lists)
            .flat_map(|c| at(training[c * training_n / lists]).to_vec())
            .collect();
        for _ in 0..LLOYD_ITERATIONS {
            let assigned = in_pieces(training_n, |r| {
                r.map(|t| nearest_centroid(&centroids, width, at(training[t])))
                    .collect()
            });
            let mut sums = vec![0f64; lists * width];
            let mut counts = vec![0usize; lists];
            for (&i, &c) in training.iter().zip(&assigned) {
                counts[c] += 1;
                for (s, x) in sums[c * width..(c + 1) * width].iter_mut().zip(at(i)) {
                    *s += f64::from(*x);
                }
            }
            for c in 0..lists {
                // An emptied list keeps its centroid (it may catch images of the full set).
                if counts[c] > 0 {
                    for j in 0..width {
                        centroids[c * width + j] = (sums[c * width + j] / counts[c] as f64) as f32;
                    }
                }
            }
        }
        let assigned = in_pieces(n, |r| {
            r.map(|i| nearest_centroid(&centroids, width, at(i)))
                .collect()
        });
        let mut members = vec![Vec::new(); lists];
        for (i, &c) in assigned.iter().enumerate() {
            members[c].push(i);
        }
        let mut starts = Vec::with_capacity(lists + 1);
        let mut order = Vec::with_capacity(n);
        for list in &members {
            starts.push(order.len());
            order.extend_from_slice(list);
        }
        starts.push(order.len());
        (
            Lists::arrange(projected, width, centroids, starts, &order),
            order,
        )
    }

    /// The lists of a set of images projected `width` wide, when it has at least `index_from`
    /// of them (else none: every image a candidate).
    fn of(projected: &[f32], width: usize, index_from: usize) -> Option<(Lists, Vec<usize>)> {
        let n = projected.len() / width.max(1);
        (n >= index_from && width > 0).then(|| Lists::build(projected, width))
    }

    /// The lists of `projected` (n x width) whose centroids and members are known (`order`
    /// holds the images list after list, `starts` where each list begins): what is cheap to
    /// derive from them, the images' distances from their centroids and the probes.
    fn arrange(
        projected: &[f32],
        width: usize,
        centroids: Vec<f32>,
        starts: Vec<usize>,
        order: &[usize],
    ) -> Lists {
        let n = order.len();
        let lists = starts.len().saturating_sub(1);
        let at = |i: usize| &projected[i * width..(i + 1) * width];
        let mut to_centroid = Vec::with_capacity(n);
        let mut radii = Vec::with_capacity(lists);
        for (c, list) in starts.windows(2).enumerate() {
            let centroid = &centroids[c * width..(c + 1) * width];
            let from = to_centroid.len();
            to_centroid.extend(
                order[list[0]..list[1]]
                    .iter()
                    .map(|&i| squared_distance(at(i), centroid).sqrt()),
            );
            let spread = to_centroid[from..]
                .iter()
                .fold((f32::INFINITY, 0f32), |(lo, hi), &r| (lo.min(r), hi.max(r)));
            radii.push(spread);
        }
        let per_list = n.div_ceil(lists.max(1)).max(1);
        let probes = CANDIDATES
            .div_ceil(per_list)
            .clamp(MIN_PROBES, (lists / 4).max(MIN_PROBES))
            .min(lists);
        Lists {
            centroids,
            starts,
            probes,
            to_centroid,
            radii,
        }
    }

    /// Stored lists of a set of `rows` (ascending map images) read back; they must have
    /// passed [`StoredIndex::check`] (the order a permutation of the set, the starts its lists).
    fn from_stored(
        projected: &[f32],
        width: usize,
        rows: &[usize],
        stored: &StoredLists,
    ) -> (Lists, Vec<usize>) {
        let order: Vec<usize> = stored
            .order
            .iter()
            .map(|&i| rows.binary_search(&(i as usize)).unwrap_or(0))
            .collect();
        let starts = stored.starts.iter().map(|&s| s as usize).collect();
        (
            Lists::arrange(projected, width, stored.centroids.clone(), starts, &order),
            order,
        )
    }

    /// How far a probed list's images lie from the query at least, in the projected space, for
    /// lying nearer their own centroid than the nearest list's: beyond the plane halfway between
    /// the two centroids, whose distance from the query is (d_probe^2 - d_nearest^2) / 2|apart|.
    /// Less what rounding could have put on the wrong side of the plane when the images were
    /// assigned (relative to the squares involved); at most 0 for the nearest list itself. For
    /// a query's single nearest on maps tiled with other places this spares a quarter to a half
    /// of the images' own bounds (`bench --scale --scale-copies permuted`: 8,773 to 6,515 a
    /// query at 200,100 images); for its 16 nearest, as `locate` asks, the looser bar lets most
    /// lists through.
    #[inline]
    fn plane_gap(&self, nearest: &Probe, probe: &Probe) -> f32 {
        let width = self.centroids.len() / self.radii.len().max(1);
        let centroid = |c: usize| &self.centroids[c * width..(c + 1) * width];
        let apart = f64::from(squared_distance(
            centroid(nearest.list),
            centroid(probe.list),
        ))
        .sqrt();
        if apart <= 0.0 {
            return 0.0;
        }
        let (from, from_nearest) = (
            f64::from(probe.from_centroid),
            f64::from(nearest.from_centroid),
        );
        let far = f64::from(probe.radii.1);
        let rounding = 1e-5 * (from * from + far * far + apart * apart) / apart;
        ((from * from - from_nearest * from_nearest) / (2.0 * apart) - rounding) as f32
    }

    /// The lists nearest `projected_query`, nearest first.
    fn probed(&self, projected_query: &[f32]) -> Vec<Probe> {
        let width = projected_query.len();
        let mut order: Vec<(f32, usize)> = self
            .centroids
            .chunks_exact(width)
            .enumerate()
            .map(|(c, centroid)| (squared_distance(centroid, projected_query), c))
            .collect();
        let probes = self.probes.min(order.len());
        if probes == 0 {
            return Vec::new();
        }
        order.select_nth_unstable_by(probes - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        order.truncate(probes);
        // Nearest first: the first list's images set the bar the others' bounds must pass.
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        order
            .into_iter()
            .map(|(d, c)| Probe {
                list: c,
                range: self.starts[c]..self.starts[c + 1],
                from_centroid: d.sqrt(),
                radii: self.radii[c],
            })
            .collect()
    }
}

/// The nearest images of one set of map images (a zone, or the whole map).
#[derive(Debug, Clone)]
pub struct Searcher {
    /// The set's map images, in search order (ascending; through an index, list after list).
    ids: Vec<u32>,
    projection: Projection,
    /// Each image on the principal axes (n x projected length, in search order), and its
    /// distance from their subspace.
    projected: Vec<f32>,
    off_axes: Vec<f32>,
    lists: Option<Lists>,
    /// Through an index, the images' descriptors too, in search order: a probe's true distances
    /// then read runs of memory instead of rows scattered over a large map (memory for speed:
    /// without them a query took 3 to 6x as long at 500,100 images, 2 to 3x at 50,100, where a
    /// loaded map's descriptors are read in place from its file).
    vectors: Option<Vec<f32>>,
    /// Under [`SearchKind::Graph`], a large set's graph, made at its first search: read from
    /// `stored_graph` when the map's file keeps it, else built (none inside: usearch refused,
    /// and the set is searched exactly).
    graph: Option<std::sync::Arc<std::sync::OnceLock<Option<Graph>>>>,
    /// The set's graph as a map file keeps it, read at its first search instead of building it.
    stored_graph: Option<SharedBytes>,
}

impl Searcher {
    /// The searcher of `rows`, on their own principal axes.
    pub fn build(descriptors: ArrayView2<f32>, rows: &[usize]) -> Searcher {
        let projection = Projection::fit(&descriptors, rows);
        let (projected, off_axes) = projection.project(&descriptors, rows);
        let lists = Lists::of(&projected, projection.projected_length(), APPROXIMATE_FROM);
        Searcher::assemble(&descriptors, projection, rows, projected, off_axes, lists)
    }

    /// The searcher of `rows`, given them projected (in the order of `rows`) and their lists
    /// with the order that puts each list's images together (none: every image a candidate).
    fn assemble(
        descriptors: &ArrayView2<f32>,
        projection: Projection,
        rows: &[usize],
        projected: Vec<f32>,
        off_axes: Vec<f32>,
        lists: Option<(Lists, Vec<usize>)>,
    ) -> Searcher {
        let width = projection.projected_length();
        let (lists, order) = match lists {
            Some((lists, order)) => (Some(lists), order),
            None => (None, (0..rows.len()).collect()),
        };
        // Gathered into vectors of known size: collecting row after row into a growing vector
        // took 2.3 s for the 512 MB of 500,100 images, its copies included.
        let vectors = lists.is_some().then(|| {
            let mut v = Vec::with_capacity(order.len() * descriptors.ncols());
            for &t in &order {
                v.extend_from_slice(&row_of(descriptors, rows[t]));
            }
            v
        });
        Searcher {
            vectors,
            ids: order.iter().map(|&t| rows[t] as u32).collect(),
            projected: gathered(&projected, width, &order),
            off_axes: order.iter().map(|&t| off_axes[t]).collect(),
            projection,
            lists,
            graph: None,
            stored_graph: None,
        }
    }

    /// Searched through an index (not every image a candidate).
    pub fn is_approximate(&self) -> bool {
        self.lists.is_some() || self.graph.is_some()
    }

    /// The set's graph under [`SearchKind::Graph`], made now if it was not (read back or built;
    /// [`crate::map::Map::search`] makes every set's before the first search, so that one thread
    /// does not hold the others while it builds). None: no graph (another kind, a small set, or
    /// usearch refused).
    pub fn graph(&self, descriptors: ArrayView2<f32>) -> Option<&Graph> {
        let graph = self.graph.as_ref()?;
        graph
            .get_or_init(|| {
                let rows: Vec<usize> = self.ids.iter().map(|&i| i as usize).collect();
                self.stored_graph
                    .as_ref()
                    .and_then(|b| Graph::from_bytes(b, descriptors.ncols(), &rows))
                    .or_else(|| Graph::build(&descriptors, &rows))
            })
            .as_ref()
    }

    /// Bytes the set's graph holds, if it has one built.
    pub fn graph_memory(&self) -> usize {
        self.graph
            .as_ref()
            .and_then(|g| g.get())
            .and_then(Option::as_ref)
            .map_or(0, Graph::memory)
    }

    /// The `k` nearest images to `query`, as (map image, squared distance), nearest first (ties:
    /// the lower index first).
    pub fn nearest(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
    ) -> Vec<(usize, f32)> {
        self.nearest_kept(descriptors, query, k, |_| true, true)
    }

    /// [`Searcher::nearest`] among the images `keep` accepts.
    pub fn nearest_where(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
        keep: impl Fn(usize) -> bool,
    ) -> Vec<(usize, f32)> {
        self.nearest_kept(descriptors, query, k, keep, false)
    }

    /// Through the set's graph when it has one (`everything`: `keep` accepts every image, and
    /// the graph's walk need not ask it), else, or when the graph cannot search, the exact
    /// nearest of the candidates.
    fn nearest_kept(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
        keep: impl Fn(usize) -> bool,
        everything: bool,
    ) -> Vec<(usize, f32)> {
        if k > 0 && query.len() == self.projection.length {
            if let Some(found) = self
                .graph(descriptors)
                .and_then(|g| g.nearest_where(&descriptors, query, k, &keep, everything))
            {
                return found;
            }
        }
        self.nearest_of_candidates(descriptors, query, k, keep)
    }

    /// The exact nearest of the candidates (every image of the set, or the probed lists').
    fn nearest_of_candidates(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
        keep: impl Fn(usize) -> bool,
    ) -> Vec<(usize, f32)> {
        let (width, length) = (self.projection.projected_length(), self.projection.length);
        if k == 0 || self.ids.is_empty() || query.len() != length {
            return Vec::new();
        }
        let mut projected_query = vec![0f32; width];
        let (query_off, query_whole) = self.projection.apply(query, &mut projected_query);
        let bound_of = |p: usize| {
            let on = squared_distance(
                &self.projected[p * width..(p + 1) * width],
                &projected_query,
            );
            let off = self.off_axes[p] - query_off;
            on + off * off
        };
        // The bounds are rounded as the distances are.
        let rounding = bound_rounding(query_whole);
        let mut best: Vec<(f32, u32)> = Vec::with_capacity(k + 1);
        let beaten = |best: &[(f32, u32)], bound: f32| ruled_out(best, k, bound, rounding);
        let consider = |best: &mut Vec<(f32, u32)>, (bound, p): (f32, u32)| {
            if beaten(best, bound) {
                return;
            }
            let i = self.ids[p as usize];
            if !keep(i as usize) {
                return;
            }
            let d = match &self.vectors {
                Some(v) => {
                    squared_distance(&v[p as usize * length..(p as usize + 1) * length], query)
                }
                None => squared_distance(&row_of(&descriptors, i as usize), query),
            };
            offer(best, k, d, i);
        };
        match &self.lists {
            // Through an index, list after list from the nearest: no bound is worth sorting
            // for, the first list sets the bar. Lists and images that the distances from
            // the centroid already rule out are passed over without their own bound.
            Some(lists) => {
                let probes = lists.probed(&projected_query);
                for probe in &probes {
                    let (near, far) = probe.radii;
                    let gap = (probe.from_centroid - far).max(near - probe.from_centroid);
                    let beyond = probes
                        .first()
                        .map_or(0.0, |nearest| lists.plane_gap(nearest, probe));
                    let gap = gap.max(beyond);
                    if gap > 0.0 && beaten(&best, gap * gap) {
                        continue;
                    }
                    for p in probe.range.clone() {
                        let gap = (probe.from_centroid - lists.to_centroid[p])
                            .abs()
                            .max(beyond);
                        let off = self.off_axes[p] - query_off;
                        if beaten(&best, gap * gap + off * off) {
                            continue;
                        }
                        consider(&mut best, (bound_of(p), p as u32));
                    }
                }
            }
            // Exactly: the lowest bounds first, in rounds that grow until k images are found;
            // then every other image whose bound could still beat the k-th.
            None => {
                let mut candidates: Vec<(f32, u32)> = (0..self.ids.len())
                    .map(|p| (bound_of(p), p as u32))
                    .collect();
                let by_bound =
                    |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
                let (mut done, mut round) = (0, (2 * k).max(FIRST_ROUND));
                while done < candidates.len() && best.len() < k {
                    let end = (done + round).min(candidates.len());
                    let rest = &mut candidates[done..];
                    if end - done < rest.len() {
                        rest.select_nth_unstable_by(end - done - 1, by_bound);
                    }
                    for &c in &candidates[done..end] {
                        consider(&mut best, c);
                    }
                    done = end;
                    round *= 4;
                }
                for &c in &candidates[done..] {
                    consider(&mut best, c);
                }
            }
        }
        best.into_iter().map(|(d, i)| (i as usize, d)).collect()
    }

    /// Searched in batches through a matrix product: every image of the set a candidate (no
    /// index, no graph) and at least [`BATCH_FROM`] of them.
    pub fn batches(&self) -> bool {
        !self.is_approximate() && self.ids.len() >= BATCH_FROM
    }

    /// [`Searcher::nearest`] of each of `queries`: the same answers, and for a set that
    /// [`Searcher::batches`] the queries' lower bounds (see the module) taken through a matrix
    /// product of the set's projected images with the projected queries (faer's), a block of
    /// images at a time for a group of queries, instead of a distance per image and query. The
    /// product's bounds (|p|^2 + |pq|^2 - 2 p.pq, plus the off-axes term) are lowered by what
    /// their rounding could hide, and an image is compared in full only when its bound could
    /// still beat the query's k-th best: the answers are the exact nearest, as
    /// [`squared_distance`] measures them, whatever the product's rounding or the threads.
    pub fn nearest_batch(
        &self,
        descriptors: ArrayView2<f32>,
        queries: &[&[f32]],
        k: usize,
    ) -> Vec<Vec<(usize, f32)>> {
        let (width, length) = (self.projection.projected_length(), self.projection.length);
        let usable = queries.iter().all(|q| q.len() == length);
        if !self.batches() || queries.len() < 2 || k == 0 || width == 0 || !usable {
            return queries
                .iter()
                .map(|q| self.nearest(descriptors, q, k))
                .collect();
        }
        let norms: Vec<f32> = self
            .projected
            .chunks_exact(width)
            .map(|p| dot(p, p))
            .collect();
        // Groups of queries in parallel, each through every block in order, so a query's k-th
        // best tightens over the whole set: the answers do not depend on the grouping.
        use rayon::prelude::*;
        let group = queries.len().div_ceil(rayon::current_num_threads().max(1));
        queries
            .par_chunks(group)
            .flat_map_iter(|asked| self.group_nearest(&descriptors, asked, &norms, k))
            .map(|best| best.into_iter().map(|(d, i)| (i as usize, d)).collect())
            .collect()
    }

    /// Each of `asked`'s exact k nearest, the set's blocks in order; `norms`: the squared
    /// lengths of the projected images.
    fn group_nearest(
        &self,
        descriptors: &ArrayView2<f32>,
        asked: &[&[f32]],
        norms: &[f32],
        k: usize,
    ) -> Vec<Vec<(f32, u32)>> {
        let width = self.projection.projected_length();
        let mut projected = vec![0f32; asked.len() * width];
        let applied: Vec<(f32, f32)> = asked
            .iter()
            .zip(projected.chunks_exact_mut(width))
            .map(|(q, out)| self.projection.apply(q, out))
            .collect();
        let query_norms: Vec<f32> = projected.chunks_exact(width).map(|p| dot(p, p)).collect();
        let projected = faer::MatRef::from_row_major_slice(&projected, asked.len(), width);
        let slack = product_slack(width);
        let mut best: Vec<Vec<(f32, u32)>> = vec![Vec::with_capacity(k + 1); asked.len()];
        // images x queries, column-major: a query's products with the block lie together.
        let mut products = faer::Mat::<f32>::zeros(BATCH_BLOCK, asked.len());
        let n = self.ids.len();
        for start in (0..n).step_by(BATCH_BLOCK) {
            let end = (start + BATCH_BLOCK).min(n);
            let images = faer::MatRef::from_row_major_slice(
                &self.projected[start * width..end * width],
                end - start,
                width,
            );
            let mut block = products.as_mut().subrows_mut(0, end - start);
            faer::linalg::matmul::matmul(
                &mut block,
                faer::Accum::Replace,
                images,
                projected.transpose(),
                1.0f32,
                faer::Par::Seq,
            );
            for (j, q) in asked.iter().enumerate() {
                let (query_off, query_whole) = applied[j];
                let rounding = bound_rounding(query_whole);
                let best = &mut best[j];
                let column = products.col(j);
                for p in start..end {
                    let scale = norms[p] + query_norms[j];
                    let on = (scale - 2.0 * column[p - start] - slack * scale).max(0.0);
                    let off = self.off_axes[p] - query_off;
                    if ruled_out(best, k, on + off * off, rounding) {
                        continue;
                    }
                    let i = self.ids[p];
                    let d = squared_distance(&row_of(descriptors, i as usize), q);
                    offer(best, k, d, i);
                }
            }
        }
        best
    }
}

/// The searchers of a map: one per zone and one over every image.
#[derive(Debug, Clone)]
pub struct MapSearch {
    pub zones: Vec<Searcher>,
    pub global: Searcher,
}

impl MapSearch {
    /// One projection for the whole map (one decomposition, and every image projected once),
    /// shared by its searchers.
    pub fn build(
        descriptors: ArrayView2<f32>,
        members: &[Vec<usize>],
        kind: SearchKind,
    ) -> MapSearch {
        let all: Vec<usize> = (0..descriptors.nrows()).collect();
        let projection = Projection::fit(&descriptors, &all);
        let width = projection.projected_length();
        MapSearch::on(descriptors, members, projection, |_, projected, _| {
            Lists::of(projected, width, kind.index_from())
        })
        .with_graphs(kind, None)
    }

    /// The zones' searchers, then the whole map's.
    pub fn sets(&self) -> impl Iterator<Item = &Searcher> {
        self.zones.iter().chain(std::iter::once(&self.global))
    }

    /// Under [`SearchKind::Graph`], a graph for each set of [`GRAPH_FROM`] images or more,
    /// made at its first search: read from `stored` (a map file's) where it holds the set's,
    /// else built.
    pub fn with_graphs(mut self, kind: SearchKind, stored: Option<&StoredGraphs>) -> MapSearch {
        if kind != SearchKind::Graph {
            return self;
        }
        let zones = self.zones.iter_mut().enumerate().map(|(z, s)| {
            let bytes = stored.and_then(|g| g.zones.get(z).cloned().flatten());
            (s, bytes)
        });
        let global = (&mut self.global, stored.and_then(|g| g.global.clone()));
        for (s, bytes) in zones.chain(std::iter::once(global)) {
            if s.ids.len() >= GRAPH_FROM {
                s.graph = Some(Default::default());
                s.stored_graph = bytes;
            }
        }
        self
    }

    /// The graphs a map file keeps for `--search graph` (each set's of [`GRAPH_FROM`] images
    /// or more; built now where they were not, a set per thread: each graph is still built on
    /// one, so the bytes do not depend on the threads), or None when no set is that large.
    pub fn graphs_to_store(&self, descriptors: ArrayView2<f32>) -> Option<StoredGraphs> {
        use rayon::prelude::*;
        let sets: Vec<&Searcher> = self.sets().collect();
        let mut zones: Vec<Option<SharedBytes>> = sets
            .par_iter()
            .map(|s| {
                s.graph(descriptors)
                    .and_then(Graph::to_bytes)
                    .map(SharedBytes::from)
            })
            .collect();
        let global = zones.pop().flatten();
        StoredGraphs::of(zones, global)
    }

    /// The searchers of a map whose index was stored (see [`StoredIndex`]): its axes and lists
    /// as they were built, the rest derived again (for a set without stored lists, or under
    /// [`SearchKind::Exact`], as [`MapSearch::build`] would). `stored` must have passed
    /// [`StoredIndex::check`] against the same map.
    pub fn from_stored(
        descriptors: ArrayView2<f32>,
        members: &[Vec<usize>],
        kind: SearchKind,
        stored: &StoredIndex,
    ) -> MapSearch {
        let projection = Projection {
            length: stored.mean.len(),
            mean: stored.mean.clone(),
            axes: stored.axes.clone(),
        };
        let width = projection.projected_length();
        MapSearch::on(descriptors, members, projection, |zone, projected, rows| {
            let lists = match zone {
                Some(z) => &stored.zones[z],
                None => &stored.global,
            };
            match lists {
                Some(lists) if kind == SearchKind::Indexed && width > 0 => {
                    Some(Lists::from_stored(projected, width, rows, lists))
                }
                _ => Lists::of(projected, width, kind.index_from()),
            }
        })
        .with_graphs(kind, None)
    }

    /// The zones' searchers, then the whole map's, on `projection`, each set's lists from
    /// `lists_of(its zone, or none for the whole map; its projected images; its rows)`.
    fn on(
        descriptors: ArrayView2<f32>,
        members: &[Vec<usize>],
        projection: Projection,
        lists_of: impl Fn(Option<usize>, &[f32], &[usize]) -> Option<(Lists, Vec<usize>)>,
    ) -> MapSearch {
        let all: Vec<usize> = (0..descriptors.nrows()).collect();
        let width = projection.projected_length();
        let (projected, off_axes) = projection.project(&descriptors, &all);
        let zones = members
            .iter()
            .enumerate()
            .map(|(z, m)| {
                let zone_projected = gathered(&projected, width, m);
                let lists = lists_of(Some(z), &zone_projected, m);
                Searcher::assemble(
                    &descriptors,
                    projection.clone(),
                    m,
                    zone_projected,
                    m.iter().map(|&i| off_axes[i]).collect(),
                    lists,
                )
            })
            .collect();
        let lists = lists_of(None, &projected, &all);
        MapSearch {
            zones,
            global: Searcher::assemble(&descriptors, projection, &all, projected, off_axes, lists),
        }
    }

    /// What of these searchers a map file keeps (none when no set is searched through an
    /// index: then building them costs little).
    pub fn stored(&self) -> Option<StoredIndex> {
        let lists_of = |s: &Searcher| {
            s.lists.as_ref().map(|l| StoredLists {
                centroids: l.centroids.clone(),
                starts: l.starts.iter().map(|&v| v as u32).collect(),
                order: s.ids.clone(),
            })
        };
        let zones: Vec<Option<StoredLists>> = self.zones.iter().map(lists_of).collect();
        let global = lists_of(&self.global);
        if global.is_none() && zones.iter().all(Option::is_none) {
            return None;
        }
        let p = &self.global.projection;
        Some(StoredIndex {
            mean: p.mean.clone(),
            axes: p.axes.clone(),
            zones,
            global,
        })
    }
}

/// The costly part of a map's searchers, kept in its file so that a large map's first search
/// does not build them again (at 500,100 images a first search that built them took 10.8 to
/// 12.7 s, one that reads them back 2.2 to 2.5 s): the principal axes, and each large set's
/// inverted-file lists (centroids, and its images list after list). The projections, the distances from the centroids and the
/// descriptors' copies in search order are derived from these at the first search. A pure
/// function of the map's descriptors and zones, so the same map gives the same bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredIndex {
    /// The descriptors' mean (as long as they are).
    pub mean: Vec<f32>,
    /// projected length x length, orthonormal rows
    pub axes: Vec<f32>,
    /// Each zone's lists (none for a zone searched exactly), in zone order.
    pub zones: Vec<Option<StoredLists>>,
    /// The whole map's lists.
    pub global: Option<StoredLists>,
}

/// The names a map file gives its sets' search arrays: each zone's (`search.zone.<z>`), then
/// the whole map's (`search.global`).
pub fn set_names(zones: usize) -> impl Iterator<Item = String> {
    (0..zones)
        .map(|z| format!("search.zone.{z}"))
        .chain(std::iter::once("search.global".to_string()))
}

/// Each large set's graph as a map file keeps it (usearch's bytes, see [`Graph::to_bytes`]),
/// for `--search graph`: read at the first search instead of built (at 500,100 images the
/// graphs took 199 s to build on one thread). Left in the file until a search asks for them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StoredGraphs {
    /// Each zone's (none for a zone under [`GRAPH_FROM`] images), in zone order.
    pub zones: Vec<Option<SharedBytes>>,
    /// The whole map's.
    pub global: Option<SharedBytes>,
}

impl StoredGraphs {
    /// The zones' graphs and the whole map's, or None when there is none.
    pub fn of(zones: Vec<Option<SharedBytes>>, global: Option<SharedBytes>) -> Option<Self> {
        (global.is_some() || zones.iter().any(Option::is_some))
            .then_some(StoredGraphs { zones, global })
    }
}

/// One set's inverted-file lists as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredLists {
    /// lists x projected length
    pub centroids: Vec<f32>,
    /// Where each list starts in `order`, and where the last ends (lists + 1).
    pub starts: Vec<u32>,
    /// The set's map images, list after list (ascending within a list).
    pub order: Vec<u32>,
}

impl StoredIndex {
    /// How many principal axes the descriptors are projected on.
    pub fn width(&self) -> usize {
        self.axes.len() / self.mean.len().max(1)
    }

    /// Whether this index fits a map of these descriptors' `length` and zones' `members` (and
    /// `images` in all): the sizes, and each set's order a permutation of its images. What
    /// is wrong, naming the set.
    pub fn check(
        &self,
        images: usize,
        length: usize,
        members: &[Vec<usize>],
    ) -> Result<(), String> {
        if self.mean.len() != length {
            return Err(format!(
                "search.mean: {} values for descriptors of {length}",
                self.mean.len()
            ));
        }
        if length == 0
            || !self.axes.len().is_multiple_of(length)
            || self.axes.len() / length > PROJECTED_LENGTH
        {
            return Err(format!(
                "search.axes: {} values, not up to {PROJECTED_LENGTH} axes of {length}",
                self.axes.len()
            ));
        }
        if self.zones.len() != members.len() {
            return Err(format!(
                "search: lists for {} zones of {}",
                self.zones.len(),
                members.len()
            ));
        }
        let width = self.width();
        let all: Vec<usize> = (0..images).collect();
        let rows = members.iter().map(Vec::as_slice).chain([all.as_slice()]);
        let sets = set_names(self.zones.len())
            .zip(self.zones.iter().chain([&self.global]))
            .zip(rows);
        for ((name, lists), rows) in sets {
            let Some(lists) = lists else { continue };
            let count = lists.starts.len().saturating_sub(1);
            if width == 0 || count == 0 || lists.centroids.len() != count * width {
                return Err(format!(
                    "{name}.centroids: {} values for {count} lists of {width}",
                    lists.centroids.len()
                ));
            }
            let ordered = lists.starts.first() == Some(&0)
                && lists.starts.windows(2).all(|w| w[0] <= w[1])
                && lists.starts.last().map(|&e| e as usize) == Some(rows.len());
            if !ordered || lists.order.len() != rows.len() {
                return Err(format!(
                    "{name}.starts: not the lists of the set's {} images",
                    rows.len()
                ));
            }
            let mut sorted = lists.order.clone();
            sorted.sort_unstable();
            if !sorted.iter().zip(rows).all(|(&a, &b)| a as usize == b) {
                return Err(format!(
                    "{name}.order: not a permutation of the set's {} images",
                    rows.len()
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    /// Points along a path (as a robot's images are), with noise.
    fn path(n: usize, length: usize, seed: u64) -> Array2<f32> {
        let mut rng = crate::rng::Rng::new(seed);
        Array2::from_shape_fn((n, length), |(i, j)| {
            ((i as f32) * 0.01 + j as f32).sin() + 0.05 * rng.normal() as f32
        })
    }

    /// Every image of `rows` compared: the k nearest that `keep` accepts, ties to the lower index.
    fn scan(
        d: &Array2<f32>,
        rows: &[usize],
        q: &[f32],
        k: usize,
        keep: impl Fn(usize) -> bool,
    ) -> Vec<(usize, f32)> {
        let mut all: Vec<(f32, usize)> = rows
            .iter()
            .filter(|&&i| keep(i))
            .map(|&i| (squared_distance(d.row(i).as_slice().unwrap(), q), i))
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        all.into_iter().take(k).map(|(d, i)| (i, d)).collect()
    }

    #[test]
    fn a_graph_of_many_separate_places_finds_the_nearest_in_the_right_one() {
        // 100 copies of one path, each with its values permuted (other places with the same
        // statistics, as `bench --scale --scale-copies permuted` tiles a map), one after another
        // in map order: the case where a graph built in map order settled in wrong places.
        let (per, length, copies) = (120, 64, 100);
        let base = path(per, length, 31);
        let mut shuffle = crate::rng::Rng::new(7);
        let orders: Vec<Vec<usize>> = (0..copies)
            .map(|_| {
                let mut o: Vec<usize> = (0..length).collect();
                shuffle.shuffle(&mut o);
                o
            })
            .collect();
        let d = Array2::from_shape_fn((per * copies, length), |(i, j)| {
            base[[i % per, orders[i / per][j]]]
        });
        let all: Vec<usize> = (0..per * copies).collect();
        let search = MapSearch::build(d.view(), std::slice::from_ref(&all), SearchKind::Graph);
        let queries = path(per, length, 32);
        let mut hits = 0;
        for c in (0..copies).step_by(5) {
            for i in (0..per).step_by(12) {
                let q: Vec<f32> = (0..length).map(|j| queries[[i, orders[c][j]]]).collect();
                let found = search.global.nearest(d.view(), &q, 16);
                hits += usize::from(found[0] == scan(&d, &all, &q, 1, |_| true)[0]);
            }
        }
        assert!(
            hits >= 198,
            "the graph found the scan's nearest for {hits} of 200"
        );
    }

    #[test]
    fn a_batch_through_the_matrix_product_gives_each_querys_own_answers() {
        // Twins of every 100th image (ties and near ties), then images far from everything.
        let base = path(6000, 64, 21);
        let d = Array2::from_shape_fn((6200, 64), |(i, j)| match i {
            0..6000 => base[[i, j]],
            6000..6100 => base[[(i - 6000) * 60, j]],
            _ => base[[(i - 6100) * 60, j]] + 1e-6,
        });
        let all: Vec<usize> = (0..6200).collect();
        let odd: Vec<usize> = (0..6200).filter(|i| i % 2 == 1).collect();
        let small: Vec<usize> = (0..BATCH_FROM - 1).collect();
        let search = MapSearch::build(d.view(), &[odd.clone(), small], SearchKind::Exact);
        assert!(search.global.batches() && search.zones[0].batches());
        assert!(!search.zones[1].batches());
        let queries = path(300, 64, 22);
        let mut asked: Vec<Vec<f32>> = queries.rows().into_iter().map(|r| r.to_vec()).collect();
        asked.push(d.row(60).to_vec());
        let asked: Vec<&[f32]> = asked.iter().map(|q| q.as_slice()).collect();
        for (searcher, rows) in [(&search.global, &all), (&search.zones[0], &odd)] {
            for k in [1, 16] {
                let batch = searcher.nearest_batch(d.view(), &asked, k);
                for (q, found) in asked.iter().zip(&batch) {
                    assert_eq!(found, &searcher.nearest(d.view(), q, k));
                    assert_eq!(found, &scan(&d, rows, q, k, |_| true));
                }
            }
        }
        // The twins of image 60, one of them an exact copy (the lower index first).
        let twins = search.global.nearest_batch(d.view(), &asked, 3);
        let last = twins.last().unwrap();
        assert_eq!(
            last.iter().map(|f| f.0).collect::<Vec<_>>(),
            vec![60, 6001, 6101]
        );
        // Through the small set's bounds, query by query: the same.
        let small = &search.zones[1];
        let one = small.nearest_batch(d.view(), &asked[..5], 4);
        for (q, found) in asked[..5].iter().zip(&one) {
            assert_eq!(found, &small.nearest(d.view(), q, 4));
        }
    }

    #[test]
    fn the_graph_kind_finds_the_scans_nearest_the_same_way_each_build() {
        let d = path(6000, 64, 11);
        let all: Vec<usize> = (0..6000).collect();
        let small: Vec<usize> = (0..GRAPH_FROM - 1).collect();
        let members = vec![all.clone(), small.clone()];
        let first = MapSearch::build(d.view(), &members, SearchKind::Graph);
        let again = MapSearch::build(d.view(), &members, SearchKind::Graph);
        assert!(first.global.graph(d.view()).is_some() && first.global.is_approximate());
        // A set below GRAPH_FROM is searched exactly.
        assert!(first.zones[1].graph(d.view()).is_none() && !first.zones[1].is_approximate());
        let queries = path(6000, 64, 12);
        let mut hits = 0;
        for i in (0..6000).step_by(30) {
            let q = queries.row(i).to_vec();
            let found = first.global.nearest(d.view(), &q, 16);
            assert_eq!(found, again.global.nearest(d.view(), &q, 16), "query {i}");
            assert_eq!(found.len(), 16);
            for w in found.windows(2) {
                assert!(w[0].1 <= w[1].1, "query {i}: not nearest first");
            }
            for &(j, dist) in &found {
                assert_eq!(dist, squared_distance(d.row(j).as_slice().unwrap(), &q));
            }
            hits += usize::from(found[0] == scan(&d, &all, &q, 1, |_| true)[0]);
            // Filtered: only accepted images, and the same each build.
            let odd = |j: usize| j % 2 == 1;
            let kept = first.global.nearest_where(d.view(), &q, 4, odd);
            assert!(!kept.is_empty() && kept.iter().all(|&(j, _)| odd(j)));
            assert_eq!(kept, again.global.nearest_where(d.view(), &q, 4, odd));
            assert_eq!(
                first.zones[1].nearest(d.view(), &q, 3),
                scan(&d, &small, &q, 3, |_| true)
            );
        }
        assert!(
            hits >= 198,
            "the graph found the scan's nearest for {hits} of 200"
        );
    }

    #[test]
    fn a_stored_graph_gives_the_same_bytes_each_build_and_the_built_graphs_answers() {
        let d = path(3000, 32, 5);
        let all: Vec<usize> = (0..3000).collect();
        let odd: Vec<usize> = (1..3000).step_by(2).collect();
        let members = vec![all.clone(), odd.clone()];
        let built = MapSearch::build(d.view(), &members, SearchKind::Graph);
        let stored = built.graphs_to_store(d.view()).unwrap();
        // Two builds of a set give the same bytes (what keeps a map file the same).
        let again = MapSearch::build(d.view(), &members, SearchKind::Graph);
        assert_eq!(stored, again.graphs_to_store(d.view()).unwrap());
        // The whole map's graph and zone 0's; zone 1 (1,500 images) too.
        assert!(stored.global.is_some() && stored.zones.iter().all(Option::is_some));
        let read = MapSearch::build(d.view(), &members, SearchKind::Indexed)
            .with_graphs(SearchKind::Graph, Some(&stored));
        let queries = path(3000, 32, 6);
        for i in (0..3000).step_by(50) {
            let q = queries.row(i).to_vec();
            for (a, b) in built.sets().zip(read.sets()) {
                assert_eq!(
                    a.nearest(d.view(), &q, 16),
                    b.nearest(d.view(), &q, 16),
                    "{i}"
                );
            }
        }
        // A graph is taken only for its own set: zone 1's bytes for the whole map are refused.
        let zone = stored.zones[1].as_ref().unwrap();
        assert!(graph::Graph::from_bytes(zone, 32, &odd).is_some());
        assert!(graph::Graph::from_bytes(zone, 32, &all).is_none());
        assert!(graph::Graph::from_bytes(zone, 16, &odd).is_none());
        assert!(graph::Graph::from_bytes(&zone[..zone.len() / 2], 32, &odd).is_none());
    }

    #[test]
    fn a_lists_images_lie_beyond_the_plane_from_the_nearest_list() {
        // Lists of a path's images projected, and queries near its start (other noise): no
        // image of a probed list may be nearer the query (in the projected space) than its
        // list's plane gap, and the gap must rule out whole lists (or it spares nothing).
        let d = path(3000, 48, 5);
        let rows: Vec<usize> = (0..d.nrows()).collect();
        let projection = Projection::fit(&d.view(), &rows);
        let width = projection.projected_length();
        let (projected, _) = projection.project(&d.view(), &rows);
        let (lists, order) = Lists::build(&projected, width);
        let queries = path(40, 48, 99);
        let (mut positive, mut checked) = (0usize, 0usize);
        for q in queries.rows() {
            let mut pq = vec![0f32; width];
            projection.apply(q.as_slice().unwrap(), &mut pq);
            let probes = lists.probed(&pq);
            let nearest = &probes[0];
            for probe in &probes {
                let gap = lists.plane_gap(nearest, probe);
                positive += usize::from(gap > 0.0);
                for &t in &order[probe.range.clone()] {
                    let x = &projected[t * width..(t + 1) * width];
                    assert!(squared_distance(x, &pq).sqrt() >= gap, "{gap}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 40 * 500, "{checked}");
        assert!(positive > 40, "{positive}");
    }

    #[test]
    fn below_the_threshold_the_bounds_give_the_scan_exactly() {
        // 256 values as HOG gives, copies of some rows (ties), every other row of the set.
        let mut d = path(3000, 256, 5);
        for i in (0..3000).step_by(50) {
            let copy = d.row(i).to_owned();
            d.row_mut(i + 7).assign(&copy);
        }
        let rows: Vec<usize> = (0..3000).step_by(2).collect();
        let searcher = Searcher::build(d.view(), &rows);
        assert!(!searcher.is_approximate());
        for q in (0..3000).step_by(37) {
            let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.003).collect();
            for k in [1, 3, 64] {
                assert_eq!(
                    searcher.nearest(d.view(), &query, k),
                    scan(&d, &rows, &query, k, |_| true),
                    "query {q}, k {k}"
                );
            }
            // As the margin asks: the nearest more than 40 images along the path away.
            let far = |i: usize| i.abs_diff(q) > 40;
            assert_eq!(
                searcher.nearest_where(d.view(), &query, 1, far),
                scan(&d, &rows, &query, 1, far),
                "query {q}, far"
            );
            // A map image itself as the query: distance 0, and its copy ties.
            let own = d.row(rows[q / 2]).to_vec();
            assert_eq!(
                searcher.nearest(d.view(), &own, 2),
                scan(&d, &rows, &own, 2, |_| true)
            );
        }
        assert!(
            searcher.nearest(d.view(), &[0.0; 3], 1).is_empty(),
            "a query of another length"
        );
    }

    #[test]
    fn above_the_threshold_an_index_close_to_the_scan() {
        let n = APPROXIMATE_FROM + 500;
        let d = path(n, 16, 3);
        let all: Vec<usize> = (0..n).collect();
        let ivf = Searcher::build(d.view(), &all);
        assert!(ivf.is_approximate());
        let mut hits = 0;
        for q in (0..n).step_by(97) {
            let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.01).collect();
            let exact = scan(&d, &all, &query, 1, |_| true)[0].0;
            hits += usize::from(ivf.nearest(d.view(), &query, 1)[0].0 == exact);
            let top = ivf.nearest(d.view(), &query, 3);
            assert!(top.windows(2).all(|w| w[0].1 <= w[1].1), "{top:?}");
        }
        // Exactly the nearest of the images its probed lists hold, however many the distances
        // from the centroids passed over: the scan of those images, ties and all.
        for q in (0..n).step_by(53) {
            let query: Vec<f32> = d.row(q).iter().map(|v| v - 0.02).collect();
            let mut projected = vec![0f32; ivf.projection.projected_length()];
            ivf.projection.apply(&query, &mut projected);
            let lists = ivf.lists.as_ref().unwrap();
            let held: Vec<usize> = lists
                .probed(&projected)
                .into_iter()
                .flat_map(|probe| probe.range.map(|p| ivf.ids[p] as usize))
                .collect();
            for k in [1, 5] {
                assert_eq!(
                    ivf.nearest(d.view(), &query, k),
                    scan(&d, &held, &query, k, |_| true),
                    "query {q}, k {k}"
                );
            }
        }
        let total = n.div_ceil(97);
        assert!(
            hits as f64 >= 0.95 * total as f64,
            "recall@1 {hits}/{total}"
        );
        // Built twice, the same lists and order.
        let again = Searcher::build(d.view(), &all);
        assert_eq!(again.ids, ivf.ids);
        assert_eq!(again.lists.unwrap().starts, ivf.lists.unwrap().starts);
    }

    #[test]
    fn the_exact_kind_searches_large_sets_without_an_index_and_gives_the_scan() {
        let n = APPROXIMATE_FROM + 700;
        let d = path(n, 64, 9);
        let all: Vec<usize> = (0..n).collect();
        let zones = vec![
            (0..n).step_by(2).collect::<Vec<_>>(),
            (1..n).step_by(2).collect(),
        ];
        let indexed = MapSearch::build(d.view(), std::slice::from_ref(&all), SearchKind::Indexed);
        assert!(indexed.global.is_approximate() && indexed.zones[0].is_approximate());
        let exact = MapSearch::build(d.view(), &zones, SearchKind::Exact);
        assert!(!exact.global.is_approximate());
        for q in (0..n).step_by(61) {
            let query: Vec<f32> = d.row(q).iter().map(|v| v - 0.004).collect();
            assert_eq!(
                exact.global.nearest(d.view(), &query, 5),
                scan(&d, &all, &query, 5, |_| true),
                "query {q}"
            );
            assert_eq!(
                exact.zones[1].nearest(d.view(), &query, 1),
                scan(&d, &zones[1], &query, 1, |_| true),
                "query {q}, odd zone"
            );
        }
        assert_eq!("exact".parse::<SearchKind>(), Ok(SearchKind::Exact));
        assert!("fast".parse::<SearchKind>().is_err());
    }

    #[test]
    fn a_stored_index_read_back_gives_the_searchers_it_was_taken_from() {
        let n = APPROXIMATE_FROM + 900;
        let d = path(n, 48, 11);
        // A large zone (through an index), a small one (exact), and the whole map.
        let zones = vec![(0..n - 400).collect::<Vec<_>>(), (n - 400..n).collect()];
        let built = MapSearch::build(d.view(), &zones, SearchKind::Indexed);
        let stored = built.stored().expect("a set of 2,048+ images is indexed");
        assert!(stored.zones[0].is_some() && stored.zones[1].is_none() && stored.global.is_some());
        assert_eq!(stored.check(n, 48, &zones), Ok(()));
        let read = MapSearch::from_stored(d.view(), &zones, SearchKind::Indexed, &stored);
        for (a, b) in read
            .zones
            .iter()
            .chain([&read.global])
            .zip(built.zones.iter().chain([&built.global]))
        {
            assert_eq!(a.ids, b.ids);
            assert_eq!(a.projected, b.projected);
            assert_eq!(a.off_axes, b.off_axes);
            assert_eq!(a.vectors, b.vectors);
            let (la, lb) = (a.lists.as_ref(), b.lists.as_ref());
            assert_eq!(
                la.map(|l| (&l.starts, &l.centroids, l.probes)),
                lb.map(|l| (&l.starts, &l.centroids, l.probes))
            );
            assert_eq!(
                la.map(|l| (&l.to_centroid, &l.radii)),
                lb.map(|l| (&l.to_centroid, &l.radii))
            );
        }
        assert_eq!(read.stored(), Some(stored.clone()));
        for q in (0..n).step_by(71) {
            let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.01).collect();
            assert_eq!(
                read.global.nearest(d.view(), &query, 3),
                built.global.nearest(d.view(), &query, 3)
            );
            assert_eq!(
                read.zones[0].nearest(d.view(), &query, 1),
                built.zones[0].nearest(d.view(), &query, 1)
            );
        }
        // Under --search exact the stored lists are not used.
        let exact = MapSearch::from_stored(d.view(), &zones, SearchKind::Exact, &stored);
        assert!(!exact.global.is_approximate() && !exact.zones[0].is_approximate());
        // What does not fit the map is named.
        let mut wrong = stored.clone();
        wrong.global.as_mut().unwrap().order.swap(0, 1);
        wrong.global.as_mut().unwrap().order[0] = 0;
        assert!(wrong
            .check(n, 48, &zones)
            .unwrap_err()
            .starts_with("search.global.order"));
        let mut wrong = stored.clone();
        *wrong.zones[0].as_mut().unwrap().starts.last_mut().unwrap() -= 1;
        assert!(wrong
            .check(n, 48, &zones)
            .unwrap_err()
            .starts_with("search.zone.0.starts"));
        assert!(stored
            .check(n, 48, &zones[..1])
            .unwrap_err()
            .contains("zones"));
        assert!(stored
            .check(n, 40, &zones)
            .unwrap_err()
            .starts_with("search.mean"));
        // A map with no large set stores nothing.
        let small = MapSearch::build(
            d.view().slice(ndarray::s![..1000, ..]),
            &[(0..1000).collect()],
            SearchKind::Indexed,
        );
        assert_eq!(small.stored(), None);
    }
}
