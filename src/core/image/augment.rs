//! Training-data augmentation on panoramas, before the descriptor: the effects the method used to
//! make its data-fitting networks robust (rotation, occlusion, blur, noise, brightness, darkness).
//!
//! Each copy is drawn from its own keyed stream (seed, image, copy), so copies are the same whatever
//! the thread count or order, and a map built twice with one seed is the same map.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::Panorama;
use crate::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Effect {
    /// The robot turned by 10-350 degrees: a panorama column shift.
    Rotation,
    /// One to three dark rectangles over parts of the view (people, furniture close to the mirror).
    Occlusion,
    /// Horizontal motion blur of 3-9 columns (a turning robot).
    Blur,
    /// Additive Gaussian noise, sigma 0.01-0.05.
    Noise,
    /// Lifts dark values (gamma 0.5-0.9).
    Bright,
    /// Lowers bright values (gamma 1.2-2.0).
    Dark,
}

impl Effect {
    pub const ALL: [Effect; 6] = [
        Effect::Rotation,
        Effect::Occlusion,
        Effect::Blur,
        Effect::Noise,
        Effect::Bright,
        Effect::Dark,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Effect::Rotation => "rotation",
            Effect::Occlusion => "occlusion",
            Effect::Blur => "blur",
            Effect::Noise => "noise",
            Effect::Bright => "bright",
            Effect::Dark => "dark",
        }
    }
}

/// Which effects, and how many augmented copies of each training panorama.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AugmentParams {
    pub effects: Vec<Effect>,
    pub copies: usize,
}

/// What is wrong with an [`AugmentParams`] filled in by hand (parsing refuses the same).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AugmentError {
    #[error("augmentation {0}: zero copies (for none, leave augmentation out)")]
    NoCopies(String),
    #[error(
        "augmentation with no effects (known: rotation, occlusion, blur, noise, bright, dark)"
    )]
    NoEffects,
}

impl crate::params::Validate for AugmentParams {
    type Error = AugmentError;
    fn validate(&self) -> Result<(), AugmentError> {
        if self.effects.is_empty() {
            return Err(AugmentError::NoEffects);
        }
        if self.copies == 0 {
            return Err(AugmentError::NoCopies(self.to_string()));
        }
        Ok(())
    }
}

impl fmt::Display for AugmentParams {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = self.effects.iter().map(|e| e.name()).collect();
        write!(f, "{}:{}", names.join(","), self.copies)
    }
}

impl FromStr for AugmentParams {
    type Err = String;
    /// `rotation,occlusion,blur,noise,bright,dark:96` (copies default to 1).
    fn from_str(s: &str) -> Result<Self, String> {
        let (list, copies) = match s.rsplit_once(':') {
            Some((l, c)) => (
                l,
                c.parse::<usize>().map_err(|_| {
                    format!("augmentation {s:?}: copies {c:?} is not a whole number")
                })?,
            ),
            None => (s, 1),
        };
        if copies == 0 {
            return Err(format!(
                "augmentation {s:?}: zero copies (for none, leave augmentation out)"
            ));
        }
        let mut effects = Vec::new();
        for name in list.split(',').map(str::trim) {
            let e = Effect::ALL
                .into_iter()
                .find(|e| e.name() == name)
                .ok_or_else(|| {
                    format!(
                        "augmentation {s:?}: unknown effect {name:?} (known: rotation, occlusion, blur, noise, bright, dark)"
                    )
                })?;
            if !effects.contains(&e) {
                effects.push(e);
            }
        }
        effects.sort();
        Ok(Self { effects, copies })
    }
}

/// Copy `copy` of the panorama of training image `image`: each chosen effect applied with
/// probability one half (at least one per copy), never brightness and darkness together.
pub fn augment(p: &Panorama, params: &AugmentParams, seed: u64, image: u64, copy: u64) -> Panorama {
    let mut rng = Rng::keyed(&[seed, 0xA06, image, copy]);
    let mut chosen: Vec<Effect> = params
        .effects
        .iter()
        .copied()
        .filter(|_| rng.uniform() < 0.5)
        .collect();
    if chosen.is_empty() {
        let i = (rng.next_u64() % params.effects.len() as u64) as usize;
        chosen.push(params.effects[i]);
    }
    if chosen.contains(&Effect::Bright) && chosen.contains(&Effect::Dark) {
        let drop = if rng.uniform() < 0.5 {
            Effect::Bright
        } else {
            Effect::Dark
        };
        chosen.retain(|e| *e != drop);
    }
    // The grey is augmented alone and the colour planes beside it (not carried in `out`, where a
    // rotation would shift them for nothing).
    let mut out = Panorama::grey(p.rows, p.columns, p.data.clone());
    let mut planes = p.color_planes();
    for e in chosen {
        // The colour planes take the very draws the grey one takes: one occluder, one noise
        // field, one gamma for all three.
        if let Some(planes) = planes.as_mut() {
            for plane in planes.iter_mut() {
                apply(plane, e, &mut rng.clone());
            }
        }
        apply(&mut out, e, &mut rng);
    }
    if let Some(planes) = &planes {
        out.set_color_planes(planes);
    }
    out
}

fn apply(p: &mut Panorama, effect: Effect, rng: &mut Rng) {
    let (rows, cols) = (p.rows, p.columns);
    match effect {
        Effect::Rotation => {
            let degrees = rng.range(10.0, 350.0);
            let shift = (degrees / 360.0 * cols as f64).round() as isize;
            *p = p.shifted(shift);
        }
        Effect::Occlusion => {
            let n = 1 + (rng.next_u64() % 3) as usize;
            for _ in 0..n {
                let w = ((rng.range(0.05, 0.2) * cols as f64) as usize).max(1);
                let h = ((rng.range(0.3, 1.0) * rows as f64) as usize).max(1);
                let c0 = (rng.next_u64() % cols as u64) as usize;
                let r0 = rows - h;
                let level = rng.range(0.0, 0.15) as f32;
                for r in r0..rows {
                    for dc in 0..w {
                        p.data[r * cols + (c0 + dc) % cols] = level;
                    }
                }
            }
        }
        Effect::Blur => {
            let len = 3 + 2 * (rng.next_u64() % 4) as usize; // 3, 5, 7, 9
            let half = len / 2;
            let src = p.data.clone();
            for r in 0..rows {
                let row = &src[r * cols..(r + 1) * cols];
                for c in 0..cols {
                    let sum: f32 = (0..len).map(|k| row[(c + cols + k - half) % cols]).sum();
                    p.data[r * cols + c] = sum / len as f32;
                }
            }
        }
        Effect::Noise => {
            let sigma = rng.range(0.01, 0.05);
            for v in &mut p.data {
                *v = (*v + (sigma * rng.normal()) as f32).clamp(0.0, 1.0);
            }
        }
        Effect::Bright | Effect::Dark => {
            let gamma = if effect == Effect::Bright {
                rng.range(0.5, 0.9)
            } else {
                rng.range(1.2, 2.0)
            } as f32;
            for v in &mut p.data {
                *v = v.max(0.0).powf(gamma);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Validate;

    #[test]
    fn params_filled_in_by_hand_are_refused_as_parsing_refuses_them() {
        let parsed: AugmentParams = "blur,noise:3".parse().unwrap();
        assert_eq!(parsed.validate(), Ok(()));
        let none = AugmentParams {
            effects: vec![],
            copies: 2,
        };
        assert_eq!(none.validate(), Err(AugmentError::NoEffects));
        let zero = AugmentParams {
            copies: 0,
            ..parsed
        };
        assert!(matches!(zero.validate(), Err(AugmentError::NoCopies(s)) if s == "blur,noise:0"));
        assert!("blur:0".parse::<AugmentParams>().is_err());
    }

    fn ramp() -> Panorama {
        let mut p = Panorama::new(16, 64);
        for r in 0..16 {
            for c in 0..64 {
                p.data[r * 64 + c] = (c as f32 / 63.0) * 0.8 + 0.1;
            }
        }
        p
    }

    #[test]
    fn colour_planes_take_the_grey_planes_draws() {
        // Grey and the three planes equal: every effect must leave them equal.
        let mut p = ramp();
        let grey = p.clone();
        p.set_color_planes(&[grey.clone(), grey.clone(), grey.clone()]);
        for e in Effect::ALL {
            let one = AugmentParams {
                effects: vec![e],
                copies: 1,
            };
            let out = augment(&p, &one, 7, 2, 0);
            let planes = out.color_planes().expect("colour kept");
            assert_ne!(out.data, p.data, "{e:?} changed nothing");
            for plane in &planes {
                assert_eq!(plane.data, out.data, "{e:?}: a colour plane drew otherwise");
            }
        }
        assert!(augment(&grey, &"noise:1".parse().unwrap(), 7, 2, 0)
            .color
            .is_none());
    }

    #[test]
    fn parses_and_refuses() {
        let a: AugmentParams = "rotation,dark,blur:96".parse().unwrap();
        assert_eq!(
            a.effects,
            vec![Effect::Rotation, Effect::Blur, Effect::Dark]
        );
        assert_eq!(a.copies, 96);
        assert_eq!(a.to_string(), "rotation,blur,dark:96");
        assert!("rotation:0"
            .parse::<AugmentParams>()
            .unwrap_err()
            .contains("zero copies"));
        assert!("spin:3"
            .parse::<AugmentParams>()
            .unwrap_err()
            .contains("unknown effect \"spin\""));
    }

    #[test]
    fn effects_do_what_they_say() {
        let p = ramp();
        let mean = |q: &Panorama| q.data.iter().sum::<f32>() / q.data.len() as f32;
        let only = |e: Effect| AugmentParams {
            effects: vec![e],
            copies: 1,
        };
        let bright = augment(&p, &only(Effect::Bright), 1, 0, 0);
        let dark = augment(&p, &only(Effect::Dark), 1, 0, 0);
        assert!(mean(&bright) > mean(&p) + 0.02 && mean(&dark) < mean(&p) - 0.02);
        let turned = augment(&p, &only(Effect::Rotation), 1, 0, 0);
        let mut a = turned.data[..64].to_vec();
        let mut b = p.data[..64].to_vec();
        assert_ne!(a, b);
        a.sort_by(f32::total_cmp);
        b.sort_by(f32::total_cmp);
        assert_eq!(a, b, "a rotation only moves columns");
        let occluded = augment(&p, &only(Effect::Occlusion), 1, 0, 0);
        assert!(occluded.data.iter().filter(|v| **v <= 0.15).count() > 16);
        // Same keys, same copy; another copy differs.
        let all = AugmentParams {
            effects: Effect::ALL.to_vec(),
            copies: 2,
        };
        assert_eq!(augment(&p, &all, 5, 3, 1), augment(&p, &all, 5, 3, 1));
        assert_ne!(augment(&p, &all, 5, 3, 1), augment(&p, &all, 5, 3, 0));
    }
}
