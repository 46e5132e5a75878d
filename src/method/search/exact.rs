//! The exact search of a set: every image a candidate, the lowest bounds first; and, for the
//! queries that come together, the bounds through one matrix product (see [`super`]).

use super::*;

/// Every image of the set a candidate: the exact nearest, at a cost that grows with the set
/// (the bounds still spare most full distances).
#[derive(Debug)]
pub(super) struct Exact;

impl Index for Exact {
    /// The lowest bounds first, in rounds that grow until k images are found; then every other
    /// image whose bound could still beat the k-th.
    fn nearest(&self, query: Query<'_>) -> Vec<(usize, f32)> {
        let mut c = query.candidates();
        let mut candidates: Vec<(f32, u32)> =
            (0..c.len()).map(|p| (c.bound(p), p as u32)).collect();
        let by_bound = |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        let (mut done, mut round) = (0, (2 * query.k).max(FIRST_ROUND));
        while done < candidates.len() && !c.full() {
            let end = (done + round).min(candidates.len());
            let rest = &mut candidates[done..];
            if end - done < rest.len() {
                rest.select_nth_unstable_by(end - done - 1, by_bound);
            }
            for &(bound, p) in &candidates[done..end] {
                c.consider(bound, p as usize);
            }
            done = end;
            round *= 4;
        }
        for &(bound, p) in &candidates[done..] {
            c.consider(bound, p as usize);
        }
        c.nearest()
    }

    fn approximate(&self) -> bool {
        false
    }
}

impl Searcher {
    /// Searched in batches through a matrix product: every image of the set a candidate (no
    /// index, no graph) and at least [`BATCH_FROM`] of them.
    pub fn batches(&self) -> bool {
        !self.is_approximate() && self.ids.len() >= BATCH_FROM
    }

    /// [`Searcher::nearest`] of each of `queries`: the same answers, and for a set that
    /// [`Searcher::batches`] the queries' lower bounds (see the module) taken through a matrix
    /// product of the set's projected images with the projected queries (faer's), a block of
    /// images at a time for a group of queries, instead of a distance per image and query. The
    /// product's bounds (|p|^2 + |pq|^2 - 2 p.pq, plus the off-axes term) are lowered by what
    /// their rounding could hide, and an image is compared in full only when its bound could
    /// still beat the query's k-th best: the answers are the exact nearest, as
    /// [`squared_distance`] measures them, whatever the product's rounding or the threads.
    pub fn nearest_batch(
        &self,
        descriptors: ArrayView2<f32>,
        queries: &[&[f32]],
        k: usize,
    ) -> Vec<Vec<(usize, f32)>> {
        let (width, length) = (self.projection.projected_length(), self.projection.length);
        let usable = queries.iter().all(|q| q.len() == length);
        if !self.batches() || queries.len() < 2 || k == 0 || width == 0 || !usable {
            return queries
                .iter()
                .map(|q| self.nearest(descriptors, q, k))
                .collect();
        }
        let norms: Vec<f32> = self
            .projected
            .chunks_exact(width)
            .map(|p| dot(p, p))
            .collect();
        // Groups of queries in parallel, each through every block in order, so a query's k-th
        // best tightens over the whole set: the answers do not depend on the grouping.
        use rayon::prelude::*;
        let group = queries.len().div_ceil(rayon::current_num_threads().max(1));
        queries
            .par_chunks(group)
            .flat_map_iter(|asked| self.group_nearest(&descriptors, asked, &norms, k))
            .map(|best| best.into_iter().map(|(d, i)| (i as usize, d)).collect())
            .collect()
    }

    /// Each of `asked`'s exact k nearest, the set's blocks in order; `norms`: the squared
    /// lengths of the projected images.
    fn group_nearest(
        &self,
        descriptors: &ArrayView2<f32>,
        asked: &[&[f32]],
        norms: &[f32],
        k: usize,
    ) -> Vec<Vec<(f32, u32)>> {
        let width = self.projection.projected_length();
        let mut projected = vec![0f32; asked.len() * width];
        let applied: Vec<(f32, f32)> = asked
            .iter()
            .zip(projected.chunks_exact_mut(width))
            .map(|(q, out)| self.projection.apply(q, out))
            .collect();
        let query_norms: Vec<f32> = projected.chunks_exact(width).map(|p| dot(p, p)).collect();
        let projected = faer::MatRef::from_row_major_slice(&projected, asked.len(), width);
        let slack = product_slack(width);
        let mut best: Vec<Vec<(f32, u32)>> = vec![Vec::with_capacity(k + 1); asked.len()];
        // images x queries, column-major: a query's products with the block lie together.
        let mut products = faer::Mat::<f32>::zeros(BATCH_BLOCK, asked.len());
        let n = self.ids.len();
        for start in (0..n).step_by(BATCH_BLOCK) {
            let end = (start + BATCH_BLOCK).min(n);
            let images = faer::MatRef::from_row_major_slice(
                &self.projected[start * width..end * width],
                end - start,
                width,
            );
            let mut block = products.as_mut().subrows_mut(0, end - start);
            faer::linalg::matmul::matmul(
                &mut block,
                faer::Accum::Replace,
                images,
                projected.transpose(),
                1.0f32,
                faer::Par::Seq,
            );
            for (j, q) in asked.iter().enumerate() {
                let (query_off, query_whole) = applied[j];
                let rounding = bound_rounding(query_whole);
                let best = &mut best[j];
                let column = products.col(j);
                for p in start..end {
                    let scale = norms[p] + query_norms[j];
                    let on = (scale - 2.0 * column[p - start] - slack * scale).max(0.0);
                    let off = self.off_axes[p] - query_off;
                    if ruled_out(best, k, on + off * off, rounding) {
                        continue;
                    }
                    let i = self.ids[p];
                    let d = squared_distance(&row_of(descriptors, i as usize), q);
                    offer(best, k, d, i);
                }
            }
        }
        best
    }
}
