//! Robot recordings written by the tools robotics people use (rosbags, mcap-ros2-support, the
//! Foxglove SDK, the mcap writer), from one rendered twin sequence: every container and encoding
//! gives the frames, poses and rooms of the COLD folder; the estimates go back to ROS; damaged
//! recordings are refused in one line naming file, topic and message.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{ok, python_with, refused, render, run_ok, run_omniloc, s, small_sim};
use omniloc::recording::plan::FloorPlan;
use omniloc::sim::Condition;
use omniloc::{Frame, Log};

const WRITERS: &[&str] = &["rosbags", "mcap", "mcap_ros2", "foxglove", "numpy"];

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/twin_to_bags.py")
}

fn frames(log: &Path) -> Vec<Frame> {
    Log::open(log)
        .unwrap()
        .frames()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

fn odometry_count(log: &Path) -> usize {
    Log::open(log).unwrap().odometry().unwrap().count()
}

struct Twin {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    folder: PathBuf,
    calibration: PathBuf,
    plan: PathBuf,
    cold_log: PathBuf,
    bags: PathBuf,
}

/// A rendered sequence, its COLD ingest, the twin's floor plan, and the recordings made from it.
fn twin(python: &Path, frames: usize, damage: &str) -> Twin {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let folder = render(&dir, "seq", &small_sim(frames, Condition::Cloudy, 7, 3));
    let calibration = folder
        .join("omni_cam")
        .join(omniloc::Calibration::FILE_NAME);
    assert!(calibration.is_file(), "{}", calibration.display());
    let plan = dir.join("plan.geojson");
    ok(&run_omniloc(["rooms", "--lab", "builtin", "-o", s(&plan)]));
    let cold_log = dir.join("cold.mcap");
    ok(&run_omniloc(["ingest", s(&folder), "-o", s(&cold_log)]));
    let bags = dir.join("bags");
    let mut cmd = Command::new(python);
    cmd.arg(script()).arg(&folder).arg(&bags);
    if !damage.is_empty() {
        cmd.args(["--formats", "ros2-mcap,ros1", "--damage", damage]);
    }
    run_ok(&mut cmd);
    Twin {
        _dir: tmp,
        dir,
        folder,
        calibration,
        plan,
        cold_log,
        bags,
    }
}

fn ingest(
    t: &Twin,
    recording: &Path,
    out: &str,
    extra: &[&str],
) -> (PathBuf, std::process::Output) {
    let log = t.dir.join(out);
    let mut args = vec![
        "ingest".to_string(),
        s(recording).into(),
        "-o".into(),
        s(&log).into(),
        "--calibration".into(),
        s(&t.calibration).into(),
        "--rooms".into(),
        s(&t.plan).into(),
    ];
    args.extend(extra.iter().map(|e| e.to_string()));
    let o = run_omniloc(&args);
    (log, o)
}

#[test]
fn every_recorder_gives_the_cold_folders_frames_poses_and_rooms() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 30, "");
    let cold = frames(&t.cold_log);
    let plan = FloorPlan::read(&t.plan).unwrap();
    let cold_odometry = odometry_count(&t.cold_log);
    assert!(cold_odometry > 0);
    let cases: Vec<(&str, PathBuf, Vec<&str>)> = vec![
        ("rosbag2 MCAP", t.bags.join("ros2-mcap"), vec![]),
        ("rosbag2 SQLite", t.bags.join("ros2-sqlite"), vec![]),
        ("ROS 1 bag", t.bags.join("ros1.bag"), vec![]),
        ("mcap-ros2-support", t.bags.join("ros2-direct.mcap"), vec![]),
        (
            "Foxglove protobuf",
            t.bags.join("foxglove-protobuf.mcap"),
            vec![],
        ),
        ("Foxglove JSON", t.bags.join("foxglove-json.mcap"), vec![]),
        (
            "rosbag2 MCAP, truth from /tf",
            t.bags.join("ros2-mcap"),
            vec!["--pose-tf", "map:base_link"],
        ),
        (
            "ROS 1, truth from /tf",
            t.bags.join("ros1.bag"),
            vec!["--pose-tf", "map:base_link"],
        ),
        (
            "Foxglove protobuf, truth from FrameTransforms",
            t.bags.join("foxglove-protobuf.mcap"),
            vec!["--pose-tf", "map:base_link"],
        ),
        (
            "Foxglove JSON, truth from FrameTransforms",
            t.bags.join("foxglove-json.mcap"),
            vec!["--pose-tf", "map:base_link"],
        ),
    ];
    for (i, (what, rec, extra)) in cases.iter().enumerate() {
        let (log, o) = ingest(&t, rec, &format!("rec{i}.mcap"), extra);
        let out = ok(&o);
        assert!(
            out.contains(&format!("{} with ground truth, 0 without", cold.len())),
            "{what}: {out}"
        );
        let got = frames(&log);
        assert_eq!(got.len(), cold.len(), "{what}");
        for (a, b) in cold.iter().zip(&got) {
            assert_eq!(a.time, b.time, "{what}");
            assert!(a.jpeg == b.jpeg, "{what}: frame {} image differs", a.index);
            assert!(b.truth, "{what}");
            let d = (a.pose.x - b.pose.x).hypot(a.pose.y - b.pose.y);
            let dh = omniloc::cold::wrap_angle(a.pose.heading - b.pose.heading).abs();
            assert!(
                d < 0.001 && dh < 0.01,
                "{what}: frame {} pose {:?} vs {:?}",
                a.index,
                b.pose,
                a.pose
            );
            assert_eq!(
                b.room,
                plan.room_near(a.pose.x, a.pose.y, omniloc::recording::plan::NEAR_ROOM_M)
                    .unwrap_or(""),
                "{what}: frame {}",
                a.index
            );
        }
        assert_eq!(
            odometry_count(&log),
            cold_odometry,
            "{what}: odometry samples"
        );
        let info = Log::open(&log).unwrap().info().unwrap().clone();
        let source = info
            .recording
            .expect("omniloc.log_info records the recording");
        assert_eq!(source.frames_with_truth, cold.len(), "{what}");
        assert_eq!(source.pose_frame, "map", "{what}");
        assert_eq!(
            info.calibration,
            omniloc::Calibration::read(&t.calibration).unwrap()
        );
    }
    // The rooms the plan gives agree with the twin's own labels away from the doorways.
    let agree = cold
        .iter()
        .filter(|f| plan.room_at(f.pose.x, f.pose.y) == Some(f.room.as_str()))
        .count();
    assert!(
        agree * 10 >= cold.len() * 9,
        "{agree} of {} rooms agree",
        cold.len()
    );

    // inspect: the topics and the choice ingest makes, in JSON.
    let o = run_omniloc(["inspect", s(&t.bags.join("ros2-sqlite")), "--json"]);
    let v: serde_json::Value = serde_json::from_str(&ok(&o)).unwrap();
    assert_eq!(v["container"], "rosbag2_sqlite");
    let topics = v["topics"].as_array().unwrap();
    let camera = topics
        .iter()
        .find(|t| t["topic"] == "/camera/image/compressed")
        .unwrap();
    assert_eq!(camera["type"], "sensor_msgs/msg/CompressedImage");
    assert_eq!(camera["count"], cold.len() as u64);
    assert!(
        (camera["rate_hz"].as_f64().unwrap()
            - 1.0 / (cold[1].time.seconds() - cold[0].time.seconds()))
        .abs()
            < 2.0
    );
    assert_eq!(v["ingest"]["camera_topic"], "/camera/image/compressed");
    assert_eq!(v["ingest"]["odometry_topic"], "/odom");
    let table = ok(&run_omniloc(["inspect", s(&t.bags.join("ros1.bag"))]));
    assert!(
        table.contains("sensor_msgs/CompressedImage")
            && table.contains("ground truth: /ground_truth/pose"),
        "{table}"
    );
}

#[test]
fn a_map_from_one_recorder_localizes_another_recorders_tour_alike() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 90, "");
    let (train, o) = ingest(&t, &t.bags.join("ros2-mcap"), "train.mcap", &[]);
    ok(&o);
    let map = t.dir.join("map.omap");
    ok(&run_omniloc(["map", "build", s(&train), "-o", s(&map)]));
    // The same map from the SQLite storage and from the ROS 1 bag: all but the sources agree.
    let doc = |m: &Path| -> serde_json::Value {
        let mut v: serde_json::Value =
            serde_json::from_str(&ok(&run_omniloc(["map", "info", s(m), "--json"]))).unwrap();
        v.as_object_mut().unwrap().remove("sources");
        v
    };
    let first = doc(&map);
    for (name, rec) in [
        ("sqlite", t.bags.join("ros2-sqlite")),
        ("bag", t.bags.join("ros1.bag")),
    ] {
        let (log, o) = ingest(&t, &rec, &format!("train-{name}.mcap"), &[]);
        ok(&o);
        let other = t.dir.join(format!("{name}.omap"));
        ok(&run_omniloc(["map", "build", s(&log), "-o", s(&other)]));
        assert!(doc(&other) == first, "the map from {name} differs");
    }
    // The same tour through two other recorders localizes with the same hit ratio.
    let mut hits = Vec::new();
    for (name, rec) in [
        ("ros1", t.bags.join("ros1.bag")),
        ("fox", t.bags.join("foxglove-protobuf.mcap")),
    ] {
        let (log, o) = ingest(&t, &rec, &format!("{name}.mcap"), &[]);
        ok(&o);
        let report = t.dir.join(format!("{name}.json"));
        ok(&run_omniloc([
            "localize",
            s(&map),
            s(&log),
            "-o",
            s(&t.dir.join(format!("{name}-est.mcap"))),
            "--json",
            s(&report),
        ]));
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        hits.push(v["hit_ratio"].as_f64().unwrap());
    }
    assert!((hits[0] - hits[1]).abs() <= 0.01, "{hits:?}");
    assert!(hits[0] > 0.5, "{hits:?}");
}

#[test]
fn estimates_go_back_to_ros_and_rosbags_reads_them() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 40, "");
    let (log, o) = ingest(&t, &t.bags.join("ros2-mcap"), "tour.mcap", &[]);
    ok(&o);
    let map = t.dir.join("map.omap");
    ok(&run_omniloc(["map", "build", s(&log), "-o", s(&map)]));
    for tracked in [false, true] {
        let est = t.dir.join(format!("est-{tracked}.mcap"));
        let ros = t.dir.join(format!("est-{tracked}-ros2.mcap"));
        let csv = t.dir.join(format!("est-{tracked}.csv"));
        let track: &[&str] = if tracked { &["--track"] } else { &[] };
        let mut a = vec![
            "localize",
            s(&map),
            s(&log),
            "-o",
            s(&est),
            "--csv",
            s(&csv),
        ];
        a.extend(track);
        ok(&run_omniloc(&a));
        let mut a = vec![
            "localize",
            s(&map),
            s(&log),
            "-o",
            s(&ros),
            "--format",
            "ros2",
        ];
        a.extend(track);
        ok(&run_omniloc(&a));
        // The expected poses: the CSV's rows of the kind ROS gets (tracked ones with --track).
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
        let want: Vec<(f64, f64)> = lines
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|r| r[col("track")].is_empty() != tracked)
            .map(|r| (r[col("x")].parse().unwrap(), r[col("y")].parse().unwrap()))
            .collect();
        assert_eq!(want.len(), 40);
        let read = r#"
import sys
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from pathlib import Path
with AnyReader([Path(sys.argv[1])], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
    for c, t, raw in r.messages():
        m = r.deserialize(raw, c.msgtype)
        q = m.pose.pose.orientation
        cov = m.pose.covariance
        print(c.topic, c.msgtype, m.header.frame_id, t, m.header.stamp.sec, m.pose.pose.position.x, m.pose.pose.position.y, q.z, q.w, cov[0], cov[7], cov[35])
"#;
        let out = run_ok(Command::new(&python).args(["-c", read]).arg(&ros));
        let rows: Vec<Vec<&str>> = out.lines().map(|l| l.split(' ').collect()).collect();
        assert_eq!(rows.len(), want.len(), "{out}");
        for (r, (x, y)) in rows.iter().zip(&want) {
            assert_eq!(r[0], "/omniloc/pose");
            assert_eq!(r[1], "geometry_msgs/msg/PoseWithCovarianceStamped");
            assert_eq!(r[2], "map");
            let (gx, gy): (f64, f64) = (r[5].parse().unwrap(), r[6].parse().unwrap());
            assert!(
                (gx - x).abs() < 1e-6 && (gy - y).abs() < 1e-6,
                "{r:?} vs {x} {y}"
            );
            let (vx, vy): (f64, f64) = (r[9].parse().unwrap(), r[10].parse().unwrap());
            assert!(vx > 0.0 && vy > 0.0 && vx < 100.0, "{r:?}");
        }
        // rerun reads it too: the MCAP checks clean and converts to ROS messages it decodes.
        if let Some(rerun) = crate::common::rerun_cli() {
            let check = run_ok(Command::new(&rerun).args(["mcap", "check"]).arg(&ros));
            assert!(
                check.contains("/omniloc/pose") && !check.contains("error"),
                "{check}"
            );
            let rrd = t.dir.join(format!("est-{tracked}.rrd"));
            run_ok(
                Command::new(&rerun)
                    .args(["mcap", "convert"])
                    .arg(&ros)
                    .arg("-o")
                    .arg(&rrd),
            );
            let print = run_ok(Command::new(&rerun).args(["rrd", "print"]).arg(&rrd));
            assert!(
                print.contains("with 40 rows")
                    && print.contains("PoseWithCovarianceStamped:message"),
                "{print}"
            );
        }
    }
}

#[test]
fn damaged_recordings_are_refused_in_one_line_and_leave_nothing() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let cases: &[(&str, &[&str], &[&str])] = &[
        ("no-camera", &[], &["no image topic", "/odom"]),
        (
            "two-cameras",
            &[],
            &[
                "2 topics could be the camera",
                "/camera/image/compressed",
                "/camera2/image/compressed",
                "--camera-topic",
            ],
        ),
        (
            "webp",
            &[],
            &["topic /camera/image/compressed, message 0", "\"webp\""],
        ),
        (
            "bad-image=3",
            &[],
            &["topic /camera/image/compressed, message 3", "JPEG"],
        ),
        (
            "",
            &["--pose-tf", "map:laser"],
            &["TF chain map -> laser does not connect", "laser_mount"],
        ),
        ("", &["--pose-tf", "map:camera"], &["\"camera\""]),
    ];
    for (damage, extra, wants) in cases {
        let t = twin(&python, 12, if damage.is_empty() { "none" } else { damage });
        for rec in [t.bags.join("ros2-mcap"), t.bags.join("ros1.bag")] {
            let (log, o) = ingest(&t, &rec, "out.mcap", extra);
            let mut w: Vec<&str> = wants.to_vec();
            let p = rec.display().to_string();
            w.push(&p);
            refused(&o, &w);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(err.trim().lines().count(), 1, "{damage}: {err}");
            assert!(!log.exists(), "{damage}: output left behind");
            assert_eq!(
                std::fs::read_dir(&t.dir)
                    .unwrap()
                    .filter(|e| e
                        .as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .contains("partial"))
                    .count(),
                0
            );
        }
        // With --camera-topic the two-camera recording is fine.
        if *damage == "two-cameras" {
            let (log, o) = ingest(
                &t,
                &t.bags.join("ros2-mcap"),
                "one.mcap",
                &["--camera-topic", "/camera2/image/compressed"],
            );
            ok(&o);
            assert_eq!(frames(&log).len(), 12);
        }
        if *damage == "bad-image=3" {
            let (log, o) = ingest(&t, &t.bags.join("ros1.bag"), "skip.mcap", &["--skip-bad"]);
            let out = ok(&o);
            assert!(out.contains("skipped 1 images"), "{out}");
            assert_eq!(frames(&log).len(), 11);
        }
    }
}

#[test]
fn a_pose_topic_that_stops_leaves_later_images_without_truth_and_out_of_maps() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 24, "pose-stops");
    let (log, o) = ingest(&t, &t.bags.join("ros2-mcap"), "half.mcap", &[]);
    let out = ok(&o);
    let got = frames(&log);
    let with = got.iter().filter(|f| f.truth).count();
    assert!(
        out.contains(&format!("{with} with ground truth, {} without", 24 - with)),
        "{out}"
    );
    assert!((10..=13).contains(&with), "{with}");
    assert!(
        got.iter().skip(with).all(|f| !f.truth),
        "the images after the poses stop"
    );
    let map = t.dir.join("map.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&log),
        "-o",
        s(&map),
        "--thin",
        "0",
    ]));
    let doc: serde_json::Value =
        serde_json::from_str(&ok(&run_omniloc(["map", "info", s(&map), "--json"]))).unwrap();
    let names: Vec<&str> = doc["image_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(names.len(), with, "every image with truth, none without");
    for f in &got {
        assert_eq!(
            names.contains(&f.image_name.as_str()),
            f.truth,
            "{}",
            f.image_name
        );
    }
    // Localization covers every image; the report scores those with truth.
    let json = t.dir.join("r.json");
    ok(&run_omniloc([
        "localize",
        s(&map),
        s(&log),
        "-o",
        s(&t.dir.join("e.mcap")),
        "--json",
        s(&json),
    ]));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["images"].as_u64(), Some(24), "{v}");
    // No writer makes up a pose for the images without truth. The report counts them apart ...
    assert_eq!(v["without_truth"].as_u64(), Some(24 - with as u64), "{v}");
    // ... the estimates log leaves their truth out ...
    let estimates: Vec<serde_json::Value> = Log::open(&t.dir.join("e.mcap"))
        .unwrap()
        .estimates()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(estimates.len(), 24);
    for (e, f) in estimates.iter().zip(&got) {
        assert_eq!(e["truth"].is_null(), !f.truth, "{e}");
        assert_eq!(e["error_cm"].is_null(), !f.truth, "{e}");
    }
    // ... localize's CSV leaves their truth fields empty and says `truth` false ...
    let csv = t.dir.join("e.csv");
    ok(&run_omniloc([
        "localize",
        s(&map),
        s(&log),
        "-o",
        s(&t.dir.join("e2.mcap")),
        "--csv",
        s(&csv),
    ]));
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 24);
    for (row, f) in rows.iter().zip(&got) {
        for field in ["truth_x", "truth_y", "truth_heading", "error_cm"] {
            assert_eq!(row[col(field)].is_empty(), !f.truth, "{field}: {row:?}");
        }
        assert_eq!(row[col("truth")], f.truth.to_string(), "{row:?}");
    }
    // ... and so do describe's NPY sidecar CSV and its descriptor log.
    let prefix = t.dir.join("d");
    ok(&run_omniloc([
        "describe",
        s(&log),
        "-o",
        s(&t.dir.join("d.mcap")),
        "--npy",
        s(&prefix),
    ]));
    let text = std::fs::read_to_string(prefix.with_extension("csv")).unwrap();
    assert!(
        text.starts_with("name,timestamp,x,y,heading,room,truth\n"),
        "{text}"
    );
    for (line, f) in text.lines().skip(1).zip(&got) {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(
            fields[2..5].iter().all(|v| v.is_empty()),
            !f.truth,
            "{line}"
        );
        assert_eq!(fields[6], f.truth.to_string(), "{line}");
    }
    let records: Vec<_> = Log::open(&t.dir.join("d.mcap"))
        .unwrap()
        .descriptors()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(records.len(), 24);
    for (r, f) in records.iter().zip(&got) {
        assert_eq!(r.truth, f.truth, "{}", r.image_name);
    }
}

#[test]
fn floor_plans_that_overlap_or_miss_the_trajectory_and_truncated_bags_are_refused() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 12, "none");
    let overlap = t.dir.join("overlap.geojson");
    std::fs::write(
        &overlap,
        FloorPlan::rectangles_geojson(&[
            ("A", [-1.0, -1.0, 5.0, 1.0]),
            ("B", [4.0, -2.0, 8.0, 2.0]),
        ]),
    )
    .unwrap();
    let beside = t.dir.join("beside.geojson");
    std::fs::write(
        &beside,
        FloorPlan::rectangles_geojson(&[("A", [100.0, 100.0, 105.0, 105.0])]),
    )
    .unwrap();
    let rec = t.bags.join("ros2-mcap");
    for (plan, wants) in [
        (&overlap, vec!["rooms A and B overlap"]),
        (
            &beside,
            vec![
                "23 of 23 poses lie outside every room",
                "is it in the pose frame",
            ],
        ),
    ] {
        let out = t.dir.join("p.mcap");
        let o = run_omniloc(["ingest", s(&rec), "-o", s(&out), "--rooms", s(plan)]);
        let mut w = wants.clone();
        let p = plan.display().to_string();
        w.push(&p);
        refused(&o, &w);
        assert!(!out.exists());
    }
    // A bag cut short: the error names the file and says so.
    for (name, cut) in [
        ("ros1.bag", t.bags.join("ros1.bag")),
        ("cut.mcap", t.bags.join("ros2-mcap").join("ros2-mcap.mcap")),
    ] {
        let bytes = std::fs::read(&cut).unwrap();
        let short = t.dir.join(format!("short-{name}"));
        std::fs::write(&short, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let out = t.dir.join("short.mcap");
        let o = run_omniloc([
            "ingest",
            s(&short),
            "-o",
            s(&out),
            "--calibration",
            s(&t.calibration),
        ]);
        refused(&o, &[s(&short)]);
        assert!(!out.exists());
    }
    let _ = &t.folder;
}

/// Renders the same tour with the mirror and with a 360-degree camera.
fn both_cameras(dir: &Path, name: &str, frames: usize, path_seed: u64) -> (PathBuf, PathBuf) {
    let mut p = small_sim(frames, Condition::Cloudy, 5, path_seed);
    let omni = render(dir, &format!("{name}-omni"), &p);
    p.camera = omniloc::cold::CameraModel::Equirect;
    p.width = 480;
    p.height = 240;
    let equirect = render(dir, &format!("{name}-equirect"), &p);
    (omni, equirect)
}

#[test]
fn a_360_camera_sees_the_panorama_the_mirror_sees() {
    use omniloc::image::{decode_rgb, PanoramaSize, Unwarper};
    let dir = tempfile::tempdir().unwrap();
    let (omni, equirect) = both_cameras(dir.path(), "pose", 4, 1);
    let size = PanoramaSize::default();
    let pano = |folder: &Path| {
        let calib = omniloc::Calibration::read(
            &folder
                .join("omni_cam")
                .join(omniloc::Calibration::FILE_NAME),
        )
        .unwrap();
        let files = omniloc::cold::jpeg_files(&folder.join("omni_cam")).unwrap();
        let u = Unwarper::new(&calib, size).unwrap();
        (
            calib,
            u.unwarp(&decode_rgb(&std::fs::read(&files[0]).unwrap()).unwrap())
                .unwrap(),
        )
    };
    let (calib, e) = pano(&equirect);
    assert_eq!(calib.camera, omniloc::cold::CameraModel::Equirect);
    let (_, o) = pano(&omni);
    let corr = |a: &[f32], b: &[f32]| {
        let n = a.len() as f64;
        let (ma, mb) = (
            a.iter().map(|&v| v as f64).sum::<f64>() / n,
            b.iter().map(|&v| v as f64).sum::<f64>() / n,
        );
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for (&x, &y) in a.iter().zip(b) {
            let (x, y) = (x as f64 - ma, y as f64 - mb);
            sab += x * y;
            saa += x * x;
            sbb += y * y;
        }
        sab / (saa * sbb).sqrt()
    };
    let same = corr(&e.data, &o.data);
    // The same panorama turned half a revolution is another view: the cameras agree on heading.
    let turned = corr(&e.shifted(size.columns as isize / 2).data, &o.data);
    assert!(
        same > 0.8 && same > turned + 0.2,
        "same pose {same:.3}, turned {turned:.3}"
    );
}

#[test]
fn an_equirect_recording_maps_and_localizes() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, train) = both_cameras(d, "train", 90, 0);
    let (_, test) = both_cameras(d, "test", 30, 1);
    let train_log = d.join("train.mcap");
    ok(&run_omniloc(["ingest", s(&train), "-o", s(&train_log)]));
    // The test tour through a ROS 2 bag, its camera named on the command line.
    run_ok(
        Command::new(&python)
            .arg(script())
            .arg(&test)
            .arg(d.join("bags"))
            .args(["--formats", "ros2-mcap"]),
    );
    let plan = d.join("plan.geojson");
    ok(&run_omniloc(["rooms", "--lab", "builtin", "-o", s(&plan)]));
    let test_log = d.join("test.mcap");
    ok(&run_omniloc([
        "ingest",
        s(&d.join("bags/ros2-mcap")),
        "-o",
        s(&test_log),
        "--camera",
        "equirect",
        "--rooms",
        s(&plan),
    ]));
    let info = Log::open(&test_log).unwrap().info().unwrap().clone();
    assert_eq!(
        info.calibration.camera,
        omniloc::cold::CameraModel::Equirect
    );
    assert_eq!(
        (info.calibration.width, info.calibration.height),
        (480, 240)
    );
    let map = d.join("map.omap");
    ok(&run_omniloc(["map", "build", s(&train_log), "-o", s(&map)]));
    let json = d.join("r.json");
    ok(&run_omniloc([
        "localize",
        s(&map),
        s(&test_log),
        "-o",
        s(&d.join("e.mcap")),
        "--json",
        s(&json),
        "--track",
    ]));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let tracked = v["hit_ratio"].as_f64().unwrap();
    let single = v["single_image"]["hit_ratio"].as_f64().unwrap();
    assert!(
        single > 40.0 && tracked > 60.0,
        "single {single} tracked {tracked}"
    );
    // A mirror camera's log against the 360 camera's map is another camera.
    let omni_log = d.join("omni.mcap");
    ok(&run_omniloc([
        "ingest",
        s(&d.join("test-omni")),
        "-o",
        s(&omni_log),
    ]));
    refused(
        &run_omniloc([
            "localize",
            s(&map),
            s(&omni_log),
            "-o",
            s(&d.join("x.mcap")),
        ]),
        &["camera"],
    );
}

#[test]
fn the_twins_own_bags_are_read_by_rosbags_and_ingest_like_its_folder() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let common = [
        "--lab", "builtin", "--frames", "16", "--size", "320x240", "--seed", "3",
    ];
    let folder = d.join("seq");
    let ros2 = d.join("tour-ros2");
    let ros1 = d.join("tour.bag");
    for (out, format) in [(&folder, "cold"), (&ros2, "ros2"), (&ros1, "ros1")] {
        let mut a: Vec<&str> = vec!["simulate", "-o", s(out), "--format", format];
        a.extend(common);
        ok(&run_omniloc(&a));
    }
    let cold_log = d.join("cold.mcap");
    ok(&run_omniloc(["ingest", s(&folder), "-o", s(&cold_log)]));
    let cold = frames(&cold_log);
    // The reference reader deserialises every message; the ROS 1 MD5 sums are the ones ROS computes.
    let check = r#"
import sys
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
for p in sys.argv[1:]:
    n = {}
    with AnyReader([Path(p)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for c, t, raw in r.messages():
            r.deserialize(raw, c.msgtype)
            n[c.topic] = n.get(c.topic, 0) + 1
    print(" ".join(f"{k}={v}" for k, v in sorted(n.items())))
store = get_typestore(Stores.ROS1_NOETIC)
store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
with Reader(Path(sys.argv[2])) as r:
    for c in r.connections:
        assert c.digest == store.generate_msgdef(c.msgtype)[1], (c.topic, c.digest)
print("md5 ok")
"#;
    let out = run_ok(
        Command::new(&python)
            .args(["-c", check])
            .arg(&ros2)
            .arg(&ros1),
    );
    let counts = format!(
        "/camera/image/compressed=16 /ground_truth/pose=16 /odom={} /tf=16 /tf_static=1",
        odometry_count(&cold_log)
    );
    assert_eq!(out.lines().filter(|l| *l == counts).count(), 2, "{out}");
    assert!(out.contains("md5 ok"), "{out}");
    let calibration = folder
        .join("omni_cam")
        .join(omniloc::Calibration::FILE_NAME);
    for bag in [&ros2, &ros1] {
        let log = d.join(format!(
            "{}.mcap",
            bag.file_name().unwrap().to_string_lossy()
        ));
        ok(&run_omniloc([
            "ingest",
            s(bag),
            "-o",
            s(&log),
            "--calibration",
            s(&calibration),
        ]));
        let got = frames(&log);
        assert_eq!(got.len(), cold.len());
        for (a, b) in cold.iter().zip(&got) {
            assert!(a.jpeg == b.jpeg && a.time == b.time);
            assert!((a.pose.x - b.pose.x).abs() < 1e-9 && (a.pose.y - b.pose.y).abs() < 1e-9);
            assert!(omniloc::cold::wrap_angle(a.pose.heading - b.pose.heading).abs() < 1e-9);
        }
    }
}

#[test]
fn png_and_raw_images_come_in_as_the_same_pictures() {
    let Some(python) = python_with(&["rosbags", "mcap", "mcap_ros2", "foxglove", "numpy", "PIL"])
    else {
        return;
    };
    for encoding in ["png", "rgb8", "bgr8", "mono8"] {
        let t = twin(&python, 8, &format!("encoding={encoding}"));
        let cold = frames(&t.cold_log);
        for rec in [t.bags.join("ros2-mcap"), t.bags.join("ros1.bag")] {
            let (log, o) = ingest(&t, &rec, "raw.mcap", &[]);
            let out = ok(&o);
            assert!(out.contains("8 re-encoded as JPEG"), "{encoding}: {out}");
            let got = frames(&log);
            assert_eq!(got.len(), cold.len());
            for (a, b) in cold.iter().zip(&got) {
                let (a, b) = (
                    omniloc::image::decode_rgb(&a.jpeg).unwrap(),
                    omniloc::image::decode_rgb(&b.jpeg).unwrap(),
                );
                assert_eq!(a.dimensions(), b.dimensions());
                let grey = |p: &image::Rgb<u8>| {
                    0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
                };
                let diff: f64 = a
                    .pixels()
                    .zip(b.pixels())
                    .map(|(p, q)| match encoding {
                        "mono8" => (grey(p) - q[0] as f64).abs(),
                        _ => {
                            (0..3)
                                .map(|c| (p[c] as f64 - q[c] as f64).abs())
                                .sum::<f64>()
                                / 3.0
                        }
                    })
                    .sum::<f64>()
                    / (a.width() * a.height()) as f64;
                assert!(
                    diff < 2.5,
                    "{encoding} from {}: mean difference {diff:.2} of 255",
                    rec.display()
                );
            }
        }
    }
}

#[test]
fn damaged_bags_are_refused_or_read_but_never_crash() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 10, "none");
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        // xorshift: a fixed sequence of damage, so a failure reproduces.
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    for rec in [
        t.bags.join("ros1.bag"),
        t.bags.join("ros2-mcap").join("ros2-mcap.mcap"),
    ] {
        let clean = std::fs::read(&rec).unwrap();
        for k in 0..16 {
            let mut d = clean.clone();
            if k % 2 == 0 {
                d.truncate(20 + (next() as usize) % (clean.len() - 20));
            } else {
                for _ in 0..k {
                    let i = (next() as usize) % d.len();
                    d[i] = next() as u8;
                }
            }
            let damaged = t.dir.join(format!(
                "damaged-{k}.{}",
                rec.extension().unwrap().to_string_lossy()
            ));
            std::fs::write(&damaged, &d).unwrap();
            let out = t.dir.join("damaged-out.mcap");
            let o = run_omniloc([
                "ingest",
                s(&damaged),
                "-o",
                s(&out),
                "--calibration",
                s(&t.calibration),
            ]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!err.contains("panicked"), "{}: {err}", damaged.display());
            match o.status.code() {
                Some(0) => assert!(out.exists()),
                Some(65) => assert!(!out.exists() && err.contains(s(&damaged)), "{err}"),
                other => panic!("{}: exit {other:?}: {err}", damaged.display()),
            }
            let _ = std::fs::remove_file(&out);
        }
    }
}

#[test]
fn a_recording_without_a_floor_plan_maps_by_spectral_zones_and_localizes_without_room_hits() {
    let Some(python) = python_with(WRITERS) else {
        return;
    };
    let t = twin(&python, 40, "none");
    let log = t.dir.join("no-rooms.mcap");
    let out = ok(&run_omniloc([
        "ingest",
        s(&t.bags.join("ros2-mcap")),
        "-o",
        s(&log),
        "--calibration",
        s(&t.calibration),
    ]));
    assert!(out.contains("no rooms (no --rooms plan)"), "{out}");
    assert!(frames(&log).iter().all(|f| f.room.is_empty()));
    let map = t.dir.join("spectral.omap");
    // Room zones need rooms: refused, saying what to do instead.
    refused(
        &run_omniloc(["map", "build", s(&log), "-o", s(&map)]),
        &["have no room", "spectral"],
    );
    assert!(!map.exists());
    ok(&run_omniloc([
        "map",
        "build",
        s(&log),
        "-o",
        s(&map),
        "--zones",
        "spectral:3",
    ]));
    let json = t.dir.join("r.json");
    ok(&run_omniloc([
        "localize",
        s(&map),
        s(&log),
        "-o",
        s(&t.dir.join("e.mcap")),
        "--json",
        s(&json),
    ]));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(
        v["hit_ratio"].is_null(),
        "no rooms, no room hit: {}",
        v["hit_ratio"]
    );
    assert!(v["median_error_cm"].as_f64().unwrap() >= 0.0);
    assert_eq!(v["images"].as_u64(), Some(40));
}
