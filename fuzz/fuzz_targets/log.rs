#![no_main]
// Opening an MCAP log and streaming everything in it: frames, odometry, descriptors, estimates;
// streamed, and chunk by chunk as under --skip-bad.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("log", "mcap", data);
    for skip_bad in [false, true] {
        read(&path, omniloc_core::log::ReadOptions { skip_bad });
    }
});

fn read(path: &std::path::Path, options: omniloc_core::log::ReadOptions) {
    let Ok(log) = omniloc_core::log::Log::open_with(path, options) else {
        return;
    };
    let _ = log.info();
    if let Ok(frames) = log.frames() {
        for f in frames {
            if f.is_err() {
                break;
            }
        }
    }
    if let Ok(odometry) = log.odometry() {
        for o in odometry {
            if o.is_err() {
                break;
            }
        }
    }
    if let Ok(descriptors) = log.descriptors() {
        for d in descriptors {
            if d.is_err() {
                break;
            }
        }
    }
    if let Ok(estimates) = log.estimates::<serde_json::Value>() {
        for e in estimates {
            if e.is_err() {
                break;
            }
        }
    }
    let _ = log.skipped_chunks();
}
