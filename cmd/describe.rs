use std::path::PathBuf;

use anyhow::{bail, Result};
use omniloc::descriptor::DescriptorConfig;
use omniloc::descriptor::{describe_log, DescribeOutputs};
use omniloc_cli::descriptor::{DescriptorArgs, ReadArgs, Which};

#[derive(clap::Args)]
pub struct Args {
    /// An image log written by `omniloc ingest` (several, or --manifest, with --out-dir).
    #[arg(required_unless_present = "manifest", value_name = "LOG")]
    logs: Vec<PathBuf>,
    /// Which descriptor. HOG is the default: as robust to illumination as gist in `omniloc bench`,
    /// at a third of the cost.
    #[arg(long, value_enum, default_value = "hog")]
    descriptor: Which,
    #[command(flatten)]
    params: DescriptorArgs,
    /// Descriptor log to write (MCAP, one /omniloc/descriptor message per image, timestamps kept).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Also write PREFIX.npy (float32, one row per image) and PREFIX.csv (name, timestamp, x, y, heading, room).
    #[arg(long, value_name = "PREFIX")]
    npy: Option<PathBuf>,
    /// Also write a rerun recording of panoramas and descriptors on the `frame` timeline.
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
    #[command(flatten)]
    read: ReadArgs,
    #[command(flatten)]
    batch: crate::batch::BatchArgs,
}

/// What `--out-dir` names each input's descriptor log: `tour.mcap` -> `DIR/tour.descriptors.mcap`.
pub const DESCRIPTORS_SUFFIX: &str = ".descriptors.mcap";

pub fn run(a: Args) -> Result<()> {
    let inputs = a.batch.inputs(&a.logs)?;
    let config = a.params.config(a.descriptor)?;
    if let Some(dir) = &a.batch.out_dir {
        if a.output.is_some() || a.npy.is_some() || a.rrd.is_some() {
            bail!("-o, --npy and --rrd name one file; with --out-dir each input gets DIR/<name>{DESCRIPTORS_SUFFIX}");
        }
        let config_json = serde_json::to_string(&config)?;
        return crate::batch::run_each(
            dir,
            &inputs,
            DESCRIPTORS_SUFFIX,
            a.batch.skip_existing,
            |input, out| already_described(out, &config_json, input),
            |input, out| {
                let outputs = DescribeOutputs {
                    mcap: Some(out.to_path_buf()),
                    ..Default::default()
                };
                describe_one(&a, input, &config, outputs)
            },
        );
    }
    if a.output.is_none() && a.npy.is_none() && a.rrd.is_none() {
        bail!("nothing to write: give -o descriptors.mcap, --npy PREFIX or --rrd OUT.rrd (or --out-dir DIR)");
    }
    let [input] = inputs.as_slice() else {
        bail!(
            "{} logs for one -o/--npy/--rrd: describe them into a folder with --out-dir DIR",
            inputs.len()
        );
    };
    let observer = match &a.rrd {
        Some(p) => Some(Box::new(omniloc::viz::DescribeRecording::create(p)?)
            as Box<dyn omniloc::descriptor::DescribeObserver>),
        None => None,
    };
    let outputs = DescribeOutputs {
        mcap: a.output.clone(),
        npy_prefix: a.npy.clone(),
        observer,
    };
    describe_one(&a, input, &config, outputs)
}

/// A descriptor log that opens, reads whole, and was made from this input with this configuration.
fn already_described(out: &std::path::Path, config_json: &str, input: &std::path::Path) -> bool {
    crate::batch::output_verifies(
        out,
        omniloc::log::DESCRIPTOR_METADATA,
        &[
            ("config", config_json),
            ("source_log", &input.display().to_string()),
        ],
        |log| log.descriptors().is_ok_and(|mut d| d.all(|r| r.is_ok())),
    )
}

fn describe_one(
    a: &Args,
    input: &std::path::Path,
    config: &DescriptorConfig,
    outputs: DescribeOutputs,
) -> Result<()> {
    let bar = omniloc_cli::progress::bar("describe");
    let report = describe_log(input, config, outputs, a.read.options(), &bar)?;
    bar.finish_and_clear();
    for w in &report.warnings {
        eprintln!("warning: {}", omniloc_cli::flags::with_flags(w));
    }
    let (outside, cells) = report.cells_outside;
    if outside > 0 {
        println!(
            "panorama: {outside} of {cells} cells ({:.1} %) look outside the image (the mirror is cut by the frame): 0 in every panorama of this camera",
            100.0 * outside as f64 / cells as f64
        );
    }
    let skipped = if report.skipped_chunks > 0 {
        format!(
            "; skipped {} damaged chunk(s), {} frame(s) lost",
            report.skipped_chunks, report.lost_frames
        )
    } else {
        String::new()
    };
    println!(
        "described {} images with {} ({} values each) in {:.2} s ({:.1} ms/image on {} threads){skipped}",
        report.frames,
        config.name(),
        report.length,
        report.seconds,
        report.seconds * 1000.0 / report.frames.max(1) as f64,
        rayon::current_num_threads()
    );
    Ok(())
}
