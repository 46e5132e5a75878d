//! The rendered twin: determinism, illumination, dynamic objects, worlds around real trajectories.

use std::fs;
use std::path::Path;
use std::process::Command;

use crate::common::*;
use omniloc::cold::{read_places, Calibration, Pose2};
use omniloc::sim::world::Kind;
use omniloc::sim::{build_scene, Condition, Lab, Profile, ProfileName, Renderer, Scene, SimParams};

fn luminance(rgb: &[[f32; 3]]) -> Vec<f32> {
    rgb.iter()
        .map(|p| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2])
        .collect()
}

/// The built-in lab under the clean profile: the renderer's physics without what the calibrated
/// profile changes between recordings.
fn builtin_scene() -> Scene {
    build_scene(
        &SimParams {
            profile: ProfileName::Clean,
            ..small_sim(20, Condition::Cloudy, 0, 0)
        }
        .check()
        .unwrap(),
    )
    .unwrap()
}

/// The ring pixels of a clean frame at `pose`.
fn clean(
    scene: &Scene,
    condition: Condition,
    seed: u64,
    pose: &Pose2,
) -> (Vec<[f32; 3]>, Vec<bool>) {
    let calib = Calibration::centred(320, 240);
    let r = Renderer::new(scene, calib, condition, seed);
    let f = r.render_clean(pose, 3.0, 0.0);
    (f.rgb, f.dynamic)
}

#[test]
fn same_arguments_give_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = small_sim(6, Condition::Night, 9, 3);
    let a = render(dir.path(), "a", &p);
    let b = render(dir.path(), "b", &p);
    for sub in [
        "localization/places.lst",
        "odom_scans/odom.tdf",
        "omni_cam/omni_calib.json",
    ] {
        assert_eq!(
            fs::read(a.join(sub)).unwrap(),
            fs::read(b.join(sub)).unwrap(),
            "{sub}"
        );
    }
    let names: Vec<_> = read_places(&a.join("localization/places.lst"))
        .unwrap()
        .into_iter()
        .map(|p| p.name)
        .collect();
    for n in &names {
        assert_eq!(
            fs::read(a.join("omni_cam").join(n)).unwrap(),
            fs::read(b.join("omni_cam").join(n)).unwrap(),
            "{n}"
        );
    }
    // Another seed changes the images, not the path.
    let c = render(
        dir.path(),
        "c",
        &SimParams {
            seed: 10,
            ..p.clone()
        },
    );
    assert_eq!(
        fs::read(a.join("localization/places.lst")).unwrap(),
        fs::read(c.join("localization/places.lst")).unwrap()
    );
    assert_ne!(
        fs::read(a.join("omni_cam").join(&names[0])).unwrap(),
        fs::read(c.join("omni_cam").join(&names[0])).unwrap()
    );
}

#[test]
fn night_is_darker_except_at_lamps() {
    let scene = builtin_scene();
    let pose = Pose2 {
        x: 5.0,
        y: 3.0,
        heading: 0.3,
    }; // a two-person office
    let (day, _) = clean(&scene, Condition::Cloudy, 1, &pose);
    let (night, _) = clean(&scene, Condition::Night, 1, &pose);
    let (d, n) = (luminance(&day), luminance(&night));
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    assert!(
        mean(&n) < 0.7 * mean(&d),
        "night {} vs cloudy {}",
        mean(&n),
        mean(&d)
    );
    let brighter: Vec<usize> = (0..d.len()).filter(|&i| n[i] > d[i] + 0.05).collect();
    assert!(
        brighter.len() < d.len() / 50,
        "{} of {} pixels brighter at night",
        brighter.len(),
        d.len()
    );
    // What is brighter at night is lamp glow: saturated, and its anti-aliased rim.
    let glowing = brighter.iter().filter(|&&i| n[i] > 0.9).count();
    assert!(
        !brighter.is_empty() && glowing * 10 >= brighter.len() * 7,
        "{glowing} of {} brighter pixels glow",
        brighter.len()
    );
    assert!(
        brighter.iter().all(|&i| n[i] > 0.3),
        "a dim pixel is brighter at night"
    );
}

#[test]
fn hard_floors_give_back_the_lamps_at_night() {
    let mut scene = builtin_scene();
    let corridor = Pose2 {
        x: 10.0,
        y: 0.0,
        heading: 0.3,
    };
    let office = Pose2 {
        x: 5.0,
        y: 3.0,
        heading: 0.3,
    };
    let (matte_corridor, _) = clean(&scene, Condition::Night, 1, &corridor);
    let (matte_office, _) = clean(&scene, Condition::Night, 1, &office);
    scene.profile.floor_gloss = Profile::COLD.floor_gloss;
    assert!(scene.profile.floor_gloss > 0.0);
    let (glossy_corridor, _) = clean(&scene, Condition::Night, 1, &corridor);
    let (glossy_office, _) = clean(&scene, Condition::Night, 1, &office);
    let (m, g) = (luminance(&matte_corridor), luminance(&glossy_corridor));
    // The corridor's linoleum shows its lamps, and a glint only adds light.
    let brighter = (0..m.len()).filter(|&i| g[i] > m[i] + 0.02).count();
    assert!(
        brighter > m.len() / 400,
        "{brighter} of {} pixels glint",
        m.len()
    );
    assert!(
        (0..m.len()).all(|i| g[i] >= m[i] - 1e-4),
        "a glint darkened a pixel"
    );
    // An office's floor is matte: only the corridor's floor seen through its door glints.
    let (mo, go) = (luminance(&matte_office), luminance(&glossy_office));
    let office_brighter = (0..mo.len()).filter(|&i| go[i] > mo[i] + 0.02).count();
    assert!(
        office_brighter * 4 < brighter,
        "the office glints on {office_brighter} pixels, the corridor on {brighter}"
    );
}

#[test]
fn sunny_windows_saturate() {
    let scene = builtin_scene();
    let pose = Pose2 {
        x: 9.5,
        y: 3.5,
        heading: 1.57,
    }; // facing the north windows
    let saturated = |rgb: &[[f32; 3]]| rgb.iter().filter(|p| p.iter().all(|&c| c >= 0.99)).count();
    let (sunny, _) = clean(&scene, Condition::Sunny, 2, &pose);
    let (cloudy, _) = clean(&scene, Condition::Cloudy, 2, &pose);
    let (s, c) = (saturated(&sunny), saturated(&cloudy));
    assert!(
        s > 500 && s > 5 * c.max(1),
        "saturated pixels: sunny {s}, cloudy {c}"
    );
    // Sun patches on the floor in the south-facing printer area.
    assert!(scene.world.sunlit.iter().any(|&x| x));
}

#[test]
fn seeds_differ_only_where_dynamic_objects_are() {
    let scene = builtin_scene();
    let mut any = false;
    for pose in [
        Pose2 {
            x: 3.0,
            y: 0.0,
            heading: 0.0,
        },
        Pose2 {
            x: 14.0,
            y: 3.5,
            heading: 2.0,
        },
        Pose2 {
            x: 21.5,
            y: 3.0,
            heading: -1.0,
        },
    ] {
        let (a, ma) = clean(&scene, Condition::Cloudy, 11, &pose);
        let (b, mb) = clean(&scene, Condition::Cloudy, 12, &pose);
        for i in 0..a.len() {
            if a[i] != b[i] {
                assert!(
                    ma[i] || mb[i],
                    "pixel {i} differs outside dynamic objects at {pose:?}"
                );
                any = true;
            }
        }
    }
    assert!(any, "no dynamic object visible at any test pose");
}

#[test]
fn a_world_grown_around_real_seq2_keeps_every_pose_and_label() {
    let Some(cold) = shared_cold() else { return };
    let lst = cold.join("freiburg/seq2_cloudy1/localization/places.lst");
    let dir = tempfile::tempdir().unwrap();
    // The clean profile drives the route exactly as recorded (the calibrated one drives it as
    // another day would: the next test).
    let p = SimParams {
        lab: Lab::Trajectories(vec![lst.clone()]),
        width: 128,
        height: 96,
        profile: ProfileName::Clean,
        ..small_sim(1, Condition::Cloudy, 0, 0)
    };
    let p = SimParams { frames: None, ..p };
    let scene = build_scene(&p.clone().check().unwrap()).unwrap();
    let real = read_places(&lst).unwrap();
    assert_eq!(scene.shots.len(), real.len());
    // The robot stands on open floor of its labelled room at every pose.
    for (shot, place) in scene.shots.iter().zip(&real) {
        assert_eq!((&shot.file_name, &shot.room), (&place.name, &place.room));
        let cell = scene.world.cell_at(place.image.pose.x, place.image.pose.y);
        assert_eq!(
            cell.kind,
            Kind::Free,
            "{} stands in {:?}",
            place.name,
            cell.kind
        );
    }
    let out = render(dir.path(), "seq2", &p);
    let written = read_places(&out.join("localization/places.lst")).unwrap();
    assert_eq!(written, real);
    for place in &written {
        assert!(out.join("omni_cam").join(&place.name).is_file());
    }
    // The rendered folder ingests and reads back with the real names and labels.
    let log = dir.path().join("seq2.mcap");
    omniloc::ingest::ingest(
        &[out],
        &log,
        &omniloc::ingest::IngestParams::default().check().unwrap(),
        &omniloc::progress::Silent,
    )
    .unwrap();
    let frames: Vec<_> = omniloc::Log::open(&log)
        .unwrap()
        .frames()
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(frames.len(), real.len());
    assert!(frames
        .iter()
        .zip(&real)
        .all(|(f, r)| f.image_name == r.name && f.room == r.room));
}

/// Per room, the outward directions (of +x, -x, +y, -y) that every one of its window cells faces:
/// the outside beyond it, the room just inside it.
fn window_sides(
    world: &omniloc::sim::world::World,
) -> std::collections::BTreeMap<String, Vec<(isize, isize)>> {
    let sides = [(1, 0), (-1, 0), (0, 1), (0, -1)];
    let mut common: std::collections::BTreeMap<String, Vec<(isize, isize)>> = Default::default();
    for (i, cell) in world.cells.iter().enumerate() {
        if cell.kind != Kind::Window {
            continue;
        }
        let (x, y) = ((i % world.nx) as isize, (i / world.nx) as isize);
        let faces = |&(dx, dy): &(isize, isize)| {
            (1..=2).any(|k| world.grid_kind(x + dx * k, y + dy * k) == Kind::Outside)
                && matches!(
                    world.grid_kind(x - dx, y - dy),
                    Kind::Free | Kind::Furniture
                )
        };
        let room = world.rooms[cell.room as usize].label.clone();
        common
            .entry(room)
            .or_insert_with(|| sides.to_vec())
            .retain(faces);
    }
    common
}

#[test]
fn the_cold_profile_puts_each_rooms_windows_in_its_facade() {
    let Some(cold) = shared_cold() else { return };
    let lst = cold.join("freiburg/seq2_cloudy1/localization/places.lst");
    let world = |profile| {
        let p = SimParams {
            lab: Lab::Trajectories(vec![lst.clone()]),
            width: 128,
            height: 96,
            profile,
            ..small_sim(1, Condition::Cloudy, 0, 0)
        };
        build_scene(&p.check().unwrap()).unwrap().world
    };
    let cold_sides = window_sides(&world(ProfileName::Cold));
    // Each room looks away from where it opens onto the others, every window in one facade: the
    // office north of the corridor north, the one south of it south, the office entered through
    // 2PO2-A's east side west.
    assert_eq!(cold_sides["2PO2-A"], [(0, 1)], "{cold_sides:?}");
    assert_eq!(cold_sides["2PO1-A"], [(0, -1)], "{cold_sides:?}");
    assert_eq!(cold_sides["1PO-A"], [(-1, 0)], "{cold_sides:?}");
    assert!(cold_sides.values().all(|s| s.len() == 1), "{cold_sides:?}");
    assert!(!cold_sides.contains_key("CR-A") && !cold_sides.contains_key("TL-A"));
    // The grown world leaves the offices' side walls on the outside too: the older profiles,
    // kept as they were, have windows there, in no one facade.
    let clean_sides = window_sides(&world(ProfileName::Clean));
    assert!(clean_sides["2PO1-A"].is_empty(), "{clean_sides:?}");
}

#[test]
fn odometry_drifts_away_from_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let folder = render(
        dir.path(),
        "seq",
        &SimParams {
            frames: None,
            width: 64,
            height: 64,
            ..small_sim(1, Condition::Cloudy, 6, 0)
        },
    );
    let odom = omniloc::cold::read_odometry(&folder.join("odom_scans/odom.tdf")).unwrap();
    let truth = read_places(&folder.join("localization/places.lst")).unwrap();
    assert_eq!(odom.len(), truth.len());
    // Odometry starts at its own origin; compare distances travelled from the start.
    let gap = |k: usize| {
        let (o, t) = (odom[k].pose, truth[k].image.pose);
        let (t0, o0) = (truth[0].image.pose, odom[0].pose);
        let truth_d = (t.x - t0.x).hypot(t.y - t0.y);
        let odom_d = (o.x - o0.x).hypot(o.y - o0.y);
        (truth_d - odom_d).abs()
            + (((o.heading - o0.heading) - (t.heading - t0.heading)).sin()).abs()
    };
    let early = gap(truth.len() / 20);
    let late = gap(truth.len() - 1);
    assert!(
        late > 0.3 && late > 3.0 * early,
        "drift early {early}, late {late}"
    );
    assert!(odom.windows(2).all(|w| w[0].time < w[1].time));
}

#[test]
fn another_path_seed_does_not_retrace_the_training_tour() {
    let world = omniloc::sim::world::builtin_lab();
    let train = omniloc::sim::path::builtin_tour(&world, 0);
    for seed in [1, 2, 3] {
        let test = omniloc::sim::path::builtin_tour(&world, seed);
        // Every room is entered on every tour.
        let rooms: std::collections::BTreeSet<_> = test.iter().map(|p| p.room.as_str()).collect();
        assert_eq!(rooms.len(), 9, "path seed {seed} visits {rooms:?}");
        // Off the corridor and away from doorways (which every tour must pass through), a test tour
        // seldom runs along the training tour: it may cross it, but under a fifth of its places lie on it in
        // the same direction. Places, not poses: turning on the spot gives many poses at one place.
        let doors: Vec<(f64, f64)> = omniloc::sim::world::freiburg_rooms()
            .iter()
            .filter_map(|r| r.door_center())
            .collect();
        let away_from_doors = |q: &&omniloc::sim::path::TourPose| {
            doors
                .iter()
                .all(|d| (q.pose.x - d.0).hypot(q.pose.y - d.1) > 1.3)
        };
        let mut places: Vec<&omniloc::sim::path::TourPose> = test
            .iter()
            .filter(|q| q.room != "CR-A")
            .filter(away_from_doors)
            .collect();
        places.dedup_by(|a, b| a.pose.distance(&b.pose) < 0.01);
        let along = |q: &omniloc::sim::path::TourPose| {
            train.iter().any(|t| {
                let turn =
                    omniloc::cold::wrap_angle(2.0 * (t.pose.heading - q.pose.heading)).abs() / 2.0;
                t.pose.distance(&q.pose) < 0.05 && turn < 15f64.to_radians()
            })
        };
        let retraced = places.iter().filter(|q| along(q)).count();
        assert!(
            retraced * 5 < places.len(),
            "path seed {seed}: {retraced} of {} places in rooms retrace the training tour",
            places.len()
        );
    }
}

/// The calibrated profile: furniture moved between recordings (another seed changes pixels no
/// person or chair covers, the same seed none), the walls and windows where they were, and the
/// camera's auto-exposure lifting the night towards the day's brightness.
#[test]
fn the_cold_profile_moves_furniture_between_recordings_and_exposes_the_night() {
    let cold = |seed: u64| {
        build_scene(
            &SimParams {
                profile: ProfileName::Cold,
                ..small_sim(20, Condition::Cloudy, seed, 0)
            }
            .check()
            .unwrap(),
        )
        .unwrap()
    };
    let (a, b) = (cold(11), cold(12));
    let furniture = |s: &Scene| {
        s.world
            .cells
            .iter()
            .map(|c| (c.kind, c.furniture, c.height.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(furniture(&a), furniture(&cold(11)), "one seed, one layout");
    let moved = furniture(&a)
        .iter()
        .zip(furniture(&b))
        .filter(|(x, y)| **x != *y)
        .count();
    assert!(
        moved > 200,
        "only {moved} cells changed between seeds 11 and 12"
    );
    let structure = |s: &Scene| {
        s.world
            .cells
            .iter()
            .map(|c| matches!(c.kind, Kind::Wall | Kind::Window | Kind::Outside))
            .collect::<Vec<_>>()
    };
    assert_eq!(structure(&a), structure(&b), "walls and windows stay");

    // Auto-exposure: the JPEG of a night frame is far brighter than the clean renderer's.
    let mean_of = |profile: ProfileName, condition: Condition| {
        let scene = build_scene(
            &SimParams {
                profile,
                ..small_sim(20, condition, 3, 0)
            }
            .check()
            .unwrap(),
        )
        .unwrap();
        let r = Renderer::new(&scene, Calibration::centred(320, 240), condition, 3);
        let jpeg = r.render_jpeg(5, 90);
        let img = image::load_from_memory(&jpeg).unwrap().to_luma8();
        img.pixels().map(|p| f64::from(p.0[0])).sum::<f64>() / img.len() as f64
    };
    let (clean_night, cold_night) = (
        mean_of(ProfileName::Clean, Condition::Night),
        mean_of(ProfileName::Cold, Condition::Night),
    );
    let cold_day = mean_of(ProfileName::Cold, Condition::Cloudy);
    assert!(
        cold_night > 1.5 * clean_night && cold_night > 0.6 * cold_day,
        "night mean grey: clean {clean_night:.1}, cold {cold_night:.1}; cold cloudy {cold_day:.1}"
    );
}

/// Two days' runs of one real route differ as two real COLD runs do: seq1 and seq2 of Freiburg
/// share a stretch of route, and where they do, one lies 11.8 cm (standard deviation) to the side
/// of the other, correlated over about a metre. The twin's runs (other seeds) differ by about as
/// much, stay on the free floor of their labelled room, and are named by where they were
/// rendered; the same seed drives the same run.
#[test]
fn another_days_run_of_a_real_route_differs_as_real_runs_do() {
    let Some(cold) = shared_cold() else { return };
    let lst = cold.join("freiburg/seq2_cloudy1/localization/places.lst");
    let scene = |seed| {
        build_scene(
            &SimParams {
                lab: Lab::Trajectories(vec![lst.clone()]),
                frames: None,
                ..small_sim(1, Condition::Cloudy, seed, 0)
            }
            .check()
            .unwrap(),
        )
        .unwrap()
    };
    let (a, b) = (scene(2), scene(3));
    let real = read_places(&lst).unwrap();
    assert_eq!(a.shots.len(), real.len());
    let mut apart = Vec::new();
    for ((sa, sb), place) in a.shots.iter().zip(&b.shots).zip(&real) {
        for s in [sa, sb] {
            assert_eq!(s.room, place.room);
            let cell = a.world.cell_at(s.name.pose.x, s.name.pose.y);
            assert_eq!(
                cell.kind,
                Kind::Free,
                "{} stands in {:?}",
                s.file_name,
                cell.kind
            );
            assert_eq!(s.file_name, s.name.format(), "named by the rendered pose");
            assert_eq!(s.name.time, place.image.time);
        }
        apart.push((sa.name.pose.x - sb.name.pose.x).hypot(sa.name.pose.y - sb.name.pose.y));
    }
    let moved = a
        .shots
        .iter()
        .zip(&real)
        .filter(|(s, p)| s.name.pose != p.image.pose)
        .count();
    assert!(moved > real.len() * 9 / 10, "only {moved} poses moved");
    // Per axis, two runs differ by sqrt(2) x 8.3 cm: 16.6 cm apart on average in the plane.
    let mean = apart.iter().sum::<f64>() / apart.len() as f64;
    assert!(
        (0.08..0.25).contains(&mean),
        "runs {mean:.3} m apart on average"
    );
    assert!(
        apart.iter().all(|d| *d < 0.8),
        "a pose jumped {:.2} m",
        apart.iter().cloned().fold(0.0, f64::max)
    );
    let again = scene(2);
    assert!(again
        .shots
        .iter()
        .zip(&a.shots)
        .all(|(x, y)| x.file_name == y.file_name));
}

/// The Markdown tables of `bench --twin-difficulty`'s output, each as its rows (header and rule
/// left out), the timings in brackets left out of the lines after them.
fn twin_tables(out: &str) -> Vec<Vec<String>> {
    let mut tables = Vec::new();
    let mut rows: Option<Vec<String>> = None;
    for line in out.lines() {
        if line.starts_with("| twin / real COLD") {
            rows = Some(Vec::new());
        } else if line.starts_with("|---") {
            continue;
        } else if line.starts_with("| ") {
            if let Some(r) = rows.as_mut() {
                r.push(line.to_string());
            }
        } else if let Some(r) = rows.take() {
            tables.push(r);
        }
    }
    tables.extend(rows);
    tables
}

#[test]
fn the_twin_bench_scores_each_pair_of_other_days_as_if_it_were_alone() {
    // The training side (the training run described, each classifier's map built, the cloudy
    // figures) is done once for every pair of other days: a pair's table must be the one a run
    // of that pair alone prints, and only the night and sunny columns differ between pairs.
    let Some(cold) = shared_cold() else { return };
    let table = |seeds: &str| {
        ok(&run_omniloc([
            "bench",
            "--twin-difficulty",
            "--cold",
            s(&cold),
            "--route",
            "seq1_cloudy1",
            "--quick",
            "--test-frames",
            "40",
            "--compass-stride",
            "20",
            "--day-seeds",
            seeds,
        ]))
    };
    let alone = table("4,5");
    let both = table("2,3,4,5");
    let (alone_tables, both_tables) = (twin_tables(&alone), twin_tables(&both));
    assert_eq!(alone_tables.len(), 1, "{alone}");
    // Each pair's table, then their mean.
    assert_eq!(both_tables.len(), 3, "{both}");
    assert!(
        both.contains("the mean over the 2 pairs of other days"),
        "{both}"
    );
    assert_eq!(both_tables[1], alone_tables[0], "{both}\n{alone}");
    let column = |row: &str, k: usize| row.split('|').nth(k).unwrap_or_default().to_string();
    let (first, second) = (&both_tables[0], &both_tables[1]);
    assert_eq!(first.len(), second.len());
    assert!(first.len() >= 8, "{both}");
    for (a, b) in first.iter().zip(second) {
        assert_eq!(column(a, 1), column(b, 1), "the row's name\n{both}");
        assert_eq!(column(a, 2), column(b, 2), "the cloudy column\n{both}");
    }
    assert!(
        first
            .iter()
            .zip(second)
            .any(|(a, b)| column(a, 3) != column(b, 3)),
        "other days, other nights\n{both}"
    );
}

#[test]
fn the_room_shift_script_measures_how_far_a_room_moves_on_another_night() {
    // scripts/twin_room_shift.py, which docs/twin.md reads for the night's far misses: the
    // training run against itself moves no room and keeps every room, another night's run of
    // the route moves the office further.
    let Some(cold) = shared_cold() else { return };
    let Some(python) = python_with(&["omniloc", "sklearn"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let lst = cold.join("freiburg/seq2_cloudy1/localization/places.lst");
    let log = |condition: &str, seed: &str| {
        let out = dir.path().join(format!("{condition}-{seed}"));
        ok(&run_omniloc([
            "simulate",
            "--trajectory",
            s(&lst),
            "--condition",
            condition,
            "--seed",
            seed,
            "--frames",
            "500",
            "--output",
            s(&out),
        ]));
        let mcap = out.with_extension("mcap");
        ok(&run_omniloc(["ingest", s(&out), "--output", s(&mcap)]));
        mcap
    };
    let (train, night) = (log("cloudy", "1"), log("night", "2"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/twin_room_shift.py");
    let out = run_ok(Command::new(&python).args([s(&script), s(&train), s(&train), s(&night)]));
    // Per test log: "its shift X (every room's: Y), Z of it towards 1PO-A" and the SVM's hit.
    let shifts: Vec<f64> = out
        .lines()
        .filter_map(|l| l.trim().strip_prefix("its shift "))
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect();
    let svm_hits: Vec<f64> = out
        .lines()
        .filter(|l| !l.starts_with(' '))
        .filter_map(|l| l.split_once(": SVM ")?.1.split('%').next()?.parse().ok())
        .collect();
    assert_eq!(shifts.len(), 2, "{out}");
    assert_eq!(svm_hits.len(), 2, "{out}");
    // The training run's images between map images still differ a little from the nearest one.
    assert!(shifts[0] < 3.0, "the training run against itself\n{out}");
    assert!(
        shifts[1] > 3.0 * shifts[0],
        "another night moves the office\n{out}"
    );
    assert!(svm_hits[0] >= 95.0, "the training run's own rooms\n{out}");
    assert!(svm_hits[1] < svm_hits[0], "{out}");
    assert!(out.contains("by row band, top to bottom: "), "{out}");
}
