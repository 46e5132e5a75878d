//! The `omniloc` command: argument parsing and wiring only; the work is in the library.

mod batch;
mod calibrate;
mod demo;
mod describe;
mod eval;
mod fleet;
mod forward;
mod ingest;
mod inspect;
mod localize;
mod map;
mod report;
mod rooms;
mod simulate;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "omniloc",
    version,
    about = "Where is the robot? Appearance-based localization from one omnidirectional image.",
    long_about = None,
    after_help = "Exit status: 0 done; 65 bad input (a damaged or missing file, another camera, a wrong value: running again fails again); 75 a failure worth retrying (I/O, disk full); 2 a usage error."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// What a recording holds: each topic's type, encoding, count, rate and span, and the camera,
    /// pose and odometry topics ingest would take.
    Inspect(inspect::Args),
    /// Read a robot recording (rosbag2, MCAP, ROS 1 bag) or COLD sequence folders into one MCAP log.
    Ingest(ingest::Args),
    /// Estimate the mirror ring (centre, inner and outer radius) from a sequence's images and write
    /// the calibration file `ingest` reads.
    Calibrate(calibrate::Args),
    /// Check a floor plan (GeoJSON rooms) against trajectories and show it, or write the twin's.
    Rooms(rooms::Args),
    /// Render a COLD-layout sequence of the synthetic twin of the labs.
    Simulate(simulate::Args),
    /// Compute one global descriptor (HOG, gist or a CNN layer) per image of a log.
    Describe(describe::Args),
    /// Build a two-layer map from training logs (`map build`), or describe one (`map info`).
    Map(map::Args),
    /// Localize every image of recordings against a map; writes an estimates log and a report.
    Localize(localize::Args),
    /// Recompute the report of estimates logs from `localize`.
    Report(report::Args),
    /// The whole method on the sample logs in a minute: map, localization under three lights, a
    /// table beside the published figures, demo.rrd and demo.svg.
    Demo(demo::Args),
    /// The method's experiments as one grid (descriptors x zonings x classifiers x fine methods):
    /// Markdown and CSV tables, SVG plots, a summary; resumable.
    Eval(eval::Args),
    /// Batch localization and the experiment grid as Ray tasks (the Python package's
    /// omniloc.fleet, with this binary as the unit of work).
    Fleet(fleet::Args),
    /// Measure descriptor speed and nearest-neighbour quality, maps, localization, search against
    /// map size, the twin on the paper's protocol; prints tables (runs omniloc-bench, the
    /// benchmarks' own binary, beside this one: `omniloc bench --help` lists its flags).
    Bench(forward::Args),
}

fn main() -> ExitCode {
    omniloc_cli::main(
        || run(Cli::parse().command),
        |e| e.downcast_ref::<batch::BatchFailed>().map(|b| b.failure),
    )
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Inspect(a) => inspect::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Rooms(a) => rooms::run(a),
        Command::Describe(a) => describe::run(a),
        Command::Bench(a) => forward::bench(&a.args),
        Command::Map(a) => map::run(a),
        Command::Localize(a) => localize::run(a),
        Command::Report(a) => report::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Fleet(a) => fleet::run(a),
    }
}
