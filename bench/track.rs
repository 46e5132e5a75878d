//! `omniloc bench --track`: single-image localization against causal and smoothed tracking on the
//! same map and test logs, in one run: hit ratios, errors, time per frame, convergence from no
//! prior, recovery after a kidnap, and the same with the odometry drifting twice as fast.

use std::path::{Path, PathBuf};

use anyhow::Result;
use omniloc::localize::{localize_log, Estimate, LocalizeParams, Method};
use omniloc::report::{reports, Report};
use omniloc::track::{TrackMode, TrackParams};
use omniloc::{Log, Map};

use crate::common::{default_map, label};

/// The test logs of one run: under each light, and what the tracker is tried on besides.
pub struct TrackSets {
    pub tests: Vec<PathBuf>,
    /// The same tours with the odometry drifting twice as fast (same images).
    pub drift_doubled: Vec<PathBuf>,
    /// A recording spliced from two tours ([`omniloc::sim::splice::kidnap`]).
    pub kidnap: Option<PathBuf>,
}

/// Localizes `log` single-image and tracked (`mode`): (single, tracked) estimates.
fn run_log(
    map: &Map,
    map_path: &Path,
    log: &Path,
    track: &TrackParams,
) -> Result<(Vec<Estimate>, Vec<Estimate>)> {
    let params = LocalizeParams {
        method: Method::Hierarchical,
        min_confidence: None,
        limit: None,
        skip_map_images: false,
        allow_other_camera: false,
        track: Some(track.clone().check()?),
        read: Default::default(),
    }
    .check()?;
    let (mut single, mut tracked) = (Vec::new(), Vec::new());
    localize_log(
        map,
        map_path,
        log,
        &params,
        &omniloc::progress::Silent,
        &mut |s| {
            if s.estimate.track.is_some() {
                tracked.push(s.estimate);
            } else {
                single.push(s.estimate);
            }
            Ok(())
        },
    )?;
    Ok((single, tracked))
}

/// Frames from `from` until the error drops below 1 m and stays there for 10 frames (or to the
/// end of the log); `None` if it never does.
fn frames_to_lock(es: &[Estimate], from: usize) -> Option<usize> {
    let within: Vec<bool> = es
        .iter()
        .map(|e| e.error_cm.is_some_and(|c| c < 100.0))
        .collect();
    (from..within.len())
        .find(|&k| within[k..(k + 10).min(within.len())].iter().all(|&w| w))
        .map(|k| k - from)
}

fn pooled(es: &[Estimate]) -> Report {
    let mut es = es.to_vec();
    es.iter_mut().for_each(|e| e.source_log = "all".into());
    reports(&es).remove(0)
}

/// Percent of frames whose true position's nearest map image has the true room: what any estimate
/// that lands on the map image nearest its position can reach at best (doorways).
fn ceiling(map: &Map, es: &[Estimate]) -> f64 {
    let hits = es
        .iter()
        .filter(|e| {
            let (Some(t), Some(room)) = (e.truth, e.room.as_ref()) else {
                return false;
            };
            let nearest = (0..map.poses().len()).min_by(|&a, &b| {
                map.poses()[a]
                    .distance(&t)
                    .total_cmp(&map.poses()[b].distance(&t))
            });
            nearest.is_some_and(|i| &map.document().image_rooms[i] == room)
        })
        .count();
    100.0 * hits as f64 / es.len().max(1) as f64
}

fn table(map: &Map, map_path: &Path, logs: &[PathBuf], track: &TrackParams) -> Result<()> {
    println!(
        "{:<22} {:<14} {:>7} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>10}",
        "test",
        "estimates",
        "hit %",
        "mean cm",
        "median",
        "p90 cm",
        "ms/frame",
        "x single",
        "lock fr",
        "ceiling %"
    );
    let o = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    for log in logs {
        let causal = TrackParams {
            mode: TrackMode::Causal,
            ..track.clone()
        };
        let smoothed = TrackParams {
            mode: TrackMode::Smoothed,
            ..track.clone()
        };
        let (single, c) = run_log(map, map_path, log, &causal)?;
        let (_, s) = run_log(map, map_path, log, &smoothed)?;
        let single_report = pooled(&single);
        let top = ceiling(map, &single);
        let starts = convergence(map, map_path, log, track)?;
        for (name, es) in [("single-image", &single), ("causal", &c), ("smoothed", &s)] {
            let r = pooled(es);
            let lock = if es[0].track.is_some() {
                frames_to_lock(es, 0).map_or("never".into(), |k| k.to_string())
            } else {
                "-".into()
            };
            println!(
                "{:<22} {:<14} {:>7} {:>9} {:>9} {:>9} {:>10.2} {:>9.2}x {:>9} {:>10.1}",
                label(log),
                name,
                o(r.hit_ratio),
                o(r.mean_error_cm),
                o(r.median_error_cm),
                o(r.p90_error_cm),
                r.ms_per_image.total,
                r.ms_per_image.total / single_report.ms_per_image.total,
                lock,
                top
            );
        }
        println!(
            "{:<22} from no prior at {} points along the tour: locked within 1 m after {} frames (causal)",
            label(log),
            starts.len(),
            starts
                .iter()
                .map(|s| s.map_or("never".to_string(), |k| k.to_string()))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

/// Global localization from arbitrary points: the tour from 1/5, 2/5, 3/5 and 4/5 of its length on,
/// tracked (causal) from no prior; frames until locked within 1 m for each.
fn convergence(
    map: &Map,
    map_path: &Path,
    log: &Path,
    track: &TrackParams,
) -> Result<Vec<Option<usize>>> {
    let frames = Log::open(log)?.info()?.frames;
    let temp = tempfile::tempdir()?;
    let causal = TrackParams {
        mode: TrackMode::Causal,
        ..track.clone()
    };
    (1..5)
        .map(|k| {
            let part = temp.path().join(format!("from-{k}.mcap"));
            omniloc::sim::splice::excerpt(log, k * frames / 5, &part)?;
            let (_, tracked) = run_log(map, map_path, &part, &causal)?;
            Ok(frames_to_lock(&tracked, 0))
        })
        .collect()
}

/// The first frame whose ground truth is more than 1.5 m from the previous one's: where the robot
/// was carried off.
fn kidnap_point(log: &Path) -> Result<usize> {
    let poses: Vec<omniloc::Pose2> = Log::open(log)?
        .frames()?
        .map(|f| f.map(|f| f.pose))
        .collect::<Result<_, _>>()?;
    poses
        .windows(2)
        .position(|w| w[0].distance(&w[1]) > 1.5)
        .map(|k| k + 1)
        .ok_or_else(|| anyhow::anyhow!("{}: no jump in the ground truth", log.display()))
}

pub fn run(train: &Path, sets: &TrackSets, thin: f64, track: &TrackParams) -> Result<()> {
    let temp = tempfile::tempdir()?;
    let (map, map_path) = default_map(train, thin, temp.path())?;
    let frames = |p: &Path| {
        Log::open(p)
            .ok()
            .and_then(|l| l.info().ok().map(|i| i.frames))
            .unwrap_or(0)
    };
    println!(
        "track: map from {} ({} images, lda + retrieval, HOG); {} particles, temperature {} x the map's neighbour distance, seed {}",
        label(train),
        map.document().images,
        track.particles,
        track.temperature,
        track.seed
    );
    match &map.document().odometry_noise {
        Some(n) => println!("odometry from the training log: {}", n.describe()),
        None => println!("the training log has no odometry: every step uses the wide model"),
    }
    println!(
        "test logs: {} (frames {}); ms/frame is one thread's time per frame (decode, unwarp, describe, then rough + fine or observation + filter); x single its ratio to single-image; lock fr: frames from the start until the error stays under 1 m for 10 frames; ceiling: the room hit of the map image nearest the true position\n",
        sets.tests.iter().map(|t| label(t)).collect::<Vec<_>>().join(", "),
        sets.tests.iter().map(|t| frames(t).to_string()).collect::<Vec<_>>().join("/"),
    );
    table(&map, &map_path, &sets.tests, track)?;
    if !sets.drift_doubled.is_empty() {
        println!(
            "\nodometry drift doubled (the same images; the map's noise estimate from drift 1):"
        );
        table(&map, &map_path, &sets.drift_doubled, track)?;
    }
    if let Some(k) = &sets.kidnap {
        let info = kidnap_point(k)?;
        println!(
            "\nkidnap: {} ({} frames; carried to another tour at frame {info}):",
            label(k),
            frames(k)
        );
        for mode in [TrackMode::Causal, TrackMode::Smoothed] {
            let (single, es) = run_log(
                &map,
                &map_path,
                k,
                &TrackParams {
                    mode,
                    ..track.clone()
                },
            )?;
            let before = &es[..info];
            let after = &es[info..];
            let r = pooled(&es);
            println!(
                "  {:<9} locked after {} frames from the start, back within 1 m {} frames after the kidnap; hit {} % (single-image {} %), median error before {} cm, after {} cm",
                mode.name(),
                frames_to_lock(&es, 0).map_or("never".into(), |k| k.to_string()),
                frames_to_lock(&es, info).map_or("never".into(), |k| k.to_string()),
                r.hit_ratio.map_or("-".into(), |v| format!("{v:.1}")),
                pooled(&single).hit_ratio.map_or("-".into(), |v| format!("{v:.1}")),
                pooled(before).median_error_cm.map_or("-".into(), |v| format!("{v:.0}")),
                pooled(after).median_error_cm.map_or("-".into(), |v| format!("{v:.0}")),
            );
        }
    }
    Ok(())
}
