//! What a map's file keeps of its searchers: the index's axes and lists, and the graphs.

use super::*;

/// The costly part of a map's searchers, kept in its file so that a large map's first search
/// does not build them again (at 500,100 images a first search that built them took 10.8 to
/// 12.7 s, one that reads them back 2.2 to 2.5 s): the principal axes, and each large set's
/// inverted-file lists (centroids, and its images list after list). The projections, the distances from the centroids and the
/// descriptors' copies in search order are derived from these at the first search. A pure
/// function of the map's descriptors and zones, so the same map gives the same bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredIndex {
    /// The descriptors' mean (as long as they are).
    pub mean: Vec<f32>,
    /// projected length x length, orthonormal rows
    pub axes: Vec<f32>,
    /// Each zone's lists (none for a zone searched exactly), in zone order.
    pub zones: Vec<Option<StoredLists>>,
    /// The whole map's lists.
    pub global: Option<StoredLists>,
}

/// The names a map file gives its sets' search arrays: each zone's (`search.zone.<z>`), then
/// the whole map's (`search.global`).
pub fn set_names(zones: usize) -> impl Iterator<Item = String> {
    (0..zones)
        .map(|z| format!("search.zone.{z}"))
        .chain(std::iter::once("search.global".to_string()))
}

/// Each large set's graph as a map file keeps it (usearch's bytes, see [`Graph::to_bytes`]),
/// for `--search graph`: read at the first search instead of built (at 500,100 images the
/// graphs took 199 s to build on one thread). Left in the file until a search asks for them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StoredGraphs {
    /// Each zone's (none for a zone under [`GRAPH_FROM`] images), in zone order.
    pub zones: Vec<Option<SharedBytes>>,
    /// The whole map's.
    pub global: Option<SharedBytes>,
}

impl StoredGraphs {
    /// The zones' graphs and the whole map's, or None when there is none.
    pub fn of(zones: Vec<Option<SharedBytes>>, global: Option<SharedBytes>) -> Option<Self> {
        (global.is_some() || zones.iter().any(Option::is_some))
            .then_some(StoredGraphs { zones, global })
    }
}

/// One set's inverted-file lists as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredLists {
    /// lists x projected length
    pub centroids: Vec<f32>,
    /// Where each list starts in `order`, and where the last ends (lists + 1).
    pub starts: Vec<u32>,
    /// The set's map images, list after list (ascending within a list).
    pub order: Vec<u32>,
}

impl StoredIndex {
    /// How many principal axes the descriptors are projected on.
    pub fn width(&self) -> usize {
        self.axes.len() / self.mean.len().max(1)
    }

    /// Whether this index fits a map of these descriptors' `length` and zones' `members` (and
    /// `images` in all): the sizes, and each set's order a permutation of its images. What
    /// is wrong, naming the set.
    pub fn check(
        &self,
        images: usize,
        length: usize,
        members: &[Vec<usize>],
    ) -> Result<(), String> {
        if self.mean.len() != length {
            return Err(format!(
                "search.mean: {} values for descriptors of {length}",
                self.mean.len()
            ));
        }
        if length == 0
            || !self.axes.len().is_multiple_of(length)
            || self.axes.len() / length > PROJECTED_LENGTH
        {
            return Err(format!(
                "search.axes: {} values, not up to {PROJECTED_LENGTH} axes of {length}",
                self.axes.len()
            ));
        }
        if self.zones.len() != members.len() {
            return Err(format!(
                "search: lists for {} zones of {}",
                self.zones.len(),
                members.len()
            ));
        }
        let width = self.width();
        let all: Vec<usize> = (0..images).collect();
        let rows = members.iter().map(Vec::as_slice).chain([all.as_slice()]);
        let sets = set_names(self.zones.len())
            .zip(self.zones.iter().chain([&self.global]))
            .zip(rows);
        for ((name, lists), rows) in sets {
            let Some(lists) = lists else { continue };
            let count = lists.starts.len().saturating_sub(1);
            if width == 0 || count == 0 || lists.centroids.len() != count * width {
                return Err(format!(
                    "{name}.centroids: {} values for {count} lists of {width}",
                    lists.centroids.len()
                ));
            }
            let ordered = lists.starts.first() == Some(&0)
                && lists.starts.windows(2).all(|w| w[0] <= w[1])
                && lists.starts.last().map(|&e| e as usize) == Some(rows.len());
            if !ordered || lists.order.len() != rows.len() {
                return Err(format!(
                    "{name}.starts: not the lists of the set's {} images",
                    rows.len()
                ));
            }
            let mut sorted = lists.order.clone();
            sorted.sort_unstable();
            if !sorted.iter().zip(rows).all(|(&a, &b)| a as usize == b) {
                return Err(format!(
                    "{name}.order: not a permutation of the set's {} images",
                    rows.len()
                ));
            }
        }
        Ok(())
    }
}
