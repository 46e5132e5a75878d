//! A graph index (HNSW) over one set's images, for `--search graph`: usearch's, chosen by
//! measurement against hnsw_rs and omniloc's inverted file (docs/measurements.md, "A graph
//! index"): on 50,100 tiled images of other places it finds the exact nearest of every query in
//! 0.02 ms, against 0.15 ms through the inverted file and 0.045-0.05 ms through hnsw_rs, and
//! builds in 5-5.5 s on one thread (hnsw_rs: 14-18 s). On near twins of one place (a building recorded
//! again and again) it finds the exact nearest of 10-43 % of the queries at any breadth measured,
//! where the inverted file finds all: hence an option, not the default.
//!
//! Deterministic: images go in one after another in a fixed order ([`insertion_order`]) on one
//! thread, and usearch draws a node's level from a generator seeded by its thread slot
//! (splitmix64 from 1), so a set gives the same graph each time. Built without usearch's
//! run-time SIMD dispatch (the plain C++ loops, which the compiler vectorises: no slower,
//! measured), so the graph does not depend on the processor it was built on. The graph's own distances only steer the walk: the answers'
//! distances are taken again with [`super::squared_distance`], the one every search uses.

use super::{Index, Query, Searcher};
use crate::store::SharedBytes;
use ndarray::ArrayView2;
use usearch::{IndexOptions, MetricKind, ScalarKind};

/// Neighbours of a node (HNSW's M). 32 was no more exact and 20-40 % slower (measured).
const CONNECTIVITY: usize = 16;
/// Breadth of the walk while images are added (efConstruction).
const EXPANSION_ADD: usize = 128;
/// Breadth of a query's walk (ef) in a set of up to 160,000 images, at least the number of
/// images asked for (localization asks for 16, the margin's second place). On 50,100 tiled
/// images of other places 16 found the exact nearest of every query, at 0.03 ms; on the 5,841
/// unthinned real renders of Freiburg (frames a few centimetres apart) 16 found it for 0.985 to
/// 0.990 of 200 night queries, and 7 of 300 estimates differed from the exact search's (6 of
/// them metres worse), 32 for all 200 (one estimate of 300 differed), 64 for all 300, at
/// 1.1-1.4x and 2-2.3x the time of 16.
pub const EXPANSION_SEARCH: usize = 32;
/// Images of a set per step of breadth above that: a larger set needs a broader walk for the
/// same recall (on 500,100 images of other places ef 16 found the exact nearest of 0.68 of the
/// queries, 64 of 0.98, 96 of all, at 0.12 ms: 500,100 / 5,000 = 100).
const IMAGES_PER_EXPANSION: usize = 5_000;

/// Every this many images of a set go into its graph first, the rest after in map order.
const SKELETON_STRIDE: usize = 16;

/// The order a set's images go into its graph: a skeleton of every [`SKELETON_STRIDE`]th image
/// first, then the others in map order. In map order alone, a map of many separate places (a
/// building's recordings, or tiled copies) goes in a place at a time, each place's images link
/// mostly among themselves, and a walk can end in the wrong place: on the thinned real renders
/// tiled with 99 other places (67,800 images) global NN found the exact nearest of 0.83 of 200
/// night queries (0.80 of 200 cloudy ones, so not the night), at any connectivity tried
/// (0.94-1.00 at 24-48, not rising with it) and 0.985 only at breadth 256. With the skeleton it
/// found all (the hierarchy 0.965 before), for 10-15 % more build time; a skeleton of every 64th
/// found 0.88, a shuffled order all, at twice the build (the rows' memory read at random).
fn insertion_order(rows: &[usize]) -> impl Iterator<Item = usize> + '_ {
    let skeleton = rows.iter().step_by(SKELETON_STRIDE);
    let rest = rows
        .iter()
        .enumerate()
        .filter(|(t, _)| t % SKELETON_STRIDE != 0)
        .map(|(_, i)| i);
    skeleton.chain(rest).copied()
}

/// The breadth of a query's walk in a graph of `n` images.
pub fn expansion_search(n: usize) -> usize {
    EXPANSION_SEARCH.max(n / IMAGES_PER_EXPANSION)
}

/// One set's graph; its keys are map images.
pub struct Graph {
    index: usearch::Index,
}

impl std::fmt::Debug for Graph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Graph({} images)", self.index.size())
    }
}

impl Graph {
    /// An empty graph for a set of `n` images of `length` values.
    fn empty(length: usize, n: usize) -> Option<usearch::Index> {
        let options = IndexOptions {
            dimensions: length,
            metric: MetricKind::L2sq,
            quantization: ScalarKind::F32,
            connectivity: CONNECTIVITY,
            expansion_add: EXPANSION_ADD,
            expansion_search: expansion_search(n),
            multi: false,
        };
        usearch::Index::new(&options).ok()
    }

    /// The graph of `rows`, added in their order on this thread. None when usearch refuses
    /// (out of memory): the set is then searched exactly.
    pub fn build(descriptors: &ArrayView2<f32>, rows: &[usize]) -> Option<Graph> {
        let index = Graph::empty(descriptors.ncols(), rows.len())?;
        // One thread slot while building: every level from the same generator, in order.
        index.reserve_capacity_and_threads(rows.len(), 1).ok()?;
        for i in insertion_order(rows) {
            index.add(i as u64, &super::row_of(descriptors, i)).ok()?;
        }
        Graph::ready(index, rows.len())
    }

    /// The graph of `rows` as [`Graph::to_bytes`] wrote it (a map's stored graph), or None
    /// when the bytes are not a graph of these images of `length` values: the set's graph is
    /// then built again.
    pub fn from_bytes(bytes: &[u8], length: usize, rows: &[usize]) -> Option<Graph> {
        let index = Graph::empty(length, rows.len())?;
        index.load_from_buffer(bytes).ok()?;
        let fits = index.size() == rows.len()
            && index.dimensions() == length
            && index.connectivity() == CONNECTIVITY
            && rows.iter().all(|&i| index.contains(i as u64));
        if !fits {
            return None;
        }
        // The breadth is the reader's, not the file's.
        index.change_expansion_search(expansion_search(rows.len()));
        Graph::ready(index, rows.len())
    }

    /// usearch's serialisation (its copy of the images' descriptors, then the graph): the
    /// same graph gives the same bytes (usearch zeroes each node before filling it). None
    /// when usearch refuses.
    pub fn to_bytes(&self) -> Option<Vec<u8>> {
        let mut bytes = vec![0u8; self.index.serialized_length()];
        self.index.save_to_buffer(&mut bytes).ok()?;
        Some(bytes)
    }

    /// `index` with slots for the threads that search at once: four per core, or the pool's
    /// threads if more. A query that finds none free is answered by the exact search instead,
    /// which can differ from the graph's answer, so a run searching from more threads than that
    /// could give other estimates than one that does not.
    fn ready(index: usearch::Index, n: usize) -> Option<Graph> {
        let threads = std::thread::available_parallelism().map_or(1, usize::from) * 4;
        index
            .reserve_capacity_and_threads(n, threads.max(rayon::current_num_threads()))
            .ok()?;
        Some(Graph { index })
    }

    /// The `k` nearest of the images `keep` accepts, as the graph finds them, (map image,
    /// squared distance) nearest first, ties by the lower image; None when usearch could not
    /// search (no free thread slot).
    pub fn nearest_where(
        &self,
        descriptors: &ArrayView2<f32>,
        query: &[f32],
        k: usize,
        keep: impl Fn(usize) -> bool,
        everything: bool,
    ) -> Option<Vec<(usize, f32)>> {
        // The walk's breadth is the larger of ef and k (usearch's rule).
        let found = if everything {
            self.index.search(query, k)
        } else {
            self.index
                .filtered_search(query, k, |key: u64| keep(key as usize))
        }
        .ok()?;
        let mut best: Vec<(usize, f32)> = found
            .keys
            .iter()
            .map(|&key| {
                let i = key as usize;
                (
                    i,
                    super::squared_distance(&super::row_of(descriptors, i), query),
                )
            })
            .collect();
        best.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        best.truncate(k);
        Some(best)
    }

    /// Bytes the graph holds (its copy of the descriptors included).
    pub fn memory(&self) -> usize {
        self.index.memory_usage()
    }
}

/// A large set's graph under [`super::SearchKind::Graph`], made at its first search: read from
/// the bytes a map file keeps when it keeps the set's, else built (none inside: usearch
/// refused, and the set is searched exactly).
#[derive(Debug)]
pub(super) struct GraphIndex {
    built: std::sync::OnceLock<Option<Graph>>,
    stored: Option<SharedBytes>,
}

impl GraphIndex {
    /// A graph to be read from `stored` (a map file's for the set) or built.
    pub(super) fn new(stored: Option<SharedBytes>) -> Self {
        GraphIndex {
            built: std::sync::OnceLock::new(),
            stored,
        }
    }

    /// The set's graph, made now if it was not; None where usearch refused.
    pub(super) fn graph(&self, set: &Searcher, descriptors: ArrayView2<f32>) -> Option<&Graph> {
        self.built
            .get_or_init(|| {
                let rows: Vec<usize> = set.ids.iter().map(|&i| i as usize).collect();
                self.stored
                    .as_ref()
                    .and_then(|b| Graph::from_bytes(b, descriptors.ncols(), &rows))
                    .or_else(|| Graph::build(&descriptors, &rows))
            })
            .as_ref()
    }
}

impl Index for GraphIndex {
    /// Through the graph, else (none, or usearch could not search) exactly.
    fn nearest(&self, query: Query<'_>) -> Vec<(usize, f32)> {
        let found = self.graph(query.set, query.descriptors).and_then(|g| {
            g.nearest_where(
                &query.descriptors,
                query.values,
                query.k,
                query.keep,
                query.everything,
            )
        });
        found.unwrap_or_else(|| super::exact::Exact.nearest(query))
    }

    fn approximate(&self) -> bool {
        true
    }

    fn prepare(&self, set: &Searcher, descriptors: ArrayView2<f32>) {
        self.graph(set, descriptors);
    }

    fn memory(&self) -> usize {
        self.built
            .get()
            .and_then(Option::as_ref)
            .map_or(0, Graph::memory)
    }

    fn stored_graph(&self, set: &Searcher, descriptors: ArrayView2<f32>) -> Option<SharedBytes> {
        self.graph(set, descriptors)
            .and_then(Graph::to_bytes)
            .map(SharedBytes::from)
    }
}
