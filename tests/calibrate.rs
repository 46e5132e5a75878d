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
            "of 100 image"
        } else {
            "of 60 image"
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

/// A ring to compare with: centre, inner and outer radius (px), and where it comes from.
struct ReferenceRing {
    set: &'static str,
    /// The folder or the one image `calibrate` is given, inside the set.
    source: &'static str,
    center: (f64, f64),
    inner: f64,
    outer: f64,
}

/// The real mirrors of `../shared/realcams` (its README gives their sources and licences).
///
/// Kaidan and VMR: fitted by hand. On the mean luma (Rec. 601) of all the set's images (fixed
/// cameras: the rim does not move), luma profiles were read along 24 rays 15 degrees apart from a
/// rough centre, 0.5 px apart, bilinear. On each ray the rim is where the luma crosses halfway
/// between the mirror side and the dark rim next to the steepest fall. Rays were dropped by eye
/// where no step is seen (the scene as dark as the rim: Kaidan 105 and 195-255 degrees, where a
/// person in front of the housing also runs over the rim) or where the ray leaves the frame
/// first (VMR, cut at the top and bottom: 14 rays left). A circle was fitted to the points left by
/// least squares (Kaidan: 19 rays, rms 0.12 px; VMR: 14 rays, rms 0.16 px), and again from its
/// own centre. The inner radius is the mean distance from that centre of the halfway rise out of
/// the camera's dark reflection, on the rays where it is clean (Kaidan 15-195 degrees: 13 rays,
/// sd 0.9 px; VMR 22 rays, sd 1.6 px).
///
/// Office: the radii are the published OCamCalib model's beside the image (`calib_results.txt`:
/// usable radii 235-600 px). Its centre (row 545.87, column 674.32 of the image cropped by 300 px
/// on the left, so column 974.32) is the model's projection centre, and the mirror's rim and the
/// camera's reflection are not centred on it: read from there, the reflection's edge lies at
/// 245-250 px on the right and 226-230 px on the left, and the rim's clean left arc at 584-586 px
/// where the right is at 596-603. So the centre here is fitted by hand as above, to the rise out of
/// the reflection on 22 rays 15 degrees apart (75 and 90 degrees dropped: there the cardboard under
/// the camera and a visitor's shoe run into it), without a fixed centre: (982.8, 551.3), radius 238.3, rms 2.0 px. The published
/// centre is 10.6 px from it, and the test bounds the distance to that too.
const OFFICE_PUBLISHED_CENTRE: (f64, f64) = (974.32, 545.87);

const REAL_RINGS: [ReferenceRing; 3] = [
    ReferenceRing {
        set: "kaidan-mirror",
        source: "",
        center: (325.6, 247.0),
        inner: 53.3,
        outer: 223.2,
    },
    ReferenceRing {
        set: "vmr-mirror",
        source: "",
        center: (517.4, 384.6),
        inner: 79.8,
        outer: 452.5,
    },
    ReferenceRing {
        set: "office-mirror",
        source: "example.jpg",
        center: (982.8, 551.3),
        inner: 235.0,
        outer: 600.0,
    },
];

#[test]
fn rings_of_real_mirrors_are_found_within_5_px_of_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    for reference in &REAL_RINGS {
        let Some(set) = shared_realcams(reference.set) else {
            continue;
        };
        let source = set.join(reference.source);
        let out = dir.path().join(format!("{}.json", reference.set));
        let run = run_omniloc(["calibrate", s(&source), "-o", s(&out)]);
        let said = ok(&run);
        let found = Calibration::read(&out).unwrap();
        let what = format!("{}: {said}", reference.set);
        assert!(
            (found.center_x - reference.center.0).abs() <= 5.0
                && (found.center_y - reference.center.1).abs() <= 5.0,
            "{what}"
        );
        assert!(
            (found.outer_radius - reference.outer).abs() <= 5.0,
            "{what}"
        );
        assert!(
            (found.inner_radius - reference.inner).abs() <= 5.0,
            "{what}"
        );
        // It says how sure it is.
        assert!(said.contains("+-") && said.contains("rays"), "{what}");
        if reference.set == "office-mirror" {
            let (px, py) = OFFICE_PUBLISHED_CENTRE;
            let apart = (found.center_x - px).hypot(found.center_y - py);
            assert!(
                apart <= 15.0,
                "{apart:.1} px from the published centre: {what}"
            );
        }
    }
}

/// The estimates of each point of one estimated-ring run and of another, as CSV rows less the
/// source log's name (the two test logs have different names).
fn estimate_rows(csv: &Path) -> Vec<String> {
    fs::read_to_string(csv)
        .unwrap()
        .lines()
        .map(|l| {
            let mut fields: Vec<&str> = l.split(',').collect();
            fields.remove(1);
            // us_total, the time it took, differs run to run.
            fields.remove(fields.len() - 2);
            fields.join(",")
        })
        .collect()
}

#[test]
fn two_bags_of_one_camera_map_and_localize_with_no_flag_as_with_the_maps_ring() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two tours of one 640 x 480 camera as a robot records them (rosbag2, no calibration), on
    // other days and paths: each ring is estimated from its own images, and they differ a little.
    let bag = |name: &str, condition: &str, seed: &str, frames: &str| {
        let out = d.join(name);
        simulate_cmd(&out, condition, seed, seed, frames, &["--format", "ros2"]);
        out
    };
    let train_bag = bag("train-bag", "cloudy", "1", "120");
    let test_bag = bag("test-bag", "night", "3", "40");
    let ingest = |bag: &Path, out: &str, extra: &[&str]| {
        let log = d.join(out);
        let mut args = vec!["ingest", s(bag), "-o", s(&log)];
        args.extend_from_slice(extra);
        ok(&run_omniloc(args));
        log
    };
    // Bags carry no rooms: the twin's floor plan gives them.
    let plan = d.join("plan.geojson");
    ok(&run_omniloc(["rooms", "--lab", "builtin", "-o", s(&plan)]));
    let ingest = |bag: &Path, out: &str, extra: &[&str]| {
        let mut args = vec!["--rooms", s(&plan)];
        args.extend_from_slice(extra);
        ingest(bag, out, &args)
    };
    let train = ingest(&train_bag, "train.mcap", &[]);
    let test = ingest(&test_bag, "test.mcap", &[]);
    let ring = |log: &Path| Log::open(log).unwrap().info().unwrap().clone();
    let (train_info, test_info) = (ring(&train), ring(&test));
    assert!(
        train_info.calibration_uncertainty.is_some() && test_info.calibration_uncertainty.is_some()
    );
    assert!(
        !train_info.calibration.same_camera(&test_info.calibration),
        "the two estimates should differ a little for this test to mean anything: {:?}",
        train_info.calibration
    );
    let map = d.join("map.omap");
    ok(&run_omniloc(["map", "build", s(&train), "-o", s(&map)]));
    let localize = |log: &Path, tag: &str| {
        let csv = d.join(format!("{tag}.csv"));
        let est = d.join(format!("{tag}.mcap"));
        let said = ok(&run_omniloc([
            "localize",
            s(&map),
            s(log),
            "-o",
            s(&est),
            "--csv",
            s(&csv),
        ]));
        (said, estimate_rows(&csv))
    };
    // No flag: recognised as the map's camera, and unwarped with the map's ring ...
    let (said, estimated) = localize(&test, "estimated");
    assert!(said.contains("the same camera as the map's"), "{said}");
    // ... exactly as when the ring is given from the map at ingest.
    let given = ingest(&test_bag, "given.mcap", &["--calibration-from", s(&map)]);
    assert!(ring(&given)
        .calibration
        .same_camera(&train_info.calibration));
    let (said_given, from_map) = localize(&given, "given");
    assert!(
        !said_given.contains("the same camera as the map's"),
        "{said_given}"
    );
    assert_eq!(estimated, from_map);
    assert_eq!(estimated.len(), 41);
    // A truly different camera (the mirror 5 px to the side) is still refused, in one line.
    let c = &train_info.calibration;
    let moved = ingest(
        &test_bag,
        "moved.mcap",
        &[
            "--center",
            &format!("{},{}", c.center_x + 5.0, c.center_y),
            "--radii",
            &format!("{},{}", c.inner_radius, c.outer_radius),
        ],
    );
    let o = run_omniloc([
        "localize",
        s(&map),
        s(&moved),
        "-o",
        s(&d.join("moved-est.mcap")),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("another camera than the map's")
            && err.contains("centre 5.0 px")
            && err.trim().lines().count() == 1,
        "{err}"
    );
}
