#![no_main]
// A ROS 1 .bag (the hand-written reader: records, connections, bz2 and lz4 chunks): opened,
// its topics listed, every message read.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("ros1", "bag", data);
    common::read_recording(&path);
});
