#![no_main]
// A floor plan (GeoJSON polygons with a "room" property): read, checked, asked for rooms.
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file("plan", "geojson", data);
    if let Ok(plan) = omniloc_core::recording::plan::FloorPlan::read(&path) {
        let _ = plan.check_overlaps();
        let _ = plan.room_at(0.5, -1.25);
        let _ = plan.room_near(3.0, 2.0, 0.5);
    }
});
