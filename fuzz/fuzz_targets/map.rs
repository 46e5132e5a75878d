#![no_main]
// Loading a map (.omap: safetensors with one JSON document and a SHA-256 checksum).
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("map", "omap", data);
    let _ = omniloc_method::map::Map::load(&path);
});
