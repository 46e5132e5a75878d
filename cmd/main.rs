//! The `omniloc` command: argument parsing and wiring only; the work is in the library.

mod batch;
mod bench;
mod bench_common;
mod bench_localize;
mod bench_recordings;
mod bench_scale;
mod bench_speed;
mod bench_track;
mod bench_twin;
mod bench_update;
mod calibrate;
mod demo;
mod describe;
mod eval;
mod flags;
mod fleet;
mod ingest;
mod inspect;
mod localize;
mod map;
mod progress;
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
    /// Measure descriptor speed and nearest-neighbour quality; prints tables.
    Bench(Box<bench::Args>),
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`| head`) would panic; a command-line
    // tool should end quietly instead, as the shell's own tools do.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Every image's decoded frame and panorama are a few hundred KB: above glibc's threshold for
    // serving an allocation from its own mapping, so each was mapped, faulted in page by page,
    // zeroed and unmapped again per image (measured: a tenth of describing). Kept in the heap
    // instead, freed memory is reused.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: allocator settings changed before any thread starts or allocates in parallel.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Rooms(a) => rooms::run(a),
        Command::Describe(a) => describe::run(a),
        Command::Bench(a) => bench::run(*a),
        Command::Map(a) => map::run(a),
        Command::Localize(a) => localize::run(a),
        Command::Report(a) => report::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Fleet(a) => fleet::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", flags::with_flags(&flags::error_chain(&e)));
            // What a scheduler should do: 65 the input is bad (do not retry), 75 retry.
            let failure = match e.downcast_ref::<batch::BatchFailed>() {
                Some(b) => b.failure,
                None => omniloc::batch::Failure::of(e.as_ref()),
            };
            ExitCode::from(failure.exit_code())
        }
    }
}
