//! `omniloc localize` and `omniloc report` on the rendered sample logs: methods, headings,
//! confidence, outputs that real readers open, and refusals.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::*;
use omniloc::localize::Estimate;
use omniloc::sim::Condition;
use omniloc::{Log, Map};

fn map(dir: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.join(format!("map{}.omap", extra.len()));
    let train = sample("train-cloudy.mcap");
    let mut args = vec!["map", "build", s(&train), "-o", s(&out)];
    args.extend_from_slice(extra);
    ok(&run_omniloc(args));
    out
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&fs::read(path).unwrap()).unwrap()
}

fn localize(
    dir: &Path,
    map: &Path,
    method: &str,
    logs: &[&str],
    extra: &[&str],
) -> serde_json::Value {
    let out = dir.join(format!("{method}.mcap"));
    let report = dir.join(format!("{method}.json"));
    let logs: Vec<PathBuf> = logs.iter().map(|l| sample(l)).collect();
    let mut args = vec!["localize".to_string(), s(map).into()];
    args.extend(logs.iter().map(|l| s(l).to_string()));
    args.extend([
        "-o".into(),
        s(&out).into(),
        "--method".into(),
        method.into(),
        "--json".into(),
        s(&report).into(),
    ]);
    args.extend(extra.iter().map(|e| e.to_string()));
    ok(&run_omniloc(args));
    json(&report)
}

#[test]
fn the_hierarchy_finds_rooms_positions_and_headings_and_the_report_is_recomputable() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &[]);
    let est = d.join("est.mcap");
    let csv = d.join("est.csv");
    let rrd = d.join("run.rrd");
    let report = d.join("report.json");
    let out = ok(&run_omniloc([
        "localize",
        s(&m),
        s(&sample("test-cloudy.mcap")),
        "-o",
        s(&est),
        "--csv",
        s(&csv),
        "--rrd",
        s(&rrd),
        "--json",
        s(&report),
    ]));
    assert!(
        out.contains("localized 60 images with hierarchical"),
        "{out}"
    );
    let j = json(&report);
    for key in [
        "hit_ratio",
        "rough_hit_ratio",
        "mean_error_cm",
        "median_error_cm",
        "median_heading_error_deg",
        "ms_per_image",
    ] {
        assert!(!j[key].is_null(), "report lacks {key}: {j}");
    }
    // The calibrated twin's cloudy sample tour: about 80 % (a chance guess among nine rooms is
    // 11 %); headings within 20 degrees for half the images (a guess: 90).
    assert!(j["hit_ratio"].as_f64().unwrap() >= 70.0, "{j}");
    assert!(j["rough_hit_ratio"].as_f64().unwrap() >= 70.0, "{j}");
    assert!(
        j["median_heading_error_deg"].as_f64().unwrap() < 20.0,
        "{j}"
    );
    // The median: a room missed costs metres, and a fifth of the images miss.
    assert!(j["median_error_cm"].as_f64().unwrap() < 100.0, "{j}");
    assert!(j["ms_per_image"]["total"].as_f64().unwrap() > 0.0);
    assert_eq!(fs::read_to_string(&csv).unwrap().lines().count(), 61);
    // The estimates log alone gives the same report.
    let again: serde_json::Value =
        serde_json::from_str(&ok(&run_omniloc(["report", s(&est), "--json"]))).unwrap();
    for key in [
        "hit_ratio",
        "rough_hit_ratio",
        "mean_error_cm",
        "median_heading_error_deg",
        "images",
    ] {
        assert_eq!(again[key], j[key], "{key}");
    }
    let log = Log::open(&est).unwrap();
    assert_eq!(log.info().unwrap().frames, 60);
    let estimates: Vec<Estimate> = log.estimates().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(estimates.len(), 60);
    assert!(estimates.iter().all(|e| e.truth.is_some()
        && e.heading.is_some()
        && e.confidence > 0.0
        && e.confidence <= 1.0));
    if let Some(python) = python_with(&["mcap"]) {
        let check = r#"
import sys, collections
from mcap.reader import make_reader
c = collections.Counter()
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        c[(channel.topic, schema.name)] += 1
print(sorted(c.items()))
"#;
        let out = run_ok(Command::new(python).args(["-c", check, s(&est)]));
        for want in [
            "(('/omniloc/estimate', 'omniloc.Estimate'), 60)",
            "(('/omniloc/estimate/pose', 'foxglove.PoseInFrame'), 60)",
            "(('/ground_truth/pose', 'foxglove.PoseInFrame'), 60)",
        ] {
            assert!(out.contains(want), "{want} not in {out}");
        }
    }
    if let Some(rerun) = rerun_cli() {
        run_ok(Command::new(&rerun).args(["rrd", "verify", s(&rrd)]));
        run_ok(Command::new(&rerun).args(["mcap", "check", s(&est)]));
        let converted = d.join("converted.rrd");
        run_ok(Command::new(&rerun).args(["mcap", "convert", s(&est), "-o", s(&converted)]));
        run_ok(Command::new(&rerun).args(["rrd", "verify", s(&converted)]));
    }
}

#[test]
fn every_method_answers_and_the_hierarchy_keeps_up_with_global_search() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &[]);
    let logs = ["test-cloudy.mcap", "test-night.mcap", "test-sunny.mcap"];
    let hier = localize(d, &m, "hierarchical", &logs, &[]);
    let global = localize(d, &m, "global-nn", &logs, &[]);
    let rep = localize(d, &m, "nearest-representative", &logs, &[]);
    let hit = |j: &serde_json::Value| j["hit_ratio"].as_f64().unwrap();
    // Level with global search, within two of the 180 images (the map's default LDA is chosen
    // on 640x480 sets; on these 320x240 sample tours the two trade a image or two).
    assert!(
        hit(&hier) >= hit(&global) - 100.0 * 2.0 / 180.0,
        "hierarchical {} below global-nn {}",
        hit(&hier),
        hit(&global)
    );
    assert!(
        hit(&hier) >= hit(&rep),
        "hierarchical {} below nearest representative {}",
        hit(&hier),
        hit(&rep)
    );
    assert_eq!(hier["logs"].as_array().unwrap().len(), 3);
    let compass = localize(
        d,
        &m,
        "visual-compass",
        &["test-cloudy.mcap"],
        &["--limit", "12"],
    );
    assert_eq!(compass["images"], 12);
    assert!(
        compass["median_heading_error_deg"].as_f64().unwrap() < 10.0,
        "{compass}"
    );
    assert!(compass["hit_ratio"].as_f64().unwrap() >= 75.0, "{compass}");
}

#[test]
fn confidence_is_calibrated_and_rejects_what_it_should() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &[]);
    // On held-out training images, confidence >= p is right at least p of the time.
    let loaded = Map::load(&m).unwrap();
    for r in &loaded.document().rough.reliability {
        assert!(r.coverage == 0.0 || r.accuracy >= r.min_confidence, "{r:?}");
    }
    let all = localize(d, &m, "hierarchical", &["test-night.mcap"], &[]);
    let strict = localize(
        d,
        &m,
        "global-nn",
        &["test-night.mcap"],
        &["--min-confidence", "0.9"],
    );
    assert!(strict["rejected"].as_u64().unwrap() > 0, "{strict}");
    let coverage = all["coverage"].as_array().unwrap();
    let at = |p: f64| {
        coverage
            .iter()
            .find(|c| (c["min_confidence"].as_f64().unwrap() - p).abs() < 1e-9)
            .unwrap()
    };
    assert!(at(0.9)["coverage"].as_f64().unwrap() < 100.0);
    assert!(at(0.9)["hit_ratio"].as_f64().unwrap() >= at(0.0)["hit_ratio"].as_f64().unwrap());
}

#[test]
fn a_descriptor_log_localizes_like_its_image_log() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &[]);
    let desc = d.join("d.mcap");
    ok(&run_omniloc([
        "describe",
        s(&sample("test-sunny.mcap")),
        "-o",
        s(&desc),
    ]));
    let from_images = localize(d, &m, "hierarchical", &["test-sunny.mcap"], &[]);
    let out = d.join("from-desc.mcap");
    let report = d.join("from-desc.json");
    ok(&run_omniloc([
        "localize",
        s(&m),
        s(&desc),
        "-o",
        s(&out),
        "--json",
        s(&report),
    ]));
    let j = json(&report);
    assert_eq!(j["hit_ratio"], from_images["hit_ratio"]);
    assert_eq!(j["mean_error_cm"], from_images["mean_error_cm"]);
    assert!(
        j["median_heading_error_deg"].is_null(),
        "descriptors carry no heading: {j}"
    );
}

#[test]
fn what_cannot_be_localized_is_refused_and_leaves_no_estimates() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &[]);
    let out = d.join("est.mcap");
    let case = |args: Vec<&str>, wants: &[&str]| {
        refused(&run_omniloc(args), wants);
        assert!(!out.exists(), "a refused run left {}", out.display());
    };
    let night = sample("test-night.mcap");
    // Another camera: a log rendered at another image size.
    let mut params = small_sim(3, Condition::Cloudy, 1, 0);
    params.width = 160;
    params.height = 120;
    let small = rendered_log(d, "small", &params);
    case(
        vec!["localize", s(&m), s(&small), "-o", s(&out)],
        &["small.mcap", "another camera", "--allow-other-camera"],
    );
    let o = run_omniloc([
        "localize",
        s(&m),
        s(&small),
        "-o",
        s(&out),
        "--allow-other-camera",
    ]);
    assert!(
        o.status.success() && String::from_utf8_lossy(&o.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    fs::remove_file(&out).unwrap();
    // A descriptor log of another configuration.
    let other = d.join("other.mcap");
    ok(&run_omniloc([
        "describe",
        s(&night),
        "--hog-cells",
        "16",
        "-o",
        s(&other),
    ]));
    case(
        vec!["localize", s(&m), s(&other), "-o", s(&out)],
        &["other.mcap", "another descriptor configuration"],
    );
    // Not a map; a map without panoramas for the compass; an unknown method; an impossible threshold.
    case(
        vec!["localize", s(&night), s(&night), "-o", s(&out)],
        &["test-night.mcap", "not an omniloc map"],
    );
    let bare = map(d, &["--no-panoramas"]);
    case(
        vec![
            "localize",
            s(&bare),
            s(&night),
            "-o",
            s(&out),
            "--method",
            "visual-compass",
        ],
        &["panoramas"],
    );
    case(
        vec![
            "localize",
            s(&m),
            s(&night),
            "-o",
            s(&out),
            "--method",
            "sonar",
        ],
        &["sonar"],
    );
    case(
        vec![
            "localize",
            s(&m),
            s(&night),
            "-o",
            s(&out),
            "--min-confidence",
            "2",
        ],
        &["--min-confidence 2"],
    );
    // Without panoramas the map still gives headings.
    let j = localize(d, &bare, "hierarchical", &["test-cloudy.mcap"], &[]);
    assert!(
        j["median_heading_error_deg"].as_f64().unwrap() < 20.0,
        "{j}"
    );
    assert!(fs::metadata(&bare).unwrap().len() < fs::metadata(&m).unwrap().len());
}

/// The report JSON without the timings (each run measures its own).
fn without_timings(mut v: serde_json::Value) -> serde_json::Value {
    match &mut v {
        serde_json::Value::Object(m) => {
            m.remove("ms_per_image");
            for x in m.values_mut() {
                *x = without_timings(x.take());
            }
        }
        serde_json::Value::Array(a) => {
            for x in a.iter_mut() {
                *x = without_timings(x.take());
            }
        }
        _ => {}
    }
    v
}

#[test]
fn shards_run_as_schedulers_run_them_merge_into_one_runs_report() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &[]);
    let tests: Vec<PathBuf> = ["test-cloudy.mcap", "test-night.mcap", "test-sunny.mcap"]
        .iter()
        .map(|t| sample(t))
        .collect();
    let manifest = d.join("inputs.txt");
    fs::write(
        &manifest,
        format!(
            "# the three test tours\n{}\n\n",
            tests.iter().map(|t| s(t)).collect::<Vec<_>>().join("\n")
        ),
    )
    .unwrap();
    // One run over all.
    let all = d.join("all.mcap");
    ok(&run_omniloc([
        "localize",
        s(&m),
        "--manifest",
        s(&manifest),
        "-o",
        s(&all),
    ]));
    let one: serde_json::Value =
        serde_json::from_str(&ok(&run_omniloc(["report", s(&all), "--json"]))).unwrap();
    // A Slurm job array of two and a Kubernetes Indexed Job of three, as their schedulers start
    // them: the index in the environment, the command the same for every task.
    let bin = env!("CARGO_BIN_EXE_omniloc");
    for (var, count, out) in [
        ("SLURM_ARRAY_TASK_ID", 2, "slurm"),
        ("JOB_COMPLETION_INDEX", 3, "k8s"),
    ] {
        let out_dir = d.join(out);
        for i in 0..count {
            let script = format!(
                "\"{bin}\" localize \"{}\" --manifest \"{}\" --shard ${var}/{count} --out-dir \"{}\"",
                s(&m),
                s(&manifest),
                s(&out_dir)
            );
            let o = Command::new("sh")
                .args(["-c", &script])
                .env(var, i.to_string())
                .output()
                .unwrap();
            ok(&o);
        }
        let merged: serde_json::Value =
            serde_json::from_str(&ok(&run_omniloc(["report", s(&out_dir), "--json"]))).unwrap();
        assert_eq!(
            without_timings(merged),
            without_timings(one.clone()),
            "{out}"
        );
        // Again with --skip-existing: nothing to do, the same report.
        let again = ok(&run_omniloc([
            "localize",
            s(&m),
            "--manifest",
            s(&manifest),
            "--out-dir",
            s(&out_dir),
            "--skip-existing",
        ]));
        assert!(
            again.contains("3 inputs: 0 done now, 3 done already, 0 failed"),
            "{again}"
        );
    }
    // A damaged input fails once with the bad-input status, is named, and the others complete.
    let bytes = fs::read(&tests[1]).unwrap();
    let damaged = d.join("damaged.mcap");
    fs::write(&damaged, &bytes[..bytes.len() / 2]).unwrap();
    let out_dir = d.join("with-damage");
    let o = run_omniloc([
        "localize",
        s(&m),
        s(&tests[0]),
        s(&damaged),
        s(&tests[2]),
        "--out-dir",
        s(&out_dir),
    ]);
    assert_eq!(
        o.status.code(),
        Some(65),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout)
        .contains("3 inputs: 2 done now, 0 done already, 1 failed"));
    let record: serde_json::Value = json(&out_dir.join("damaged.failed.json"));
    assert_eq!(record["failure"], "bad-input");
    assert!(
        record["error"].as_str().unwrap().contains("damaged.mcap"),
        "{record}"
    );
    let o = run_omniloc(["report", s(&out_dir)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("failed:") && err.contains("damaged.mcap"),
        "{err}"
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("test-sunny"));
    // Refused shapes: a shard out of range, two inputs of one name.
    refused(
        &run_omniloc([
            "localize",
            s(&m),
            s(&tests[0]),
            "--shard",
            "2/2",
            "--out-dir",
            s(&out_dir),
        ]),
        &["shard \"2/2\""],
    );
    let copy = d.join("again");
    fs::create_dir_all(&copy).unwrap();
    fs::copy(&tests[0], copy.join("test-cloudy.mcap")).unwrap();
    refused(
        &run_omniloc([
            "localize",
            s(&m),
            s(&tests[0]),
            s(&copy.join("test-cloudy.mcap")),
            "--out-dir",
            s(&out_dir),
        ]),
        &["would both write", "test-cloudy.estimates.mcap"],
    );
}

#[test]
fn the_kubernetes_recipe_runs_as_written_and_describe_shards_alike() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    fs::create_dir_all(&data).unwrap();
    let m = map(dir.path(), &[]);
    fs::copy(&m, data.join("building.omap")).unwrap();
    let mut list = String::new();
    for t in ["test-cloudy.mcap", "test-night.mcap", "test-sunny.mcap"] {
        fs::copy(sample(t), data.join(t)).unwrap();
        list += &format!("{t}\n");
    }
    fs::write(data.join("week-48.txt"), list).unwrap();
    // The manifest in docs/, its command run for every index as the pods would, /data here.
    let yaml =
        fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/k8s-indexed-job.yaml"))
            .unwrap();
    let job: serde_yaml_ng::Value = serde_yaml_ng::from_str(&yaml).unwrap();
    assert_eq!(job["spec"]["completionMode"], "Indexed");
    let completions = job["spec"]["completions"].as_u64().unwrap();
    let container = &job["spec"]["template"]["spec"]["containers"][0];
    let command = container["args"][0]
        .as_str()
        .unwrap()
        .replace("/data", s(&data));
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_omniloc"))
        .parent()
        .unwrap()
        .to_path_buf();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    for i in 0..completions {
        let o = Command::new("sh")
            .args(["-c", &command])
            .env("JOB_COMPLETION_INDEX", i.to_string())
            .env("PATH", &path)
            .output()
            .unwrap();
        ok(&o);
    }
    let merged = ok(&run_omniloc(["report", s(&data.join("estimates"))]));
    for t in ["test-cloudy", "test-night", "test-sunny"] {
        assert!(merged.contains(t), "{merged}");
    }
    // The failure policy: 65 fails the index, 75 is retried.
    let rules = job["spec"]["podFailurePolicy"]["rules"]
        .as_sequence()
        .unwrap();
    assert_eq!(rules[0]["onExitCodes"]["values"][0], 65);
    assert_eq!(rules[1]["onExitCodes"]["values"][0], 75);

    // describe in shards: the same descriptor logs as one describe per log.
    let out = dir.path().join("descriptors");
    for i in 0..2 {
        ok(&run_omniloc([
            "describe",
            "--manifest",
            s(&data.join("week-48.txt")),
            "--shard",
            &format!("{i}/2"),
            "--out-dir",
            s(&out),
        ]));
    }
    let single = dir.path().join("night.mcap");
    ok(&run_omniloc([
        "describe",
        s(&data.join("test-night.mcap")),
        "-o",
        s(&single),
    ]));
    let read = |p: &Path| -> Vec<Vec<f32>> {
        Log::open(p)
            .unwrap()
            .descriptors()
            .unwrap()
            .map(|r| r.unwrap().values)
            .collect()
    };
    assert_eq!(
        read(&out.join("test-night.descriptors.mcap")),
        read(&single)
    );
    let again = ok(&run_omniloc([
        "describe",
        "--manifest",
        s(&data.join("week-48.txt")),
        "--out-dir",
        s(&out),
        "--skip-existing",
    ]));
    assert!(
        again.contains("3 inputs: 0 done now, 3 done already"),
        "{again}"
    );
    refused(
        &run_omniloc([
            "describe",
            s(&sample("test-night.mcap")),
            s(&sample("test-sunny.mcap")),
            "-o",
            s(&single),
        ]),
        &["--out-dir"],
    );
}

/// The method's protocol tests a training run on its own other images: `localize
/// --skip-map-images` passes over the images the map holds (by name), from an image log or a
/// descriptor log alike, and localizes every other one.
#[test]
fn the_rest_of_a_training_run_is_its_own_test_set() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d, &["--descriptor", "gist", "--thin", "0.3"]);
    let in_map: std::collections::HashSet<String> = Map::load(&m)
        .unwrap()
        .document()
        .image_names
        .iter()
        .cloned()
        .collect();
    let train = sample("train-cloudy.mcap");
    let frames = Log::open(&train).unwrap().info().unwrap().frames;
    // The sample tour's 200 frames are spread over the whole tour, most 0.3 m or more apart.
    assert!(
        in_map.len() > 50 && in_map.len() < frames,
        "{} of {frames}",
        in_map.len()
    );
    let desc = d.join("train-gist.mcap");
    ok(&run_omniloc([
        "describe",
        s(&train),
        "--descriptor",
        "gist",
        "-o",
        s(&desc),
    ]));
    for (input, skip) in [(&train, true), (&desc, true), (&train, false)] {
        let (csv, est) = (d.join("e.csv"), d.join("e.mcap"));
        let mut args = vec!["localize", s(&m), s(input), "-o", s(&est), "--csv", s(&csv)];
        if skip {
            args.push("--skip-map-images");
        }
        ok(&run_omniloc(args));
        let text = fs::read_to_string(&csv).unwrap();
        let names: Vec<&str> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap())
            .collect();
        let kept = names.iter().filter(|n| in_map.contains(**n)).count();
        if skip {
            assert_eq!(kept, 0, "{}: a map image was localized", input.display());
            assert_eq!(names.len(), frames - in_map.len(), "{}", input.display());
        } else {
            assert_eq!(kept, in_map.len());
            assert_eq!(names.len(), frames);
        }
    }
}
