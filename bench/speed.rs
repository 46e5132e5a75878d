//! `omniloc bench --speed-only`: each stage from JPEG to pose, timed on the same images on one
//! thread and on all, as ratios to the full colour JPEG decode measured in the same run (the
//! machines are noisy: only ratios from one run mean something).

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use omniloc::compass;
use omniloc::descriptor::{Describer, DescriptorConfig, DescriptorKind};
use omniloc::image::{decode_grey, decode_rgb, Unwarper};
use omniloc::localize::{locate, query_of_jpeg, Method};
use omniloc::{build_map, Log, MapParams};
use rayon::prelude::*;

use crate::common::params_text;

/// Per image, ms, on one thread and on all; `x decode` is against the full colour decode.
struct Table {
    decode_ms: f64,
    decode_all_ms: f64,
    threads: usize,
}

impl Table {
    fn header(&self) {
        println!(
            "{:<44} {:>12} {:>11} {:>9} {:>9}",
            "stage", "ms/img 1 thr", "ms/img all", "speed-up", "x decode"
        );
    }
    fn row(&self, name: &str, (one, all): (f64, f64)) {
        println!(
            "{name:<44} {one:>12.3} {all:>11.3} {:>8.2}x {:>8.2}x",
            one / all,
            one / self.decode_ms
        );
    }
}

/// One and all threads of a stage.
fn timed<T: Sync>(items: &[T], f: impl Fn(&T) + Sync) -> (f64, f64) {
    (
        time_per_image(items, false, &f),
        time_per_image(items, true, &f),
    )
}

/// ms per image: the fastest of at least five passes over the items (and as many as fit in
/// about 0.3 s). On a shared machine a pass is only ever slowed by others, so the fastest is the
/// stage's own cost; every row, the baseline included, is measured alike.
fn time_per_image<T: Sync>(items: &[T], parallel: bool, f: impl Fn(&T) + Sync) -> f64 {
    let start = Instant::now();
    let mut fastest = f64::MAX;
    let mut passes = 0usize;
    while passes < 5 || start.elapsed().as_secs_f64() < 0.3 {
        let pass = Instant::now();
        if parallel {
            items.par_iter().for_each(&f);
        } else {
            items.iter().for_each(&f);
        }
        fastest = fastest.min(pass.elapsed().as_secs_f64());
        passes += 1;
    }
    fastest * 1000.0 / items.len().max(1) as f64
}

pub fn run(train: &Path, images: usize, configs: &[DescriptorConfig], thin: f64) -> Result<()> {
    let log = Log::open(train)?;
    let info = log.info()?.clone();
    let jpegs: Vec<Vec<u8>> = log
        .frames()?
        .take(images.max(1))
        .map(|f| f.map(|f| f.jpeg))
        .collect::<Result<_, _>>()?;
    let threads = rayon::current_num_threads();
    println!(
        "speed: {} images of {}x{} from {}, panorama {}x{}, {} threads ({} cores)",
        jpegs.len(),
        info.calibration.width,
        info.calibration.height,
        train.display(),
        configs[0].panorama.rows,
        configs[0].panorama.columns,
        threads,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let decode = timed(&jpegs, |j| {
        let _ = decode_rgb(j);
    });
    let table = Table {
        decode_ms: decode.0,
        decode_all_ms: decode.1,
        threads,
    };
    table.header();
    table.row("decode JPEG, colour (the baseline)", decode);
    decoders(&table, &jpegs);
    reading(&table, train, &jpegs)?;
    unwarps(&table, &info.calibration, configs, &jpegs)?;
    descriptors(&table, &info.calibration, configs, &jpegs)?;
    decode_to_pose(&table, train, &info.calibration, &jpegs, configs, thin)?;
    Ok(())
}

/// The decodes a panorama could start from, on the same images: the grey (the JPEG's luma
/// plane, what the pipeline decodes), and DCT-domain scaling, the one pure-Rust decoder that
/// scales (jpeg-decoder; libjpeg-turbo's, through C, is measured in docs/measurements.md).
fn decoders(table: &Table, jpegs: &[Vec<u8>]) {
    table.row(
        "decode JPEG, grey (the pipeline's)",
        timed(jpegs, |j| {
            let _ = decode_grey(j);
        }),
    );
    for denominator in [2u16, 4] {
        table.row(
            &format!("decode JPEG, colour 1/{denominator} (jpeg-decoder)"),
            timed(jpegs, |j| {
                let mut d = jpeg_decoder::Decoder::new(j.as_slice());
                if d.read_info().is_ok() {
                    if let Some(i) = d.info() {
                        let _ = d.scale(i.width / denominator, i.height / denominator);
                        let _ = d.decode();
                    }
                }
            }),
        );
    }
}

/// What verifying a log costs: the reader checks a CRC-32 over every decompressed chunk (the
/// frames' bytes) as it streams; here the same checksum over the same bytes, beside streaming
/// the whole log (decompression, CRCs, decoding the messages) per frame.
fn reading(table: &Table, train: &Path, jpegs: &[Vec<u8>]) -> Result<()> {
    let crc = timed(jpegs, |j| {
        let _ = crc32fast::hash(j);
    });
    table.row("CRC-32 of the frame (check)", crc);
    let t = Instant::now();
    let streamed = Log::open(train)?
        .frames()?
        .try_fold(0usize, |n, f| f.map(|_| n + 1))?;
    let stream_ms = t.elapsed().as_secs_f64() * 1000.0 / streamed.max(1) as f64;
    println!(
        "{:<44} {:>12.3} {:>11} {:>9} {:>8.2}x   (the CRC is {:.1} % of it)",
        "stream the log, verified",
        stream_ms,
        "-",
        "-",
        stream_ms / table.decode_ms,
        100.0 * crc.0 / stream_ms
    );
    Ok(())
}

/// The unwarps, each timed on an image decoded just before it, as in the pipeline: the decoded
/// image is then in cache (timed over a hundred decoded images in turn, each came from memory).
fn unwarps(
    table: &Table,
    calibration: &omniloc::cold::Calibration,
    configs: &[DescriptorConfig],
    jpegs: &[Vec<u8>],
) -> Result<()> {
    let unwarper = Unwarper::new(calibration, configs[0].panorama).map_err(anyhow::Error::msg)?;
    let grey = |j: &Vec<u8>| decode_grey(j).ok();
    let colour = |j: &Vec<u8>| decode_rgb(j).ok();
    table.row(
        "unwarp the grey (the pipeline's)",
        timed_after(jpegs, grey, |g| {
            g.as_ref().map(|g| unwarper.unwarp_grey(g));
        }),
    );
    table.row(
        "unwarp the colour to grey",
        timed_after(jpegs, colour, |c| {
            c.as_ref().map(|c| unwarper.unwarp(c));
        }),
    );
    table.row(
        "unwarp keeping colour (a CNN)",
        timed_after(jpegs, colour, |c| {
            c.as_ref().map(|c| unwarper.unwarp_with_color(c));
        }),
    );
    Ok(())
}

/// One and all threads of a stage timed alone on what `before` makes of each item just before
/// it (untimed): the fastest of five passes, ms per image; on all threads the stage's time summed
/// over the images and shared by the threads.
fn timed_after<T: Sync, U>(
    items: &[T],
    before: impl Fn(&T) -> U + Sync,
    stage: impl Fn(&U) + Sync,
) -> (f64, f64) {
    let alone = |item: &T| {
        let input = before(item);
        let t = Instant::now();
        stage(&input);
        t.elapsed().as_secs_f64()
    };
    let fastest = |parallel: bool| {
        (0..5)
            .map(|_| {
                if parallel {
                    items.par_iter().map(alone).sum::<f64>() / rayon::current_num_threads() as f64
                } else {
                    items.iter().map(alone).sum::<f64>()
                }
            })
            .fold(f64::MAX, f64::min)
            * 1000.0
            / items.len().max(1) as f64
    };
    (fastest(false), fastest(true))
}

/// Each descriptor on the panoramas the pipeline gives it (grey, or colour for a CNN trained on
/// colour), and the visual compass's edge image and signature that every query carries.
fn descriptors(
    table: &Table,
    calibration: &omniloc::cold::Calibration,
    configs: &[DescriptorConfig],
    jpegs: &[Vec<u8>],
) -> Result<()> {
    for c in configs {
        let describer = Describer::for_camera(c, calibration)?;
        let panoramas: Vec<_> = jpegs
            .iter()
            .map(|j| describer.unwarp_decoded(&describer.decode(j)?))
            .collect::<Result<_, _>>()
            .map_err(anyhow::Error::msg)?;
        let d = &describer.descriptor;
        table.row(
            &format!("{} {} ({})", c.name(), params_text(c), d.len()),
            timed(&panoramas, |p| {
                let _ = d.describe(p);
            }),
        );
        if c == &configs[0] {
            table.row(
                "compass edge image + signature",
                timed(&panoramas, |p| {
                    let _ = compass::signature(&compass::edge_image(p));
                }),
            );
        }
    }
    Ok(())
}

/// From the JPEG to the pose, as `localize` does each image: the default map (HOG, LDA,
/// retrieval) and the same with gist, built from the training log; the timed images are its
/// first frames (retrieval costs the same whether or not an image is in the map).
fn decode_to_pose(
    table: &Table,
    train: &Path,
    calibration: &omniloc::cold::Calibration,
    jpegs: &[Vec<u8>],
    configs: &[DescriptorConfig],
    thin: f64,
) -> Result<()> {
    let gist = configs
        .iter()
        .find(|c| matches!(c.descriptor, DescriptorKind::Gist(_)));
    for (name, descriptor) in [
        ("default map (hog, lda, retrieval)", None),
        ("gist map", gist),
    ] {
        let mut params = MapParams {
            thin_metres: thin,
            ..MapParams::default()
        };
        if let Some(config) = descriptor {
            params.descriptor = config.clone();
        }
        let map = build_map(
            &[train.to_path_buf()],
            &params.check()?,
            &omniloc::progress::silent,
        )
        .with_context(|| format!("building the {name}"))?;
        let describer = Describer::for_camera(&map.document().config.descriptor, calibration)?;
        let to_pose = |j: &Vec<u8>| {
            if let Ok((query, _, _)) = query_of_jpeg(&describer, j) {
                let _ = locate(&map, Method::Hierarchical, &query);
            }
        };
        let (one, all) = timed(jpegs, to_pose);
        table.row(&format!("decode to pose: {name}"), (one, all));
        println!(
            "  {:.0} images/s a core on {} threads, the colour decode alone {:.0}: {:.2}x its cost",
            1000.0 / (all * table.threads as f64),
            table.threads,
            1000.0 / (table.decode_all_ms * table.threads as f64),
            one / table.decode_ms
        );
    }
    Ok(())
}
