//! `bench --recordings N`: ingest of a ROS 2 bag (rosbag2, MCAP storage) beside rosbags reading
//! and deserialising every message of the same bag, in one run.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use omniloc::recording::ingest::{ingest_recording, RecordingParams};
use omniloc::recording::messages::{decode, Kind};
use omniloc::recording::Recording;
use omniloc::sim::{simulate, Condition, Lab, ProfileName, SimParams};

/// rosbags' reader over every message, deserialised, timed inside Python (its start-up not
/// counted): the work a Python pipeline does before it can use a bag.
const ROSBAGS_READ: &str = r#"
import sys, time
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
best = None
for _ in range(int(sys.argv[2])):
    t = time.perf_counter()
    n = 0
    with AnyReader([Path(sys.argv[1])], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for c, ts, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            n += 1
    s = time.perf_counter() - t
    best = s if best is None else min(best, s)
print(n, best)
"#;

pub fn run(sets: &Path, frames: usize, python: &Path, repeats: usize) -> Result<()> {
    let (params, folder, bag) = twin_bag(sets, frames, python)?;
    let calibration = folder
        .join("omni_cam")
        .join(omniloc::Calibration::FILE_NAME);
    let ingest_params = RecordingParams {
        calibration: Some(omniloc::Calibration::read(&calibration)?),
        ..RecordingParams::default()
    }
    .check()?;
    let (decoded, decode_best) = decode_every_message(&bag, repeats)?;
    let mut omniloc_best = f64::INFINITY;
    let mut images = 0;
    for k in 0..repeats {
        let log = sets.join(format!("recording-{k}.mcap"));
        let t = Instant::now();
        let report = ingest_recording(&bag, &log, &ingest_params, &omniloc::progress::Silent)?;
        omniloc_best = omniloc_best.min(t.elapsed().as_secs_f64());
        images = report.source.images;
    }
    let (messages, rosbags_s) = rosbags_read(python, &bag, repeats)?;
    let mb = std::fs::read_dir(&bag)?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len())
        .sum::<u64>() as f64
        / 1e6;
    println!(
        "ROS 2 bag (rosbag2, MCAP storage): {images} images of {}x{}, {messages} messages, {mb:.1} MB; best of {repeats}",
        params.width, params.height
    );
    println!(
        "{:<58} {:>9} {:>10} {:>8}",
        "", "seconds", "MB/s", "x rosbags"
    );
    for (what, seconds) in [
        (
            "rosbags: read and deserialise every message".to_string(),
            rosbags_s,
        ),
        (
            format!("omniloc: read and decode every message ({decoded})"),
            decode_best,
        ),
        (
            "omniloc ingest: choose, decode, interpolate, write the log".to_string(),
            omniloc_best,
        ),
    ] {
        println!(
            "{what:<58} {seconds:>9.3} {:>10.0} {:>8.1}",
            mb / seconds,
            rosbags_s / seconds
        );
    }
    Ok(())
}

/// The twin rendered (`frames` frames) and written as a rosbag2 by rosbags
/// (scripts/twin_to_bags.py): its parameters, its folder and the bag.
fn twin_bag(
    sets: &Path,
    frames: usize,
    python: &Path,
) -> Result<(omniloc::Checked<SimParams>, PathBuf, PathBuf)> {
    let folder = sets.join("recording-twin");
    let params = SimParams {
        lab: Lab::Builtin,
        condition: Condition::Cloudy,
        profile: ProfileName::Cold,
        frames: Some(frames),
        force: true,
        ..SimParams::default()
    }
    .check()?;
    eprintln!(
        "rendering {frames} frames of {}x{}",
        params.width, params.height
    );
    simulate(&params, &folder, &omniloc::progress::Silent)?;
    let bags = sets.join("recording-bags");
    // The workspace's scripts/, beside this crate's folder.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/twin_to_bags.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(&folder)
        .arg(&bags)
        .args(["--formats", "ros2-mcap"])
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    if !out.status.success() {
        bail!(
            "{} could not write the bag (it needs rosbags: pip install rosbags):\n{}",
            python.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let bag: PathBuf = bags.join("ros2-mcap");
    Ok((params, folder, bag))
}

/// The same work as rosbags: every message read and decoded (how many, and the best time).
fn decode_every_message(bag: &Path, repeats: usize) -> Result<(usize, f64)> {
    let mut decode_best = f64::INFINITY;
    let mut decoded = 0usize;
    for _ in 0..repeats {
        let t = Instant::now();
        let rec = Recording::open(bag)?;
        let names: Vec<&str> = rec.topics.iter().map(|t| t.name.as_str()).collect();
        decoded = 0;
        rec.read(&names, |m| {
            if let Some(kind) = Kind::of(&m.topic.message_type) {
                decode(kind, &m.topic.encoding, m.data).map_err(|why| {
                    omniloc::recording::RecordingError::Message {
                        path: bag.to_path_buf(),
                        topic: m.topic.name.clone(),
                        index: m.index,
                        why: why.0,
                    }
                })?;
                decoded += 1;
            }
            Ok(())
        })?;
        decode_best = decode_best.min(t.elapsed().as_secs_f64());
    }
    Ok((decoded, decode_best))
}

/// rosbags reading and deserialising every message of `bag`: how many, and its best time (s).
fn rosbags_read(python: &Path, bag: &Path, repeats: usize) -> Result<(String, f64)> {
    let out = Command::new(python)
        .args(["-c", ROSBAGS_READ])
        .arg(bag)
        .arg(repeats.to_string())
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    if !out.status.success() {
        bail!(
            "rosbags could not read the bag:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut fields = text.split_whitespace();
    let (Some(messages), Some(seconds)) = (fields.next(), fields.next()) else {
        bail!("rosbags printed {text:?}");
    };
    Ok((messages.to_string(), seconds.parse()?))
}
