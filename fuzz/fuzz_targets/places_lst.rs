#![no_main]
// localization/places.lst: `<image name> <room label>` lines.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("places", "lst", data);
    let _ = omniloc_core::cold::read_places(&path);
});
