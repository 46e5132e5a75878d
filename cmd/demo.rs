use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use omniloc::cold::Pose2;
use omniloc::fsio::write_atomic;
use omniloc::localize::{localize_log, Estimate, LocalizeParams, Method};
use omniloc::report::reports;
use omniloc::track::TrackParams;
use omniloc::viz::Recorder;
use omniloc::viz::{record_estimate, record_map, record_tracked};
use omniloc::{build_map, Log, MapParams};

#[derive(clap::Args)]
pub struct Args {
    /// Folder holding one train-*.mcap and test-*.mcap logs (the embedded sample logs by default).
    #[arg(long, default_value = "sample-logs")]
    logs: PathBuf,
    /// The rerun recording of the three runs.
    #[arg(long, default_value = "demo.rrd")]
    rrd: PathBuf,
    /// A top view of the runs (map, truth, estimates), as SVG.
    #[arg(long, default_value = "demo.svg")]
    svg: PathBuf,
    /// Frames per test log the visual compass localizes, for its speed ratio.
    #[arg(long, default_value_t = 5)]
    compass_frames: usize,
    /// Instead, the method's own protocol on the twin beside every published figure for real COLD
    /// (`bench --twin-difficulty --quick`): render the real Freiburg route of --cold as a cloudy
    /// training run and two other days' runs, and compare like with like (about 5 minutes on 2
    /// cores).
    #[arg(long)]
    paper_protocol: bool,
    /// --paper-protocol: the folder of real COLD places.lst files.
    #[arg(long, default_value = "../shared/cold")]
    cold: PathBuf,
}

fn logs_in(dir: &Path, prefix: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the logs folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|e| e == "mcap")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(prefix))
        })
        .collect();
    v.sort();
    Ok(v)
}

pub fn run(a: Args) -> Result<()> {
    if a.paper_protocol {
        let mut args: Vec<std::ffi::OsString> = [
            "--twin-difficulty",
            "--quick",
            "--compass-stride",
            "12",
            "--cold",
        ]
        .map(Into::into)
        .into();
        args.push(a.cold.into());
        return crate::forward::bench(&args);
    }
    let start = Instant::now();
    let train = logs_in(&a.logs, "train-")?;
    let tests = logs_in(&a.logs, "test-")?;
    if train.is_empty() || tests.is_empty() {
        bail!(
            "{}: needs train-*.mcap and test-*.mcap logs (see sample-logs/)",
            a.logs.display()
        );
    }
    let params = MapParams::default().check()?;
    let map = build_map(&train[..1], &params, &omniloc_cli::progress::boxed)?;
    let temp = tempfile::tempdir()?;
    let map_path = temp.path().join("demo.omap");
    map.save(&map_path)?;
    let d = map.document();
    println!(
        "map: {} images of {} thinned to one per 0.3 m, {} zones (rooms), {} {} {}, retrieval",
        d.images,
        train[0].display(),
        d.zone_names.len(),
        d.rough.kind,
        d.rough.hyper,
        d.rough.tuning()
    );
    let hierarchical = LocalizeParams {
        method: Method::Hierarchical,
        min_confidence: None,
        limit: None,
        skip_map_images: false,
        allow_other_camera: false,
        track: Some(TrackParams::default().check()?),
        read: Default::default(),
    }
    .check()?;
    let (all, conditions) = localize_and_record(&a.rrd, &map, &map_path, &tests, &hierarchical)?;
    let compass = LocalizeParams {
        method: Method::VisualCompass,
        limit: Some(a.compass_frames),
        skip_map_images: false,
        track: None,
        ..(*hierarchical).clone()
    }
    .check()?;
    let compass_ms = compass_times(&map, &map_path, &tests, &compass)?;
    let single: Vec<Estimate> = all.iter().filter(|e| e.track.is_none()).cloned().collect();
    let tracked: Vec<Estimate> = all.iter().filter(|e| e.track.is_some()).cloned().collect();
    print_table(
        &single,
        &tracked,
        &conditions,
        &compass_ms,
        a.compass_frames,
    );
    let pairs: Vec<(Pose2, Pose2)> = single
        .iter()
        .filter_map(|e| e.truth.map(|t| (t, e.pose())))
        .collect();
    write_atomic(
        &a.svg,
        omniloc::plot::run_view(
            "omniloc demo: map images, truth and estimates (cloudy, night, sunny)",
            map.poses(),
            &pairs,
        )
        .as_bytes(),
    )?;
    println!(
        "\nwrote {} (rerun {} to see map, truth, estimates, errors and panoramas; pip install rerun-sdk==0.36.3) and {} in {:.1} s",
        a.rrd.display(),
        a.rrd.display(),
        a.svg.display(),
        start.elapsed().as_secs_f64()
    );
    println!(
        "next: compare descriptors, classifiers and zonings on your logs with\n  omniloc eval --train {} --test {} -o results/",
        train[0].display(),
        tests.iter().map(|t| t.display().to_string()).collect::<Vec<_>>().join(" ")
    );
    Ok(())
}

/// Every test log localized image by image and tracked, into one rerun recording at `rrd` (the
/// logs one after another on its frame timeline); the estimates, and each log's condition.
fn localize_and_record(
    rrd: &Path,
    map: &omniloc::Map,
    map_path: &Path,
    tests: &[PathBuf],
    params: &omniloc::Checked<LocalizeParams>,
) -> Result<(Vec<Estimate>, Vec<String>)> {
    let rec = Recorder::create_with_layout(
        rrd,
        "omniloc_demo",
        omniloc::viz::localize_blueprint(map.poses()),
    )?;
    record_map(&rec, map)?;
    let mut all: Vec<Estimate> = Vec::new();
    let mut offset = 0usize;
    let mut conditions = Vec::new();
    for t in tests {
        let condition = Log::open(t)?
            .info()
            .map(|i| i.facts.condition.clone())
            .unwrap_or_default();
        conditions.push(condition);
        let bar = omniloc_cli::progress::bar("localize");
        bar.set_message("then tracking");
        let mut frames = 0usize;
        localize_log(map, map_path, t, params, &bar, &mut |s| {
            frames = frames.max(s.frame + 1);
            match s.belief {
                Some(b) => record_tracked(&rec, offset + s.frame, &s.estimate, b)?,
                None => record_estimate(&rec, offset + s.frame, &s.estimate, s.panorama)?,
            }
            all.push(s.estimate);
            Ok(())
        })?;
        offset += frames;
        bar.finish_and_clear();
    }
    rec.finish()?;
    Ok((all, conditions))
}

/// The visual compass's mean time per image (ms) on each test log's first frames.
fn compass_times(
    map: &omniloc::Map,
    map_path: &Path,
    tests: &[PathBuf],
    compass: &omniloc::Checked<LocalizeParams>,
) -> Result<Vec<f64>> {
    let mut compass_ms = Vec::new();
    for t in tests {
        let mut total = Vec::new();
        localize_log(
            map,
            map_path,
            t,
            compass,
            &omniloc::progress::Silent,
            &mut |s| {
                total.push(s.estimate.micros.total / 1000.0);
                Ok(())
            },
        )?;
        compass_ms.push(total.iter().sum::<f64>() / total.len().max(1) as f64);
    }
    Ok(compass_ms)
}

/// The demo's table: per test log, single-image figures beside the compass's time and the
/// tracked ones. The sample tours test other paths than the training tour's, which the method's
/// paper did not: its figures stand beside the paper's protocol (`--paper-protocol`), not here.
fn print_table(
    single: &[Estimate],
    tracked: &[Estimate],
    conditions: &[String],
    compass_ms: &[f64],
    compass_frames: usize,
) {
    let reps = reports(single);
    let tracked_reps = reports(tracked);
    println!(
        "\nother paths: test tours on other paths than the training tour's (what the paper did not test)"
    );
    println!(
        "{:<10} {:>8} {:>8} {:>10} {:>10} {:>10} {:>9} {:>11} | {:>10} {:>10}",
        "test",
        "rough %",
        "hit %",
        "mean cm",
        "median cm",
        "head deg",
        "ms/image",
        "x compass",
        "tracked %",
        "tracked cm"
    );
    let o = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    for (((r, cond), cms), tr) in reps
        .iter()
        .zip(conditions)
        .zip(compass_ms)
        .zip(&tracked_reps)
    {
        println!(
            "{:<10} {:>8} {:>8} {:>10} {:>10} {:>10} {:>9.2} {:>10.0}x | {:>10} {:>10}",
            cond,
            o(r.rough_hit_ratio),
            o(r.hit_ratio),
            o(r.mean_error_cm),
            o(r.median_error_cm),
            o(r.median_heading_error_deg),
            r.ms_per_image.total,
            cms / r.ms_per_image.total.max(1e-9),
            o(tr.hit_ratio),
            o(tr.median_error_cm)
        );
    }
    println!(
        "(ms/image: decode to pose on one thread per frame; x compass: the visual compass's time per image on {compass_frames} frames per log over the hierarchy's; tracked: `localize --track`, the same images with the log's odometry, hit and median error)\n\
         the paper's protocol (one route: the rest of the training run, and other days), the twin beside every published figure for real COLD: `omniloc demo --paper-protocol` (about 5 minutes; docs/twin.md)",
    );
}
