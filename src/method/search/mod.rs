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
mod ivf;
mod projection;
mod stored;
use crate::store::SharedBytes;
use graph::Graph;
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

#[cfg(test)]
mod tests;
