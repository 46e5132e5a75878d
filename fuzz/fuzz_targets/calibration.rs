#![no_main]
// omni_calib.json, the mirror calibration file.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("calib", "json", data);
    let _ = omniloc_core::cold::Calibration::read(&path);
});
