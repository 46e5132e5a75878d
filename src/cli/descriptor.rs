//! The descriptor flags (`describe`, `map build`, `eval`, `bench`) and how the logs are read.

use std::path::PathBuf;

use anyhow::{bail, Result};
use omniloc_core::image::PanoramaSize;
use omniloc_method::descriptor::{
    cnn, CnnParams, DescriptorConfig, DescriptorKind, GistParams, HogParams,
};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Which {
    /// Histograms of oriented gradients in horizontal bands (fast, robust to turning).
    Hog,
    /// Gabor energy at several scales and orientations in horizontal blocks.
    Gist,
    /// An intermediate layer of a user-supplied ONNX network (--model, --layer).
    Cnn,
}

/// The descriptor flags, shared by `describe` and `bench`.
#[derive(clap::Args, Clone)]
pub struct DescriptorArgs {
    /// Panorama rows after unwarping.
    #[arg(long, default_value_t = PanoramaSize::default().rows)]
    pub rows: usize,
    /// Panorama columns after unwarping (one column = 360/columns degrees of robot heading).
    #[arg(long, default_value_t = PanoramaSize::default().columns)]
    pub columns: usize,
    /// HOG k1: horizontal cells.
    #[arg(long, default_value_t = HogParams::default().cells)]
    pub hog_cells: usize,
    /// HOG b: orientation bins over 180 degrees.
    #[arg(long, default_value_t = HogParams::default().bins)]
    pub hog_bins: usize,
    /// HOG: normalise each cell's histogram before the whole vector (true/false).
    #[arg(long, default_value_t = HogParams::default().normalise_cells, action = clap::ArgAction::Set)]
    pub hog_cell_norm: bool,
    /// HOG: local contrast normalisation radius in pixels before the gradients (0 = off).
    #[arg(long, default_value_t = HogParams::default().prefilter_radius)]
    pub hog_prefilter: usize,
    /// HOG: box smoothing radius in pixels before the gradients (the edge scale; 0 = off).
    #[arg(long, default_value_t = HogParams::default().smoothing)]
    pub hog_smoothing: usize,
    /// gist: local contrast normalisation radius in pixels before the filters (0 = off).
    #[arg(long, default_value_t = GistParams::default().prefilter_radius)]
    pub gist_prefilter: usize,
    /// gist m1: Gabor orientations.
    #[arg(long, default_value_t = GistParams::default().orientations)]
    pub gist_orientations: usize,
    /// gist m2: resolutions (each half the previous).
    #[arg(long, default_value_t = GistParams::default().scales)]
    pub gist_scales: usize,
    /// gist k2: horizontal blocks.
    #[arg(long, default_value_t = GistParams::default().blocks)]
    pub gist_blocks: usize,
    /// gist filter centre frequency, cycles per pixel.
    #[arg(long, default_value_t = GistParams::default().frequency)]
    pub gist_frequency: f32,
    /// CNN: ONNX model file (default: models/efficientnet-lite0.onnx in the current folder, which
    /// the README's two commands write; or e.g. a Places network exported from PyTorch). The input settings below
    /// default to what the model's metadata says it was trained with, else ImageNet's.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// CNN: the layer (node or tensor name) to read, e.g. pool (EfficientNet-Lite0's 1280-d
    /// global pool, its metadata's default) or fc7 of a Places network.
    #[arg(long)]
    pub layer: Option<String>,
    /// CNN: network input size WIDTHxHEIGHT [default: the model's, else 224x224].
    #[arg(long)]
    pub input_size: Option<String>,
    /// CNN: per-channel mean, comma-separated, values in [0,1] [default: the model's, else
    /// ImageNet's 0.485,0.456,0.406]. Three values feed the panorama in colour.
    #[arg(long)]
    pub mean: Option<String>,
    /// CNN: per-channel standard deviation, comma-separated [default: the model's, else
    /// 0.229,0.224,0.225].
    #[arg(long)]
    pub std: Option<String>,
    /// CNN: cut the panorama into N strips of columns stacked top to bottom before resizing to
    /// the input (2: a 128x512 panorama becomes 256x256, squashed neither way) [default: the
    /// model's, else 1].
    #[arg(long)]
    pub tiles: Option<usize>,
    /// CNN: stretch each image to mean 0.5, standard deviation 0.25 before the network (one gain
    /// and offset for all channels: the exposure of the photographs it was trained on, under any
    /// light) [default: the model's, else false].
    #[arg(long)]
    pub standardise: Option<bool>,
}

fn floats(s: &str, what: &str) -> Result<Vec<f32>> {
    cnn::parse_floats(s).map_err(|why| anyhow::anyhow!("--{what}: {why}"))
}

impl DescriptorArgs {
    pub fn panorama(&self) -> PanoramaSize {
        PanoramaSize {
            rows: self.rows,
            columns: self.columns,
        }
    }

    pub fn hog(&self) -> HogParams {
        HogParams {
            cells: self.hog_cells,
            bins: self.hog_bins,
            normalise_cells: self.hog_cell_norm,
            prefilter_radius: self.hog_prefilter,
            smoothing: self.hog_smoothing,
        }
    }

    pub fn gist(&self) -> GistParams {
        GistParams {
            orientations: self.gist_orientations,
            scales: self.gist_scales,
            blocks: self.gist_blocks,
            frequency: self.gist_frequency,
            prefilter_radius: self.gist_prefilter,
        }
    }

    /// The CNN's parameters: the model's own defaults (its metadata), then the flags given.
    pub fn cnn(&self) -> Result<CnnParams> {
        let Some(model) = self
            .model
            .clone()
            .or_else(|| cnn::default_model().map(PathBuf::from))
        else {
            bail!(
                "--descriptor cnn: no --model given and no trained network at {} (the README's two commands write it)",
                cnn::DEFAULT_MODEL
            );
        };
        let mut p = CnnParams::for_model(&model)?;
        if let Some(layer) = &self.layer {
            p.layer = layer.clone();
        }
        if p.layer.is_empty() {
            bail!(
                "{}: the model names no default layer: give --layer NAME",
                model.display()
            );
        }
        if let Some(size) = &self.input_size {
            (p.input_width, p.input_height) = cnn::parse_size(size)
                .ok_or_else(|| anyhow::anyhow!("--input-size {size:?}: expected WIDTHxHEIGHT"))?;
        }
        if let Some(mean) = &self.mean {
            p.mean = floats(mean, "mean")?;
        }
        if let Some(std) = &self.std {
            p.std = floats(std, "std")?;
        }
        if let Some(tiles) = self.tiles {
            p.tiles = tiles;
        }
        if let Some(standardise) = self.standardise {
            p.standardise = standardise;
        }
        p.channels = p.mean.len();
        Ok(p)
    }

    pub fn config(&self, which: Which) -> Result<DescriptorConfig> {
        let kind = match which {
            Which::Hog => DescriptorKind::Hog(self.hog()),
            Which::Gist => DescriptorKind::Gist(self.gist()),
            Which::Cnn => DescriptorKind::Cnn(self.cnn()?),
        };
        Ok(DescriptorConfig::new(self.panorama(), kind))
    }
}

/// How the logs are read; shared by the commands that read image or descriptor logs.
#[derive(clap::Args)]
pub struct ReadArgs {
    /// Read a damaged log chunk by chunk and pass over each chunk that fails its CRC or does
    /// not decompress, with a warning naming it and a count in the summary, instead of refusing
    /// the log. Frames cut by a skipped chunk are dropped, never passed on in part. Needs the
    /// log's summary (its chunk index) intact.
    #[arg(long)]
    pub skip_bad: bool,
}

impl ReadArgs {
    pub fn options(&self) -> omniloc_core::ReadOptions {
        omniloc_core::ReadOptions {
            skip_bad: self.skip_bad,
        }
    }
}
