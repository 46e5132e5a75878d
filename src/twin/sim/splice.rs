//! Recordings made from recordings, for testing trackers: a kidnapped robot.

use std::path::Path;

use crate::cold::{ColdTime, OdometrySample};
use crate::log::{Log, LogError, LogWriter, ODOMETRY_TOPIC};
use crate::odometry::{Motion, OdometryTrack};

/// What [`kidnap`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Kidnap {
    pub frames: usize,
    /// The first frame of the second recording (where the robot was carried away).
    pub at: usize,
}

/// Writes `out`: the frames of `first` before its middle, then those of `second` from the frame
/// of its middle half farthest from where the robot stood, as one recording. The robot is carried off between the two without its wheels turning: the
/// odometry goes on from where it stood, and time runs on by one frame period. A tracker that
/// locks on never finds its way back; one that recovers does, some frames after `Kidnap::at`.
pub fn kidnap(first: &Path, second: &Path, out: &Path) -> Result<Kidnap, LogError> {
    let a = Log::open(first)?;
    let b = Log::open(second)?;
    let frames_a: Vec<_> = a.frames()?.collect::<Result<_, _>>()?;
    let frames_b: Vec<_> = b.frames()?.collect::<Result<_, _>>()?;
    let odometry = |log: &Log| -> Result<Option<OdometryTrack>, LogError> {
        if !log.has_topic(ODOMETRY_TOPIC) {
            return Ok(None);
        }
        Ok(OdometryTrack::new(
            log.odometry()?.collect::<Result<_, _>>()?,
        ))
    };
    let (odo_a, odo_b) = (odometry(&a)?, odometry(&b)?);
    let head = &frames_a[..frames_a.len() / 2];
    let stood_at = head.last().map(|f| f.pose);
    let n = frames_b.len();
    let start = (n / 4..(3 * n / 4).max(n / 4 + 1).min(n))
        .max_by(|&i, &j| {
            let d = |k: usize| stood_at.map_or(0.0, |p| p.distance(&frames_b[k].pose));
            d(i).total_cmp(&d(j)).then(j.cmp(&i))
        })
        .unwrap_or(n / 2);
    let tail = &frames_b[start.min(n)..];
    let missing = |log: &Log, why: &str| LogError::Layout {
        path: log.path().into(),
        why: why.into(),
    };
    if head.is_empty() || tail.is_empty() {
        return Err(missing(
            &a,
            "too few frames to splice (at least 2 in each log)",
        ));
    }
    let period = if head.len() > 1 {
        (head[head.len() - 1].time.nanos() - head[0].time.nanos()) / (head.len() as u64 - 1)
    } else {
        204_000_000
    };
    let shift = head[head.len() - 1].time.nanos() + period;
    let tail_start = tail[0].time.nanos();
    let mut w = LogWriter::create(out)?;
    for f in head {
        w.write_frame(f.time, &f.image_name, &f.jpeg, &f.pose, &f.room)?;
        if let Some(p) = odo_a.as_ref().and_then(|o| o.at(f.time.nanos())) {
            w.write_odometry(&OdometrySample {
                time: f.time,
                pose: p,
            })?;
        }
    }
    let stood = odo_a
        .as_ref()
        .and_then(|o| o.at(head[head.len() - 1].time.nanos()));
    for f in tail {
        let time = ColdTime::from_nanos(f.time.nanos() - tail_start + shift);
        w.write_frame(time, &f.image_name, &f.jpeg, &f.pose, &f.room)?;
        let moved = odo_b
            .as_ref()
            .and_then(|o| Some(Motion::between(&o.at(tail_start)?, &o.at(f.time.nanos())?)));
        if let (Some(s), Some(m)) = (stood, moved) {
            w.write_odometry(&OdometrySample {
                time,
                pose: m.apply(&s),
            })?;
        }
    }
    let mut info = a.info()?.clone();
    info.frames = head.len() + tail.len();
    info.facts.sequence = format!("{}+kidnap", info.facts.sequence);
    w.finish(&info)?;
    Ok(Kidnap {
        frames: head.len() + tail.len(),
        at: head.len(),
    })
}

/// Writes `out`: the frames of `log` from frame `from` on, with their odometry: a recording that
/// starts somewhere along a tour, for measuring how a tracker localizes from no prior.
pub fn excerpt(log: &Path, from: usize, out: &Path) -> Result<usize, LogError> {
    let source = Log::open(log)?;
    let odometry = if source.has_topic(ODOMETRY_TOPIC) {
        OdometryTrack::new(source.odometry()?.collect::<Result<_, _>>()?)
    } else {
        None
    };
    let mut w = LogWriter::create(out)?;
    let mut frames = 0usize;
    for f in source.frames()? {
        let f = f?;
        if f.index < from {
            continue;
        }
        w.write_frame(f.time, &f.image_name, &f.jpeg, &f.pose, &f.room)?;
        if let Some(p) = odometry.as_ref().and_then(|o| o.at(f.time.nanos())) {
            w.write_odometry(&OdometrySample {
                time: f.time,
                pose: p,
            })?;
        }
        frames += 1;
    }
    if frames == 0 {
        return Err(LogError::Layout {
            path: log.into(),
            why: format!("no frames from frame {from} on"),
        });
    }
    let mut info = source.info()?.clone();
    info.frames = frames;
    info.facts.sequence = format!("{}+from{from}", info.facts.sequence);
    w.finish(&info)?;
    Ok(frames)
}
