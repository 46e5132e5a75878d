#![no_main]
// A rosbag2 folder's metadata.yaml, beside a good SQLite storage file and a good MCAP one that
// the metadata may name (bag_0.db3, bag_0.mcap).
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let dir = common::as_folder("rosbag2-metadata");
    std::fs::write(dir.join("metadata.yaml"), data).expect("write the input");
    common::read_recording(&dir);
});
