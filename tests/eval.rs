//! `omniloc demo` and `omniloc eval` on the sample logs.

use std::fs;
use std::process::Command;

use crate::common::*;

#[test]
fn the_demo_runs_the_whole_method_and_writes_its_recording() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("demo.rrd");
    let svg = dir.path().join("demo.svg");
    let logs = sample("");
    let out = ok(&run_omniloc([
        "demo",
        "--logs",
        s(&logs),
        "--rrd",
        s(&rrd),
        "--svg",
        s(&svg),
    ]));
    for want in [
        "9 zones (rooms)",
        "cloudy",
        "night",
        "sunny",
        "other paths",
        "--paper-protocol",
        "rerun",
        "omniloc eval --train",
    ] {
        assert!(out.contains(want), "demo output lacks {want:?}:\n{out}");
    }
    // The cloudy row: the calibrated twin's sample tours are about as hard as real COLD (the
    // method's parameter-free baseline finds 80.9 % there); LDA finds about 80 %.
    let cloudy = out.lines().find(|l| l.starts_with("cloudy")).unwrap();
    let hit: f64 = cloudy.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(hit >= 70.0, "{cloudy}");
    assert!(fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    assert!(fs::metadata(&rrd).unwrap().len() > 100_000);
    if let Some(rerun) = rerun_cli() {
        run_ok(Command::new(rerun).args(["rrd", "verify", s(&rrd)]));
    }
    refused(
        &run_omniloc(["demo", "--logs", s(dir.path())]),
        &["train-*.mcap"],
    );
}

#[test]
fn eval_writes_the_tables_resumes_and_refuses_another_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let (train, cloudy, night) = (
        sample("train-cloudy.mcap"),
        sample("test-cloudy.mcap"),
        sample("test-night.mcap"),
    );
    let grid = |zones: &str| {
        vec![
            "eval".to_string(),
            "--train".into(),
            s(&train).into(),
            "--test".into(),
            s(&cloudy).into(),
            s(&night).into(),
            "--descriptors".into(),
            "hog".into(),
            "--rough".into(),
            "nearest,lda".into(),
            "--fine".into(),
            "retrieval".into(),
            "--zones".into(),
            zones.into(),
            "--compass-frames".into(),
            "3".into(),
            "-o".into(),
            s(&out).into(),
        ]
    };
    let text = ok(&run_omniloc(grid("rooms,spectral:2..3")));
    assert!(text.contains("6 configurations"), "{text}");
    for f in [
        "table1_rough.md",
        "table1_rough.csv",
        "table2_fine.md",
        "table3_zone_error.md",
        "table_spectral.md",
        "fig_silhouette.svg",
        "fig_spectral_hit.svg",
        "table4_compass.md",
        "summary.md",
        "grid.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let t1 = fs::read_to_string(out.join("table1_rough.md")).unwrap();
    assert!(
        t1.contains("| nearest | hog |") && t1.contains("| lda | hog |") && t1.contains("Seed 1"),
        "{t1}"
    );
    let csv = fs::read_to_string(out.join("table1_rough.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let spectral = fs::read_to_string(out.join("table_spectral.md")).unwrap();
    assert!(
        spectral.contains("| hog | 2 |") && spectral.contains("| hog | 3 |"),
        "{spectral}"
    );
    let compass = fs::read_to_string(out.join("table4_compass.md")).unwrap();
    assert!(
        compass.contains("visual-compass") && compass.contains("hierarchical"),
        "{compass}"
    );
    // Resume: a lost result is recomputed (the same but for its timings), the rest read back.
    let untimed = |p: &std::path::Path| {
        let mut v: serde_json::Value = serde_json::from_slice(&fs::read(p).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("build_seconds");
        for t in v["tests"].as_array_mut().unwrap() {
            let t = t.as_object_mut().unwrap();
            t.remove("rough_ms");
            t.remove("fine_ms");
        }
        v
    };
    let lost = out.join("runs/hog-rooms-lda-retrieval.json");
    let kept = out.join("runs/hog-rooms-nearest-retrieval.json");
    let (before, kept_before) = (untimed(&lost), fs::read(&kept).unwrap());
    fs::remove_file(&lost).unwrap();
    ok(&run_omniloc(grid("rooms,spectral:2..3")));
    assert_eq!(untimed(&lost), before);
    assert_eq!(
        fs::read(&kept).unwrap(),
        kept_before,
        "a finished result was recomputed"
    );
    // Another grid into the same folder, and impossible zonings, are refused.
    refused(&run_omniloc(grid("rooms")), &["grid.json", "another grid"]);
    refused(&run_omniloc(grid("spectral:1")), &["spectral"]);
    refused(&run_omniloc(grid("spectral:5..3")), &["spectral:5..3"]);
}

#[test]
fn eval_shards_split_the_grid_and_the_collecting_run_computes_nothing_twice() {
    let dir = tempfile::tempdir().unwrap();
    let (train, cloudy) = (sample("train-cloudy.mcap"), sample("test-cloudy.mcap"));
    let grid = |out: &std::path::Path, shard: Option<&str>| {
        let mut a: Vec<String> = [
            "eval",
            "--train",
            s(&train),
            "--test",
            s(&cloudy),
            "--descriptors",
            "hog",
            "--rough",
            "nearest,lda",
            "--fine",
            "retrieval",
            "--zones",
            "rooms,spectral:2",
            "--compass-frames",
            "0",
            "-o",
            s(out),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        if let Some(sh) = shard {
            a.extend(["--shard".to_string(), sh.to_string()]);
        }
        a
    };
    let whole = dir.path().join("whole");
    ok(&run_omniloc(grid(&whole, None)));
    let sharded = dir.path().join("sharded");
    let mut mine = Vec::new();
    for i in 0..3 {
        let text = ok(&run_omniloc(grid(&sharded, Some(&format!("{i}/3")))));
        assert!(text.contains(&format!("shard {i}/3")), "{text}");
        let runs: Vec<_> = fs::read_dir(sharded.join("runs"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        mine.push(runs.len());
    }
    // Four configurations over three shards: 2, 1, 1, each shard adding its own.
    assert_eq!(mine, vec![2, 3, 4]);
    assert!(
        !sharded.join("summary.md").exists(),
        "a shard writes no tables"
    );
    let runs = |d: &std::path::Path| -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<_> = fs::read_dir(d.join("runs"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| {
                (
                    p.file_name().unwrap().to_string_lossy().to_string(),
                    fs::read(&p).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let before = runs(&sharded);
    ok(&run_omniloc(grid(&sharded, None)));
    assert_eq!(
        runs(&sharded),
        before,
        "the collecting run recomputed a result"
    );
    // The same configurations and scores as one run (timings aside).
    let scores = |d: &std::path::Path| -> Vec<serde_json::Value> {
        runs(d)
            .into_iter()
            .map(|(_, b)| {
                let mut v: serde_json::Value = serde_json::from_slice(&b).unwrap();
                v.as_object_mut().unwrap().remove("build_seconds");
                for t in v["tests"].as_array_mut().unwrap() {
                    let t = t.as_object_mut().unwrap();
                    t.remove("rough_ms");
                    t.remove("fine_ms");
                }
                v
            })
            .collect()
    };
    assert_eq!(scores(&sharded), scores(&whole));
    assert!(sharded.join("table1_rough.md").exists());
}
