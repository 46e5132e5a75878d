//! From JPEG to descriptor at the cost of decoding (issue 38): the grey decode and the table
//! unwarp give what the colour path gave, on real mirror images; the descriptors of the sample
//! logs are the ones omniloc gave before the fast path; an independent numpy implementation of
//! HOG and gist gives omniloc's descriptors.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::*;
use omniloc::descriptor::{
    describe_records, DescriptorConfig, DescriptorKind, GistParams, HogParams,
};
use omniloc::image::{decode_grey, decode_rgb, PanoramaSize, Unwarper};
use omniloc::Calibration;

fn real_jpegs() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for set in ["kaidan-mirror", "vmr-mirror", "office-mirror"] {
        let Some(dir) = shared_realcams(set) else {
            continue;
        };
        let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
            .collect();
        found.sort();
        files.extend(found);
    }
    files
}

#[test]
fn the_grey_decode_is_the_luma_of_the_colour_decode_on_real_mirror_images() {
    let files = real_jpegs();
    for path in &files {
        let jpeg = std::fs::read(path).unwrap();
        let (grey, colour) = (decode_grey(&jpeg).unwrap(), decode_rgb(&jpeg).unwrap());
        assert_eq!(grey.dimensions(), colour.dimensions(), "{}", path.display());
        let (mut sum, mut worst) = (0.0f64, 0.0f64);
        for (g, c) in grey.pixels().zip(colour.pixels()) {
            let luma = 0.299 * f64::from(c[0]) + 0.587 * f64::from(c[1]) + 0.114 * f64::from(c[2]);
            let d = (f64::from(g[0]) - luma).abs();
            sum += d;
            worst = worst.max(d);
        }
        let mean = sum / f64::from(grey.width() * grey.height());
        // JFIF's Y is the luma: they differ by the colour path's rounding (measured: a mean of
        // 0.19 of a level at most, on the Kaidan set) and, where a saturated colour clips in
        // RGB, by a few levels (10 at most measured).
        assert!(mean < 0.35, "{}: mean {mean} levels", path.display());
        assert!(worst <= 16.0, "{}: {worst} levels", path.display());
    }
    eprintln!("{} real images compared", files.len());
}

#[test]
fn the_grey_table_unwarp_is_the_colour_unwarp_to_grey_on_real_mirror_images() {
    for path in real_jpegs() {
        let jpeg = std::fs::read(&path).unwrap();
        let (grey, colour) = (decode_grey(&jpeg).unwrap(), decode_rgb(&jpeg).unwrap());
        let calib = Calibration::centred(grey.width(), grey.height());
        let u = Unwarper::new(&calib, PanoramaSize::default()).unwrap();
        let (a, b) = (u.unwarp_grey(&grey).unwrap(), u.unwarp(&colour).unwrap());
        let mean = a
            .data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| (x - y).abs())
            .sum::<f32>()
            / a.data.len() as f32;
        // Measured 0.0005 (0.14 of a level) at most; the panorama's pixels are far from equal
        // to one another, so a misplaced table would be off by tenths.
        assert!(mean < 0.001, "{}: mean {mean}", path.display());
        let spread = b
            .data
            .iter()
            .fold(0.0f32, |m, v| m.max((v - b.data[0]).abs()));
        assert!(spread > 0.1, "{}: a flat panorama", path.display());
    }
}

/// A float32 NPY file omniloc wrote (`describe --npy`): rows, columns, values.
fn read_npy(path: &Path) -> (usize, usize, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
    let shape = &header[header.find("'shape': (").unwrap() + 10..];
    let shape: Vec<usize> = shape[..shape.find(')').unwrap()]
        .split(',')
        .filter_map(|v| v.trim().parse().ok())
        .collect();
    let values = bytes[10 + header_len..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    (shape[0], shape[1], values)
}

#[test]
fn the_sample_logs_describe_as_they_did_before_the_grey_path() {
    // tests/fixtures/descriptors-before: HOG and gist (the defaults) of the first 6 frames of
    // each sample log, as omniloc gave them from the colour decode and the float unwarp
    // (commit 37558df). The grey decode moves them by the rounding above, no more.
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/descriptors-before");
    let logs = ["train-cloudy", "test-cloudy", "test-night", "test-sunny"];
    let panorama = PanoramaSize::default();
    for (name, kind) in [
        ("hog", DescriptorKind::Hog(HogParams::default())),
        ("gist", DescriptorKind::Gist(GistParams::default())),
    ] {
        let (rows, columns, before) = read_npy(&fixtures.join(format!("{name}.npy")));
        assert_eq!(rows, 6 * logs.len());
        let config = DescriptorConfig::new(panorama, kind);
        let mut worst_cosine = 1.0f32;
        for (l, log) in logs.iter().enumerate() {
            let now = describe_records(&sample(&format!("{log}.mcap")), &config).unwrap();
            for (i, record) in now.iter().take(6).enumerate() {
                let row = &before[(l * 6 + i) * columns..][..columns];
                assert_eq!(record.values.len(), columns);
                let cosine: f32 = row.iter().zip(&record.values).map(|(a, b)| a * b).sum();
                let largest = row
                    .iter()
                    .zip(&record.values)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                // Measured: cosine 0.99996 at worst, 2.5e-3 the largest difference (HOG).
                assert!(cosine > 0.9999, "{name} {log} frame {i}: cosine {cosine}");
                assert!(largest < 5e-3, "{name} {log} frame {i}: {largest}");
                worst_cosine = worst_cosine.min(cosine);
            }
        }
        eprintln!("{name}: cosine to before >= {worst_cosine}");
    }
}

#[test]
fn an_independent_numpy_hog_and_gist_give_omniloc_descriptors() {
    let Some(python) = python_with(&["numpy", "PIL"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("tour");
    simulate_cmd(&folder, "cloudy", "1", "1", "24", &[]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/numpy_peer.py");
    let out = run_ok(Command::new(&python).args([
        s(&script),
        s(&folder),
        "--omniloc",
        env!("CARGO_BIN_EXE_omniloc"),
        "--images",
        "12",
    ]));
    for name in ["hog", "gist"] {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("{name}:")))
            .unwrap_or_else(|| panic!("no {name} line in:\n{out}"));
        let cosine: f64 = line
            .split("cosine min ")
            .nth(1)
            .and_then(|v| v.split(',').next())
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("no cosine in {line}"));
        // The peer is the same method written again (numpy, exact atan2 and hypot, its own box
        // filters and FFTs); measured 1.00000.
        assert!(cosine > 0.9999, "{line}");
    }
}
