//! Describing whole logs: decode -> unwarp -> describe, in parallel batches, in log order.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::progress::Progress;
use rayon::prelude::*;

use super::{Descriptor, DescriptorConfig, DescriptorError};
use crate::fsio::{write_atomic, AtomicOutput, OutputError};
use crate::image::{decode_grey, decode_rgb, ImageError, Panorama, Unwarper};
use crate::log::{
    DescriptorRecord, Frame, Log, LogError, LogInfo, LogWriter, ReadOptions, DESCRIPTOR_METADATA,
};

#[derive(Debug, thiserror::Error)]
pub enum DescribeError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error(transparent)]
    Descriptor(#[from] DescriptorError),
    #[error(transparent)]
    Output(#[from] OutputError),
    /// What watched the run (a rerun recording) failed.
    #[error(transparent)]
    Observer(ObserverError),
    #[error("{log}: frame {index} ({image}): {why}")]
    Frame {
        log: PathBuf,
        index: usize,
        image: String,
        #[source]
        why: FrameError,
    },
    #[error("{log}: calibration: {why}")]
    Calibration {
        log: PathBuf,
        #[source]
        why: ImageError,
    },
    /// A value that does not serialise to JSON (never expected: every field is plain data).
    #[error("{what} does not serialise: {source}")]
    Serialise {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
}

/// Why one image gave no descriptor.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(transparent)]
    Descriptor(#[from] DescriptorError),
}

/// A JPEG decoded as a describer reads it ([`Describer::decode`]).
pub enum Decoded {
    Grey(image::GrayImage),
    Colour(image::RgbImage),
}

/// Frames decoded at once: enough to keep every core busy, few enough to bound memory.
const BATCH: usize = 64;

/// A log with its unwarper and descriptor, ready to stream.
pub struct Describer {
    pub config: DescriptorConfig,
    pub descriptor: Box<dyn Descriptor>,
    pub unwarper: Unwarper,
}

impl Describer {
    pub fn new(
        config: &DescriptorConfig,
        info: &LogInfo,
        log_path: &Path,
    ) -> Result<Self, DescribeError> {
        let unwarper = Unwarper::new(&info.calibration, config.panorama).map_err(|why| {
            DescribeError::Calibration {
                log: log_path.into(),
                why,
            }
        })?;
        Ok(Self {
            config: config.clone(),
            descriptor: config.build()?,
            unwarper,
        })
    }

    /// A describer for images of a camera given by its calibration alone (no log): a caller's
    /// arrays of images.
    pub fn for_camera(
        config: &DescriptorConfig,
        calibration: &crate::cold::Calibration,
    ) -> Result<Self, DescribeError> {
        let unwarper = Unwarper::new(calibration, config.panorama).map_err(|why| {
            DescribeError::Calibration {
                log: "calibration".into(),
                why,
            }
        })?;
        Ok(Self {
            config: config.clone(),
            descriptor: config.build()?,
            unwarper,
        })
    }

    /// Unwarps a decoded image, keeping its colour when the descriptor reads colour.
    pub fn unwarp(&self, rgb: &image::RgbImage) -> Result<Panorama, ImageError> {
        if self.config.reads_color() {
            self.unwarper.unwarp_with_color(rgb)
        } else {
            self.unwarper.unwarp(rgb)
        }
    }

    /// Decodes a JPEG as the descriptor reads it: the grey alone (the JPEG's luma plane), or the
    /// colour for a descriptor that reads colour.
    pub fn decode(&self, jpeg: &[u8]) -> Result<Decoded, ImageError> {
        Ok(if self.config.reads_color() {
            Decoded::Colour(decode_rgb(jpeg)?)
        } else {
            Decoded::Grey(decode_grey(jpeg)?)
        })
    }

    /// The panorama of an image from [`Describer::decode`].
    pub fn unwarp_decoded(&self, image: &Decoded) -> Result<Panorama, ImageError> {
        match image {
            Decoded::Grey(grey) => self.unwarper.unwarp_grey(grey),
            Decoded::Colour(rgb) => self.unwarp(rgb),
        }
    }

    /// One image: decode, unwarp, describe.
    pub fn describe_jpeg(&self, jpeg: &[u8]) -> Result<(Panorama, Vec<f32>), FrameError> {
        let pano = self.unwarp_decoded(&self.decode(jpeg)?)?;
        let values = self.descriptor.describe(&pano)?;
        Ok((pano, values))
    }

    /// Streams every frame of `log` through the descriptor; `sink` sees them in log order.
    pub fn for_each(
        &self,
        log: &Log,
        progress: &dyn Progress,
        mut sink: impl FnMut(Frame, Panorama, Vec<f32>) -> Result<(), DescribeError>,
    ) -> Result<(), DescribeError> {
        let mut frames = log.frames()?;
        loop {
            let batch: Vec<Frame> = frames.by_ref().take(BATCH).collect::<Result<_, _>>()?;
            if batch.is_empty() {
                return Ok(());
            }
            let done: Vec<Result<(Panorama, Vec<f32>), FrameError>> = batch
                .par_iter()
                .map(|f| self.describe_jpeg(&f.jpeg))
                .collect();
            for (frame, result) in batch.into_iter().zip(done) {
                let (pano, values) = result.map_err(|why| DescribeError::Frame {
                    log: log.path().to_path_buf(),
                    index: frame.index,
                    image: frame.image_name.clone(),
                    why,
                })?;
                progress.inc(1);
                sink(frame, pano, values)?;
            }
        }
    }
}

/// Every descriptor of an image log, in memory (for evaluation; `describe_log` streams to files).
pub fn describe_records(
    log_path: &Path,
    config: &DescriptorConfig,
) -> Result<Vec<DescriptorRecord>, DescribeError> {
    let log = Log::open(log_path)?;
    let info = log.info()?.clone();
    let describer = Describer::new(config, &info, log_path)?;
    let mut out = Vec::new();
    describer.for_each(&log, &crate::progress::Silent, |f, _, values| {
        out.push(DescriptorRecord {
            timestamp: f.time.into(),
            image_name: f.image_name,
            room: f.room,
            pose: f.pose,
            values,
            truth: f.truth,
        });
        Ok(())
    })?;
    Ok(out)
}

/// What `describe_log` wrote.
#[derive(Debug, Clone)]
pub struct DescribeReport {
    pub frames: usize,
    pub length: usize,
    pub seconds: f64,
    /// For a log written without CRCs, and for each damaged chunk skipped ([`Log::read_warnings`]).
    pub warnings: Vec<String>,
    /// Damaged chunks skipped under `--skip-bad`, and the frames of the log's count lost with them.
    pub skipped_chunks: usize,
    pub lost_frames: usize,
    /// Panorama cells that look outside the image (a mirror cut by the frame: 0 in every
    /// panorama), and the cells of a panorama.
    pub cells_outside: (usize, usize),
}

/// An error of a [`DescribeObserver`], whatever it writes to.
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// Sees each frame as `describe_log` describes it, in log order, then the end: how a rerun
/// recording of a describe run is made (the rerun layer's `DescribeRecording`) without the
/// descriptors knowing of rerun.
pub trait DescribeObserver {
    fn frame(
        &mut self,
        index: usize,
        panorama: &Panorama,
        record: &DescriptorRecord,
    ) -> Result<(), ObserverError>;
    fn finish(self: Box<Self>) -> Result<(), ObserverError>;
}

/// Where `describe_log` writes.
#[derive(Default)]
pub struct DescribeOutputs {
    pub mcap: Option<PathBuf>,
    /// Writes PREFIX.npy (float32, one row per image) and PREFIX.csv (name, timestamp, x, y, heading, room).
    pub npy_prefix: Option<PathBuf>,
    pub observer: Option<Box<dyn DescribeObserver>>,
}

/// Describes every image of the log at `log_path`. Outputs appear only if everything succeeds.
pub fn describe_log(
    log_path: &Path,
    config: &DescriptorConfig,
    outputs: DescribeOutputs,
    read: ReadOptions,
    progress: &dyn Progress,
) -> Result<DescribeReport, DescribeError> {
    let start = Instant::now();
    let log = Log::open_with(log_path, read)?;
    let info = log.info()?.clone();
    let describer = Describer::new(config, &info, log_path)?;
    progress.set_length(info.frames as u64);
    let config_json = serde_json::to_string(config).map_err(|source| DescribeError::Serialise {
        what: "the descriptor configuration",
        source,
    })?;
    let mut writer = outputs.mcap.as_deref().map(LogWriter::create).transpose()?;
    let mut observer = outputs.observer;
    let mut rows: Vec<f32> = Vec::new();
    // Images without ground truth get empty x, y and heading and `truth` false: never a made-up
    // pose that a script would take for a real one.
    let mut csv = String::from("name,timestamp,x,y,heading,room,truth\n");
    let mut count = 0usize;
    describer.for_each(&log, progress, |frame, pano, values| {
        let record = DescriptorRecord {
            timestamp: frame.time.into(),
            image_name: frame.image_name.clone(),
            room: frame.room.clone(),
            pose: frame.pose,
            values,
            truth: frame.truth,
        };
        if let Some(w) = writer.as_mut() {
            w.write_descriptor(&record, &config_json)?;
        }
        if outputs.npy_prefix.is_some() {
            rows.extend_from_slice(&record.values);
            let pose = if record.truth {
                format!(
                    "{},{},{}",
                    record.pose.x, record.pose.y, record.pose.heading
                )
            } else {
                ",,".to_string()
            };
            csv.push_str(&format!(
                "{},{},{pose},{},{}\n",
                record.image_name, frame.time, record.room, record.truth
            ));
        }
        if let Some(o) = observer.as_mut() {
            o.frame(frame.index, &pano, &record)
                .map_err(DescribeError::Observer)?;
        }
        count += 1;
        Ok(())
    })?;
    let length = describer.descriptor.len();
    if let Some(mut w) = writer {
        let meta = BTreeMap::from([
            ("config".to_string(), config_json.clone()),
            ("source_log".to_string(), log_path.display().to_string()),
            ("length".to_string(), length.to_string()),
        ]);
        w.write_metadata(DESCRIPTOR_METADATA, meta)?;
        // The odometry travels with the descriptors, so a descriptor log can be tracked
        // (`localize --track`) and build a map that knows its robot's odometry error.
        if log.has_topic(crate::log::ODOMETRY_TOPIC) {
            for sample in log.odometry()? {
                w.write_odometry(&sample?)?;
            }
        }
        w.finish(&LogInfo {
            frames: count,
            ..info.clone()
        })?;
    }
    if let Some(prefix) = &outputs.npy_prefix {
        write_npy(&with_ext(prefix, "npy"), count, length, &rows)?;
        write_atomic(&with_ext(prefix, "csv"), csv.as_bytes())?;
    }
    if let Some(o) = observer {
        o.finish().map_err(DescribeError::Observer)?;
    }
    Ok(DescribeReport {
        frames: count,
        length,
        seconds: start.elapsed().as_secs_f64(),
        warnings: log.read_warnings(),
        skipped_chunks: log.skipped_chunks().len(),
        lost_frames: info.frames.saturating_sub(count),
        cells_outside: (
            describer.unwarper.cells_outside(),
            describer.unwarper.outside().len(),
        ),
    })
}

fn with_ext(prefix: &Path, ext: &str) -> PathBuf {
    let mut s = prefix.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// NPY format 1.0, little-endian float32, C order. Written by hand: the format is a 10-byte preamble
/// and a Python-literal header, not worth a dependency on ndarray.
pub fn write_npy(
    path: &Path,
    rows: usize,
    columns: usize,
    data: &[f32],
) -> Result<(), OutputError> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {columns}), }}");
    // Preamble (10 bytes) + header + newline must be a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let out = AtomicOutput::create(path)?;
    let mut w = out.writer()?;
    let err = |source| OutputError {
        path: path.to_path_buf(),
        source,
    };
    w.write_all(b"\x93NUMPY\x01\x00").map_err(err)?;
    w.write_all(&(header.len() as u16).to_le_bytes())
        .map_err(err)?;
    w.write_all(header.as_bytes()).map_err(err)?;
    for v in data {
        w.write_all(&v.to_le_bytes()).map_err(err)?;
    }
    w.flush().map_err(err)?;
    drop(w);
    out.commit()
}
