//! Reports recomputed from estimates alone (what `omniloc localize --json` and `omniloc report`
//! print): hit ratios, errors, headings, per-zone errors, the confusion matrix, time per step, and
//! the hit ratio against coverage when low-confidence estimates are rejected.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::localize::{Estimate, Method, StepTimes};
use crate::track::TrackMode;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoneStats {
    pub images: usize,
    pub rough_hit_ratio: f64,
    pub mean_error_cm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoveragePoint {
    pub min_confidence: f64,
    /// Percent of images answered (not rejected).
    pub coverage: f64,
    /// Percent of the answered images whose final position lands in their room.
    pub hit_ratio: f64,
}

/// One (source log, method) group. Ratios are percent; they count answered images only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub source_log: String,
    pub method: Method,
    /// The tracker's mode for tracked estimates; absent for single-image ones.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<TrackMode>,
    pub images: usize,
    pub rejected: usize,
    /// Whether every image had ground truth.
    pub ground_truth: bool,
    /// Images without ground truth (a bag frame past the last pose): counted here, left out of
    /// the hit ratios and errors.
    #[serde(default)]
    pub without_truth: usize,
    /// The final position's room hit (the room of the map image it lands on), comparable across methods.
    pub hit_ratio: Option<f64>,
    /// The zone against the true zone.
    pub rough_hit_ratio: Option<f64>,
    pub mean_error_cm: Option<f64>,
    pub median_error_cm: Option<f64>,
    pub p90_error_cm: Option<f64>,
    pub median_heading_error_deg: Option<f64>,
    pub mean_heading_error_deg: Option<f64>,
    pub per_zone: BTreeMap<String, ZoneStats>,
    /// Zone names, then counts: true zone (rows) x estimated zone.
    pub confusion_zones: Vec<String>,
    pub confusion: Vec<Vec<u32>>,
    pub ms_per_image: StepTimes,
    pub coverage: Vec<CoveragePoint>,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn quantile(v: &[f64], q: f64) -> Option<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    (!s.is_empty()).then(|| s[((s.len() - 1) as f64 * q).round() as usize])
}

fn hit(e: &Estimate) -> Option<bool> {
    e.room.as_ref().map(|r| *r == e.landed_room)
}

/// One report per (source log, method, tracked or not), in first-seen order.
pub fn reports(estimates: &[Estimate]) -> Vec<Report> {
    type Key = (String, Method, Option<TrackMode>);
    let mut groups: Vec<(Key, Vec<&Estimate>)> = Vec::new();
    for e in estimates {
        let key = (e.source_log.clone(), e.method, e.track);
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(e),
            None => groups.push((key, vec![e])),
        }
    }
    groups
        .into_iter()
        .map(|((log, method, track), es)| report(log, method, track, &es))
        .collect()
}

fn report(
    source_log: String,
    method: Method,
    track: Option<TrackMode>,
    es: &[&Estimate],
) -> Report {
    let answered: Vec<&Estimate> = es.iter().copied().filter(|e| !e.rejected).collect();
    let ground_truth = es.iter().all(|e| e.truth.is_some());
    let pct = |xs: Vec<bool>| {
        (!xs.is_empty()).then(|| 100.0 * xs.iter().filter(|x| **x).count() as f64 / xs.len() as f64)
    };
    let errors: Vec<f64> = answered.iter().filter_map(|e| e.error_cm).collect();
    let headings: Vec<f64> = answered
        .iter()
        .filter_map(|e| e.heading_error_deg)
        .collect();
    let mut zones: Vec<String> = es
        .iter()
        .flat_map(|e| [Some(e.zone.clone()), e.true_zone.clone()])
        .flatten()
        .collect();
    zones.sort();
    zones.dedup();
    let mut confusion = vec![vec![0u32; zones.len()]; zones.len()];
    let mut per_zone_rows: BTreeMap<String, Vec<&Estimate>> = BTreeMap::new();
    for e in &answered {
        if let Some(t) = &e.true_zone {
            let (ti, pi) = (
                zones.binary_search(t).unwrap_or(0),
                zones.binary_search(&e.zone).unwrap_or(0),
            );
            confusion[ti][pi] += 1;
            per_zone_rows.entry(t.clone()).or_default().push(e);
        }
    }
    let per_zone = per_zone_rows
        .into_iter()
        .map(|(z, rows)| {
            let errs: Vec<f64> = rows.iter().filter_map(|e| e.error_cm).collect();
            let stats = ZoneStats {
                images: rows.len(),
                rough_hit_ratio: pct(rows
                    .iter()
                    .map(|e| e.true_zone.as_ref() == Some(&e.zone))
                    .collect())
                .unwrap_or(0.0),
                mean_error_cm: mean(&errs).unwrap_or(f64::NAN),
            };
            (z, stats)
        })
        .collect();
    let ms = |f: &dyn Fn(&Estimate) -> f64| {
        mean(&es.iter().map(|e| f(e) / 1000.0).collect::<Vec<_>>()).unwrap_or(0.0)
    };
    let coverage = [0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99]
        .into_iter()
        .map(|p| {
            let kept: Vec<&&Estimate> = es.iter().filter(|e| e.confidence >= p).collect();
            CoveragePoint {
                min_confidence: p,
                coverage: 100.0 * kept.len() as f64 / es.len().max(1) as f64,
                hit_ratio: pct(kept.iter().filter_map(|e| hit(e)).collect()).unwrap_or(f64::NAN),
            }
        })
        .collect();
    Report {
        source_log,
        method,
        track,
        images: es.len(),
        rejected: es.len() - answered.len(),
        ground_truth,
        without_truth: es.iter().filter(|e| e.truth.is_none()).count(),
        hit_ratio: pct(answered.iter().filter_map(|e| hit(e)).collect()),
        rough_hit_ratio: pct(answered
            .iter()
            .filter_map(|e| e.true_zone.as_ref().map(|t| *t == e.zone))
            .collect()),
        mean_error_cm: mean(&errors),
        median_error_cm: quantile(&errors, 0.5),
        p90_error_cm: quantile(&errors, 0.9),
        median_heading_error_deg: quantile(&headings, 0.5),
        mean_heading_error_deg: mean(&headings),
        per_zone,
        confusion_zones: zones,
        confusion,
        ms_per_image: StepTimes {
            decode: ms(&|e| e.micros.decode),
            unwarp: ms(&|e| e.micros.unwarp),
            descriptor: ms(&|e| e.micros.descriptor),
            rough: ms(&|e| e.micros.rough),
            fine: ms(&|e| e.micros.fine),
            total: ms(&|e| e.micros.total),
        },
        coverage,
    }
}

impl Report {
    /// The method, and the tracker's mode for tracked estimates: "hierarchical, tracked causal".
    pub fn label(&self) -> String {
        match self.track {
            Some(t) => format!("{}, tracked {t}", self.method),
            None => self.method.to_string(),
        }
    }
}

/// Side by side, one row per report of the logs that have more than one (single-image and
/// tracked estimates of one log, or several methods).
pub fn render_side_by_side(reports: &[Report]) -> String {
    let mut logs: Vec<&str> = Vec::new();
    for r in reports {
        if !logs.contains(&r.source_log.as_str()) {
            logs.push(&r.source_log);
        }
    }
    let several: Vec<&str> = logs
        .into_iter()
        .filter(|l| reports.iter().filter(|r| r.source_log == *l).count() > 1)
        .collect();
    if several.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "side by side:\n  {:<28} {:<30} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9}\n",
        "log", "estimates", "hit %", "rough %", "mean cm", "median", "p90", "ms/image"
    );
    for log in several {
        let short = std::path::Path::new(log)
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or(log);
        for r in reports.iter().filter(|r| r.source_log == log) {
            let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
            s += &format!(
                "  {:<28} {:<30} {:>7} {:>8} {:>9} {:>9} {:>9} {:>9.2}\n",
                short,
                r.label(),
                f(r.hit_ratio),
                f(r.rough_hit_ratio),
                f(r.mean_error_cm),
                f(r.median_error_cm),
                f(r.p90_error_cm),
                r.ms_per_image.total
            );
        }
    }
    s
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.1}{unit}"))
}

/// The reports as text: one block per group.
pub fn render(reports: &[Report]) -> String {
    let mut s = String::new();
    for r in reports {
        s += &format!(
            "{} ({}): {} images, {} rejected\n",
            r.source_log,
            r.label(),
            r.images,
            r.rejected
        );
        if r.without_truth == r.images {
            s += "  no ground truth in these estimates: hit ratios and errors cannot be computed\n";
        } else if r.without_truth > 0 {
            s += &format!(
                "  {} images without ground truth: left out of the hit ratios and errors\n",
                r.without_truth
            );
        }
        s += &format!(
            "  hit ratio {} (rough {}), error mean {} median {} p90 {}, heading error median {} mean {}\n",
            opt(r.hit_ratio, " %"),
            opt(r.rough_hit_ratio, " %"),
            opt(r.mean_error_cm, " cm"),
            opt(r.median_error_cm, " cm"),
            opt(r.p90_error_cm, " cm"),
            opt(r.median_heading_error_deg, " deg"),
            opt(r.mean_heading_error_deg, " deg"),
        );
        let m = &r.ms_per_image;
        s += &format!(
            "  ms per image: decode {:.2} unwarp {:.2} descriptor {:.2} rough {:.3} fine {:.3} total {:.2} (one thread each; frames run in parallel)\n",
            m.decode, m.unwarp, m.descriptor, m.rough, m.fine, m.total
        );
        s += "  per zone (images, rough hit, mean error):";
        for (z, st) in &r.per_zone {
            s += &format!(
                " {z} {} {:.0} % {:.0} cm;",
                st.images, st.rough_hit_ratio, st.mean_error_cm
            );
        }
        s += "\n  hit ratio against coverage (min confidence: coverage / hit):";
        for c in &r.coverage {
            s += &format!(
                " {:.2}: {:.0} % / {:.1} %;",
                c.min_confidence, c.coverage, c.hit_ratio
            );
        }
        s += "\n";
    }
    s += &render_side_by_side(reports);
    s
}

/// What `--out-dir` names each input's estimates log: `tour.mcap` -> `DIR/tour.estimates.mcap`.
pub const ESTIMATES_SUFFIX: &str = ".estimates.mcap";

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("estimates of several methods ({0}): report one method at a time")]
    SeveralMethods(String),
    #[error("estimates of several tracking modes ({0}): report one mode at a time")]
    SeveralTrackModes(String),
    #[error("no estimates to report")]
    Empty,
    #[error("{path}: {why}")]
    Input {
        path: std::path::PathBuf,
        why: String,
    },
    #[error(transparent)]
    Log(#[from] crate::log::LogError),
}

/// The report of all estimates pooled (its keys at the top) with one per input log; with
/// tracking, the tracked estimates at the top and the single-image ones under `single_image`.
#[derive(Debug, Clone, Serialize)]
pub struct PooledReport {
    #[serde(flatten)]
    pub all: Report,
    pub logs: Vec<Report>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub single_image: Option<PooledPart>,
}

#[derive(Debug, Clone, Serialize)]
pub struct PooledPart {
    #[serde(flatten)]
    pub all: Report,
    pub logs: Vec<Report>,
}

/// Pools estimates of one method (and at most one tracking mode) into one report, with one
/// report per source log beside it.
pub fn pooled(all: &[Estimate]) -> Result<PooledReport, ReportError> {
    let names = |v: Vec<String>| v.join(", ");
    let methods: std::collections::BTreeSet<_> = all.iter().map(|e| e.method).collect();
    if methods.len() > 1 {
        return Err(ReportError::SeveralMethods(names(
            methods.iter().map(|m| m.to_string()).collect(),
        )));
    }
    let tracks: std::collections::BTreeSet<_> = all.iter().filter_map(|e| e.track).collect();
    if tracks.len() > 1 {
        return Err(ReportError::SeveralTrackModes(names(
            tracks.iter().map(|m| m.to_string()).collect(),
        )));
    }
    let part = |tracked: bool| -> Option<(Report, Vec<Report>)> {
        let es: Vec<Estimate> = all
            .iter()
            .filter(|e| e.track.is_some() == tracked)
            .cloned()
            .collect();
        let groups = reports(&es);
        let mut pooled = es;
        pooled.iter_mut().for_each(|e| e.source_log = "all".into());
        let overall = reports(&pooled).into_iter().next()?;
        Some((overall, groups))
    };
    let single = part(false);
    let top = if tracks.is_empty() {
        single.clone()
    } else {
        part(true)
    };
    let (all, logs) = top.ok_or(ReportError::Empty)?;
    Ok(PooledReport {
        all,
        logs,
        single_image: single
            .filter(|_| !tracks.is_empty())
            .map(|(all, logs)| PooledPart { all, logs }),
    })
}

/// [`pooled`] as the pretty JSON that `localize --json` and `report --json` print.
pub fn pooled_json(all: &[Estimate]) -> Result<String, ReportError> {
    let report = pooled(all)?;
    serde_json::to_string_pretty(&report).map_err(|e| ReportError::Input {
        path: "report".into(),
        why: e.to_string(),
    })
}

/// What a set of estimates logs and `--out-dir` folders holds, in the order one run over the
/// same inputs writes it: the estimates by input as logged, and the inputs that failed.
#[derive(Debug, Default)]
pub struct Gathered {
    pub logs: Vec<std::path::PathBuf>,
    pub estimates: Vec<Estimate>,
    pub failed: Vec<crate::batch::FailedInput>,
}

/// Reads estimates logs and the folders of `localize --out-dir` (each `*.estimates.mcap` in
/// them, by name; each `*.failed.json` as a failed input).
pub fn gather(paths: &[std::path::PathBuf]) -> Result<Gathered, ReportError> {
    let mut out = Gathered::default();
    for p in paths {
        if !p.is_dir() {
            out.logs.push(p.clone());
            continue;
        }
        let listing = std::fs::read_dir(p).map_err(|e| ReportError::Input {
            path: p.clone(),
            why: format!("cannot list the folder: {e}"),
        })?;
        let mut names: Vec<std::path::PathBuf> =
            listing.filter_map(|e| e.ok().map(|e| e.path())).collect();
        names.sort();
        for n in names {
            let name = n
                .file_name()
                .map(|f| f.to_string_lossy().to_string())
                .unwrap_or_default();
            if name.ends_with(ESTIMATES_SUFFIX) {
                out.logs.push(n);
            } else if name.ends_with(crate::batch::FAILED_SUFFIX) {
                let bad = |why: String| ReportError::Input {
                    path: n.clone(),
                    why,
                };
                let text = std::fs::read_to_string(&n).map_err(|e| bad(e.to_string()))?;
                out.failed.push(
                    serde_json::from_str(&text)
                        .map_err(|e| bad(format!("not a failed-input record: {e}")))?,
                );
            }
        }
    }
    for p in &out.logs {
        for e in crate::log::Log::open(p)?.estimates::<Estimate>()? {
            out.estimates.push(e?);
        }
    }
    Ok(out)
}
