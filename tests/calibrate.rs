//! `omniloc calibrate` and `ingest` without a calibration: the mirror ring found in rendered
//! sequences with known rings, and the same localization as with the true one.

use std::fs;
use std::path::Path;

use crate::common::*;
use omniloc::cold::Calibration;
use omniloc::sim::{Condition, SimParams};
use omniloc::Log;

fn calibrated(dir: &Path, source: &Path) -> Calibration {
    let out = dir.join("found.json");
    ok(&run_omniloc(["calibrate", s(source), "-o", s(&out)]));
    Calibration::read(&out).unwrap()
}

#[test]
fn rings_of_several_cameras_are_found_under_every_light() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // (width, height, ring): centred by default, and off-centre rings of other sizes.
    let cameras: [(u32, u32, Option<[f64; 4]>); 3] = [
        (320, 240, None),
        (400, 300, Some([212.0, 141.0, 30.0, 125.0])),
        (640, 480, Some([318.5, 244.0, 62.0, 228.0])),
    ];
    for (k, (width, height, ring)) in cameras.into_iter().enumerate() {
        for (c, condition) in [Condition::Cloudy, Condition::Night, Condition::Sunny]
            .into_iter()
            .enumerate()
        {
            let params = SimParams {
                width,
                height,
                ring,
                ..small_sim(40, condition, 3 + c as u64, 2)
            };
            let truth = params.calibration();
            let folder = render(d, &format!("cam{k}-{c}"), &params);
            fs::remove_file(folder.join("omni_cam").join(Calibration::FILE_NAME)).unwrap();
            let found = calibrated(d, &folder);
            let what = format!("{width}x{height} {ring:?} {condition:?}: found {found:?}");
            assert_eq!((found.width, found.height), (width, height), "{what}");
            assert!(
                (found.center_x - truth.center_x).abs() <= 2.0
                    && (found.center_y - truth.center_y).abs() <= 2.0,
                "{what}"
            );
            assert!(
                (found.inner_radius - truth.inner_radius).abs() <= 3.0
                    && (found.outer_radius - truth.outer_radius).abs() <= 3.0,
                "{what}"
            );
            assert_eq!(found.first_column_angle, truth.first_column_angle);
        }
    }
}

#[test]
fn ingest_without_a_calibration_estimates_it_and_localizes_as_well() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The sample logs' recipe (sample-logs/regenerate.sh): a training tour and a night test tour.
    let sets = [
        ("train", small_sim(200, Condition::Cloudy, 1, 0)),
        ("night", small_sim(60, Condition::Night, 3, 2)),
    ];
    let mut logs = Vec::new();
    for (name, params) in &sets {
        let folder = render(d, name, params);
        let known = d.join(format!("{name}-known.mcap"));
        ok(&run_omniloc(["ingest", s(&folder), "-o", s(&known)]));
        fs::remove_file(folder.join("omni_cam").join(Calibration::FILE_NAME)).unwrap();
        let found = d.join(format!("{name}-found.mcap"));
        let out = ok(&run_omniloc(["ingest", s(&folder), "-o", s(&found)]));
        assert_eq!(out.matches("estimated from the images").count(), 1, "{out}");
        let log = Log::open(&found).unwrap();
        let info = log.info().unwrap();
        let note = info.calibration_estimated.as_deref().unwrap_or("");
        let used = if *name == "train" {
            "of 100 images"
        } else {
            "of 60 images"
        };
        assert!(note.contains(used), "{note}");
        let truth = params.calibration();
        assert!((info.calibration.center_x - truth.center_x).abs() <= 2.0);
        assert!((info.calibration.outer_radius - truth.outer_radius).abs() <= 3.0);
        assert!(Log::open(&known)
            .unwrap()
            .info()
            .unwrap()
            .calibration_estimated
            .is_none());
        logs.push((known, found));
    }
    let hit = |train: &Path, test: &Path, tag: &str| -> f64 {
        let map = d.join(format!("{tag}.omap"));
        ok(&run_omniloc(["map", "build", s(train), "-o", s(&map)]));
        let json = d.join(format!("{tag}.json"));
        let est = d.join(format!("{tag}.mcap"));
        ok(&run_omniloc([
            "localize",
            s(&map),
            s(test),
            "-o",
            s(&est),
            "--json",
            s(&json),
            "--allow-other-camera",
        ]));
        let j: serde_json::Value = serde_json::from_slice(&fs::read(&json).unwrap()).unwrap();
        j["hit_ratio"].as_f64().unwrap()
    };
    let known = hit(&logs[0].0, &logs[1].0, "known");
    let found = hit(&logs[0].1, &logs[1].1, "found");
    // Within two of the 60 images: on the calibrated twin a ring a pixel off flips an image or
    // two that sit on a room's edge, either way.
    assert!(
        (known - found).abs() <= 100.0 * 2.0 / 60.0 + 1e-9,
        "night hit {found} % with the estimated ring, {known} % with the true one"
    );
}

#[test]
fn a_log_gives_its_ring_and_images_without_one_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = sample("test-sunny.mcap");
    let truth = Log::open(&log).unwrap().info().unwrap().calibration;
    let rrd = d.join("ring.rrd");
    let out = d.join("from-log.json");
    ok(&run_omniloc([
        "calibrate",
        s(&log),
        "-o",
        s(&out),
        "--rrd",
        s(&rrd),
    ]));
    let found = Calibration::read(&out).unwrap();
    assert!((found.center_x - truth.center_x).abs() <= 2.0);
    assert!((found.inner_radius - truth.inner_radius).abs() <= 3.0);
    if let Some(rerun) = rerun_cli() {
        run_ok(std::process::Command::new(&rerun).args(["rrd", "verify", s(&rrd)]));
    }
    // Uniform frames (a lens cap, a perspective camera's flat scene): no ring, a clear refusal.
    let flat = d.join("flat");
    fs::create_dir_all(&flat).unwrap();
    for i in 0..5u8 {
        image::RgbImage::from_pixel(320, 240, image::Rgb([90 + i, 90, 90]))
            .save(flat.join(format!("t{i}.jpeg")))
            .unwrap();
    }
    let written = d.join("none.json");
    refused(
        &run_omniloc(["calibrate", s(&flat), "-o", s(&written)]),
        &[
            "no mirror ring found",
            s(&flat),
            "--center CX,CY --radii INNER,OUTER",
        ],
    );
    assert!(!written.exists());
}

#[test]
fn turning_checks_the_column_direction_and_catches_a_mirrored_camera() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Frames about 0.8 s apart: consecutive ones still look alike.
    let folder = render(d, "dense", &small_sim(600, Condition::Cloudy, 1, 0));
    let out = d.join("c.json");
    let run = ok(&run_omniloc(["calibrate", s(&folder), "-o", s(&out)]));
    assert!(
        run.contains("the panorama turns with the robot (slope 0.9")
            || run.contains("the panorama turns with the robot (slope 1.0"),
        "{run}"
    );
    // The same images mirrored left to right: the panorama turns the other way.
    let mirrored = d.join("mirrored");
    fs::create_dir_all(mirrored.join("omni_cam")).unwrap();
    for entry in fs::read_dir(folder.join("omni_cam")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "jpeg") {
            let img = image::open(&path).unwrap().fliph();
            img.save(mirrored.join("omni_cam").join(path.file_name().unwrap()))
                .unwrap();
        }
    }
    let run = run_omniloc(["calibrate", s(&mirrored), "-o", s(&out)]);
    ok(&run);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("the image is mirrored"), "{err}");
}
