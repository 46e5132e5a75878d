//! The renderer: a 2.5-D ray caster draws the panorama around the robot, which is then mapped onto
//! the mirror ring of a catadioptric image, with blur, sensor noise and JPEG compression.

use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::profile::Profile;
use super::world::{lamp_sum, Cell, Furniture, Kind, Style, World, CEILING, CELL, FIXED_SUN};
use crate::cold::{Calibration, Pose2};
use crate::image::unwarp::{image_to_direction, luma};
use crate::rng::{fast_floor, hash64, lattice, value_noise, wrap01, Rng};

/// Illumination, as in COLD's three recording conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Condition {
    /// Overcast daylight: soft, even light through the windows, lamps on.
    Cloudy,
    /// Dark: black windows, only the ceiling lamps light the rooms.
    Night,
    /// Direct sun: saturated windows, sun patches on the floor, hard contrast.
    Sunny,
}

impl Condition {
    pub fn name(self) -> &'static str {
        match self {
            Condition::Cloudy => "cloudy",
            Condition::Night => "night",
            Condition::Sunny => "sunny",
        }
    }
}

struct Light {
    ambient: f32,
    daylight: f32,
    lamps: f32,
    window: [f32; 3],
    sun: f32,
    lamp_glow: f32,
    gamma: f32,
}

impl Light {
    fn of(c: Condition) -> Self {
        match c {
            Condition::Cloudy => Light {
                ambient: 0.42,
                daylight: 0.38,
                lamps: 0.25,
                window: [0.86, 0.89, 0.93],
                sun: 0.0,
                lamp_glow: 1.0,
                gamma: 1.0,
            },
            Condition::Night => Light {
                ambient: 0.04,
                daylight: 0.0,
                lamps: 0.38,
                window: [0.03, 0.035, 0.06],
                sun: 0.0,
                lamp_glow: 1.6,
                gamma: 1.1,
            },
            Condition::Sunny => Light {
                ambient: 0.45,
                daylight: 0.6,
                lamps: 0.15,
                window: [1.6, 1.6, 1.55],
                sun: 1.4,
                lamp_glow: 0.95,
                gamma: 1.25,
            },
        }
    }
}

/// What one recording's day adds to the world: the profile's changes drawn by the recording seed.
pub struct Day<'a> {
    pub profile: &'a Profile,
    /// The recording seed: which doors stand open, which posters changed.
    pub seed: u64,
    /// Where the sun's beam passes each cell ([`World::sun_bands`]) when the profile moves the sun
    /// or lets it light walls; `None`: the world's fixed floor mask.
    pub sun_bands: Option<&'a [[f32; 2]]>,
    /// Rooms whose lamps are switched off in this recording (by room index; empty: all on).
    pub dark_rooms: &'a [bool],
}

impl Day<'_> {
    fn lamps_on(&self, room: u8) -> bool {
        !self.dark_rooms.get(room as usize).copied().unwrap_or(false)
    }
}

/// The rooms whose lamps are off in a daylight recording: each with chance `share`, by `seed`.
pub fn dark_rooms(world: &World, condition: Condition, share: f32, seed: u64) -> Vec<bool> {
    if share <= 0.0 || condition == Condition::Night {
        return Vec::new();
    }
    (0..world.rooms.len())
        .map(|r| lattice(r as i64, 0, hash64(seed ^ 0x11A7)) < share)
        .collect()
}

/// The robot's rocking for the frame at `t` seconds: the mirror's axis tilted by up to `degrees`
/// in a direction drawn per frame, as (cos, sin) components in radians.
pub fn tilt(degrees: f32, seed: u64, t: f64) -> [f64; 2] {
    if degrees <= 0.0 {
        return [0.0; 2];
    }
    let mut rng = Rng::keyed(&[seed, 0x7117, t.to_bits()]);
    let amount = f64::from(degrees).to_radians() * rng.uniform().sqrt();
    let direction = rng.range(0.0, 2.0 * std::f64::consts::PI);
    [amount * direction.cos(), amount * direction.sin()]
}

/// The sun's azimuth and elevation (radians) for a recording: [`FIXED_SUN`] for the clean
/// renderer; with `sun_moves`, from a time of day between 9 and 17 h drawn by the seed (the sun
/// swings 15 degrees an hour and stands lower away from noon).
pub fn sun_direction(profile: &Profile, seed: u64) -> (f64, f64) {
    let (fixed_azimuth, fixed_elevation) = FIXED_SUN;
    if !profile.sun_moves {
        return (fixed_azimuth.to_radians(), fixed_elevation.to_radians());
    }
    let hour = Rng::keyed(&[seed, 0x50_1A]).range(9.0, 17.0);
    let azimuth = fixed_azimuth + 15.0 * (hour - 13.0);
    let elevation = 42.0 - 5.0 * (hour - 13.0f64).abs();
    (azimuth.to_radians(), elevation.to_radians())
}

/// Height of the omnidirectional camera's mirror above the floor (m).
pub const CAMERA_HEIGHT: f64 = 1.15;

/// Something that moves between frames or between recordings: people, chairs, boxes.
#[derive(Debug, Clone, Copy)]
pub struct Dynamic {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    pub height: f32,
    pub look: Look,
}

#[derive(Debug, Clone, Copy)]
pub enum Look {
    Person { shirt: [f32; 3], trousers: [f32; 3] },
    Chair,
    Box { color: [f32; 3] },
}

/// The dynamic objects at time `t` (seconds from the start) for recording seed `seed`: chairs pushed
/// away from their desks, a few boxes, and people walking back and forth in some rooms.
pub fn dynamic_objects(world: &World, profile: &Profile, seed: u64, t: f64) -> Vec<Dynamic> {
    let mut out = Vec::new();
    let mut rng = Rng::keyed(&[seed, 0xC4A1]);
    let push = profile.chairs_moved;
    for &[x, y] in &world.chairs {
        let (dx, dy) = (rng.range(-push, push), rng.range(-push, push));
        if rng.uniform() < 0.85 {
            out.push(Dynamic {
                x: x + dx,
                y: y + dy,
                radius: 0.26,
                height: 0.95,
                look: Look::Chair,
            });
        }
    }
    for (r, room) in world.rooms.iter().enumerate() {
        if room.open_cells.is_empty() {
            continue;
        }
        let mut rr = Rng::keyed(&[seed, 0xB0C5, r as u64]);
        let pick = |rr: &mut Rng| {
            world.center(
                room.open_cells
                    [(rr.uniform() * room.open_cells.len() as f64) as usize % room.open_cells.len()]
                    as usize,
            )
        };
        if rr.uniform() < 0.5 {
            let (x, y) = pick(&mut rr);
            let c = [
                rr.range(0.2, 0.9) as f32,
                rr.range(0.2, 0.9) as f32,
                rr.range(0.2, 0.9) as f32,
            ];
            out.push(Dynamic {
                x,
                y,
                radius: 0.22,
                height: rr.range(0.3, 0.7) as f32,
                look: Look::Box { color: c },
            });
        }
        let people = if room.style == Style::Corridor { 2 } else { 1 };
        for k in 0..people {
            let mut pr = Rng::keyed(&[seed, 0x9E0F, r as u64, k]);
            if pr.uniform() > profile.people {
                continue;
            }
            let (ax, ay) = pick(&mut pr);
            let (bx, by) = pick(&mut pr);
            let len = (bx - ax).hypot(by - ay).max(0.5);
            let speed = pr.range(0.5, 1.1);
            let phase = pr.uniform() * 2.0 * len;
            let s = (t * speed + phase).rem_euclid(2.0 * len);
            let f = if s < len { s / len } else { 2.0 - s / len };
            let shirt = [
                pr.range(0.1, 0.9) as f32,
                pr.range(0.1, 0.9) as f32,
                pr.range(0.1, 0.9) as f32,
            ];
            let trousers = [
                pr.range(0.05, 0.35) as f32,
                pr.range(0.05, 0.35) as f32,
                pr.range(0.1, 0.45) as f32,
            ];
            out.push(Dynamic {
                x: ax + (bx - ax) * f,
                y: ay + (by - ay) * f,
                radius: 0.24,
                height: pr.range(1.6, 1.9) as f32,
                look: Look::Person { shirt, trousers },
            });
        }
    }
    out
}

#[derive(Debug, Clone, Copy)]
enum HitKind {
    Wall { window: bool },
    Furniture { cell: Cell },
    Dynamic(usize),
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    near: f64,
    far: f64,
    kind: HitKind,
    /// Texture coordinate along the face at `near`.
    u: f64,
    /// Faces seen along x look a little darker than faces along y: edges stay visible.
    x_face: bool,
    /// Room of the floor just in front of the hit, whose style and lamps apply.
    room: u8,
}

/// A rendered panorama in linear RGB, rows from the highest elevation down.
pub struct RenderedPanorama {
    pub rows: usize,
    pub columns: usize,
    pub rgb: Vec<[f32; 3]>,
    /// True where a dynamic object is visible.
    pub dynamic: Vec<bool>,
}

/// Casts one ray through the grid and collects what it passes, near to far.
fn cast(world: &World, ox: f64, oy: f64, dx: f64, dy: f64, hits: &mut Vec<Hit>) {
    hits.clear();
    let (mut gx, mut gy) = (
        ((ox - world.x0) / CELL).floor() as i64,
        ((oy - world.y0) / CELL).floor() as i64,
    );
    let step_x = if dx > 0.0 { 1 } else { -1 };
    let step_y = if dy > 0.0 { 1 } else { -1 };
    let next_boundary = |g: i64, step: i64, o: f64, d: f64, base: f64| {
        if d.abs() < 1e-12 {
            f64::INFINITY
        } else {
            let edge = base + (g + i64::from(step > 0)) as f64 * CELL;
            (edge - o) / d
        }
    };
    let mut t_x = next_boundary(gx, step_x, ox, dx, world.x0);
    let mut t_y = next_boundary(gy, step_y, oy, dy, world.y0);
    let dt_x = if dx.abs() < 1e-12 {
        f64::INFINITY
    } else {
        CELL / dx.abs()
    };
    let dt_y = if dy.abs() < 1e-12 {
        f64::INFINITY
    } else {
        CELL / dy.abs()
    };
    let mut last_free_room = world.cell_at(ox, oy).room;
    let mut open: Option<Hit> = None;
    loop {
        let (t, x_face) = if t_x < t_y {
            gx += step_x;
            let t = t_x;
            t_x += dt_x;
            (t, true)
        } else {
            gy += step_y;
            let t = t_y;
            t_y += dt_y;
            (t, false)
        };
        let cell = if gx < 0 || gy < 0 || gx >= world.nx as i64 || gy >= world.ny as i64 || t > 40.0
        {
            None
        } else {
            Some(world.cells[gy as usize * world.nx + gx as usize])
        };
        let u = if x_face { oy + dy * t } else { ox + dx * t };
        match cell {
            Some(c) if c.kind == Kind::Free => {
                if let Some(mut h) = open.take() {
                    h.far = t;
                    hits.push(h);
                }
                last_free_room = c.room;
            }
            Some(c) if c.kind == Kind::Furniture => {
                let same = open.as_ref().is_some_and(|h| matches!(h.kind, HitKind::Furniture { cell } if cell.height == c.height && cell.furniture == c.furniture));
                if !same {
                    if let Some(mut h) = open.take() {
                        h.far = t;
                        hits.push(h);
                    }
                    open = Some(Hit {
                        near: t,
                        far: t,
                        kind: HitKind::Furniture { cell: c },
                        u,
                        x_face,
                        room: last_free_room,
                    });
                }
            }
            other => {
                if let Some(mut h) = open.take() {
                    h.far = t;
                    hits.push(h);
                }
                let c = other.unwrap_or(Cell {
                    kind: Kind::Wall,
                    room: last_free_room,
                    furniture: Furniture::Desk,
                    height: CEILING,
                });
                hits.push(Hit {
                    near: t,
                    far: t,
                    kind: HitKind::Wall {
                        window: c.kind == Kind::Window,
                    },
                    u,
                    x_face,
                    room: last_free_room,
                });
                return;
            }
        }
    }
}

fn mul(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn tinted(a: [f32; 3], t: [f32; 3]) -> [f32; 3] {
    [a[0] * t[0], a[1] * t[1], a[2] * t[2]]
}

fn wall_albedo(day: &Day, light: &Light, style: Style, room: u8, u: f64, z: f32) -> [f32; 3] {
    let (uf, zf) = (u as f32, z);
    let base = match style {
        Style::Corridor => [0.80, 0.78, 0.72],
        Style::Printer => [0.78, 0.80, 0.80],
        Style::Kitchen => [0.86, 0.84, 0.70],
        Style::LargeOffice => [0.82, 0.82, 0.80],
        Style::Office => [0.84, 0.83, 0.80],
        Style::Stairs => [0.70, 0.70, 0.72],
        Style::Toilet => [0.90, 0.92, 0.94],
        Style::Generic => [0.75, 0.75, 0.75],
    };
    let grain = (0.93 + 0.07 * value_noise(uf * 3.0, zf * 3.0, 11))
        * static_detail(day.profile.detail, uf, zf, 29);
    if z < 0.1 {
        return [0.25, 0.24, 0.22];
    }
    if style == Style::Toilet && z < 1.6 {
        // Tiles with grout lines.
        let grout = wrap01(uf / 0.2) < 0.08 || wrap01(zf / 0.2) < 0.08;
        return if grout {
            [0.6, 0.62, 0.64]
        } else {
            [0.93, 0.95, 0.97]
        };
    }
    if style == Style::Corridor {
        // Office doors every 3.2 m: the long, repetitive corridor.
        let f = wrap01(uf / 3.2);
        if (0.3..0.59).contains(&f) && z < 2.05 {
            if !(0.31..0.58).contains(&f) || z > 2.0 {
                return [0.35, 0.33, 0.30];
            }
            let door = fast_floor(uf / 3.2) as i64;
            // A door keeps the world's state unless this recording draws it anew.
            let redrawn = lattice(door, i64::from(room), hash64(day.seed ^ 0xD00C))
                < day.profile.doors_changed;
            let key = if redrawn {
                hash64(day.seed ^ 0xD00B)
            } else {
                0xD00B_5EED
            };
            if day.profile.doors_open > 0.0
                && lattice(door, i64::from(room), key) < day.profile.doors_open
            {
                // Open: the office beyond, its desk dark and its window bright (by day) at the
                // back, a blur at this distance, dimmed by the distance and the door frame.
                let depth = 0.55 + 0.45 * value_noise(uf * 5.0, zf * 1.5, door as u64);
                let window = (1.0..1.9).contains(&zf) && (0.36..0.53).contains(&f);
                return if window {
                    mul(
                        mul(light.window, 0.8),
                        0.7 + 0.3 * lattice(door, 7, day.seed),
                    )
                } else {
                    mul([0.30, 0.28, 0.26], depth)
                };
            }
            if (0.54..0.56).contains(&f) && (0.95..1.1).contains(&z) {
                return [0.75, 0.75, 0.78];
            }
            let wood = 0.9 + 0.1 * value_noise(uf * 40.0, zf * 2.0, 5);
            return mul([0.55, 0.40, 0.26], wood);
        }
    }
    // Posters and boards, placed by a hash of room and wall slot.
    let slot = fast_floor(uf / 1.5) as i64;
    let changed = day.profile.posters_changed > 0.0
        && lattice(slot, i64::from(room), hash64(day.seed ^ 0x9057)) < day.profile.posters_changed;
    let salt = if changed {
        hash64(day.seed ^ 0x9058)
    } else {
        0
    };
    let p = lattice(slot, i64::from(room), 77 ^ salt);
    let f = wrap01(uf / 1.5);
    let density = if style == Style::Corridor { 0.35 } else { 0.5 };
    if p < density && (0.25..0.75).contains(&f) && (1.15..1.85).contains(&z) {
        let c = [
            lattice(slot, 1, 78 ^ salt),
            lattice(slot, 2, 79 ^ salt),
            lattice(slot, 3, 80 ^ salt),
        ];
        let pattern = 0.7 + 0.3 * value_noise(uf * 8.0, zf * 8.0, slot as u64);
        return [
            0.2 + 0.8 * c[0] * pattern,
            0.2 + 0.8 * c[1] * pattern,
            0.2 + 0.8 * c[2] * pattern,
        ];
    }
    let k = day.profile.style_contrast;
    if k == 1.0 {
        mul(base, grain)
    } else {
        mul(blend(BUILDING_WALL, base, k), grain)
    }
}

/// The factor [`Profile::detail`] puts on an albedo at (`u` along the surface, `z` up it), m:
/// `1 + share (2 n - 1)`, `n` value noise at 6 per metre, so features are about 17 cm; exactly 1
/// (and no noise drawn) where the profile has none.
fn static_detail(share: f32, u: f32, z: f32, salt: u64) -> f32 {
    if share <= 0.0 {
        return 1.0;
    }
    1.0 + share * (2.0 * value_noise(u * 6.0, z * 6.0, salt) - 1.0)
}

/// The paint and floor most rooms of one building share, which `style_contrast` blends toward.
const BUILDING_WALL: [f32; 3] = [0.80, 0.79, 0.76];
const BUILDING_FLOOR: [f32; 3] = [0.50, 0.49, 0.47];

fn blend(a: [f32; 3], b: [f32; 3], k: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * k,
        a[1] + (b[1] - a[1]) * k,
        a[2] + (b[2] - a[2]) * k,
    ]
}

fn floor_albedo(style: Style, x: f64, y: f64) -> [f32; 3] {
    let (xf, yf) = (x as f32, y as f32);
    match style {
        Style::Corridor | Style::Stairs => {
            let grout = wrap01(xf / 0.4) < 0.04 || wrap01(yf / 0.4) < 0.04;
            if grout {
                [0.35, 0.34, 0.32]
            } else {
                mul(
                    [0.62, 0.58, 0.52],
                    0.9 + 0.1 * value_noise(xf * 5.0, yf * 5.0, 3),
                )
            }
        }
        Style::Kitchen | Style::Toilet => {
            let check =
                (fast_floor(xf / 0.3) as i64 + fast_floor(yf / 0.3) as i64).rem_euclid(2) == 0;
            if check {
                [0.75, 0.75, 0.74]
            } else {
                [0.42, 0.42, 0.44]
            }
        }
        Style::Printer => mul(
            [0.55, 0.57, 0.50],
            0.85 + 0.15 * value_noise(xf * 2.0, yf * 2.0, 4),
        ),
        _ => mul(
            [0.36, 0.40, 0.48],
            0.8 + 0.2 * value_noise(xf * 9.0, yf * 9.0, 6),
        ),
    }
}

fn furniture_albedo(kind: Furniture, u: f64, z: f32, top: bool) -> [f32; 3] {
    let uf = u as f32;
    match kind {
        Furniture::Desk => {
            if top {
                [0.62, 0.56, 0.46]
            } else if z > 0.74 {
                [0.12, 0.12, 0.14] // monitor
            } else if z < 0.68 && wrap01(uf / 0.8) > 0.15 {
                [0.16, 0.15, 0.14] // knee space
            } else {
                [0.58, 0.50, 0.40]
            }
        }
        Furniture::Shelf => {
            if top || wrap01(z / 0.38) < 0.07 {
                [0.45, 0.35, 0.25]
            } else {
                let b = fast_floor(uf / 0.045) as i64;
                let shelf = fast_floor(z / 0.38) as i64;
                [
                    0.15 + 0.7 * lattice(b, shelf, 1),
                    0.15 + 0.6 * lattice(b, shelf, 2),
                    0.15 + 0.6 * lattice(b, shelf, 3),
                ]
            }
        }
        Furniture::Cabinet => {
            if wrap01(z / 0.36) < 0.04 {
                [0.3, 0.3, 0.32]
            } else {
                [0.62, 0.64, 0.66]
            }
        }
        Furniture::Counter => {
            if top {
                [0.35, 0.33, 0.3]
            } else if wrap01(uf / 0.6) < 0.03 {
                [0.4, 0.4, 0.4]
            } else {
                [0.88, 0.86, 0.80]
            }
        }
        Furniture::Fridge => [0.92, 0.92, 0.93],
        Furniture::Printer => {
            if top || z > 0.95 {
                [0.25, 0.25, 0.27]
            } else {
                [0.80, 0.80, 0.78]
            }
        }
        Furniture::Stall => [0.70, 0.78, 0.86],
        Furniture::Sink => [0.95, 0.95, 0.96],
        Furniture::Step => {
            if top {
                [0.58, 0.56, 0.54]
            } else {
                [0.32, 0.31, 0.30]
            }
        }
        Furniture::Bench => [0.50, 0.36, 0.24],
    }
}

fn dynamic_albedo(d: &Dynamic, z: f32, top: bool) -> [f32; 3] {
    match d.look {
        Look::Person { shirt, trousers } => {
            if z > d.height - 0.25 || top {
                [0.75, 0.58, 0.48]
            } else if z > 0.9 {
                shirt
            } else {
                trousers
            }
        }
        Look::Chair => {
            if top || (0.42..0.5).contains(&z) {
                [0.18, 0.18, 0.2]
            } else if z < 0.42 {
                [0.08, 0.08, 0.09]
            } else {
                [0.22, 0.24, 0.3]
            }
        }
        Look::Box { color } => color,
    }
}

/// Illumination at a point of room `room`, before albedo.
#[allow(
    clippy::too_many_arguments,
    reason = "the renderer's inner loop; a struct per call costs"
)]
fn illumination(
    world: &World,
    light: &Light,
    day: &Day,
    room: u8,
    x: f64,
    y: f64,
    z: f64,
    floor: bool,
) -> f32 {
    let mut e = light.ambient;
    match world.index(x, y) {
        Some(i) if matches!(world.cells[i].kind, Kind::Free | Kind::Furniture) => {
            e += light.daylight * world.daylight[i];
            if light.sun > 0.0 {
                match day.sun_bands {
                    None => {
                        if floor && world.sunlit[i] {
                            e += light.sun;
                        }
                    }
                    Some(bands) => {
                        let [lo, hi] = bands[i];
                        let z = z as f32;
                        if (floor || day.profile.sun_on_walls) && lo <= z && z <= hi {
                            e += light.sun * day.profile.sun_gain;
                        }
                    }
                }
            }
            let [a, b, c] = world.lamp_light[i];
            let t = (z / f64::from(CEILING)).clamp(0.0, 1.0) as f32 * 2.0;
            let on = if day.lamps_on(world.cells[i].room) {
                1.0
            } else {
                0.0
            };
            e += on
                * light.lamps
                * if t < 1.0 {
                    a + (b - a) * t
                } else {
                    b + (c - b) * (t - 1.0)
                };
        }
        other => {
            if let Some(i) = other {
                e += light.daylight * world.daylight[i];
            }
            if let Some(r) = world.rooms.get(room as usize) {
                if day.lamps_on(room) {
                    e += light.lamps * lamp_sum(&r.lamps, x, y, z);
                }
            }
        }
    }
    e
}

/// Where and when a panorama is seen from: the robot's pose, the mirror's tilt, and what moves
/// in the world at that moment.
pub struct Viewpoint<'a> {
    pub pose: Pose2,
    /// The mirror's tilt (rad) about the x and y axes.
    pub tilt: [f64; 2],
    pub dynamic: &'a [Dynamic],
}

/// Renders the panorama seen from `view` (rows span the calibration's elevation range).
pub fn render_panorama(
    world: &World,
    calib: &Calibration,
    condition: Condition,
    day: &Day,
    view: &Viewpoint,
    rows: usize,
    columns: usize,
) -> RenderedPanorama {
    let mut light = Light::of(condition);
    if condition == Condition::Night {
        light.ambient = day.profile.night_ambient;
        // Window glass in the dark gives back the lit room, and the street lights show outside.
        let glass = day.profile.night_window;
        light.window = light.window.map(|w| w + glass);
    } else if condition == Condition::Cloudy {
        // The sun's windows are burnt out already.
        light.window = mul(light.window, day.profile.window_gain);
    }
    let shading = Shading {
        world,
        light,
        day,
        dynamic: view.dynamic,
    };
    let pose = &view.pose;
    let mut rgb = vec![[0.0f32; 3]; rows * columns];
    let mut dyn_mask = vec![false; rows * columns];
    let elevations = row_elevations(calib, rows);
    let tilted = view.tilt != [0.0; 2];
    let mut tans: Vec<f64> = elevations.iter().map(|e| e.tan()).collect();
    let mut hits = Vec::with_capacity(16);
    let mut all: Vec<Hit> = Vec::with_capacity(32);
    for c in 0..columns {
        let az = pose.heading + 2.0 * std::f64::consts::PI * c as f64 / columns as f64;
        let (dy, dx) = az.sin_cos();
        if tilted {
            // A tilted mirror looks higher on one side and lower on the other.
            let (sin, cos) = (2.0 * std::f64::consts::PI * c as f64 / columns as f64).sin_cos();
            let offset = view.tilt[0] * cos + view.tilt[1] * sin;
            for (t, e) in tans.iter_mut().zip(&elevations) {
                *t = (e + offset).tan();
            }
        }
        shading.column_hits(pose, dx, dy, &mut hits, &mut all);
        let here_room = world.cell_at(pose.x, pose.y).room;
        for (j, &t) in tans.iter().enumerate() {
            // How far along the ray the floor (looking down) or the ceiling (up) is met.
            let d_fc = if t < 0.0 {
                CAMERA_HEIGHT / -t
            } else if t > 0.0 {
                (f64::from(CEILING) - CAMERA_HEIGHT) / t
            } else {
                f64::INFINITY
            };
            let mut out = None;
            let mut fc_room = here_room;
            for h in &all {
                if d_fc <= h.near {
                    break;
                }
                fc_room = h.room;
                if let Some(seen) = shading.surface(h, pose, dx, dy, t) {
                    out = Some(seen);
                    break;
                }
            }
            rgb[j * columns + c] = match out {
                Some((color, dynamic)) => {
                    dyn_mask[j * columns + c] = dynamic;
                    color
                }
                None => {
                    let floor = shading.floor_or_ceiling(pose, dx, dy, d_fc, t, fc_room);
                    if t < 0.0 {
                        let glint = shading.lamp_glint(pose, dx, dy, d_fc, t, &all);
                        floor.map(|v| v + glint)
                    } else {
                        floor
                    }
                }
            };
        }
    }
    let gamma = shading.light.gamma;
    if gamma != 1.0 {
        for p in &mut rgb {
            for v in p.iter_mut() {
                *v = v.max(0.0).powf(gamma);
            }
        }
    }
    RenderedPanorama {
        rows,
        columns,
        rgb,
        dynamic: dyn_mask,
    }
}

/// The elevation (rad) of each panorama row's centre, from the outer ring edge inwards.
fn row_elevations(calib: &Calibration, rows: usize) -> Vec<f64> {
    (0..rows)
        .map(|j| {
            let t = (j as f64 + 0.5) / rows as f64;
            let elev = calib.elevation_outer_deg
                + t * (calib.elevation_inner_deg - calib.elevation_outer_deg);
            elev.to_radians()
        })
        .collect()
}

/// A ceiling lamp's half-length and half-width, m: the lamps drawn on the ceiling and their
/// glints on the floor are the same panels.
const LAMP_HALF: [f64; 2] = [0.6, 0.17];

/// Heights of a window's glass, m, inside its frame: what the wall shows as the view and what a
/// floor gives back of it.
const WINDOW_GLASS: std::ops::Range<f64> = 0.94..2.26;

/// What a window gives back off a hard floor, as a share of its light in the image: the image
/// burns out windows and lamps alike, but an overcast view through a window is dimmer than a lamp
/// (r28 in docs/twin.md: a fifth of the window's image, a third of a lamp's glint; at 1.8x the
/// lamps' glint the night's misses land far again, r28l).
const WINDOW_GLINT: f32 = 0.2;

/// What colours a ray: the world, its light now, the day's profile and what moves.
struct Shading<'a> {
    world: &'a World,
    light: Light,
    day: &'a Day<'a>,
    dynamic: &'a [Dynamic],
}

impl Shading<'_> {
    /// Every face the ray from `pose` along (dx, dy) crosses, walls, furniture and moving
    /// objects alike, nearest first, into `all` (`hits` is the walls' scratch space).
    fn column_hits(&self, pose: &Pose2, dx: f64, dy: f64, hits: &mut Vec<Hit>, all: &mut Vec<Hit>) {
        cast(self.world, pose.x, pose.y, dx, dy, hits);
        all.clear();
        all.extend_from_slice(hits);
        for (k, d) in self.dynamic.iter().enumerate() {
            // Ray-circle intersection for the upright cylinder.
            let (fx, fy) = (pose.x - d.x, pose.y - d.y);
            let b = fx * dx + fy * dy;
            let cc = fx * fx + fy * fy - d.radius * d.radius;
            let disc = b * b - cc;
            if disc <= 0.0 || cc <= 0.0 {
                continue;
            }
            let s = disc.sqrt();
            let (near, far) = (-b - s, -b + s);
            if near > 0.05 {
                let ang = (fy + near * dy).atan2(fx + near * dx);
                let room = self.world.cell_at(d.x, d.y).room;
                all.push(Hit {
                    near,
                    far,
                    kind: HitKind::Dynamic(k),
                    u: ang * d.radius,
                    x_face: false,
                    room,
                });
            }
        }
        all.sort_by(|a, b| a.near.total_cmp(&b.near));
    }

    /// The colour where a ray of slope `t` meets hit `h` (its front, or its top when looking
    /// down onto it), and whether that is a moving object; None when the ray passes over it.
    fn surface(&self, h: &Hit, pose: &Pose2, dx: f64, dy: f64, t: f64) -> Option<([f32; 3], bool)> {
        let (world, light, day, dynamic) = (self.world, &self.light, self.day, self.dynamic);
        let hc = CAMERA_HEIGHT;
        let z0 = hc + h.near * t;
        let (top_h, top_d) = match h.kind {
            HitKind::Wall { .. } => (f64::from(CEILING), f64::NAN),
            HitKind::Furniture { cell } => {
                (f64::from(cell.height), (hc - f64::from(cell.height)) / -t)
            }
            HitKind::Dynamic(k) => (
                f64::from(dynamic[k].height),
                (hc - f64::from(dynamic[k].height)) / -t,
            ),
        };
        let (front, top) = if z0 <= top_h {
            (true, false)
        } else if t < 0.0 && top_d <= h.far {
            (false, true)
        } else {
            (false, false)
        };
        if !front && !top {
            return None;
        }
        let dist = if front { h.near } else { top_d };
        let (px, py, pz) = (
            pose.x + dx * dist,
            pose.y + dy * dist,
            if front { z0 } else { top_h },
        );
        let room = world.rooms.get(h.room as usize);
        let style = room.map_or(Style::Generic, |r| r.style);
        let keep = day.profile.room_tint;
        let tint = room.map_or([1.0; 3], |r| {
            if keep == 1.0 {
                r.tint
            } else {
                r.tint.map(|t| 1.0 + (t - 1.0) * keep)
            }
        });
        let shade = if front && h.x_face { 0.88 } else { 1.0 };
        // Light a face from the floor cell just in front of it (whose room and lamps apply).
        let back = if front { 0.03 } else { 0.0 };
        let e = illumination(
            world,
            light,
            day,
            h.room,
            px - dx * back,
            py - dy * back,
            pz,
            top,
        );
        let color = match h.kind {
            HitKind::Wall { window, .. } => {
                let u = h.u;
                let frame = wrap01((u / 0.65) as f32) < 0.07 || !WINDOW_GLASS.contains(&pz);
                if window && (0.9..2.3).contains(&pz) && !frame {
                    // The view outside: sky above, a darker band of trees and buildings below.
                    let outside =
                        if pz > 1.5 + 0.3 * f64::from(value_noise(u as f32 * 1.5, 0.0, 21)) {
                            1.0
                        } else {
                            0.55
                        };
                    mul(light.window, outside)
                } else {
                    mul(
                        tinted(wall_albedo(day, light, style, h.room, u, pz as f32), tint),
                        e * shade,
                    )
                }
            }
            HitKind::Furniture { cell } => {
                let u = if front { h.u } else { px + py };
                let albedo = mul(
                    furniture_albedo(cell.furniture, u, pz as f32, top),
                    static_detail(day.profile.detail, u as f32, pz as f32, 37),
                );
                mul(albedo, e * shade)
            }
            HitKind::Dynamic(k) => {
                return Some((mul(dynamic_albedo(&dynamic[k], pz as f32, top), e), true));
            }
        };
        Some((color, false))
    }

    /// The ceiling lamps (or a window) a hard floor gives back where the ray meets it `d_fc`
    /// along: the ray reflected rises as steeply as it fell, so it meets the ceiling `CEILING /
    /// -t` further on, unless a wall or furniture stands between (a window's glass gives back
    /// [`WINDOW_GLINT`] of its light). Glossy, not a mirror: the lamp's edge is soft.
    fn lamp_glint(&self, pose: &Pose2, dx: f64, dy: f64, d_fc: f64, t: f64, all: &[Hit]) -> f32 {
        let (world, day) = (self.world, self.day);
        let gloss = day.profile.floor_gloss;
        if gloss <= 0.0 {
            return 0.0;
        }
        let floor_cell = world.cell_at(pose.x + dx * d_fc, pose.y + dy * d_fc);
        let Some(room) = world.rooms.get(floor_cell.room as usize) else {
            return 0.0;
        };
        if !room.style.hard_floor() || floor_cell.kind != Kind::Free {
            return 0.0;
        }
        let rise = f64::from(CEILING) / -t;
        let d_ref = d_fc + rise;
        for h in all {
            if h.near <= d_fc {
                continue;
            }
            if h.near >= d_ref {
                break;
            }
            let z = (h.near - d_fc) * -t;
            if let HitKind::Wall { window: true } = h.kind {
                if WINDOW_GLASS.contains(&z) {
                    let w = self.light.window;
                    return WINDOW_GLINT * gloss * (w[0] + w[1] + w[2]) / 3.0;
                }
            }
            let top = match h.kind {
                HitKind::Wall { .. } => f64::INFINITY,
                HitKind::Furniture { cell } => f64::from(cell.height),
                HitKind::Dynamic(k) => f64::from(self.dynamic[k].height),
            };
            if z <= top {
                return 0.0;
            }
        }
        let (qx, qy) = (pose.x + dx * d_ref, pose.y + dy * d_ref);
        if !day.lamps_on(floor_cell.room) {
            return 0.0;
        }
        // The further the ceiling from the floor point, the softer the glint.
        let soft = 0.05 + 0.1 * rise;
        let mut best = 0.0f64;
        for l in &room.lamps {
            let ex = ((qx - l[0]).abs() - LAMP_HALF[0]).max(0.0) / soft;
            let ey = ((qy - l[1]).abs() - LAMP_HALF[1]).max(0.0) / soft;
            best = best.max((1.0 - (ex * ex + ey * ey).sqrt()).max(0.0));
        }
        gloss * self.light.lamp_glow * (best * best * (3.0 - 2.0 * best)) as f32
    }

    /// The floor (looking down) or the ceiling with its lamps and tile grid, `d_fc` along the
    /// ray; `fc_room` is the room of the last face passed, for points inside furniture or walls.
    fn floor_or_ceiling(
        &self,
        pose: &Pose2,
        dx: f64,
        dy: f64,
        d_fc: f64,
        t: f64,
        fc_room: u8,
    ) -> [f32; 3] {
        let (world, light, day) = (self.world, &self.light, self.day);
        let (px, py) = (pose.x + dx * d_fc, pose.y + dy * d_fc);
        let cell = world.cell_at(px, py);
        let room_id = if cell.kind == Kind::Free {
            cell.room
        } else {
            fc_room
        };
        let room = world.rooms.get(room_id as usize);
        let style = room.map_or(Style::Generic, |r| r.style);
        if t < 0.0 {
            let e = illumination(world, light, day, room_id, px, py, 0.0, true);
            let k = day.profile.style_contrast;
            let floor = if k == 1.0 {
                floor_albedo(style, px, py)
            } else {
                let common = mul(
                    BUILDING_FLOOR,
                    0.9 + 0.1 * value_noise(px as f32 * 5.0, py as f32 * 5.0, 3),
                );
                blend(common, floor_albedo(style, px, py), k)
            };
            return mul(floor, e);
        }
        let lamp = room.is_some_and(|r| {
            r.lamps
                .iter()
                .any(|l| (px - l[0]).abs() < LAMP_HALF[0] && (py - l[1]).abs() < LAMP_HALF[1])
        });
        if lamp && day.lamps_on(room_id) {
            return [light.lamp_glow; 3];
        }
        let grid = wrap01((px / 0.6) as f32) < 0.03 || wrap01((py / 0.6) as f32) < 0.03;
        let e = illumination(
            world,
            light,
            day,
            room_id,
            px,
            py,
            f64::from(CEILING),
            false,
        );
        mul(
            if grid {
                [0.62, 0.62, 0.62]
            } else {
                [0.86, 0.86, 0.84]
            },
            e,
        )
    }
}

/// Circular box blur along each row: the smear of a panorama while the robot turns.
pub fn rotation_blur(p: &mut RenderedPanorama, width_columns: f64) {
    let k = width_columns.round() as usize;
    if k < 2 {
        return;
    }
    let w = p.columns;
    let mut row = vec![[0.0f32; 3]; w];
    for r in 0..p.rows {
        let src = &p.rgb[r * w..(r + 1) * w];
        let mut acc = [0.0f32; 3];
        for i in 0..k {
            let v = src[(w + i - k / 2) % w];
            acc = [acc[0] + v[0], acc[1] + v[1], acc[2] + v[2]];
        }
        for (c, out) in row.iter_mut().enumerate() {
            *out = mul(acc, 1.0 / k as f32);
            let add = src[(c + k - k / 2) % w];
            let sub = src[(w + c - k / 2) % w];
            acc = [
                acc[0] + add[0] - sub[0],
                acc[1] + add[1] - sub[1],
                acc[2] + add[2] - sub[2],
            ];
        }
        p.rgb[r * w..(r + 1) * w].copy_from_slice(&row);
    }
}

/// Where each image pixel samples the panorama (column, row), or None off the mirror ring.
pub struct OmniLookup {
    taps: Vec<Option<(f32, f32)>>,
    radius_fraction: Vec<f32>,
}

impl OmniLookup {
    pub fn new(calib: &Calibration, rows: usize, columns: usize) -> Self {
        let (w, h) = (calib.width as usize, calib.height as usize);
        let mut taps = Vec::with_capacity(w * h);
        let mut radius_fraction = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let r = (px - calib.center_x).hypot(py - calib.center_y);
                // A 360-degree camera has no mirror to vignette.
                radius_fraction.push(if calib.camera == crate::cold::CameraModel::Equirect {
                    0.0
                } else {
                    ((r - calib.inner_radius) / (calib.outer_radius - calib.inner_radius)) as f32
                });
                taps.push(image_to_direction(calib, px, py).map(|(az, elev)| {
                    let col = az / (2.0 * std::f64::consts::PI) * columns as f64;
                    let row = (calib.elevation_outer_deg - elev)
                        / (calib.elevation_outer_deg - calib.elevation_inner_deg)
                        * rows as f64
                        - 0.5;
                    (col as f32, row.clamp(0.0, rows as f64 - 1.0) as f32)
                }));
            }
        }
        Self {
            taps,
            radius_fraction,
        }
    }
}

/// Maps the panorama onto the mirror ring; returns linear RGB per pixel and the dynamic mask.
pub fn to_omni(p: &RenderedPanorama, lut: &OmniLookup) -> (Vec<[f32; 3]>, Vec<bool>) {
    let w = p.columns;
    let mut rgb = Vec::with_capacity(lut.taps.len());
    let mut mask = Vec::with_capacity(lut.taps.len());
    for (k, tap) in lut.taps.iter().enumerate() {
        match tap {
            Some((col, row)) => {
                // Both are non-negative here, so truncation is floor.
                let (c0, r0) = (*col as usize, *row as usize);
                let (fc, fr) = (col - c0 as f32, row - r0 as f32);
                let c0 = c0 % w;
                let c1 = (c0 + 1) % w;
                let r1 = (r0 + 1).min(p.rows - 1);
                let g = |r: usize, c: usize| p.rgb[r * w + c];
                let (a, b, c, d) = (g(r0, c0), g(r0, c1), g(r1, c0), g(r1, c1));
                let mut v = [0.0f32; 3];
                for ch in 0..3 {
                    let top = a[ch] + (b[ch] - a[ch]) * fc;
                    let bottom = c[ch] + (d[ch] - c[ch]) * fc;
                    v[ch] = top + (bottom - top) * fr;
                }
                // Mirror vignetting: the outer ring is a little darker.
                let f = lut.radius_fraction[k];
                rgb.push(mul(v, 1.0 - 0.18 * f * f));
                mask.push(
                    p.dynamic[r0 * w + c0]
                        || p.dynamic[r0 * w + c1]
                        || p.dynamic[r1 * w + c0]
                        || p.dynamic[r1 * w + c1],
                );
            }
            None => {
                let f = lut.radius_fraction[k];
                // The robot's mount hides the centre; outside the mirror the image is black.
                let v = if f < 0.0 {
                    if f > -0.12 {
                        [0.05, 0.05, 0.06]
                    } else {
                        [0.22, 0.22, 0.24]
                    }
                } else {
                    [0.01, 0.01, 0.01]
                };
                rgb.push(v);
                mask.push(false);
            }
        }
    }
    (rgb, mask)
}

/// Sensor noise and 8-bit quantisation. Noise values come from a table of normal samples indexed by
/// the frame's random stream: a per-pixel Box-Muller would cost more than the whole render.
pub fn expose(
    rgb: &[[f32; 3]],
    width: u32,
    height: u32,
    sigma: f32,
    noise: Option<(&[f32], &mut Rng)>,
) -> RgbImage {
    let mut img = RgbImage::new(width, height);
    match noise {
        Some((table, rng)) if !table.is_empty() => {
            let mask = table.len().next_power_of_two() - 1;
            let mut bits = 0u64;
            let mut left = 0;
            for (k, px) in img.pixels_mut().enumerate() {
                let v = rgb[k];
                let mut out = [0u8; 3];
                for ch in 0..3 {
                    if left == 0 {
                        bits = rng.next_u64();
                        left = 5;
                    }
                    let n = table[(bits as usize & mask) % table.len()];
                    bits >>= 12;
                    left -= 1;
                    out[ch] = ((v[ch] + sigma * n).clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                }
                *px = image::Rgb(out);
            }
        }
        _ => {
            for (k, px) in img.pixels_mut().enumerate() {
                let v = rgb[k];
                *px = image::Rgb(v.map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8));
            }
        }
    }
    img
}

/// Mean luma of the mirror ring, what an auto-exposing camera meters (saturated pixels count as
/// white: the meter sees the sensor).
pub fn ring_mean(rgb: &[[f32; 3]], lut: &OmniLookup) -> f32 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (v, tap) in rgb.iter().zip(&lut.taps) {
        if tap.is_some() {
            sum += f64::from(luma(*v).clamp(0.0, 1.0));
            n += 1;
        }
    }
    (sum / n.max(1) as f64) as f32
}

/// Separable box blur of radius `radius` pixels (clamped at the borders), in place; twice gives a
/// tent, close enough to a lens's point spread.
pub fn box_blur(rgb: &mut [[f32; 3]], width: usize, height: usize, radius: usize, passes: usize) {
    if radius == 0 || width == 0 || height == 0 {
        return;
    }
    let norm = 1.0 / (2 * radius + 1) as f32;
    // One line in, one out, reused for every row and column.
    let mut line = vec![[0.0f32; 3]; width.max(height)];
    let mut out = line.clone();
    for _ in 0..passes {
        for y in 0..height {
            let row = &mut rgb[y * width..(y + 1) * width];
            line[..width].copy_from_slice(row);
            blur_line(&line[..width], radius, norm, &mut out);
            row.copy_from_slice(&out[..width]);
        }
        for x in 0..width {
            for y in 0..height {
                line[y] = rgb[y * width + x];
            }
            blur_line(&line[..height], radius, norm, &mut out);
            for y in 0..height {
                rgb[y * width + x] = out[y];
            }
        }
    }
}

fn blur_line(src: &[[f32; 3]], radius: usize, norm: f32, out: &mut [[f32; 3]]) {
    let n = src.len();
    let at = |i: isize| src[i.clamp(0, n as isize - 1) as usize];
    let r = radius as isize;
    let mut acc = [0.0f32; 3];
    for i in -r..=r {
        let v = at(i);
        acc = [acc[0] + v[0], acc[1] + v[1], acc[2] + v[2]];
    }
    for (i, o) in out.iter_mut().enumerate().take(n) {
        *o = mul(acc, norm);
        let (add, sub) = (at(i as isize + r + 1), at(i as isize - r));
        acc = [
            acc[0] + add[0] - sub[0],
            acc[1] + add[1] - sub[1],
            acc[2] + add[2] - sub[2],
        ];
    }
}

/// Blooming: the light above saturation spills into the pixels around it, `share` of it spread
/// over `radius` pixels (a lamp at night or a sunlit window floods its surroundings).
pub fn bloom(rgb: &mut [[f32; 3]], width: usize, height: usize, share: f32, radius: usize) {
    let mut excess: Vec<[f32; 3]> = rgb.iter().map(|v| v.map(|c| (c - 1.0).max(0.0))).collect();
    if excess.iter().all(|v| v.iter().all(|&c| c == 0.0)) {
        return;
    }
    box_blur(&mut excess, width, height, radius, 2);
    for (v, e) in rgb.iter_mut().zip(&excess) {
        // What spills is white: the excess of any channel bleeds into all of them.
        let spill = share * (e[0] + e[1] + e[2]) / 3.0;
        *v = v.map(|c| c + spill);
    }
}
