use std::path::PathBuf;

use anyhow::Result;
use omniloc::recording::ingest::{choose_topics, RecordingParams, Selection};
use omniloc::recording::{Container, Recording, RecordingError};

#[derive(clap::Args)]
pub struct Args {
    /// A rosbag2 folder (metadata.yaml; MCAP or SQLite storage), one .mcap file, a ROS 1 .bag, or
    /// a COLD sequence folder.
    recording: PathBuf,
    /// Print one JSON object (topics, and the choice ingest would make) instead of a table.
    #[arg(long)]
    json: bool,
    /// The camera topic ingest would be given (checks it).
    #[arg(long)]
    camera_topic: Option<String>,
    /// The ground-truth pose topic ingest would be given (checks it).
    #[arg(long)]
    pose_topic: Option<String>,
    /// The odometry topic ingest would be given (checks it).
    #[arg(long)]
    odom_topic: Option<String>,
    /// Ground truth from /tf as PARENT:CHILD (e.g. map:base_link).
    #[arg(long, value_parser = crate::ingest::frame_pair)]
    pose_tf: Option<(String, String)>,
}

pub fn run(a: Args) -> Result<()> {
    let rec = Recording::open(&a.recording)?;
    if rec.container == Container::Cold {
        return cold_folder(&a, &rec);
    }
    let params = RecordingParams {
        camera_topic: a.camera_topic.clone(),
        pose_topic: a.pose_topic.clone(),
        odom_topic: a.odom_topic.clone(),
        pose_tf: a.pose_tf.clone(),
        ..RecordingParams::default()
    };
    let choice = choose_topics(&rec, &params);
    if a.json {
        return print_json(&a, &rec, &choice);
    }
    print_table(&a, &rec, choice);
    Ok(())
}

/// A COLD sequence folder: its images, room labels and odometry.
fn cold_folder(a: &Args, rec: &Recording) -> Result<()> {
    let folder = omniloc::cold::SequenceFolder::open(&a.recording)?;
    let images = folder.image_files()?.len();
    let places = omniloc::cold::read_places(&folder.places)?.len();
    if a.json {
        println!(
            "{}",
            serde_json::json!({ "recording": a.recording, "container": rec.container, "images": images, "places": places, "odometry": folder.odometry.is_some() })
        );
    } else {
        println!("{}: {}", a.recording.display(), rec.container.describe());
        println!("  {images} images in {}", folder.image_dir.display());
        println!("  {places} room labels in {}", folder.places.display());
        match &folder.odometry {
            Some(o) => println!("  odometry: {}", o.display()),
            None => println!("  odometry: none"),
        }
        println!(
            "ingest takes: the images, their poses from the file names, rooms from places.lst"
        );
    }
    Ok(())
}

fn print_json(a: &Args, rec: &Recording, choice: &Result<Selection, RecordingError>) -> Result<()> {
    let topics: Vec<serde_json::Value> = rec
        .topics
        .iter()
        .map(|t| {
            serde_json::json!({
                "topic": t.name, "type": t.message_type, "encoding": t.encoding.name(),
                "count": t.count, "rate_hz": t.rate_hz(),
                "first_ns": t.first_ns, "last_ns": t.last_ns, "span_s": t.span_s(),
            })
        })
        .collect();
    let chosen = match choice {
        Ok(s) => serde_json::json!({
            "camera_topic": s.camera.name,
            "truth": s.truth,
            "odometry_topic": s.odometry.as_ref().map(|t| &t.name),
            "reasons": s.reasons.iter().map(|r| omniloc_cli::flags::with_flags(r)).collect::<Vec<_>>(),
        }),
        Err(e) => {
            serde_json::json!({ "error": omniloc_cli::flags::with_flags(&e.to_string()) })
        }
    };
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "recording": a.recording, "container": rec.container, "files": rec.files,
            "topics": topics, "ingest": chosen,
        }))?
    );
    Ok(())
}

fn print_table(a: &Args, rec: &Recording, choice: Result<Selection, RecordingError>) {
    println!(
        "{}: {}, {} file(s)",
        a.recording.display(),
        rec.container.describe(),
        rec.files.len()
    );
    let width = rec
        .topics
        .iter()
        .map(|t| t.name.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let twidth = rec
        .topics
        .iter()
        .map(|t| t.message_type.len())
        .max()
        .unwrap_or(4)
        .max(4);
    println!(
        "  {:width$}  {:twidth$}  {:8}  {:>7}  {:>8}  {:>8}",
        "topic", "type", "encoding", "count", "rate Hz", "span s"
    );
    for t in &rec.topics {
        println!(
            "  {:width$}  {:twidth$}  {:8}  {:>7}  {:>8.2}  {:>8.2}",
            t.name,
            t.message_type,
            t.encoding.name(),
            t.count,
            t.rate_hz(),
            t.span_s()
        );
    }
    match choice {
        Ok(s) => {
            println!("ingest takes:");
            for r in &s.reasons {
                println!("  {}", omniloc_cli::flags::with_flags(r));
            }
        }
        Err(e) => println!(
            "ingest cannot choose: {}",
            omniloc_cli::flags::with_flags(&e.to_string())
        ),
    }
}
