//! `omniloc map info`: what a map holds, as text.

use super::Map;
use crate::search::StoredLists;
use crate::store::SharedBytes;

impl Map {
    /// How the map's sets are searched, for [`Map::summary`].
    fn index_summary(&self) -> String {
        let from = crate::search::APPROXIMATE_FROM;
        let Some(index) = self.searchers.stored_index() else {
            let lists = if !self.model.has_indexed_set() {
                format!("search: every set exact (under {from} images each)\n")
            } else {
                "search index: not in the file (built at the first search)\n".into()
            };
            return lists + &self.graph_summary();
        };
        let lists = |l: &StoredLists| l.starts.len() - 1;
        let mut s = format!(
            "search index: stored, on {} principal axes; the whole map: {}",
            index.width(),
            index
                .global
                .as_ref()
                .map_or("exact".to_string(), |l| format!("{} lists", lists(l)))
        );
        let zones: Vec<String> = index
            .zones
            .iter()
            .zip(&self.model.document.zone_names)
            .filter_map(|(l, name)| Some(format!("{name} {}", lists(l.as_ref()?))))
            .collect();
        if !zones.is_empty() {
            s += &format!("; zones (lists): {}", zones.join(", "));
        }
        s + &format!("; other sets exact (under {from} images)\n") + &self.graph_summary()
    }

    /// The graphs the file keeps (`map build --search graph`), if any.
    fn graph_summary(&self) -> String {
        let Some(graphs) = self.searchers.stored_graphs() else {
            return String::new();
        };
        let mb = |b: &SharedBytes| format!("{:.1} MB", b.len() as f64 / 1e6);
        let mut sets: Vec<String> = graphs
            .zones
            .iter()
            .zip(&self.model.document.zone_names)
            .filter_map(|(g, name)| Some(format!("{name} {}", mb(g.as_ref()?))))
            .collect();
        if let Some(g) = &graphs.global {
            sets.push(format!("the whole map {}", mb(g)));
        }
        format!(
            "search graphs: stored (localize searches through them unless --search says otherwise): {}\n",
            sets.join(", ")
        )
    }

    /// A readable summary (`omniloc map info`).
    pub fn summary(&self, file_bytes: Option<u64>) -> String {
        let d = &self.model.document;
        let mut s = String::new();
        let c = &d.config;
        s += &format!(
            "omniloc map, format version {} (omniloc {})\n",
            d.format_version, d.omniloc_version
        );
        if let Some(b) = file_bytes {
            s += &format!("size: {:.2} MB\n", b as f64 / 1e6);
        }
        s += &format!(
            "descriptor: {} {} ({} values, panorama {}x{})\n",
            c.descriptor.name(),
            serde_json::to_string(&c.descriptor.descriptor).unwrap_or_else(|e| e.to_string()),
            d.length,
            c.descriptor.panorama.rows,
            c.descriptor.panorama.columns
        );
        s +=
            &format!(
            "training: {} images (thinned to one every {} m), {} augmented copies ({}), seed {}\n",
            d.images,
            c.thin_metres,
            d.augmented_images,
            c.augment.as_ref().map_or("none".to_string(), |a| a.to_string()),
            c.seed
        );
        s += "sources (the day each was added):\n";
        for src in &d.sources {
            s += &format!(
                "  {} {} ({}, {} {}): {} of {} frames, sha256 {}\n",
                src.added.as_deref().unwrap_or("built     "),
                src.name,
                src.kind,
                src.lab,
                src.condition,
                src.kept,
                src.frames,
                src.sha256
            );
        }
        s += &match &d.odometry_noise {
            Some(n) => format!("odometry noise per step: {}\n", n.describe()),
            None => "odometry noise: none (the training logs had no odometry; tracking falls back to a wide model)\n".into(),
        };
        s += &format!("zones: {} by {}", d.zone_names.len(), c.zones);
        if let Some(b) = d.bandwidth {
            s += &format!(" (affinity bandwidth {b:.4})");
        }
        s += "\n";
        for (z, name) in d.zone_names.iter().enumerate() {
            s += &format!(
                "  {name:<8} {:>5} images, {:.0} % {}\n",
                d.zone_sizes[z],
                d.zone_rooms[z].1 * 100.0,
                d.zone_rooms[z].0
            );
        }
        s += &self.index_summary();
        if !d.silhouettes.is_empty() {
            s += "silhouette by number of zones:";
            for (k, v) in &d.silhouettes {
                s += &format!(" {k}:{v:.3}");
            }
            s += "\n";
        }
        s + &self.layers_summary()
    }

    /// The rough classifier and the fine step: what was chosen, and how it scored.
    fn layers_summary(&self) -> String {
        let d = &self.model.document;
        let c = &d.config;
        let mut s = String::new();
        let r = &d.rough;
        s += &format!(
            "rough: {} {} ({}, {} folds of blocks along the path; temperature {:.3})\n",
            r.kind,
            r.hyper,
            if r.cv.is_empty() {
                "not cross-validated".to_string()
            } else {
                format!("cross-validated accuracy {:.1} %", r.cv_accuracy * 100.0)
            },
            crate::rough::FOLDS,
            r.temperature
        );
        if let Some(why) = &d.rough_fallback {
            s += &format!("  configured {}, but {why}\n", d.config.rough);
        }
        for cv in &r.cv {
            s += &format!("  {:>6.1} %  {}\n", cv.accuracy * 100.0, cv.hyper);
        }
        s +=
            "calibration on out-of-fold training images (confidence >= p: share of images, right):";
        for rel in &r.reliability {
            s += &format!(
                " {:.2}: {:.0} % / {:.1} %;",
                rel.min_confidence,
                rel.coverage * 100.0,
                rel.accuracy * 100.0
            );
        }
        s += "\n";
        s += &format!("fine: {}\n", c.fine);
        for (z, f) in d.fine_zones.iter().enumerate() {
            s += &format!(
                "  {:<8} hidden {} on {} rows; cross-validated error {}\n",
                d.zone_names[z],
                f.hidden,
                f.rows,
                f.cv_error_m
                    .iter()
                    .map(|(h, e)| format!("{h}: {:.0} cm", e * 100.0))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        s
    }
}
