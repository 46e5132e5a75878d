#![no_main]
// A pose table of an image folder (`ingest DIR --poses`): CSV with a header, or TUM.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("poses", "csv", data);
    let _ = omniloc_core::posed::read_pose_table(&path);
});
