//! Rooms from a floor plan: a GeoJSON FeatureCollection of Polygon or MultiPolygon features, each
//! with a `room` property, in the pose frame's metres (x east, y north as GeoJSON's lon, lat).
//!
//! Read with serde_json: the plan is a handful of polygons, and point-in-polygon and overlap tests
//! are a few lines; the `geojson` and `geo` crates would bring a geometry stack for them.

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::RecordingError;

/// Rooms of a floor plan whose floors overlap, named.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct PlanError(pub String);
use crate::cold::Pose2;

/// One room: its label and its polygons, each an outer ring and holes.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRoom {
    pub room: String,
    pub polygons: Vec<Vec<Vec<[f64; 2]>>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FloorPlan {
    pub path: PathBuf,
    pub rooms: Vec<PlanRoom>,
}

/// A pose this close outside a room's polygon still takes its room (see [`FloorPlan::room_near`]).
pub const NEAR_ROOM_M: f64 = 0.5;

/// Points closer than this to a boundary count as on it (overlap tests).
const EDGE_TOLERANCE_M: f64 = 1e-6;

impl FloorPlan {
    pub fn read(path: &Path) -> Result<Self, RecordingError> {
        let bad = |why: String| RecordingError::Plan {
            path: path.into(),
            why,
        };
        let text = std::fs::read_to_string(path).map_err(|source| RecordingError::Io {
            path: path.into(),
            source,
        })?;
        let v: Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
        if v.get("type").and_then(Value::as_str) != Some("FeatureCollection") {
            return Err(bad("not a GeoJSON FeatureCollection".into()));
        }
        let features = v
            .get("features")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("FeatureCollection without a features array".into()))?;
        let mut rooms: Vec<PlanRoom> = Vec::new();
        for (i, f) in features.iter().enumerate() {
            let room = f
                .pointer("/properties/room")
                .and_then(Value::as_str)
                .filter(|s| !s.is_empty())
                .ok_or_else(|| bad(format!("feature {i} has no \"room\" property")))?
                .to_string();
            let geom = f
                .get("geometry")
                .ok_or_else(|| bad(format!("feature {i} ({room}) has no geometry")))?;
            let coords = geom.get("coordinates");
            let polygons = match geom.get("type").and_then(Value::as_str) {
                Some("Polygon") => {
                    vec![polygon(coords).map_err(|w| bad(format!("feature {i} ({room}): {w}")))?]
                }
                Some("MultiPolygon") => coords
                    .and_then(Value::as_array)
                    .ok_or_else(|| {
                        bad(format!(
                            "feature {i} ({room}): MultiPolygon without coordinates"
                        ))
                    })?
                    .iter()
                    .map(|p| polygon(Some(p)))
                    .collect::<Result<_, _>>()
                    .map_err(|w| bad(format!("feature {i} ({room}): {w}")))?,
                other => {
                    return Err(bad(format!(
                        "feature {i} ({room}) is a {}; rooms are Polygon or MultiPolygon",
                        other.unwrap_or("geometry without a type")
                    )))
                }
            };
            match rooms.iter_mut().find(|r| r.room == room) {
                Some(r) => r.polygons.extend(polygons),
                None => rooms.push(PlanRoom { room, polygons }),
            }
        }
        if rooms.is_empty() {
            return Err(bad("no rooms (the FeatureCollection is empty)".into()));
        }
        let plan = FloorPlan {
            path: path.into(),
            rooms,
        };
        plan.check_overlaps().map_err(|e| bad(e.0))?;
        Ok(plan)
    }

    /// The room whose polygon holds (x, y); `None` outside every room.
    pub fn room_at(&self, x: f64, y: f64) -> Option<&str> {
        self.rooms
            .iter()
            .find(|r| r.polygons.iter().any(|p| in_polygon(p, x, y)))
            .map(|r| r.room.as_str())
    }

    /// The room holding (x, y), else the room whose boundary is nearest within `within` metres:
    /// plans are drawn by hand, and a robot in a doorway stands on the line between two rooms.
    pub fn room_near(&self, x: f64, y: f64, within: f64) -> Option<&str> {
        if let Some(r) = self.room_at(x, y) {
            return Some(r);
        }
        let mut best: Option<(f64, &str)> = None;
        for r in &self.rooms {
            for ring in r.polygons.iter().flatten() {
                let n = ring.len();
                for i in 0..n {
                    let d = segment_distance(ring[i], ring[(i + 1) % n], [x, y]);
                    if d <= within && best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, r.room.as_str()));
                    }
                }
            }
        }
        best.map(|(_, r)| r)
    }

    /// Rooms may share walls but not floor: a vertex strictly inside another room's polygon, or
    /// two edges that cross, is an overlap.
    pub fn check_overlaps(&self) -> Result<(), PlanError> {
        self.overlap().map_err(PlanError)
    }

    fn overlap(&self) -> Result<(), String> {
        for (i, a) in self.rooms.iter().enumerate() {
            for b in &self.rooms[i + 1..] {
                for pa in &a.polygons {
                    for pb in &b.polygons {
                        if polygons_overlap(pa, pb) {
                            return Err(format!(
                                "rooms {} and {} overlap; rooms may share walls but not floor",
                                a.room, b.room
                            ));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks the plan against a trajectory: at least half of the poses must fall in a room, or the
    /// plan is in another frame or unit. Returns the number of poses outside every room.
    pub fn check_covers(&self, poses: &[Pose2]) -> Result<usize, RecordingError> {
        let outside = poses
            .iter()
            .filter(|p| self.room_at(p.x, p.y).is_none())
            .count();
        if !poses.is_empty() && outside * 2 > poses.len() {
            let (lo, hi) = bounds(poses);
            return Err(RecordingError::Plan {
                path: self.path.clone(),
                why: format!(
                    "{outside} of {} poses lie outside every room: the plan does not cover the trajectory (poses span x {:.1}..{:.1}, y {:.1}..{:.1} m; the plan {}); is it in the pose frame's metres?",
                    poses.len(),
                    lo[0],
                    hi[0],
                    lo[1],
                    hi[1],
                    self.describe_bounds()
                ),
            });
        }
        Ok(outside)
    }

    fn describe_bounds(&self) -> String {
        let pts: Vec<Pose2> = self
            .rooms
            .iter()
            .flat_map(|r| r.polygons.iter().flatten().flatten())
            .map(|p| Pose2 {
                x: p[0],
                y: p[1],
                heading: 0.0,
            })
            .collect();
        let (lo, hi) = bounds(&pts);
        format!(
            "x {:.1}..{:.1}, y {:.1}..{:.1} m",
            lo[0], hi[0], lo[1], hi[1]
        )
    }

    /// A plan of axis-aligned rectangles (x0, y0, x1, y1), as GeoJSON text.
    pub fn rectangles_geojson(rooms: &[(&str, [f64; 4])]) -> String {
        let features: Vec<Value> = rooms
            .iter()
            .map(|(room, [x0, y0, x1, y1])| {
                serde_json::json!({
                    "type": "Feature",
                    "properties": { "room": room },
                    "geometry": {
                        "type": "Polygon",
                        "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]
                    }
                })
            })
            .collect();
        let v = serde_json::json!({ "type": "FeatureCollection", "features": features });
        // A Value always prints: `{:#}` is to_string_pretty without its impossible error.
        format!("{v:#}\n")
    }
}

fn bounds(poses: &[Pose2]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in poses {
        lo = [lo[0].min(p.x), lo[1].min(p.y)];
        hi = [hi[0].max(p.x), hi[1].max(p.y)];
    }
    (lo, hi)
}

fn polygon(coords: Option<&Value>) -> Result<Vec<Vec<[f64; 2]>>, String> {
    let rings = coords
        .and_then(Value::as_array)
        .ok_or("Polygon without coordinates")?;
    let mut out = Vec::new();
    for ring in rings {
        let pts = ring.as_array().ok_or("a ring is not an array")?;
        let mut r = Vec::with_capacity(pts.len());
        for p in pts {
            let xy = p
                .as_array()
                .filter(|a| a.len() >= 2)
                .ok_or("a position is not [x, y]")?;
            let (Some(x), Some(y)) = (xy[0].as_f64(), xy[1].as_f64()) else {
                return Err("a position is not two numbers".into());
            };
            if !x.is_finite() || !y.is_finite() {
                return Err("a position is not finite".into());
            }
            r.push([x, y]);
        }
        if r.len() < 4 || r.first() != r.last() {
            return Err("a ring needs four or more positions, the last equal to the first".into());
        }
        r.pop();
        out.push(r);
    }
    if out.is_empty() {
        return Err("a Polygon with no ring".into());
    }
    Ok(out)
}

/// Even-odd rule over the outer ring and its holes.
fn in_polygon(rings: &[Vec<[f64; 2]>], x: f64, y: f64) -> bool {
    let mut inside = false;
    for ring in rings {
        let n = ring.len();
        for i in 0..n {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            if (a[1] > y) != (b[1] > y) {
                let cross = a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                if x < cross {
                    inside = !inside;
                }
            }
        }
    }
    inside
}

fn on_boundary(rings: &[Vec<[f64; 2]>], p: [f64; 2]) -> bool {
    rings.iter().any(|ring| {
        let n = ring.len();
        (0..n).any(|i| segment_distance(ring[i], ring[(i + 1) % n], p) <= EDGE_TOLERANCE_M)
    })
}

fn segment_distance(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 == 0.0 {
        0.0
    } else {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

fn strictly_inside(rings: &[Vec<[f64; 2]>], p: [f64; 2]) -> bool {
    in_polygon(rings, p[0], p[1]) && !on_boundary(rings, p)
}

fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        let v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
        if v.abs() <= 1e-12 {
            0.0
        } else {
            v.signum()
        }
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    // Proper crossings only: touching and collinear edges are shared walls.
    o1 * o2 < 0.0 && o3 * o4 < 0.0
}

fn polygons_overlap(a: &[Vec<[f64; 2]>], b: &[Vec<[f64; 2]>]) -> bool {
    let mid = |r: &Vec<[f64; 2]>| {
        let n = r.len() as f64;
        let (sx, sy) = r.iter().fold((0.0, 0.0), |s, p| (s.0 + p[0], s.1 + p[1]));
        [sx / n, sy / n]
    };
    if a[0].iter().any(|&p| strictly_inside(b, p)) || b[0].iter().any(|&p| strictly_inside(a, p)) {
        return true;
    }
    // The same square twice has no vertex strictly inside the other: compare centres too.
    if strictly_inside(b, mid(&a[0])) && strictly_inside(a, mid(&b[0])) {
        return true;
    }
    let edges = |r: &Vec<[f64; 2]>| {
        let n = r.len();
        (0..n).map(|i| (r[i], r[(i + 1) % n])).collect::<Vec<_>>()
    };
    let (ea, eb) = (edges(&a[0]), edges(&b[0]));
    ea.iter()
        .any(|(p, q)| eb.iter().any(|(r, s)| segments_cross(*p, *q, *r, *s)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(rooms: &[(&str, [f64; 4])]) -> Result<FloorPlan, RecordingError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("plan.geojson");
        std::fs::write(&p, FloorPlan::rectangles_geojson(rooms)).unwrap();
        FloorPlan::read(&p)
    }

    #[test]
    fn rooms_sharing_a_wall_are_fine_and_overlapping_ones_are_refused() {
        let p = plan(&[("A", [0.0, 0.0, 2.0, 2.0]), ("B", [2.0, 0.0, 4.0, 2.0])]).unwrap();
        assert_eq!(p.room_at(1.0, 1.0), Some("A"));
        assert_eq!(p.room_at(3.0, 0.5), Some("B"));
        assert_eq!(p.room_at(5.0, 0.5), None);
        assert_eq!(p.room_near(4.3, 0.5, NEAR_ROOM_M), Some("B"));
        assert_eq!(p.room_near(4.6, 0.5, NEAR_ROOM_M), None);
        let e = plan(&[("A", [0.0, 0.0, 2.0, 2.0]), ("B", [1.5, 0.5, 4.0, 1.5])]).unwrap_err();
        assert!(e.to_string().contains("rooms A and B overlap"), "{e}");
        let same = plan(&[("A", [0.0, 0.0, 2.0, 2.0]), ("B", [0.0, 0.0, 2.0, 2.0])]).unwrap_err();
        assert!(same.to_string().contains("overlap"), "{same}");
        // A cross: edges cross, no vertex inside the other.
        let cross = plan(&[("A", [0.0, 1.0, 4.0, 2.0]), ("B", [1.0, 0.0, 2.0, 3.0])]).unwrap_err();
        assert!(cross.to_string().contains("overlap"), "{cross}");
    }

    #[test]
    fn a_plan_beside_the_trajectory_is_refused() {
        let p = plan(&[("A", [0.0, 0.0, 2.0, 2.0])]).unwrap();
        let poses: Vec<Pose2> = (0..10)
            .map(|i| Pose2 {
                x: 10.0 + i as f64,
                y: 1.0,
                heading: 0.0,
            })
            .collect();
        let e = p.check_covers(&poses).unwrap_err().to_string();
        assert!(e.contains("10 of 10 poses lie outside every room"), "{e}");
    }
}
