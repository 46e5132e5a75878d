use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use omniloc::cold::Calibration;
use omniloc::ingest::{ingest, IngestParams};
use omniloc::viz::Recorder;
use omniloc::Log;

#[derive(clap::Args)]
pub struct Args {
    /// COLD sequence folders (each with localization/places.lst and the images, in omni_cam/ or the
    /// folder itself). Several folders go into one log, ordered by time.
    #[arg(required = true)]
    folders: Vec<PathBuf>,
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

pub fn run(a: Args) -> Result<()> {
    let calibration = match (&a.calibration, a.center, a.radii) {
        (Some(path), _, _) => Some(Calibration::read(path)?),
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
    let params = IngestParams {
        calibration,
        lab: a.lab,
        part: a.part,
        condition: a.condition,
        skip_bad: a.skip_bad,
        match_tolerance_s: a.match_tolerance_ms / 1000.0,
        decode_check: a.decode_check,
    }
    .check()?;
    let bar = crate::progress::bar("ingest");
    let report = ingest(&a.folders, &a.output, &params, &bar)?;
    bar.finish_and_clear();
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

/// Reads the log back (the one reading path) and records trajectory and images.
fn write_rrd(log_path: &std::path::Path, rrd: &std::path::Path) -> Result<()> {
    let log = Log::open(log_path)?;
    let mut poses = Vec::new();
    let mut rooms = Vec::new();
    for frame in log.frames()? {
        let f = frame?;
        poses.push(f.pose);
        rooms.push(f.room);
    }
    if poses.is_empty() {
        bail!("{}: no frames", log_path.display());
    }
    let rec = Recorder::create(rrd, "omniloc_ingest")?;
    rec.log_trajectory(&poses, &rooms)?;
    for frame in log.frames()? {
        let f = frame?;
        rec.set_frame(f.index);
        rec.log_pose("world/robot", &f.pose, &f.room)?;
        rec.log_jpeg("camera/omni", &f.jpeg)?;
    }
    rec.finish()?;
    Ok(())
}
