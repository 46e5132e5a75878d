//! Graph indexes against omniloc's inverted file, on the same maps and queries: usearch (HNSW,
//! C++ core) and hnsw_rs (HNSW, pure Rust), built on one thread with images added in map order;
//! per query, one thread, the nearest image of the whole map (global NN), its time and recall@1
//! against the exact scan, and each index's build time. Maps: the tiled maps `omniloc bench
//! --scale --scale-keep DIR` leaves (scale-N.omap); queries: a log described as the map says.
//!
//!   cargo run --release -- DIR/scale-50100.omap sample-logs/test-cloudy.mcap

use std::time::Instant;

use anyhow::{Context, Result};
use hnsw_rs::prelude::*;
use usearch::{Index, IndexOptions, MetricKind, ScalarKind};

fn exact(descriptors: ndarray::ArrayView2<f32>, q: &[f32]) -> usize {
    let mut best = (f32::INFINITY, 0);
    for (i, row) in descriptors.rows().into_iter().enumerate() {
        let d: f32 = row.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    // A third argument "quick": usearch at M=16 only (the 500,000-image maps).
    let quick = args.get(3).is_some_and(|a| a == "quick");
    let (map_path, test) = (args.get(1).context("map")?, args.get(2).context("log")?);
    let map = omniloc::Map::load(std::path::Path::new(map_path))?;
    let queries: Vec<Vec<f32>> = omniloc::descriptor::describe_records(
        std::path::Path::new(test),
        &map.document.config.descriptor,
    )?
    .into_iter()
    .map(|r| r.values)
    .collect();
    let d = map.descriptors.view();
    let (n, dim) = d.dim();
    let truth: Vec<usize> = queries.iter().map(|q| exact(d, q)).collect();
    println!(
        "{map_path}: {n} images of {dim} values, {} queries",
        queries.len()
    );
    println!(
        "{:<34} {:>9} {:>10} {:>9}",
        "search", "build s", "ms/query", "recall@1"
    );

    let timed = |name: &str, build_s: f64, f: &dyn Fn(&[f32]) -> Option<usize>| {
        let t = Instant::now();
        let found: Vec<Option<usize>> = queries.iter().map(|q| f(q)).collect();
        let ms = t.elapsed().as_secs_f64() * 1000.0 / queries.len() as f64;
        let hits = found
            .iter()
            .zip(&truth)
            .filter(|(f, t)| **f == Some(**t))
            .count();
        println!(
            "{name:<34} {build_s:>9.2} {ms:>10.4} {:>9.3}",
            hits as f64 / queries.len() as f64
        );
    };

    // omniloc's own: the whole map's searcher (its index read back from the file).
    let t = Instant::now();
    let search = map.search();
    let b = t.elapsed().as_secs_f64();
    for k in [1usize, 16] {
        timed(&format!("omniloc IVF, k={k}"), b, &|q| {
            search.global.nearest(d, q, k).first().map(|f| f.0)
        });
    }
    timed("exact scan", 0.0, &|q| Some(exact(d, q)));

    let connectivities: &[usize] = if quick { &[16] } else { &[16, 32] };
    for &connectivity in connectivities {
        let options = IndexOptions {
            dimensions: dim,
            metric: MetricKind::L2sq,
            quantization: ScalarKind::F32,
            connectivity,
            expansion_add: 128,
            expansion_search: 64,
            multi: false,
        };
        let index = Index::new(&options)?;
        index.reserve_capacity_and_threads(n, 1)?;
        let t = Instant::now();
        for (i, row) in d.rows().into_iter().enumerate() {
            index.add(i as u64, row.as_slice().context("row")?)?;
        }
        let b = t.elapsed().as_secs_f64();
        for ef in [16usize, 24, 32, 48, 64, 96, 128, 256] {
            index.change_expansion_search(ef);
            for k in [1usize, 16] {
                timed(
                    &format!("usearch M={connectivity} ef={ef} k={k}"),
                    b,
                    &|q| index.search(q, k).ok()?.keys.first().map(|&k| k as usize),
                );
            }
        }
    }

    if quick {
        return Ok(());
    }
    let t = Instant::now();
    let hnsw = Hnsw::<f32, DistL2>::new(16, n, 16, 128, DistL2 {});
    for (i, row) in d.rows().into_iter().enumerate() {
        hnsw.insert((row.as_slice().context("row")?, i));
    }
    let b = t.elapsed().as_secs_f64();
    for ef in [16usize, 32, 64, 128, 256] {
        for k in [1usize, 16] {
            timed(&format!("hnsw_rs M=16 ef={ef} k={k}"), b, &|q| {
                hnsw.search(q, k, ef.max(k)).first().map(|f| f.d_id)
            });
        }
    }
    Ok(())
}
