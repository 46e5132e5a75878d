//! The COLD database folder format, read and written exactly.
//!
//! A sequence folder holds omnidirectional JPEGs named `t<sec>.<usec>_x<m>_y<m>_a<rad>.jpeg` (the name
//! carries the laser ground-truth pose), `localization/places.lst` (`<image name> <room label>` per line),
//! optionally `odom_scans/odom.tdf` (CURE TDF rows of wheel odometry) and, for omniloc, a calibration
//! file `omni_calib.json` beside the images.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Errors of the COLD format layer. Every variant names the file (and line) it came from.
#[derive(Debug, thiserror::Error)]
pub enum ColdError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path}: image name {name:?} does not parse as t<sec>.<usec>_x<m>_y<m>_a<rad>.jpeg: {why}"
    )]
    BadName {
        path: PathBuf,
        name: String,
        why: String,
    },
    #[error("{path}:{line}: {why}")]
    BadLine {
        path: PathBuf,
        line: usize,
        why: String,
    },
    #[error("{path}: {why}")]
    BadFile { path: PathBuf, why: String },
}

/// Why an image name is not COLD's `t<sec>.<usec>_x<m>_y<m>_a<rad>.jpeg`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct NameError(pub String);

/// What is wrong with a calibration: a ring outside its image, a value that is not finite.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct CalibrationError(pub String);

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ColdError + '_ {
    move |source| ColdError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A planar pose in metres and radians, in the lab's map frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

/// An angle wrapped to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let a = a.rem_euclid(2.0 * std::f64::consts::PI);
    if a > std::f64::consts::PI {
        a - 2.0 * std::f64::consts::PI
    } else {
        a
    }
}

impl Pose2 {
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// A timestamp as COLD writes it: whole seconds and microseconds, kept apart so names round-trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ColdTime {
    pub sec: u64,
    pub usec: u32,
}

impl ColdTime {
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            usec: ((ns % 1_000_000_000) / 1000) as u32,
        }
    }
    pub fn nanos(&self) -> u64 {
        self.sec * 1_000_000_000 + u64::from(self.usec) * 1000
    }
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + f64::from(self.usec) * 1e-6
    }
}

impl fmt::Display for ColdTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{:06}", self.sec, self.usec)
    }
}

/// What a COLD image name says: when it was taken and where the robot was (laser ground truth).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageName {
    pub time: ColdTime,
    pub pose: Pose2,
}

impl ImageName {
    /// Parses `t1152886489.631946_x0.200554_y0.000158_a0.000639.jpeg` (any `.jpg`/`.jpeg` case).
    pub fn parse(name: &str) -> Result<Self, NameError> {
        Self::parse_fields(name).map_err(NameError)
    }

    fn parse_fields(name: &str) -> Result<Self, String> {
        let stem = name
            .strip_suffix(".jpeg")
            .or_else(|| name.strip_suffix(".jpg"))
            .or_else(|| name.strip_suffix(".JPEG"))
            .or_else(|| name.strip_suffix(".JPG"))
            .ok_or("it does not end in .jpeg")?;
        let rest = stem.strip_prefix('t').ok_or("it does not start with 't'")?;
        let (t, rest) = rest.split_once("_x").ok_or("no '_x' field")?;
        let (x, rest) = rest.split_once("_y").ok_or("no '_y' field")?;
        let (y, a) = rest.split_once("_a").ok_or("no '_a' field")?;
        let (sec, usec) = t.split_once('.').ok_or("the timestamp has no '.'")?;
        let sec: u64 = sec
            .parse()
            .map_err(|_| format!("seconds {sec:?} are not a whole number"))?;
        if usec.is_empty() || usec.len() > 6 || !usec.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!("microseconds {usec:?} are not 1 to 6 digits"));
        }
        // "5" after the dot means 500000 us, as a decimal fraction.
        let usec: u32 = format!("{usec:0<6}")
            .parse()
            .map_err(|_| "bad microseconds".to_string())?;
        let num = |what: &str, s: &str| -> Result<f64, String> {
            let v: f64 = s
                .parse()
                .map_err(|_| format!("{what} {s:?} is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("{what} is {v}, not a finite number"))
            }
        };
        Ok(Self {
            time: ColdTime { sec, usec },
            pose: Pose2 {
                x: num("x", x)?,
                y: num("y", y)?,
                heading: num("heading", a)?,
            },
        })
    }

    /// The name COLD would give this image (six decimals, as in the database).
    pub fn format(&self) -> String {
        format!(
            "t{}_x{:.6}_y{:.6}_a{:.6}.jpeg",
            self.time, self.pose.x, self.pose.y, self.pose.heading
        )
    }
}

/// One line of `places.lst`.
#[derive(Debug, Clone, PartialEq)]
pub struct Place {
    pub name: String,
    pub image: ImageName,
    pub room: String,
}

/// Reads `places.lst`: every line `<image name> <room label>`; blank lines are skipped.
pub fn read_places(path: &Path) -> Result<Vec<Place>, ColdError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut places = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let mut fields = line.split_whitespace();
        let (Some(name), Some(room), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(ColdError::BadLine {
                path: path.into(),
                line: i + 1,
                why: format!("expected '<image name> <room label>', found {line:?}"),
            });
        };
        let image = ImageName::parse(name).map_err(|why| ColdError::BadLine {
            path: path.into(),
            line: i + 1,
            why: format!("image name {name:?}: {why}"),
        })?;
        places.push(Place {
            name: name.to_string(),
            image,
            room: room.to_string(),
        });
    }
    if places.is_empty() {
        return Err(ColdError::BadFile {
            path: path.into(),
            why: "no labelled images".into(),
        });
    }
    Ok(places)
}

/// Writes `places.lst` in COLD's form.
pub fn format_places(places: &[(String, String)]) -> String {
    places
        .iter()
        .map(|(name, room)| format!("{name} {room}\n"))
        .collect()
}

/// One odometry sample of `odom.tdf`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometrySample {
    pub time: ColdTime,
    pub pose: Pose2,
}

/// Reads CURE TDF odometry: seconds and microseconds in columns 3 and 4, then x, y in 8, 9 and the
/// heading in 11 (columns counted from 0; 5..7 are CURE's type and count fields, 10 is z).
pub fn read_odometry(path: &Path) -> Result<Vec<OdometrySample>, ColdError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut samples = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let bad = |why: String| ColdError::BadLine {
            path: path.into(),
            line: i + 1,
            why,
        };
        if fields.len() < 12 {
            return Err(bad(format!(
                "expected at least 12 fields, found {}",
                fields.len()
            )));
        }
        let int = |k: usize| {
            fields[k]
                .parse::<u64>()
                .map_err(|_| bad(format!("field {k} {:?} is not a whole number", fields[k])))
        };
        let num = |k: usize| match fields[k].parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(bad(format!(
                "field {k} {:?} is not a finite number",
                fields[k]
            ))),
        };
        let usec = int(4)?;
        if usec >= 1_000_000 {
            return Err(bad(format!("microseconds {usec} are 1000000 or more")));
        }
        samples.push(OdometrySample {
            time: ColdTime {
                sec: int(3)?,
                usec: usec as u32,
            },
            pose: Pose2 {
                x: num(8)?,
                y: num(9)?,
                heading: num(11)?,
            },
        });
    }
    Ok(samples)
}

/// Formats odometry rows the way CURE writes them (type 0, sub-type 0, six values x y z yaw pitch roll).
pub fn format_odometry(samples: &[OdometrySample]) -> String {
    samples
        .iter()
        .map(|s| {
            format!(
                "0 0 0 {} {} 2 0 6 {:.6} {:.6} 0 {:.6} 0 0\n",
                s.time.sec, s.time.usec, s.pose.x, s.pose.y, s.pose.heading
            )
        })
        .collect()
}

/// Where the mirror ring lies in the omnidirectional image.
///
/// Radius `inner` maps to the lowest panorama row (looking down, next to the robot), `outer` to the top
/// row; `first_column_angle` is the image angle (radians, from +x towards +y, i.e. clockwise on screen)
/// at which the robot's forward direction appears. Azimuth increases counterclockwise in the world,
/// which the mirror shows counterclockwise on screen as well (image angle decreasing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The camera: a catadioptric mirror (the ring below) or a 360-degree camera's
    /// equirectangular frames. Absent in files and logs of the mirror camera.
    #[serde(default, skip_serializing_if = "CameraModel::is_omni")]
    pub camera: CameraModel,
    pub width: u32,
    pub height: u32,
    pub center_x: f64,
    pub center_y: f64,
    pub inner_radius: f64,
    pub outer_radius: f64,
    #[serde(default)]
    pub first_column_angle: f64,
    /// Elevation angles (degrees) seen at the inner and outer radius; documentation for people and
    /// what the renderer uses. Descriptors do not need them.
    #[serde(default = "default_elev_low")]
    pub elevation_inner_deg: f64,
    #[serde(default = "default_elev_high")]
    pub elevation_outer_deg: f64,
}

/// What made the images.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraModel {
    /// A camera looking at a mirror: the scene is a ring around the image centre.
    #[default]
    Omni,
    /// A 360-degree camera's equirectangular frame: columns are azimuth (the robot's forward at
    /// the centre column, shifted by `first_column_angle` radians to the right), rows elevation
    /// from +90 (top) to -90 degrees. The centre and radii are unused.
    Equirect,
}

impl CameraModel {
    pub fn is_omni(&self) -> bool {
        *self == CameraModel::Omni
    }
}

impl std::str::FromStr for CameraModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "omni" => Ok(CameraModel::Omni),
            "equirect" => Ok(CameraModel::Equirect),
            other => Err(format!(
                "camera {other:?}: omni (a mirror) or equirect (a 360-degree camera)"
            )),
        }
    }
}

impl std::fmt::Display for CameraModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CameraModel::Omni => "omni",
            CameraModel::Equirect => "equirect",
        })
    }
}

fn default_elev_low() -> f64 {
    -50.0
}
fn default_elev_high() -> f64 {
    25.0
}

/// One-sigma uncertainties (px) of a ring estimated from the images (`calibrate`, or `ingest`
/// without a calibration): of the centre (its less sure axis) and of the two radii.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RingUncertainty {
    pub center: f64,
    pub inner: f64,
    pub outer: f64,
}

/// How far apart two estimates of one camera's ring may lie beyond three of their combined
/// standard errors (px): estimates from different recordings of one camera differ also by what
/// the scene next to the rim does to its edge, which no single fit sees. Measured on the twin
/// (docs/recordings.md, "One camera, several recordings").
pub const SAME_RING_SLACK_PX: f64 = 1.0;

/// How a recording's camera stands to a map's.
#[derive(Debug, Clone, PartialEq)]
pub enum SameCamera {
    /// The very same calibration.
    Identical,
    /// Rings estimated from the images that agree within their uncertainty: the same camera,
    /// whose images are unwarped with the map's ring. Says by how much they differ.
    WithinUncertainty(String),
}

impl Calibration {
    /// The same camera and mirror: sensor size, centre, ring radii and heading offset agree (a
    /// map's descriptors only compare with images unwarped the same way).
    pub fn same_camera(&self, other: &Calibration) -> bool {
        let close = |x: f64, y: f64| (x - y).abs() < 1e-6;
        self.camera == other.camera
            && self.width == other.width
            && self.height == other.height
            && close(self.center_x, other.center_x)
            && close(self.center_y, other.center_y)
            && close(self.inner_radius, other.inner_radius)
            && close(self.outer_radius, other.outer_radius)
            && close(self.first_column_angle, other.first_column_angle)
    }

    /// Whether `other` (with the uncertainty of its estimate, where it was estimated) is this
    /// camera (with its own): identical, or, where either ring was estimated from the images,
    /// within 3 combined standard errors plus [`SAME_RING_SLACK_PX`] in centre and both radii.
    /// The error says what differs and by how much.
    pub fn same_camera_as(
        &self,
        mine: Option<&RingUncertainty>,
        other: &Calibration,
        theirs: Option<&RingUncertainty>,
    ) -> Result<SameCamera, String> {
        if self.same_camera(other) {
            return Ok(SameCamera::Identical);
        }
        let fixed = if self.camera != other.camera {
            Some(format!("camera {} against {}", other.camera, self.camera))
        } else if (self.width, self.height) != (other.width, other.height) {
            Some(format!(
                "images {}x{} against {}x{}",
                other.width, other.height, self.width, self.height
            ))
        } else if (self.first_column_angle - other.first_column_angle).abs() > 1e-6 {
            Some(format!(
                "first column angle {:.4} against {:.4} rad",
                other.first_column_angle, self.first_column_angle
            ))
        } else if self.camera == CameraModel::Equirect || (mine.is_none() && theirs.is_none()) {
            // Rings given by hand (or equirectangular frames) that differ are different cameras.
            Some("rings given, not estimated".into())
        } else {
            None
        };
        let zero = RingUncertainty {
            center: 0.0,
            inner: 0.0,
            outer: 0.0,
        };
        let (a, b) = (mine.unwrap_or(&zero), theirs.unwrap_or(&zero));
        let bound = |x: f64, y: f64| 3.0 * x.hypot(y) + SAME_RING_SLACK_PX;
        let centre = (self.center_x - other.center_x).hypot(self.center_y - other.center_y);
        let checks = [
            (
                "centre",
                centre,
                bound(a.center, b.center) * std::f64::consts::SQRT_2,
            ),
            (
                "inner radius",
                (self.inner_radius - other.inner_radius).abs(),
                bound(a.inner, b.inner),
            ),
            (
                "outer radius",
                (self.outer_radius - other.outer_radius).abs(),
                bound(a.outer, b.outer),
            ),
        ];
        let said = |(what, by, at_most): &(&str, f64, f64)| {
            format!("{what} {by:.1} px (at most {at_most:.1})")
        };
        let apart: Vec<String> = checks.iter().filter(|c| c.1 > c.2).map(said).collect();
        match fixed {
            Some(why) => Err(format!(
                "another camera than the map's ({why}): {}, the map's {}",
                other.describe(),
                self.describe()
            )),
            None if !apart.is_empty() => Err(format!(
                "another camera than the map's: the rings differ by more than their estimates' uncertainty: {}; {}, the map's {}",
                apart.join(", "),
                other.describe(),
                self.describe()
            )),
            None => Ok(SameCamera::WithinUncertainty(format!(
                "the same camera as the map's within the rings' uncertainty ({})",
                checks.iter().map(said).collect::<Vec<_>>().join(", ")
            ))),
        }
    }

    /// The file name ingest looks for beside the images.
    pub const FILE_NAME: &'static str = "omni_calib.json";

    /// A ring that fits a `width` x `height` image, as omniloc renders it.
    pub fn centred(width: u32, height: u32) -> Self {
        let r = f64::from(width.min(height)) / 2.0;
        Self {
            camera: CameraModel::Omni,
            width,
            height,
            center_x: f64::from(width) / 2.0,
            center_y: f64::from(height) / 2.0,
            inner_radius: (r * 0.24).round(),
            outer_radius: (r * 0.96).round(),
            first_column_angle: -std::f64::consts::FRAC_PI_2,
            elevation_inner_deg: default_elev_low(),
            elevation_outer_deg: default_elev_high(),
        }
    }

    /// A 360-degree camera's `width` x `height` equirectangular frames, the robot's forward
    /// `heading_offset` radians right of the centre column. The panorama descriptors see is the
    /// mirror camera's elevation band (-50 to 25 degrees), so that both cameras describe alike.
    pub fn equirect(width: u32, height: u32, heading_offset: f64) -> Self {
        Self {
            camera: CameraModel::Equirect,
            first_column_angle: heading_offset,
            ..Self::centred(width, height)
        }
    }

    /// The calibration for images of `width` x `height` (ingest learns the size from the first
    /// image): the ring as given, or the equirectangular frame of that size.
    pub fn with_image_size(self, width: u32, height: u32) -> Self {
        match self.camera {
            CameraModel::Equirect => Self {
                elevation_inner_deg: self.elevation_inner_deg,
                elevation_outer_deg: self.elevation_outer_deg,
                ..Self::equirect(width, height, self.first_column_angle)
            },
            CameraModel::Omni => Self {
                width,
                height,
                ..self
            },
        }
    }

    /// One line for people: the camera, the image size and the ring or the forward column.
    pub fn describe(&self) -> String {
        match self.camera {
            CameraModel::Equirect => format!(
                "equirect {}x{}, forward {:.1} degrees right of the centre column",
                self.width,
                self.height,
                self.first_column_angle.to_degrees()
            ),
            CameraModel::Omni => format!(
                "omni {}x{} ring centre ({:.1}, {:.1}) radii {:.1}-{:.1}",
                self.width,
                self.height,
                self.center_x,
                self.center_y,
                self.inner_radius,
                self.outer_radius
            ),
        }
    }

    /// Checks that the ring lies inside the image; names what is wrong.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        self.ring_fits().map_err(CalibrationError)
    }

    fn ring_fits(&self) -> Result<(), String> {
        let finite = [
            self.center_x,
            self.center_y,
            self.inner_radius,
            self.outer_radius,
            self.first_column_angle,
        ];
        if finite.iter().any(|v| !v.is_finite()) {
            return Err("a calibration value is not a finite number".into());
        }
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image size {}x{} is empty",
                self.width, self.height
            ));
        }
        if self.camera == CameraModel::Equirect {
            let band = [self.elevation_inner_deg, self.elevation_outer_deg];
            if !band.iter().all(|e| (-90.0..=90.0).contains(e)) || band[0] >= band[1] {
                return Err(format!(
                    "elevation band {} to {} degrees must lie within -90..90, lower first",
                    band[0], band[1]
                ));
            }
            return Ok(());
        }
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if !(0.0..w).contains(&self.center_x) || !(0.0..h).contains(&self.center_y) {
            return Err(format!(
                "centre ({}, {}) lies outside the {}x{} image",
                self.center_x, self.center_y, self.width, self.height
            ));
        }
        if !(self.inner_radius >= 0.0 && self.inner_radius < self.outer_radius) {
            return Err(format!(
                "inner radius {} must be at least 0 and below the outer radius {}",
                self.inner_radius, self.outer_radius
            ));
        }
        // A mirror cut by the frame is a ring (the part inside is the usable image); a rim that
        // lies mostly outside the image is a mistake.
        let inside = self.rim_inside();
        if inside < 0.25 {
            return Err(format!(
                "outer radius {} reaches beyond the image: {:.0} % of the rim around ({}, {}) lies in the {}x{} image (at least 25 %)",
                self.outer_radius,
                100.0 * inside,
                self.center_x,
                self.center_y,
                self.width,
                self.height
            ));
        }
        Ok(())
    }

    /// The share of the mirror's rim (the outer circle) inside the image: 1 for a ring that fits,
    /// less where the frame cuts it.
    pub fn rim_inside(&self) -> f64 {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let inside = (0..720)
            .filter(|k| {
                let a = f64::from(*k) * std::f64::consts::PI / 360.0;
                let x = self.center_x + self.outer_radius * a.cos();
                let y = self.center_y + self.outer_radius * a.sin();
                (-1.0..=w + 1.0).contains(&x) && (-1.0..=h + 1.0).contains(&y)
            })
            .count();
        inside as f64 / 720.0
    }

    pub fn read(path: &Path) -> Result<Self, ColdError> {
        let text = std::fs::read_to_string(path).map_err(io_err(path))?;
        let calib: Self = serde_json::from_str(&text).map_err(|e| ColdError::BadFile {
            path: path.into(),
            why: format!("not a calibration: {e}"),
        })?;
        calib.validate().map_err(|why| ColdError::BadFile {
            path: path.into(),
            why: why.to_string(),
        })?;
        Ok(calib)
    }
}

/// Facts about a sequence that COLD keeps in folder names: lab, part, illumination, sequence number.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SequenceFacts {
    pub lab: String,
    pub part: String,
    pub condition: String,
    pub sequence: String,
    /// Who made the images: "COLD" for the database, "omniloc simulate ..." for rendered ones.
    #[serde(default)]
    pub source: String,
}

impl SequenceFacts {
    /// The file `simulate` writes at the sequence root; real COLD folders have none.
    pub const FILE_NAME: &'static str = "sequence.json";

    /// Guesses from a path like `.../freiburg/seq2_cloudy1`: lab from the parent, condition and
    /// sequence from `seq<N>_<condition><K>`.
    pub fn guess(folder: &Path) -> Self {
        let name = folder.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let lab = folder
            .parent()
            .and_then(|p| p.file_name())
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_string();
        let (sequence, condition) = match name.split_once('_') {
            Some((seq, cond)) if seq.starts_with("seq") => (
                seq.to_string(),
                cond.trim_end_matches(|c: char| c.is_ascii_digit())
                    .to_string(),
            ),
            _ => (name.to_string(), String::new()),
        };
        Self {
            lab,
            part: String::new(),
            condition,
            sequence,
            source: "COLD".into(),
        }
    }
}

/// A COLD sequence folder, found on disk.
#[derive(Debug, Clone)]
pub struct SequenceFolder {
    pub root: PathBuf,
    /// The folder holding the images: `omni_cam/` when present, else the root itself.
    pub image_dir: PathBuf,
    pub places: PathBuf,
    pub odometry: Option<PathBuf>,
    pub calibration: Option<PathBuf>,
    pub facts: Option<PathBuf>,
}

impl SequenceFolder {
    pub fn open(root: &Path) -> Result<Self, ColdError> {
        if !root.is_dir() {
            return Err(ColdError::BadFile {
                path: root.into(),
                why: "not a folder".into(),
            });
        }
        let image_dir = image_dir_of(root);
        let places = root.join("localization").join("places.lst");
        if !places.is_file() {
            return Err(ColdError::BadFile {
                path: places,
                why: "missing: a COLD sequence needs localization/places.lst (room labels)".into(),
            });
        }
        let existing = |p: PathBuf| p.is_file().then_some(p);
        Ok(Self {
            odometry: existing(root.join("odom_scans").join("odom.tdf")),
            calibration: existing(image_dir.join(Calibration::FILE_NAME))
                .or_else(|| existing(root.join(Calibration::FILE_NAME))),
            facts: existing(root.join(SequenceFacts::FILE_NAME)),
            root: root.to_path_buf(),
            image_dir,
            places,
        })
    }

    /// The JPEG files in the image folder, sorted by name (COLD names sort by time within a sequence).
    pub fn image_files(&self) -> Result<Vec<PathBuf>, ColdError> {
        jpeg_files(&self.image_dir)
    }
}

/// Where a sequence folder keeps its images: `omni_cam/` when present, else the folder itself.
pub fn image_dir_of(root: &Path) -> PathBuf {
    let omni = root.join("omni_cam");
    if omni.is_dir() {
        omni
    } else {
        root.to_path_buf()
    }
}

/// Whether a path names a JPEG (`.jpg` or `.jpeg`, any case).
pub fn is_jpeg_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("jpeg") || e.eq_ignore_ascii_case("jpg"))
}

/// The JPEG files in `dir`, sorted by name (COLD names sort by time within a sequence).
pub fn jpeg_files(dir: &Path) -> Result<Vec<PathBuf>, ColdError> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let entry = entry.map_err(io_err(dir))?;
        let path = entry.path();
        if is_jpeg_name(&path) && path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_real_name() {
        let n =
            ImageName::parse("t1152291930.750647_x0.2008560_y-0.0070142_a-0.0349152.jpeg").unwrap();
        assert_eq!(
            n.time,
            ColdTime {
                sec: 1152291930,
                usec: 750647
            }
        );
        assert_eq!(
            n.pose,
            Pose2 {
                x: 0.2008560,
                y: -0.0070142,
                heading: -0.0349152
            }
        );
    }

    #[test]
    fn rejects_bad_names() {
        for bad in [
            "x.jpeg",
            "t1.5_x1_y2.jpeg",
            "t1.5_x1_y2_anan.jpeg",
            "t1.5_xinf_y2_a0.jpeg",
            "t1.5_x1_y2_a0.png",
            "t1.1234567_x1_y2_a0.jpeg",
        ] {
            assert!(ImageName::parse(bad).is_err(), "{bad} parsed");
        }
    }

    #[test]
    fn name_format_round_trips() {
        let n = ImageName {
            time: ColdTime { sec: 12, usec: 5 },
            pose: Pose2 {
                x: -1.5,
                y: 2.25,
                heading: 0.125,
            },
        };
        assert_eq!(n.format(), "t12.000005_x-1.500000_y2.250000_a0.125000.jpeg");
        assert_eq!(ImageName::parse(&n.format()).unwrap(), n);
    }

    #[test]
    fn guesses_facts_from_folder_names() {
        let f = SequenceFacts::guess(Path::new("/data/freiburg/seq2_cloudy1"));
        assert_eq!(
            (f.lab.as_str(), f.sequence.as_str(), f.condition.as_str()),
            ("freiburg", "seq2", "cloudy")
        );
    }

    #[test]
    fn calibration_outside_image_is_refused() {
        let mut c = Calibration::centred(640, 480);
        assert!(c.validate().is_ok());
        // A rim cut by the frame is a ring (only its top and bottom are outside) ...
        c.outer_radius = 300.0;
        assert!(c.validate().is_ok());
        assert!(
            c.rim_inside() > 0.4 && c.rim_inside() < 0.7,
            "{}",
            c.rim_inside()
        );
        // ... one mostly outside the image is not.
        c.outer_radius = 460.0;
        assert!(c.validate().unwrap_err().0.contains("beyond"));
        c = Calibration::centred(640, 480);
        c.center_x = 700.0;
        assert!(c.validate().unwrap_err().0.contains("outside"));
    }
}
