//! COLD folder -> MCAP log -> frames, on rendered images; bad input; external readers.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::*;
use omniloc::cold::{read_places, ImageName};
use omniloc::ingest::{ingest, IngestError, IngestParams};
use omniloc::sim::Condition;
use omniloc::Log;

fn images(folder: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = fs::read_dir(folder.join("omni_cam"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpeg"))
        .collect();
    v.sort();
    v
}

fn try_ingest(
    folder: &Path,
    out: &Path,
    skip_bad: bool,
) -> Result<omniloc::ingest::IngestReport, IngestError> {
    ingest(
        &[folder.to_path_buf()],
        out,
        &IngestParams {
            skip_bad,
            ..Default::default()
        }
        .check()?,
        &omniloc::progress::Silent,
    )
}

#[test]
fn round_trip_keeps_every_pose_label_and_image_byte() {
    let dir = tempfile::tempdir().unwrap();
    let folder = render(dir.path(), "seq", &small_sim(14, Condition::Cloudy, 3, 0));
    let out = dir.path().join("seq.mcap");
    let report = try_ingest(&folder, &out, false).unwrap();
    assert_eq!(report.frames, 14);
    assert_eq!(report.odometry, 14);
    let places = read_places(&folder.join("localization/places.lst")).unwrap();
    let log = Log::open(&out).unwrap();
    let info = log.info().unwrap();
    assert_eq!(info.frames, 14);
    assert_eq!(info.facts.condition, "cloudy");
    assert_eq!(info.calibration.width, 320);
    let frames: Vec<_> = log.frames().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), places.len());
    for (f, p) in frames.iter().zip(&places) {
        assert_eq!(f.image_name, p.name);
        assert_eq!(f.room, p.room);
        assert_eq!(f.time, p.image.time);
        let named = ImageName::parse(&f.image_name).unwrap().pose;
        assert_eq!((f.pose.x, f.pose.y), (named.x, named.y));
        assert!(
            (f.pose.heading - named.heading).abs() < 1e-12,
            "{} vs {}",
            f.pose.heading,
            named.heading
        );
        assert_eq!(
            f.jpeg,
            fs::read(folder.join("omni_cam").join(&p.name)).unwrap()
        );
    }
    let odom: Vec<_> = log.odometry().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(odom.len(), 14);
    // The same folder gives the same bytes, whatever the number of threads.
    let again = dir.path().join("again.mcap");
    let o = omniloc()
        .env("RAYON_NUM_THREADS", "1")
        .args([
            "ingest",
            folder.to_str().unwrap(),
            "-o",
            again.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(
        fs::read(&out).unwrap(),
        fs::read(&again).unwrap(),
        "ingest is not deterministic"
    );
}

#[test]
fn real_cold_names_parse() {
    let Some(cold) = shared_cold() else { return };
    let mut total = 0;
    for seq in [
        "freiburg/seq1_cloudy1",
        "freiburg/seq2_cloudy1",
        "freiburg/seq3_cloudy1",
        "saarbruecken/seq4_cloudy1",
    ] {
        let places = read_places(&cold.join(seq).join("localization/places.lst")).unwrap();
        assert!(places.len() > 1000, "{seq}: {}", places.len());
        assert!(
            places.windows(2).all(|w| w[0].image.time < w[1].image.time),
            "{seq}: times not increasing"
        );
        total += places.len();
    }
    assert_eq!(total, 7212);
}

/// Each bad input: an error naming the file, a non-zero result, no output left behind.
#[test]
fn bad_inputs_are_named_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = render(dir.path(), "good", &small_sim(6, Condition::Cloudy, 1, 0));
    // (what, how the folder is damaged, what the error names)
    type Case<'a> = (&'a str, Box<dyn Fn(&Path)>, &'a str);
    let cases: Vec<Case> = vec![
        (
            "missing places.lst",
            Box::new(|f: &Path| fs::remove_file(f.join("localization/places.lst")).unwrap()),
            "places.lst",
        ),
        (
            "name that does not parse",
            Box::new(|f: &Path| {
                let img = &images(f)[0];
                fs::rename(img, f.join("omni_cam/picture_1.jpeg")).unwrap();
            }),
            "picture_1.jpeg",
        ),
        (
            "image without a label",
            Box::new(|f: &Path| {
                fs::copy(
                    &images(f)[0],
                    f.join("omni_cam/t1152999999.000000_x1.000000_y1.000000_a0.000000.jpeg"),
                )
                .unwrap();
            }),
            "t1152999999.000000",
        ),
        (
            "truncated JPEG",
            Box::new(|f: &Path| {
                let img = images(f)[2].clone();
                let b = fs::read(&img).unwrap();
                fs::write(&img, &b[..b.len() / 2]).unwrap();
            }),
            "truncated",
        ),
        (
            "corrupt JPEG",
            Box::new(|f: &Path| {
                let img = images(f)[3].clone();
                fs::write(&img, b"this is not a jpeg at all").unwrap();
            }),
            "not a JPEG",
        ),
        (
            "empty folder",
            Box::new(|f: &Path| {
                for i in images(f) {
                    fs::remove_file(i).unwrap();
                }
            }),
            "no JPEG images",
        ),
        (
            "NaN pose",
            Box::new(|f: &Path| {
                let img = images(f)[1].clone();
                let name = img.file_name().unwrap().to_str().unwrap().to_string();
                let bad = format!(
                    "{}_xnan_{}",
                    name.split("_x").next().unwrap(),
                    name.split_once("_y").map(|(_, r)| format!("y{r}")).unwrap()
                );
                fs::rename(&img, f.join("omni_cam").join(&bad)).unwrap();
                let lst = f.join("localization/places.lst");
                let text = fs::read_to_string(&lst).unwrap().replace(&name, &bad);
                fs::write(lst, text).unwrap();
            }),
            "not a finite number",
        ),
    ];
    for (k, (what, spoil, expect)) in cases.iter().enumerate() {
        let folder = dir.path().join(format!("case{k}"));
        copy_dir(&good, &folder);
        spoil(&folder);
        let out = dir.path().join(format!("case{k}.mcap"));
        let err = try_ingest(&folder, &out, false)
            .expect_err(what)
            .to_string();
        assert!(err.contains(expect), "{what}: {err}");
        assert!(
            err.contains(folder.to_str().unwrap()),
            "{what}: error does not name the file: {err}"
        );
        assert!(!out.exists(), "{what}: output left behind");
        let leftovers: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n.to_string_lossy().ends_with(".partial"))
            .collect();
        assert!(
            leftovers.is_empty(),
            "{what}: temporary files left: {leftovers:?}"
        );
        // Through the binary: non-zero exit, one clear line.
        let o = run_omniloc([
            "ingest",
            folder.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{what}: exit 0");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.starts_with("error: ")
                && stderr.contains(expect)
                && !stderr.contains("panicked"),
            "{what}: {stderr}"
        );
    }
}

#[test]
fn skip_bad_warns_counts_and_keeps_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let folder = render(dir.path(), "seq", &small_sim(8, Condition::Night, 2, 1));
    let img = images(&folder)[4].clone();
    let b = fs::read(&img).unwrap();
    fs::write(&img, &b[..b.len() - 10]).unwrap();
    let out = dir.path().join("seq.mcap");
    let report = try_ingest(&folder, &out, true).unwrap();
    assert_eq!(report.frames, 7);
    assert_eq!(report.skipped.len(), 1);
    assert_eq!(report.skipped[0].0, img);
    let o = run_omniloc([
        "ingest",
        folder.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--skip-bad",
    ]);
    assert!(o.status.success());
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("skipped 1") && text.contains("warning"),
        "{text}"
    );
}

#[test]
fn truncated_or_foreign_logs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let log = rendered_log(dir.path(), "seq", &small_sim(5, Condition::Cloudy, 0, 0));
    let bytes = fs::read(&log).unwrap();
    let cut = dir.path().join("cut.mcap");
    fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let err = Log::open(&cut)
        .err()
        .expect("truncated log opened")
        .to_string();
    assert!(
        err.contains("cut.mcap") && err.contains("truncated"),
        "{err}"
    );
    let text = dir.path().join("x.mcap");
    fs::write(&text, "hello").unwrap();
    assert!(Log::open(&text)
        .err()
        .unwrap()
        .to_string()
        .contains("not an MCAP file"));
}

#[test]
fn external_readers_open_the_log_and_rrd() {
    let dir = tempfile::tempdir().unwrap();
    let folder = render(dir.path(), "seq", &small_sim(10, Condition::Sunny, 4, 2));
    let log = dir.path().join("seq.mcap");
    let rrd = dir.path().join("seq.rrd");
    let o = run_omniloc([
        "ingest",
        folder.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
        "--rrd",
        rrd.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let head = fs::read(&rrd).unwrap();
    assert!(
        head.len() > 10_000 && &head[..4] == b"RRF2",
        "not an rrd file"
    );
    if let Some(python) = python_with(&["mcap"]) {
        let script = r#"
import sys
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
"#;
        let _ = script;
        let check = r#"
import sys, collections
from mcap.reader import make_reader
counts = collections.Counter()
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    s = r.get_summary()
    assert all(ci.compression == "zstd" for ci in s.chunk_indexes), "chunks not zstd"
    for schema, channel, message in r.iter_messages():
        counts[(channel.topic, schema.name)] += 1
    names = [m.name for m in r.iter_metadata()]
print(dict(counts)); print(names)
"#;
        let out = run_ok(Command::new(&python).args(["-c", check, log.to_str().unwrap()]));
        assert!(
            out.contains("('/omni/image', 'foxglove.CompressedImage'): 10"),
            "{out}"
        );
        assert!(
            out.contains("('/ground_truth/pose', 'foxglove.PoseInFrame'): 10"),
            "{out}"
        );
        assert!(out.contains("omniloc.log_info"), "{out}");
    }
    if let Some(rerun) = rerun_cli() {
        run_ok(Command::new(&rerun).args(["rrd", "verify", rrd.to_str().unwrap()]));
        run_ok(Command::new(&rerun).args(["mcap", "check", log.to_str().unwrap()]));
        let converted = dir.path().join("converted.rrd");
        run_ok(Command::new(&rerun).args([
            "mcap",
            "convert",
            log.to_str().unwrap(),
            "-o",
            converted.to_str().unwrap(),
        ]));
        let listed =
            run_ok(Command::new(&rerun).args(["rrd", "stats", converted.to_str().unwrap()]));
        assert!(
            listed.contains("EncodedImage") || listed.contains("encoded_image"),
            "no encoded images in the converted recording:\n{listed}"
        );
    }
}

#[test]
fn calibration_from_flags_when_the_folder_has_none() {
    let dir = tempfile::tempdir().unwrap();
    let folder = render(dir.path(), "seq", &small_sim(4, Condition::Cloudy, 5, 0));
    fs::remove_file(folder.join("omni_cam/omni_calib.json")).unwrap();
    fs::remove_file(folder.join("sequence.json")).unwrap();
    let out = dir.path().join("seq.mcap");
    // Without a file or flags the ring is estimated from the images (tests/calibrate.rs) ...
    let report = try_ingest(&folder, &out, false).unwrap();
    let ring = report.estimated_ring.expect("estimated");
    assert!((ring.outer_radius - 115.0).abs() <= 3.0, "{ring:?}");
    assert!(Log::open(&out)
        .unwrap()
        .info()
        .unwrap()
        .calibration_estimated
        .is_some());
    // ... but flags win.
    let o = run_omniloc([
        "ingest",
        folder.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--center",
        "160,120",
        "--radii",
        "29,115",
        "--lab",
        "freiburg",
        "--condition",
        "cloudy",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = Log::open(&out).unwrap();
    let info = log.info().unwrap();
    assert_eq!(
        (
            info.calibration.width,
            info.calibration.height,
            info.calibration.outer_radius
        ),
        (320, 240, 115.0)
    );
    assert!(info.calibration_estimated.is_none());
    assert_eq!(
        (info.facts.lab.as_str(), info.facts.condition.as_str()),
        ("freiburg", "cloudy")
    );
    // A ring that does not fit the images (its rim all outside them) is refused, naming the image.
    let o = run_omniloc([
        "ingest",
        folder.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--center",
        "160,120",
        "--radii",
        "29,320",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("beyond the image") && stderr.contains(".jpeg"),
        "{stderr}"
    );
    // ... and the log of the earlier, good run is still there, whole.
    assert_eq!(Log::open(&out).unwrap().info().unwrap().frames, 4);
}

/// COLD's cameras are not synchronised: the omnidirectional images' names differ from the names in
/// places.lst by a few milliseconds. Labels then come from the nearest entry in time.
#[test]
fn labels_match_by_nearest_time_when_names_differ() {
    let dir = tempfile::tempdir().unwrap();
    let folder = render(dir.path(), "seq", &small_sim(9, Condition::Cloudy, 8, 4));
    let places = read_places(&folder.join("localization/places.lst")).unwrap();
    for p in &places {
        let mut shifted = p.image.clone();
        shifted.time.usec = (shifted.time.usec + 7000) % 1_000_000;
        if shifted.time.usec < 7000 {
            shifted.time.sec += 1;
        }
        fs::rename(
            folder.join("omni_cam").join(&p.name),
            folder.join("omni_cam").join(shifted.format()),
        )
        .unwrap();
    }
    let out = dir.path().join("seq.mcap");
    assert_eq!(try_ingest(&folder, &out, false).unwrap().frames, 9);
    let frames: Vec<_> = Log::open(&out)
        .unwrap()
        .frames()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    for (f, p) in frames.iter().zip(&places) {
        assert_eq!(f.room, p.room);
        assert_ne!(f.image_name, p.name);
    }
    // Beyond the tolerance (50 ms by default) an image has no label.
    let err = ingest(
        &[folder],
        &out,
        &IngestParams {
            match_tolerance_s: 0.005,
            ..Default::default()
        }
        .check()
        .unwrap(),
        &omniloc::progress::Silent,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("no room label"), "{err}");
}

/// The images of `log` as a folder of plain names (`img_0001.jpg`, ...) and a pose table written
/// by Python's csv module: image, x, y, heading in degrees, room.
fn image_folder_with_poses(python: &Path, log: &Path, folder: &Path) -> PathBuf {
    fs::create_dir_all(folder).unwrap();
    let mut rows = Vec::new();
    for f in Log::open(log).unwrap().frames().unwrap() {
        let f = f.unwrap();
        let name = format!("img_{:04}.jpg", f.index);
        fs::write(folder.join(&name), &f.jpeg).unwrap();
        rows.push(serde_json::json!([
            name,
            f.pose.x,
            f.pose.y,
            f.pose.heading.to_degrees(),
            f.room
        ]));
    }
    let table = folder.with_extension("csv");
    let rows_json = folder.with_extension("json");
    fs::write(&rows_json, serde_json::to_string(&rows).unwrap()).unwrap();
    run_ok(Command::new(python).args([
        "-c",
        "import csv, json, sys\n\
         rows = json.load(open(sys.argv[1]))\n\
         with open(sys.argv[2], 'w', newline='') as f:\n\
         \x20   w = csv.writer(f)\n\
         \x20   w.writerow(['image', 'x', 'y', 'heading_deg', 'room'])\n\
         \x20   w.writerows(rows)\n",
        s(&rows_json),
        s(&table),
    ]));
    table
}

#[test]
fn a_folder_of_360_images_with_a_pose_table_ingests_maps_and_localizes() {
    let Some(python) = python_with(&["csv", "json"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let equirect = |frames, condition, seed, path_seed| {
        let mut p = small_sim(frames, condition, seed, path_seed);
        p.camera = omniloc::cold::CameraModel::Equirect;
        p.width = 480;
        p.height = 240;
        p
    };
    // The same rendered frames twice: as COLD folders, and as plain folders with a CSV.
    let mut hits = Vec::new();
    let mut logs = Vec::new();
    for (name, params) in [
        ("train", equirect(120, Condition::Cloudy, 1, 0)),
        ("test", equirect(40, Condition::Night, 3, 2)),
    ] {
        let cold = rendered_log(d, &format!("{name}-cold"), &params);
        let folder = d.join(format!("{name}-images"));
        let table = image_folder_with_poses(&python, &cold, &folder);
        let posed = d.join(format!("{name}-posed.mcap"));
        let said = ok(&run_omniloc([
            "ingest",
            s(&folder),
            "--poses",
            s(&table),
            "--camera",
            "equirect",
            "-o",
            s(&posed),
        ]));
        assert!(
            said.contains(&format!("ingested {} frames", params.frames.unwrap())),
            "{said}"
        );
        let info = Log::open(&posed).unwrap().info().unwrap().clone();
        assert_eq!(
            info.calibration.camera,
            omniloc::cold::CameraModel::Equirect
        );
        logs.push((cold, posed));
    }
    for (k, pick) in [0usize, 1].into_iter().enumerate() {
        let of = |i: usize| if pick == 0 { &logs[i].0 } else { &logs[i].1 };
        let map = d.join(format!("map{k}.omap"));
        ok(&run_omniloc(["map", "build", s(of(0)), "-o", s(&map)]));
        let json = d.join(format!("report{k}.json"));
        ok(&run_omniloc([
            "localize",
            s(&map),
            s(of(1)),
            "-o",
            s(&d.join(format!("est{k}.mcap"))),
            "--json",
            s(&json),
        ]));
        let report: serde_json::Value = serde_json::from_slice(&fs::read(&json).unwrap()).unwrap();
        hits.push(report["hit_ratio"].as_f64().unwrap());
    }
    // The pose table loses nothing the COLD names carried (headings through degrees and back).
    assert!(
        hits[0] > 40.0 && (hits[0] - hits[1]).abs() <= 1.0,
        "{hits:?}"
    );
    // A row naming an image the folder lacks is refused, naming the row.
    let table = d.join("train-images.csv");
    let mut text = fs::read_to_string(&table).unwrap();
    text.push_str("img_9999.jpg,0,0,0,corridor\r\n");
    fs::write(&table, text).unwrap();
    let out = d.join("refused.mcap");
    let o = run_omniloc([
        "ingest",
        s(&d.join("train-images")),
        "--poses",
        s(&table),
        "--camera",
        "equirect",
        "-o",
        s(&out),
    ]);
    refused(&o, &["line 122", "img_9999.jpg"]);
    assert!(!out.exists());
}
