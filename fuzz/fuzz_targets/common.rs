// Shared by the fuzz targets: the readers under test take paths, so each input goes through a
// file in memory-backed /dev/shm, one per process and target.
use std::path::PathBuf;

pub fn as_file(target: &str, ext: &str, data: &[u8]) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let path = dir.join(format!("omniloc-fuzz-{}-{target}.{ext}", std::process::id()));
    std::fs::write(&path, data).expect("write the input");
    path
}

/// A folder of its own for this process and target, holding the good storage files a fuzzed
/// rosbag2 metadata.yaml may name.
#[allow(dead_code)]
pub fn as_folder(target: &str) -> PathBuf {
    let dir = as_file(target, "d", b"").with_extension("dir");
    if !dir.is_dir() {
        std::fs::create_dir_all(&dir).expect("make the folder");
        let seeds = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("storage");
        for name in ["bag_0.db3", "bag_0.mcap"] {
            let _ = std::fs::copy(seeds.join(name), dir.join(name));
        }
    }
    dir
}

/// Opens a recording and reads every message of every topic, as `inspect` and `ingest` do.
#[allow(dead_code)]
pub fn read_recording(path: &std::path::Path) {
    if let Ok(rec) = omniloc_core::recording::Recording::open(path) {
        let topics: Vec<String> = rec.topics.iter().map(|t| t.name.clone()).collect();
        let wanted: Vec<&str> = topics.iter().map(String::as_str).collect();
        let _ = rec.read(&wanted, |m| {
            if let Some(kind) = omniloc_core::recording::messages::Kind::of(&m.topic.message_type) {
                let _ = omniloc_core::recording::messages::decode(kind, &m.topic.encoding, m.data);
            }
            Ok(())
        });
    }
}
