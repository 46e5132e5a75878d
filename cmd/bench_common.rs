//! What the benchmarks share: rendering a set, the default map, labels, peak memory. The
//! benchmark modules import this and nothing of each other.

use std::path::{Path, PathBuf};

use std::time::Instant;

use anyhow::Result;
use omniloc::ingest::{ingest, IngestParams};
use omniloc::localize::{localize_log, Estimate, LocalizeParams, Method};
use omniloc::sim::{simulate, SimParams};
use omniloc::{build_map, Map, MapParams};

/// Renders `params` into `dir/name` (with a progress bar) and ingests it as `dir/name.mcap`.
pub fn render_and_ingest(dir: &Path, name: &str, params: SimParams) -> Result<PathBuf> {
    let params = params.check()?;
    let folder = dir.join(name);
    let bar = crate::progress::bar(name);
    simulate(&params, &folder, &bar)?;
    bar.finish_and_clear();
    let log = dir.join(format!("{name}.mcap"));
    ingest(
        &[folder],
        &log,
        &IngestParams::default(),
        &omniloc::progress::Silent,
    )?;
    Ok(log)
}

/// The default map (room zones, LDA, retrieval, HOG) of `train`, saved as `dir/bench.omap`.
pub fn default_map(train: &Path, thin: f64, dir: &Path) -> Result<(Map, PathBuf)> {
    let map_path = dir.join("bench.omap");
    let params = MapParams {
        thin_metres: thin,
        ..MapParams::default()
    };
    let map = build_map(&[train.to_path_buf()], &params, &omniloc::progress::silent)?;
    map.save(&map_path)?;
    Ok((map, map_path))
}

pub fn label(p: &Path) -> String {
    p.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("?")
        .to_string()
}

/// Peak resident memory of this process so far (Linux), MB.
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Every image of `tests` localized against `map` by `method`; the estimates and the time per image (ms).
pub fn localize_all(
    map: &Map,
    map_path: &Path,
    tests: &[PathBuf],
    method: Method,
    limit: Option<usize>,
) -> Result<(Vec<Estimate>, f64)> {
    let params = LocalizeParams {
        method,
        min_confidence: None,
        limit,
        allow_other_camera: false,
        track: None,
        read: Default::default(),
    };
    let mut all = Vec::new();
    let start = Instant::now();
    for t in tests {
        localize_log(
            map,
            map_path,
            t,
            &params,
            &omniloc::progress::Silent,
            &mut |s| {
                all.push(s.estimate);
                Ok(())
            },
        )?;
    }
    let ms = start.elapsed().as_secs_f64() * 1000.0 / all.len().max(1) as f64;
    Ok((all, ms))
}
