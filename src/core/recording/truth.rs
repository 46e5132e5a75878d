//! Poses at an image's time: a topic's poses interpolated, or a transform chain composed through
//! `/tf` and `/tf_static`, each within a largest gap to the samples either side.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::messages::{Pose3, Transform};
use crate::cold::Pose2;

/// Poses of one source, sorted by time.
#[derive(Debug, Clone, Default)]
pub struct PoseTrack {
    samples: Vec<(u64, Pose3)>,
}

/// Two frames the transforms never connect, and what the parent frame does reach.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct TfError(pub String);

/// Why no pose is had at a time.
#[derive(Debug, Clone, PartialEq)]
pub enum Miss {
    /// No sample within the gap on one side (or both).
    Gap,
}

impl PoseTrack {
    pub fn push(&mut self, stamp_ns: u64, pose: Pose3) {
        self.samples.push((stamp_ns, pose));
    }

    /// Sorts by time (stable: of equal stamps, the later message wins at lookup).
    pub fn finish(&mut self) {
        self.samples.sort_by_key(|s| s.0);
    }

    pub fn samples(&self) -> &[(u64, Pose3)] {
        &self.samples
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn last_time(&self) -> Option<u64> {
        self.samples.last().map(|s| s.0)
    }

    /// The pose at `t`: interpolated between the samples either side when each is at most
    /// `max_gap_ns` away (a sample at `t` itself is taken as it is).
    pub fn at(&self, t: u64, max_gap_ns: u64) -> Result<Pose3, Miss> {
        let k = self.samples.partition_point(|s| s.0 <= t);
        // samples[..k] are at or before t.
        let before = k.checked_sub(1).map(|i| &self.samples[i]);
        let after = self.samples.get(k);
        match (before, after) {
            (Some(b), _) if b.0 == t => Ok(b.1),
            (Some(b), Some(a)) if t - b.0 <= max_gap_ns && a.0 - t <= max_gap_ns => {
                let f = (t - b.0) as f64 / (a.0 - b.0) as f64;
                Ok(interpolate(&b.1, &a.1, f))
            }
            _ => Err(Miss::Gap),
        }
    }
}

fn iso(p: &Pose3) -> Isometry3<f64> {
    let [x, y, z] = p.translation;
    let [qx, qy, qz, qw] = p.rotation;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

fn pose_of(i: &Isometry3<f64>) -> Pose3 {
    let q = i.rotation.quaternion();
    Pose3 {
        translation: [i.translation.x, i.translation.y, i.translation.z],
        rotation: [q.i, q.j, q.k, q.w],
    }
}

/// Linear in translation, spherical in rotation.
pub fn interpolate(a: &Pose3, b: &Pose3, f: f64) -> Pose3 {
    let (ia, ib) = (iso(a), iso(b));
    let t = ia.translation.vector.lerp(&ib.translation.vector, f);
    let r = ia
        .rotation
        .try_slerp(&ib.rotation, f, 1e-9)
        .unwrap_or(ia.rotation);
    pose_of(&Isometry3::from_parts(Translation3::from(t), r))
}

/// The planar pose of a 3-D one: x, y and the heading (yaw about z).
pub fn planar(p: &Pose3) -> Pose2 {
    let (_, _, yaw) = iso(p).rotation.euler_angles();
    Pose2 {
        x: p.translation[0],
        y: p.translation[1],
        heading: yaw,
    }
}

/// A TF tree: each child's transform from its parent, over time or static.
#[derive(Debug, Default)]
pub struct TfTree {
    moving: BTreeMap<String, (String, PoseTrack)>,
    fixed: BTreeMap<String, (String, Pose3)>,
}

impl TfTree {
    pub fn add(&mut self, t: &Transform, is_static: bool) {
        if is_static {
            self.fixed
                .insert(t.child.clone(), (t.parent.clone(), t.pose));
        } else {
            self.moving
                .entry(t.child.clone())
                .or_insert_with(|| (t.parent.clone(), PoseTrack::default()))
                .1
                .push(t.stamp_ns, t.pose);
        }
    }

    pub fn finish(&mut self) {
        for (_, track) in self.moving.values_mut() {
            track.finish();
        }
    }

    fn parent_of(&self, child: &str) -> Option<&str> {
        self.fixed
            .get(child)
            .map(|(p, _)| p.as_str())
            .or_else(|| self.moving.get(child).map(|(p, _)| p.as_str()))
    }

    pub fn frames(&self) -> BTreeSet<String> {
        let mut all = BTreeSet::new();
        for (c, (p, _)) in &self.fixed {
            all.insert(c.clone());
            all.insert(p.clone());
        }
        for (c, (p, _)) in &self.moving {
            all.insert(c.clone());
            all.insert(p.clone());
        }
        all
    }

    /// Frames connected to `frame` through the tree, itself included.
    fn component(&self, frame: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::from([frame.to_string()]);
        let mut queue = VecDeque::from([frame.to_string()]);
        while let Some(f) = queue.pop_front() {
            let mut next: Vec<String> = Vec::new();
            if let Some(p) = self.parent_of(&f) {
                next.push(p.to_string());
            }
            next.extend(
                self.fixed
                    .keys()
                    .chain(self.moving.keys())
                    .filter(|c| self.parent_of(c) == Some(f.as_str()))
                    .cloned(),
            );
            for n in next {
                if seen.insert(n.clone()) {
                    queue.push_back(n);
                }
            }
        }
        seen
    }

    /// The chain from `frame` up to the root: each step's child frame.
    fn up(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        let mut f = frame.to_string();
        while let Some(p) = self.parent_of(&f) {
            if out.iter().any(|x| x == p) || out.len() > 1000 {
                break;
            }
            out.push(p.to_string());
            f = p.to_string();
        }
        out
    }

    /// Whether `parent` and `child` are connected at all; the error lists what `parent` reaches.
    pub fn check_connects(&self, parent: &str, child: &str) -> Result<(), TfError> {
        self.connection(parent, child).map_err(TfError)
    }

    fn connection(&self, parent: &str, child: &str) -> Result<(), String> {
        let reach = self.component(parent);
        if reach.contains(child) {
            return Ok(());
        }
        let known = self.frames();
        if !known.contains(parent) || !known.contains(child) {
            let missing = if known.contains(parent) {
                child
            } else {
                parent
            };
            return Err(format!(
                "no transform mentions frame {missing:?} (frames in /tf and /tf_static: {})",
                known.into_iter().collect::<Vec<_>>().join(", ")
            ));
        }
        Err(format!(
            "the TF chain {parent} -> {child} does not connect: {parent} reaches {}; {child} reaches {}",
            reach.into_iter().collect::<Vec<_>>().join(", "),
            self.component(child).into_iter().collect::<Vec<_>>().join(", ")
        ))
    }

    /// `child`'s pose in `parent` at `t`, composed along the tree.
    pub fn lookup(
        &self,
        parent: &str,
        child: &str,
        t: u64,
        max_gap_ns: u64,
    ) -> Result<Pose3, Miss> {
        let up_child = self.up(child);
        let up_parent = self.up(parent);
        let Some(common) = up_child.iter().find(|f| up_parent.contains(f)).cloned() else {
            return Err(Miss::Gap);
        };
        // T(common <- child) and T(common <- parent); answer = T(common <- parent)^-1 T(common <- child).
        let to_common = |chain: &[String]| -> Result<Isometry3<f64>, Miss> {
            let mut acc = Isometry3::identity();
            for f in chain {
                if *f == common {
                    break;
                }
                let step = if let Some((_, p)) = self.fixed.get(f) {
                    *p
                } else if let Some((_, track)) = self.moving.get(f) {
                    track.at(t, max_gap_ns)?
                } else {
                    return Err(Miss::Gap);
                };
                acc = iso(&step) * acc;
            }
            Ok(acc)
        };
        let c = to_common(&up_child)?;
        let p = to_common(&up_parent)?;
        Ok(pose_of(&(p.inverse() * c)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw(x: f64, y: f64, a: f64) -> Pose3 {
        Pose3 {
            translation: [x, y, 0.0],
            rotation: [0.0, 0.0, (a / 2.0).sin(), (a / 2.0).cos()],
        }
    }

    #[test]
    fn poses_interpolate_within_the_gap_only() {
        let mut t = PoseTrack::default();
        t.push(1_000, yaw(0.0, 0.0, 0.0));
        t.push(3_000, yaw(2.0, 0.0, 1.0));
        t.finish();
        let p = planar(&t.at(2_000, 1_000).unwrap());
        assert!(
            (p.x - 1.0).abs() < 1e-12 && (p.heading - 0.5).abs() < 1e-12,
            "{p:?}"
        );
        assert_eq!(t.at(2_000, 999), Err(Miss::Gap));
        assert_eq!(
            t.at(3_500, 10_000),
            Err(Miss::Gap),
            "no extrapolation past the last sample"
        );
        assert!(t.at(3_000, 0).is_ok(), "a sample at the time itself");
    }

    #[test]
    fn a_tf_chain_composes_and_a_broken_one_is_named() {
        let mut tf = TfTree::default();
        let tr = |p: &str, c: &str, pose: Pose3, s: u64| Transform {
            stamp_ns: s,
            parent: p.into(),
            child: c.into(),
            pose,
        };
        tf.add(
            &tr("map", "odom", yaw(1.0, 0.0, std::f64::consts::FRAC_PI_2), 0),
            true,
        );
        tf.add(&tr("odom", "base_link", yaw(1.0, 0.0, 0.0), 100), false);
        tf.add(&tr("odom", "base_link", yaw(3.0, 0.0, 0.0), 300), false);
        tf.add(&tr("laser", "scan", yaw(0.0, 0.0, 0.0), 0), true);
        tf.finish();
        let p = planar(&tf.lookup("map", "base_link", 200, 1000).unwrap());
        // odom is turned 90 degrees in map: 2 m along odom's x is 2 m along map's y.
        assert!(
            (p.x - 1.0).abs() < 1e-9 && (p.y - 2.0).abs() < 1e-9,
            "{p:?}"
        );
        assert!((p.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        let why = tf.check_connects("map", "scan").unwrap_err().0;
        assert!(
            why.contains("does not connect") && why.contains("laser"),
            "{why}"
        );
        assert!(tf
            .check_connects("map", "camera")
            .unwrap_err()
            .0
            .contains("\"camera\""));
        let back = planar(&tf.lookup("base_link", "map", 200, 1000).unwrap());
        assert!((back.heading + std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }
}
