//! `omniloc._native`: the library's calls for the `omniloc` Python package. Arrays cross as numpy
//! arrays (rust-numpy), everything with structure as the library's own JSON (the same serde types
//! the command line writes, so both sides agree to the bit); `omniloc/__init__.py` shapes them
//! into the public API. The GIL is released around every piece of work.

use std::path::{Path, PathBuf};

use numpy::ndarray::{Array1, Array2, Array4};
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyReadonlyArray4};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

/// The library's modules under the one name the bindings use (core and method; no rerun).
mod omniloc {
    pub use omniloc_core::*;
    pub use omniloc_method::*;
}

use omniloc::descriptor::{Describer, DescriptorConfig, DescriptorKind};
use omniloc::localize::{
    localize_log, localize_queries, query_of_image, Estimate, LocalizeParams, Method, Query,
    StepTimes,
};
use omniloc::params::Checked;
use omniloc::track::{TrackMode, TrackParams};
use omniloc::{Calibration, Log, Map, MapParams};

create_exception!(
    _native,
    OmnilocError,
    PyException,
    "Any error omniloc reports."
);
create_exception!(
    _native,
    LogError,
    OmnilocError,
    "A log (or recording) that cannot be read: missing, damaged, or not an omniloc log."
);
create_exception!(
    _native,
    MapError,
    OmnilocError,
    "A map that cannot be built, loaded or saved, or one that cannot answer the question asked."
);
create_exception!(
    _native,
    DescriptorError,
    OmnilocError,
    "A descriptor configuration or calibration that cannot describe the images given."
);
create_exception!(_native, InputError, OmnilocError, "Arguments that are wrong in themselves: an unknown name, a value out of range, arrays of the wrong shape.");

fn input(why: impl std::fmt::Display) -> PyErr {
    InputError::new_err(why.to_string())
}

fn log_error(e: impl std::fmt::Display) -> PyErr {
    LogError::new_err(e.to_string())
}

fn map_error(e: impl std::fmt::Display) -> PyErr {
    MapError::new_err(e.to_string())
}

fn describe_error(e: impl std::fmt::Display) -> PyErr {
    DescriptorError::new_err(e.to_string())
}

fn localize_error(e: omniloc::localize::LocalizeError) -> PyErr {
    use omniloc::localize::LocalizeError as E;
    match e {
        E::Map { .. } => map_error(e),
        E::Describe(_) => describe_error(e),
        _ => log_error(e),
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| OmnilocError::new_err(e.to_string()))
}

fn from_json<T: serde::de::DeserializeOwned>(text: &str, what: &str) -> PyResult<T> {
    serde_json::from_str(text).map_err(|e| input(format!("{what}: {e}")))
}

/// Frames of an image log: images decoded to (N, H, W, 3) uint8, and per frame its name, time,
/// ground-truth pose, room and whether the pose is ground truth.
#[pyfunction]
fn read_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    struct Read {
        info: String,
        names: Vec<String>,
        rooms: Vec<String>,
        time_ns: Vec<u64>,
        pose: Vec<[f64; 3]>,
        truth: Vec<bool>,
        images: Array4<u8>,
    }
    let read = py.detach(|| -> PyResult<Read> {
        let log = Log::open(&path).map_err(log_error)?;
        let info = log.info().map_err(log_error)?.clone();
        let frames: Vec<omniloc::Frame> = log
            .frames()
            .map_err(log_error)?
            .collect::<Result<_, _>>()
            .map_err(log_error)?;
        let decoded: Vec<image::RgbImage> = frames
            .par_iter()
            .map(|f| {
                omniloc::image::decode_rgb(&f.jpeg).map_err(|why| {
                    log_error(format!(
                        "{}: frame {} ({}): {why}",
                        path.display(),
                        f.index,
                        f.image_name
                    ))
                })
            })
            .collect::<PyResult<_>>()?;
        let (w, h) = decoded.first().map_or((0, 0), |i| i.dimensions());
        let mut images = Array4::<u8>::zeros((decoded.len(), h as usize, w as usize, 3));
        for (i, img) in decoded.iter().enumerate() {
            if img.dimensions() != (w, h) {
                return Err(log_error(format!(
                    "{}: frame {i} is {}x{}, the first {w}x{h}",
                    path.display(),
                    img.width(),
                    img.height()
                )));
            }
            images
                .index_axis_mut(numpy::ndarray::Axis(0), i)
                .as_slice_mut()
                .ok_or_else(|| OmnilocError::new_err("image buffer not contiguous"))?
                .copy_from_slice(img.as_raw());
        }
        Ok(Read {
            info: to_json(&info)?,
            names: frames.iter().map(|f| f.image_name.clone()).collect(),
            rooms: frames.iter().map(|f| f.room.clone()).collect(),
            time_ns: frames
                .iter()
                .map(|f| omniloc::log::JsonTime::from(f.time).nanos())
                .collect(),
            pose: frames
                .iter()
                .map(|f| [f.pose.x, f.pose.y, f.pose.heading])
                .collect(),
            truth: frames.iter().map(|f| f.truth).collect(),
            images,
        })
    })?;
    let d = PyDict::new(py);
    d.set_item("info", read.info)?;
    d.set_item("name", read.names)?;
    d.set_item("room", read.rooms)?;
    d.set_item("time_ns", Array1::from(read.time_ns).into_pyarray(py))?;
    for (k, key) in ["x", "y", "heading"].iter().enumerate() {
        let col: Array1<f64> = read.pose.iter().map(|p| p[k]).collect();
        d.set_item(*key, col.into_pyarray(py))?;
    }
    d.set_item("truth", Array1::from(read.truth).into_pyarray(py))?;
    d.set_item("images", read.images.into_pyarray(py))?;
    Ok(d)
}

/// The descriptor configuration (JSON) of `name` (hog, gist, cnn) with its defaults, then
/// `overrides` (a JSON object of the descriptor's parameters, and `rows`/`columns` of the panorama).
#[pyfunction]
#[pyo3(signature = (name, overrides = "{}"))]
fn descriptor_config(py: Python<'_>, name: &str, overrides: &str) -> PyResult<String> {
    let name = name.to_string();
    let overrides: serde_json::Map<String, serde_json::Value> =
        from_json(overrides, "descriptor parameters")?;
    py.detach(move || {
        let mut config = match name.as_str() {
            "hog" => MapParams::default().descriptor,
            "gist" => DescriptorConfig::new(
                omniloc::image::PanoramaSize::default(),
                DescriptorKind::Gist(Default::default()),
            ),
            "cnn" => {
                let model = overrides
                    .get("model")
                    .and_then(|m| m.as_str().map(PathBuf::from))
                    .or_else(|| omniloc::descriptor::cnn::default_model().map(PathBuf::from))
                    .ok_or_else(|| {
                        describe_error(format!(
                            "descriptor cnn: no model given and no trained network at {}",
                            omniloc::descriptor::cnn::DEFAULT_MODEL
                        ))
                    })?;
                let p =
                    omniloc::descriptor::CnnParams::for_model(&model).map_err(describe_error)?;
                DescriptorConfig::new(
                    omniloc::image::PanoramaSize::default(),
                    DescriptorKind::Cnn(p),
                )
            }
            other => {
                return Err(input(format!(
                    "descriptor {other:?}: one of hog, gist, cnn"
                )))
            }
        };
        let mut doc =
            serde_json::to_value(&config).map_err(|e| OmnilocError::new_err(e.to_string()))?;
        for (k, v) in overrides {
            let slot = if k == "rows" || k == "columns" {
                &mut doc["panorama"][&k]
            } else {
                let params = &mut doc["descriptor"];
                if params.get(&k).is_none() {
                    return Err(input(format!(
                        "descriptor {name} has no parameter {k:?} (it has {})",
                        params
                            .as_object()
                            .map(|o| o
                                .keys()
                                .filter(|k| *k != "kind")
                                .cloned()
                                .collect::<Vec<_>>()
                                .join(", "))
                            .unwrap_or_default()
                    )));
                }
                &mut params[&k]
            };
            *slot = v;
        }
        config =
            serde_json::from_value(doc).map_err(|e| input(format!("descriptor {name}: {e}")))?;
        config.build().map_err(describe_error)?;
        to_json(&config)
    })
}

/// The calibration (JSON) of the mirror camera of the twin and the COLD labs, as logs record it.
#[pyfunction]
fn calibration_of_log(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    py.detach(|| {
        let log = Log::open(&path).map_err(log_error)?;
        to_json(&log.info().map_err(log_error)?.calibration)
    })
}

fn images_view(images: &PyReadonlyArray4<'_, u8>) -> PyResult<Vec<image::RgbImage>> {
    let a = images.as_array();
    let (n, h, w, c) = a.dim();
    if c != 3 {
        return Err(input(format!(
            "images of shape ({n}, {h}, {w}, {c}): (N, H, W, 3) RGB uint8 expected"
        )));
    }
    (0..n)
        .map(|i| {
            let one = a.index_axis(numpy::ndarray::Axis(0), i);
            let raw: Vec<u8> = one.iter().copied().collect();
            image::RgbImage::from_raw(w as u32, h as u32, raw)
                .ok_or_else(|| input("image buffer of the wrong size"))
        })
        .collect()
}

fn describer(config: &str, calibration: &str) -> PyResult<Describer> {
    let config: DescriptorConfig = from_json(config, "descriptor configuration")?;
    let calibration: Calibration = from_json(calibration, "calibration")?;
    Describer::for_camera(&config, &calibration).map_err(describe_error)
}

fn check_image_size(images: &[image::RgbImage], calibration: &str) -> PyResult<()> {
    let c: Calibration = from_json(calibration, "calibration")?;
    if let Some(img) = images.first() {
        if img.dimensions() != (c.width, c.height) {
            return Err(input(format!(
                "images are {}x{}, the calibration's camera {}x{}",
                img.width(),
                img.height(),
                c.width,
                c.height
            )));
        }
    }
    Ok(())
}

/// Descriptors (N, D) float32 of RGB images (N, H, W, 3) uint8 taken by the camera of
/// `calibration`, with the descriptor of `config` (both JSON).
#[pyfunction]
fn describe<'py>(
    py: Python<'py>,
    images: PyReadonlyArray4<'py, u8>,
    calibration: &str,
    config: &str,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let imgs = images_view(&images)?;
    check_image_size(&imgs, calibration)?;
    let d = describer(config, calibration)?;
    let rows = py.detach(|| -> PyResult<Vec<Vec<f32>>> {
        imgs.par_iter()
            .enumerate()
            .map(|(i, img)| {
                let pano = d
                    .unwarp(img)
                    .map_err(|why| describe_error(format!("image {i}: {why}")))?;
                d.descriptor
                    .describe(&pano)
                    .map_err(|e| describe_error(format!("image {i}: {e}")))
            })
            .collect()
    })?;
    let cols = d.descriptor.len();
    let flat: Vec<f32> = rows.into_iter().flatten().collect();
    let arr = Array2::from_shape_vec((imgs.len(), cols), flat)
        .map_err(|e| OmnilocError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py))
}

/// The estimates report (JSON, as `omniloc report --json` prints it) of estimates (a JSON list
/// of omniloc.Estimate).
#[pyfunction]
fn report(py: Python<'_>, estimates: &str) -> PyResult<String> {
    let estimates: Vec<Estimate> = from_json(estimates, "estimates")?;
    py.detach(|| omniloc::report::pooled_json(&estimates).map_err(input))
}

/// The estimates (JSON list) of estimates logs and `--out-dir` folders, and their failed inputs
/// (JSON list), in the order `omniloc report` reads them.
#[pyfunction]
fn gather(py: Python<'_>, paths: Vec<PathBuf>) -> PyResult<(String, String)> {
    py.detach(|| {
        let g = omniloc::report::gather(&paths).map_err(log_error)?;
        Ok((to_json(&g.estimates)?, to_json(&g.failed)?))
    })
}

/// A two-layer map: zones, the rough classifier, the fine step.
#[pyclass(module = "omniloc._native", frozen)]
struct NativeMap {
    map: Map,
    /// Where it was loaded from or saved to; messages name it.
    path: std::sync::Mutex<Option<PathBuf>>,
}

impl NativeMap {
    fn path(&self) -> PathBuf {
        self.path
            .lock()
            .ok()
            .and_then(|p| p.clone())
            .unwrap_or_else(|| PathBuf::from("<map in memory>"))
    }
}

fn parsed<T>(key: &str, text: &str) -> PyResult<serde_json::Value>
where
    T: std::str::FromStr + serde::Serialize,
    T::Err: std::fmt::Display,
{
    let v: T = text
        .parse()
        .map_err(|e| input(format!("{key} {text:?}: {e}")))?;
    serde_json::to_value(v).map_err(|e| OmnilocError::new_err(e.to_string()))
}

fn method(name: &str) -> PyResult<Method> {
    name.parse::<Method>()
        .map_err(|why| input(format!("method {why}")))
}

fn localize_params(
    method_name: &str,
    min_confidence: Option<f64>,
    limit: Option<usize>,
    allow_other_camera: bool,
    track: Option<Checked<TrackParams>>,
) -> PyResult<Checked<LocalizeParams>> {
    LocalizeParams {
        method: method(method_name)?,
        min_confidence,
        limit,
        skip_map_images: false,
        allow_other_camera,
        track,
        read: omniloc::ReadOptions::default(),
    }
    .check()
    .map_err(input)
}

/// A map's descriptors (N, D) and poses (N, 3).
type MapArrays<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f64>>);

#[pymethods]
impl NativeMap {
    /// Builds a map from logs with the parameters `params` (a JSON object of MapParams fields;
    /// absent ones take the defaults).
    #[staticmethod]
    fn build(py: Python<'_>, logs: Vec<PathBuf>, params: &str) -> PyResult<NativeMap> {
        let mut doc = serde_json::to_value(MapParams::default())
            .map_err(|e| OmnilocError::new_err(e.to_string()))?;
        let given: serde_json::Map<String, serde_json::Value> =
            from_json(params, "map parameters")?;
        for (k, v) in given {
            if doc.get(&k).is_none() {
                return Err(input(format!("no map parameter {k:?}")));
            }
            // The command line's spellings (`spectral:8`, `lda`, `rotation,blur:16`), parsed by
            // the types themselves.
            let v = match (k.as_str(), v.as_str()) {
                ("zones", Some(text)) => parsed::<omniloc::zones::ZoneMethod>(&k, text)?,
                ("rough", Some(text)) => parsed::<omniloc::rough::RoughKind>(&k, text)?,
                ("fine", Some(text)) => parsed::<omniloc::fine::FineKind>(&k, text)?,
                ("augment", Some(text)) => {
                    parsed::<omniloc::image::augment::AugmentParams>(&k, text)?
                }
                _ => v,
            };
            doc[&k] = v;
        }
        let params: MapParams =
            serde_json::from_value(doc).map_err(|e| input(format!("map parameters: {e}")))?;
        let params = params.check().map_err(input)?;
        if logs.is_empty() {
            return Err(input("no logs to build the map from"));
        }
        let map = py.detach(|| {
            omniloc::build_map(&logs, &params, &omniloc::progress::silent).map_err(map_error)
        })?;
        Ok(NativeMap {
            map,
            path: std::sync::Mutex::new(None),
        })
    }

    #[staticmethod]
    #[pyo3(signature = (path, search=None))]
    fn load(py: Python<'_>, path: PathBuf, search: Option<&str>) -> PyResult<NativeMap> {
        let kind: Option<omniloc::search::SearchKind> =
            search.map(str::parse).transpose().map_err(input)?;
        let map = py.detach(|| Map::open(&path, kind).map_err(map_error))?;
        Ok(NativeMap {
            map,
            path: std::sync::Mutex::new(Some(path)),
        })
    }

    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.map.save(&path).map_err(map_error))?;
        if let Ok(mut p) = self.path.lock() {
            *p = Some(path);
        }
        Ok(())
    }

    /// A new map: this one with the recordings `add` added and the sources `remove` taken out
    /// (what `omniloc map update` does; this map is unchanged).
    fn update(
        &self,
        py: Python<'_>,
        add: Vec<PathBuf>,
        remove: Vec<String>,
        retune: bool,
        allow_other_camera: bool,
        date: String,
    ) -> PyResult<NativeMap> {
        let params = omniloc::update::UpdateParams {
            add,
            remove,
            retune,
            allow_other_camera,
            date,
        }
        .check()
        .map_err(map_error)?;
        let (map, _) = py.detach(|| {
            omniloc::update::update_map(&self.map, &params, &omniloc::progress::silent)
                .map_err(map_error)
        })?;
        Ok(NativeMap {
            map,
            path: std::sync::Mutex::new(None),
        })
    }

    /// The map's JSON document (configuration, sources, zones, chosen hyperparameters).
    fn document(&self) -> PyResult<String> {
        to_json(self.map.document())
    }

    /// What `omniloc map info` prints.
    fn summary(&self) -> String {
        let bytes = self
            .path
            .lock()
            .ok()
            .and_then(|p| p.clone())
            .and_then(|p| std::fs::metadata(p).ok())
            .map(|m| m.len());
        self.map.summary(bytes)
    }

    /// The map's descriptor configuration (JSON).
    fn descriptor_config(&self) -> PyResult<String> {
        to_json(&self.map.document().config.descriptor)
    }

    /// The calibration of the map's camera (JSON), when its sources were image logs.
    fn calibration(&self) -> PyResult<Option<String>> {
        self.map
            .document()
            .sources
            .iter()
            .find_map(|s| s.calibration)
            .map(|c| to_json(&c))
            .transpose()
    }

    /// Localizes every frame of a log as `omniloc localize` does; with `track` (causal,
    /// smoothed), also tracks it. The estimates as JSON, in the order the command writes them,
    /// and the warnings.
    #[pyo3(signature = (log, method, min_confidence = None, limit = None, allow_other_camera = false, track = None, strict = false, particles = None, temperature = None, seed = 1))]
    #[allow(clippy::too_many_arguments)]
    fn localize_log(
        &self,
        py: Python<'_>,
        log: PathBuf,
        method: &str,
        min_confidence: Option<f64>,
        limit: Option<usize>,
        allow_other_camera: bool,
        track: Option<&str>,
        strict: bool,
        particles: Option<usize>,
        temperature: Option<f64>,
        seed: u64,
    ) -> PyResult<(String, Vec<String>)> {
        let track = track
            .map(|mode| track_params(mode, strict, particles, temperature, seed))
            .transpose()?;
        let params = localize_params(method, min_confidence, limit, allow_other_camera, track)?;
        let map_path = self.path();
        py.detach(|| {
            let mut all: Vec<Estimate> = Vec::new();
            let summary = localize_log(
                &self.map,
                &map_path,
                &log,
                &params,
                &omniloc::progress::Silent,
                &mut |s| {
                    all.push(s.estimate);
                    Ok(())
                },
            )
            .map_err(localize_error)?;
            Ok((to_json(&all)?, summary.warnings))
        })
    }

    /// Localizes RGB images (N, H, W, 3) uint8 of the camera of `calibration` (JSON).
    #[pyo3(signature = (images, calibration, method, min_confidence = None))]
    fn localize_images(
        &self,
        py: Python<'_>,
        images: PyReadonlyArray4<'_, u8>,
        calibration: &str,
        method: &str,
        min_confidence: Option<f64>,
    ) -> PyResult<String> {
        let imgs = images_view(&images)?;
        check_image_size(&imgs, calibration)?;
        let d = describer(
            &to_json(&self.map.document().config.descriptor)?,
            calibration,
        )?;
        let params = localize_params(method, min_confidence, None, false, None)?;
        let map_path = self.path();
        py.detach(|| {
            let queries: Vec<(Query, StepTimes)> = imgs
                .par_iter()
                .enumerate()
                .map(|(i, img)| {
                    query_of_image(&d, img)
                        .map(|(q, _, m)| (q, m))
                        .map_err(|why| describe_error(format!("image {i}: {why}")))
                })
                .collect::<PyResult<_>>()?;
            let es = localize_queries(&self.map, Path::new("images"), &params, queries)
                .map_err(|e| input(format!("{} ({})", e, map_path.display())))?;
            to_json(&es)
        })
    }

    /// Localizes descriptors (N, D) float32 made with the map's descriptor configuration.
    #[pyo3(signature = (descriptors, method, min_confidence = None))]
    fn localize_descriptors(
        &self,
        py: Python<'_>,
        descriptors: PyReadonlyArray2<'_, f32>,
        method: &str,
        min_confidence: Option<f64>,
    ) -> PyResult<String> {
        let a = descriptors.as_array();
        let queries: Vec<(Query, StepTimes)> = a
            .outer_iter()
            .map(|row| (Query::of_descriptor(row.to_vec()), StepTimes::default()))
            .collect();
        let params = localize_params(method, min_confidence, None, false, None)?;
        py.detach(|| {
            let es = localize_queries(&self.map, Path::new("descriptors"), &params, queries)
                .map_err(input)?;
            to_json(&es)
        })
    }

    /// The map images' descriptors (N, D) float32 and positions (N, 3): x, y, heading.
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<MapArrays<'py>> {
        let poses: Vec<f64> = self
            .map
            .poses()
            .iter()
            .flat_map(|p| [p.x, p.y, p.heading])
            .collect();
        let poses = Array2::from_shape_vec((self.map.poses().len(), 3), poses)
            .map_err(|e| OmnilocError::new_err(e.to_string()))?;
        // The library's ndarray is not numpy's: the rows cross as one standard-layout buffer.
        let d = self.map.descriptors();
        let descriptors = Array2::from_shape_vec(d.dim(), d.as_slice().to_vec())
            .map_err(|e| OmnilocError::new_err(e.to_string()))?;
        Ok((descriptors.into_pyarray(py), poses.into_pyarray(py)))
    }
}

/// Tracking parameters, checked, for `mode` (causal, smoothed).
fn track_params(
    mode: &str,
    strict: bool,
    particles: Option<usize>,
    temperature: Option<f64>,
    seed: u64,
) -> PyResult<Checked<TrackParams>> {
    let mode: TrackMode = match mode {
        "causal" => TrackMode::Causal,
        "smoothed" => TrackMode::Smoothed,
        other => return Err(input(format!("track mode {other:?}: causal or smoothed"))),
    };
    TrackParams {
        mode,
        strict,
        particles: particles.unwrap_or(omniloc::track::DEFAULT_PARTICLES),
        temperature: temperature.unwrap_or(omniloc::track::DEFAULT_TEMPERATURE),
        seed,
    }
    .check()
    .map_err(input)
}

/// The version of the omniloc library underneath.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("OmnilocError", py.get_type::<OmnilocError>())?;
    m.add("LogError", py.get_type::<LogError>())?;
    m.add("MapError", py.get_type::<MapError>())?;
    m.add("DescriptorError", py.get_type::<DescriptorError>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add_class::<NativeMap>()?;
    m.add_function(wrap_pyfunction!(read_log, m)?)?;
    m.add_function(wrap_pyfunction!(descriptor_config, m)?)?;
    m.add_function(wrap_pyfunction!(calibration_of_log, m)?)?;
    m.add_function(wrap_pyfunction!(describe, m)?)?;
    m.add_function(wrap_pyfunction!(report, m)?)?;
    m.add_function(wrap_pyfunction!(gather, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
