//! `omniloc bench --update N`: a map of N rendered recordings updated with one more, beside the
//! map built from all of them at once, timed in one run: the time of each, the hit ratios on a
//! test tour under the added recording's light and one under another, and whether taking the
//! recording out again gives back the first map's bytes.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use omniloc::localize::Method;
use omniloc::report::pooled;
use omniloc::sim::{Condition, ProfileName};
use omniloc::update::{update_map, UpdateParams};
use omniloc::{build_map, Map, MapParams};

use crate::common::{localize_all, rendered};

fn hit(map: &Map, path: &Path, test: &Path) -> Result<f64> {
    let (estimates, _) =
        localize_all(map, path, &[test.to_path_buf()], Method::Hierarchical, None)?;
    Ok(pooled(&estimates)?.all.hit_ratio.unwrap_or(f64::NAN))
}

/// The best of `repeats` timings of `f` (seconds), and its last result.
fn best_of<T>(repeats: usize, mut f: impl FnMut() -> Result<T>) -> Result<(f64, T)> {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let v = f()?;
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    Ok((best, out.expect("at least one run")))
}

pub fn run(dir: &Path, recordings: usize, frames: usize, thin: f64, repeats: usize) -> Result<()> {
    let recordings = recordings.max(1);
    let sets = render_sets(dir, recordings, frames)?;
    let (logs, added) = (&sets.map, &sets.added);
    let params = MapParams {
        thin_metres: thin,
        ..MapParams::default()
    }
    .check()?;
    let silent = &omniloc::progress::silent;
    let first = build_map(logs, &params, silent)?;
    let first_path = dir.join("first.omap");
    first.save(&first_path)?;
    let update = UpdateParams {
        add: vec![added.clone()],
        date: "2026-01-01".into(),
        ..Default::default()
    }
    .check()?;
    let (update_s, (updated, _)) = best_of(repeats, || {
        Ok(update_map(&Map::load(&first_path)?, &update, silent)?)
    })?;
    let updated_path = dir.join("updated.omap");
    updated.save(&updated_path)?;
    let mut all = logs.to_vec();
    all.push(added.clone());
    let (rebuild_s, rebuilt) = best_of(repeats, || Ok(build_map(&all, &params, silent)?))?;
    let rebuilt_path = dir.join("rebuilt.omap");
    rebuilt.save(&rebuilt_path)?;
    let removal = UpdateParams {
        remove: vec![added.display().to_string()],
        date: "2026-01-01".into(),
        ..Default::default()
    }
    .check()?;
    let (remove_s, (removed, _)) = best_of(repeats, || {
        Ok(update_map(&Map::load(&updated_path)?, &removal, silent)?)
    })?;
    let same_bytes = removed.to_bytes()? == first.to_bytes()?;

    println!(
        "map update: a map of {recordings} rendered recordings ({} images) + 1 sunny recording ({} frames), lda + retrieval, HOG, thinned every {thin} m; best of {repeats}",
        first.document().images,
        frames
    );
    println!(
        "{:<34} {:>9} {:>8} {:>12} {:>12}",
        "", "seconds", "images", "sunny test %", "night test %"
    );
    for (name, map, path, s) in [
        ("first map (not timed here)", &first, &first_path, f64::NAN),
        (
            "updated with the recording",
            &updated,
            &updated_path,
            update_s,
        ),
        (
            "rebuilt from all recordings",
            &rebuilt,
            &rebuilt_path,
            rebuild_s,
        ),
    ] {
        println!(
            "{name:<34} {:>9} {:>8} {:>12.1} {:>12.1}",
            if s.is_nan() {
                "-".to_string()
            } else {
                format!("{s:.2}")
            },
            map.document().images,
            hit(map, path, &sets.test_added)?,
            hit(map, path, &sets.test_other)?
        );
    }
    println!(
        "update / rebuild: {:.1} % of the time; the recording taken out again: {:.2} s, {}",
        100.0 * update_s / rebuild_s,
        remove_s,
        if same_bytes {
            "the first map's bytes"
        } else {
            "NOT the first map's bytes"
        }
    );
    Ok(())
}

/// The recordings of the map, the one to add, and the tests.
struct Sets {
    map: Vec<PathBuf>,
    added: PathBuf,
    /// A sunny tour, as the added recording; a night one, as none is.
    test_added: PathBuf,
    test_other: PathBuf,
}

/// `recordings` rendered recordings under cloud, sun and night in turn, one sunny one to add,
/// and the two tests.
fn render_sets(dir: &Path, recordings: usize, frames: usize) -> Result<Sets> {
    let conditions = [Condition::Cloudy, Condition::Sunny, Condition::Night];
    let mut logs = Vec::new();
    for r in 0..=recordings {
        let condition = if r == recordings {
            Condition::Sunny
        } else {
            conditions[r % 3]
        };
        let seed = 100 + r as u64;
        let name = format!("map-{r:02}");
        logs.push(rendered(
            dir,
            &name,
            ProfileName::Cold,
            condition,
            seed,
            seed,
            frames,
        )?);
    }
    let added = logs.pop().expect("the recording to add");
    let test_added = rendered(
        dir,
        "test-sunny",
        ProfileName::Cold,
        Condition::Sunny,
        900,
        900,
        frames,
    )?;
    let test_other = rendered(
        dir,
        "test-night",
        ProfileName::Cold,
        Condition::Night,
        901,
        901,
        frames,
    )?;
    Ok(Sets {
        map: logs,
        added,
        test_added,
        test_other,
    })
}
