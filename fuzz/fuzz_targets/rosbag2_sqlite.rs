#![no_main]
// A rosbag2 folder's SQLite storage (.db3), named by a good metadata.yaml.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

const METADATA: &str = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  relative_file_paths:\n    - fuzz.db3\n  compression_mode: \"\"\n";

fuzz_target!(|data: &[u8]| {
    let dir = common::as_folder("rosbag2-sqlite");
    std::fs::write(dir.join("metadata.yaml"), METADATA).expect("write the metadata");
    std::fs::write(dir.join("fuzz.db3"), data).expect("write the input");
    common::read_recording(&dir);
});
