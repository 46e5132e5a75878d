//! `omniloc bench --localize`: every localization method on the same map and test logs, timed in
//! one run so the ratios mean something on a noisy machine.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::common::{default_map, label, localize_all, tiled};
use anyhow::Result;
use omniloc::image::decode_rgb;
use omniloc::localize::{localize_log, locate, LocalizeParams, Method, Query};
use omniloc::report::reports;
use omniloc::{build_map, Log, Map, MapParams};

pub fn run(
    train: &Path,
    tests: &[PathBuf],
    thin: f64,
    compass_frames: usize,
    long_log: Option<usize>,
) -> Result<()> {
    let temp = tempfile::tempdir()?;
    let (map, map_path) = default_map(train, thin, temp.path())?;
    println!(
        "localize: map from {} ({} images, lda + retrieval, HOG), test {}; compass on the first {compass_frames} frames of each",
        label(train),
        map.document().images,
        tests.iter().map(|t| label(t)).collect::<Vec<_>>().join(", ")
    );
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    methods(&map, &map_path, tests, compass_frames, &one)?;
    search_against_map_size(&map, &tests[0], &one)?;
    if let Some(n) = long_log {
        long_recording(&map, n, temp.path())?;
    }
    Ok(())
}

/// Every method on the test logs: quality, time per image on one thread and on all, and the
/// time against JPEG decoding (the floor), global NN and the compass.
fn methods(
    map: &Map,
    map_path: &Path,
    tests: &[PathBuf],
    compass_frames: usize,
    one: &rayon::ThreadPool,
) -> Result<()> {
    // The floor: decoding the JPEG, measured on the same images.
    let jpegs: Vec<Vec<u8>> = Log::open(&tests[0])?
        .frames()?
        .take(24)
        .map(|f| f.map(|f| f.jpeg))
        .collect::<Result<_, _>>()?;
    let t = Instant::now();
    for j in &jpegs {
        let _ = decode_rgb(j);
    }
    let decode_ms = t.elapsed().as_secs_f64() * 1000.0 / jpegs.len().max(1) as f64;
    println!(
        "{:<24} {:>9} {:>9} {:>9} {:>10} {:>12} {:>12} {:>9} {:>11} {:>10}",
        "method",
        "rough %",
        "hit %",
        "err cm",
        "head deg",
        "ms/img 1thr",
        "ms/img all",
        "x decode",
        "x global-nn",
        "x compass"
    );
    let mut rows = Vec::new();
    for method in Method::ALL {
        let limit = (method == Method::VisualCompass).then_some(compass_frames);
        let (_, one_ms) = one.install(|| localize_all(map, map_path, tests, method, limit))?;
        let (est, all_ms) = localize_all(map, map_path, tests, method, limit)?;
        let mut pooled = est.clone();
        pooled.iter_mut().for_each(|e| e.source_log = "all".into());
        let r = reports(&pooled).remove(0);
        rows.push((method, r, one_ms, all_ms));
    }
    let one_thread_ms = |m: Method| rows.iter().find(|r| r.0 == m).map_or(f64::NAN, |r| r.2);
    let (global, compass) = (
        one_thread_ms(Method::GlobalNn),
        one_thread_ms(Method::VisualCompass),
    );
    let o = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    for (method, r, one_ms, all_ms) in &rows {
        println!(
            "{:<24} {:>9} {:>9} {:>9} {:>10} {:>12.3} {:>12.3} {:>8.2}x {:>10.2}x {:>9.5}x",
            method.name(),
            o(r.rough_hit_ratio),
            o(r.hit_ratio),
            o(r.mean_error_cm),
            o(r.median_heading_error_deg),
            one_ms,
            all_ms,
            one_ms / decode_ms,
            one_ms / global,
            one_ms / compass
        );
    }
    println!("floor: JPEG decode {decode_ms:.3} ms/image (HOG needs no FFT); the method's MATLAB pipeline took 710 ms/image, the compass 1,150 s");
    Ok(())
}

/// Query time against map size: the map's images tiled (perturbed copies of the same rendered
/// images, positions offset per copy) to about 500, 5,000 and 50,000; only the search, with the
/// descriptors precomputed.
fn search_against_map_size(map: &Map, test: &Path, one: &rayon::ThreadPool) -> Result<()> {
    let queries: Vec<Query> =
        omniloc::descriptor::describe_records(test, &map.document().config.descriptor)?
            .into_iter()
            .take(40)
            .map(|r| Query::of_descriptor(r.values))
            .collect();
    println!(
        "\nquery time against map size (rough + fine step only, one thread, {} queries):",
        queries.len()
    );
    println!(
        "{:>10} {:>18} {:>16} {:>8}",
        "map images", "hierarchical ms", "global-nn ms", "ratio"
    );
    for target in [500usize, 5_000, 50_000] {
        let big = tiled(map, target.div_ceil(map.poses().len()));
        big.search();
        let time = |m: Method| {
            let t = Instant::now();
            for q in &queries {
                let _ = locate(&big, m, q);
            }
            t.elapsed().as_secs_f64() * 1000.0 / queries.len() as f64
        };
        let (h, g) = one.install(|| (time(Method::Hierarchical), time(Method::GlobalNn)));
        println!(
            "{:>10} {:>18.3} {:>16.3} {:>7.2}x",
            big.poses().len(),
            h,
            g,
            g / h
        );
    }
    Ok(())
}

/// A long recording (several tours in one log, `frames` in all) localized against a map of it
/// thinned to 1 m: time and peak memory, which must not grow with the log.
fn long_recording(map: &Map, frames: usize, dir: &Path) -> Result<()> {
    let log = render_long_log(frames, dir)?;
    let small_map_path = dir.join("small.omap");
    let small = build_map(
        std::slice::from_ref(&log),
        &MapParams {
            thin_metres: 1.0,
            ..map.document().config.clone()
        }
        .check()?,
        &omniloc::progress::silent,
    )?;
    small.save(&small_map_path)?;
    let before = crate::common::peak_rss_mb();
    let mut count = 0usize;
    let start = Instant::now();
    localize_log(
        &small,
        &small_map_path,
        &log,
        &LocalizeParams {
            method: Method::Hierarchical,
            min_confidence: None,
            limit: None,
            skip_map_images: false,
            allow_other_camera: false,
            track: None,
            read: Default::default(),
        }
        .check()?,
        &omniloc::progress::Silent,
        &mut |_| {
            count += 1;
            Ok(())
        },
    )?;
    println!(
        "\nlong log: {count} frames localized in {:.1} s; peak resident memory {:.0} MB before, {:.0} MB after",
        start.elapsed().as_secs_f64(),
        before,
        crate::common::peak_rss_mb()
    );
    Ok(())
}

/// One tour covers the lab once (about 2,100 frames); a long recording is several tours on
/// other paths, ingested into one log.
fn render_long_log(n: usize, dir: &Path) -> Result<PathBuf> {
    let mut folders = Vec::new();
    let mut rendered = 0usize;
    let bar = omniloc_cli::progress::bar("render");
    bar.set_length(n as u64);
    while rendered < n {
        let folder = dir.join(format!("long-{}", folders.len()));
        let sim = omniloc::sim::SimParams {
            frames: Some(n - rendered),
            width: 320,
            height: 240,
            seed: 9 + folders.len() as u64,
            path_seed: 4 + folders.len() as u64,
            ..omniloc::sim::SimParams::default()
        }
        .check()?;
        omniloc::sim::simulate(&sim, &folder, &omniloc::progress::Silent)?;
        let got = std::fs::read_dir(folder.join("omni_cam"))
            .map(|d| d.count())
            .unwrap_or(0)
            .saturating_sub(1);
        rendered += got.max(1);
        bar.set_position(rendered as u64);
        folders.push(folder);
    }
    bar.finish_and_clear();
    let log = dir.join("long.mcap");
    omniloc::ingest::ingest(
        &folders,
        &log,
        &omniloc::ingest::IngestParams::default().check()?,
        &omniloc::progress::Silent,
    )?;
    for f in &folders {
        std::fs::remove_dir_all(f)?;
    }
    Ok(log)
}
