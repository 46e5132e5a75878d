//! Tracking a recording: appearance and odometry together, by Monte Carlo localization.
//!
//! Single-image localization forgets the last frame; a robot does not teleport. The tracker keeps a
//! belief over the robot's pose (x, y, heading) as weighted particles (Dellaert, Fox, Burgard and
//! Thrun, "Monte Carlo localization for mobile robots", 1999; for omnidirectional appearance,
//! Menegatti et al., "Image-based Monte Carlo localisation with omnidirectional images", 2004):
//!
//! - **motion**: each particle moves by the odometry between two frames, with the map's odometry
//!   noise (fitted on the training logs, [`crate::odometry`]) drawn per particle;
//! - **measurement**: the query's descriptor distance `d_i` to every map image gives a likelihood
//!   `l_i = exp(-(d_i - d_min) / tau)` per map image; a particle's weight is the kernel-weighted mean
//!   of `l_i` over the map images within a metre of it, times agreement with the heading the query
//!   would have at each (the map image's heading plus the heading signatures' column shift), mixed
//!   with a floor so that one misleading image cannot wipe out the truth;
//! - **recovery**: augmented MCL (Thrun, Burgard and Fox, *Probabilistic Robotics*, 8.3.5): short-
//!   and long-term averages of the measurement likelihood; when the short one falls below the long
//!   one (the appearance keeps disagreeing with the belief: a kidnapped robot, a gap in the log),
//!   particles are drawn afresh from the current image's likelihood, so the belief spreads out
//!   instead of locking on. Global localization starts the same way, from no prior.
//!
//! Particles over (x, y, heading) rather than a discrete filter over map places: the places carry
//! one heading each (the training run's), but a robot passes a place in any direction, so a place
//! filter would need a heading dimension too, and odometry between places a metre apart would be
//! quantised to the place spacing; particles keep the odometry's centimetres. Measured on the twin
//! (the README's tracking table) the particle filter reaches a median error below the 0.3 m place
//! spacing, which a place filter cannot.
//!
//! `smoothed` runs a second filter backwards in time (the odometry reversed) and reweights the
//! forward filter's particles at each frame by the backward filter's prediction there (the
//! two-filter smoother, Kitagawa 1996; Briers, Doucet and Maskell 2010): every estimate then uses
//! the whole recording, for offline batch work.

use std::fmt;
use std::str::FromStr;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::cold::{wrap_angle, Pose2};
use crate::compass;
use crate::map::Map;
use crate::odometry::{Motion, OdometryNoise};
use crate::params::{Checked, Validate};
use crate::query::Query;
use crate::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackMode {
    /// Each estimate from the frames up to it: what a robot can do online.
    Causal,
    /// Each estimate from the whole recording (forward-backward).
    Smoothed,
}

impl TrackMode {
    pub fn name(self) -> &'static str {
        match self {
            TrackMode::Causal => "causal",
            TrackMode::Smoothed => "smoothed",
        }
    }
}

impl fmt::Display for TrackMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What `--track` takes: `causal`, `smoothed`, `strict`, or a mode and `strict` joined by a comma
/// (`smoothed,strict`). `strict` refuses a log without odometry instead of tracking it with a
/// wide constant-position model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackSpec {
    pub mode: TrackMode,
    pub strict: bool,
}

impl FromStr for TrackSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let mut spec = TrackSpec {
            mode: TrackMode::Causal,
            strict: false,
        };
        let mut modes = 0;
        for word in s.split(',').map(str::trim) {
            match word {
                "causal" => {
                    spec.mode = TrackMode::Causal;
                    modes += 1;
                }
                "smoothed" => {
                    spec.mode = TrackMode::Smoothed;
                    modes += 1;
                }
                "strict" => spec.strict = true,
                _ => {
                    return Err(format!(
                        "{word:?}: expected causal, smoothed or strict (e.g. smoothed,strict)"
                    ))
                }
            }
        }
        if modes > 1 {
            return Err(format!("{s:?}: one of causal or smoothed"));
        }
        Ok(spec)
    }
}

/// Tracking parameters, unchecked until [`TrackParams::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackParams {
    pub mode: TrackMode,
    /// Refuse a log without odometry.
    pub strict: bool,
    pub particles: usize,
    /// The appearance likelihood's temperature `tau`, in units of the map's median distance
    /// between a map image's descriptor and its nearest neighbour's.
    pub temperature: f64,
    pub seed: u64,
}

/// Defaults measured on the twin (the README's tracking table; `bench --track --sweep`).
pub const DEFAULT_PARTICLES: usize = 1000;
pub const DEFAULT_TEMPERATURE: f64 = 0.7;

impl Default for TrackParams {
    fn default() -> Self {
        TrackParams {
            mode: TrackMode::Causal,
            strict: false,
            particles: DEFAULT_PARTICLES,
            temperature: DEFAULT_TEMPERATURE,
            seed: 1,
        }
    }
}

/// What is wrong with a [`TrackParams`] value (named as the parameter; the command line's flag
/// has the same name).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackParamsError {
    #[error("particles {0}: between 50 and 200000")]
    Particles(usize),
    #[error(
        "temperature {0}: a positive factor up to 100 (1 = the map's typical neighbour distance)"
    )]
    Temperature(f64),
}

impl TrackParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, TrackParamsError> {
        Checked::new(self)
    }
}

impl Validate for TrackParams {
    type Error = TrackParamsError;
    fn validate(&self) -> Result<(), TrackParamsError> {
        if !(50..=200_000).contains(&self.particles) {
            return Err(TrackParamsError::Particles(self.particles));
        }
        if !(self.temperature.is_finite() && self.temperature > 0.0 && self.temperature <= 100.0) {
            return Err(TrackParamsError::Temperature(self.temperature));
        }
        Ok(())
    }
}

/// Map images kept per observation (the most likely), and those of them given a heading.
const MAX_PLACES: usize = 64;
const HEADED_PLACES: usize = 16;
/// Map images less likely than this relative to the best are left out of an observation.
const LIKELIHOOD_FLOOR: f32 = 1e-3;
/// The spatial kernel between a particle and a map image (m): about the map's 0.3 m spacing.
const PLACE_SIGMA: f64 = 0.3;
const PLACE_RADIUS: f64 = 1.0;
/// Heading agreement: its kernel (rad), and the share of the weight it can take away (a compass
/// shift can be wrong, e.g. in a symmetric corridor).
const HEADING_SIGMA: f64 = 0.35;
const HEADING_SHARE: f64 = 0.6;
/// The measurement's floor: no single image can cut a particle's weight by more than ~1/FLOOR.
const OUTLIER_FLOOR: f64 = 0.05;
/// Between map images (a test path a metre off the training path) the appearance is that of the
/// map images around, through a wider kernel, blended in with the weight of about one map image at
/// 0.5 m; beyond WIDE_RADIUS of every map image only the floor is left (the map knows no place
/// there, and particles drifting through walls die out).
const UNMAPPED_WEIGHT: f64 = 0.25;
const WIDE_SIGMA: f64 = 0.7;
const WIDE_RADIUS: f64 = 2.0;
/// The odometry's fitted noise is multiplied by this in the motion model. The fit is the
/// training run's own error; another day's drift differs (measured with the drift doubled) and a
/// finite particle set needs spread to keep correcting the heading: 1 loses the track as
/// the drift outgrows the spread, 3 keeps a 7-10 cm median error and holds at twice the drift.
const MOTION_INFLATION: f64 = 3.0;
/// Augmented MCL's averaging rates of the measurement likelihood, the ratio of the fast to the
/// slow average below which particles are drawn afresh, and the most replaced in one step. Chosen
/// by measuring the trade-off (README): drawing earlier recovers from a kidnap sooner but at night
/// jumps to a similar-looking office on a few misleading images; at 0.5 a kidnap is recovered in
/// about 10 frames and night loses nothing to false jumps.
const ALPHA_SLOW: f64 = 0.02;
const ALPHA_FAST: f64 = 0.1;
const RECOVERY_RATIO: f64 = 0.5;
const MAX_INJECTED: f64 = 0.1;
/// The constant-position model for steps without odometry: speed and turn rate bounds (per
/// second) well above the robot's 0.3 m/s and 0.6 rad/s, never less than per-step minimums.
const WIDE_SPEED: f64 = 1.0;
const WIDE_TURN_RATE: f64 = 1.5;
/// The estimate: the densest cell (m), then mean shift within this radius (m); the confidence is
/// the belief's mass within it.
const MODE_CELL: f64 = 0.5;
const MODE_RADIUS: f64 = 1.0;
/// Particles kept per frame for the smoother's pairing and for the picture of the belief.
const KEPT: usize = 400;

/// One map image in an observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Place {
    pub image: u32,
    pub likelihood: f32,
    /// The query's heading were it taken at this map image (map frame, rad).
    pub heading: Option<f32>,
}

/// What one image says about where the robot is.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The most likely map images, most likely first.
    pub places: Vec<Place>,
    /// The map classifier's calibrated zone probabilities for this image.
    pub zones: Vec<f64>,
    /// Time to compute it (µs).
    pub micros: f64,
}

/// Map images in 1 m cells, for the neighbours of a point.
struct PlaceGrid {
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

const GRID_CELL: f64 = 1.0;

impl PlaceGrid {
    fn new(poses: &[Pose2]) -> PlaceGrid {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in poses {
            lo = [lo[0].min(p.x), lo[1].min(p.y)];
            hi = [hi[0].max(p.x), hi[1].max(p.y)];
        }
        if poses.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let nx = ((hi[0] - lo[0]) / GRID_CELL) as usize + 1;
        let ny = ((hi[1] - lo[1]) / GRID_CELL) as usize + 1;
        let mut cells = vec![Vec::new(); nx * ny];
        let mut grid = PlaceGrid {
            x0: lo[0],
            y0: lo[1],
            nx,
            ny,
            cells: Vec::new(),
        };
        for (i, p) in poses.iter().enumerate() {
            if let Some(c) = grid.cell(p.x, p.y) {
                cells[c.1 * nx + c.0].push(i as u32);
            }
        }
        grid.cells = cells;
        grid
    }

    fn cell(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let cx = ((x - self.x0) / GRID_CELL).floor();
        let cy = ((y - self.y0) / GRID_CELL).floor();
        (cx >= 0.0 && cy >= 0.0 && (cx as usize) < self.nx && (cy as usize) < self.ny)
            .then_some((cx as usize, cy as usize))
    }

    /// Map images in the cells within `rings` cells of (x, y).
    fn near(&self, x: f64, y: f64, rings: i64, out: &mut Vec<u32>) {
        out.clear();
        let cx = ((x - self.x0) / GRID_CELL).floor() as i64;
        let cy = ((y - self.y0) / GRID_CELL).floor() as i64;
        for gy in (cy - rings).max(0)..=(cy + rings).min(self.ny as i64 - 1) {
            for gx in (cx - rings).max(0)..=(cx + rings).min(self.nx as i64 - 1) {
                out.extend_from_slice(&self.cells[gy as usize * self.nx + gx as usize]);
            }
        }
    }

    /// The map image nearest to (x, y).
    fn nearest(&self, x: f64, y: f64, poses: &[Pose2]) -> usize {
        let mut found = Vec::new();
        let limit = self.nx.max(self.ny) as i64 + 1;
        let mut rings = 1;
        loop {
            self.near(x, y, rings, &mut found);
            if !found.is_empty() || rings > limit {
                break;
            }
            rings *= 2;
        }
        // Found in a ring of cells; one more ring makes sure nothing nearer lies just outside.
        self.near(x, y, rings + 1, &mut found);
        let d = |i: u32| {
            let p = poses[i as usize];
            (p.x - x).powi(2) + (p.y - y).powi(2)
        };
        found
            .iter()
            .copied()
            .min_by(|&a, &b| d(a).total_cmp(&d(b)).then(a.cmp(&b)))
            .map_or(0, |i| i as usize)
    }
}

/// The map side of the measurement model: turns queries into [`Observation`]s.
pub struct Appearance<'a> {
    map: &'a Map,
    /// Descriptor distance units per unit of likelihood exponent.
    pub tau: f64,
    /// The map's median nearest-neighbour descriptor distance (what `temperature` multiplies).
    pub neighbour_distance: f64,
    grid: PlaceGrid,
}

fn distance(a: &[f32], b: &[f32]) -> f32 {
    crate::search::squared_distance(a, b).sqrt()
}

impl<'a> Appearance<'a> {
    pub fn new(map: &'a Map, temperature: f64) -> Appearance<'a> {
        use rayon::prelude::*;
        let n = map.poses().len();
        // The median over at most 400 evenly spread map images: enough for a scale, and linear
        // rather than quadratic in the map's size.
        let step = n.div_ceil(400).max(1);
        // Made here, before the parallel loop (a first search inside it would make it there).
        let global = &map.search().global;
        let mut nn: Vec<f32> = (0..n)
            .step_by(step)
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&i| {
                let a = map.descriptors().row(i);
                if global.is_approximate() {
                    return global
                        .nearest(map.descriptors().view(), a, 2)
                        .into_iter()
                        .find(|(j, _)| *j != i)
                        .map_or(f32::INFINITY, |(_, d2)| d2.sqrt());
                }
                (0..n)
                    .filter(|&j| j != i)
                    .map(|j| distance(a, map.descriptors().row(j)))
                    .fold(f32::INFINITY, f32::min)
            })
            .filter(|d| d.is_finite())
            .collect();
        nn.sort_by(f32::total_cmp);
        let neighbour_distance = nn
            .get(nn.len() / 2)
            .map_or(0.1, |&d| f64::from(d).max(1e-6));
        Appearance {
            map,
            tau: temperature * neighbour_distance,
            neighbour_distance,
            grid: PlaceGrid::new(map.poses()),
        }
    }

    pub fn observe(&self, q: &Query) -> Observation {
        let t = Instant::now();
        let map = self.map;
        // Through the map's index the candidates are the nearest MAX_PLACES (all that can be
        // kept); exactly, every map image.
        let global = &map.search().global;
        let d: Vec<(usize, f32)> = if global.is_approximate() {
            global
                .nearest(map.descriptors().view(), &q.raw, MAX_PLACES)
                .into_iter()
                .map(|(i, d2)| (i, d2.sqrt()))
                .collect()
        } else {
            (0..map.poses().len())
                .map(|i| (i, distance(&q.raw, map.descriptors().row(i))))
                .collect()
        };
        let best = d.iter().map(|p| p.1).fold(f32::INFINITY, f32::min);
        let mut places: Vec<Place> = d
            .iter()
            .filter_map(|&(i, di)| {
                let l = (-(f64::from(di - best)) / self.tau).exp() as f32;
                (l >= LIKELIHOOD_FLOOR).then_some(Place {
                    image: i as u32,
                    likelihood: l,
                    heading: None,
                })
            })
            .collect();
        places.sort_by(|a, b| {
            b.likelihood
                .total_cmp(&a.likelihood)
                .then(a.image.cmp(&b.image))
        });
        places.truncate(MAX_PLACES);
        if let (Some(sigs), Some(qs)) = (map.signatures(), q.signature.as_ref()) {
            for p in places.iter_mut().take(HEADED_PLACES) {
                let i = p.image as usize;
                let m = &sigs[i * compass::SIGNATURE_LEN..(i + 1) * compass::SIGNATURE_LEN];
                let shift = compass::shift_to_radians(compass::heading_shift(qs, m));
                p.heading = Some(wrap_angle(map.poses()[i].heading + shift) as f32);
            }
        }
        let x = map.standardiser().apply(&q.raw);
        let zones = map.rough().probabilities(&q.raw, &x);
        Observation {
            places,
            zones,
            micros: t.elapsed().as_secs_f64() * 1e6,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

/// The motion between two consecutive frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The odometry's motion; `None` where the log has none for these frames.
    pub odometry: Option<Motion>,
    /// Seconds between the frames.
    pub seconds: f64,
}

/// The belief at one frame, for pictures: particles resampled to equal weight.
#[derive(Debug, Clone, PartialEq)]
pub struct Belief {
    pub points: Vec<[f32; 2]>,
}

/// The tracker's answer at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracked {
    pub pose: Pose2,
    /// The belief's mass within 1 m of `pose`.
    pub confidence: f64,
    /// The zone holding the most belief, and its map image nearest to `pose`.
    pub zone: usize,
    pub map_image: usize,
    /// Particles drawn afresh from the image at this frame (augmented MCL's recovery).
    pub injected: usize,
    pub belief: Belief,
    /// The filter's time at this frame (µs), both passes for `smoothed`.
    pub micros: f64,
}

struct Filter<'a> {
    map: &'a Map,
    grid: &'a PlaceGrid,
    noise: Option<&'a OdometryNoise>,
    rng: Rng,
    particles: Vec<Particle>,
    weights: Vec<f64>,
    w_slow: f64,
    w_fast: f64,
    updates: usize,
    /// Running backwards in time (the smoother's second pass): each step's motion is inverted.
    backwards: bool,
    likelihood: Vec<f32>,
    heading: Vec<f32>,
    scratch: Vec<u32>,
}

impl<'a> Filter<'a> {
    fn new(
        map: &'a Map,
        grid: &'a PlaceGrid,
        noise: Option<&'a OdometryNoise>,
        seed: u64,
        n: usize,
    ) -> Filter<'a> {
        Filter {
            map,
            grid,
            noise,
            rng: Rng::keyed(&[seed, 0x7AC4]),
            particles: Vec::with_capacity(n),
            weights: vec![1.0 / n as f64; n],
            w_slow: 0.0,
            w_fast: 0.0,
            updates: 0,
            backwards: false,
            likelihood: vec![0.0; map.poses().len()],
            heading: vec![f32::NAN; map.poses().len()],
            scratch: Vec::new(),
        }
    }

    /// A particle drawn from one image's likelihood over the map.
    fn drawn_from(&mut self, obs: &Observation) -> Particle {
        let total: f64 = obs.places.iter().map(|p| f64::from(p.likelihood)).sum();
        let mut u = self.rng.uniform() * total;
        let mut pick = obs.places[0];
        for p in &obs.places {
            u -= f64::from(p.likelihood);
            if u <= 0.0 {
                pick = *p;
                break;
            }
        }
        let at = self.map.poses()[pick.image as usize];
        Particle {
            x: at.x + PLACE_SIGMA * self.rng.normal(),
            y: at.y + PLACE_SIGMA * self.rng.normal(),
            heading: match pick.heading {
                Some(h) => wrap_angle(f64::from(h) + 0.15 * self.rng.normal()),
                None => self.rng.range(-std::f64::consts::PI, std::f64::consts::PI),
            },
        }
    }

    /// A particle anywhere on the map, any heading.
    fn anywhere(&mut self) -> Particle {
        let n = self.map.poses().len();
        let at = self.map.poses()[((self.rng.uniform() * n as f64) as usize).min(n - 1)];
        Particle {
            x: at.x + PLACE_SIGMA * self.rng.normal(),
            y: at.y + PLACE_SIGMA * self.rng.normal(),
            heading: self.rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        }
    }

    /// Global localization from no prior: half the particles from the first image, half anywhere.
    fn start(&mut self, n: usize, obs: &Observation) {
        self.particles.clear();
        for k in 0..n {
            let p = if k % 2 == 0 {
                self.drawn_from(obs)
            } else {
                self.anywhere()
            };
            self.particles.push(p);
        }
        self.weights = vec![1.0 / n as f64; n];
    }

    fn predict(&mut self, step: &Step) {
        let dt = step.seconds.max(0.05);
        for k in 0..self.particles.len() {
            let p = self.particles[k];
            let forward_motion = match (step.odometry, self.noise) {
                (Some(m), Some(noise)) => {
                    let m = noise.systematic.correct(&m);
                    let s = noise.sigmas(&m);
                    let s = Motion {
                        forward: s.forward * MOTION_INFLATION,
                        side: s.side * MOTION_INFLATION,
                        turn: s.turn * MOTION_INFLATION,
                    };
                    Motion {
                        forward: m.forward + s.forward * self.rng.normal(),
                        side: m.side + s.side * self.rng.normal(),
                        turn: m.turn + s.turn * self.rng.normal(),
                    }
                }
                _ => {
                    let sp = (WIDE_SPEED * dt).max(0.1);
                    Motion {
                        forward: sp * self.rng.normal(),
                        side: sp * self.rng.normal(),
                        turn: (WIDE_TURN_RATE * dt).max(0.2) * self.rng.normal(),
                    }
                }
            };
            let moved = if self.backwards {
                let origin = Pose2 {
                    x: 0.0,
                    y: 0.0,
                    heading: 0.0,
                };
                Motion::between(&forward_motion.apply(&origin), &origin)
            } else {
                forward_motion
            };
            let q = moved.apply(&Pose2 {
                x: p.x,
                y: p.y,
                heading: p.heading,
            });
            self.particles[k] = Particle {
                x: q.x,
                y: q.y,
                heading: q.heading,
            };
        }
    }

    /// The measurement likelihood of one particle, in [OUTLIER_FLOOR, 1].
    fn measure(&mut self, p: &Particle) -> f64 {
        let mut near = std::mem::take(&mut self.scratch);
        self.grid
            .near(p.x, p.y, (WIDE_RADIUS / GRID_CELL).ceil() as i64, &mut near);
        let (mut num, mut den, mut wide_num, mut wide_den) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for &i in &near {
            let at = self.map.poses()[i as usize];
            let r2 = (at.x - p.x).powi(2) + (at.y - p.y).powi(2);
            if r2 > WIDE_RADIUS * WIDE_RADIUS {
                continue;
            }
            let narrow = if r2 <= PLACE_RADIUS * PLACE_RADIUS {
                (-r2 / (2.0 * PLACE_SIGMA * PLACE_SIGMA)).exp()
            } else {
                0.0
            };
            let wide = (-r2 / (2.0 * WIDE_SIGMA * WIDE_SIGMA)).exp();
            den += narrow;
            wide_den += wide;
            let l = f64::from(self.likelihood[i as usize]);
            if l > 0.0 {
                let h = self.heading[i as usize];
                let agree = if h.is_nan() {
                    1.0
                } else {
                    let dh = wrap_angle(p.heading - f64::from(h));
                    1.0 - HEADING_SHARE
                        + HEADING_SHARE * (-dh * dh / (2.0 * HEADING_SIGMA * HEADING_SIGMA)).exp()
                };
                num += narrow * l * agree;
                wide_num += wide * l * agree;
            }
        }
        self.scratch = near;
        // Between map images the appearance is that of the map images around, seen through a
        // wider kernel; off the map (nothing within WIDE_RADIUS) only the floor is left: the
        // map knows of no place there.
        let around = if wide_den > 1e-6 {
            wide_num / wide_den
        } else {
            0.0
        };
        let appearance = (num + UNMAPPED_WEIGHT * around) / (den + UNMAPPED_WEIGHT);
        OUTLIER_FLOOR + (1.0 - OUTLIER_FLOOR) * appearance.min(1.0)
    }

    /// Weighs the particles by `obs`, then resamples (with recovery particles when the image
    /// keeps disagreeing). Returns the number of particles drawn afresh.
    fn update(&mut self, obs: &Observation, first: bool) -> usize {
        for p in &obs.places {
            self.likelihood[p.image as usize] = p.likelihood;
            self.heading[p.image as usize] = p.heading.unwrap_or(f32::NAN);
        }
        let mut marginal = 0.0;
        for k in 0..self.particles.len() {
            let p = self.particles[k];
            let m = self.measure(&p);
            marginal += self.weights[k] * m;
            self.weights[k] *= m;
        }
        for p in &obs.places {
            self.likelihood[p.image as usize] = 0.0;
            self.heading[p.image as usize] = f32::NAN;
        }
        let total: f64 = self.weights.iter().sum();
        let n = self.particles.len();
        if total.is_finite() && total > 0.0 {
            self.weights.iter_mut().for_each(|w| *w /= total);
        } else {
            self.weights = vec![1.0 / n as f64; n];
        }
        // Running means until the averages have seen 1 / alpha frames, so that neither starts
        // biased towards the first frame (from no prior its likelihood is low).
        self.updates = if first { 1 } else { self.updates + 1 };
        let rate = |alpha: f64| alpha.max(1.0 / self.updates as f64);
        if first {
            self.w_slow = marginal;
            self.w_fast = marginal;
        } else {
            self.w_slow += rate(ALPHA_SLOW) * (marginal - self.w_slow);
            self.w_fast += rate(ALPHA_FAST) * (marginal - self.w_fast);
        }
        let inject_share = if self.w_slow > 0.0 {
            ((RECOVERY_RATIO - self.w_fast / self.w_slow) / RECOVERY_RATIO).clamp(0.0, MAX_INJECTED)
        } else {
            0.0
        };
        let injected = (inject_share * n as f64).round() as usize;
        let ess = 1.0 / self.weights.iter().map(|w| w * w).sum::<f64>();
        if ess < n as f64 / 2.0 || injected > 0 {
            let offset = self.rng.uniform();
            let mut kept = resample(&self.particles, &self.weights, n - injected, offset);
            for _ in 0..injected {
                let p = self.drawn_from(obs);
                kept.push(p);
            }
            self.particles = kept;
            self.weights = vec![1.0 / n as f64; n];
        }
        injected
    }
}

/// Systematic resampling: `m` particles, each drawn with probability equal to its weight.
fn resample(particles: &[Particle], weights: &[f64], m: usize, offset: f64) -> Vec<Particle> {
    let mut out = Vec::with_capacity(m + particles.len() / 4);
    if m == 0 || particles.is_empty() {
        return out;
    }
    let mut cumulative = weights[0];
    let mut i = 0;
    for k in 0..m {
        let u = (k as f64 + offset) / m as f64;
        while u > cumulative && i + 1 < particles.len() {
            i += 1;
            cumulative += weights[i];
        }
        out.push(particles[i]);
    }
    out
}

/// The densest place of a weighted particle set: the heaviest 0.5 m cell, then mean shift within
/// 1 m, the heading by circular mean there. Returns the pose and the mass within 1 m of it.
fn mode(particles: &[Particle], weights: &[f64]) -> (Pose2, f64) {
    let mut cells: Vec<((i64, i64), f64)> = particles
        .iter()
        .zip(weights)
        .map(|(p, &w)| {
            (
                (
                    (p.x / MODE_CELL).floor() as i64,
                    (p.y / MODE_CELL).floor() as i64,
                ),
                w,
            )
        })
        .collect();
    cells.sort_by_key(|c| c.0);
    let mut best = ((0i64, 0i64), f64::MIN);
    let mut k = 0;
    while k < cells.len() {
        let key = cells[k].0;
        let mut sum = 0.0;
        while k < cells.len() && cells[k].0 == key {
            sum += cells[k].1;
            k += 1;
        }
        if sum > best.1 {
            best = (key, sum);
        }
    }
    let (mut cx, mut cy) = (
        (best.0 .0 as f64 + 0.5) * MODE_CELL,
        (best.0 .1 as f64 + 0.5) * MODE_CELL,
    );
    let within = |cx: f64, cy: f64, p: &Particle| {
        (p.x - cx).powi(2) + (p.y - cy).powi(2) <= MODE_RADIUS * MODE_RADIUS
    };
    for _ in 0..3 {
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for (p, &w) in particles.iter().zip(weights) {
            if within(cx, cy, p) {
                sx += w * p.x;
                sy += w * p.y;
                sw += w;
            }
        }
        if sw <= 0.0 {
            break;
        }
        (cx, cy) = (sx / sw, sy / sw);
    }
    let (mut hs, mut hc, mut mass) = (0.0, 0.0, 0.0);
    for (p, &w) in particles.iter().zip(weights) {
        if within(cx, cy, p) {
            hs += w * p.heading.sin();
            hc += w * p.heading.cos();
            mass += w;
        }
    }
    let total: f64 = weights.iter().sum();
    (
        Pose2 {
            x: cx,
            y: cy,
            heading: hs.atan2(hc),
        },
        if total > 0.0 { mass / total } else { 0.0 },
    )
}

/// The estimate of a weighted particle set, zone first as the two-layer map works: the zone
/// holding the most belief (each particle counted in the zone of its nearest map image), then the
/// densest place among that zone's particles ([`mode`]). It lands on the map image within 1 m of
/// that place which the frame's image matches best (at a doorway the appearance, as in
/// single-image retrieval, tells which side the robot sees; a belief a few centimetres off would
/// otherwise land in the next room), else on the zone's nearest. The estimate's zone and room are
/// that image's. The confidence is the whole belief's mass within 1 m of the estimate.
fn answer(
    particles: &[Particle],
    weights: &[f64],
    map: &Map,
    grid: &PlaceGrid,
    obs: &Observation,
) -> Answer {
    let zones = map.zones().names.len().max(1);
    let mut mass = vec![0.0f64; zones];
    let zone_of: Vec<usize> = particles
        .iter()
        .map(|p| map.zones().assignment[grid.nearest(p.x, p.y, map.poses())])
        .collect();
    for (z, w) in zone_of.iter().zip(weights) {
        mass[*z] += w;
    }
    let zone = (0..zones)
        .max_by(|&a, &b| mass[a].total_cmp(&mass[b]).then(b.cmp(&a)))
        .unwrap_or(0);
    let in_zone: Vec<f64> = weights
        .iter()
        .zip(&zone_of)
        .map(|(w, z)| if *z == zone { *w } else { 0.0 })
        .collect();
    let (pose, _) = mode(particles, &in_zone);
    let total: f64 = weights.iter().sum();
    let near: f64 = particles
        .iter()
        .zip(weights)
        .filter(|(p, _)| {
            (p.x - pose.x).powi(2) + (p.y - pose.y).powi(2) <= MODE_RADIUS * MODE_RADIUS
        })
        .map(|(_, w)| w)
        .sum();
    let d = |i: usize| (map.poses()[i].x - pose.x).powi(2) + (map.poses()[i].y - pose.y).powi(2);
    let best_match = obs
        .places
        .iter()
        .filter(|p| d(p.image as usize) <= MODE_RADIUS * MODE_RADIUS)
        .map(|p| {
            let i = p.image as usize;
            let zone_p = obs
                .zones
                .get(map.zones().assignment[i])
                .copied()
                .unwrap_or(1.0);
            (i, f64::from(p.likelihood) * zone_p)
        })
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i);
    let map_image = best_match.unwrap_or_else(|| {
        map.members()[zone]
            .iter()
            .copied()
            .min_by(|&a, &b| d(a).total_cmp(&d(b)))
            .unwrap_or_else(|| grid.nearest(pose.x, pose.y, map.poses()))
    });
    Answer {
        pose,
        confidence: if total > 0.0 { near / total } else { 0.0 },
        zone: map.zones().assignment[map_image],
        map_image,
    }
}

struct Answer {
    pose: Pose2,
    confidence: f64,
    zone: usize,
    map_image: usize,
}

fn belief_of(particles: &[Particle]) -> Belief {
    Belief {
        points: particles.iter().map(|p| [p.x as f32, p.y as f32]).collect(),
    }
}

/// One pass of the filter over `observations` (steps[k] leads from frame k to k + 1). For each
/// frame: the posterior resampled to [`KEPT`] particles, the prior (before the frame's image)
/// likewise, the injected count and the time.
struct Pass {
    /// The estimate from the whole particle set.
    answers: Vec<Answer>,
    posterior: Vec<Vec<Particle>>,
    prior: Vec<Vec<Particle>>,
    injected: Vec<usize>,
    micros: Vec<f64>,
}

#[allow(
    clippy::too_many_arguments,
    reason = "one filter pass's inputs; issue 22 gathers them"
)]
fn run_pass<'a>(
    map: &'a Map,
    grid: &'a PlaceGrid,
    noise: Option<&'a OdometryNoise>,
    params: &TrackParams,
    observations: &[&Observation],
    steps: &[Step],
    salt: u64,
    backwards: bool,
) -> Pass {
    let n = params.particles;
    let mut f = Filter::new(map, grid, noise, params.seed ^ salt, n);
    f.backwards = backwards;
    let mut pass = Pass {
        answers: Vec::with_capacity(observations.len()),
        posterior: Vec::with_capacity(observations.len()),
        prior: Vec::with_capacity(observations.len()),
        injected: Vec::with_capacity(observations.len()),
        micros: Vec::with_capacity(observations.len()),
    };
    for (k, obs) in observations.iter().enumerate() {
        let t = Instant::now();
        if k == 0 {
            f.start(n, obs);
        } else {
            f.predict(&steps[k - 1]);
        }
        let kept = |f: &Filter| resample(&f.particles, &f.weights, KEPT.min(n), 0.5);
        pass.prior.push(kept(&f));
        let injected = f.update(obs, k == 0);
        pass.answers
            .push(answer(&f.particles, &f.weights, map, grid, obs));
        pass.posterior.push(kept(&f));
        pass.injected.push(injected);
        pass.micros.push(t.elapsed().as_secs_f64() * 1e6);
    }
    pass
}

/// Tracks one recording: `observations[k]` is frame k's image, `steps[k]` the motion from frame k
/// to k + 1 (so one fewer than observations). `noise` is the map's odometry noise (steps whose
/// odometry is `None`, or all steps without `noise`, use the wide constant-position model).
pub fn track(
    map: &Map,
    appearance: &Appearance,
    noise: Option<&OdometryNoise>,
    params: &Checked<TrackParams>,
    observations: &[Observation],
    steps: &[Step],
) -> Vec<Tracked> {
    let n = observations.len();
    if n == 0 || map.poses().is_empty() {
        return Vec::new();
    }
    let grid = &appearance.grid;
    let forward: Vec<&Observation> = observations.iter().collect();
    let fwd = run_pass(map, grid, noise, params, &forward, steps, 0, false);
    match params.mode {
        TrackMode::Causal => (0..n)
            .map(|k| Tracked {
                pose: fwd.answers[k].pose,
                confidence: fwd.answers[k].confidence,
                zone: fwd.answers[k].zone,
                map_image: fwd.answers[k].map_image,
                injected: fwd.injected[k],
                belief: belief_of(&fwd.posterior[k]),
                micros: fwd.micros[k],
            })
            .collect(),
        TrackMode::Smoothed => {
            let backward_obs: Vec<&Observation> = observations.iter().rev().collect();
            // Backwards, the step from frame k + 1 to k is the odometry's inverse.
            // Backwards the same steps in reverse order; each particle inverts its (corrected,
            // noisy) motion, so the systematic correction keeps its sign.
            let backward_steps: Vec<Step> = steps.iter().rev().copied().collect();
            let bwd = run_pass(
                map,
                grid,
                noise,
                params,
                &backward_obs,
                &backward_steps,
                0xBAC,
                true,
            );
            (0..n)
                .map(|k| {
                    let t = Instant::now();
                    let p = &fwd.posterior[k];
                    // p(x_k | all) ~ p(x_k | frames <= k) * p(frames > k | x_k); the second factor
                    // is the backward filter's prediction at k (before frame k's image, which the
                    // forward posterior already holds), as a kernel density of its particles.
                    let weights: Vec<f64> = if k + 1 == n {
                        vec![1.0; p.len()]
                    } else {
                        let prior = &bwd.prior[n - 1 - k];
                        p.iter()
                            .map(|a| {
                                let density: f64 = prior
                                    .iter()
                                    .map(|b| {
                                        let r2 = (a.x - b.x).powi(2) + (a.y - b.y).powi(2);
                                        if r2 > (4.0 * SMOOTH_SIGMA).powi(2) {
                                            return 0.0;
                                        }
                                        let dh = wrap_angle(a.heading - b.heading);
                                        (-r2 / (2.0 * SMOOTH_SIGMA * SMOOTH_SIGMA)
                                            - dh * dh / (2.0 * SMOOTH_HEADING * SMOOTH_HEADING))
                                            .exp()
                                    })
                                    .sum::<f64>()
                                    / prior.len().max(1) as f64;
                                SMOOTH_FLOOR + density
                            })
                            .collect()
                    };
                    let micros =
                        fwd.micros[k] + bwd.micros[n - 1 - k] + t.elapsed().as_secs_f64() * 1e6;
                    let a = answer(p, &weights, map, grid, &observations[k]);
                    Tracked {
                        pose: a.pose,
                        confidence: a.confidence,
                        zone: a.zone,
                        map_image: a.map_image,
                        injected: fwd.injected[k] + bwd.injected[n - 1 - k],
                        belief: belief_of(&resample(p, &weights, p.len(), 0.5)),
                        micros,
                    }
                })
                .collect()
        }
    }
}

/// The smoother's pairing kernel (m, rad) and floor: where the two filters disagree entirely
/// (the frames around a kidnap) the forward belief stands alone. The kernel is about the filters'
/// own spread (measured on the twin: 0.12 m / 0.2 rad gives the smoothed median 6-9 cm, 0.3 m /
/// 0.5 rad 7-11 cm, about the causal filter's own).
const SMOOTH_SIGMA: f64 = 0.12;
const SMOOTH_HEADING: f64 = 0.2;
const SMOOTH_FLOOR: f64 = 1e-3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn track_spec_parses_modes_and_strict() {
        let p = |s: &str| s.parse::<TrackSpec>();
        assert_eq!(
            p("causal").unwrap(),
            TrackSpec {
                mode: TrackMode::Causal,
                strict: false
            }
        );
        assert_eq!(
            p("smoothed,strict").unwrap(),
            TrackSpec {
                mode: TrackMode::Smoothed,
                strict: true
            }
        );
        assert_eq!(p("strict").unwrap().mode, TrackMode::Causal);
        assert!(p("causal,smoothed").is_err());
        assert!(p("kalman").unwrap_err().contains("expected causal"));
    }

    #[test]
    fn params_refuse_impossible_values() {
        let base = TrackParams::default();
        assert!(TrackParams {
            particles: 3,
            ..base.clone()
        }
        .check()
        .is_err());
        assert!(TrackParams {
            temperature: 0.0,
            ..base.clone()
        }
        .check()
        .is_err());
        assert!(TrackParams {
            temperature: f64::NAN,
            ..base.clone()
        }
        .check()
        .is_err());
        assert!(base.check().is_ok());
    }

    #[test]
    fn systematic_resampling_follows_the_weights() {
        let ps: Vec<Particle> = (0..4)
            .map(|i| Particle {
                x: i as f64,
                y: 0.0,
                heading: 0.0,
            })
            .collect();
        let out = resample(&ps, &[0.0, 0.75, 0.0, 0.25], 8, 0.5);
        assert_eq!(out.iter().filter(|p| p.x == 1.0).count(), 6);
        assert_eq!(out.iter().filter(|p| p.x == 3.0).count(), 2);
    }

    #[test]
    fn the_mode_ignores_a_lighter_far_cluster() {
        let mut ps = Vec::new();
        let mut ws = Vec::new();
        for i in 0..60 {
            ps.push(Particle {
                x: 5.0 + 0.01 * i as f64,
                y: 2.0,
                heading: 0.5,
            });
            ws.push(1.0);
        }
        for i in 0..40 {
            ps.push(Particle {
                x: -5.0 - 0.01 * i as f64,
                y: 0.0,
                heading: -2.0,
            });
            ws.push(1.0);
        }
        let (pose, mass) = mode(&ps, &ws);
        assert!(
            (pose.x - 5.3).abs() < 0.05 && (pose.y - 2.0).abs() < 1e-9,
            "{pose:?}"
        );
        assert!((pose.heading - 0.5).abs() < 1e-9);
        assert!((mass - 0.6).abs() < 1e-9);
    }
}
