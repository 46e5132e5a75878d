use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use omniloc::fsio::write_atomic;
use omniloc::recording::plan::FloorPlan;
use omniloc::viz::Recorder;
use omniloc::Log;

#[derive(clap::Args)]
pub struct Args {
    /// A floor plan to check: a GeoJSON FeatureCollection of Polygon or MultiPolygon features,
    /// each with a "room" property, in the pose frame's metres. Overlapping rooms are refused.
    plan: Option<PathBuf>,
    /// Write the plan of a twin's lab instead (`builtin`: the built-in Freiburg-A lab, whose
    /// rooms are rectangles), to the file given with -o.
    #[arg(long, conflicts_with = "plan", requires = "output")]
    lab: Option<String>,
    /// Where --lab writes the plan.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Logs whose trajectory the plan is checked against: how many poses fall in each room, and
    /// how many in none (more than half outside is refused: another frame or unit).
    #[arg(long = "log", value_name = "LOG")]
    logs: Vec<PathBuf>,
    /// Also write a rerun recording: the rooms' outlines over the trajectory, each pose coloured
    /// by the room the plan puts it in.
    #[arg(long, value_name = "OUT.rrd")]
    rrd: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    if let Some(lab) = &a.lab {
        if lab != "builtin" {
            bail!("--lab {lab}: only the built-in lab's plan is known (its rooms are rectangles); draw others in a GIS tool or by hand");
        }
        let rooms: Vec<(&str, [f64; 4])> = omniloc::sim::world::freiburg_rooms()
            .iter()
            .map(|r| (r.label, r.rect))
            .collect();
        let out = a.output.as_ref().context("--lab needs -o")?;
        write_atomic(out, FloorPlan::rectangles_geojson(&rooms).as_bytes())?;
        println!(
            "wrote the {lab} lab's plan ({} rooms) to {}",
            rooms.len(),
            out.display()
        );
        return Ok(());
    }
    let Some(path) = &a.plan else {
        bail!("give a plan to check, or --lab builtin -o plan.geojson to write one");
    };
    let plan = FloorPlan::read(path)?;
    println!(
        "{}: {} rooms, {} polygons, no overlaps",
        path.display(),
        plan.rooms.len(),
        plan.rooms.iter().map(|r| r.polygons.len()).sum::<usize>()
    );
    let mut poses = Vec::new();
    for log in &a.logs {
        for f in Log::open(log)?.frames()? {
            let f = f?;
            if f.truth {
                poses.push(f.pose);
            }
        }
    }
    if !a.logs.is_empty() {
        let outside = plan.check_covers(&poses)?;
        let mut per_room: BTreeMap<&str, usize> = BTreeMap::new();
        for p in &poses {
            if let Some(r) = plan.room_at(p.x, p.y) {
                *per_room.entry(r).or_default() += 1;
            }
        }
        println!("{} poses: {outside} outside every room", poses.len());
        for r in &plan.rooms {
            println!(
                "  {:12} {:6} poses",
                r.room,
                per_room.get(r.room.as_str()).unwrap_or(&0)
            );
        }
    }
    if let Some(rrd) = &a.rrd {
        let rec = Recorder::create(rrd, "omniloc_rooms")?;
        let outlines: Vec<(String, Vec<[f64; 2]>)> = plan
            .rooms
            .iter()
            .flat_map(|r| {
                r.polygons
                    .iter()
                    .flat_map(move |p| p.iter().map(move |ring| (r.room.clone(), ring.clone())))
            })
            .collect();
        omniloc::viz::record_plan(&rec, &outlines)?;
        let rooms: Vec<String> = poses
            .iter()
            .map(|p| plan.room_at(p.x, p.y).unwrap_or("").to_string())
            .collect();
        if !poses.is_empty() {
            rec.log_trajectory(&poses, &rooms)?;
        }
        rec.finish()?;
        println!("wrote rerun recording {}", rrd.display());
    }
    Ok(())
}
