//! Damaged logs are refused, never read as good data: bit flips anywhere in a log, and truncations,
//! either fail naming the file or (damage in bytes nothing reads) give the clean run's output.

use std::fs;
use std::path::PathBuf;

use crate::common::*;
use omniloc::rng::Rng;

#[test]
fn bit_flipped_and_truncated_logs_are_refused_or_harmless() {
    let dir = tempfile::tempdir().unwrap();
    let clean_log = sample("test-night.mcap");
    let clean_npy = dir.path().join("clean");
    ok(&run_omniloc([
        "describe",
        s(&clean_log),
        "--npy",
        s(&clean_npy),
    ]));
    let clean = fs::read(dir.path().join("clean.npy")).unwrap();
    let bytes = fs::read(&clean_log).unwrap();
    let mut rng = Rng::new(12);
    let damaged = dir.path().join("damaged.mcap");
    let out = dir.path().join("out");
    let (mut refused_count, mut same) = (0, 0);
    for case in 0..40 {
        let mut b = bytes.clone();
        if case % 4 == 3 {
            b.truncate((rng.next_u64() % bytes.len() as u64) as usize);
        } else {
            for _ in 0..1 + rng.next_u64() % 3 {
                let at = (rng.next_u64() % b.len() as u64) as usize;
                b[at] ^= 1 << (rng.next_u64() % 8);
            }
        }
        fs::write(&damaged, &b).unwrap();
        let _ = fs::remove_file(dir.path().join("out.npy"));
        let o = run_omniloc(["describe", s(&damaged), "--npy", s(&out)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "case {case}: {err}");
        if o.status.success() {
            assert_eq!(
                fs::read(dir.path().join("out.npy")).unwrap(),
                clean,
                "case {case}: damaged log read as good data"
            );
            same += 1;
        } else {
            assert!(err.contains("damaged.mcap"), "case {case}: {err}");
            assert!(
                !dir.path().join("out.npy").exists(),
                "case {case}: output left behind"
            );
            refused_count += 1;
        }
    }
    assert!(
        refused_count >= 30,
        "only {refused_count} of 40 refused ({same} harmless)"
    );
}

/// Top-level record boundaries of an MCAP file (after the magic: opcode u8, length u64 LE, body).
fn record_boundaries(bytes: &[u8]) -> Vec<(usize, u8)> {
    let mut at = 8;
    let mut out = Vec::new();
    while at + 9 <= bytes.len() - 8 {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((at, op));
        at += 9 + len;
    }
    out
}

type Frames = Vec<(String, omniloc::Pose2, Vec<u8>)>;

/// Every frame of a log as (name, pose, jpeg) read with `options`, and the chunks skipped; or
/// the error's text.
fn read_with(
    path: &std::path::Path,
    options: omniloc::ReadOptions,
) -> Result<(Frames, Vec<omniloc::log::SkippedChunk>), String> {
    let log = omniloc::Log::open_with(path, options).map_err(|e| e.to_string())?;
    log.info().map_err(|e| e.to_string())?;
    let frames = log
        .frames()
        .map_err(|e| e.to_string())?
        .map(|f| {
            f.map(|f| (f.image_name, f.pose, f.jpeg))
                .map_err(|e| e.to_string())
        })
        .collect::<Result<Frames, _>>()?;
    Ok((frames, log.skipped_chunks()))
}

/// Every frame of a log, streamed as every command reads it, or the error's text.
fn read_all(path: &std::path::Path) -> Result<Frames, String> {
    read_with(path, omniloc::ReadOptions::default()).map(|(frames, _)| frames)
}

/// Every frame of a log read with `--skip-bad`, and the chunks it skipped.
fn read_skipping(
    path: &std::path::Path,
) -> Result<(Frames, Vec<omniloc::log::SkippedChunk>), String> {
    read_with(path, omniloc::ReadOptions { skip_bad: true })
}

#[test]
fn truncation_at_every_record_and_flips_in_every_part_of_a_log_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let clean_path = sample("test-sunny.mcap");
    let bytes = fs::read(&clean_path).unwrap();
    let clean = read_all(&clean_path).unwrap();
    let records = record_boundaries(&bytes);
    // Header (0x01), data (chunks 0x06 and their message indexes 0x07), data end (0x0F), then the
    // summary (from the first record after data end) and the footer (0x02).
    let data_end = records.iter().position(|r| r.1 == 0x0F).unwrap();
    let footer = records.iter().position(|r| r.1 == 0x02).unwrap();
    assert!(records.len() > 20 && data_end < footer, "{records:?}");
    let damaged = dir.path().join("damaged.mcap");
    let check = |b: &[u8], what: &str| {
        fs::write(&damaged, b).unwrap();
        match read_all(&damaged) {
            Ok(frames) => assert!(frames == clean, "{what}: damaged log read as good data"),
            Err(e) => assert!(e.contains("damaged.mcap"), "{what}: {e}"),
        }
    };
    let mut refused = 0;
    for &(at, op) in &records {
        fs::write(&damaged, &bytes[..at]).unwrap();
        let e = read_all(&damaged).expect_err("a truncated log must be refused");
        assert!(
            e.contains("damaged.mcap"),
            "cut at {at} (record 0x{op:02x}): {e}"
        );
        refused += 1;
    }
    let mut rng = Rng::new(33);
    let parts = [
        ("header", 0usize, records[1].0),
        ("chunks", records[1].0, records[data_end].0),
        ("summary", records[data_end + 1].0, records[footer].0),
        ("footer", records[footer].0, bytes.len()),
    ];
    for (part, from, to) in parts {
        for case in 0..12 {
            let mut b = bytes.clone();
            let at = from + (rng.next_u64() as usize) % (to - from);
            b[at] ^= 1 << (rng.next_u64() % 8);
            check(&b, &format!("{part} flip {case} at byte {at}"));
        }
    }
    assert_eq!(refused, records.len());
}

#[test]
fn a_map_truncated_or_flipped_anywhere_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.omap");
    ok(&run_omniloc([
        "map",
        "build",
        s(&sample("train-cloudy.mcap")),
        "-o",
        s(&map),
    ]));
    let bytes = fs::read(&map).unwrap();
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let damaged = dir.path().join("damaged.omap");
    let mut rng = Rng::new(44);
    let mut cases = Vec::new();
    for _ in 0..30 {
        cases.push(("truncated", (rng.next_u64() as usize) % bytes.len()));
    }
    for _ in 0..15 {
        cases.push(("header flip", 8 + (rng.next_u64() as usize) % header_len));
        cases.push((
            "data flip",
            8 + header_len + (rng.next_u64() as usize) % (bytes.len() - 8 - header_len),
        ));
    }
    for (what, at) in cases {
        let mut b = bytes.clone();
        if what == "truncated" {
            b.truncate(at);
        } else {
            b[at] ^= 1 << (rng.next_u64() % 8);
        }
        fs::write(&damaged, &b).unwrap();
        match omniloc::Map::load(&damaged) {
            // A flip in JSON whitespace or a name's case can leave the same map: then it must be
            // the same bytes once written again.
            Ok(m) => assert_eq!(
                m.to_bytes().unwrap(),
                bytes,
                "{what} at {at}: damaged map loaded"
            ),
            Err(e) => assert!(
                e.to_string().contains("damaged.omap"),
                "{what} at {at}: {e}"
            ),
        }
    }
}

#[test]
fn declared_lengths_beyond_the_file_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    // An MCAP header, then a chunk record claiming 4 GB, in a 1 kB file.
    let log = dir.path().join("huge.mcap");
    let mut b = b"\x89MCAP0\r\n".to_vec();
    b.push(0x01);
    b.extend_from_slice(&8u64.to_le_bytes());
    b.extend_from_slice(&[0u8; 8]);
    b.push(0x06);
    b.extend_from_slice(&(4u64 << 30).to_le_bytes());
    b.resize(1024, 0);
    fs::write(&log, &b).unwrap();
    let e = read_all(&log).expect_err("refused");
    assert!(e.contains("huge.mcap"), "{e}");
    // A map whose header claims 4 GB.
    let map = dir.path().join("huge.omap");
    let mut b = (4u64 << 30).to_le_bytes().to_vec();
    b.resize(1024, b' ');
    fs::write(&map, &b).unwrap();
    let e = omniloc::Map::load(&map).err().expect("refused").to_string();
    assert!(e.contains("huge.omap"), "{e}");
    let o = run_omniloc(["describe", s(&log), "--npy", s(&dir.path().join("x"))]);
    refused(&o, &["huge.mcap"]);
}

#[test]
fn a_log_written_without_crcs_is_read_with_one_warning() {
    let dir = tempfile::tempdir().unwrap();
    let clean_log = sample("test-night.mcap");
    let mut b = fs::read(&clean_log).unwrap();
    // As a writer set up without CRCs leaves it: every chunk's, the data section's and the
    // summary's CRC 0.
    for (at, op) in record_boundaries(&b.clone()) {
        let body = at + 9;
        let zero = match op {
            0x06 => Some(body + 24),
            0x0F => Some(body),
            0x02 => Some(body + 16),
            _ => None,
        };
        if let Some(z) = zero {
            b[z..z + 4].copy_from_slice(&[0; 4]);
        }
    }
    let plain = dir.path().join("plain.mcap");
    fs::write(&plain, &b).unwrap();
    let (clean, out) = (dir.path().join("clean"), dir.path().join("out"));
    ok(&run_omniloc([
        "describe",
        s(&clean_log),
        "--npy",
        s(&clean),
    ]));
    let o = run_omniloc(["describe", s(&plain), "--npy", s(&out)]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("written without CRCs").count(), 1, "{err}");
    assert!(err.contains("plain.mcap"), "{err}");
    assert_eq!(
        fs::read(dir.path().join("out.npy")).unwrap(),
        fs::read(dir.path().join("clean.npy")).unwrap()
    );
    // The clean log says nothing.
    let o = run_omniloc(["describe", s(&clean_log), "--npy", s(&out)]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("without CRCs"));
}

/// The frames read are clean frames, in order, with one run of them missing at most per
/// skipped chunk: nothing read from a damaged chunk, nothing altered.
fn assert_clean_subset(read: &Frames, clean: &Frames, skipped: usize, what: &str) {
    let mut runs = 0;
    let mut at = 0;
    for f in read {
        let Some(found) = clean[at..].iter().position(|c| c.0 == f.0) else {
            panic!("{what}: frame {} is not a clean frame in order", f.0);
        };
        assert!(
            clean[at + found] == *f,
            "{what}: frame {} differs from the clean log's",
            f.0
        );
        runs += usize::from(found > 0);
        at += found + 1;
    }
    runs += usize::from(at < clean.len());
    assert!(
        runs <= skipped,
        "{what}: {runs} gaps for {skipped} skipped chunks"
    );
    assert_eq!(read.len() == clean.len(), skipped == 0, "{what}");
}

#[test]
fn skip_bad_passes_over_damaged_chunks_and_reads_the_rest_unaltered() {
    let dir = tempfile::tempdir().unwrap();
    let params = small_sim(240, omniloc::sim::Condition::Cloudy, 8, 8);
    let log = rendered_log(dir.path(), "tour", &params);
    let bytes = fs::read(&log).unwrap();
    let records = record_boundaries(&bytes);
    let chunks: Vec<usize> = records
        .iter()
        .filter(|r| r.1 == 0x06)
        .map(|r| r.0)
        .collect();
    assert!(chunks.len() >= 3, "{} chunks", chunks.len());
    let clean = read_all(&log).unwrap();
    // A clean log reads the same either way, with nothing skipped.
    assert!(read_skipping(&log).unwrap() == (clean.clone(), vec![]));

    // One flip in the compressed data of the second chunk.
    let chunk_len =
        |at: usize| u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
    let mut b = bytes.clone();
    let at = chunks[1] + 9 + chunk_len(chunks[1]) / 2;
    b[at] ^= 0x10;
    let damaged = dir.path().join("damaged.mcap");
    fs::write(&damaged, &b).unwrap();
    assert!(read_all(&damaged).unwrap_err().contains("damaged.mcap"));
    let (frames, skipped) = read_skipping(&damaged).unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert_eq!(
        (skipped[0].number, skipped[0].offset),
        (2, chunks[1] as u64)
    );
    assert!(skipped[0].messages.is_some_and(|n| n > 0), "{skipped:?}");
    assert_clean_subset(&frames, &clean, 1, "middle chunk");
    let lost = clean.len() - frames.len();

    // The command: refused without the flag, leaving nothing; with it, a warning naming the
    // chunk and its offset, the count in the summary line, and only the good frames described.
    let out = dir.path().join("out");
    let o = run_omniloc(["describe", s(&damaged), "--npy", s(&out)]);
    refused(&o, &["damaged.mcap"]);
    assert!(!dir.path().join("out.npy").exists());
    let o = run_omniloc(["describe", s(&damaged), "--npy", s(&out), "--skip-bad"]);
    let stdout = ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("damaged.mcap: chunk 2 at byte {}", chunks[1])),
        "{err}"
    );
    assert!(
        stdout.contains(&format!("skipped 1 damaged chunk(s), {lost} frame(s) lost")),
        "{stdout}"
    );
    let csv = fs::read_to_string(dir.path().join("out.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + frames.len());

    // Localize reads the same way: the estimates of the good frames, the chunk warned.
    let map = dir.path().join("map.omap");
    ok(&run_omniloc(["map", "build", s(&log), "-o", s(&map)]));
    let estimates = dir.path().join("est.mcap");
    let o = run_omniloc(["localize", s(&map), s(&damaged), "-o", s(&estimates)]);
    refused(&o, &["damaged.mcap"]);
    let o = run_omniloc([
        "localize",
        s(&map),
        s(&damaged),
        "-o",
        s(&estimates),
        "--skip-bad",
    ]);
    let stdout = ok(&o);
    assert!(stdout.contains("skipped 1 damaged chunk(s)"), "{stdout}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("chunk 2 at byte"));
    let n = omniloc::Log::open(&estimates)
        .unwrap()
        .estimates::<omniloc::localize::Estimate>()
        .unwrap()
        .count();
    assert_eq!(n, frames.len());

    // The summary says where the chunks are: damage there is refused, flag or not.
    let data_end = records.iter().position(|r| r.1 == 0x0F).unwrap();
    let mut b = bytes.clone();
    let at = records[data_end + 1].0 + 20;
    b[at] ^= 0x01;
    fs::write(&damaged, &b).unwrap();
    let e = read_skipping(&damaged).unwrap_err();
    assert!(e.contains("damaged.mcap") && e.contains("summary"), "{e}");

    // Random flips anywhere in the data section: refused, or good frames only.
    let mut rng = Rng::new(55);
    let (from, to) = (chunks[0], records[data_end].0);
    for case in 0..30 {
        let mut b = bytes.clone();
        let at = from + (rng.next_u64() as usize) % (to - from);
        b[at] ^= 1 << (rng.next_u64() % 8);
        fs::write(&damaged, &b).unwrap();
        match read_skipping(&damaged) {
            Ok((frames, skipped)) => assert_clean_subset(
                &frames,
                &clean,
                skipped.len(),
                &format!("flip {case} at {at}"),
            ),
            Err(e) => assert!(e.contains("damaged.mcap"), "flip {case} at {at}: {e}"),
        }
    }
}

/// Inputs the fuzzers found, kept: each must be refused naming its file, however it is read.
#[test]
fn fuzz_findings_are_refused() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz");
    // A record inside a chunk declaring 7.8 EB: the chunk reader behind `locate_damage` and
    // `--skip-bad` allocated it (an abort, not a panic) before chunks were read with bounded
    // record lengths.
    let log = dir.join("log-huge-inner-record.mcap");
    let streamed = read_all(&log).expect_err("refused");
    assert!(
        streamed.contains("log-huge-inner-record.mcap"),
        "{streamed}"
    );
    match read_skipping(&log) {
        Ok((frames, skipped)) => assert!(frames.is_empty() && !skipped.is_empty()),
        Err(e) => assert!(e.contains("log-huge-inner-record.mcap"), "{e}"),
    }
    // A JPEG of 853 bytes whose frame header claims 64,001 x 16,448 pixels: the grey decode
    // (zune-jpeg, asked for no limit) allocated it and the process ran out of memory.
    let jpeg = std::fs::read(dir.join("jpeg-huge-frame.jpeg")).unwrap();
    for refused in [
        omniloc::image::decode_grey(&jpeg).map(|_| ()),
        omniloc::image::decode_rgb(&jpeg).map(|_| ()),
    ] {
        let why = refused.expect_err("refused").to_string();
        assert!(why.contains("16448x64001"), "{why}");
    }
}

/// The clauses of an error line (split at ": " and "; "), each said once.
fn says_each_reason_once(err: &str) {
    let line = err.trim();
    assert!(
        line.starts_with("error: ") && line.lines().count() == 1,
        "{err}"
    );
    let mut seen = std::collections::BTreeSet::new();
    for clause in line.split(": ").flat_map(|c| c.split("; ")) {
        let clause = clause.trim();
        // Short clauses ("frame 3", a file name) may well repeat in a sentence of their own.
        if clause.len() >= 12 {
            assert!(seen.insert(clause), "{clause:?} said twice: {err}");
        }
    }
}

#[test]
fn errors_of_ingest_and_describe_say_their_reason_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let folder = render(
        d,
        "tour",
        &small_sim(6, omniloc::sim::Condition::Cloudy, 1, 0),
    );
    let images = omniloc::cold::jpeg_files(&folder.join("omni_cam")).unwrap();
    // A CMYK JPEG in place of one frame: ingest checks its structure, describe refuses it.
    let cmyk = folder.parent().unwrap().join("cmyk");
    fs::create_dir_all(&cmyk).unwrap();
    copy_dir(&folder, &cmyk);
    let target = cmyk.join("omni_cam").join(images[2].file_name().unwrap());
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 80)
        .encode(
            &vec![128u8; 320 * 240 * 4],
            320,
            240,
            jpeg_encoder::ColorType::Cmyk,
        )
        .unwrap();
    fs::write(&target, &jpeg).unwrap();
    let cmyk_log = d.join("cmyk.mcap");
    ok(&run_omniloc(["ingest", s(&cmyk), "-o", s(&cmyk_log)]));
    let o = run_omniloc(["describe", s(&cmyk_log), "-o", s(&d.join("cmyk-d.mcap"))]);
    refused(&o, &["cmyk.mcap", "frame 2", "4 colour components"]);
    says_each_reason_once(&String::from_utf8_lossy(&o.stderr));
    // A truncated frame, a log that is not one, a missing file, a folder that is neither.
    let truncated = d.join("truncated");
    copy_dir(&folder, &truncated);
    let cut = truncated
        .join("omni_cam")
        .join(images[1].file_name().unwrap());
    let bytes = fs::read(&cut).unwrap();
    fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let junk = d.join("junk.mcap");
    fs::write(&junk, b"not an mcap at all").unwrap();
    let half_log = d.join("half.mcap");
    let whole = fs::read(sample("test-night.mcap")).unwrap();
    fs::write(&half_log, &whole[..whole.len() / 2]).unwrap();
    let out = d.join("out.mcap");
    let calibration = d.join("c.json");
    let cases: Vec<Vec<&str>> = vec![
        vec!["ingest", s(&truncated), "-o", s(&out)],
        vec!["ingest", "/nonexistent/real-bz2.bag", "-o", s(&out)],
        vec!["ingest", s(d), "-o", s(&out)],
        vec![
            "ingest",
            s(&folder),
            "-o",
            s(&out),
            "--center",
            "160,120",
            "--radii",
            "29,900",
        ],
        vec!["describe", s(&junk), "-o", s(&out)],
        vec!["describe", s(&half_log), "-o", s(&out)],
        vec!["describe", "/nonexistent/log.mcap", "-o", s(&out)],
        vec!["calibrate", s(d), "-o", s(&calibration)],
    ];
    for args in cases {
        let o = run_omniloc(&args);
        assert!(!o.status.success(), "{args:?} accepted");
        says_each_reason_once(&String::from_utf8_lossy(&o.stderr));
        assert!(!out.exists(), "{args:?} left {}", out.display());
    }
}

/// A ROS 1 bag record: header fields (name=value), then data.
fn ros1_record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let mut header = Vec::new();
    for (name, value) in fields {
        let field = [name.as_bytes(), b"=", value].concat();
        header.extend_from_slice(&(field.len() as u32).to_le_bytes());
        header.extend_from_slice(&field);
    }
    let mut out = (header.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out
}

/// Runs omniloc with at most 1 GB of address space (a good recording needs under 500 MB), so that
/// a reader that believed a length field of 4 GB would fail to allocate and abort, not refuse.
fn run_bounded(args: &[&str]) -> std::process::Output {
    let bin = omniloc().get_program().to_owned();
    let mut line = format!("ulimit -v 1000000; exec '{}'", bin.to_string_lossy());
    for a in args {
        line += &format!(" '{a}'");
    }
    std::process::Command::new("sh")
        .args(["-c", &line])
        .output()
        .unwrap()
}

#[test]
fn length_fields_of_recordings_never_allocate_beyond_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let huge = 0xFFFF_FF00u32.to_le_bytes();
    // ROS 1: a bag header, then a bz2 chunk declaring 4 GB uncompressed in a 5 kB file ...
    let bag_header = |chunks: u32| {
        let mut b = b"#ROSBAG V2.0\n".to_vec();
        b.extend(ros1_record(
            &[
                ("op", &[0x03]),
                ("index_pos", &0u64.to_le_bytes()),
                ("conn_count", &0u32.to_le_bytes()),
                ("chunk_count", &chunks.to_le_bytes()),
            ],
            &[b' '; 4000],
        ));
        b
    };
    let mut chunk = bag_header(1);
    chunk.extend(ros1_record(
        &[("op", &[0x05]), ("compression", b"bz2"), ("size", &huge)],
        b"BZh91AY&SY not really bzip2",
    ));
    // ... and a record whose header claims 4 GB, and one whose data does.
    let mut header_len = bag_header(1);
    header_len.extend_from_slice(&huge);
    header_len.extend_from_slice(&[0u8; 64]);
    let mut data_len = bag_header(1);
    let record = ros1_record(
        &[
            ("op", &[0x05]),
            ("compression", b"none"),
            ("size", &16u32.to_le_bytes()),
        ],
        b"",
    );
    data_len.extend_from_slice(&record[..record.len() - 4]);
    data_len.extend_from_slice(&huge);
    data_len.extend_from_slice(&[0u8; 64]);
    // ROS 2 CDR: a CompressedImage whose byte sequence claims 4 GB, in an MCAP file.
    let mut cdr = vec![0u8, 1, 0, 0];
    cdr.extend_from_slice(&7i32.to_le_bytes());
    cdr.extend_from_slice(&0u32.to_le_bytes());
    for text in ["cam\0", "jpeg\0"] {
        while cdr.len() % 4 != 0 {
            cdr.push(0);
        }
        cdr.extend_from_slice(&(text.len() as u32).to_le_bytes());
        cdr.extend_from_slice(text.as_bytes());
    }
    while cdr.len() % 4 != 0 {
        cdr.push(0);
    }
    cdr.extend_from_slice(&huge);
    cdr.extend_from_slice(&[0xFF, 0xD8, 0xFF, 0xD9]);
    let one_message = |path: &std::path::Path, schema: &str, encoding: &str, data: &[u8]| {
        let file = std::io::BufWriter::new(fs::File::create(path).unwrap());
        let mut w = mcap::Writer::new(file).unwrap();
        let schema_encoding = if encoding == "cdr" {
            "ros2msg"
        } else {
            encoding
        };
        let schema = w.add_schema(schema, schema_encoding, b"").unwrap();
        let channel = w
            .add_channel(
                schema,
                "/camera/image/compressed",
                encoding,
                &Default::default(),
            )
            .unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 0,
            log_time: 1_000_000_000,
            publish_time: 1_000_000_000,
        };
        w.write_to_known_channel(&header, data).unwrap();
        w.finish().unwrap();
    };
    let mcap_path = d.join("cdr.mcap");
    one_message(&mcap_path, "sensor_msgs/msg/CompressedImage", "cdr", &cdr);
    // Foxglove protobuf: a CompressedImage whose data field (2, length-delimited) claims 4 GB.
    let protobuf_path = d.join("protobuf.mcap");
    let protobuf = [0x12, 0xF0, 0xFF, 0xFF, 0xFF, 0x0F, 0xFF, 0xD8, 0xFF, 0xD9];
    one_message(
        &protobuf_path,
        "foxglove.CompressedImage",
        "protobuf",
        &protobuf,
    );
    let cases = [
        ("chunk.bag", chunk),
        ("header.bag", header_len),
        ("data.bag", data_len),
    ];
    let mut files: Vec<PathBuf> = Vec::new();
    for (name, bytes) in cases {
        let p = d.join(name);
        fs::write(&p, bytes).unwrap();
        files.push(p);
    }
    files.push(mcap_path);
    files.push(protobuf_path);
    for file in &files {
        let name = file.file_name().unwrap().to_str().unwrap();
        let out = d.join(format!("{name}.out.mcap"));
        // `inspect` lists topics (it may not decode a payload); `ingest` reads everything. Each
        // refuses in one line naming the file, with the exit status of bad input, and is never
        // killed by a failed allocation (an abort: status 134, or a signal).
        for (args, must_refuse) in [
            (vec!["inspect", s(file)], false),
            (vec!["ingest", s(file), "-o", s(&out)], true),
        ] {
            let o = run_bounded(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            let code = o.status.code();
            assert!(
                code == Some(65) || (!must_refuse && code == Some(0)),
                "{args:?}: status {code:?}: {err}"
            );
            if code == Some(65) {
                assert!(
                    err.contains(name) && err.trim().lines().count() == 1,
                    "{args:?}: {err}"
                );
            }
            assert!(!err.contains("memory allocation"), "{args:?}: {err}");
            assert!(!out.exists());
        }
    }
}
