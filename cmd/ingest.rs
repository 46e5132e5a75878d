use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use omniloc::cold::Calibration;
use omniloc::recording::ingest::{RecordingParams, RecordingReport};
use omniloc::source::{self, Ingested, SourceParams};
use omniloc::viz::Recorder;
use omniloc::Log;

#[derive(clap::Args)]
pub struct Args {
    /// What to read: COLD sequence folders (each with localization/places.lst and the images, in
    /// omni_cam/ or the folder itself; several go into one log, ordered by time), or one robot
    /// recording: a rosbag2 folder (MCAP or SQLite storage), an .mcap file (ROS 2, ROS 1 or
    /// Foxglove schemas) or a ROS 1 .bag. `omniloc inspect` shows what a recording holds.
    #[arg(required = true, value_name = "RECORDING")]
    folders: Vec<PathBuf>,
    /// The image topic of a recording (sensor_msgs CompressedImage or Image, foxglove
    /// CompressedImage or RawImage). Needed only where several topics hold images.
    #[arg(long)]
    camera_topic: Option<String>,
    /// The ground-truth pose topic (PoseStamped, PoseWithCovarianceStamped such as /amcl_pose,
    /// Odometry, foxglove PoseInFrame or PosesInFrame). Needed only where several could be.
    #[arg(long, conflicts_with = "pose_tf")]
    pose_topic: Option<String>,
    /// Ground truth from /tf and /tf_static: the pose of CHILD in PARENT, e.g. map:base_link (the
    /// chain between them composed at each image's time).
    #[arg(long, value_name = "PARENT:CHILD", value_parser = frame_pair)]
    pose_tf: Option<(String, String)>,
    /// The wheel-odometry topic (nav_msgs Odometry), for tracking. Needed only where several are.
    #[arg(long)]
    odom_topic: Option<String>,
    /// A pose table for a folder of JPEGs (a dataset or a hand-held 360 camera, neither a bag nor
    /// a COLD folder): CSV with a header naming its columns (the image by name, or the time in
    /// seconds; x, y in metres; heading in radians, or heading_deg in degrees; optionally room),
    /// or a TUM trajectory (time tx ty tz qx qy qz qw). Images match by name, or by the nearest
    /// row in time within --max-pose-gap (their names being their time). Rooms from the room
    /// column or --rooms; the camera as for bags (--camera equirect, a ring, or estimated).
    #[arg(long, value_name = "POSES.csv|TUM.txt")]
    poses: Option<PathBuf>,
    /// Largest time (seconds) from an image to the poses either side for it to get ground truth;
    /// images farther from a pose are kept for localization without truth, and left out of maps.
    #[arg(long, default_value_t = omniloc::recording::ingest::DEFAULT_MAX_POSE_GAP_S, value_name = "SECONDS")]
    max_pose_gap: f64,
    /// Rooms from a floor plan: a GeoJSON FeatureCollection of polygons, each with a "room"
    /// property, in the pose frame's metres (`omniloc rooms` writes and checks one). Without it a
    /// recording's frames carry no room: maps use spectral zones.
    #[arg(long, value_name = "plan.geojson")]
    rooms: Option<PathBuf>,
    /// The MCAP log to write (appears only when ingest succeeds).
    #[arg(short, long)]
    output: PathBuf,
    /// Skip unreadable or unlabelled images with a warning each, instead of failing.
    #[arg(long)]
    skip_bad: bool,
    /// Also write a rerun recording: trajectory coloured by room, images on the `frame` timeline.
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
    /// Mirror calibration file (JSON: width, height, center_x, center_y, inner_radius, outer_radius,
    /// first_column_angle). Default: omni_calib.json beside the images; without one (and without
    /// --center/--radii) the ring is estimated from the images, as `omniloc calibrate` does.
    #[arg(long, conflicts_with_all = ["center", "radii"])]
    calibration: Option<PathBuf>,
    /// The ring of a camera omniloc already knows: a map's (MAP.omap: the camera it was built
    /// with) or an omniloc log's (LOG.mcap). For the next recording of the same camera, so that
    /// nothing is estimated again. (Without it a recording's estimated ring that agrees with a
    /// map's within the estimates' uncertainty is recognised as the map's camera anyway.)
    #[arg(long, value_name = "MAP.omap|LOG.mcap", conflicts_with_all = ["calibration", "center", "radii"])]
    calibration_from: Option<PathBuf>,
    /// Mirror centre in pixels, "CX,CY" (with --radii, instead of a calibration file).
    #[arg(long, requires = "radii", value_parser = pair)]
    center: Option<(f64, f64)>,
    /// Inner and outer radius of the mirror ring in pixels, "INNER,OUTER".
    #[arg(long, requires = "center", value_parser = pair)]
    radii: Option<(f64, f64)>,
    /// Image angle (radians, clockwise on screen from +x) where the robot's forward direction appears.
    #[arg(long, default_value_t = -std::f64::consts::FRAC_PI_2, requires = "center")]
    first_column_angle: f64,
    /// Lab name recorded in the log (default: from sequence.json or the parent folder's name).
    #[arg(long)]
    lab: Option<String>,
    /// Lab part (e.g. A, B).
    #[arg(long)]
    part: Option<String>,
    /// Illumination (default: from sequence.json or a folder name like seq2_cloudy1).
    #[arg(long)]
    condition: Option<String>,
    /// Images missing from places.lst take the label nearest in time within this many ms.
    #[arg(long, default_value_t = 50.0)]
    match_tolerance_ms: f64,
    /// The camera: omni, a catadioptric mirror (its ring from --calibration, --center/--radii, a
    /// calibration file beside the images, or estimated); or equirect, a 360-degree camera whose
    /// equirectangular frames are the panorama (resampled to the descriptor's size).
    #[arg(long, default_value = "omni", conflicts_with_all = ["center", "radii"])]
    camera: omniloc::cold::CameraModel,
    /// --camera equirect: where the robot's forward appears, in degrees to the right of the
    /// image's centre column (0: forward is the centre).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "DEGREES",
        allow_negative_numbers = true
    )]
    heading_offset: f64,
    /// Decode every JPEG fully (finds corrupt image data; about 3 ms per 640x480 image).
    #[arg(long)]
    decode_check: bool,
}

fn pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or("expected two numbers, \"A,B\"")?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("{v:?} is not a number"))
    };
    Ok((num(a)?, num(b)?))
}

/// Parses "PARENT:CHILD" frame names.
pub fn frame_pair(s: &str) -> Result<(String, String), String> {
    match s.split_once(':') {
        Some((p, c)) if !p.is_empty() && !c.is_empty() => Ok((p.to_string(), c.to_string())),
        _ => Err("expected two frame names, \"PARENT:CHILD\" (e.g. map:base_link)".into()),
    }
}

/// The ring a map was built with, or an omniloc log was ingested with.
fn known_ring(path: &std::path::Path) -> Result<Calibration> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
    {
        return Ok(omniloc::Log::open(path)?.info()?.calibration);
    }
    let map = omniloc::Map::load(path)?;
    match map.camera() {
        Some((ring, _)) => Ok(ring),
        None => bail!(
            "{}: a map of descriptor logs keeps no camera; give --calibration or the image log",
            path.display()
        ),
    }
}

pub fn run(a: Args) -> Result<()> {
    let calibration = match (&a.calibration, a.center, a.radii) {
        (Some(path), _, _) => Some(Calibration::read(path)?),
        _ if a.calibration_from.is_some() => {
            a.calibration_from.as_deref().map(known_ring).transpose()?
        }
        (None, Some((cx, cy)), Some((inner, outer))) => Some(Calibration {
            width: 0,
            height: 0,
            center_x: cx,
            center_y: cy,
            inner_radius: inner,
            outer_radius: outer,
            first_column_angle: a.first_column_angle,
            ..Calibration::centred(1, 1)
        }),
        _ => None,
    };
    let calibration = match (a.camera, calibration) {
        (omniloc::cold::CameraModel::Equirect, None) => {
            // The frame size comes from the first image.
            Some(Calibration::equirect(0, 0, a.heading_offset.to_radians()))
        }
        (omniloc::cold::CameraModel::Equirect, Some(c)) if c.camera.is_omni() => {
            bail!(
                "--camera equirect with a mirror calibration ({}); leave out --calibration",
                a.calibration
                    .as_ref()
                    .map_or("--center/--radii".into(), |p| p.display().to_string())
            )
        }
        (_, c) => c,
    };
    let params = SourceParams {
        recording: RecordingParams {
            camera_topic: a.camera_topic.clone(),
            pose_topic: a.pose_topic.clone(),
            pose_tf: a.pose_tf.clone(),
            odom_topic: a.odom_topic.clone(),
            calibration,
            max_pose_gap_s: a.max_pose_gap,
            rooms: a.rooms.clone(),
            lab: a.lab.clone(),
            part: a.part.clone(),
            condition: a.condition.clone(),
            skip_bad: a.skip_bad,
        },
        match_tolerance_s: a.match_tolerance_ms / 1000.0,
        decode_check: a.decode_check,
        poses: a.poses.clone(),
    }
    .check()?;
    let bar = omniloc_cli::progress::bar("ingest");
    let ingested = source::ingest(&a.folders, &a.output, &params, &bar)?;
    bar.finish_and_clear();
    match ingested {
        Ingested::Folders(report) => summarise(&a, &report),
        Ingested::Recording(report) => summarise_recording(&a, &report),
    }
}

/// What an ingest of folders did, in a few lines.
fn summarise(a: &Args, report: &omniloc::ingest::IngestReport) -> Result<()> {
    for (path, why) in &report.skipped {
        eprintln!("warning: skipped {}: {why}", path.display());
    }
    if let Some(ring) = &report.estimated_ring {
        println!(
            "calibration: no {} and no --center/--radii, so estimated from the images: {} (recorded in the log; `omniloc calibrate` writes the file)",
            Calibration::FILE_NAME,
            ring.describe()
        );
    }
    println!(
        "ingested {} frames and {} odometry samples into {} ({:.1} MB of images in {:.2} s, {:.0} MB/s){}",
        report.frames,
        report.odometry,
        a.output.display(),
        report.image_bytes as f64 / 1e6,
        report.seconds,
        report.megabytes_per_second(),
        if report.skipped.is_empty() { String::new() } else { format!("; skipped {}", report.skipped.len()) }
    );
    if let Some(rrd) = &a.rrd {
        write_rrd(&a.output, rrd).with_context(|| format!("writing {}", rrd.display()))?;
        println!("wrote rerun recording {}", rrd.display());
    }
    Ok(())
}

/// What an ingest of a recording did, in a few lines.
fn summarise_recording(a: &Args, report: &RecordingReport) -> Result<()> {
    let path = &a.folders[0];
    for r in &report.reasons {
        println!("{}", omniloc_cli::flags::with_flags(r));
    }
    if let Some(ring) = &report.estimated_ring {
        println!(
            "calibration: none given, so estimated from the images: {} (recorded in the log)",
            ring.describe()
        );
    }
    let s = &report.source;
    println!(
        "ingested {} images of {} into {}: {} with ground truth, {} without{}{}{}; {} odometry samples ({:.1} MB of images in {:.2} s)",
        s.images,
        path.display(),
        a.output.display(),
        s.frames_with_truth,
        s.frames_without_truth,
        if s.frames_without_truth > 0 {
            format!(" (no pose within {} s of them: they localize without truth and stay out of maps)", s.max_pose_gap_s)
        } else {
            String::new()
        },
        if s.rooms.is_some() { format!(", {} outside every room of the plan", s.frames_outside_rooms) } else { ", no rooms (no --rooms plan)".into() },
        if s.images_reencoded > 0 { format!(", {} re-encoded as JPEG", s.images_reencoded) } else { String::new() },
        report.odometry,
        report.image_bytes as f64 / 1e6,
        report.seconds,
    );
    if !report.skipped.is_empty() {
        println!("skipped {} images that do not decode", report.skipped.len());
    }
    if let Some(rrd) = &a.rrd {
        write_rrd(&a.output, rrd).with_context(|| format!("writing {}", rrd.display()))?;
        println!("wrote rerun recording {}", rrd.display());
    }
    Ok(())
}

/// Reads the log back (the one reading path) and records trajectory and images.
fn write_rrd(log_path: &std::path::Path, rrd: &std::path::Path) -> Result<()> {
    let log = Log::open(log_path)?;
    let mut poses = Vec::new();
    let mut rooms = Vec::new();
    let mut frames = 0;
    for frame in log.frames()? {
        let f = frame?;
        frames += 1;
        // Images of a recording without truth at their time have no pose to draw.
        if f.truth {
            poses.push(f.pose);
            rooms.push(f.room);
        }
    }
    if frames == 0 {
        bail!("{}: no frames", log_path.display());
    }
    let rec = Recorder::create(rrd, "omniloc_ingest")?;
    rec.log_trajectory(&poses, &rooms)?;
    for frame in log.frames()? {
        omniloc::viz::record_frame(&rec, &frame?)?;
    }
    rec.finish()?;
    Ok(())
}
