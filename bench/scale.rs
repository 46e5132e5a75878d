//! `omniloc bench --scale`: search against map size. The map of --train (or --scale-map) tiled (copies of its
//! images, each copy 100 m away: near twins, or with `--scale-copies permuted` other places) to
//! about 500, 5,000, 50,000 and 500,000 images; per query, one thread: the hierarchy's search,
//! global NN and the tracker's observation, through the map's searchers (an index from
//! [`omniloc::search::APPROXIMATE_FROM`] images of a set on) beside an exact scan of the same
//! sets, with recall@1 of the indexed search against the exact one; the index's build time, the
//! map's load time and size, peak memory, and the hierarchy and global NN under
//! `localize --search exact`.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use omniloc::localize::{locate, Method, Query};
use omniloc::search::SearchKind;
use omniloc::track::Appearance;

use crate::common::{default_map, heap_mb, peak_rss_mb, reset_peak_rss, tiled_with, Copies};

/// The nearest of `rows` to `q`, every image compared (what a search without an index does).
fn exact_nearest(map: &omniloc::Map, rows: &[usize], q: &[f32]) -> Option<usize> {
    omniloc::fine::retrieval::retrieve(map.descriptors().view(), map.poses(), rows, q)
        .map(|f| f.map_image)
}

/// What `--scale` tiles and times: the sizes, the queries timed, the copies, and where the tiled
/// maps are kept (none: a temporary folder).
pub struct Scale<'a> {
    pub sizes: &'a [usize],
    pub queries: usize,
    pub copies: Copies,
    pub keep: Option<&'a Path>,
    pub graph: bool,
}

pub fn run(train: &Path, map: Option<&Path>, test: &Path, thin: f64, scale: Scale) -> Result<()> {
    let temp = tempfile::tempdir()?;
    let map = match map {
        Some(path) => omniloc::Map::load(path)?,
        None => default_map(train, thin, temp.path())?.0,
    };
    let queries: Vec<Query> =
        omniloc::descriptor::describe_records(test, &map.document().config.descriptor)?
            .into_iter()
            .take(scale.queries)
            .map(|r| Query::of_descriptor(r.values))
            .collect();
    let timing = Timing {
        queries: &queries,
        one: rayon::ThreadPoolBuilder::new().num_threads(1).build()?,
    };
    println!(
        "search against map size: {} tiled ({} copies), {} queries of {}, one thread; an index (IVF, about {} candidates a query) for sets of {}+ images",
        map.poses().len(),
        format!("{:?}", scale.copies).to_lowercase(),
        queries.len(),
        test.display(),
        omniloc::search::CANDIDATES,
        omniloc::search::APPROXIMATE_FROM
    );
    println!("{}", header(scale.graph));
    for &target in scale.sizes {
        let path = match scale.keep {
            Some(dir) => {
                std::fs::create_dir_all(dir)?;
                dir.join(format!("scale-{target}.omap"))
            }
            None => temp.path().join("scale.omap"),
        };
        let (big, stored) = saved_and_loaded(&map, target, scale.copies, &path)?;
        let frame_ms = tracker_frame_ms(&big, &path, test, &timing.one)?;
        if scale.keep.is_none() {
            std::fs::remove_file(&path)?;
        }
        let row = timing.one.install(|| timing.indexed_columns(&big))?;
        let row = format!(
            "{:>9} {row} {frame_ms:>8.3} {stored} {:>9.0}",
            big.poses().len(),
            peak_rss_mb()
        );
        // What `localize --search exact` costs: the same map, every set searched exactly.
        let big = big.with_search_kind(SearchKind::Exact);
        let exact = timing.one.install(|| timing.exact_kind_columns(&big))?;
        let row = format!("{row} {exact}");
        if !scale.graph {
            println!("{row}");
            continue;
        }
        let big = big.with_search_kind(SearchKind::Graph);
        let graph_path = path.with_file_name(format!("scale-{target}-graph.omap"));
        let graph = timing
            .one
            .install(|| timing.graph_columns(&big, &graph_path, scale.keep.is_none()))?;
        println!("{row} {graph}");
    }
    if scale.graph {
        println!("(--scale-graph) graph s: every large set's graph built (one thread); graph MB: their memory, a copy of the descriptors included; hier(gr)/glob(gr) ms and recall@1, observe(gr): the same searches under `localize --search graph`; gsave s: the map written with its graphs (`map build --search graph`); gmap MB: that file; gload s: it loaded and its graphs read back (its first search)");
    }
    println!("hier/global ms: the rough step and the search through the map's searchers; exact ms: the same set scanned image by image; observe: the tracker's appearance observation (ms); frame ms: the whole tracker per frame, observation and particle filter; save s: the map written, its index built (the axes and lists of sets of 2,048+ images, which the file keeps); index s: the loaded map's searchers at its first search (the stored index read back, the rest derived); load MB: the memory loading the map took (its heap; the descriptors are read in place from the file); held MB: the same after the searchers were built; peak MB: the process's most resident memory from the load on (the file's pages it read included); hier(ex)/glob(ex) ms: hier and global under `localize --search exact` (every set searched exactly, with the bounds), query by query; hier(bx)/glob(bx) ms: the same queries located together, as `localize` does a batch of frames (sets of {}+ images through one matrix product per block of images; the answers checked against hier(ex)/glob(ex)'s)", omniloc::search::BATCH_FROM);
    Ok(())
}

fn header(graph: bool) -> String {
    let mut header = format!(
        "{:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "images",
        "hier ms",
        "exact ms",
        "recall@1",
        "global ms",
        "exact ms",
        "recall@1",
        "observe",
        "frame ms",
        "save s",
        "index s",
        "load s",
        "map MB",
        "load MB",
        "held MB",
        "peak MB",
        "hier(ex)",
        "glob(ex)",
        "hier(bx)",
        "glob(bx)"
    );
    if graph {
        header += &format!(
            " {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "graph s",
            "graph MB",
            "hier(gr)",
            "recall@1",
            "glob(gr)",
            "recall@1",
            "observe",
            "gsave s",
            "gmap MB",
            "gload s"
        );
    }
    header
}

/// The map tiled to about `target` images, saved to `path` and loaded back, timed as a user's run
/// meets it: the map saved (its index built and stored), then loaded (its descriptors read in
/// place from the file), its searchers made at the first search. Also the columns from save s to
/// held MB.
fn saved_and_loaded(
    map: &omniloc::Map,
    target: usize,
    copies: Copies,
    path: &Path,
) -> Result<(omniloc::Map, String)> {
    let tiled = tiled_with(map, target.div_ceil(map.poses().len()), copies);
    let t = Instant::now();
    tiled.save(path)?;
    let save_s = t.elapsed().as_secs_f64();
    drop(tiled);
    let map_mb = std::fs::metadata(path)?.len() as f64 / 1e6;
    reset_peak_rss();
    let before = heap_mb();
    let t = Instant::now();
    let big = omniloc::Map::load(path)?;
    let load_s = t.elapsed().as_secs_f64();
    let load_heap = heap_mb() - before;
    let t = Instant::now();
    big.search();
    let index_s = t.elapsed().as_secs_f64();
    let held = heap_mb() - before;
    let columns = format!(
        "{save_s:>9.2} {index_s:>9.2} {load_s:>9.2} {map_mb:>9.1} {load_heap:>9.0} {held:>9.0}"
    );
    Ok((big, columns))
}

/// The whole tracker per frame (observation and particle filter, 1,000 particles) on the test
/// tour, from the estimates' own timings (ms).
fn tracker_frame_ms(
    big: &omniloc::Map,
    path: &Path,
    test: &Path,
    one: &rayon::ThreadPool,
) -> Result<f64> {
    let params = omniloc::localize::LocalizeParams {
        method: Method::Hierarchical,
        min_confidence: None,
        limit: None,
        skip_map_images: false,
        allow_other_camera: false,
        track: Some(
            omniloc::track::TrackParams::default()
                .check()
                .map_err(anyhow::Error::msg)?,
        ),
        read: Default::default(),
    }
    .check()?;
    let mut frame_us = Vec::new();
    one.install(|| {
        omniloc::localize::localize_log(
            big,
            path,
            test,
            &params,
            &omniloc::progress::Silent,
            &mut |s| {
                if s.estimate.track.is_some() {
                    frame_us.push(s.estimate.micros.rough + s.estimate.micros.fine);
                }
                Ok(())
            },
        )
    })?;
    Ok(frame_us.iter().sum::<f64>() / frame_us.len().max(1) as f64 / 1000.0)
}

/// The queries, timed on one thread.
struct Timing<'a> {
    queries: &'a [Query],
    one: rayon::ThreadPool,
}

impl Timing<'_> {
    /// `f`'s time per query (ms).
    fn per_query(&self, f: &dyn Fn(&Query)) -> f64 {
        let t = Instant::now();
        for q in self.queries {
            f(q);
        }
        t.elapsed().as_secs_f64() * 1000.0 / self.queries.len().max(1) as f64
    }

    /// The hierarchy's and global NN's time per query through the map's searchers.
    fn located(&self, map: &omniloc::Map) -> (f64, f64) {
        let by = |method: Method| {
            self.per_query(&|q| {
                std::hint::black_box(locate(map, method, q).ok());
            })
        };
        (by(Method::Hierarchical), by(Method::GlobalNn))
    }

    /// recall@1 of the hierarchy's and global NN's search against the exact scans.
    fn recalls(&self, map: &omniloc::Map) -> (f64, f64) {
        let all: Vec<usize> = (0..map.poses().len()).collect();
        let (mut hier_hits, mut global_hits) = (0usize, 0usize);
        for q in self.queries {
            let z = zone_of(map, q);
            let found = map.retrieve_in_zone(z, &q.raw).map(|f| f.map_image);
            hier_hits += usize::from(found == exact_nearest(map, map.zone_members(z), &q.raw));
            let found = map
                .search()
                .global
                .nearest(map.descriptors().view(), &q.raw, 1);
            global_hits +=
                usize::from(found.first().map(|f| f.0) == exact_nearest(map, &all, &q.raw));
        }
        let n = self.queries.len().max(1) as f64;
        (hier_hits as f64 / n, global_hits as f64 / n)
    }

    /// The columns from hier ms to observe: through the map's searchers, beside exact scans of
    /// the same sets (the zone the classifier gives, and the whole map).
    fn indexed_columns(&self, big: &omniloc::Map) -> Result<String> {
        let all: Vec<usize> = (0..big.poses().len()).collect();
        let appearance = Appearance::new(big, omniloc::track::DEFAULT_TEMPERATURE);
        let (hier, global) = self.located(big);
        let track = self.per_query(&|q| {
            std::hint::black_box(appearance.observe(q));
        });
        let hier_exact = self.per_query(&|q| {
            std::hint::black_box(exact_nearest(
                big,
                big.zone_members(zone_of(big, q)),
                &q.raw,
            ));
        });
        let global_exact = self.per_query(&|q| {
            std::hint::black_box(exact_nearest(big, &all, &q.raw));
        });
        let (hier_recall, global_recall) = self.recalls(big);
        Ok(format!(
            "{hier:>9.3} {hier_exact:>9.3} {hier_recall:>9.3} {global:>9.3} {global_exact:>9.3} {global_recall:>9.3} {track:>8.3}"
        ))
    }

    /// hier(ex) to glob(bx): under `localize --search exact`, query by query and as a batch (the
    /// batch's answers checked against each query's alone).
    fn exact_kind_columns(&self, big: &omniloc::Map) -> Result<String> {
        big.search();
        let (hier, global) = self.located(big);
        // The same queries located together, as `localize` does a batch of frames: sets of
        // BATCH_FROM+ images through a matrix product per block.
        let asked: Vec<&Query> = self.queries.iter().collect();
        let by = |method: Method| -> Result<f64> {
            let t = Instant::now();
            let together = omniloc::localize::locate_batch(big, method, &asked);
            let ms = t.elapsed().as_secs_f64() * 1000.0 / asked.len().max(1) as f64;
            let place = |l: &Result<omniloc::localize::Located, _>| {
                l.as_ref()
                    .ok()
                    .map(|l| (l.map_image, l.margin.map(f64::to_bits)))
            };
            let alone = asked.iter().map(|q| locate(big, method, q));
            if !together
                .iter()
                .zip(alone)
                .all(|(a, b)| place(a) == place(&b))
            {
                anyhow::bail!("{method}: the batch answered otherwise than each query alone");
            }
            Ok(ms)
        };
        let (hier_batch, global_batch) = (by(Method::Hierarchical)?, by(Method::GlobalNn)?);
        Ok(format!(
            "{hier:>9.3} {global:>9.3} {hier_batch:>9.3} {global_batch:>9.3}"
        ))
    }

    /// What `localize --search graph` costs: every large set's graph built, then the same
    /// queries, and recall@1 against the exact scans; the map saved with its graphs to
    /// `graph_path` (`map build --search graph`), loaded, its graphs read back at the first
    /// search.
    fn graph_columns(&self, big: &omniloc::Map, graph_path: &Path, remove: bool) -> Result<String> {
        let t = Instant::now();
        // The first search makes every large set's graph.
        let search = big.search();
        let build_s = t.elapsed().as_secs_f64();
        let graph_mb = search.sets().map(|s| s.index_memory()).sum::<usize>() as f64 / 1e6;
        let (hier, global) = self.located(big);
        let appearance = Appearance::new(big, omniloc::track::DEFAULT_TEMPERATURE);
        let track = self.per_query(&|q| {
            std::hint::black_box(appearance.observe(q));
        });
        let (hier_recall, global_recall) = self.recalls(big);
        let t = Instant::now();
        big.save(graph_path)?;
        let save_s = t.elapsed().as_secs_f64();
        let graph_map_mb = std::fs::metadata(graph_path)?.len() as f64 / 1e6;
        let t = Instant::now();
        let read = omniloc::Map::load(graph_path)?;
        read.search();
        let load_s = t.elapsed().as_secs_f64();
        drop(read);
        if remove {
            std::fs::remove_file(graph_path)?;
        }
        Ok(format!(
            "{build_s:>9.2} {graph_mb:>9.0} {hier:>9.3} {hier_recall:>9.3} {global:>9.3} {global_recall:>9.3} {track:>9.3} {save_s:>9.2} {graph_map_mb:>9.1} {load_s:>9.2}"
        ))
    }
}

/// The zone the classifier gives a query.
fn zone_of(map: &omniloc::Map, q: &Query) -> usize {
    let x = map.standardiser().apply(&q.raw);
    omniloc::rough::argmax(&map.rough().probabilities(&q.raw, &x))
}
