use std::path::PathBuf;

use anyhow::{bail, Result};
use omniloc::descriptor::DescriptorConfig;
use omniloc::fine::FineKind;
use omniloc::grid::{parse_zonings, run_grid, write_tables, Grid};
use omniloc::image::augment::AugmentParams;
use omniloc::rough::RoughKind;

use omniloc_cli::descriptor::{DescriptorArgs, Which};

#[derive(clap::Args)]
pub struct Args {
    /// Training logs (image logs from `omniloc ingest`).
    #[arg(long, required = true, num_args = 1..)]
    train: Vec<PathBuf>,
    /// Test logs, e.g. other tours under cloudy, night and sunny light; one column each.
    #[arg(long, required = true, num_args = 1..)]
    test: Vec<PathBuf>,
    /// Descriptors to compare (hog, gist, cnn) [default: hog,gist, and cnn when the trained
    /// network is at models/efficientnet-lite0.onnx; cnn reads --model and --layer if given].
    #[arg(long, value_delimiter = ',')]
    descriptors: Vec<Which>,
    /// Rough classifiers to compare.
    #[arg(
        long,
        value_delimiter = ',',
        default_values_t = RoughKind::all(),
        value_parser = omniloc_cli::flags::rough_kinds()
    )]
    rough: Vec<RoughKind>,
    /// Fine methods to compare.
    #[arg(long, value_delimiter = ',', default_value = "retrieval,regression")]
    fine: Vec<FineKind>,
    /// Zonings: rooms, spectral:N, spectral:A..B (every N from A to B), spectral:auto. Tables 1
    /// and 2 use the first; the spectral table and plots use every spectral:N.
    #[arg(long, default_value = "rooms,spectral:2..13")]
    zones: String,
    /// Augmentation for the regression networks (EFFECTS[:COPIES]).
    #[arg(long)]
    augment: Option<AugmentParams>,
    /// One training image every METRES along the path.
    #[arg(long, default_value_t = omniloc::MapParams::default().thin_metres, value_name = "METRES")]
    thin: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frames of each test log the visual compass localizes for table 4 (0 skips it).
    #[arg(long, default_value_t = 20)]
    compass_frames: usize,
    #[command(flatten)]
    params: DescriptorArgs,
    /// Results folder: grid.json, runs/ (one result per configuration; a rerun resumes), tables,
    /// plots and summary.md.
    #[arg(short, long)]
    output: PathBuf,
    /// Run only shard I of N of the grid's configurations (every N-th from the I-th, in the
    /// tables' order), into the same -o folder, e.g. one Slurm array task or Ray task each; then
    /// run again without --shard to collect the results (nothing is computed twice) and write the
    /// tables.
    #[arg(long, value_name = "I/N")]
    shard: Option<omniloc::batch::Shard>,
    /// Only compute the descriptor logs (training and test) into -o's cache/, for this --shard's
    /// descriptors (every N-th): run once per descriptor before the configurations' shards, so
    /// each image is described once per descriptor and the shards share it.
    #[arg(long)]
    describe_only: bool,
    /// Print the grid's size as JSON ({"descriptors": D, "configurations": C}) and do nothing:
    /// what a driver needs to start D describe tasks and C configuration tasks.
    #[arg(long)]
    plan: bool,
}

/// The grid the flags ask for (every descriptor, zoning, classifier and fine method).
fn grid(a: &Args) -> Result<Grid> {
    let zones = parse_zonings(&a.zones).map_err(anyhow::Error::msg)?;
    let which = if a.descriptors.is_empty() {
        if omniloc::descriptor::cnn::default_model().is_some() {
            println!(
                "with the trained CNN at {}",
                omniloc::descriptor::cnn::DEFAULT_MODEL
            );
            vec![Which::Hog, Which::Gist, Which::Cnn]
        } else {
            println!(
                "no trained CNN at {} (the README's two commands write it): comparing hog and gist only",
                omniloc::descriptor::cnn::DEFAULT_MODEL
            );
            vec![Which::Hog, Which::Gist]
        }
    } else {
        a.descriptors.clone()
    };
    let descriptors: Vec<DescriptorConfig> = which
        .iter()
        .map(|w| a.params.config(*w))
        .collect::<Result<_>>()?;
    if descriptors.is_empty() || a.rough.is_empty() || a.fine.is_empty() || zones.is_empty() {
        bail!("an empty grid: give at least one descriptor, classifier, fine method and zoning");
    }
    Ok(Grid {
        train: a.train.iter().map(|p| p.display().to_string()).collect(),
        test: a.test.iter().map(|p| p.display().to_string()).collect(),
        descriptors,
        zones,
        rough: a.rough.clone(),
        fine: a.fine.clone(),
        augment: a.augment.clone(),
        thin_metres: a.thin,
        seed: a.seed,
        compass_frames: a.compass_frames,
        omniloc_version: env!("CARGO_PKG_VERSION").to_string(),
    })
}

pub fn run(a: Args) -> Result<()> {
    let grid = grid(&a)?;
    let configs = grid.descriptors.len() * grid.zones.len() * grid.rough.len() * grid.fine.len();
    let shard = a.shard.unwrap_or(omniloc::batch::Shard::WHOLE);
    if a.plan {
        println!(
            "{}",
            serde_json::json!({"descriptors": grid.descriptors.len(), "configurations": configs})
        );
        return Ok(());
    }
    if a.describe_only {
        let start = std::time::Instant::now();
        let n = omniloc::grid::describe_grid(&grid, &a.output, shard)?;
        println!(
            "described {} training and {} test logs with {n} descriptor(s) in {:.1} s -> {}",
            grid.train.len(),
            grid.test.len(),
            start.elapsed().as_secs_f64(),
            a.output.join("cache").display()
        );
        return Ok(());
    }
    println!(
        "eval: {configs} configurations x {} test logs into {}",
        grid.test.len(),
        a.output.display()
    );
    let bar = omniloc_cli::progress::bar("eval");
    let start = std::time::Instant::now();
    let (results, _, warnings) = run_grid(&grid, &a.output, shard, &bar)?;
    bar.finish_and_clear();
    for w in &warnings {
        eprintln!("warning: {}", omniloc_cli::flags::with_flags(w));
    }
    if shard != omniloc::batch::Shard::WHOLE {
        let mine = (0..configs)
            .filter(|i| i % shard.count == shard.index)
            .count();
        println!(
            "shard {shard}: its {mine} configurations done in {:.1} s; `omniloc eval` with the same flags and no --shard writes the tables once every shard is done",
            start.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let files = write_tables(&grid, &a.output, &results)?;
    print!(
        "{}",
        std::fs::read_to_string(a.output.join("summary.md")).unwrap_or_default()
    );
    println!(
        "\n{} configurations in {:.1} s; wrote {}",
        results.len(),
        start.elapsed().as_secs_f64(),
        files
            .iter()
            .map(|f| f
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or("?")
                .to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
