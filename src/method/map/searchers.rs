//! A map's searchers: made from its model at the first search, the way its reader chose, and
//! kept apart from the model so that choosing another way never touches what the file stores.

use std::sync::OnceLock;

use super::Model;
use crate::search::{MapSearch, SearchKind, StoredGraphs, StoredIndex};

/// The reader's choice of search, what the file gave to start from, and the searchers once made.
pub(super) struct Searchers {
    kind: SearchKind,
    built: OnceLock<MapSearch>,
    /// A loaded map's stored index (its axes and lists), which the first search reads instead
    /// of building them; none for a map built in this process, or one without a large set.
    index: Option<StoredIndex>,
    /// A loaded map's stored graphs (saved under [`SearchKind::Graph`]), which the first search
    /// under that kind reads instead of building them.
    graphs: Option<StoredGraphs>,
}

impl Searchers {
    /// Searchers to be made under `kind` (None: through the stored graphs where there are
    /// some, else [`SearchKind::default`]).
    pub(super) fn new(
        kind: Option<SearchKind>,
        index: Option<StoredIndex>,
        graphs: Option<StoredGraphs>,
    ) -> Self {
        let kind = kind.unwrap_or(if graphs.is_some() {
            SearchKind::Graph
        } else {
            SearchKind::default()
        });
        Searchers {
            kind,
            built: OnceLock::new(),
            index,
            graphs,
        }
    }

    pub(super) fn kind(&self) -> SearchKind {
        self.kind
    }

    pub(super) fn stored_index(&self) -> Option<&StoredIndex> {
        self.index.as_ref()
    }

    pub(super) fn stored_graphs(&self) -> Option<&StoredGraphs> {
        self.graphs.as_ref()
    }

    /// The same, to be made under `kind` (searchers already made under another are dropped).
    pub(super) fn with_kind(self, kind: SearchKind) -> Self {
        if kind == self.kind {
            return self;
        }
        Searchers {
            kind,
            built: OnceLock::new(),
            ..self
        }
    }

    /// The searchers of `model`, made at the first call (other threads wait for the one build).
    pub(super) fn get(&self, model: &Model) -> &MapSearch {
        self.built.get_or_init(|| {
            let descriptors = model.descriptors.view();
            let search = match &self.index {
                Some(stored) => {
                    MapSearch::from_stored(descriptors, &model.members, self.kind, stored)
                }
                None => MapSearch::build(descriptors, &model.members, self.kind),
            };
            let search = search.with_graphs(self.kind, self.graphs.as_ref());
            // Every set's index ready now (a large set's graph, under the graph kind), a set per
            // thread (each graph still built on one, so the graphs do not depend on the threads),
            // rather than one after another at each set's first search.
            use rayon::prelude::*;
            let sets: Vec<_> = search.sets().collect();
            sets.par_iter().for_each(|s| s.prepare(descriptors));
            search
        })
    }

    /// The index `model`'s file keeps: its searchers' axes and lists, when a set is large
    /// enough to be searched through an index (built, under [`SearchKind::Exact`], as
    /// [`SearchKind::Indexed`] would, so the file does not depend on the reader's choice).
    pub(super) fn index_to_store(&self, model: &Model) -> Option<StoredIndex> {
        if !model.has_indexed_set() {
            return None;
        }
        match self.kind {
            SearchKind::Indexed => self.get(model).stored(),
            SearchKind::Exact | SearchKind::Graph => MapSearch::build(
                model.descriptors.view(),
                &model.members,
                SearchKind::Indexed,
            )
            .stored(),
        }
    }

    /// The graphs `model`'s file keeps: under the graph kind, its large sets' (built now if they
    /// were not, or read back from the file the map came from: the same bytes either way).
    pub(super) fn graphs_to_store(&self, model: &Model) -> Option<StoredGraphs> {
        if self.kind != SearchKind::Graph {
            return None;
        }
        self.get(model).graphs_to_store(model.descriptors.view())
    }
}
