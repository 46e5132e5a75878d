//! The inverted file (IVF) of a large set: coarse lists in the projected space, probed from the
//! nearest (see [`super`]).

use super::*;

/// The coarse lists of an inverted file, in the projected space.
#[derive(Debug, Clone)]
pub(super) struct Lists {
    /// lists x projected length
    pub(super) centroids: Vec<f32>,
    /// Where each list starts in the searcher's order, and where the last ends.
    pub(super) starts: Vec<usize>,
    /// Lists probed per query: as many as hold about [`CANDIDATES`] images.
    pub(super) probes: usize,
    /// Each image's distance from its list's centroid (in search order), and per list the
    /// smallest and largest of them: with the query's distance from the centroid they bound
    /// an image's projected distance from below (the triangle inequality) for the cost of a
    /// subtraction, where its own bound costs a distance in the projected space.
    pub(super) to_centroid: Vec<f32>,
    pub(super) radii: Vec<(f32, f32)>,
}

/// A list a query probes: its images' range in the searcher's order, the query's distance from
/// its centroid, and the list's radii.
pub(super) struct Probe {
    pub(super) list: usize,
    pub(super) range: std::ops::Range<usize>,
    pub(super) from_centroid: f32,
    pub(super) radii: (f32, f32),
}

pub(super) fn nearest_centroid(centroids: &[f32], width: usize, v: &[f32]) -> usize {
    let mut best = (0usize, f32::INFINITY);
    for (c, centroid) in centroids.chunks_exact(width).enumerate() {
        let d = squared_distance(centroid, v);
        if d < best.1 {
            best = (c, d);
        }
    }
    best.0
}

impl Lists {
    /// Lists of `projected` (n x width), and the order that puts each list's images together
    /// (ascending within a list).
    pub(super) fn build(projected: &[f32], width: usize) -> (Lists, Vec<usize>) {
        let n = projected.len() / width;
        let lists = ((n as f64).sqrt().round() as usize).clamp(2, 4096);
        let at = |i: usize| &projected[i * width..(i + 1) * width];
        // Fitted on evenly spaced images (the whole set when it is small enough).
        let training_n = (lists * TRAINING_PER_LIST).min(n);
        let training: Vec<usize> = (0..training_n).map(|t| t * n / training_n).collect();
        let mut centroids: Vec<f32> = (0..lists)
            .flat_map(|c| at(training[c * training_n / lists]).to_vec())
            .collect();
        for _ in 0..LLOYD_ITERATIONS {
            let assigned = in_pieces(training_n, |r| {
                r.map(|t| nearest_centroid(&centroids, width, at(training[t])))
                    .collect()
            });
            let mut sums = vec![0f64; lists * width];
            let mut counts = vec![0usize; lists];
            for (&i, &c) in training.iter().zip(&assigned) {
                counts[c] += 1;
                for (s, x) in sums[c * width..(c + 1) * width].iter_mut().zip(at(i)) {
                    *s += f64::from(*x);
                }
            }
            for c in 0..lists {
                // An emptied list keeps its centroid (it may catch images of the full set).
                if counts[c] > 0 {
                    for j in 0..width {
                        centroids[c * width + j] = (sums[c * width + j] / counts[c] as f64) as f32;
                    }
                }
            }
        }
        let assigned = in_pieces(n, |r| {
            r.map(|i| nearest_centroid(&centroids, width, at(i)))
                .collect()
        });
        let mut members = vec![Vec::new(); lists];
        for (i, &c) in assigned.iter().enumerate() {
            members[c].push(i);
        }
        let mut starts = Vec::with_capacity(lists + 1);
        let mut order = Vec::with_capacity(n);
        for list in &members {
            starts.push(order.len());
            order.extend_from_slice(list);
        }
        starts.push(order.len());
        (
            Lists::arrange(projected, width, centroids, starts, &order),
            order,
        )
    }

    /// The lists of a set of images projected `width` wide, when it has at least `index_from`
    /// of them (else none: every image a candidate).
    pub(super) fn of(
        projected: &[f32],
        width: usize,
        index_from: usize,
    ) -> Option<(Lists, Vec<usize>)> {
        let n = projected.len() / width.max(1);
        (n >= index_from && width > 0).then(|| Lists::build(projected, width))
    }

    /// The lists of `projected` (n x width) whose centroids and members are known (`order`
    /// holds the images list after list, `starts` where each list begins): what is cheap to
    /// derive from them, the images' distances from their centroids and the probes.
    pub(super) fn arrange(
        projected: &[f32],
        width: usize,
        centroids: Vec<f32>,
        starts: Vec<usize>,
        order: &[usize],
    ) -> Lists {
        let n = order.len();
        let lists = starts.len().saturating_sub(1);
        let at = |i: usize| &projected[i * width..(i + 1) * width];
        let mut to_centroid = Vec::with_capacity(n);
        let mut radii = Vec::with_capacity(lists);
        for (c, list) in starts.windows(2).enumerate() {
            let centroid = &centroids[c * width..(c + 1) * width];
            let from = to_centroid.len();
            to_centroid.extend(
                order[list[0]..list[1]]
                    .iter()
                    .map(|&i| squared_distance(at(i), centroid).sqrt()),
            );
            let spread = to_centroid[from..]
                .iter()
                .fold((f32::INFINITY, 0f32), |(lo, hi), &r| (lo.min(r), hi.max(r)));
            radii.push(spread);
        }
        let per_list = n.div_ceil(lists.max(1)).max(1);
        let probes = CANDIDATES
            .div_ceil(per_list)
            .clamp(MIN_PROBES, (lists / 4).max(MIN_PROBES))
            .min(lists);
        Lists {
            centroids,
            starts,
            probes,
            to_centroid,
            radii,
        }
    }

    /// Stored lists of a set of `rows` (ascending map images) read back; they must have
    /// passed [`StoredIndex::check`] (the order a permutation of the set, the starts its lists).
    pub(super) fn from_stored(
        projected: &[f32],
        width: usize,
        rows: &[usize],
        stored: &StoredLists,
    ) -> (Lists, Vec<usize>) {
        let order: Vec<usize> = stored
            .order
            .iter()
            .map(|&i| rows.binary_search(&(i as usize)).unwrap_or(0))
            .collect();
        let starts = stored.starts.iter().map(|&s| s as usize).collect();
        (
            Lists::arrange(projected, width, stored.centroids.clone(), starts, &order),
            order,
        )
    }

    /// How far a probed list's images lie from the query at least, in the projected space, for
    /// lying nearer their own centroid than the nearest list's: beyond the plane halfway between
    /// the two centroids, whose distance from the query is (d_probe^2 - d_nearest^2) / 2|apart|.
    /// Less what rounding could have put on the wrong side of the plane when the images were
    /// assigned (relative to the squares involved); at most 0 for the nearest list itself. For
    /// a query's single nearest on maps tiled with other places this spares a quarter to a half
    /// of the images' own bounds (`bench --scale --scale-copies permuted`: 8,773 to 6,515 a
    /// query at 200,100 images); for its 16 nearest, as `locate` asks, the looser bar lets most
    /// lists through.
    #[inline]
    pub(super) fn plane_gap(&self, nearest: &Probe, probe: &Probe) -> f32 {
        let width = self.centroids.len() / self.radii.len().max(1);
        let centroid = |c: usize| &self.centroids[c * width..(c + 1) * width];
        let apart = f64::from(squared_distance(
            centroid(nearest.list),
            centroid(probe.list),
        ))
        .sqrt();
        if apart <= 0.0 {
            return 0.0;
        }
        let (from, from_nearest) = (
            f64::from(probe.from_centroid),
            f64::from(nearest.from_centroid),
        );
        let far = f64::from(probe.radii.1);
        let rounding = 1e-5 * (from * from + far * far + apart * apart) / apart;
        ((from * from - from_nearest * from_nearest) / (2.0 * apart) - rounding) as f32
    }

    /// The lists nearest `projected_query`, nearest first.
    pub(super) fn probed(&self, projected_query: &[f32]) -> Vec<Probe> {
        let width = projected_query.len();
        let mut order: Vec<(f32, usize)> = self
            .centroids
            .chunks_exact(width)
            .enumerate()
            .map(|(c, centroid)| (squared_distance(centroid, projected_query), c))
            .collect();
        let probes = self.probes.min(order.len());
        if probes == 0 {
            return Vec::new();
        }
        order.select_nth_unstable_by(probes - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        order.truncate(probes);
        // Nearest first: the first list's images set the bar the others' bounds must pass.
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        order
            .into_iter()
            .map(|(d, c)| Probe {
                list: c,
                range: self.starts[c]..self.starts[c + 1],
                from_centroid: d.sqrt(),
                radii: self.radii[c],
            })
            .collect()
    }
}

impl Index for Lists {
    /// List after list from the nearest: no bound is worth sorting for, the first list sets
    /// the bar. Lists and images that the distances from the centroid already rule out are
    /// passed over without their own bound.
    fn nearest(&self, query: Query<'_>) -> Vec<(usize, f32)> {
        let mut c = query.candidates();
        let probes = self.probed(c.projected_query());
        for probe in &probes {
            let (near, far) = probe.radii;
            let gap = (probe.from_centroid - far).max(near - probe.from_centroid);
            let beyond = probes
                .first()
                .map_or(0.0, |nearest| self.plane_gap(nearest, probe));
            let gap = gap.max(beyond);
            if gap > 0.0 && c.beaten(gap * gap) {
                continue;
            }
            for p in probe.range.clone() {
                let gap = (probe.from_centroid - self.to_centroid[p])
                    .abs()
                    .max(beyond);
                let off = c.off_axes_gap(p);
                if c.beaten(gap * gap + off * off) {
                    continue;
                }
                let bound = c.bound(p);
                c.consider(bound, p);
            }
        }
        c.nearest()
    }

    fn approximate(&self) -> bool {
        true
    }

    fn stored_lists(&self, order: &[u32]) -> Option<StoredLists> {
        Some(StoredLists {
            centroids: self.centroids.clone(),
            starts: self.starts.iter().map(|&v| v as u32).collect(),
            order: order.to_vec(),
        })
    }
}
