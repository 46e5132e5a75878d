//! `omniloc localize --track` on the rendered sample logs: tracking beats single images, the map
//! carries the odometry's error measured from its training log, a kidnapped robot is found again,
//! logs without odometry are handled as asked, and the outputs are deterministic.

use std::fs;
use std::path::{Path, PathBuf};

use crate::common::*;
use omniloc::localize::Estimate;
use omniloc::sim::{ProfileName, SimParams};
use omniloc::track::TrackMode;
use omniloc::{Log, Map};

fn map(dir: &Path) -> PathBuf {
    let out = dir.join("map.omap");
    let train = sample("train-cloudy.mcap");
    ok(&run_omniloc(["map", "build", s(&train), "-o", s(&out)]));
    out
}

fn estimates(path: &Path) -> Vec<Estimate> {
    Log::open(path)
        .unwrap()
        .estimates::<Estimate>()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

/// The tracker's estimates in an estimates log (the single-image ones left out).
fn tracked_estimates(path: &Path) -> Vec<Estimate> {
    estimates(path)
        .into_iter()
        .filter(|e| e.track.is_some())
        .collect()
}

/// Estimates 1 m or more off.
fn lost(es: &[Estimate]) -> usize {
    es.iter().filter(|e| e.error_cm.unwrap() >= 100.0).count()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn hit(es: &[&Estimate]) -> f64 {
    es.iter()
        .filter(|e| e.room.as_deref() == Some(e.landed_room.as_str()))
        .count() as f64
        / es.len() as f64
}

#[test]
fn the_map_carries_the_odometry_error_of_its_training_log() {
    let dir = tempfile::tempdir().unwrap();
    let m = Map::load(&map(dir.path())).unwrap();
    let noise = m
        .document()
        .odometry_noise
        .as_ref()
        .expect("a training log with odometry gives a noise estimate");
    // The twin's wheels read 2 % long and drift 0.01 rad per metre to the left (sim::drift_odometry):
    // the fit must find the correction from the data alone.
    let sys = noise.systematic;
    assert!((sys.forward_scale + 0.0196).abs() < 0.004, "{sys:?}");
    assert!((sys.turn_per_metre + 0.0098).abs() < 0.003, "{sys:?}");
    assert!(noise.steps >= 150, "{noise:?}");
    let info = ok(&run_omniloc([
        "map",
        "info",
        s(&dir.path().join("map.omap")),
    ]));
    assert!(info.contains("odometry noise per step: systematic: forward scale -1.9"));
}

#[test]
fn tracking_beats_single_images_and_reports_both_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d);
    for mode in ["causal", "smoothed"] {
        let out = d.join(format!("{mode}.mcap"));
        let json = d.join(format!("{mode}.json"));
        let rrd = d.join(format!("{mode}.rrd"));
        let night = sample("test-night.mcap");
        let sunny = sample("test-sunny.mcap");
        let run = run_omniloc([
            "localize",
            s(&m),
            s(&night),
            s(&sunny),
            "-o",
            s(&out),
            "--track",
            mode,
            "--json",
            s(&json),
            "--rrd",
            s(&rrd),
        ]);
        let text = ok(&run);
        assert!(text.contains("side by side:"), "{text}");
        assert!(
            text.contains(&format!("hierarchical, tracked {mode}")),
            "{text}"
        );
        let all = estimates(&out);
        assert_eq!(
            all.len(),
            240,
            "single-image and tracked estimates of 120 frames"
        );
        for log in [&night, &sunny] {
            let of = |tracked: bool| -> Vec<&Estimate> {
                all.iter()
                    .filter(|e| e.source_log == log.display().to_string())
                    .filter(|e| e.track.is_some() == tracked)
                    .collect()
            };
            let (single, tracked) = (of(false), of(true));
            assert_eq!(single.len(), 60);
            assert_eq!(tracked.len(), 60);
            assert!(tracked
                .iter()
                .all(|e| e.track.map(TrackMode::name) == Some(mode)));
            // Every tracked estimate keeps the fields of a single-image one.
            for (a, b) in single.iter().zip(&tracked) {
                assert_eq!(a.image_name, b.image_name);
                assert_eq!(a.truth, b.truth);
                assert!(b.heading.is_some() && b.error_cm.is_some());
                assert!((0.0..=1.0).contains(&b.confidence));
                assert!(b.micros.total >= b.micros.decode + b.micros.fine);
            }
            let errors = |es: &[&Estimate]| median(es.iter().filter_map(|e| e.error_cm).collect());
            assert!(
                hit(&tracked) >= hit(&single) && hit(&tracked) >= 0.9,
                "{} {mode}: hit {} tracked vs {} single",
                log.display(),
                hit(&tracked),
                hit(&single)
            );
            assert!(
                errors(&tracked) < errors(&single),
                "{} {mode}: median error {} tracked vs {} single",
                log.display(),
                errors(&tracked),
                errors(&single)
            );
        }
        let j: serde_json::Value = serde_json::from_slice(&fs::read(&json).unwrap()).unwrap();
        assert_eq!(j["track"], mode);
        assert!(
            j["hit_ratio"].as_f64().unwrap() > j["single_image"]["hit_ratio"].as_f64().unwrap()
        );
        // `report` recomputes the same side by side from the estimates log alone.
        let rep = ok(&run_omniloc(["report", s(&out)]));
        assert!(rep.contains("side by side:"));
        if let Some(rerun) = rerun_cli() {
            run_ok(std::process::Command::new(&rerun).args(["rrd", "verify", s(&rrd)]));
            run_ok(std::process::Command::new(&rerun).args(["mcap", "check", s(&out)]));
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_tracks_and_another_seed_close_ones() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d);
    let night = sample("test-night.mcap");
    let run = |name: &str, seed: &str| {
        let out = d.join(format!("{name}.mcap"));
        let csv = d.join(format!("{name}.csv"));
        ok(&run_omniloc([
            "localize",
            s(&m),
            s(&night),
            "-o",
            s(&out),
            "--track",
            "--seed",
            seed,
            "--csv",
            s(&csv),
        ]));
        tracked_estimates(&out)
            .into_iter()
            .map(|e| (e.x, e.y))
            .collect::<Vec<(f64, f64)>>()
    };
    let a = run("a", "1");
    let b = run("b", "1");
    let c = run("c", "2");
    assert_eq!(a, b, "same inputs and seed, same estimates");
    assert_ne!(a, c, "the seed drives the particles");
    let apart = median(
        a.iter()
            .zip(&c)
            .map(|(p, q)| (p.0 - q.0).hypot(p.1 - q.1))
            .collect(),
    );
    assert!(apart < 0.3, "two seeds disagree by {apart} m at the median");
}

#[test]
fn a_kidnapped_robot_is_found_again() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d);
    // Two cloudy tours on other paths than training, a frame every ~0.4 m (the sample logs'
    // camera), spliced: the robot is carried off halfway. The map is the sample logs', so the
    // tours are of their world, rendered with their profile.
    let tour = |name: &str, seed: u64, path_seed: u64| {
        rendered_log(
            d,
            name,
            &SimParams {
                profile: ProfileName::ColdV1,
                ..small_sim(300, omniloc::sim::Condition::Cloudy, seed, path_seed)
            },
        )
    };
    let (a, b) = (tour("a", 2, 1), tour("b", 5, 4));
    let spliced = d.join("kidnap.mcap");
    let k = omniloc::sim::splice::kidnap(&a, &b, &spliced).unwrap();
    assert_eq!(k.at, 150);
    let out = d.join("est.mcap");
    ok(&run_omniloc([
        "localize",
        s(&m),
        s(&spliced),
        "-o",
        s(&out),
        "--track",
    ]));
    let tracked = tracked_estimates(&out);
    assert_eq!(tracked.len(), k.frames);
    let jump = tracked[k.at]
        .truth
        .unwrap()
        .distance(&tracked[k.at - 1].truth.unwrap());
    assert!(jump > 3.0, "the splice carries the robot {jump} m");
    let within = |e: &Estimate| e.error_cm.unwrap() < 100.0;
    assert!(lost(&tracked[10..k.at]) <= 3, "tracked before the kidnap");
    // Odometry says the robot stood still: right after the kidnap the belief is wrong ...
    assert!(!within(&tracked[k.at]));
    // ... and within a few frames it has spread out and found the robot again, for good.
    let back = (k.at..tracked.len())
        .find(|&i| lost(&tracked[i..]) <= 3)
        .unwrap();
    assert!(
        back - k.at <= 15,
        "found again {} frames after the kidnap",
        back - k.at
    );
}

#[test]
fn a_log_without_odometry_is_tracked_with_a_warning_or_refused_when_strict() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d);
    let sim = small_sim(30, omniloc::sim::Condition::Cloudy, 2, 1);
    let folder = render(
        d,
        "no-odometry",
        &omniloc::sim::SimParams {
            width: 320,
            height: 240,
            ..sim
        },
    );
    fs::remove_file(folder.join("odom_scans/odom.tdf")).unwrap();
    let log = d.join("no-odometry.mcap");
    ok(&run_omniloc(["ingest", s(&folder), "-o", s(&log)]));
    let out = d.join("est.mcap");
    let run = run_omniloc(["localize", s(&m), s(&log), "-o", s(&out), "--track"]);
    ok(&run);
    let err = String::from_utf8_lossy(&run.stderr).to_string();
    assert_eq!(err.matches("no odometry").count(), 1, "{err}");
    assert!(err.contains("constant-position motion model"), "{err}");
    assert_eq!(tracked_estimates(&out).len(), 30);
    let strict = d.join("strict.mcap");
    let run = run_omniloc([
        "localize",
        s(&m),
        s(&log),
        "-o",
        s(&strict),
        "--track",
        "smoothed,strict",
    ]);
    refused(&run, &["no odometry", s(&log)]);
    assert!(!strict.exists(), "nothing left behind");
}

#[test]
fn impossible_tracking_parameters_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d);
    let night = sample("test-night.mcap");
    let out = d.join("est.mcap");
    for (flags, why) in [
        (
            vec!["--track", "kalman"],
            "expected causal, smoothed or strict",
        ),
        (
            vec!["--track", "causal,smoothed"],
            "one of causal or smoothed",
        ),
        (vec!["--track", "--particles", "3"], "--particles 3"),
        (vec!["--track", "--temperature", "0"], "--temperature 0"),
    ] {
        let mut args = vec!["localize", s(&m), s(&night), "-o", s(&out)];
        args.extend(flags);
        refused(&run_omniloc(args), &[why]);
        assert!(!out.exists());
    }
}

#[test]
fn from_no_prior_mid_tour_the_tracker_locks_on_within_a_few_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = map(d);
    // The map is the sample logs' (sample-logs/regenerate.sh): the tour is of their world,
    // rendered with their profile, a longer run of their night tour.
    let tour = rendered_log(
        d,
        "tour",
        &SimParams {
            profile: ProfileName::ColdV1,
            ..small_sim(300, omniloc::sim::Condition::Night, 3, 2)
        },
    );
    let mut locks = Vec::new();
    for from in [75, 150, 225] {
        let part = d.join(format!("from-{from}.mcap"));
        let frames = omniloc::sim::splice::excerpt(&tour, from, &part).unwrap();
        assert_eq!(frames, 300 - from);
        let out = d.join(format!("est-{from}.mcap"));
        ok(&run_omniloc([
            "localize",
            s(&m),
            s(&part),
            "-o",
            s(&out),
            "--track",
        ]));
        let tracked = tracked_estimates(&out);
        let locked = (0..tracked.len())
            .find(|&i| lost(&tracked[i..]) <= 3)
            .unwrap();
        locks.push(locked);
    }
    // At night a start in one of the look-alike offices can take metres of driving to tell which
    // it is; most starts lock on at once, and every one within half the excerpt.
    let quick = locks.iter().filter(|&&k| k <= 25).count();
    assert!(
        quick * 3 >= locks.len() * 2 && locks.iter().all(|&k| k <= 150),
        "frames to lock per start: {locks:?}"
    );
    assert!(
        locks.iter().filter(|&&k| k <= 5).count() >= 2,
        "frames to lock per start: {locks:?}"
    );
}
