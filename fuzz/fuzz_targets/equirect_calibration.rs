#![no_main]
// A calibration file of a 360-degree camera (or a mirror): read, then made into the unwarp's
// table, whose geometry must hold for whatever the file passed.
use libfuzzer_sys::fuzz_target;
use omniloc_core::image::{PanoramaSize, Unwarper};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("equirect", "json", data);
    if let Ok(calibration) = omniloc_core::cold::Calibration::read(&path) {
        // Small images only: a huge stated size costs only time, not what is tested here.
        if calibration.width <= 4096 && calibration.height <= 4096 {
            let size = PanoramaSize { rows: 16, columns: 64 };
            let _ = Unwarper::new(&calibration, size);
        }
    }
});
