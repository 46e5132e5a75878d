//! The rendered twin of the COLD labs: `simulate` writes a COLD sequence folder.

pub mod path;
pub mod profile;
pub mod render;

pub mod splice;
pub mod world;

use std::path::{Path, PathBuf};

use crate::progress::Progress;
use rayon::prelude::*;

use crate::rng::Rng;
pub use profile::{Profile, ProfileName};
pub use render::Condition;
use render::{
    bloom, box_blur, dark_rooms, dynamic_objects, expose, render_panorama, ring_mean,
    rotation_blur, sun_direction, tilt, to_omni, Day, OmniLookup, Viewpoint,
};
use world::{builtin_lab_laid_out, grown_world, Layout, PathPoint, World};

use crate::cold::{self, Calibration, ColdTime, ImageName, OdometrySample, Pose2, SequenceFacts};
use crate::params::{Checked, Validate};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Cold(#[from] cold::ColdError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Trajectories the twin cannot grow a world around.
    #[error("{0}")]
    Params(String),
    #[error(transparent)]
    Values(#[from] SimParamsError),
    /// The output is there and replacing it was not asked for (`SimParams::force`).
    #[error("{} exists; remove it or replace it (force)", .0.display())]
    Exists(PathBuf),
    /// A value that does not serialise to JSON (never expected: every field is plain data).
    #[error("{what} does not serialise: {source}")]
    Serialise {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
}

/// What is wrong with a [`SimParams`] value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimParamsError {
    #[error("image size {0}x{1}: 64..4096 on each side")]
    Size(u32, u32),
    #[error("JPEG quality {0}: 10..100")]
    JpegQuality(u8),
    #[error("0 frames renders nothing")]
    NoFrames,
    #[error("mirror ring: {0}")]
    Ring(String),
    #[error("odometry drift {0}: 0..20 (1 is the twin's robot)")]
    OdometryDrift(f64),
    #[error("no trajectory given")]
    NoTrajectory,
}

/// Which world to render.
#[derive(Debug, Clone, PartialEq)]
pub enum Lab {
    /// The built-in lab modelled on COLD Freiburg part A, toured along `path_seed`'s path.
    Builtin,
    /// A world grown around real `places.lst` trajectories (one map frame); the first is rendered.
    Trajectories(Vec<PathBuf>),
}

/// What to render (unchecked; see [`SimParams::check`]).
#[derive(Debug, Clone)]
pub struct SimParams {
    pub lab: Lab,
    pub condition: Condition,
    /// What else changes between recordings (furniture, doors, the sun's place, the camera).
    pub profile: ProfileName,
    /// Draws everything that changes between recordings: people, chair and box positions, noise,
    /// and what the profile moves.
    pub seed: u64,
    /// Draws the tour through the built-in lab.
    pub path_seed: u64,
    /// At most this many frames, spread evenly over the whole path.
    pub frames: Option<usize>,
    pub width: u32,
    pub height: u32,
    pub jpeg_quality: u8,
    /// Multiplies the wheel odometry's errors (scale, heading bias per metre, noise): 1 is the
    /// twin's robot, 2 a robot whose odometry drifts twice as fast.
    pub odometry_drift: f64,
    /// The mirror ring (centre x, centre y, inner and outer radius, px); `None` centres it in the
    /// image ([`Calibration::centred`]). Another ring makes test sequences for ring estimation.
    pub ring: Option<[f64; 4]>,
    /// Replace an existing output folder.
    pub force: bool,
    /// The camera: the catadioptric mirror (the default) or a 360-degree camera's
    /// equirectangular frames, rendered at the same poses.
    pub camera: crate::cold::CameraModel,
    /// Grey JPEGs (one component), as a monochrome camera writes them.
    pub grey: bool,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            lab: Lab::Builtin,
            condition: Condition::Cloudy,
            profile: ProfileName::default(),
            seed: 0,
            path_seed: 0,
            frames: None,
            width: 640,
            height: 480,
            jpeg_quality: 85,
            odometry_drift: 1.0,
            ring: None,
            force: false,
            camera: crate::cold::CameraModel::Omni,
            grey: false,
        }
    }
}

impl SimParams {
    /// These values, checked (see [`Validate::validate`] for what is refused).
    pub fn check(self) -> Result<Checked<Self>, SimParamsError> {
        Checked::new(self)
    }

    /// The camera the sequence is rendered with, as written beside its images.
    pub fn calibration(&self) -> Calibration {
        if self.camera == crate::cold::CameraModel::Equirect {
            return Calibration::equirect(self.width, self.height, 0.0);
        }
        let mut c = Calibration::centred(self.width, self.height);
        if let Some([cx, cy, inner, outer]) = self.ring {
            c.center_x = cx;
            c.center_y = cy;
            c.inner_radius = inner;
            c.outer_radius = outer;
        }
        c
    }

    /// The command line that reproduces this sequence, recorded in `sequence.json`.
    pub fn describe(&self) -> String {
        let lab = match &self.lab {
            Lab::Builtin => "--lab builtin".to_string(),
            Lab::Trajectories(t) => t
                .iter()
                .map(|p| format!("--trajectory {}", p.display()))
                .collect::<Vec<_>>()
                .join(" "),
        };
        let mut frames = self
            .frames
            .map(|n| format!(" --frames {n}"))
            .unwrap_or_default();
        if self.odometry_drift != 1.0 {
            frames += &format!(" --odometry-drift {}", self.odometry_drift);
        }
        if let Some([cx, cy, inner, outer]) = self.ring {
            frames += &format!(" --center {cx},{cy} --radii {inner},{outer}");
        }
        if self.camera == crate::cold::CameraModel::Equirect {
            frames += " --camera equirect";
        }
        format!(
            "omniloc simulate {lab} --condition {} --profile {} --seed {} --path-seed {}{frames} --size {}x{}",
            self.condition.name(),
            self.profile.name(),
            self.seed,
            self.path_seed,
            self.width,
            self.height
        )
    }
}

impl Validate for SimParams {
    type Error = SimParamsError;
    fn validate(&self) -> Result<(), SimParamsError> {
        if self.width < 64 || self.height < 64 || self.width > 4096 || self.height > 4096 {
            return Err(SimParamsError::Size(self.width, self.height));
        }
        if !(10..=100).contains(&self.jpeg_quality) {
            return Err(SimParamsError::JpegQuality(self.jpeg_quality));
        }
        if self.frames == Some(0) {
            return Err(SimParamsError::NoFrames);
        }
        self.calibration()
            .validate()
            .map_err(|e| SimParamsError::Ring(e.0))?;
        if !(0.0..=20.0).contains(&self.odometry_drift) {
            return Err(SimParamsError::OdometryDrift(self.odometry_drift));
        }
        if let Lab::Trajectories(t) = &self.lab {
            if t.is_empty() {
                return Err(SimParamsError::NoTrajectory);
            }
        }
        Ok(())
    }
}

/// One frame to render: when, where, and in which room.
#[derive(Debug, Clone)]
pub struct Shot {
    pub name: ImageName,
    /// The file name: COLD's own name for real trajectories (kept byte for byte), else formatted.
    pub file_name: String,
    pub room: String,
    /// Heading change since the previous frame (rad), for motion blur.
    pub turn: f64,
}

/// A world with the shots to render in it.
pub struct Scene {
    /// The world as this recording finds it (the profile's furniture moves applied).
    pub world: World,
    pub profile: Profile,
    pub shots: Vec<Shot>,
    pub facts: SequenceFacts,
}

/// The camera's exposure by day (s): what a turn smears over.
pub const DAY_EXPOSURE_S: f64 = 0.07;

/// Sim time of the first frame: July 2006, when COLD was recorded.
const START_SECONDS: u64 = 1_152_900_000;

pub fn build_scene(params: &Checked<SimParams>) -> Result<Scene, SimError> {
    let profile = params.profile.profile();
    let layout = (profile.rearranged > 0.0).then_some(Layout {
        seed: params.seed,
        share: profile.rearranged,
    });
    match &params.lab {
        Lab::Builtin => {
            let world = builtin_lab_laid_out(layout, profile.furnishing(), profile.open_plan);
            let tour = path::builtin_tour(&world, params.path_seed);
            let picked = path::spread(tour.len(), params.frames);
            let mut shots = Vec::with_capacity(picked.len());
            for &i in &picked {
                let tp = &tour[i];
                // Integer microseconds: the names must not carry float rounding (…4.487999).
                let us = (START_SECONDS + params.path_seed.min(100_000) * 10_000) * 1_000_000
                    + i as u64 * path::FRAME_PERIOD_US;
                let time = ColdTime {
                    sec: us / 1_000_000,
                    usec: (us % 1_000_000) as u32,
                };
                let name = ImageName {
                    time,
                    pose: tp.pose,
                };
                let turn = if i > 0 {
                    heading_change(tour[i - 1].pose.heading, tp.pose.heading)
                } else {
                    0.0
                };
                shots.push(Shot {
                    file_name: name.format(),
                    name,
                    room: tp.room.clone(),
                    turn,
                });
            }
            let facts = SequenceFacts {
                lab: "freiburg-twin".into(),
                part: "A".into(),
                condition: params.condition.name().into(),
                sequence: format!("tour{}", params.path_seed),
                source: params.describe(),
            };
            Ok(Scene {
                world,
                profile,
                shots,
                facts,
            })
        }
        Lab::Trajectories(files) => {
            let mut lists = Vec::new();
            for f in files {
                lists.push(cold::read_places(f)?);
            }
            let mut labels: Vec<String> = lists.iter().flatten().map(|p| p.room.clone()).collect();
            labels.sort();
            labels.dedup();
            if labels.len() > 250 {
                return Err(SimError::Params(format!(
                    "{} room labels; at most 250 are supported",
                    labels.len()
                )));
            }
            let index = |l: &str| labels.iter().position(|x| x == l).unwrap_or(0);
            let paths: Vec<Vec<PathPoint>> = lists
                .iter()
                .map(|list| {
                    list.iter()
                        .map(|p| PathPoint {
                            x: p.image.pose.x,
                            y: p.image.pose.y,
                            room: index(&p.room),
                        })
                        .collect()
                })
                .collect();
            let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
            for p in paths.iter().flatten() {
                lo = [lo[0].min(p.x), lo[1].min(p.y)];
                hi = [hi[0].max(p.x), hi[1].max(p.y)];
            }
            if hi[0] - lo[0] > 400.0 || hi[1] - lo[1] > 400.0 {
                return Err(SimError::Params(format!(
                    "the trajectories span {:.0} x {:.0} m; worlds are grown for one lab (at most 400 m a side): are these files of one map frame?",
                    hi[0] - lo[0],
                    hi[1] - lo[1]
                )));
            }
            let world = grown_world(
                &labels,
                &paths,
                layout,
                profile.open_plan,
                profile.furnishing(),
            );
            let first = &lists[0];
            let driven =
                path::drive_route(&world, first, f64::from(profile.route_sigma), params.seed);
            let picked = path::spread(first.len(), params.frames);
            let shots = picked
                .iter()
                .map(|&i| {
                    let p = &first[i];
                    let turn = if i > 0 {
                        heading_change(first[i - 1].image.pose.heading, p.image.pose.heading)
                    } else {
                        0.0
                    };
                    match driven[i] {
                        // The real file name, byte for byte, where the robot is where it was.
                        None => Shot {
                            name: p.image.clone(),
                            file_name: p.name.clone(),
                            room: p.room.clone(),
                            turn,
                        },
                        Some(pose) => {
                            let name = ImageName {
                                time: p.image.time,
                                pose,
                            };
                            Shot {
                                file_name: name.format(),
                                name,
                                room: p.room.clone(),
                                turn,
                            }
                        }
                    }
                })
                .collect();
            let lab_dir = files[0]
                .parent()
                .and_then(|p| p.parent())
                .map(|p| p.to_path_buf())
                .unwrap_or_default();
            let guessed = SequenceFacts::guess(&lab_dir);
            let facts = SequenceFacts {
                lab: format!("{}-twin", guessed.lab),
                part: String::new(),
                condition: params.condition.name().into(),
                sequence: guessed.sequence,
                source: params.describe(),
            };
            Ok(Scene {
                world,
                profile,
                shots,
                facts,
            })
        }
    }
}

/// Signed turn from heading `a` to heading `b`.
fn heading_change(a: f64, b: f64) -> f64 {
    cold::wrap_angle(b - a)
}

/// Rendering resolution of the intermediate panorama: fine enough for a 640x480 ring.
fn pano_size(calib: &Calibration) -> (usize, usize) {
    if calib.camera == crate::cold::CameraModel::Equirect {
        let band = (calib.elevation_outer_deg - calib.elevation_inner_deg) / 180.0;
        return (
            ((f64::from(calib.height) * band) as usize).clamp(32, 1024),
            (calib.width as usize).clamp(256, 4096),
        );
    }
    let columns =
        ((2.0 * std::f64::consts::PI * calib.outer_radius * 0.75) as usize).clamp(256, 2048);
    let rows = ((calib.outer_radius - calib.inner_radius) as usize).clamp(32, 512);
    (rows, columns)
}

/// A renderer for one scene and condition: lookup tables are built once.
pub struct Renderer<'a> {
    pub scene: &'a Scene,
    pub calibration: Calibration,
    pub condition: Condition,
    pub seed: u64,
    lut: OmniLookup,
    rows: usize,
    columns: usize,
    noise: Vec<f32>,
    /// Where the sun's beam passes each cell, when the profile moves it or lets it light walls.
    sun_bands: Option<Vec<[f32; 2]>>,
    /// Rooms whose lamps are off in this recording.
    dark_rooms: Vec<bool>,
    /// Write grey JPEGs (one component), as a monochrome camera does.
    pub grey: bool,
}

/// What one frame looks like before noise and compression, with where dynamic objects show.
pub struct CleanFrame {
    pub rgb: Vec<[f32; 3]>,
    pub dynamic: Vec<bool>,
}

impl<'a> Renderer<'a> {
    pub fn new(
        scene: &'a Scene,
        calibration: Calibration,
        condition: Condition,
        seed: u64,
    ) -> Self {
        let (rows, columns) = pano_size(&calibration);
        let mut rng = Rng::keyed(&[0x5EED, 1]);
        let noise = (0..4096).map(|_| rng.normal() as f32).collect();
        let profile = &scene.profile;
        let sun_bands = (condition == Condition::Sunny
            && (profile.sun_moves || profile.sun_on_walls))
            .then(|| {
                let (azimuth, elevation) = sun_direction(profile, seed);
                scene.world.sun_bands(azimuth, elevation)
            });
        Self {
            grey: false,
            sun_bands,
            dark_rooms: dark_rooms(&scene.world, condition, profile.lights_off, seed),
            lut: OmniLookup::new(&calibration, rows, columns),
            scene,
            calibration,
            condition,
            seed,
            rows,
            columns,
            noise,
        }
    }

    /// Seconds from the start of the sequence (people walk on this clock).
    fn clock(&self, shot: &Shot) -> f64 {
        let first = self
            .scene
            .shots
            .first()
            .map(|s| s.name.time.seconds())
            .unwrap_or(0.0);
        shot.name.time.seconds() - first
    }

    /// The frame at `pose` without sensor noise or JPEG: what tests compare.
    pub fn render_clean(&self, pose: &Pose2, t: f64, turn: f64) -> CleanFrame {
        let mut dynamic = dynamic_objects(&self.scene.world, &self.scene.profile, self.seed, t);
        // People step aside for the robot: none comes nearer than the profile lets them.
        let keep_away = f64::from(self.scene.profile.people_keep_away);
        if keep_away > 0.0 {
            dynamic.retain(|d| {
                !matches!(d.look, render::Look::Person { .. })
                    || (d.x - pose.x).hypot(d.y - pose.y) >= keep_away
            });
        }
        let day = Day {
            profile: &self.scene.profile,
            seed: self.seed,
            sun_bands: self.sun_bands.as_deref(),
            dark_rooms: &self.dark_rooms,
        };
        let view = Viewpoint {
            pose: *pose,
            tilt: tilt(self.scene.profile.tilt_degrees, self.seed, t),
            dynamic: &dynamic,
        };
        let mut pano = render_panorama(
            &self.scene.world,
            &self.calibration,
            self.condition,
            &day,
            &view,
            self.rows,
            self.columns,
        );
        // A turn of `turn` rad per frame period smears over this many columns while the shutter
        // is open: ~0.07 s by day, longer in the dark where the profile says so.
        let exposure_s = match self.condition {
            Condition::Night => self.scene.profile.night_exposure_s,
            _ => DAY_EXPOSURE_S,
        };
        let blur = turn.abs() / path::FRAME_PERIOD * exposure_s * self.columns as f64
            / (2.0 * std::f64::consts::PI);
        rotation_blur(&mut pano, blur);
        let (rgb, dynamic) = to_omni(&pano, &self.lut);
        CleanFrame { rgb, dynamic }
    }

    /// The final JPEG of shot `index`.
    pub fn render_jpeg(&self, index: usize, quality: u8) -> Vec<u8> {
        let shot = &self.scene.shots[index];
        let mut clean = self.render_clean(&shot.name.pose, self.clock(shot), shot.turn);
        let mut rng = Rng::keyed(&[self.seed, 0x0153, shot.name.time.nanos()]);
        let profile = &self.scene.profile;
        let mut sigma = match self.condition {
            Condition::Night => 0.03, // higher gain in the dark
            _ => 0.015,
        } * profile.noise;
        let (w, h) = (
            self.calibration.width as usize,
            self.calibration.height as usize,
        );
        // Pixel radii are given for a 640 x 480 image.
        let scale = w as f32 / 640.0;
        if profile.auto_exposure > 0.0 {
            let mean = ring_mean(&clean.rgb, &self.lut).max(1e-3);
            let gain = (profile.exposure_target / mean)
                .powf(profile.auto_exposure)
                .clamp(0.2, 6.0);
            for v in &mut clean.rgb {
                *v = v.map(|c| c * gain);
            }
            // Noise grows with the amplifier's gain (as the square root: shot noise dominates
            // once amplified); the fixed-gain camera's night noise is one setting of this.
            sigma = 0.015 * profile.noise * gain.max(0.5).sqrt();
        }
        if profile.bloom > 0.0 {
            let radius = (profile.bloom_radius * scale).round().max(1.0) as usize;
            bloom(&mut clean.rgb, w, h, profile.bloom, radius);
        }
        if profile.optics_blur > 0.0 {
            let radius = (profile.optics_blur * scale).round() as usize;
            box_blur(&mut clean.rgb, w, h, radius, 1);
        }
        let img = expose(
            &clean.rgb,
            self.calibration.width,
            self.calibration.height,
            sigma,
            Some((&self.noise, &mut rng)),
        );
        let mut out = Vec::with_capacity(64 << 10);
        // jpeg-encoder rather than image's encoder: about twice as fast, and encoding was a fifth
        // of the render. Encoding an RGB buffer of the stated size into a Vec cannot fail.
        let (w16, h16) = (
            self.calibration.width as u16,
            self.calibration.height as u16,
        );
        let encoder = jpeg_encoder::Encoder::new(&mut out, quality);
        let _ = if self.grey {
            // A monochrome sensor's grey: the Rec. 601 luma the descriptors read from colour.
            let luma: Vec<u8> = img
                .pixels()
                .map(|p| {
                    (0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]))
                        .round() as u8
                })
                .collect();
            encoder.encode(&luma, w16, h16, jpeg_encoder::ColorType::Luma)
        } else {
            encoder.encode(img.as_raw(), w16, h16, jpeg_encoder::ColorType::Rgb)
        };
        out
    }
}

/// Wheel odometry along the ground truth: each step's motion in the robot frame, with a 2 % scale
/// error, a heading bias per metre, and noise, integrated from the origin. Drifts as wheels do;
/// `drift` multiplies every error term.
pub fn drift_odometry(shots: &[Shot], seed: u64, drift: f64) -> Vec<OdometrySample> {
    let mut rng = Rng::keyed(&[seed, 0x0D0]);
    let mut odo = Pose2 {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
    };
    let mut out = Vec::with_capacity(shots.len());
    let mut prev: Option<Pose2> = None;
    for s in shots {
        let p = s.name.pose;
        if let Some(q) = prev {
            let (c, sn) = q.heading.sin_cos();
            let (dxw, dyw) = (p.x - q.x, p.y - q.y);
            // Motion in the previous robot frame.
            let fwd = dxw * sn + dyw * c;
            let side = -dxw * c + dyw * sn;
            let dth = heading_change(q.heading, p.heading);
            let dist = fwd.hypot(side);
            let fwd = fwd * (1.0 + 0.02 * drift) + drift * 0.003 * rng.normal() * dist.sqrt();
            let dth = dth * (1.0 + 0.01 * drift) + drift * (0.01 * dist + 0.002 * rng.normal());
            let (os, oc) = odo.heading.sin_cos();
            odo.x += fwd * oc - side * os;
            odo.y += fwd * os + side * oc;
            odo.heading = heading_change(0.0, odo.heading + dth);
        }
        prev = Some(p);
        out.push(OdometrySample {
            time: s.name.time,
            pose: odo,
        });
    }
    out
}

/// What `simulate` did.
#[derive(Debug, Clone)]
pub struct SimReport {
    pub frames: usize,
    pub bytes: u64,
    pub seconds: f64,
}

/// Renders the sequence into `output` (a COLD sequence folder), atomically.
pub fn simulate(
    params: &Checked<SimParams>,
    output: &Path,
    progress: &dyn Progress,
) -> Result<SimReport, SimError> {
    let start = std::time::Instant::now();
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SimError::Io { path, source }
    };
    if output.exists() && !params.force {
        return Err(SimError::Exists(output.to_path_buf()));
    }
    let scene = build_scene(params)?;
    let calibration = params.calibration();
    let parent = output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    let name = output
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("sequence");
    let temp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".partial")
        .tempdir_in(parent)
        .map_err(io(parent))?;
    let root = temp.path();
    let images = root.join("omni_cam");
    std::fs::create_dir_all(&images).map_err(io(&images))?;
    std::fs::create_dir_all(root.join("localization")).map_err(io(root))?;
    std::fs::create_dir_all(root.join("odom_scans")).map_err(io(root))?;

    // A 360-degree camera sees from -90 to 90 degrees; the renderer draws -85 to 85 (straight
    // up and down are the ceiling and the robot) and the calibration written beside the images
    // keeps the band descriptors use.
    let render_calibration = match calibration.camera {
        crate::cold::CameraModel::Equirect => Calibration {
            elevation_inner_deg: -85.0,
            elevation_outer_deg: 85.0,
            ..calibration
        },
        crate::cold::CameraModel::Omni => calibration,
    };
    let mut renderer = Renderer::new(&scene, render_calibration, params.condition, params.seed);
    renderer.grey = params.grey;
    progress.set_length(scene.shots.len() as u64);
    let bytes: Result<Vec<u64>, SimError> = (0..scene.shots.len())
        .into_par_iter()
        .map(|i| {
            let jpeg = renderer.render_jpeg(i, params.jpeg_quality);
            let path = images.join(&scene.shots[i].file_name);
            std::fs::write(&path, &jpeg).map_err(io(&path))?;
            progress.inc(1);
            Ok(jpeg.len() as u64)
        })
        .collect();
    let bytes: u64 = bytes?.iter().sum();

    let places: Vec<(String, String)> = scene
        .shots
        .iter()
        .map(|s| (s.file_name.clone(), s.room.clone()))
        .collect();
    let write = |path: PathBuf, text: String| std::fs::write(&path, text).map_err(io(&path));
    write(
        root.join("localization").join("places.lst"),
        cold::format_places(&places),
    )?;
    write(
        root.join("odom_scans").join("odom.tdf"),
        cold::format_odometry(&drift_odometry(
            &scene.shots,
            params.seed,
            params.odometry_drift,
        )),
    )?;
    write(
        images.join(Calibration::FILE_NAME),
        serde_json::to_string_pretty(&calibration).map_err(|source| SimError::Serialise {
            what: "the calibration",
            source,
        })?,
    )?;
    write(
        root.join(SequenceFacts::FILE_NAME),
        serde_json::to_string_pretty(&scene.facts).map_err(|source| SimError::Serialise {
            what: "the sequence facts",
            source,
        })?,
    )?;

    if output.exists() {
        std::fs::remove_dir_all(output).map_err(io(output))?;
    }
    let kept = temp.keep();
    std::fs::rename(&kept, output).map_err(io(output))?;
    Ok(SimReport {
        frames: scene.shots.len(),
        bytes,
        seconds: start.elapsed().as_secs_f64(),
    })
}
