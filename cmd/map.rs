use std::path::PathBuf;

use anyhow::Result;
use omniloc::fine::FineKind;
use omniloc::image::augment::AugmentParams;
use omniloc::rough::RoughKind;
use omniloc::search::SearchKind;
use omniloc::zones::ZoneMethod;
use omniloc::{build_map, Map, MapParams};

use omniloc_cli::descriptor::{DescriptorArgs, Which};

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
    /// Add recordings to a map, or take sources out, without a rebuild: only the new recordings
    /// are described; the descriptor, thinning, seed and the rough step's hyperparameters stay
    /// the map's (--retune chooses them again); room zones take new rooms, spectral zones keep
    /// their count; regression networks are retrained only for zones whose images changed.
    Update(UpdateArgs),
}

#[derive(clap::Args)]
pub struct UpdateArgs {
    /// The map to update (it is read, not changed).
    map: PathBuf,
    /// Recordings to add: image logs from `omniloc ingest`, or descriptor logs of the map's
    /// descriptor. A recording already in the map, or of another camera, is refused.
    logs: Vec<PathBuf>,
    /// Take a source out of the map (repeatable): its name as `map info` lists it, its file
    /// name, or a SHA-256 prefix of 8+ hex digits. Taking out what an update added gives back
    /// the map before it, byte for byte.
    #[arg(long, value_name = "SOURCE")]
    remove: Vec<String>,
    /// Choose the rough step's hyperparameters again by cross-validation (and refit the
    /// standardiser and every regression network) instead of keeping the stored ones.
    #[arg(long)]
    retune: bool,
    /// Add image logs of another camera than the map's (each is unwarped with its own
    /// calibration; descriptors of two cameras compare less well).
    #[arg(long)]
    allow_other_camera: bool,
    /// The day recorded for the added sources, YYYY-MM-DD (default: today, UTC; or the day of
    /// SOURCE_DATE_EPOCH when that is set, for reproducible maps).
    #[arg(long, value_name = "YYYY-MM-DD")]
    date: Option<String>,
    /// The map file to write (.omap); may be the input map's path.
    #[arg(short, long)]
    output: PathBuf,
    /// How the updated map is to be searched, and so what its file keeps (default: as the
    /// input map was): every map keeps the inverted file of each set of 2,048+ images; graph
    /// keeps each set of 1,024+ images' graph as well (HNSW, for `localize --search graph`),
    /// built now, one set per thread, so that the first search need not build it (199 s at
    /// 500,100 images); the file grows by about 1.2 KB an image for each set it is in (its
    /// zone's, the whole map's). `localize` searches a map that keeps graphs through them unless
    /// told otherwise.
    #[arg(long, value_name = "indexed|exact|graph")]
    search: Option<SearchKind>,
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
    /// Rough step, descriptor -> zone: one of the classifiers below. Hyperparameters are chosen
    /// by cross-validation over blocks of the path. Default lda: level with the best, SVM, in
    /// `omniloc bench --render 2000 --maps` (83.4 / 81.4 / 78.0 % of cloudy / night / sunny test
    /// images in their room, SVM 83.6 / 81.8 / 80.2 %) and 23x faster to build.
    #[arg(long, default_value = "lda", value_parser = omniloc_cli::flags::rough_kinds())]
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
    /// How the map is to be searched, and so what its file keeps: every map keeps the inverted
    /// file of each set of 2,048+ images (indexed and exact write the same file); graph keeps
    /// each set of 1,024+ images' graph as well (HNSW, for `localize --search graph`), built
    /// now, one set per thread, so that the first search need not build it (199 s at 500,100
    /// images); the file grows by about 1.2 KB an image for each set it is in (its zone's, the
    /// whole map's). `localize` searches a map that keeps graphs through them unless told
    /// otherwise.
    #[arg(long, default_value = "indexed", value_name = "indexed|exact|graph")]
    search: SearchKind,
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
        MapCommand::Update(u) => update(u),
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
    // The library names what is wrong with a value; here it gets the flag that sets it.
    let params = params.check().map_err(|e| match e {
        omniloc::map::MapError::Train(omniloc::train::TrainError::Thin(_)) => {
            omniloc_cli::flags::flag_error(e)
        }
        omniloc::map::MapError::ClassifierWithoutCopies => {
            anyhow::anyhow!(
                "--augment-classifier needs --augment: there are no augmented copies to train on"
            )
        }
        other => other.into(),
    })?;
    let start = std::time::Instant::now();
    let map =
        build_map(&a.logs, &params, &omniloc_cli::progress::boxed)?.with_search_kind(a.search);
    map.save(&a.output)?;
    if let Some(rrd) = &a.rrd {
        omniloc::viz::record_map_overview(&map, rrd)?;
    }
    let d = map.document();
    if d.silhouettes.len() > 1 {
        let list: Vec<String> = d
            .silhouettes
            .iter()
            .map(|(k, s)| format!("{k}:{s:.3}"))
            .collect();
        println!("silhouette by number of zones: {}", list.join(" "));
    }
    println!(
        "map {}: {} images ({} augmented), {} zones by {}, {} {} ({}), {} fine step; {:.1} s, {:.2} MB{}",
        a.output.display(),
        d.images,
        d.augmented_images,
        d.zone_names.len(),
        d.config.zones,
        d.rough.kind,
        d.rough.hyper,
        d.rough.tuning(),
        d.config.fine,
        start.elapsed().as_secs_f64(),
        std::fs::metadata(&a.output).map(|m| m.len()).unwrap_or(0) as f64 / 1e6,
        d.rough_fallback
            .as_ref()
            .map_or(String::new(), |why| format!(" ({} configured: {why})", d.config.rough))
    );
    Ok(())
}

fn info(a: InfoArgs) -> Result<()> {
    let map = Map::load(&a.map)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(map.document())?);
    } else {
        let bytes = std::fs::metadata(&a.map).map(|m| m.len()).ok();
        print!("{}", map.summary(bytes));
    }
    Ok(())
}

/// Today in UTC, or the day of SOURCE_DATE_EPOCH (reproducible-builds.org's convention).
fn today() -> Result<String> {
    let seconds = match std::env::var("SOURCE_DATE_EPOCH") {
        Ok(v) => v
            .trim()
            .parse::<i64>()
            .map_err(|e| anyhow::anyhow!("SOURCE_DATE_EPOCH={v:?}: {e}"))?,
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs() as i64)
            .unwrap_or(0),
    };
    Ok(civil_date(seconds.div_euclid(86_400)))
}

fn update(a: UpdateArgs) -> Result<()> {
    let start = std::time::Instant::now();
    let map = Map::load(&a.map)?;
    let params = omniloc::update::UpdateParams {
        add: a.logs.clone(),
        remove: a.remove.clone(),
        retune: a.retune,
        allow_other_camera: a.allow_other_camera,
        date: match &a.date {
            Some(d) => d.clone(),
            None => today()?,
        },
    }
    .check()
    .map_err(|e| match &e {
        omniloc::update::UpdateError::Date(_) => anyhow::anyhow!("--date: {e}"),
        _ => anyhow::Error::new(e),
    })?;
    // The updated map is searched as the input was, unless --search says otherwise.
    let (mut map, summary) =
        omniloc::update::update_map(&map, &params, &omniloc_cli::progress::boxed)?;
    if let Some(kind) = a.search {
        map = map.with_search_kind(kind);
    }
    map.save(&a.output)?;
    let d = map.document();
    let changed = if summary.changed_zones.is_empty() {
        "none".to_string()
    } else {
        summary.changed_zones.join(" ")
    };
    println!(
        "map {}: {} images (+{} from {} recordings, -{} from {} sources), {} zones (was {}; changed: {}), {} {} {}; {:.1} s, {:.2} MB",
        a.output.display(),
        d.images,
        summary.added_images,
        summary.added_sources,
        summary.removed_images,
        summary.removed_sources,
        summary.zones_after,
        summary.zones_before,
        changed,
        d.rough.kind,
        d.rough.hyper,
        if summary.retuned { "(tuned again)" } else { "(stored hyperparameters)" },
        start.elapsed().as_secs_f64(),
        std::fs::metadata(&a.output).map(|m| m.len()).unwrap_or(0) as f64 / 1e6
    );
    Ok(())
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (Howard Hinnant's
/// `civil_from_days`; a date crate for one line of output is not worth its build time).
fn civil_date(days: i64) -> String {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_date(0), "1970-01-01");
        assert_eq!(super::civil_date(20_439), "2025-12-17");
        assert_eq!(super::civil_date(11_016), "2000-02-29");
    }
}
