//! Wheel odometry as a motion model: the motion between two poses in the robot's frame, odometry
//! poses at any frame time, and the odometry's noise measured against ground truth.
//!
//! The noise model is the textbook one for wheel odometry (Thrun, Burgard and Fox, *Probabilistic
//! Robotics*, 5.4): each component of a step's motion (forward, sideways, turn) is wrong by a normal
//! error whose standard deviation grows with the distance driven and the angle turned,
//! `sigma = base + per_metre * distance + per_radian * |turn|`. The three coefficients of each
//! component are fitted to a training log's odometry against its ground truth, so the map carries
//! the noise of the robot that recorded it instead of a guess.

use serde::{Deserialize, Serialize};

use crate::cold::{wrap_angle, OdometrySample, Pose2};

/// The motion from one pose to the next, in the first pose's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Motion {
    pub forward: f64,
    pub side: f64,
    pub turn: f64,
}

impl Motion {
    pub fn between(from: &Pose2, to: &Pose2) -> Motion {
        let (s, c) = from.heading.sin_cos();
        let (dx, dy) = (to.x - from.x, to.y - from.y);
        Motion {
            forward: dx * c + dy * s,
            side: -dx * s + dy * c,
            turn: wrap_angle(to.heading - from.heading),
        }
    }

    /// The pose reached from `from` by this motion.
    pub fn apply(&self, from: &Pose2) -> Pose2 {
        let (s, c) = from.heading.sin_cos();
        Pose2 {
            x: from.x + self.forward * c - self.side * s,
            y: from.y + self.forward * s + self.side * c,
            heading: wrap_angle(from.heading + self.turn),
        }
    }

    pub fn distance(&self) -> f64 {
        self.forward.hypot(self.side)
    }
}

/// Odometry samples of one log, for poses at frame times.
#[derive(Debug, Clone)]
pub struct OdometryTrack {
    times: Vec<u64>,
    poses: Vec<Pose2>,
}

/// How far outside the recorded samples a frame may lie and still get a pose (s): one COLD frame.
const EDGE_NANOS: u64 = 250_000_000;

impl OdometryTrack {
    /// `None` for no samples. Samples may come in any order; repeated times keep the first.
    pub fn new(mut samples: Vec<OdometrySample>) -> Option<OdometryTrack> {
        samples.sort_by_key(|s| s.time);
        samples.dedup_by_key(|s| s.time);
        if samples.is_empty() {
            return None;
        }
        Some(OdometryTrack {
            times: samples.iter().map(|s| s.time.nanos()).collect(),
            poses: samples.iter().map(|s| s.pose).collect(),
        })
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The odometry pose at `nanos`, interpolated between the samples around it (linearly, the
    /// heading along the shorter arc); `None` outside the recording.
    pub fn at(&self, nanos: u64) -> Option<Pose2> {
        let first = *self.times.first()?;
        let last = *self.times.last()?;
        if nanos + EDGE_NANOS < first || nanos > last + EDGE_NANOS {
            return None;
        }
        let after = self.times.partition_point(|&t| t < nanos);
        if after == 0 {
            return Some(self.poses[0]);
        }
        if after == self.times.len() {
            return self.poses.last().copied();
        }
        let (t0, t1) = (self.times[after - 1], self.times[after]);
        let (a, b) = (self.poses[after - 1], self.poses[after]);
        let f = (nanos - t0) as f64 / (t1 - t0).max(1) as f64;
        Some(Pose2 {
            x: a.x + (b.x - a.x) * f,
            y: a.y + (b.y - a.y) * f,
            heading: wrap_angle(a.heading + wrap_angle(b.heading - a.heading) * f),
        })
    }
}

/// `sigma = base + per_metre * distance + per_radian * |turn|` for one motion component.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseTerms {
    pub base: f64,
    pub per_metre: f64,
    pub per_radian: f64,
}

impl NoiseTerms {
    fn sigma(&self, m: &Motion) -> f64 {
        self.base + self.per_metre * m.distance() + self.per_radian * m.turn.abs()
    }
}

/// The odometry's systematic error (what UMBmark-style calibration removes): a wheel-radius scale
/// on the distance driven, a heading bias per metre (unequal wheels) and a scale on the angle
/// turned (the wheel base). The same robot drifts the same way on another day, so the tracker
/// corrects it before adding the noise; how far the correction holds is measured with the drift
/// doubled (README).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Systematic {
    /// True forward = odometry forward * (1 + forward_scale).
    pub forward_scale: f64,
    /// Radians of heading error per metre driven.
    pub turn_per_metre: f64,
    /// True turn = odometry turn * (1 + turn_scale) + turn_per_metre * distance.
    pub turn_scale: f64,
}

impl Systematic {
    fn fit(steps: &[(Motion, Motion)]) -> Systematic {
        let (mut ff, mut fe) = (0.0, 0.0);
        for (o, t) in steps {
            ff += o.forward * o.forward;
            fe += o.forward * (t.forward - o.forward);
        }
        let rows: Vec<[f64; 3]> = steps
            .iter()
            .map(|(o, _)| [o.distance(), o.turn, 0.0])
            .collect();
        let y: Vec<f64> = steps
            .iter()
            .map(|(o, t)| wrap_angle(t.turn - o.turn))
            .collect();
        let mut a = vec![vec![0.0f64; 3]; 2];
        for (r, yy) in rows.iter().zip(&y) {
            for p in 0..2 {
                a[p][2] += r[p] * yy;
                for q in 0..2 {
                    a[p][q] += r[p] * r[q];
                }
            }
        }
        for (p, row) in a.iter_mut().enumerate() {
            row[p] += 1e-9;
        }
        let turn = solve_normal_equations(a);
        Systematic {
            forward_scale: if ff > 1e-12 { fe / ff } else { 0.0 },
            turn_per_metre: turn[0],
            turn_scale: turn[1],
        }
    }

    /// The odometry motion with the systematic error taken out.
    pub fn correct(&self, m: &Motion) -> Motion {
        Motion {
            forward: m.forward * (1.0 + self.forward_scale),
            side: m.side,
            turn: m.turn * (1.0 + self.turn_scale) + self.turn_per_metre * m.distance(),
        }
    }
}

/// The odometry's error per step, as measured on training logs (stored in the map).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OdometryNoise {
    /// Removed before the noise terms apply.
    pub systematic: Systematic,
    /// Metres.
    pub forward: NoiseTerms,
    /// Metres.
    pub side: NoiseTerms,
    /// Radians.
    pub turn: NoiseTerms,
    /// Steps (pairs of consecutive frames) it was fitted on.
    pub steps: usize,
    /// Root mean square error per step of each component over those steps, after the
    /// systematic correction.
    pub rms: Motion,
}

/// The fewest steps a noise estimate is made from.
pub const MIN_STEPS: usize = 20;

/// Floors on each sigma: the odometry is never trusted beyond a millimetre and a tenth of a degree
/// per step, whatever a short, smooth training log suggests.
const FLOOR_METRES: f64 = 0.001;
const FLOOR_RADIANS: f64 = 0.0017;

impl OdometryNoise {
    /// Fits the noise terms to pairs of (odometry motion, true motion) of consecutive frames.
    /// `None` with fewer than [`MIN_STEPS`] steps.
    pub fn fit(steps: &[(Motion, Motion)]) -> Option<OdometryNoise> {
        if steps.len() < MIN_STEPS {
            return None;
        }
        let systematic = Systematic::fit(steps);
        let steps: Vec<(Motion, Motion)> = steps
            .iter()
            .map(|(o, t)| (systematic.correct(o), *t))
            .collect();
        let steps = &steps[..];
        let rows: Vec<[f64; 3]> = steps
            .iter()
            .map(|(odo, _)| [1.0, odo.distance(), odo.turn.abs()])
            .collect();
        // The mean absolute error of a normal error is sigma * sqrt(2 / pi): fit the absolute
        // errors (what is left after the systematic correction), then scale.
        let scale = (std::f64::consts::PI / 2.0).sqrt();
        let fit = |error: &dyn Fn(&Motion, &Motion) -> f64| {
            let y: Vec<f64> = steps.iter().map(|(o, t)| error(o, t).abs()).collect();
            let c = nonnegative_least_squares(&rows, &y);
            NoiseTerms {
                base: c[0] * scale,
                per_metre: c[1] * scale,
                per_radian: c[2] * scale,
            }
        };
        let rms = |error: &dyn Fn(&Motion, &Motion) -> f64| {
            (steps.iter().map(|(o, t)| error(o, t).powi(2)).sum::<f64>() / steps.len() as f64)
                .sqrt()
        };
        let forward = |o: &Motion, t: &Motion| t.forward - o.forward;
        let side = |o: &Motion, t: &Motion| t.side - o.side;
        let turn = |o: &Motion, t: &Motion| wrap_angle(t.turn - o.turn);
        Some(OdometryNoise {
            systematic,
            forward: fit(&forward),
            side: fit(&side),
            turn: fit(&turn),
            steps: steps.len(),
            rms: Motion {
                forward: rms(&forward),
                side: rms(&side),
                turn: rms(&turn),
            },
        })
    }

    /// The sigmas of (forward, side, turn) for one odometry step.
    pub fn sigmas(&self, m: &Motion) -> Motion {
        Motion {
            forward: self.forward.sigma(m).max(FLOOR_METRES),
            side: self.side.sigma(m).max(FLOOR_METRES),
            turn: self.turn.sigma(m).max(FLOOR_RADIANS),
        }
    }

    pub fn describe(&self) -> String {
        let t = |n: &NoiseTerms, unit: &str, k: f64| {
            format!(
                "{:.3}{unit} + {:.3}{unit}/m + {:.3}{unit}/rad",
                n.base * k,
                n.per_metre * k,
                n.per_radian * k
            )
        };
        format!(
            "systematic: forward scale {:+.2} %, heading {:+.3} deg/m, turn scale {:+.2} %; noise: forward {}, side {}, turn {} (fitted on {} steps)",
            self.systematic.forward_scale * 100.0,
            self.systematic.turn_per_metre.to_degrees(),
            self.systematic.turn_scale * 100.0,
            t(&self.forward, " m", 1.0),
            t(&self.side, " m", 1.0),
            t(&self.turn, " deg", 180.0 / std::f64::consts::PI),
            self.steps
        )
    }
}

/// The (odometry, truth) motion between consecutive frames, for [`OdometryNoise::fit`]:
/// `frames` are (time in ns, true pose) in log order.
pub fn step_pairs(track: &OdometryTrack, frames: &[(u64, Pose2)]) -> Vec<(Motion, Motion)> {
    frames
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (track.at(w[0].0)?, track.at(w[1].0)?);
            Some((Motion::between(&a, &b), Motion::between(&w[0].1, &w[1].1)))
        })
        .collect()
}

/// Least squares with every coefficient kept at or above zero (a negative noise term means
/// nothing), by the active-set idea on three unknowns: fit, drop the most negative, refit.
/// Written here because three unknowns do not warrant a solver crate.
fn nonnegative_least_squares(rows: &[[f64; 3]], y: &[f64]) -> [f64; 3] {
    let mut active = [true; 3];
    loop {
        let idx: Vec<usize> = (0..3).filter(|&j| active[j]).collect();
        let k = idx.len();
        if k == 0 {
            return [0.0; 3];
        }
        let mut a = vec![vec![0.0f64; k + 1]; k];
        for (r, &yy) in rows.iter().zip(y) {
            for (p, &i) in idx.iter().enumerate() {
                a[p][k] += r[i] * yy;
                for (q, &j) in idx.iter().enumerate() {
                    a[p][q] += r[i] * r[j];
                }
            }
        }
        // A column of zeros (no turning in the log, say) makes the system singular: a small
        // ridge keeps it solvable and sends that coefficient to zero.
        for (p, row) in a.iter_mut().enumerate() {
            row[p] += 1e-9;
        }
        let solved = solve_normal_equations(a);
        let mut out = [0.0f64; 3];
        for (p, &i) in idx.iter().enumerate() {
            out[i] = solved[p];
        }
        match (0..3)
            .filter(|&j| active[j] && out[j] < 0.0)
            .min_by(|&a, &b| out[a].total_cmp(&out[b]))
        {
            Some(j) => active[j] = false,
            None => return out,
        }
    }
}

/// Gaussian elimination with partial pivoting on an augmented k x (k + 1) system (k <= 3).
fn solve_normal_equations(mut a: Vec<Vec<f64>>) -> Vec<f64> {
    let k = a.len();
    for c in 0..k {
        let pivot = (c..k)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap_or(c);
        a.swap(c, pivot);
        let d = a[c][c];
        if d.abs() < 1e-300 {
            return vec![0.0; k];
        }
        let pivot = a[c].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / d;
                for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                    *x -= f * p;
                }
            }
        }
    }
    (0..k).map(|i| a[i][k] / a[i][i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cold::ColdTime;
    use crate::rng::Rng;

    fn pose(x: f64, y: f64, heading: f64) -> Pose2 {
        Pose2 { x, y, heading }
    }

    #[test]
    fn motion_round_trips() {
        let a = pose(1.0, 2.0, 2.5);
        let b = pose(-0.5, 3.0, -2.9);
        let m = Motion::between(&a, &b);
        let c = m.apply(&a);
        assert!((c.x - b.x).abs() < 1e-12 && (c.y - b.y).abs() < 1e-12);
        assert!(wrap_angle(c.heading - b.heading).abs() < 1e-12);
        // Driving forward along heading pi/2 is +y in the world.
        let up = Motion {
            forward: 1.0,
            side: 0.0,
            turn: 0.0,
        }
        .apply(&pose(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!(up.x.abs() < 1e-12 && (up.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn interpolates_between_samples_and_refuses_far_outside() {
        let at = |s: u64| ColdTime { sec: s, usec: 0 };
        let track = OdometryTrack::new(vec![
            OdometrySample {
                time: at(11),
                pose: pose(1.0, 0.0, 3.0),
            },
            OdometrySample {
                time: at(10),
                pose: pose(0.0, 0.0, -3.0),
            },
        ])
        .unwrap();
        let mid = track.at(10_500_000_000).unwrap();
        assert!((mid.x - 0.5).abs() < 1e-12);
        // The short way round from -3 to 3 rad passes pi.
        assert!(
            (mid.heading.abs() - std::f64::consts::PI).abs() < 0.01,
            "{}",
            mid.heading
        );
        assert!(track.at(9_000_000_000).is_none());
        assert!(track.at(12_000_000_000).is_none());
        assert!(OdometryTrack::new(vec![]).is_none());
    }

    #[test]
    fn fit_recovers_the_noise_that_made_the_data() {
        let mut rng = Rng::new(5);
        let steps: Vec<(Motion, Motion)> = (0..4000)
            .map(|i| {
                // Driving, turning on the spot, both, and standing, as a robot's log has them.
                let (forward, turn) = match i % 4 {
                    0 => (0.06, 0.0),
                    1 => (0.0, 0.12),
                    2 => (0.06, 0.12),
                    _ => (0.0, 0.0),
                };
                let truth = Motion {
                    forward,
                    side: 0.0,
                    turn,
                };
                let odo = Motion {
                    forward: truth.forward + 0.05 * truth.distance() * rng.normal(),
                    side: truth.side + 0.002 * rng.normal(),
                    turn: truth.turn + (0.001 + 0.1 * truth.turn.abs()) * rng.normal(),
                };
                (odo, truth)
            })
            .collect();
        let n = OdometryNoise::fit(&steps).unwrap();
        let drive = Motion {
            forward: 0.06,
            side: 0.0,
            turn: 0.0,
        };
        let spin = Motion {
            forward: 0.0,
            side: 0.0,
            turn: 0.12,
        };
        let close = |a: f64, b: f64| (a - b).abs() < 0.25 * b;
        assert!(close(n.sigmas(&drive).forward, 0.003), "{n:?}");
        assert!(close(n.sigmas(&drive).side, 0.002), "{n:?}");
        assert!(close(n.sigmas(&spin).turn, 0.013), "{n:?}");
        assert!(n.forward.per_metre >= 0.0 && n.turn.per_radian >= 0.0);
        assert!(OdometryNoise::fit(&steps[..5]).is_none());
    }
}
