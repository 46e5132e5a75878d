//! The scores `omniloc eval`'s grid, the reports and the benchmarks give: how well descriptors
//! place test images against a training set, and a map its test images.

use crate::log::DescriptorRecord;

/// Nearest-neighbour localization quality of one test set against one training set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearestNeighbourQuality {
    pub images: usize,
    /// Share of test images whose nearest training descriptor has the same room label.
    pub room_hit_ratio: f64,
    /// Mean distance (cm) between a test image's pose and its nearest neighbour's pose.
    pub mean_error_cm: f64,
    pub median_error_cm: f64,
}

/// Index of the training descriptor nearest to `query` (squared Euclidean; descriptors are L2-normalised).
pub fn nearest(train: &[DescriptorRecord], query: &[f32]) -> Option<usize> {
    let mut best = None;
    let mut best_d = f32::INFINITY;
    for (i, t) in train.iter().enumerate() {
        if t.values.len() != query.len() {
            continue;
        }
        let d = crate::search::squared_distance(&t.values, query);
        if d < best_d {
            best_d = d;
            best = Some(i);
        }
    }
    best
}

/// Global nearest neighbour over the whole training set: the simplest baseline of the method.
pub fn nearest_neighbour_quality(
    train: &[DescriptorRecord],
    test: &[DescriptorRecord],
) -> NearestNeighbourQuality {
    use rayon::prelude::*;
    let results: Vec<(bool, f64)> = test
        .par_iter()
        .filter_map(|q| {
            let i = nearest(train, &q.values)?;
            Some((
                train[i].room == q.room,
                train[i].pose.distance(&q.pose) * 100.0,
            ))
        })
        .collect();
    let n = results.len();
    let hits = results.iter().filter(|r| r.0).count();
    let mut errors: Vec<f64> = results.iter().map(|r| r.1).collect();
    errors.sort_by(|a, b| a.total_cmp(b));
    NearestNeighbourQuality {
        images: n,
        room_hit_ratio: if n == 0 { 0.0 } else { hits as f64 / n as f64 },
        mean_error_cm: if n == 0 {
            0.0
        } else {
            errors.iter().sum::<f64>() / n as f64
        },
        median_error_cm: errors.get(n / 2).copied().unwrap_or(0.0),
    }
}

/// How well a map places test images (rough step, then fine step), scored as the method does.
#[derive(Debug, Clone, PartialEq)]
pub struct MapQuality {
    pub images: usize,
    /// Share of test images whose predicted zone is their true zone ([`crate::zones::Zones::true_zone`]).
    pub rough_hit_ratio: f64,
    /// Share of test images whose final position lands on a map image of their own room.
    pub hit_ratio: f64,
    pub mean_error_cm: f64,
    pub median_error_cm: f64,
    /// Mean error of the images whose predicted zone is right, and of those whose is wrong (0
    /// where there are none): whether the error comes from the rooms missed or from retrieval
    /// inside the right one.
    pub zone_right_error_cm: f64,
    pub zone_wrong_error_cm: f64,
    /// Where the zone is wrong, the mean distance to the nearest map image of the zone taken:
    /// the least a miss could cost, so whether misses land by a door or across the building.
    pub zone_wrong_floor_cm: f64,
    /// Test images whose room is not a zone of the map (room zones only); scored as misses.
    pub unknown_room: usize,
    /// Mean time of the rough and the fine step per image (one thread, descriptors given).
    pub rough_ms: f64,
    pub fine_ms: f64,
    /// Mean error by true zone.
    pub zone_error_cm: std::collections::BTreeMap<String, f64>,
    /// Rough hit ratio by true zone: where the test images are easy and where they are confused.
    pub zone_hit_ratio: std::collections::BTreeMap<String, f64>,
    /// By true zone, the zones the rough step took instead, each with its share of that zone's
    /// test images: whether the misses land next door or across the building.
    pub zone_taken_for: std::collections::BTreeMap<String, std::collections::BTreeMap<String, f64>>,
}

/// The hierarchical method ([`crate::localize::locate`]) on every test descriptor.
pub fn map_quality(map: &crate::map::Map, test: &[DescriptorRecord]) -> MapQuality {
    method_quality(map, crate::localize::Method::Hierarchical, test)
}

/// `method` (one that needs no image: not the visual compass) on every test descriptor, scored
/// as [`map_quality`]; the zone is the one the method lands in.
pub fn method_quality(
    map: &crate::map::Map,
    method: crate::localize::Method,
    test: &[DescriptorRecord],
) -> MapQuality {
    use crate::localize::{locate, Query};
    use rayon::prelude::*;
    let rooms = &map.document().image_rooms;
    struct Scored {
        rough_hit: bool,
        hit: bool,
        error_cm: f64,
        /// Where the zone is wrong, the nearest map image of the zone taken, by true position.
        miss_floor_cm: f64,
        zone: usize,
        true_zone: Option<usize>,
        rough_us: f64,
        fine_us: f64,
    }
    // The searchers are built before the first query, so its timings are its own.
    map.search();
    let results: Vec<Scored> = test
        .par_iter()
        .filter_map(|q| {
            let query = Query::of_descriptor(q.values.clone());
            let l = locate(map, method, &query).ok()?;
            let truth = map.zones().true_zone(&q.room, &q.pose, map.poses());
            let rough_hit = truth == Some(l.zone);
            // Only the misses are averaged; the zone taken holds the map image located.
            let miss_floor_cm = if rough_hit {
                0.0
            } else {
                map.zone_members(l.zone)
                    .iter()
                    .map(|&i| map.poses()[i].distance(&q.pose) * 100.0)
                    .fold(f64::INFINITY, f64::min)
            };
            Some(Scored {
                miss_floor_cm,
                rough_hit,
                hit: rooms[l.map_image] == q.room,
                error_cm: (l.x - q.pose.x).hypot(l.y - q.pose.y) * 100.0,
                zone: l.zone,
                true_zone: truth,
                rough_us: l.rough_us,
                fine_us: l.fine_us,
            })
        })
        .collect();
    let mean_where = |rough_hit: bool, value: fn(&Scored) -> f64| {
        let (sum, count) = results
            .iter()
            .filter(|r| r.rough_hit == rough_hit)
            .fold((0.0, 0usize), |(s, c), r| (s + value(r), c + 1));
        sum / count.max(1) as f64
    };
    let n = results.len();
    let per = |v: f64| v / n.max(1) as f64;
    let mut errors: Vec<f64> = results.iter().map(|r| r.error_cm).collect();
    errors.sort_by(f64::total_cmp);
    #[derive(Default)]
    struct ZoneTally {
        error_cm: f64,
        images: usize,
        hits: usize,
        taken_for: std::collections::BTreeMap<String, usize>,
    }
    let names = &map.zones().names;
    let mut zones: std::collections::BTreeMap<String, ZoneTally> = Default::default();
    for r in &results {
        if let Some(t) = r.true_zone {
            let z = zones.entry(names[t].clone()).or_default();
            z.error_cm += r.error_cm;
            z.images += 1;
            z.hits += usize::from(r.rough_hit);
            if !r.rough_hit {
                *z.taken_for.entry(names[r.zone].clone()).or_default() += 1;
            }
        }
    }
    let share = |count: usize, z: &ZoneTally| count as f64 / z.images.max(1) as f64;
    MapQuality {
        images: n,
        rough_hit_ratio: per(results.iter().filter(|r| r.rough_hit).count() as f64),
        hit_ratio: per(results.iter().filter(|r| r.hit).count() as f64),
        mean_error_cm: per(errors.iter().sum::<f64>()),
        median_error_cm: errors.get(n / 2).copied().unwrap_or(0.0),
        zone_right_error_cm: mean_where(true, |r| r.error_cm),
        zone_wrong_error_cm: mean_where(false, |r| r.error_cm),
        zone_wrong_floor_cm: mean_where(false, |r| r.miss_floor_cm),
        unknown_room: results.iter().filter(|r| r.true_zone.is_none()).count(),
        rough_ms: per(results.iter().map(|r| r.rough_us).sum::<f64>()) / 1000.0,
        fine_ms: per(results.iter().map(|r| r.fine_us).sum::<f64>()) / 1000.0,
        zone_error_cm: zones
            .iter()
            .map(|(name, z)| (name.clone(), z.error_cm / z.images.max(1) as f64))
            .collect(),
        zone_hit_ratio: zones
            .iter()
            .map(|(name, z)| (name.clone(), share(z.hits, z)))
            .collect(),
        zone_taken_for: zones
            .iter()
            .map(|(name, z)| {
                let taken = z
                    .taken_for
                    .iter()
                    .map(|(other, &c)| (other.clone(), share(c, z)));
                (name.clone(), taken.collect())
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cold::Pose2;
    use crate::log::JsonTime;

    fn rec(room: &str, x: f64, v: [f32; 2]) -> DescriptorRecord {
        DescriptorRecord {
            timestamp: JsonTime { sec: 0, nsec: 0 },
            image_name: String::new(),
            room: room.into(),
            pose: Pose2 {
                x,
                y: 0.0,
                heading: 0.0,
            },
            values: v.to_vec(),
            truth: true,
        }
    }

    #[test]
    fn counts_hits_and_errors() {
        let train = vec![rec("A", 0.0, [1.0, 0.0]), rec("B", 1.0, [0.0, 1.0])];
        let test = vec![rec("A", 0.1, [0.9, 0.1]), rec("A", 1.2, [0.1, 0.9])];
        let q = nearest_neighbour_quality(&train, &test);
        assert_eq!(q.images, 2);
        assert!((q.room_hit_ratio - 0.5).abs() < 1e-12);
        assert!((q.mean_error_cm - 15.0).abs() < 1e-9);
    }
}
