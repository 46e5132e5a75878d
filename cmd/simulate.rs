use std::path::PathBuf;

use anyhow::{bail, Result};
use omniloc::recording::bag_writer::{cold_folder_to_bag, BagFormat};
use omniloc::sim::{simulate, Condition, Lab, ProfileName, SimError, SimParams, SimParamsError};

#[derive(clap::Args)]
pub struct Args {
    /// World to render: "builtin" is the twin of COLD Freiburg part A (nine rooms). Ignored when
    /// --trajectory is given.
    #[arg(long, default_value = "builtin")]
    lab: String,
    /// Real COLD places.lst files: a world is grown around them (rooms around the labelled path,
    /// doorways where the path changes room) and the first one's poses are rendered, names and
    /// labels kept. Several trajectories of one lab share the world.
    #[arg(long, value_name = "places.lst")]
    trajectory: Vec<PathBuf>,
    /// Illumination: cloudy (soft daylight), night (lamps only) or sunny (saturated windows, sun patches).
    #[arg(long, value_enum, default_value = "cloudy")]
    condition: Condition,
    /// What else differs between recordings: "cold" (calibrated against real COLD Freiburg on the
    /// method's protocol with `bench --twin-difficulty`: per --seed another day, a little of the
    /// furniture, doors and posters changed, people about, the sun where the time of day puts it,
    /// and along a real --trajectory the robot's own way, as two real runs of one route differ;
    /// auto-exposure, a longer shutter at night, blooming, soft optics), "cold-v1" (the first
    /// calibration, kept for comparison) or "clean" (the first renderer, easier: the same
    /// furniture in every recording, a fixed sun, a fixed-gain sharp camera, a trajectory's poses
    /// exactly).
    #[arg(long, value_enum, default_value = "cold")]
    profile: ProfileName,
    /// Draws what changes between recordings: people, chairs and boxes, sensor noise; with
    /// --trajectory and the cold profile, the robot's own way along the route (another seed is
    /// another day's run of the same route).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Draws the tour through the built-in lab; test sequences should use another than training.
    #[arg(long, default_value_t = 0)]
    path_seed: u64,
    /// Render at most N frames, spread evenly over the whole path (default: every 0.204 s frame).
    #[arg(long)]
    frames: Option<usize>,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    size: String,
    /// JPEG quality (COLD's camera compressed at about this level).
    #[arg(long, default_value_t = 85)]
    quality: u8,
    /// Multiply the wheel odometry's errors (2: drifts twice as fast as the twin's robot), to test
    /// how tracking copes with odometry worse than the map's noise estimate.
    #[arg(long, default_value_t = 1.0, value_name = "FACTOR")]
    odometry_drift: f64,
    /// The mirror ring's centre in the image (default: the image centre).
    #[arg(long, value_name = "CX,CY", requires = "radii")]
    center: Option<String>,
    /// The mirror ring's inner (camera mount) and outer radius in pixels (default: 24 % and 96 % of
    /// half the shorter side).
    #[arg(long, value_name = "INNER,OUTER", requires = "center")]
    radii: Option<String>,
    /// The camera: omni, the catadioptric mirror of COLD; or equirect, a 360-degree camera's
    /// equirectangular frames at the same poses (give a 2:1 --size such as 640x320).
    #[arg(long, default_value = "omni", conflicts_with_all = ["center", "radii"])]
    camera: omniloc::cold::CameraModel,
    /// Grey JPEGs (one component), as a monochrome camera writes them: the same frames' luma.
    #[arg(long)]
    grey: bool,
    /// What -o becomes. cold: a COLD-layout folder (images named with their pose, places.lst,
    /// odom.tdf, omni_calib.json). ros2: a rosbag2 folder (MCAP storage) and ros1: a .bag, as a
    /// robot would record the tour: CompressedImage on /camera/image/compressed, Odometry on /odom,
    /// PoseStamped ground truth on /ground_truth/pose and as /tf (map -> base_link). A bag has no
    /// calibration or rooms: ingest estimates the ring, and `omniloc rooms --lab builtin` writes
    /// the built-in lab's floor plan.
    #[arg(long, value_enum, default_value = "cold")]
    format: SimFormat,
    /// Replace the output folder if it exists.
    #[arg(long)]
    force: bool,
    /// The COLD sequence folder to write.
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SimFormat {
    Cold,
    Ros2,
    Ros1,
}

/// The flags as checked render parameters, a wrong value named by its flag.
fn sim_params(a: &Args) -> Result<omniloc::Checked<SimParams>> {
    let lab = if !a.trajectory.is_empty() {
        Lab::Trajectories(a.trajectory.clone())
    } else if a.lab == "builtin" {
        Lab::Builtin
    } else {
        bail!("unknown --lab {:?}: use \"builtin\", or --trajectory places.lst for a world grown around a real path", a.lab);
    };
    let (width, height) = a
        .size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .ok_or_else(|| {
            anyhow::anyhow!("--size {:?}: expected WIDTHxHEIGHT, e.g. 640x480", a.size)
        })?;
    SimParams {
        lab,
        condition: a.condition,
        profile: a.profile,
        seed: a.seed,
        path_seed: a.path_seed,
        frames: a.frames,
        width,
        height,
        jpeg_quality: a.quality,
        odometry_drift: a.odometry_drift,
        ring: match (&a.center, &a.radii) {
            (Some(c), Some(r)) => {
                let pair = |s: &str, what: &str| -> Result<(f64, f64)> {
                    s.split_once(',')
                        .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)))
                        .ok_or_else(|| {
                            anyhow::anyhow!("--{what} {s:?}: expected two numbers, e.g. 320,240")
                        })
                };
                let (cx, cy) = pair(c, "center")?;
                let (inner, outer) = pair(r, "radii")?;
                Some([cx, cy, inner, outer])
            }
            _ => None,
        },
        force: a.force,
        camera: a.camera,
        grey: a.grey,
    }
    .check()
    .map_err(|e| {
        let flag = match e {
            SimParamsError::Size(..) => "--size",
            SimParamsError::JpegQuality(_) => "--quality",
            SimParamsError::NoFrames => "--frames",
            SimParamsError::Ring(_) => "--center/--radii",
            SimParamsError::OdometryDrift(_) => "--odometry-drift",
            SimParamsError::NoTrajectory => "--trajectory",
        };
        anyhow::anyhow!("{flag}: {e}")
    })
}

pub fn run(a: Args) -> Result<()> {
    let params = sim_params(&a)?;
    let bag = match a.format {
        SimFormat::Cold => None,
        SimFormat::Ros2 => Some(BagFormat::Ros2),
        SimFormat::Ros1 => Some(BagFormat::Ros1),
    };
    if bag.is_some() && a.output.exists() && !a.force {
        bail!("{} exists; --force replaces it", a.output.display());
    }
    let parent = a
        .output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    std::fs::create_dir_all(parent)?;
    let staging = tempfile::Builder::new()
        .prefix(".simulate.")
        .tempdir_in(parent)?;
    let folder = match bag {
        Some(_) => staging.path().join("sequence"),
        None => a.output.clone(),
    };
    let bar = omniloc_cli::progress::bar("render");
    let report = simulate(&params, &folder, &bar).map_err(|e| match e {
        SimError::Exists(path) => anyhow::anyhow!("{} exists; --force replaces it", path.display()),
        other => other.into(),
    })?;
    bar.finish_and_clear();
    if let Some(format) = bag {
        let written = cold_folder_to_bag(&folder, &a.output, format)?;
        println!(
            "rendered {} frames into {}: {} images, {} odometry samples ({:.1} MB) in {:.1} s",
            report.frames,
            a.output.display(),
            written.images,
            written.odometry,
            written.bytes as f64 / 1e6,
            report.seconds
        );
        return Ok(());
    }
    println!(
        "rendered {} frames ({:.1} MB) into {} in {:.1} s ({:.0} frames/s)",
        report.frames,
        report.bytes as f64 / 1e6,
        a.output.display(),
        report.seconds,
        report.frames as f64 / report.seconds.max(1e-9)
    );
    Ok(())
}
