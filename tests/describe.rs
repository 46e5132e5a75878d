//! Unwarp, HOG, gist and CNN descriptors on rendered images; the describe command's outputs.

use std::fs;
use std::path::Path;
use std::process::Command;

use crate::common::*;
use omniloc::cold::{Calibration, Pose2};
use omniloc::descriptor::{
    cnn::tiny_network, CnnParams, DescriptorConfig, DescriptorKind, GistParams, HogParams,
};
use omniloc::image::{decode_grey, Panorama, PanoramaSize, Unwarper};
use omniloc::sim::render::expose;
use omniloc::sim::{build_scene, Condition, Renderer};
use omniloc::Log;

fn rendered_panorama(heading: f64, size: PanoramaSize) -> Panorama {
    rendered_panorama_at(14.5, 3.2, heading, size)
}

fn rendered_panorama_at(x: f64, y: f64, heading: f64, size: PanoramaSize) -> Panorama {
    let scene = build_scene(&small_sim(4, Condition::Cloudy, 0, 0).check().unwrap()).unwrap();
    let calib = Calibration::centred(640, 480);
    let f = Renderer::new(&scene, calib, Condition::Cloudy, 5).render_clean(
        &Pose2 { x, y, heading },
        0.0,
        0.0,
    );
    let img = expose(&f.rgb, 640, 480, 0.0, None);
    Unwarper::new(&calib, size).unwrap().unwarp(&img).unwrap()
}

fn mean_abs(a: &Panorama, b: &Panorama) -> f32 {
    a.data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| (x - y).abs())
        .sum::<f32>()
        / a.data.len() as f32
}

#[test]
fn turning_the_robot_shifts_the_panorama() {
    let size = PanoramaSize {
        rows: 64,
        columns: 256,
    };
    let k = 40;
    let turn = 2.0 * std::f64::consts::PI * k as f64 / size.columns as f64;
    let a = rendered_panorama(0.3, size);
    let b = rendered_panorama(0.3 + turn, size);
    // Turning left by k columns moves the content k columns to the left (towards column 0).
    let aligned = mean_abs(&b, &a.shifted(-k));
    let unaligned = mean_abs(&b, &a);
    let wrong = mean_abs(&b, &a.shifted(k));
    assert!(aligned < 0.03, "aligned difference {aligned}");
    assert!(
        aligned * 5.0 < unaligned && aligned * 5.0 < wrong,
        "{aligned} {unaligned} {wrong}"
    );
    // Band descriptors hardly care about the heading: turning moves them far less than a step
    // of 1.5 m across the same room does.
    let elsewhere = rendered_panorama_at(16.0, 3.6, 0.3, size);
    for kind in [
        DescriptorKind::Hog(HogParams::default()),
        DescriptorKind::Gist(GistParams {
            blocks: 8,
            ..GistParams::default()
        }),
    ] {
        let d = DescriptorConfig::new(size, kind).build().unwrap();
        let (da, db, dc) = (
            d.describe(&a).unwrap(),
            d.describe(&b).unwrap(),
            d.describe(&elsewhere).unwrap(),
        );
        let dist = |u: &[f32], v: &[f32]| {
            u.iter()
                .zip(v)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f32>()
                .sqrt()
        };
        let (turned, moved) = (dist(&da, &db), dist(&da, &dc));
        assert!(
            turned < 0.5 * moved,
            "turning moved the descriptor by {turned}, a 1.5 m step by {moved}"
        );
    }
}

#[test]
fn descriptors_have_the_stated_lengths_and_unit_norm() {
    let size = PanoramaSize::default();
    let p = rendered_panorama(1.0, size);
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("tiny.onnx");
    fs::write(&model, tiny_network(64, 64)).unwrap();
    let cnn = CnnParams {
        input_width: 64,
        input_height: 64,
        ..CnnParams::new(model.to_str().unwrap(), "fc7")
    };
    for (kind, len) in [
        (
            DescriptorKind::Hog(HogParams {
                cells: 8,
                bins: 12,
                normalise_cells: true,
                prefilter_radius: 0,
                smoothing: 1,
            }),
            96,
        ),
        (
            DescriptorKind::Gist(GistParams {
                orientations: 4,
                scales: 3,
                blocks: 8,
                frequency: 0.2,
                prefilter_radius: 6,
            }),
            96,
        ),
        (DescriptorKind::Cnn(cnn), 32),
    ] {
        let d = DescriptorConfig::new(size, kind.clone()).build().unwrap();
        let v = d.describe(&p).unwrap();
        assert_eq!((v.len(), d.len()), (len, len), "{kind:?}");
        let norm: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-4, "{kind:?}: norm {norm}");
        assert!(v.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn bad_models_and_calibrations_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let size = PanoramaSize::default();
    let model = dir.path().join("tiny.onnx");
    fs::write(&model, tiny_network(64, 64)).unwrap();
    let cnn = |m: &std::path::Path, layer: &str, w: usize, ch: usize| {
        DescriptorConfig::new(
            size,
            DescriptorKind::Cnn(CnnParams {
                input_width: w,
                input_height: w,
                channels: ch,
                mean: vec![0.5; ch],
                std: vec![0.25; ch],
                ..CnnParams::new(m.to_str().unwrap(), layer)
            }),
        )
        .build()
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default()
    };
    let e = cnn(&model, "fc6", 64, 3);
    assert!(
        e.contains("no layer named \"fc6\"") && e.contains("fc7") && e.contains("conv1"),
        "{e}"
    );
    let junk = dir.path().join("junk.onnx");
    fs::write(&junk, b"definitely not protobuf \xff\xfe").unwrap();
    let e = cnn(&junk, "fc7", 64, 3);
    assert!(
        e.contains("junk.onnx") && e.contains("not a readable ONNX model"),
        "{e}"
    );
    let e = cnn(&model, "fc7", 64, 2);
    assert!(e.contains("refuses input shape"), "{e}");
    // A rim mostly outside the image (one cut by the frame is a ring: tests/calibrate.rs).
    let mut calib = Calibration::centred(640, 480);
    calib.outer_radius = 460.0;
    assert!(Unwarper::new(&calib, size)
        .unwrap_err()
        .to_string()
        .contains("beyond the image"));
    calib = Calibration::centred(640, 480);
    calib.center_y = -5.0;
    assert!(Unwarper::new(&calib, size)
        .unwrap_err()
        .to_string()
        .contains("outside"));
    assert!(DescriptorConfig::new(
        size,
        DescriptorKind::Hog(HogParams {
            cells: 0,
            bins: 8,
            normalise_cells: true,
            prefilter_radius: 0,
            smoothing: 0
        })
    )
    .build()
    .is_err());
    assert!(DescriptorConfig::new(
        size,
        DescriptorKind::Gist(GistParams {
            scales: 9,
            ..GistParams::default()
        })
    )
    .build()
    .is_err());
}

#[test]
fn describe_writes_mcap_npy_csv_and_rrd_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let log = rendered_log(dir.path(), "seq", &small_sim(12, Condition::Cloudy, 1, 0));
    let d = dir.path();
    let run = |out: &str, npy: &str, extra: &[&str]| {
        let o = omniloc()
            .args([
                "describe",
                log.to_str().unwrap(),
                "--descriptor",
                "gist",
                "-o",
            ])
            .arg(d.join(out))
            .arg("--npy")
            .arg(d.join(npy))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("a.mcap", "a", &["--rrd", d.join("a.rrd").to_str().unwrap()]);
    run("b.mcap", "b", &[]);
    let npy = fs::read(d.join("a.npy")).unwrap();
    assert_eq!(
        npy,
        fs::read(d.join("b.npy")).unwrap(),
        "npy differs between runs"
    );
    assert_eq!(
        fs::read(d.join("a.mcap")).unwrap(),
        fs::read(d.join("b.mcap")).unwrap(),
        "descriptor log differs between runs"
    );
    assert_eq!(&npy[..6], b"\x93NUMPY");
    let header =
        String::from_utf8_lossy(&npy[10..10 + u16::from_le_bytes([npy[8], npy[9]]) as usize])
            .to_string();
    let len = GistParams::default().orientations
        * GistParams::default().scales
        * GistParams::default().blocks;
    assert!(
        header.contains(&format!("'shape': (12, {len})")),
        "{header}"
    );
    let csv = fs::read_to_string(d.join("a.csv")).unwrap();
    assert_eq!(csv.lines().count(), 13);
    assert!(csv.starts_with("name,timestamp,x,y,heading,room,truth\n"));
    // Every image of a COLD folder has ground truth.
    assert!(csv.lines().skip(1).all(|l| l.ends_with(",true")), "{csv}");
    let frames: Vec<_> = Log::open(&log)
        .unwrap()
        .frames()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let desc = Log::open(&d.join("a.mcap")).unwrap();
    assert!(desc
        .descriptor_config()
        .unwrap()
        .contains("\"kind\":\"gist\""));
    let records: Vec<_> = desc
        .descriptors()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(records.len(), 12);
    for (r, f) in records.iter().zip(&frames) {
        assert_eq!(r.timestamp.nanos(), f.time.nanos());
        assert_eq!(r.image_name, f.image_name);
        assert_eq!(r.values.len(), len);
        // Recomputing one image gives the stored values.
        let p = Unwarper::new(
            &Log::open(&log).unwrap().info().unwrap().calibration,
            PanoramaSize::default(),
        )
        .unwrap()
        .unwarp_grey(&decode_grey(&f.jpeg).unwrap())
        .unwrap();
        let again = DescriptorConfig::new(
            PanoramaSize::default(),
            DescriptorKind::Gist(GistParams::default()),
        )
        .build()
        .unwrap()
        .describe(&p)
        .unwrap();
        assert_eq!(again, r.values);
    }
    if let Some(rerun) = rerun_cli() {
        run_ok(Command::new(rerun).args(["rrd", "verify", d.join("a.rrd").to_str().unwrap()]));
    }
    if let Some(python) = python_with(&["numpy"]) {
        let out = run_ok(Command::new(python).args(["-c", "import sys,numpy; a=numpy.load(sys.argv[1]); print(a.shape, a.dtype, float((a*a).sum(1).mean()))", d.join("a.npy").to_str().unwrap()]));
        assert!(
            out.contains(&format!("(12, {len}) float32 1.0"))
                || out.contains(&format!("(12, {len}) float32 0.99")),
            "{out}"
        );
    }
}

#[test]
fn describe_refuses_an_image_log_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let log = rendered_log(dir.path(), "seq", &small_sim(3, Condition::Cloudy, 1, 0));
    // A descriptor log is not an image log.
    let d = dir.path().join("d.mcap");
    let o = run_omniloc(["describe", log.to_str().unwrap(), "-o", d.to_str().unwrap()]);
    assert!(o.status.success());
    let o = run_omniloc([
        "describe",
        d.to_str().unwrap(),
        "-o",
        dir.path().join("e.mcap").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("/omni/image") && err.contains("d.mcap"),
        "{err}"
    );
    assert!(!dir.path().join("e.mcap").exists());
}

#[test]
fn a_grey_camera_localizes_and_tracks_as_its_colour_twin() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The sample logs' recipe (sample-logs/regenerate.sh), rendered by a monochrome camera.
    let render = |name: &str, condition: &str, seed: &str, path_seed: &str, frames: &str| {
        let folder = d.join(name);
        // The sample logs' settings (sample-logs/regenerate.sh), their profile included.
        let grey = [
            "--size",
            "320x240",
            "--quality",
            "80",
            "--profile",
            "cold-v1",
            "--grey",
        ];
        simulate_cmd(&folder, condition, seed, path_seed, frames, &grey);
        let first = omniloc::cold::jpeg_files(&folder.join("omni_cam")).unwrap()[0].clone();
        let header = omniloc::image::check_jpeg(&fs::read(first).unwrap()).unwrap();
        assert_eq!(header.components, 1, "{name}: grey JPEGs");
        let log = d.join(format!("{name}.mcap"));
        ok(&run_omniloc(["ingest", s(&folder), "-o", s(&log)]));
        log
    };
    let train = render("train-cloudy", "cloudy", "1", "0", "200");
    let grey_map = d.join("grey.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&train),
        "-o",
        s(&grey_map),
    ]));
    let colour_map = d.join("colour.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&sample("train-cloudy.mcap")),
        "-o",
        s(&colour_map),
    ]));
    let hit = |map: &Path, log: &Path, tag: &str, extra: &[&str]| {
        let json = d.join(format!("{tag}.json"));
        let est = d.join(format!("{tag}.mcap"));
        let mut args = vec![
            "localize",
            s(map),
            s(log),
            "-o",
            s(&est),
            "--json",
            s(&json),
        ];
        args.extend_from_slice(extra);
        ok(&run_omniloc(args));
        let v: serde_json::Value = serde_json::from_slice(&fs::read(&json).unwrap()).unwrap();
        v["hit_ratio"].as_f64().unwrap()
    };
    for (name, condition, seed, path_seed) in [
        ("test-cloudy", "cloudy", "2", "1"),
        ("test-night", "night", "3", "2"),
        ("test-sunny", "sunny", "4", "3"),
    ] {
        let grey = render(name, condition, seed, path_seed, "60");
        let colour = sample(&format!("{name}.mcap"));
        for (tag, extra) in [("single", &[][..]), ("tracked", &["--track"][..])] {
            let (g, c) = (
                hit(&grey_map, &grey, &format!("{name}-{tag}-grey"), extra),
                hit(&colour_map, &colour, &format!("{name}-{tag}-colour"), extra),
            );
            assert!(
                (g - c).abs() <= 2.0,
                "{name} {tag}: grey {g:.1} %, colour {c:.1} %"
            );
        }
    }
    // Gist reads grey too.
    let out = d.join("gist.mcap");
    ok(&run_omniloc([
        "describe",
        s(&train),
        "--descriptor",
        "gist",
        "-o",
        s(&out),
    ]));
    assert_eq!(Log::open(&out).unwrap().descriptors().unwrap().count(), 200);
}
