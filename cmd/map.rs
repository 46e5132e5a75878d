use std::path::PathBuf;

use anyhow::Result;
use omniloc::fine::FineKind;
use omniloc::image::augment::AugmentParams;
use omniloc::rough::RoughKind;
use omniloc::zones::ZoneMethod;
use omniloc::{build_map, Map, MapParams};

use crate::describe::{DescriptorArgs, Which};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: MapCommand,
}

#[derive(clap::Subcommand)]
enum MapCommand {
    /// Build a two-layer map (zones, classifier, per-zone fine step) from training logs.
    Build(Box<BuildArgs>),
    /// Print what a map holds: configuration, sources, zones, chosen hyperparameters.
    Info(InfoArgs),
}

#[derive(clap::Args)]
pub struct BuildArgs {
    /// Training logs: image logs from `omniloc ingest`, or descriptor logs from `omniloc describe -o`
    /// (then their descriptor configuration is used and the descriptor flags are ignored).
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Descriptor for image logs.
    #[arg(long, value_enum, default_value = "hog")]
    descriptor: Which,
    #[command(flatten)]
    params: DescriptorArgs,
    /// Zones of the high layer: `rooms` (the logged labels), `spectral:N` (N clusters of the
    /// descriptors), or `spectral:auto` (N in 2..=15 with the best mean silhouette).
    #[arg(long, default_value = "rooms")]
    zones: ZoneMethod,
    /// Rough step, descriptor -> zone: nearest (representative), nb (Gaussian naive Bayes),
    /// svm (one-vs-all, RBF or linear kernel), rf (random forest), lda (shrinkage LDA), mlp (one
    /// hidden layer). Hyperparameters are chosen by cross-validation over blocks of the path.
    /// Default lda: level with the best, SVM, in `omniloc bench --render 2000 --maps` (83.4 / 81.4 /
    /// 78.0 % of cloudy / night / sunny test images in their room, SVM 83.6 / 81.8 / 80.2 %) and
    /// 23x faster to build.
    #[arg(long, default_value = "lda")]
    rough: RoughKind,
    /// Fine step inside the zone: retrieval (pose of the most similar zone image) or regression
    /// (a network per zone regressing x, y; slower to build, benefits from --augment). Default
    /// retrieval: 202 cm mean error on the cloudy test tour against 303 cm for regression with 96
    /// augmented copies (`omniloc bench --render 2000 --maps`).
    #[arg(long, default_value = "retrieval")]
    fine: FineKind,
    /// Augmented copies of each training image, EFFECTS[:COPIES], effects from rotation,
    /// occlusion, blur, noise, bright, dark (the method: all six, 96 copies). Used by regression;
    /// by the classifier only with --augment-classifier.
    #[arg(long)]
    augment: Option<AugmentParams>,
    /// Also train the rough classifier on the augmented copies.
    #[arg(long)]
    augment_classifier: bool,
    /// Keep one training image every METRES along each log's path (the method: 0.3; 0 keeps all).
    #[arg(long, default_value_t = omniloc::MapParams::default().thin_metres, value_name = "METRES")]
    thin: f64,
    /// Seed for everything random (clustering restarts, forests, networks, augmentation).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Leave out the compass edge images (32 x 128 bytes per training image) that the
    /// visual-compass baseline of `localize` needs; headings still work.
    #[arg(long)]
    no_panoramas: bool,
    /// The map file to write (.omap).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write a rerun recording of the map (zones, representatives, silhouette, confusion).
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct InfoArgs {
    map: PathBuf,
    /// Print the map's whole JSON document instead of a summary.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
    match a.command {
        MapCommand::Build(b) => build(*b),
        MapCommand::Info(i) => info(i),
    }
}

fn build(a: BuildArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| e != "omap") {
        eprintln!("note: {} does not end in .omap", a.output.display());
    }
    let params = MapParams {
        descriptor: a.params.config(a.descriptor)?,
        zones: a.zones,
        rough: a.rough,
        fine: a.fine,
        augment: a.augment.clone(),
        augment_classifier: a.augment_classifier,
        thin_metres: a.thin,
        seed: a.seed,
        keep_panoramas: !a.no_panoramas,
    };
    let start = std::time::Instant::now();
    let map = build_map(&a.logs, &params, &crate::progress::boxed)?;
    map.save(&a.output)?;
    if let Some(rrd) = &a.rrd {
        omniloc::viz::record_map_overview(&map, rrd)?;
    }
    let d = &map.document;
    if d.silhouettes.len() > 1 {
        let list: Vec<String> = d
            .silhouettes
            .iter()
            .map(|(k, s)| format!("{k}:{s:.3}"))
            .collect();
        println!("silhouette by number of zones: {}", list.join(" "));
    }
    println!(
        "map {}: {} images ({} augmented), {} zones by {}, {} {} (cross-validated {:.1} %), {} fine step; {:.1} s, {:.2} MB",
        a.output.display(),
        d.images,
        d.augmented_images,
        d.zone_names.len(),
        d.config.zones,
        d.rough.kind,
        d.rough.hyper,
        d.rough.cv_accuracy * 100.0,
        d.config.fine,
        start.elapsed().as_secs_f64(),
        std::fs::metadata(&a.output).map(|m| m.len()).unwrap_or(0) as f64 / 1e6
    );
    Ok(())
}

fn info(a: InfoArgs) -> Result<()> {
    let map = Map::load(&a.map)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&map.document)?);
    } else {
        let bytes = std::fs::metadata(&a.map).map(|m| m.len()).ok();
        print!("{}", map.summary(bytes));
    }
    Ok(())
}
