//! `omniloc eval`'s grid: the method's experiments as one resumable grid: descriptors x zonings x rough
//! classifiers x fine methods, each map built once and scored on every test log; the visual
//! compass beside the hierarchy. Results are written per configuration, atomically, so an
//! interrupted run resumes from what is done; tables (Markdown, CSV) and SVG plots are made from
//! the stored results.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::progress::Progress;
use serde::{Deserialize, Serialize};

use crate::batch::Shard;
use crate::descriptor::{describe_log, DescribeOutputs, DescriptorConfig};
use crate::fine::FineKind;
use crate::fsio::write_atomic;
use crate::image::augment::AugmentParams;
use crate::localize::{localize_log, Estimate, LocalizeParams, Method};
use crate::log::{DescriptorRecord, Log};
use crate::map::{build_map, MapError, MapParams};
use crate::rough::RoughKind;
use crate::zones::ZoneMethod;

#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("{0}")]
    Grid(String),
    /// A value that does not serialise to JSON (never expected: every field is plain data).
    #[error("{what} does not serialise: {source}")]
    Serialise {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },

    #[error("{path}: {why}")]
    Results { path: PathBuf, why: String },
    #[error(transparent)]
    Map(#[from] MapError),
    #[error(transparent)]
    Describe(#[from] crate::descriptor::DescribeError),
    #[error(transparent)]
    Localize(#[from] crate::localize::LocalizeError),
    #[error(transparent)]
    Log(#[from] crate::log::LogError),
    #[error(transparent)]
    Output(#[from] crate::fsio::OutputError),
}

/// What is evaluated: stored as `grid.json` in the results folder, so a resumed run checks it is
/// the same grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    pub train: Vec<String>,
    pub test: Vec<String>,
    pub descriptors: Vec<DescriptorConfig>,
    pub zones: Vec<ZoneMethod>,
    pub rough: Vec<RoughKind>,
    pub fine: Vec<FineKind>,
    pub augment: Option<AugmentParams>,
    pub thin_metres: f64,
    pub seed: u64,
    pub compass_frames: usize,
    pub omniloc_version: String,
}

/// `rooms,spectral:2..13,spectral:auto` -> the zonings.
pub fn parse_zonings(s: &str) -> Result<Vec<ZoneMethod>, String> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        if let Some((a, b)) = part
            .strip_prefix("spectral:")
            .and_then(|r| r.split_once(".."))
        {
            let (a, b): (usize, usize) = (
                a.parse()
                    .map_err(|_| format!("{part:?}: expected spectral:A..B"))?,
                b.parse()
                    .map_err(|_| format!("{part:?}: expected spectral:A..B"))?,
            );
            if a < 2 || b < a {
                return Err(format!(
                    "{part:?}: spectral clustering needs 2 or more zones, A <= B"
                ));
            }
            out.extend((a..=b).map(|k| ZoneMethod::Spectral { clusters: Some(k) }));
        } else {
            out.push(part.parse()?);
        }
    }
    Ok(out)
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestScore {
    pub test: String,
    pub condition: String,
    pub images: usize,
    pub rough_hit_ratio: f64,
    pub hit_ratio: f64,
    pub mean_error_cm: f64,
    pub rough_ms: f64,
    pub fine_ms: f64,
    pub zone_error_cm: BTreeMap<String, f64>,
}

/// One configuration's result (`runs/<key>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub key: String,
    pub descriptor: String,
    pub zones: ZoneMethod,
    pub rough: RoughKind,
    pub fine: FineKind,
    pub zone_count: usize,
    pub silhouettes: Vec<(usize, f64)>,
    pub cv_accuracy: f64,
    pub build_seconds: f64,
    pub tests: Vec<TestScore>,
}

/// The visual compass against the hierarchy on the same frames (`runs/compass.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompassResult {
    pub method: Method,
    pub tests: Vec<TestScore>,
}

fn key(d: &DescriptorConfig, z: ZoneMethod, r: RoughKind, f: FineKind) -> String {
    format!(
        "{}-{}-{}-{}",
        d.name(),
        z.to_string().replace(':', "_"),
        r,
        f
    )
}

fn condition_of(path: &Path) -> String {
    Log::open(path)
        .ok()
        .and_then(|l| l.info().ok().map(|i| i.facts.condition.clone()))
        .filter(|c| !c.is_empty())
        .unwrap_or_else(|| {
            path.file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("?")
                .to_string()
        })
}

fn score(
    map: &crate::map::Map,
    test: &str,
    condition: &str,
    records: &[DescriptorRecord],
) -> TestScore {
    let q = crate::metrics::map_quality(map, records);
    TestScore {
        test: test.to_string(),
        condition: condition.to_string(),
        images: q.images,
        rough_hit_ratio: 100.0 * q.rough_hit_ratio,
        hit_ratio: 100.0 * q.hit_ratio,
        mean_error_cm: q.mean_error_cm,
        rough_ms: q.rough_ms,
        fine_ms: q.fine_ms,
        zone_error_cm: q.zone_error_cm,
    }
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Option<T>, ExperimentError> {
    match std::fs::read(path) {
        Ok(b) => serde_json::from_slice(&b)
            .map(Some)
            .map_err(|e| ExperimentError::Results {
                path: path.into(),
                why: format!("unreadable result ({e}); delete it to recompute"),
            }),
        Err(_) => Ok(None),
    }
}

/// Runs (or resumes) the grid into `out`; returns the results and any warnings.
/// What [`run_grid`] gives: the configurations' results, the visual compass's, warnings.
pub type GridOutcome = (Vec<RunResult>, Option<Vec<CompassResult>>, Vec<String>);

/// Runs the grid's configurations (those of `shard`: every N-th from the I-th, in the grid's
/// order; [`Shard::WHOLE`] for all) that have no result yet, and returns the results there are.
/// Shards may run at once on one results folder: every file is written atomically.
/// Returns the results, the visual compass's (when run) and warnings.
pub fn run_grid(
    grid: &Grid,
    out: &Path,
    shard: Shard,
    progress: &dyn Progress,
) -> Result<GridOutcome, ExperimentError> {
    if grid.descriptors.is_empty()
        || grid.zones.is_empty()
        || grid.rough.is_empty()
        || grid.fine.is_empty()
        || grid.train.is_empty()
        || grid.test.is_empty()
    {
        return Err(ExperimentError::Grid("an empty grid: every list (train, test, descriptors, zones, rough, fine) needs one entry".into()));
    }
    let runs = out.join("runs");
    let cache = out.join("cache");
    for d in [&runs, &cache] {
        std::fs::create_dir_all(d).map_err(|e| ExperimentError::Results {
            path: d.clone(),
            why: e.to_string(),
        })?;
    }
    claim_folder(grid, out)?;
    let warnings = other_labs(grid);
    let train: Vec<PathBuf> = grid.train.iter().map(PathBuf::from).collect();
    let conditions: Vec<String> = grid
        .test
        .iter()
        .map(|t| condition_of(Path::new(t)))
        .collect();
    let per_descriptor = grid.zones.len() * grid.rough.len() * grid.fine.len();
    progress.set_length((grid.descriptors.len() * (per_descriptor + 1) + 1) as u64);
    let mut results = Vec::new();
    for (d, config) in grid.descriptors.iter().enumerate() {
        let keys = shard_keys(grid, d, config, shard);
        let todo = keys
            .iter()
            .any(|k| !runs.join(format!("{}.json", k.3)).exists());
        // Each descriptor is computed once per image, into descriptor logs in cache/ that every
        // shard (and `describe_grid`, run first) shares.
        let mut cached = Vec::new();
        let mut tests = Vec::new();
        if todo {
            let (train_cache, test_cache) = describe_into_cache(grid, config, &cache)?;
            cached = train_cache;
            for p in &test_cache {
                let log = Log::open(p)?;
                tests.push(log.descriptors()?.collect::<Result<Vec<_>, _>>()?);
            }
        }
        progress.inc(1);
        for (z, r, f, k) in &keys {
            let path = runs.join(format!("{k}.json"));
            let result = match read_json::<RunResult>(&path)? {
                Some(done) => done,
                None => {
                    let params = MapParams {
                        descriptor: config.clone(),
                        zones: *z,
                        rough: *r,
                        fine: *f,
                        augment: grid.augment.clone().filter(|_| *f == FineKind::Regression),
                        augment_classifier: false,
                        thin_metres: grid.thin_metres,
                        seed: grid.seed,
                        keep_panoramas: false,
                    };
                    // Augmented copies are made from the images, so those maps read the image logs.
                    let inputs = if params.augment.is_some() {
                        &train
                    } else {
                        &cached
                    };
                    let result = run_configuration(grid, k, params, inputs, &conditions, &tests)?;
                    write_atomic(&path, to_json("a run's result", &result)?.as_bytes())?;
                    result
                }
            };
            results.push(result);
            progress.inc(1);
        }
    }
    let compass_path = runs.join("compass.json");
    let compass = match read_json::<Vec<CompassResult>>(&compass_path)? {
        Some(c) => Some(c),
        // The compass baseline is one job: the first shard's.
        None if grid.compass_frames > 0 && shard.index == 0 => {
            let both = compass_baseline(grid, &train, &cache, &conditions)?;
            write_atomic(
                &compass_path,
                to_json("the compass results", &both)?.as_bytes(),
            )?;
            Some(both)
        }
        None => None,
    };
    progress.inc(1);
    Ok((results, compass, warnings))
}

fn to_json(what: &'static str, value: &impl Serialize) -> Result<String, ExperimentError> {
    serde_json::to_string_pretty(value)
        .map_err(|source| ExperimentError::Serialise { what, source })
}

/// A warning for each test log of another lab than the training logs.
fn other_labs(grid: &Grid) -> Vec<String> {
    let lab = |p: &str| {
        Log::open(Path::new(p))
            .ok()
            .and_then(|l| l.info().ok().map(|i| i.facts.lab.clone()))
    };
    let train_labs: Vec<Option<String>> = grid.train.iter().map(|t| lab(t)).collect();
    grid.test
        .iter()
        .filter(|t| !train_labs.contains(&lab(t)))
        .map(|t| format!("{t}: another lab than the training logs ({:?}): its rooms cannot match the map's zones", lab(t).unwrap_or_default()))
        .collect()
}

/// The configurations of descriptor `d` that `shard` runs, with their keys.
fn shard_keys(
    grid: &Grid,
    d: usize,
    config: &DescriptorConfig,
    shard: Shard,
) -> Vec<(ZoneMethod, RoughKind, FineKind, String)> {
    let per_descriptor = grid.zones.len() * grid.rough.len() * grid.fine.len();
    grid.zones
        .iter()
        .flat_map(|z| {
            grid.rough
                .iter()
                .flat_map(move |r| grid.fine.iter().map(move |f| (*z, *r, *f)))
        })
        .map(|(z, r, f)| (z, r, f, key(config, z, r, f)))
        .enumerate()
        // The grid's index of a configuration: descriptor-major, as the tables list them.
        .filter(|(i, _)| (d * per_descriptor + i) % shard.count == shard.index)
        .map(|(_, k)| k)
        .collect()
}

/// One configuration: its map built from `inputs` and scored on every test log's descriptors.
fn run_configuration(
    grid: &Grid,
    key: &str,
    params: MapParams,
    inputs: &[PathBuf],
    conditions: &[String],
    tests: &[Vec<DescriptorRecord>],
) -> Result<RunResult, ExperimentError> {
    let (zones, rough, fine) = (params.zones, params.rough, params.fine);
    let descriptor = params.descriptor.name().to_string();
    let start = Instant::now();
    let map = build_map(inputs, &params.check()?, &crate::progress::silent)?;
    let build_seconds = start.elapsed().as_secs_f64();
    Ok(RunResult {
        key: key.to_string(),
        descriptor,
        zones,
        rough,
        fine,
        zone_count: map.zones().len(),
        silhouettes: map.document().silhouettes.clone(),
        cv_accuracy: map.document().rough.cv_accuracy,
        build_seconds,
        tests: grid
            .test
            .iter()
            .zip(conditions)
            .zip(tests)
            .map(|((t, c), recs)| score(&map, t, c, recs))
            .collect(),
    })
}

/// The visual compass against the hierarchy, on the first frames of each test log, through a
/// map of the first descriptor and rough step that keeps its panoramas.
fn compass_baseline(
    grid: &Grid,
    train: &[PathBuf],
    cache: &Path,
    conditions: &[String],
) -> Result<Vec<CompassResult>, ExperimentError> {
    let params = MapParams {
        descriptor: grid.descriptors[0].clone(),
        zones: ZoneMethod::Rooms,
        rough: grid.rough[0],
        fine: FineKind::Retrieval,
        augment: None,
        augment_classifier: false,
        thin_metres: grid.thin_metres,
        seed: grid.seed,
        keep_panoramas: true,
    };
    let map = build_map(train, &params.check()?, &crate::progress::silent)?;
    let map_path = cache.join("compass.omap");
    map.save(&map_path)?;
    let mut both = Vec::new();
    for method in [Method::VisualCompass, Method::Hierarchical] {
        let lp = LocalizeParams {
            method,
            min_confidence: None,
            limit: Some(grid.compass_frames),
            skip_map_images: false,
            allow_other_camera: true,
            track: None,
            read: Default::default(),
        }
        .check()
        .map_err(crate::localize::LocalizeError::from)?;
        let mut scores = Vec::new();
        for (t, c) in grid.test.iter().zip(conditions) {
            let mut es = Vec::new();
            localize_log(
                &map,
                &map_path,
                Path::new(t),
                &lp,
                &crate::progress::Silent,
                &mut |s| {
                    es.push(s.estimate);
                    Ok(())
                },
            )?;
            scores.push(compass_score(t, c, &es));
        }
        both.push(CompassResult {
            method,
            tests: scores,
        });
    }
    Ok(both)
}

fn compass_score(test: &str, condition: &str, es: &[Estimate]) -> TestScore {
    let n = es.len().max(1) as f64;
    TestScore {
        test: test.to_string(),
        condition: condition.to_string(),
        images: es.len(),
        rough_hit_ratio: 100.0
            * es.iter()
                .filter(|e| e.true_zone.as_ref() == Some(&e.zone))
                .count() as f64
            / n,
        hit_ratio: 100.0
            * es.iter()
                .filter(|e| e.room.as_ref() == Some(&e.landed_room))
                .count() as f64
            / n,
        mean_error_cm: es.iter().filter_map(|e| e.error_cm).sum::<f64>() / n,
        rough_ms: es.iter().map(|e| e.micros.rough).sum::<f64>() / n / 1000.0,
        fine_ms: es.iter().map(|e| e.micros.total).sum::<f64>() / n / 1000.0,
        zone_error_cm: BTreeMap::new(),
    }
}

/// The descriptor logs of the grid's training and test logs under `config`, in `cache`: reused
/// where they verify, computed where they do not.
fn describe_into_cache(
    grid: &Grid,
    config: &DescriptorConfig,
    cache: &Path,
) -> Result<(Vec<PathBuf>, Vec<PathBuf>), ExperimentError> {
    let mut out = (Vec::new(), Vec::new());
    for (role, logs, into) in [
        ("train", &grid.train, &mut out.0),
        ("test", &grid.test, &mut out.1),
    ] {
        for (i, source) in logs.iter().enumerate() {
            let p = cache.join(format!("{}-{role}{i}.mcap", config.name()));
            if !cache_verifies(Path::new(source), config, &p) {
                describe_log(
                    Path::new(source),
                    config,
                    DescribeOutputs {
                        mcap: Some(p.clone()),
                        ..Default::default()
                    },
                    Default::default(),
                    &crate::progress::Silent,
                )?;
            }
            into.push(p);
        }
    }
    Ok(out)
}

/// Whether `cached` is a whole descriptor log of `source` under `config`: one descriptor per
/// frame of the source, each read (chunk CRCs checked).
fn cache_verifies(source: &Path, config: &DescriptorConfig, cached: &Path) -> bool {
    let Ok(log) = Log::open(cached) else {
        return false;
    };
    let Ok(Some(meta)) = log.metadata(crate::log::DESCRIPTOR_METADATA) else {
        return false;
    };
    let Ok(config_json) = serde_json::to_string(config) else {
        return false;
    };
    let frames = Log::open(source)
        .ok()
        .and_then(|l| l.info().ok().map(|i| i.frames));
    meta.get("config") == Some(&config_json)
        && meta.get("source_log").map(String::as_str) == Some(&source.display().to_string())
        && log
            .descriptors()
            .is_ok_and(|rs| Some(rs.map(|r| r.is_ok()).filter(|ok| *ok).count()) == frames)
}

/// Records the grid in `out/grid.json`, or checks that the folder holds this grid's results.
fn claim_folder(grid: &Grid, out: &Path) -> Result<(), ExperimentError> {
    let grid_path = out.join("grid.json");
    match read_json::<Grid>(&grid_path)? {
        Some(g) if &g != grid => {
            return Err(ExperimentError::Results {
                path: grid_path,
                why: "holds the results of another grid: give another -o, or delete the folder to start over".into(),
            })
        }
        Some(_) => {}
        None => {
            let json = serde_json::to_string_pretty(grid).map_err(|source| {
                ExperimentError::Serialise {
                    what: "the grid",
                    source,
                }
            })?;
            write_atomic(&grid_path, json.as_bytes())?
        }
    }
    Ok(())
}

/// Computes the descriptor logs of this shard's descriptors of the grid (every N-th from the
/// I-th) into `out/cache`, for the configurations' shards to share; returns how many
/// descriptors it covered.
pub fn describe_grid(grid: &Grid, out: &Path, shard: Shard) -> Result<usize, ExperimentError> {
    let cache = out.join("cache");
    std::fs::create_dir_all(&cache).map_err(|e| ExperimentError::Results {
        path: cache.clone(),
        why: e.to_string(),
    })?;
    claim_folder(grid, out)?;
    let mut done = 0;
    for (d, config) in grid.descriptors.iter().enumerate() {
        if d % shard.count == shard.index {
            describe_into_cache(grid, config, &cache)?;
            done += 1;
        }
    }
    Ok(done)
}

fn header(grid: &Grid) -> String {
    format!(
        "Train: {}. Test: {}. Seed {}, one training image per {} m, omniloc {}.\n\n",
        grid.train.join(", "),
        grid.test.join(", "),
        grid.seed,
        grid.thin_metres,
        grid.omniloc_version
    )
}

struct Table {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn markdown(&self, title: &str, grid: &Grid) -> String {
        let mut s = format!("# {title}\n\n{}", header(grid));
        s += &format!(
            "| {} |\n|{}\n",
            self.head.join(" | "),
            "---|".repeat(self.head.len())
        );
        for r in &self.rows {
            s += &format!("| {} |\n", r.join(" | "));
        }
        s
    }
    fn csv(&self) -> String {
        let mut s = self.head.join(",") + "\n";
        for r in &self.rows {
            s += &(r.join(",") + "\n");
        }
        s
    }
}

/// Writes the tables, plots and summary from the results. Returns the files written.
pub fn write_tables(
    grid: &Grid,
    out: &Path,
    results: &[RunResult],
) -> Result<Vec<PathBuf>, ExperimentError> {
    let tables = Tables::new(grid, results);
    let mut files = tables.rough();
    files.extend(tables.fine());
    files.extend(tables.spectral());
    if let Some(both) = read_json::<Vec<CompassResult>>(&out.join("runs/compass.json"))? {
        files.extend(tables.compass(&both));
    }
    files.push(("summary.md", tables.summary()));
    let mut written = Vec::new();
    for (name, text) in files {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes())?;
        written.push(p);
    }
    Ok(written)
}

/// The grid's results, read for its tables: each method below gives its files' names and text.
struct Tables<'a> {
    grid: &'a Grid,
    results: &'a [RunResult],
    conditions: Vec<String>,
    descriptors: Vec<&'static str>,
    /// The first zoning, rough step and fine step: the rows of one table vary one of them.
    z0: ZoneMethod,
    r0: RoughKind,
    f0: FineKind,
}

type Files = Vec<(&'static str, String)>;

impl<'a> Tables<'a> {
    fn new(grid: &'a Grid, results: &'a [RunResult]) -> Self {
        Self {
            grid,
            results,
            conditions: results
                .first()
                .map(|r| r.tests.iter().map(|t| t.condition.clone()).collect())
                .unwrap_or_default(),
            descriptors: grid.descriptors.iter().map(|d| d.name()).collect(),
            z0: grid.zones[0],
            r0: grid.rough[0],
            f0: grid.fine[0],
        }
    }

    fn find(&self, d: &str, z: ZoneMethod, r: RoughKind, f: FineKind) -> Option<&'a RunResult> {
        self.results
            .iter()
            .find(|x| x.descriptor == d && x.zones == z && x.rough == r && x.fine == f)
    }

    /// `head`, then one column per test condition for each of `per_condition`.
    fn table(&self, head: &[&str], per_condition: &[&str]) -> Table {
        let mut head: Vec<String> = head.iter().map(|h| h.to_string()).collect();
        for what in per_condition {
            head.extend(self.conditions.iter().map(|c| format!("{c} {what}")));
        }
        Table { head, rows: vec![] }
    }

    /// Table 1: the rough step's zone hit ratio and time, per classifier and descriptor.
    fn rough(&self) -> Files {
        let (z0, f0) = (self.z0, self.f0);
        let mut t1 = self.table(&["classifier", "descriptor"], &["hit %", "ms"]);
        for r in &self.grid.rough {
            for d in &self.descriptors {
                if let Some(x) = self.find(d, z0, *r, f0) {
                    let mut row = vec![r.to_string(), d.to_string()];
                    row.extend(x.tests.iter().map(|t| format!("{:.1}", t.rough_hit_ratio)));
                    row.extend(x.tests.iter().map(|t| format!("{:.3}", t.rough_ms)));
                    t1.rows.push(row);
                }
            }
        }
        let title =
            format!("Table 1: rough step, zone hit ratio and time per image ({z0} zones, {f0})");
        vec![
            ("table1_rough.md", t1.markdown(&title, self.grid)),
            ("table1_rough.csv", t1.csv()),
        ]
    }

    /// Table 2: the fine step's error, hit ratio and time; Table 3: its error per zone.
    fn fine(&self) -> Files {
        let (z0, r0) = (self.z0, self.r0);
        let mut t2 = self.table(&["fine", "descriptor"], &["error cm", "hit %", "ms"]);
        let mut t3 = self.table(&["fine", "descriptor", "zone"], &["error cm"]);
        for f in &self.grid.fine {
            for d in &self.descriptors {
                if let Some(x) = self.find(d, z0, r0, *f) {
                    let mut row = vec![f.to_string(), d.to_string()];
                    row.extend(x.tests.iter().map(|t| format!("{:.0}", t.mean_error_cm)));
                    row.extend(x.tests.iter().map(|t| format!("{:.1}", t.hit_ratio)));
                    row.extend(x.tests.iter().map(|t| format!("{:.3}", t.fine_ms)));
                    t2.rows.push(row);
                    let zones: std::collections::BTreeSet<&String> = x
                        .tests
                        .iter()
                        .flat_map(|t| t.zone_error_cm.keys())
                        .collect();
                    for z in zones {
                        let mut row = vec![f.to_string(), d.to_string(), z.clone()];
                        row.extend(x.tests.iter().map(|t| {
                            t.zone_error_cm
                                .get(z)
                                .map_or("-".into(), |e| format!("{e:.0}"))
                        }));
                        t3.rows.push(row);
                    }
                }
            }
        }
        let title2 = format!(
            "Table 2: fine step, mean position error and time per image ({z0} zones, {r0})"
        );
        let title3 = format!("Table 3: mean position error per zone ({z0} zones, {r0})");
        vec![
            ("table2_fine.md", t2.markdown(&title2, self.grid)),
            ("table2_fine.csv", t2.csv()),
            ("table3_zone_error.md", t3.markdown(&title3, self.grid)),
            ("table3_zone_error.csv", t3.csv()),
        ]
    }

    /// Zones by spectral clustering against their number: a table and three plots (none
    /// without spectral zones in the grid).
    fn spectral(&self) -> Files {
        let (r0, f0) = (self.r0, self.f0);
        let spectral: Vec<&RunResult> = self
            .results
            .iter()
            .filter(|x| {
                matches!(x.zones, ZoneMethod::Spectral { .. }) && x.rough == r0 && x.fine == f0
            })
            .collect();
        if spectral.is_empty() {
            return Vec::new();
        }
        let mut ts = self.table(
            &["descriptor", "zones", "silhouette"],
            &["rough hit %", "error cm"],
        );
        ts.head.push("ms per image".into());
        let mut sil = Vec::new();
        let mut hit = Vec::new();
        let mut err = Vec::new();
        for d in &self.descriptors {
            let mut rows: Vec<&&RunResult> =
                spectral.iter().filter(|x| x.descriptor == *d).collect();
            rows.sort_by_key(|x| x.zone_count);
            let s_of = |x: &RunResult| {
                x.silhouettes
                    .iter()
                    .find(|s| s.0 == x.zone_count)
                    .map_or(f64::NAN, |s| s.1)
            };
            for x in &rows {
                let mut row = vec![
                    d.to_string(),
                    x.zone_count.to_string(),
                    format!("{:.3}", s_of(x)),
                ];
                row.extend(x.tests.iter().map(|t| format!("{:.1}", t.rough_hit_ratio)));
                row.extend(x.tests.iter().map(|t| format!("{:.0}", t.mean_error_cm)));
                let ms = x.tests.iter().map(|t| t.rough_ms + t.fine_ms).sum::<f64>()
                    / x.tests.len().max(1) as f64;
                row.push(format!("{ms:.3}"));
                ts.rows.push(row);
            }
            sil.push((
                d.to_string(),
                rows.iter()
                    .map(|x| (x.zone_count as f64, s_of(x)))
                    .collect::<Vec<_>>(),
            ));
            for (i, c) in self.conditions.iter().enumerate() {
                hit.push((
                    format!("{d} {c}"),
                    rows.iter()
                        .map(|x| (x.zone_count as f64, x.tests[i].rough_hit_ratio))
                        .collect(),
                ));
                err.push((
                    format!("{d} {c}"),
                    rows.iter()
                        .map(|x| (x.zone_count as f64, x.tests[i].mean_error_cm))
                        .collect(),
                ));
            }
        }
        let title = format!("Zones by spectral clustering against their number ({r0}, {f0})");
        let chart = crate::plot::line_chart;
        vec![
            ("table_spectral.md", ts.markdown(&title, self.grid)),
            ("table_spectral.csv", ts.csv()),
            (
                "fig_silhouette.svg",
                chart(
                    "Mean silhouette against the number of zones",
                    "zones",
                    "silhouette",
                    &sil,
                ),
            ),
            (
                "fig_spectral_hit.svg",
                chart(
                    &format!("Rough hit ratio against the number of zones ({r0})"),
                    "zones",
                    "rough hit %",
                    &hit,
                ),
            ),
            (
                "fig_spectral_error.svg",
                chart(
                    &format!("Mean error against the number of zones ({r0}, {f0})"),
                    "zones",
                    "mean error (cm)",
                    &err,
                ),
            ),
        ]
    }

    /// Table 4: the visual compass against the hierarchy.
    fn compass(&self, both: &[CompassResult]) -> Files {
        let mut t4 = self.table(&["method"], &["error cm", "hit %"]);
        t4.head.push("ms per image".into());
        for c in both {
            let mut row = vec![c.method.to_string()];
            row.extend(c.tests.iter().map(|t| format!("{:.0}", t.mean_error_cm)));
            row.extend(c.tests.iter().map(|t| format!("{:.1}", t.hit_ratio)));
            let ms = c.tests.iter().map(|t| t.fine_ms).sum::<f64>() / c.tests.len().max(1) as f64;
            row.push(format!("{ms:.2}"));
            t4.rows.push(row);
        }
        let title = format!("Table 4: the visual compass against the hierarchy (first {} frames of each test log; ms: decode to pose)", self.grid.compass_frames);
        vec![
            ("table4_compass.md", t4.markdown(&title, self.grid)),
            ("table4_compass.csv", t4.csv()),
        ]
    }

    /// The summary: the best configuration per condition, and the weakest.
    fn summary(&self) -> String {
        let results = self.results;
        let mut s = format!("# omniloc eval: summary\n\n{}", header(self.grid));
        s += "| condition | best configuration | final hit % | rough hit % | mean error cm |\n|---|---|---|---|---|\n";
        let mut reading = Vec::new();
        for (i, c) in self.conditions.iter().enumerate() {
            let best = results.iter().max_by(|a, b| {
                (a.tests[i].hit_ratio, -a.tests[i].mean_error_cm)
                    .partial_cmp(&(b.tests[i].hit_ratio, -b.tests[i].mean_error_cm))
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
            if let Some(b) = best {
                let t = &b.tests[i];
                s += &format!(
                    "| {c} | {} | {:.1} | {:.1} | {:.0} |\n",
                    b.key, t.hit_ratio, t.rough_hit_ratio, t.mean_error_cm
                );
                reading.push(format!(
                    "under {c} light {} put {:.1} % of the images in their room ({:.0} cm mean error)",
                    b.key, t.hit_ratio, t.mean_error_cm
                ));
            }
        }
        let worst = results
            .iter()
            .flat_map(|r| r.tests.iter().map(move |t| (r, t)))
            .min_by(|a, b| {
                a.1.hit_ratio
                    .partial_cmp(&b.1.hit_ratio)
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
        s += &format!(
            "\n{} configurations were built and scored on {} test logs. The best configurations: {}.{} The tables beside this file give the rough step (table 1), the fine step (tables 2 and 3), the zones by spectral clustering (table_spectral, fig_*.svg) and the visual compass (table 4).\n",
            results.len(),
            self.conditions.len(),
            reading.join("; "),
            worst.map_or(String::new(), |(r, t)| format!(" The weakest was {} under {} light ({:.1} %).", r.key, t.condition, t.hit_ratio))
        );
        s
    }
}
