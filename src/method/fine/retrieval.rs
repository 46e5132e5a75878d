//! Nearest-neighbour retrieval inside one zone.

use ndarray::ArrayView2;

use super::FineEstimate;
use crate::cold::Pose2;

/// The training image of `members` whose descriptor is nearest `query`.
pub fn retrieve(
    descriptors: ArrayView2<f32>,
    poses: &[Pose2],
    members: &[usize],
    query: &[f32],
) -> Option<FineEstimate> {
    let mut best: Option<(usize, f32)> = None;
    for &i in members {
        let row = descriptors.row(i);
        let d = match row.as_slice() {
            Some(r) => crate::search::squared_distance(r, query),
            None => crate::search::squared_distance(&row.to_vec(), query),
        };
        if best.is_none_or(|b| d < b.1) {
            best = Some((i, d));
        }
    }
    best.map(|(i, d)| FineEstimate::matched(poses, i, d))
}
