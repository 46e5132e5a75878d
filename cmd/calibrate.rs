use std::path::PathBuf;

use anyhow::Result;
use omniloc::compass::check_turning;
use omniloc::fsio::write_atomic;
use omniloc::ingest::{ring_stats, turning_pairs};
use omniloc::viz::Recorder;

#[derive(clap::Args)]
pub struct Args {
    /// One mirror image (a JPEG), a folder of them (a COLD sequence's omni_cam/, or any folder of
    /// JPEGs: a fixed camera or a moving robot) or an image log. The ring is read from the
    /// edges of the mirror's rim and of the camera's reflection in the mean image; a rim cut by the
    /// frame is a ring too.
    source: PathBuf,
    /// The calibration file to write, in the format `ingest` reads (put it beside the images as
    /// omni_calib.json and `ingest` finds it).
    #[arg(short, long, default_value = "omni_calib.json")]
    output: PathBuf,
    /// Also write a rerun recording: the mean and the temporal deviation of the images with the
    /// fitted circles and centre (the mean image alone where no ring is found, to read the ring
    /// from by eye for --center/--radii).
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let start = std::time::Instant::now();
    let stats = ring_stats(&a.source)?;
    let (w, h) = (stats.width as usize, stats.height as usize);
    let scale = |v: &[f32]| {
        let top = v.iter().copied().fold(1e-6f32, f32::max);
        v.iter().map(|x| x / top).collect::<Vec<f32>>()
    };
    let ring = match stats.estimate() {
        Ok(ring) => ring,
        Err(why) => {
            if let Some(rrd) = &a.rrd {
                let rec = Recorder::create(rrd, "omniloc_calibrate")?;
                rec.log_static_gray("ring/mean", w, h, &scale(&stats.mean()))?;
                rec.finish()?;
            }
            let shown = a.rrd.as_ref().map_or(String::new(), |r| {
                format!(" ({} holds the mean image)", r.display())
            });
            anyhow::bail!("{}: {why}{shown}", a.source.display());
        }
    };
    let calibration = ring.calibration(ring.width, ring.height);
    calibration.validate().map_err(|why| {
        anyhow::anyhow!(
            "{}: the ring found is not usable: {why}",
            a.source.display()
        )
    })?;
    let turning = check_turning(&turning_pairs(&a.source)?, &calibration);
    write_atomic(
        &a.output,
        serde_json::to_string_pretty(&calibration)?.as_bytes(),
    )?;
    if let Some(rrd) = &a.rrd {
        let rec = Recorder::create(rrd, "omniloc_calibrate")?;
        rec.log_static_gray("ring/mean", w, h, &scale(&ring.mean))?;
        // One image has no deviation to show.
        let images: &[&str] = if ring.frames > 1 {
            rec.log_static_gray("ring/deviation", w, h, &scale(&ring.deviation))?;
            &["ring/mean", "ring/deviation"]
        } else {
            &["ring/mean"]
        };
        for image in images {
            rec.log_circles(
                &format!("{image}/fit"),
                ring.center_x,
                ring.center_y,
                &[ring.inner_radius, ring.outer_radius],
            )?;
        }
        rec.finish()?;
    }
    println!(
        "{}: {} in {:.2} s",
        a.source.display(),
        ring.describe(),
        start.elapsed().as_secs_f64()
    );
    match &turning {
        Some(t) if t.slope > 0.8 && t.slope < 1.25 && t.r2 > 0.8 => println!(
            "turning: over {} pairs of consecutive frames the panorama turns with the robot (slope {:.2}, R2 {:.2}): the columns run the calibration's way",
            t.pairs, t.slope, t.r2
        ),
        Some(t) if t.slope < -0.8 => eprintln!(
            "warning: over {} pairs of consecutive frames the panorama turns against the robot (slope {:.2}, R2 {:.2}): the image is mirrored; headings will come out reversed",
            t.pairs, t.slope, t.r2
        ),
        Some(t) => eprintln!(
            "warning: over {} pairs of consecutive frames the panorama's turning does not follow the robot's (slope {:.2}, R2 {:.2}): check the ring",
            t.pairs, t.slope, t.r2
        ),
        None => println!("turning: too few consecutive frames (at most 1 s apart, with ground-truth headings, turning 2-60 degrees) to check the column direction against"),
    }
    println!(
        "wrote {} ({}x{}; first column angle {:.4} rad, the default: where the robot's forward direction appears cannot be seen in the images){}",
        a.output.display(),
        calibration.width,
        calibration.height,
        calibration.first_column_angle,
        a.rrd
            .as_ref()
            .map_or(String::new(), |r| format!(" and {}", r.display()))
    );
    Ok(())
}
