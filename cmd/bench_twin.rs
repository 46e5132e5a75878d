//! `omniloc bench --twin-difficulty`: how hard the twin's images are, measured with the method's
//! parameter-free baseline on the world grown around the real Freiburg trajectories, beside the
//! method's own figure on real COLD Freiburg. The baseline has nothing to tune, so the comparison
//! says whether the renderer's conditions are as hard as the real recordings.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use omniloc::descriptor::{describe_records, DescriptorConfig, DescriptorKind, GistParams};
use omniloc::eval::map_quality;
use omniloc::fine::FineKind;
use omniloc::image::PanoramaSize;
use omniloc::localize::{locate, Method, Query};
use omniloc::log::DescriptorRecord;
use omniloc::rough::RoughKind;
use omniloc::sim::{Condition, Lab, ProfileName, SimParams};
use omniloc::zones::ZoneMethod;
use omniloc::{build_map, Map, MapParams};
use rayon::prelude::*;

/// The method's Table 1 on real COLD Freiburg, "Nearest Neigh" (nearest representative, gist
/// m1 = 8, m2 = 2, k2 = 16): train cloudy, test cloudy / night / sunny, room hit %.
const METHOD_NEAREST_REPRESENTATIVE: [f64; 3] = [80.9, 70.6, 70.1];
/// How close the twin should come (points), per condition.
const TOLERANCE: f64 = 4.0;

fn places(cold: &Path, sequence: &str) -> Result<PathBuf> {
    let p = cold
        .join("freiburg")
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

fn render(
    dir: &Path,
    name: &str,
    trajectories: Vec<PathBuf>,
    condition: Condition,
    profile: ProfileName,
    seed: u64,
) -> Result<PathBuf> {
    let params = SimParams {
        lab: Lab::Trajectories(trajectories),
        condition,
        profile,
        seed,
        force: true,
        ..SimParams::default()
    };
    crate::bench_common::render_and_ingest(dir, name, params)
}

/// Room hit of global nearest neighbour over the map's images (the map's own `GlobalNn`).
fn global_nearest_neighbour(map: &Map, test: &[DescriptorRecord]) -> f64 {
    let hits = test
        .par_iter()
        .filter(|q| {
            let query = Query {
                raw: q.values.clone(),
                edges: None,
                signature: None,
            };
            locate(map, Method::GlobalNn, &query)
                .is_ok_and(|l| map.document.image_rooms[l.map_image] == q.room)
        })
        .count();
    100.0 * hits as f64 / test.len().max(1) as f64
}

pub fn run(cold: &Path, sets: &Path, thin: f64, profile: ProfileName) -> Result<()> {
    let (seq1, seq2) = (places(cold, "seq1_cloudy1")?, places(cold, "seq2_cloudy1")?);
    println!(
        "twin difficulty: the world grown around Freiburg seq1 + seq2 (../shared/cold), 640x480;\n\
         train: --trajectory seq2 --trajectory seq1 --seed 1, cloudy, one image per {thin} m;\n\
         test: --trajectory seq1 --trajectory seq2 --seed 2 under each light; gist m1=8 m2=2 k2=16"
    );
    let train_log = render(
        sets,
        "train-cloudy",
        vec![seq2.clone(), seq1.clone()],
        Condition::Cloudy,
        profile,
        1,
    )?;
    let config = DescriptorConfig::new(
        PanoramaSize::default(),
        DescriptorKind::Gist(GistParams {
            orientations: 8,
            scales: 2,
            blocks: 16,
            ..GistParams::default()
        }),
    );
    // The nearest representative is the map's rough step `nearest` on room zones: one mean
    // descriptor per room, the closest wins; its rough hit is the room hit.
    let params = MapParams {
        descriptor: config.clone(),
        zones: ZoneMethod::Rooms,
        rough: RoughKind::Nearest,
        fine: FineKind::Retrieval,
        augment: None,
        augment_classifier: false,
        thin_metres: thin,
        seed: 1,
        keep_panoramas: false,
    }
    .check()?;
    let map = build_map(&[train_log], &params, &omniloc::progress::silent)
        .context("building the map of the training tour")?;
    let mut representative = Vec::new();
    let mut global = Vec::new();
    let mut by_room = Vec::new();
    for condition in [Condition::Cloudy, Condition::Night, Condition::Sunny] {
        let name = format!("test-{}", condition.name());
        let log = render(
            sets,
            &name,
            vec![seq1.clone(), seq2.clone()],
            condition,
            profile,
            2,
        )?;
        let test = describe_records(&log, &config).with_context(|| format!("describing {name}"))?;
        let quality = map_quality(&map, &test);
        representative.push(100.0 * quality.rough_hit_ratio);
        by_room.push(quality.zone_hit_ratio);
        global.push(global_nearest_neighbour(&map, &test));
    }
    println!(
        "\n| room hit %, train cloudy ({} images) | cloudy | night | sunny |",
        map.poses.len()
    );
    println!("|---|---|---|---|");
    let row = |name: &str, v: &[f64]| {
        println!("| {name} | {:.1} | {:.1} | {:.1} |", v[0], v[1], v[2]);
    };
    row(
        "the method on real COLD Freiburg, nearest representative (its Table 1)",
        &METHOD_NEAREST_REPRESENTATIVE,
    );
    let twin = format!("the twin (--profile {})", profile.name());
    row(&format!("{twin}, nearest representative"), &representative);
    row(&format!("{twin}, global nearest neighbour"), &global);
    println!("\nnearest representative by true room (cloudy / night / sunny):");
    for room in by_room[0].keys() {
        let v: Vec<String> = by_room
            .iter()
            .map(|m| {
                m.get(room)
                    .map_or("-".into(), |h| format!("{:.1}", 100.0 * h))
            })
            .collect();
        println!("  {room:8} {}", v.join(" / "));
    }
    let off: Vec<String> = representative
        .iter()
        .zip(METHOD_NEAREST_REPRESENTATIVE)
        .zip(["cloudy", "night", "sunny"])
        .filter(|((t, m), _)| (*t - m).abs() > TOLERANCE)
        .map(|((t, m), c)| format!("{c} {:+.1}", t - m))
        .collect();
    if off.is_empty() {
        println!("\nthe twin is within {TOLERANCE} points of real COLD under every light");
    } else {
        println!(
            "\nthe twin is off real COLD by more than {TOLERANCE} points: {} (positive: easier than COLD)",
            off.join(", ")
        );
    }
    Ok(())
}
