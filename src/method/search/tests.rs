//! The searchers against every image compared, and the index's file form.

use super::*;
use ndarray::{Array2, ArrayView2};

/// Points along a path (as a robot's images are), with noise.
fn path(n: usize, length: usize, seed: u64) -> Array2<f32> {
    let mut rng = crate::rng::Rng::new(seed);
    Array2::from_shape_fn((n, length), |(i, j)| {
        ((i as f32) * 0.01 + j as f32).sin() + 0.05 * rng.normal() as f32
    })
}

/// Every image of `rows` compared: the k nearest that `keep` accepts, ties to the lower index.
fn scan(
    d: &Array2<f32>,
    rows: &[usize],
    q: &[f32],
    k: usize,
    keep: impl Fn(usize) -> bool,
) -> Vec<(usize, f32)> {
    let mut all: Vec<(f32, usize)> = rows
        .iter()
        .filter(|&&i| keep(i))
        .map(|&i| (squared_distance(d.row(i).as_slice().unwrap(), q), i))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.into_iter().take(k).map(|(d, i)| (i, d)).collect()
}

/// The set's inverted file, if it is searched through one.
fn lists_of(s: &Searcher) -> Option<&Lists> {
    let index: &dyn std::any::Any = &*s.index;
    index.downcast_ref::<Lists>()
}

/// The set's graph, if it is searched through one (made now).
fn graph_of<'a>(s: &'a Searcher, d: ArrayView2<f32>) -> Option<&'a graph::Graph> {
    let index: &dyn std::any::Any = &*s.index;
    index.downcast_ref::<GraphIndex>()?.graph(s, d)
}

/// A new index, as one is added: its type and its `Index` (here every image of the set in
/// search order, each offered with no bound), given to a set. Its answers are the exact
/// nearest, as the scan's, wherever the set's candidates are offered in whatever order.
#[test]
fn a_new_index() {
    #[derive(Debug)]
    struct EveryImageInOrder;
    impl Index for EveryImageInOrder {
        fn nearest(&self, query: Query<'_>) -> Vec<(usize, f32)> {
            let mut c = query.candidates();
            for p in 0..c.len() {
                c.consider(f32::NEG_INFINITY, p);
            }
            c.nearest()
        }
        fn approximate(&self) -> bool {
            false
        }
    }
    let d = path(900, 24, 5);
    let rows: Vec<usize> = (0..900).step_by(2).collect();
    let mut toy = Searcher::build(d.view(), &rows);
    toy.search_through(std::sync::Arc::new(EveryImageInOrder));
    assert!(!toy.is_approximate());
    let queries = path(900, 24, 6);
    for q in (0..900).step_by(41) {
        let query = queries.row(q).to_vec();
        for k in [1, 7] {
            assert_eq!(
                toy.nearest(d.view(), &query, k),
                scan(&d, &rows, &query, k, |_| true),
                "query {q}, k {k}"
            );
        }
        let odd_tens = |i: usize| (i / 10) % 2 == 1;
        assert_eq!(
            toy.nearest_where(d.view(), &query, 3, odd_tens),
            scan(&d, &rows, &query, 3, odd_tens),
            "query {q}, kept"
        );
    }
}

#[test]
fn a_graph_of_many_separate_places_finds_the_nearest_in_the_right_one() {
    // 100 copies of one path, each with its values permuted (other places with the same
    // statistics, as `bench --scale --scale-copies permuted` tiles a map), one after another
    // in map order: the case where a graph built in map order settled in wrong places.
    let (per, length, copies) = (120, 64, 100);
    let base = path(per, length, 31);
    let mut shuffle = crate::rng::Rng::new(7);
    let orders: Vec<Vec<usize>> = (0..copies)
        .map(|_| {
            let mut o: Vec<usize> = (0..length).collect();
            shuffle.shuffle(&mut o);
            o
        })
        .collect();
    let d = Array2::from_shape_fn((per * copies, length), |(i, j)| {
        base[[i % per, orders[i / per][j]]]
    });
    let all: Vec<usize> = (0..per * copies).collect();
    let search = MapSearch::build(d.view(), std::slice::from_ref(&all), SearchKind::Graph);
    let queries = path(per, length, 32);
    let mut hits = 0;
    for c in (0..copies).step_by(5) {
        for i in (0..per).step_by(12) {
            let q: Vec<f32> = (0..length).map(|j| queries[[i, orders[c][j]]]).collect();
            let found = search.global.nearest(d.view(), &q, 16);
            hits += usize::from(found[0] == scan(&d, &all, &q, 1, |_| true)[0]);
        }
    }
    assert!(
        hits >= 198,
        "the graph found the scan's nearest for {hits} of 200"
    );
}

#[test]
fn a_batch_through_the_matrix_product_gives_each_querys_own_answers() {
    // Twins of every 100th image (ties and near ties), then images far from everything.
    let base = path(6000, 64, 21);
    let d = Array2::from_shape_fn((6200, 64), |(i, j)| match i {
        0..6000 => base[[i, j]],
        6000..6100 => base[[(i - 6000) * 60, j]],
        _ => base[[(i - 6100) * 60, j]] + 1e-6,
    });
    let all: Vec<usize> = (0..6200).collect();
    let odd: Vec<usize> = (0..6200).filter(|i| i % 2 == 1).collect();
    let small: Vec<usize> = (0..BATCH_FROM - 1).collect();
    let search = MapSearch::build(d.view(), &[odd.clone(), small], SearchKind::Exact);
    assert!(search.global.batches() && search.zones[0].batches());
    assert!(!search.zones[1].batches());
    let queries = path(300, 64, 22);
    let mut asked: Vec<Vec<f32>> = queries.rows().into_iter().map(|r| r.to_vec()).collect();
    asked.push(d.row(60).to_vec());
    let asked: Vec<&[f32]> = asked.iter().map(|q| q.as_slice()).collect();
    for (searcher, rows) in [(&search.global, &all), (&search.zones[0], &odd)] {
        for k in [1, 16] {
            let batch = searcher.nearest_batch(d.view(), &asked, k);
            for (q, found) in asked.iter().zip(&batch) {
                assert_eq!(found, &searcher.nearest(d.view(), q, k));
                assert_eq!(found, &scan(&d, rows, q, k, |_| true));
            }
        }
    }
    // The twins of image 60, one of them an exact copy (the lower index first).
    let twins = search.global.nearest_batch(d.view(), &asked, 3);
    let last = twins.last().unwrap();
    assert_eq!(
        last.iter().map(|f| f.0).collect::<Vec<_>>(),
        vec![60, 6001, 6101]
    );
    // Through the small set's bounds, query by query: the same.
    let small = &search.zones[1];
    let one = small.nearest_batch(d.view(), &asked[..5], 4);
    for (q, found) in asked[..5].iter().zip(&one) {
        assert_eq!(found, &small.nearest(d.view(), q, 4));
    }
}

#[test]
fn the_graph_kind_finds_the_scans_nearest_the_same_way_each_build() {
    let d = path(6000, 64, 11);
    let all: Vec<usize> = (0..6000).collect();
    let small: Vec<usize> = (0..GRAPH_FROM - 1).collect();
    let members = vec![all.clone(), small.clone()];
    let first = MapSearch::build(d.view(), &members, SearchKind::Graph);
    let again = MapSearch::build(d.view(), &members, SearchKind::Graph);
    assert!(graph_of(&first.global, d.view()).is_some() && first.global.is_approximate());
    // A set below GRAPH_FROM is searched exactly.
    assert!(graph_of(&first.zones[1], d.view()).is_none() && !first.zones[1].is_approximate());
    let queries = path(6000, 64, 12);
    let mut hits = 0;
    for i in (0..6000).step_by(30) {
        let q = queries.row(i).to_vec();
        let found = first.global.nearest(d.view(), &q, 16);
        assert_eq!(found, again.global.nearest(d.view(), &q, 16), "query {i}");
        assert_eq!(found.len(), 16);
        for w in found.windows(2) {
            assert!(w[0].1 <= w[1].1, "query {i}: not nearest first");
        }
        for &(j, dist) in &found {
            assert_eq!(dist, squared_distance(d.row(j).as_slice().unwrap(), &q));
        }
        hits += usize::from(found[0] == scan(&d, &all, &q, 1, |_| true)[0]);
        // Filtered: only accepted images, and the same each build.
        let odd = |j: usize| j % 2 == 1;
        let kept = first.global.nearest_where(d.view(), &q, 4, odd);
        assert!(!kept.is_empty() && kept.iter().all(|&(j, _)| odd(j)));
        assert_eq!(kept, again.global.nearest_where(d.view(), &q, 4, odd));
        assert_eq!(
            first.zones[1].nearest(d.view(), &q, 3),
            scan(&d, &small, &q, 3, |_| true)
        );
    }
    assert!(
        hits >= 198,
        "the graph found the scan's nearest for {hits} of 200"
    );
}

#[test]
fn a_stored_graph_gives_the_same_bytes_each_build_and_the_built_graphs_answers() {
    let d = path(3000, 32, 5);
    let all: Vec<usize> = (0..3000).collect();
    let odd: Vec<usize> = (1..3000).step_by(2).collect();
    let members = vec![all.clone(), odd.clone()];
    let built = MapSearch::build(d.view(), &members, SearchKind::Graph);
    let stored = built.graphs_to_store(d.view()).unwrap();
    // Two builds of a set give the same bytes (what keeps a map file the same).
    let again = MapSearch::build(d.view(), &members, SearchKind::Graph);
    assert_eq!(stored, again.graphs_to_store(d.view()).unwrap());
    // The whole map's graph and zone 0's; zone 1 (1,500 images) too.
    assert!(stored.global.is_some() && stored.zones.iter().all(Option::is_some));
    let read = MapSearch::build(d.view(), &members, SearchKind::Indexed)
        .with_graphs(SearchKind::Graph, Some(&stored));
    let queries = path(3000, 32, 6);
    for i in (0..3000).step_by(50) {
        let q = queries.row(i).to_vec();
        for (a, b) in built.sets().zip(read.sets()) {
            assert_eq!(
                a.nearest(d.view(), &q, 16),
                b.nearest(d.view(), &q, 16),
                "{i}"
            );
        }
    }
    // A graph is taken only for its own set: zone 1's bytes for the whole map are refused.
    let zone = stored.zones[1].as_ref().unwrap();
    assert!(graph::Graph::from_bytes(zone, 32, &odd).is_some());
    assert!(graph::Graph::from_bytes(zone, 32, &all).is_none());
    assert!(graph::Graph::from_bytes(zone, 16, &odd).is_none());
    assert!(graph::Graph::from_bytes(&zone[..zone.len() / 2], 32, &odd).is_none());
}

#[test]
fn a_lists_images_lie_beyond_the_plane_from_the_nearest_list() {
    // Lists of a path's images projected, and queries near its start (other noise): no
    // image of a probed list may be nearer the query (in the projected space) than its
    // list's plane gap, and the gap must rule out whole lists (or it spares nothing).
    let d = path(3000, 48, 5);
    let rows: Vec<usize> = (0..d.nrows()).collect();
    let projection = Projection::fit(&d.view(), &rows);
    let width = projection.projected_length();
    let (projected, _) = projection.project(&d.view(), &rows);
    let (lists, order) = Lists::build(&projected, width);
    let queries = path(40, 48, 99);
    let (mut positive, mut checked) = (0usize, 0usize);
    for q in queries.rows() {
        let mut pq = vec![0f32; width];
        projection.apply(q.as_slice().unwrap(), &mut pq);
        let probes = lists.probed(&pq);
        let nearest = &probes[0];
        for probe in &probes {
            let gap = lists.plane_gap(nearest, probe);
            positive += usize::from(gap > 0.0);
            for &t in &order[probe.range.clone()] {
                let x = &projected[t * width..(t + 1) * width];
                assert!(squared_distance(x, &pq).sqrt() >= gap, "{gap}");
                checked += 1;
            }
        }
    }
    assert!(checked > 40 * 500, "{checked}");
    assert!(positive > 40, "{positive}");
}

#[test]
fn below_the_threshold_the_bounds_give_the_scan_exactly() {
    // 256 values as HOG gives, copies of some rows (ties), every other row of the set.
    let mut d = path(3000, 256, 5);
    for i in (0..3000).step_by(50) {
        let copy = d.row(i).to_owned();
        d.row_mut(i + 7).assign(&copy);
    }
    let rows: Vec<usize> = (0..3000).step_by(2).collect();
    let searcher = Searcher::build(d.view(), &rows);
    assert!(!searcher.is_approximate());
    for q in (0..3000).step_by(37) {
        let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.003).collect();
        for k in [1, 3, 64] {
            assert_eq!(
                searcher.nearest(d.view(), &query, k),
                scan(&d, &rows, &query, k, |_| true),
                "query {q}, k {k}"
            );
        }
        // As the margin asks: the nearest more than 40 images along the path away.
        let far = |i: usize| i.abs_diff(q) > 40;
        assert_eq!(
            searcher.nearest_where(d.view(), &query, 1, far),
            scan(&d, &rows, &query, 1, far),
            "query {q}, far"
        );
        // A map image itself as the query: distance 0, and its copy ties.
        let own = d.row(rows[q / 2]).to_vec();
        assert_eq!(
            searcher.nearest(d.view(), &own, 2),
            scan(&d, &rows, &own, 2, |_| true)
        );
    }
    assert!(
        searcher.nearest(d.view(), &[0.0; 3], 1).is_empty(),
        "a query of another length"
    );
}

#[test]
fn above_the_threshold_an_index_close_to_the_scan() {
    let n = APPROXIMATE_FROM + 500;
    let d = path(n, 16, 3);
    let all: Vec<usize> = (0..n).collect();
    let ivf = Searcher::build(d.view(), &all);
    assert!(ivf.is_approximate());
    let mut hits = 0;
    for q in (0..n).step_by(97) {
        let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.01).collect();
        let exact = scan(&d, &all, &query, 1, |_| true)[0].0;
        hits += usize::from(ivf.nearest(d.view(), &query, 1)[0].0 == exact);
        let top = ivf.nearest(d.view(), &query, 3);
        assert!(top.windows(2).all(|w| w[0].1 <= w[1].1), "{top:?}");
    }
    // Exactly the nearest of the images its probed lists hold, however many the distances
    // from the centroids passed over: the scan of those images, ties and all.
    for q in (0..n).step_by(53) {
        let query: Vec<f32> = d.row(q).iter().map(|v| v - 0.02).collect();
        let mut projected = vec![0f32; ivf.projection.projected_length()];
        ivf.projection.apply(&query, &mut projected);
        let lists = lists_of(&ivf).unwrap();
        let held: Vec<usize> = lists
            .probed(&projected)
            .into_iter()
            .flat_map(|probe| probe.range.map(|p| ivf.ids[p] as usize))
            .collect();
        for k in [1, 5] {
            assert_eq!(
                ivf.nearest(d.view(), &query, k),
                scan(&d, &held, &query, k, |_| true),
                "query {q}, k {k}"
            );
        }
    }
    let total = n.div_ceil(97);
    assert!(
        hits as f64 >= 0.95 * total as f64,
        "recall@1 {hits}/{total}"
    );
    // Built twice, the same lists and order.
    let again = Searcher::build(d.view(), &all);
    assert_eq!(again.ids, ivf.ids);
    assert_eq!(
        lists_of(&again).unwrap().starts,
        lists_of(&ivf).unwrap().starts
    );
}

#[test]
fn the_exact_kind_searches_large_sets_without_an_index_and_gives_the_scan() {
    let n = APPROXIMATE_FROM + 700;
    let d = path(n, 64, 9);
    let all: Vec<usize> = (0..n).collect();
    let zones = vec![
        (0..n).step_by(2).collect::<Vec<_>>(),
        (1..n).step_by(2).collect(),
    ];
    let indexed = MapSearch::build(d.view(), std::slice::from_ref(&all), SearchKind::Indexed);
    assert!(indexed.global.is_approximate() && indexed.zones[0].is_approximate());
    let exact = MapSearch::build(d.view(), &zones, SearchKind::Exact);
    assert!(!exact.global.is_approximate());
    for q in (0..n).step_by(61) {
        let query: Vec<f32> = d.row(q).iter().map(|v| v - 0.004).collect();
        assert_eq!(
            exact.global.nearest(d.view(), &query, 5),
            scan(&d, &all, &query, 5, |_| true),
            "query {q}"
        );
        assert_eq!(
            exact.zones[1].nearest(d.view(), &query, 1),
            scan(&d, &zones[1], &query, 1, |_| true),
            "query {q}, odd zone"
        );
    }
    assert_eq!("exact".parse::<SearchKind>(), Ok(SearchKind::Exact));
    assert!("fast".parse::<SearchKind>().is_err());
}

#[test]
fn a_stored_index_read_back_gives_the_searchers_it_was_taken_from() {
    let n = APPROXIMATE_FROM + 900;
    let d = path(n, 48, 11);
    // A large zone (through an index), a small one (exact), and the whole map.
    let zones = vec![(0..n - 400).collect::<Vec<_>>(), (n - 400..n).collect()];
    let built = MapSearch::build(d.view(), &zones, SearchKind::Indexed);
    let stored = built.stored().expect("a set of 2,048+ images is indexed");
    assert!(stored.zones[0].is_some() && stored.zones[1].is_none() && stored.global.is_some());
    assert_eq!(stored.check(n, 48, &zones), Ok(()));
    let read = MapSearch::from_stored(d.view(), &zones, SearchKind::Indexed, &stored);
    for (a, b) in read
        .zones
        .iter()
        .chain([&read.global])
        .zip(built.zones.iter().chain([&built.global]))
    {
        assert_eq!(a.ids, b.ids);
        assert_eq!(a.projected, b.projected);
        assert_eq!(a.off_axes, b.off_axes);
        assert_eq!(a.vectors, b.vectors);
        let (la, lb) = (lists_of(a), lists_of(b));
        assert_eq!(
            la.map(|l| (&l.starts, &l.centroids, l.probes)),
            lb.map(|l| (&l.starts, &l.centroids, l.probes))
        );
        assert_eq!(
            la.map(|l| (&l.to_centroid, &l.radii)),
            lb.map(|l| (&l.to_centroid, &l.radii))
        );
    }
    assert_eq!(read.stored(), Some(stored.clone()));
    for q in (0..n).step_by(71) {
        let query: Vec<f32> = d.row(q).iter().map(|v| v + 0.01).collect();
        assert_eq!(
            read.global.nearest(d.view(), &query, 3),
            built.global.nearest(d.view(), &query, 3)
        );
        assert_eq!(
            read.zones[0].nearest(d.view(), &query, 1),
            built.zones[0].nearest(d.view(), &query, 1)
        );
    }
    // Under --search exact the stored lists are not used.
    let exact = MapSearch::from_stored(d.view(), &zones, SearchKind::Exact, &stored);
    assert!(!exact.global.is_approximate() && !exact.zones[0].is_approximate());
    // What does not fit the map is named.
    let mut wrong = stored.clone();
    wrong.global.as_mut().unwrap().order.swap(0, 1);
    wrong.global.as_mut().unwrap().order[0] = 0;
    assert!(wrong
        .check(n, 48, &zones)
        .unwrap_err()
        .starts_with("search.global.order"));
    let mut wrong = stored.clone();
    *wrong.zones[0].as_mut().unwrap().starts.last_mut().unwrap() -= 1;
    assert!(wrong
        .check(n, 48, &zones)
        .unwrap_err()
        .starts_with("search.zone.0.starts"));
    assert!(stored
        .check(n, 48, &zones[..1])
        .unwrap_err()
        .contains("zones"));
    assert!(stored
        .check(n, 40, &zones)
        .unwrap_err()
        .starts_with("search.mean"));
    // A map with no large set stores nothing.
    let small = MapSearch::build(
        d.view().slice(ndarray::s![..1000, ..]),
        &[(0..1000).collect()],
        SearchKind::Indexed,
    );
    assert_eq!(small.stored(), None);
}
