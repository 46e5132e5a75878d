//! A CNN's intermediate layer as the descriptor: a pretrained network supplied as an ONNX file,
//! run in pure Rust by tract; the output of the named layer (e.g. `fc7` of a Places network,
//! 4096 values) is flattened and L2-normalised.
//!
//! The panorama (in colour for a three-channel network, which was trained on colour photographs;
//! grey replicated otherwise) is cut into `tiles` strips stacked top to bottom (1: as is), resized
//! (bilinear) to the network's input and normalised per channel as `(v - mean) / std` with `v` in
//! [0, 1]; all of it is in the params. Photographs go through the same code
//! ([`Panorama::from_rgb_image`], [`Cnn::layer_output`]), which is how a converted network is checked.

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tract_onnx::prelude::*;

use super::{check_size, l2_normalise, Descriptor, DescriptorError};
use crate::image::{Panorama, PanoramaSize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CnnParams {
    /// Path of the ONNX model file.
    pub model: String,
    /// Name of the layer (node or output tensor) whose output is the descriptor.
    pub layer: String,
    /// Network input size (NCHW); a panorama is resized to it.
    pub input_width: usize,
    pub input_height: usize,
    pub channels: usize,
    /// Per-channel normalisation; ImageNet/Places defaults.
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    /// The panorama is cut into this many strips of columns, stacked top to bottom, before the
    /// resize: 2 turns a 128 x 512 panorama into a square 256 x 256 without squashing it.
    #[serde(default = "one")]
    pub tiles: usize,
    /// Stretch each image to mean 0.5 and standard deviation 0.25 (one gain and offset for all
    /// channels) before the normalisation: the exposure the network saw in its photographs,
    /// whatever the light (the role local contrast normalisation plays for HOG and gist).
    #[serde(default)]
    pub standardise: bool,
}

fn one() -> usize {
    1
}

impl CnnParams {
    pub fn new(model: impl Into<String>, layer: impl Into<String>) -> Self {
        Self {
            model: model.into(),
            layer: layer.into(),
            input_width: 224,
            input_height: 224,
            channels: 3,
            mean: vec![0.485, 0.456, 0.406],
            std: vec![0.229, 0.224, 0.225],
            tiles: 1,
            standardise: false,
        }
    }

    /// Parameters for the model at `path`: the input it was trained with and the layer to read
    /// where the model says so in its metadata (`omniloc.input_size` WxH, `omniloc.mean`,
    /// `omniloc.std`, `omniloc.tiles`, `omniloc.layer`, as scripts/efficientnet_lite0_onnx.py
    /// writes them), else ImageNet's 224x224 and mean/std and no layer (the caller names one).
    pub fn for_model(path: &Path) -> Result<Self, DescriptorError> {
        let model_err = |why: String| DescriptorError::Model {
            path: path.display().to_string(),
            why,
        };
        if !path.is_file() {
            return Err(model_err("no such file".into()));
        }
        let proto = tract_onnx::onnx()
            .proto_model_for_path(path)
            .map_err(|e| model_err(format!("not a readable ONNX model: {}", root_cause(&e))))?;
        let mut p = Self::new(path.display().to_string(), "");
        for entry in &proto.metadata_props {
            let bad =
                |what: &str| model_err(format!("metadata {}={:?}: {what}", entry.key, entry.value));
            let floats = || parse_floats(&entry.value).map_err(|why| bad(&why));
            match entry.key.as_str() {
                "omniloc.mean" => p.mean = floats()?,
                "omniloc.std" => p.std = floats()?,
                "omniloc.tiles" => p.tiles = entry.value.parse().map_err(|_| bad("not a count"))?,
                "omniloc.standardise" => {
                    p.standardise = entry.value.parse().map_err(|_| bad("not true or false"))?
                }
                "omniloc.layer" => p.layer = entry.value.clone(),
                "omniloc.input_size" => {
                    let (w, h) = parse_size(&entry.value).ok_or_else(|| bad("not WxH"))?;
                    p.input_width = w;
                    p.input_height = h;
                }
                _ => {}
            }
        }
        p.channels = p.mean.len();
        Ok(p)
    }

    /// Loads the model, cuts it at `layer` and checks one run on the input shape.
    pub fn check(self, panorama: PanoramaSize) -> Result<Cnn, DescriptorError> {
        let model_path = self.model.clone();
        let model_err = |why: String| DescriptorError::Model {
            path: model_path.clone(),
            why,
        };
        if self.input_width == 0
            || self.input_height == 0
            || self.input_width > 4096
            || self.input_height > 4096
        {
            return Err(DescriptorError::Params(format!(
                "CNN input {}x{} must be 1..4096 per side",
                self.input_width, self.input_height
            )));
        }
        if !(1..=4).contains(&self.channels)
            || self.mean.len() != self.channels
            || self.std.len() != self.channels
        {
            return Err(DescriptorError::Params(format!(
                "CNN channels {} need as many means ({}) and stds ({})",
                self.channels,
                self.mean.len(),
                self.std.len()
            )));
        }
        if !(1..=16).contains(&self.tiles) || !panorama.columns.is_multiple_of(self.tiles) {
            return Err(DescriptorError::Params(format!(
                "CNN tiles {} must be 1..16 and divide the panorama's {} columns",
                self.tiles, panorama.columns
            )));
        }
        // Not positive, or NaN.
        if self
            .std
            .iter()
            .any(|s| s.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
        {
            return Err(DescriptorError::Params(
                "CNN std values must be positive".into(),
            ));
        }
        let path = Path::new(&self.model);
        if !path.is_file() {
            return Err(model_err("no such file".into()));
        }
        let mut model = tract_onnx::onnx()
            .model_for_path(path)
            .map_err(|e| model_err(format!("not a readable ONNX model: {}", root_cause(&e))))?;
        let names: Vec<String> = model.nodes().iter().map(|n| n.name.clone()).collect();
        model
            .select_outputs_by_name([self.layer.as_str()])
            .map_err(|_| {
                model_err(format!(
                    "no layer named {:?}; its layers are: {}",
                    self.layer,
                    names.join(", ")
                ))
            })?;
        let shape = [1, self.channels, self.input_height, self.input_width];
        let plan = model
            .with_input_fact(0, f32::fact(shape).into())
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| model_err(format!("refuses input shape {shape:?}: {}", root_cause(&e))))?;
        let mut cnn = Cnn {
            params: self,
            panorama,
            plan,
            len: 0,
        };
        let probe = cnn
            .layer_output(&Panorama::new(panorama.rows, panorama.columns))
            .map_err(|e| match e {
                DescriptorError::Model { why, .. } => {
                    model_err(format!("refuses input shape {shape:?}: {why}"))
                }
                other => other,
            })?;
        if probe.is_empty() {
            return Err(model_err(format!(
                "layer {:?} has an empty output",
                cnn.params.layer
            )));
        }
        cnn.len = probe.len();
        Ok(cnn)
    }
}

/// `WIDTHxHEIGHT`, e.g. `224x224`.
pub fn parse_size(s: &str) -> Option<(usize, usize)> {
    let (w, h) = s.split_once('x')?;
    Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
}

/// Comma-separated numbers, e.g. a per-channel mean `0.5,0.5,0.5`.
pub fn parse_floats(s: &str) -> Result<Vec<f32>, String> {
    s.split(',')
        .map(|v| {
            v.trim()
                .parse::<f32>()
                .map_err(|_| format!("{v:?} is not a number"))
        })
        .collect()
}

/// Where `describe`, `bench` and `eval` look for the trained network when no `--model` is given
/// (the README's two commands write it there), relative to the current folder.
pub const DEFAULT_MODEL: &str = "models/efficientnet-lite0.onnx";

/// [`DEFAULT_MODEL`], where it is present.
pub fn default_model() -> Option<&'static Path> {
    Some(Path::new(DEFAULT_MODEL)).filter(|p| p.is_file())
}

/// tract's errors chain context; the first line says what went wrong.
fn root_cause(e: &TractError) -> String {
    format!("{e:#}").lines().next().unwrap_or("").to_string()
}

pub struct Cnn {
    params: CnnParams,
    panorama: PanoramaSize,
    plan: Arc<TypedRunnableModel>,
    len: usize,
}

impl std::fmt::Debug for Cnn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cnn")
            .field("params", &self.params)
            .field("len", &self.len)
            .finish()
    }
}

impl Cnn {
    /// The network's input for a panorama (or a photograph): strips stacked, resized bilinearly
    /// (columns wrap: the panorama is a full circle), normalised.
    fn input(&self, p: &Panorama) -> Tensor {
        let (w, h, ch) = (
            self.params.input_width,
            self.params.input_height,
            self.params.channels,
        );
        let tiles = self.params.tiles.max(1);
        let strip = p.columns as f32 / tiles as f32;
        let band = h as f32 / tiles as f32;
        let color = ch == 3 && p.color.is_some();
        let mut data = vec![0.0f32; ch * w * h];
        for y in 0..h {
            let t = (((y as f32 + 0.5) / band) as usize).min(tiles - 1);
            let sy = (((y as f32 + 0.5) - t as f32 * band) * p.rows as f32 / band - 0.5)
                .clamp(0.0, (p.rows - 1) as f32);
            let (y0, fy) = (sy.floor() as usize, sy.fract());
            let y1 = (y0 + 1).min(p.rows - 1);
            for x in 0..w {
                let sx = (x as f32 + 0.5) * strip / w as f32 - 0.5 + t as f32 * strip;
                let x0f = sx.floor();
                let fx = sx - x0f;
                let x0 = (x0f as isize).rem_euclid(p.columns as isize) as usize;
                let x1 = (x0 + 1) % p.columns;
                // Channel c of the colour, or the grey (c = None) replicated to every channel.
                let bilinear = |c: Option<usize>| {
                    let at = |r: usize, col: usize| match c {
                        Some(c) => p.channel_at(c, r, col),
                        None => p.at(r, col),
                    };
                    let top = at(y0, x0) * (1.0 - fx) + at(y0, x1) * fx;
                    let bottom = at(y1, x0) * (1.0 - fx) + at(y1, x1) * fx;
                    top * (1.0 - fy) + bottom * fy
                };
                let grey = (!color).then(|| bilinear(None));
                for c in 0..ch {
                    data[(c * h + y) * w + x] = grey.unwrap_or_else(|| bilinear(Some(c)));
                }
            }
        }
        let (gain, offset) = if self.params.standardise {
            let n = data.len() as f64;
            let mean = data.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
            let var = data
                .iter()
                .map(|&v| (f64::from(v) - mean).powi(2))
                .sum::<f64>()
                / n;
            let gain = 0.25 / var.sqrt().max(1e-3);
            (gain as f32, (0.5 - mean * gain) as f32)
        } else {
            (1.0, 0.0)
        };
        let plane = w * h;
        for (c, values) in data.chunks_mut(plane).enumerate() {
            let (mean, std) = (self.params.mean[c], self.params.std[c]);
            for v in values {
                *v = (*v * gain + offset - mean) / std;
            }
        }
        // The shape and the data length agree by construction.
        Tensor::from_shape(&[1, ch, h, w], &data)
            .unwrap_or_else(|_| Tensor::zero::<f32>(&[1, ch, h, w]).unwrap_or_default())
    }

    /// The named layer's raw output (not normalised) for a panorama or a photograph of any
    /// size: it is resized to the network's input like every panorama.
    pub fn layer_output(&self, p: &Panorama) -> Result<Vec<f32>, DescriptorError> {
        let model_err = |why: String| DescriptorError::Model {
            path: self.params.model.clone(),
            why,
        };
        if p.rows == 0 || p.columns == 0 || p.data.len() != p.rows * p.columns {
            return Err(DescriptorError::Params(format!(
                "an image of {}x{} pixels with {} values",
                p.columns,
                p.rows,
                p.data.len()
            )));
        }
        let out = self
            .plan
            .run(tvec!(self.input(p).into()))
            .map_err(|e| model_err(root_cause(&e)))?;
        let first = out.first().ok_or_else(|| model_err("no output".into()))?;
        let view = first
            .to_plain_array_view::<f32>()
            .map_err(|e| model_err(format!("layer output is not f32: {}", root_cause(&e))))?;
        Ok(view.iter().copied().collect())
    }
}

impl Descriptor for Cnn {
    fn len(&self) -> usize {
        self.len
    }

    fn describe(&self, p: &Panorama) -> Result<Vec<f32>, DescriptorError> {
        check_size(self.panorama, p)?;
        let mut v = self.layer_output(p)?;
        l2_normalise(&mut v);
        Ok(v)
    }
}

/// A tiny convolutional network with fixed pseudo-random weights, as ONNX bytes: two 3x3 conv
/// layers, global pooling, `fc7` (32 values) and `fc8` + softmax. It is not trained; tests and the
/// benchmark use it to exercise the real ONNX loading and layer-cutting path without a download.
pub fn tiny_network(input_width: usize, input_height: usize) -> Vec<u8> {
    use prost::Message;
    use tract_onnx::pb::{
        attribute_proto::AttributeType, tensor_proto::DataType, tensor_shape_proto, type_proto,
        AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, TensorProto,
        TensorShapeProto, TypeProto, ValueInfoProto,
    };
    let mut state = 0x1234_5678u64;
    let mut weights = |n: usize, scale: f32| -> Vec<f32> {
        (0..n)
            .map(|_| {
                state = crate::rng::hash64(state.wrapping_add(0x9E37_79B9_7F4A_7C15));
                ((state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
            })
            .collect()
    };
    let tensor = |name: &str, dims: &[i64], data: Vec<f32>| TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: DataType::Float as i32,
        float_data: data,
        ..Default::default()
    };
    let ints = |name: &str, v: &[i64]| AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    };
    let int = |name: &str, v: i64| AttributeProto {
        name: name.into(),
        r#type: AttributeType::Int as i32,
        i: v,
        ..Default::default()
    };
    let node = |name: &str, op: &str, inputs: &[&str], attrs: Vec<AttributeProto>| NodeProto {
        name: name.into(),
        op_type: op.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![name.to_string()],
        attribute: attrs,
        ..Default::default()
    };
    let value = |name: &str, dims: &[i64]| ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: DataType::Float as i32,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|&d| tensor_shape_proto::Dimension {
                            value: Some(tensor_shape_proto::dimension::Value::DimValue(d)),
                            ..Default::default()
                        })
                        .collect(),
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    };
    let conv_attrs = || {
        vec![
            ints("kernel_shape", &[3, 3]),
            ints("strides", &[2, 2]),
            ints("pads", &[1, 1, 1, 1]),
        ]
    };
    let graph = GraphProto {
        name: "omniloc-tiny".into(),
        node: vec![
            node(
                "conv1",
                "Conv",
                &["image", "conv1.w", "conv1.b"],
                conv_attrs(),
            ),
            node("relu1", "Relu", &["conv1"], vec![]),
            node(
                "conv2",
                "Conv",
                &["relu1", "conv2.w", "conv2.b"],
                conv_attrs(),
            ),
            node("relu2", "Relu", &["conv2"], vec![]),
            node("pool", "GlobalAveragePool", &["relu2"], vec![]),
            node("flatten", "Flatten", &["pool"], vec![int("axis", 1)]),
            node(
                "fc7",
                "Gemm",
                &["flatten", "fc7.w", "fc7.b"],
                vec![int("transB", 1)],
            ),
            node("relu7", "Relu", &["fc7"], vec![]),
            node(
                "fc8",
                "Gemm",
                &["relu7", "fc8.w", "fc8.b"],
                vec![int("transB", 1)],
            ),
            node("prob", "Softmax", &["fc8"], vec![int("axis", 1)]),
        ],
        initializer: vec![
            tensor("conv1.w", &[8, 3, 3, 3], weights(8 * 27, 0.5)),
            tensor("conv1.b", &[8], weights(8, 0.1)),
            tensor("conv2.w", &[16, 8, 3, 3], weights(16 * 72, 0.3)),
            tensor("conv2.b", &[16], weights(16, 0.1)),
            tensor("fc7.w", &[32, 16], weights(32 * 16, 0.5)),
            tensor("fc7.b", &[32], weights(32, 0.1)),
            tensor("fc8.w", &[10, 32], weights(320, 0.5)),
            tensor("fc8.b", &[10], weights(10, 0.1)),
        ],
        input: vec![value(
            "image",
            &[1, 3, input_height as i64, input_width as i64],
        )],
        output: vec![value("prob", &[1, 10])],
        ..Default::default()
    };
    let model = ModelProto {
        ir_version: 7,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        producer_name: "omniloc".into(),
        graph: Some(graph),
        ..Default::default()
    };
    model.encode_to_vec()
}
