use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use omniloc::cold::Pose2;
use omniloc::fsio::write_atomic;
use omniloc::localize::{localize_log, Estimate, LocalizeParams, Method, Sighting};
use omniloc::log::{LogInfo, LogWriter, ESTIMATES_METADATA};
use omniloc::params::Checked;
use omniloc::recording::ros_out::{
    covariance_from_confidence, covariance_of_points, Ros2PoseWriter, RosPose,
};
use omniloc::report::{pooled_json, render, reports, ESTIMATES_SUFFIX};
use omniloc::track::{TrackParams, TrackSpec};
use omniloc::viz::Recorder;
use omniloc::viz::{record_estimate, record_map, record_tracked};
use omniloc::Map;

#[derive(clap::Args)]
pub struct Args {
    /// The map (.omap from `omniloc map build`).
    map: PathBuf,
    /// Logs to localize: image logs, or descriptor logs made with the map's descriptor (more with
    /// --manifest).
    #[arg(required_unless_present = "manifest")]
    logs: Vec<PathBuf>,
    /// Estimates log to write (MCAP): omniloc.Estimate per image, the estimate as a
    /// foxglove.PoseInFrame on /omniloc/estimate/pose and the ground truth on /ground_truth/pose.
    #[arg(
        short,
        long,
        required_unless_present = "out_dir",
        conflicts_with = "out_dir"
    )]
    output: Option<PathBuf>,
    #[command(flatten)]
    batch: crate::batch::BatchArgs,
    /// hierarchical: the map's classifier then its fine step; global-nn: nearest of all map images;
    /// nearest-representative: nearest zone mean, then retrieval; visual-compass: e-NSAD of edge
    /// panoramas at every shift (slow by nature: use --limit).
    #[arg(long, default_value = "hierarchical")]
    method: Method,
    /// indexed: zones and maps of 2,048+ images through an inverted file, the nearest of about
    /// 8,192 candidates (near-constant time per query; recall@1 0.99 to 1.00 against exact in
    /// `omniloc bench --scale`); exact: every map image of the set compared (the same answers on
    /// smaller maps; 3 to 6x the indexed time a query alone at 50,000 images, 10 to 19x at
    /// 500,000; a log's frames, 64 at a time, go through one matrix product per set, which
    /// takes a third of that: 1.2-1.7x the indexed time at 50,000); graph:
    /// sets of 1,024+ images through a graph (HNSW), read from the map when it keeps them (`map
    /// build --search graph`), else built at the first search (11 s at 50,000 images, a set per
    /// thread), the fastest where the map's places differ (0.04 ms a query at 50,000, the exact
    /// nearest), but it misses the exact nearest among near twins of one place (the same rooms
    /// recorded many times). Deterministic each way. Default: graph for a map that keeps its
    /// graphs, else indexed.
    #[arg(long, value_name = "indexed|exact|graph")]
    search: Option<omniloc::search::SearchKind>,
    /// Also write the report as JSON (keys hit_ratio, rough_hit_ratio, mean_error_cm, ...).
    #[arg(long, value_name = "REPORT.json")]
    json: Option<PathBuf>,
    /// Also write one CSV row per image.
    #[arg(long, value_name = "ESTIMATES.csv")]
    csv: Option<PathBuf>,
    /// Also write a rerun recording: map, truth and estimate per frame, error and confidence plots.
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
    /// Mark estimates whose confidence (the calibrated zone probability) is below P as rejected.
    #[arg(long, value_name = "P")]
    min_confidence: Option<f64>,
    /// Localize only the first N frames of each log.
    #[arg(long, value_name = "N")]
    limit: Option<usize>,
    /// Pass over the images the map was built from (by name), so that the rest of a training
    /// run is its own test set: the method's protocol, whose cloudy test is the training run's
    /// other images (`map build --thin 0.3 RUN.mcap`, then `localize --skip-map-images` of RUN).
    #[arg(long)]
    skip_map_images: bool,
    /// Go on with a warning when a log's camera (image size, mirror ring) differs from the map's.
    #[arg(long)]
    allow_other_camera: bool,
    #[command(flatten)]
    read: omniloc_cli::descriptor::ReadArgs,
    /// Also track each log as a sequence: a particle filter (Monte Carlo localization) over
    /// (x, y, heading) moved by the log's odometry with the map's odometry noise and weighed by
    /// the images' descriptor distances to the map. causal (the default): each estimate from the
    /// frames up to it, as a robot online; smoothed: from the whole log (forward-backward).
    /// Starts from no prior and recovers when the images keep disagreeing (augmented MCL). A log
    /// without odometry is tracked with a wide constant-position model and a warning; add strict
    /// (`--track strict`, `--track smoothed,strict`) to refuse it instead. The estimates log then
    /// holds both the single-image and the tracked estimates; the report shows them side by side.
    #[arg(long, value_name = "causal|smoothed|strict", num_args = 0..=1, default_missing_value = "causal")]
    track: Option<TrackSpec>,
    /// --track: particles. More follow a hard start better, at a linear cost per frame.
    #[arg(long, default_value_t = omniloc::track::DEFAULT_PARTICLES, value_name = "N")]
    particles: usize,
    /// --track: the appearance likelihood's temperature, a factor of the map's median distance
    /// between neighbouring map images' descriptors. Lower trusts each image more.
    #[arg(long, default_value_t = omniloc::track::DEFAULT_TEMPERATURE, value_name = "K")]
    temperature: f64,
    /// --track: seeds the particle filter (the same seed gives the same estimates).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// What --output holds. omniloc: the estimates log above (`omniloc report` reads it). ros2: a
    /// ROS 2 MCAP of geometry_msgs/msg/PoseWithCovarianceStamped on /omniloc/pose in the map's
    /// frame (the tracked estimates with --track, their covariance from the particle cloud; else
    /// the single-image ones, their covariance from the confidence), for ros2 bag, rosbags or rerun.
    #[arg(long, value_enum, default_value = "omniloc")]
    format: OutputFormat,
    /// --format ros2: the frame_id of the poses (default: the pose frame the recording was
    /// ingested with, else "map").
    #[arg(long)]
    frame_id: Option<String>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OutputFormat {
    Omniloc,
    Ros2,
}

enum Output {
    Omniloc(LogWriter),
    Ros2(Ros2PoseWriter),
}

fn csv_row(e: &Estimate) -> String {
    let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    // Without ground truth the truth fields are empty (and `truth` false), never a made-up pose.
    let t = |f: fn(&Pose2) -> f64| o(e.truth.as_ref().map(f));
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
        e.image_name,
        e.source_log,
        e.method,
        e.track.map_or(String::new(), |t| t.to_string()),
        e.x,
        e.y,
        o(e.heading),
        e.zone,
        e.confidence,
        o(e.margin),
        e.rejected,
        e.map_image,
        e.landed_room,
        t(|p| p.x),
        t(|p| p.y),
        t(|p| p.heading),
        e.room.clone().unwrap_or_default(),
        e.true_zone.clone().unwrap_or_default(),
        o(e.error_cm),
        o(e.heading_error_deg),
        e.micros.total,
        e.truth.is_some()
    )
}

pub fn run(a: Args) -> Result<()> {
    let inputs = a.batch.inputs(&a.logs)?;
    match (&a.batch.out_dir, &a.output) {
        (Some(dir), _) => {
            for (flag, given) in [
                ("--json", a.json.is_some()),
                ("--csv", a.csv.is_some()),
                ("--rrd", a.rrd.is_some()),
            ] {
                if given {
                    bail!("{flag} writes one file for the run; with --out-dir, `omniloc report DIR` gives the merged report");
                }
            }
            let map_sha = omniloc::fsio::sha256_file(&a.map)
                .with_context(|| format!("{}: cannot read the map", a.map.display()))?;
            crate::batch::run_each(
                dir,
                &inputs,
                ESTIMATES_SUFFIX,
                a.batch.skip_existing,
                |input, out| already_done(out, &map_sha, input),
                |input, out| run_one(&a, &[input.to_path_buf()], out),
            )
        }
        (None, Some(out)) => run_one(&a, &inputs, out),
        (None, None) => bail!("give -o FILE or --out-dir DIR"),
    }
}

/// An estimates log that opens, whose every estimate reads (chunk CRCs checked), made with this
/// map from this input alone: a shard run again passes over it.
fn already_done(out: &Path, map_sha: &str, input: &Path) -> bool {
    let logs = serde_json::to_string(&[input.display().to_string()]).unwrap_or_default();
    crate::batch::output_verifies(
        out,
        ESTIMATES_METADATA,
        &[("map_sha256", map_sha), ("logs", &logs)],
        |log| {
            log.estimates::<Estimate>()
                .is_ok_and(|mut es| es.all(|e| e.is_ok()))
        },
    )
}

fn run_one(a: &Args, logs: &[PathBuf], output: &Path) -> Result<()> {
    let map = Map::open(&a.map, a.search)?;
    let (params, track) = localize_params(a)?;
    let mut outputs = Outputs::open(a, logs, output, &map, track.is_some())?;
    let mut first_info: Option<LogInfo> = None;
    let start = std::time::Instant::now();
    let mut offset = 0usize;
    let mut skipped_chunks = 0usize;
    for log in logs {
        let bar = omniloc_cli::progress::bar("localize");
        if let Ok(l) = omniloc::Log::open(log) {
            let frames = l.info().map(|i| i.frames).unwrap_or(0);
            bar.set_length(a.limit.map_or(frames, |n| n.min(frames)) as u64);
        }
        if let Some(t) = &track {
            bar.set_message(format!("then tracking ({})", t.mode));
        }
        let mut frames_here = 0usize;
        let mut sink = |s: Sighting<'_>| {
            frames_here = frames_here.max(s.frame + 1);
            outputs.take(s, offset)
        };
        let summary = localize_log(&map, &a.map, log, &params, &bar, &mut sink)?;
        offset += frames_here;
        bar.finish_and_clear();
        for w in &summary.warnings {
            eprintln!("warning: {}", omniloc_cli::flags::with_flags(w));
        }
        for n in &summary.notes {
            println!("{n}");
        }
        if first_info.is_none() {
            first_info = summary.info;
        }
        skipped_chunks += summary.skipped_chunks;
    }
    let seconds = start.elapsed().as_secs_f64();
    let Some(info) = first_info else {
        bail!(
            "{}: no log facts (omniloc.log_info) to write the estimates with",
            logs[0].display()
        );
    };
    let all = outputs.finish(a, estimates_metadata(a, logs, track.as_ref())?, info)?;
    print!("{}", render(&reports(&all)));
    let tracked = track
        .as_ref()
        .map_or(String::new(), |t| format!(", then tracked ({})", t.mode));
    let skipped = if skipped_chunks > 0 {
        format!("; skipped {skipped_chunks} damaged chunk(s)")
    } else {
        String::new()
    };
    println!(
        "localized {offset} images with {}{tracked} in {seconds:.2} s ({:.2} ms/image wall, {} threads){skipped} -> {}",
        a.method,
        seconds * 1000.0 / offset.max(1) as f64,
        rayon::current_num_threads(),
        output.display()
    );
    Ok(())
}

/// Where each estimate goes: the estimates log (or ROS topic), the CSV, the rerun recording, and
/// the list the report is made from.
struct Outputs {
    writer: Output,
    csv: Option<String>,
    recorder: Option<Recorder>,
    /// With tracking, ROS gets the tracked estimates only: one pose per image.
    tracking: bool,
    all: Vec<Estimate>,
}

impl Outputs {
    fn open(a: &Args, logs: &[PathBuf], output: &Path, map: &Map, tracking: bool) -> Result<Self> {
        let writer = open_output(a, logs, output)?;
        let recorder = a
            .rrd
            .as_deref()
            .map(|p| {
                Recorder::create_with_layout(
                    p,
                    "omniloc_localize",
                    omniloc::viz::localize_blueprint(map.poses()),
                )
            })
            .transpose()?;
        if let Some(rec) = &recorder {
            record_map(rec, map)?;
        }
        Ok(Outputs {
            writer,
            csv: a.csv.as_ref().map(|_| String::from("image_name,source_log,method,track,x,y,heading,zone,confidence,margin,rejected,map_image,landed_room,truth_x,truth_y,truth_heading,room,true_zone,error_cm,heading_error_deg,us_total,truth\n")),
            recorder,
            tracking,
            all: Vec::new(),
        })
    }

    /// One estimate, of frame `s.frame` of a log whose frames follow `offset` earlier ones.
    fn take(
        &mut self,
        s: Sighting<'_>,
        offset: usize,
    ) -> Result<(), omniloc::localize::LocalizeError> {
        let e = s.estimate;
        match &mut self.writer {
            Output::Omniloc(w) => {
                let json = serde_json::to_vec(&e)
                    .map_err(|why| omniloc::localize::LocalizeError::Sink(why.into()))?;
                w.write_estimate(e.timestamp, &json, &e.pose(), e.truth.as_ref())?;
            }
            Output::Ros2(w) if self.tracking == e.track.is_some() => {
                let (single_cov, var_heading) = covariance_from_confidence(e.confidence);
                let cov_xy = s
                    .belief
                    .map_or(single_cov, |b| covariance_of_points(&b.points));
                w.write(&RosPose {
                    stamp_ns: e.timestamp.nanos(),
                    x: e.x,
                    y: e.y,
                    heading: e.heading.unwrap_or(0.0),
                    cov_xy,
                    var_heading,
                })?;
            }
            Output::Ros2(_) => {}
        }
        if let Some(csv) = &mut self.csv {
            csv.push_str(&csv_row(&e));
        }
        if let Some(rec) = &self.recorder {
            match s.belief {
                Some(belief) => record_tracked(rec, offset + s.frame, &e, belief)?,
                None => record_estimate(rec, offset + s.frame, &e, s.panorama)?,
            }
        }
        self.all.push(e);
        Ok(())
    }

    /// Every output closed and in place; the estimates, for the report.
    fn finish(
        self,
        a: &Args,
        meta: BTreeMap<String, String>,
        info: LogInfo,
    ) -> Result<Vec<Estimate>> {
        match self.writer {
            Output::Omniloc(mut w) => {
                w.write_metadata(ESTIMATES_METADATA, meta)?;
                w.finish(&LogInfo {
                    frames: self.all.len(),
                    ..info
                })?;
            }
            Output::Ros2(w) => w.finish()?,
        }
        if let (Some(p), Some(csv)) = (&a.csv, &self.csv) {
            write_atomic(p, csv.as_bytes())?;
        }
        if let Some(p) = &a.json {
            write_atomic(p, pooled_json(&self.all)?.as_bytes())?;
        }
        if let Some(rec) = self.recorder {
            rec.finish()?;
        }
        Ok(self.all)
    }
}

/// The flags as checked localization and tracking parameters.
fn localize_params(a: &Args) -> Result<(Checked<LocalizeParams>, Option<Checked<TrackParams>>)> {
    let track = a
        .track
        .map(|spec| {
            TrackParams {
                mode: spec.mode,
                strict: spec.strict,
                particles: a.particles,
                temperature: a.temperature,
                seed: a.seed,
            }
            .check()
            .map_err(omniloc_cli::flags::flag_error)
        })
        .transpose()?;
    let params = LocalizeParams {
        method: a.method,
        min_confidence: a.min_confidence,
        limit: a.limit,
        skip_map_images: a.skip_map_images,
        allow_other_camera: a.allow_other_camera,
        track: track.clone(),
        read: a.read.options(),
    }
    .check()
    .map_err(omniloc_cli::flags::flag_error)?;
    Ok((params, track))
}

/// The writer `--format` asks for; a ROS 2 output's frame is `--frame-id`, else the pose frame
/// the first log's recording was ingested with, else "map".
fn open_output(a: &Args, logs: &[PathBuf], output: &Path) -> Result<Output> {
    Ok(match a.format {
        OutputFormat::Omniloc => Output::Omniloc(LogWriter::create(output)?),
        OutputFormat::Ros2 => {
            let frame = match &a.frame_id {
                Some(f) => f.clone(),
                None => omniloc::Log::open(&logs[0])
                    .ok()
                    .and_then(|l| l.info().ok().and_then(|i| i.recording.clone()))
                    .map_or_else(|| "map".to_string(), |r| r.pose_frame),
            };
            Output::Ros2(Ros2PoseWriter::create(output, &frame)?)
        }
    })
}

/// What the estimates log records of its run (`omniloc report` and `--skip-existing` read it).
fn estimates_metadata(
    a: &Args,
    logs: &[PathBuf],
    track: Option<&Checked<TrackParams>>,
) -> Result<BTreeMap<String, String>> {
    let track = track.map_or("none".to_string(), |t| {
        format!(
            "{}{} particles {} temperature {} seed {}",
            t.mode,
            if t.strict { " strict" } else { "" },
            t.particles,
            t.temperature,
            t.seed
        )
    });
    let logs: Vec<String> = logs.iter().map(|l| l.display().to_string()).collect();
    Ok(BTreeMap::from([
        ("map".to_string(), a.map.display().to_string()),
        (
            "map_sha256".to_string(),
            omniloc::fsio::sha256_file(&a.map)
                .with_context(|| format!("{}: cannot read the map", a.map.display()))?,
        ),
        ("method".to_string(), a.method.to_string()),
        ("track".to_string(), track),
        ("logs".to_string(), serde_json::to_string(&logs)?),
        (
            "omniloc_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
    ]))
}
