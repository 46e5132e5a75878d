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
