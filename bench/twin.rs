//! `omniloc bench --twin-difficulty`: the twin on the method's own protocol (its section 5),
//! every published figure for real COLD Freiburg beside the twin's.
//!
//! The protocol, as the method's paper ran it on real COLD Freiburg part A, path 2:
//! - training: one cloudy run, thinned to one image per 0.3 m (`map build --thin 0.3`);
//! - the cloudy test: the other images of that same run (`localize --skip-map-images`);
//! - the night and sunny tests: runs of the same route on other days (`simulate` with other
//!   seeds: another day's light, furniture, people and the robot's own way along the route).
//!
//! Everything here is what the plain commands give: `simulate --trajectory seq2 --seed 1/2/3`,
//! `ingest`, `describe`, `map build`, and localization of the descriptors.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use omniloc::descriptor::{
    describe_records, Describer, DescriptorConfig, DescriptorKind, GistParams,
};
use omniloc::fine::FineKind;
use omniloc::image::PanoramaSize;
use omniloc::localize::{locate, query_of_jpeg, Method};
use omniloc::log::DescriptorRecord;
use omniloc::metrics::{map_quality, method_quality, MapQuality};
use omniloc::rough::RoughKind;
use omniloc::sim::{Condition, Lab, ProfileName, SimParams};
use omniloc::zones::ZoneMethod;
use omniloc::{build_map, Log, Map, MapParams};
use rayon::prelude::*;

const CONDITIONS: [Condition; 3] = [Condition::Cloudy, Condition::Night, Condition::Sunny];

/// The method's Table 1 on real COLD Freiburg (gist m1 = 8, m2 = 2, k2 = 16; train cloudy, test
/// cloudy / night / sunny): room hit %, per classifier.
const TABLE_1: [(RoughKind, [f64; 3]); 6] = [
    (RoughKind::NEAREST, [80.89, 70.58, 70.10]),
    (RoughKind::NB, [86.74, 75.66, 70.10]),
    (RoughKind::SVM, [98.61, 84.63, 85.03]),
    (RoughKind::RF, [79.15, 76.43, 45.06]),
    (RoughKind::LDA, [90.79, 65.61, 46.53]),
    (RoughKind::MLP, [98.57, 83.55, 82.61]),
];
/// The method's Table 4: the whole method (SVM + gist, retrieval) and the visual compass (e-NSAD
/// retrieval), mean error in cm.
const METHOD_ERROR_CM: [f64; 3] = [5.09, 52.74, 77.32];
const COMPASS_ERROR_CM: [f64; 3] = [6.82, 101.21, 74.02];
/// The same group's later work (Cabrera et al., Artificial Intelligence Review 57:198, 2024; the
/// README of github.com/juanjo-cabrera/IndoorLocalizationSNN): global nearest neighbour over a
/// cloudy map of path 2, mean error in cm.
const GLOBAL_NN_HOG_CM: [f64; 3] = [16.3, 45.1, 82.0];
const GLOBAL_NN_GIST_CM: [f64; 3] = [5.2, 106.5, 88.4];

/// How close the twin must come: room hits in points, mean errors as a factor either way.
const HIT_POINTS: f64 = 4.0;
const METHOD_FACTOR: f64 = 1.5;
const GLOBAL_NN_FACTOR: f64 = 2.0;

/// The seed of the training run (cloudy); the other days' are `--day-seeds` (2 and 3).
pub const TRAINING_SEED: u64 = 1;

pub struct TwinArgs<'a> {
    pub cold: &'a Path,
    pub sets: &'a Path,
    pub thin: f64,
    pub profile: ProfileName,
    /// The route: a COLD Freiburg sequence folder name (seq2_cloudy1 is the paper's path 2).
    pub route: &'a str,
    /// Only the rows the calibration is held to (nearest representative and SVM, the method,
    /// the compass, global NN), not every classifier and descriptor.
    pub quick: bool,
    /// Every N-th test image for the visual compass (it is slow by nature); 0 skips it.
    pub compass_stride: usize,
    /// The trained CNN, when it is installed: its rows beside HOG and gist.
    pub cnn: Option<DescriptorConfig>,
    /// Render only this many frames of the other days' runs, spread over the route (a quicker,
    /// noisier figure); the training run is always whole, as the map and the cloudy test need.
    pub test_frames: Option<usize>,
    /// The seeds of the night and sunny runs, a pair per other days tested (the training run's
    /// is [`TRAINING_SEED`]).
    pub day_seeds: Vec<[u64; 2]>,
}

fn places(cold: &Path, sequence: &str) -> Result<PathBuf> {
    let lab = if sequence.starts_with("seq4") {
        "saarbruecken"
    } else {
        "freiburg"
    };
    let p = cold
        .join(lab)
        .join(sequence)
        .join("localization/places.lst");
    if !p.is_file() {
        bail!(
            "{}: no such file (the real COLD trajectories; give --cold DIR)",
            p.display()
        );
    }
    Ok(p)
}

fn gist() -> DescriptorConfig {
    DescriptorConfig::new(
        PanoramaSize::default(),
        DescriptorKind::Gist(GistParams {
            orientations: 8,
            scales: 2,
            blocks: 16,
            ..GistParams::default()
        }),
    )
}

fn hog() -> DescriptorConfig {
    MapParams::default().descriptor
}

fn map_params(descriptor: &DescriptorConfig, rough: RoughKind, thin: f64) -> MapParams {
    MapParams {
        descriptor: descriptor.clone(),
        zones: ZoneMethod::Rooms,
        rough,
        fine: FineKind::Retrieval,
        augment: None,
        augment_classifier: false,
        thin_metres: thin,
        seed: 1,
        keep_panoramas: false,
    }
}

/// The training side, the same for every pair of other days, so done once: per descriptor,
/// the training run's cloudy test and each classifier's map with its cloudy figures, and the
/// visual compass's cloudy figure.
struct Trained {
    descriptors: Vec<TrainedDescriptor>,
    /// The visual compass under cloud: mean error cm, and how many images it was measured on.
    compass_cloudy: Option<(f64, usize)>,
}

struct TrainedDescriptor {
    name: String,
    /// The cloudy test: the training run's images not in the map.
    cloudy: Vec<DescriptorRecord>,
    maps: Vec<TrainedMap>,
}

/// One classifier's map of the training run, scored on the cloudy test.
struct TrainedMap {
    rough: RoughKind,
    map: Map,
    cloudy: MapQuality,
    /// Global NN on the cloudy test, on the nearest representative's maps of gist and HOG.
    global_nn_cloudy: Option<MapQuality>,
}

/// The descriptors the table reports: gist and HOG, and the trained CNN beside them where it is
/// installed (not in a quick run).
fn descriptors(a: &TwinArgs<'_>) -> Vec<DescriptorConfig> {
    let mut descriptors = vec![gist(), hog()];
    if let Some(cnn) = &a.cnn {
        if !a.quick {
            descriptors.push(cnn.clone());
        }
    }
    descriptors
}

/// Describes the training run with each descriptor, builds each classifier's map from it and
/// scores them on the cloudy test; the visual compass's cloudy figure on `image_map`.
fn train(a: &TwinArgs<'_>, training: &Path, image_map: &Map, started: Instant) -> Result<Trained> {
    let in_map = image_map.image_name_set();
    let kinds: Vec<RoughKind> = if a.quick {
        vec![RoughKind::NEAREST, RoughKind::SVM]
    } else {
        RoughKind::all().collect()
    };
    let mut trained = Trained {
        descriptors: Vec::new(),
        compass_cloudy: None,
    };
    for (d, config) in descriptors(a).iter().enumerate() {
        let name = config.name().to_string();
        let train_log = a.sets.join(format!("train-{name}.mcap"));
        crate::common::describe_into(training, config, &train_log)
            .with_context(|| format!("describing {} with {name}", training.display()))?;
        // The cloudy test is the training run's descriptor log just written, less the map's
        // images.
        let mut cloudy: Vec<DescriptorRecord> = Log::open(&train_log)?
            .descriptors()?
            .collect::<Result<_, _>>()?;
        cloudy.retain(|r| !in_map.contains(r.image_name.as_str()));
        let mut maps = Vec::new();
        for &rough in &kinds {
            let map = build_map(
                std::slice::from_ref(&train_log),
                &map_params(config, rough, a.thin).check()?,
                &omniloc::progress::silent,
            )
            .with_context(|| format!("building the {name} {} map", rough.name()))?;
            let global_nn_cloudy = (rough == RoughKind::NEAREST && d < 2)
                .then(|| method_quality(&map, Method::GlobalNn, &cloudy));
            maps.push(TrainedMap {
                rough,
                cloudy: map_quality(&map, &cloudy),
                map,
                global_nn_cloudy,
            });
        }
        eprintln!(
            "described the training run with {name}, its {} maps built ({:.0} s)",
            maps.len(),
            started.elapsed().as_secs_f64()
        );
        trained
            .descriptors
            .push(TrainedDescriptor { name, cloudy, maps });
    }
    if a.compass_stride > 0 {
        trained.compass_cloudy = Some(compass_error_cm(
            image_map,
            training,
            a.compass_stride,
            &in_map,
        )?);
    }
    Ok(trained)
}

/// The mean distance from each test image to the nearest map image by true position: what a
/// perfect retrieval would err by.
fn floor_cm(map: &Map, test: &[DescriptorRecord]) -> f64 {
    let d: f64 = test
        .par_iter()
        .map(|q| {
            map.poses()
                .iter()
                .map(|p| (p.x - q.pose.x).hypot(p.y - q.pose.y))
                .fold(f64::INFINITY, f64::min)
        })
        .sum();
    100.0 * d / test.len().max(1) as f64
}

/// The visual compass on every `stride`-th test image (the training run's skipping the map's),
/// against a map of the training run's images that keeps the panoramas: mean error, cm.
fn compass_error_cm(
    map: &Map,
    log_path: &Path,
    stride: usize,
    in_map: &HashSet<&str>,
) -> Result<(f64, usize)> {
    let log = Log::open(log_path)?;
    let info = log.info()?.clone();
    let describer = Describer::new(&map.document().config.descriptor, &info, log_path)?;
    let frames: Vec<omniloc::Frame> = log
        .frames()?
        .filter(|f| {
            f.as_ref()
                .map_or(true, |f| !in_map.contains(f.image_name.as_str()))
        })
        .step_by(stride.max(1))
        .collect::<Result<_, _>>()?;
    let errors: Vec<f64> = frames
        .par_iter()
        .map(|f| -> Result<f64> {
            let (query, _, _) = query_of_jpeg(&describer, &f.jpeg)?;
            let l = locate(map, Method::VisualCompass, &query)?;
            Ok(100.0 * (l.x - f.pose.x).hypot(l.y - f.pose.y))
        })
        .collect::<Result<_>>()?;
    Ok((
        errors.iter().sum::<f64>() / errors.len().max(1) as f64,
        errors.len(),
    ))
}

fn render(
    dir: &Path,
    name: &str,
    route: &Path,
    condition: Condition,
    profile: ProfileName,
    seed: u64,
    frames: Option<usize>,
) -> Result<PathBuf> {
    let params = SimParams {
        lab: Lab::Trajectories(vec![route.to_path_buf()]),
        condition,
        profile,
        seed,
        frames,
        force: true,
        ..SimParams::default()
    };
    crate::common::render_and_ingest(dir, name, params)
}

/// A row: the twin's three figures beside COLD's, and whether each is within its bound.
#[derive(Clone)]
struct Row {
    name: String,
    twin: [f64; 3],
    cold: Option<[f64; 3]>,
    bound: Bound,
}

#[derive(Clone, Copy)]
enum Bound {
    /// Room hit %, within this many points.
    Points(f64),
    /// Mean error, within this factor either way.
    Factor(f64),
    /// Reported beside, no bound.
    None,
}

impl Row {
    fn misses(&self) -> Vec<String> {
        let Some(cold) = self.cold else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for k in 0..3 {
            let (t, c) = (self.twin[k], cold[k]);
            let off = match self.bound {
                Bound::Points(p) => (t - c).abs() > p,
                Bound::Factor(f) => t > c * f || t < c / f,
                Bound::None => false,
            };
            if off {
                out.push(format!(
                    "{} {}: {t:.1} against {c:.1}",
                    self.name,
                    CONDITIONS[k].name()
                ));
            }
        }
        out
    }

    fn print(&self, unit: &str) {
        self.print_ranged(unit, None);
    }

    /// The row, with each figure's range across several pairs of days where given.
    fn print_ranged(&self, unit: &str, range: Option<&[[f64; 2]; 3]>) {
        let cell = |k: usize| {
            let twin = match range {
                Some(r) => format!("{:.1} ({:.1}-{:.1})", self.twin[k], r[k][0], r[k][1]),
                None => format!("{:.1}", self.twin[k]),
            };
            match self.cold {
                Some(c) => format!("{twin} / {:.1}", c[k]),
                None => format!("{twin} / -"),
            }
        };
        let bound = match self.bound {
            Bound::Points(p) => format!("±{p} points"),
            Bound::Factor(f) => format!("{f}x"),
            Bound::None => "-".into(),
        };
        println!(
            "| {} ({unit}) | {} | {} | {} | {bound} |",
            self.name,
            cell(0),
            cell(1),
            cell(2)
        );
    }
}

pub fn run(a: &TwinArgs<'_>) -> Result<()> {
    let started = Instant::now();
    let route = places(a.cold, a.route)?;
    let days: Vec<String> = a
        .day_seeds
        .iter()
        .map(|[night, sunny]| format!("--seed {night} and --seed {sunny}"))
        .collect();
    println!(
        "the twin on the method's protocol (its section 5): the world grown around {} ({}), 640x480, --profile {};\n\
         train: simulate --trajectory {0} --condition cloudy --seed {TRAINING_SEED}, map thinned to one image per {} m;\n\
         cloudy test: the rest of that run; night and sunny: {} (other days on the same route)",
        a.route,
        route.display(),
        a.profile.name(),
        a.thin,
        days.join("; ")
    );
    let name = format!("{}-{}", a.route, Condition::Cloudy.name());
    let training = render(
        a.sets,
        &name,
        &route,
        Condition::Cloudy,
        a.profile,
        TRAINING_SEED,
        None,
    )?;
    eprintln!("rendered {name} ({:.0} s)", started.elapsed().as_secs_f64());

    // The thinning is the descriptor's and classifier's alike: one map's names serve all, and
    // the same map (with its panoramas) is the visual compass's.
    let mut params = map_params(&gist(), RoughKind::NEAREST, a.thin);
    params.keep_panoramas = a.compass_stride > 0;
    let image_map = build_map(
        std::slice::from_ref(&training),
        &params.check()?,
        &omniloc::progress::silent,
    )
    .context("building the map of the training run")?;
    let trained = train(a, &training, &image_map, started)?;
    let mut tables = Vec::new();
    for &pair in &a.day_seeds {
        if a.day_seeds.len() > 1 {
            println!(
                "\nother days: --seed {} (night), --seed {} (sunny)",
                pair[0], pair[1]
            );
        }
        let rows = other_days(a, &route, &trained, &image_map, pair, started)?;
        rows.print(started);
        tables.push(rows);
    }
    if tables.len() > 1 {
        print_mean(&tables, started);
    }
    Ok(())
}

/// One pair of other days against the training run's maps: their runs rendered, described and
/// localized, every row of the table.
fn other_days(
    a: &TwinArgs<'_>,
    route: &Path,
    trained: &Trained,
    image_map: &Map,
    [night, sunny]: [u64; 2],
    started: Instant,
) -> Result<Rows> {
    let mut logs = Vec::new();
    for (condition, seed) in [(Condition::Night, night), (Condition::Sunny, sunny)] {
        let name = format!("{}-{}", a.route, condition.name());
        logs.push(render(
            a.sets,
            &name,
            route,
            condition,
            a.profile,
            seed,
            a.test_frames,
        )?);
        eprintln!("rendered {name} ({:.0} s)", started.elapsed().as_secs_f64());
    }
    let mut tests = Vec::new();
    for config in descriptors(a) {
        let mut described = Vec::new();
        for log in &logs {
            described.push(
                describe_records(log, &config).with_context(|| {
                    format!("describing {} with {}", log.display(), config.name())
                })?,
            );
        }
        eprintln!(
            "described with {} ({:.0} s)",
            config.name(),
            started.elapsed().as_secs_f64()
        );
        tests.push(described);
    }
    let mut rows = classifier_rows(trained, &tests, started);
    if let Some(cloudy) = trained.compass_cloudy {
        rows.errors
            .push(compass_row(a, image_map, cloudy, &logs, started)?);
    }
    let gist = &trained.descriptors[0];
    println!(
        "\nmap: {} images; tests: {} / {} / {} images\n",
        image_map.poses().len(),
        gist.cloudy.len(),
        tests[0][0].len(),
        tests[0][1].len()
    );
    Ok(rows)
}

/// Several pairs of other days: each row's mean over the pairs with its range, held to the
/// bounds (a pair of days is one draw of what changes between days; their mean is the twin's).
fn print_mean(tables: &[Rows], started: Instant) {
    println!(
        "\nthe mean over the {} pairs of other days (the range across them in brackets):\n",
        tables.len()
    );
    print_header();
    let means = mean_rows(tables);
    for (unit, row, range) in &means {
        row.print_ranged(unit, Some(range));
    }
    print_misses(
        means.iter().flat_map(|(_, row, _)| row.misses()).collect(),
        started,
    );
}

/// Every row's mean over the tables (room hits, then errors, in the first table's order), with
/// its unit and each figure's lowest and highest value across the tables.
fn mean_rows(tables: &[Rows]) -> Vec<(&'static str, Row, [[f64; 2]; 3])> {
    let mut means = Vec::new();
    let Some(first) = tables.first() else {
        return means;
    };
    for (unit, of) in [
        ("room hit %", (|t: &Rows| &t.hits) as fn(&Rows) -> &Vec<Row>),
        ("mean error, cm", |t: &Rows| &t.errors),
    ] {
        for (i, row) in of(first).iter().enumerate() {
            let all: Vec<[f64; 3]> = tables.iter().map(|t| of(t)[i].twin).collect();
            let mean = Row {
                twin: [0, 1, 2].map(|k| all.iter().map(|v| v[k]).sum::<f64>() / all.len() as f64),
                ..row.clone()
            };
            let range = [0, 1, 2].map(|k| {
                let lowest = all.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min);
                let highest = all.iter().map(|v| v[k]).fold(f64::NEG_INFINITY, f64::max);
                [lowest, highest]
            });
            means.push((unit, mean, range));
        }
    }
    means
}

/// The table's rows: room hits, and the mean errors.
struct Rows {
    hits: Vec<Row>,
    errors: Vec<Row>,
    by_room: ByRoom,
}

/// Qualities under each light (cloudy, night, sunny), gist, whose figures by true room the
/// table prints.
#[derive(Default)]
struct ByRoom {
    /// The whole method's (SVM): its room hit, its mean error and where its misses land.
    svm: Vec<MapQuality>,
    /// The nearest representative's and global NN's, whose room hits stand beside the SVM's:
    /// where the SVM misses a room they may not.
    nearest: Vec<MapQuality>,
    global_nn: Vec<MapQuality>,
}

/// Each classifier's room hits with each descriptor; the whole method's, the floor's and global
/// NN's mean errors. `others[d]` are the night and sunny tests described with the `d`-th
/// descriptor.
fn classifier_rows(
    trained: &Trained,
    others: &[Vec<Vec<DescriptorRecord>>],
    started: Instant,
) -> Rows {
    let mut rows = Rows {
        hits: Vec::new(),
        errors: Vec::new(),
        by_room: ByRoom::default(),
    };
    for (d, (set, other)) in trained.descriptors.iter().zip(others).enumerate() {
        let tests: [&[DescriptorRecord]; 3] = [&set.cloudy, &other[0], &other[1]];
        for m in &set.maps {
            let q = [
                m.cloudy.clone(),
                map_quality(&m.map, tests[1]),
                map_quality(&m.map, tests[2]),
            ];
            let hits = [0, 1, 2].map(|k| 100.0 * q[k].rough_hit_ratio);
            let published = TABLE_1.iter().find(|(r, _)| *r == m.rough).map(|(_, v)| *v);
            let held = m.rough == RoughKind::NEAREST || m.rough == RoughKind::SVM;
            rows.hits.push(Row {
                name: format!("{} {}", set.name, m.rough.name()),
                twin: hits,
                cold: published.filter(|_| d == 0),
                bound: if d == 0 && held {
                    Bound::Points(HIT_POINTS)
                } else {
                    Bound::None
                },
            });
            if d == 0 && m.rough == RoughKind::NEAREST {
                rows.by_room.nearest = q.to_vec();
            }
            if d == 0 && m.rough == RoughKind::SVM {
                rows.push_method(&m.map, tests, q);
            }
            if let Some(cloudy) = &m.global_nn_cloudy {
                let nn = [
                    cloudy.clone(),
                    method_quality(&m.map, Method::GlobalNn, tests[1]),
                    method_quality(&m.map, Method::GlobalNn, tests[2]),
                ];
                rows.errors.push(Row {
                    name: format!("global nearest neighbour, {}", set.name),
                    twin: [0, 1, 2].map(|k| nn[k].mean_error_cm),
                    cold: Some(if d == 0 {
                        GLOBAL_NN_GIST_CM
                    } else {
                        GLOBAL_NN_HOG_CM
                    }),
                    bound: Bound::Factor(GLOBAL_NN_FACTOR),
                });
                if d == 0 {
                    rows.by_room.global_nn = nn.to_vec();
                }
            }
            eprintln!(
                "{} {}: {:.1} / {:.1} / {:.1} ({:.0} s)",
                set.name,
                m.rough.name(),
                hits[0],
                hits[1],
                hits[2],
                started.elapsed().as_secs_f64()
            );
        }
    }
    rows
}

impl Rows {
    /// The whole method's rows (gist, SVM): its mean error beside the paper's, its median, the
    /// error split by room found or missed, the floor; and by room, where its misses go.
    fn push_method(&mut self, map: &Map, tests: [&[DescriptorRecord]; 3], q: [MapQuality; 3]) {
        self.errors.push(Row {
            name: "the whole method (gist, SVM, retrieval)".into(),
            twin: [0, 1, 2].map(|k| q[k].mean_error_cm),
            cold: Some(METHOD_ERROR_CM),
            bound: Bound::Factor(METHOD_FACTOR),
        });
        self.errors.push(Row {
            name: "  its median".into(),
            twin: [0, 1, 2].map(|k| q[k].median_error_cm),
            cold: None,
            bound: Bound::None,
        });
        self.errors.push(Row {
            name: "  of it, where the SVM finds the room".into(),
            twin: [0, 1, 2].map(|k| q[k].zone_right_error_cm),
            cold: None,
            bound: Bound::None,
        });
        self.errors.push(Row {
            name: "  of it, where the SVM misses the room".into(),
            twin: [0, 1, 2].map(|k| q[k].zone_wrong_error_cm),
            cold: None,
            bound: Bound::None,
        });
        self.errors.push(Row {
            name: "  where it misses, the nearest map image of the room it took".into(),
            twin: [0, 1, 2].map(|k| q[k].zone_wrong_floor_cm),
            cold: None,
            bound: Bound::None,
        });
        let floor = tests.map(|t| floor_cm(map, t));
        self.errors.push(Row {
            name: "the floor: the nearest map image by true position".into(),
            twin: floor,
            cold: None,
            bound: Bound::None,
        });
        self.by_room.svm = q.to_vec();
    }
}

/// The visual compass's mean error, on every `compass_stride`-th test image: its cloudy figure
/// (measured once, with the training), then the night and sunny runs'.
fn compass_row(
    a: &TwinArgs<'_>,
    image_map: &Map,
    (cloudy, mut counted): (f64, usize),
    logs: &[PathBuf],
    started: Instant,
) -> Result<Row> {
    let mut twin = [cloudy, 0.0, 0.0];
    for (k, log) in logs.iter().enumerate() {
        let (e, n) = compass_error_cm(image_map, log, a.compass_stride, &HashSet::new())?;
        twin[k + 1] = e;
        counted += n;
    }
    eprintln!(
        "visual compass on {counted} images ({:.0} s)",
        started.elapsed().as_secs_f64()
    );
    Ok(Row {
        name: format!(
            "the visual compass (every {}th test image)",
            a.compass_stride
        ),
        twin,
        cold: Some(COMPASS_ERROR_CM),
        bound: Bound::Factor(METHOD_FACTOR),
    })
}

impl Rows {
    /// The table, room hit by true room, and the bounds missed.
    fn print(&self, started: Instant) {
        print_header();
        for r in &self.hits {
            r.print("room hit %");
        }
        for r in &self.errors {
            r.print("mean error, cm");
        }
        println!(
            "\nby true room, gist (cloudy / night / sunny): the SVM's room hit %, the whole method's mean error cm, the nearest representative's and global NN's room hit %, where the SVM's misses go:"
        );
        if let Some(first) = self.by_room.svm.first() {
            for room in first.zone_hit_ratio.keys() {
                let figures = |qualities: &[MapQuality],
                               of: fn(&MapQuality) -> &std::collections::BTreeMap<String, f64>,
                               scale: f64| {
                    qualities
                        .iter()
                        .map(|q| {
                            of(q)
                                .get(room)
                                .map_or("-".into(), |v| format!("{:.1}", scale * v))
                        })
                        .collect::<Vec<String>>()
                        .join(" / ")
                };
                // The three zones taken most often instead, under each light.
                let taken = |q: &MapQuality| {
                    let mut wrong: Vec<(&String, f64)> = q
                        .zone_taken_for
                        .get(room)
                        .into_iter()
                        .flatten()
                        .map(|(z, &share)| (z, share))
                        .collect();
                    wrong.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(b.0)));
                    wrong
                        .iter()
                        .take(3)
                        .map(|(z, share)| format!("{z} {:.0}%", 100.0 * share))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let hits =
                    |qualities: &[MapQuality]| figures(qualities, |q| &q.zone_hit_ratio, 100.0);
                println!(
                    "  {room:8} {:24} {:24} {:24} {:24} taken for: {}",
                    hits(&self.by_room.svm),
                    figures(&self.by_room.svm, |q| &q.zone_error_cm, 1.0),
                    hits(&self.by_room.nearest),
                    hits(&self.by_room.global_nn),
                    self.by_room
                        .svm
                        .iter()
                        .map(taken)
                        .collect::<Vec<_>>()
                        .join(" | ")
                );
            }
        }
        print_misses(
            self.hits
                .iter()
                .chain(&self.errors)
                .flat_map(Row::misses)
                .collect(),
            started,
        );
    }
}

/// The head of a table of the twin beside real COLD.
fn print_header() {
    println!("| twin / real COLD | cloudy | night | sunny | bound |");
    println!("|---|---|---|---|---|");
}

/// Which figures are outside their bounds, or that none is.
fn print_misses(misses: Vec<String>, started: Instant) {
    if misses.is_empty() {
        println!(
            "\nthe twin is within every bound ({HIT_POINTS} points, {METHOD_FACTOR}x, {GLOBAL_NN_FACTOR}x) under every light ({:.0} s)",
            started.elapsed().as_secs_f64()
        );
    } else {
        println!(
            "\nthe twin is outside {} of its bounds ({:.0} s):\n  {}",
            misses.len(),
            started.elapsed().as_secs_f64(),
            misses.join("\n  ")
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(nearest: [f64; 3], method: [f64; 3]) -> Rows {
        Rows {
            hits: vec![Row {
                name: "gist nearest".into(),
                twin: nearest,
                cold: Some(TABLE_1[0].1),
                bound: Bound::Points(HIT_POINTS),
            }],
            errors: vec![Row {
                name: "the whole method".into(),
                twin: method,
                cold: Some(METHOD_ERROR_CM),
                bound: Bound::Factor(METHOD_FACTOR),
            }],
            by_room: ByRoom::default(),
        }
    }

    #[test]
    fn several_pairs_of_days_are_held_to_the_bounds_by_their_mean() {
        // The sunny nearest representative: one pair inside the bound, one outside, the mean
        // inside; the night method: both pairs inside, the mean too; the cloudy method outside.
        let published = TABLE_1[0].1;
        let tables = [
            table(
                [published[0], published[1], published[2] + 1.0],
                [20.0, 60.0, 80.0],
            ),
            table(
                [published[0], published[1], published[2] + 6.0],
                [20.0, 40.0, 80.0],
            ),
        ];
        let means = mean_rows(&tables);
        assert_eq!(means.len(), 2);
        let (unit, nearest, range) = &means[0];
        assert_eq!(*unit, "room hit %");
        assert!((nearest.twin[2] - (published[2] + 3.5)).abs() < 1e-9);
        assert_eq!(range[2], [published[2] + 1.0, published[2] + 6.0]);
        assert!(tables[1].hits[0].misses().len() == 1);
        assert!(nearest.misses().is_empty(), "{:?}", nearest.misses());
        let (unit, method, range) = &means[1];
        assert_eq!(*unit, "mean error, cm");
        assert_eq!(method.twin, [20.0, 50.0, 80.0]);
        assert_eq!(range[1], [40.0, 60.0]);
        let misses = method.misses();
        assert_eq!(misses.len(), 1, "{misses:?}");
        assert!(misses[0].contains("cloudy"), "{misses:?}");
        assert!(mean_rows(&[]).is_empty());
    }
}
