//! The `.omap` file (its layout: the module documentation of [`crate::map`]): the model's
//! arrays and document written and read back, with every stated size checked on reading.

use std::path::{Path, PathBuf};

use ndarray::Array2;

use super::searchers::Searchers;
use super::{
    Descriptors, Map, MapDocument, MapError, Model, DOCUMENT_KEY, KIND, MAP_FORMAT_VERSION,
};
use crate::cold::Pose2;
use crate::compass;
use crate::fine::regression::ZoneRegressor;
use crate::fine::FineKind;
use crate::odometry::Motion;
use crate::rough::{load_model, FittedRough, Standardiser};
use crate::search::{set_names, SearchKind, StoredGraphs, StoredIndex, StoredLists};
use crate::store::{SharedBytes, Store};
use crate::zones::Zones;

impl Map {
    /// Reads and verifies a map: its checksum, kind, format version and every stated size;
    /// searched through its stored graphs where it keeps them, else indexed ([`Map::open`]
    /// chooses).
    pub fn load(path: &Path) -> Result<Self, MapError> {
        Self::open(path, None)
    }

    /// [`Map::load`], searched as `search` says (None: as [`Map::load`]).
    pub fn open(path: &Path, search: Option<SearchKind>) -> Result<Self, MapError> {
        let bad = |why: String| MapError::Format {
            path: path.into(),
            why,
        };
        let (store, json) = Store::read(path, DOCUMENT_KEY, "an omniloc map")?;
        let document = read_document(&json).map_err(bad)?;
        let model = read_model(&store, document, path)?;
        let index = read_index(&store, &model, path)?;
        let graphs = read_graphs(&store, model.zones.len())?;
        Ok(Map {
            model,
            searchers: Searchers::new(search, index, graphs),
        })
    }

    /// The file's bytes (what [`Map::save`] writes).
    pub fn to_bytes(&self) -> Result<Vec<u8>, MapError> {
        Ok(self
            .to_store()
            .to_bytes(DOCUMENT_KEY, &self.document_json()?)?)
    }

    /// Writes the map atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), MapError> {
        self.to_store()
            .write(path, DOCUMENT_KEY, &self.document_json()?)?;
        Ok(())
    }

    fn document_json(&self) -> Result<String, MapError> {
        serde_json::to_string(&self.model.document).map_err(|source| MapError::Serialise {
            what: "the map document",
            source,
        })
    }

    fn to_store(&self) -> Store {
        let mut s = Store::new();
        let m = &self.model;
        put_images(&mut s, m);
        if let Some(index) = self.searchers.index_to_store(m) {
            put_index(&mut s, &index, m.descriptors.ncols());
        }
        // Under the graph kind the file keeps the large sets' graphs.
        if let Some(graphs) = self.searchers.graphs_to_store(m) {
            let sets =
                set_names(graphs.zones.len()).zip(graphs.zones.iter().chain([&graphs.global]));
            for (name, bytes) in sets {
                if let Some(bytes) = bytes {
                    s.put_u8(&format!("{name}.graph"), &[bytes.len()], bytes);
                }
            }
        }
        put_odometry(&mut s, m);
        s
    }
}

/// The images' arrays, the zones', the standardiser's and the two layers' models.
fn put_images(s: &mut Store, m: &Model) {
    let (n, len) = m.descriptors.dim();
    s.put_f32("images.descriptors", &[n, len], m.descriptors.as_slice());
    let poses: Vec<f64> = m.poses.iter().flat_map(|p| [p.x, p.y, p.heading]).collect();
    s.put_f64("images.poses", &[n, 3], &poses);
    let zone: Vec<u32> = m.zones.assignment.iter().map(|z| *z as u32).collect();
    s.put_u32("images.zone", &[n], &zone);
    s.put_u32("images.source", &[n], &m.source);
    let block: Vec<u32> = m.block.iter().map(|b| *b as u32).collect();
    s.put_u32("images.block", &[n], &block);
    let k = m.zones.len();
    let representatives: Vec<f32> = m.zones.representatives.iter().copied().collect();
    s.put_f32("zones.representatives", &[k, len], &representatives);
    s.put_f64("standardiser.mean", &[len], &m.standardiser.mean);
    s.put_f64("standardiser.scale", &[len], &m.standardiser.scale);
    let _ = m.rough.model.save(s, "rough");
    for (z, r) in m.regressors.iter().enumerate() {
        r.save(s, &format!("fine.{z}"));
    }
    if let Some(e) = &m.edges {
        s.put_u8("images.compass", &[n, compass::ROWS, compass::COLUMNS], e);
    }
    if let Some(sig) = &m.signatures {
        s.put_f32(
            "images.signature",
            &[n, compass::BANDS, compass::COLUMNS],
            sig,
        );
    }
}

fn put_index(s: &mut Store, index: &StoredIndex, len: usize) {
    let width = index.width();
    s.put_f32("search.mean", &[len], &index.mean);
    s.put_f32("search.axes", &[width, len], &index.axes);
    let sets = set_names(index.zones.len()).zip(index.zones.iter().chain([&index.global]));
    for (name, lists) in sets {
        let Some(lists) = lists else { continue };
        let count = lists.starts.len() - 1;
        s.put_f32(
            &format!("{name}.centroids"),
            &[count, width],
            &lists.centroids,
        );
        s.put_u32(&format!("{name}.starts"), &[count + 1], &lists.starts);
        s.put_u32(&format!("{name}.order"), &[lists.order.len()], &lists.order);
    }
}

fn put_odometry(s: &mut Store, m: &Model) {
    if m.odometry_steps.is_empty() {
        return;
    }
    let count = m.odometry_steps.len();
    let steps: Vec<f64> = m
        .odometry_steps
        .iter()
        .flat_map(|(o, t)| [o.forward, o.side, o.turn, t.forward, t.side, t.turn])
        .collect();
    s.put_f64("odometry.steps", &[count, 6], &steps);
    s.put_u32("odometry.source", &[count], &m.odometry_source);
}

/// The document, of this kind and format version, its stated sizes agreeing with each other.
fn read_document(json: &str) -> Result<MapDocument, String> {
    let head: serde_json::Value =
        serde_json::from_str(json).map_err(|e| format!("map document: {e}"))?;
    if head["kind"] != KIND {
        return Err(format!("not an omniloc map (kind {})", head["kind"]));
    }
    let version = head["format_version"].as_u64().unwrap_or(0);
    if version != u64::from(MAP_FORMAT_VERSION) {
        return Err(format!(
            "map format version {version}; this omniloc ({}) reads version {MAP_FORMAT_VERSION}: rebuild the map with `omniloc map build`",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let document: MapDocument =
        serde_json::from_value(head).map_err(|e| format!("map document: {e}"))?;
    let (n, k) = (document.images, document.zone_names.len());
    if document.image_names.len() != n
        || document.image_rooms.len() != n
        || document.zone_sizes.len() != k
        || k == 0
    {
        return Err("the document's stated sizes disagree with each other".into());
    }
    Ok(document)
}

fn format_error(path: &Path) -> impl Fn(String) -> MapError + '_ {
    move |why| MapError::Format {
        path: PathBuf::from(path),
        why,
    }
}

/// The model the file stores, each array of the size the document states.
fn read_model(store: &Store, document: MapDocument, path: &Path) -> Result<Model, MapError> {
    let bad = format_error(path);
    let (n, len) = (document.images, document.length);
    let (_, d) = store.f32_shared("images.descriptors", &[Some(n), Some(len)])?;
    let (_, p) = store.f64("images.poses", &[Some(n), Some(3)])?;
    let zones = read_zones(store, &document, path)?;
    let (_, source) = store.u32("images.source", &[Some(n)])?;
    let (_, block) = store.u32("images.block", &[Some(n)])?;
    let (_, mean) = store.f64("standardiser.mean", &[Some(len)])?;
    let (_, scale) = store.f64("standardiser.scale", &[Some(len)])?;
    let k = zones.len();
    let model = load_model(
        document.rough.kind,
        store,
        "rough",
        &document.rough.model,
        k,
        len,
    )?;
    let regressors = read_regressors(store, &document, path)?;
    let (odometry_steps, odometry_source) = read_odometry(store, &document, path)?;
    Ok(Model {
        descriptors: Descriptors::new(n, len, d)
            .ok_or_else(|| bad("images.descriptors: not n x length values".into()))?,
        poses: p
            .chunks_exact(3)
            .map(|c| Pose2 {
                x: c[0],
                y: c[1],
                heading: c[2],
            })
            .collect(),
        source,
        block: block.iter().map(|b| *b as usize).collect(),
        members: Model::members_of(&zones),
        zones,
        standardiser: Standardiser { mean, scale },
        rough: FittedRough {
            model,
            report: document.rough.clone(),
        },
        regressors,
        edges: read_optional(store, "images.compass", |name| {
            let shape = [Some(n), Some(compass::ROWS), Some(compass::COLUMNS)];
            Ok(store.u8(name, &shape)?.1)
        })?,
        signatures: read_optional(store, "images.signature", |name| {
            let shape = [Some(n), Some(compass::BANDS), Some(compass::COLUMNS)];
            Ok(store.f32(name, &shape)?.1)
        })?,
        odometry_steps,
        odometry_source,
        document,
    })
}

/// `read(name)` where the file holds `name`.
fn read_optional<T>(
    store: &Store,
    name: &str,
    read: impl FnOnce(&str) -> Result<T, MapError>,
) -> Result<Option<T>, MapError> {
    if store.contains(name) {
        read(name).map(Some)
    } else {
        Ok(None)
    }
}

fn read_zones(store: &Store, document: &MapDocument, path: &Path) -> Result<Zones, MapError> {
    let bad = format_error(path);
    let (n, len, k) = (document.images, document.length, document.zone_names.len());
    let (_, zone) = store.u32("images.zone", &[Some(n)])?;
    let (_, reps) = store.f32("zones.representatives", &[Some(k), Some(len)])?;
    let assignment: Vec<usize> = zone.iter().map(|z| *z as usize).collect();
    if assignment.iter().any(|z| *z >= k) {
        return Err(bad("images.zone names a zone the map does not have".into()));
    }
    Ok(Zones {
        method: document.config.zones,
        names: document.zone_names.clone(),
        assignment,
        representatives: Array2::from_shape_vec((k, len), reps).map_err(|e| bad(e.to_string()))?,
        silhouettes: document.silhouettes.clone(),
        bandwidth: document.bandwidth,
    })
}

fn read_regressors(
    store: &Store,
    document: &MapDocument,
    path: &Path,
) -> Result<Vec<ZoneRegressor>, MapError> {
    if document.config.fine != FineKind::Regression {
        return Ok(Vec::new());
    }
    let k = document.zone_names.len();
    if document.fine_zones.len() != k {
        return Err(format_error(path)(format!(
            "{} regression networks for {k} zones",
            document.fine_zones.len()
        )));
    }
    let regressors = document.fine_zones.iter().enumerate().map(|(z, report)| {
        ZoneRegressor::load(store, &format!("fine.{z}"), document.length, report.clone())
    });
    Ok(regressors.collect::<Result<_, _>>()?)
}

type Steps = (Vec<(Motion, Motion)>, Vec<u32>);

fn read_odometry(store: &Store, document: &MapDocument, path: &Path) -> Result<Steps, MapError> {
    if !store.contains("odometry.steps") {
        return Ok((Vec::new(), Vec::new()));
    }
    let (shape_of, steps) = store.f64("odometry.steps", &[None, Some(6)])?;
    let (_, from) = store.u32("odometry.source", &[Some(shape_of[0])])?;
    if from.iter().any(|s| *s as usize >= document.sources.len()) {
        return Err(format_error(path)(
            "odometry.source names a source the map does not have".into(),
        ));
    }
    let motion = |c: &[f64]| Motion {
        forward: c[0],
        side: c[1],
        turn: c[2],
    };
    let steps = steps
        .chunks_exact(6)
        .map(|c| (motion(&c[..3]), motion(&c[3..])))
        .collect();
    Ok((steps, from))
}

/// The stored index, checked against the model's sets.
fn read_index(store: &Store, model: &Model, path: &Path) -> Result<Option<StoredIndex>, MapError> {
    if !store.contains("search.axes") {
        return Ok(None);
    }
    let (n, len) = model.descriptors.dim();
    let (_, mean) = store.f32("search.mean", &[Some(len)])?;
    let (_, axes) = store.f32("search.axes", &[None, Some(len)])?;
    let width = axes.len() / len.max(1);
    let lists = |name: String| -> Result<Option<StoredLists>, MapError> {
        read_optional(store, &format!("{name}.order"), |order| {
            Ok(StoredLists {
                centroids: store
                    .f32(&format!("{name}.centroids"), &[None, Some(width)])?
                    .1,
                starts: store.u32(&format!("{name}.starts"), &[None])?.1,
                order: store.u32(order, &[None])?.1,
            })
        })
    };
    let mut zones = set_names(model.zones.len())
        .map(lists)
        .collect::<Result<Vec<_>, _>>()?;
    let global = zones.pop().flatten();
    let index = StoredIndex {
        mean,
        axes,
        zones,
        global,
    };
    index
        .check(n, len, &model.members)
        .map_err(format_error(path))?;
    Ok(Some(index))
}

/// The stored graphs, left in the file: read (and checked against the sets) at the first graph
/// search.
fn read_graphs(store: &Store, zones: usize) -> Result<Option<StoredGraphs>, MapError> {
    let graph = |set: String| -> Result<Option<SharedBytes>, MapError> {
        read_optional(store, &format!("{set}.graph"), |name| {
            Ok(store.u8_shared(name, &[None])?.1)
        })
    };
    let mut zone_graphs = set_names(zones).map(graph).collect::<Result<Vec<_>, _>>()?;
    let global_graph = zone_graphs.pop().flatten();
    Ok(StoredGraphs::of(zone_graphs, global_graph))
}
