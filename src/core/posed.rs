//! A folder of images with a pose table -> one omniloc log: how many datasets and hand-held 360
//! cameras come, neither a robot's bag nor a COLD folder.
//!
//! The table is a CSV file with a header naming its columns, or a TUM trajectory
//! (`time tx ty tz qx qy qz qw`, space-separated, `#` comments):
//! - the image, by name (`image`, `image_name`, `name`, `file` or `filename`: its file name), or
//!   by time (`time`, `timestamp`, `stamp` or `t`, seconds): an image then matches the row
//!   nearest its own time (its file name is its time: `1699999999.25.jpg`, or ns, us or ms as a
//!   whole number) within the greatest gap allowed;
//! - `x`, `y` in metres; the heading in radians (`heading`, `yaw`, `theta`) or degrees (the same
//!   names ending in `_deg`);
//! - optionally `room`, or the rooms from a floor plan.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::cold::{self, Calibration, ColdTime, ImageName, Pose2, SequenceFacts};
use crate::ingest::{
    estimate_ring, nearest_in_time, write_log, IngestError, IngestParams, IngestReport, Planned,
    PlannedFrame,
};
use crate::params::Checked;
use crate::progress::Progress;
use crate::recording::plan::FloorPlan;

/// How a pose table is read (see the module's text).
#[derive(Debug, Clone)]
pub struct PosedParams {
    pub poses: PathBuf,
    /// An image matched by time takes the nearest row within this many seconds.
    pub max_pose_gap_s: f64,
    /// Rooms from a floor plan (GeoJSON), where the table has no room column.
    pub rooms: Option<PathBuf>,
}

/// One row of a pose table.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRow {
    /// Line in the file, from 1.
    line: usize,
    image: Option<String>,
    time: Option<f64>,
    pose: Pose2,
    room: Option<String>,
}

fn table_error(path: &Path, line: usize, why: impl std::fmt::Display) -> IngestError {
    IngestError::Folder {
        path: path.into(),
        why: format!("line {line}: {why}"),
    }
}

/// Reads a CSV pose table (with its header) or a TUM trajectory: the rows, or the first
/// refusal, naming the line.
pub fn read_pose_table(path: &Path) -> Result<Vec<PoseRow>, IngestError> {
    let bytes = std::fs::read(path).map_err(|e| IngestError::Folder {
        path: path.into(),
        why: e.to_string(),
    })?;
    let text = String::from_utf8(bytes).map_err(|_| IngestError::Folder {
        path: path.into(),
        why: "not UTF-8 text".into(),
    })?;
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .ok_or_else(|| IngestError::Folder {
            path: path.into(),
            why: "no rows".into(),
        })?;
    let tum = first.split_whitespace().count() == 8
        && first.split_whitespace().all(|f| f.parse::<f64>().is_ok());
    let rows = if tum {
        read_tum(path, &text)?
    } else {
        read_csv(path, &text)?
    };
    if rows.is_empty() {
        return Err(IngestError::Folder {
            path: path.into(),
            why: "no rows".into(),
        });
    }
    Ok(rows)
}

fn read_tum(path: &Path, text: &str) -> Result<Vec<PoseRow>, IngestError> {
    let mut rows = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse::<f64>)
            .collect::<Result<_, _>>()
            .map_err(|e| table_error(path, k + 1, format!("not a number: {e}")))?;
        let [t, x, y, _z, qx, qy, qz, qw] = v[..] else {
            return Err(table_error(
                path,
                k + 1,
                format!("{} fields; a TUM row is time tx ty tz qx qy qz qw", v.len()),
            ));
        };
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if !(norm > 0.5 && norm < 1.5) || v.iter().any(|f| !f.is_finite()) {
            return Err(table_error(
                path,
                k + 1,
                "the quaternion is not a rotation (or a value is not finite)",
            ));
        }
        // The heading is the rotation's yaw about z.
        let heading = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        rows.push(PoseRow {
            line: k + 1,
            image: None,
            time: Some(t),
            pose: Pose2 { x, y, heading },
            room: None,
        });
    }
    Ok(rows)
}

fn read_csv(path: &Path, text: &str) -> Result<Vec<PoseRow>, IngestError> {
    // The csv crate counts a record's line one short after CRLF line ends (as Python's csv
    // module and spreadsheets write them): read LF ends, so refusals name the right line.
    let text = text.replace("\r\n", "\n");
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| table_error(path, 1, e))?
        .iter()
        .map(str::to_ascii_lowercase)
        .collect();
    let column = |names: &[&str]| header.iter().position(|h| names.contains(&h.as_str()));
    let image = column(&["image", "image_name", "name", "file", "filename"]);
    let time = column(&["time", "timestamp", "stamp", "t"]);
    let (x, y) = (column(&["x"]), column(&["y"]));
    let radians = column(&["heading", "yaw", "theta"]);
    let degrees = column(&["heading_deg", "yaw_deg", "theta_deg"]);
    let room = column(&["room"]);
    let named = header.join(",");
    let (Some(x), Some(y)) = (x, y) else {
        return Err(table_error(
            path,
            1,
            format!("the header ({named}) names no x and y columns"),
        ));
    };
    if image.is_none() && time.is_none() {
        return Err(table_error(
            path,
            1,
            format!("the header ({named}) names neither an image column (image, name, file) nor a time column (time, timestamp)"),
        ));
    }
    let heading = match (radians, degrees) {
        (Some(c), None) => (c, 1.0),
        (None, Some(c)) => (c, std::f64::consts::PI / 180.0),
        (Some(_), Some(_)) => {
            return Err(table_error(
                path,
                1,
                "both a heading in radians and one in degrees: give one",
            ))
        }
        (None, None) => {
            return Err(table_error(
                path,
                1,
                format!("the header ({named}) names no heading column (heading or yaw in radians, heading_deg or yaw_deg in degrees)"),
            ))
        }
    };
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            table_error(path, line, e)
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let field = |c: usize| record.get(c).unwrap_or("");
        let number = |c: usize| -> Result<f64, IngestError> {
            let v = field(c);
            v.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    table_error(path, line, format!("{}: {v:?} is not a number", header[c]))
                })
        };
        rows.push(PoseRow {
            line,
            image: image.map(|c| {
                Path::new(field(c))
                    .file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
            }),
            time: time.map(number).transpose()?,
            pose: Pose2 {
                x: number(x)?,
                y: number(y)?,
                heading: crate::cold::wrap_angle(number(heading.0)? * heading.1),
            },
            room: room.map(|c| field(c).to_string()),
        });
    }
    Ok(rows)
}

/// An image's time from its file name: seconds (`1699999999.25.jpg`), or a whole number of
/// nanoseconds, microseconds or milliseconds since the epoch.
fn time_of_name(name: &str) -> Option<f64> {
    let stem = Path::new(name).file_stem()?.to_str()?;
    let v: f64 = stem
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite() && *v >= 0.0)?;
    Some(if v >= 1e17 {
        v / 1e9
    } else if v >= 1e14 {
        v / 1e6
    } else if v >= 1e11 {
        v / 1e3
    } else {
        v
    })
}

/// Ingests a folder of JPEGs with a pose table into one log at `output`; nothing is left there
/// on error. The camera and the checks are as for COLD folders (`params`).
pub fn ingest_posed(
    folder: &Path,
    posed: &PosedParams,
    output: &Path,
    params: &Checked<IngestParams>,
    progress: &dyn Progress,
) -> Result<IngestReport, IngestError> {
    let start = std::time::Instant::now();
    let rows = read_pose_table(&posed.poses)?;
    let plan = posed
        .rooms
        .as_ref()
        .map(|p| {
            FloorPlan::read(p).map_err(|e| IngestError::Folder {
                path: p.clone(),
                why: e.to_string(),
            })
        })
        .transpose()?;
    if plan.is_some() && rows.iter().any(|r| r.room.is_some()) {
        return Err(IngestError::Folder {
            path: posed.poses.clone(),
            why: "has a room column and --rooms gives a plan too: give one".into(),
        });
    }
    let dir = cold::image_dir_of(folder);
    let files = cold::jpeg_files(&dir)?;
    if files.is_empty() {
        return Err(IngestError::Folder {
            path: dir,
            why: "no JPEG images (*.jpg, *.jpeg) in this folder".into(),
        });
    }
    let mut report = IngestReport::default();
    let by_name = rows[0].image.is_some();
    let mut used = vec![false; rows.len()];
    let named: HashMap<&str, usize> = rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.image.as_deref().map(|n| (n, i)))
        .collect();
    let mut by_time: Vec<(f64, usize)> = rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.time.map(|t| (t, i)))
        .collect();
    by_time.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut frames = Vec::with_capacity(files.len());
    for path in files {
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let matched: Result<(usize, f64), String> = if by_name {
            named
                .get(name.as_str())
                .map(|&i| (i, rows[i].time.unwrap_or(i as f64)))
                .ok_or_else(|| format!("not in {}", posed.poses.display()))
        } else {
            match time_of_name(&name) {
                None => Err(format!(
                    "matching by time needs image names that are their time (seconds, or ns, us or ms as a whole number: 1699999999.25.jpg), as {} has no image column",
                    posed.poses.display()
                )),
                Some(t) => nearest_in_time(&by_time, t, posed.max_pose_gap_s)
                    .map(|&i| (i, t))
                    .ok_or_else(|| {
                        format!(
                            "no row of {} within {} s of its time {t}",
                            posed.poses.display(),
                            posed.max_pose_gap_s
                        )
                    }),
            }
        };
        let (i, time) = match matched {
            Ok(m) => m,
            Err(why) if params.skip_bad => {
                report.skipped.push((path, why));
                continue;
            }
            Err(why) => return Err(IngestError::BadImage { path, why }),
        };
        used[i] = true;
        let row = &rows[i];
        let room = match (&row.room, &plan) {
            (Some(r), _) => r.clone(),
            (None, Some(plan)) => plan
                .room_at(row.pose.x, row.pose.y)
                .unwrap_or_default()
                .to_string(),
            (None, None) => String::new(),
        };
        frames.push(PlannedFrame {
            path,
            name,
            image: ImageName {
                time: ColdTime::from_nanos((time * 1e9).round().max(0.0) as u64),
                pose: row.pose,
            },
            room,
        });
    }
    if by_name {
        if let Some((i, _)) = used.iter().enumerate().find(|(_, u)| !**u) {
            let why = format!(
                "names image {:?}, which is not in {}",
                rows[i].image.as_deref().unwrap_or(""),
                dir.display()
            );
            if !params.skip_bad {
                return Err(table_error(&posed.poses, rows[i].line, why));
            }
            report.skipped.push((posed.poses.clone(), why));
        }
    }
    let calibration = match params.calibration {
        Some(c) => c,
        None => {
            let beside = dir.join(Calibration::FILE_NAME);
            if beside.is_file() {
                Calibration::read(&beside)?
            } else {
                let ring = estimate_ring(&dir)?;
                let c = ring.calibration(ring.width, ring.height);
                report.estimated_ring = Some(ring);
                c
            }
        }
    };
    let mut facts = SequenceFacts::guess(folder);
    facts.source = format!("images with a pose table ({})", posed.poses.display());
    params.override_facts(&mut facts);
    let mut report = write_log(
        Planned {
            frames,
            odometry: Vec::new(),
            calibration,
            facts,
            sources: vec![
                folder.display().to_string(),
                posed.poses.display().to_string(),
            ],
        },
        output,
        params,
        report,
        progress,
    )?;
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_csv_by_name_and_tum_tables() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("poses.csv");
        // As Python's csv module writes it: CRLF, quotes where a field has a comma.
        std::fs::write(
            &csv,
            "image,x,y,heading_deg,room\r\nimages/a.jpg,1.5,-2,90,\"kitchen, north\"\r\nb.jpg,0,0,-180,hall\r\n",
        )
        .unwrap();
        let rows = read_pose_table(&csv).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].image.as_deref(), Some("a.jpg"));
        assert_eq!(rows[0].room.as_deref(), Some("kitchen, north"));
        assert!((rows[0].pose.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(rows[1].line, 3);
        let tum = dir.path().join("traj.txt");
        // A quarter turn about z.
        let q = std::f64::consts::FRAC_PI_4.sin();
        std::fs::write(
            &tum,
            format!("# time tx ty tz qx qy qz qw\n10.5 1 2 0 0 0 {q} {q}\n"),
        )
        .unwrap();
        let rows = read_pose_table(&tum).unwrap();
        assert_eq!(rows[0].time, Some(10.5));
        assert!((rows[0].pose.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert_eq!((rows[0].pose.x, rows[0].pose.y), (1.0, 2.0));
    }

    #[test]
    fn refusals_name_the_row() {
        let dir = tempfile::tempdir().unwrap();
        let bad = |text: &str| {
            let p = dir.path().join("p.csv");
            std::fs::write(&p, text).unwrap();
            read_pose_table(&p).unwrap_err().to_string()
        };
        let e = bad("image,x,y,heading\na.jpg,1,2,0\nb.jpg,one,2,0\n");
        assert!(
            e.contains("line 3") && e.contains("\"one\" is not a number"),
            "{e}"
        );
        assert!(bad("image,x,heading\na.jpg,1,0\n").contains("no x and y"));
        assert!(bad("x,y,heading\n1,2,0\n").contains("neither an image column"));
        assert!(bad("image,x,y\na.jpg,1,2\n").contains("no heading column"));
        let e = bad("0 1 2 0 0 0 0 0\n");
        assert!(e.contains("line 1") && e.contains("not a rotation"), "{e}");
    }

    #[test]
    fn image_names_give_their_time() {
        let near = |name: &str| time_of_name(name).map(|t| (t - 1699999999.25).abs() < 1e-6);
        assert_eq!(near("1699999999.25.jpg"), Some(true));
        assert_eq!(near("1699999999250000000.jpg"), Some(true));
        assert_eq!(near("1699999999250000.jpg"), Some(true));
        assert_eq!(near("1699999999250.jpeg"), Some(true));
        assert_eq!(time_of_name("frame_0001.jpg"), None);
    }
}
