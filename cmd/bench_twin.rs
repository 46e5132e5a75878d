//! `omniloc bench --twin-difficulty`: how hard the twin's images are, measured with the method's
//! parameter-free baseline on the world grown around the real Freiburg trajectories, beside the
//! method's own figure on real COLD Freiburg. The baseline has nothing to tune, so the comparison
//! says whether the renderer's conditions are as hard as the real recordings.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use omniloc::descriptor::{describe_records, DescriptorConfig, DescriptorKind, GistParams};
use omniloc::eval::nearest_neighbour_quality;
use omniloc::image::PanoramaSize;
use omniloc::log::DescriptorRecord;
use omniloc::sim::{Condition, Lab, SimParams};

/// The method's Table 1 on real COLD Freiburg, "Nearest Neigh" (nearest representative, gist
/// m1 = 8, m2 = 2, k2 = 16): train cloudy, test cloudy / night / sunny, room hit %.
const METHOD_NEAREST_REPRESENTATIVE: [f64; 3] = [80.9, 70.6, 70.1];
/// How close the twin should come (points), per condition.
const TOLERANCE: f64 = 4.0;

fn places(cold: &Path, sequence: &str) -> Result<PathBuf> {
    let p = cold.join("freiburg").join(sequence).join("localization/places.lst");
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
    seed: u64,
) -> Result<PathBuf> {
    let params = SimParams {
        lab: Lab::Trajectories(trajectories),
        condition,
        seed,
        force: true,
        ..SimParams::default()
    };
    crate::bench::render_and_ingest(dir, name, params)
}

/// One training image every `metres` along the path, as a map's training set keeps them.
fn thinned(records: Vec<DescriptorRecord>, metres: f64) -> Vec<DescriptorRecord> {
    let mut last: Option<omniloc::Pose2> = None;
    records
        .into_iter()
        .filter(|r| {
            let keep = last.is_none_or(|l| l.distance(&r.pose) >= metres);
            if keep {
                last = Some(r.pose);
            }
            keep
        })
        .collect()
}

/// Room hit of the nearest representative: one mean descriptor per room, the closest wins.
fn nearest_representative(train: &[DescriptorRecord], test: &[DescriptorRecord]) -> f64 {
    let mut rooms: Vec<(String, Vec<f64>, usize)> = Vec::new();
    for r in train {
        let at = match rooms.iter().position(|(room, ..)| *room == r.room) {
            Some(i) => i,
            None => {
                rooms.push((r.room.clone(), vec![0.0; r.values.len()], 0));
                rooms.len() - 1
            }
        };
        let (_, sum, n) = &mut rooms[at];
        sum.iter_mut().zip(&r.values).for_each(|(s, v)| *s += f64::from(*v));
        *n += 1;
    }
    let means: Vec<(String, Vec<f64>)> = rooms
        .into_iter()
        .map(|(room, sum, n)| (room, sum.into_iter().map(|s| s / n as f64).collect()))
        .collect();
    let hits = test
        .iter()
        .filter(|q| {
            let distance = |m: &[f64]| -> f64 {
                m.iter().zip(&q.values).map(|(a, b)| (a - f64::from(*b)).powi(2)).sum()
            };
            means
                .iter()
                .min_by(|a, b| distance(&a.1).total_cmp(&distance(&b.1)))
                .is_some_and(|(room, _)| *room == q.room)
        })
        .count();
    100.0 * hits as f64 / test.len().max(1) as f64
}

pub fn run(cold: &Path, sets: &Path, thin: f64) -> Result<()> {
    let (seq1, seq2) = (places(cold, "seq1_cloudy1")?, places(cold, "seq2_cloudy1")?);
    println!(
        "twin difficulty: the world grown around Freiburg seq1 + seq2 (../shared/cold), 640x480;\n\
         train: --trajectory seq2 --trajectory seq1 --seed 1, cloudy, one image per {thin} m;\n\
         test: --trajectory seq1 --trajectory seq2 --seed 2 under each light; gist m1=8 m2=2 k2=16"
    );
    let train_log = render(sets, "train-cloudy", vec![seq2.clone(), seq1.clone()], Condition::Cloudy, 1)?;
    let config = DescriptorConfig::new(
        PanoramaSize::default(),
        DescriptorKind::Gist(GistParams {
            orientations: 8,
            scales: 2,
            blocks: 16,
            ..GistParams::default()
        }),
    );
    let train = thinned(
        describe_records(&train_log, &config).context("describing the training tour")?,
        thin,
    );
    let mut representative = Vec::new();
    let mut global = Vec::new();
    for condition in [Condition::Cloudy, Condition::Night, Condition::Sunny] {
        let name = format!("test-{}", condition.name());
        let log = render(sets, &name, vec![seq1.clone(), seq2.clone()], condition, 2)?;
        let test = describe_records(&log, &config).with_context(|| format!("describing {name}"))?;
        representative.push(nearest_representative(&train, &test));
        global.push(100.0 * nearest_neighbour_quality(&train, &test).room_hit_ratio);
    }
    println!("\n| room hit %, train cloudy ({} images) | cloudy | night | sunny |", train.len());
    println!("|---|---|---|---|");
    let row = |name: &str, v: &[f64]| {
        println!("| {name} | {:.1} | {:.1} | {:.1} |", v[0], v[1], v[2]);
    };
    row(
        "the method on real COLD Freiburg, nearest representative (its Table 1)",
        &METHOD_NEAREST_REPRESENTATIVE,
    );
    row("the twin, nearest representative", &representative);
    row("the twin, global nearest neighbour", &global);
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
