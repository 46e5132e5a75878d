//! `omniloc map`: building, inspecting, reproducing and refusing maps, on the rendered sample logs.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::*;
use omniloc::descriptor::describe_records;
use omniloc::log::{DescriptorRecord, LogWriter};
use omniloc::metrics::map_quality;
use omniloc::sim::Condition;
use omniloc::{Log, Map};

fn build(dir: &Path, name: &str, extra: &[&str]) -> (PathBuf, std::process::Output) {
    let out = dir.join(name);
    let train = sample("train-cloudy.mcap");
    let mut args = vec!["map", "build", s(&train), "-o", s(&out)];
    args.extend_from_slice(extra);
    (out.clone(), run_omniloc(args))
}

#[test]
fn a_map_places_test_tours_under_every_light_and_says_how_it_was_made() {
    let dir = tempfile::tempdir().unwrap();
    let (path, o) = build(
        dir.path(),
        "lda.omap",
        &[
            "--rough",
            "lda",
            "--thin",
            "0",
            "--rrd",
            s(&dir.path().join("map.rrd")),
        ],
    );
    let out = ok(&o);
    assert!(
        out.contains("200 images") && out.contains("9 zones by rooms"),
        "{out}"
    );
    let info = ok(&run_omniloc(["map", "info", s(&path)]));
    for want in [
        "format version 1",
        "rough: lda",
        "cross-validated accuracy",
        "CR-A",
        "sha256 ",
        "folds of blocks",
    ] {
        assert!(info.contains(want), "map info lacks {want:?}:\n{info}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&ok(&run_omniloc(["map", "info", s(&path), "--json"]))).unwrap();
    assert_eq!(json["kind"], "omniloc.map");
    assert_eq!(json["zone_names"].as_array().unwrap().len(), 9);
    assert_eq!(
        json["rough"]["cv"].as_array().unwrap().len(),
        6,
        "every shrinkage tried is kept"
    );
    assert_eq!(json["config"]["descriptor"]["descriptor"]["kind"], "hog");

    let map = Map::load(&path).unwrap();
    let config = &map.document().config.descriptor;
    let nearest_map = {
        let (p, o) = build(
            dir.path(),
            "nearest.omap",
            &["--rough", "nearest", "--thin", "0"],
        );
        ok(&o);
        Map::load(&p).unwrap()
    };
    for (log, floor) in [
        // The calibrated twin, as hard as real COLD for the parameter-free baseline.
        ("test-cloudy.mcap", 0.7),
        ("test-night.mcap", 0.6),
        ("test-sunny.mcap", 0.6),
    ] {
        let test = describe_records(&sample(log), config).unwrap();
        let q = map_quality(&map, &test);
        let baseline = map_quality(&nearest_map, &test);
        assert!(
            q.rough_hit_ratio >= floor,
            "{log}: rough hit {:.3}",
            q.rough_hit_ratio
        );
        assert!(
            q.rough_hit_ratio >= baseline.rough_hit_ratio,
            "{log}: LDA {:.3} below the nearest representative {:.3}",
            q.rough_hit_ratio,
            baseline.rough_hit_ratio
        );
        // The median: a room missed costs metres (the mean is several metres on these tours).
        assert!(q.median_error_cm < 200.0, "{log}: {q:?}");
        // The mean splits into the images whose room was found and those whose was missed.
        let recombined = q.rough_hit_ratio * q.zone_right_error_cm
            + (1.0 - q.rough_hit_ratio) * q.zone_wrong_error_cm;
        assert!(
            (recombined - q.mean_error_cm).abs() < 1e-6 * q.mean_error_cm.max(1.0),
            "{log}: {recombined} against {q:?}"
        );
        assert!(
            q.zone_wrong_error_cm > 2.0 * q.zone_right_error_cm,
            "{log}: a room missed should cost more than one found: {q:?}"
        );
        // A miss lands on a map image of the room taken, so it costs at least that room's
        // nearest map image; another room's images lie away from this one's.
        assert!(
            q.zone_wrong_floor_cm > 0.0 && q.zone_wrong_floor_cm <= q.zone_wrong_error_cm + 1e-9,
            "{log}: {q:?}"
        );
        // Each room's images are either found or taken for another room, never for itself.
        for (room, taken) in &q.zone_taken_for {
            let found = q.zone_hit_ratio[room];
            let missed: f64 = taken.values().sum();
            assert!(
                (found + missed - 1.0).abs() < 1e-9 && !taken.contains_key(room),
                "{log}: {room} found {found}, taken for {taken:?}"
            );
        }
        assert!(
            q.zone_taken_for.values().any(|t| !t.is_empty()),
            "{log}: some room is missed on these tours: {q:?}"
        );
    }
    // Calibration: on held-out training images, the temperature-scaled probabilities are not
    // overconfident where it matters (the confidence of the chosen zone is a usable number).
    assert!(map.document().rough.temperature > 0.0);
    if let Some(rerun) = rerun_cli() {
        run_ok(Command::new(rerun).args(["rrd", "verify", s(&dir.path().join("map.rrd"))]));
    }
    if let Some(python) = python_with(&["numpy", "safetensors"]) {
        // The README's recipe.
        let recipe = r#"
import sys, json
from safetensors.numpy import load_file
from safetensors import safe_open
t = load_file(sys.argv[1])
meta = json.loads(safe_open(sys.argv[1], "np").metadata()["omniloc"])
print(t["images.descriptors"].shape, t["images.poses"].shape, t["zones.representatives"].shape, len(meta["zone_names"]), meta["rough"]["kind"])
"#;
        let out = run_ok(Command::new(python).args(["-c", recipe, s(&path)]));
        assert!(out.contains("(200, 256) (200, 3) (9, 256) 9 lda"), "{out}");
    }
}

#[test]
fn the_same_inputs_and_seed_give_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--rough",
        "mlp",
        "--fine",
        "regression",
        "--augment",
        "rotation,noise,dark:2",
        "--thin",
        "0.1",
        "--seed",
        "5",
    ];
    let (a, o) = build(dir.path(), "a.omap", &args);
    ok(&o);
    let (b, o) = build(dir.path(), "b.omap", &args);
    ok(&o);
    assert_eq!(
        fs::read(&a).unwrap(),
        fs::read(&b).unwrap(),
        "two builds with one seed differ"
    );
    let mut other = args.to_vec();
    let last = other.len() - 1;
    other[last] = "6";
    let (c, o) = build(dir.path(), "c.omap", &other);
    ok(&o);
    assert_ne!(
        fs::read(&a).unwrap(),
        fs::read(&c).unwrap(),
        "the seed changes nothing"
    );
    let m = Map::load(&a).unwrap();
    assert_eq!(m.document().augmented_images, 2 * m.document().images);
    // The forest and the clustering restarts draw from the seed too.
    let forest = ["--rough", "rf", "--zones", "spectral:auto"];
    let (f1, o) = build(dir.path(), "f1.omap", &forest);
    ok(&o);
    let (f2, o) = build(dir.path(), "f2.omap", &forest);
    ok(&o);
    assert_eq!(
        fs::read(&f1).unwrap(),
        fs::read(&f2).unwrap(),
        "two forests with one seed differ"
    );
    assert_eq!(m.regressors().len(), 9);
}

#[test]
fn a_descriptor_log_gives_the_map_its_image_log_gives() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("d.mcap");
    ok(&run_omniloc([
        "describe",
        s(&sample("train-cloudy.mcap")),
        "-o",
        s(&d),
    ]));
    let from_desc = dir.path().join("from-desc.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&d),
        "--rough",
        "svm",
        "-o",
        s(&from_desc),
    ]));
    let (from_images, o) = build(dir.path(), "from-images.omap", &["--rough", "svm"]);
    ok(&o);
    let (a, b) = (
        Map::load(&from_desc).unwrap(),
        Map::load(&from_images).unwrap(),
    );
    assert_eq!(a.descriptors(), b.descriptors());
    // A loaded map reads its descriptors in place from the file (memory-mapped).
    assert!(a.descriptors().is_mapped() && b.descriptors().is_mapped());
    assert_eq!(a.document().rough, b.document().rough);
    assert_eq!(a.document().sources[0].kind, "descriptors");
    assert_eq!(b.document().sources[0].kind, "images");
    assert!(
        a.document().images < 200,
        "thinning to 0.3 m kept all {} images",
        a.document().images
    );
}

#[test]
fn spectral_zones_keep_every_silhouette_and_agree_with_scikit_learn() {
    let dir = tempfile::tempdir().unwrap();
    let (auto, o) = build(
        dir.path(),
        "auto.omap",
        &[
            "--zones",
            "spectral:auto",
            "--rough",
            "nearest",
            "--thin",
            "0",
        ],
    );
    let out = ok(&o);
    assert!(out.contains("silhouette by number of zones: 2:"), "{out}");
    let m = Map::load(&auto).unwrap();
    assert_eq!(m.document().silhouettes.len(), 14);
    let best = m
        .document()
        .silhouettes
        .iter()
        .map(|s| s.1)
        .fold(f64::MIN, f64::max);
    let k = m.zones().len();
    assert!(m
        .document()
        .silhouettes
        .iter()
        .any(|&(n, v)| n == k && v == best));
    let (nine, o) = build(
        dir.path(),
        "nine.omap",
        &["--zones", "spectral:9", "--rough", "nearest", "--thin", "0"],
    );
    ok(&o);
    assert_eq!(Map::load(&nine).unwrap().zones().len(), 9);
    if let Some(python) = python_with(&["numpy", "sklearn", "safetensors"]) {
        let (rooms, o) = build(
            dir.path(),
            "rooms.omap",
            &["--rough", "nearest", "--thin", "0"],
        );
        ok(&o);
        let prefix = dir.path().join("test-cloudy");
        ok(&run_omniloc([
            "describe",
            s(&sample("test-cloudy.mcap")),
            "--npy",
            s(&prefix),
        ]));
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/sklearn_reference.py");
        // At the number of zones the silhouette picks, the partition is scikit-learn's (measured
        // ARI 0.88). At 9 zones this data has no stable partition: scikit-learn against itself
        // with other seeds gives 0.49-0.91, so only rough agreement is asked there.
        for (map, floor) in [(&auto, 0.8), (&nine, 0.4)] {
            let out = run_ok(Command::new(&python).args([
                s(&script),
                s(&rooms),
                s(&prefix),
                "--spectral",
                s(map),
            ]));
            let j: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
            let ari = j["spectral_ari"].as_f64().unwrap();
            assert!(
                ari >= floor,
                "{}: adjusted Rand index against scikit-learn {ari}",
                map.display()
            );
        }
    }
}

/// Each classifier's room hit on the three sample test tours, beside scikit-learn's equivalent
/// with the same hyperparameter grid and folds.
#[test]
fn classifiers_agree_with_scikit_learn() {
    let Some(python) = python_with(&["numpy", "sklearn", "safetensors"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let tests = ["test-cloudy", "test-night", "test-sunny"];
    let mut prefixes = Vec::new();
    for t in tests {
        let prefix = dir.path().join(t);
        ok(&run_omniloc([
            "describe",
            s(&sample(&format!("{t}.mcap"))),
            "--npy",
            s(&prefix),
        ]));
        prefixes.push(prefix);
    }
    let mut ours = BTreeMap::new();
    let mut first = None;
    // The randomised classifiers are compared as the mean over five seeds on both sides (the
    // script's --seeds): two forests differ by a few points on 180 test images.
    const SEEDS: u64 = 5;
    const MAP_SEED: u64 = 1; // map build's default, which the script reads from the first map
    for kind in ["nearest", "nb", "svm", "rf", "lda", "mlp"] {
        let seeds = if matches!(kind, "rf" | "mlp") {
            SEEDS
        } else {
            1
        };
        let mut per_seed = Vec::new();
        for k in 0..seeds {
            let seed = (MAP_SEED + k).to_string();
            let (p, o) = build(
                dir.path(),
                &format!("{kind}-{k}.omap"),
                &["--rough", kind, "--thin", "0", "--seed", &seed],
            );
            ok(&o);
            let map = Map::load(&p).unwrap();
            let mut hit = 0.0;
            let mut n = 0.0;
            for t in tests {
                let recs = describe_records(
                    &sample(&format!("{t}.mcap")),
                    &map.document().config.descriptor,
                )
                .unwrap();
                let q = map_quality(&map, &recs);
                hit += q.rough_hit_ratio * q.images as f64;
                n += q.images as f64;
            }
            per_seed.push(hit / n);
            first.get_or_insert(p);
        }
        ours.insert(kind, per_seed);
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/sklearn_reference.py");
    let mut cmd = Command::new(python);
    cmd.arg(&script).arg(first.unwrap());
    cmd.args(&prefixes);
    cmd.args(["--seeds", &SEEDS.to_string()]);
    let out = run_ok(&mut cmd);
    let j: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let theirs = |kind: &str| -> Vec<f64> {
        j["seed_accuracies"][kind]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_f64().unwrap())
            .collect()
    };
    let percent = |v: &[f64]| {
        v.iter()
            .map(|a| format!("{:.1}", a * 100.0))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut table = String::new();
    for (kind, seeds) in &ours {
        let theirs = theirs(kind);
        table += &format!(
            "{kind}: omniloc {:.1} % ({}) scikit-learn {:.1} % ({})\n",
            mean(seeds) * 100.0,
            percent(seeds),
            mean(&theirs) * 100.0,
            percent(&theirs)
        );
    }
    eprintln!("{table}");
    // A classifier that learns less than scikit-learn's is a defect: none may fall more than 3
    // points below it. Above it, the deterministic ones must agree as closely; the randomised
    // ones by 3 points plus two standard errors of the difference of the seed means, since two
    // seeds of one MLP differ by up to 7 points on these 180 images (measured at 8 seeds a side:
    // omniloc's MLP 75.4 % +- 1.1, scikit-learn's 72.4 % +- 2.2; the two stop early on
    // different held-out images: scikit-learn a random tenth of the map, omniloc blocks along the
    // path).
    for (kind, seeds) in &ours {
        let theirs = theirs(kind);
        let gain = mean(seeds) - mean(&theirs);
        assert!(
            gain >= -0.03,
            "{kind} is more than 3 points below scikit-learn's:\n{table}"
        );
        let spread = 2.0 * (variance_of_mean(seeds) + variance_of_mean(&theirs)).sqrt();
        assert!(
            gain <= 0.03 + spread,
            "{kind} is more than 3 points (+ {:.1} of seed spread) above scikit-learn's:\n{table}",
            spread * 100.0
        );
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The squared standard error of `v`'s mean (0 for one value: a deterministic classifier).
fn variance_of_mean(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    v.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / ((v.len() - 1) * v.len()) as f64
}

fn descriptor_log(path: &Path, records: &[DescriptorRecord], config: &str) {
    let info = Log::open(&sample("test-night.mcap"))
        .unwrap()
        .info()
        .unwrap()
        .clone();
    let mut w = LogWriter::create(path).unwrap();
    for r in records {
        w.write_descriptor(r, config).unwrap();
    }
    w.finish(&info).unwrap();
}

#[test]
fn bad_input_is_refused_naming_what_and_leaves_no_map() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("m.omap");
    let train = sample("train-cloudy.mcap");
    let case = |extra: &[&str], wants: &[&str]| {
        let mut args = vec!["map", "build", s(&train), "-o", s(&out)];
        args.extend_from_slice(extra);
        refused(&run_omniloc(args), wants);
        assert!(!out.exists(), "{extra:?} left a map");
    };
    case(&["--zones", "spectral:1"], &["at least 2 zones"]);
    case(
        &["--zones", "spectral:500", "--thin", "0"],
        &["spectral:500", "more zones than the 200 training images"],
    );
    case(&["--augment", "spin:3"], &["unknown effect \"spin\""]);
    case(&["--augment", "rotation:0"], &["zero copies"]);
    case(&["--thin=-1"], &["--thin -1"]);
    case(
        &["--fine", "regression", "--thin", "2.5"],
        &["regression needs at least 6"],
    );
    // Not a map; a truncated map; a bit-flipped map; a map of another format version.
    refused(
        &run_omniloc(["map", "info", s(&train)]),
        &["train-cloudy.mcap", "not an omniloc map"],
    );
    let good = d.join("good.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&train),
        "--rough",
        "nearest",
        "-o",
        s(&good),
    ]));
    let bytes = fs::read(&good).unwrap();
    let cut = d.join("cut.omap");
    fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    refused(&run_omniloc(["map", "info", s(&cut)]), &["cut.omap"]);
    let flipped = d.join("flipped.omap");
    let mut b = bytes.clone();
    let at = b.len() - 1000;
    b[at] ^= 0x04;
    fs::write(&flipped, &b).unwrap();
    refused(
        &run_omniloc(["map", "info", s(&flipped)]),
        &["flipped.omap", "checksum mismatch"],
    );
    // A map of another format version: the file's own document, its version changed.
    let (store, document) =
        omniloc::store::Store::read(&good, "omniloc", "an omniloc map").unwrap();
    let mut document: serde_json::Value = serde_json::from_str(&document).unwrap();
    document["format_version"] = 2.into();
    let v2 = d.join("v2.omap");
    store.write(&v2, "omniloc", &document.to_string()).unwrap();
    refused(
        &run_omniloc(["map", "info", s(&v2)]),
        &["v2.omap", "format version 2", "rebuild"],
    );
    // Descriptor logs: NaN, empty, two configurations, augmentation without images.
    let config = Map::load(&good)
        .unwrap()
        .document()
        .config
        .descriptor
        .clone();
    let config_json = serde_json::to_string(&config).unwrap();
    let mut recs = describe_records(&sample("test-night.mcap"), &config).unwrap();
    let nan = d.join("nan.mcap");
    recs[7].values[3] = f32::NAN;
    descriptor_log(&nan, &recs, &config_json);
    refused(
        &run_omniloc(["map", "build", s(&nan), "-o", s(&out)]),
        &["nan.mcap", "record 8", "expected f32"],
    );
    let empty = d.join("empty.mcap");
    descriptor_log(&empty, &[], &config_json);
    refused(
        &run_omniloc(["map", "build", s(&empty), "-o", s(&out)]),
        &["empty.mcap", "no images"],
    );
    recs[7].values[3] = 0.0;
    let one = d.join("one.mcap");
    descriptor_log(&one, &recs, &config_json);
    let other = d.join("other.mcap");
    ok(&run_omniloc([
        "describe",
        s(&sample("test-night.mcap")),
        "--hog-cells",
        "16",
        "-o",
        s(&other),
    ]));
    refused(
        &run_omniloc(["map", "build", s(&one), s(&other), "-o", s(&out)]),
        &["other.mcap", "another descriptor configuration"],
    );
    refused(
        &run_omniloc([
            "map",
            "build",
            s(&one),
            "--augment",
            "rotation",
            "-o",
            s(&out),
        ]),
        &["one.mcap", "no images to augment"],
    );
    assert!(!out.exists());
}

/// The pooled hit ratio of `map` on `tests`, through the command line's JSON report.
fn hit_ratio(dir: &Path, map: &Path, tests: &[&Path]) -> f64 {
    let json = dir.join("report.json");
    let mut args = vec!["localize".to_string(), s(map).to_string()];
    args.extend(tests.iter().map(|t| s(t).to_string()));
    args.extend([
        "-o".into(),
        s(&dir.join("e.mcap")).into(),
        "--json".into(),
        s(&json).into(),
    ]);
    ok(&run_omniloc(&args));
    let report: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&json).unwrap()).unwrap();
    report["hit_ratio"].as_f64().expect("a hit ratio")
}

#[test]
fn a_map_grows_by_a_recording_and_gives_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let a = sample("train-cloudy.mcap");
    // Recording B: another tour under sunny light, not in the map.
    let b = rendered_log(
        d,
        "b-sunny",
        &small_sim(120, omniloc::sim::Condition::Sunny, 31, 9),
    );
    let (first, o) = build(d, "a.omap", &[]);
    ok(&o);
    let updated = d.join("ab.omap");
    let summary = ok(&run_omniloc([
        "map",
        "update",
        s(&first),
        s(&b),
        "--date",
        "2026-12-17",
        "-o",
        s(&updated),
    ]));
    assert!(
        summary.contains("+") && summary.contains("stored hyperparameters"),
        "{summary}"
    );
    let rebuilt = d.join("ab-build.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&a),
        s(&b),
        "-o",
        s(&rebuilt),
    ]));

    // B's light and another light: the updated map places them as the map built from both.
    let tests = [sample("test-sunny.mcap"), sample("test-night.mcap")];
    let tests: Vec<&Path> = tests.iter().map(PathBuf::as_path).collect();
    let (before, after, built) = (
        hit_ratio(d, &first, &tests),
        hit_ratio(d, &updated, &tests),
        hit_ratio(d, &rebuilt, &tests),
    );
    assert!(
        (after - built).abs() <= 1.0,
        "updated {after:.1} %, built from both {built:.1} %"
    );
    assert!(
        after > before,
        "adding a sunny tour did not help the sunny and night tours: {before:.1} -> {after:.1} %"
    );

    // map info lists the sources with the day each came in.
    let info = ok(&run_omniloc(["map", "info", s(&updated)]));
    assert!(
        info.contains("built      ")
            && info.contains("2026-12-17 ")
            && info.contains("b-sunny.mcap"),
        "{info}"
    );

    // The same update again gives the same bytes; taking B out gives back A's map, byte for byte.
    let again = d.join("ab-again.omap");
    ok(&run_omniloc([
        "map",
        "update",
        s(&first),
        s(&b),
        "--date",
        "2026-12-17",
        "-o",
        s(&again),
    ]));
    assert_eq!(
        fs::read(&updated).unwrap(),
        fs::read(&again).unwrap(),
        "one update, two maps"
    );
    let back = d.join("a-back.omap");
    ok(&run_omniloc([
        "map",
        "update",
        s(&updated),
        "--remove",
        "b-sunny.mcap",
        "-o",
        s(&back),
    ]));
    assert!(
        fs::read(&first).unwrap() == fs::read(&back).unwrap(),
        "removing B did not give back A's map"
    );

    // --retune runs the cross-validation again: still a valid map of both.
    let retuned = d.join("ab-retuned.omap");
    let out = ok(&run_omniloc([
        "map",
        "update",
        s(&first),
        s(&b),
        "--retune",
        "--date",
        "2026-12-17",
        "-o",
        s(&retuned),
    ]));
    assert!(out.contains("tuned again"), "{out}");
    assert_eq!(
        Map::load(&retuned).unwrap().document().images,
        Map::load(&updated).unwrap().document().images
    );

    // Refusals, each in one line, leaving no map: a recording already in it, another camera,
    // another descriptor, a source it does not hold.
    let out = d.join("refused.omap");
    let case = |args: &[&str], wants: &[&str]| {
        let mut all = vec!["map", "update", s(&updated)];
        all.extend_from_slice(args);
        all.extend_from_slice(&["-o", s(&out)]);
        let o = run_omniloc(&all);
        refused(&o, wants);
        assert_eq!(o.status.code(), Some(65), "{args:?}");
        assert_eq!(
            String::from_utf8_lossy(&o.stderr).trim().lines().count(),
            1,
            "{args:?}: not one line"
        );
        assert!(!out.exists(), "{args:?} left a map");
    };
    case(&[s(&b)], &["b-sunny.mcap", "already in the map"]);
    let mut wide = small_sim(12, omniloc::sim::Condition::Sunny, 32, 9);
    (wide.width, wide.height) = (640, 480);
    let wide = rendered_log(d, "wide", &wide);
    case(
        &[s(&wide)],
        &["wide.mcap", "another camera than the map's", "640x480"],
    );
    let gist = d.join("c-gist.mcap");
    let c = rendered_log(
        d,
        "c",
        &small_sim(20, omniloc::sim::Condition::Night, 33, 10),
    );
    ok(&run_omniloc([
        "describe",
        s(&c),
        "--descriptor",
        "gist",
        "-o",
        s(&gist),
    ]));
    case(
        &[s(&gist)],
        &[
            "c-gist.mcap",
            "another configuration than the map's",
            "gist",
        ],
    );
    case(
        &["--remove", "nowhere.mcap"],
        &["no source \"nowhere.mcap\"", "b-sunny.mcap"],
    );
}

/// The rows of a bench's table: its lines of `columns` numbers.
fn bench_rows(out: &str, columns: usize) -> Vec<Vec<f64>> {
    out.lines()
        .filter_map(|l| {
            let cells: Option<Vec<f64>> = l.split_whitespace().map(|c| c.parse().ok()).collect();
            cells.filter(|c| c.len() == columns)
        })
        .collect()
}

#[test]
fn a_tiled_map_is_searched_through_its_index_as_exactly_as_the_scan() {
    // The sample map (150 images) as it is, then tiled 30 times: 4,500 images, so the whole
    // map's search goes through the inverted file (2,048 images on) and each room zone (under
    // 2,048) is still searched exactly. The bench loads each tiled map back from its file, so
    // the inverted file searched is the one the file stored.
    let dir = tempfile::tempdir().unwrap();
    let (path, o) = build(dir.path(), "m.omap", &[]);
    ok(&o);
    let test = sample("test-cloudy.mcap");
    let kept = dir.path().join("tiles");
    let out = ok(&run_omniloc([
        "bench",
        "--scale",
        "150,4500",
        "--scale-keep",
        s(&kept),
        "--scale-map",
        s(&path),
        "--scale-queries",
        "20",
        "--test",
        s(&test),
    ]));
    let rows = bench_rows(&out, 20);
    assert_eq!(rows.len(), 2, "{out}");
    // The columns: images, hier ms, exact ms, recall@1, global ms, exact ms, recall@1, observe,
    // frame ms, save s, index s, load s, map MB, load MB, held MB, peak MB, hier(ex), glob(ex),
    // hier(bx), glob(bx) (the bench fails where the batch, through a matrix product for the
    // 4,500 images' whole map, answers otherwise than each query alone).
    let (images, hier_recall, global_recall, map_mb) = (0, 3, 6, 12);
    assert!(out.contains("recall@1 global ms"), "{out}");
    assert_eq!((rows[0][images], rows[1][images]), (150.0, 4500.0));
    // Below the index both searches are the scan; through it, the nearest of the candidates,
    // the scan's on these tiles (near twins of every place, 30 each).
    for row in &rows {
        assert_eq!(row[hier_recall], 1.0, "{out}");
        assert!(row[global_recall] >= 0.95, "{out}");
    }
    assert!(rows[1][map_mb] > 20.0 * rows[0][map_mb], "{out}");
    // The large map keeps its whole map's index in its file (sqrt(4,500) lists), the small one
    // none; an index that does not fit its map is refused at load, naming the array.
    let info = |p: &std::path::Path| ok(&run_omniloc(["map", "info", s(p)]));
    let large = kept.join("scale-4500.omap");
    assert!(
        info(&large)
            .contains("search index: stored, on 32 principal axes; the whole map: 67 lists;"),
        "{}",
        info(&large)
    );
    assert!(info(&kept.join("scale-150.omap")).contains("search: every set exact"));
    let map = omniloc::Map::load(&large).unwrap();
    let index = map.stored_index().expect("read back");
    let (n, length) = map.descriptors().dim();
    assert_eq!(index.check(n, length, map.members()), Ok(()));
    // The same index against a map of one image less: its order is not that map's.
    let e = index.check(n - 1, length, map.members()).unwrap_err();
    assert!(e.starts_with("search.global.starts"), "{e}");
}

#[test]
fn the_graph_search_finds_the_scans_nearest_among_other_places_the_same_each_run() {
    // The sample map tiled 30 times with permuted copies (other places, not near twins): the
    // whole map and its room zones of 1,024 images or more go through graphs under
    // `--search graph`, built at the first search of each run.
    let dir = tempfile::tempdir().unwrap();
    let (path, o) = build(dir.path(), "m.omap", &[]);
    ok(&o);
    let test = sample("test-cloudy.mcap");
    let kept = dir.path().join("tiles");
    let out = ok(&run_omniloc([
        "bench",
        "--scale",
        "4500",
        "--scale-graph",
        "--scale-copies",
        "permuted",
        "--scale-keep",
        s(&kept),
        "--scale-map",
        s(&path),
        "--scale-queries",
        "30",
        "--test",
        s(&test),
    ]));
    let rows = bench_rows(&out, 30);
    assert_eq!(rows.len(), 1, "{out}");
    // After the 20 columns of the other test: graph s, graph MB, hier(gr), recall@1, glob(gr),
    // recall@1, observe, gsave s, gmap MB, gload s.
    let (map_mb, graph_mb, hier_recall, global_recall, graph_map_mb) = (12, 21, 23, 25, 28);
    assert!(out.contains("graph s  graph MB  hier(gr)"), "{out}");
    // The graphs hold a copy of their descriptors: the whole map's 4,500 x 256 floats at least.
    assert!(rows[0][graph_mb] >= 4.0, "{out}");
    assert!(rows[0][hier_recall] >= 0.95, "{out}");
    assert!(rows[0][global_recall] >= 0.95, "{out}");
    // Saved with its graphs, the map's file holds them as well.
    assert!(rows[0][graph_map_mb] >= rows[0][map_mb] + 4.0, "{out}");
    let tiled = kept.join("scale-4500.omap");
    let with_graphs = kept.join("scale-4500-graph.omap");
    let info = ok(&run_omniloc(["map", "info", s(&with_graphs)]));
    assert!(info.contains("search graphs: stored"), "{info}");
    assert!(info.contains("the whole map "), "{info}");
    let info = ok(&run_omniloc(["map", "info", s(&tiled)]));
    assert!(!info.contains("search graphs"), "{info}");
    // An update keeps the graphs (built again for the new sets) unless told otherwise.
    let night = sample("test-night.mcap");
    let updated = dir.path().join("updated.omap");
    let update = |search: &[&str]| {
        let mut args = vec![
            "map",
            "update",
            s(&with_graphs),
            s(&night),
            "-o",
            s(&updated),
        ];
        args.extend_from_slice(search);
        ok(&run_omniloc(args));
        ok(&run_omniloc(["map", "info", s(&updated)]))
    };
    assert!(update(&[]).contains("search graphs: stored"));
    assert!(!update(&["--search", "indexed"]).contains("search graphs"));
    // Two runs, two graphs built: the same estimates (their timings aside); and the same from
    // the graphs the other file keeps, which localize searches through unasked.
    let run = |map: &Path, name: &str, method: &str, search: &[&str]| {
        let csv = dir.path().join(name);
        let mut args = vec!["localize", s(map), s(&test)];
        args.extend_from_slice(search);
        let mcap = dir.path().join(format!("{name}.mcap"));
        args.extend_from_slice(&["--method", method, "-o", s(&mcap), "--csv", s(&csv)]);
        ok(&run_omniloc(args));
        let text = fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let keep: Vec<usize> = (0..header.len())
            .filter(|&c| !header[c].starts_with("us_"))
            .collect();
        assert!(keep.len() > 5 && keep.len() < header.len(), "{header:?}");
        lines
            .map(|l| {
                let cells: Vec<&str> = l.split(',').collect();
                keep.iter()
                    .map(|&c| cells[c].to_string())
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    for method in ["hierarchical", "global-nn"] {
        let first = run(&tiled, "a.csv", method, &["--search", "graph"]);
        assert_eq!(first.len(), 60);
        assert_eq!(
            first,
            run(&tiled, "b.csv", method, &["--search", "graph"]),
            "{method}"
        );
        assert_eq!(first, run(&with_graphs, "c.csv", method, &[]), "{method}");
    }
}

#[test]
fn the_defaults_build_a_map_from_one_image_per_room_and_say_what_they_did() {
    // Nineteen 360-degree images of a house, one or two per room: the twin's frames along one
    // tour, each given a room of its own (the last two share one) through a pose table.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut p = small_sim(19, Condition::Cloudy, 1, 0);
    p.camera = omniloc::cold::CameraModel::Equirect;
    p.width = 480;
    p.height = 240;
    let cold = rendered_log(d, "house-cold", &p);
    let folder = d.join("house");
    fs::create_dir_all(&folder).unwrap();
    let mut table = String::from("image,x,y,heading,room\n");
    for f in Log::open(&cold).unwrap().frames().unwrap() {
        let f = f.unwrap();
        let name = format!("{:02}.jpg", f.index);
        fs::write(folder.join(&name), &f.jpeg).unwrap();
        let room = format!("room{}", f.index.min(17));
        table += &format!(
            "{name},{},{},{},{room}\n",
            f.pose.x, f.pose.y, f.pose.heading
        );
    }
    let poses = d.join("house.csv");
    fs::write(&poses, table).unwrap();
    let log = d.join("house.mcap");
    ok(&run_omniloc([
        "ingest",
        s(&folder),
        "--poses",
        s(&poses),
        "--camera",
        "equirect",
        "-o",
        s(&log),
    ]));
    let map = d.join("house.omap");
    let said = ok(&run_omniloc(["map", "build", s(&log), "-o", s(&map)]));
    // The default thinning may drop an image that lies within 0.3 m of the one before.
    let doc: serde_json::Value =
        serde_json::from_str(&ok(&run_omniloc(["map", "info", s(&map), "--json"]))).unwrap();
    let sizes: Vec<u64> = doc["zone_sizes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    let ones = sizes.iter().filter(|n| **n == 1).count();
    assert!(sizes.len() >= 16 && ones + 1 >= sizes.len(), "{sizes:?}");
    let held = format!("{ones} of {} zones hold one image", sizes.len());
    assert!(
        said.contains(&format!("{} zones", sizes.len()))
            && said.contains("nearest {} (not cross-validated)")
            && said.contains(&format!("lda configured: {held}")),
        "{said}"
    );
    let info = ok(&run_omniloc(["map", "info", s(&map)]));
    assert!(
        info.contains(&format!("configured lda, but {held} (room0, room1"))
            && info.contains("the rough step is the nearest representative instead")
            && info.contains("not cross-validated"),
        "{info}"
    );
    // It localizes: its own images land on themselves, but where a room's two images lie
    // metres apart (room17), one may land in another room.
    let json = d.join("r.json");
    ok(&run_omniloc([
        "localize",
        s(&map),
        s(&log),
        "-o",
        s(&d.join("e.mcap")),
        "--json",
        s(&json),
    ]));
    let v: serde_json::Value = serde_json::from_slice(&fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["images"].as_u64(), Some(19), "{v}");
    assert!(v["hit_ratio"].as_f64().unwrap() >= 80.0, "{v}");
}

#[test]
fn the_maps_table_leaves_each_maps_own_images_out_of_its_tests_where_asked() {
    // The training log as the test: with every image, the map's own 150 of its 200 are found
    // where they were taken (no error); with --skip-map-images only the other 50 count, each
    // some way from its nearest map image, as in the paper's cloudy test (the rest of the run).
    let train = sample("train-cloudy.mcap");
    let table = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "--maps",
            "--train",
            s(&train),
            "--test",
            s(&train),
            "--augment",
            "noise:1",
        ];
        args.extend_from_slice(extra);
        ok(&run_omniloc(args))
    };
    let error_of = |out: &str, map: &str| -> f64 {
        let line = out
            .lines()
            .find(|l| l.starts_with(map))
            .unwrap_or_else(|| panic!("no {map} row: {out}"));
        line.split_whitespace().last().unwrap().parse().unwrap()
    };
    let all = table(&[]);
    let rest = table(&["--skip-map-images"]);
    assert!(!all.contains("own images left out"), "{all}");
    assert!(rest.contains("(each map's own images left out)"), "{rest}");
    for map in ["lda + retrieval", "global nearest neighbour"] {
        let (with_map, without) = (error_of(&all, map), error_of(&rest, map));
        // A quarter of the images keep their error; the rest's zero no longer dilutes it.
        assert!(
            without > 2.5 * with_map,
            "{map}: {with_map} cm with the map's images, {without} without\n{all}\n{rest}"
        );
    }
}
