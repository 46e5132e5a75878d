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
//! Each way of finding a set's candidates is an [`Index`] in its own file: every image
//! (`exact.rs`, with the batches' matrix product), the inverted file (`ivf.rs`) and the graph
//! (`graph.rs`); the set itself ([`Searcher`]) keeps what they share: the projected images,
//! their bounds and the exact distances ([`Candidates`]).
//!
//! Why the inverted file and not a graph by default: a map grows by recording the same rooms
//! again, and among near twins of one place a graph (HNSW) finds the exact nearest for only
//! 10-43 % of the queries at any breadth measured, where the inverted file finds it for all
//! (docs/measurements.md). Among other places a graph is the faster: [`SearchKind::Graph`]
//! (usearch's, chosen over hnsw_rs by measurement: half its query time, a third of its build).

use ndarray::ArrayView2;

mod exact;
mod graph;
mod ivf;
mod projection;
mod stored;
use crate::store::SharedBytes;
use graph::GraphIndex;
pub use graph::{expansion_search, EXPANSION_SEARCH};
use ivf::Lists;
use projection::Projection;
pub use stored::{set_names, StoredGraphs, StoredIndex, StoredLists};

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

/// How one set's candidates for a query are found: every image ([`exact::Exact`]), the images
/// of the lists nearest the query (the inverted file, [`ivf::Lists`]), or a graph's walk
/// ([`graph::GraphIndex`]), each in its own file here. A new index is a file with its type and
/// its `Index`, a [`SearchKind`] for `--search` to name it, and the line of [`MapSearch`] that
/// gives it to the sets it serves (as [`MapSearch::with_graphs`] gives the graph); the bounds,
/// the exact distances and the order of ties are the set's ([`Candidates`]), the same for every
/// index.
pub(crate) trait Index: std::any::Any + std::fmt::Debug + Send + Sync {
    /// The `query.k` nearest images that `query.keep` accepts, as (map image, squared
    /// distance), nearest first, ties to the lower image.
    fn nearest(&self, query: Query<'_>) -> Vec<(usize, f32)>;
    /// Not every image a candidate: the answer may miss the exact nearest.
    fn approximate(&self) -> bool;
    /// Made ready for the first search (a graph read back or built now), so that the first
    /// query does not hold the others while it is.
    fn prepare(&self, _set: &Searcher, _descriptors: ArrayView2<f32>) {}
    /// Bytes it holds beyond the set's own.
    fn memory(&self) -> usize {
        0
    }
    /// What a map file keeps of it in its index section ([`StoredIndex`]), the set's images
    /// being in `order`.
    fn stored_lists(&self, _order: &[u32]) -> Option<StoredLists> {
        None
    }
    /// What a map file keeps of it in its graphs section ([`StoredGraphs`]), made now if it
    /// was not.
    fn stored_graph(&self, _set: &Searcher, _descriptors: ArrayView2<f32>) -> Option<SharedBytes> {
        None
    }
}

/// One query to a set, as its index is asked it.
pub(crate) struct Query<'a> {
    pub(crate) set: &'a Searcher,
    pub(crate) descriptors: ArrayView2<'a, f32>,
    /// The query's descriptor: as long as the set's (the searcher checks).
    pub(crate) values: &'a [f32],
    /// At least 1 (the searcher answers none itself).
    pub(crate) k: usize,
    pub(crate) keep: &'a dyn Fn(usize) -> bool,
    /// `keep` accepts every image (an index need not ask it).
    pub(crate) everything: bool,
}

impl<'a> Query<'a> {
    /// The query on the set's principal axes, for the bounds of its candidates.
    pub(crate) fn candidates(&self) -> Candidates<'a> {
        let set = self.set;
        let mut projected = vec![0f32; set.projection.projected_length()];
        let (off_axes, whole) = set.projection.apply(self.values, &mut projected);
        Candidates {
            set,
            descriptors: self.descriptors,
            values: self.values,
            k: self.k,
            keep: self.keep,
            projected,
            off_axes,
            // The bounds are rounded as the distances are.
            rounding: bound_rounding(whole),
            best: Vec::with_capacity(self.k + 1),
        }
    }
}

/// A query's k nearest so far among the candidates an index offers, each by its position in
/// the set's search order: an offered image whose lower bound cannot beat the k-th best is
/// passed over without its true distance.
pub(crate) struct Candidates<'a> {
    set: &'a Searcher,
    descriptors: ArrayView2<'a, f32>,
    values: &'a [f32],
    k: usize,
    keep: &'a dyn Fn(usize) -> bool,
    projected: Vec<f32>,
    off_axes: f32,
    rounding: f32,
    /// (squared distance, map image), ascending.
    best: Vec<(f32, u32)>,
}

impl Candidates<'_> {
    /// Images of the set.
    pub(crate) fn len(&self) -> usize {
        self.set.ids.len()
    }

    /// The query on the principal axes.
    pub(crate) fn projected_query(&self) -> &[f32] {
        &self.projected
    }

    /// How far the image at `p` lies off the principal axes' subspace beyond the query (or
    /// short of it): one term of its lower bound, for the cost of a subtraction.
    #[inline]
    pub(crate) fn off_axes_gap(&self, p: usize) -> f32 {
        self.set.off_axes[p] - self.off_axes
    }

    /// The lower bound of the true distance of the image at `p`.
    #[inline]
    pub(crate) fn bound(&self, p: usize) -> f32 {
        let width = self.projected.len();
        let on = squared_distance(
            &self.set.projected[p * width..(p + 1) * width],
            &self.projected,
        );
        let off = self.off_axes_gap(p);
        on + off * off
    }

    /// No image whose lower bound is `bound` can be among the k nearest.
    #[inline]
    pub(crate) fn beaten(&self, bound: f32) -> bool {
        ruled_out(&self.best, self.k, bound, self.rounding)
    }

    /// The image at `p`, whose lower bound is `bound`: among the k nearest if it belongs.
    #[inline]
    pub(crate) fn consider(&mut self, bound: f32, p: usize) {
        if self.beaten(bound) {
            return;
        }
        let i = self.set.ids[p];
        if !(self.keep)(i as usize) {
            return;
        }
        let length = self.values.len();
        let d = match &self.set.vectors {
            Some(v) => squared_distance(&v[p * length..(p + 1) * length], self.values),
            None => squared_distance(&row_of(&self.descriptors, i as usize), self.values),
        };
        offer(&mut self.best, self.k, d, i);
    }

    /// Enough found: k of them.
    pub(crate) fn full(&self) -> bool {
        self.best.len() >= self.k
    }

    /// The k nearest found, (map image, squared distance), nearest first.
    pub(crate) fn nearest(self) -> Vec<(usize, f32)> {
        self.best
            .into_iter()
            .map(|(d, i)| (i as usize, d))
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
    /// Through an inverted file, the images' descriptors too, in search order: a probe's true
    /// distances then read runs of memory instead of rows scattered over a large map (memory
    /// for speed: without them a query took 3 to 6x as long at 500,100 images, 2 to 3x at
    /// 50,100, where a loaded map's descriptors are read in place from its file).
    vectors: Option<Vec<f32>>,
    /// How its candidates are found (shared by the clones: a graph is built once).
    index: std::sync::Arc<dyn Index>,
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
        let (index, order): (std::sync::Arc<dyn Index>, _) = match lists {
            Some((lists, order)) => (std::sync::Arc::new(lists), order),
            None => (std::sync::Arc::new(exact::Exact), (0..rows.len()).collect()),
        };
        // Gathered into vectors of known size: collecting row after row into a growing vector
        // took 2.3 s for the 512 MB of 500,100 images, its copies included.
        let vectors = index.approximate().then(|| {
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
            index,
        }
    }

    /// The set searched through `index` from now on, one that takes the set's images in their
    /// present order (the graph, or the exact search; not lists made for another order).
    pub(crate) fn search_through(&mut self, index: std::sync::Arc<dyn Index>) {
        self.index = index;
    }

    /// Searched through an index (not every image a candidate).
    pub fn is_approximate(&self) -> bool {
        self.index.approximate()
    }

    /// Its index made ready for the first search ([`crate::map::Map::search`] makes every
    /// set's ready before the first, so that one thread does not hold the others while a
    /// graph is built).
    pub fn prepare(&self, descriptors: ArrayView2<f32>) {
        self.index.prepare(self, descriptors);
    }

    /// Bytes its index holds beyond the set's own (a graph's, once built).
    pub fn index_memory(&self) -> usize {
        self.index.memory()
    }

    /// The `k` nearest images to `query`, as (map image, squared distance), nearest first (ties:
    /// the lower index first).
    pub fn nearest(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
    ) -> Vec<(usize, f32)> {
        self.nearest_kept(descriptors, query, k, &|_| true, true)
    }

    /// [`Searcher::nearest`] among the images `keep` accepts.
    pub fn nearest_where(
        &self,
        descriptors: ArrayView2<f32>,
        query: &[f32],
        k: usize,
        keep: impl Fn(usize) -> bool,
    ) -> Vec<(usize, f32)> {
        self.nearest_kept(descriptors, query, k, &keep, false)
    }

    /// Through the set's index (`everything`: `keep` accepts every image, and a graph's walk
    /// need not ask it).
    fn nearest_kept(
        &self,
        descriptors: ArrayView2<f32>,
        values: &[f32],
        k: usize,
        keep: &dyn Fn(usize) -> bool,
        everything: bool,
    ) -> Vec<(usize, f32)> {
        if k == 0 || self.ids.is_empty() || values.len() != self.projection.length {
            return Vec::new();
        }
        self.index.nearest(Query {
            set: self,
            // Reborrowed, for one lifetime over the query's parts (a view is invariant in its own).
            descriptors: descriptors.view(),
            values,
            k,
            keep,
            everything,
        })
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
                s.search_through(std::sync::Arc::new(GraphIndex::new(bytes)));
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
            .map(|s| s.index.stored_graph(s, descriptors))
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
        let lists_of = |s: &Searcher| s.index.stored_lists(&s.ids);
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

#[cfg(test)]
mod tests;
