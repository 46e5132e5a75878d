#![no_main]
// odom_scans/odom.tdf: CURE TDF rows of wheel odometry.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("odom", "tdf", data);
    let _ = omniloc_core::cold::read_odometry(&path);
});
