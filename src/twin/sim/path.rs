//! Robot paths: tours of the built-in lab, and real COLD trajectories.

use super::profile::ROUTE_CORRELATION_M;
use super::world::{freiburg_rooms, Kind, World};
use crate::cold::{wrap_angle, Pose2};
use crate::rng::Rng;

/// COLD's image period (s) and the robot's speeds while recording.
pub const FRAME_PERIOD: f64 = 0.204;
pub const FRAME_PERIOD_US: u64 = 204_000;
pub const SPEED: f64 = 0.3;
pub const TURN_RATE: f64 = 0.6;

/// A pose on the tour with its room label.
#[derive(Debug, Clone)]
pub struct TourPose {
    pub pose: Pose2,
    pub room: String,
}

/// True if the straight segment keeps `margin` metres from every obstacle.
fn clear_line(world: &World, a: (f64, f64), b: (f64, f64), margin: f32) -> bool {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let n = (len / 0.05).ceil().max(1.0) as usize;
    (0..=n).all(|k| {
        let t = k as f64 / n as f64;
        world
            .index(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
            .is_some_and(|i| world.clearance[i] >= margin)
    })
}

/// A tour of the built-in lab entering every room: along the corridor, through each door, to two or
/// three places inside (drawn from `path_seed`), back out. Sampled like COLD: 0.3 m/s, 0.6 rad/s
/// turns on the spot, one pose per 0.204 s.
pub fn builtin_tour(world: &World, path_seed: u64) -> Vec<TourPose> {
    let mut rng = Rng::keyed(&[path_seed, 0x70D7]);
    let mut waypoints: Vec<(f64, f64)> = vec![(0.2, rng.range(-0.15, 0.15))];
    let mut rooms = freiburg_rooms();
    rooms.retain(|r| r.door.is_some());
    rooms.sort_by(|a, b| {
        a.door_center()
            .map(|d| d.0)
            .unwrap_or(0.0)
            .total_cmp(&b.door_center().map(|d| d.0).unwrap_or(0.0))
    });
    // Every other seed tours the rooms from the far end of the corridor back.
    if path_seed % 2 == 1 {
        rooms.reverse();
        waypoints.push((23.0, rng.range(-0.2, 0.2)));
    }
    for room in &rooms {
        let Some((dx, dy)) = room.door_center() else {
            continue;
        };
        let side = if dy > 0.0 { 1.0 } else { -1.0 };
        // Cross the doorway somewhere within it, not through one shared point: a robot driven
        // twice never stands, or turns, at quite the same spot.
        let half_door = room.door.map_or(0.0, |d| (d[2] - d[0]) / 2.0);
        let slack = (half_door - 0.3).clamp(0.0, 0.6);
        let door_in = (dx + rng.range(-slack, slack), dy);
        let door_out = (dx + rng.range(-slack, slack), dy);
        let corridor = (door_in.0 + rng.range(-0.3, 0.3), rng.range(-0.25, 0.25));
        let inside = (
            door_in.0 + rng.range(-0.3, 0.3),
            dy + side * rng.range(0.7, 1.1),
        );
        let inside_out = (
            door_out.0 + rng.range(-0.3, 0.3),
            dy + side * rng.range(0.7, 1.1),
        );
        waypoints.push(corridor);
        waypoints.push(door_in);
        waypoints.push(inside);
        let visits = 2 + (rng.uniform() * 2.0) as usize;
        let mut from = inside;
        let [x0, y0, x1, y1] = room.rect;
        for _ in 0..visits {
            for _attempt in 0..200 {
                let p = (rng.range(x0 + 0.7, x1 - 0.7), rng.range(y0 + 0.7, y1 - 0.7));
                if clear_line(world, from, p, 0.35) && clear_line(world, p, inside_out, 0.35) {
                    waypoints.push(p);
                    from = p;
                    break;
                }
            }
        }
        waypoints.push(inside_out);
        waypoints.push(door_out);
        waypoints.push((door_out.0 + rng.range(-0.3, 0.3), rng.range(-0.25, 0.25)));
    }
    waypoints.push(if path_seed % 2 == 1 {
        (0.5, 0.0)
    } else {
        (23.0, 0.0)
    });
    sample_waypoints(world, &waypoints)
}

/// Drives through the waypoints: turn on the spot towards the next one, then drive straight.
fn sample_waypoints(world: &World, waypoints: &[(f64, f64)]) -> Vec<TourPose> {
    let step = SPEED * FRAME_PERIOD;
    let turn = TURN_RATE * FRAME_PERIOD;
    let label = |x: f64, y: f64| {
        let c = world.cell_at(x, y);
        world
            .rooms
            .get(c.room as usize)
            .map(|r| r.label.clone())
            .unwrap_or_default()
    };
    let mut out = Vec::new();
    let (mut x, mut y) = waypoints[0];
    let mut heading = 0.0f64;
    out.push(TourPose {
        pose: Pose2 { x, y, heading },
        room: label(x, y),
    });
    for &(tx, ty) in &waypoints[1..] {
        let dist = (tx - x).hypot(ty - y);
        if dist < 1e-6 {
            continue;
        }
        let target = (ty - y).atan2(tx - x);
        loop {
            let diff = wrap_angle(target - heading);
            if diff.abs() < 1e-9 {
                break;
            }
            heading = wrap_angle(heading + diff.clamp(-turn, turn));
            out.push(TourPose {
                pose: Pose2 { x, y, heading },
                room: label(x, y),
            });
        }
        let n = (dist / step).ceil() as usize;
        let (sx, sy) = (x, y);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            x = sx + (tx - sx) * t;
            y = sy + (ty - sy) * t;
            out.push(TourPose {
                pose: Pose2 { x, y, heading },
                room: label(x, y),
            });
        }
    }
    out
}

/// Indices of `n` frames spread evenly over `total` (all of them when n >= total).
pub fn spread(total: usize, n: Option<usize>) -> Vec<usize> {
    match n {
        Some(n) if n < total && n > 0 => (0..n).map(|k| k * (total - 1) / (n - 1).max(1)).collect(),
        _ => (0..total).collect(),
    }
}

/// Another day's run of a real route: each pose moved by a smooth offset, an Ornstein-Uhlenbeck
/// process in x and in y along the path's length (standard deviation `sigma` metres per axis,
/// correlated over [`ROUTE_CORRELATION_M`]) drawn from `seed`: the robot drives a little to the
/// side, and its frames fall at other places along the way. An offset that would leave the
/// labelled room's free floor, or come within 0.2 m of an obstacle where the route kept more, is
/// shrunk until it does not. `None` where the pose stays (no variation, or none of the shrunk
/// offsets keeps to the room's floor).
pub fn drive_route(
    world: &World,
    route: &[crate::cold::Place],
    sigma: f64,
    seed: u64,
) -> Vec<Option<Pose2>> {
    if sigma <= 0.0 || route.is_empty() {
        return vec![None; route.len()];
    }
    let label_of = |x: f64, y: f64| {
        let c = world.cell_at(x, y);
        (c.kind == Kind::Free)
            .then(|| world.rooms.get(c.room as usize).map(|r| r.label.as_str()))
            .flatten()
    };
    let clearance = |x: f64, y: f64| world.index(x, y).map_or(0.0, |i| world.clearance[i]);
    let mut rng = Rng::keyed(&[seed, 0x0207E]);
    let mut offset = [sigma * rng.normal(), sigma * rng.normal()];
    let mut out = Vec::with_capacity(route.len());
    for (i, place) in route.iter().enumerate() {
        let p = place.image.pose;
        if i > 0 {
            let q = route[i - 1].image.pose;
            let keep = (-(p.x - q.x).hypot(p.y - q.y) / ROUTE_CORRELATION_M).exp();
            let fresh = sigma * (1.0 - keep * keep).sqrt();
            for o in &mut offset {
                *o = *o * keep + fresh * rng.normal();
            }
        }
        let own = clearance(p.x, p.y);
        let mut o = offset.map(|v| v.clamp(-3.0 * sigma, 3.0 * sigma));
        let mut moved = None;
        for _ in 0..6 {
            let (x, y) = (p.x + o[0], p.y + o[1]);
            if label_of(x, y) == Some(place.room.as_str()) && clearance(x, y) >= own.min(0.2) {
                moved = Some(Pose2 {
                    x,
                    y,
                    heading: p.heading,
                });
                break;
            }
            o = o.map(|v| v * 0.5);
        }
        out.push(moved);
    }
    out
}
